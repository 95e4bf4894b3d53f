"""A ROS_DOMAIN_ID of one's own for tests, benchmarks, the demo and `dia10-scenario --ros`.

Each user takes an id from a range and holds a lock file for it while it runs
(``$TMPDIR/dia10_avoidance_domains/<id>.lock``), so concurrent runs on one machine never share
a domain. Tests and benchmarks use 1..100, the demo 101..200.
"""

from __future__ import annotations

import fcntl
import itertools
import os
from pathlib import Path
import tempfile
from typing import IO

LOCK_DIR = Path(tempfile.gettempdir()) / 'dia10_avoidance_domains'


_CLAIMS = itertools.count()


def claim_domain(first: int = 1, last: int = 100) -> tuple[int, IO[str]]:
    """The first free id in [first, last] (starting at a pid-dependent offset) and its lock.

    Keep the returned handle open while the domain is in use; closing it frees the id.
    """
    LOCK_DIR.mkdir(exist_ok=True)
    span = last - first + 1
    # A new id for each claim of this process too: a participant that has just been shut
    # down may still deliver a sample or two, and the next user of its id (the next test)
    # must not receive them.
    start = (os.getpid() + 7 * next(_CLAIMS)) % span
    for k in range(span):
        domain = first + (start + k) % span
        handle = open(LOCK_DIR / f'{domain}.lock', 'w')  # noqa: SIM115 held while in use
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return domain, handle
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {first}..{last}')
