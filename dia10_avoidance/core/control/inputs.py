"""The inputs check, the first stage of a control cycle: is the joint state usable, is the
obstacle data fresh, and what follows for the cycle.

- theta missing, of the wrong size, not finite, or older than
  ``safety.joint_state_timeout_cycles`` periods: no configuration, JOINT_STATE_STALE (the
  command is zero at once).
- obstacle data missing (also at start-up) or older than ``safety.obstacle_timeout``:
  OBSTACLE_STALE, and by ``safety.stale_obstacle_action`` either every speed limit and the
  reference are scaled by ``reduced_tool_speed / max_tool_speed`` ('slow') or the arm ramps
  to rest ('stop'). The newest obstacle set, stale or not, still repels.

An obstacle set's time is its capture time (the depth image's stamp, which depth_ingest and
cloud_filter pass on), mapped onto the controller's clock by :func:`capture_time`, so its
age counts perception, transport and any backlog, not only the time since it arrived.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.control.obstacles import ObstacleSet
from dia10_avoidance.core.control.status import StatusFlags


@dataclass(frozen=True)
class JointInput:
    """The joint state of a cycle: the full configuration, or why there is none."""

    q: np.ndarray | None  # (nq,) full configuration; None: not usable
    reason: str = ''


@dataclass(frozen=True)
class ObstacleInput:
    """The freshness of the obstacle data and what it asks of the cycle."""

    flags: StatusFlags  # OBSTACLE_STALE or NONE
    reason: str
    speed: float  # the speed factor stale data allows (1: fresh)
    stop: bool  # stale data and stale_obstacle_action 'stop': ramp to rest


FRESH = ObstacleInput(StatusFlags.NONE, '', 1.0, False)


@dataclass(frozen=True)
class CaptureTime:
    """A cloud's capture time on the controller's clock, or why its stamp is refused."""

    time: float | None  # s, the clock of step(); None: refused
    age: float  # s, the node's clock minus the stamp (negative: from the future)
    reason: str = ''


def capture_time(stamp_ns: int, clock_ns: int, now: float, future_tolerance: float,
                 max_age: float) -> CaptureTime:
    """The capture time of a cloud stamped ``stamp_ns`` (header.stamp, ns) received when the
    stamps' clock reads ``clock_ns`` and the controller's clock ``now`` (s):
    t_c = now - (clock - stamp), refused when the stamp is more than ``future_tolerance``
    ahead of the clock or more than ``max_age`` behind it (s)."""
    age = (int(clock_ns) - int(stamp_ns)) * 1e-9
    if age < -future_tolerance:
        return CaptureTime(None, age, f'stamp {-age:.3f} s in the future')
    if age > max_age:
        return CaptureTime(None, age, f'stamp {age:.3f} s old (more than {max_age:g} s)')
    return CaptureTime(now - max(age, 0.0), age)


def check_joints(theta: np.ndarray | None, theta_time: float | None, t: float, n: int,
                 nq: int, timeout: float,
                 full: Callable[[np.ndarray], np.ndarray]) -> JointInput:
    """``theta`` (n,) or (nq,) measured at ``theta_time`` (None: at ``t``); ``timeout`` s;
    ``full`` maps a valid theta to the full configuration."""
    if theta is None:
        return JointInput(None, 'no joint state yet')
    arr = np.asarray(theta, dtype=float)
    if arr.shape not in ((n,), (nq,)):
        return JointInput(None, f'joint state has {arr.shape[0]} values')
    if not np.isfinite(arr).all():
        return JointInput(None, 'joint state not finite')
    age = 0.0 if theta_time is None else t - float(theta_time)
    if age > timeout:
        return JointInput(None, f'joint state {age * 1e3:.1f} ms old')
    return JointInput(full(arr))


def check_obstacles(obstacles: ObstacleSet | None, t: float,
                    cfg: ControllerConfig, what: str = 'obstacle data') -> ObstacleInput:
    """The obstacle part of the inputs check (the module docstring); ``what`` names the
    input in the reason (the monitor's input is checked the same way)."""
    if not (obstacles is None or obstacles.age(t) > cfg.safety.obstacle_timeout):
        return FRESH
    reason = (f'no {what} yet' if obstacles is None
              else f'{what} {obstacles.age(t) * 1e3:.0f} ms old')
    if cfg.safety.stale_obstacle_action == 'stop':
        return ObstacleInput(StatusFlags.OBSTACLE_STALE, reason, 1.0, True)
    speed = min(1.0, cfg.safety.reduced_tool_speed / cfg.limits.max_tool_speed)
    return ObstacleInput(StatusFlags.OBSTACLE_STALE, reason, speed, False)
