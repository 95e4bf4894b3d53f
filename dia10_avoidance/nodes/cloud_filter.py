"""cloud_filter: raw obstacle clouds -> the robot removed, only what is within reach.

Subscribes one or more raw clouds (``cloud_topics``, sensor_msgs/PointCloud2 in
robot.base_frame, e.g. from depth_ingest, one per camera) and ``joint_states`` (all robot
joints: the right arm and torso are in the picture too). For every cloud, at the joint
configuration of the cloud's stamp (joint states are buffered; interpolated between the
samples around the stamp, else the nearest within ``joint_state_tolerance``, else the
cloud is dropped and counted):

1. body removal (section V-B, Steps 1-6): spheres on every link (d = l / lambda,
   n_p = l/d + 1, r_s^2 = (d/2)^2 + r^2) or capsules (``method``), radii + ``padding``;
2. range of influence: points farther than ``influence_range`` from the padded body are
   dropped;
3. voxel-grid downsampling (``voxel_size``) and a cap (``max_points``, nearest kept).
4. with ``occlusion_depth`` > 0, the kept points cast occlusion shadows along the rays of
   their camera (``viewpoints``, core/perception/occlusion.py O1-O2), filtered with them again.

Publishes the obstacle points (PointCloud2 x y z float32, base frame, the source image's
stamp) on ``points_topic``, and, with ``monitor_range`` > 0, the speed and separation
monitor's input on ``monitor_topic``: the same body removal, points out to ``monitor_range``
on a coarse grid (``monitor_voxel_size``), capped at ``monitor_max_points`` (the nearest
kept; core/perception/monitor_cloud.py). With several inputs, each cloud is fused with the newest
filtered cloud of every other input not older than ``fusion_max_age``, and stamped with
the oldest capture among them. RViz markers of the
padded spheres or capsules go to ``markers_topic`` at ``markers_rate``; /diagnostics
(diagnostic_msgs/DiagnosticArray) reports points in, removed as body, removed as out of
range, capped, out, the processing time and every dropped input by reason (a malformed
cloud, a cloud in another frame, no joint state near the stamp, bad joint states).
"""

from __future__ import annotations

from functools import partial
import sys
import threading
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
import numpy as np
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState, PointCloud2
from visualization_msgs.msg import Marker, MarkerArray

from dia10_avoidance.core.config.perception import CloudFilterConfig
from dia10_avoidance.core.config.ranges import check_node_profile, params_files
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.perception.body_filter import BodyFilter
from dia10_avoidance.core.perception.body_geometry import BodyGeometry
from dia10_avoidance.core.perception.cloud_fusion import CloudFusion
from dia10_avoidance.core.perception.frame_counters import FrameCounters
from dia10_avoidance.core.perception.joint_buffer import NS, JointBuffer
from dia10_avoidance.core.perception.monitor_cloud import MonitorCloud
from dia10_avoidance.core.perception.occlusion import filter_with_shadows
from dia10_avoidance.io.messages import (
    JointPicker,
    MessageError,
    cloud_to_xyz,
    ns_to_stamp,
    read_cloud,
    stamp_to_ns,
    xyz_to_cloud,
)

from . import _blas_threads
from ._fastdds import prepare_for_large_data
from ._io_support import diagnostic_array, diagnostic_status
from ._params import declare_config
from ._robot import robot_model
from ._runner import run

REASONS = ('malformed', 'frame', 'no_joint_state')
# keep-last 5: a stall of up to ~4 frame periods (30 Hz) is absorbed instead of dropping
# frames; under sustained overload the oldest are dropped
_CLOUD_QOS = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
_JOINT_QOS = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)


class CloudFilter(Node):
    def __init__(self) -> None:
        super().__init__('cloud_filter')
        blas = _blas_threads.limit(1)  # small products: one thread (see _blas_threads)
        robot_cfg, cfg = declare_config(self, CloudFilterConfig)
        # its ranges against the controller's in the same profile (core/config/ranges.py)
        check_node_profile(params_files(sys.argv), 'cloud_filter', cfg)
        self.cfg: CloudFilterConfig = cfg
        self.frame_id = robot_cfg.base_frame
        model = robot_model(robot_cfg)
        self.filter = BodyFilter(model, cfg.method, robot_cfg.sphere_spacing, cfg.padding,
                                 cfg.influence_range, cfg.voxel_size, cfg.max_points)
        if cfg.occlusion_depth > 0.0 and not cfg.viewpoints:
            raise ConfigError('cloud_filter.viewpoints', [],
                              'x y z of the optical centre of each of the '
                              f'{len(cfg.cloud_topics)} cloud_topics cameras (base frame, m: '
                              'its depth_ingest camera_position) when occlusion_depth > 0')
        # occlusion shadows (core/perception/occlusion.py): one optical centre per input
        self.viewpoints = np.array(cfg.viewpoints, dtype=float).reshape(-1, 3)
        self.picker = JointPicker(robot_cfg.joints)
        self.q_index = model.joint_index(robot_cfg.joints)
        self.q_template = model.neutral()  # URDF joints not in robot.joints stay at zero
        self.buffer = JointBuffer(model.nq, cfg.joint_buffer_duration,
                                  cfg.joint_state_tolerance)
        self._buffer_lock = threading.Lock()
        self.counters = FrameCounters(REASONS)
        self._counters_lock = threading.Lock()  # cloud thread writes, diagnostics reads
        self.joint_states_in = 0
        self.joint_states_rejected = 0
        self.fusion = CloudFusion(len(cfg.cloud_topics), int(cfg.fusion_max_age * NS))
        # the monitor's coarse output out to monitor_range (core/perception/monitor_cloud.py)
        self.monitor = (MonitorCloud(model, cfg.method, robot_cfg.sphere_spacing, cfg.padding,
                                     cfg.monitor_range, cfg.monitor_voxel_size,
                                     cfg.monitor_max_points)
                        if cfg.monitor_range > 0.0 else None)
        self.monitor_fusion = CloudFusion(len(cfg.cloud_topics), int(cfg.fusion_max_age * NS))
        self.geometry: BodyGeometry | None = None
        self.geometry_stamp = None
        self.pub = self.create_publisher(PointCloud2, cfg.points_topic, QoSProfile(depth=5))
        self.monitor_pub = (self.create_publisher(PointCloud2, cfg.monitor_topic,
                                                  QoSProfile(depth=5))
                            if self.monitor is not None else None)
        self.marker_pub = self.create_publisher(MarkerArray, cfg.markers_topic, 2)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        # One executor thread: a cloud callback first takes every joint state waiting in the
        # middleware (_drain_joints), so the buffer is current however long the previous
        # cloud took, without a second thread contending for the GIL.
        self.joints_sub = self.create_subscription(JointState, cfg.joint_states_topic,
                                                   self._on_joints, _JOINT_QOS)
        # Clouds are taken serialized and read in place (_messages.read_cloud): a raw
        # 640 x 480 cloud is megabytes, and the Python message would be two more copies.
        for source, topic in enumerate(cfg.cloud_topics):
            self.create_subscription(PointCloud2, topic, partial(self._on_cloud, source),
                                     _CLOUD_QOS, raw=True)
        self.create_timer(cfg.diagnostics_period, self._publish_diagnostics)
        if cfg.markers_rate > 0:
            self.create_timer(1.0 / cfg.markers_rate, self._publish_markers)
        inputs = ', '.join(self.resolve_topic_name(t) for t in cfg.cloud_topics)
        self.get_logger().info(
            f'{inputs} -> {self.resolve_topic_name(cfg.points_topic)}: {cfg.method} '
            f'({len(self.filter.geometry(model.neutral()))} elements), padding '
            f'{cfg.padding:g} m, influence {cfg.influence_range:g} m, voxel '
            f'{cfg.voxel_size:g} m, cap {cfg.max_points}'
            + (f', occlusion shadows {cfg.occlusion_depth:g} m' if cfg.occlusion_depth > 0.0
               else '') + f'; BLAS {blas}')

    # inputs -------------------------------------------------------------------------------
    def _on_joints(self, msg: JointState) -> None:
        self.joint_states_in += 1
        try:
            positions = self.picker.positions(msg)
        except MessageError as exc:
            self.joint_states_rejected += 1
            self.get_logger().warning(f'dropped a joint state: {exc}',
                                      throttle_duration_sec=1.0)
            return
        q = self.q_template.copy()
        q[self.q_index] = positions
        with self._buffer_lock:
            self.buffer.push(stamp_to_ns(msg.header.stamp), q)

    def _drain_joints(self) -> None:
        """Take the joint states waiting in the middleware now (before their callbacks)."""
        sub = self.joints_sub
        with sub.handle:
            for _ in range(_JOINT_QOS.depth):
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    return
                self._on_joints(taken[0])

    def _drop(self, reason: str, text: str) -> None:
        with self._counters_lock:
            self.counters.drop(reason, text)
        self.get_logger().warning(f'dropped a cloud ({reason}): {text}',
                                  throttle_duration_sec=1.0)

    def _on_cloud(self, source: int, serialized: bytes) -> None:
        t0 = time.perf_counter()
        now = self.get_clock().now().nanoseconds
        with self._counters_lock:
            self.counters.received()
        try:
            msg = read_cloud(serialized)
        except MessageError as exc:
            self._drop('malformed', str(exc))
            return
        if msg.header.frame_id != self.frame_id:
            self._drop('frame', f'cloud in frame {msg.header.frame_id!r}, expected '
                       f'{self.frame_id!r} (no TF lookup is done)')
            return
        try:
            # a view of the serialized buffer; the compiled filter skips non-finite points
            # itself (one pass over the cloud less)
            points = cloud_to_xyz(msg, copy=False, finite=not self.filter.kernel)
        except MessageError as exc:
            self._drop('malformed', str(exc))
            return
        stamp = stamp_to_ns(msg.header.stamp)
        self._drain_joints()
        with self._buffer_lock:
            found = self.buffer.lookup(stamp)
            newest = self.buffer.newest_stamp
        if found is None:
            age = 'no joint state received' if newest is None else \
                f'newest joint state {(stamp - newest) / NS:+.3f} s from the stamp'
            self._drop('no_joint_state', f'no joint state within '
                       f'{self.cfg.joint_state_tolerance:g} s of the cloud stamp ({age})')
            return
        geometry = self.filter.geometry(found.q)
        if self.cfg.occlusion_depth > 0.0:
            result = filter_with_shadows(self.filter, points, geometry, self.viewpoints[source],
                                         self.cfg.occlusion_depth, self.cfg.occlusion_step)
        else:
            result = self.filter.apply(points, geometry)
        out = result.points
        out_stamp = msg.header.stamp
        if self.fusion.sources > 1:
            others = self.fusion.update(source, stamp, out)
            if others:  # overlapping views merge in the voxel grid; cap again
                out = self.filter.apply(np.concatenate([out, *others]), geometry).points
                out_stamp = ns_to_stamp(self.fusion.oldest_ns)  # its oldest input's capture
        self.pub.publish(xyz_to_cloud(out, self.frame_id, out_stamp))
        monitored = self._publish_monitor(source, stamp, points, geometry, msg.header.stamp)
        self.geometry, self.geometry_stamp = geometry, msg.header.stamp
        c = result.counts
        with self._counters_lock:
            self.counters.published(
                (time.perf_counter() - t0) * 1e3, (now - stamp) / 1e6,
                points_in=c.points_in, body=c.body,
                out_of_range=c.out_of_range, capped=c.capped, points_out=out.shape[0],
                monitor_points_out=monitored, pose_offset_s=found.offset_s)

    def _publish_monitor(self, source: int, stamp: int, points: np.ndarray, geometry,
                         msg_stamp) -> int:
        """The monitor's output of one cloud (fused as the fields' points are); its count."""
        if self.monitor is None:
            return 0
        out = self.monitor.apply(points, geometry).points
        if self.monitor_fusion.sources > 1:
            others = self.monitor_fusion.update(source, stamp, out)
            if others:
                out = self.monitor.apply(np.concatenate([out, *others]), geometry).points
                msg_stamp = ns_to_stamp(self.monitor_fusion.oldest_ns)
        self.monitor_pub.publish(xyz_to_cloud(out, self.frame_id, msg_stamp))
        return int(out.shape[0])

    # outputs ------------------------------------------------------------------------------
    def _publish_markers(self) -> None:
        geometry = self.geometry
        if geometry is None:
            return
        stamp = self.geometry_stamp or ns_to_stamp(0)
        markers = []

        def marker(kind: int, ns: str, position, radius: float, length: float = 0.0,
                   quat=(0.0, 0.0, 0.0, 1.0)) -> Marker:
            m = Marker(type=kind, action=Marker.ADD, ns=ns, id=len(markers))
            m.header.frame_id = self.frame_id
            m.header.stamp = stamp
            m.pose.position = Point(x=float(position[0]), y=float(position[1]),
                                    z=float(position[2]))
            (m.pose.orientation.x, m.pose.orientation.y, m.pose.orientation.z,
             m.pose.orientation.w) = (float(v) for v in quat)
            m.scale.x = m.scale.y = 2.0 * float(radius)
            m.scale.z = float(length) if kind == Marker.CYLINDER else 2.0 * float(radius)
            m.color.r, m.color.g, m.color.b, m.color.a = 0.2, 0.6, 1.0, 0.35
            m.lifetime = Duration(sec=1)
            markers.append(m)
            return m

        if geometry.method == 'spheres':
            for centre, r in zip(geometry.a, geometry.radii, strict=True):
                marker(Marker.SPHERE, 'body_spheres', centre, r)
        else:
            centres, quats, lengths = geometry.poses()
            for k, r in enumerate(geometry.radii):
                if lengths[k] > 0:
                    marker(Marker.CYLINDER, 'body_capsules', centres[k], r, lengths[k],
                           quats[k])
                ends = (geometry.a[k], geometry.b[k]) if lengths[k] > 0 else (geometry.a[k],)
                for end in ends:
                    marker(Marker.SPHERE, 'body_capsules', end, r)
        self.marker_pub.publish(MarkerArray(markers=markers))

    def _publish_diagnostics(self) -> None:
        with self._counters_lock:
            level, message, values = self.counters.report(self.cfg.diagnostics_period)
        with self._buffer_lock:
            out_of_order, resets = self.buffer.out_of_order, self.buffer.resets
        values += [('joint_states_in', str(self.joint_states_in)),
                   ('joint_states_rejected', str(self.joint_states_rejected)),
                   ('joint_states_out_of_order', str(out_of_order)),
                   ('joint_buffer_resets', str(resets))]
        status = diagnostic_status(f'{self.get_fully_qualified_name()}: body filter',
                                   self.frame_id, level, message, dict(values))
        self.diag_pub.publish(diagnostic_array(self, status))


def main(args=None) -> int:
    prepare_for_large_data()  # before rclpy.init
    return run(CloudFilter, args)


if __name__ == '__main__':
    raise SystemExit(main())
