"""The posture objective: a null-space motion toward a preferred configuration q0 and away
from the joint limits, faded out while an obstacle is within the fields' range.

Evasions move the arm in the task's null space (eq. 14-17) and the yielding reference moves
the tool; nothing brings the redundant joints back, so successive evasions add up to a new
posture, and a joint left near its limit stays there (JOINT_LIMIT). This stage adds, in the
null space of the task Jacobian (J_w^# of eq. 14, pseudo_inverse.py),

    g_i   = -k_q w_i (theta_i - q0_i)                                    (P1: toward q0)
            + b(m_i^-) - b(m_i^+),                                       (P2: off the limits)
    b(m)  = k_l (m_0 - m)_+ m_0 / max(m, m_min)
    u_P   = f J_w^# W^-1 g,   scaled so that max_i |u_P,i| <= v_P        (P3)

with m_i^- = theta_i - theta_min,i and m_i^+ = theta_max,i - theta_i the margins (rad),
m_0 the margin below which (P2) acts, w_i >= 0 the joint weights of (P1) (w_1 = 0 leaves
the torso free), k_q, k_l in 1/s, m_min = ``MIN_MARGIN``. (P2) is a barrier: it grows as
1/m toward a limit, so it outweighs (P1) of a joint far from q0 before the joint reaches a
limit (with the defaults k_l = 5, m_0 = 0.3 rad it pushes 3 rad/s at m = 0.1 rad, where
(P1) of a joint 2 rad from q0 pulls 1 rad/s); a linear (m_0 - m)_+ left the balance of the
two, on the self-motion manifold of a tool pose far from q0's, about 0.07 rad from the
limit. The motion is the steepest descent of the potential

    P = k_q/2 sum w_i (theta_i - q0_i)^2 + sum B(m_i^-) + B(m_i^+),
    B(m) = k_l m_0 (m - m_0 - m_0 ln(m / m_0)) for m < m_0, else 0   (dB/dm = -b(m))

projected into the null space in W's metric, as the link repulsion's J_w^# W^-1 sigma
(eq. 14-15): J_w^# W^-1 = W^-1/2 N W^-1/2 with N the null-space projector of J W^-1/2,
symmetric and positive semi-definite, so dP/dt = -f g^T J_w^# W^-1 g <= 0 for any joint
weights W, and J u_P = 0: the tool does not move. A joint whose column the solve took out
(at a soft limit) is left still by the controller.

The metric W is that of eq. (8-9), whose weight grows without bound toward a limit, in
either direction of motion. So a joint near its limit has almost no share of u_P, even
where g moves it off that limit, and the arm stays near the limit. The posture uses Chan
and Dubey's direction rule (ref. [15] of the paper) instead:

    W'_ii = 1 where g_i moves joint i away from its nearer limit, else W_ii          (P5)
    u_P   = f J_w'^# W'^-1 g

W' is positive definite like W, so the descent and J u_P = 0 hold as above. J W'^-1/2 is
decomposed only where W' differs from W by more than ``REWEIGHT_ABOVE`` - 1. Otherwise u_P
uses the decomposition of the task solve.

The projection can still move a joint toward a limit it is at, through the others (the
descent holds for P, not joint by joint). The command limits then scale the whole
null-space motion to about 0 (step 2 of motion_limits.py), and the arm stops there. So a
joint that u_P would move toward a limit closer than ``HOLD_ROOM`` is held still:

    H = {i : u_P,i moves joint i toward a limit with room_i < HOLD_ROOM}           (P6)

u_P is then found again with the columns of H out and those joints still. That is the
projection onto {u : J u = 0, u_i = 0 for i in H}, still a descent. This repeats until H
grows no more (at most n times).

The fade f in [0, 1] (P4) follows its target f* at no more than 1 / T_f per second: f* = 0
while a field acts (an obstacle point within the fields' range of a link sphere or the tool,
eq. 16 and 19: the AVOIDING flag), else 1; so the posture leaves the null space within T_f
of an obstacle entering the range and comes back over T_f once it has gone, never as a
step. Near a person the evasion has the null space to itself; once they are gone the
posture comes back within a time set by k_q (e-fold 1 / k_q s).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from dia10_avoidance.core.control.pseudo_inverse import (
    Damping,
    WeightedPseudoInverse,
    weighted_pseudo_inverse,
)

# (P5) decomposes J W'^-1/2 for the posture when a joint that g moves off its nearer limit
# has W_ii above this (its share of u_P halved or less, eq. 8).
REWEIGHT_ABOVE = 2.0
# (P2): the margin (rad) at which the barrier stops growing
MIN_MARGIN = 1e-3
# (P6): room (rad) to a soft limit below which the posture does not move a joint toward it.
HOLD_ROOM = 0.1


@dataclass(frozen=True)
class PostureGains:
    """The parameters of (P1-P4); P5-P6 are in the projection."""

    k_q: float  # 1/s, toward q0
    k_l: float  # 1/s, off the limits
    margin: float  # m_0, rad
    max_speed: float  # v_P, rad/s
    fade_time: float  # T_f, s


class PostureObjective:
    """(P1-P6) stepped by the controller once per cycle (the module docstring)."""

    def __init__(self, gains: PostureGains, lower: np.ndarray, upper: np.ndarray,
                 weights: np.ndarray, preferred: np.ndarray | None = None) -> None:
        self.gains = gains
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.weights = np.asarray(weights, dtype=float)
        self.preferred = None if preferred is None else np.asarray(preferred, dtype=float)
        self.fade = 0.0  # starts faded in over T_f

    def potential(self, theta: np.ndarray) -> float:
        """P of the module docstring (rad^2/s) at ``theta``; g = -dP/dtheta (for m > m_min)."""
        g = self.gains
        theta = np.asarray(theta, dtype=float)
        q0 = theta if self.preferred is None else self.preferred
        m0 = g.margin
        total = 0.5 * g.k_q * float(np.sum(self.weights * (theta - q0) ** 2))
        for m in (theta - self.lower, self.upper - theta):
            m = np.maximum(m[m < m0], MIN_MARGIN)
            total += g.k_l * m0 * float(np.sum(m - m0 - m0 * np.log(m / m0)))
        return total

    def gradient(self, theta: np.ndarray) -> np.ndarray:
        """g of (P1-P2), rad/s (the descent direction of the posture potential)."""
        g = self.gains
        theta = np.asarray(theta, dtype=float)
        q0 = theta if self.preferred is None else self.preferred
        m0 = g.margin
        m_low = np.maximum(theta - self.lower, MIN_MARGIN)
        m_high = np.maximum(self.upper - theta, MIN_MARGIN)
        low = np.maximum(m0 - m_low, 0.0) * m0 / m_low
        high = np.maximum(m0 - m_high, 0.0) * m0 / m_high
        return -g.k_q * self.weights * (theta - q0) + g.k_l * (low - high)

    def step(self, theta: np.ndarray, project: Callable[[np.ndarray], np.ndarray],
             near: bool, dt: float) -> np.ndarray:
        """u_P of (P3) (n,) rad/s for this cycle; ``project`` maps a joint vector g to
        J_w^# W^-1 g (pseudo_inverse.WeightedPseudoInverse.null_motion); ``near``: a
        field acts this cycle (f* = 0); ``dt`` the cycle time (s). The preferred configuration is
        the first ``theta`` seen when none was given."""
        if self.preferred is None:
            self.preferred = np.array(theta, dtype=float)
        g = self.gains
        target = 0.0 if near else 1.0
        step = dt / g.fade_time if g.fade_time > 0 else 1.0
        self.fade = min(max(target, self.fade - step), self.fade + step)
        if self.fade <= 0.0:
            return np.zeros_like(self.preferred)
        u = self.fade * project(self.gradient(theta))
        peak = float(np.max(np.abs(u)))
        if peak > g.max_speed:
            u *= g.max_speed / peak
        return u


def direction_weights(weights: np.ndarray, g: np.ndarray, theta: np.ndarray,
                      lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """W' of (P5): 1 for the joints that ``g`` moves away from their nearer limit, W_ii
    (``weights``) for the others."""
    upper_side = (upper - theta) < (theta - lower)
    away = np.where(upper_side, g < 0.0, g > 0.0)
    return np.where(away, 1.0, weights)


def posture_projection(jacobian: np.ndarray, pinv: WeightedPseudoInverse, blocked: np.ndarray,
                       theta: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                       room: tuple[np.ndarray, np.ndarray],
                       damping: Damping) -> Callable[[np.ndarray], np.ndarray]:
    """The ``project`` of :meth:`PostureObjective.step` for one cycle: g -> J_w'^# W'^-1 g
    of (P5-P6). It uses the task solve's ``pinv`` (of ``jacobian`` with the ``blocked``
    columns out) where W' is W and nothing more is held, and leaves the blocked joints still;
    ``room``: (up, down), rad to each soft limit (MotionLimits.room)."""
    weights = 1.0 / pinv.w_inv_sqrt ** 2
    up, down = room

    def project(g: np.ndarray) -> np.ndarray:
        w = direction_weights(weights, g, theta, lower, upper)
        reweight = bool(np.any(weights - w > REWEIGHT_ABOVE - 1.0))
        held = blocked.copy()
        u = np.zeros_like(g)
        for _ in range(g.shape[0]):
            if reweight or held is not blocked:
                solve = weighted_pseudo_inverse(jacobian * ~held, w, damping.threshold,
                                                damping.damping_max)
                u = np.where(held, 0.0, solve.null_motion(g))
            else:
                u = np.where(held, 0.0, pinv.null_motion(g))
            toward = ((u > 0.0) & (up < HOLD_ROOM)) | ((u < 0.0) & (down < HOLD_ROOM))
            if not np.any(toward & ~held):
                break
            held = held | toward
        return u

    return project


def posture_objective(cfg: Any, robot: Any, n: int) -> PostureObjective | None:
    """The stage of a controller's ``posture`` section (core/config/controller.py), None
    when it is off; ``robot`` gives the limits, ``n`` the controlled joints."""
    if not cfg.enabled:
        return None
    for name, values in (('configuration', cfg.configuration), ('weights', cfg.weights)):
        if values and len(values) != n:
            raise ValueError(f'posture.{name} has {len(values)} values, expected {n}')
    gains = PostureGains(cfg.gain, cfg.limit_gain, cfg.limit_margin, cfg.max_speed,
                         cfg.fade_time)
    weights = np.array(cfg.weights, dtype=float) if cfg.weights else np.ones(n)
    preferred = np.array(cfg.configuration, dtype=float) if cfg.configuration else None
    return PostureObjective(gains, robot.theta_lower, robot.theta_upper, weights, preferred)
