"""controller: the 500 Hz reactive controller of the paper (eq. 7-22), docs/controller.md.

The control loop runs in its own thread on absolute monotonic deadlines (``rate_hz``,
optionally SCHED_FIFO with ``realtime_priority``). It takes the newest joint_states itself
each cycle (the controlled joints picked by name); ROS callbacks only hand over the newest
obstacles/points (PointCloud2 in the base frame, grouped and indexed once per cloud, timed
by its header.stamp: the depth image's capture, mapped onto the loop's monotonic clock
through the node's clock, so use_sim_time with a bag's /clock; a stamp more than
safety.stamp_future_tolerance ahead or safety.max_stamp_age behind is dropped and counted) and
goal_pose (PoseStamped in the base frame, reached along a smooth path). Each cycle it steps
the core ReactiveController and publishes the joint velocity command
(std_msgs/Float64MultiArray, rad/s, in robot.controlled_joints order) on
forward_velocity_controller/commands.

Status (std_msgs/Int8 on ~/status, on change and at ``status_rate_hz``): 0 normal,
1 avoiding, 2 decelerating near a singularity, 3 at a joint limit, 4 obstacle data stale,
5 joint state stale, 6 paused, 7 halted, 8 protective stop, 9 speed reduced (SSM), 10
escaping, 11 evading (SSM, opt-in). Services: ~/pause (std_srvs/SetBool: true pauses,
false resumes from pause or halt) and ~/stop (std_srvs/Trigger: halt, latched). Safe
behaviour: joint state older than safety.joint_state_timeout_cycles cycles, or not
finite, gives a zero command; obstacle data older than safety.obstacle_timeout (or none yet)
slows the arm to safety.reduced_tool_speed or stops it (safety.stale_obstacle_action).
Diagnostics on /diagnostics (loop period p50/p99/max, period error, late cycles, compute
time, dropped messages); RViz markers on ~/markers (control spheres, nearest-obstacle
vectors, the repulsive velocity). A malformed message is dropped with a throttled warning
and counted.
"""

from __future__ import annotations

import array
from collections import deque
from collections.abc import Callable
import contextlib
import gc
import re
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState, PointCloud2
from std_msgs.msg import Float64MultiArray, Int8
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import MarkerArray

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.config.ranges import check_node_profile, monitor_input, params_files
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.controller import ControlOutput, ReactiveController
from dia10_avoidance.core.control.inputs import capture_time
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.model.kinematics import quaternion_to_matrix
from dia10_avoidance.core.model.loading import load_robot
from dia10_avoidance.core.perception.seen_volume import seen_volume_edges
from dia10_avoidance.io.messages import (
    JointPicker,
    MessageError,
    NonFiniteJointStateError,
    cloud_to_xyz,
    stamp_to_ns,
    take_newest,
)

from ._controller_messages import (
    control_markers,
    cycle_values,
    diagnostics_array,
    goal_pose,
    loop_values,
    obstacle_values,
)
from ._liveness import note as note_input
from ._params import declare_config
from ._realtime import LoopStats, PeriodicThread, enter_realtime
from ._runner import run

# Python threads share one interpreter lock; a callback holding it delays the control
# thread by up to the switch interval (5 ms by default). 0.2 ms keeps that below a period.
_SWITCH_INTERVAL = 0.0002
# The callbacks' long work (cloud indexing, diagnostics, markers) runs in pieces of at most
# about this much interpreter time, each started only if the loop's next cycle is further
# away (PeriodicThread.yield_to_cycle).
_PIECE = 0.0005
# ... but one job waits for the loop for at most this long in total (s), so the obstacle
# data is never held back by more than this when the loop itself runs late.
_YIELD_BUDGET = 0.02

class Controller(Node):
    def __init__(self) -> None:
        super().__init__('controller')
        robot_cfg, cfg = declare_config(self, ControllerConfig)
        # its ranges against cloud_filter's in the same profile (core/config/ranges.py)
        check_node_profile(params_files(sys.argv), 'controller', cfg)
        if cfg.unseen.enabled and not cfg.unseen.camera_positions:
            raise ConfigError('unseen.camera_positions', [],
                              'at least one camera (x y z, with camera_rpys and '
                              'camera_intrinsics) when unseen.enabled')
        if cfg.ssm.enabled and cfg.ssm.reach_over and not cfg.unseen.camera_positions:
            raise ConfigError('unseen.camera_positions', [],
                              'at least one camera (x y z, with camera_rpys and '
                              'camera_intrinsics) when ssm.reach_over')
        self.cfg: ControllerConfig = cfg
        self.base_frame = robot_cfg.base_frame
        model = load_robot(robot_cfg)
        q_template = model.neutral()
        q_template[model.joint_index(robot_cfg.joints)] = robot_cfg.start_configuration
        # the monitor and the tracker on their own input out to its range, when they run
        self.ctrl = ReactiveController(model, cfg, robot_cfg.sphere_spacing, q_template,
                                       monitor_input=monitor_input(cfg))
        self.picker = JointPicker(robot_cfg.controlled_joints)
        # the seen volume's edges for the markers: fixed, so drawn from one computation
        self._seen_edges = (None if self.ctrl.unseen is None
                            else seen_volume_edges(self.ctrl.unseen.volume))
        self.period = 1.0 / cfg.rate_hz
        sys.setswitchinterval(_SWITCH_INTERVAL)

        # Hand-over between the ROS callbacks and the control thread.
        self._lock = threading.Lock()
        self._theta: tuple[np.ndarray, float] | None = None
        self._obstacles: ObstacleSet | None = None
        self._monitor: ObstacleSet | None = None
        self._requests: deque = deque()
        self.dropped = {'joint_states': 0, 'obstacles': 0, 'monitor': 0, 'obstacle_stamp': 0,
                        'goal': 0}
        self.cloud_ms: deque[float] = deque(maxlen=300)  # arrival to hand-over, per cloud
        # capture (the depth image's stamp) to the first command that used it, per cloud
        self.capture_ms: deque[float] = deque(maxlen=300)
        self._used: ObstacleSet | None = None
        self._yield_until = 0.0  # monotonic s: the current callback job stops yielding then
        self._last_out: ControlOutput | None = None
        self._last_status: int | None = None
        self._ssm_state = None  # the monitor's state of the last monitored cycle
        self._logged: dict[tuple, float] = {}  # (code, reason) -> when last logged
        self._next_status = 0.0
        self._realtime_said = False

        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.cmd_pub = self.create_publisher(Float64MultiArray, cfg.topics.command, 1)
        # One command message, reused: its data is set from an array.array('d'), which the
        # generated setter takes without checking every element.
        self._cmd = Float64MultiArray()
        self.status_pub = self.create_publisher(Int8, '~/status', latched)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.marker_pub = self.create_publisher(MarkerArray, '~/markers', 1)
        # Joint states arrive at the loop rate: the control thread takes the newest one from
        # the middleware each cycle. Through the executor each message costs ~0.4 ms of
        # interpreter time (19 % CPU at 500 Hz, measured), all of it contending with the loop
        # for the interpreter lock. The subscription sits on a helper node that no executor
        # spins; its topic is resolved by this node, so remapping works as usual.
        self._state_node = rclpy.create_node(
            f'{self.get_name()}_joint_states', namespace=self.get_namespace(),
            context=self.context, start_parameter_services=False, enable_rosout=False)
        self._joint_sub = self._state_node.create_subscription(
            JointState, self.resolve_topic_name(cfg.topics.joint_states), _never, 1)
        self.create_subscription(PointCloud2, cfg.topics.obstacles, self._on_cloud, 1)
        if self.ctrl.monitor_input:
            self.create_subscription(PointCloud2, cfg.topics.monitor, self._on_monitor, 1)
        self.create_subscription(PoseStamped, cfg.topics.goal, self._on_goal, 10)
        self.taken_subscriptions = (self._joint_sub,)  # counted by nodes/_liveness.py
        self.event_inputs = {self.resolve_topic_name(cfg.topics.goal)}
        self.create_service(SetBool, '~/pause', self._on_pause)
        self.create_service(Trigger, '~/stop', self._on_stop)
        self.create_timer(1.0 / cfg.diagnostics_rate_hz, self._publish_diagnostics)
        if cfg.marker_rate_hz > 0:
            self.create_timer(1.0 / cfg.marker_rate_hz, self._publish_markers)
        self._callbacks_realtime: str | None = None
        if cfg.realtime_priority > 0:
            # Run once, on the thread that spins this node.
            self._rt_timer = self.create_timer(0.0, self._enter_callbacks_realtime)

        self.loop = PeriodicThread(self.period, self._cycle, name='controller',
                                   realtime_priority=cfg.realtime_priority,
                                   on_error=self._on_error)
        self.loop.stats = LoopStats(cfg.stats_window)
        self.context.on_shutdown(self.loop.stop)
        # Everything built so far lives as long as the node: keep it out of the cyclic
        # collector's full passes, which otherwise stall the loop for tens of ms.
        gc.freeze()
        self.loop.start()
        self.get_logger().info(
            f'{model.n} joints at {cfg.rate_hz:g} Hz, {len(self.ctrl.points)} control '
            f'spheres; commands on {self.resolve_topic_name(cfg.topics.command)}, '
            f'reference: {cfg.reference.mode}')

    # inputs: hand over the newest data only -------------------------------------------------
    def _take_joint_state(self, now: float) -> None:
        """Take the newest joint state from the middleware (control thread)."""
        got = take_newest(self._joint_sub)
        note_input(self._joint_sub, got is not None)
        if got is None:
            return
        msg, info = got
        received = int(info.get('received_timestamp', 0) or 0)
        age = max(0.0, (time.time_ns() - received) * 1e-9) if received > 0 else 0.0
        try:
            theta = self.picker.positions(msg)
        except MessageError as exc:
            with self._lock:
                self.dropped['joint_states'] += 1
            if isinstance(exc, NonFiniteJointStateError):  # a bad state stops the arm at once
                self._theta = (np.full(len(self.picker.names), np.nan), now)
            self.get_logger().warning(f'dropped joint_states: {exc}',
                                      throttle_duration_sec=1.0)
            return
        self._theta = (theta, now - min(age, 1.0))

    def _enter_callbacks_realtime(self) -> None:
        """SCHED_FIFO one below the loop for the thread running the callbacks: preempted by
        another process while holding the interpreter lock, it would stall the loop."""
        self._rt_timer.cancel()
        self.destroy_timer(self._rt_timer)
        priority = max(1, self.cfg.realtime_priority - 1)
        error = enter_realtime(priority)
        self._callbacks_realtime = error or f'SCHED_FIFO {priority}'
        if error:
            self.get_logger().warning(f'callbacks: {error}; running on with normal scheduling')
        else:
            self.get_logger().info(f'callbacks: SCHED_FIFO priority {priority}')

    def _on_cloud(self, msg: PointCloud2) -> None:
        built = self._receive(msg, 'obstacles', self.ctrl.observe)
        if built is not None:
            with self._lock:
                self._obstacles = built

    def _on_monitor(self, msg: PointCloud2) -> None:
        built = self._receive(msg, 'monitor', self.ctrl.observe_monitor)
        if built is not None:
            with self._lock:
                self._monitor = built

    def _receive(self, msg: PointCloud2, what: str,
                 observe: Callable[..., ObstacleSet]) -> ObstacleSet | None:
        """One cloud, grouped and indexed (and tracked, when escape or SSM is on) at its
        capture time: age, staleness and the tracker's time steps follow the camera. None:
        dropped (a stamp out of range, a malformed cloud), counted and logged."""
        now = time.monotonic()
        self._yield_until = now + _YIELD_BUDGET
        pause = self._yield_to_loop  # the loop runs between the pieces of this work
        pause()
        safety = self.cfg.safety
        captured = capture_time(stamp_to_ns(msg.header.stamp),
                                self.get_clock().now().nanoseconds, now,
                                safety.stamp_future_tolerance, safety.max_stamp_age)
        if captured.time is None:  # a clock out of step, or a bag without use_sim_time
            with self._lock:
                self.dropped['obstacle_stamp'] += 1
            self.get_logger().warning(f'dropped a {what} cloud: {captured.reason}',
                                      throttle_duration_sec=1.0)
            return None
        try:
            if msg.header.frame_id not in ('', self.base_frame):
                raise MessageError(f'frame {msg.header.frame_id!r} is not {self.base_frame!r}')
            points = cloud_to_xyz(msg)
        except MessageError as exc:
            with self._lock:
                self.dropped[what] += 1
            self.get_logger().warning(f'dropped a {what} cloud: {exc}',
                                      throttle_duration_sec=1.0)
            return None
        built = observe(points, captured.time, pause)
        self.cloud_ms.append((time.monotonic() - now) * 1e3)
        return built

    def _yield_to_loop(self) -> None:
        if time.monotonic() < self._yield_until:
            self.loop.yield_to_cycle(_PIECE)

    def _on_goal(self, msg: PoseStamped) -> None:
        position, quat, problem = goal_pose(msg, self.base_frame)
        if problem is not None:
            with self._lock:
                self.dropped['goal'] += 1
            self.get_logger().warning(f'dropped a goal pose: {problem}',
                                      throttle_duration_sec=1.0)
            return
        rotation = quaternion_to_matrix(quat)
        with self._lock:
            self._requests.append(('goal', position, rotation))
        self.get_logger().info(f'new goal {np.round(position, 4).tolist()}')

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response):
        with self._lock:
            self._requests.append(('pause' if request.data else 'resume',))
        response.success = True
        response.message = 'pausing' if request.data else 'resuming'
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response):
        with self._lock:
            self._requests.append(('halt',))
        response.success = True
        response.message = 'halting; ~/pause false resumes'
        self.get_logger().warning('halt requested')
        return response

    # the control thread ---------------------------------------------------------------------
    def _cycle(self, now: float) -> None:
        self._take_joint_state(now)
        theta = self._theta
        with self._lock:
            obstacles = self._obstacles
            monitor = self._monitor
            requests = list(self._requests)
            self._requests.clear()
        ctrl = self.ctrl
        for req in requests:
            if req[0] == 'goal':
                ctrl.set_goal(req[1], req[2])
            elif req[0] == 'pause':
                ctrl.pause()
            elif req[0] == 'resume':
                ctrl.resume()
            elif req[0] == 'halt':
                ctrl.halt()
        if theta is None:
            out = ctrl.step(None, obstacles, now, monitor=monitor)
        else:
            out = ctrl.step(theta[0], obstacles, now, theta[1], monitor)
        cmd = self._cmd
        cmd.data = array.array('d', out.u.tobytes())
        self.cmd_pub.publish(cmd)
        if obstacles is not None and obstacles is not self._used:
            self._used = obstacles
            self.capture_ms.append((time.monotonic() - obstacles.time) * 1e3)
        code = int(out.status)
        if code != self._last_status or now >= self._next_status:
            self.status_pub.publish(Int8(data=code))
            self._next_status = now + 1.0 / self.cfg.status_rate_hz
            what = (code, re.sub(r'[\d.]+', '#', out.reason))
            if code != self._last_status and now - self._logged.get(what, -1.0) > 0.5:
                # Every change is logged; one that flaps is said at most twice a second.
                self._logged[what] = now
                self.get_logger().info(f'status {out.status.name}'
                                       + (f' ({out.reason})' if out.reason else ''))
            self._last_status = code
        self._last_out = out
        ssm = out.ssm
        if ssm is not None and ssm.state is not self._ssm_state:
            # the monitor's own transitions, whatever status ranks above them
            self._ssm_state = ssm.state
            self.get_logger().info(f'monitor {ssm.state.name}: separation '
                                   f'{ssm.separation:.3f} m, S_p {ssm.protective_distance:.3f} m')
        if not self._realtime_said and self.cfg.realtime_priority > 0:
            self._realtime_said = True
            if self.loop.realtime_error:
                self.get_logger().warning(f'{self.loop.realtime_error}; running on with '
                                          'normal scheduling')
            else:
                self.get_logger().info(f'SCHED_FIFO priority {self.cfg.realtime_priority}')

    def _on_error(self, exc: BaseException) -> None:
        if not self.context.ok():
            return
        self.get_logger().error(f'control cycle failed: {exc!r}', throttle_duration_sec=1.0)
        # the zero below is the command the robot got: the next cycle's acceleration limit
        # starts from it, and the reference from the measured pose
        self.ctrl.command_failed()
        with contextlib.suppress(Exception):  # a failed cycle must not leave a command
            self.cmd_pub.publish(Float64MultiArray(data=[0.0] * self.ctrl.n))

    # diagnostics and markers (executor thread) ----------------------------------------------
    def _publish_diagnostics(self) -> None:
        out = self._last_out
        self._yield_until = time.monotonic() + _YIELD_BUDGET
        values = loop_values(self.loop, self.period * 1e3, self._callbacks_realtime,
                             self._yield_to_loop)
        with self._lock:
            values.update({f'dropped.{k}': v for k, v in self.dropped.items()})
            obstacles = self._obstacles
            monitor = self._monitor
        level, message = cycle_values(out, values)
        values.update(obstacle_values(list(self.cloud_ms), list(self.capture_ms), obstacles,
                                      monitor, time.monotonic()))
        tracked = monitor if self.ctrl.monitor_input else obstacles
        msg = diagnostics_array(level, message, values, out, self.ctrl.ssm is not None,
                                tracked if self.ctrl.tracker is not None else None,
                                self.get_clock().now().to_msg())
        self._yield_to_loop()
        self.diag_pub.publish(msg)

    def _publish_markers(self) -> None:
        out = self._last_out
        if out is None or out.frame is None:
            return
        self._yield_until = time.monotonic() + _YIELD_BUDGET
        self._yield_to_loop()
        markers = control_markers(out, self.ctrl.points.radii, self.base_frame,
                                  self.get_clock().now().to_msg(), self._yield_to_loop,
                                  self._seen_edges)
        self._yield_to_loop()
        self.marker_pub.publish(markers)

    def close(self) -> None:
        self.loop.stop()
        if self.context.ok():
            self.cmd_pub.publish(Float64MultiArray(data=[0.0] * self.ctrl.n))
        self._state_node.destroy_node()


def _never(_msg) -> None:  # the joint-state subscription is read by take, not callbacks
    raise AssertionError('the joint-state subscription must not be spun')


def main(args=None) -> int:
    return run(Controller, args)


if __name__ == '__main__':
    raise SystemExit(main())
