"""Is a scenario's cast physically plausible? Checked when a scenario is loaded.

The people follow their script whatever the robot does, so a script can ask for what no
person does, and a result measured on it means little. With the robot held at its start
pose, sampled every ``step`` s (docs/evaluation.md, 'Plausibility'):

- ``body``: a head, torso or leg capsule overlaps the robot (a body walks through it);
- ``reach``: while a reach rises, the person's nearest part closes on the robot faster than
  ``REACH_FACTOR`` times their walking ``speed`` (the approach speed the results quote);
- ``gone``: someone is still within the leave clearance later than ``GONE_BEFORE`` s before
  the end (the return to the task after they leave cannot be measured).

:func:`findings` returns them; :func:`warn` (load_scenario calls it) issues each as a
:class:`ScenarioWarning` naming the scenario, the person and the time.
"""

from __future__ import annotations

from dataclasses import dataclass
import warnings

import numpy as np

from dia10_avoidance.core.model.body import capsules

from .clearance import capsule_distances
from .scenario import Scenario

STEP = 0.1  # s
REACH_FACTOR = 1.1
GONE_BEFORE = 3.0  # s


class ScenarioWarning(UserWarning):
    """A scenario that loads but whose people are not plausible (the module docstring)."""


@dataclass(frozen=True)
class Finding:
    kind: str  # 'body', 'reach' or 'gone'
    message: str


def _distances(scenario: Scenario, step: float) -> tuple[np.ndarray, np.ndarray]:
    """(t, d): the sample times and, per time, each person capsule's least distance to the
    robot held at its start pose (m)."""
    from .core_objects import robot_model, start_configuration  # (imports scenario)

    model = robot_model(scenario)
    robot = capsules(model.shapes, model.compute(start_configuration(scenario, model),
                                                 jacobians=False))
    t = np.arange(0.0, scenario.duration + 1e-9, step)
    d = np.array([capsule_distances(robot, scenario.people.capsules(float(ti))).min(axis=0)
                  for ti in t])
    return t, d


def _reach_closing(scenario: Scenario, t: np.ndarray, d: np.ndarray,
                   step: float) -> dict[str, tuple[float, float]]:
    """Per person with a reach: (the fastest closing speed on the robot while a reach rises,
    m/s; its time, s), counted where the person is within the leave clearance."""
    people = scenario.people
    out = {}
    for person in people.people:
        name = person.motion.name
        cols = [i for i, label in enumerate(people.labels) if label.startswith(name + '/')]
        nearest = d[:, cols].min(axis=1)
        closing = np.where(nearest[1:] <= scenario.metrics.leave_clearance,
                           -np.diff(nearest) / step, 0.0)
        rising = np.zeros(t.size - 1, dtype=bool)
        for r in person.reaches:
            rising |= (t[1:] >= r.start) & (t[1:] <= r.start + r.ramp)
        if rising.any():
            k = int(np.argmax(np.where(rising, closing, -np.inf)))
            out[name] = (float(closing[k]), float(t[k + 1]))
    return out


def reach_closing_speeds(scenario: Scenario, step: float = STEP) -> dict[str, float]:
    """Per person with a reach, the fastest speed (m/s) at which their nearest part closes on
    the robot (at its start pose) while a reach rises: what the ``reach`` check compares
    with ``REACH_FACTOR`` times the walking speed."""
    if not scenario.people.people:
        return {}
    t, d = _distances(scenario, step)
    return {name: v for name, (v, _) in _reach_closing(scenario, t, d, step).items()}


def findings(scenario: Scenario, step: float = STEP) -> list[Finding]:
    """The plausibility findings of ``scenario`` (empty: plausible, or nobody in it)."""
    people = scenario.people
    if not people.people:
        return []
    t, d = _distances(scenario, step)
    labels = people.labels
    out: list[Finding] = []
    body = np.array(['arm' not in label for label in labels])
    if body.any() and d[:, body].min() <= 0.0:
        k, j = np.unravel_index(int(np.argmin(np.where(body, d, np.inf))), d.shape)
        out.append(Finding('body', f'{labels[j]} enters the robot (by {-d[k, j]:.3f} m at '
                                   f'{t[k]:.2f} s, the robot at its start pose)'))
    speeds = {p.motion.name: p.motion.speed for p in people.people}
    for name, (fastest, at) in _reach_closing(scenario, t, d, step).items():
        limit = REACH_FACTOR * speeds[name]
        if fastest > limit:
            out.append(Finding('reach', f'{name} closes on the robot at {fastest:.2f} m/s at '
                                        f'{at:.2f} s while reaching, faster than '
                                        f'{REACH_FACTOR} x the walking speed '
                                        f'{speeds[name]} m/s (slow the reach: a longer ramp)'))
    near = np.flatnonzero(d.min(axis=1) <= scenario.metrics.leave_clearance)
    if near.size and t[near[-1]] > scenario.duration - GONE_BEFORE:
        out.append(Finding('gone', f'someone is within {scenario.metrics.leave_clearance} m '
                                   f'of the robot until {t[near[-1]]:.2f} s, less than '
                                   f'{GONE_BEFORE} s before the end ({scenario.duration} s): '
                                   'the return to the task cannot be measured'))
    return out


def warn(scenario: Scenario, step: float = STEP) -> list[Finding]:
    """Issue each finding as a :class:`ScenarioWarning`; returns them."""
    got = findings(scenario, step)
    for f in got:
        warnings.warn(f'scenario {scenario.name!r}: {f.message}', ScenarioWarning,
                      stacklevel=3)
    return got
