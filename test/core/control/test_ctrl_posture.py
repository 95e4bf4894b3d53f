"""The posture objective (posture.py, P1-P4): null-space motion toward q0 and off the limits,
faded out near obstacles; in closed loop the arm comes back to q0 with the tool held."""

from __future__ import annotations

import numpy as np
import pytest

from dia10_avoidance.core.control.posture import PostureGains, PostureObjective
from dia10_avoidance.core.control.pseudo_inverse import weighted_pseudo_inverse

GAINS = PostureGains(k_q=0.5, k_l=2.0, margin=0.3, max_speed=0.3, fade_time=0.5)


def objective(robot, preferred=None):
    return PostureObjective(GAINS, robot.theta_lower, robot.theta_upper, np.ones(robot.n),
                            preferred)


def test_the_gradient_points_to_q0_and_off_the_limits(robot):
    lo, hi = robot.theta_lower, robot.theta_upper
    mid = 0.5 * (lo + hi)
    p = objective(robot, mid)
    theta = mid + 0.2
    np.testing.assert_allclose(p.gradient(theta), -0.5 * 0.2 * np.ones(robot.n))
    near_low = mid.copy()
    near_low[2] = lo[2] + 0.1  # 0.1 rad from the lower limit: (P2) pushes up by 2 x 0.2
    g = p.gradient(near_low)
    assert g[2] == pytest.approx(-0.5 * (near_low[2] - mid[2]) + 2.0 * 0.2)
    near_high = mid.copy()
    near_high[4] = hi[4] - 0.05
    assert p.gradient(near_high)[4] < 0.0


def test_the_motion_is_in_the_null_space_and_descends_the_potential(robot, profile):
    theta = np.array(profile.robot.start_configuration)
    q = robot.with_controlled(robot.neutral(), theta) if theta.shape != (robot.nq,) else theta
    theta_c = robot.controlled(q)
    state = robot.compute(q)
    jac = state.jacobian
    pinv = weighted_pseudo_inverse(jac, np.ones(robot.n), 1e-3, 0.0)
    p = objective(robot, theta_c - 3.0)
    p.fade = 1.0
    u = p.step(theta_c, pinv.null_motion, near=False, dt=0.002)
    assert np.abs(u).max() == pytest.approx(0.3)  # capped at v_P (P3)
    assert np.linalg.norm(jac @ u) < 1e-9  # the tool does not move
    assert float(p.gradient(theta_c) @ u) > 0.0  # dP/dt = -g . u < 0


def test_the_motion_descends_the_potential_for_any_joint_weights(robot, profile):
    """With the joint-limit weights W != I (eq. 10-13) J_w^# alone is an oblique projector,
    under which g . J_w^# g can be negative; J_w^# W^-1 g (P3) is a descent for every W."""
    theta = np.array(profile.robot.start_configuration)
    q = robot.with_controlled(robot.neutral(), theta) if theta.shape != (robot.nq,) else theta
    theta_c = robot.controlled(q)
    jac = robot.compute(q).jacobian
    rng = np.random.default_rng(7)
    for _ in range(200):
        weights = 1.0 + rng.exponential(10.0, robot.n)
        pinv = weighted_pseudo_inverse(jac, weights, 1e-3, 0.0)
        p = objective(robot, theta_c + rng.normal(0.0, 0.5, robot.n))
        p.fade = 1.0
        u = p.step(theta_c, pinv.null_motion, near=False, dt=0.002)
        assert np.linalg.norm(jac @ u) < 1e-8
        assert float(p.gradient(theta_c) @ u) >= -1e-12


def test_the_fade_leaves_and_returns_at_its_rate(robot):
    p = objective(robot, np.zeros(robot.n))
    identity = lambda g: g  # noqa: E731
    theta = np.full(robot.n, 0.1)
    fades = []
    for k in range(600):
        near = 100 <= k < 300
        p.step(theta, identity, near, 0.002)
        fades.append(p.fade)
    fades = np.array(fades)
    assert fades[0] == pytest.approx(0.004)  # fades in from 0 over T_f = 0.5 s
    assert fades[99] == pytest.approx(0.4)
    assert np.all(np.abs(np.diff(fades)) <= 0.004 + 1e-12)  # never a step
    assert fades[299] == 0.0 and fades[-1] == pytest.approx(1.0)
    assert not p.step(theta, identity, True, 0.0).any() or p.fade > 0.0


def test_closed_loop_a_displaced_posture_comes_back_with_the_tool_held(robot, profile):
    """The redundant joints displaced in the null space (as an evasion leaves them): with the
    posture on they come back toward q0 and the tool stays on the task; without, they stay."""
    from ctrl_sim import Sim, controller

    q0 = np.array(profile.robot.start_configuration)
    q0c = robot.controlled(robot.with_controlled(robot.neutral(), q0)) \
        if q0.shape != (robot.nq,) else robot.controlled(q0)

    def run(on: bool):
        ctrl = controller(robot, profile, **{'posture.enabled': on,
                                             'posture.configuration': tuple(q0c)})
        sim = Sim(ctrl)
        sim.run(0.2)
        # an evasion's legacy: 1.5 s of pure null-space motion away from q0
        state = robot.compute(robot.with_controlled(ctrl.q_template, sim.theta))
        pinv = weighted_pseudo_inverse(state.jacobian, np.ones(robot.n), 1e-3, 0.0)
        push = pinv.project(np.ones(robot.n))
        sim.theta = sim.theta + 0.4 * push / np.abs(push).max()
        moved = float(np.linalg.norm(sim.theta - q0c))
        outs = sim.run(6.0)
        e_p = max(np.linalg.norm(o.position_error) for o in outs[-500:])
        return moved, float(np.linalg.norm(sim.theta - q0c)), e_p

    moved, back, e_p = run(True)
    moved_off, stays, _ = run(False)
    assert moved > 0.35 and moved_off > 0.35
    assert back < 0.1 * moved  # come back (e-fold 2 s at k_q = 0.5 1/s)
    assert stays > 0.8 * moved_off  # nothing else brings it back
    assert e_p < 1e-3
