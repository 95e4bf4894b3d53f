"""The posture objective: a null-space motion toward a preferred configuration q0 and away
from the joint limits, faded out while an obstacle is within the fields' range.

Evasions move the arm in the task's null space (eq. 14-17) and the yielding reference moves
the tool; nothing brings the redundant joints back, so successive evasions add up to a new
posture, and a joint left near its limit stays there (JOINT_LIMIT). This stage adds, in the
null space of the task Jacobian (J_w^# of eq. 14, pseudo_inverse.py),

    g_i   = -k_q w_i (theta_i - q0_i)                                    (P1: toward q0)
            + k_l (m_0 - m_i^-)_+ - k_l (m_0 - m_i^+)_+                  (P2: off the limits)
    u_P   = f J_w^# W^-1 g,   scaled so that max_i |u_P,i| <= v_P        (P3)

with m_i^- = theta_i - theta_min,i and m_i^+ = theta_max,i - theta_i the margins (rad),
m_0 the margin below which (P2) acts, w_i >= 0 the joint weights of (P1) (w_1 = 0 leaves
the torso free), k_q, k_l in 1/s. The motion is the steepest descent of the potential
P = k_q/2 sum w_i (theta_i - q0_i)^2 + k_l/2 sum (m_0 - m_i)_+^2 projected into the null
space in W's metric, as the link repulsion's J_w^# W^-1 sigma (eq. 14-15): J_w^# W^-1 =
W^-1/2 N W^-1/2 with N the null-space projector of J W^-1/2, symmetric and positive
semi-definite, so dP/dt = -f g^T J_w^# W^-1 g <= 0 for any joint weights W, and J u_P = 0:
the tool does not move. A joint whose column the solve took out (at a soft limit) is left
still by the controller. (P2) is as strong as (P1) at a margin k_q w_i |theta_i - q0_i| /
k_l below m_0.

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


@dataclass(frozen=True)
class PostureGains:
    """The parameters of (P1-P4)."""

    k_q: float  # 1/s, toward q0
    k_l: float  # 1/s, off the limits
    margin: float  # m_0, rad
    max_speed: float  # v_P, rad/s
    fade_time: float  # T_f, s


class PostureObjective:
    """(P1-P4) stepped by the controller once per cycle (the module docstring)."""

    def __init__(self, gains: PostureGains, lower: np.ndarray, upper: np.ndarray,
                 weights: np.ndarray, preferred: np.ndarray | None = None) -> None:
        self.gains = gains
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)
        self.weights = np.asarray(weights, dtype=float)
        self.preferred = None if preferred is None else np.asarray(preferred, dtype=float)
        self.fade = 0.0  # starts faded in over T_f

    def gradient(self, theta: np.ndarray) -> np.ndarray:
        """g of (P1-P2), rad/s (the descent direction of the posture potential)."""
        g = self.gains
        theta = np.asarray(theta, dtype=float)
        q0 = theta if self.preferred is None else self.preferred
        low = np.maximum(g.margin - (theta - self.lower), 0.0)
        high = np.maximum(g.margin - (self.upper - theta), 0.0)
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
