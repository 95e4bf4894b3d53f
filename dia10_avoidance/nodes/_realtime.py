"""A periodic thread on absolute monotonic deadlines, with loop statistics.

The loop sleeps until ``start + k * period`` (never ``period`` after the previous wake-up),
so jitter does not accumulate; a cycle that starts more than one period late is counted as
an overrun and the schedule skips ahead instead of bursting. Optional SCHED_FIFO: when the
system refuses it, :attr:`PeriodicThread.realtime_error` says why and the loop runs on.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import os
import threading
import time

import numpy as np


class LoopStats:
    """Period and compute-time samples of the last ``window`` cycles (milliseconds)."""

    def __init__(self, window: int = 5000) -> None:
        self.periods: deque[float] = deque(maxlen=window)
        self.compute: deque[float] = deque(maxlen=window)
        self.lateness: deque[float] = deque(maxlen=window)
        self.cycles = 0
        self.overruns = 0
        self._lock = threading.Lock()

    def add(self, period_ms: float | None, compute_ms: float, late_ms: float,
            overrun: bool) -> None:
        with self._lock:
            self.cycles += 1
            self.overruns += int(overrun)
            if period_ms is not None:
                self.periods.append(period_ms)
            self.compute.append(compute_ms)
            self.lateness.append(late_ms)

    def samples(self) -> tuple[list[float], list[float], list[float]]:
        """Copies of the period, compute and lateness samples (ms), taken under the lock."""
        with self._lock:
            return list(self.periods), list(self.compute), list(self.lateness)

    def summary(self) -> dict[str, float]:
        with self._lock:
            periods = np.array(self.periods) if self.periods else np.zeros(1)
            compute = np.array(self.compute) if self.compute else np.zeros(1)
            cycles, overruns = self.cycles, self.overruns
        return {
            'cycles': float(cycles),
            'overruns': float(overruns),
            'period_p50_ms': float(np.percentile(periods, 50)),
            'period_p99_ms': float(np.percentile(periods, 99)),
            'period_max_ms': float(periods.max()),
            'compute_p50_ms': float(np.percentile(compute, 50)),
            'compute_p99_ms': float(np.percentile(compute, 99)),
            'compute_max_ms': float(compute.max()),
        }


class PeriodicThread:
    """Calls ``cycle(now_monotonic_s)`` every ``period`` seconds on absolute deadlines.

    An exception in a cycle is counted and handed to ``on_error``; the loop goes on (the
    cycle itself decides what is safe). Stop the loop before the node's context shuts down,
    e.g. ``node.context.on_shutdown(loop.stop)``.
    """

    def __init__(self, period: float, cycle: Callable[[float], None], name: str = 'loop',
                 realtime_priority: int = 0, spin: float = 0.0001,
                 on_error: Callable[[BaseException], None] | None = None) -> None:
        self.period = float(period)
        self.spin = float(spin)
        self.on_error = on_error
        self.errors = 0
        self.cycle = cycle
        self.stats = LoopStats()
        self.realtime_priority = realtime_priority
        self.realtime_error: str | None = None
        self.realtime_active = False
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout)

    @property
    def running(self) -> bool:
        return self._thread.is_alive()

    def _enter_realtime(self) -> None:
        if self.realtime_priority <= 0:
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.realtime_priority))
            self.realtime_active = True
        except (OSError, AttributeError) as exc:
            self.realtime_error = f'SCHED_FIFO priority {self.realtime_priority} refused: {exc}'

    def _run(self) -> None:
        self._enter_realtime()
        period = self.period
        start = time.monotonic()
        k = 0
        previous = None
        while not self._stop.is_set():
            deadline = start + k * period
            now = time.monotonic()
            if deadline > now:
                # Sleep most of the way, then spin for the last ``spin`` seconds.
                if deadline - now > self.spin:
                    time.sleep(deadline - now - self.spin)
                while time.monotonic() < deadline:
                    pass
            wake = time.monotonic()
            late = wake - deadline
            overrun = late > period
            t0 = time.perf_counter()
            try:
                self.cycle(wake)
            except Exception as exc:  # the loop must outlive one bad cycle
                if self._stop.is_set():
                    return  # shutting down: the middleware may already be gone
                self.errors += 1
                if self.on_error is not None:
                    self.on_error(exc)
            compute = time.perf_counter() - t0
            self.stats.add(None if previous is None else (wake - previous) * 1e3,
                           compute * 1e3, late * 1e3, overrun)
            previous = wake
            k += 1
            if overrun:  # skip the missed deadlines rather than running them back to back
                k = int((time.monotonic() - start) / period) + 1
