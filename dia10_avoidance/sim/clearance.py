"""Clearance between capsule sets: the exact segment-segment distance (pure numpy).

:func:`min_clearance` gives the least surface-to-surface distance between the robot's
capsules and the people's (negative when they overlap), from the exact segment-segment
distance (Ericson, *Real-Time Collision Detection*, 5.1.9): the true clearance the scenario
runner, the demo and the evaluation report, independent of what the cameras see.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from dia10_avoidance.core.model.body import CapsuleSet

_EPS = 1e-12


def segment_distances(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Closest points between every segment p1_i-q1_i (k x 3) and p2_j-q2_j (m x 3).

    Returns (distance, s, t), each k x m: the closest points are p1 + s (q1 - p1) and
    p2 + t (q2 - p2), s, t in [0, 1]. Degenerate (zero-length) segments are points.
    """
    p1, q1 = np.asarray(p1, float).reshape(-1, 3), np.asarray(q1, float).reshape(-1, 3)
    p2, q2 = np.asarray(p2, float).reshape(-1, 3), np.asarray(q2, float).reshape(-1, 3)
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1[:, None, :] - p2[None, :, :]
    a = np.einsum('ij,ij->i', d1, d1)[:, None]
    e = np.einsum('ij,ij->i', d2, d2)[None, :]
    b = d1 @ d2.T
    c = np.einsum('ij,ikj->ik', d1, r)
    f = np.einsum('kj,ikj->ik', d2, r)
    a_b, e_b = np.broadcast_to(a, b.shape), np.broadcast_to(e, b.shape)
    point1, point2 = a_b <= _EPS, e_b <= _EPS
    denom = a_b * e_b - b * b
    safe = np.where(np.abs(denom) > _EPS * np.maximum(a_b * e_b, _EPS), denom, 1.0)
    s = np.where(np.abs(denom) > _EPS * np.maximum(a_b * e_b, _EPS),
                 np.clip((b * f - c * e_b) / safe, 0.0, 1.0), 0.0)
    t = (b * s + f) / np.where(point2, 1.0, e_b)
    a_safe = np.where(point1, 1.0, a_b)
    low, high = t < 0.0, t > 1.0
    s = np.where(low, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(high, np.clip((b - c) / a_safe, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # Degenerate cases: a point against a segment, or two points.
    s = np.where(point1, 0.0, s)
    t = np.where(point1 & ~point2, np.clip(f / np.where(point2, 1.0, e_b), 0.0, 1.0), t)
    s = np.where(point2 & ~point1, np.clip(-c / a_safe, 0.0, 1.0), s)
    t = np.where(point2, 0.0, t)
    c1 = p1[:, None, :] + s[..., None] * d1[:, None, :]
    c2 = p2[None, :, :] + t[..., None] * d2[None, :, :]
    return np.linalg.norm(c1 - c2, axis=2), s, t


def capsule_distances(first: CapsuleSet, second: CapsuleSet) -> np.ndarray:
    """Surface distances (k x m) between capsules: axis distance minus both radii."""
    dist, _, _ = segment_distances(first.a, first.b, second.a, second.b)
    return dist - np.asarray(first.radii)[:, None] - np.asarray(second.radii)[None, :]


@dataclass(frozen=True)
class Clearance:
    """The least distance between two capsule sets and where it is."""

    distance: float  # m, surface to surface; negative when the capsules overlap
    first_index: int  # capsule of the first set (-1 when a set is empty)
    second_index: int  # capsule of the second set
    first_point: np.ndarray  # closest point on the first capsule's surface (3,)
    second_point: np.ndarray  # closest point on the second capsule's surface (3,)


def min_clearance(robot: CapsuleSet, people: CapsuleSet) -> Clearance:
    """The minimum clearance between the robot's capsules and the people's."""
    if len(robot.radii) == 0 or len(people.radii) == 0:
        nan = np.full(3, np.nan)
        return Clearance(math.inf, -1, -1, nan, nan)
    dist, s, t = segment_distances(robot.a, robot.b, people.a, people.b)
    surface = dist - np.asarray(robot.radii)[:, None] - np.asarray(people.radii)[None, :]
    i, j = np.unravel_index(int(np.argmin(surface)), surface.shape)
    c1 = robot.a[i] + s[i, j] * (robot.b[i] - robot.a[i])
    c2 = people.a[j] + t[i, j] * (people.b[j] - people.a[j])
    gap = c2 - c1
    norm = np.linalg.norm(gap)
    u = gap / norm if norm > _EPS else np.zeros(3)
    return Clearance(float(surface[i, j]), int(i), int(j), c1 + robot.radii[i] * u,
                     c2 - people.radii[j] * u)


def approach_speed(before: CapsuleSet, after: CapsuleSet, people: CapsuleSet,
                   dt: float) -> float:
    """The largest speed (m/s) at which any robot capsule approaches any person capsule
    while the robot moves from ``before`` to ``after`` in ``dt`` s with the people held
    still: max_ij (d_ij(before) - d_ij(after)) / dt over every pair, the robot's own
    motion toward each person (0 when nothing approaches or nobody is there)."""
    speeds = approach_speeds(before, after, people, dt)
    return float(speeds.max()) if len(speeds) else 0.0


def approach_speeds(before: CapsuleSet, after: CapsuleSet, people: CapsuleSet,
                    dt: float) -> np.ndarray:
    """Per person capsule (k,): the largest speed (m/s, >= 0) at which any robot capsule
    approaches it over the step, as :func:`approach_speed` (zeros when dt <= 0)."""
    if not len(people.radii) or dt <= 0.0:
        return np.zeros(len(people.radii))
    closing = capsule_distances(before, people) - capsule_distances(after, people)
    return np.maximum(closing.max(axis=0), 0.0) / dt
