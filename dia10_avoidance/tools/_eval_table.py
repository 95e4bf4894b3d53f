"""The table of dia10-eval: one row per scenario and variant, from each run's result."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

COLUMNS = ('scenario', 'variant', 'v (m/s)', 'contact', 'min clear (m)', 'sensed (m)',
           'closest', 'seen (s)', 'stop v (m/s)', 'recover (s)', 'e +2s (mm)', 'e +3s (mm)',
           'finish (s)', 'prod', 'calm (mm)', 'far (mm)', '|q-q0|', 'margin', 'JL %')


def number(value: float | None, fmt: str) -> str:
    """``value`` formatted, '-' for None."""
    return '-' if value is None else format(value, fmt)


def table_rows(rows: Iterable[Mapping[str, Any]]) -> list[list[str]]:
    """The printed cells of each row (see COLUMNS and docs/evaluation.md)."""
    out = []
    for r in rows:
        contact = 'no'
        if r['collision']:
            moving = r.get('contact_moving_s')
            contact = f"yes {r['contact_time_s']:.2f} s" + (
                '' if moving is None else f' ({moving:.2f} moving)')
        closest = '-' if r['robot_part'] is None else (
            f"{_short(r['robot_part'])}/{r['person_part'].split('/')[-1]}")
        recover = ('-' if r['leave_time_s'] is None else
                   'never' if r['time_to_recover_s'] is None else
                   f"{r['time_to_recover_s']:.2f}")
        jl = r.get('joint_limit_fraction_after_leave')
        out.append([r['scenario'], r['variant'], f"{r['approach_speed_m_s']:.1f}", contact,
                    number(r['min_clearance_m'], '+.3f'),
                    number(r.get('sensed_at_min_m'), '+.3f'), closest,
                    number(r.get('seen_s'), '.2f'), _stop(r), recover,
                    _mm(r['error_after_leave_m']), _mm(r.get('error_3s_after_leave_m')),
                    number(r['finish_time_s'], '.2f'), number(r.get('productivity'), '.2f'),
                    _mm(r.get('travel_calm_m')), _mm(r.get('max_error_far_m')),
                    number(r.get('posture_distance_rad'), '.2f'),
                    number(r.get('limit_margin_after_leave_rad'), '.2f'),
                    number(None if jl is None else 100.0 * jl, '.1f')])
    return out


def _stop(r: Mapping[str, Any]) -> str:
    """The fastest approach of a robot part to a person during PROTECTIVE_STOP: over the
    whole stop, toward the people seen in time to slow first, and once the stopping time
    had passed (whole/in time/after); '-': no stop."""
    whole, after = r.get('stop_approach_m_s'), r.get('stop_approach_after_stop_time_m_s')
    if whole is None:
        return '-'
    return (f'{whole:.3f}/{number(r.get("stop_approach_seen_in_time_m_s"), ".3f")}/'
            f'{number(after, ".3f")}')


def _mm(value: float | None) -> str:
    """Metres as millimetres with one decimal, '-' for None."""
    return number(None if value is None else 1e3 * value, '.1f')


def _short(part: str) -> str:
    """arm_left_link_7_t_0 -> link_7_t."""
    return part.replace('arm_left_', '').replace('arm_right_', 'right_').removesuffix('_0')


def format_table(rows: Iterable[Mapping[str, Any]]) -> str:
    """The table as aligned text, a rule under the header."""
    cells = [list(COLUMNS), *table_rows(rows)]
    widths = [max(len(c[i]) for c in cells) for i in range(len(COLUMNS))]
    lines = ['  '.join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
             for line in cells]
    lines.insert(1, '  '.join('-' * w for w in widths))
    return '\n'.join(lines)


def row_from_summary(summary: Mapping[str, Any], variant: str, scenario: str,
                     speed: float) -> dict[str, Any]:
    """The table row of one run from its result (sim/runner.py summarise)."""
    mc, col, rec = summary['min_clearance'], summary['collisions'], summary['recovery']
    ret, reaction = summary['task_return'], summary['reaction']
    posture = summary['posture']
    return {
        'scenario': scenario, 'name': summary['scenario'], 'variant': variant,
        'approach_speed_m_s': speed,
        'collision': bool(col['any']), 'contact_time_s': col['duration_s'],
        'first_contact_s': col['first_time_s'], 'deepest_overlap_m': col['deepest_m'],
        'min_clearance_m': mc['distance_m'], 'min_clearance_time_s': mc['time_s'],
        'robot_part': mc['robot_part'], 'person_part': mc['person_part'],
        'sensed_at_min_m': mc.get('sensed_m'),
        # recovery and the error after leaving against the task's own goal or path
        # (sim/task_metrics.py); the reference-based figure kept as *_reference_*
        'leave_time_s': ret['leave_time_s'], 'time_to_recover_s': ret['time_to_task_s'],
        'time_to_recover_reference_s': rec['time_to_recover_s'],
        'error_after_leave_m': ret['error_2s_m'], 'error_3s_after_leave_m': ret['error_3s_m'],
        'final_task_error_m': ret['final_error_m'],
        'travel_calm_m': reaction['travel_calm_m'],
        'max_error_far_m': reaction['max_error_far_m'],
        'posture_distance_rad': posture.get('final_distance_rad'),
        'final_limit_margin_rad': posture.get('final_limit_margin_rad'),
        'final_limit_joint': posture.get('final_limit_joint'),
        'limit_margin_after_leave_rad': posture.get('limit_margin_after_leave_rad'),
        'joint_limit_fraction_after_leave': posture.get('joint_limit_fraction_after_leave'),
        'seen_s': summary['visibility']['seen_s'],
        'seen_part': summary['visibility']['part'],
        'on_task_fraction': summary.get('on_task_fraction'), 'productivity': None,
        'contact_moving_s': None,
        # PROTECTIVE_STOP's fastest approach to a person (true geometry, sim/runner.py)
        'stop_approach_m_s': _stop_figure(summary, 'max_approach_speed_m_s'),
        'stop_approach_after_stop_time_m_s': _stop_figure(
            summary, 'max_approach_speed_after_stop_time_m_s'),
        'stop_approach_seen_in_time_m_s': _stop_figure(
            summary, 'max_approach_speed_seen_in_time_m_s'),
        'max_position_error_m': summary['position_error']['max'],
        'finish_time_s': summary['task']['finish_time_s'],
        'status_fraction': summary['status_fraction'],
        'real_time_factor': summary.get('performance', {}).get('real_time_factor'),
    }


def _stop_figure(summary: Mapping[str, Any], key: str) -> float | None:
    """A protective-stop figure of the run, None when it never stopped."""
    stop = summary.get('protective_stop') or {}
    if not stop.get('duration_s'):
        return None
    return stop.get(key)
