"""A node of the live chain killed with SIGKILL and started again hears every topic again.

The live UDP chain of config/sim_cell_udp.yaml runs under ``dia10-bringup --restarts``, six
processes (mock_nx100, hsc_bridge, sim_camera, depth_ingest, cloud_filter, controller). One
node at a time is killed with SIGKILL, and bringup starts it again while the others keep
running, ``DIA10_RESTARTS`` times in a row per node (default 2; 20 for the full check,
docs/transport.md). After each restart:

- the new process's own ``<node>: inputs`` diagnostic (nodes/_liveness.py) reports every
  streaming input with a matched publisher and messages received since it started;
- every other node's streaming inputs receive more than they had at the kill (the others
  hear the new publisher, and the chain carries data end to end again).
Freshness (how fast the data comes on a loaded machine) is not judged here. A restart that
comes up deaf (Fast DDS matched it but delivers nothing; docs/transport.md) exits on its
own after ``inputs.exit_when_deaf`` and bringup starts it once more (and, the second time
in a row, the node that publishes what it is deaf to): the check follows every node to its
newest process, and such extra restarts are counted and printed apart.

Each start removes the data segments that killed processes left in /dev/shm; once bringup
has stopped, no file of a killed process is left (a file is a dead process's when no
process holds its lock, nodes/_fastdds.py).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import time

from diagnostic_msgs.msg import DiagnosticArray
import pytest
from ros_harness import ROOT, NodeProcess, wait_until

from dia10_avoidance.nodes._fastdds import SHM_DIR, stale_shm_files

PROFILE = ROOT / 'config' / 'sim_cell_udp.yaml'
NODES = ('mock_nx100', 'hsc_bridge', 'sim_camera', 'depth_ingest', 'cloud_filter', 'controller')
RESTARTS = int(os.environ.get('DIA10_RESTARTS', '2'))
LISTENING = tuple(n for n in NODES if n != 'mock_nx100')  # mock_nx100 has no ROS input
EVENT_INPUTS = ('/goal', '/controller/goal')
TIMEOUT = 60.0  # s per restart: a node's start-up on a loaded 2-core machine
DEAF_MARGIN = max(2, RESTARTS * len(NODES) // 10)  # restarts left for deaf exits
# Retried once: a reader can be wedged by a writer killed inside the middleware
# (docs/transport.md, 'A killed writer can wedge a reader'), which this test then reports
# as a timeout.
pytestmark = [pytest.mark.ros, pytest.mark.slow, pytest.mark.flaky(reruns=1),
              pytest.mark.timeout(180 + RESTARTS * len(NODES) * TIMEOUT)]


class Inputs:
    """The newest ``<node>: inputs`` diagnostic of each node (nodes/_liveness.py)."""

    def __init__(self) -> None:
        self.latest: dict[str, dict[str, str]] = {}

    def add(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.endswith(': inputs'):
                self.latest[status.name.removesuffix(': inputs')] = {
                    kv.key: kv.value for kv in status.values}

    def pid(self, node: str) -> int | None:
        value = self.latest.get(node, {}).get('pid')
        return None if value is None else int(value)

    def received(self, node: str) -> dict[str, int]:
        """Messages received so far per streaming input of ``node`` (event inputs left out:
        nobody publishes a goal here)."""
        values = self.latest.get(node, {})
        return {k.removesuffix(' received'): int(v) for k, v in values.items()
                if k.endswith(' received') and not k.startswith(EVENT_INPUTS)}

    def publishers(self, node: str) -> dict[str, int]:
        values = self.latest.get(node, {})
        return {k.removesuffix(' publishers'): int(v) for k, v in values.items()
                if k.endswith(' publishers') and not k.startswith(EVENT_INPUTS)}


def _shm_locks_of(pid: int) -> set[Path]:
    """The Fast DDS lock files in /dev/shm that process ``pid`` holds open."""
    held = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            target = Path(os.readlink(fd))
        except OSError:
            continue
        if target.parent == SHM_DIR and target.name.startswith('fastrtps_') and \
                target.name.endswith(('_el', '_sl')):
            held.add(target)
    return held


def _hearing(inputs: Inputs, before: dict[str, dict[str, int]],
             pids: dict[str, int] | None = None, log: Path | None = None) -> bool:
    """Every node's every streaming input has a matched publisher and has received more
    than it had at ``before`` (the restarted node's counts start again from zero), in the
    reports of the processes ``pids`` (updated from bringup's ``log`` when a node was
    started once more)."""
    for node in LISTENING:
        if pids and inputs.pid(node) != pids[node]:
            if log is not None and inputs.pid(node) == _pid(log, node):
                # started again after a deaf exit, or as the writer of a deaf reader: a new
                # process counts from zero
                pids[node] = inputs.pid(node)
                before[node] = {}
            return False
        now = inputs.received(node)
        if not now or any(p < 1 for p in inputs.publishers(node).values()):
            return False
        for topic, count in now.items():
            if count <= before.get(node, {}).get(topic, 0) + 1:
                return False
    return True


def _pid(log: Path, node: str, after: int = 0) -> int | None:
    """The pid bringup last reported for ``node`` in its log (a start after ``after``)."""
    found = re.findall(rf'started {node}(?: again)? \(pid (\d+)\)', log.read_text())
    pids = [int(p) for p in found]
    return pids[-1] if pids and pids[-1] != after else None


def test_each_node_killed_and_restarted_hears_every_topic_again(ros, tmp_path: Path):
    inputs = Inputs()
    ros.node.create_subscription(DiagnosticArray, '/diagnostics', inputs.add, 50)
    log = tmp_path / 'bringup.log'
    total = RESTARTS * len(NODES) + DEAF_MARGIN
    bringup = NodeProcess('dia10_avoidance.tools.bringup',
                          [str(PROFILE), '--restarts', str(total)], ros.env, log)
    try:
        left_by_dead = _run(inputs, bringup, log)
    finally:
        bringup.stop(signal.SIGINT, timeout=30.0)
    assert bringup.proc.returncode == 0, bringup.output()[-3000:]
    summary = json.loads(bringup.output().strip().splitlines()[-1])
    deaf, writers = summary['deaf_exits'], summary['writer_restarts']
    print('restarts that came up deaf and were started once more:', deaf,
          '; writers restarted with a reader deaf to them:', writers)
    assert {n: summary['restarts'].get(n, 0) - deaf.get(n, 0) - writers.get(n, 0)
            for n in NODES} == dict.fromkeys(NODES, RESTARTS), summary
    # Stopped, bringup leaves no shared-memory file of a killed process behind.
    stale = set(stale_shm_files())
    left = sorted(str(p) for _, p in left_by_dead if p in stale)
    assert left == [], left  # (often nothing is left to remove: Fast DDS reused the ports)


def _run(inputs: Inputs, bringup: NodeProcess, log: Path) -> set[tuple[str, Path]]:
    """Kill and restart every node; returns the lock files the killed processes held."""
    def wait_hearing(before: dict[str, dict[str, int]], timeout: float, what: str,
                     pids: dict[str, int] | None = None) -> None:
        try:
            wait_until(lambda: _hearing(inputs, before, pids, log), timeout, what)
        except TimeoutError as exc:
            report = {n: (inputs.publishers(n), inputs.received(n)) for n in LISTENING}
            raise AssertionError(f'{exc}; (publishers, received) before {before}, now '
                                 f'{report}; bringup:\n{bringup.output()[-4000:]}') from exc

    wait_hearing({}, 120.0, 'the live chain up before any fault')
    pids = {node: _pid(log, node) for node in NODES}
    assert all(pids.values()), pids
    left_by_dead: set[tuple[str, Path]] = set()
    outcomes = []
    for node in NODES:
        for attempt in range(RESTARTS):
            left_by_dead |= {(node, p) for p in _shm_locks_of(pids[node])}
            before = {n: ({} if n == node else inputs.received(n)) for n in LISTENING}
            since = time.monotonic()
            os.kill(pids[node], signal.SIGKILL)
            wait_until(lambda n=node: _pid(log, n, pids[n]) is not None, TIMEOUT,
                       f'bringup starting {node} again')
            pids[node] = _pid(log, node, pids[node])
            wait_hearing(before, TIMEOUT, f'{node} restart {attempt + 1}: every node '
                         'hearing its inputs', pids)
            outcomes.append((node, time.monotonic() - since))
    assert bringup.alive(), bringup.output()[-3000:]
    # Each start removed the data segments of the processes killed before it.
    stale = set(stale_shm_files(ports=False))
    assert sorted((n, str(p)) for n, p in left_by_dead if p in stale) == []
    print('restart times (s):', {n: [round(t, 1) for m, t in outcomes if m == n]
                                 for n in NODES})
    return left_by_dead
