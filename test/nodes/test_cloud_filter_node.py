"""cloud_filter (with depth_ingest) as real processes: a rendered arm + box in, the box out;
bad clouds and stale or malformed joint states dropped and reported; fusion; markers."""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
import pytest
from ros_harness import PROFILE
from sensor_msgs.msg import CameraInfo, Image, JointState, PointCloud2, PointField
from visualization_msgs.msg import Marker, MarkerArray

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.robot import DIA10_JOINTS, DIA10_START
from dia10_avoidance.core.model.body import point_segment_distance, sphere_layout
from dia10_avoidance.io.messages import (
    cloud_to_xyz,
    joint_state,
    ns_to_stamp,
    stamp_to_ns,
    xyz_to_cloud,
)
from dia10_avoidance.sim.depth_render import Box, DepthCamera, robot_primitives, to_16uc1

pytestmark = pytest.mark.ros
# The shipped profile's padding: the nodes run with config/dia10.yaml.
PADDING = load_profile(PROFILE)['cloud_filter'].padding

# A box in front of the arm, below the hand (0.11 m from the nearest link, 0.2 m from the
# tool at p0 = [0.816, 0.656, 1.337] m): inside the range of influence (0.6 m), between the
# arm and the camera, fully in view of the 320 x 240 Kinect.
BOX = Box((0.95, 0.3, 0.85), (1.15, 0.55, 1.2))
# Another box 0.9-1.0 m from the body: beyond the range of influence, within the monitor's.
FAR = Box((1.25, -0.45, 0.9), (1.35, -0.25, 1.3))


def _box_distance(points: np.ndarray, box: Box = BOX) -> np.ndarray:
    lo, hi = np.array(box.lower), np.array(box.upper)
    outside = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    return np.linalg.norm(outside, axis=1)


def _body_distance(robot, q, points: np.ndarray) -> np.ndarray:
    """Distance from each point to the surface of the nearest URDF collision shape."""
    a, b, radii = robot.shape_segments(q)
    return (point_segment_distance(points.astype(float), a, b) - radii[None]).min(axis=1)


def _camera_info(cam: DepthCamera) -> CameraInfo:
    m = cam.model
    info = CameraInfo(width=m.width, height=m.height, distortion_model='plumb_bob')
    info.k = [m.fx, 0.0, m.cx, 0.0, m.fy, m.cy, 0.0, 0.0, 1.0]
    info.p = [m.fx, 0.0, m.cx, 0.0, 0.0, m.fy, m.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    info.header.frame_id = 'camera_depth_optical_frame'
    return info


def _image(depth_mm: np.ndarray) -> Image:
    h, w = depth_mm.shape
    msg = Image(height=h, width=w, encoding='16UC1', is_bigendian=0, step=2 * w)
    msg.data = depth_mm.astype('<u2').tobytes()
    msg.header.frame_id = 'camera_depth_optical_frame'
    return msg


def _diag_value(msg: DiagnosticArray, key: str) -> str | None:
    for status in msg.status:
        if 'body filter' in status.name:
            for kv in status.values:
                if kv.key == key:
                    return kv.value
    return None


# Retried once: its deadlines (a 100 ms robot timeout, start-up waits, a stream's
# rate) can be missed when the 2-core machine stalls a process; the failures seen
# passed when run again.
@pytest.mark.flaky(reruns=1)
def test_synthetic_arm_and_box_leave_the_box_and_nothing_of_the_arm(ros, robot):
    q = robot.neutral()
    q[robot.joint_index(DIA10_JOINTS)] = DIA10_START
    cam = DepthCamera.kinect(320)  # the default extrinsics of config/dia10.yaml
    depth = cam.render([*robot_primitives(robot, q), BOX, FAR])
    image, info = _image(to_16uc1(depth, 0.8, 4.0)), _camera_info(cam)

    raw = ros.subscribe(PointCloud2, 'obstacles/cloud_raw')
    out = ros.subscribe(PointCloud2, 'obstacles/points')
    monitor = ros.subscribe(PointCloud2, 'obstacles/monitor')
    markers = ros.subscribe(MarkerArray, 'obstacles/body_markers')
    image_pub = ros.publisher(Image, 'camera/depth/image_raw')
    info_pub = ros.publisher(CameraInfo, 'camera/depth/camera_info')
    joints_pub = ros.publisher(JointState, 'joint_states')
    ros.start('depth_ingest')
    ros.start('cloud_filter')

    def joints() -> None:
        joints_pub.publish(joint_state(DIA10_JOINTS, DIA10_START,
                                       ros.node.get_clock().now().to_msg()))

    def frame() -> None:
        stamp = ros.node.get_clock().now().to_msg()
        info.header.stamp = image.header.stamp = stamp
        info_pub.publish(info)
        image_pub.publish(image)

    ros.node.create_timer(0.02, joints)
    ros.node.create_timer(0.1, frame)
    msg = out.wait(lambda m: m.width > 0, timeout=60.0, what='obstacle points')
    assert msg.header.frame_id == 'base_link'
    points = cloud_to_xyz(msg)
    # the box is there: the face towards the camera is covered
    assert points.shape[0] > 50
    assert np.all(_box_distance(points) < 0.005)
    front = points[np.abs(points[:, 0] - BOX.upper[0]) < 0.005]
    assert np.ptp(front[:, 1]) > 0.2 and np.ptp(front[:, 2]) > 0.3
    # ... and nothing of the arm, which was in the raw cloud
    assert np.all(_body_distance(robot, q, points) > PADDING)
    raw_points = cloud_to_xyz(raw.wait(lambda m: m.width > 0, timeout=10.0))
    assert np.sum(_body_distance(robot, q, raw_points) < 0.005) > 500
    # the output keeps the stamp of its source image
    assert stamp_to_ns(msg.header.stamp) in {stamp_to_ns(m.header.stamp)
                                             for m in raw.messages}
    # the monitor's output: both boxes (the far one too), coarse, nothing of the arm
    seen = monitor.wait(lambda m: m.width > 0, timeout=10.0, what='monitor points')
    wide = cloud_to_xyz(seen)
    near_box, far_box = _box_distance(wide) < 0.005, _box_distance(wide, FAR) < 0.005
    assert far_box.sum() > 10 and near_box.sum() > 10 and np.all(near_box | far_box)
    assert near_box.sum() < points.shape[0]  # 5 cm cells, not 2 cm
    assert np.all(_body_distance(robot, q, wide) > PADDING)
    assert stamp_to_ns(seen.header.stamp) in {stamp_to_ns(m.header.stamp)
                                              for m in raw.messages}
    # markers: one sphere per element of Steps 3-5, radius r_s + padding
    layout = sphere_layout(robot.shapes, 0.1)
    array = markers.wait(lambda m: len(m.markers) > 0, timeout=10.0, what='markers')
    assert len(array.markers) == len(layout)
    assert all(m.type == Marker.SPHERE for m in array.markers)
    np.testing.assert_allclose(sorted(m.scale.x / 2 for m in array.markers),
                               sorted(layout.radii + PADDING), atol=1e-9)


def _until(action, recorder, predicate, what: str, timeout: float = 20.0):
    """Repeat ``action`` until ``recorder`` holds a message satisfying ``predicate``: the
    first messages to a best-effort reader can be lost while discovery completes."""
    deadline = time.monotonic() + timeout
    while True:
        action()
        try:
            return recorder.wait(predicate, timeout=0.5, what=what)
        except TimeoutError:
            if time.monotonic() > deadline:
                raise


# Retried up to twice (load-sensitive: five topics and diagnostics on 2 cores).
@pytest.mark.flaky(reruns=2)
def test_bad_clouds_and_joint_states_are_dropped_reported_and_fusion_works(ros, robot):
    pad = PADDING
    profile = ros.profile({'cloud_filter': {
        'cloud_topics': ['cam_a/cloud', 'cam_b/cloud'], 'diagnostics_period': 0.2,
        'method': 'capsules', 'fusion_max_age': 2.0, 'padding': pad}})
    diags = ros.subscribe(DiagnosticArray, '/diagnostics')
    out = ros.subscribe(PointCloud2, 'obstacles/points')
    markers = ros.subscribe(MarkerArray, 'obstacles/body_markers')
    pub_a = ros.publisher(PointCloud2, 'cam_a/cloud')
    pub_b = ros.publisher(PointCloud2, 'cam_b/cloud')
    joints_pub = ros.publisher(JointState, 'joint_states')
    proc = ros.start('cloud_filter', params_file=profile)
    clock = ros.node.get_clock()

    def value(key: str) -> int:
        last = diags.last
        return int(_diag_value(last, key) or 0) if last is not None else 0

    def counted(action, key: str) -> None:
        diags.wait(timeout=30.0, what='diagnostics')
        before = value(key)
        _until(action, diags, lambda m: int(_diag_value(m, key) or 0) > before, key)

    q = robot.neutral()
    q[robot.joint_index(DIA10_JOINTS)] = DIA10_START
    tool = robot.compute(q, jacobians=False).tool_position
    near_a = (tool + np.array([0.25, 0.0, 0.0])).reshape(1, 3)  # within the range of influence
    near_b = (tool + np.array([0.0, 0.0, 0.3])).reshape(1, 3)

    def cloud(points, frame='base_link', stamp=None):
        return xyz_to_cloud(points, frame, stamp or clock.now().to_msg())

    # no joint state received yet
    counted(lambda: pub_a.publish(cloud(near_a)), 'dropped.no_joint_state')
    # a cloud in another frame
    counted(lambda: pub_a.publish(cloud(near_a, 'camera_link')), 'dropped.frame')
    # malformed: no z field; data shorter than width x point_step
    bad = cloud(near_a)
    bad.fields = [PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1),
                  PointField(name='y', offset=4, datatype=PointField.FLOAT32, count=1)]
    counted(lambda: pub_a.publish(bad), 'dropped.malformed')
    short = cloud(np.zeros((4, 3)))
    short.data = bytes(12)
    counted(lambda: pub_b.publish(short), 'dropped.malformed')
    # joint states lacking joints are rejected
    counted(lambda: joints_pub.publish(joint_state(DIA10_JOINTS[:8], DIA10_START[:8],
                                                   clock.now().to_msg())),
            'joint_states_rejected')
    # a joint state 0.5 s older than the cloud is not close enough
    now = stamp_to_ns(clock.now().to_msg())
    counted(lambda: joints_pub.publish(joint_state(DIA10_JOINTS, DIA10_START,
                                                   ns_to_stamp(now - 500_000_000))),
            'joint_states_in')
    counted(lambda: pub_a.publish(cloud(near_a, stamp=ns_to_stamp(now))),
            'dropped.no_joint_state')
    assert out.messages == []
    assert proc.alive()

    # fusion, with joint states flowing: camera B's points, then camera A's
    ros.node.create_timer(0.02, lambda: joints_pub.publish(
        joint_state(DIA10_JOINTS, DIA10_START, clock.now().to_msg())))
    def posed(stamp) -> None:
        # The pose at the clouds' stamp, and its arrival seen on /diagnostics, before the
        # clouds: joint states and clouds are separate topics with no order between them.
        counted(lambda: joints_pub.publish(joint_state(DIA10_JOINTS, DIA10_START, stamp)),
                'joint_states_in')

    stamps = []  # every cloud's stamp: a fused cloud carries its oldest input's

    def publish_b():
        stamps.append(clock.now().to_msg())
        posed(stamps[-1])
        pub_b.publish(cloud(near_b, stamp=stamps[-1]))

    first = _until(publish_b, out, lambda m: m.width > 0, 'camera B points')
    np.testing.assert_allclose(cloud_to_xyz(first), near_b, atol=1e-6)

    def publish_a():
        # B again too, so a fresh view of B is there to fuse with (fusion_max_age) even when
        # the first tries are lost to a best-effort reader under load (then the fusion takes
        # an earlier B, and the fused stamp is that B's).
        stamps.append(clock.now().to_msg())
        posed(stamps[-1])
        pub_b.publish(cloud(near_b, stamp=stamps[-1]))
        pub_a.publish(cloud(near_a, stamp=stamps[-1]))

    fused = _until(publish_a, out, lambda m: m.width == 2, 'fused points')
    assert stamp_to_ns(fused.header.stamp) in {stamp_to_ns(s) for s in stamps}
    got = cloud_to_xyz(fused)
    got = got[np.argsort(got[:, 2])]
    np.testing.assert_allclose(got, np.vstack([near_a, near_b]), atol=1e-6)
    # the figures of the last frame and the processing time are on /diagnostics
    report = diags.wait(lambda m: _diag_value(m, 'last.points_out') == '2', timeout=10.0,
                        what='diagnostics of the fused frame')
    assert _diag_value(report, 'last.points_in') == '1'
    assert _diag_value(report, 'last.body') == '0'
    assert _diag_value(report, 'last.out_of_range') == '0'
    assert float(_diag_value(report, 'processing_ms.p50')) > 0.0
    # capsule markers: a cylinder per link with length, spheres at the ends
    array = markers.wait(lambda m: len(m.markers) > 0, timeout=10.0, what='markers')
    lengths = [s.length for s in robot.shapes]
    cylinders = [m for m in array.markers if m.type == Marker.CYLINDER]
    assert len(cylinders) == sum(1 for length in lengths if length > 0)
    assert len(array.markers) == len(cylinders) + sum(2 if length > 0 else 1
                                                      for length in lengths)
    assert sorted(round(m.scale.z, 6) for m in cylinders) == sorted(
        round(length, 6) for length in lengths if length > 0)
    assert math.isclose(min(m.scale.x for m in array.markers),
                        2 * (min(s.radius for s in robot.shapes) + pad))
    assert proc.alive()
    assert 'dropped a cloud' in proc.output()


def test_occlusion_shadows_from_each_cameras_viewpoint(ros, robot):
    """occlusion_depth > 0 (core/perception/occlusion.py): one point 0.3 m in front of the tool,
    seen by the Kinect, comes out with its shadow (0.04 m apart along the ray away from the
    camera, up to the padded body, none of it inside); without
    viewpoints the node refuses to start and names the parameter."""
    bad = ros.profile({'cloud_filter': {'occlusion_depth': 0.4}})
    refused = ros.start('cloud_filter', params_file=bad)
    assert refused.wait(timeout=60.0) == 2
    assert "'cloud_filter.viewpoints'" in refused.output()

    kinect = np.array([2.25, 0.0, 0.96])
    profile = ros.profile({'cloud_filter': {
        'occlusion_depth': 0.4, 'occlusion_step': 0.04, 'viewpoints': kinect.tolist(),
        'padding': PADDING}})
    out = ros.subscribe(PointCloud2, 'obstacles/points')
    pub = ros.publisher(PointCloud2, 'obstacles/cloud_raw')
    joints_pub = ros.publisher(JointState, 'joint_states')
    ros.start('cloud_filter', params_file=profile)
    clock = ros.node.get_clock()
    q = robot.neutral()
    q[robot.joint_index(DIA10_JOINTS)] = DIA10_START
    tool = robot.compute(q, jacobians=False).tool_position
    u = (tool - kinect) / np.linalg.norm(tool - kinect)
    seen = (tool - 0.3 * u).reshape(1, 3)
    ros.node.create_timer(0.02, lambda: joints_pub.publish(
        joint_state(DIA10_JOINTS, DIA10_START, clock.now().to_msg())))

    def publish() -> None:
        pub.publish(xyz_to_cloud(seen, 'base_link', clock.now().to_msg()))

    msg = _until(publish, out, lambda m: m.width > 1, 'shadowed points', timeout=60.0)
    got = cloud_to_xyz(msg).astype(float)
    along = (got - seen) @ u
    assert np.abs(got - seen - along[:, None] * u).max() < 0.011  # on the ray (2 cm voxels)
    assert along.min() > -0.011 and along.max() < 0.4 + 0.011
    assert got.shape[0] >= 4 and along.max() > 0.1
    assert np.all(_body_distance(robot, q, got) > PADDING - 1e-6)
    # the shadow stops where it enters the padded body (its next point would be inside)
    after = seen + (along.max() + 0.04) * u
    assert _body_distance(robot, q, after)[0] <= PADDING
