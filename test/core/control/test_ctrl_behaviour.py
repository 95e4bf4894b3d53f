"""Behaviour of the composed controller around obstacles and with missing or stale inputs
(closed loop with theta_dot = u at 500 Hz, obstacle clouds at 30 Hz)."""

from __future__ import annotations

from ctrl_sim import DT, Sim, controller
import numpy as np
import pytest

from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.status import ControllerStatus, StatusFlags
from dia10_avoidance.core.model.kinematics import rotation_error

P0 = np.array([0.816, 0.656, 1.337])


def sphere_index(ctrl, link, k=0):
    return [i for i, n in enumerate(ctrl.points.layout.links) if n == link][k]


def approaching_blob(start, end, t0, t1, count=300, spread=0.03, seed=0):
    """A blob of points moving in a straight line from ``start`` (t <= t0) to ``end`` (t1)."""
    offsets = np.random.default_rng(seed).normal(scale=spread, size=(count, 3))
    start, end = np.asarray(start), np.asarray(end)

    def cloud(t):
        s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        return start + s * (end - start) + offsets

    return cloud


def elbow_scenario(robot, profile, **changes):
    ctrl = controller(robot, profile, **changes)
    frame = ctrl.points.evaluate(ctrl.q_template)
    elbow = frame.centres[sphere_index(ctrl, 'arm_left_link_4_u', 1)]
    # From 0.6 m below-behind the elbow to 0.12 m from its centre, in 1 s; the tool is
    # farther than rho from the blob all along, so only the links react.
    direction = np.array([-0.3, 0.2, -0.5])
    direction /= np.linalg.norm(direction)
    cloud = approaching_blob(elbow + 0.7 * direction, elbow + 0.16 * direction, 0.3, 1.3)
    return ctrl, Sim(ctrl, cloud=cloud), elbow


def test_an_obstacle_moved_toward_a_link_makes_the_arm_reconfigure_holding_the_tool(
        robot, profile):
    ctrl, sim, _ = elbow_scenario(robot, profile)
    theta0 = sim.theta.copy()
    outs = sim.run(2.5)
    clearance = np.array([o.links.clearance.min() if o.links else np.inf for o in outs])
    e_p = np.array([np.linalg.norm(o.position_error) for o in outs])
    e_o = np.array([np.linalg.norm(o.orientation_error) for o in outs])
    assert any(o.status == ControllerStatus.AVOIDING for o in outs)
    assert np.linalg.norm(sim.theta - theta0) > 0.2  # self-motion: the arm reconfigured
    assert e_p.max() < 2e-4 and e_o.max() < 5e-4  # while the tool held its pose
    # The blob stays about 0.48 m from the tool: eq. 19 gives it under 5 mm/s there, less
    # than 0.1 mm of tool offset (f_r / K_p).
    assert all(o.ee is None or np.linalg.norm(o.ee.f_r) < 5e-3 for o in outs)
    # Compare with no avoidance: the same obstacle gets much closer.
    _, still, _ = elbow_scenario(robot, profile, link_avoidance=False, ee_avoidance=False)
    still_outs = still.run(2.5)
    np.testing.assert_allclose(still.theta, theta0, atol=1e-9)  # nothing moves
    assert all(o.links is None for o in still_outs)
    ref = ObstacleSet.build(still.cloud(2.5), 0.0)
    frame = ctrl.points.evaluate(robot.with_controlled(ctrl.q_template, still.theta))
    dist, _ = ref.nearest(frame.centres, 1.0)
    unavoided = (dist[:, 0] - ctrl.points.radii).min()
    assert clearance[-1] > unavoided + 0.05


def tool_scenario(robot, profile, t_leave=2.0, **changes):
    ctrl = controller(robot, profile, **changes)
    direction = np.array([0.0, 0.6, 0.8])  # from above-left, toward the tool
    near = P0 + 0.12 * direction
    far = P0 + 1.0 * direction
    a = approaching_blob(far, near, 0.2, 1.0, count=200, spread=0.02)
    b = approaching_blob(near, far, t_leave, t_leave + 0.8, count=200, spread=0.02)
    return ctrl, Sim(ctrl, cloud=lambda t: a(t) if t < t_leave else b(t)), direction


def test_an_obstacle_moved_toward_the_tool_pushes_it_away_and_it_returns(robot, profile):
    _, sim, direction = tool_scenario(robot, profile)
    outs = sim.run(3.5)
    pos = np.array([o.frame.tool_position for o in outs])
    push = (P0 - pos) @ direction  # displacement away from the obstacle, m
    # Eq. 22: the tool settles where K_p e_p balances f_r, about v_mag / K_p = 5 mm.
    k_near = round(1.8 / DT)
    f_r = np.linalg.norm(outs[k_near].ee.f_r)
    assert f_r > 0.3
    assert push[k_near] == pytest.approx(f_r / profile['controller'].kp, rel=0.1)
    assert push[k_near] > 4e-3
    assert np.linalg.norm(pos[-1] - P0) < 1e-4  # back once the obstacle left
    assert outs[-1].status == ControllerStatus.NORMAL
    # With end-effector avoidance off the tool stays put.
    _, still, _ = tool_scenario(robot, profile, ee_avoidance=False)
    still_outs = still.run(3.5)
    still_pos = np.array([o.frame.tool_position for o in still_outs])
    assert np.abs(still_pos - P0).max() < 1e-4


def test_without_avoidance_the_obstacles_change_nothing(robot, profile):
    free = controller(robot, profile)
    off = controller(robot, profile, link_avoidance=False, ee_avoidance=False)
    cloud = approaching_blob(P0 + np.array([0, 0.5, 0.3]), P0 + np.array([0, 0.05, 0.05]),
                             0.0, 0.5)
    a, b = Sim(free), Sim(off, cloud=cloud)
    a.run(1.0)
    b.run(1.0)
    np.testing.assert_allclose(b.theta, a.theta, atol=1e-12)


def moving_away(robot, profile, **changes):
    """A controller sent toward a goal 0.3 m away, so it moves."""
    ctrl = controller(robot, profile, **{'reference.speed': 1.0,
                                         'reference.acceleration': 5.0, **changes})
    sim = Sim(ctrl)
    sim.step()
    ctrl.set_goal(P0 + np.array([0.0, -0.3, 0.0]), np.eye(3))
    return ctrl, sim


def test_stale_or_bad_joint_state_gives_a_zero_command_at_once(robot, profile):
    ctrl, sim = moving_away(robot, profile)
    sim.run(0.3)
    assert np.abs(sim.outputs[-1].u).max() > 0.1
    limit = profile['controller'].safety.joint_state_timeout_cycles * DT
    fresh = ctrl.step(sim.theta, sim.obstacles, sim.t + DT,
                      theta_time=sim.t + DT - 0.9 * limit)
    assert np.any(fresh.u) and fresh.status != ControllerStatus.JOINT_STATE_STALE
    for theta, stamp in ((sim.theta, sim.t - 2 * limit), (sim.theta * np.nan, sim.t),
                         (None, sim.t), (np.r_[sim.theta, np.inf][:8] * np.inf, sim.t),
                         (sim.theta[:5], sim.t)):
        sim.t += DT
        out = ctrl.step(theta, sim.obstacles, sim.t, theta_time=stamp)
        assert out.status == ControllerStatus.JOINT_STATE_STALE
        assert np.all(out.u == 0)
    # Recovery: restarts from the measured pose at rest: no jump in the command.
    sim.t += DT
    out = ctrl.step(sim.theta, ObstacleSet.empty(sim.t), sim.t)
    assert np.abs(out.u).max() <= ctrl.limits.max_acceleration[0] * DT + 1e-12


def test_no_obstacle_data_at_start_up_counts_as_stale_and_slows_the_tool(robot, profile):
    _, sim = moving_away(robot, profile)
    outs = [sim.step(obstacles=None) for _ in range(500)]
    assert all(o.status == ControllerStatus.OBSTACLE_STALE for o in outs[1:])
    pos = np.array([sim.tool(th)[0] for th in sim.thetas])
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) / DT
    reduced = profile['controller'].safety.reduced_tool_speed
    assert speed.max() <= reduced * 1.01
    assert speed.max() > 0.5 * reduced  # it moves, slowly
    # Fresh data: full speed again (the reference asks for up to 1 m/s, capped at 0.5 m/s).
    fresh = ObstacleSet.empty(sim.t)
    for _ in range(150):
        fresh = ObstacleSet.empty(sim.t)
        out = sim.step(obstacles=fresh)
    assert out.status == ControllerStatus.NORMAL
    pos = np.array([sim.tool(th)[0] for th in sim.thetas[-50:]])
    assert (np.linalg.norm(np.diff(pos, axis=0), axis=1) / DT).max() > reduced * 1.2


def test_obstacle_data_older_than_the_limit_slows_or_stops_by_parameter(robot, profile):
    timeout = profile['controller'].safety.obstacle_timeout
    ctrl, sim = moving_away(robot, profile)
    frame = ObstacleSet.empty(sim.t)
    outs = [sim.step(obstacles=frame) for _ in range(round(0.5 / DT))]
    ages = np.array([o.t - frame.time for o in outs])
    stale = np.array([o.status == ControllerStatus.OBSTACLE_STALE for o in outs])
    np.testing.assert_array_equal(stale, ages > timeout)
    assert all(o.speed_scale < 1 for o in np.array(outs)[stale])
    # 'stop': the arm ramps to rest within the acceleration limit and holds zero.
    ctrl, sim = moving_away(robot, profile, **{'safety.stale_obstacle_action': 'stop'})
    frame = ObstacleSet.empty(sim.t)
    outs = [sim.step(obstacles=frame) for _ in range(round(0.8 / DT))]
    us = np.array([o.u for o in outs])
    assert np.abs(np.diff(us, axis=0)).max() <= ctrl.limits.max_acceleration[0] * DT + 1e-12
    assert np.all(us[-50:] == 0)
    assert outs[-1].status == ControllerStatus.OBSTACLE_STALE


def test_pause_resume_and_halt(robot, profile):
    ctrl, sim = moving_away(robot, profile)
    sim.run(0.4)
    ctrl.pause()
    outs = sim.run(0.5)
    assert all(o.status == ControllerStatus.PAUSED for o in outs)
    us = np.array([o.u for o in outs])
    assert np.abs(np.diff(us, axis=0)).max() <= ctrl.limits.max_acceleration[0] * DT + 1e-12
    assert np.all(us[-10:] == 0)
    ctrl.resume()
    out = sim.step()
    assert out.status != ControllerStatus.PAUSED
    assert np.linalg.norm(out.position_error) < 1e-6  # restarted from where it stopped
    ctrl.halt()
    outs = sim.run(0.3)
    assert outs[-1].status == ControllerStatus.HALTED and np.all(outs[-1].u == 0)
    ctrl.pause()  # halted wins over paused
    assert sim.step().status == ControllerStatus.HALTED
    assert sim.outputs[-1].flags & StatusFlags.PAUSED
    ctrl.resume()
    outs = sim.run(4.0)
    goal = P0 + np.array([0, -0.3, 0])
    np.testing.assert_allclose(outs[-1].frame.tool_position, goal, atol=1e-4)


def test_status_reports_joint_limit_and_singularity(robot, profile):
    ctrl = controller(robot, profile)
    theta = robot.controlled(ctrl.q_template).copy()
    theta[6] = robot.theta_upper[6] - 0.03  # joint 6 B within 2 margins of its limit
    sim = Sim(ctrl, theta)
    out = sim.step()
    assert out.flags & StatusFlags.JOINT_LIMIT
    assert out.status == ControllerStatus.JOINT_LIMIT
    stretched = np.zeros(8)
    stretched[4] = np.pi / 2 - 0.01
    out = Sim(controller(robot, profile), stretched).step()
    assert out.status == ControllerStatus.DECELERATING_SINGULARITY and out.damping > 0
    normal = Sim(controller(robot, profile)).step()
    assert normal.status == ControllerStatus.NORMAL and normal.flags == StatusFlags.NONE
    assert rotation_error(normal.frame.tool_rotation, np.eye(3)) < 1e-6


def test_with_the_yielding_reference_the_tool_gives_way_by_centimetres_and_returns(
        robot, profile):
    """Beyond eq. 22 (core/control/yielding.py): the reference gives way, so the tool moves several
    centimetres instead of f_r / K_p = 5 mm, and comes back once the obstacle has left."""
    t_leave = 3.0
    ctrl, sim, direction = tool_scenario(robot, profile, t_leave=t_leave,
                                         **{'ee_yield.enabled': True})
    outs = sim.run(t_leave + 0.8 + 3.0)
    pos = np.array([o.frame.tool_position for o in outs])
    push = (P0 - pos) @ direction
    k_before_leave = round((t_leave - 0.05) / DT)
    assert push[k_before_leave] > 0.04  # eight times the plain eq. 22 figure
    offset = outs[k_before_leave].yield_offset
    assert np.linalg.norm(offset) <= ctrl.cfg.ee_yield.max_offset + 1e-12
    # Gone at t_leave + 0.8 s: back under 5 mm within ln(20)/k_y = 1.5 s (+1 s of margin).
    k_back = round((t_leave + 0.8 + 2.5) / DT)
    assert np.linalg.norm(pos[k_back] - P0) < 5e-3
    assert np.all(np.isfinite([o.u for o in outs]))
    # Without the yielding reference the same scenario gives way by about 5 mm only.
    _, plain, _ = tool_scenario(robot, profile, t_leave=t_leave)
    plain_pos = np.array([o.frame.tool_position for o in plain.run(t_leave)])
    assert ((P0 - plain_pos) @ direction).max() < 0.01


def test_a_joint_at_its_limit_does_not_stall_the_task(robot, profile):
    """A joint at its soft limit that the task's least-norm solution would move further:
    the direction-keeping limiter (motion_limits.py step 2) would scale the whole command
    to ~0 and the arm would stall there for good (s14 of the suite under the full layer
    ended 0.42 m from its goal). The controller takes that joint's column out and solves
    the task with the others: the tool reaches the goal, the joint stays at its limit."""
    ctrl = controller(robot, profile)
    margin = ctrl.limits.margin
    k = 4  # the elbow (arm_left_joint_4_u) at its lower soft limit
    theta = robot.controlled(ctrl.q_template).copy()
    theta[k] = ctrl.limits.lower[k] + margin
    frame = ctrl.points.evaluate(robot.with_controlled(ctrl.q_template, theta))
    # A 6 cm move of the tool whose least-norm solution drives the elbow into that limit
    for d in np.vstack([np.eye(3), -np.eye(3)]):
        v_c = np.concatenate([0.1 * d, np.zeros(3)])
        if ctrl.laws.solve(frame.jacobian, ctrl.weights, theta, ctrl.solve.damping, v_c, None,
                          None).u_task[k] < -1e-3:
            break
    else:
        pytest.fail('no direction drives the elbow into its limit')
    goal = frame.tool_position + 0.06 * d

    def run(c):
        sim = Sim(c, theta=theta.copy())
        sim.run(0.1)  # the reference starts from the measured pose
        c.set_goal(goal, frame.tool_rotation)
        sim.run(2.0)
        return sim

    sim = run(ctrl)
    q = robot.with_controlled(ctrl.q_template, sim.theta)
    assert np.linalg.norm(robot.tool_pose(q)[0] - goal) < 1e-3
    thetas = np.array(sim.thetas)
    assert np.all(thetas[:, k] <= ctrl.limits.upper[k] - margin + 1e-9)
    assert np.all(thetas[:, k] >= ctrl.limits.lower[k] + margin - 1e-9)
    # Without taking the column out (the limiter alone) the arm does not get there.
    stalled = controller(robot, profile)
    stalled.solve.blocked = lambda *args: None
    sim = run(stalled)
    q = robot.with_controlled(stalled.q_template, sim.theta)
    assert np.linalg.norm(robot.tool_pose(q)[0] - goal) > 0.03


def test_a_blocked_joint_stays_out_of_the_null_space_motion(robot, profile):
    """A joint whose soft limit blocks the task has its column taken out; the null-space
    motion must not move it either (the zeroed column would make it a free null-space
    direction, and moving it moves the tool): u_null[j] = 0 and J u_null = 0."""
    ctrl = controller(robot, profile)
    theta = robot.controlled(ctrl.q_template).copy()
    theta[5] = robot.theta_upper[5] - 0.01
    frame = ctrl.points.evaluate(robot.with_controlled(ctrl.q_template, theta))
    e5 = np.zeros(8)
    e5[5] = 1.0
    v_c = frame.jacobian @ e5  # a task that asks joint 5 to move toward its limit
    sigma = 100.0 * np.random.default_rng(3).normal(size=8)  # a strong repulsion gradient
    out = ctrl.solve(frame.jacobian, theta, v_c, sigma, np.zeros(8), 1.0)
    assert out.flags & StatusFlags.JOINT_LIMIT
    assert out.u_null[5] == 0.0
    assert np.abs(out.u_null).max() > 1e-3  # the other joints still move in the null space
    np.testing.assert_allclose(frame.jacobian @ out.u_null, 0.0, atol=1e-9)


def test_a_failed_cycle_restarts_from_rest(robot, profile):
    """After a failed cycle the caller sends zero (nodes/controller.py _on_error): the next
    command's acceleration limit starts from 0, not from the command the robot never got."""
    ctrl = controller(robot, profile)
    sim = Sim(ctrl)
    ctrl.set_goal(P0 + np.array([0.0, -0.3, 0.0]), np.eye(3))
    sim.run(0.5)
    assert np.abs(sim.outputs[-1].u).max() > 0.05  # moving
    ctrl.command_failed()
    assert not ctrl.last_command.any()
    out = sim.step()
    assert np.all(np.abs(out.u) <= ctrl.limits.max_acceleration * DT + 1e-12)
