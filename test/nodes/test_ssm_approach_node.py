"""A person walking in at the standard's 1.6 m/s, through the live cloud_filter and controller
(with mock_robot): the monitor sees them from 2.2 m (its own input out to 3 m), the status
goes through SPEED_REDUCED before the protective stop, and slowing starts within one camera
frame of the separation where the hand-computed S_p + slowing margin is reached."""

from __future__ import annotations

import re
import threading

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_harness import wait_until
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Int8

from dia10_avoidance.core.config.robot import DIA10_JOINTS, DIA10_START
from dia10_avoidance.core.control.status import ControllerStatus as S
from dia10_avoidance.core.model.control_points import ControlPoints
from dia10_avoidance.io.messages import ns_to_stamp, xyz_to_cloud

pytestmark = pytest.mark.ros
SPEED = 1.6  # m/s, toward the robot (-x)
FRAME = 1.0 / 30.0  # s, the camera period
# The person's front: a vertical plane of points 2 cm apart, 1 m wide, 0.1-1.9 m high.
_Y, _Z = np.meshgrid(np.arange(-0.2, 0.8001, 0.02), np.arange(0.1, 1.9001, 0.02))
FRONT = np.c_[np.zeros(_Y.size), _Y.ravel(), _Z.ravel()]


def _separation(points: ControlPoints, frame, x: float) -> float:
    """Hand-computed: the least distance from the control spheres' surfaces and the tool
    point to the plane x = const over FRONT's extent."""
    lo, hi = FRONT[:, 1:].min(axis=0), FRONT[:, 1:].max(axis=0)
    centres = np.vstack([frame.centres, frame.tool_position[None]])
    radii = np.append(points.radii, 0.0)
    off = np.maximum(np.maximum(lo - centres[:, 1:], centres[:, 1:] - hi), 0.0)
    d = np.sqrt((x - centres[:, 0]) ** 2 + (off ** 2).sum(axis=1)) - radii
    return float(d.min())


def _plane_at(points: ControlPoints, frame, separation: float) -> float:
    """x of the plane at that separation (bisection: it grows with x in front of the arm)."""
    lo, hi = 0.9, 6.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _separation(points, frame, mid) < separation else (lo, mid)
    return hi


# Retried twice: on the loaded 2-core machine the walk's timing can slip (a frame published
# late moves the person farther in one step than the camera period allows).
@pytest.mark.flaky(reruns=2)
def test_a_person_walking_in_is_slowed_for_before_any_stop(ros, robot):
    profile = ros.profile({'controller': {'ssm': {'enabled': True},
                                          'diagnostics_rate_hz': 5.0}})
    cfg_ssm = {'T': 0.1 + 0.1 + 0.3, 'fixed': 0.05 + 0.1 + 0.05 + 0.02, 'margin': 0.3}
    # S_p of (S1-S5) by hand for v_h = 1.6 m/s (unknown or measured) and the arm at rest:
    # 1.6 (T_r + T_s) + S_s + C + Z_d + Z_r, slowing from S_p + margin.
    s_p = SPEED * cfg_ssm['T'] + cfg_ssm['fixed']
    slow_at = s_p + cfg_ssm['margin']
    assert s_p == pytest.approx(1.02) and slow_at == pytest.approx(1.32)

    q = robot.neutral()
    q[robot.joint_index(DIA10_JOINTS)] = DIA10_START
    points = ControlPoints(robot, 0.1)
    frame = points.evaluate(q)
    x_start, x_end = _plane_at(points, frame, 2.2), _plane_at(points, frame, 0.75)

    statuses: list[tuple[int, int]] = []  # (receipt ns, code)
    lock = threading.Lock()
    clock = ros.node.get_clock()

    def on_status(msg: Int8) -> None:
        with lock:
            statuses.append((clock.now().nanoseconds, int(msg.data)))

    ros.node.create_subscription(Int8, 'controller/status', on_status, QoSProfile(
        depth=50, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    raw = ros.publisher(PointCloud2, 'obstacles/cloud_raw')
    ros.start('mock_robot', params_file=profile)
    ros.start('cloud_filter', params_file=profile)
    ctrl = ros.start('controller', params_file=profile)
    walk = {'t0': None}

    def tick() -> None:  # the camera: the plane where the person is at the capture time
        now = clock.now().nanoseconds
        pts = np.zeros((0, 3))
        if walk['t0'] is not None:
            x = max(x_start - SPEED * (now - walk['t0']) * 1e-9, x_end)
            pts = FRONT + np.array([x, 0.0, 0.0])
        raw.publish(xyz_to_cloud(pts.astype(np.float32), 'base_link', ns_to_stamp(now)))

    ros.node.create_timer(FRAME, tick)

    def last_code() -> int | None:
        with lock:
            return statuses[-1][1] if statuses else None

    wait_until(lambda: last_code() == S.NORMAL, 60.0, 'NORMAL with nobody near')
    start = clock.now().nanoseconds
    walk['t0'] = start
    wait_until(lambda: last_code() == S.PROTECTIVE_STOP, 15.0, 'the protective stop')
    with lock:
        seen = [(t, c) for t, c in statuses if t >= start]
    codes = [c for _, c in seen]
    # the monitor's statuses (a loaded machine can interleave JOINT_STATE_STALE, which
    # ranks above them, when a 500 Hz joint state comes late)
    reacting = [k for k, c in enumerate(codes)
                if c in (S.SPEED_REDUCED, S.PROTECTIVE_STOP, S.EVADING)]
    timeline = [(round((t - start) * 1e-9, 3), S(c).name) for t, c in seen]
    first_stop = codes.index(S.PROTECTIVE_STOP)
    # The monitor's own transitions, in the controller's log: SLOWING before the stop
    log = ctrl.output()
    slow = re.search(r'monitor SLOWING: separation ([\d.]+) m, S_p ([\d.]+) m', log)
    stop = re.search(r'monitor PROTECTIVE_STOP: separation ([\d.]+) m, S_p ([\d.]+) m', log)
    assert slow and stop, log[-2000:]
    assert slow.start() < stop.start(), log[-2000:]
    # and on the status topic: SPEED_REDUCED first, unless a late frame's OBSTACLE_STALE
    # (which ranks above it, and slows the arm as well) covered the whole slowing band
    # (0.3 m at 1.6 m/s: 0.19 s) on this loaded machine
    if S.OBSTACLE_STALE not in codes[:first_stop]:
        assert codes[reacting[0]] == S.SPEED_REDUCED, timeline
        assert reacting[0] < first_stop
    # Where slowing starts, from the log: within one camera frame of walking (1.6 m/s /
    # 30 Hz = 5.3 cm) below the hand-computed S_p + margin, never above it (+1 cm: the 5 cm
    # cells of the monitor's input, the arm's pose)
    d_slow, s_p_slow = float(slow[1]), float(slow[2])
    d_stop, s_p_stop = float(stop[1]), float(stop[2])
    text = (f'slowing at {d_slow:.3f} m (S_p {s_p_slow:.3f} m; by hand {s_p:.3f} m, slowing '
            f'from {slow_at:.3f} m), stop at {d_stop:.3f} m (S_p {s_p_stop:.3f} m); '
            f'{timeline}')
    print(text)
    assert slow_at - SPEED * FRAME - 0.01 <= d_slow <= slow_at + 0.01, text
    assert abs(s_p_slow - s_p) <= 0.03 and abs(s_p_stop - s_p) <= 0.03, text
    assert d_stop <= s_p_stop < d_slow, text
    assert ctrl.alive()
