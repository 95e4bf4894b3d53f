"""dia10-bringup: start the nodes a profile names, as a launch file would, and stop them cleanly.

  dia10-bringup PROFILE           start every node of the profile's ``bringup`` section
  dia10-bringup PROFILE --list    show the commands it would run, and exit
  dia10-bringup --list            the profiles in config/ and the nodes each one starts

PROFILE is a profile name (``dia10`` for config/dia10.yaml), a path or a package:// URI. The
profile is validated first (every section, as the nodes will); a node named in ``bringup``
that is not installed stops bringup before anything starts. Each node runs as its own
process, ``python -m dia10_avoidance.nodes.<node> --ros-args --params-file PROFILE`` plus
the section's namespace and remapping rules, and every line it prints is shown prefixed
with ``[node]``.

Bringup stops every node on Ctrl-C (SIGINT) or SIGTERM, as soon as one node exits on its
own, and on an error of its own: SIGINT, then SIGTERM and SIGKILL after ``shutdown_timeout``
each. With ``bringup.restarts`` (or ``--restarts N``) above 0, a node that dies is logged
(who, the exit code or the signal, its last lines) and started again while the others keep
running, up to N restarts in all; the death after that stops every node. A restarted node
that comes up deaf (an input matched but never delivered, ``inputs.exit_when_deaf``) exits
with code 3 and is started again, which counts as a restart; when it comes up deaf to the
same topic twice in a row, the nodes that publish it are restarted with it (each counts).
Once its nodes
have stopped, bringup removes the Fast DDS shared-memory files that killed processes left
in /dev/shm (docs/transport.md). The exit code is 0 when every node ended with 0, 1 when
one failed (the report names it), 2 for a bad profile or a node that is not installed. The
last stdout line is a JSON summary.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import dataclasses
import importlib.util
import json
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
from typing import Any

from dia10_avoidance.core.config.bringup import BringupConfig, NodeLaunch
from dia10_avoidance.core.config.profile import load_profile
from dia10_avoidance.core.config.ranges import check_sections
from dia10_avoidance.core.config.resources import resolve, share_dir
from dia10_avoidance.core.config.schema import ConfigError

from ..nodes._fastdds import large_data_env, remove_stale_shm
from ..nodes._liveness import DEAF_REPORT, EXIT_DEAF, RESTARTED
from ._processes import ProcessGroup

PACKAGE = 'dia10_avoidance'
EXIT_FAILED = 1
EXIT_CONFIG = 2
_COLOURS = ('36', '33', '35', '32', '34', '31')


def profile_path(name: str) -> Path:
    """A profile name (``dia10``), file path or package:// URI -> the profile file."""
    candidates = [name]
    if not name.endswith(('.yaml', '.yml')) and '/' not in name:
        candidates.insert(0, f'package://{PACKAGE}/config/{name}.yaml')
    errors = []
    for candidate in candidates:
        try:
            return resolve(candidate).resolve()
        except FileNotFoundError as exc:
            errors.append(str(exc))
    raise ConfigError('PROFILE', name, 'a profile name of config/, a path or a '
                      'package:// URI (' + '; '.join(errors) + ')')


def installed_nodes() -> list[str]:
    """Node executables of this package (modules of nodes/ with a main())."""
    folder = Path(__file__).resolve().parents[1] / 'nodes'
    return sorted(p.stem for p in folder.glob('*.py')
                  if not p.name.startswith('_') and 'def main(' in p.read_text('utf-8'))


def check_installed(launches: Sequence[NodeLaunch]) -> None:
    """ConfigError naming every node of ``launches`` that this package does not provide."""
    missing = [n.executable for n in launches
               if importlib.util.find_spec(f'{PACKAGE}.nodes.{n.executable}') is None]
    if missing:
        raise ConfigError('bringup.nodes', [n.executable for n in launches],
                          f'nodes of this package; not installed: {", ".join(missing)} '
                          f'(installed: {", ".join(installed_nodes())})')


def bringup_section(path: Path) -> BringupConfig:
    """The validated bringup section of a profile (the whole profile is validated too)."""
    profile = load_profile(path)
    cf, di = profile.sections.get('cloud_filter'), profile.sections.get('depth_ingest')
    if cf is not None and di is not None and cf.occlusion_depth > 0.0 and \
            tuple(cf.viewpoints) != tuple(di.camera_position):
        # the one depth_ingest of this profile is the camera the shadows are cast from
        raise ConfigError('cloud_filter.viewpoints', list(cf.viewpoints),
                          f'depth_ingest.camera_position {list(di.camera_position)}: the '
                          'occlusion shadows are cast from the Kinect of this profile')
    check_sections(dict(profile.sections))  # the filter passes what the controller needs
    section = profile.sections.get('bringup')
    if section is None:
        raise ConfigError('bringup', '<missing>', f'a bringup section in {path} naming the '
                          'nodes to start (bringup: ros__parameters: nodes: [...])')
    return section


def command(launch: NodeLaunch, path: Path) -> list[str]:
    return [sys.executable, '-m', f'{PACKAGE}.nodes.{launch.executable}', '--ros-args',
            '--params-file', str(path), *launch.ros_args]


class Child:
    """One node process whose output is copied to ours, each line prefixed with its name."""

    def __init__(self, launch: NodeLaunch, argv: list[str], width: int, colour: str | None,
                 lock: threading.Lock, group: ProcessGroup, restarted: bool = False,
                 report: Path | None = None) -> None:
        self.name = launch.name
        self.report = report if restarted else None  # where it names what it was deaf to
        env = dict(os.environ)
        if restarted:  # a restarted node that comes up deaf exits to be started again
            env[RESTARTED] = '1'  # (nodes/_liveness.py)
            if self.report is not None:
                self.report.unlink(missing_ok=True)
                env[DEAF_REPORT] = str(self.report)
        env.setdefault('PYTHONUNBUFFERED', '1')
        env.setdefault('RCUTILS_LOGGING_BUFFERED_STREAM', '0')
        large_data_env(env, launch.executable)  # its Fast DDS profile (nodes/_fastdds.py)
        self.proc = group.start(self.name, argv, env, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        tag = f'[{self.name}]'.ljust(width + 2)
        self.prefix = f'\033[{colour}m{tag}\033[0m ' if colour else f'{tag} '
        self._lock = lock
        self.launch, self.argv = launch, argv
        self.tail: list[str] = []  # its last lines, for the report of a death
        self._reader = threading.Thread(target=self._copy, name=f'log-{self.name}',
                                        daemon=True)
        self._reader.start()

    def _copy(self) -> None:
        assert self.proc.stdout is not None
        for raw in iter(self.proc.stdout.readline, b''):
            line = raw.decode('utf-8', errors='replace').rstrip('\n')
            self.tail = [*self.tail[-4:], line]
            with self._lock:
                sys.stdout.write(self.prefix + line + '\n')
                sys.stdout.flush()
        self.proc.stdout.close()

    def poll(self) -> int | None:
        return self.proc.poll()

    def finish_output(self) -> None:
        self._reader.join(timeout=2.0)


class Bringup:
    """Starts the nodes, watches them, and stops them all (the launch-file part)."""

    def __init__(self, path: Path, config: BringupConfig, colour: bool = False) -> None:
        self.path = path
        self.config = config
        self.colour = colour
        self.children: list[Child] = []
        self.lock = threading.Lock()
        self.group = ProcessGroup(config.shutdown_timeout, self.say)
        self.stop_reason = ''
        self.restarts: dict[str, int] = {}  # node name -> times started again
        self.deaf: dict[str, int] = {}  # node name -> exits of a restart that came up deaf
        self.dead: list[Child] = []  # processes that died and were replaced
        self.interrupted: set[str] = set()  # nodes still running when the stop began
        self.writer_restarts: dict[str, int] = {}  # node name -> restarts for a deaf reader
        self._deaf_streak: dict[str, tuple[str, int]] = {}  # reader -> (topic, deaf exits)
        self._reports = Path(tempfile.mkdtemp(prefix='dia10_bringup_'))
        self._wake = threading.Event()

    def say(self, text: str) -> None:
        with self.lock:
            print(f'[bringup] {text}', flush=True)

    def _on_signal(self, signum: int, _frame: Any) -> None:
        if not self.stop_reason:
            self.stop_reason = signal.Signals(signum).name
        self._wake.set()

    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in (signal.SIGINT,
                                                                   signal.SIGTERM)}
        try:
            launches = self.config.launches()
            width = max(len(n.name) for n in launches)
            for k, launch in enumerate(launches):
                if self.stop_reason:
                    break
                argv = command(launch, self.path)
                colour = _COLOURS[k % len(_COLOURS)] if self.colour else None
                child = Child(launch, argv, width, colour, self.lock, self.group)
                self.children.append(child)
                self.say(f'started {launch.name} (pid {child.proc.pid}): {" ".join(argv[1:])}')
            self._watch()
        finally:
            self._stop_all()
            for s, handler in previous.items():
                signal.signal(s, handler)
        return self._report()

    def _watch(self) -> None:
        while not self.stop_reason:
            for k, child in enumerate(self.children):
                code = child.poll()
                if code is not None:
                    self._died(k, child, code)
                    break
            else:
                self._wake.wait(0.05)

    def _died(self, k: int, child: Child, code: int) -> None:
        """Log who died and why; start it again while restarts are left, else stop."""
        why = (f'killed by {signal.Signals(-code).name}' if code < 0 else f'exit code {code}')
        writers: list[int] = []
        if code == EXIT_DEAF:
            why += ': it came up deaf to an input after its restart'
            self.deaf[child.name] = self.deaf.get(child.name, 0) + 1
            writers = self._deaf_writers(child)
        else:
            self._deaf_streak.pop(child.name, None)
        child.finish_output()
        last = ' | '.join(child.tail[-3:]) or '(no output)'
        used = sum(self.restarts.values())
        if used >= self.config.restarts or self.stop_reason:
            self.stop_reason = f'{child.name} exited with code {code}'
            if self.config.restarts:
                self.say(f'{child.name} died ({why}); no restart left '
                         f'({used} of {self.config.restarts} used). Its last lines: {last}')
            return
        self.restarts[child.name] = self.restarts.get(child.name, 0) + 1
        self.say(f'{child.name} died ({why}); restarting it ({used + 1} of '
                 f'{self.config.restarts}), the other nodes keep running. Its last lines: '
                 f'{last}')
        # What it is deaf to lives on the writer's side: end the writers first, so that the
        # new reader meets only new writers, then start them all again.
        ended = []
        for w in writers:
            used = sum(self.restarts.values())
            writer = self.children[w]
            if used >= self.config.restarts:
                self.say(f'not restarting {writer.name}, which {child.name} is deaf to: no '
                         f'restart left ({used} of {self.config.restarts} used)')
                break
            self.restarts[writer.name] = self.restarts.get(writer.name, 0) + 1
            self.writer_restarts[writer.name] = self.writer_restarts.get(writer.name, 0) + 1
            self.say(f'restarting {writer.name} too ({used + 1} of {self.config.restarts}): '
                     f'{child.name} came up deaf to its {self._deaf_streak[child.name][0]} '
                     'twice in a row')
            self.group.end(writer.proc)
            writer.finish_output()
            ended.append((w, writer))
        self._start_again(k, child)
        for w, writer in ended:
            self._start_again(w, writer)
        if writers:
            self._deaf_streak.pop(child.name, None)

    def _start_again(self, k: int, child: Child) -> None:
        width = max(len(c.name) for c in self.children)
        colour = _COLOURS[k % len(_COLOURS)] if self.colour else None
        self.children[k] = Child(child.launch, child.argv, width, colour, self.lock,
                                 self.group, restarted=True,
                                 report=self._reports / f'{child.name}.deaf.json')
        self.dead.append(child)
        self.say(f'started {child.name} again (pid {self.children[k].proc.pid})')

    def _deaf_writers(self, child: Child) -> list[int]:
        """The children to restart with a reader that came up deaf: the nodes publishing
        what it was deaf to, once it has come up deaf to the same topic twice in a row (a
        new reader did not cure it)."""
        try:
            report = json.loads(child.report.read_text()) if child.report else {}
        except (OSError, ValueError):
            report = {}
        topic = str(report.get('topic', ''))
        before, times = self._deaf_streak.get(child.name, ('', 0))
        times = times + 1 if topic and topic == before else 1
        self._deaf_streak[child.name] = (topic, times)
        if times < 2:
            return []
        names = {str(w).rsplit('/', 1)[-1] for w in report.get('writers', ())}
        found = [k for k, c in enumerate(self.children)
                 if c.name in names and c.name != child.name]
        if not found:  # a process deaf to everything hears no node names either
            self.say(f'{child.name} came up deaf to {topic} twice in a row, and its writers '
                     f'are not known by name ({", ".join(sorted(names)) or "none named"}): '
                     'only the reader is restarted')
        return found

    def _stop_all(self) -> None:
        # the nodes this stop interrupts: their exit is its doing, not their failure
        self.interrupted = {c.name for c in self.children if c.poll() is None}
        self.group.stop(self.stop_reason or 'shutdown')
        shutil.rmtree(self._reports, ignore_errors=True)
        for child in self.children:
            child.finish_output()
        if self.dead or any(c.proc.returncode and c.proc.returncode < 0
                            for c in self.children):
            removed = remove_stale_shm(ports=True)  # what killed nodes left in /dev/shm
            if removed:
                self.say(f'removed {len(removed)} shared-memory file(s) left by killed '
                         'processes')

    def _report(self) -> int:
        results = {c.name: c.proc.returncode for c in self.children}
        # A node the stop interrupted that ends on the SIGINT itself (as one still importing,
        # before its SIGINT handling is in place, does) was stopped, not failed; its exit
        # code is reported all the same. One that needed SIGTERM or SIGKILL, or exited with
        # a code of its own, failed.
        failed = {n: c for n, c in results.items()
                  if c != 0 and not (n in self.interrupted and c == -signal.SIGINT)}
        for name, code in results.items():
            self.say(f'{name}: exit code {code}'
                     + (f' (signal {signal.Signals(-code).name})' if code and code < 0 else ''))
        if failed:
            self.say('FAILED: ' + ', '.join(f'{n} ({c})' for n, c in failed.items()))
        print(json.dumps({'profile': str(self.path), 'stopped_by': self.stop_reason,
                          'exit_codes': results, 'failed': sorted(failed),
                          'restarts': self.restarts, 'deaf_exits': self.deaf,
                          'writer_restarts': self.writer_restarts,
                          'ok': not failed}, sort_keys=True),
              flush=True)
        return EXIT_FAILED if failed else 0


def list_profiles() -> int:
    folder = share_dir() / 'config'
    rows = []
    for path in sorted(folder.glob('*.yaml')):
        try:
            nodes = ', '.join(name if name == exe else f'{name}={exe}'
                              for name, exe in bringup_section(path).entries())
        except ConfigError as exc:
            nodes = f'(not startable: {exc})'
        rows.append((path.stem, nodes))
    width = max([len(r[0]) for r in rows] or [0])
    print(f'profiles in {folder}:')
    for name, nodes in rows:
        print(f'  {name:<{width}}  {nodes}')
    print(f'installed nodes: {", ".join(installed_nodes())}')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='dia10-bringup', description=__doc__.split('\n\n')[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog='\n\n'.join(__doc__.split('\n\n')[1:]))
    parser.add_argument('profile', nargs='?', help='profile name, path or package:// URI')
    parser.add_argument('--list', action='store_true',
                        help='list profiles (or, with PROFILE, the commands) and exit')
    parser.add_argument('--colour', choices=('auto', 'always', 'never'), default='auto',
                        help='colour the [node] prefixes (auto: when stdout is a terminal)')
    parser.add_argument('--restarts', type=int, default=None, metavar='N',
                        help='start a node that dies again, up to N times in all, while the '
                        'others keep running (default: bringup.restarts of the profile, 0)')
    args = parser.parse_args(argv)
    if args.profile is None:
        if args.list:
            return list_profiles()
        parser.error('a PROFILE is needed (see --list)')
    try:
        path = profile_path(args.profile)
        config = bringup_section(path)
        if args.restarts is not None:
            if not 0 <= args.restarts <= 1000:
                raise ConfigError('--restarts', args.restarts, 'in [0, 1000]')
            config = dataclasses.replace(config, restarts=args.restarts)
        launches = config.launches()
        check_installed(launches)
    except ConfigError as exc:
        print(f'[bringup] error: {exc}', file=sys.stderr, flush=True)
        return EXIT_CONFIG
    if args.list:
        print(f'profile {path} starts:')
        for launch in launches:
            print(f'  {launch.name}: {" ".join(command(launch, path))}')
        return 0
    colour = args.colour == 'always' or (args.colour == 'auto' and sys.stdout.isatty())
    return Bringup(path, config, colour).run()


if __name__ == '__main__':
    sys.exit(main())
