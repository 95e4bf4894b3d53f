"""The figures of a dia10-demo run (numpy only), from its :class:`~._demo_record.Recording`.

Geometry from the truth: the robot's collision capsules at each recorded joint state against
the people's capsules of the scenario at the same scenario time (sim/people.min_clearance);
errors e_p = p0 - p (eq. 10) and the angle of R0 R^T. Timing from the nodes: the controller's
loop figures from its last diagnostics, the share of the run's time in each controller status,
each node's rate (messages counted here, or its frame counters), the obstacle data's age, and
the verdict of :mod:`._live_report`.
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from typing import Any

import numpy as np

from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.body import CapsuleSet
from dia10_avoidance.core.model.kinematics import RobotModel, quaternion_to_matrix

from ..sim.clearance import min_clearance, segment_distances
from ..sim.people import Crowd
from ._demo_record import LOOP_DIAGNOSTICS, NS, Recording
from ._live_report import time_shares

LOOP_KEYS = ('cycles', 'overruns', 'period_p50_ms', 'period_p99_ms', 'period_max_ms',
             'period_error_ms_p50', 'period_error_ms_p99', 'period_error_ms_max', 'late_cycles',
             'cycles_sampled', 'compute_p50_ms', 'compute_p99_ms', 'compute_max_ms')
FRAME_KEYS = ('frames_in', 'frames_out', 'dropped', 'processing_ms.p50', 'processing_ms.p99')


def rotation_angle(r_desired: np.ndarray, r: np.ndarray) -> float:
    """Angle (rad) of the rotation R_d R^T between two attitudes."""
    c = (float(np.trace(r_desired @ r.T)) - 1.0) / 2.0
    return math.acos(min(1.0, max(-1.0, c)))


def _diag_float(values: dict[str, str], key: str) -> float:
    try:
        return float(values[key])
    except (KeyError, ValueError):
        return math.nan


def _finite(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def _status_name(code: int) -> str:
    try:
        return ControllerStatus(code).name
    except ValueError:
        return str(code)


def _geometry(model: RobotModel, robot_joints: Sequence[str], crowd: Crowd, t: np.ndarray,
              qs: np.ndarray, r0: np.ndarray) -> dict[str, np.ndarray]:
    """Tool position and attitude error, robot-person clearance (and its link), tool-person
    distance, at each sample."""
    full = model.neutral()
    index = model.joint_index(robot_joints)
    out = {'tool': np.zeros((t.size, 3)), 'angle': np.zeros(t.size),
           'clearance': np.full(t.size, math.inf), 'tool_gap': np.full(t.size, math.inf),
           'link': np.full(t.size, -1)}
    for k in range(t.size):
        full[index] = qs[k]
        state = model.compute(full, jacobians=False)
        tool = out['tool'][k] = state.tool_position
        out['angle'][k] = rotation_angle(r0, state.tool_rotation)
        people = crowd.capsules(float(t[k]))
        if len(people.radii):
            a, b, radii = model.shape_segments(full, state)
            c = min_clearance(CapsuleSet(a, b, radii), people)
            out['clearance'][k], out['link'][k] = c.distance, c.first_index
            d, _, _ = segment_distances(tool[None], tool[None], people.a, people.b)
            out['tool_gap'][k] = float((d[0] - people.radii).min())
    return out


def _gives_way(crowd: Crowd, t: np.ndarray, tool: np.ndarray, p0: np.ndarray,
               near: np.ndarray) -> tuple[float, float]:
    """Largest displacement of the tool from p0 along the direction from the person's
    nearest point to the tool, while the person is near: (mm, at s)."""
    along = np.full(t.size, -math.inf)
    for k in np.flatnonzero(near):
        people = crowd.capsules(float(t[k]))
        d, s, _ = segment_distances(tool[k][None], tool[k][None], people.a, people.b)
        j = int(np.argmin(d[0] - people.radii))
        closest = people.a[j] + s[0, j] * (people.b[j] - people.a[j])
        away = tool[k] - closest
        away /= max(float(np.linalg.norm(away)), 1e-9)
        along[k] = float(np.dot(tool[k] - p0, away))
    k = int(np.argmax(along))
    return 1e3 * float(along[k]), float(t[k])


def _motion_figures(out: dict[str, Any], g: dict[str, np.ndarray], t: np.ndarray,
                    p0: np.ndarray, link_names: Sequence[str], crowd: Crowd,
                    near_distance: float) -> None:
    clearance, tool_gap, link = g['clearance'], g['tool_gap'], g['link']
    err = np.linalg.norm(p0[None, :] - g['tool'], axis=1)
    i_min = int(np.argmin(clearance))
    out['clearance'] = {
        'min_m': _finite(clearance[i_min]), 'at_s': float(t[i_min]),
        'link': (link_names[link[i_min]] if 0 <= link[i_min] < len(link_names)
                 else int(link[i_min])),
        'tool_min_m': _finite(tool_gap.min()), 'tool_at_s': float(t[int(np.argmin(tool_gap))]),
    }
    near = tool_gap < near_distance
    far_end = t >= max(t[-1] - 2.0, 0.0)
    out['position_error_mm'] = {
        'max': 1e3 * float(err.max()), 'rms': 1e3 * float(np.sqrt(np.mean(err ** 2))),
        'final': 1e3 * float(err[-1]),
        'mean_last_2s': 1e3 * float(err[far_end].mean()),
        'max_while_person_near': 1e3 * float(err[near].max()) if near.any() else 0.0,
        'max_while_person_away': 1e3 * float(err[~near].max()) if (~near).any() else 0.0,
    }
    angle = g['angle']
    out['orientation_error_deg'] = {
        'max': math.degrees(float(angle.max())), 'final': math.degrees(float(angle[-1])),
        'rms': math.degrees(float(np.sqrt(np.mean(angle ** 2))))}
    out['person_near_s'] = float(np.count_nonzero(near) / max(1, t.size) * (t[-1] - t[0]))
    if near.any():
        out['tool_gives_way_mm'], out['tool_gives_way_at_s'] = _gives_way(
            crowd, t, g['tool'], p0, near)


def _rate(samples: Sequence[tuple[int, float]], lo: int, hi: int) -> float | None:
    """Messages per second from (ns, running count) samples inside [lo, hi]."""
    inside = [(t, n) for t, n in samples if lo <= t <= hi]
    if len(inside) < 2 or inside[-1][0] <= inside[0][0]:
        return None
    return round((inside[-1][1] - inside[0][1]) / ((inside[-1][0] - inside[0][0]) / NS), 2)


def timing(rec: Recording, start: int, duration: float,
           camera_rate: float | None = None) -> dict[str, Any]:
    """The run's timing figures: controller status shares (of the time), the loop, every
    node's rate, the frames of the perception nodes and the age of the obstacle data."""
    with rec.lock:
        status = list(rec.status)
        diags = {k: dict(v) for k, v in rec.diagnostics.items()}
        history = {k: list(v) for k, v in rec.diagnostics_history.items()}
        counts = {k: list(v) for k, v in rec.counts.items()}
        cloud_age = np.array(rec.cloud_age_ms)
    end = start + int(duration * NS)
    # The controller is ready with its first status that is not stale: before that the
    # pipeline is still starting (no joint state, no obstacle data yet), which is not the
    # loop's doing. The shares cover the run from then on; the summary says when that was.
    stale = {int(ControllerStatus.JOINT_STATE_STALE), int(ControllerStatus.OBSTACLE_STALE)}
    ready = next((t for t, c in status if c not in stale), None)
    out: dict[str, Any] = {'controller_ready_s': None if ready is None
                           else round(max(0.0, (ready - start) / NS), 3)}
    out['controller_status_share'] = time_shares(status, max(start, ready or start), end,
                                                 _status_name)
    ctrl = diags.get(LOOP_DIAGNOSTICS, {})
    out['controller_loop'] = {key: _diag_float(ctrl, f'loop.{key}') for key in LOOP_KEYS}
    rates = {topic: _rate(samples, start, end) for topic, samples in counts.items()}
    out['perception'] = {}
    for name, values in diags.items():
        if name.endswith(': inputs'):  # every node's inputs status (nodes/_liveness.py)
            continue
        if name.endswith(('depth ingest', 'sim camera')) or 'filter' in name:
            out['perception'][name] = {k: _diag_float(values, k) for k in FRAME_KEYS}
            frames = [(t, _diag_float(v, 'frames_out')) for t, v in history.get(name, [])]
            rates[name.rsplit(': ', 1)[-1]] = _rate(frames, start, end + 2 * NS)
        if name.endswith('sim camera') and camera_rate:
            rate = rates.get('sim camera')
            out['camera_share'] = None if rate is None else round(rate / camera_rate, 4)
    cycles = [(t, _diag_float(v, 'loop.cycles')) for t, v in history.get(LOOP_DIAGNOSTICS, [])]
    rates['controller loop'] = _rate(cycles, start, end + 2 * NS)
    out['rates_hz'] = rates
    ages = [1e3 * _diag_float(v, 'obstacles.age_s') for t, v in history.get(LOOP_DIAGNOSTICS, [])
            if start <= t <= end]
    ages = np.array([a for a in ages if math.isfinite(a)])
    out['obstacle_age_ms'] = {
        'at_controller_p50': float(np.median(ages)) if ages.size else None,
        'at_controller_max': float(ages.max()) if ages.size else None,
        'cloud_arrival_p50': float(np.median(cloud_age)) if cloud_age.size else None,
        'cloud_arrival_p99': float(np.percentile(cloud_age, 99)) if cloud_age.size else None,
        # the controller's own figures over its last clouds: capture (the depth image's
        # stamp) to the first command that used each
        'capture_to_command_p50': _finite(_diag_float(
            ctrl, 'obstacles.capture_to_command_p50_ms')),
        'capture_to_command_p99': _finite(_diag_float(
            ctrl, 'obstacles.capture_to_command_p99_ms'))}
    return out


def summarise(rec: Recording, model: RobotModel, robot_joints: Sequence[str], crowd: Crowd,
              p0: Sequence[float], r0_xyzw: Sequence[float], duration: float,
              near_distance: float = 0.6, camera_rate: float | None = None
              ) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The demo's figures (JSON-ready) and the time series behind the plots."""
    with rec.lock:
        joints = list(rec.joints)
        commands = list(rec.commands)
        status = list(rec.status)
        obstacles = list(rec.obstacles)
        start = rec.start_ns
    out: dict[str, Any] = {'duration_s': duration, 'scenario_started': start is not None}
    series: dict[str, np.ndarray] = {}
    t = np.array([(s - (start or 0)) / NS for s, _ in joints])
    keep = (t >= 0.0) & (t <= duration + 0.5)
    out['samples'] = int(np.count_nonzero(keep)) if start is not None else 0
    if out['samples'] == 0:
        return out, series
    t, qs = t[keep], np.array([q for _, q in joints])[keep]
    p0 = np.asarray(p0, float)
    g = _geometry(model, robot_joints, crowd, t, qs, quaternion_to_matrix(r0_xyzw))
    series.update(t=t, tool=g['tool'], e_p=p0[None, :] - g['tool'], angle=g['angle'],
                  clearance=g['clearance'], tool_gap=g['tool_gap'])
    _motion_figures(out, g, t, p0, [s.link for s in model.shapes], crowd, near_distance)
    if status:
        series['status_t'] = np.array([(s - start) / NS for s, _ in status])
        series['status'] = np.array([c for _, c in status])
    if commands:
        tc = np.array([(s - start) / NS for s, _ in commands])
        u = np.array([c for _, c in commands])
        sel = (tc >= 0) & (tc <= duration + 0.5)
        series['cmd_t'], series['u'] = tc[sel], u[sel]
        if sel.any():
            out['command_max_rad_s'] = float(np.abs(u[sel]).max())
    if obstacles:
        to = np.array([(s - start) / NS for s, _ in obstacles])
        n = np.array([c for _, c in obstacles])
        series['obs_t'], series['obs_n'] = to, n
        out['obstacle_frames'] = int(np.count_nonzero((to >= 0) & (to <= duration)))
        out['obstacle_points_max'] = int(n.max())
    out.update(timing(rec, start, duration, camera_rate))
    return out, series


def _loop_line(loop: dict[str, float]) -> str:
    def g(key: str) -> float:
        return loop.get(key, math.nan)
    return (f'  control loop (500 Hz): period p50 {g("period_p50_ms"):.3f} ms, p99 '
            f'{g("period_p99_ms"):.3f} ms, max {g("period_max_ms"):.2f} ms; period error p99 '
            f'{g("period_error_ms_p99"):.3f} ms; late cycles {g("late_cycles"):.0f} of '
            f'{g("cycles_sampled"):.0f}; overruns {g("overruns"):.0f}; compute p99 '
            f'{g("compute_p99_ms"):.3f} ms')


def format_timing(s: dict[str, Any]) -> list[str]:
    """The timing part of the report: statuses, loop, frames, rates, ages, CPU, verdict."""
    lines = []
    if s.get('controller_status_share'):
        share = ', '.join(f'{k} {100 * v:.1f} %' for k, v in
                          s['controller_status_share'].items())
        ready = s.get('controller_ready_s')
        since = ('' if not ready else f', from t = {ready:.2f} s when its inputs first '
                 'came (before: the nodes starting)')
        lines.append(f'  controller status (share of the time{since}): {share}')
    lines.append(_loop_line(s.get('controller_loop', {})))
    for name, f in s.get('perception', {}).items():
        lines.append(f'  {name}: {f["frames_out"]:.0f} of {f["frames_in"]:.0f} frames out, '
                     f'{f["dropped"]:.0f} dropped, {f["processing_ms.p50"]:.1f} ms p50')
    rates = {k: v for k, v in s.get('rates_hz', {}).items() if v is not None}
    if rates:
        lines.append('  rates: ' + ', '.join(f'{k} {v:.1f} Hz' for k, v in rates.items()))
    age = s.get('obstacle_age_ms', {})
    parts = []
    if age.get('cloud_arrival_p50') is not None:
        parts.append(f'capture to filtered cloud p50 {age["cloud_arrival_p50"]:.1f} ms, p99 '
                     f'{age["cloud_arrival_p99"]:.1f} ms')
    if age.get('capture_to_command_p50') is not None:
        parts.append(f'capture to command p50 {age["capture_to_command_p50"]:.1f} ms, p99 '
                     f'{age["capture_to_command_p99"]:.1f} ms')
    if age.get('at_controller_p50') is not None:
        parts.append(f'at the controller (1 Hz samples) p50 {age["at_controller_p50"]:.1f} '
                     f'ms, max {age["at_controller_max"]:.1f} ms')
    if parts:
        lines.append('  obstacle data age: ' + '; '.join(parts))
    if s.get('cpu'):
        from ._live_report import format_cpu
        lines.append('  CPU share per node process:')
        lines += ['  ' + line for line in format_cpu(s['cpu'])]
    if s.get('verdict'):
        lines.append('  real time (targets of a quiet 2-core machine):')
        lines += ['  ' + line for line in s['verdict']]
    return lines


def format_summary(s: dict[str, Any]) -> str:
    """The human-readable report."""
    lines = [f'demo summary ({s["duration_s"]:g} s of scenario time, {s.get("samples", 0)} '
             'joint-state samples at 100 Hz)']
    if not s.get('samples'):
        lines.append('  no data recorded (did sim_camera start?)')
        return '\n'.join(lines)
    c = s['clearance']

    def fmt(v):
        return ('inf (nobody)' if v is None else f'{1e3 * v:.0f} mm')
    lines.append(f'  minimum clearance robot-person: {fmt(c["min_m"])} at t = {c["at_s"]:.2f} s '
                 f'({c["link"]}); tool-person {fmt(c["tool_min_m"])} at {c["tool_at_s"]:.2f} s')
    e = s['position_error_mm']
    lines.append(f'  tool position error: max {e["max"]:.2f} mm (person near: '
                 f'{e["max_while_person_near"]:.2f}, away: {e["max_while_person_away"]:.2f}), '
                 f'RMS {e["rms"]:.2f} mm, final {e["final"]:.3f} mm')
    o = s['orientation_error_deg']
    lines.append(f'  orientation error: max {o["max"]:.3f} deg, RMS {o["rms"]:.3f} deg, final '
                 f'{o["final"]:.4f} deg')
    if 'tool_gives_way_mm' in s:
        lines.append(f'  tool gives way: up to {s["tool_gives_way_mm"]:.2f} mm away from the '
                     f'person (at t = {s["tool_gives_way_at_s"]:.2f} s; eq. 22 allows at most '
                     'v_max / K_p = 5 mm)')
    return '\n'.join(lines + format_timing(s))
