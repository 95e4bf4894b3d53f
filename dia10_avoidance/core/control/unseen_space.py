"""Keeping the yield and the escape out of space no camera sees.

The yielding reference (yielding.py) and the escape's turn of f_r (safety/escape.py) move
the tool, and the arm with it, away from what the cameras see; they must not move it into
what no camera sees (outside every frustum, seen_volume.py V1-V3), where a person may be
unseen. A tool velocity w (m/s) that one of them adds moves the arm, through the damped
pseudo-inverse of the tool's position Jacobian, at u_w = J_p^+ w (rad/s), and each control
point i (sphere centre c_i with radius r_i, and the tool point) toward the boundary of the
seen volume at

    s_i = n_i . J_i u_w,    n_i the outward normal of the face nearest c_i (V2-V3).

With h_i the signed distance of c_i to the boundary (positive inside) less r_i, every point
closer than the margin M obeys a velocity damper (Faverjon and Tournassoud's, as the link
fields' eq. 16 are):

    s_i <= max(h_i, 0) / T_h                                                       (U1)
    lambda = min(1, min over those i with s_i > 0 of max(h_i, 0) / (T_h s_i))       (U2)

and w is scaled by lambda: the point slows as it nears the boundary and stops there; a point
already beyond it (h_i <= 0) may not move farther out. Moving back in is never limited.
J_p^+ = J_p^T (J_p J_p^T + l^2 I)^-1 with l the singularity damping of eq. (7).

With occlusion on, what the cameras cannot see behind an obstacle is unseen too (V4): the
obstacle points are merged into cells of side e (once per obstacle set), each a ball of
radius e sqrt(3) / 2 around its cell's centre that covers the cell, and each ball's shadow
cone bounds the seen volume as the frusta's faces do, for the points outside every shadow
(U4): a seen point may not enter a shadow, but a point already in one (the arm behind a
person who stands between it and the camera) is held by the frusta alone, so that moving
away from that person, deeper into their shadow, stays allowed. Only cells at least D_o
(``occluder_min_distance``) from every control point cast shadows here (U5): what is nearer
is what the fields and the monitor react to, and the space just behind it is theirs too
with cloud_filter's occlusion shadows (perception/occlusion.py). With every cell counted,
the shadow of the person being yielded from held the yield against that person.

Pure: numpy in, numpy out.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from dia10_avoidance.core.control.point_gradients import distance_gradients
from dia10_avoidance.core.model.control_points import ControlFrame
from dia10_avoidance.core.model.kinematics import rpy_to_matrix
from dia10_avoidance.core.perception.depth_projection import CameraModel, Extrinsics
from dia10_avoidance.core.perception.seen_volume import Frustum, SeenVolume


def seen_volume_of(cfg: Any) -> SeenVolume:
    """The seen volume of a controller's ``unseen`` section (core/config/controller.py)."""
    frusta = []
    for k in range(len(cfg.camera_positions) // 3):
        w, h, fx, fy, cx, cy = cfg.camera_intrinsics[6 * k:6 * k + 6]
        rotation = rpy_to_matrix(*cfg.camera_rpys[3 * k:3 * k + 3])
        frusta.append(Frustum(CameraModel(int(w), int(h), fx, fy, cx, cy),
                              Extrinsics(rotation, np.array(cfg.camera_positions[3 * k:3 * k + 3],
                                                            dtype=float)),
                              cfg.min_range, cfg.max_range))
    return SeenVolume.of(frusta)


class UnseenGuard:
    """(U1-U5) for one seen volume. The constraints are built once per control frame (the
    yield and the escape share them), the occluders once per obstacle set, and only in a
    cycle that asks for a limit."""

    def __init__(self, volume: SeenVolume, radii: np.ndarray, margin: float, horizon: float,
                 damping: float = 0.05, occluder_cell: float = 0.0,
                 occluder_min_distance: float = 0.0) -> None:
        if margin <= 0.0 or horizon <= 0.0:
            raise ValueError('margin and horizon must be positive')
        self.volume = volume
        self.radii = np.append(np.asarray(radii, dtype=float), 0.0)  # the tool point last
        self.margin = float(margin)
        self.horizon = float(horizon)
        self.damping = float(damping)
        self.occluder_cell = float(occluder_cell)  # 0: the frusta alone
        self.occluder_min_distance = float(occluder_min_distance)
        self.occluders: np.ndarray | None = None  # ball centres (m x 3), set_occluders()
        self._pending: np.ndarray | None = None  # obstacle points not merged yet, observe()
        self._built: tuple[ControlFrame, np.ndarray | None, np.ndarray] | None = None

    @property
    def occluder_radius(self) -> float:
        """The radius of an occluder ball, e sqrt(3) / 2 (m): it covers its cell."""
        return 0.5 * math.sqrt(3.0) * self.occluder_cell

    def set_occluders(self, points: np.ndarray | None,
                      frame: ControlFrame | None = None) -> None:
        """The obstacle points (k x 3, base frame) whose shadows count as unseen (V4), merged
        into cells of side ``occluder_cell``; with ``frame``, only the cells whose centre is
        at least ``occluder_min_distance`` from every control point (sphere surfaces and the
        tool point). None or no points: no shadow. Ignored when occlusion is off."""
        occluders = self.occluders_of(points)
        if occluders is not None and frame is not None and self.occluder_min_distance > 0.0:
            centres = np.vstack([frame.centres, frame.tool_position[None]])
            gap = (np.linalg.norm(occluders[:, None, :] - centres[None], axis=2)
                   - self.radii[None, :]).min(axis=1)
            occluders = occluders[gap >= self.occluder_min_distance]
            if occluders.shape[0] == 0:
                occluders = None
        self.occluders = occluders
        self._pending = None
        self._built = None

    def observe(self, points: np.ndarray | None) -> None:
        """A new obstacle set: its points (k x 3) become the occluders (:meth:`set_occluders`)
        when a limit is next asked for, with that cycle's frame. Ignored when occlusion is
        off."""
        if self.occluder_cell <= 0.0:
            return
        self.occluders = None
        self._pending = None if points is None or len(points) == 0 else points
        self._built = None

    def occluders_of(self, points: np.ndarray | None) -> np.ndarray | None:
        """The occluder balls' centres (m x 3) of obstacle points (k x 3): the centres of
        the cells of side ``occluder_cell`` that hold a point; None without points."""
        if self.occluder_cell <= 0.0 or points is None or len(points) == 0:
            return None
        idx = np.floor(np.asarray(points, dtype=float).reshape(-1, 3)
                       / self.occluder_cell).astype(np.int64)
        low = idx.min(axis=0)
        idx -= low
        span = idx.max(axis=0) + 1
        key = np.unique((idx[:, 0] * span[1] + idx[:, 1]) * span[2] + idx[:, 2])  # one int
        cells = np.column_stack([key // (span[1] * span[2]), key // span[2] % span[1],
                                 key % span[2]]) + low
        return (cells + 0.5) * self.occluder_cell

    def limit(self, frame: ControlFrame, w: np.ndarray | None) -> np.ndarray | None:
        """The tool velocity ``w`` (3,) m/s with (U1) holding for every guarded point:
        (U3) then (U2)."""
        if w is None:
            return None
        w = np.asarray(w, dtype=float)
        if not np.any(w):
            return w
        rows, allowed = self._constraints(frame)
        if rows is None:
            return w
        for _ in range(3):  # (U3): take out what crosses, keep the rest
            excess = rows @ w - allowed
            worst = int(np.argmax(excess))
            if excess[worst] <= 1e-12:
                return w
            a = rows[worst]
            w = w - excess[worst] / max(float(a @ a), 1e-12) * a
        speeds = rows @ w
        out = speeds > allowed + 1e-12
        if out.any():  # (U2) for what the projections left
            w = w * float(min(1.0, np.min(np.where(speeds[out] > 0.0,
                                                   np.maximum(allowed[out], 0.0)
                                                   / speeds[out], 1.0))))
        return w

    def _constraints(self, frame: ControlFrame) -> tuple[np.ndarray | None, np.ndarray]:
        """(U1) as rows a_i (k x 3) and bounds b_i (k,): a_i . w <= b_i for the guarded
        points, a_i = (J_p^+)^T J_i^T n_i; None when no point is within the margin. Built
        once per frame."""
        if self._pending is not None:
            self.set_occluders(self._pending, frame)
        if self._built is not None and self._built[0] is frame:
            return self._built[1], self._built[2]
        rows, allowed = self._build(frame)
        self._built = (frame, rows, allowed)
        return rows, allowed

    def _build(self, frame: ControlFrame) -> tuple[np.ndarray | None, np.ndarray]:
        points = np.vstack([frame.centres, frame.tool_position[None]])
        parts = self.volume.boundaries(points, self.occluders, self.occluder_radius)
        h, normal = parts[0]
        if len(parts) > 1:  # (V4) for what is in view: keep it out of shadows (U4)
            hs, ns = parts[1]
            entering = (hs < h) & (hs >= 0.0)
            h = np.where(entering, hs, h)
            normal[entering] = ns[entering]
        h = h - self.radii
        near = h < self.margin
        if not near.any():
            return None, np.zeros(0)
        jp = frame.jacobian[:3]
        pinv = jp.T @ np.linalg.inv(jp @ jp.T + self.damping ** 2 * np.eye(3))  # n x 3
        rows = []
        spheres = np.flatnonzero(near[:-1])
        if spheres.size:
            grads = distance_gradients(frame.world_jacobian, frame.support_mask,
                                       frame.centres, spheres, normal[spheres])
            rows.append(grads @ pinv)
        if near[-1]:
            rows.append((normal[-1] @ jp @ pinv)[None, :])
        allowed = np.maximum(h[near], 0.0) / self.horizon
        return np.vstack(rows), allowed
