"""Joint velocity and acceleration limits and the position-limit guard, applied per cycle.

The command of a cycle is u = u_task + u_null (eq. 14: J_w^+ v_c and alpha J_w^# mu). Each
cycle, with dt the control period and d_i^+ = theta_max,i - margin - theta_i,
d_i^- = theta_i - theta_min,i - margin the room left to each (soft) limit:

1. The box [lo, hi] of allowed joint velocities:
       hi_i = min(s v_max,i, max(d_i^+, 0) / dt, sqrt(2 a_i max(d_i^+, 0)))
   and the mirror for lo_i: the velocity limit (scaled by the speed factor s), no step past
   the soft limit in one period, and never faster than the arm can brake in the room left.
   The box always holds 0, so stopping is always allowed.
2. Direction first: u_task is scaled uniformly into the box (the Cartesian direction of
   J u is kept), then u_null is added with the largest factor in [0, 1] that stays inside
   (secondary priority, as in eq. 14).
3. Acceleration, task first: the task part moves from its previous value toward its
   target along the straight line, as far as |delta u_i| <= a_i dt allows for every joint;
   the null-space part does the same with what is left of each joint's budget. So the
   tool keeps to its path while a self-motion speeds up or slows down (a plain blend of the
   whole command would let the change of a fast null-space motion bend the task). What is
   left is signed: the null part may change joint i by any d_i with
   |delta task_i + d_i| <= a_i dt, the change of the command itself. A null part moving
   opposite to the task part there does not use up the joint's budget but gives it back.
   With |delta task_i| subtracted instead, two parts that step 4 had left large and
   opposite at a joint held at its bound (task +X, null -X: the clamp of a null-space push
   charged to the task) could never unwind. The task part spent the joint's budget each
   cycle, the null part got none, its blend factor fell to ~1e-9 and froze the whole
   self-motion, and the arm went on with a stale one (JOINT_LIMIT to the end of a run).
4. Safety last: u is clamped into the box of step 1, so no joint is ever commanded past
   its soft limit (theta + u dt <= theta_max - margin), whatever the previous command.

Units: rad, rad/s, rad/s^2, s.

:func:`limit_command` is the numpy reference; :func:`limit_command_compiled` computes the
same in one numba kernel (compiled.py), for the control loop (tested to 1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from dia10_avoidance.core.control.compiled import AVAILABLE as KERNEL_AVAILABLE
from dia10_avoidance.core.control.compiled import compiled


@dataclass(frozen=True)
class MotionLimits:
    lower: np.ndarray  # (n,) rad, position limits
    upper: np.ndarray  # (n,) rad
    max_velocity: np.ndarray  # (n,) rad/s
    max_acceleration: np.ndarray  # (n,) rad/s^2
    margin: float  # rad kept from the position limits

    def room(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Room (rad) left below the soft upper limit and above the soft lower limit."""
        return self.upper - self.margin - theta, theta - self.lower - self.margin

    def velocity_box(self, theta: np.ndarray, dt: float,
                     speed_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
        """Step 1: the allowed velocities [lo, hi] (both hold 0) at ``theta``."""
        soft, two_a = self._soft
        # Row 0: the room up to the soft upper limit, row 1: down to the soft lower one.
        room = np.maximum(soft - _SIGNS * theta, 0.0)
        box = np.minimum(np.minimum(speed_scale * self.max_velocity, room / dt),
                         np.sqrt(two_a * room))
        return -box[1], box[0]

    @property
    def arrays(self) -> LimitArrays:
        """The limits as one argument of the compiled kernel (cached)."""
        cached = self.__dict__.get('_arrays_cache')
        if cached is None:
            cached = limit_arrays(self)
            object.__setattr__(self, '_arrays_cache', cached)
        return cached

    @property
    def kernel_arrays(self) -> tuple:
        """:attr:`arrays` as a plain tuple (numba types it faster than a NamedTuple)."""
        cached = self.__dict__.get('_kernel_cache')
        if cached is None:
            cached = tuple(self.arrays)
            object.__setattr__(self, '_kernel_cache', cached)
        return cached

    @property
    def _soft(self) -> tuple[np.ndarray, np.ndarray]:
        """[theta_max - margin; -(theta_min + margin)] (2 x n) and 2 a (cached)."""
        cached = self.__dict__.get('_soft_cache')
        if cached is None:
            cached = (np.array([self.upper - self.margin, -(self.lower + self.margin)]),
                      2.0 * np.asarray(self.max_acceleration, dtype=float))
            object.__setattr__(self, '_soft_cache', cached)
        return cached


_SIGNS = np.array([[1.0], [-1.0]])


def largest_step(base: np.ndarray, step: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest s in [0, 1] with lo <= base + s step <= hi (``base`` inside the box)."""
    # Eight joints: a loop over Python floats costs less than the masked array divisions.
    s = 1.0
    for st, up, down in zip(step.tolist(), (hi - base).tolist(), (lo - base).tolist(),
                            strict=True):
        if st > 0.0:
            if st * s > up:
                s = up / st
        elif st < 0.0 and st * s < down:
            s = down / st
    return max(0.0, s)


@dataclass(frozen=True)
class LimitedCommand:
    u: np.ndarray  # (n,) the command, rad/s
    task: np.ndarray  # (n,) its task part (after steps 2-3)
    null: np.ndarray  # (n,) its null-space part
    task_scale: float  # step 2 factor of u_task
    null_scale: float  # step 2 factor of u_null
    accel_scale: float  # step 3 fraction of the wanted change applied (1: not limited)
    clamped: np.ndarray  # (n,) bool: step 4 changed the joint
    position_bound: np.ndarray  # (n,) bool: the room to a limit, not the speed limit, cut it
    # a joint within the margin of its soft limit (room <= margin), clamped or position
    # bound: the controller's JOINT_LIMIT condition
    at_limit: bool = False


def limit_command(u_task: np.ndarray, u_null: np.ndarray, prev_task: np.ndarray,
                  prev_null: np.ndarray, theta: np.ndarray, dt: float, limits: MotionLimits,
                  speed_scale: float = 1.0,
                  prev_null_projected: np.ndarray | None = None) -> LimitedCommand:
    """Steps 1-4 of the module docstring; ``prev_*`` are the parts of the previous command.

    ``prev_null_projected``: the previous null-space part projected on the *current* null
    space; the null part first moves there (so the self-motion stays a self-motion as J
    changes), then toward its target, both within the budget left by the task.
    """
    lo, hi = limits.velocity_box(theta, dt, speed_scale)
    zero = np.zeros_like(u_task)
    s_task = largest_step(zero, u_task, lo, hi)
    base = s_task * u_task
    s_null = largest_step(base, u_null, lo, hi) if u_null.any() else 0.0
    # Step 3 with the task first: it gets the whole acceleration budget, the null-space
    # part what is left of it, so a fast self-motion never bends the tool off its path.
    budget = limits.max_acceleration * dt
    task, s_a = accelerate(prev_task, base, limits.max_acceleration, dt)
    low = -budget - (task - prev_task)  # what the null part may change, signed (step 3)
    high = budget - (task - prev_task)
    start = prev_null
    if prev_null_projected is not None:
        start, _ = blend_between(prev_null, prev_null_projected, low, high)
        low, high = low - (start - prev_null), high - (start - prev_null)
    null, s_n = blend_between(start, s_null * u_null, low, high)
    u = task + null
    clamped_u = np.minimum(np.maximum(u, lo), hi)
    vmax = speed_scale * limits.max_velocity
    wanted = u_task + u_null
    bound = ((hi < vmax) & (wanted > hi)) | ((lo > -vmax) & (wanted < lo))
    clamped = clamped_u != u
    up, down = limits.room(theta)
    at_limit = bool((np.minimum(up, down) <= limits.margin).any() or clamped.any()
                    or bound.any())
    # What step 4 took off counts against the task part, so the parts add up to u.
    return LimitedCommand(clamped_u, task + (clamped_u - u), null, s_task, s_null,
                          min(s_a, s_n), clamped, bound, at_limit)


class LimitArrays(NamedTuple):
    """The fixed data of :class:`MotionLimits` for the compiled kernel."""

    soft: np.ndarray  # (2, n) [theta_max - margin; -(theta_min + margin)]
    two_a: np.ndarray  # (n,) 2 a
    max_velocity: np.ndarray  # (n,)
    max_acceleration: np.ndarray  # (n,)
    lower: np.ndarray  # (n,)
    upper: np.ndarray  # (n,)
    margin: float


def limit_arrays(limits: MotionLimits) -> LimitArrays:
    soft, two_a = limits._soft
    return LimitArrays(soft, two_a, np.asarray(limits.max_velocity, dtype=float),
                       np.asarray(limits.max_acceleration, dtype=float),
                       np.asarray(limits.lower, dtype=float),
                       np.asarray(limits.upper, dtype=float), float(limits.margin))


def limit_command_compiled(u_task: np.ndarray, u_null: np.ndarray, prev_task: np.ndarray,
                           prev_null: np.ndarray, theta: np.ndarray, dt: float,
                           limits: MotionLimits, speed_scale: float = 1.0,
                           prev_null_projected: np.ndarray | None = None) -> LimitedCommand:
    """:func:`limit_command` by the compiled kernel (the numpy one where numba is missing)."""
    if not KERNEL_AVAILABLE:
        return limit_command(u_task, u_null, prev_task, prev_null, theta, dt, limits,
                             speed_scale, prev_null_projected)
    projected = prev_null_projected is not None
    u, task, null, s_task, s_null, s_acc, clamped, bound, at_limit = _limit_kernel(
        (u_task, u_null), (prev_task, prev_null,
                           prev_null_projected if projected else prev_null), projected,
        theta, float(dt), float(speed_scale), limits.kernel_arrays)
    return LimitedCommand(u, task, null, s_task, s_null, s_acc, clamped, bound, at_limit)


@compiled
def _limit_kernel(wanted, previous, has_projected, theta, dt, speed_scale,
                  limits):  # pragma: no cover
    """Steps 1-4 as limit_command, joint by joint. ``wanted``: (u_task, u_null);
    ``previous``: (task, null, null projected: read if ``has_projected``); ``limits``:
    :class:`LimitArrays`."""
    u_task, u_null = wanted
    prev_task, prev_null, projected = previous
    soft, two_a, max_velocity, max_acceleration, lower, upper, margin = limits
    n = u_task.shape[0]
    lo = np.empty(n)
    hi = np.empty(n)
    any_null = False
    for i in range(n):  # step 1
        v = speed_scale * max_velocity[i]
        up = max(soft[0, i] - theta[i], 0.0)
        down = max(soft[1, i] + theta[i], 0.0)
        hi[i] = min(min(v, up / dt), math.sqrt(two_a[i] * up))
        lo[i] = -min(min(v, down / dt), math.sqrt(two_a[i] * down))
        if u_null[i] != 0.0:
            any_null = True
    s_task = 1.0  # step 2, largest_step from 0
    for i in range(n):
        st = u_task[i]
        if st > 0.0:
            if st * s_task > hi[i]:
                s_task = hi[i] / st
        elif st < 0.0 and st * s_task < lo[i]:
            s_task = lo[i] / st
    s_task = max(0.0, s_task)
    base = s_task * u_task
    s_null = 0.0
    if any_null:
        s_null = 1.0
        for i in range(n):
            st = u_null[i]
            if st > 0.0:
                if st * s_null > hi[i] - base[i]:
                    s_null = (hi[i] - base[i]) / st
            elif st < 0.0 and st * s_null < lo[i] - base[i]:
                s_null = (lo[i] - base[i]) / st
        s_null = max(0.0, s_null)
    budget = max_acceleration * dt  # step 3, the task first
    task, s_a = blend(prev_task, base, budget)
    low = -budget - (task - prev_task)
    high = budget - (task - prev_task)
    start = prev_null
    if has_projected:
        start, _ = blend_between(prev_null, projected, low, high)
        low = low - (start - prev_null)
        high = high - (start - prev_null)
    null, s_n = blend_between(start, s_null * u_null, low, high)
    u = task + null
    clamped_u = np.minimum(np.maximum(u, lo), hi)  # step 4
    clamped = np.empty(n, dtype=np.bool_)
    bound = np.empty(n, dtype=np.bool_)
    at_limit = False
    for i in range(n):
        clamped[i] = clamped_u[i] != u[i]
        v = speed_scale * max_velocity[i]
        wanted = u_task[i] + u_null[i]
        bound[i] = (hi[i] < v and wanted > hi[i]) or (lo[i] > -v and wanted < lo[i])
        room = min(upper[i] - margin - theta[i], theta[i] - lower[i] - margin)
        if room <= margin or clamped[i] or bound[i]:
            at_limit = True
    return (clamped_u, task + (clamped_u - u), null, s_task, s_null, min(s_a, s_n), clamped,
            bound, at_limit)


# A budget below this (rad/s, used up by the task) is widened to it when the blend factor s
# is found, and the joint's change is then clipped into its real budget. So s is a
# continuous function of the inputs and no joint ever exceeds its budget: with a budget of
# 0, a change of one rounding unit (4e-16 rad/s) would otherwise set s = 0 for the whole
# vector while an exact 0 leaves s = 1 (the compiled and the numpy path parted ways there
# in closed loop). Budgets above it (a_i dt is 0.02 rad/s here) are used as they are.
BLEND_TOLERANCE = 1e-9


@compiled
def blend_between(start, target, low, high):  # pragma: no cover - compiled
    """start + s (target - start) with the largest s in [0, 1] keeping each change within
    [low_i, high_i] (low_i <= 0 <= high_i): (the new vector, s). A bound within
    BLEND_TOLERANCE of 0 counts as that tolerance for s, and its joint is then clipped into
    the real bound. The one implementation, for the kernel and the numpy code."""
    delta = target - start
    s = 1.0
    for i in range(start.shape[0]):
        d = delta[i]
        if d > 0.0:
            room = max(high[i], BLEND_TOLERANCE)
            if d * s > room:
                s = room / d
        elif d < 0.0:
            room = min(low[i], -BLEND_TOLERANCE)
            if d * s < room:
                s = room / d
    out = target.copy() if s >= 1.0 else start + s * delta
    for i in range(start.shape[0]):
        step = s * delta[i]
        if step > high[i] or step < low[i]:
            out[i] = start[i] + min(max(step, low[i]), high[i])
    return out, s


@compiled
def blend(start, target, budget):  # pragma: no cover - compiled
    """blend_between with the symmetric bounds [-budget_i, budget_i]: |change_i| <= budget_i
    (a budget below BLEND_TOLERANCE counts as that for s, and its joint is clipped)."""
    return blend_between(start, target, -budget, budget)


def accelerate(u_prev: np.ndarray, target: np.ndarray, max_acceleration: np.ndarray,
               dt: float) -> tuple[np.ndarray, float]:
    """Step 3: move from ``u_prev`` toward ``target`` within |delta u_i| <= a_i dt."""
    return blend(u_prev, target, max_acceleration * dt)


def ramp_to_zero(u_prev: np.ndarray, theta: np.ndarray | None, dt: float,
                 limits: MotionLimits) -> np.ndarray:
    """Decelerate toward rest within the acceleration limit (pause, halt, stop); clamped into
    the position box when theta is known."""
    u, _ = accelerate(u_prev, np.zeros_like(u_prev), limits.max_acceleration, dt)
    if theta is not None:
        lo, hi = limits.velocity_box(theta, dt)
        u = np.clip(u, lo, hi)
    return u


class CommandLimiter:
    """The limits stage: steps 1-4 from the parts of the previous command, which it keeps.

    ``limit`` is :func:`limit_command_compiled` or :func:`limit_command` (laws.py)."""

    def __init__(self, limits: MotionLimits, period: float, limit=limit_command) -> None:
        self.limits = limits
        self.period = period
        self._limit = limit
        n = limits.lower.shape[0]
        self.u = np.zeros(n)  # the previous command
        self.task = np.zeros(n)  # its parts
        self.null = np.zeros(n)

    def apply(self, u_task: np.ndarray, u_null: np.ndarray, theta: np.ndarray, speed: float,
              null_projected: np.ndarray | None = None) -> LimitedCommand:
        """The limited command of this cycle; it becomes the previous command."""
        limited = self._limit(u_task, u_null, self.task, self.null, theta, self.period,
                              self.limits, speed, null_projected)
        self.set(limited.u, limited.task, limited.null)
        return limited

    def ramp_to_zero(self, theta: np.ndarray | None) -> np.ndarray:
        """Toward rest within the acceleration limit (:func:`ramp_to_zero`), kept."""
        u = ramp_to_zero(self.u, theta, self.period, self.limits)
        self.set(u)
        return u

    def set(self, u: np.ndarray, task: np.ndarray | None = None,
            null: np.ndarray | None = None) -> None:
        """The previous command and its parts (a command without parts counts as task)."""
        self.u = u
        self.task = u if task is None else task
        self.null = np.zeros(u.shape[0]) if null is None else null
