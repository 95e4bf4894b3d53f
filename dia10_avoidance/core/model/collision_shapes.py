"""The URDF's collision geometry as link shapes (segments with a radius), any geometry type.

- cylinders and capsules: their axis segment and radius (a cylinder is enclosed by the
  capsule on its axis); spheres: a point with the radius; these are kept exactly, unpadded;
- meshes and boxes: the capsules of :mod:`.shape_fit` (cached by content,
  :mod:`.shape_cache`), padded by ``FitOptions.padding``;
- a per-link override file replaces all the shapes of the links it names by hand-made
  capsules. It is YAML, in each link's own frame (m)::

      panda_hand:
        - {a: [0.0, -0.08, 0.05], b: [0.0, 0.08, 0.05], radius: 0.05}
      panda_link0:
        - {a: [0, 0, 0], b: [0, 0, 0.2], radius: 0.1}
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from dia10_avoidance.core.model.kinematics import LinkShape
from dia10_avoidance.core.model.shape_cache import cached_fit
from dia10_avoidance.core.model.shape_fit import FitOptions


@dataclass(frozen=True)
class ShapeSource:
    """Where a link shape came from (the starter profile tool reports by it)."""

    shape: int  # index into the shapes
    kind: str  # 'Cylinder', 'Capsule', 'Sphere', 'Box', 'BVHModelOBBRSS', 'override', ...
    geometry: str  # the geometry object's name


def mesh_arrays(geometry) -> tuple[np.ndarray, np.ndarray | None]:
    """Vertices (k x 3, m, after the URDF's scale) and triangles of a Box or a mesh."""
    from dia10_avoidance.core.model.shape_fit import box_mesh

    kind = type(geometry).__name__
    if kind == 'Box':
        return box_mesh(np.asarray(geometry.halfSide, dtype=float))
    vertices = np.asarray(geometry.vertices(), dtype=float).reshape(-1, 3)
    count = int(getattr(geometry, 'num_tris', 0))
    if count == 0:
        return vertices, None
    faces = np.array([[geometry.tri_indices(i)[k] for k in range(3)] for i in range(count)],
                     dtype=np.int64)
    return vertices, faces


def read_overrides(path: str | Path) -> dict[str, list[tuple[np.ndarray, np.ndarray, float]]]:
    """The override file: {link: [(a, b, radius), ...]} (ValueError naming what is wrong)."""
    doc = yaml.safe_load(Path(path).read_text(encoding='utf-8')) or {}
    if not isinstance(doc, Mapping):
        raise ValueError(f'{path}: a mapping of link names to lists of capsules')
    out = {}
    for link, rows in doc.items():
        if not isinstance(rows, list) or not rows:
            raise ValueError(f'{path}: {link}: a non-empty list of {{a, b, radius}}')
        caps = []
        for row in rows:
            try:
                a = np.array(row['a'], dtype=float).reshape(3)
                b = np.array(row.get('b', row['a']), dtype=float).reshape(3)
                radius = float(row['radius'])
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise ValueError(f'{path}: {link}: each entry needs a: [x, y, z], '
                                 f'optional b, radius > 0 ({exc!r})') from None
            if not radius > 0.0:
                raise ValueError(f'{path}: {link}: radius must be > 0, got {radius}')
            caps.append((a, b, radius))
        out[str(link)] = caps
    return out


def link_shapes(model: pin.Model, collision: pin.GeometryModel,
                options: FitOptions | None = None,
                overrides: Mapping[str, Sequence[tuple]] | None = None
                ) -> tuple[list[LinkShape], list[ShapeSource]]:
    """Link shapes of every collision geometry object (module docstring) and their sources."""
    options = options or FitOptions()
    overrides = dict(overrides or {})
    frame_names = {model.frames[i].name for i in range(model.nframes)}
    unknown = sorted(set(overrides) - frame_names)
    if unknown:
        raise ValueError(f'shape overrides name links not in the URDF: {unknown}')
    shapes: list[LinkShape] = []
    sources: list[ShapeSource] = []
    for g in collision.geometryObjects:
        link = model.frames[g.parentFrame].name
        if link in overrides:
            continue
        kind = type(g.geometry).__name__
        segments = _segments(g, kind, options)
        for i, (a, b, radius) in enumerate(segments):
            sources.append(ShapeSource(len(shapes), kind, g.name))
            name = g.name if len(segments) == 1 else f'{g.name}_{i}'
            shape_kind = kind if kind in ('Cylinder', 'Sphere') else 'Capsule'
            shapes.append(LinkShape(name, link, int(g.parentJoint), a, b, radius, shape_kind))
    for link, caps in overrides.items():
        frame = model.frames[model.getFrameId(link)]
        for i, (a, b, radius) in enumerate(caps):
            sources.append(ShapeSource(len(shapes), 'override', f'{link}_override_{i}'))
            shapes.append(LinkShape(f'{link}_override_{i}', link, int(frame.parentJoint),
                                    frame.placement.act(a), frame.placement.act(b),
                                    float(radius)))
    return shapes, sources


def _segments(g, kind: str, options: FitOptions):
    """(a, b, radius) in the frame of the geometry's parent joint."""
    geom = g.geometry
    if kind in ('Cylinder', 'Capsule', 'Sphere'):
        half = 0.0 if kind == 'Sphere' else float(geom.halfLength)
        return [(g.placement.act(np.array([0.0, 0.0, -half])),
                 g.placement.act(np.array([0.0, 0.0, half])), float(geom.radius))]
    if kind == 'Box' or hasattr(geom, 'vertices'):
        vertices, faces = mesh_arrays(geom)
        return [(g.placement.act(c.a), g.placement.act(c.b), c.radius)
                for c in cached_fit(vertices, faces, options)]
    raise ValueError(f'collision shape {g.name!r} is a {kind}; supported: cylinders, '
                     'capsules, spheres, boxes and meshes (or an override of its link)')
