"""Obstacle velocity estimation from successive obstacle sets.

The paper's fields (eq. 16-21) react to where the obstacle points are; the escape law
(:mod:`.escape`) and speed and separation monitoring (:mod:`.ssm`) also need how fast they
move. Each obstacle set is a k x 3 array of points in the base frame (m) with its time
stamp t (s, any monotonic origin: time is an argument, nothing here reads a clock). Per
frame:

Steps 1-3 are clustering.py's, the frozen result of the queries motion.py's.

1-2. Voxel reduction and clustering (clustering.py): voxels of edge ``voxel_size``, their
   centres linked within ``cluster_radius``, connected components as clusters, clusters of
   fewer than ``min_cluster_points`` points dropped as noise.
3. Reference point. The measurement of cluster j is the mean of its voxel centres,
   z_j = (1 / m_j) sum_v c_v (m_j voxels): every voxel counts once, so the density of the
   points (distance to the camera) does not bias it; its noise is sigma_m
   (``measurement_sigma``). A partial occlusion (the arm in front of a person) removes a
   part of the surface and moves z_j although the person did not move, and the shift then
   persists for as long as the occlusion does. So a change of the voxel count against the
   track's previous measurement (m_i) is modelled as a jump b of the reference point, a
   position-only process noise added to the prediction of that track for that cluster:

       sigma_b,ij = k_occ * |m_j - m_i| / max(m_j, m_i) * r_g,j                      (T1)

   with r_g,j the radius of gyration of the cluster's voxel centres and k_occ
   ``occlusion_gain``. The position follows the jump; the velocity, whose correlation with
   the position is not inflated, barely moves (a measurement-noise inflation would not do:
   the offset is still there in the next frame, and would be read as motion then).
4. Prediction with the constant-velocity model, per axis (the model is isotropic, so the
   6 x 6 covariance of [p, v] is kron(P, I_3) with P 2 x 2):

       x_k = F x_{k-1},  F = [[1, dt], [0, 1]],
       P_k = F P_{k-1} F^T + Q,  Q = q [[dt^3 / 3, dt^2 / 2], [dt^2 / 2, dt]]        (T2)

   (q = ``accel_psd``, the spectral density of a white acceleration noise, m^2/s^3).
5. Association: the squared Mahalanobis distance of cluster j to track i,

       d_ij^2 = ||z_j - p_i||^2 / (P_pp,i + sigma_b,ij^2 + sigma_m^2)                 (T3)

   is gated by ``gate_chi2`` and by ``gate_distance`` (m) on ||z_j - p_i||; the gated cost
   matrix is solved globally by scipy.optimize.linear_sum_assignment.
6. Update of each associated track, per axis, with P' = P + diag(sigma_b^2, 0) (T1),
   H = [1, 0] and the Kalman gain K = P' H^T / (P'_pp + sigma_m^2):

       x <- x + K (z - p),   P <- (I - K H) P'                                      (T4)

7. Life cycle: an unassociated cluster starts a tentative track (p = z, v = 0,
   P = diag(sigma_m^2, ``init_speed_sigma``^2)); a track is confirmed after
   ``confirm_hits`` associated frames and only confirmed tracks report a velocity; a
   tentative track dies at its first miss, a confirmed one after ``max_misses``
   consecutive misses or ``max_coast_time`` s without a cluster (it coasts on (T2) until
   then).
8. Splits: an unassociated cluster C that lies where a confirmed track i was one frame
   before is a piece of i that split off (a wall cut in two by the arm in front of it, a
   person's arm separating from the body), not something new. With V_C its voxels and
   W_i the previous frame's voxels of track i,

       share_i = |{v in V_C : min_w in W_i ||v - w|| <= cluster_radius}| / |V_C|     (T5)

   and i* the confirmed track of the largest share; if share_i* >= ``split_share``, the new
   track starts confirmed with p = z, v = v_i*, P = diag(sigma_m^2, P_vv,i*). A cluster
   where no confirmed track was (a person coming into view) starts tentative as in 7.

Queries (cheap, for a 500 Hz loop): :meth:`ObstacleTracker.velocity_near` finds, for each
query point (the end effector, each control sphere), the nearest clustered voxel of the
newest frame (one cKDTree query for all points) and returns its track's velocity;
:meth:`ObstacleTracker.approach_speed` returns the largest speed of any confirmed track
toward a point (the person speed v_h of ISO/TS 15066), or None while a new, unconfirmed
cluster is in view (its speed is unknown: the monitor then assumes 1.6 m/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from dia10_avoidance.core.config.safety import TrackerConfig
from dia10_avoidance.core.safety.clustering import Clusters, cluster_points
from dia10_avoidance.core.safety.motion import NearestObstacle, ObstacleMotion

__all__ = ['NearestObstacle', 'ObstacleMotion', 'ObstacleTracker', 'Track', 'cluster_points']

_NO_TRACK = -1


@dataclass(frozen=True)
class Track:
    """One tracked obstacle (a snapshot; the tracker keeps its own arrays)."""

    track_id: int
    position: np.ndarray  # (3,) m, base frame, filtered (at the time of the newest frame)
    velocity: np.ndarray  # (3,) m/s, base frame
    covariance: np.ndarray  # (6, 6) of [position, velocity], m^2, m^2/s, m^2/s^2
    speed_sigma: float  # m/s, standard deviation of each velocity component
    point_count: int  # points in the last associated cluster
    voxel_count: int  # voxels in the last associated cluster
    age: float  # s since the track was born
    hits: int  # associated frames
    misses: int  # consecutive frames without a cluster
    confirmed: bool

    @property
    def speed(self) -> float:
        return float(np.linalg.norm(self.velocity))


class ObstacleTracker:
    """Clusters, gated global association and a constant-velocity Kalman filter per track.

    Feed it every obstacle set with :meth:`update` (strictly increasing time stamps), query
    it with :meth:`velocity_near`, :meth:`approach_speed` and :attr:`tracks`.
    """

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.config = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        """Forget every track (e.g. when the time stamps jump back)."""
        self._x = np.zeros((0, 2, 3))  # per track: [position; velocity], each (3,)
        self._P = np.zeros((0, 2, 2))  # per track: covariance of one axis (isotropic model)
        self._ids = np.zeros(0, dtype=np.int64)
        self._hits = np.zeros(0, dtype=np.int64)
        self._misses = np.zeros(0, dtype=np.int64)
        self._born = np.zeros(0)
        self._last = np.zeros(0)
        self._voxels = np.zeros(0, dtype=np.int64)
        self._points = np.zeros(0, dtype=np.int64)
        self._next_id = 0
        self._t: float | None = None
        self._tree: cKDTree | None = None
        self._voxel_track = np.zeros(0, dtype=np.int64)  # track index of each query voxel
        self._motion = ObstacleMotion.empty()

    @property
    def time(self) -> float | None:
        """Time stamp of the newest frame (s), None before the first."""
        return self._t

    @property
    def confirmed(self) -> np.ndarray:
        return self._hits >= self.config.confirm_hits

    # -- the per-frame update ---------------------------------------------------------------

    def update(self, points: np.ndarray, t: float) -> list[Track]:
        """Process one obstacle set (k x 3, base frame, m) stamped ``t`` (s); return tracks.

        Rows with a non-finite coordinate are ignored. Raises ValueError when ``t`` is not
        after the previous stamp (call :meth:`reset` after a jump back in time).
        """
        t = float(t)
        if not np.isfinite(t):
            raise ValueError(f'time stamp must be finite, got {t}')
        if self._t is not None and t <= self._t:
            raise ValueError(f'time stamp {t} is not after the previous one {self._t}')
        clusters = cluster_points(points, self.config)
        previous = self._motion  # the previous frame's voxels and tracks, for (T5)
        if self._t is not None:
            self._drop(t - self._last > self.config.max_coast_time)
            self._predict(t - self._t)
        self._t = t
        pairs = self._associate(clusters)
        matched_tracks = np.array([i for i, _ in pairs], dtype=np.int64)
        matched_clusters = np.array([j for _, j in pairs], dtype=np.int64)
        self._correct(clusters, matched_tracks, matched_clusters)
        missed = np.ones(len(self._ids), dtype=bool)
        missed[matched_tracks] = False
        self._misses[missed] += 1
        confirmed = self.confirmed
        dead = missed & ((~confirmed) | (self._misses > self.config.max_misses))
        cluster_track = np.full(len(clusters.centres), _NO_TRACK, dtype=np.int64)
        cluster_track[matched_clusters] = matched_tracks
        unmatched = np.setdiff1d(np.arange(len(clusters.centres)), matched_clusters)
        cluster_track[unmatched] = self._birth(clusters, unmatched, t, previous)
        dead = np.concatenate([dead, np.zeros(len(unmatched), dtype=bool)])
        cluster_track = self._drop(dead, cluster_track)
        self._build_query(clusters, cluster_track)
        self._motion = self._snapshot()
        return self.tracks

    def _predict(self, dt: float) -> None:
        """(T2) for every track."""
        if len(self._ids) == 0:
            return
        F = np.array([[1.0, dt], [0.0, 1.0]])
        q = self.config.accel_psd
        Q = q * np.array([[dt ** 3 / 3.0, dt ** 2 / 2.0], [dt ** 2 / 2.0, dt]])
        self._x = np.einsum('ab,nbc->nac', F, self._x)
        self._P = F @ self._P @ F.T + Q

    def _jump_var(self, clusters: Clusters) -> np.ndarray:
        """(T1): sigma_b,ij^2 for every track i and cluster j."""
        m_j = clusters.voxel_counts[None, :].astype(float)
        m_i = self._voxels[:, None].astype(float)
        change = np.abs(m_j - m_i) / np.maximum(np.maximum(m_j, m_i), 1.0)
        return (self.config.occlusion_gain * change * clusters.gyration[None, :]) ** 2

    def _associate(self, clusters: Clusters) -> list[tuple[int, int]]:
        """(T3) and the gated global assignment; returns (track, cluster) index pairs."""
        n, m = len(self._ids), len(clusters.centres)
        if n == 0 or m == 0:
            return []
        self._jump = self._jump_var(clusters)
        diff = clusters.centres[None, :, :] - self._x[:, 0, None, :]
        dist2 = (diff ** 2).sum(axis=2)
        var = self._P[:, 0, 0, None] + self._jump + self.config.measurement_sigma ** 2
        maha = dist2 / var
        allowed = (maha <= self.config.gate_chi2) & (dist2 <= self.config.gate_distance ** 2)
        if not allowed.any():
            return []
        cost = np.where(allowed, maha, 1e9)
        rows, cols = linear_sum_assignment(cost)
        return [(int(i), int(j)) for i, j in zip(rows, cols, strict=True) if allowed[i, j]]

    def _correct(self, clusters: Clusters, tracks: np.ndarray, cl: np.ndarray) -> None:
        """(T4) for every associated track."""
        if len(tracks) == 0:
            return
        P = self._P[tracks].copy()
        P[:, 0, 0] += self._jump[tracks, cl]
        S = P[:, 0, 0] + self.config.measurement_sigma ** 2
        K = P[:, :, 0] / S[:, None]  # (k, 2)
        innovation = clusters.centres[cl] - self._x[tracks, 0, :]  # (k, 3)
        self._x[tracks] += K[:, :, None] * innovation[:, None, :]
        P_new = P - K[:, :, None] * P[:, None, 0, :]
        self._P[tracks] = 0.5 * (P_new + np.transpose(P_new, (0, 2, 1)))
        self._hits[tracks] += 1
        self._misses[tracks] = 0
        self._last[tracks] = self._t
        self._voxels[tracks] = clusters.voxel_counts[cl]
        self._points[tracks] = clusters.point_counts[cl]

    def _split_parents(self, clusters: Clusters, cl: np.ndarray,
                       previous: ObstacleMotion) -> np.ndarray:
        """(T5): for each cluster of ``cl``, the index of the live confirmed track it split
        off from, or -1."""
        parents = np.full(len(cl), _NO_TRACK, dtype=np.int64)
        share = self.config.split_share
        if share <= 0.0 or len(cl) == 0 or previous.tree is None or not previous.confirmed.any():
            return parents
        d, k = previous.tree.query(clusters.voxel_centres,
                                   distance_upper_bound=self.config.cluster_radius)
        owner = np.full(len(d), _NO_TRACK, dtype=np.int64)
        near = np.isfinite(d)
        owner[near] = previous.voxel_track[k[near]]
        known = owner >= 0
        known[known] = previous.confirmed[owner[known]]
        for n, j in enumerate(cl):
            mine = clusters.voxel_cluster == j
            owners, counts = np.unique(owner[mine & known], return_counts=True)
            if len(owners) == 0 or counts.max() < share * np.count_nonzero(mine):
                continue
            alive = np.flatnonzero(self._ids == previous.ids[owners[np.argmax(counts)]])
            if len(alive):
                parents[n] = alive[0]
        return parents

    def _birth(self, clusters: Clusters, cl: np.ndarray, t: float,
               previous: ObstacleMotion) -> np.ndarray:
        """New tracks for the clusters ``cl`` (tentative, or confirmed pieces of a track
        that split, (T5)); returns their track indices."""
        k = len(cl)
        first = len(self._ids)
        parents = self._split_parents(clusters, cl, previous)
        split = parents >= 0
        x = np.zeros((k, 2, 3))
        x[:, 0, :] = clusters.centres[cl]
        x[split, 1, :] = self._x[parents[split], 1, :]
        P = np.zeros((k, 2, 2))
        P[:, 0, 0] = self.config.measurement_sigma ** 2
        P[:, 1, 1] = self.config.init_speed_sigma ** 2
        P[split, 1, 1] = self._P[parents[split], 1, 1]
        hits = np.where(split, max(self.config.confirm_hits, 1), 1)
        self._x = np.concatenate([self._x, x])
        self._P = np.concatenate([self._P, P])
        self._ids = np.concatenate([self._ids, self._next_id + np.arange(k)])
        self._next_id += k
        self._hits = np.concatenate([self._hits, hits.astype(np.int64)])
        self._misses = np.concatenate([self._misses, np.zeros(k, dtype=np.int64)])
        self._born = np.concatenate([self._born, np.full(k, t)])
        self._last = np.concatenate([self._last, np.full(k, t)])
        self._voxels = np.concatenate([self._voxels, clusters.voxel_counts[cl]])
        self._points = np.concatenate([self._points, clusters.point_counts[cl]])
        return first + np.arange(k)

    def _drop(self, dead: np.ndarray, cluster_track: np.ndarray | None = None) -> np.ndarray:
        """Delete the tracks flagged ``dead``; re-index ``cluster_track`` accordingly."""
        keep = ~np.asarray(dead, dtype=bool)
        new_index = np.cumsum(keep) - 1
        for name in ('_x', '_P', '_ids', '_hits', '_misses', '_born', '_last', '_voxels',
                     '_points'):
            setattr(self, name, getattr(self, name)[keep])
        if cluster_track is None:
            return np.zeros(0, dtype=np.int64)
        valid = cluster_track >= 0
        alive = np.zeros_like(valid)
        alive[valid] = keep[cluster_track[valid]]
        out = np.full_like(cluster_track, _NO_TRACK)
        out[alive] = new_index[cluster_track[alive]]
        return out

    def _build_query(self, clusters: Clusters, cluster_track: np.ndarray) -> None:
        if len(clusters.centres) == 0:
            self._tree = None
            self._voxel_track = np.zeros(0, dtype=np.int64)
            return
        self._tree = clusters.tree
        self._voxel_track = cluster_track[clusters.voxel_cluster]

    # -- outputs and queries ----------------------------------------------------------------

    @property
    def tracks(self) -> list[Track]:
        """Every live track (tentative and confirmed), oldest first."""
        out = []
        confirmed = self.confirmed
        for i in range(len(self._ids)):
            P = self._P[i]
            out.append(Track(
                track_id=int(self._ids[i]), position=self._x[i, 0].copy(),
                velocity=self._x[i, 1].copy(), covariance=np.kron(P, np.eye(3)),
                speed_sigma=float(np.sqrt(P[1, 1])), point_count=int(self._points[i]),
                voxel_count=int(self._voxels[i]), age=float(self._t - self._born[i]),
                hits=int(self._hits[i]), misses=int(self._misses[i]),
                confirmed=bool(confirmed[i])))
        return out

    @property
    def motion(self) -> ObstacleMotion:
        """An immutable snapshot of the queries after the newest frame (safe to hand to
        another thread: :meth:`update` builds a new one and never changes an old one)."""
        return self._motion

    def velocity_near(self, points: np.ndarray) -> NearestObstacle:
        """:meth:`ObstacleMotion.velocity_near` of the newest frame."""
        return self._motion.velocity_near(points)

    def approach_speed(self, point: np.ndarray, n_sigma: float = 0.0) -> float | None:
        """:meth:`ObstacleMotion.approach_speed` of the newest frame."""
        return self._motion.approach_speed(point, n_sigma)

    def _snapshot(self) -> ObstacleMotion:
        return ObstacleMotion(
            time=self._t, tree=self._tree, voxel_track=self._voxel_track.copy(),
            ids=self._ids.copy(), position=self._x[:, 0].copy(), velocity=self._x[:, 1].copy(),
            speed_sigma=np.sqrt(self._P[:, 1, 1]), confirmed=self.confirmed.copy(),
            tentative_in_view=bool(np.any(~self.confirmed & (self._misses == 0))))
