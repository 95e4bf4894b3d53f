"""Running a live set of nodes from a tool: a private ROS domain, and bringup with its output
in a log file (shared by dia10-demo and dia10-bench pipeline)."""

from __future__ import annotations

import os
from pathlib import Path
import sys
import threading
from typing import Any

from ..nodes._fastdds import large_data_env
from . import _ros_domain


def private_domain(first: int = 101, last: int = 200) -> tuple[int, Any]:
    """Claim a ROS_DOMAIN_ID (tools/_ros_domain.py; the range differs from the tests' 1..100)
    and set it, with LOCALHOST discovery, for this process and the nodes it starts.
    Returns (domain, lock): close the lock when the run is over."""
    domain, lock = _ros_domain.claim_domain(first, last)
    os.environ['ROS_DOMAIN_ID'] = str(domain)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_STATIC_PEERS', None)
    large_data_env(os.environ)  # this process's participant: the tools' localhost profile
    return domain, lock


class Tee:
    """A stream that writes to several."""

    def __init__(self, *streams) -> None:
        self.streams = streams

    def write(self, text: str) -> int:
        for s in self.streams:
            s.write(text)
        return len(text)

    def flush(self) -> None:
        for s in self.streams:
            s.flush()


def run_logged(bringup, log_path: Path, worker: threading.Thread, echo: bool = False) -> int:
    """Start ``worker`` and run ``bringup`` (until it is stopped) with this process's stdout
    (the nodes' prefixed output) in ``log_path``, and on the real stdout too with ``echo``;
    returns bringup's exit code."""
    real = sys.stdout
    with open(log_path, 'w', encoding='utf-8') as log:
        sys.stdout = Tee(log, real) if echo else log
        try:
            worker.start()
            return bringup.run()
        finally:
            sys.stdout = real
