"""The seen volume: the space some camera sees, from each camera's intrinsics and extrinsics.

A camera with pinhole intrinsics (eq. 23: width W, height H, fx, fy, cx, cy) at T_rd (eq. 24:
R_rd, t_rd) sees a base-frame point x when its optical-frame coordinates
x_d = R_rd^T (x - t_rd) = (x_d, y_d, z_d) project into the image within a margin m (px) and
its depth lies within the camera's range:

    z_min <= z_d <= z_max,   -m <= fx x_d / z_d + cx <= W - 1 + m,
                             -m <= fy y_d / z_d + cy <= H - 1 + m.                  (V1)

The seen volume is the union of the cameras' frusta (V1). A point outside every frustum is
space no camera sees: something there is not in the obstacle cloud whatever it is.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .depth_projection import CameraModel, Extrinsics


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

    def corners(self) -> np.ndarray:
        """The 8 corners of the frustum in the base frame (near plane, then far), m."""
        m = self.model
        out = []
        for z in (self.min_range, self.max_range):
            for u, v in ((0, 0), (m.width - 1, 0), (m.width - 1, m.height - 1),
                         (0, m.height - 1)):
                out.append([(u - m.cx) / m.fx * z, (v - m.cy) / m.fy * z, z])
        return self.extrinsics.to_base(np.array(out))


@dataclass(frozen=True)
class SeenVolume:
    """The union of the cameras' frusta (V1)."""

    frusta: tuple[Frustum, ...]

    @classmethod
    def of(cls, frusta: Sequence[Frustum]) -> SeenVolume:
        return cls(tuple(frusta))

    def contains(self, points: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        """Whether some camera sees each point (k x 3); all False without cameras."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        seen = np.zeros(points.shape[0], dtype=bool)
        for f in self.frusta:
            seen |= f.contains(points, margin_px)
        return seen
