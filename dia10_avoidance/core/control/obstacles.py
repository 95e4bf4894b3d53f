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
4. all points go into one scipy cKDTree over (x, y, z, k s) with k the obstacle's number and
   s = ``LABEL_SPACING`` (1e6 m, far beyond any range of the controller): a query point
   (x, y, z, k s) finds the nearest point *of obstacle k* at its exact 3-D distance (the
   fourth coordinates are equal, their difference is exactly 0), and no point of another
   obstacle is ever within range.

Per cycle :meth:`ObstacleSet.nearest` returns, for every query point and every obstacle, the
distance to the obstacle's nearest point and that point: an obstacle acts on a control point
through its nearest point only (its distance eta_k), whatever its number of points. It is
one tree query for all (query point, obstacle) pairs (a cKDTree call costs about 25 us
before it searches anything, on the 2-core machine); pairs whose bound (the obstacle's
bounding sphere) is out of range are not queried at all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from dia10_avoidance.core.control import kdtree
from dia10_avoidance.core.control.compiled import AVAILABLE as KERNELS

LABEL_SPACING = 1e6  # m between the obstacles along the index's fourth coordinate


@dataclass(frozen=True)
class Obstacle:
    """One obstacle: its points and a bounding sphere."""

    points: np.ndarray  # (k, 3)
    centre: np.ndarray  # (3,)
    radius: float


class ObstacleIndex:
    """One cKDTree over the points of every obstacle (module docstring, step 4)."""

    def __init__(self, obstacles: tuple[Obstacle, ...],
                 pause: Callable[[], object] | None = None) -> None:
        pause = pause or _no_pause
        points = np.vstack([o.points for o in obstacles])
        labels = np.repeat(np.arange(len(obstacles), dtype=float),
                           [o.points.shape[0] for o in obstacles])
        pause()
        self._points, self._point_labels = points, labels  # for the cKDTree, when built
        self._tree: cKDTree | None = None
        if KERNELS:
            # the compiled loop's trees, one per obstacle (kdtree.py; the GIL released); the
            # cKDTree of nearest() is built when first asked for
            sizes = [o.points.shape[0] for o in obstacles]
            starts = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
            self.kd = kdtree.build(np.ascontiguousarray(points, dtype=float), starts,
                                   kdtree.LEAF)
        else:
            self.kd = None
            self._tree = self._build_tree()
        pause()
        # The trees answer index N for "none in range": that row is NaN.
        self.padded = np.vstack([points, np.full((1, 3), np.nan)])
        self.centres = np.array([o.centre for o in obstacles]).reshape(-1, 3)
        self.radii = np.array([o.radius for o in obstacles])
        self.labels = np.arange(len(obstacles), dtype=float) * LABEL_SPACING

    @property
    def tree(self) -> cKDTree:
        """The cKDTree of :meth:`ObstacleSet.nearest` (built on first use where the compiled
        trees are in use)."""
        if self._tree is None:
            self._tree = self._build_tree()
        return self._tree

    def _build_tree(self) -> cKDTree:
        # Unbalanced, non-compact trees build and answer faster for clouds like these.
        rows = np.column_stack([self._points, self._point_labels * LABEL_SPACING])
        return cKDTree(rows, balanced_tree=False, compact_nodes=False)  # no GIL


@dataclass(frozen=True)
class ObstacleSet:
    """The obstacles of one cloud and the time it arrived (seconds, the controller's clock).

    ``index`` is built from ``obstacles`` when not given (once per cloud, not per cycle).
    """

    obstacles: tuple[Obstacle, ...]
    time: float
    count: int  # number of points
    # The tracked velocities of this set (obstacle_tracking.ObstacleMotion), when the
    # controller estimates them (escape, speed and separation monitoring); else None.
    motion: Any = None
    # One cKDTree over the points of the obstacles the separation monitor counts (the
    # controller builds it in observe() when SSM is on); else None.
    separation_tree: Any = field(default=None, repr=False, compare=False)
    # A cKDTree over the monitor's points where a body leaves the cameras' view
    # (core/safety/reach_over.py, R1), when ssm.reach_over is on and any are; else None.
    reach_over_tree: Any = field(default=None, repr=False, compare=False)
    index: ObstacleIndex | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.index is None and self.obstacles:
            object.__setattr__(self, 'index', ObstacleIndex(self.obstacles))

    def __len__(self) -> int:
        return len(self.obstacles)

    @classmethod
    def empty(cls, time: float) -> ObstacleSet:
        """A cloud with no points: fresh data that says the workspace is clear."""
        return cls((), float(time), 0)

    @classmethod
    def build(cls, points: np.ndarray, time: float, cluster_tolerance: float = 0.1,
              max_obstacles: int = 16,
              pause: Callable[[], object] | None = None, min_points: int = 1) -> ObstacleSet:
        """Group and index ``points`` (k x 3, m, base frame); non-finite rows are dropped,
        and so are groups of fewer than ``min_points`` points (sensor noise: an isolated
        flying pixel; 1 keeps every point, as the paper does).

        ``pause``, when given, is called between the steps (each well under a millisecond
        at 20k points): a node's real-time loop can run there (nodes/_realtime.py).
        """
        pause = pause or _no_pause
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if pts.shape[0] == 0:
            return cls.empty(time)
        pause()
        labels = cluster_labels(pts, cluster_tolerance, pause)
        pause()
        count = int(labels.max()) + 1
        sizes = np.bincount(labels, minlength=count)
        if min_points > 1 and sizes.min() < min_points:
            keep = sizes[labels] >= min_points
            if not keep.any():
                return cls.empty(time)
            pts = pts[keep]
            _, labels = np.unique(labels[keep], return_inverse=True)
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
        pause()
        for k in order:
            members = pts[sort[bounds[k]:bounds[k + 1]]]
            lo, hi = members.min(axis=0), members.max(axis=0)
            centre = 0.5 * (lo + hi)
            radius = float(np.sqrt(((members - centre) ** 2).sum(axis=1).max()))
            obstacles.append(Obstacle(members, centre, radius))
            pause()
        obstacles = tuple(obstacles)
        return cls(obstacles, float(time), int(pts.shape[0]),
                   index=ObstacleIndex(obstacles, pause))

    def age(self, t: float) -> float:
        return float(t) - self.time

    def nearest(self, query: np.ndarray, max_distance: float) -> tuple[np.ndarray, np.ndarray]:
        """Distances (m x K) and nearest points (m x K x 3) of every obstacle.

        Entries farther than ``max_distance`` (m, below 1e5) are ``inf`` (their point is NaN).
        """
        query = np.asarray(query, dtype=float)
        m, k = query.shape[0], len(self.obstacles)
        dist = np.full((m, k), np.inf)
        if k == 0:
            return dist, np.full((m, k, 3), np.nan)
        if not max_distance < 0.1 * LABEL_SPACING:
            raise ValueError(f'max_distance {max_distance} m is not below '
                             f'{0.1 * LABEL_SPACING:g} m')
        index = self.index
        diff = query[:, None, :] - index.centres[None]
        # A lower bound of each pair's distance: to the obstacle's bounding sphere.
        reach = np.einsum('mki,mki->mk', diff, diff) <= (max_distance + index.radii) ** 2
        rows, cols = np.nonzero(reach)
        if rows.size == 0:
            return dist, np.full((m, k, 3), np.nan)
        pairs = np.empty((rows.size, 4))
        pairs[:, :3] = query[rows]
        pairs[:, 3] = index.labels[cols]
        d, idx = index.tree.query(pairs, k=1, distance_upper_bound=max_distance)
        dist[rows, cols] = d
        if rows.size == m * k:  # every pair queried, in row-major order
            return dist, index.padded[idx].reshape(m, k, 3)
        near = np.full((m, k, 3), np.nan)
        near[rows, cols] = index.padded[idx]
        return dist, near


# The 13 "forward" neighbours of a voxel: with their opposites, the 26-neighbourhood.
_FORWARD = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if (i, j, k) > (0, 0, 0)], dtype=np.int64)


def _no_pause() -> None:
    return None


def cluster_labels(points: np.ndarray, tolerance: float,
                   pause: Callable[[], object] | None = None) -> np.ndarray:
    """Obstacle label (0..K-1) of every point: connected touching voxels (see module doc).

    ``pause`` as in :meth:`ObstacleSet.build`."""
    pause = pause or _no_pause
    cells = np.floor(points / tolerance).astype(np.int64)
    cells -= cells.min(axis=0) - 1  # every neighbour index >= 0
    dims = cells.max(axis=0) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    pause()
    voxels, inverse = np.unique(keys, return_inverse=True)
    pause()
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
    pause()
    _, voxel_label = connected_components(graph, directed=False)
    return voxel_label[inverse.reshape(-1)]
