"""A yielding reference: the task pose gives way to the end-effector repulsion (beyond eq. 22).

With eq. (22), v_p = K_p e_p + p_d_dot + f_r, the tool settles where K_p e_p balances f_r,
so it gives way by at most ||f_r|| / K_p = v_max / K_p: 0.35 / 70 = 5 mm with the paper's
figures. That is too little to keep a hand off the tool. The yielding reference lets the
desired position itself give way: an offset o (m) of the reference follows the repulsive
velocity and relaxes back to zero,

    o_dot = f_r - k_y o,      ||o|| <= o_max,                                  (Y1)
    p_d' = p_d + o,   p_d_dot' = p_d_dot + o_dot,                               (Y2)

and eq. (22) is applied to p_d'. For a still obstacle the offset settles at o = f_r / k_y
(v_max / k_y = 0.175 m for k_y = 2 1/s, clamped at o_max = 0.1 m by default), and the tool
at p_d + o + f_r / K_p. As f_r decays with the distance (eq. 19) the tool stops where the
repulsion balances the return, and once the obstacle has left (f_r = 0) the offset decays as
exp(-k_y t): from 0.1 m to under 5 mm in ln(20) / k_y = 1.5 s. o_max is kept small because
the law is local: a larger offset can take the arm into a joint limit it does not leave
(Experiment 2 stalled with 0.15 m and 0.3 m). The feed-forward o_dot keeps the position error small
while the offset moves, so the tool follows p_d' instead of lagging behind it.

Integration is semi-implicit (unconditionally stable for any k_y dt):
o_{k+1} = (o_k + dt f_r) / (1 + k_y dt), then the norm clamp; o_dot = (o_{k+1} - o_k) / dt.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from dia10_avoidance.core.control.compiled import compiled
from dia10_avoidance.core.control.damped_least_squares import weighted_dls
from dia10_avoidance.core.control.joint_weights import JointWeights, inverse_sqrt_weights
from dia10_avoidance.core.control.link_repulsion import LinkRepulsion
from dia10_avoidance.core.control.point_gradients import gradient_into
from dia10_avoidance.core.control.speed_profile import profile_speed, profile_speeds
from dia10_avoidance.core.model.control_points import ControlFrame


class YieldingOffset:
    """The offset o of (Y1), stepped with the cycle time ``dt`` given by the caller."""

    def __init__(self, return_rate: float, max_offset: float) -> None:
        if return_rate <= 0.0 or max_offset <= 0.0:
            raise ValueError('return_rate and max_offset must be positive')
        self.return_rate = float(return_rate)
        self.max_offset = float(max_offset)
        self.offset = np.zeros(3)

    def reset(self) -> None:
        self.offset = np.zeros(3)

    def step(self, f_r: np.ndarray | None, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance (Y1) by ``dt`` s under the repulsive velocity ``f_r`` (m/s, None = 0).

        Returns the new offset o (m) and its rate o_dot (m/s).
        """
        previous = self.offset
        if dt <= 0.0:
            return previous.copy(), np.zeros(3)
        push = np.zeros(3) if f_r is None else np.asarray(f_r, dtype=float)
        if not np.isfinite(push).all():
            push = np.zeros(3)
        new = (previous + dt * push) / (1.0 + self.return_rate * dt)
        norm = float(np.linalg.norm(new))
        if norm > self.max_offset:
            new *= self.max_offset / norm
        self.offset = new
        return new.copy(), (new - previous) / dt


class YieldDrive(NamedTuple):
    """The parameters of (Y3)."""

    speed: float  # V, m/s (ee_yield.link_speed)
    reach: float  # rho, m (eta_lim)
    slope: float  # b of eq. (19)
    damping: float  # l, of the least-squares solve
    orientation_weight: float = 1.0  # w_o


def link_yield_velocity(jacobian: np.ndarray, gradients: np.ndarray, eta: np.ndarray,
                        weights: np.ndarray, drive: YieldDrive
                        ) -> tuple[np.ndarray, np.ndarray]:
    """The tool velocity that lets the threatened links back away (Y3), and its joint motion.

    The paper moves the links only in the null space of the task (eq. 14-15). A link the
    task pins (a forearm between a pinned tool and a pinned shoulder) then cannot give way:
    on the DIA10 a hand reaching for link 4 moved it by 2 cm. Here each active (link,
    obstacle) pair i of eq. (16) asks its nearest sphere to back away with eq. (19)'s
    profile, while the tool keeps its orientation:

        grad eta_i . u = V / (1 + exp((2 eta_i / rho - 1) b)),   w_o J_o u = 0,      (Y3)

    solved by weighted damped least squares (damped_least_squares.py), u_L = W^-1 A^T
    (A W^-1 A^T + l^2 I)^-1 b (W of eq. 8-9, so joints near a limit move least). The tool
    moves with u_L at v_L = J_p u_L, and that is what the yielding offset follows: o_dot =
    f_r + v_L - k_y o (Y1 with the links' drive), so the task gives way exactly as far as
    the links need (up to o_max), and the null-space law of eq. (14-15) still acts on top.

    ``jacobian``: J (6 x n, eq. 4). ``gradients``: grad eta_i = J_c,i^T n_i (a x n), n_i
    the unit vector from the obstacle point to the sphere centre. ``eta``: eta'_i (a,) m.
    ``weights``: the diagonal of W (n,). Returns v_L (3,) m/s and u_L (n,) rad/s; zeros
    when a = 0. (The numpy form, the reference of :func:`link_yield`.)
    """
    n = jacobian.shape[1]
    if gradients.shape[0] == 0:
        return np.zeros(3), np.zeros(n)
    rhs = np.concatenate([profile_speeds(np.maximum(eta, 0.0), drive.speed, drive.reach,
                                         drive.slope), np.zeros(3)])
    rows = np.vstack([gradients, drive.orientation_weight * jacobian[3:]])
    u = weighted_dls(rows, rhs, 1.0 / weights, drive.damping)
    return jacobian[:3] @ u, u


def link_yield_reference(frame: ControlFrame, spheres: np.ndarray, points: np.ndarray,
                         eta: np.ndarray, weights: JointWeights, theta: np.ndarray,
                         drive: YieldDrive) -> tuple[np.ndarray, np.ndarray]:
    """:func:`link_yield` by frame.distance_gradients and :func:`link_yield_velocity`."""
    diff = frame.centres[spheres] - points
    norm = np.sqrt(np.einsum('ai,ai->a', diff, diff))
    grads = frame.distance_gradients(spheres, diff / np.maximum(norm, 1e-9)[:, None])
    return link_yield_velocity(frame.jacobian, grads, eta, weights(theta), drive)


def link_yield(frame: ControlFrame, spheres: np.ndarray, points: np.ndarray,
               eta: np.ndarray, weights: JointWeights, theta: np.ndarray,
               drive: YieldDrive) -> tuple[np.ndarray, np.ndarray]:
    """(Y3) for the pairs (sphere ``spheres[i]`` of ``frame``, obstacle point ``points[i]``,
    gap ``eta[i]``), with n_i = unit(c_i - o_i) and W = ``weights(theta)``: v_L and u_L of
    :func:`link_yield_velocity`, in one compiled call (the gradients, W and the solve)."""
    return _link_yield_kernel(frame.jacobian, frame.world_jacobian, frame.support_mask,
                              frame.centres, np.asarray(spheres, dtype=np.int64),
                              np.ascontiguousarray(points, dtype=float),
                              np.ascontiguousarray(eta, dtype=float),
                              np.asarray(theta, dtype=float), weights.kernel_arrays,
                              tuple(drive))


@compiled
def _link_yield_kernel(jacobian, world_jacobian, mask, centres, spheres, points, eta, theta,
                       weights, drive):  # pragma: no cover - compiled
    """(Y3) as link_yield_velocity computes it, the gradients and W formed here."""
    speed, reach, slope, damping, orientation_weight = drive
    n = jacobian.shape[1]
    a = spheres.shape[0]
    if a == 0:
        return np.zeros(3), np.zeros(n)
    w_inv_sqrt = inverse_sqrt_weights(theta, weights)
    k = a + 3
    rows = np.zeros((k, n))
    rhs = np.zeros(k)
    normal = np.empty(3)
    for i in range(a):
        s = spheres[i]
        d = centres[s] - points[i]
        norm = max(np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-9)
        for r in range(3):
            normal[r] = d[r] / norm
        gradient_into(world_jacobian, mask[s], centres[s], normal, rows[i])
        rhs[i] = profile_speed(max(eta[i], 0.0), speed, reach, slope)
    for r in range(3):
        for j in range(n):
            rows[a + r, j] = orientation_weight * jacobian[3 + r, j]
    u = weighted_dls(rows, rhs, w_inv_sqrt * w_inv_sqrt, damping)
    return np.dot(jacobian[:3], u), u


@dataclass(frozen=True)
class YieldStep:
    """The yielding stage's result: p_d' = p_d + offset, p_d_dot' = p_d_dot + rate (Y2)."""

    offset: np.ndarray  # (3,) o, m
    rate: np.ndarray  # (3,) o_dot, m/s


class YieldingStage:
    """(Y1-Y3) in the cycle: the offset follows f_r and, with ``links``, the tool velocity
    that backs the threatened links away (:func:`link_yield` or its reference, laws.py).
    Pairs on links only the first (torso) joint moves (the torso, the parked arm) are left
    to the null space: the tool giving way would not move them."""

    def __init__(self, offset: YieldingOffset, arm_spheres: np.ndarray, weights: JointWeights,
                 drive: YieldDrive | None, yield_links: Callable = link_yield) -> None:
        self.offset = offset
        self.arm_spheres = arm_spheres
        self.weights = weights
        self.drive = drive  # None: f_r alone drives the offset
        self._link_yield = yield_links

    def reset(self) -> None:
        self.offset.reset()

    def step(self, f_r: np.ndarray | None, links: LinkRepulsion | None, frame: ControlFrame,
             theta: np.ndarray, dt: float, threat: float = 1.0,
             limit: Callable[[np.ndarray], np.ndarray] | None = None) -> YieldStep:
        """Advance (Y1) with the push f_r (+ v_L of Y3) scaled by ``threat`` (tau of
        reaction.py, T3; 1: the whole push) and then passed through ``limit`` when given
        (unseen_space.py: the push moves nothing out of the seen volume); the return to
        zero is never limited."""
        push = f_r
        if threat > 0.0 and self.drive is not None and links is not None and links.active:
            v_l = self.links_velocity(frame, theta, links)
            push = v_l if f_r is None else f_r + v_l
        if push is not None and threat < 1.0:
            push = threat * np.asarray(push, dtype=float)
        if push is not None and limit is not None:
            push = limit(np.asarray(push, dtype=float))
        offset, rate = self.offset.step(push, dt)
        return YieldStep(offset, rate)

    def links_velocity(self, frame: ControlFrame, theta: np.ndarray,
                       links: LinkRepulsion) -> np.ndarray:
        """v_L of (Y3) for the active pairs of eq. (16) on the arm's own links."""
        arm = self.arm_spheres[links.spheres]
        if not arm.any():
            return np.zeros(3)
        v_l, _ = self._link_yield(frame, links.spheres[arm], links.points[arm],
                                  links.eta[arm], self.weights, theta, self.drive)
        return v_l
