"""Node processes that a tool starts and ends on every exit path, an exception included.

A :class:`ProcessGroup` is a context manager: every process it starts runs in a session
(and so a process group) of its own, and leaving the ``with`` block, normally, by an
exception, by Ctrl-C or by SIGTERM (turned into SystemExit while the block runs in the main
thread), stops them all: SIGINT to each group, then SIGTERM and SIGKILL after
``shutdown_timeout`` each, and waits for them. dia10-bringup, the demo and the benchmarks
start their nodes through it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import threading
import time
from typing import IO, Any


@dataclass
class Started:
    name: str
    proc: subprocess.Popen
    log: IO[bytes] | None = None  # closed by the group


class ProcessGroup:
    """Processes started together and ended together (see the module docstring)."""

    def __init__(self, shutdown_timeout: float = 10.0,
                 say: Callable[[str], None] | None = None) -> None:
        self.shutdown_timeout = shutdown_timeout
        self.say = say or (lambda _text: None)
        self.started: list[Started] = []
        self._previous_sigterm: Any = None
        self._stopping = False

    # starting ----------------------------------------------------------------------------
    def start(self, name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
              log: Path | None = None, **popen: Any) -> subprocess.Popen:
        """Start ``argv`` in a session of its own; output to ``log`` when given (else as
        ``popen`` says: e.g. stdout=subprocess.PIPE)."""
        out = open(log, 'wb') if log is not None else None  # noqa: SIM115 closed in stop()
        if out is not None:
            popen.setdefault('stdout', out)
            popen.setdefault('stderr', subprocess.STDOUT)
        # A SIGTERM or Ctrl-C while Popen runs (the child may already exist, its exec done,
        # while Popen waits on its error pipe) would leave a process the group does not know
        # of: the signals are held for that moment and delivered once it is registered.
        held: list[int] = []
        saved = {}
        if threading.current_thread() is threading.main_thread():
            saved = {sig: signal.signal(sig, lambda signum, _f: held.append(signum))
                     for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            try:
                proc = subprocess.Popen(list(argv), env=None if env is None else dict(env),
                                        start_new_session=True, **popen)
            except BaseException:
                if out is not None:
                    out.close()
                raise
            self.started.append(Started(name, proc, out))
        finally:
            for sig, handler in saved.items():
                signal.signal(sig, signal.SIG_DFL if handler is None else handler)
            for sig in held:
                signal.raise_signal(sig)
        return proc

    def exited(self) -> tuple[str, int] | None:
        """(name, exit code) of the first process that has ended, else None."""
        for s in self.started:
            code = s.proc.poll()
            if code is not None:
                return s.name, code
        return None

    def check(self, where: str = '') -> None:
        """RuntimeError when a process has ended (it should be running)."""
        gone = self.exited()
        if gone is not None:
            raise RuntimeError(f'{gone[0]} exited with code {gone[1]}'
                               + (f'; see {where}' if where else ''))

    def pids(self) -> dict[str, int]:
        return {s.name: s.proc.pid for s in self.started}

    # stopping ----------------------------------------------------------------------------
    def _signal(self, s: Started, sig: int) -> None:
        if self._alive(s):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(s.proc.pid, sig)

    @staticmethod
    def _alive(s: Started) -> bool:
        """The process or anything left in its process group (a child that outlives the
        process started, e.g. still shutting down after it) is running."""
        if s.proc.poll() is None:
            return True
        try:
            os.killpg(s.proc.pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return True

    def end(self, proc: subprocess.Popen) -> int | None:
        """End one process of the group as :meth:`stop` ends them all (SIGINT, then
        SIGTERM, then SIGKILL); its exit code."""
        started = next(s for s in self.started if s.proc is proc)
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if not self._alive(started):
                break
            if sig != signal.SIGINT:
                self.say(f'{started.name} still running: sending {signal.Signals(sig).name}')
            self._signal(started, sig)
            deadline = time.monotonic() + self.shutdown_timeout
            while time.monotonic() < deadline and self._alive(started):
                time.sleep(0.02)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(timeout=5.0)
        return proc.returncode

    def stop(self, reason: str = '') -> dict[str, int | None]:
        """End every process: SIGINT, then SIGTERM, then SIGKILL; their exit codes."""
        running = [s for s in self.started if self._alive(s)]
        if running:
            self.say(f'stopping {", ".join(s.name for s in running)}'
                     + (f' ({reason})' if reason else ''))
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            running = [s for s in self.started if self._alive(s)]
            if not running:
                break
            if sig != signal.SIGINT:
                self.say(f'{", ".join(s.name for s in running)} still running: sending '
                         f'{signal.Signals(sig).name}')
            for s in running:
                self._signal(s, sig)
            deadline = time.monotonic() + self.shutdown_timeout
            while time.monotonic() < deadline and any(self._alive(s) for s in running):
                time.sleep(0.02)
        for s in self.started:
            with contextlib.suppress(subprocess.TimeoutExpired):
                s.proc.wait(timeout=5.0)
            if s.log is not None:
                s.log.close()
        return {s.name: s.proc.returncode for s in self.started}

    # the context ----------------------------------------------------------------------------
    def _on_sigterm(self, signum: int, _frame: Any) -> None:
        if self._stopping:  # already ending them all: a second SIGTERM must not cut that short
            self.say('SIGTERM while stopping: still stopping')
            return
        raise SystemExit(128 + signum)

    def __enter__(self) -> ProcessGroup:
        if threading.current_thread() is threading.main_thread():
            self._previous_sigterm = signal.signal(signal.SIGTERM, self._on_sigterm)
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self._stopping = True
        try:
            self.stop('an exception' if exc_type not in (None, SystemExit) else '')
        finally:
            self._stopping = False
            if self._previous_sigterm is not None:
                signal.signal(signal.SIGTERM, self._previous_sigterm)
                self._previous_sigterm = None
