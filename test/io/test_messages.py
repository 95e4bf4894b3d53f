"""PointCloud2 <-> (k x 3) float32 arrays (io/messages.py): what goes in comes out,
through the middleware's own serialisation too; bad layouts are refused."""

from __future__ import annotations

import array

from builtin_interfaces.msg import Time
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import PointCloud2, PointField

from dia10_avoidance.io.messages import MessageError, cloud_to_xyz, read_cloud, xyz_to_cloud


@pytest.mark.parametrize('count', [0, 1, 5000])
def test_a_cloud_survives_serialisation_bit_for_bit(count):
    pts = np.random.default_rng(count).normal(size=(count, 3)).astype(np.float32)
    msg = xyz_to_cloud(pts, 'base_link', Time(sec=3, nanosec=7))
    assert isinstance(msg.data, array.array) and msg.data.typecode == 'B'
    assert (msg.width, msg.height, msg.point_step, msg.row_step) == (count, 1, 12, 12 * count)
    back = deserialize_message(serialize_message(msg), PointCloud2)
    assert back.header.frame_id == 'base_link' and back.header.stamp.nanosec == 7
    np.testing.assert_array_equal(cloud_to_xyz(back), pts)
    np.testing.assert_array_equal(cloud_to_xyz(back, copy=False), pts)


def test_float64_and_strided_input_is_written_as_float32():
    pts = np.arange(30, dtype=np.float64).reshape(10, 3)[::2]
    np.testing.assert_array_equal(cloud_to_xyz(xyz_to_cloud(pts, 'b', Time())),
                                  pts.astype(np.float32))


def test_a_view_is_read_only_and_a_copy_is_independent():
    pts = np.ones((4, 3), np.float32)
    msg = xyz_to_cloud(pts, 'b', Time())
    view = cloud_to_xyz(msg, copy=False)
    with pytest.raises(ValueError):
        view[0, 0] = 2.0
    copied = cloud_to_xyz(msg)
    copied[0, 0] = 2.0
    assert cloud_to_xyz(msg)[0, 0] == 1.0


def test_rows_with_nan_or_inf_are_left_out():
    pts = np.arange(15, dtype=np.float32).reshape(5, 3)
    pts[1, 2] = np.nan
    pts[3, 0] = -np.inf
    for copy in (True, False):
        got = cloud_to_xyz(xyz_to_cloud(pts, 'b', Time()), copy=copy)
        np.testing.assert_array_equal(got, pts[[0, 2, 4]])


def test_other_layouts_are_read_or_refused():
    msg = PointCloud2(height=1, width=2, point_step=16, row_step=32, is_dense=True)
    msg.fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1)
                  for n, o in (('z', 0), ('x', 4), ('y', 8))]
    msg.data = array.array('B', np.array([[3, 1, 2, 9], [6, 4, 5, 9]], '<f4').tobytes())
    np.testing.assert_array_equal(cloud_to_xyz(msg), [[1, 2, 3], [4, 5, 6]])
    msg.data = msg.data[:20]
    with pytest.raises(MessageError, match='data holds'):
        cloud_to_xyz(msg)
    msg.fields = msg.fields[:2]
    with pytest.raises(MessageError, match='lacks x, y, z'):
        cloud_to_xyz(msg)


def test_a_cloud_that_reads_the_points_buffer_serialises_the_same():
    pts = np.random.default_rng(4).normal(size=(500, 3)).astype(np.float32)
    stamp = Time(sec=5, nanosec=11)
    shared = deserialize_message(
        serialize_message(xyz_to_cloud(pts, 'base_link', stamp, copy=False)), PointCloud2)
    own = deserialize_message(serialize_message(xyz_to_cloud(pts, 'base_link', stamp)),
                              PointCloud2)
    assert shared == own  # every field, the data bytes included
    np.testing.assert_array_equal(cloud_to_xyz(shared), pts)


@pytest.mark.parametrize('count', [0, 1, 1000])
def test_a_serialized_cloud_is_read_as_the_middleware_reads_it(count):
    rng = np.random.default_rng(count)
    pts = rng.normal(size=(count, 3)).astype(np.float32)
    msg = xyz_to_cloud(pts, 'a_frame', Time(sec=-3, nanosec=999))
    raw = read_cloud(serialize_message(msg))
    back = deserialize_message(serialize_message(msg), PointCloud2)
    assert raw.header.frame_id == back.header.frame_id
    assert raw.header.stamp == back.header.stamp
    for name in ('height', 'width', 'is_bigendian', 'point_step', 'row_step', 'is_dense'):
        assert getattr(raw, name) == getattr(back, name), name
    assert [(f.name, f.offset, f.datatype, f.count) for f in raw.fields] == [
        (f.name, f.offset, f.datatype, f.count) for f in back.fields]
    assert bytes(raw.data) == bytes(back.data)
    np.testing.assert_array_equal(cloud_to_xyz(raw, copy=False), pts)
    np.testing.assert_array_equal(cloud_to_xyz(raw), pts)


def test_other_serialized_layouts_are_read_and_truncated_ones_refused():
    msg = PointCloud2(height=2, width=3, point_step=16, row_step=48, is_dense=False)
    msg.header.frame_id = 'odd_length_name'
    msg.fields = [PointField(name=n, offset=o, datatype=PointField.FLOAT32, count=1)
                  for n, o in (('rgb', 12), ('x', 0), ('y', 4), ('z', 8))]
    pts = np.arange(24, dtype='<f4').reshape(6, 4)
    msg.data = pts.tobytes()
    blob = serialize_message(msg)
    raw = read_cloud(blob)
    assert [f.name for f in raw.fields] == ['rgb', 'x', 'y', 'z'] and raw.height == 2
    np.testing.assert_array_equal(cloud_to_xyz(raw), pts[:, :3])
    for cut in (0, 3, 20, len(blob) // 2, len(blob) - 1):
        with pytest.raises(MessageError):
            read_cloud(blob[:cut])
    with pytest.raises(MessageError):
        read_cloud(b'\x07' + blob[1:])


def test_cloud_to_xyz_can_leave_non_finite_points_in():
    pts = np.array([[0.0, 1.0, 2.0], [np.nan, 0.0, 0.0], [1.0, np.inf, 0.0]],
                   dtype=np.float32)
    msg = xyz_to_cloud(pts, 'b', Time())
    np.testing.assert_array_equal(cloud_to_xyz(msg), pts[:1])
    np.testing.assert_array_equal(cloud_to_xyz(msg, copy=False, finite=False), pts)


def test_joint_picker_tells_a_non_finite_state_from_a_malformed_one():
    """A NaN position is a NonFiniteJointStateError (the controller stops at once); a missing
    joint is only malformed, whatever its name says (no text search)."""
    from dia10_avoidance.io.messages import JointPicker, NonFiniteJointStateError, joint_state

    picker = JointPicker(['a', 'infinite_b'])
    with pytest.raises(NonFiniteJointStateError):
        picker.positions(joint_state(['a', 'infinite_b'], np.array([0.0, np.nan]), Time()))
    with pytest.raises(MessageError) as missing:
        picker.positions(joint_state(['a'], np.array([0.0]), Time()))
    assert not isinstance(missing.value, NonFiniteJointStateError)
    assert 'finite' in str(missing.value)  # the name is in the text: the old test misread it
    np.testing.assert_array_equal(
        picker.positions(joint_state(['infinite_b', 'a'], np.array([2.0, 1.0]), Time())),
        [1.0, 2.0])
