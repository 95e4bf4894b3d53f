"""sim_camera: a simulated Kinect v1 publishing depth images of the live cell in real time.

Each frame, on absolute monotonic deadlines at ``rate_hz`` (nodes/_realtime.PeriodicThread),
it ray-casts (sim/camera_frame.py; ``ray_caster``: the compiled kernel of
sim/depth_kernel.py, about a millisecond for 320 x 240, or the numpy reference it replaced,
the same images at several times the cost) the robot's URDF collision shapes at the newest
joint_states (all robot.joints), the people of ``scenario_file`` (sim/scenario.py: the
``people`` of docs/scenarios.md) at the scenario time, and the floor and back wall, as
seen by the pinhole camera of eq. (23) at the extrinsic T_rd of eq. (24) (default: the
paper's Kinect, 2.25 m in front of the robot, 0.96 m high, facing it; the same as
depth_ingest's default). The Kinect v1 imperfections of sim/kinect.py (z^2 noise, range gate
[min_range, max_range], depth-edge dropouts, millimetre quantisation) come from a numpy
generator seeded with (``seed``, frame number), so a frame's noise does not depend on which
frames before it were dropped.

Outputs (sensor-data QoS), both stamped with the capture time (the frame's deadline, ROS
clock) and ``frame_id`` (the REP-103 optical frame):

- camera/depth/image_raw: sensor_msgs/Image 16UC1 millimetres, 0 = no reading (REP-118);
- camera/depth/camera_info: sensor_msgs/CameraInfo with the Kinect v1 intrinsics at
  320 x 240 (fx = fy = 262.5, cx = 159.5, cy = 119.5) or 640 x 480 (525, 319.5, 239.5).
- ~/scenario_start: std_msgs/Header (latched), stamp = the ROS time of scenario time 0
  (the capture time of the first frame), so a recorder can place the scripted people.

Scenario time starts with the first frame, which waits for the first joint state. A frame
without a joint state newer than ``joint_state_timeout`` is not rendered (counted
``no_joint_state``); a frame whose rendering ends after the next deadline is dropped and
counted (``late``; after ``max_frame_time`` periods, default one), so the stream never falls
behind the clock. Diagnostics
(diagnostic_msgs/DiagnosticArray on /diagnostics): frames published and dropped by reason,
render time, loop statistics, scenario time.
"""

from __future__ import annotations

import threading
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import CameraInfo, Image, JointState
from std_msgs.msg import Header

from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.config.sim import SimCameraConfig
from dia10_avoidance.core.model.loading import load_robot
from dia10_avoidance.core.perception.frame_counters import FrameCounters
from dia10_avoidance.io.messages import JointPicker, MessageError, ns_to_stamp, take_newest

from ..sim.camera_frame import CellCamera
from ..sim.people import Crowd
from ..sim.scenario import load_scenario
from . import _blas_threads
from ._liveness import note as note_input
from ._params import declare_config
from ._realtime import PeriodicThread
from ._runner import run

REASONS = ('late', 'no_joint_state', 'render_error')


def load_crowd(path: str) -> Crowd:
    """The people of a scenario file (sim/scenario.load_scenario, docs/scenarios.md);
    ConfigError names a bad entry."""
    if not path:
        return Crowd(())
    try:
        file = resolve(path)
    except FileNotFoundError as exc:
        raise ConfigError('scenario_file', path, f'an existing scenario file ({exc})') from None
    return load_scenario(file).people


def camera_info(cfg: SimCameraConfig, stamp) -> CameraInfo:
    """The CameraInfo of the simulated Kinect (plumb_bob, no distortion, P = [K | 0])."""
    width, height, f, cx, cy = cfg.intrinsics()
    msg = CameraInfo(width=width, height=height, distortion_model='plumb_bob')
    msg.header.stamp = stamp
    msg.header.frame_id = cfg.frame_id
    msg.d = [0.0] * 5
    msg.k = [f, 0.0, cx, 0.0, f, cy, 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [f, 0.0, cx, 0.0, 0.0, f, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


class SimCamera(Node):
    def __init__(self) -> None:
        super().__init__('sim_camera')
        blas = _blas_threads.limit(1)
        robot_cfg, cfg = declare_config(self, SimCameraConfig)
        self.cfg: SimCameraConfig = cfg
        self.model = load_robot(robot_cfg)
        self.q = self.model.neutral()
        self.q_index = self.model.joint_index(robot_cfg.joints)
        self.picker = JointPicker(robot_cfg.joints)
        self.crowd = load_crowd(cfg.scenario_file)
        self.cell = CellCamera.from_config(cfg, self.model, self.crowd)
        width, height = self.cell.camera.model.width, self.cell.camera.model.height
        self.counters = FrameCounters(REASONS)
        self._lock = threading.Lock()
        self._joint_time: float | None = None  # monotonic receipt of the newest joint state
        self._start_ns: int | None = None
        self.scenario_time = 0.0
        self.frames = 0

        self.image_pub = self.create_publisher(Image, cfg.image_topic, qos_profile_sensor_data)
        self.info_pub = self.create_publisher(CameraInfo, cfg.camera_info_topic,
                                              qos_profile_sensor_data)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.start_pub = self.create_publisher(Header, '~/scenario_start', latched)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # Joint states come at the robot's rate (500 Hz) but one per frame is used: the
        # render thread takes the newest from the middleware (depth 1) instead of running a
        # callback for each, on a helper node that no executor spins.
        self._state_node = rclpy.create_node(
            f'{self.get_name()}_joint_states', namespace=self.get_namespace(),
            context=self.context, start_parameter_services=False, enable_rosout=False)
        self._joint_sub = self._state_node.create_subscription(
            JointState, self.resolve_topic_name(cfg.joint_states_topic), _never, 1)
        self.taken_subscriptions = (self._joint_sub,)  # counted by nodes/_liveness.py
        self.create_timer(cfg.diagnostics_period, self._publish_diagnostics)
        self.loop = PeriodicThread(1.0 / cfg.rate_hz, self._cycle, name='sim_camera',
                                   on_error=self._on_error)
        self.context.on_shutdown(self.loop.stop)
        self.loop.start()
        self.get_logger().info(
            f'{width} x {height} at {cfg.rate_hz:g} Hz on '
            f'{self.resolve_topic_name(cfg.image_topic)}; {len(self.crowd.people)} '
            f'people from {cfg.scenario_file or "(no scenario)"}; camera at '
            f'{list(cfg.camera_position)} m; noise {"on" if cfg.noise else "off"} '
            f'(seed {cfg.seed}); BLAS {blas}')

    # inputs -------------------------------------------------------------------------------
    def _take_joint_state(self, now: float) -> None:
        got = take_newest(self._joint_sub)
        note_input(self._joint_sub, got is not None)
        if got is None:
            return
        try:
            self.q[self.q_index] = self.picker.positions(got[0])
        except MessageError as exc:
            self.counters.drop('no_joint_state', str(exc))
            self.get_logger().warning(f'dropped joint_states: {exc}',
                                      throttle_duration_sec=1.0)
            return
        self._joint_time = now

    # the frame thread ---------------------------------------------------------------------
    def _cycle(self, now: float) -> None:
        capture_ns = self.get_clock().now().nanoseconds
        self._take_joint_state(now)
        cfg = self.cfg
        if self._joint_time is None or now - self._joint_time > cfg.joint_state_timeout:
            if self._start_ns is not None or self._joint_time is not None:
                self.counters.received()
                self.counters.drop('no_joint_state', 'no recent joint state')
                self.get_logger().warning('no joint state within '
                                          f'{cfg.joint_state_timeout:g} s: frame not rendered',
                                          throttle_duration_sec=1.0)
            return
        self.counters.received()
        t0 = time.perf_counter()
        if self._start_ns is None:
            self._start_ns = capture_ns
            header = Header(stamp=ns_to_stamp(capture_ns), frame_id=cfg.frame_id)
            self.start_pub.publish(header)
        t = (capture_ns - self._start_ns) * 1e-9
        raw = self.cell.frame(self.q, t, reference=cfg.ray_caster == 'numpy')
        if time.monotonic() - now > cfg.max_frame_time * self.loop.period:
            self.counters.drop('late', f'frame took {(time.monotonic() - now) * 1e3:.1f} ms')
            self.get_logger().warning('a frame took longer than the period: dropped',
                                      throttle_duration_sec=1.0)
            return
        stamp = ns_to_stamp(capture_ns)
        height, width = raw.shape
        img = Image(height=height, width=width, encoding='16UC1', is_bigendian=0,
                    step=2 * width)
        img.header.stamp = stamp
        img.header.frame_id = cfg.frame_id
        img.data = raw.astype('<u2').tobytes()
        self.info_pub.publish(camera_info(cfg, stamp))
        self.image_pub.publish(img)
        self.scenario_time = t
        self.frames += 1
        self.counters.published((time.perf_counter() - t0) * 1e3,
                                points=int(np.count_nonzero(raw)), pixels=raw.size)

    def _on_error(self, exc: BaseException) -> None:
        if not self.context.ok():
            return
        self.counters.drop('render_error', repr(exc))
        self.get_logger().error(f'frame failed: {exc!r}', throttle_duration_sec=1.0)

    # diagnostics --------------------------------------------------------------------------
    def _publish_diagnostics(self) -> None:
        level, message, values = self.counters.report(self.cfg.diagnostics_period)
        values = list(values) + [(f'loop.{k}', f'{v:.6g}')
                                 for k, v in self.loop.stats.summary().items()]
        values.append(('scenario.time_s', f'{self.scenario_time:.3f}'))
        values.append(('scenario.people', str(len(self.crowd.people))))
        status = DiagnosticStatus(
            level=bytes([level]), name=f'{self.get_fully_qualified_name()}: sim camera',
            message=message, hardware_id=self.resolve_topic_name(self.cfg.image_topic),
            values=[KeyValue(key=k, value=v) for k, v in values])
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.diag_pub.publish(msg)

    def close(self) -> None:
        self.loop.stop()
        self._state_node.destroy_node()


def _never(_msg) -> None:  # the joint-state subscription is read by take, not callbacks
    raise AssertionError('the joint-state subscription must not be spun')


def main(args=None) -> int:
    return run(SimCamera, args)


if __name__ == '__main__':
    raise SystemExit(main())
