"""What the scenario runner records per cycle and sums up per run: the series rows, the
clearance between evaluated steps, the protective stop's approach speeds (true geometry)
and the contact split (the arm moving or at rest)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .series import Series


class StopWatch:
    """During PROTECTIVE_STOP: the largest speed at which any robot part approaches any
    person, from the true geometry (clearance.approach_speed), per cycle; over the whole
    stop, once its stopping time has passed (the braking done), and toward the people a
    camera first saw farther away than the monitor's slowing distance (S_p + margin for an
    unknown person and the arm at rest): only for those could the arm have slowed before
    it had to stop, so only their approach while braking is a fault of the monitor."""

    def __init__(self) -> None:
        # (speed, s since the stop began, speed toward the people seen in time)
        self.speeds: list[tuple[float, float, float]] = []

    def note(self, speed: float, stopped_for: float, foreseen: float | None = None) -> None:
        self.speeds.append((speed, stopped_for, speed if foreseen is None else foreseen))

    def summary(self, dt: float, stop_time: float) -> dict[str, Any]:
        return {'duration_s': len(self.speeds) * dt,
                'max_approach_speed_m_s': max((v for v, _, _ in self.speeds), default=0.0),
                'max_approach_speed_after_stop_time_m_s': max(
                    (v for v, since, _ in self.speeds if since > stop_time + 1e-9),
                    default=0.0),
                'max_approach_speed_seen_in_time_m_s': max(
                    (f for _, _, f in self.speeds), default=0.0)}


AT_REST = 0.01  # rad/s: an arm with every joint slower than this is at rest (dia10-eval too)


def contact_split(series: Series, dt: float) -> dict[str, float]:
    """Contact time (true clearance < 0) while the arm moves, the standard's criterion, and
    with the arm at rest (every joint below AT_REST), reported apart."""
    contact = series.clearance < 0.0
    moving = np.abs(series.velocity).max(axis=1) > AT_REST
    return {'contact_moving_s': float((contact & moving).sum() * dt),
            'contact_at_rest_s': float((contact & ~moving).sum() * dt)}


def percentiles(ages: list[float]) -> dict[str, float]:
    """p50 and p99 of ages (s) in ms (NaN without any)."""
    if not ages:
        return {'p50': math.nan, 'p99': math.nan}
    p50, p99 = np.percentile(np.array(ages) * 1e3, [50.0, 99.0])
    return {'p50': float(p50), 'p99': float(p99)}


def sensed_gap(out: Any) -> float:
    """The least gap (m) the controller sensed in one cycle (inf: nothing in range)."""
    gap = math.inf
    if out.links is not None and out.links.clearance.size:
        gap = min(gap, float(out.links.clearance.min()))
    if out.ee is not None:
        gap = min(gap, float(out.ee.clearance))
    return gap


def fill_skipped(series: Series, evaluated: np.ndarray) -> None:
    """Linear interpolation of the clearance (and p where missing) between evaluated steps."""
    idx = np.flatnonzero(evaluated & np.isfinite(series.clearance))
    if idx.size == 0:
        return
    skipped = ~evaluated
    series.clearance[skipped] = np.interp(series.t[skipped], series.t[idx],
                                          series.clearance[idx])
    near = np.searchsorted(idx, np.flatnonzero(skipped)).clip(0, idx.size - 1)
    series.robot_capsule[skipped] = series.robot_capsule[idx[near]]
    series.person_capsule[skipped] = series.person_capsule[idx[near]]


def record_cycle(series: Series, k: int, t: float, theta: np.ndarray, velocity: np.ndarray,
            out: Any) -> None:
    """Row ``k`` of the series from one controller cycle (the clearance apart)."""
    series.t[k] = t
    series.theta[k] = theta
    series.velocity[k] = velocity
    series.u[k] = out.u
    series.status[k] = int(out.status)
    series.sensed[k] = sensed_gap(out)
    if out.frame is not None:
        series.p[k] = out.frame.tool_position
    if out.reference is not None:
        series.p_d[k] = out.reference.position
        series.e_p[k] = out.position_error
        series.e_o[k] = float(np.linalg.norm(out.orientation_error))
