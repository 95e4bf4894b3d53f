"""True clearance between capsule sets (sim/clearance.py): the segment-segment distance
against brute force, the radii, the closest pair, and a crowd's clearance to the robot."""

from __future__ import annotations

import math

from hypothesis import example, given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from dia10_avoidance.core.config.robot import DIA10_START
from dia10_avoidance.core.model.body import CapsuleSet, capsules
from dia10_avoidance.sim import clearance as cl
from dia10_avoidance.sim import people_description as pd

coords = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)
points = st.tuples(coords, coords, coords)


def brute_force(p1, q1, p2, q2, n=401):
    s = np.linspace(0.0, 1.0, n)
    a = p1 + s[:, None] * (q1 - p1)
    b = p2 + s[:, None] * (q2 - p2)
    return float(np.min(np.linalg.norm(a[:, None] - b[None], axis=2)))


@settings(max_examples=150, deadline=None)
@given(points, points, points, points)
# nearly parallel segments that touch at one end (found by hypothesis in a CI run)
@example((1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.192092896e-07), (1.0, 0.0, 0.0))
def test_segment_distance_is_the_true_minimum(p1, q1, p2, q2):
    p1, q1, p2, q2 = map(np.array, (p1, q1, p2, q2))
    dist, s, t = cl.segment_distances(p1, q1, p2, q2)
    d = float(dist[0, 0])
    c1 = p1 + s[0, 0] * (q1 - p1)
    c2 = p2 + t[0, 0] * (q2 - p2)
    assert 0.0 <= s[0, 0] <= 1.0 and 0.0 <= t[0, 0] <= 1.0
    assert np.linalg.norm(c1 - c2) == pytest.approx(d, abs=1e-9)  # the points realise it
    sampled = brute_force(p1, q1, p2, q2)
    step = (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) / 400
    # never more than any pair of sampled points (1 um: a segment shorter than the
    # implementation's epsilon counts as its first end point; hypothesis found 1.2e-7 m)
    assert d <= sampled + 1e-6
    assert d >= sampled - step - 1e-9  # and the sampling gets within its resolution
    # the same in either order, to the 1 um of the near-parallel case (segments 1e-7 rad
    # apart: the order decides which end point the implementation's epsilon keeps)
    swapped, _, _ = cl.segment_distances(p2, q2, p1, q1)
    assert swapped[0, 0] == pytest.approx(d, abs=1e-6)


def test_segment_distance_special_cases():
    z = np.zeros(3)
    ex, ey, ez = np.eye(3)
    cases = [
        ((z, ex, ey, ey + ex), 1.0),  # parallel, overlapping
        ((z, ex, 3 * ex, 4 * ex), 2.0),  # collinear, apart
        ((z, ex, ey + 0.5 * ex, ey + 0.5 * ex), 1.0),  # a point above the middle
        ((ey, ey, z, z), 1.0),  # two points
        ((z, z, 2 * ex, 3 * ex), 2.0),  # a point and a segment
        ((-ex, ex, ez - ey, ez + ey), 1.0),  # crossing, one above the other
    ]
    for (p1, q1, p2, q2), expected in cases:
        d, _, _ = cl.segment_distances(p1, q1, p2, q2)
        assert d[0, 0] == pytest.approx(expected, abs=1e-12)


def test_min_clearance_subtracts_radii_and_finds_the_closest_pair():
    robot = CapsuleSet(np.array([[0.0, 0, 0], [0, 0, 5]]), np.array([[1.0, 0, 0], [1, 0, 5]]),
                       np.array([0.1, 0.1]))
    crowd = CapsuleSet(np.array([[0.5, 1.0, -1], [9, 9, 9]]), np.array([[0.5, 1.0, 1],
                                                                       [9, 9, 10]]),
                       np.array([0.2, 0.2]))
    c = cl.min_clearance(robot, crowd)
    assert c.distance == pytest.approx(1.0 - 0.1 - 0.2)
    assert (c.first_index, c.second_index) == (0, 0)
    np.testing.assert_allclose(c.first_point, [0.5, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(c.second_point, [0.5, 0.8, 0.0], atol=1e-12)
    overlap = CapsuleSet(crowd.a[:1], crowd.b[:1], np.array([0.95]))
    assert cl.min_clearance(robot, overlap).distance == pytest.approx(-0.05)
    empty = CapsuleSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert cl.min_clearance(robot, empty).distance == math.inf
    np.testing.assert_allclose(cl.capsule_distances(robot, crowd)[0, 0], 0.7)


def test_a_crowd_concatenates_people_and_its_clearance_to_the_robot_is_exact(robot):
    state = robot.compute(np.array(DIA10_START), jacobians=False)
    arm = capsules(robot.shapes, state)
    tool = state.tool_position
    crowd = pd.crowd_from_list([
        {'name': 'near', 'path': [[tool[0] + 2.5, tool[1]], [tool[0] + 0.4, tool[1]]],
         'speed': 1.0},
        {'path': [[-3.0, -3.0]]},
    ])
    assert crowd.labels[:2] == ('near/head', 'near/torso') and crowd.labels[10] == (
        'person1/head')
    caps = crowd.capsules(0.0)
    assert caps.a.shape == (20, 3)
    clearances = [crowd.clearance(arm, t).distance for t in np.arange(0.0, crowd.end_time, 0.25)]
    assert clearances[0] > 1.0 and min(clearances) < clearances[0] - 1.0  # walks up to it
    c = crowd.clearance(arm, crowd.end_time)
    assert crowd.labels[c.second_index].startswith('near/')
    # Brute force: sample both capsules' axes densely.
    caps = crowd.capsules(crowd.end_time)
    best = min(brute_force(arm.a[i], arm.b[i], caps.a[j], caps.b[j], 101)
               - arm.radii[i] - caps.radii[j]
               for i in range(len(arm.radii)) for j in range(len(caps.radii)))
    assert c.distance == pytest.approx(best, abs=5e-3)
    assert c.distance <= best + 1e-9


def test_approach_speed_counts_the_robot_moving_toward_a_person():
    def caps(x):
        a = np.array([[x, 0.0, 0.0], [0.0, 5.0, 0.0]])
        return CapsuleSet(a, a + np.array([0.0, 0.0, 0.2]), np.array([0.05, 0.05]))

    person = CapsuleSet(np.array([[1.0, 0.0, 0.0]]), np.array([[1.0, 0.0, 1.0]]),
                        np.array([0.1]))
    dt = 0.002
    assert cl.approach_speed(caps(0.0), caps(0.001), person, dt) == pytest.approx(0.5)
    assert cl.approach_speed(caps(0.0), caps(-0.001), person, dt) == 0.0  # moving away
    assert cl.approach_speed(caps(0.0), caps(0.0), person, dt) == 0.0  # at rest
    nobody = CapsuleSet(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    assert cl.approach_speed(caps(0.0), caps(0.001), nobody, dt) == 0.0
