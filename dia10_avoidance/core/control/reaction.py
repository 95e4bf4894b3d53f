"""Reaction in proportion to the threat: how much of the repulsion the yielding reference
follows (yielding.py, Y1), from the gap and the closing speed.

The yielding offset follows f_r + v_L (Y1, Y3) whatever the obstacle does: a person who
stands still 0.25 m from the wrist pushed the tool 0.3 m away and held it there. Here the
push is scaled by a threat factor tau in [0, 1],

    tau_d = clip((d_far - d) / (d_far - d_near), 0, 1)                        (T1)
    tau_v = clip((v - v_dead) / (v_full - v_dead), 0, 1)                      (T2)
    tau   = max(tau_d, tau_v),      o_dot = tau (f_r + v_L) - k_y o           (T3)

d (m): the least gap the fields sense this cycle (the tool point's distance to its nearest
obstacle point, eq. 18, and the link spheres' eta', eq. 16). v (m/s): the largest speed of a
tracked obstacle toward the tool or toward the sphere of the nearest link pair
(safety/motion.py ``approach_speed``); 1 for tau_v while an obstacle is in view whose speed
is not known yet (a new track), 0 without a tracker. So:

- a person standing still (v <= v_dead) at d >= d_far: tau = 0, the offset relaxes to the
  task and only eq. (22) acts, which gives way by at most v_max / K_p (5 mm);
- inside the near zone (d <= d_near), or closing at v_full or faster: the full reaction;
- between: in proportion, continuous in d and v.

With tau = 0 the links' null-space repulsion (eq. 14-17) still acts: it does not move the
tool.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np

from dia10_avoidance.core.control.ee_repulsion import EndEffectorRepulsion
from dia10_avoidance.core.control.link_repulsion import LinkRepulsion


@dataclass(frozen=True)
class ThreatLaw:
    """The parameters of (T1-T2)."""

    near: float  # d_near, m
    far: float  # d_far, m
    dead_speed: float  # v_dead, m/s
    full_speed: float  # v_full, m/s

    def __post_init__(self) -> None:
        if not (0.0 <= self.near < self.far and 0.0 <= self.dead_speed < self.full_speed):
            raise ValueError('need 0 <= near < far and 0 <= dead_speed < full_speed')

    def scale(self, gap: float, closing: float | None) -> float:
        """tau of (T3) for the least gap (m, inf: none) and the closing speed (m/s; None:
        not known yet, counted as v_full)."""
        tau_d = 0.0 if not math.isfinite(gap) else min(max(
            (self.far - gap) / (self.far - self.near), 0.0), 1.0)
        if closing is None:
            return 1.0
        tau_v = min(max((closing - self.dead_speed) / (self.full_speed - self.dead_speed),
                        0.0), 1.0)
        return max(tau_d, tau_v)


def least_gap(links: LinkRepulsion | None, ee: EndEffectorRepulsion | None) -> float:
    """d of (T1): the least sensed gap (m; inf when nothing is in range)."""
    gap = math.inf
    if links is not None and links.active:
        gap = min(gap, float(links.eta.min()))
    if ee is not None and ee.active:
        gap = min(gap, float(ee.clearance))
    return gap


def threat_points(links: LinkRepulsion | None, centres: np.ndarray,
                  tool: np.ndarray) -> np.ndarray:
    """The points whose closing speed counts for (T2): the tool and the sphere of the
    nearest link pair (k x 3)."""
    if links is None or not links.active:
        return np.asarray(tool, dtype=float).reshape(1, 3)
    nearest = int(links.spheres[int(np.argmin(links.eta))])
    return np.vstack([tool, centres[nearest]])


def closing_speed(motion: object, points: np.ndarray) -> float | None:
    """v of (T2): the largest speed of a tracked obstacle toward any of ``points``; None
    when a new obstacle's speed is not known yet; 0 without a tracker (``motion`` None)."""
    if motion is None:
        return 0.0
    best = 0.0
    for p in points:
        v = motion.approach_speed(p)
        if v is None:
            return None
        best = max(best, v)
    return best


def threat_scale(law: ThreatLaw | None, fields: Any, frame: Any, obstacles: Any) -> float:
    """tau of (T3) for one cycle: 1 without the law (``ee_yield.proportional`` off), 0 with
    nothing in the fields' range. ``fields``: the cycle's ObstacleFields (links, ee);
    ``frame``: its ControlFrame (sphere centres, tool); ``obstacles``: the ObstacleSet, whose
    ``motion`` gives the closing speeds."""
    if law is None:
        return 1.0
    gap = least_gap(fields.links, fields.ee)
    if not math.isfinite(gap):
        return 0.0
    motion = None if obstacles is None else obstacles.motion
    points = threat_points(fields.links, frame.centres, frame.tool_position)
    return law.scale(gap, closing_speed(motion, points))
