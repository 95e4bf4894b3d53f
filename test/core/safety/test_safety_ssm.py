"""Speed and separation monitoring: S_p of ISO/TS 15066 by hand, and every state transition."""

from __future__ import annotations

import dataclasses
import itertools
import math

from hypothesis import given, settings
from hypothesis import strategies as st
import pytest

from dia10_avoidance.core.config.safety import SsmConfig
from dia10_avoidance.core.safety.ssm import (
    DIAGNOSTIC_LEVEL,
    STATE_MESSAGE,
    SsmMonitor,
    SsmState,
    protective_separation,
    slow_down_target,
)

CFG = SsmConfig()
# the state machine alone: separations jump from step to step, which (S8) would read as an
# approach at up to 2 m/s (tested on its own below)
STILL = dataclasses.replace(CFG, use_closing_rate=False)


@pytest.mark.parametrize(('overrides', 'v_h', 'v_r', 'expected'), [
    # defaults, person speed unknown: T_r = 0.1 + 0.1, T_s = 0.3
    # S_h = 1.6 * 0.5 = 0.8, S_r = 0.35 * 0.2 = 0.07, S_s = 0.05, C = 0.1, Zd + Zr = 0.07
    ({}, None, 0.35, 0.8 + 0.07 + 0.05 + 0.1 + 0.07),
    # measured: S_h = 0.5 * 0.5 = 0.25, S_r = 0.2 * 0.2 = 0.04
    ({}, 0.5, 0.2, 0.25 + 0.04 + 0.05 + 0.1 + 0.07),
    # from a deceleration of 1 m/s^2 at 1 m/s: T_s = 1.0 s, S_s = 0.5 m
    # S_h = 1.0 * (0.2 + 1.0) = 1.2, S_r = 1.0 * 0.2 = 0.2
    ({'stop_deceleration': 1.0}, 1.0, 1.0, 1.2 + 0.2 + 0.5 + 0.1 + 0.07),
    # a strong deceleration: the fixed worst-case figures dominate (0.0875 s, 0.0153 m)
    ({'stop_deceleration': 4.0}, None, 0.35, 0.8 + 0.07 + 0.05 + 0.1 + 0.07),
    # every term changed; the robot moving away counts as 0
    # T_r = 0.05 + 0.066 = 0.116, S_h = 1.2 * (0.116 + 0.25) = 0.4392
    ({'reaction_time': 0.05, 'sensor_latency': 0.066, 'stop_time': 0.25,
      'stop_distance': 0.08, 'intrusion_distance': 0.2, 'person_uncertainty': 0.1,
      'robot_uncertainty': 0.0}, 1.2, -0.3, 0.4392 + 0.0 + 0.08 + 0.2 + 0.1 + 0.0),
    # a floor on the measured speed: 0.1 -> 0.3, S_h = 0.3 * 0.5 = 0.15
    ({'min_person_speed': 0.3}, 0.1, 0.0, 0.15 + 0.0 + 0.05 + 0.1 + 0.07),
])
def test_protective_separation_by_hand(overrides, v_h, v_r, expected):
    cfg = dataclasses.replace(CFG, **overrides)
    sep = protective_separation(v_h, v_r, cfg)
    assert sep.total == pytest.approx(expected, abs=1e-12)
    assert sep.total == pytest.approx(sep.s_h + sep.s_r + sep.s_s + sep.c + sep.z_d + sep.z_r)
    assert sep.reaction_time == pytest.approx(cfg.reaction_time + cfg.sensor_latency)


def test_an_unknown_person_speed_is_the_standards_1_6_m_s():
    assert CFG.unknown_person_speed == 1.6
    for unknown in (None, float('nan')):
        sep = protective_separation(unknown, 0.2, CFG)
        assert sep.person_speed == 1.6 and not sep.person_speed_known
        assert sep.total == pytest.approx(protective_separation(1.6, 0.2, CFG).total)
    assert protective_separation(0.4, 0.2, CFG).person_speed_known
    with pytest.raises(ValueError):
        protective_separation(0.4, float('inf'), CFG)


def test_the_slow_down_target_is_smooth_from_s_p_to_s_p_plus_the_margin():
    assert slow_down_target(0.5, 0.5, 0.3) == 0.0
    assert slow_down_target(0.65, 0.5, 0.3) == pytest.approx(0.5)
    assert slow_down_target(0.8, 0.5, 0.3) == 1.0
    assert slow_down_target(math.inf, 0.5, 0.3) == 1.0
    xs = [0.5 + 0.3 * k / 1000 for k in range(1001)]
    ys = [slow_down_target(x, 0.5, 0.3) for x in xs]
    assert all(b >= a for a, b in itertools.pairwise(ys))
    assert max(abs(b - a) for a, b in itertools.pairwise(ys)) < 0.002  # continuous


# With a person at rest (measured 0 m/s) and the robot at rest, S_p = S_s + C + Z_d + Z_r:
S_P = 0.05 + 0.1 + 0.05 + 0.02  # 0.22 m; slowing below 0.52 m, resuming above 0.32 m


DT = 1.0 / 64.0  # s, exact in binary: hold and ramp times fall on whole steps
HOLD = round(CFG.resume_hold_time / DT)  # 32 steps
RAMP = round(CFG.resume_time / DT)  # 64 steps from 0 to 1


class Run:
    """A monitor stepped every DT with a person at rest and the robot at rest."""

    def __init__(self, config: SsmConfig = STILL) -> None:
        self.monitor = SsmMonitor(config)
        self.k = 0
        self.out = None

    def hold(self, d: float, steps: int = 1, person_speed: float | None = 0.0):
        history = []
        for _ in range(steps):
            self.out = self.monitor.step(self.k * DT, d, person_speed, 0.0)
            history.append(self.out)
            self.k += 1
        return history


def test_clear_slowing_and_back_to_clear_at_the_resume_rate():
    run = Run()
    run.hold(1.0)
    assert run.out.state is SsmState.CLEAR and run.out.scale == 1.0
    assert run.out.protective_distance == pytest.approx(S_P)
    run.hold(S_P + 0.15)  # half way into the margin: the scale drops at once
    assert run.out.state is SsmState.SLOWING and run.out.scale == pytest.approx(0.5)
    history = run.hold(1.0, 40)  # the person steps back: the scale rises at 1 / resume_time
    scales = [o.scale for o in history]
    assert all(0.0 <= b - a <= DT + 1e-12 for a, b in itertools.pairwise(scales))
    assert history[0].scale == pytest.approx(0.5 + DT)
    assert history[RAMP // 2 - 3].state is SsmState.SLOWING
    assert history[RAMP // 2].state is SsmState.CLEAR and history[RAMP // 2].scale == 1.0
    assert history[-1].state is SsmState.CLEAR


def test_slowing_then_protective_stop_then_hysteresis_hold_and_resume():
    run = Run()
    run.hold(1.0)
    run.hold(S_P + 0.05)
    assert run.out.state is SsmState.SLOWING
    run.hold(S_P)  # at S_p: protective stop
    assert run.out.state is SsmState.PROTECTIVE_STOP and run.out.scale == 0.0
    assert run.out.stops == 1 and run.out.code == 2
    # above S_p but inside the hysteresis band: stays stopped, however long
    history = run.hold(S_P + 0.09, 200)
    assert all(o.state is SsmState.PROTECTIVE_STOP and o.scale == 0.0 for o in history)
    assert history[-1].clear_for == 0.0 and history[-1].stopped_for == 200 * DT
    # clear of the band, but not for the hold time, then back into it: the hold restarts
    history = run.hold(S_P + 0.2, HOLD - 1)
    assert all(o.state is SsmState.PROTECTIVE_STOP for o in history)
    assert history[-1].clear_for == (HOLD - 2) * DT
    run.hold(S_P + 0.05)
    assert run.out.state is SsmState.PROTECTIVE_STOP and run.out.clear_for == 0.0
    # clear for the hold time (0.5 s): resuming, the ramp starts from 0
    history = run.hold(S_P + 0.5, HOLD)
    assert all(o.state is SsmState.PROTECTIVE_STOP for o in history)
    assert history[-1].clear_for == (HOLD - 1) * DT
    history = run.hold(S_P + 0.5, RAMP)
    assert history[0].state is SsmState.RESUMING and history[0].scale == 0.0
    assert all(o.state is SsmState.RESUMING for o in history)
    assert history[-1].scale == (RAMP - 1) * DT
    run.hold(S_P + 0.5)
    assert run.out.state is SsmState.CLEAR and run.out.scale == 1.0
    assert run.out.stops == 1


def test_resuming_into_the_margin_ends_slowing_and_a_new_intrusion_stops_again():
    run = Run()
    run.hold(0.1)
    assert run.out.state is SsmState.PROTECTIVE_STOP
    target = slow_down_target(S_P + 0.18, S_P, CFG.slow_margin)  # 0.648 at 0.6 of the margin
    run.hold(S_P + 0.18, HOLD)
    history = run.hold(S_P + 0.18, RAMP)
    assert history[0].state is SsmState.RESUMING
    assert history[-1].state is SsmState.SLOWING
    assert history[-1].scale == pytest.approx(target)
    run.hold(1.0, 5)
    assert run.out.state is SsmState.SLOWING  # catching up at the resume rate
    assert run.out.scale == pytest.approx(target + 5 * DT)
    # stop from RESUMING
    run.hold(0.0)
    run.hold(1.0, HOLD + 10)
    assert run.out.state is SsmState.RESUMING
    run.hold(S_P - 0.01)
    assert run.out.state is SsmState.PROTECTIVE_STOP and run.out.stops == 3
    # stop straight from CLEAR
    run.hold(1.0, HOLD + RAMP + 1)
    assert run.out.state is SsmState.CLEAR
    run.hold(0.05)
    assert run.out.state is SsmState.PROTECTIVE_STOP and run.out.stops == 4


def test_an_unknown_person_speed_stops_where_a_measured_still_person_does_not():
    run = Run()
    run.hold(0.6, person_speed=0.0)
    assert run.out.state is SsmState.CLEAR
    run.hold(0.6, person_speed=None)  # S_p = 0.8 + 0.22 = 1.02 m
    assert run.out.state is SsmState.PROTECTIVE_STOP
    assert run.out.protective_distance == pytest.approx(1.02)
    assert run.out.terms.person_speed == 1.6


def test_robot_speed_toward_the_person_widens_the_protective_distance():
    monitor = SsmMonitor(STILL)
    out = monitor.step(0.0, 0.3, 0.0, 0.35)  # S_p = 0.22 + 0.35 * 0.2 = 0.29
    assert out.protective_distance == pytest.approx(0.29)
    assert out.state is SsmState.SLOWING
    assert monitor.step(0.01, 0.3, 0.0, 1.0).state is SsmState.PROTECTIVE_STOP  # S_p = 0.42


def _reach(config: SsmConfig, hand_speed: float, robot_speed: float = 0.0):
    """A hand reaching at hand_speed out of a body that stands still (tracked speed 0),
    sensed at 30 Hz, monitored at 500 Hz; returns the output at the first protective stop
    and the largest closing speed estimate seen."""
    monitor = SsmMonitor(config)
    top = 0.0
    for k in range(3000):
        t = k * 0.002
        frame_t = math.floor(t * 30.0) / 30.0
        d = 1.5 - (hand_speed + robot_speed) * frame_t
        out = monitor.step(t, d, 0.0, robot_speed)
        top = max(top, monitor.closing_speed)
        if out.state is SsmState.PROTECTIVE_STOP:
            return out, top
    raise AssertionError('never stopped')


def test_a_hand_reaching_out_of_a_still_body_is_seen_by_the_closing_rate():
    guarded, top = _reach(CFG, 1.5)
    blind, _ = _reach(STILL, 1.5)
    # (S8) reads about 1.5 m/s: S_p = 0.22 + 1.5 * 0.5 = 0.97 m, against 0.22 m without it
    assert guarded.terms.person_speed == pytest.approx(1.5, abs=0.25)
    assert guarded.terms.closing_speed > 1.2 and guarded.terms.person_speed_known
    assert guarded.separation > 0.8
    assert blind.separation <= S_P
    assert top <= CFG.max_closing_speed


def test_the_closing_rate_does_not_count_the_robot_speed_twice():
    out, top = _reach(CFG, 0.0, robot_speed=0.3)  # a still person, the robot approaching
    assert top == pytest.approx(0.3, abs=0.1)
    assert out.terms.person_speed < 0.1  # c - v_r
    reference = protective_separation(0.0, 0.3, CFG).total
    assert out.protective_distance == pytest.approx(reference, abs=0.05)


def test_a_jump_of_the_separation_is_clipped_and_inf_resets_the_rate():
    monitor = SsmMonitor(CFG)
    monitor.step(0.0, 1.5, 0.0, 0.0)
    monitor.step(0.002, 0.6, 0.0, 0.0)  # another object is now the nearest
    assert 0.0 < monitor.closing_speed <= CFG.max_closing_speed
    monitor.step(0.004, math.inf, 0.0, 0.0)
    assert monitor.closing_speed == 0.0
    monitor.step(0.006, 0.6, 0.0, 0.0)  # someone appears: no rate from inf
    assert monitor.closing_speed == 0.0


def test_bad_inputs_and_time():
    monitor = SsmMonitor()
    assert monitor.step(0.0, math.inf, None, 0.0).state is SsmState.CLEAR  # nobody there
    out = monitor.step(0.01, math.nan, 0.0, 0.0)  # distance unknown: stop
    assert out.state is SsmState.PROTECTIVE_STOP and out.separation == 0.0
    monitor.step(0.01, 1.0, 0.0, 0.0)  # equal stamps: a zero step
    with pytest.raises(ValueError):
        monitor.step(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        monitor.step(math.nan, 1.0, 0.0, 0.0)


def test_disabled_monitor_is_always_clear():
    monitor = SsmMonitor(dataclasses.replace(CFG, enabled=False))
    out = monitor.step(0.0, 0.0, None, 1.0)
    assert out.state is SsmState.CLEAR and out.scale == 1.0


def test_status_codes_messages_and_levels():
    assert [int(s) for s in SsmState] == [0, 1, 2, 3]
    assert set(STATE_MESSAGE) == set(DIAGNOSTIC_LEVEL) == set(SsmState)
    assert DIAGNOSTIC_LEVEL[SsmState.PROTECTIVE_STOP] == 1  # WARN
    assert len(set(STATE_MESSAGE.values())) == 4
    out = SsmMonitor().step(0.0, 0.1, 0.0, 0.0)
    assert (out.code, out.level) == (2, 1) and 'protective stop' in out.message


segments = st.lists(st.tuples(
    st.floats(0.0, 0.1),  # dt, s
    st.one_of(st.floats(0.0, 2.0), st.just(math.inf), st.just(math.nan)),  # separation
    st.one_of(st.none(), st.floats(0.0, 2.0)),  # person speed
    st.floats(-0.5, 1.0),  # robot speed
    st.integers(1, 40),  # steps the segment lasts
), min_size=1, max_size=30)


def _expand(segments):
    for dt, d, v_h, v_r, n in segments:
        for _ in range(n):
            yield dt, d, v_h, v_r


@settings(max_examples=300, deadline=None)
@given(segments)
def test_invariants_over_any_sequence(segments):
    cfg = CFG
    monitor = SsmMonitor(cfg)
    t = 0.0
    prev = None
    clear_run_start = None  # start of the current run of d > S_p + H
    for dt, d, v_h, v_r in _expand(segments):
        t += dt
        out = monitor.step(t, d, v_h, v_r)
        s_p = out.protective_distance
        assert 0.0 <= out.scale <= 1.0
        assert out.scale <= out.target + 1e-12
        sep = 0.0 if math.isnan(d) else d
        if sep <= s_p:
            assert out.state is SsmState.PROTECTIVE_STOP
        if out.state is SsmState.PROTECTIVE_STOP:
            assert out.scale == 0.0
        if out.state is SsmState.CLEAR:
            assert out.scale == 1.0
        if sep > s_p + cfg.resume_hysteresis:
            clear_run_start = t if clear_run_start is None else clear_run_start
        else:
            clear_run_start = None
        if prev is not None:
            assert out.scale - prev.scale <= dt / cfg.resume_time + 1e-12
            if prev.state is SsmState.PROTECTIVE_STOP and out.state is not prev.state:
                # a stop is left only for RESUMING, from 0, after the full hold time
                assert out.state is SsmState.RESUMING and out.scale == 0.0
                assert clear_run_start is not None
                assert t - clear_run_start >= cfg.resume_hold_time - 1e-9
        prev = out


def test_the_closing_rate_follows_the_capture_times_not_the_arrivals():
    """A person closing at 1 m/s, seen at 30 Hz, the frames arriving in pairs (a backlog):
    over the capture times (S8) reads 1 m/s; over the cycles the pairs read as spikes."""
    from dia10_avoidance.core.config.safety import SsmConfig
    from dia10_avoidance.core.safety.ssm import SsmMonitor

    def run(use_capture: bool) -> list[float]:
        monitor = SsmMonitor(SsmConfig())
        rates = []
        for k in range(1000):  # 2 s at 500 Hz
            t = k * 0.002
            newest = int(t * 15.0) * 2 + 1  # frames arrive two at a time, every 1/15 s
            capture = newest / 30.0
            d = 3.0 - 1.0 * capture
            monitor.step(t, d, 0.0, 0.0, capture if use_capture else None)
            rates.append(monitor.closing_speed)
        return rates[500:]

    steady = run(True)
    assert max(steady) == pytest.approx(1.0, abs=0.1) and min(steady) > 0.8
    assert max(run(False)) > 1.3  # what arrival timing made of it
