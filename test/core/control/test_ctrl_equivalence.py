"""The compiled controller against its numpy reference in closed loop, with every layer that
has a kernel or a branch of its own: the yielding reference (Y1-Y2), the links' drive of it
(Y3), the escape law (E1-E8) and speed and separation monitoring with both kinds of stop.

Both controllers see the same joint states (the compiled one's trajectory) and the same
clouds, so rounding is not amplified by the arm's own motion and any difference is the
controller's. They must give the same command to 1e-9 rad/s (a law computed two ways differs
by ~1e-13; a branch taken differently, as the acceleration blend of motion_limits.py once
did at a used-up budget, gives 1e-2) and the same statuses, offsets, escape and monitor
decisions."""

from __future__ import annotations

from ctrl_sim import DT, controller
import numpy as np
import pytest

from dia10_avoidance.core.control import compiled
from dia10_avoidance.core.control.status import ControllerStatus

pytestmark = pytest.mark.skipif(not compiled.AVAILABLE, reason='numba is not installed')

U_TOL = 1e-9  # rad/s


def blob(centre, n=400, radius=0.06, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d *= (radius * rng.random(n) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
    return np.asarray(centre, dtype=float) + d


def lockstep(robot, profile, cloud, duration, **changes):
    """Step a compiled and a reference controller side by side; return their outputs."""
    fast = controller(robot, profile, **changes)
    slow = controller(robot, profile, reference=True, **changes)
    theta = robot.controlled(fast.q_template)
    obs_fast = obs_slow = None
    next_frame = 0.0
    pairs = []
    for k in range(round(duration / DT)):
        t = k * DT
        if t >= next_frame - 1e-12:
            points = cloud(t)
            obs_fast, obs_slow = fast.observe(points, t), slow.observe(points, t)
            next_frame += 1.0 / 30.0
        a, b = fast.step(theta, obs_fast, t), slow.step(theta, obs_slow, t)
        pairs.append((a, b))
        theta = theta + a.u * DT
    return pairs


def assert_same_outputs(pairs):
    worst = 0.0
    for k, (a, b) in enumerate(pairs):
        assert a.status == b.status, (k, a.status, b.status)
        diff = float(np.abs(a.u - b.u).max())
        assert diff <= U_TOL, (k, diff)
        worst = max(worst, diff)
        for name in ('yield_offset', 'v_c'):
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if x is not None:
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-9, err_msg=f'{name} at {k}')
        assert (a.escape is None) == (b.escape is None)
        if a.escape is not None:
            np.testing.assert_allclose(a.escape.velocity, b.escape.velocity, atol=1e-9)
            assert a.escape.rotation == pytest.approx(b.escape.rotation, abs=1e-9)
        assert (a.ssm is None) == (b.ssm is None)
        if a.ssm is not None:
            assert a.ssm.state == b.ssm.state
            assert a.ssm.scale == pytest.approx(b.ssm.scale, abs=1e-9)
            assert a.ssm.separation == pytest.approx(b.ssm.separation, abs=1e-9)
    return worst


FOREARM = np.array([0.733, 0.52, 1.147])  # s06's reach: 3 cm inside the forearm
_SCATTER = np.random.default_rng(3).normal(scale=0.02, size=(200, 3))


def forearm_blob(t):
    """A blob that closes on the forearm from the robot's right, rests there, then leaves."""
    start = FOREARM + np.array([0.0, -0.6, 0.0])
    if t >= 3.0:
        return FOREARM + min(1.0, (t - 3.0) / 0.6) * np.array([0.0, -2.0, 0.0]) + _SCATTER
    s = min(max((t - 0.2) / 1.2, 0.0), 1.0)
    return start + s * (FOREARM - start) + _SCATTER


@pytest.mark.parametrize('links', [False, True], ids=['yield', 'yield+links'])
def test_yielding_closed_loop_is_the_same_by_both_paths(robot, profile, links):
    """The scene of the Y3 test: the blob presses on the forearm, a joint sits at its limit
    with its acceleration budget used up by the task (where the two paths parted before the
    blend was made continuous)."""
    pairs = lockstep(robot, profile, forearm_blob, 4.0, **{
        'ee_yield.enabled': True, 'ee_yield.max_offset': 0.3, 'ee_yield.links': links})
    assert_same_outputs(pairs)
    # it did yield (eq. 22 alone gives way by 5 mm at most)
    assert max(np.linalg.norm(a.yield_offset) for a, _ in pairs) > 0.05
    if not links:  # the paper's law runs a joint into its limit
        assert any(a.limited.at_limit for a, _ in pairs)


def test_escape_closed_loop_is_the_same_by_both_paths(robot, profile):
    """A hand coming head-on at the tool at 1.2 m/s, the escape law turning f_r."""
    tool0 = controller(robot, profile).points.evaluate(
        controller(robot, profile).q_template).tool_position
    v = np.array([0.0, 1.2, 0.0])
    start = tool0 - np.array([0.0, 1.0, 0.0])
    pairs = lockstep(robot, profile, lambda t: blob(start + v * min(t, 0.65), seed=int(t * 30)),
                     1.2, **{'escape.enabled': True, 'ee_yield.enabled': True})
    assert_same_outputs(pairs)
    assert any(a.escape is not None and a.escape.rotation > 0.0 for a, _ in pairs)


@pytest.mark.parametrize('evade', [True, False], ids=['evading', 'protective-stop'])
def test_ssm_closed_loop_is_the_same_by_both_paths(robot, profile, evade):
    """A hand 0.16 m from the tool for 1.2 s, then gone: stop (evading or not), hold,
    resume."""
    ctrl0 = controller(robot, profile)
    tool0 = ctrl0.points.evaluate(ctrl0.q_template).tool_position
    hand = tool0 + np.array([0.0, -0.16, 0.0])

    def cloud(t):
        return blob(hand, seed=int(t * 30)) if 0.2 <= t < 1.4 else np.zeros((0, 3))

    pairs = lockstep(robot, profile, cloud, 2.6,
                     **{'ssm.enabled': True, 'ssm.evade_in_stop': evade})
    assert_same_outputs(pairs)
    statuses = {a.status for a, _ in pairs}
    stop = ControllerStatus.EVADING if evade else ControllerStatus.PROTECTIVE_STOP
    assert stop in statuses
