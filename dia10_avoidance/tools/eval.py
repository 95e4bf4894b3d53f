"""dia10-eval: the scenario suite under five safety variants, a table and four claims.

  dia10-eval [FILE|DIR ...] [--scenario PATTERN] [--variant NAME] [--output DIR] [--jobs N]
             [--duration S] [--no-plots] [--strict]

Runs every scenario of the suite (default ``package://dia10_avoidance/scenarios/suite``;
files or folders may be given instead) in simulated time (dia10_avoidance/sim/runner.py)
under each variant, applied as scenario overrides of the controller section:

  none          avoidance off (links and end effector), escape, SSM and ee_yield off
  paper         the paper's law: link and end-effector repulsion (eq. 14-22), nothing else
  paper_escape  paper + the escape law (controller.escape) + the yielding reference
                (controller.ee_yield, the tool actually gives way, also for the arm's
                links: ee_yield.links, Y3) + occlusion shadows with one camera
                (cloud_filter.occlusion_depth, core/perception/occlusion.py)
  full          paper_escape + speed and separation monitoring (controller.ssm), without
                the shadows, the protective stop a pure stop (as config/real_cell.yaml)
  full_evade    full with the opt-in evasion below S_p (ssm.evade_in_stop, EVADING)

paper_escape, full and full_evade also keep the task: the null-space posture objective and
the yielding in proportion to the threat (posture.enabled, ee_yield.proportional).

The runs go through a process pool (``--jobs``, default 2; each run takes about real time).
It prints a table (per scenario and variant: contact and for how long, the minimum
clearance and where, how long a camera saw the approaching part, the time until the tool is
back on the task's own goal or path after the people left, the error 2 and 3 s after, the
finish time and the productivity against the task without people, the posture's figures),
checks four claims and prints PASS / FAIL / SKIPPED for each:

  (a) full: no collision in any scenario;
  (b) paper_escape: >= 0.15 m clearance (or the fixed-part bound less 5 mm where smaller)
      in every scenario up to 0.5 m/s whose approaching part a camera saw for >= 0.3 s;
  (c) full: the task finishes, and the tool is within 5 mm of it 3 s after the leave;
  (d) every run: no controlled joint within 0.1 rad of a limit at the end, JOINT_LIMIT in
      under 5 % of the cycles after the leave.

``--output`` (default out/eval) receives ``eval.json`` (the table, the claims, the
variants' overrides), ``runs/<scenario>__<variant>.json`` (each run's full result) and the
figures ``eval_summary.png`` and ``eval_clearance.png``; the JSON summary is also the last
stdout line. Exit code 0 even when a claim fails (this is a report) unless ``--strict``
(then 1); 1 when a run failed; 2 for a bad scenario or argument. docs/evaluation.md
describes the suite, the variants and the columns.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
import datetime
import fnmatch
import json
import math
import multiprocessing
from pathlib import Path
import sys
import time
from typing import Any

from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.schema import ConfigError

from ..nodes import _blas_threads  # noqa: F401  (one BLAS thread: before numpy loads)
from ..sim.scenario import Scenario, load_scenario
from ..sim.scenario_plausibility import findings as plausibility
from ..sim.task_metrics import productivity
from ._eval_claims import check_claims, format_claims
from ._eval_table import format_table, number, row_from_summary
from ._eval_variants import TUNING, VARIANT_NAMES, apply_variant, approach_speed, variant_overrides

SUITE = 'package://dia10_avoidance/scenarios/suite'
NOMINAL = 'nominal'  # the job that runs a scenario's task without people
SERIES_STEP = 10  # every 10th control step (20 ms) of the series is kept for the figures


# scenarios ----------------------------------------------------------------------------------

BOUND_STEP = 0.01  # s, time step of the fixed-part bound


def fixed_part_bound(scenario: Scenario, step: float = BOUND_STEP) -> dict[str, Any] | None:
    """How close the people come to the robot's fixed parts: a bound on any clearance.

    The fixed parts are the link shapes no controlled joint moves (core/model/body.py
    fixed_shapes: on the DIA10 the base and the torso column, which turns in place). The
    people follow their script whatever the robot does, so a person passing d m from a
    fixed part bounds the minimum clearance of every variant to d: claim (b) cannot hold in
    a scenario whose bound is under 0.15 m. Sampled every ``step`` s. None without fixed
    parts or people.
    """
    import numpy as np

    from dia10_avoidance.core.model.body import capsules, fixed_shapes

    from ..sim.clearance import capsule_distances
    from ..sim.core_objects import robot_model, start_configuration

    model = robot_model(scenario)
    state = model.compute(start_configuration(scenario, model))
    fixed = fixed_shapes(model.shapes, state)
    if not fixed.any() or not scenario.people.people:
        return None
    body = capsules(model.shapes, state)
    index = np.flatnonzero(fixed)
    body = type(body)(body.a[index], body.b[index], body.radii[index])
    best = (math.inf, 0, 0, 0.0)
    for t in np.arange(0.0, scenario.duration + 1e-9, step):
        d = capsule_distances(body, scenario.people.capsules(float(t)))
        k = int(np.argmin(d))
        if d.flat[k] < best[0]:
            best = (float(d.flat[k]), *np.unravel_index(k, d.shape), float(t))
    return {'distance_m': best[0], 'robot_part': model.shapes[index[best[1]]].name,
            'person_part': scenario.people.labels[best[2]], 'time_s': best[3]}


def suite_files(paths: Sequence[str] | None = None) -> list[Path]:
    """The scenario files: each path a file or a folder of ``*.yaml`` (default the suite)."""
    out: list[Path] = []
    for p in (paths or [SUITE]):
        try:
            resolved = resolve(p)
        except FileNotFoundError as exc:
            raise ConfigError('<scenario>', str(p), f'a scenario file or folder ({exc})') \
                from None
        out.extend(sorted(resolved.glob('*.yaml')) if resolved.is_dir() else [resolved])
    if not out:
        raise ConfigError('<scenario>', [str(p) for p in paths or [SUITE]],
                          'at least one scenario file')
    return out


def select(scenarios: Mapping[Path, Scenario], patterns: Sequence[str] | None
           ) -> dict[Path, Scenario]:
    """The scenarios whose file stem or name matches one of the shell patterns."""
    if not patterns:
        return dict(scenarios)
    got = {p: s for p, s in scenarios.items()
           if any(fnmatch.fnmatch(p.stem, pat) or fnmatch.fnmatch(s.name, pat)
                  for pat in patterns)}
    if not got:
        raise ConfigError('--scenario', list(patterns), 'patterns matching a scenario of: '
                          + ', '.join(p.stem for p in scenarios))
    return got


# one run --------------------------------------------------------------------------------------

def run_one(source: str, variant: str, duration: float | None = None,
            tuning: Mapping[str, Mapping[str, Any]] | None = None) -> dict[str, Any]:
    """Run one scenario file under one variant: the table row, the full result and a
    thinned series for the figures. A process-pool task: arguments and result pickle."""
    import numpy as np

    from ..sim.run_records import AT_REST
    from ..sim.runner import run_nominal, run_scenario

    base = load_scenario(source)
    if variant == NOMINAL:  # the task without people: the productivity's baseline
        result = run_nominal(apply_variant(base, 'paper', duration, tuning))
        return {'row': None, 'summary': result.summary, 'series': None}
    scenario = apply_variant(base, variant, duration, tuning)
    result = run_scenario(scenario)
    s = result.series
    ep = np.linalg.norm(s.e_p, axis=1)
    row = row_from_summary(result.summary, variant, Path(source).stem, approach_speed(base))
    hit = np.isfinite(s.clearance) & (s.clearance <= 0.0)
    moving = np.nanmax(np.abs(s.velocity), axis=1) > AT_REST  # the runner's at-rest speed
    dt = float(np.median(np.diff(s.t))) if len(s.t) > 1 else 0.0
    row['contact_moving_s'] = float(np.count_nonzero(hit & moving) * dt)
    thin = slice(None, None, SERIES_STEP)
    series = {'t': s.t[thin].tolist(),
              'clearance': np.where(np.isfinite(s.clearance[thin]), s.clearance[thin],
                                    np.nan).tolist(),
              'position_error': ep[thin].tolist()}
    return {'row': row, 'summary': result.summary, 'series': series}


# the command ----------------------------------------------------------------------------------

def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='dia10-eval', description=__doc__.split('\n\n')[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog='docs/evaluation.md')
    p.add_argument('files', nargs='*', metavar='FILE|DIR',
                   help=f'scenario files or folders (default {SUITE})')
    p.add_argument('--scenario', '-s', action='append', metavar='PATTERN',
                   help='only scenarios whose file stem or name matches (shell pattern; '
                        'repeatable)')
    p.add_argument('--variant', '-V', action='append', choices=VARIANT_NAMES,
                   help='only this variant (repeatable; default all five)')
    p.add_argument('--output', '-o', type=Path, default=Path('out/eval'),
                   help='folder for eval.json, the runs and the figures (default out/eval)')
    p.add_argument('--jobs', '-j', type=int, default=2,
                   help='runs in parallel (processes; default 2)')
    p.add_argument('--duration', type=float,
                   help="override every scenario's duration (s; for quick checks)")
    p.add_argument('--no-plots', action='store_true', help='JSON and table only')
    p.add_argument('--strict', action='store_true', help='exit 1 when a claim fails')
    return p


def run_all(jobs: Sequence[tuple[str, str]], workers: int, duration: float | None,
            log=print, done=None) -> list[dict[str, Any]]:
    """Run (file, variant) jobs, in a process pool when workers > 1; results in job order.
    ``done(index, result)`` is called as each run finishes (in finishing order)."""
    out: list[dict[str, Any] | None] = [None] * len(jobs)

    def finished(i: int, result: dict[str, Any], n: int) -> None:
        out[i] = result
        if done is not None:
            done(i, result)
        row = result['row']
        if row is None:
            log(f'[{n}/{len(jobs)}] {Path(jobs[i][0]).stem} without people: finish '
                f"{number(result['summary']['task']['finish_time_s'], '.2f')} s")
            return
        log(f'[{n}/{len(jobs)}] {Path(jobs[i][0]).stem} {jobs[i][1]}: min clearance '
            f"{number(row['min_clearance_m'], '+.3f')} m, contact "
            f"{row['contact_time_s']:.2f} s")

    if workers <= 1 or len(jobs) <= 1:
        for i, (src, var) in enumerate(jobs):
            finished(i, run_one(src, var, duration), i + 1)
        return out  # type: ignore[return-value]
    # spawn: fresh interpreters (no forked threads); PYTHONPATH and the BLAS setting pass on
    ctx = multiprocessing.get_context('spawn')
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_one, src, var, duration): i
                   for i, (src, var) in enumerate(jobs)}
        for n, f in enumerate(as_completed(futures), start=1):
            finished(futures[f], f.result(), n)
    return out  # type: ignore[return-value]


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    try:
        if args.jobs < 1:
            raise ConfigError('--jobs', args.jobs, 'at least 1')
        files = suite_files(args.files)
        scenarios = select({f: load_scenario(f) for f in files}, args.scenario)
        for s in scenarios.values():  # the loader's plausibility check, on those run
            for found in plausibility(s):
                log(f'dia10-eval: warning: scenario {s.name!r}: {found.message}')
        variants = [v for v in VARIANT_NAMES if v in (args.variant or VARIANT_NAMES)]
        for v in variants:  # refuse a variant the controller cannot run before any run
            for s in scenarios.values():
                apply_variant(s, v, args.duration)
    except ConfigError as exc:
        print(f'dia10-eval: {exc}', file=sys.stderr)
        return 2
    jobs = [(str(f), v) for f in scenarios for v in variants]
    jobs += [(str(f), NOMINAL) for f in scenarios]
    log(f'dia10-eval: {len(scenarios)} scenarios x {len(variants)} variants = '
        f'{len(jobs) - len(scenarios)} runs (and each task without people), '
        f'{args.jobs} at a time')
    out = args.output
    (out / 'runs').mkdir(parents=True, exist_ok=True)

    def write_run(i: int, result: dict[str, Any]) -> None:  # each run as soon as it is done
        src, var = jobs[i]
        (out / 'runs' / f'{Path(src).stem}__{var}.json').write_text(
            json.dumps(result['summary'], indent=2, allow_nan=False) + '\n',
            encoding='utf-8')

    wall0 = time.perf_counter()
    try:
        results = run_all(jobs, args.jobs, args.duration, log, write_run)
    except (RuntimeError, OSError) as exc:
        print(f'dia10-eval: a run failed: {exc}', file=sys.stderr)
        return 1
    nominal = {Path(src).stem: r['summary'] for (src, var), r in zip(jobs, results, strict=True)
               if var == NOMINAL}
    rows = [r['row'] for r in results if r['row'] is not None]
    for row, r in zip(rows, [r for r in results if r['row'] is not None], strict=True):
        row['productivity'] = productivity(r['summary'], nominal[row['scenario']])['ratio']
    # once per scenario (its people and fixed parts are the same under every variant)
    bounds = {Path(f).stem: fixed_part_bound(s) for f, s in scenarios.items()}
    for row in rows:
        row['fixed_bound'] = bounds[row['scenario']]
    claims = check_claims(rows)
    report: dict[str, Any] = {
        'date': datetime.datetime.now(datetime.UTC).isoformat(timespec='seconds'),
        'wall_s': time.perf_counter() - wall0,
        'variants': {v: {'avoidance': variant_overrides(v, tuning=TUNING)[0],
                         'controller': variant_overrides(v, tuning=TUNING)[1]}
                     for v in variants},
        'scenarios': {Path(f).stem: {'file': str(f), 'name': s.name,
                                     'duration_s': s.duration,
                                     'approach_speed_m_s': approach_speed(s)}
                      for f, s in scenarios.items()},
        'rows': rows, 'claims': claims}
    if not args.no_plots:
        from . import _eval_plots

        report['plots'] = [str(p) for p in (
            _eval_plots.plot_summary(rows, variants, out / 'eval_summary.png'),
            _eval_plots.plot_clearance(
                {(Path(src).stem, var): r['series'] for (src, var), r
                 in zip(jobs, results, strict=True) if var != NOMINAL}, variants,
                out / 'eval_clearance.png'))]
    (out / 'eval.json').write_text(json.dumps(report, indent=2, allow_nan=False) + '\n',
                                   encoding='utf-8')
    print(format_table(rows))
    print(format_claims(claims))
    print(json.dumps(report, allow_nan=False))
    failed = any(c['result'] == 'FAIL' for c in claims.values())
    return 1 if (args.strict and failed) else 0


if __name__ == '__main__':
    raise SystemExit(main())
