"""The inputs check's camera time: a cloud's capture time from its stamp (inputs.py)."""

from __future__ import annotations

from ctrl_sim import controller
import pytest

from dia10_avoidance.core.control.inputs import capture_time, check_obstacles
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.status import StatusFlags

NS = 1_000_000_000


def test_capture_time_maps_the_stamp_onto_the_controller_clock():
    got = capture_time(100 * NS, 100 * NS + 40_000_000, 7.0, 0.02, 2.0)
    assert got.time == pytest.approx(6.96) and got.age == pytest.approx(0.04)
    # a stamp a little ahead (clocks a hair apart): taken as captured now
    assert capture_time(100 * NS + 10_000_000, 100 * NS, 7.0, 0.02, 2.0).time == 7.0


def test_stamps_from_the_future_or_far_in_the_past_are_refused():
    future = capture_time(101 * NS, 100 * NS, 7.0, 0.02, 2.0)
    assert future.time is None and 'future' in future.reason
    old = capture_time(90 * NS, 100 * NS, 7.0, 0.02, 2.0)
    assert old.time is None and '10.000 s old' in old.reason


def test_a_cloud_on_time_but_captured_too_long_ago_is_stale(robot, profile):
    """Age counts from the capture: arriving now with a stamp older than obstacle_timeout
    is stale; the same cloud captured just now is fresh."""
    cfg = controller(robot, profile).cfg
    timeout = cfg.safety.obstacle_timeout
    now = 50.0
    late = capture_time(0, int((timeout + 0.05) * NS), now, 0.02, 2.0)
    assert late.time is not None
    stale = check_obstacles(ObstacleSet.empty(late.time), now, cfg)
    assert stale.flags & StatusFlags.OBSTACLE_STALE
    fresh = capture_time(0, int(0.01 * NS), now, 0.02, 2.0)
    assert check_obstacles(ObstacleSet.empty(fresh.time), now, cfg).flags == StatusFlags.NONE
