"""The deterministic scenario runner (sim/runner.py): identical results run to run, the
pipeline timing (30 Hz frames, latency), the true clearance, avoidance on and off, and the
result figures of summarise() on series with known answers."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import capsules
from dia10_avoidance.sim.clearance import min_clearance
from dia10_avoidance.sim.metrics import summarise
from dia10_avoidance.sim.runner import ScenarioRunner, run_scenario
from dia10_avoidance.sim.scenario import load_scenario, scenario_from_dict
from dia10_avoidance.sim.series import Series

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'scenarios' / 'test_reach_short.yaml'


@pytest.fixture(scope='module')
def short():
    return load_scenario(SHORT).variant(duration=1.2)


@pytest.fixture(scope='module')
def runs(short):
    """The short scenario twice with avoidance and once without."""
    return run_scenario(short), run_scenario(short), run_scenario(short.variant(avoidance=False))


def _without_timing(summary):
    return {k: v for k, v in summary.items() if k != 'performance'}


def test_same_scenario_twice_gives_identical_results(runs):
    a, b, _ = runs
    assert _without_timing(a.summary) == _without_timing(b.summary)
    for f in dataclasses.fields(Series):
        np.testing.assert_array_equal(getattr(a.series, f.name), getattr(b.series, f.name),
                                      err_msg=f.name)


def test_another_seed_gives_other_noise(short):
    a = ScenarioRunner(short.variant(duration=0.1))
    b = ScenarioRunner(short.variant(duration=0.1, seed=8))
    q = a.q.copy()
    pa, pb = a.capture(0, 0.05, q)[0], b.capture(0, 0.05, q)[0]
    assert pa.shape != pb.shape or not np.array_equal(pa, pb)


def test_frames_at_30_hz_and_obstacles_one_period_late(runs, short):
    with_av, _, _ = runs
    assert with_av.summary['pipeline']['cameras']['kinect']['frames'] == 37  # 0 .. 1.2 s
    s = with_av.series
    stale = s.status == ControllerStatus.OBSTACLE_STALE
    # frame 0 (t = 0) reaches the controller at one camera period, 1/30 s: 17 stale cycles
    assert np.flatnonzero(~stale)[0] == 17 and not stale[17:].any()
    late = run_scenario(short.variant(duration=0.2, pipeline={'latency': 0.1}))
    first = np.flatnonzero(late.series.status != ControllerStatus.OBSTACLE_STALE)[0]
    assert first == 50
    # obstacle sets are timed by their capture: capture to the first command that uses
    # each is the latency (up to one 2 ms cycle more)
    age = with_av.summary['pipeline']['capture_to_command_ms']
    assert 1e3 / 30 <= age['p50'] <= 1e3 / 30 + 2.0 and age['p99'] <= 1e3 / 30 + 2.0
    assert 100.0 <= late.summary['pipeline']['capture_to_command_ms']['p50'] <= 102.0


def test_clearance_is_the_true_capsule_distance(runs, short, robot):
    s = runs[0].series
    q = robot.neutral()
    q[robot.joint_index(short.profile.robot.joints)] = short.profile.robot.start_configuration
    for k in (0, 150, 300, 450, len(s) - 1):
        q[robot.ctrl_q] = s.theta[k]
        caps = capsules(robot.shapes, robot.compute(q, jacobians=False))
        ref = min_clearance(caps, short.people.capsules(s.t[k]))
        assert s.clearance[k] == pytest.approx(ref.distance, abs=1e-9)


def test_avoidance_gives_way_and_without_it_the_arm_holds(runs):
    with_av, _, without = runs
    sw, so = with_av.summary, without.summary
    # the reaching hand is seen: the end-effector repulsion pushes the tool by up to
    # f_r / K_p = v_max / K_p = 0.35 / 70 = 5 mm (eq. 22), and the status says so
    assert 2e-3 < sw['position_error']['max'] <= 0.35 / 70 + 2e-4
    assert sw['status_fraction']['AVOIDING'] > 0.5
    assert so['position_error']['max'] < 1e-6 and 'AVOIDING' not in so['status_fraction']
    assert sw['avoidance'] == {'links': True, 'end_effector': True}
    assert so['avoidance'] == {'links': False, 'end_effector': False}
    # the same people both times: the hand reaches the tool (contact) in both runs
    assert so['collisions']['any'] and so['min_clearance']['robot_part'].startswith('arm_left')
    for r in (sw, so):
        assert r['joint_limit_margin']['min_rad'] > 0.0
        assert 0.0 <= r['peak_joint_speed']['max_fraction_of_limit'] <= 1.0


def test_nobody_in_the_cell(short):
    r = run_scenario(short.variant(people=[], duration=0.3)).summary
    assert r['min_clearance']['distance_m'] is None and not r['collisions']['any']
    assert r['recovery']['leave_time_s'] is None
    assert r['task']['finished'] and r['task']['finish_time_s'] == 0.0


# summarise() on synthetic series ---------------------------------------------------------

def _synthetic(robot, steps=1001, dt=0.01):
    s = Series.empty(steps, robot.n)
    s.t[:] = np.arange(steps) * dt
    mid = 0.5 * (robot.theta_lower + robot.theta_upper)
    s.theta[:] = mid
    s.velocity[:] = 0.0
    s.u[:] = 0.0
    s.p[:] = s.p_d[:] = [0.816, 0.656, 1.337]
    s.e_p[:] = 0.0
    s.e_o[:] = 0.0
    s.status[:] = ControllerStatus.NORMAL
    s.robot_capsule[:] = 0
    s.person_capsule[:] = 0
    # a person comes within 0.6 m from t = 2 s to t = 6 s, touching from 3.0 to 3.5 s
    s.clearance[:] = 1.0
    s.clearance[(s.t >= 2.0) & (s.t <= 6.0)] = 0.3
    s.clearance[(s.t >= 3.0) & (s.t < 3.5)] = -0.02
    # the tool is pushed 20 mm away and comes back under 5 mm at t = 7.5 s
    s.e_p[(s.t >= 3.0) & (s.t < 7.5), 0] = 0.02
    s.velocity[500, 3] = -1.5
    s.theta[800, 2] = robot.theta_upper[2] - 0.05
    return s


def test_summary_figures_on_a_known_series(robot):
    scen = scenario_from_dict({'people': [{'path': [[1.2, 0.1]]}], 'duration': 10.0})
    s = _synthetic(robot)
    out = summarise(s, scen, robot, (np.array([0.816, 0.656, 1.337]), np.eye(3)))
    assert out['min_clearance']['distance_m'] == pytest.approx(-0.02)
    assert out['min_clearance']['time_s'] == pytest.approx(3.0)
    assert out['min_clearance']['person_part'] == 'person0/head'
    c = out['collisions']
    assert c['any'] and c['steps'] == 50 and c['duration_s'] == pytest.approx(0.5)
    assert c['first_time_s'] == pytest.approx(3.0) and c['deepest_m'] == pytest.approx(0.02)
    assert out['position_error']['max'] == pytest.approx(0.02)
    assert out['position_error']['rms'] == pytest.approx(0.02 * np.sqrt(450 / 1001))
    assert out['position_error']['final'] == 0.0
    rec = out['recovery']
    assert rec['leave_time_s'] == pytest.approx(6.0)
    assert rec['back_time_s'] == pytest.approx(7.5)
    assert rec['time_to_recover_s'] == pytest.approx(1.5)
    assert rec['max_position_error_while_near_m'] == pytest.approx(0.02)
    j = out['joint_limit_margin']
    assert j['joint'] == robot.controlled_joints[2] and j['min_rad'] == pytest.approx(0.05)
    assert out['peak_joint_speed']['per_joint_rad_s'][robot.controlled_joints[3]] == 1.5
    assert out['task']['finish_time_s'] == pytest.approx(7.5)
    assert out['status_fraction'] == {'NORMAL': 1.0}


def test_not_back_on_the_task_is_reported_as_none(robot):
    scen = scenario_from_dict({'people': [{'path': [[1.2, 0.1]]}], 'duration': 10.0})
    s = _synthetic(robot)
    s.e_p[-1, 0] = 0.01  # still 10 mm off at the end
    out = summarise(s, scen, robot, (np.array([0.816, 0.656, 1.337]), np.eye(3)))
    assert out['recovery']['back_time_s'] is None and not out['task']['finished']


def test_contact_is_split_by_whether_the_arm_moves():
    from dia10_avoidance.sim.run_records import AT_REST, contact_split
    from dia10_avoidance.sim.series import Series

    s = Series.empty(6, 8)
    s.clearance[:] = [0.1, -0.01, -0.02, -0.01, 0.05, -0.03]
    s.velocity[:] = 0.0
    s.velocity[1:3, 2] = 10 * AT_REST  # moving while in contact for two steps
    split = contact_split(s, 0.002)
    assert split == {'contact_moving_s': pytest.approx(0.004),
                     'contact_at_rest_s': pytest.approx(0.004)}


def test_the_stop_figures_tell_braking_from_after_it():
    from dia10_avoidance.sim.run_records import StopWatch

    watch = StopWatch()
    for k, speed in enumerate([0.09, 0.05, 0.0, 0.0, 0.004]):
        # braking for 0.3 s, then at rest; toward people seen in time at most 0.002 m/s
        watch.note(speed, 0.1 * k, min(speed, 0.002))
    out = watch.summary(0.1, 0.3)
    assert out['duration_s'] == pytest.approx(0.5)
    assert out['max_approach_speed_m_s'] == 0.09
    assert out['max_approach_speed_after_stop_time_m_s'] == 0.004
    assert out['max_approach_speed_seen_in_time_m_s'] == 0.002


def test_the_overrun_measures_a_finish_after_the_duration():
    """A goal 0.2 m away cannot be reached in 0.3 s: without an overrun the run ends at the
    duration unfinished; with one it goes on until the tool has settled at the goal for
    finish_hold and reports the finish and how far it ran past the duration. Someone still
    near the robot at the duration ends the run there, overrun or not."""
    base = load_scenario(SHORT)
    doc = dict(base.document)
    far = {'mode': 'regulation', 'position': [0.816, 0.456, 1.337],
           'orientation': [0.0, 0.0, 0.0, 1.0]}
    empty = scenario_from_dict({**doc, 'people': [], 'task': far, 'duration': 0.3},
                               base.source)
    cut = run_scenario(empty).summary
    assert not cut['task']['finished'] and cut['overrun_s'] == 0.0
    hold = {'finish_overrun': 10.0, 'finish_hold': 0.2}
    over = run_scenario(empty.variant(metrics=hold)).summary
    assert over['task']['finished'], over['task']
    finish = over['task']['finish_time_s']
    assert finish > 0.3
    assert over['overrun_s'] == pytest.approx(finish + 0.2 - 0.3, abs=0.01)
    assert over['performance']['control_steps'] < (0.3 + 10.0) / 0.002
    near = scenario_from_dict({**doc, 'task': far, 'duration': 0.3, 'metrics': hold},
                              base.source)
    stays = run_scenario(near).summary  # the operator stands by the arm for 30 s
    assert stays['overrun_s'] == 0.0 and not stays['task']['finished']


def test_each_person_is_first_seen_at_the_clearance_of_their_first_frame():
    """The runner keeps, per person, the true clearance when a camera first saw any part of
    them; the stop figures toward people "seen in time" count only those first seen beyond
    the monitor's slowing distance (S_p for an unknown person and the arm at rest, plus
    the margin: 1.02 + 0.3 m with the shipped figures)."""
    base = load_scenario(SHORT)
    sc = scenario_from_dict({**base.document, 'duration': 0.3}, str(SHORT))
    runner = ScenarioRunner(sc)
    assert runner.slowing_distance == pytest.approx(1.32, abs=1e-9)
    runner.run()
    first = next(f for f in runner.visibility if (f[2] > 0.0).any())
    np.testing.assert_allclose(runner._first_seen, [first[3].min()])
    # the operator stands by the arm from the start: first seen well inside 1.32 m
    assert runner._first_seen[0] < 1.32
    seen = runner._seen_in_time()
    assert seen.shape == (len(runner.people.labels),) and not seen.any()
    runner._first_seen[:] = 1.5
    assert runner._seen_in_time().all()
