"""The stage of a control cycle below S_p: the protective stop, or the opt-in evasion.

PROTECTIVE_STOP (ISO/TS 15066 as written): the command goes to rest within
``ssm.stop_time`` T_s and holds zero, the repulsion included: every joint decelerates at

    r_j = max(a_j, |u_j(0)| / T_s),   |u_j| <- max(0, |u_j| - r_j dt)

(a_j its acceleration limit, u(0) the command when the stop began), kept inside the position
box. EVADING (``ssm.evade_in_stop``, beyond the standard): the evasion of
separation_stage.py, scaled so that no control sphere and not the tool moves toward an
obstacle point, or toward where that point's track takes it over T_s, faster than
``ssm.evade_toward_speed``, and by the stale-data speed factor as every other motion.
"""

from __future__ import annotations

import numpy as np

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.control.motion_limits import CommandLimiter, MotionLimits
from dia10_avoidance.core.control.obstacle_fields import ObstacleFields
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.output import ControlOutput, nan3, status_of
from dia10_avoidance.core.control.pose_control import orientation_error
from dia10_avoidance.core.control.status import StatusFlags
from dia10_avoidance.core.model.control_points import ControlFrame
from dia10_avoidance.core.safety.separation_stage import SeparationStage
from dia10_avoidance.core.safety.ssm import SsmOutput


class StopStage:
    """What the arm does while the monitor's scale is 0 (the module docstring)."""

    def __init__(self, cfg: ControllerConfig, separation: SeparationStage,
                 limiter: CommandLimiter, limits: MotionLimits, period: float) -> None:
        self.cfg = cfg
        self.separation = separation
        self.limiter = limiter
        self.limits = limits
        self.period = period
        self.n = limits.lower.shape[0]
        self._rotation: np.ndarray | None = None  # held while evading
        self._rate: np.ndarray | None = None  # rad/s^2 per joint, in a protective stop

    def reset(self) -> None:
        """The monitor's scale is above 0 again (or the command was reset)."""
        self._rotation = None
        self._rate = None

    def step(self, t: float, frame: ControlFrame, theta_c: np.ndarray,
             fields: ObstacleFields, monitor: SsmOutput, flags: StatusFlags, reason: str,
             speed: float, obstacles: ObstacleSet | None) -> ControlOutput:
        """Separation at or below S_p: the task stops (the reference restarts from the
        measured pose when the monitor resumes).

        PROTECTIVE_STOP (the standard's stop): the command goes to rest within
        ``ssm.stop_time`` (:meth:`brake`) and holds zero, the repulsion included.
        With ``ssm.evade_in_stop`` (beyond ISO/TS 15066, status EVADING) the arm moves
        toward the evasion of separation_stage.py instead, scaled so that no control sphere
        and not the tool moves toward any obstacle point, or any tracked person's position
        predicted over the stopping time, faster than ``ssm.evade_toward_speed``, and within
        the stale-data speed factor ``speed``.
        """
        cfg = self.cfg
        u = None
        if cfg.ssm.evade_in_stop:
            if self._rotation is None:
                self._rotation = frame.tool_rotation.copy()
            e_o = orientation_error(self._rotation, frame.tool_rotation)
            u = self.separation.evasion(frame, theta_c, e_o)
        if u is None:
            self._rotation = None
            flags |= StatusFlags.PROTECTIVE_STOP
            reason = reason or (f'protective stop: separation {monitor.separation:.3f} m '
                                f'<= S_p {monitor.protective_distance:.3f} m')
            u = self.brake(theta_c)
            return ControlOutput(t, u, status_of(flags), flags, reason, frame,
                                 links=fields.links, ee=fields.ee, ssm=monitor)
        self._rate = None
        flags |= StatusFlags.EVADING
        reason = reason or (f'evading: separation {monitor.separation:.3f} m '
                            f'<= S_p {monitor.protective_distance:.3f} m')
        u = u * speed  # the stale-data speed factor, as every other motion
        fastest = self.separation.toward_speed(frame, u, obstacles, cfg.ssm.stop_time)
        if fastest > cfg.ssm.evade_toward_speed:
            u = u * (cfg.ssm.evade_toward_speed / fastest)
        limited = self.limiter.apply(u, np.zeros(self.n), theta_c, speed)
        if limited.at_limit:
            flags |= StatusFlags.JOINT_LIMIT
        return ControlOutput(t, limited.u.copy(), status_of(flags), flags, reason, frame,
                             None, nan3(), e_o, None, u, None, fields.links, fields.ee,
                             speed_scale=0.0, limited=limited, ssm=monitor)

    def brake(self, theta_c: np.ndarray) -> np.ndarray:
        """The protective stop's command: every joint to rest within ``ssm.stop_time`` T_s,
        at the rate r_j = max(a_j, |u_j(0)| / T_s) fixed when the stop begins (a_j the
        acceleration limit), |u_j| <- max(0, |u_j| - r_j dt), kept inside the position box."""
        u = self.limiter.u
        if self._rate is None:
            stop_time = self.cfg.ssm.stop_time
            quick = (np.abs(u) / stop_time if stop_time > 0.0
                     else np.full(self.n, np.inf))
            self._rate = np.maximum(self.limits.max_acceleration, quick)
        u = np.sign(u) * np.maximum(np.abs(u) - self._rate * self.period, 0.0)
        lo, hi = self.limits.velocity_box(theta_c, self.period)
        u = np.clip(u, lo, hi)
        self.limiter.set(u)
        return u
