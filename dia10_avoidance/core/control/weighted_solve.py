"""The weighted solve stage: u_task = J_w^+ v_c (eq. 7-9, damped), u_null = alpha J_w^# W^-1
sigma (eq. 14-17), with the joint columns a soft limit blocks taken out.

A joint at its soft limit that the task would move further would scale the whole task
command to ~0 (step 2 of motion_limits.py keeps the direction): the arm would stall there
for good. Its column is taken out and the task solved by the other joints (saturation in
the null space, Flacco et al. 2012), at most n times a cycle. The null-space motion leaves
that joint still too: with its column zeroed, e_j is in the null space of the reduced
Jacobian, and u_null would otherwise move it (and with it the tool).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dia10_avoidance.core.control.joint_weights import JointWeights
from dia10_avoidance.core.control.motion_limits import MotionLimits
from dia10_avoidance.core.control.pseudo_inverse import Damping, TaskSolution
from dia10_avoidance.core.control.status import StatusFlags


@dataclass(frozen=True)
class JointSolution:
    """The stage's result."""

    solution: TaskSolution  # of the Jacobian solved last (blocked columns out)
    u_task: np.ndarray  # (n,) rad/s
    u_null: np.ndarray  # (n,) alpha J_w^# W^-1 sigma, rad/s (0 without sigma)
    flags: StatusFlags  # JOINT_LIMIT (a column blocked), DECELERATING_SINGULARITY (damped)
    blocked: np.ndarray  # (n,) bool: the joints whose columns were taken out (held still)


class WeightedSolve:
    """Eq. (7-9, 14-17) for one cycle; ``solve`` is pseudo_inverse.solve_task or its
    reference (laws.py)."""

    def __init__(self, weights: JointWeights, damping: Damping, alpha: float,
                 limits: MotionLimits, period: float, solve: Callable) -> None:
        self.weights = weights
        self.damping = damping
        self.alpha = alpha
        self.limits = limits
        self.period = period
        self._solve = solve
        # Beyond this room (rad) to every soft limit no position limit can bind the command:
        # the braking term sqrt(2 a room) is above half of any joint's speed limit there.
        v_half = 0.5 * limits.max_velocity
        self._room_check = float(np.max(v_half ** 2 / (2.0 * limits.max_acceleration)))

    def __call__(self, jacobian: np.ndarray, theta: np.ndarray, v_c: np.ndarray,
                 sigma: np.ndarray | None, null_prev: np.ndarray,
                 speed: float) -> JointSolution:
        """``null_prev``: the previous null-space command (projected when not zero);
        ``speed``: the joint velocity box's speed factor."""
        flags = StatusFlags.NONE
        previous = null_prev if null_prev.any() else None
        n = jacobian.shape[1]
        out = np.zeros(n, dtype=bool)  # the columns taken out
        for _ in range(n):
            solution = self._solve(jacobian, self.weights, theta, self.damping, v_c, sigma,
                                   previous)
            blocked = self.blocked(theta, solution.u_task, speed)
            if blocked is None:
                break
            out |= blocked
            jacobian = jacobian * (~blocked)
            flags |= StatusFlags.JOINT_LIMIT
        if solution.pinv.damped:
            flags |= StatusFlags.DECELERATING_SINGULARITY
        u_null = (np.zeros(n) if solution.null_motion is None
                  else self.alpha * solution.null_motion)
        if out.any():
            # A zeroed column is a null-space direction of the reduced Jacobian (its
            # projector row is e_j), but the joint still moves the tool: keep it still. The
            # rest of u_null is the null-space motion of the other joints' Jacobian.
            u_null = np.where(out, 0.0, u_null)
        return JointSolution(solution, solution.u_task, u_null, flags, out)

    def blocked(self, theta: np.ndarray, u_task: np.ndarray,
                speed: float) -> np.ndarray | None:
        """The joints whose position limit binds the task command: the velocity box of
        motion_limits.py narrowed by the room left (below half the joint's speed limit) and
        u_task asking for more than it allows, toward that limit. None when there is none
        (the usual case: checked on the room first)."""
        up, down = self.limits.room(theta)
        if min(up.min(), down.min()) > self._room_check:
            return None
        lo, hi = self.limits.velocity_box(theta, self.period, speed)
        half = 0.5 * speed * self.limits.max_velocity
        blocked = (((u_task > hi) & (hi < half) & (u_task > 0.0))
                   | ((u_task < lo) & (lo > -half) & (u_task < 0.0)))
        return blocked if blocked.any() else None
