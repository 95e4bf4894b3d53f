"""The return to the task after a stop (task_return.py, references.py R1): the task's own
target, fast when nobody is near, at the task's pace otherwise, continuous on a change."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dia10_avoidance.core.control.references import (
    PathLimits,
    ReferenceGenerator,
    return_limits,
)
from dia10_avoidance.core.control.task_return import TaskReturn

TASK = PathLimits(speed=0.15, acceleration=0.5, angular_speed=0.5, angular_acceleration=1.0)
FAST = return_limits(TASK, 0.4, 1.0)
GOAL = np.array([0.816, 0.656, 1.337])
DT = 0.002


def test_return_limits_take_the_larger_values_and_bound_the_time():
    assert (FAST.speed, FAST.acceleration) == (0.4, 1.0)
    assert return_limits(TASK, 0.1, 0.2) == TASK
    length = 0.3
    bound = max(15 / 8 * length / 0.4, math.sqrt(10 / math.sqrt(3) * length / 1.0))  # (R1)
    assert bound == pytest.approx(1.406, abs=1e-3)


def _returned(clear_after: float | None, waypoints: bool = False):
    """The tool stopped 0.3 m from the goal; the reference restarts there and is paced by
    TaskReturn; clear (nobody near) from ``clear_after`` s on (None: never)."""
    ref = ReferenceGenerator(TASK)
    away = GOAL + np.array([0.0, -0.3, 0.0])
    targets = [(GOAL, np.eye(3))]
    if waypoints:  # a plan of two: the stop came while approaching the first
        targets.append((GOAL + np.array([0.0, 0.0, -0.2]), np.eye(3)))
    ref.set_plan(targets, 0.0)
    ref.restart(away, np.eye(3), 0.0)
    pace = TaskReturn(TASK, FAST, hold=0.5)
    pace.restarted(ref)
    tau, out = 0.0, []
    for k in range(round(8.0 / DT)):
        clear = clear_after is not None and k * DT >= clear_after
        pace.step(ref, tau, clear, DT)
        tau += DT
        out.append(ref.sample(tau))
    return out


def _arrival(samples) -> float:
    d = np.array([np.linalg.norm(s.position - GOAL) for s in samples])
    return (int(np.flatnonzero(d > 1e-6)[-1]) + 1) * DT


def test_nobody_near_the_return_is_fast_and_reaches_the_task_goal():
    fast = _arrival(_returned(0.0))
    slow = _arrival(_returned(None))
    assert fast <= 0.5 + 1.406 + 0.01  # the hold, then (R1)
    assert slow == pytest.approx(15 / 8 * 0.3 / 0.15, abs=0.05)  # the task's own pace


def test_a_change_of_pace_is_continuous():
    samples = _returned(1.0)  # near for 1 s, then clear: re-planned at 1.5 s
    p = np.array([s.position for s in samples])
    v = np.array([s.velocity for s in samples])
    assert np.abs(np.diff(p, axis=0)).max() <= 0.4 * DT * 1.01
    assert np.abs(np.diff(v, axis=0)).max() <= 1.0 * DT * 1.5  # no velocity step
    assert _arrival(samples) < 15 / 8 * 0.3 / 0.15  # faster than the task's pace
    assert np.linalg.norm(p[-1] - GOAL) < 1e-9


def test_the_way_point_plan_resumes_where_it_was():
    samples = _returned(0.0, waypoints=True)
    p = np.array([s.position for s in samples])
    first = int(np.argmin(np.linalg.norm(p - GOAL, axis=1)))
    assert np.linalg.norm(p[first] - GOAL) < 1e-6  # back to the target it was approaching
    assert np.linalg.norm(p[-1] - (GOAL + np.array([0.0, 0.0, -0.2]))) < 1e-6  # then on
