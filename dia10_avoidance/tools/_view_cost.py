"""What the 3-D view costs the control loop: dia10-bench controller's loop run, without and
with dia10-view connected, side by side.

  python -m dia10_avoidance.tools._view_cost [--duration 20] [--pairs 2] [--output FILE]

Each pair runs the loop of ``dia10-bench controller`` (the controller node in this process,
mock_robot and the 30 Hz cloud feeder in their own processes, a private ROS_DOMAIN_ID)
twice, alternately: once alone, once with ``dia10-view`` (live, the same profile) subscribed
to its topics and headless Chromium showing the page (so the view draws and sends every
frame). The figures are the loop's period error (p50, p99, max, ms) and its late cycles;
the last stdout line is the JSON of all runs. Numbers from a machine that other work
shares are noisy: compare the pairs, not single runs.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import socket
import subprocess
import sys
import tempfile
import time

from dia10_avoidance.core.config.resources import resolve

from ..nodes._fastdds import large_data_env
from ._bench_controller import DEFAULT_PROFILE, loop_run


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


class _ConnectedView:
    """dia10-view on the bench's topics with a headless browser on its page."""

    def __init__(self, profile: str, env: dict[str, str], log: Path) -> None:
        from ._view_browser import Browser

        port = _free_port()
        self._log = open(log, 'w')  # noqa: SIM115 closed in close()
        self.proc = subprocess.Popen(
            [sys.executable, '-m', 'dia10_avoidance.tools.view', '--profile', profile,
             '--port', str(port)], env=env, stdout=self._log, stderr=subprocess.STDOUT,
            start_new_session=True)
        self.log = log
        self.browser = None
        try:
            deadline = time.monotonic() + 300.0
            while 'dia10-view: http' not in log.read_text():
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f'dia10-view did not start: {log.read_text()[-2000:]}')
                time.sleep(0.2)
            self.browser = Browser(1280, 800)
            self.browser.open(f'http://127.0.0.1:{port}')
            self.browser.wait_for_text('waiting for data', timeout=120.0)  # the page is up
        except BaseException:
            if self.browser is not None:
                self.browser.close()
            self.proc.kill()
            self.proc.wait(timeout=5)
            self._log.close()
            raise

    def close(self) -> dict:
        """Stop browser and view; the view's summary (frames drawn, ticks skipped)."""
        shown = self.browser.text()
        self.browser.close()
        self.proc.send_signal(2)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)
        self._log.close()
        lines = [ln for ln in self.log.read_text().splitlines() if ln.startswith('{')]
        summary = json.loads(lines[-1]) if lines else {}
        summary['page_showed_rates'] = 'rates: joint_states' in shown
        return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog='python -m dia10_avoidance.tools._view_cost',
                                description=__doc__.split('\n\n')[0])
    p.add_argument('--profile', default=DEFAULT_PROFILE, help='params-file profile')
    p.add_argument('--duration', type=float, default=20.0, help='seconds per loop run')
    p.add_argument('--pairs', type=int, default=2, help='without/with pairs (alternating)')
    p.add_argument('--loop-points', type=int, default=5000, help='points fed at 30 Hz')
    p.add_argument('--realtime-priority', type=int, default=50,
                   help='SCHED_FIFO priority of the control thread, as dia10-bench (0: off)')
    p.add_argument('--output', type=Path, help='also write the JSON here')
    args = p.parse_args(argv)
    import rclpy

    profile = str(resolve(args.profile))
    os.environ['ROS_DOMAIN_ID'] = str(150 + os.getpid() % 50)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    large_data_env(os.environ)  # this process's participant: the tools' localhost profile
    env = dict(os.environ)
    rclpy.init(args=['view_cost', '--ros-args', '--params-file', profile, '-p',
                     f'controller:realtime_priority:={args.realtime_priority}'])
    runs = []
    try:
        for k in range(args.pairs):
            for connected in (False, True):
                log = Path(tempfile.gettempdir()) / f'dia10-view-cost-{os.getpid()}-{k}.log'
                view = _ConnectedView(profile, env, log) if connected else None
                seen = None
                try:
                    print(f'pair {k + 1}: {"with" if connected else "without"} the view',
                          flush=True)
                    got = loop_run(profile, args.duration, args.loop_points, env)
                finally:
                    if view is not None:
                        seen = view.close()
                runs.append({'pair': k + 1, 'view': connected, 'view_summary': seen,
                             'period_error_ms': got['period_error_ms'],
                             'late_cycles': got['late_cycles'], 'cycles': got['cycles'],
                             'loop_compute_ms': got['loop_compute_ms']})
    finally:
        rclpy.try_shutdown()
    out = {'runs': runs, 'duration_s': args.duration, 'loop_points': args.loop_points,
           'realtime_priority': args.realtime_priority, 'cpus': os.cpu_count(),
           'load_average': os.getloadavg()}
    text = json.dumps(out)
    if args.output:
        args.output.write_text(json.dumps(out, indent=2) + '\n', encoding='utf-8')
    print(text)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
