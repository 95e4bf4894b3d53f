"""The figures against the task (sim/task_metrics.py) and the true visibility of the people's
parts (sim/visibility.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import CapsuleSet
from dia10_avoidance.core.perception.seen_volume import Frustum
from dia10_avoidance.sim import task_metrics as tm
from dia10_avoidance.sim.core_objects import robot_model
from dia10_avoidance.sim.depth_render import Capsule, DepthCamera, Sphere
from dia10_avoidance.sim.scenario import load_scenario
from dia10_avoidance.sim.series import Series
from dia10_avoidance.sim.visibility import approach_visibility, capsule_visibility

ROOT = Path(__file__).resolve().parents[2]
SHORT = ROOT / 'scenarios' / 'test_reach_short.yaml'


def test_the_task_error_is_the_distance_to_the_goal_or_to_the_path():
    goal = np.array([[1.0, 0.0, 0.0]])
    p = np.array([[1.0, 0.0, 0.0], [1.0, 0.3, 0.4], [np.nan] * 3])
    np.testing.assert_allclose(tm.task_error(p, goal), [0.0, 0.5, np.nan])
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 0, 0]], dtype=float)
    q = np.array([[0.5, -0.2, 0.0], [1.3, 0.5, 0.0], [0.5, 0.5, 0.0], [0.25, 0.25, 0.1],
                  [np.nan] * 3])
    np.testing.assert_allclose(tm.task_error(q, square), [0.2, 0.3, 0.0, 0.1, np.nan])


def _series(model, t, p, theta, clearance, status):
    n = len(t)
    s = Series.empty(n, model.n)
    s.t[:], s.p[:], s.theta[:], s.clearance[:], s.status[:] = t, p, theta, clearance, status
    return s


def test_return_reaction_and_posture_against_the_task():
    """A synthetic run at p0: a person within 0.6 m from 1 s to 3 s (closest 0.2 m at 2 s),
    the tool pushed 0.1 m away while they are near (by 0.02 m while they are still > 0.3 m
    away) and back at 4.5 s; joint 2 ends 0.3 rad from where it began, joint 5 0.05 rad
    from its limit, JOINT_LIMIT for a tenth of the time after the leave."""
    sc = load_scenario(SHORT).variant(duration=6.0)
    model = robot_model(sc)
    goal = np.array(sc.section('controller').goal_position)
    t = np.arange(0.0, 6.0, 0.01)
    clearance = np.where(t < 1.0, 1.0, np.where(t <= 3.0, 0.6 - 0.4 * np.sin(
        np.pi * (t - 1.0) / 2.0), 1.0))
    away = np.where((t > 1.0) & (t < 1.5), 0.02 * (t - 1.0) / 0.5, 0.0)
    away = np.where((t >= 1.5) & (t < 4.5), 0.02 + 0.08 * np.minimum(t - 1.5, 1.0), away)
    away = np.where((t >= 3.5) & (t < 4.5), 0.1 * (4.5 - t), away)
    p = goal + away[:, None] * np.array([0.0, 1.0, 0.0])
    mid = 0.5 * (model.theta_lower + model.theta_upper)
    theta = np.tile(mid, (len(t), 1))
    theta[t > 2.0, 1] += 0.3
    theta[-1, 4] = model.theta_upper[4] - 0.05
    status = np.full(len(t), int(ControllerStatus.NORMAL))
    status[(t >= 3.0) & (t < 3.3)] = int(ControllerStatus.JOINT_LIMIT)
    fig = tm.task_figures(_series(model, t, p, theta, clearance, status), sc, model)
    ret, reaction, posture = fig['task_return'], fig['reaction'], fig['posture']
    assert ret['leave_time_s'] == pytest.approx(3.0, abs=0.011)
    assert ret['time_to_task_s'] == pytest.approx(1.46, abs=0.02)  # back within 5 mm at 4.45 s
    assert ret['error_2s_m'] == pytest.approx(0.0, abs=1e-9)
    assert ret['final_error_m'] == pytest.approx(0.0, abs=1e-12)
    # the tool's path while the person was in the cell but further than 0.3 m: up and down
    calm = (clearance > 0.3) & (t >= 1.0) & (t <= 3.0)
    assert reaction['travel_calm_m'] == pytest.approx(
        np.abs(np.diff(away))[calm[1:]].sum(), rel=1e-6)
    assert reaction['max_error_far_m'] == pytest.approx(
        away[(clearance >= 0.25) & (t >= 1.0) & (t <= 3.0)].max())
    assert posture['final_distance_rad'] == pytest.approx(np.hypot(0.3, theta[-1, 4]
                                                                   - mid[4]))
    assert posture['final_limit_margin_rad'] == pytest.approx(0.05)
    assert posture['final_limit_joint'] == model.controlled_joints[4]
    assert posture['joint_limit_fraction_after_leave'] == pytest.approx(0.1, abs=0.01)


def test_productivity_against_the_task_without_people():
    run = {'task': {'mode': 'waypoints', 'finish_time_s': 20.0}, 'on_task_fraction': 0.4}
    nominal = {'task': {'mode': 'waypoints', 'finish_time_s': 15.0}, 'on_task_fraction': 0.8}
    assert tm.productivity(run, nominal)['ratio'] == pytest.approx(0.75)
    assert tm.productivity({**run, 'task': {'mode': 'waypoints', 'finish_time_s': None}},
                           nominal)['ratio'] == 0.0
    hold = {'task': {'mode': 'regulation', 'finish_time_s': 3.0}, 'on_task_fraction': 0.4}
    got = tm.productivity(hold, {**nominal, 'task': {'mode': 'regulation'}})
    assert got['measure'] == 'time on task' and got['ratio'] == pytest.approx(0.5)


def test_capsule_visibility_in_view_occluded_and_out_of_view():
    cam = DepthCamera.kinect(width=160)
    frustum = Frustum(cam.model, cam.extrinsics, 0.8, 4.0)
    arm = CapsuleSet(np.array([[1.0, 0.0, 1.0], [1.0, 2.0, 1.0]]),
                     np.array([[1.0, 0.2, 1.0], [1.0, 2.2, 1.0]]), np.array([0.05, 0.05]))
    prims = [Capsule(tuple(a), tuple(b), float(r)) for a, b, r
             in zip(arm.a, arm.b, arm.radii, strict=True)]
    depth = cam.render(prims)
    seen = capsule_visibility(frustum, depth, arm)
    assert seen[0] == 1.0 and seen[1] == 0.0  # the second is 63 deg off the axis
    wall = Sphere((1.6, 0.1, 1.0), 0.3)  # between the camera and the first
    hidden = capsule_visibility(frustum, cam.render([*prims, wall]), arm)
    assert hidden[0] == 0.0


def test_approach_visibility_counts_frames_near_the_robot_before_the_closest_approach():
    labels = ('p/head', 'p/lower_arm_right')

    class Cam:
        name, period = 'k', 0.1

    frames = [(0.1 * k, 0, np.array([1.0, 1.0 if k % 2 else 0.0]),
               np.array([0.5, 0.7 - 0.05 * k])) for k in range(12)]
    least = {'person_part': 'p/lower_arm_right', 'time_s': 1.0}
    got = approach_visibility(frames, least, labels, [Cam()])
    # frames 0..10 are before 1.0 s; the part is within 0.6 m from frame 3 on; seen on odd
    # frames: 3, 5, 7, 9
    assert got['seen_s'] == pytest.approx(0.4)
    none = approach_visibility(frames, {'person_part': None, 'time_s': None}, labels, [Cam()])
    assert none['seen_s'] is None
