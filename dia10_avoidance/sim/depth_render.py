"""A ray-cast depth camera: depth images of a scene of primitives seen by a pinhole camera.

The camera is the model of :mod:`dia10_avoidance.core.perception.depth_projection` (intrinsics of
eq. 23, extrinsics T_rd of eq. 24). Pixel (x_p, y_p) casts the base-frame ray
``o + t d`` with ``o = p_rd`` and ``d = R_rd [(x_p - cx)/fx, (y_p - cy)/fy, 1]``; since d
has unit optical-z component, the ray parameter t of the first hit *is* the depth z_p of
that pixel, so rendering and deprojection are exact inverses.

Primitives (:mod:`.primitives`, all in the base frame): Capsule, Sphere, Cylinder, Box and
Plane. :func:`robot_primitives` gives the robot's URDF collision shapes at a configuration.
Each bounded primitive is only tested against the pixels inside the screen rectangle of its
bounding sphere (:meth:`DepthCamera.window`), so the cost follows its image size. The rays
are intersected by one compiled kernel (:mod:`.depth_kernel`, a few ms for a 320 x 240
frame of the live cell) or, where numba is missing or ``DIA10_NO_KERNELS=1``, by the numpy
reference (:mod:`.depth_reference`); both give the same float32 depth.

The output is geometric depth in float32 metres (NaN where no surface is hit). Sensor
models (range gate, noise, 16UC1 quantisation) are separate: :func:`to_16uc1`,
:func:`to_32fc1`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
import math

import numpy as np

from dia10_avoidance.core.model.kinematics import RobotModel, rpy_to_matrix
from dia10_avoidance.core.perception.depth_projection import CameraModel, Extrinsics

from .depth_kernel import KERNELS, pack, render_kernel
from .depth_reference import render_reference
from .primitives import EPS as _EPS
from .primitives import Box, Capsule, Cylinder, Plane, Primitive, Sphere

__all__ = ['Box', 'Capsule', 'Cylinder', 'DepthCamera', 'Plane', 'Primitive', 'Sphere',
           'robot_primitives', 'room', 'standing_person', 'to_16uc1', 'to_32fc1']


class DepthCamera:
    """A pinhole camera at T_rd; holds the per-pixel base-frame rays (float32)."""

    def __init__(self, model: CameraModel, extrinsics: Extrinsics) -> None:
        self.model = model
        self.extrinsics = extrinsics
        xr, yr = model.optical_rays()
        rot = np.asarray(extrinsics.rotation, dtype=float)
        self.dirs = tuple(np.ascontiguousarray(rot[i, 0] * xr + rot[i, 1] * yr + rot[i, 2],
                                               dtype=np.float32) for i in range(3))
        self.dd = self.dirs[0] ** 2 + self.dirs[1] ** 2 + self.dirs[2] ** 2
        self.origin = np.asarray(extrinsics.position, dtype=float).reshape(3)

    @classmethod
    def kinect(cls, width: int = 320, position: Sequence[float] = (2.25, 0.0, 0.96),
               rpy: Sequence[float] = (-math.pi / 2, 0.0, math.pi / 2)) -> DepthCamera:
        """The Kinect v1 (openni intrinsics, fx = fy = 525 px at 640 x 480) of the paper's
        cell: 2.25 m in front of the robot, 0.96 m high, facing it (REP-103 optical frame).
        """
        scale = width / 640.0
        model = CameraModel(width, round(480 * scale), 525.0 * scale, 525.0 * scale,
                            (640 * scale - 1) / 2, (480 * scale - 1) / 2)
        return cls(model, Extrinsics(rpy_to_matrix(*rpy), np.asarray(position, dtype=float)))

    def _rect(self, centre: np.ndarray, radius: float) -> tuple[int, int, int, int] | None:
        """Pixel rectangle (v0, v1, u0, u1) that holds the image of a bounding sphere."""
        m = self.model
        x, y, z = self.extrinsics.to_optical(centre[None])[0]
        if z + radius <= _EPS:
            return None  # entirely behind the camera
        if z - radius <= _EPS:
            return 0, m.height, 0, m.width
        near, far = z - radius, z + radius

        def extent(c: float) -> tuple[float, float]:
            lo = (c - radius) / (near if c - radius < 0 else far)
            hi = (c + radius) / (near if c + radius > 0 else far)
            return lo, hi

        (xl, xh), (yl, yh) = extent(x), extent(y)
        u0 = max(0, math.floor(m.fx * xl + m.cx))
        u1 = min(m.width, math.ceil(m.fx * xh + m.cx) + 1)
        v0 = max(0, math.floor(m.fy * yl + m.cy))
        v1 = min(m.height, math.ceil(m.fy * yh + m.cy) + 1)
        if u0 >= u1 or v0 >= v1:
            return None
        return v0, v1, u0, u1

    def window(self, prim: Primitive) -> tuple[int, int, int, int] | None:
        """The pixels (v0, v1, u0, u1) whose rays may hit ``prim``, None when none can: the
        whole image for a plane; for a capsule or cylinder (inside the convex hull of its
        two end balls, whose image is the hull of theirs) the union of the rectangles of
        its end balls; else the rectangle of the bounding sphere."""
        bounds = prim.bounds()
        if bounds is None:
            return 0, self.model.height, 0, self.model.width
        if isinstance(prim, Capsule | Cylinder):
            r = float(prim.radius)
            ends = [self._rect(np.asarray(e, dtype=float), r) for e in (prim.a, prim.b)]
            if ends[0] is not None and ends[1] is not None:
                return (min(ends[0][0], ends[1][0]), max(ends[0][1], ends[1][1]),
                        min(ends[0][2], ends[1][2]), max(ends[0][3], ends[1][3]))
        return self._rect(*bounds)

    def render(self, primitives: Iterable[Primitive], reference: bool = False) -> np.ndarray:
        """Depth z_p (float32 m, height x width) of the nearest surface; NaN for none.
        ``reference``: the numpy renderer (the oracle) instead of the compiled kernel."""
        if reference or not KERNELS:
            return render_reference(self, primitives)
        kinds, coef, rects = pack(self, primitives)
        m = self.model
        zbuf = np.full((m.height, m.width), np.inf, dtype=np.float32)
        return render_kernel(zbuf, *self.dirs, self.dd, kinds, coef, rects)


# scenes -----------------------------------------------------------------------------------
def robot_primitives(robot: RobotModel, q: np.ndarray) -> list[Primitive]:
    """The robot's URDF collision shapes at configuration ``q`` (cylinders, spheres,
    capsules; meshes and boxes as their fitted capsules), in the base frame."""
    a, b, radii = robot.shape_segments(q)
    out: list[Primitive] = []
    for shape, pa, pb, r in zip(robot.shapes, a, b, radii, strict=True):
        kind = shape.kind
        if kind == 'Sphere' or np.allclose(pa, pb):
            out.append(Sphere(tuple(pa), float(r)))
        elif kind == 'Capsule':
            out.append(Capsule(tuple(pa), tuple(pb), float(r)))
        else:
            out.append(Cylinder(tuple(pa), tuple(pb), float(r)))
    return out


def standing_person(x: float, y: float, height: float = 1.75,
                    yaw: float = 0.0) -> list[Primitive]:
    """A person made of capsules (legs, torso, arms) and a sphere (head), standing at
    (x, y) on the floor z = 0, facing ``yaw`` (rad, about z)."""
    c, s = math.cos(yaw), math.sin(yaw)
    k = height / 1.75

    def at(side: float, up: float, fwd: float = 0.0) -> tuple[float, float, float]:
        return (x + c * fwd - s * side, y + s * fwd + c * side, up * k)

    return [
        Capsule(at(0.1, 0.08), at(0.1, 0.85), 0.07 * k),  # legs
        Capsule(at(-0.1, 0.08), at(-0.1, 0.85), 0.07 * k),
        Capsule(at(0.0, 0.95), at(0.0, 1.40), 0.17 * k),  # torso
        Capsule(at(0.24, 0.80, 0.05), at(0.24, 1.38), 0.05 * k),  # arms
        Capsule(at(-0.24, 0.80, 0.05), at(-0.24, 1.38), 0.05 * k),
        Sphere(at(0.0, 1.62), 0.11 * k),  # head
    ]


def room(floor: bool = True, back_wall_x: float | None = -1.5) -> list[Primitive]:
    """Background: the floor z = 0 and a wall x = back_wall_x behind the robot."""
    out: list[Primitive] = []
    if floor:
        out.append(Plane((0.0, 0.0, 1.0), 0.0))
    if back_wall_x is not None:
        out.append(Plane((1.0, 0.0, 0.0), float(back_wall_x)))
    return out


# sensor encodings (REP-118) ---------------------------------------------------------------
def to_32fc1(depth: np.ndarray, min_range: float = 0.0,
             max_range: float = math.inf) -> np.ndarray:
    """float32 metres with NaN outside [min_range, max_range] and where nothing was hit."""
    out = np.array(depth, dtype=np.float32)
    with np.errstate(invalid='ignore'):
        out[~((out >= min_range) & (out <= max_range))] = np.nan
    return out


def to_16uc1(depth: np.ndarray, min_range: float = 0.0,
             max_range: float = 65.535) -> np.ndarray:
    """uint16 millimetres (rounded) with 0 outside [min_range, max_range] and no hit."""
    metres = to_32fc1(depth, min_range, min(max_range, 65.535))
    out = np.zeros(metres.shape, dtype=np.uint16)
    ok = np.isfinite(metres)
    out[ok] = np.rint(metres[ok] * 1000.0).astype(np.uint16)
    return out
