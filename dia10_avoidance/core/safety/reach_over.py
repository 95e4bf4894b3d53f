"""Reaching out of the view: where a person leaves the seen volume, an arm may go on unseen.

A depth camera sees a person only inside its frustum (seen_volume.py, V1). A person cut by
the frustum's top or a side face (a head above the top of the view, a body half outside its
side) may have an arm beyond that face, where no camera sees it, and bring the hand to the
robot from there (a hand over the top of the view onto the tool). ISO 13855 allows for this
with the intrusion distance C of a detection zone; this is its geometric form for the
monitor (ssm.py):

    B = {b in the monitor's obstacle points : h(b) < m, f(b) not FAR, n_z(b) >= -1/2}     (R1)

the cut points: within ``reach_over_margin`` m of the seen volume's boundary (h of V3), where
the face f that bounds b in the frustum that sees it best is an image edge or the near plane
and its outward normal n does not point down. A body cut by the bottom face goes on down to
the floor, not toward the arm; the far plane (the end of the depth range) cuts walls and
floors, not people near the arm, and is where a depth camera's noise is largest, so points
there drop in and out of range from frame to frame. A hand beyond the boundary at a cut
point b lies within the reach R (``reach_over_distance``, m) of b and outside the seen
volume, so for a robot point q (control sphere centre or the tool) its distance is at least

    d_R(q) = max(min_{b in B} ||q - b|| - R, h(q))                                    (R2)

(h(q) > 0: q is that far inside the view, and the hand is outside it; h(q) < 0: q itself is
where no camera sees, and only the reach bounds it). The monitor takes min(d, d_R) per point
as its separation, with b as the point the person's speed is measured at (its track's, or
the unknown speed for an untracked b).

Pure: numpy in, numpy out; the cut points are found once per obstacle set (the cloud
thread), (R2) once per cycle (a 6-plane evaluation per camera and one nearest-point query of
the control points).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from dia10_avoidance.core.perception.seen_volume import FAR_FACE, SeenVolume

DOWN = -0.5  # n_z below this: a face that looks down (R1), whose cut bodies go to the floor


class ReachOver:
    """(R1-R2) for one seen volume, reach R (m) and cut margin m (m)."""

    def __init__(self, volume: SeenVolume, reach: float, margin: float) -> None:
        if reach < 0.0 or margin <= 0.0:
            raise ValueError('reach must be >= 0 and margin > 0')
        self.volume = volume
        self.reach = float(reach)
        self.margin = float(margin)

    def cut_points(self, points: np.ndarray) -> np.ndarray:
        """(R1): the rows of ``points`` (k x 3, base frame, m) where a body leaves the view
        through a face that does not look down."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        if not len(points) or not self.volume.frusta:
            return np.zeros((0, 3))
        h, face, normal = self.volume.faces(points)  # the frustum that sees it best
        return points[(h < self.margin) & (face != FAR_FACE) & (normal[:, 2] >= DOWN)]

    def tree(self, points: np.ndarray) -> cKDTree | None:
        """A nearest-point index of the cut points of ``points``, None when there are none."""
        cut = self.cut_points(points)
        if not len(cut):
            return None
        return cKDTree(cut, balanced_tree=False, compact_nodes=False)

    def bound(self, tree: cKDTree | None, query: np.ndarray, upper: float = np.inf
              ) -> tuple[np.ndarray, np.ndarray]:
        """(R2) per robot point (k x 3): d_R (m, inf without cut points within ``upper`` + R)
        and the nearest cut point (k x 3; zeros where d_R is inf)."""
        query = np.asarray(query, dtype=float).reshape(-1, 3)
        out = np.full(query.shape[0], np.inf)
        nearest = np.zeros_like(query)
        if tree is None or not len(query):
            return out, nearest
        dist, idx = tree.query(query, k=1, distance_upper_bound=upper + self.reach)
        found = np.isfinite(dist)
        if not found.any():
            return out, nearest
        h, _ = self.volume.boundary(query[found])
        out[found] = np.maximum(dist[found] - self.reach, h)
        nearest[found] = tree.data[idx[found]]
        return out, nearest
