"""Messages <-> numpy arrays (no maths here).

PointCloud2 clouds are unorganised (height 1), little-endian, with float32 fields
x, y, z at offsets 0, 4, 8 (point_step 12 when written by this package; any point_step
and extra fields are accepted on input).

:func:`read_cloud` reads a PointCloud2 straight from its serialized form (CDR, what a
subscription created with ``raw=True`` hands over), without building the Python message:
for a multi-megabyte cloud that saves the middleware's deserialization and two copies of
the data.
"""

from __future__ import annotations

import array
from collections.abc import Sequence
from dataclasses import dataclass
import struct

from builtin_interfaces.msg import Time
import numpy as np
from sensor_msgs.msg import JointState, PointCloud2, PointField
from std_msgs.msg import Header

_XYZ_FIELDS = [
    PointField(name='x', offset=0, datatype=PointField.FLOAT32, count=1),
    PointField(name='y', offset=4, datatype=PointField.FLOAT32, count=1),
    PointField(name='z', offset=8, datatype=PointField.FLOAT32, count=1),
]


class MessageError(ValueError):
    """A message that cannot be used as it is; the text says why."""


class NonFiniteJointStateError(MessageError):
    """A joint state whose picked positions are not all finite: a sensor or driver fault,
    which stops the arm at once (unlike a malformed message, which is only dropped)."""


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def xyz_to_cloud(points: np.ndarray, frame_id: str, stamp: Time,
                 copy: bool = True) -> PointCloud2:
    """An unorganised PointCloud2 (x, y, z float32) from a (k x 3) array.

    With ``copy=False`` (for a message that is published at once and then dropped) the
    message's data is the points' own buffer, no copy: publishing reads any buffer, so the
    one copy made is the middleware's. Do not change ``points`` before the publish returns,
    and do not read ``msg.data`` of such a message as an array.array: it is a numpy array.
    """
    pts = np.ascontiguousarray(points, dtype='<f4').reshape(-1, 3)
    msg = PointCloud2()
    msg.header = Header(frame_id=frame_id, stamp=stamp)
    msg.height = 1
    msg.width = pts.shape[0]
    msg.fields = _XYZ_FIELDS
    msg.is_bigendian = False
    msg.point_step = 12
    msg.row_step = 12 * pts.shape[0]
    msg.is_dense = True
    if not copy:
        # the message's conversion for publishing takes any object with the buffer
        # protocol (PyObject_GetBuffer, then one copy into the outgoing message)
        msg._data = pts.reshape(-1).view(np.uint8)
        return msg
    # One copy of the points: array.array('B') filled from the array's buffer. The setter
    # would copy an array.array once more (and check a bytes object element by element
    # with ROS_PYTHON_CHECK_FIELDS=1), so the checked field is set directly: it is exactly
    # what the setter stores, an array.array of type 'B'.
    data = array.array('B')
    data.frombytes(memoryview(pts.reshape(-1)).cast('B'))
    msg._data = data
    return msg


@dataclass(frozen=True)
class CloudHeader:
    frame_id: str
    stamp: Time


@dataclass(frozen=True)
class CloudField:
    name: str
    offset: int
    datatype: int
    count: int


@dataclass(frozen=True)
class SerializedCloud:
    """The fields of a sensor_msgs/PointCloud2 read from its CDR form; ``data`` is a
    read-only view of the serialized buffer (no copy). :func:`cloud_to_xyz` takes it as it
    takes a PointCloud2."""

    header: CloudHeader
    height: int
    width: int
    fields: tuple[CloudField, ...]
    is_bigendian: bool
    point_step: int
    row_step: int
    data: memoryview
    is_dense: bool


def read_cloud(buffer: bytes) -> SerializedCloud:
    """A PointCloud2 from its serialized form (CDR: the 4-byte encapsulation header, then
    the fields in order, each aligned to its size counted from the end of that header).

    Raises MessageError for a buffer that is not a whole PointCloud2.
    """
    view = memoryview(buffer).cast('B')
    if len(view) < 4 or view[0] != 0 or view[1] not in (0, 1):
        raise MessageError('not a CDR-serialized message (encapsulation header)')
    order = '<' if view[1] == 1 else '>'
    u32, i32_u32 = struct.Struct(order + 'I'), struct.Struct(order + 'iI')
    pos = 4

    def aligned(at: int, size: int) -> int:
        return 4 + -(-(at - 4) // size) * size

    def string(at: int) -> tuple[str, int]:
        at = aligned(at, 4)
        (length,) = u32.unpack_from(view, at)
        end = at + 4 + length
        if length == 0 or end > len(view):
            raise MessageError('serialized cloud: bad string')
        return bytes(view[at + 4:end - 1]).decode('utf-8', 'replace'), end

    try:
        sec, nanosec = i32_u32.unpack_from(view, pos)
        frame_id, pos = string(pos + 8)
        pos = aligned(pos, 4)
        height, width, nfields = struct.unpack_from(order + '3I', view, pos)
        pos += 12
        if nfields > 1024:
            raise MessageError(f'serialized cloud: {nfields} fields')
        fields = []
        for _ in range(nfields):
            name, pos = string(pos)
            pos = aligned(pos, 4)
            (offset,) = u32.unpack_from(view, pos)
            datatype = view[pos + 4]
            pos = aligned(pos + 5, 4)
            (count,) = u32.unpack_from(view, pos)
            pos += 4
            fields.append(CloudField(name, offset, datatype, count))
        is_bigendian = bool(view[pos])
        pos = aligned(pos + 1, 4)
        point_step, row_step, size = struct.unpack_from(order + '3I', view, pos)
        pos += 12
        if pos + size + 1 > len(view):  # the data, then is_dense
            raise MessageError('serialized cloud: data runs past the end')
        data = view[pos:pos + size].toreadonly()
        is_dense = bool(view[pos + size])
    except (struct.error, IndexError) as exc:
        raise MessageError(f'serialized cloud is truncated ({len(view)} bytes)') from exc
    return SerializedCloud(CloudHeader(frame_id, Time(sec=sec, nanosec=nanosec)), height,
                           width, tuple(fields), is_bigendian, point_step, row_step, data,
                           is_dense)


def cloud_to_xyz(msg: PointCloud2 | SerializedCloud, copy: bool = True,
                 finite: bool = True) -> np.ndarray:
    """A (k x 3) float32 array of the finite x, y, z of a PointCloud2.

    With ``copy=False`` the array of a dense x y z float32 cloud (point_step 12, the layout
    this package writes) is a read-only view of the message's buffer, not a copy. With
    ``finite=False`` points with a NaN or infinite coordinate are left in (for a consumer
    that skips them itself: the compiled body filter), which saves a pass over the cloud.
    Raises MessageError for a cloud whose layout does not hold float32 x, y, z.
    """
    if msg.is_bigendian:
        raise MessageError('big-endian clouds are not supported')
    offsets = {}
    for f in msg.fields:
        if f.name in ('x', 'y', 'z'):
            if f.datatype != PointField.FLOAT32 or f.count != 1:
                raise MessageError(f'field {f.name} is not a single float32')
            offsets[f.name] = f.offset
    if set(offsets) != {'x', 'y', 'z'}:
        raise MessageError(f'cloud lacks x, y, z fields (has {[f.name for f in msg.fields]})')
    count = msg.width * msg.height
    step = msg.point_step
    if step < 12 or max(offsets.values()) + 4 > step:
        raise MessageError(f'point_step {step} too small for its fields')
    if len(msg.data) < count * step or msg.row_step * msg.height < count * step:
        raise MessageError(f'data holds {len(msg.data)} bytes, expected {count * step}')
    if count == 0:
        return np.zeros((0, 3), dtype=np.float32)
    # A view of the message buffer (bytes or array.array)
    raw = np.frombuffer(msg.data, dtype=np.uint8, count=count * step).reshape(count, step)
    if offsets == {'x': 0, 'y': 4, 'z': 8}:
        if step == 12:
            pts = raw.view('<f4').reshape(count, 3)
            if copy:
                pts = pts.copy()
            else:
                pts.flags.writeable = False
        else:
            pts = raw[:, :12].copy().view('<f4').reshape(count, 3)
    else:
        pts = np.stack([raw[:, o:o + 4].copy().view('<f4')[:, 0]
                        for o in (offsets['x'], offsets['y'], offsets['z'])], axis=1)
    # The usual case, every value finite, skips the row-wise filter. A NaN or an inf makes
    # the sum of squares (one BLAS pass) non-finite; so can huge finite values (overflow):
    # then the exact test decides.
    flat = pts.reshape(-1)
    if not finite or np.isfinite(np.dot(flat, flat)) or np.isfinite(flat).all():
        return pts
    return pts[np.isfinite(pts).all(axis=1)]


class JointPicker:
    """Pick named joints out of JointState messages, in any order, extra joints ignored."""

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self._cache_key: tuple[str, ...] | None = None
        self._index: np.ndarray | None = None

    def positions(self, msg: JointState) -> np.ndarray:
        """Positions of the picked joints; MessageError if one is missing,
        NonFiniteJointStateError if one is not finite."""
        key = tuple(msg.name)
        if key != self._cache_key:
            lookup = {n: i for i, n in enumerate(key)}
            missing = [n for n in self.names if n not in lookup]
            if missing:
                raise MessageError(f'joint_states lacks joints {missing}')
            self._index = np.array([lookup[n] for n in self.names], dtype=int)
            self._cache_key = key
        pos = np.asarray(msg.position, dtype=float)
        if pos.shape[0] != len(key):
            raise MessageError(f'{len(key)} names but {pos.shape[0]} positions')
        out = pos[self._index]
        if not np.isfinite(out).all():
            raise NonFiniteJointStateError('non-finite joint positions')
        return out


def joint_state(names: Sequence[str], positions: np.ndarray, stamp: Time,
                velocities: np.ndarray | None = None) -> JointState:
    msg = JointState()
    msg.header.stamp = stamp
    msg.name = list(names)
    msg.position = [float(v) for v in positions]
    if velocities is not None:
        msg.velocity = [float(v) for v in velocities]
    return msg


def take_newest(subscription, attempts: int = 4):
    """The newest (message, info) waiting on ``subscription`` (an rclpy Subscription), taken
    straight from the middleware without an executor callback; None when nothing is waiting.

    Used on periodic threads (the 500 Hz controller, sim_camera) that want only the latest
    joint state: up to ``attempts`` takes drain a small queue, the last one wins.
    """
    got = None
    with subscription.handle:
        for _ in range(attempts):
            taken = subscription.handle.take_message(subscription.msg_type, subscription.raw)
            if taken is None:
                break
            got = taken
    return got
