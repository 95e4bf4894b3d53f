"""One BLAS thread for the perception processes (import this module before numpy).

The perception pipeline's matrix products are small (a few thousand points x 4 x 2k body
elements). OpenBLAS splits even those over every core; on a machine whose cores are busy
(the 500 Hz controller, the other nodes) its worker threads then wait for a core and a
0.1 ms product takes 5-10 ms. One thread is faster on an idle machine too.

Importing this module sets OPENBLAS_NUM_THREADS / OMP_NUM_THREADS (unless already set),
which OpenBLAS reads when numpy first loads it. If numpy is already loaded,
:func:`limit` asks the loaded OpenBLAS directly (best effort, through its C API).
"""

from __future__ import annotations

import ctypes
import os
import sys

for _name in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS'):
    os.environ.setdefault(_name, '1')

_SETTERS = ('scipy_openblas_set_num_threads64_', 'scipy_openblas_set_num_threads',
            'openblas_set_num_threads64_', 'openblas_set_num_threads')


def limit(threads: int = 1) -> str:
    """Limit every loaded OpenBLAS (numpy's, scipy's) to ``threads``; says what was done."""
    if 'numpy' not in sys.modules:
        return f'OPENBLAS_NUM_THREADS={os.environ.get("OPENBLAS_NUM_THREADS")} (before numpy)'
    try:
        with open('/proc/self/maps', encoding='utf-8') as f:
            paths = sorted({line.split()[-1] for line in f if 'openblas' in line.lower()
                            and line.split()[-1].startswith('/')})
    except OSError:
        paths = []
    done = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for setter in _SETTERS:
            fn = getattr(lib, setter, None)
            if fn is not None:
                fn(ctypes.c_int(threads))
                done.append(f'{setter}({threads})')
                break
    return ', '.join(done) if done else 'unchanged (no OpenBLAS found)'
