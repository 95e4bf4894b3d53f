"""The obstacle part of one control cycle, fused: nearest points, eq. (16-17), eq. (18-21).

:func:`obstacle_fields` gives, as :class:`ObstacleFields`, the link fields
(:class:`~.link_repulsion.LinkRepulsion`, eq. 16-17 with the distance gradients of Steps 1-6)
and the end-effector field (:class:`~.ee_repulsion.EndEffectorRepulsion`, eq. 18-21) of the
control spheres and the tool point at one configuration, from the obstacle set's index.
Two paths compute the same thing:

- the reference, :func:`obstacle_fields_reference`: :meth:`~.obstacles.ObstacleSet.nearest`,
  then :func:`~.link_repulsion.link_repulsion` and :func:`~.ee_repulsion.ee_repulsion`;
- the product, :func:`obstacle_fields`: the same maths in one compiled function (split in
  the nearest-point search, the link fields and the end-effector field), the search by each
  obstacle's k-d tree (kdtree.py) where the reference asks the cKDTree; the pairs whose
  bound, the obstacle's bounding sphere, is out of reach are not searched in either. About
  80 small numpy calls and a cKDTree query (25 us before it searches anything) become one
  compiled call: at 500 Hz the call overhead was most of the obstacle part's cost, and more
  when the cache is cold just after a new cloud. The tests check that both paths agree to
  1e-12 on random inputs (test/core/control/test_ctrl_kernels.py). Eq. (19) is
  speed_profile.py's and grad eta = J_c^T n point_gradients.py's, for both.

The kernel is compiled once (``cache=True`` keeps the machine code in __pycache__ for the
next process) and :func:`warm_up` runs it at controller construction, so no compilation
ever happens inside the control loop. Without numba the reference path runs.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from dia10_avoidance.core.control.compiled import AVAILABLE as KERNEL_AVAILABLE
from dia10_avoidance.core.control.compiled import compiled as _compiled
from dia10_avoidance.core.control.ee_repulsion import EeField, EndEffectorRepulsion, ee_repulsion
from dia10_avoidance.core.control.kdtree import nearest_in
from dia10_avoidance.core.control.link_repulsion import LinkField, LinkRepulsion, link_repulsion
from dia10_avoidance.core.control.obstacles import LABEL_SPACING, ObstacleSet
from dia10_avoidance.core.control.point_gradients import gradient_into
from dia10_avoidance.core.control.speed_profile import profile_speed
from dia10_avoidance.core.model.control_points import ControlFrame, ControlPoints


@dataclass(frozen=True)
class ObstacleFields:
    """The obstacle stage's result: the fields of one cycle (None for a field that is off)."""

    links: LinkRepulsion | None = None
    ee: EndEffectorRepulsion | None = None
    # per query row (the sphere centres, then the tool point): the distance to the nearest
    # obstacle point the fields see within their reach (m, inf: none) and that point (NaN)
    nearest_distance: np.ndarray | None = None
    nearest_point: np.ndarray | None = None

    @property
    def avoiding(self) -> bool:
        """A field acts (the AVOIDING flag)."""
        return bool((self.links is not None and self.links.active)
                    or (self.ee is not None and self.ee.active))


NO_FIELDS = ObstacleFields()


def _query(frame: ControlFrame, query: np.ndarray | None) -> np.ndarray:
    return (np.vstack([frame.centres, frame.tool_position[None]]) if query is None
            else query)


def obstacle_fields(points: ControlPoints, frame: ControlFrame, obstacles: ObstacleSet,
                    reach: float, link: LinkField | None, ee: EeField | None,
                    query: np.ndarray | None = None) -> ObstacleFields:
    """The link and end-effector fields of one cycle, in one compiled call.

    ``reach`` (m, below 1e5): the range of the nearest-point query; ``link``: eq. (16-17)'s
    parameters or None (off); ``ee``: eq. (18-21)'s or None. ``obstacles`` holds at least
    one obstacle. ``query``: the sphere centres with the tool point below them ((m + 1) x
    3, m), from ``frame`` when not given.
    """
    if not KERNEL_AVAILABLE:
        return obstacle_fields_reference(points, frame, obstacles, reach, link, ee, query)
    query = _query(frame, query)
    if not reach < 0.1 * LABEL_SPACING:
        raise ValueError(f'max_distance {reach} m is not below {0.1 * LABEL_SPACING:g} m')
    index = obstacles.index
    link_on, ee_on = link is not None, ee is not None
    link_p = link if link_on else LinkField(1.0, 1.0, 0.0)
    ee_p = ee if ee_on else EeField(1.0, 1.0, 1.0)
    (sigma, clearance, active, spheres, near, eta, f_r, f_t, tool_clearance, tool_points,
     row_d, row_p) = _fields(query, (index.centres, index.radii, index.padded), index.kd, reach,
                            (points.radii, points.link_groups_filled),
                            (frame.world_jacobian, frame.support_mask), link_on,
                            tuple(link_p), ee_on, tuple(ee_p))
    return ObstacleFields(
        LinkRepulsion(sigma, clearance, active, spheres, near, eta, link_p) if link_on
        else None,
        EndEffectorRepulsion(f_r, f_t, tool_clearance, tool_points) if ee_on else None,
        row_d, row_p)


def obstacle_fields_reference(points: ControlPoints, frame: ControlFrame,
                              obstacles: ObstacleSet, reach: float, link: LinkField | None,
                              ee: EeField | None,
                              query: np.ndarray | None = None) -> ObstacleFields:
    """:func:`obstacle_fields` by the numpy functions (its reference)."""
    dist, near = obstacles.nearest(_query(frame, query), reach)
    links = None if link is None else link_repulsion(points, frame, dist[:-1], near[:-1],
                                                     *link)
    ee_out = None if ee is None else ee_repulsion(frame.tool_position, dist[-1], near[-1],
                                                  *ee)
    rows = np.arange(dist.shape[0])
    j = np.argmin(dist, axis=1)
    return ObstacleFields(links, ee_out, dist[rows, j].copy(), near[rows, j].copy())


def warm_up(points: ControlPoints, frame: ControlFrame, reach: float,
            link: LinkField | None, ee: EeField | None) -> None:
    """Compile (or load from the cache) the kernel for the argument types of the loop: one
    call with obstacles at the tool point and one with obstacles out of reach."""
    if not KERNEL_AVAILABLE:
        return
    tool = frame.tool_position
    for offset in (0.5 * min(reach, 0.1), 10.0 * reach + 10.0):
        cloud = tool + np.array([[offset, 0.0, 0.0], [offset, offset, 0.0]])
        obstacles = ObstacleSet.build(cloud, 0.0, 0.5 * max(offset, 1e-3), 4)
        obstacle_fields(points, frame, obstacles, reach, link, ee)


@_compiled
def _nearest(query, index, kd, reach):  # pragma: no cover - compiled
    """Distances (m+1 x K) and point rows of each obstacle's nearest point within ``reach``
    (the NaN row where none), searched where the obstacle's bounding sphere is in reach."""
    centres, obstacle_radii, padded = index
    roots, depth = kd[2], kd[6]
    rows = query.shape[0]
    k = centres.shape[0]
    dist = np.full((rows, k), np.inf)
    near_idx = np.full((rows, k), padded.shape[0] - 1)
    stack = np.empty(2 * depth + 4, dtype=np.int64)
    for i in range(rows):
        x, y, z = query[i, 0], query[i, 1], query[i, 2]
        for j in range(k):
            dx = x - centres[j, 0]
            dy = y - centres[j, 1]
            dz = z - centres[j, 2]
            bound = reach + obstacle_radii[j]
            if dx * dx + dy * dy + dz * dz <= bound * bound:
                d, p = nearest_in(kd, roots[j], x, y, z, reach, stack)
                if p >= 0:
                    dist[i, j] = d
                    near_idx[i, j] = p
    return dist, near_idx


@_compiled
def _link_fields(query, dist, near_idx, padded, body, frame, link):  # pragma: no cover
    """Eq. (16-17): per link and obstacle the link's sphere with the smallest eta' acts."""
    radii, groups = body
    world, mask = frame
    gain, eta_lim, min_distance = link
    k = dist.shape[1]
    n_links, width = groups.shape
    sigma = np.zeros(world.shape[1])
    clearance = np.full(n_links, np.inf)
    best = np.empty((n_links, k), dtype=np.int64)
    link_eta = np.empty((n_links, k))
    count = 0
    for li in range(n_links):
        for kj in range(k):
            s0 = groups[li, 0]
            e0 = dist[s0, kj] - radii[s0]
            for c in range(1, width):
                s = groups[li, c]
                e = dist[s, kj] - radii[s]
                if e < e0:
                    e0 = e
                    s0 = s
            best[li, kj] = s0
            link_eta[li, kj] = e0
            if e0 < clearance[li]:
                clearance[li] = e0
            if e0 <= eta_lim:
                count += 1
    active = np.empty((count, 2), dtype=np.int64)
    spheres = np.empty(count, dtype=np.int64)
    near = np.empty((count, 3))
    eta = np.empty(count)
    grad = np.empty(world.shape[1])
    normal = np.empty(3)
    a = 0
    for li in range(n_links):
        for kj in range(k):
            e = link_eta[li, kj]
            if not e <= eta_lim:
                continue
            s = best[li, kj]
            active[a, 0] = li
            active[a, 1] = kj
            spheres[a] = s
            eta[a] = e
            p = padded[near_idx[s, kj]]
            near[a] = p
            dx = query[s, 0] - p[0]
            dy = query[s, 1] - p[1]
            dz = query[s, 2] - p[2]
            norm = math.sqrt(dx * dx + dy * dy + dz * dz)
            ok = norm > 1e-9
            scale = norm if ok else 1.0
            normal[0], normal[1], normal[2] = dx / scale, dy / scale, dz / scale
            ef = max(e, min_distance)
            slope = -gain / (ef * ef) * (1.0 / ef - 1.0 / eta_lim) if ef <= eta_lim else 0.0
            slope = slope * (1.0 if ok else 0.0)
            gradient_into(world, mask[s], query[s], normal, grad)  # grad eta = J_c^T n
            for j in range(sigma.shape[0]):
                sigma[j] += slope * grad[j]
            a += 1
    return sigma, clearance, active, spheres, near, eta


@_compiled
def _ee_field(tool, dist, near_idx, padded, ee):  # pragma: no cover - compiled
    """Eq. (18-21) at the tool point from the obstacles' nearest points, in K order."""
    v_max, rho, b = ee
    k = dist.shape[0]
    f_r = np.zeros(3)
    f_t = np.zeros(3)
    hits = 0
    tool_clearance = np.inf
    for kj in range(k):
        if dist[kj] <= rho:
            hits += 1
    tool_points = np.empty((hits, 3))
    d_min = np.inf
    h = 0
    for kj in range(k):
        dk = dist[kj]
        if dk < tool_clearance:
            tool_clearance = dk
        if not dk <= rho:
            continue
        p = padded[near_idx[kj]]
        tool_points[h] = p
        h += 1
        if dk < d_min:
            d_min = dk
        if not dk > 1e-9:
            continue
        mag = profile_speed(dk, v_max, rho, b)  # eq. (19)
        for r in range(3):
            f_t[r] += mag * ((tool[r] - p[r]) / dk)
    if hits:
        tool_clearance = d_min
        norm = math.sqrt(f_t[0] * f_t[0] + f_t[1] * f_t[1] + f_t[2] * f_t[2])
        if norm >= 1e-12:  # eq. (19) at the nearest obstacle
            scale = profile_speed(d_min, v_max, rho, b) / norm
            for r in range(3):
                f_r[r] = scale * f_t[r]
    return f_r, f_t, tool_clearance, tool_points


@_compiled
def _fields(query, index, kd, reach, body, frame, link_on, link, ee_on,
            ee):  # pragma: no cover - compiled
    """Eq. (16-17) and (18-21) for the sphere centres and the tool point (the last row of
    ``query``), as ObstacleSet.nearest, link_repulsion and ee_repulsion compute them.
    ``index``: the obstacles' (centres, bounding radii, points padded with a NaN row);
    ``kd``: their trees (kdtree.build); ``body``: (sphere radii, spheres per link);
    ``frame``: (WORLD joint columns, support mask); ``link``, ``ee``: the fields'
    parameters, used when ``link_on``, ``ee_on``."""
    m = query.shape[0] - 1  # spheres
    padded = index[2]
    dist, near_idx = _nearest(query, index, kd, reach)
    row_d = np.full(m + 1, np.inf)
    row_p = np.full((m + 1, 3), np.nan)
    for i in range(m + 1):
        for j in range(dist.shape[1]):
            if dist[i, j] < row_d[i]:
                row_d[i] = dist[i, j]
                row_p[i] = padded[near_idx[i, j]]
    if link_on:
        sigma, clearance, active, spheres, near, eta = _link_fields(query, dist, near_idx,
                                                                    padded, body, frame, link)
    else:
        sigma, clearance = np.zeros(frame[0].shape[1]), np.full(body[1].shape[0], np.inf)
        active, spheres = np.empty((0, 2), dtype=np.int64), np.empty(0, dtype=np.int64)
        near, eta = np.empty((0, 3)), np.empty(0)
    if ee_on:
        f_r, f_t, tool_clearance, tool_points = _ee_field(query[m], dist[m], near_idx[m],
                                                          padded, ee)
    else:
        f_r, f_t, tool_clearance, tool_points = np.zeros(3), np.zeros(3), np.inf, np.empty((0, 3))
    return (sigma, clearance, active, spheres, near, eta, f_r, f_t, tool_clearance,
            tool_points, row_d, row_p)
