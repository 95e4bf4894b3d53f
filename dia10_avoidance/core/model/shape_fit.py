"""Capsules that cover a collision mesh (or box), fitted at load time.

The body filter and the controller see a link as segments with a radius (capsules), which
the sphere layout (:mod:`.body`, Steps 3-5) turns into spheres that enclose them. A URDF
whose collision geometry is meshes or boxes is turned into such capsules here.

How others do it, and what this method keeps from each:

- MoveIt's CHOMP collision spheres take the bounding cylinder of each link's mesh (its
  principal axis) and place equal spheres along it: cheap and always covering, but a bent
  or flat link is covered by a cylinder much larger than the link.
- cuRobo fits spheres to points sampled in the mesh volume by an optimisation, and
  spherising tools (sphere-tree builders, ``foam``-style medial-axis fits) approximate the
  medial axis; both are tighter but give no guarantee that the surface is covered: points
  between the samples may stick out.

The method here (documented in docs/robots.md):

1. **One capsule.** For a set of points P (mesh vertices), the axis u is one of the
   principal directions of P (eigenvectors of its covariance) through the centroid c, the
   one giving the smallest capsule. With t_i = (p_i - c) . u and rho_i the distance of p_i
   from the axis, the radius is r = max rho_i and the segment is [c + s0 u, c + s1 u] with
   s0 = min_i (t_i + sqrt(r^2 - rho_i^2)), s1 = max_i (t_i - sqrt(r^2 - rho_i^2)): the
   shortest segment on that axis whose capsule of radius r holds every point (a point with
   t_i < s0 is then within r of the end c + s0 u). When s0 > s1 the capsule is a sphere
   at the centre of the points' range with the radius of the farthest point.
2. **Split where long or bent.** While the capsules' volume exceeds ``volume_ratio`` times
   the convex hull's and there are fewer than ``max_pieces``, the piece with the largest
   excess volume is cut by a plane through its centroid normal to one of its principal
   directions (the one whose halves have the smallest capsules). The mesh's
   triangles are clipped by the plane (Sutherland-Hodgman), so the cut edges' points
   belong to both halves and each half's capsule holds its half of the surface, not only
   its vertices; a cut is kept only if it lowers that piece's capsule volume by >= 10 %.
3. **Padding.** Every radius grows by ``padding`` (m), so every vertex is at least
   ``padding`` inside the union (:func:`coverage` reports the margin; the tests check it).

Since a capsule is convex, a capsule that holds the points holds their convex hull. The
result depends only on the points, the faces and the options, so it is cached by a hash of
them (:mod:`.shape_cache`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.spatial import ConvexHull, QhullError


@dataclass(frozen=True)
class FitOptions:
    """How closely meshes and boxes are covered."""

    padding: float = 0.01  # m added to every fitted radius
    volume_ratio: float = 1.6  # stop splitting when capsule volume <= ratio * hull volume
    max_pieces: int = 6  # at most this many capsules per collision shape

    def key(self) -> str:
        return f'{self.padding:.6g}/{self.volume_ratio:.6g}/{self.max_pieces}'


@dataclass(frozen=True)
class Capsule:
    """A segment a-b with a radius (a == b: a sphere), in the frame of the fitted points."""

    a: np.ndarray
    b: np.ndarray
    radius: float

    @property
    def volume(self) -> float:
        """pi r^2 l + 4/3 pi r^3 (m^3)."""
        length = float(np.linalg.norm(self.b - self.a))
        return math.pi * self.radius**2 * length + 4.0 / 3.0 * math.pi * self.radius**3


def fit_capsule(points: np.ndarray) -> Capsule:
    """The capsule of step 1 (module docstring) around the points (k x 3), unpadded: the
    smallest of the three along the principal directions."""
    pts = np.unique(np.asarray(points, dtype=float).reshape(-1, 3), axis=0)
    centre = pts.mean(axis=0)
    rel = pts - centre
    if pts.shape[0] < 2:
        return Capsule(centre.copy(), centre.copy(), 0.0)
    _, vectors = np.linalg.eigh(rel.T @ rel)
    fits = [_capsule_on_axis(pts, centre, vectors[:, i]) for i in (2, 1, 0)]
    return min(fits, key=lambda c: c.volume)


def _capsule_on_axis(pts: np.ndarray, centre: np.ndarray, axis: np.ndarray) -> Capsule:
    rel = pts - centre
    t = rel @ axis
    rho = np.linalg.norm(rel - t[:, None] * axis, axis=1)
    r = float(rho.max())
    reach = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    s0 = float(np.min(t + reach))
    s1 = float(np.max(t - reach))
    if s0 <= s1:
        return Capsule(centre + s0 * axis, centre + s1 * axis, r)
    mid = centre + 0.5 * (t.min() + t.max()) * axis
    radius = float(np.linalg.norm(pts - mid, axis=1).max())
    return Capsule(mid, mid.copy(), radius)


def hull_volume(points: np.ndarray) -> float:
    """Volume (m^3) of the convex hull of the points; 0 for a flat or degenerate set."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if pts.shape[0] < 4:
        return 0.0
    try:
        return float(ConvexHull(pts).volume)
    except (QhullError, ValueError):
        return 0.0


@dataclass
class _Piece:
    polygons: list[np.ndarray]  # convex polygons (k x 3 each) of the surface in this piece
    vertices: np.ndarray  # every polygon corner
    capsule: Capsule
    hull: float
    final: bool = False

    @property
    def excess(self) -> float:
        return self.capsule.volume - self.hull


def _piece(polygons: list[np.ndarray]) -> _Piece:
    vertices = np.vstack(polygons)
    return _Piece(polygons, vertices, fit_capsule(vertices), hull_volume(vertices))


def _clip(polygon: np.ndarray, side: np.ndarray) -> np.ndarray:
    """The part of a convex polygon where ``side`` <= 0 (Sutherland-Hodgman, one plane)."""
    out = []
    count = len(polygon)
    for i in range(count):
        j = (i + 1) % count
        if side[i] <= 0.0:
            out.append(polygon[i])
        if (side[i] < 0.0 < side[j]) or (side[j] < 0.0 < side[i]):
            w = side[i] / (side[i] - side[j])
            out.append(polygon[i] + w * (polygon[j] - polygon[i]))
    return np.array(out).reshape(-1, 3)


def _cut(piece: _Piece) -> tuple[_Piece, _Piece] | None:
    """The best of three cuts of a piece through its centroid, normal to each principal
    direction: every polygon crossing the plane is clipped into both halves."""
    rel = piece.vertices - piece.vertices.mean(axis=0)
    vectors = np.linalg.eigh(rel.T @ rel)[1]
    cuts = [c for c in (_cut_along(piece, vectors[:, i]) for i in (2, 1, 0)) if c]
    if not cuts:
        return None
    return min(cuts, key=lambda c: c[0].capsule.volume + c[1].capsule.volume)


def _cut_along(piece: _Piece, axis: np.ndarray) -> tuple[_Piece, _Piece] | None:
    origin = piece.vertices.mean(axis=0)
    sizes = [len(p) for p in piece.polygons]
    sides = np.split((piece.vertices - origin) @ axis, np.cumsum(sizes)[:-1])
    below: list[np.ndarray] = []
    above: list[np.ndarray] = []
    for polygon, side in zip(piece.polygons, sides, strict=True):
        if side.max() <= 0.0:
            below.append(polygon)
        elif side.min() >= 0.0:
            above.append(polygon)
        else:
            below.append(_clip(polygon, side))
            above.append(_clip(polygon, -side))
    if not below or not above:
        return None
    return _piece(below), _piece(above)


def fit_capsules(vertices: np.ndarray, faces: np.ndarray | None = None,
                 options: FitOptions = FitOptions()) -> list[Capsule]:
    """Padded capsules covering a mesh (steps 1-3 of the module docstring)."""
    vertices = np.asarray(vertices, dtype=float).reshape(-1, 3)
    if vertices.shape[0] == 0:
        raise ValueError('a collision mesh without vertices')
    if faces is None or len(faces) == 0:  # points only: each point a polygon of its own
        polygons = list(vertices[:, None, :])
    else:
        polygons = list(vertices[np.asarray(faces, dtype=np.int64).reshape(-1, 3)])
    pieces = [_piece(polygons)]
    total_hull = hull_volume(vertices)
    while len(pieces) < options.max_pieces:
        volume = sum(p.capsule.volume for p in pieces)
        if volume <= options.volume_ratio * total_hull:
            break
        open_pieces = [p for p in pieces if not p.final]
        if not open_pieces:
            break
        worst = max(open_pieces, key=lambda p: p.excess)
        halves = _cut(worst)
        if halves is None or (sum(h.capsule.volume for h in halves)
                              > 0.9 * worst.capsule.volume):
            worst.final = True
            continue
        pieces.remove(worst)
        pieces.extend(halves)
    return [Capsule(p.capsule.a, p.capsule.b, p.capsule.radius + options.padding)
            for p in pieces]


def box_mesh(half_sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8 x 3) and triangles (12 x 3) of a box centred on the origin."""
    h = np.asarray(half_sides, dtype=float)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
    faces = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                      [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return corners, faces


def segment_distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (m x k) from points (m x 3) to segments a_k-b_k (k x 3)."""
    ab = b - a
    denom = np.einsum('kj,kj->k', ab, ab)
    ap = points[:, None, :] - a[None]
    t = np.einsum('mkj,kj->mk', ap, ab) / np.where(denom > 0, denom, 1.0)
    t = np.clip(np.where(denom > 0, t, 0.0), 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab[None], axis=2)


def coverage(points: np.ndarray, a: np.ndarray, b: np.ndarray,
             radii: np.ndarray) -> float:
    """The largest distance (m) by which a point sticks out of the union of capsules
    (a_k-b_k, radius r_k); negative: every point is inside, by at least its magnitude."""
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    depth = segment_distances(pts, np.asarray(a, float), np.asarray(b, float)) - radii
    return float(depth.min(axis=1).max())


def union_volume(a: np.ndarray, b: np.ndarray, radii: np.ndarray,
                 samples: int = 20000) -> float:
    """Volume (m^3) of a union of capsules, by a fixed-seed Monte Carlo estimate in their
    bounding box (standard error about 1 % of the box at the default count)."""
    a = np.asarray(a, float).reshape(-1, 3)
    b = np.asarray(b, float).reshape(-1, 3)
    radii = np.asarray(radii, float)
    lo = np.minimum(a, b).min(axis=0) - radii.max()
    hi = np.maximum(a, b).max(axis=0) + radii.max()
    pts = np.random.default_rng(0).uniform(lo, hi, size=(samples, 3))
    inside = (segment_distances(pts, a, b) <= radii).any(axis=1)
    return float(np.prod(hi - lo) * inside.mean())
