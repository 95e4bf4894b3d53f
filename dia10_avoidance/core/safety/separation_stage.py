"""The speed and separation monitoring stage of a control cycle, and the evasion (EVADING).

Each cycle (:meth:`SeparationStage.monitor`, S1-S8 of ssm.py): the separation d from the
control spheres' surfaces and the tool point to the nearest obstacle point within
``ssm.monitor_range``, the person's speed toward that robot point from the tracked
velocities (None: unknown, the standard's 1.6 m/s) and the robot's speed toward the
obstacles, max_i n_i . c_i_dot with c_i_dot = J_c,i u of the previous command (the tool:
J_p u). Point groups of fewer than ``ssm.min_points`` points are sensor noise (flying pixels
at depth edges) and are left out of the monitor's index (the controller's observe()): a
single point of unknown speed would otherwise stop the arm (S_p at 1.6 m/s is about 1 m)
and keep it from resuming.

The evasion (:meth:`SeparationStage.evasion`, with ``ssm.evade_in_stop``; status EVADING,
beyond the standard, whose protective stop is a stop): with no task to keep, each monitored
point i (control sphere surface or tool) at gap d_i from its nearest obstacle point moves
straight away from it with eq. (19)'s profile over the longer range R:

    n_i . J_i u = V / (1 + exp((d_i (2 / R) - 1) b)),    V = ``ssm.evade_speed``,
    w_o J_o u = w_o K_o e_o   (hold the orientation of the stop's start, w_o = 0.3)

(n_i away from the obstacle point, J_i the point Jacobian, so n_i . J_i = grad eta_i),
solved by weighted damped least squares (damped_least_squares.py; W of eq. 8-9, l =
singularity.damping), so the joints near their limits move least and the orientation gives
before a point does. The longer range makes room before a reaching hand arrives: within R
the arm keeps backing off while anyone stays that close. The controller then scales the
result so that :meth:`SeparationStage.toward_speed` (every control sphere and the tool,
toward its nearest obstacle point now and toward where that point's track takes it over the
stopping time) stays within ``ssm.evade_toward_speed``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.control.damped_least_squares import weighted_dls
from dia10_avoidance.core.control.joint_weights import JointWeights
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.point_gradients import distance_gradients
from dia10_avoidance.core.control.speed_profile import profile_speeds
from dia10_avoidance.core.model.control_points import ControlFrame
from dia10_avoidance.core.safety.reach_over import ReachOver
from dia10_avoidance.core.safety.ssm import SsmMonitor, SsmOutput
from dia10_avoidance.core.safety.tracking import ObstacleMotion

ORIENTATION_WEIGHT = 0.3  # w_o of the evasive stop


@dataclass(frozen=True)
class MonitoredPoints:
    """The robot points the monitor watches in a cycle."""

    spheres: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    normals: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # toward obstacle
    tool_normal: np.ndarray | None = None  # None: no obstacle near the tool
    gaps: np.ndarray = field(default_factory=lambda: np.zeros(0))  # sphere surface gaps, m
    tool_gap: float = math.inf  # m
    nearest: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # per sphere, m
    tool_nearest: np.ndarray | None = None  # the obstacle point nearest the tool, m


NOTHING_MONITORED = MonitoredPoints()


class SeparationStage:
    """The monitor (ssm.py) fed from the cycle's kinematics and obstacle set."""

    def __init__(self, cfg: ControllerConfig, radii: np.ndarray, weights: JointWeights) -> None:
        self.cfg = cfg
        self.ssm = SsmMonitor(cfg.ssm)
        self.radii = np.append(radii, 0.0)  # the last query row is the tool point
        self.weights = weights
        self.points = NOTHING_MONITORED
        self.reach_over: ReachOver | None = None  # with ssm.reach_over and the cameras (R2)

    def monitor(self, frame: ControlFrame, query: np.ndarray | None,
                obstacles: ObstacleSet | None, t: float, u_prev: np.ndarray,
                fields_nearest: tuple[np.ndarray, np.ndarray, float] | None = None
                ) -> SsmOutput:
        """One step of the monitor (the module docstring); ``query``: the sphere centres
        and the tool point (last row), None without obstacles.

        ``fields_nearest``: when the monitor has its own input (cloud_filter's monitor
        output), the fields' nearest obstacle point per query row (distance m, inf: none;
        the point) and their set's capture time (s). Whatever the fields react to is
        monitored too: a hand that has just come into view can be a group the fields count
        (at least ``obstacles.min_points`` points of the fine cloud) while it fills fewer
        than ``ssm.min_points`` cells of the monitor's coarser cloud; without this the
        fields would push the arm at it for a frame or two before the monitor stops it."""
        tree = None if obstacles is None else obstacles.separation_tree
        if (tree is None and fields_nearest is None) or query is None:
            self.points = NOTHING_MONITORED
            return self.ssm.step(t, math.inf, 0.0, 0.0)
        reach = self.cfg.ssm.monitor_range
        d_row = np.full(query.shape[0], np.inf)
        nearest = np.zeros_like(query)
        if tree is not None:
            d_row, idx = tree.query(query, k=1, distance_upper_bound=reach)
            found = np.isfinite(d_row)
            nearest[found] = tree.data[idx[found]]
        if fields_nearest is not None:
            dist, points, _ = fields_nearest
            closer = dist < d_row
            d_row = np.where(closer, dist, d_row)
            nearest[closer] = points[closer]
        if self.reach_over is not None and obstacles is not None:
            # an arm that may go on beyond where its body leaves the view (reach_over.py)
            d_r, cut = self.reach_over.bound(obstacles.reach_over_tree, query, reach)
            closer = d_r < d_row
            d_row = np.where(closer, d_r, d_row)
            nearest[closer] = cut[closer]
        seen = np.isfinite(d_row)
        if not seen.any():
            self.points = NOTHING_MONITORED
            return self.ssm.step(t, math.inf, 0.0, 0.0)
        radii = self.radii
        toward = np.where(seen[:, None], nearest - query, 0.0)  # robot point -> obstacle
        length = np.linalg.norm(toward, axis=1)
        normals = toward / np.maximum(length, 1e-9)[:, None]
        gaps = np.where(seen, d_row - radii, np.inf)
        i = int(np.argmin(gaps))
        separation = float(max(gaps[i], 0.0)) if gaps[i] > 0.0 else float(gaps[i])
        robot_point = query[i] + radii[i] * normals[i]
        spheres = np.flatnonzero(seen[:-1])
        self.points = MonitoredPoints(spheres, normals[spheres],
                                      normals[-1] if seen[-1] else None, gaps[spheres],
                                      float(gaps[-1]), nearest[spheres],
                                      nearest[-1] if seen[-1] else None)
        robot_speed = self.toward_speed(frame, u_prev)
        capture = obstacles.time if obstacles is not None else fields_nearest[2]
        return self.ssm.step(t, separation, self.person_speed(obstacles, nearest[i],
                                                                   robot_point), robot_speed,
                             capture)

    def person_speed(self, obstacles: ObstacleSet | None, nearest: np.ndarray,
                     robot_point: np.ndarray) -> float | None:
        """v_h for (S2): the largest speed of a confirmed track toward the robot point, if
        the nearest obstacle point belongs to a confirmed track; else None (unknown: a new
        obstacle, or points the tracker treats as noise, may be anything, so the monitor
        assumes the standard's speed)."""
        motion = None if obstacles is None else obstacles.motion
        if not isinstance(motion, ObstacleMotion):
            return None
        owner = motion.velocity_near(nearest)
        tc = self.cfg.tracking
        if owner.track_id[0] < 0 or owner.distance[0] > tc.voxel_size + tc.cluster_radius:
            return None
        return motion.approach_speed(robot_point)

    def toward_speed(self, frame: ControlFrame, u: np.ndarray,
                     obstacles: ObstacleSet | None = None, horizon: float = 0.0) -> float:
        """Largest speed (m/s) of a monitored robot point (every control sphere with an
        obstacle point within ``ssm.monitor_range``, and the tool) toward its nearest
        obstacle point under the joint velocity u (0 when none is monitored). With a
        ``horizon`` T (s) and tracked velocities, also toward where that point goes:
        o + v tau for tau = T/2 and T, v the velocity of the track that owns o (zero when
        no confirmed track does)."""
        pts = self.points
        speeds = [0.0]
        if len(pts.spheres):
            grads = distance_gradients(frame.world_jacobian, frame.support_mask,
                                       frame.centres, pts.spheres, pts.normals)
            speeds.append(float((grads @ u).max()))
        tool_v = frame.jacobian[:3] @ u
        if pts.tool_normal is not None:
            speeds.append(float(pts.tool_normal @ tool_v))
        for normals, tool_normal in self._predicted_normals(frame, obstacles, horizon):
            if len(pts.spheres):
                grads = distance_gradients(frame.world_jacobian, frame.support_mask,
                                           frame.centres, pts.spheres, normals)
                speeds.append(float((grads @ u).max()))
            if tool_normal is not None:
                speeds.append(float(tool_normal @ tool_v))
        return max(speeds)

    def _predicted_normals(self, frame: ControlFrame, obstacles: ObstacleSet | None,
                           horizon: float) -> list[tuple[np.ndarray, np.ndarray | None]]:
        """Unit vectors from each monitored sphere centre (and the tool) toward its nearest
        obstacle point moved by its track's velocity over tau = T/2 and T."""
        pts = self.points
        motion = None if obstacles is None else obstacles.motion
        if horizon <= 0.0 or not isinstance(motion, ObstacleMotion):
            return []
        origins = frame.centres[pts.spheres]
        nearest = pts.nearest
        if pts.tool_nearest is not None:
            origins = np.vstack([origins, frame.tool_position[None]])
            nearest = np.vstack([nearest, pts.tool_nearest[None]])
        if not len(nearest):
            return []
        owner = motion.velocity_near(nearest)
        tc = self.cfg.tracking
        known = (owner.track_id >= 0) & (owner.distance <= tc.voxel_size + tc.cluster_radius)
        velocity = np.where(known[:, None], np.nan_to_num(owner.velocity), 0.0)
        if not velocity.any():
            return []
        out = []
        for tau in (0.5 * horizon, horizon):
            toward = nearest + tau * velocity - origins
            normals = toward / np.maximum(np.linalg.norm(toward, axis=1), 1e-9)[:, None]
            if pts.tool_nearest is not None:
                out.append((normals[:-1], normals[-1]))
            else:
                out.append((normals, None))
        return out

    def evasion(self, frame: ControlFrame, theta: np.ndarray,
                e_o: np.ndarray) -> np.ndarray | None:
        """The evasive stop's joint velocity (the module docstring), None when no monitored
        point is within ``ssm.evade_range`` of an obstacle."""
        cfg = self.cfg
        pts = self.points
        reach = cfg.ssm.evade_range
        rows = [ORIENTATION_WEIGHT * frame.jacobian[3:]]
        rhs = [ORIENTATION_WEIGHT * np.clip(cfg.ko * e_o, -cfg.limits.max_tool_angular_speed,
                                            cfg.limits.max_tool_angular_speed)]
        near = pts.gaps <= reach
        if near.any():
            rows.append(distance_gradients(frame.world_jacobian, frame.support_mask,
                                           frame.centres, pts.spheres[near],
                                           -pts.normals[near]))
            rhs.append(self.evade_profile(pts.gaps[near]))
        if pts.tool_normal is not None and pts.tool_gap <= reach:
            rows.append(((-pts.tool_normal) @ frame.jacobian[:3])[None, :])
            rhs.append(self.evade_profile(np.array([pts.tool_gap])))
        if len(rows) == 1:
            return None
        return weighted_dls(np.vstack(rows), np.concatenate(rhs), 1.0 / self.weights(theta),
                            cfg.singularity.damping)

    def evade_profile(self, gaps: np.ndarray) -> np.ndarray:
        """Eq. (19)'s profile over ``ssm.evade_range`` with speed ``ssm.evade_speed``, m/s."""
        ssm = self.cfg.ssm
        return profile_speeds(np.maximum(gaps, 0.0), ssm.evade_speed, ssm.evade_range,
                              self.cfg.ee_b)
