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
    near_low[2] = lo[2] + 0.1  # 0.1 rad from the lower limit: (P2) pushes up by 2 x 0.2 x 3
    g = p.gradient(near_low)
    assert g[2] == pytest.approx(-0.5 * (near_low[2] - mid[2]) + 2.0 * 0.2 * 3.0)
    near_high = mid.copy()
    near_high[4] = hi[4] - 0.05
    assert p.gradient(near_high)[4] < 0.0


def test_the_gradient_is_minus_the_derivative_of_the_potential(robot):
    """g = -dP/dtheta by central differences, inside and outside the barrier's band."""
    lo, hi = robot.theta_lower, robot.theta_upper
    rng = np.random.default_rng(4)
    p = objective(robot, 0.5 * (lo + hi) + rng.normal(0.0, 0.3, robot.n))
    for _ in range(20):
        theta = rng.uniform(lo + 0.01, hi - 0.01)
        theta[:3] = lo[:3] + rng.uniform(0.02, 0.4, 3)  # some joints near their limits
        h = 1e-6
        numeric = np.array([(p.potential(theta + h * e) - p.potential(theta - h * e)) / (2 * h)
                            for e in np.eye(robot.n)])
        np.testing.assert_allclose(p.gradient(theta), -numeric, rtol=1e-5, atol=1e-6)


def test_the_barrier_outweighs_the_pull_toward_q0_before_the_limit(robot):
    """A pull of (P1) toward a limit as strong as that of a joint 2 rad from q0 (the other
    joints' pulls reach a joint through the null space like this): (P1 + P2) balance more
    than 0.1 rad from the limit with the shipped gains (k_q 0.5, k_l 5, m_0 0.3)."""
    from dia10_avoidance.core.config.controller import PostureConfig

    cfg = PostureConfig()
    gains = PostureGains(cfg.gain, cfg.limit_gain, cfg.limit_margin, cfg.max_speed,
                         cfg.fade_time)
    lo, hi = robot.theta_lower, robot.theta_upper
    p = PostureObjective(gains, lo, hi, np.ones(robot.n), lo - 2.0)
    ms = np.linspace(0.005, 0.3, 600)
    g = np.array([p.gradient(lo + np.full(robot.n, m))[0] for m in ms])
    balance = ms[np.argmax(g < 0.0)]  # below it the barrier wins (pushes up, g > 0)
    assert 0.1 < balance < 0.3, balance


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


def test_the_direction_rule_frees_a_joint_moving_off_its_limit():
    """(P5): W'_ii = 1 where g moves joint i away from its nearer limit, W_ii elsewhere."""
    from dia10_avoidance.core.control.posture import direction_weights

    lower, upper = np.full(3, -1.0), np.full(3, 1.0)
    theta = np.array([0.95, -0.95, 0.9])  # near the upper, the lower, the upper limit
    weights = np.array([50.0, 50.0, 20.0])
    g = np.array([-1.0, -1.0, 0.5])  # off the upper; toward the lower; toward the upper
    np.testing.assert_array_equal(direction_weights(weights, g, theta, lower, upper),
                                  [1.0, 50.0, 20.0])


def test_a_joint_the_posture_would_push_into_a_limit_is_held(robot, profile):
    """(P6): where the null-space projection of g moves a joint toward a limit with less
    than HOLD_ROOM of room, that joint is held still and u_P is the projection with it
    out: the tool still does not move and the potential still descends."""
    from dia10_avoidance.core.control.posture import HOLD_ROOM, posture_projection
    from dia10_avoidance.core.control.pseudo_inverse import Damping

    theta = np.array(profile.robot.start_configuration)
    q = robot.with_controlled(robot.neutral(), theta) if theta.shape != (robot.nq,) else theta
    theta_c = robot.controlled(q)
    jac = robot.compute(q).jacobian
    weights = np.ones(robot.n)
    pinv = weighted_pseudo_inverse(jac, weights, 1e-3, 0.0)
    rng = np.random.default_rng(2)
    blocked = np.zeros(robot.n, dtype=bool)
    held_once = False
    for _ in range(50):
        g = rng.normal(0.0, 1.0, robot.n)
        free = pinv.null_motion(g)
        k = int(np.argmax(np.abs(free)))
        up, down = np.full(robot.n, 1.0), np.full(robot.n, 1.0)
        (up if free[k] > 0 else down)[k] = 0.5 * HOLD_ROOM  # that limit is near
        project = posture_projection(jac, pinv, blocked, theta_c, robot.theta_lower,
                                     robot.theta_upper, (up, down), Damping(1e-3, 0.0))
        u = project(g)
        assert u[k] == 0.0
        assert np.linalg.norm(jac @ u) < 1e-8
        assert float(g @ u) >= -1e-12
        held_once |= bool(np.abs(u).max() > 1e-6)
    assert held_once  # and the others still move
