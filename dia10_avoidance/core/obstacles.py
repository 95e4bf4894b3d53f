"""The obstacle set: points grouped into obstacles, indexed once per cloud, queried per cycle.

How points become the obstacles O_k of eq. (16) and (20) (the design's pitfall: summing
eq. (18) over thousands of points weights the direction by point count). A depth cloud of a
person holds thousands of points of *one* obstacle, so the points are grouped first:

1. each point falls in a voxel of edge ``cluster_tolerance``;
2. occupied voxels that touch (26-neighbourhood, found by binary search of the 13 forward
   neighbours' keys) are one obstacle (connected components of the voxel graph,
   scipy.sparse.csgraph): points closer than the tolerance are
   always one obstacle, and two obstacles are always more than the tolerance apart;
3. beyond ``max_obstacles`` the smallest obstacles merge into one, so no point is lost;
4. each obstacle gets its own scipy cKDTree (one with only a few points is searched
   directly: a tree query costs more).

Per cycle :meth:`ObstacleSet.nearest` returns, for every query point and every obstacle, the
distance to the obstacle's nearest point and that point: an obstacle acts on a control point
through its nearest point only (its distance eta_k), whatever its number of points. Obstacles
whose bounding sphere is out of range are skipped without a tree query.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

_BRUTE_FORCE = 48  # obstacles with at most this many points are searched without the tree


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: its points, their KD-tree and a bounding sphere."""

    points: np.ndarray  # (k, 3)
    tree: cKDTree
    centre: np.ndarray  # (3,)
    radius: float


@dataclass(frozen=True)
class ObstacleSet:
    """The obstacles of one cloud and the time it arrived (seconds, the controller's clock)."""

    obstacles: tuple[Obstacle, ...]
    time: float
    count: int  # number of points
    # The tracked velocities of this set (obstacle_tracking.ObstacleMotion), when the
    # controller estimates them (escape, speed and separation monitoring); else None.
    motion: Any = None

    def __len__(self) -> int:
        return len(self.obstacles)

    @classmethod
    def empty(cls, time: float) -> ObstacleSet:
        """A cloud with no points: fresh data that says the workspace is clear."""
        return cls((), float(time), 0)

    @classmethod
    def build(cls, points: np.ndarray, time: float, cluster_tolerance: float = 0.1,
              max_obstacles: int = 16) -> ObstacleSet:
        """Group and index ``points`` (k x 3, m, base frame); non-finite rows are dropped."""
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] == 0:
            return cls.empty(time)
        labels = cluster_labels(pts, cluster_tolerance)
        count = int(labels.max()) + 1
        sizes = np.bincount(labels, minlength=count)
        order = np.argsort(-sizes, kind='stable')
        if count > max_obstacles:  # merge the smallest into the last kept slot
            rank = np.empty(count, dtype=int)
            rank[order] = np.arange(count)
            labels = np.minimum(rank[labels], max_obstacles - 1)
            count = max_obstacles
            order = np.arange(count)
        obstacles = []
        sort = np.argsort(labels, kind='stable')
        bounds = np.searchsorted(labels[sort], np.arange(count + 1))
        for k in order:
            members = pts[sort[bounds[k]:bounds[k + 1]]]
            lo, hi = members.min(axis=0), members.max(axis=0)
            centre = 0.5 * (lo + hi)
            radius = float(np.sqrt(((members - centre) ** 2).sum(axis=1).max()))
            # Unbalanced, non-compact trees build and answer faster for clouds like these.
            tree = cKDTree(members, balanced_tree=False, compact_nodes=False)
            obstacles.append(Obstacle(members, tree, centre, radius))
        return cls(tuple(obstacles), float(time), int(pts.shape[0]))

    def age(self, t: float) -> float:
        return float(t) - self.time

    def nearest(self, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Distances (m x K) and nearest points (m x K x 3) of every obstacle.

        Entries farther than ``max_distance`` are ``inf`` (their point is NaN).
        """
        query = np.asarray(query, dtype=float)
        m, k = query.shape[0], len(self.obstacles)
        dist = np.full((m, k), np.inf)
        near = np.full((m, k, 3), np.nan)
        if k == 0:
            return dist, near
        centres, radii = self._bounds
        diff = query[:, None, :] - centres[None]
        gap = np.sqrt((diff * diff).sum(axis=2)).min(axis=0) - radii  # bound per obstacle
        for i in np.flatnonzero(gap <= max_distance):
            obs = self.obstacles[i]
            if obs.points.shape[0] <= _BRUTE_FORCE:  # cheaper than a tree query
                gaps = query[:, None, :] - obs.points[None]
                sq = (gaps * gaps).sum(axis=2)
                idx = sq.argmin(axis=1)
                d = np.sqrt(sq[np.arange(m), idx])
                d[d > max_distance] = np.inf
            else:
                d, idx = obs.tree.query(query, k=1, distance_upper_bound=max_distance)
            hit = d < np.inf
            dist[hit, i] = d[hit]
            near[hit, i] = obs.points[idx[hit]]
        return dist, near

    @property
    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        bounds = self.__dict__.get('_bounds_cache')
        if bounds is None:
            bounds = (np.array([o.centre for o in self.obstacles]).reshape(-1, 3),
                      np.array([o.radius for o in self.obstacles]))
            object.__setattr__(self, '_bounds_cache', bounds)
        return bounds


# The 13 "forward" neighbours of a voxel: with their opposites, the 26-neighbourhood.
_FORWARD = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if (i, j, k) > (0, 0, 0)], dtype=np.int64)


def cluster_labels(points: np.ndarray, tolerance: float) -> np.ndarray:
    """Obstacle label (0..K-1) of every point: connected touching voxels (see module doc)."""
    cells = np.floor(points / tolerance).astype(np.int64)
    cells -= cells.min(axis=0) - 1  # every neighbour index >= 0
    dims = cells.max(axis=0) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    voxels, inverse = np.unique(keys, return_inverse=True)
    n = voxels.shape[0]
    if n == 1:
        return np.zeros(points.shape[0], dtype=int)
    # Every neighbour's coordinates lie in [0, dims): its key is exact, never wrapped.
    offsets = (_FORWARD[:, 0] * dims[1] + _FORWARD[:, 1]) * dims[2] + _FORWARD[:, 2]
    wanted = (voxels[None, :] + offsets[:, None]).ravel()  # (13 n,)
    at = np.searchsorted(voxels, wanted)
    at = np.minimum(at, n - 1)
    hit = voxels[at] == wanted
    src = np.tile(np.arange(n), len(offsets))[hit]
    graph = coo_matrix((np.ones(src.shape[0]), (src, at[hit])), shape=(n, n))
    _, voxel_label = connected_components(graph, directed=False)
    return voxel_label[inverse.reshape(-1)]
