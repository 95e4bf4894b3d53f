"""The seen volume: the space some camera sees, from each camera's intrinsics and extrinsics.

A camera with pinhole intrinsics (eq. 23: width W, height H, fx, fy, cx, cy) at T_rd (eq. 24:
R_rd, t_rd) sees a base-frame point x when its optical-frame coordinates
x_d = R_rd^T (x - t_rd) = (x_d, y_d, z_d) project into the image within a margin m (px) and
its depth lies within the camera's range:

    z_min <= z_d <= z_max,   -m <= fx x_d / z_d + cx <= W - 1 + m,
                             -m <= fy y_d / z_d + cy <= H - 1 + m.                  (V1)

The seen volume is the union of the cameras' frusta (V1). A point outside every frustum is
space no camera sees: something there is not in the obstacle cloud whatever it is.

The frustum is bounded by six planes, in the optical frame (a_l = -cx / fx, a_r = (W - 1 -
cx) / fx, b_t = -cy / fy, b_b = (H - 1 - cy) / fy, the margin left out):

    h_1 = (x - a_l z) / sqrt(1 + a_l^2),  h_2 = (a_r z - x) / sqrt(1 + a_r^2),
    h_3 = (y - b_t z) / sqrt(1 + b_t^2),  h_4 = (b_b z - y) / sqrt(1 + b_b^2),
    h_5 = z - z_min,                       h_6 = z_max - z                           (V2)

each the signed distance (m) to its plane, positive inside. The frustum's signed distance is
h = min_k h_k: exact inside (the distance to the nearest face of a convex polyhedron), a
lower bound of the true distance outside (-h is the largest violation). Its outward normal is
-grad h_k of the face that attains the minimum, in the base frame. For the union, each point
takes the frustum with the largest h (V3).

Occlusion: a camera sees nothing behind an obstacle. An occluder, a ball of radius rho at o
(base frame), hides from the camera at c the cone with apex c, axis a = (o - c) / L
(L = ||o - c|| > rho) and half-angle alpha, sin alpha = rho / L, beyond the ball. For a point
x, with v = x - c, s = v . a (along the axis) and p = v - s a (across it, d = ||p||):

    h_o = d cos alpha - s sin alpha   where s >= L cos^2 alpha (behind the ball),
    h_o = +inf                        in front of it,                               (V4)

the signed distance (m) to the cone's surface, positive outside the shadow; its gradient is
cos alpha p / d - sin alpha a (unit). Within a camera's frustum a point is seen when it is
outside every occluder's shadow: that camera's h is min(h_frustum, min_o h_o), with the
normal of whichever attains it, and (V3) takes the largest over the cameras. Every occluder
hides from every camera (an obstacle is in the way whoever looks).

Pure: numpy in, numpy out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .depth_projection import CameraModel, Extrinsics

FAR_FACE = 5  # Frustum.faces: the plane at the camera's greatest depth


@dataclass(frozen=True)
class Frustum:
    """One camera's view (V1): intrinsics, T_rd and the depth range (m)."""

    model: CameraModel
    extrinsics: Extrinsics
    min_range: float
    max_range: float

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixel coordinates u, v (k,) and depth z_d (k,) of base-frame points (k x 3)."""
        opt = self.extrinsics.to_optical(np.asarray(points, dtype=float).reshape(-1, 3))
        z = opt[:, 2]
        safe = np.where(z > 1e-9, z, np.nan)
        m = self.model
        return m.fx * opt[:, 0] / safe + m.cx, m.fy * opt[:, 1] / safe + m.cy, z

    def contains(self, points: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """(V1) for each point (k x 3): inside the image (within ``margin_px``) and range."""
        u, v, z = self.project(points)
        m = self.model
        with np.errstate(invalid='ignore'):
            return ((z >= self.min_range) & (z <= self.max_range)
                    & (u >= -margin_px) & (u <= m.width - 1 + margin_px)
                    & (v >= -margin_px) & (v <= m.height - 1 + margin_px))

    def boundary(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(V2): the signed distance h (k,) m, positive inside, and the outward unit normal
        (k x 3, base frame) of the face that bounds it, for base-frame points (k x 3)."""
        h, _, outward = self.faces(points)
        return h, outward

    def faces(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(V2) with the face that bounds each point: h (k,), the face k - 1 of (V2) (k,;
        0-3 the image's left, right, top and bottom edges, 4 the near plane, 5 the far
        one, FAR_FACE) and its outward unit normal (k x 3, base frame)."""
        opt = self.extrinsics.to_optical(np.asarray(points, dtype=float).reshape(-1, 3))
        m = self.model
        a_l, a_r = -m.cx / m.fx, (m.width - 1 - m.cx) / m.fx
        b_t, b_b = -m.cy / m.fy, (m.height - 1 - m.cy) / m.fy
        # inward gradients of h_1 .. h_6 in the optical frame (each of unit length)
        grads = np.array([[1.0, 0.0, -a_l], [-1.0, 0.0, a_r], [0.0, 1.0, -b_t],
                          [0.0, -1.0, b_b], [0.0, 0.0, 1.0], [0.0, 0.0, -1.0]])
        grads /= np.linalg.norm(grads, axis=1)[:, None]
        offsets = np.array([0.0, 0.0, 0.0, 0.0, -self.min_range, self.max_range])
        h = opt @ grads.T + offsets
        face = np.argmin(h, axis=1)
        rows = np.arange(opt.shape[0])
        outward = -grads[face] @ self.extrinsics.rotation.T
        return h[rows, face], face, outward

    def corners(self) -> np.ndarray:
        """The 8 corners of the frustum in the base frame (near plane, then far), m."""
        m = self.model
        out = []
        for z in (self.min_range, self.max_range):
            for u, v in ((0, 0), (m.width - 1, 0), (m.width - 1, m.height - 1),
                         (0, m.height - 1)):
                out.append([(u - m.cx) / m.fx * z, (v - m.cy) / m.fy * z, z])
        return self.extrinsics.to_base(np.array(out))


_EDGES = ((0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4),
          (0, 4), (1, 5), (2, 6), (3, 7))


def frustum_edges(frustum: Frustum) -> np.ndarray:
    """The 12 edges of a frustum (12 x 2 x 3, base frame, m): the near and far rectangles
    and the four edges between them."""
    c = frustum.corners()
    return np.array([[c[a], c[b]] for a, b in _EDGES])


def seen_volume_edges(volume: SeenVolume) -> np.ndarray:
    """The edges of every frustum of ``volume`` (12 per camera, k x 2 x 3, base frame, m)."""
    if not volume.frusta:
        return np.zeros((0, 2, 3))
    return np.concatenate([frustum_edges(f) for f in volume.frusta])


@dataclass(frozen=True)
class SeenVolume:
    """The union of the cameras' frusta (V1)."""

    frusta: tuple[Frustum, ...]

    @classmethod
    def of(cls, frusta: Sequence[Frustum]) -> SeenVolume:
        return cls(tuple(frusta))

    def boundary(self, points: np.ndarray, occluders: np.ndarray | None = None,
                 radius: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """(V3): per point (k x 3) the largest signed distance h of the frusta (m, positive
        inside some frustum; -inf without cameras) and that frustum's outward normal; with
        ``occluders`` (m x 3, balls of ``radius`` m), each camera's shadows count (V4)."""
        return self.boundaries(points, occluders, radius)[-1]

    def boundaries(self, points: np.ndarray, occluders: np.ndarray | None = None,
                   radius: float = 0.0) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
        """(V3) for the frusta alone, then (when ``occluders`` are given) with the shadows
        (V4): one or two (h, outward normal) pairs, each frustum evaluated once."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        shadows = occluders is not None and len(occluders) > 0 and radius > 0.0
        out = [(np.full(points.shape[0], -np.inf), np.zeros_like(points))
               for _ in range(2 if shadows else 1)]
        for f in self.frusta:
            hf, nf = f.boundary(points)
            per = [(hf, nf)]
            if shadows:
                hs, ns = shadow_boundary(f.extrinsics.position, occluders, radius, points)
                shadowed = hs < hf
                per.append((np.where(shadowed, hs, hf), np.where(shadowed[:, None], ns, nf)))
            for (h, normal), (hk, nk) in zip(out, per, strict=True):
                better = hk > h
                h[better] = hk[better]
                normal[better] = nk[better]
        return tuple(out)

    def faces(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(V3) with the bounding face: per point (k x 3) the largest h of the frusta (m;
        -inf without cameras), the face of :meth:`Frustum.faces` in that frustum (k,) and
        its outward normal (k x 3)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        h = np.full(points.shape[0], -np.inf)
        face = np.zeros(points.shape[0], dtype=int)
        normal = np.zeros_like(points)
        for f in self.frusta:
            hf, kf, nf = f.faces(points)
            better = hf > h
            h[better], face[better], normal[better] = hf[better], kf[better], nf[better]
        return h, face, normal

    def contains(self, points: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Whether some camera sees each point (k x 3); all False without cameras."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        seen = np.zeros(points.shape[0], dtype=bool)
        for f in self.frusta:
            seen |= f.contains(points, margin_px)
        return seen


def shadow_boundary(viewpoint: np.ndarray, occluders: np.ndarray, radius: float,
                    points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(V4) for a camera at ``viewpoint`` (3,): per point (k x 3) the least signed distance
    to the shadow of any occluder (balls of ``radius`` m at ``occluders``, m x 3), m,
    positive outside every shadow (+inf where no occluder lies in front), and the outward
    unit normal (into that shadow) of the one that attains it."""
    c = np.asarray(viewpoint, dtype=float).reshape(3)
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    oc = np.asarray(occluders, dtype=float).reshape(-1, 3) - c
    length = np.linalg.norm(oc, axis=1)
    keep = length > radius  # a camera inside an occluder: left to the fields
    oc, length = oc[keep], length[keep]
    k = points.shape[0]
    if oc.shape[0] == 0 or k == 0:
        return np.full(k, np.inf), np.zeros((k, 3))
    axis = oc / length[:, None]
    sin_a = radius / length
    cos_a = np.sqrt(1.0 - sin_a * sin_a)
    v = points - c
    s = v @ axis.T  # k x m
    h = np.einsum('ij,ij->i', v, v)[:, None] - s * s  # d^2, then h (in place: the k x m
    np.maximum(h, 0.0, out=h)                          # arrays dominate the cost)
    np.sqrt(h, out=h)
    h *= cos_a
    h -= s * sin_a
    h[s < length * cos_a * cos_a] = np.inf  # in front of the ball
    j = np.argmin(h, axis=1)
    rows = np.arange(k)
    h_min = h[rows, j]
    a = axis[j]
    across = v - s[rows, j][:, None] * a
    norm = np.sqrt(np.einsum('ij,ij->i', across, across))
    on_axis = norm <= 1e-9
    if on_axis.any():  # on the axis itself any direction across it leaves the shadow
        helper = np.where(np.abs(a[on_axis, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        across[on_axis] = np.cross(a[on_axis], helper)
        norm[on_axis] = np.linalg.norm(across[on_axis], axis=1)
    across /= norm[:, None]
    outward = sin_a[j][:, None] * a - cos_a[j][:, None] * across  # -(the gradient of V4)
    outward[~np.isfinite(h_min)] = 0.0
    return h_min, outward
