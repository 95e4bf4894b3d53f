"""A cache of fitted capsules (:mod:`.shape_fit`), keyed by the mesh's content.

The key is the SHA-256 of the vertices and triangles (float64 / int64 bytes, after the
URDF's scale) and of the fit options, so an edited mesh or another option is fitted
again and a moved or renamed file is not. Entries are small JSON files in
``$DIA10_SHAPE_CACHE`` or ``~/.cache/dia10_avoidance/shapes``; a cache that cannot be
read or written is skipped (the fit runs again), never an error.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

from dia10_avoidance.core.model.shape_fit import Capsule, FitOptions, fit_capsules

VERSION = 'capsules-1'


def cache_dir() -> Path:
    configured = os.environ.get('DIA10_SHAPE_CACHE', '')
    if configured:
        return Path(configured)
    return Path.home() / '.cache' / 'dia10_avoidance' / 'shapes'


def mesh_key(vertices: np.ndarray, faces: np.ndarray | None, options: FitOptions) -> str:
    digest = hashlib.sha256(VERSION.encode())
    digest.update(options.key().encode())
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    if faces is not None:
        digest.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def cached_fit(vertices: np.ndarray, faces: np.ndarray | None,
               options: FitOptions) -> list[Capsule]:
    """:func:`~.shape_fit.fit_capsules`, read from the cache when this mesh was fitted."""
    path = cache_dir() / f'{mesh_key(vertices, faces, options)}.json'
    try:
        rows = json.loads(path.read_text(encoding='utf-8'))
        return [Capsule(np.array(r['a'], dtype=float), np.array(r['b'], dtype=float),
                        float(r['radius'])) for r in rows]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    capsules = fit_capsules(vertices, faces, options)
    rows = [{'a': c.a.tolist(), 'b': c.b.tolist(), 'radius': c.radius} for c in capsules]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f'.{os.getpid()}.tmp')
        tmp.write_text(json.dumps(rows), encoding='utf-8')
        tmp.replace(path)
    except OSError:
        pass
    return capsules
