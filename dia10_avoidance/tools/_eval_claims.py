"""The claims dia10-eval checks over its table, PASS / FAIL / SKIPPED.

  (a) full (the protective stop a stop, as the standard has it): no contact while the arm
      moves, and during PROTECTIVE_STOP no robot part approaches a person faster than
      0.01 m/s: once the stopping time has passed, toward anyone; while braking, toward
      anyone a camera first saw farther away than the monitor's slowing distance (S_p +
      margin, unknown speed, arm at rest), for whom the arm could have slowed first.
      Contact with the arm at rest, and braking toward someone first seen nearer (a cell
      whose cameras do not cover the approach), are listed apart; full_evade (the opt-in
      evasion): no contact at all;
  (b) paper_escape, every scenario whose approach speed is at most 0.5 m/s and whose
      approaching body part (the person part of the least clearance) a camera saw for at
      least 0.3 s before the closest approach: clearance >= 0.15 m, or the fixed-part bound
      less 5 mm where that is smaller (a part no camera sees is for claim (a) alone);
  (c) full: the task finishes in every scenario, and the tool is back within 5 mm of the
      task's own goal or path within 3 s of the last person leaving;
  (d) every run: at the end no controlled joint within 0.1 rad of a limit, and JOINT_LIMIT
      in under 5 % of the cycles after the people left.

A failure says why: the contact and its parts, the clearance and what the controller sensed
then, the task error, the joint and its margin.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

CLAIM_STOP_SPEED = 0.01  # m/s, claim (a): approach during PROTECTIVE_STOP
CLAIM_CLEARANCE = 0.15  # m, claim (b)
CLAIM_SLOW = 0.5  # m/s, claim (b): scenarios with an approach speed up to this
CLAIM_SEEN = 0.3  # s, claim (b): the approaching part seen at least this long
BOUND_SLACK = 0.005  # m, claim (b): the fixed-part bound less this where it is smaller
CLAIM_RETURN = 3.0  # s, claim (c): back on the task within this of the leave
CLAIM_MARGIN = 0.1  # rad, claim (d): the least joint-limit margin at the end
CLAIM_LIMIT_SHARE = 0.05  # claim (d): JOINT_LIMIT share of the cycles after the leave


def _claim(text: str, rows: list[Mapping[str, Any]], failures: list[dict[str, str]],
           **extra: Any) -> dict[str, Any]:
    return {'claim': text, 'result': 'SKIPPED' if not rows else ('FAIL' if failures
                                                                 else 'PASS'),
            'scenarios': [r['scenario'] for r in rows], 'failures': failures, **extra}


def check_claims(rows: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """Claims (a)-(d) over the table rows: PASS, FAIL or SKIPPED (the variant was not run),
    with the scenarios that fail and why."""
    rows = list(rows)
    full = [r for r in rows if r['variant'] == 'full']
    evade = [r for r in rows if r['variant'] == 'full_evade']
    fails_a = []
    braking_late = []  # braking toward someone first seen inside the slowing distance
    for r in full:
        moving = r.get('contact_moving_s') or 0.0
        if moving > 0.0:
            fails_a.append({'scenario': r['scenario'], 'why': (
                f"contact while the arm moved, {moving:.3f} s, from {r['first_contact_s']:.2f} s, "
                f"{r['robot_part']} / {r['person_part']}")})
        stop = r.get('stop_approach_m_s')
        in_time = r.get('stop_approach_seen_in_time_m_s')
        after = r.get('stop_approach_after_stop_time_m_s')
        worst = max([v for v in (in_time, after) if v is not None], default=None)
        if in_time is None and after is None:
            worst = stop  # a row without the split: the whole stop counts
        if worst is not None and worst > CLAIM_STOP_SPEED:
            fails_a.append({'scenario': r['scenario'], 'why': (
                f'a robot part approached a person at {worst:.3f} m/s during PROTECTIVE_STOP '
                f'(> {CLAIM_STOP_SPEED} m/s; toward people seen before the slowing distance: '
                f"{'-' if in_time is None else format(in_time, '.3f')} m/s, once the stopping "
                f"time had passed: {'-' if after is None else format(after, '.3f')} m/s)")})
        elif stop is not None and stop > CLAIM_STOP_SPEED:
            braking_late.append(f"{r['scenario']} ({stop:.3f} m/s)")
    for r in evade:
        if r['collision']:
            fails_a.append({'scenario': r['scenario'], 'variant': 'full_evade', 'why': (
                f"full_evade: contact {r['contact_time_s']:.3f} s "
                f"({r.get('contact_moving_s') or 0.0:.3f} s of it moving) from "
                f"{r['first_contact_s']:.2f} s, {r['robot_part']} / {r['person_part']}, "
                f"overlap {r['deepest_overlap_m']:.3f} m")})
    # not the claim, a diagnostic: contacts with the arm at rest (a person reaching into a
    # stopped arm, which the standard allows)
    a = _claim('full: no contact while the arm moves, no approach faster than '
               f'{CLAIM_STOP_SPEED} m/s in a protective stop (braking: toward people seen '
               'before the slowing distance); full_evade: no contact',
               full + evade, fails_a,
               contact_at_rest=[r['scenario'] for r in full if r['collision']
                                and not (r.get('contact_moving_s') or 0.0) > 0.0],
               braking_toward_late_sighting=braking_late)
    return {'a': a, 'b': _claim_b(rows), 'c': _claim_c(full), 'd': _claim_d(rows)}


def _claim_b(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    slow = [r for r in rows if r['variant'] == 'paper_escape'
            and r['approach_speed_m_s'] <= CLAIM_SLOW + 1e-9]
    seen = [r for r in slow if (r.get('seen_s') or 0.0) >= CLAIM_SEEN - 1e-9]
    unseen = [f"{r['scenario']} ({r.get('seen_part')} seen {r.get('seen_s') or 0.0:.2f} s)"
              for r in slow if r not in seen]
    fails = []
    for r in seen:
        clear, need = r['min_clearance_m'], CLAIM_CLEARANCE
        bound = r.get('fixed_bound')
        if bound is not None and bound['distance_m'] - BOUND_SLACK < need:
            need = bound['distance_m'] - BOUND_SLACK
        if clear is not None and clear < need - 1e-9:
            sensed = r.get('sensed_at_min_m')
            what = ('nothing sensed within range' if sensed is None
                    else f'the controller sensed {sensed:.3f} m')
            fails.append({'scenario': r['scenario'],
                          'why': f"clearance {clear:.3f} m < {need:.3f} m at "
                                 f"{r['min_clearance_time_s']:.2f} s ({r['robot_part']} / "
                                 f"{r['person_part']}; {what})"})
    return _claim(f'paper_escape: >= {CLAIM_CLEARANCE} m clearance (or the fixed-part bound '
                  f'less {1e3 * BOUND_SLACK:.0f} mm) with approach speed <= {CLAIM_SLOW} m/s '
                  f'and the approaching part seen >= {CLAIM_SEEN} s', seen, fails,
                  not_seen=unseen)


def _claim_c(full: list[Mapping[str, Any]]) -> dict[str, Any]:
    fails = []
    for r in full:
        why = []
        if r['finish_time_s'] is None:
            why.append('the task did not finish')
        if r['leave_time_s'] is not None:
            back = r['time_to_recover_s']
            if back is None or back > CLAIM_RETURN:
                err = r.get('error_3s_after_leave_m')
                why.append('not back within 5 mm of the task '
                           + ('by the end' if back is None else f'until {back:.2f} s')
                           + ' after the people left'
                           + ('' if err is None else f' ({1e3 * err:.1f} mm at 3 s)'))
        if why:
            fails.append({'scenario': r['scenario'], 'why': '; '.join(why)})
    return _claim(f'full: the task finishes, within 5 mm of it {CLAIM_RETURN:g} s after the '
                  'people left', full, fails)


def _claim_d(rows: list[Mapping[str, Any]]) -> dict[str, Any]:
    fails = []
    for r in rows:
        why = []
        margin = r.get('final_limit_margin_rad')
        if margin is not None and margin < CLAIM_MARGIN:
            why.append(f"{r.get('final_limit_joint')} ends {margin:.3f} rad from its limit")
        share = r.get('joint_limit_fraction_after_leave')
        if share is not None and share >= CLAIM_LIMIT_SHARE:
            why.append(f'JOINT_LIMIT in {100 * share:.1f} % of the cycles after the leave')
        if why:
            fails.append({'scenario': f"{r['scenario']} {r['variant']}", 'why': '; '.join(why)})
    return _claim(f'every run: no joint within {CLAIM_MARGIN} rad of a limit at the end, '
                  f'JOINT_LIMIT < {100 * CLAIM_LIMIT_SHARE:.0f} % after the leave', rows, fails)


def format_claims(claims: Mapping[str, Any]) -> str:
    lines = []
    for key in ('a', 'b', 'c', 'd'):
        c = claims[key]
        lines.append(f"claim ({key}) {c['result']}: {c['claim']}")
        lines.extend(f"    {f['scenario']}: {f['why']}" for f in c['failures'])
        if key == 'a' and c.get('contact_at_rest'):
            lines.append('    (not the claim) full, contact with the arm at rest in: '
                         + ', '.join(c['contact_at_rest']))
        if key == 'a' and c.get('braking_toward_late_sighting'):
            lines.append('    (not the claim) full, braking toward someone first seen inside '
                         'the slowing distance (the cameras do not cover the approach): '
                         + ', '.join(c['braking_toward_late_sighting']))
        if key == 'b' and c.get('not_seen'):
            lines.append('    not applicable (approaching part not seen long enough): '
                         + ', '.join(c['not_seen']))
    return '\n'.join(lines)
