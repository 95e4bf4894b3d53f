"""The monitor's own output (core/perception/monitor_cloud.py): out to its range, coarse,
capped, the body removed as for the fields."""

from __future__ import annotations

import numpy as np

from dia10_avoidance.core.model.body import point_segment_distance
from dia10_avoidance.core.perception.body_filter import BodyFilter
from dia10_avoidance.core.perception.monitor_cloud import MonitorCloud


def _body_distance(robot, q, points):
    a, b, radii = robot.shape_segments(q)
    return (point_segment_distance(points.astype(float), a, b) - radii[None]).min(axis=1)


def test_the_monitor_sees_out_to_its_range_where_the_fields_do_not(robot):
    q = robot.neutral()
    fields = BodyFilter(robot, 'spheres', 0.1, 0.03, 0.6, 0.02, 4000)
    monitor = MonitorCloud(robot, 'spheres', 0.1, 0.03, 3.0, 0.05, 2000)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-4.0, -4.0, 0.0], [4.0, 4.0, 2.5], size=(1500, 3)).astype(np.float32)
    geometry = fields.geometry(q)
    near = fields.apply(pts, geometry).points
    wide = monitor.apply(pts, geometry).points
    d_near, d_wide = _body_distance(robot, q, near), _body_distance(robot, q, wide)
    assert d_near.max() < 0.6 + 0.1 and d_wide.max() > 2.0  # it sees far beyond 0.6 m
    assert d_wide.max() < 3.0 + 0.2 and d_wide.min() > 0.0  # ... up to its range, no body
    assert 500 < wide.shape[0] <= 1500
    # the cap keeps the nearest: a smaller cap drops the farthest first
    small = MonitorCloud(robot, 'spheres', 0.1, 0.03, 3.0, 0.05, 300).apply(pts, geometry)
    assert small.points.shape[0] == 300
    assert _body_distance(robot, q, small.points).max() <= np.sort(d_wide)[300] + 0.1


def test_a_large_cloud_is_strided_to_the_monitors_input_bound(robot):
    from dia10_avoidance.core.perception import monitor_cloud

    q = robot.neutral()
    monitor = MonitorCloud(robot, 'spheres', 0.1, 0.03, 3.0, 0.05, 100000)
    rng = np.random.default_rng(1)
    n = 3 * monitor_cloud.MAX_INPUT - 5  # k = 3
    pts = rng.uniform([-3.0, -3.0, 0.0], [3.0, 3.0, 2.5], size=(n, 3)).astype(np.float32)
    out = monitor.apply(pts, monitor.filter.geometry(q)).points
    taken = {tuple(p) for p in pts[::3]}
    assert out.shape[0] > 1000 and all(tuple(p) in taken for p in out)
