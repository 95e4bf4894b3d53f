"""The desired tool pose p_d(tau), R_d(tau) with feed-forward p_d_dot, omega_d (eq. 11, 13).

Three uses, one mechanism:

- regulation to a constant pose (Experiment 1): a plan with one target, held;
- way-point tracking (Experiment 2's rectangle): a plan of targets visited in turn, with a
  dwell at each and optionally in a loop;
- a new goal at run time: a plan of one target, started from the *current reference state*.

Between targets the pose follows a quintic segment. Position: each axis is the quintic
polynomial with the start position, velocity and acceleration and the target at rest
(zero velocity and acceleration), so p_d, p_d_dot and p_d_ddot are continuous even when a
goal replaces a segment half-way. Orientation: R_d = exp(r(tau)) R_0 with the rotation vector
r a quintic from 0 (start rate omega_0) to log(R_target R_0^T) at rest; omega_d = J_l(r)
r_dot, J_l the left Jacobian of SO(3) (R exp of Pinocchio's Jexp3). A rest-to-rest quintic
over T peaks at 15/8 L/T in speed and 10/sqrt(3) L/T^2 in acceleration; T is the shortest
that keeps both within the limits (and no shorter than ``min_duration``).

``tau`` is the reference time in seconds; the controller advances it by the speed factor
times the control period, and scales the feed-forward by the same factor.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np
import pinocchio as pin

_PEAK_SPEED = 15.0 / 8.0
_PEAK_ACCEL = 10.0 / math.sqrt(3.0)


@dataclass(frozen=True)
class PathLimits:
    speed: float  # m/s
    acceleration: float  # m/s^2
    angular_speed: float  # rad/s
    angular_acceleration: float  # rad/s^2
    min_duration: float = 0.1  # s


@dataclass(frozen=True)
class PoseSample:
    """The reference at one instant (base frame)."""

    position: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s, feed-forward p_d_dot
    acceleration: np.ndarray  # (3,) m/s^2
    rotation: np.ndarray  # (3, 3)
    angular_velocity: np.ndarray  # (3,) rad/s, feed-forward omega_d

    @classmethod
    def at_rest(cls, position: np.ndarray, rotation: np.ndarray) -> PoseSample:
        z = np.zeros(3)
        return cls(np.array(position, dtype=float), z, z.copy(),
                   np.array(rotation, dtype=float), z.copy())


def quintic(x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, x1: np.ndarray,
            duration: float) -> np.ndarray:
    """Coefficients c (6 x d) of x(s) = sum c_k s^k, s in [0, T]: x(0) = x0, x'(0) = v0,
    x''(0) = a0, x(T) = x1, x'(T) = x''(T) = 0."""
    T = float(duration)
    x0, v0, a0, x1 = (np.asarray(a, dtype=float) for a in (x0, v0, a0, x1))
    h = x1 - x0 - v0 * T - 0.5 * a0 * T**2
    dv = -v0 - a0 * T
    da = -a0
    c3 = (10.0 * h - 4.0 * dv * T + 0.5 * da * T**2) / T**3
    c4 = (-15.0 * h + 7.0 * dv * T - da * T**2) / T**4
    c5 = (6.0 * h - 3.0 * dv * T + 0.5 * da * T**2) / T**5
    return np.array([x0, v0, 0.5 * a0, c3, c4, c5])


def evaluate_quintic(c: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Value, first and second derivative of :func:`quintic` at s."""
    p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    v = c[1] + s * (2 * c[2] + s * (3 * c[3] + s * (4 * c[4] + s * 5 * c[5])))
    a = 2 * c[2] + s * (6 * c[3] + s * (12 * c[4] + s * 20 * c[5]))
    return p, v, a


@dataclass(frozen=True)
class Segment:
    """One quintic move from a reference state to a target at rest."""

    start: float  # tau at s = 0
    duration: float
    position: np.ndarray  # (6, 3) quintic of p
    rotation0: np.ndarray  # (3, 3) R_0
    rotation: np.ndarray  # (6, 3) quintic of the rotation vector r
    target_position: np.ndarray
    target_rotation: np.ndarray

    @property
    def end(self) -> float:
        return self.start + self.duration

    def sample(self, tau: float) -> PoseSample:
        s = min(max(tau - self.start, 0.0), self.duration)
        if s >= self.duration:
            return PoseSample.at_rest(self.target_position, self.target_rotation)
        p, v, a = evaluate_quintic(self.position, s)
        if not self.rotates:
            return PoseSample(p, v, a, self.rotation0, np.zeros(3))
        r, r_dot, _ = evaluate_quintic(self.rotation, s)
        exp_r = pin.exp3(r)
        omega = exp_r @ pin.Jexp3(r) @ r_dot  # J_l(r) r_dot
        return PoseSample(p, v, a, exp_r @ self.rotation0, omega)

    @property
    def rotates(self) -> bool:
        cached = self.__dict__.get('_rotates')
        if cached is None:
            cached = bool(np.any(self.rotation))
            object.__setattr__(self, '_rotates', cached)
        return cached


def plan_segment(start: PoseSample, position: np.ndarray, rotation: np.ndarray, tau: float,
                 limits: PathLimits) -> Segment:
    """The quintic from the reference state ``start`` at ``tau`` to a target at rest."""
    position = np.asarray(position, dtype=float)
    rotation = np.asarray(rotation, dtype=float)
    r1 = pin.log3(rotation @ start.rotation.T)
    dist = float(np.linalg.norm(position - start.position))
    angle = float(np.linalg.norm(r1))
    v0 = float(np.linalg.norm(start.velocity))
    w0 = float(np.linalg.norm(start.angular_velocity))
    duration = max(
        limits.min_duration,
        _PEAK_SPEED * dist / limits.speed, math.sqrt(_PEAK_ACCEL * dist / limits.acceleration),
        _PEAK_SPEED * angle / limits.angular_speed,
        math.sqrt(_PEAK_ACCEL * angle / limits.angular_acceleration),
        2.0 * v0 / limits.acceleration, 2.0 * w0 / limits.angular_acceleration)
    return Segment(
        float(tau), duration,
        quintic(start.position, start.velocity, start.acceleration, position, duration),
        start.rotation.copy(), quintic(np.zeros(3), start.angular_velocity, np.zeros(3), r1,
                                       duration),
        position.copy(), rotation.copy())


def return_limits(limits: PathLimits, speed: float, acceleration: float) -> PathLimits:
    """The limits of the return to the task after a stop: the larger of the plan's and the
    return's speed and acceleration (m/s, m/s^2), the plan's angular limits. A rest-to-rest
    quintic over a distance L then lasts

        T_r = max(15/8 L / v_r, sqrt(10 / sqrt(3) L / a_r)),                      (R1)

    e.g. 1.4 s for L = 0.3 m with v_r = 0.4 m/s, a_r = 1 m/s^2: the return is bounded by the
    displacement the stop left, not by the task's (slower) path speed."""
    return PathLimits(max(limits.speed, speed), max(limits.acceleration, acceleration),
                      limits.angular_speed, limits.angular_acceleration,
                      limits.min_duration)


class ReferenceGenerator:
    """A plan of target poses and the segment being followed; advanced by :meth:`sample`."""

    def __init__(self, limits: PathLimits) -> None:
        self.limits = limits
        self._targets: list[tuple[np.ndarray, np.ndarray]] = []
        self._index = 0
        self._loop = False
        self._dwell = 0.0
        self._segment: Segment | None = None
        self._rest: PoseSample | None = None  # where the reference rests between segments
        self._wait_until = -math.inf
        self._last: PoseSample | None = None
        self._last_tau = -math.inf

    # plans -------------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        return self._last is not None

    @property
    def target(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The pose being approached or held (None before any plan)."""
        return self._targets[self._index] if self._targets else None

    @property
    def segment(self) -> Segment | None:
        return self._segment

    @property
    def moving(self) -> bool:
        return self._segment is not None

    def set_plan(self, targets: Sequence[tuple[np.ndarray, np.ndarray]], tau: float,
                 loop: bool = False, dwell: float = 0.0) -> None:
        """Replace the plan. Once started, the first target is approached from the current
        reference state at ``tau`` (continuous position, velocity, acceleration)."""
        if not targets:
            raise ValueError('a plan needs at least one target')
        state = self._state(tau) if self.started else None
        self._targets = [(np.array(p, dtype=float), np.array(r, dtype=float))
                         for p, r in targets]
        self._index = 0
        self._loop = bool(loop) and len(self._targets) > 1
        self._dwell = float(dwell)
        if state is not None:
            self._start_segment(state, tau)

    def regulate(self, position: np.ndarray, rotation: np.ndarray, tau: float) -> None:
        """A new goal (or the regulated pose): reach it along a smooth path, then hold it."""
        self.set_plan([(position, rotation)], tau)

    def restart(self, position: np.ndarray, rotation: np.ndarray, tau: float) -> None:
        """Start from a measured pose at rest toward the current target and the rest of the
        plan (at start-up, and after the arm was stopped). The plan is the task's: a
        regulation goal stays the goal, and a way-point plan resumes at the target it was
        approaching, with its dwell and loop (task_return.py paces this first segment)."""
        here = PoseSample.at_rest(position, rotation)
        self._last, self._last_tau = here, tau
        self._rest = here
        if not self._targets:
            self._targets = [(here.position.copy(), here.rotation.copy())]
            self._index = 0
        self._start_segment(here, tau)

    def repace(self, limits: PathLimits, tau: float) -> None:
        """Re-plan the segment being followed, from the reference state at ``tau``
        (continuous position, velocity, acceleration) to the same target, with ``limits``
        (the return to the task speeding up or slowing down). Nothing without a segment."""
        if self._segment is None:
            return
        state = self._state(tau)
        if self._segment is None:  # it ended at tau
            return
        p, r = self._targets[self._index]
        self._segment = plan_segment(state, p, r, tau, limits)

    def _start_segment(self, start: PoseSample, tau: float) -> None:
        p, r = self._targets[self._index]
        # Already there (to a micrometre and a microradian) and at rest: hold, no segment.
        if (np.linalg.norm(p - start.position) < 1e-6 and not np.any(start.velocity)
                and np.linalg.norm(pin.log3(r @ start.rotation.T)) < 1e-6
                and not np.any(start.angular_velocity)):
            self._segment = None
            self._rest = PoseSample.at_rest(p, r)
            self._wait_until = tau + self._dwell
            return
        self._segment = plan_segment(start, p, r, tau, self.limits)

    def _state(self, tau: float) -> PoseSample:
        return self.sample(tau) if tau != self._last_tau else self._last

    # sampling ----------------------------------------------------------------------------
    def sample(self, tau: float) -> PoseSample:
        """The reference at ``tau`` (non-decreasing between calls)."""
        if self._last is None:
            raise RuntimeError('the reference has not started: call restart() first')
        seg = self._segment
        if seg is not None and tau >= seg.end:
            self._segment = None
            p, r = self._targets[self._index]
            self._rest = PoseSample.at_rest(p, r)
            self._wait_until = seg.end + self._dwell
        if self._segment is None and self._has_next() and tau >= self._wait_until:
            self._index = (self._index + 1) % len(self._targets)
            self._start_segment(self._rest, max(self._wait_until, self._last_tau))
        out = self._segment.sample(tau) if self._segment is not None else self._rest
        self._last, self._last_tau = out, tau
        return out

    def _has_next(self) -> bool:
        return self._loop or self._index + 1 < len(self._targets)
