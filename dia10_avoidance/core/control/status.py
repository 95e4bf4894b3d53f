"""Status of the reactive controller: one code per cycle (std_msgs/Int8, as MoveIt Servo
reports) and the set of conditions behind it.

The code is the most severe active condition, in this order (highest first):
HALTED, PAUSED, JOINT_STATE_STALE, PROTECTIVE_STOP, EVADING, OBSTACLE_STALE,
SPEED_REDUCED, JOINT_LIMIT, DECELERATING_SINGULARITY, ESCAPING, AVOIDING, NORMAL. The flags
keep every active condition for the diagnostics.
"""

from __future__ import annotations

import enum


class ControllerStatus(enum.IntEnum):
    """Codes published on ``~/status``."""

    NORMAL = 0  # tracking the reference, no obstacle in range
    AVOIDING = 1  # an obstacle is within the range of a link or of the end effector
    DECELERATING_SINGULARITY = 2  # near a singular configuration: the inverse is damped
    JOINT_LIMIT = 3  # a joint is at its (soft) position limit or the guard cut its motion
    OBSTACLE_STALE = 4  # no obstacle data, or older than safety.obstacle_timeout: slow/stop
    JOINT_STATE_STALE = 5  # joint state missing, old or not finite: zero command
    PAUSED = 6  # ~/pause true: decelerating to rest, then holding zero
    HALTED = 7  # ~/stop: decelerating to rest, latched until ~/pause false
    PROTECTIVE_STOP = 8  # speed and separation monitoring: separation at or below S_p: to rest
    SPEED_REDUCED = 9  # speed and separation monitoring: slowing down or resuming
    ESCAPING = 10  # the end-effector reaction is turned away from a fast obstacle's path
    EVADING = 11  # separation at or below S_p, ssm.evade_in_stop: moving away, never toward


class StatusFlags(enum.IntFlag):
    NONE = 0
    AVOIDING = 1 << ControllerStatus.AVOIDING
    DECELERATING_SINGULARITY = 1 << ControllerStatus.DECELERATING_SINGULARITY
    JOINT_LIMIT = 1 << ControllerStatus.JOINT_LIMIT
    OBSTACLE_STALE = 1 << ControllerStatus.OBSTACLE_STALE
    JOINT_STATE_STALE = 1 << ControllerStatus.JOINT_STATE_STALE
    PAUSED = 1 << ControllerStatus.PAUSED
    HALTED = 1 << ControllerStatus.HALTED
    PROTECTIVE_STOP = 1 << ControllerStatus.PROTECTIVE_STOP
    SPEED_REDUCED = 1 << ControllerStatus.SPEED_REDUCED
    ESCAPING = 1 << ControllerStatus.ESCAPING
    EVADING = 1 << ControllerStatus.EVADING


_PRIORITY = (
    ControllerStatus.HALTED, ControllerStatus.PAUSED, ControllerStatus.JOINT_STATE_STALE,
    ControllerStatus.PROTECTIVE_STOP, ControllerStatus.EVADING,
    ControllerStatus.OBSTACLE_STALE,
    ControllerStatus.SPEED_REDUCED, ControllerStatus.JOINT_LIMIT,
    ControllerStatus.DECELERATING_SINGULARITY, ControllerStatus.ESCAPING,
    ControllerStatus.AVOIDING,
)


def status_of(flags: StatusFlags) -> ControllerStatus:
    """The code of a set of conditions (the most severe one)."""
    for code in _PRIORITY:
        if flags & (1 << code):
            return code
    return ControllerStatus.NORMAL


def flag_names(flags: StatusFlags) -> list[str]:
    return [f.name for f in StatusFlags if f and f in flags]
