"""The compiled kernels (obstacle_fields.py, motion_limits.py) against their numpy references:
the same fields and limited commands to 1e-12 on random inputs, the same closed loop, and no
compilation inside the loop once the controller is built."""

from __future__ import annotations

from ctrl_sim import DT, Sim, controller
import numpy as np
import pytest

from dia10_avoidance.core import compiled, motion_limits, obstacle_fields
from dia10_avoidance.core.control_points import ControlPoints
from dia10_avoidance.core.motion_limits import (
    MotionLimits,
    limit_command,
    limit_command_compiled,
)
from dia10_avoidance.core.obstacle_fields import obstacle_fields as fields
from dia10_avoidance.core.obstacles import ObstacleSet

pytestmark = pytest.mark.skipif(not compiled.AVAILABLE, reason='numba is not installed')

def assert_close(actual, expected):
    """Equal to 1e-12 of the vector's size (a sum in another order rounds differently: a
    component that cancels to ~0 in a sigma of 1e5 differs by ~1e-11)."""
    expected = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.abs(expected[np.isfinite(expected)]).max(initial=0.0)))
    np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12 * scale)


@pytest.fixture(scope='module')
def points(robot):
    return ControlPoints(robot, 0.1)


def random_cloud(rng, centre, count):
    """Blobs of points around ``centre`` (some inside the control spheres, some far)."""
    blobs = rng.integers(1, 6)
    parts = []
    for _ in range(blobs):
        c = centre + rng.normal(0.0, 0.4, 3)
        parts.append(c + rng.normal(0.0, rng.uniform(0.01, 0.2), (count // blobs, 3)))
    return np.vstack(parts)


def assert_same(a, b):
    links_k, ee_k = a
    links_r, ee_r = b
    assert (links_k is None) == (links_r is None) and (ee_k is None) == (ee_r is None)
    if links_k is not None:
        assert_close(links_k.sigma, links_r.sigma)
        assert_close(links_k.clearance, links_r.clearance)
        np.testing.assert_array_equal(links_k.pairs, links_r.pairs)
        np.testing.assert_array_equal(links_k.spheres, links_r.spheres)
        np.testing.assert_array_equal(links_k.points, links_r.points)
        assert_close(links_k.eta, links_r.eta)
        assert links_k.active == links_r.active
    if ee_k is not None:
        assert_close(ee_k.f_r, ee_r.f_r)
        assert_close(ee_k.f_t, ee_r.f_t)
        assert ee_k.clearance == pytest.approx(ee_r.clearance, rel=1e-12, abs=1e-12)
        np.testing.assert_array_equal(ee_k.points, ee_r.points)


def test_obstacle_kernel_equals_the_numpy_fields_on_random_inputs(robot, points):
    rng = np.random.default_rng(7)
    lower, upper = robot.theta_lower, robot.theta_upper
    q_template = robot.neutral()
    active = 0
    for trial in range(200):
        theta = rng.uniform(lower + 0.05, upper - 0.05)
        frame = points.evaluate(robot.with_controlled(q_template, theta))
        centre = frame.centres[rng.integers(len(points))]
        cloud = random_cloud(rng, centre, int(rng.integers(1, 3000)))
        obstacles = ObstacleSet.build(cloud, 0.0, rng.uniform(0.03, 0.15),
                                      int(rng.integers(1, 8)))
        link = (rng.uniform(0.1, 10.0), rng.uniform(0.1, 0.8), rng.uniform(0.0, 0.03))
        ee = (rng.uniform(0.05, 0.5), rng.uniform(0.1, 0.8), rng.uniform(2.0, 12.0))
        if trial % 7 == 3:
            link = None
        if trial % 11 == 5:
            ee = None
        reach = max(link[1] + points.radii.max() if link else 0.0, ee[1] if ee else 0.0, 0.05)
        kernel = fields(points, frame, obstacles, reach, link, ee, kernel=True)
        reference = fields(points, frame, obstacles, reach, link, ee, kernel=False)
        assert_same(kernel, reference)
        active += kernel[0] is not None and kernel[0].active
    assert active > 50  # the random cases do exercise the fields


def test_obstacle_kernel_with_nothing_in_reach_and_with_points_at_the_centres(robot, points):
    frame = points.evaluate(robot.neutral())
    far = ObstacleSet.build(frame.tool_position + np.array([[50.0, 0.0, 0.0]]), 0.0)
    at_centres = ObstacleSet.build(np.vstack([frame.centres[:5], frame.tool_position]), 0.0,
                                   0.01, 16)
    for obstacles, min_distance in ((far, 0.0), (far, 0.01), (at_centres, 0.01)):
        args = (points, frame, obstacles, 0.7, (5.0, 0.6, min_distance), (0.35, 0.6, 8.0))
        assert_same(fields(*args, kernel=True), fields(*args, kernel=False))
    links, ee = fields(points, frame, at_centres, 0.7, (5.0, 0.6, 0.01), (0.35, 0.6, 8.0))
    assert np.isfinite(links.sigma).all() and links.active
    assert ee.clearance == 0.0 and not ee.f_r.any()  # no direction at the tool point


def test_limit_kernel_equals_limit_command_on_random_inputs(robot):
    rng = np.random.default_rng(3)
    n = robot.n
    limits = MotionLimits(robot.theta_lower, robot.theta_upper, robot.theta_velocity_limits,
                          np.full(n, 3.0), 0.02)
    for trial in range(2000):
        # theta anywhere, also within the margin and past the soft limits
        theta = rng.uniform(robot.theta_lower - 0.01, robot.theta_upper + 0.01)
        scale = rng.choice([0.1, 1.0, 10.0])
        u_task = scale * rng.normal(size=n)
        u_null = scale * rng.normal(size=n) if trial % 3 else np.zeros(n)
        prev_task, prev_null = rng.normal(size=n), rng.normal(size=n) * (trial % 2)
        projected = rng.normal(size=n) if trial % 4 == 1 else None
        speed = float(rng.choice([1.0, 0.3]))
        args = (u_task, u_null, prev_task, prev_null, theta, DT, limits, speed, projected)
        a, b = limit_command_compiled(*args), limit_command(*args)
        for name in ('u', 'task', 'null'):
            assert_close(getattr(a, name), getattr(b, name))
        for name in ('task_scale', 'null_scale', 'accel_scale'):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12, abs=1e-12)
        np.testing.assert_array_equal(a.clamped, b.clamped)
        np.testing.assert_array_equal(a.position_bound, b.position_bound)


def person(t):
    """A hand moving through the arm's workspace (reaching in and back out)."""
    rng = np.random.default_rng(int(t * 1000))
    hand = np.array([0.95 - 0.3 * np.sin(np.pi * t), 0.5, 1.3])
    return hand + rng.normal(0.0, 0.04, (600, 3))


def test_the_controller_with_kernels_steps_as_with_the_numpy_references(robot, profile):
    runs = {}
    for kernel in (True, False):
        ctrl = controller(robot, profile)
        ctrl.kernel = kernel
        sim = Sim(ctrl, cloud=person)
        runs[kernel] = sim.run(1.0)
    avoiding = 0
    for a, b in zip(runs[True], runs[False], strict=True):
        assert a.status == b.status
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-10)
        avoiding += a.links is not None and a.links.active
    assert avoiding > 100


def test_nothing_is_compiled_inside_the_loop(robot, profile):
    """The controller's construction compiles (or loads) every kernel the loop calls."""
    ctrl = controller(robot, profile)
    kernels = (obstacle_fields._fields, motion_limits._limit_kernel)
    before = [len(k.signatures) for k in kernels]
    assert all(before)
    sim = Sim(ctrl, cloud=person)
    sim.run(0.5)
    sim.step(obstacles=ObstacleSet.empty(sim.t))
    sim.step(obstacles=ObstacleSet.build(np.full((1, 3), 50.0), sim.t))
    assert [len(k.signatures) for k in kernels] == before
