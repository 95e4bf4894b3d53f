"""Velocity, acceleration and position limits of the command."""

from __future__ import annotations

import numpy as np
import pytest

from dia10_avoidance.core.control.motion_limits import (
    MotionLimits,
    largest_step,
    limit_command,
    ramp_to_zero,
)

DT = 0.002


def limits(n=4, margin=0.02):
    return MotionLimits(lower=np.full(n, -1.0), upper=np.full(n, 1.0),
                        max_velocity=np.array([1.0, 2.0, 0.5, 1.5])[:n],
                        max_acceleration=np.full(n, 10.0), margin=margin)


def test_task_direction_is_kept_and_null_motion_gives_way_first():
    lim = limits()
    theta = np.zeros(4)
    u_task = np.array([2.0, 0.0, 0.25, 0.0])  # twice joint 0's limit
    u_null = np.array([0.0, 1.0, 0.0, 1.0])
    out = limit_command(u_task, u_null, u_task * 0.5, u_null, theta, DT,
                        MotionLimits(lim.lower, lim.upper, lim.max_velocity,
                                     np.full(4, 1e9), lim.margin))
    assert out.task_scale == pytest.approx(0.5)
    np.testing.assert_allclose(out.u[[0, 2]], 0.5 * u_task[[0, 2]])  # same direction
    assert out.null_scale == pytest.approx(1.0)
    # A null motion that would break the limits is scaled, the task is not.
    free = MotionLimits(lim.lower, lim.upper, lim.max_velocity, np.full(4, 1e9), lim.margin)
    out = limit_command(np.array([0.5, 0, 0, 0]), np.array([1.0, 0, 0, 0]), np.zeros(4),
                        np.zeros(4), theta, DT, free)
    assert out.task_scale == 1.0 and out.null_scale == pytest.approx(0.5)
    assert out.u[0] == pytest.approx(1.0)


def test_acceleration_is_limited_task_first_and_moves_along_the_change():
    lim = limits()
    prev_task = np.array([0.5, -0.5, 0.0, 0.0])
    target = np.array([-0.5, 0.5, 0.25, 0.0])
    out = limit_command(target, np.zeros(4), prev_task, np.zeros(4), np.zeros(4), DT, lim)
    delta = out.u - prev_task
    assert np.abs(delta).max() <= 10.0 * DT + 1e-12
    cross = np.cross(delta[:3], (target - prev_task)[:3])
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)  # parallel to the wanted change
    assert 0 < out.accel_scale < 1
    # The task takes the budget first; the null part gets what is left.
    small = np.array([0.005, 0.0, 0.0, 0.0])  # a change of a quarter of the budget
    out = limit_command(small, np.array([1.0, 1.0, 0, 0]), np.zeros(4), np.zeros(4),
                        np.zeros(4), DT, lim)
    np.testing.assert_allclose(out.task, small)
    np.testing.assert_allclose(out.null, 0.015 / 1.0 * np.array([1.0, 1.0, 0, 0]))
    np.testing.assert_allclose(out.u, out.task + out.null)


def test_position_guard_never_lets_a_joint_cross_its_soft_limit():
    """Random commands, starts near the limits, theta integrated exactly: never past."""
    rng = np.random.default_rng(0)
    lim = limits(margin=0.02)
    for _ in range(300):
        theta = rng.uniform(-0.98, 0.98, 4)
        prev_task = rng.uniform(-1, 1, 4) * lim.max_velocity * 0.1
        prev_null = np.zeros(4)
        for _ in range(100):
            u_task = rng.normal(scale=3.0, size=4)
            u_null = rng.normal(scale=3.0, size=4)
            out = limit_command(u_task, u_null, prev_task, prev_null, theta, DT, lim)
            assert np.all(np.abs(out.u) <= lim.max_velocity + 1e-12)
            assert np.abs(out.u - prev_task - prev_null).max() <= 10.0 * DT + 1e-9 or \
                out.clamped.any()
            theta = theta + out.u * DT
            assert np.all(theta <= 1.0 - 0.02 + 1e-12) and np.all(theta >= -1.0 + 0.02 - 1e-12)
            prev_task, prev_null = out.task, out.null


@pytest.mark.parametrize('compiled', [False, True], ids=['reference', 'compiled'])
def test_parts_left_opposite_at_a_bound_unwind_and_the_self_motion_follows(compiled):
    """Joint 0 at its soft lower limit, its stored parts large and opposite (task +0.4, null
    -0.4 rad/s: a null-space push into the bound that step 4 charged to the task part), and a
    stale self-motion on the other joints. The targets ask for a new self-motion on joints
    1-3 and nothing of joint 0. The null part must reach its target within a few budgets'
    worth of cycles, every joint's command changing by at most a_i dt a cycle. (With the
    budget left as a_i dt - |delta task_i| the task part used joint 0's budget every cycle,
    the null part's blend factor stayed at ~1e-9 and the stale self-motion went on.)"""
    from dia10_avoidance.core.control.motion_limits import limit_command_compiled

    limit = limit_command_compiled if compiled else limit_command
    lim = limits()
    theta = np.array([-1.0 + 0.02, 0.0, 0.0, 0.0])  # joint 0 at its soft lower limit
    prev_task = np.array([0.4, 0.0, 0.0, 0.0])
    prev_null = np.array([-0.4, 0.3, -0.3, 0.2])  # the stale self-motion
    u_task = np.zeros(4)
    u_null = np.array([0.0, -0.2, 0.1, 0.0])
    u_prev = prev_task + prev_null
    for k in range(200):
        out = limit(u_task, u_null, prev_task, prev_null, theta, DT, lim)
        assert np.abs(out.u - u_prev).max() <= 10.0 * DT + 1e-9, k
        assert out.u[0] >= 0.0  # never further into the bound
        np.testing.assert_allclose(out.task + out.null, out.u, atol=1e-12)
        theta = theta + out.u * DT
        prev_task, prev_null, u_prev = out.task, out.null, out.u
    np.testing.assert_allclose(out.null, u_null, atol=1e-9)
    np.testing.assert_allclose(out.task, u_task, atol=1e-9)


def test_braking_room_caps_speed_near_a_limit_and_stopping_is_always_allowed():
    lim = limits()
    lo, hi = lim.velocity_box(np.array([0.96, 0.97, -0.975, 0.0]), DT)
    assert hi[0] == pytest.approx(np.sqrt(2 * 10.0 * 0.02))
    assert hi[1] == pytest.approx(np.sqrt(2 * 10.0 * 0.01))
    assert lo[2] == pytest.approx(-np.sqrt(2 * 10.0 * 0.005))
    assert np.all(lo <= 0) and np.all(hi >= 0)
    lo, hi = lim.velocity_box(np.array([1.2, -1.2, 0.99, 0.0]), DT)  # beyond the soft limits
    assert hi[0] == 0 and lo[1] == 0 and hi[2] == 0 and lo[0] < 0 and hi[1] > 0


def test_largest_step_and_ramp_to_zero():
    lo, hi = -np.ones(2), np.ones(2)
    assert largest_step(np.zeros(2), np.array([4.0, -2.0]), lo, hi) == pytest.approx(0.25)
    assert largest_step(np.array([0.5, 0]), np.array([1.0, 0]), lo, hi) == pytest.approx(0.5)
    assert largest_step(np.zeros(2), np.zeros(2), lo, hi) == 1.0
    lim = limits()
    u = np.array([1.0, -2.0, 0.5, 0.0])
    steps = 0
    while np.any(u):
        nxt = ramp_to_zero(u, np.zeros(4), DT, lim)
        assert np.abs(nxt - u).max() <= 10.0 * DT + 1e-12
        assert np.all(np.abs(nxt) <= np.abs(u) + 1e-15)
        u, steps = nxt, steps + 1
    assert steps == pytest.approx(2.0 / (10.0 * DT), abs=1)
