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

import numpy as np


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
