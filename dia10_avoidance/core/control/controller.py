"""The reactive controller: the paper's law (eq. 7-22) as a pipeline of stages, stepped with
time as an argument.

One cycle of :meth:`ReactiveController.step` (time ``t`` in seconds on any monotonic clock),
each stage a module with a typed result:

1. Inputs (inputs.py, :class:`~.inputs.JointInput`, :class:`~.inputs.ObstacleInput`): no
   usable joint state: zero at once (JOINT_STATE_STALE); stale obstacle data: slow or stop
   (OBSTACLE_STALE).
2. Paused, halted, or stopped for stale data: ramp to rest within the acceleration limit.
3. Kinematics (model/control_points.py): tool pose, J (eq. 4), sphere centres.
4. Obstacle fields (obstacle_fields.py, :class:`~.obstacle_fields.ObstacleFields`): the
   nearest point of each obstacle to each sphere and the tool, sigma (eq. 16-17), f_r (eq.
   18-21).
5. Speed and separation monitoring (safety/separation_stage.py, ``ssm.enabled``): a scale s
   of the reference and the tool speed limits (S1-S7); s = 0 is a protective stop: the arm
   comes to rest within ``ssm.stop_time`` (PROTECTIVE_STOP), or, with ``ssm.evade_in_stop``,
   moves away and never toward anyone (EVADING).
6. Reference (references.py) at the reference time tau: p_d, p_d_dot, R_d, omega_d.
7. Escape (safety/escape_stage.py, ``escape.enabled``): f_r turned away from a fast
   obstacle's path (E1-E8).
8. Yielding (yielding.py, ``ee_yield.enabled``): the offset o of p_d that follows f_r and,
   with ``ee_yield.links``, the tool velocity that backs the threatened links away (Y1-Y3).
9. Cartesian law (cartesian_law.py): v_c of eq. (11, 13, 22), capped at the tool limits.
10. Weighted solve (weighted_solve.py): u_task = J_w^+ v_c (eq. 7-9, damped), u_null =
    alpha J_w^# W^-1 sigma (eq. 14-17), blocked joint columns out.
11. Limits (motion_limits.py, :class:`~.motion_limits.CommandLimiter`): velocity,
    acceleration, position guard.

Whenever the arm was not tracking (start-up, stale joint state, pause, halt, stop) the
reference restarts from the *measured* pose at rest toward its target, so the arm never
jumps. The object holds no clock and no ROS: a node and the scenario runner step the same
object. Obstacle sets come from :meth:`ReactiveController.observe` (once per cloud, in the
caller's cloud thread: it also runs the obstacle tracker when escape or SSM needs
velocities); :meth:`ReactiveController.step` reads them (once per cycle). Which
implementation of the compiled laws runs is chosen once, by ``laws`` (laws.py).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math

import numpy as np

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.cartesian_law import cartesian_law
from dia10_avoidance.core.control.controller_setup import motion_limits, warm_up
from dia10_avoidance.core.control.ee_repulsion import EeField
from dia10_avoidance.core.control.inputs import check_joints, check_obstacles
from dia10_avoidance.core.control.joint_weights import JointWeights
from dia10_avoidance.core.control.laws import ControlLaws, default_laws
from dia10_avoidance.core.control.link_repulsion import LinkField
from dia10_avoidance.core.control.motion_limits import CommandLimiter
from dia10_avoidance.core.control.obstacle_fields import NO_FIELDS
from dia10_avoidance.core.control.obstacle_intake import ObstacleIntake
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.output import ControlOutput, status_of
from dia10_avoidance.core.control.posture import posture_objective, posture_projection
from dia10_avoidance.core.control.pseudo_inverse import Damping
from dia10_avoidance.core.control.reaction import ThreatLaw, threat_scale
from dia10_avoidance.core.control.references import (
    PathLimits,
    PoseSample,
    ReferenceGenerator,
    return_limits,
)
from dia10_avoidance.core.control.status import StatusFlags
from dia10_avoidance.core.control.task_return import TaskReturn
from dia10_avoidance.core.control.unseen_space import UnseenGuard, seen_volume_of
from dia10_avoidance.core.control.weighted_solve import WeightedSolve
from dia10_avoidance.core.control.yielding import YieldDrive, YieldingOffset, YieldingStage
from dia10_avoidance.core.model.control_points import ControlFrame, ControlPoints
from dia10_avoidance.core.model.kinematics import RobotModel, quaternion_to_matrix
from dia10_avoidance.core.model.reach import unreachable
from dia10_avoidance.core.perception.seen_volume import SeenVolume
from dia10_avoidance.core.safety.escape_stage import EscapeStage
from dia10_avoidance.core.safety.reach_over import ReachOver
from dia10_avoidance.core.safety.separation_stage import SeparationStage
from dia10_avoidance.core.safety.stop_stage import StopStage
from dia10_avoidance.core.safety.tracking import ObstacleTracker

__all__ = ['ControlOutput', 'ReactiveController']


class ReactiveController:
    """The 500 Hz reactive controller as a pure object (see the module docstring)."""

    def __init__(self, robot: RobotModel, cfg: ControllerConfig, sphere_spacing: float = 0.1,
                 q_template: np.ndarray | None = None,
                 laws: ControlLaws | None = None, monitor_input: bool = False) -> None:
        self.robot = robot
        # the monitor and the tracker take their own, longer-range input (observe_monitor)
        self.monitor_input = bool(monitor_input)
        self.cfg = cfg
        self.n = robot.n
        self.period = 1.0 / cfg.rate_hz
        self.laws = default_laws() if laws is None else laws
        self.points = ControlPoints(robot, sphere_spacing)
        self.q_template = (robot.neutral() if q_template is None
                           else np.array(q_template, dtype=float))
        if self.q_template.shape != (robot.nq,):
            raise ValueError(f'q_template has shape {self.q_template.shape}, '
                             f'expected ({robot.nq},)')
        self.limits = motion_limits(robot, cfg)
        self.weights = JointWeights(robot.theta_lower, robot.theta_upper,
                                    cfg.limits.weight_max)  # eq. (8-9)
        ref = cfg.reference
        self.reference = ReferenceGenerator(PathLimits(
            ref.speed, ref.acceleration, ref.angular_speed, ref.angular_acceleration))
        # the return to the task after a stop (task_return.py, references.py R1)
        self.task_return = TaskReturn(self.reference.limits, return_limits(
            self.reference.limits, ref.return_speed, ref.return_acceleration))
        goal_r = quaternion_to_matrix(cfg.goal_orientation)
        if ref.mode == 'waypoints':
            pts = np.array(ref.waypoints, dtype=float).reshape(-1, 3)
            self.reference.set_plan([(p, goal_r) for p in pts], 0.0, ref.loop, ref.dwell)
        else:
            pts = np.array([cfg.goal_position], dtype=float)
            self.reference.set_plan([(pts[0], goal_r)], 0.0)
        far = unreachable(robot, self.q_template, pts, goal_r)
        if far:
            i, e_p, e_o = far[0]
            name = 'reference.waypoints' if ref.mode == 'waypoints' else 'goal_position'
            raise ConfigError(name, pts[i].tolist(), 'a pose the arm reaches from the start '
                              f'configuration with goal_orientation (closest: {e_p:.3f} m, '
                              f'{e_o:.3f} rad)', 'controller')
        # the stages
        reach = []
        if cfg.link_avoidance:
            reach.append(cfg.link_eta_lim + float(self.points.radii.max()))
        if cfg.ee_avoidance:
            reach.append(cfg.ee_rho)
        self._reach = max(reach) if reach else 0.0
        self.link_field = (LinkField(cfg.link_gain, cfg.link_eta_lim, cfg.obstacles.min_distance)
                           if cfg.link_avoidance else None)
        self.ee_field = EeField(cfg.ee_v_max, cfg.ee_rho, cfg.ee_b) if cfg.ee_avoidance else None
        self.solve = WeightedSolve(self.weights, Damping(cfg.singularity.threshold,
                                                         cfg.singularity.damping),
                                   cfg.alpha, self.limits, self.period, self.laws.solve)
        self.limiter = CommandLimiter(self.limits, self.period, self.laws.limit)
        self.yielding = None
        self.threat: ThreatLaw | None = None  # reaction.py (T1-T3)
        if cfg.ee_yield.enabled:
            drive = (YieldDrive(cfg.ee_yield.link_speed, cfg.link_eta_lim, cfg.ee_b,
                                cfg.singularity.damping) if cfg.ee_yield.links else None)
            y = cfg.ee_yield
            self.threat = (ThreatLaw(y.threat_near, y.threat_far, y.dead_speed, y.full_speed)
                           if y.proportional else None)
            self.yielding = YieldingStage(
                YieldingOffset(cfg.ee_yield.return_rate, cfg.ee_yield.max_offset),
                self.points.arm_spheres, self.weights, drive, self.laws.link_yield)
        # Obstacle velocities for the escape law and the monitor: the tracker is touched
        # only by observe() (the cloud thread); step() reads the frozen ObstacleMotion.
        self.tracker = (ObstacleTracker(cfg.tracking)
                        if cfg.escape.enabled or cfg.ssm.enabled else None)
        self.separation = (SeparationStage(cfg, self.points.radii, self.weights)
                           if cfg.ssm.enabled else None)
        self.escape = EscapeStage(cfg.escape) if cfg.escape.enabled else None
        self.stop = (StopStage(cfg, self.separation, self.limiter, self.limits, self.period)
                     if self.separation is not None else None)
        self.posture = posture_objective(cfg.posture, robot, self.n)
        self.unseen: UnseenGuard | None = None  # unseen_space.py (U1-U5)
        self.intake = ObstacleIntake(cfg, self.tracker, self.separation is not None,
                                     self.monitor_input)
        if cfg.unseen.camera_positions and (cfg.unseen.enabled or self.reaches_over):
            self.set_seen_volume(seen_volume_of(cfg.unseen))
        self._t_prev: float | None = None
        self._tau = 0.0
        self._restart = True  # restart the reference from the measured pose
        self._paused = False
        self._halted = False
        self._tracking_error = 0.0  # ||e_p|| of the last cycle, m
        self._measured: tuple[np.ndarray, np.ndarray] | None = None  # last tool pose
        warm_up(self)  # every kernel the loop calls, compiled or loaded here, never in it

    def set_seen_volume(self, volume: SeenVolume) -> None:
        """The cameras' seen volume that the yield and the escape keep the arm inside
        (unseen_space.py); the scenario runner sets its scenario's cameras here."""
        u = self.cfg.unseen
        if u.enabled:
            self.unseen = UnseenGuard(volume, self.points.radii, u.margin, u.horizon,
                                      self.cfg.singularity.damping,
                                      u.occluder_cell if u.occlusion else 0.0,
                                      u.occluder_min_distance)
        self._occluding: ObstacleSet | None = None  # the set the guard's occluders are of
        if self.reaches_over:  # the monitor's reach out of the view (reach_over.py)
            s = self.cfg.ssm
            reach = ReachOver(volume, s.reach_over_distance, s.reach_over_margin)
            self.separation.reach_over = reach
            self.intake.reach_over = reach

    @property
    def reaches_over(self) -> bool:
        """Whether the monitor allows for arms reaching on out of the view (ssm.reach_over,
        with the monitor on)."""
        return self.separation is not None and self.cfg.ssm.reach_over

    @property
    def ssm(self):
        """The monitor (ssm.py), None when ``ssm.enabled`` is false."""
        return None if self.separation is None else self.separation.ssm

    # obstacle sets ----------------------------------------------------------------------------
    def observe(self, points: np.ndarray, t: float,
                pause: Callable[[], None] | None = None) -> ObstacleSet:
        """The obstacle set of one cloud captured at ``t`` (s, the camera's stamp):
        :meth:`.obstacle_intake.ObstacleIntake.observe` (its calling rules)."""
        return self.intake.observe(points, t, pause)

    def observe_monitor(self, points: np.ndarray, t: float,
                        pause: Callable[[], None] | None = None) -> ObstacleSet:
        """With ``monitor_input``: the set of one cloud of the monitor's own input,
        :meth:`.obstacle_intake.ObstacleIntake.observe_monitor`."""
        return self.intake.observe_monitor(points, t, pause)

    # commands between cycles ---------------------------------------------------------------
    def set_goal(self, position: Sequence[float], rotation: np.ndarray) -> None:
        """A new goal pose at run time, reached along a smooth path from the current
        reference (or from the measured pose when the arm is at rest)."""
        position = np.asarray(position, dtype=float)
        if self._restart or not self.reference.started:
            self.reference.set_plan([(position, rotation)], self._tau)
            return
        self.reference.regulate(position, rotation, self._tau)
        if self._tracking_error > self.cfg.reference.replan_error and self._measured:
            # The arm is far from its reference (out of reach, held back by a limit or an
            # obstacle): start from where the arm is, not from where it was told to be.
            self.reference.restart(*self._measured, self._tau)

    def regulate_now(self, position: Sequence[float], rotation: np.ndarray) -> None:
        """A step reference: hold this pose from the next cycle, with no planned path, so eq.
        (11) and (13) act on the whole error at once (the paper's regulation; tests)."""
        position = np.asarray(position, dtype=float)
        self.reference.set_plan([(position, rotation)], self._tau)
        self.reference.restart(position, rotation, self._tau)
        self._restart = False

    def set_waypoints(self, positions: np.ndarray, rotation: np.ndarray, loop: bool = True,
                      dwell: float = 0.0) -> None:
        targets = [(p, rotation) for p in np.asarray(positions, dtype=float).reshape(-1, 3)]
        self.reference.set_plan(targets, self._tau, loop, dwell)

    def pause(self) -> None:
        self._paused = True

    def halt(self) -> None:
        self._halted = True

    def resume(self) -> None:
        """Leave pause and halt; the reference restarts from the measured pose."""
        if self._paused or self._halted:
            self._restart = True
        self._paused = False
        self._halted = False

    def command_failed(self) -> None:
        """A cycle failed and the caller sent zero instead of its command: the next cycle
        starts from rest (its acceleration limit from u = 0, not from a command the robot
        never got) and the reference restarts from the measured pose."""
        self.limiter.set(np.zeros(self.n))
        if self.stop is not None:
            self.stop.reset()
        self._restart = True

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def halted(self) -> bool:
        return self._halted

    @property
    def last_command(self) -> np.ndarray:
        return self.limiter.u.copy()

    # the cycle ------------------------------------------------------------------------------
    def full_configuration(self, theta: np.ndarray) -> np.ndarray:
        theta = np.asarray(theta, dtype=float)
        if theta.shape == (self.robot.nq,):
            return theta
        return self.robot.with_controlled(self.q_template, theta)

    def step(self, theta: np.ndarray | None, obstacles: ObstacleSet | None, t: float,
             theta_time: float | None = None,
             monitor: ObstacleSet | None = None) -> ControlOutput:
        """One control cycle at time ``t`` (s).

        ``theta``: the controlled joints (n,) or the full configuration (nq,), measured at
        ``theta_time`` (default ``t``); None when no joint state has arrived yet.
        ``obstacles``: the newest obstacle set (its ``time`` on the same clock) or None.
        ``monitor``: with ``monitor_input``, the newest set of :meth:`observe_monitor` (the
        monitor's and the tracker's; its age counts as the obstacles' does).
        """
        cfg = self.cfg
        t = float(t)
        dt = self.period if self._t_prev is None else min(max(t - self._t_prev, 0.0),
                                                           10.0 * self.period)
        self._t_prev = t
        flags = StatusFlags.NONE
        if self._halted:
            flags |= StatusFlags.HALTED
        if self._paused:
            flags |= StatusFlags.PAUSED
        joints = check_joints(theta, theta_time, t, self.n, self.robot.nq,
                              cfg.safety.joint_state_timeout_cycles * self.period,
                              self.full_configuration)
        if joints.q is None:
            self.limiter.set(np.zeros(self.n))
            self._restart = True
            flags |= StatusFlags.JOINT_STATE_STALE
            return ControlOutput(t, np.zeros(self.n), status_of(flags), flags, joints.reason)
        theta_c = self.robot.controlled(joints.q)
        fresh = check_obstacles(obstacles, t, cfg)
        if self.monitor_input and self.tracker is not None and not fresh.flags:
            fresh = check_obstacles(monitor, t, cfg, 'monitor data')
        flags |= fresh.flags
        reason, speed = fresh.reason, fresh.speed
        if self._halted or self._paused or fresh.stop:
            u = self.limiter.ramp_to_zero(theta_c)
            self._restart = True
            if not reason:
                reason = 'halted' if self._halted else 'paused'
            return ControlOutput(t, u, status_of(flags), flags, reason)
        seen = monitor if self.monitor_input else obstacles
        return self._track(t, dt, joints.q, theta_c, obstacles, seen, flags, reason, speed)

    def _track(self, t: float, dt: float, q: np.ndarray, theta_c: np.ndarray,
               obstacles: ObstacleSet | None, seen: ObstacleSet | None, flags: StatusFlags,
               reason: str, speed: float) -> ControlOutput:
        """Stages 3-11 of a cycle that tracks (or stops for the monitor); ``seen``: the
        monitor's and the escape's set (``obstacles`` without a monitor input); ``speed``:
        the stale-data speed factor, which the joint velocity box follows."""
        cfg = self.cfg
        box_speed = speed
        frame = self.laws.kinematics(self.points, q)
        # the sphere centres and the tool point, for the fields and the monitor
        near = obstacles is not None and len(obstacles) > 0
        query = (np.vstack([frame.centres, frame.tool_position[None]])
                 if near or (seen is not None and len(seen)) else None)
        fields = (self.laws.fields(self.points, frame, obstacles, self._reach, self.link_field,
                                   self.ee_field, query)
                  if near and self._reach > 0.0 else NO_FIELDS)
        if fields.avoiding:
            flags |= StatusFlags.AVOIDING
        monitor = None
        if self.separation is not None:
            also = (None if not self.monitor_input or fields.nearest_distance is None
                    else (fields.nearest_distance, fields.nearest_point, obstacles.time))
            monitor = self.separation.monitor(frame, query, seen, t, self.limiter.u, also)
            if monitor.scale <= 0.0:
                self._restart = True  # the task stops; back from the measured pose
                return self.stop.step(t, frame, theta_c, fields, monitor, flags, reason,
                                      speed, seen)
            self.stop.reset()
            if monitor.scale < 1.0:
                flags |= StatusFlags.SPEED_REDUCED
                speed = min(speed, monitor.scale)  # the reference and the tool limits
                reason = reason or (f'speed reduced: separation {monitor.separation:.3f} m, '
                                    f'S_p {monitor.protective_distance:.3f} m')
        ref = self._advance_reference(frame, speed, dt, not fields.avoiding and speed >= 1.0)
        f_r = None if fields.ee is None else fields.ee.f_r
        if self.unseen is not None and self.unseen.occluder_cell > 0.0 \
                and seen is not self._occluding:  # (V4): merged once per set, when used
            self._occluding = seen
            self.unseen.observe(None if seen is None or not len(seen)
                                else seen.index.padded[:-1])
        escaped = None
        if self.escape is not None:
            step = self.escape.step(f_r, seen, frame.tool_position, t)
            turned, escaped = step.f_r, step.result
            if self.unseen is not None and f_r is not None and turned is not None:
                # the escape's turn of f_r moves nothing out of the seen volume (U1-U2)
                turned = f_r + self.unseen.limit(frame, turned - f_r)
            f_r = turned
            if step.escaping:
                flags |= StatusFlags.ESCAPING
        offset = (None if self.yielding is None
                  else self.yielding.step(f_r, fields.links, frame, theta_c, dt,
                                          threat_scale(self.threat, fields, frame, seen),
                                          None if self.unseen is None
                                          else lambda w: self.unseen.limit(frame, w)))
        law = cartesian_law(ref, frame, f_r, offset, speed, cfg)
        self._tracking_error = math.sqrt(float(np.dot(law.position_error,
                                                      law.position_error)))  # ||e_p||
        self._measured = (frame.tool_position, frame.tool_rotation)
        # The joint velocity box scales with stale data only: the monitor's scale acts on
        # the reference and the tool speed limits above, so its changes (it falls at once,
        # S7) still pass through the acceleration limit.
        links = fields.links
        sigma = links.sigma if links is not None and links.active else None
        joint = self.solve(frame.jacobian, theta_c, law.v_c, sigma, self.limiter.null,
                           box_speed)
        flags |= joint.flags
        u_null = joint.u_null
        if self.posture is not None:  # posture.py (P1-P6), in the same null space
            # in W' of (P5); a blocked joint's zeroed column is a null direction of the
            # reduced Jacobian that still moves the tool: the posture leaves it still
            project = posture_projection(frame.jacobian, joint.solution.pinv, joint.blocked,
                                         theta_c, self.limits.lower, self.limits.upper,
                                         self.limits.room(theta_c), self.solve.damping)
            u_null = u_null + self.posture.step(theta_c, project, fields.avoiding, dt)
        limited = self.limiter.apply(joint.u_task, u_null, theta_c, box_speed,
                                     joint.solution.projected)
        if limited.at_limit:
            flags |= StatusFlags.JOINT_LIMIT
        pinv = joint.solution.pinv
        return ControlOutput(t, limited.u.copy(), status_of(flags), flags, reason, frame, ref,
                             law.position_error, law.orientation_error, law.v_c,
                             joint.u_task, joint.u_null, links, fields.ee, pinv.sigma_min,
                             pinv.damping, speed, limited,
                             None if offset is None else offset.offset, monitor, escaped)

    def _advance_reference(self, frame: ControlFrame, speed: float, dt: float,
                           clear: bool) -> PoseSample:
        """The reference at tau + s dt (restarted from the measured pose after any stop;
        the return to the task paced by task_return.py, ``clear``: nobody near)."""
        if self._restart:
            started = self.reference.started
            self.reference.restart(frame.tool_position, frame.tool_rotation, self._tau)
            if started:  # after a stop: back to the task's own plan
                self.task_return.restarted(self.reference)
            self._restart = False
            if self.yielding is not None:
                self.yielding.reset()
            if self.escape is not None:
                self.escape.reset()
        self.task_return.step(self.reference, self._tau, clear, dt)
        self._tau += speed * dt
        return self.reference.sample(self._tau)
