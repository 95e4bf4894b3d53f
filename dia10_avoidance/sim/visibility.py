"""The true visibility of the people's parts: which capsules a camera actually sees.

The runner knows the truth the controller does not: for each person capsule and each frame,
whether the camera's rendered (noise-free) depth shows it. A capsule (segment a-b, radius r)
is sampled at ``samples`` points along its axis; the sample c is represented by its surface
point facing the camera, x = c + r (o - c) / ||o - c|| (o the camera centre). x is seen when
it is in the camera's frustum (core/perception/seen_volume.py, V1) and nothing lies in front
of it on its pixel: the rendered depth z_img at the pixel satisfies z_img >= z_d(x) - tol.
The capsule's visibility in the frame is the share of its samples seen.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dia10_avoidance.core.model.body import CapsuleSet
from dia10_avoidance.core.perception.seen_volume import Frustum

SAMPLES = 5
TOLERANCE = 0.03  # m: a rendered depth this much in front of the point still counts as it


def capsule_visibility(frustum: Frustum, depth: np.ndarray, caps: CapsuleSet,
                       samples: int = SAMPLES, tol: float = TOLERANCE) -> np.ndarray:
    """The share (k,) of each capsule's samples the camera sees, from its true depth image
    (H x W, m, NaN or inf where nothing is hit)."""
    k = caps.radii.shape[0]
    if k == 0:
        return np.zeros(0)
    s = np.linspace(0.0, 1.0, samples)
    centres = caps.a[:, None, :] + s[None, :, None] * (caps.b - caps.a)[:, None, :]
    toward = np.asarray(frustum.extrinsics.position, dtype=float) - centres
    toward /= np.maximum(np.linalg.norm(toward, axis=2, keepdims=True), 1e-9)
    surface = (centres + caps.radii[:, None, None] * toward).reshape(-1, 3)
    inside = frustum.contains(surface)
    u, v, z = frustum.project(surface)
    seen = np.zeros(surface.shape[0], dtype=bool)
    idx = np.flatnonzero(inside)
    if idx.size:
        h, w = depth.shape
        col = np.clip(np.rint(u[idx]).astype(int), 0, w - 1)
        row = np.clip(np.rint(v[idx]).astype(int), 0, h - 1)
        img = depth[row, col]
        seen[idx] = np.isfinite(img) & (img >= z[idx] - tol)
    return seen.reshape(k, samples).mean(axis=1)


APPROACH_RANGE = 0.6  # m: a part this close to the robot is approaching it
APPROACH_WINDOW = 2.0  # s before the closest approach in which the part's view counts


def approach_visibility(frames: list[tuple[float, int, np.ndarray, np.ndarray]],
                        least: dict[str, Any], labels: tuple[str, ...],
                        cameras: Any) -> dict[str, Any]:
    """How long a camera saw the approaching body part (the person capsule of the least
    clearance) before the closest approach: per camera, its period times the frames within
    APPROACH_WINDOW s before that moment in which the part was within APPROACH_RANGE of the
    robot and at least one of its samples was seen; ``seen_s`` the best camera's."""
    part, t_min = least.get('person_part'), least.get('time_s')
    out: dict[str, Any] = {'part': part, 'closest_time_s': t_min, 'seen_s': None,
                           'per_camera_s': {}, 'window_s': APPROACH_WINDOW}
    if part is None or t_min is None or part not in labels:
        return out
    j = labels.index(part)
    seen = np.zeros(len(cameras))
    for t_c, i, vis, gap in frames:
        if t_min - APPROACH_WINDOW <= t_c <= t_min and gap[j] <= APPROACH_RANGE \
                and vis[j] > 0.0:
            seen[i] += cameras[i].period
    out['per_camera_s'] = {c.name: float(s) for c, s in zip(cameras, seen, strict=True)}
    out['seen_s'] = float(seen.max()) if len(cameras) else 0.0
    return out
