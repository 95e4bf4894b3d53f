"""The result figures measured against the task itself, not against the controller's reference.

The controller's reference p_d restarts from wherever the tool is after a stop, so ||e_p||
reads zero while the tool is far from where the task wants it. These figures use the task's
own description instead (docs/evaluation.md, 'The columns'):

- the task error d(t) (m): regulation, ||p(t) - p_goal||; way-points, the distance from p(t)
  to the polyline through the way-points (closed when the plan loops), the task's path;
- ``return``: from the moment the people left (the true clearance last <= leave_clearance),
  the time until d stays <= settle_position to the end, d at 2 s and 3 s after, and d at
  the end;
- ``reaction``: the tool's path length sum ||p_{k+1} - p_k|| while the people are in the
  cell (from the first moment within leave_clearance until they left) but nobody is within
  ``calm_clearance`` (0.3 m) of the robot: motion that no near threat asked for; and the
  largest d while nobody was within ``still_clearance`` (0.25 m);
- ``posture``: the final configuration's distance from the start q0 (Euclidean and the
  largest joint), the least joint-limit margin from the leave to the end and at the end,
  and the fraction of the cycles after the leave with the status JOINT_LIMIT;
- ``productivity`` (:func:`productivity`): against the same task run without people.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np

from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.kinematics import RobotModel

from .scenario import Scenario
from .series import Series

CALM_CLEARANCE = 0.3  # m: nobody this close, so the tool has no reason to move much
STILL_CLEARANCE = 0.25  # m: a person at least this far moves the tool by at most 5 cm
AFTER = (2.0, 3.0)  # s after the leave at which the task error is reported


def task_path(scenario: Scenario) -> np.ndarray:
    """The task's positions (m x 3): the goal (m = 1) or the way-points in order (the first
    repeated at the end when the plan loops)."""
    cfg = scenario.section('controller')
    if cfg.reference.mode != 'waypoints':
        return np.array(cfg.goal_position, dtype=float).reshape(1, 3)
    pts = np.array(cfg.reference.waypoints, dtype=float).reshape(-1, 3)
    return np.vstack([pts, pts[:1]]) if cfg.reference.loop and len(pts) > 1 else pts


def task_error(p: np.ndarray, path: np.ndarray) -> np.ndarray:
    """d(t): the distance (m) of each tool position p (N x 3) to the task's path (one
    point, or the polyline through ``path``); NaN where p is NaN."""
    p = np.asarray(p, dtype=float)
    if path.shape[0] == 1:
        return np.linalg.norm(p - path[0], axis=1)
    best = np.full(p.shape[0], np.inf)
    for a, b in itertools.pairwise(path):
        ab = b - a
        length2 = float(ab @ ab)
        s = np.zeros(p.shape[0]) if length2 <= 0.0 else np.clip((p - a) @ ab / length2, 0, 1)
        best = np.minimum(best, np.linalg.norm(p - (a + s[:, None] * ab), axis=1))
    best[~np.isfinite(p).all(axis=1)] = np.nan
    return best


def task_figures(series: Series, scenario: Scenario, model: RobotModel) -> dict[str, Any]:
    """``task_return``, ``reaction`` and ``posture`` of the result (module docstring)."""
    m = scenario.metrics
    t, clear = series.t, series.clearance
    d = task_error(series.p, task_path(scenario))
    near = np.isfinite(clear) & (clear <= m.leave_clearance)
    leave = float(t[np.flatnonzero(near)[-1]]) if near.any() else None
    ret: dict[str, Any] = {'leave_time_s': leave, 'final_error_m': _last(d),
                           'time_to_task_s': None, 'max_error_m': _max(d)}
    for after in AFTER:
        ret[f'error_{after:g}s_m'] = None
    if leave is not None:
        after_leave = t >= leave
        good = np.where(after_leave, d, np.inf) <= m.settle_position
        if good.size and good[-1]:
            bad = np.flatnonzero(~good)
            k = 0 if bad.size == 0 else int(bad[-1]) + 1
            ret['time_to_task_s'] = float(t[k] - leave)
        for after in AFTER:
            if leave + after <= float(t[-1]) + 1e-9:
                k = int(np.searchsorted(t, leave + after - 1e-9))
                ret[f'error_{after:g}s_m'] = _finite(d[k])
    present = np.zeros(len(t), dtype=bool)
    if near.any():
        present[np.flatnonzero(near)[0]:np.flatnonzero(near)[-1] + 1] = True
    steps = np.linalg.norm(np.diff(series.p, axis=0), axis=1)
    calm = (present & (clear > CALM_CLEARANCE))[1:] & np.isfinite(steps)
    still = present & (clear >= STILL_CLEARANCE)
    reaction = {'calm_clearance_m': CALM_CLEARANCE, 'still_clearance_m': STILL_CLEARANCE,
                'travel_calm_m': float(steps[calm].sum()),
                'max_error_far_m': _max(d[still]) if still.any() else 0.0}
    return {'task_return': ret, 'reaction': reaction,
            'posture': posture_figures(series, model, leave)}


def posture_figures(series: Series, model: RobotModel, leave: float | None) -> dict[str, Any]:
    """The final posture against q0 (the first sample), the joint-limit margins after the
    leave and at the end, and the share of JOINT_LIMIT cycles after the leave."""
    theta = series.theta
    ok = np.flatnonzero(np.isfinite(theta).all(axis=1))
    if ok.size == 0:
        return {'final_distance_rad': None}
    q0, q_end = theta[ok[0]], theta[ok[-1]]
    names = model.controlled_joints
    delta = np.abs(q_end - q0)
    j = int(np.argmax(delta))
    margin = np.minimum(theta - model.theta_lower, model.theta_upper - theta)
    end_margin = margin[ok[-1]]
    je = int(np.argmin(end_margin))
    out: dict[str, Any] = {
        'final_distance_rad': float(np.linalg.norm(q_end - q0)),
        'final_max_joint_rad': float(delta[j]), 'final_max_joint': names[j],
        'final_limit_margin_rad': float(end_margin[je]), 'final_limit_joint': names[je],
        'limit_margin_after_leave_rad': None, 'joint_limit_fraction_after_leave': None}
    if leave is not None:
        after = series.t >= leave
        rows = after & np.isfinite(theta).all(axis=1)
        if rows.any():
            out['limit_margin_after_leave_rad'] = float(margin[rows].min())
        out['joint_limit_fraction_after_leave'] = float(
            np.mean(series.status[after] == int(ControllerStatus.JOINT_LIMIT)))
    return out


def productivity(result: dict[str, Any], nominal: dict[str, Any]) -> dict[str, Any]:
    """The run's productivity against the same task without people (``nominal``).

    Way-points (a plan that ends): T_nominal / T_finish (0 when the task did not finish).
    Regulation (and a loop): the share of the run with the tool on the task
    (d <= settle_position) over the same share without people. 1 is the task done as
    without people."""
    mode = result['task']['mode']
    t_nom = nominal['task'].get('finish_time_s')
    if mode == 'waypoints' and t_nom is not None:
        t_run = result['task'].get('finish_time_s')
        ratio = (0.0 if t_run is None else 1.0 if t_run <= t_nom or t_run <= 0.0
                 else t_nom / t_run)
        return {'measure': 'finish time', 'nominal': t_nom, 'run': t_run, 'ratio': ratio}
    share, share_nom = result['on_task_fraction'], nominal['on_task_fraction']
    ratio = None if not share_nom else share / share_nom
    return {'measure': 'time on task', 'nominal': share_nom, 'run': share, 'ratio': ratio}


def on_task_fraction(series: Series, scenario: Scenario) -> float:
    """The share of the cycles with the tool within settle_position of the task's path."""
    d = task_error(series.p, task_path(scenario))
    ok = np.isfinite(d)
    return float(np.mean(d[ok] <= scenario.metrics.settle_position)) if ok.any() else 0.0


def _finite(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _last(values: np.ndarray) -> float | None:
    ok = values[np.isfinite(values)]
    return float(ok[-1]) if ok.size else None


def _max(values: np.ndarray) -> float | None:
    ok = values[np.isfinite(values)]
    return float(ok.max()) if ok.size else None
