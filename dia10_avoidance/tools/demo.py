"""dia10-demo: the live simulated cell of Experiment 1 with a person walking up to the arm.

  dia10-demo                         about 20 s of scenario time, summary + plots in out/demo
  dia10-demo --duration 5 --out /tmp/d --no-plots

Starts the nodes of a profile (default config/sim_cell.yaml: sim_camera, depth_ingest,
cloud_filter, controller, mock_robot) with dia10-bringup's process handling, on a private
ROS_DOMAIN_ID with LOCALHOST discovery, with the scenario's people (default
scenarios/demo_exp1.yaml) rendered by sim_camera. An in-process rclpy node records over DDS
what the summary needs: joint_states, the joint velocity commands, the controller's
~/status and /diagnostics, the obstacle points and sim_camera's ~/scenario_start. The run
lasts ``--duration`` seconds of scenario time (from sim_camera's first frame); then every
node is stopped (SIGINT) and the summary is computed from the true geometry: the robot's
collision capsules at the recorded joint states against the people's capsules of the
scenario at the same scenario time (sim/people.min_clearance).

Summary: minimum clearance robot-person (and when, which link), the tool's distance to the
person, tool position and orientation errors against p0, R0 (max, RMS, final), the largest
tool displacement while the person is near, the share of time in each controller status,
the controller's 500 Hz loop timing from its last diagnostics (period p50/p99/max, period
error, late cycles, compute time), frames in and out of the perception nodes, every node's
rate, the age of the obstacle data, each node process's CPU share and real-time scheduling,
and at the end how much of the run the loop kept its rate and its inputs were fresh,
against the targets of a quiet 2-core machine, saying plainly when the machine was too slow
(docs/realtime.md). Plots
(matplotlib, Agg) in --out: tool_path.png, errors.png, joint_commands.png, clearance.png;
summary.json and nodes.log (every node's output) beside them. The last stdout line is the
JSON summary. Exit code 0 when every node ran to the end and the run covered the duration,
1 otherwise, 2 for a bad profile or scenario.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Any

import yaml

from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.status import ControllerStatus
from dia10_avoidance.core.model.loading import load_robot

from ._demo_plots import plot
from ._demo_record import NS, DdsRecorder, Recording
from ._demo_summary import format_summary, rotation_angle, summarise
from ._live_report import DEFAULT_PLAN, CpuMonitor, bringup_pids, parse_plan, verdict
from ._live_run import private_domain, run_logged
from .bringup import Bringup, bringup_section, check_installed, profile_path

__all__ = ['NS', 'DdsRecorder', 'Recording', 'format_summary', 'main', 'plot',
           'rotation_angle', 'summarise', 'write_profile']

DIAGNOSTICS_WAIT = 3.0  # s, longest wait after the run for the controller's loop diagnostics
DEFAULT_SCENARIO = 'package://dia10_avoidance/scenarios/demo_exp1.yaml'


# set-up ----------------------------------------------------------------------------------

def write_profile(base: Path, scenario: str, seed: int | None, out: Path,
                  overrides: Sequence[str] = ()) -> Path:
    """A copy of the profile ``base`` with sim_camera's scenario (and seed) set, and every
    ``node.dotted.name=value`` of ``overrides`` (value in YAML) applied."""
    doc = yaml.safe_load(base.read_text(encoding='utf-8'))
    params = doc.setdefault('sim_camera', {}).setdefault('ros__parameters', {})
    params['scenario_file'] = str(resolve(scenario).resolve())
    if seed is not None:
        params['seed'] = int(seed)
    for item in overrides:
        key, sep, text = item.partition('=')
        node, dot, name = key.partition('.')
        if not sep or not dot or not name:
            raise ConfigError('--set', item, 'node.parameter=value')
        target = doc.setdefault(node, {}).setdefault('ros__parameters', {})
        *parents, leaf = name.split('.')
        for part in parents:
            target = target.setdefault(part, {})
        target[leaf] = yaml.safe_load(text)
    path = out / 'profile.yaml'
    path.write_text(f'# written by dia10-demo from {base}\n' + yaml.safe_dump(doc),
                    encoding='utf-8')
    return path


# the run ---------------------------------------------------------------------------------

def _watch(rec: Recording, bringup: Bringup, args: argparse.Namespace, say, result: dict) -> None:
    """Wait for the scenario to start and run its duration, then stop bringup (SIGINT)."""
    deadline = time.monotonic() + args.startup_timeout
    while rec.start_ns is None:
        if bringup.stop_reason:
            return
        if time.monotonic() > deadline:
            result['error'] = f'sim_camera sent no frame within {args.startup_timeout:g} s'
            say(result['error'])
            os.kill(os.getpid(), signal.SIGINT)
            return
        time.sleep(0.05)
    result['cpu_monitor'].mark()
    say(f'scenario started; running {args.duration:g} s')
    next_report = 0.0
    while True:
        if bringup.stop_reason:
            return
        elapsed = rec.scenario_time(time.time_ns())
        if elapsed >= args.duration:
            result['completed'] = True
            break
        if elapsed >= next_report:
            with rec.lock:
                n = len(rec.joints)
                code = rec.status[-1][1] if rec.status else None
            state = ControllerStatus(code).name if code is not None else 'no status yet'
            say(f't = {elapsed:5.1f} s  controller {state}, {n} joint samples')
            next_report += 5.0
        time.sleep(0.05)
    # The loop figures come from the controller's diagnostics: wait (bounded) for one that
    # covers the whole run (on a loaded machine the last one may not have arrived yet).
    rec.wait_diagnostics(time.time_ns(), DIAGNOSTICS_WAIT, lambda: bool(bringup.stop_reason))
    result['cpu'] = result['cpu_monitor'].stop()  # the last sample while the nodes run
    recorder = result.get('bag_recorder')
    if recorder is not None:  # close the bag while the nodes still publish
        recorder.send_signal(signal.SIGINT)
        try:
            recorder.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            recorder.kill()
        say(f'bag recorder exited with code {recorder.returncode}')
    os.kill(os.getpid(), signal.SIGINT)


BAG_TOPICS = ('/camera/depth/image_raw', '/camera/depth/camera_info', '/joint_states',
              '/sim_camera/scenario_start')


def _start_bag_recorder(path: str, out: Path) -> subprocess.Popen:
    """dia10-bag record of :data:`BAG_TOPICS` (zstd-compressed mcap) as a child process."""
    log = open(out / 'bag_record.log', 'w', encoding='utf-8')  # noqa: SIM115 child's log
    return subprocess.Popen(
        [sys.executable, '-m', 'dia10_avoidance.tools.bag', 'record', *BAG_TOPICS, '-o', path,
         '--compression', 'zstd', '--discovery-timeout', '60'],
        stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
        env=dict(os.environ), start_new_session=True)


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='dia10-demo', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='\n\n'.join(__doc__.split('\n\n')[1:]))
    parser.add_argument('--profile', default='sim_cell',
                        help='profile to start (name of config/, path or URI; sim_cell)')
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help='scenario file of the people (default scenarios/demo_exp1.yaml)')
    parser.add_argument('--duration', type=float, default=20.0,
                        help='seconds of scenario time to run (default 20)')
    parser.add_argument('--seed', type=int, default=None, help="sim_camera's noise seed")
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE',
                        help='override a parameter of the profile (repeatable), e.g. '
                        'sim_camera.rate_hz=15')
    parser.add_argument('--out', default='out/demo', help='folder for plots and summary')
    parser.add_argument('--startup-timeout', type=float, default=90.0,
                        help='longest wait for the first camera frame (s)')
    parser.add_argument('--no-plots', action='store_true', help='skip the PNG plots')
    parser.add_argument('--record-bag', metavar='DIR',
                        help='also record the depth, camera_info, joint_states and '
                        'scenario_start topics with dia10-bag record (zstd mcap) into DIR '
                        '(how bags/exp1_sim was made; docs/bags.md)')
    parser.add_argument('--sched', action='append', default=[], metavar='NODE=PRIO[@CPUS]',
                        help='run every thread of a node process (tool: this one) under '
                        'SCHED_FIFO PRIO (0: unchanged) and, with @CPUS, on those CPUs, as '
                        'chrt -a / taskset -a would; threads a node made real-time itself '
                        'keep their priority. Over the default plan ' + ' '.join(DEFAULT_PLAN)
                        + '; none: no plan (repeatable; docs/realtime.md)')
    parser.add_argument('--verbose', action='store_true',
                        help="show the nodes' output here too (always in nodes.log)")
    return parser


def _prepare(args: argparse.Namespace, out: Path) -> tuple[Path, Any, Any, Any]:
    """(profile path, bringup config, loaded profile, crowd); ConfigError or
    FileNotFoundError for a bad profile or scenario."""
    base = profile_path(args.profile)
    path = write_profile(base, args.scenario, args.seed, out, args.set)
    config = bringup_section(path)
    check_installed(config.launches())
    profile = load_profile(path)
    from ..nodes.sim_camera import load_crowd

    if profile.sections.get('controller') is None:
        raise ConfigError('controller', None, 'a profile with a controller section')
    return path, config, profile, load_crowd(profile['sim_camera'].scenario_file)


def _run(args, path: Path, config, rec_args, out: Path, say) -> tuple[DdsRecorder, dict, int]:
    """Start the nodes and the recorder, run the scenario's duration, stop everything."""
    recorder = DdsRecorder(*rec_args)
    bringup = Bringup(path, config)
    nodes = bringup_pids(bringup)
    monitor = CpuMonitor(lambda: {**nodes(), 'tool': os.getpid()},
                         plan=parse_plan(args.sched, DEFAULT_PLAN))
    result: dict[str, Any] = {'completed': False, 'cpu_monitor': monitor.start()}
    watcher = threading.Thread(target=_watch, args=(recorder.rec, bringup, args, say, result),
                               daemon=True)
    if args.record_bag:
        result['bag_recorder'] = _start_bag_recorder(args.record_bag, out)
    started = time.monotonic()
    code = run_logged(bringup, out / 'nodes.log', watcher, echo=args.verbose)
    watcher.join(timeout=2.0)
    recorder.close()
    result.setdefault('cpu', result['cpu_monitor'].stop())
    say(f'nodes stopped after {time.monotonic() - started:.1f} s ({bringup.stop_reason}); '
        f'their output is in {out / "nodes.log"}')
    return recorder, result, code


def _finish(summary: dict[str, Any], result: dict, args) -> None:
    """The bag's exit code, completion, and the real-time verdict into ``summary``."""
    if args.record_bag:
        rc = result['bag_recorder'].poll()
        summary['bag'] = {'path': args.record_bag, 'exit_code': rc}
        if rc is None:  # the run ended before the watcher stopped it
            result['bag_recorder'].send_signal(signal.SIGINT)
            summary['bag']['exit_code'] = result['bag_recorder'].wait(timeout=30.0)
    summary['completed'] = bool(result.get('completed'))
    if 'error' in result:
        summary['error'] = result['error']
    summary['cpu'] = result['cpu']
    if summary.get('samples'):
        lines, ok = verdict(summary['controller_loop'], summary['controller_status_share'],
                            summary.get('camera_share'), result['cpu'].get('machine_busy'))
        summary['verdict'], summary['realtime_ok'] = lines, ok


def main(argv: Sequence[str] | None = None) -> int:
    parser = _parser()
    args = parser.parse_args(argv)
    if args.duration <= 0:
        parser.error('--duration must be > 0')
    try:
        parse_plan(args.sched)
    except ValueError as exc:
        parser.error(f'--sched {exc}')
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    real_stdout = sys.stdout

    def say(text: str) -> None:
        print(f'[dia10-demo] {text}', file=real_stdout, flush=True)

    try:
        path, config, profile, crowd = _prepare(args, out)
    except (ConfigError, FileNotFoundError) as exc:
        print(f'[dia10-demo] error: {exc}', file=sys.stderr, flush=True)
        return 2
    robot_cfg, ctrl_cfg = profile.robot, profile['controller']
    model = load_robot(robot_cfg)
    domain, lock = private_domain()
    say(f'profile {Path(args.profile).name} with {len(crowd.people)} person(s) from '
        f'{Path(profile["sim_camera"].scenario_file).name}; ROS_DOMAIN_ID {domain} '
        f'(localhost); nodes: {", ".join(n for n, _ in config.entries())}')
    try:
        recorder, result, code = _run(args, path, config, (domain, robot_cfg.joints,
                                                             ctrl_cfg.topics.command), out, say)
    finally:
        lock.close()
    summary, series = summarise(recorder.rec, model, robot_cfg.joints, crowd,
                                ctrl_cfg.goal_position, ctrl_cfg.goal_orientation,
                                args.duration, ctrl_cfg.ee_rho, profile['sim_camera'].rate_hz)
    summary['nodes_ok'] = code == 0
    _finish(summary, result, args)
    if not args.no_plots:
        summary['plots'] = [str(out / n) for n in plot(series, out, ctrl_cfg.goal_position)]
    (out / 'summary.json').write_text(json.dumps(summary, indent=2, sort_keys=True) + '\n',
                                      encoding='utf-8')
    print(format_summary(summary), flush=True)
    if summary.get('plots'):
        print(f'  plots: {", ".join(summary["plots"])}', flush=True)
    print(json.dumps(summary, sort_keys=True), flush=True)
    ok = summary['nodes_ok'] and summary['completed'] and summary['samples']
    if args.record_bag:
        ok = ok and summary['bag']['exit_code'] == 0
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
