"""The yielding offset (Y1): steady state f_r / k_y, bound, exponential return."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dia10_avoidance.core.control.yielding import YieldDrive, YieldingOffset


def test_a_constant_push_settles_at_f_r_over_k():
    y = YieldingOffset(return_rate=1.5, max_offset=1.0)
    f_r = np.array([0.0, 0.2, 0.1])
    for _ in range(5000):
        o, rate = y.step(f_r, 0.002)
    np.testing.assert_allclose(o, f_r / 1.5, rtol=1e-6)
    assert np.linalg.norm(rate) < 1e-6


def test_the_offset_never_exceeds_its_bound():
    y = YieldingOffset(return_rate=0.1, max_offset=0.05)
    for _ in range(2000):
        o, _ = y.step(np.array([0.35, 0.0, 0.0]), 0.002)
        assert np.linalg.norm(o) <= 0.05 + 1e-12


def test_without_push_the_offset_decays_at_the_return_rate():
    y = YieldingOffset(return_rate=2.0, max_offset=1.0)
    y.offset = np.array([0.2, 0.0, 0.0])
    steps = 500  # 1 s
    for _ in range(steps):
        o, rate = y.step(None, 0.002)
    assert o[0] == pytest.approx(0.2 * math.exp(-2.0), rel=0.01)
    assert rate[0] < 0


def test_rate_is_the_finite_difference_and_bad_input_does_not_move_it():
    y = YieldingOffset(return_rate=1.0, max_offset=1.0)
    o1, _ = y.step(np.array([0.1, 0, 0]), 0.01)
    o2, rate = y.step(np.array([0.1, 0, 0]), 0.01)
    np.testing.assert_allclose(rate, (o2 - o1) / 0.01)
    o3, _ = y.step(np.array([np.nan, 0, 0]), 0.01)
    assert np.all(np.isfinite(o3)) and o3[0] < o2[0]
    with pytest.raises(ValueError):
        YieldingOffset(0.0, 1.0)


# (Y3): the links' drive of the offset ------------------------------------------------------

def _link_rows(robot, profile, point, sphere_link='arm_left_link_4_u'):
    from ctrl_sim import controller

    ctrl = controller(robot, profile)
    q = ctrl.q_template
    frame = ctrl.points.evaluate(q)
    spheres = np.array([i for i, n in enumerate(ctrl.points.layout.links) if n == sphere_link])
    diff = frame.centres[spheres] - point
    dist = np.linalg.norm(diff, axis=1)
    k = int(dist.argmin())
    normal = diff[k] / dist[k]
    grads = frame.distance_gradients(spheres[k:k + 1], normal[None])
    eta = np.array([dist[k] - ctrl.points.radii[spheres[k]]])
    theta = robot.controlled(q)
    return ctrl, q, frame, spheres[k], grads, eta, theta


def test_link_yield_backs_the_link_away_at_the_profile_speed_holding_the_orientation(
        robot, profile):
    """(Y3) with one active pair: grad eta . u_L = eq. (19)'s speed (to the damping), the
    tool does not rotate, and a finite step of theta along u_L opens the sphere's gap at
    that rate (the gradient's meaning, checked against the kinematics)."""
    from dia10_avoidance.core.control.yielding import link_yield_velocity

    point = np.array([0.733, 0.40, 1.10])
    ctrl, q, frame, sphere, grads, eta, theta = _link_rows(robot, profile, point)
    w = ctrl.weights(theta)
    v_l, u = link_yield_velocity(frame.jacobian, grads, eta, w, YieldDrive(0.35, 0.6, 9.0, 1e-4))
    want = 0.35 / (1.0 + math.exp((2.0 * eta[0] / 0.6 - 1.0) * 9.0))
    assert grads[0] @ u == pytest.approx(want, rel=1e-3)
    np.testing.assert_allclose(frame.jacobian[3:] @ u, 0.0, atol=1e-6)
    np.testing.assert_allclose(v_l, frame.jacobian[:3] @ u)
    assert np.linalg.norm(v_l) > 0.05  # the task must give way: the tool moves too
    h = 1e-6
    q2 = robot.with_controlled(q, theta + h * u)
    c2 = ctrl.points.evaluate(q2).centres[sphere]
    gap_rate = (np.linalg.norm(c2 - point) - np.linalg.norm(frame.centres[sphere] - point)) / h
    assert gap_rate == pytest.approx(want, rel=1e-3)


def test_link_yield_without_active_pairs_is_zero_and_far_pairs_push_nothing(robot, profile):
    from dia10_avoidance.core.control.yielding import link_yield_velocity

    ctrl, _, frame, _, grads, _, theta = _link_rows(robot, profile,
                                                    np.array([0.733, 0.40, 1.10]))
    w = ctrl.weights(theta)
    drive = YieldDrive(0.35, 0.6, 9.0, 0.05)
    v_l, u = link_yield_velocity(frame.jacobian, grads[:0], np.zeros(0), w, drive)
    assert not v_l.any() and not u.any() and u.shape == (robot.n,)
    v_l, u = link_yield_velocity(frame.jacobian, grads, np.array([0.6]), w, drive)
    assert np.linalg.norm(u) < 1e-3  # eq. (19) at rho: 4e-5 m/s


def test_with_link_yield_a_pinned_forearm_gives_way_and_the_tool_returns(robot, profile):
    """A blob that closes on the forearm (link 4) from the robot's right and stays there:
    yielding to the tool alone, the forearm moves only in the null space of the tool's task
    and the blob comes within 15 cm of it; with the links driving the offset (Y3) the forearm
    keeps 15 cm, the tool gave way for it, and after the blob has left the tool is back
    within 5 mm in 2 s."""
    from ctrl_sim import Sim, controller

    target = np.array([0.733, 0.52, 1.147])  # s06's reach: 3 cm inside the forearm
    start = target + np.array([0.0, -0.6, 0.0])
    offsets = np.random.default_rng(3).normal(scale=0.02, size=(200, 3))

    def cloud(t):
        s = min(max((t - 0.2) / 1.2, 0.0), 1.0)
        if t >= 3.0:  # leaves, 2 m away within 0.6 s
            return target + min(1.0, (t - 3.0) / 0.6) * np.array([0.0, -2.0, 0.0]) + offsets
        return start + s * (target - start) + offsets

    def run(**changes):
        ctrl = controller(robot, profile, **{'ee_yield.enabled': True,
                                             'ee_yield.max_offset': 0.3, **changes})
        outs = Sim(ctrl, cloud=cloud).run(6.0)
        clearance = np.array([o.links.clearance.min() if o.links else np.inf for o in outs])
        e_p = np.array([np.linalg.norm(o.position_error) for o in outs])
        offset = np.array([np.linalg.norm(o.yield_offset) for o in outs])
        return clearance, e_p, offset

    plain_clear, _, plain_offset = run()
    clear, e_p, offset = run(**{'ee_yield.links': True})
    held = slice(round(2.0 / 0.002), round(3.0 / 0.002))  # blob at rest on the forearm
    assert plain_clear[held].min() < 0.15  # yielding to the tool alone: 5.5 cm are left
    assert clear[held].min() > 0.15  # with (Y3) the forearm keeps 15 cm from it
    # the task gave way for it: 0.234 m against 0.094 m, by both paths
    assert offset[held].min() > plain_offset[held].max() + 0.075
    assert e_p[round(5.6 / 0.002):].max() < 5e-3  # back within 2 s of leaving (3.6 s)
