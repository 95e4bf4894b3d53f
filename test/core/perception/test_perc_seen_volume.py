"""The seen volume (seen_volume.py, V1): the union of the cameras' frusta."""

from __future__ import annotations

import numpy as np
import pytest

from dia10_avoidance.core.model.kinematics import rpy_to_matrix
from dia10_avoidance.core.perception.depth_projection import CameraModel, Extrinsics
from dia10_avoidance.core.perception.seen_volume import (
    Frustum,
    SeenVolume,
    frustum_edges,
    seen_volume_edges,
    shadow_boundary,
)

MODEL = CameraModel(320, 240, 262.5, 262.5, 159.5, 119.5)
# the paper's Kinect: 2.25 m in front of the robot, 0.96 m high, looking along -x
KINECT = Frustum(MODEL, Extrinsics(rpy_to_matrix(-np.pi / 2, 0.0, np.pi / 2),
                                   np.array([2.25, 0.0, 0.96])), 0.8, 4.0)


def test_a_frustum_sees_ahead_within_range_and_image():
    ahead = np.array([[1.0, 0.0, 0.96], [0.816, 0.656, 1.337], [-2.0, 0.0, 0.96],
                      [2.0, 0.0, 0.96], [1.0, 1.2, 0.96], [1.0, 0.0, 2.2], [3.0, 0.0, 0.96]])
    got = KINECT.contains(ahead)
    # on the axis; the tool p0; beyond 4 m; nearer than 0.8 m; 44 deg to the side (the view
    # is +-31 deg); above the top edge; behind the camera
    assert got.tolist() == [True, True, False, False, False, False, False]


def test_the_corners_project_to_the_image_corners_at_the_range_ends():
    corners = KINECT.corners()
    u, v, z = KINECT.project(corners)
    np.testing.assert_allclose(z, [0.8] * 4 + [4.0] * 4, atol=1e-12)
    np.testing.assert_allclose(u, [0, 319, 319, 0] * 2, atol=1e-9)
    np.testing.assert_allclose(v, [0, 0, 239, 239] * 2, atol=1e-9)
    inner = corners + 1e-6 * (corners.mean(axis=0) - corners)  # on the edges, to rounding
    assert KINECT.contains(inner).all()
    assert not KINECT.contains(corners, margin_px=-1.0).any()


def test_the_seen_volume_is_the_union():
    # a short-range camera behind the robot, looking along +x
    behind = Frustum(MODEL, Extrinsics(rpy_to_matrix(-np.pi / 2, 0.0, -np.pi / 2),
                                       np.array([-3.0, 0.0, 1.0])), 0.8, 1.5)
    side = behind
    both = SeenVolume.of([KINECT, side])
    pts = np.array([[1.0, 0.0, 0.96], [-1.8, 0.0, 1.0], [-3.0, -3.0, 0.0]])
    assert KINECT.contains(pts).tolist() == [True, False, False]
    assert side.contains(pts).tolist() == [False, True, False]
    assert both.contains(pts).tolist() == [True, True, False]
    assert not SeenVolume.of([]).contains(pts).any()


def test_the_boundary_distance_is_signed_and_its_normal_points_out():
    """(V2): h > 0 exactly where (V1) holds, h is the distance to the nearest face inside,
    and the outward normal is -dh/dx (central differences) wherever one face is nearest."""
    rng = np.random.default_rng(0)
    points = rng.uniform([-0.5, -1.5, 0.0], [2.2, 1.5, 2.2], size=(3000, 3))
    h, normal = KINECT.boundary(points)
    assert np.array_equal(h > 0.0, KINECT.contains(points))
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-12)
    e = 1e-6
    grad = np.stack([(KINECT.boundary(points + e * ax)[0]
                      - KINECT.boundary(points - e * ax)[0]) / (2 * e)
                     for ax in np.eye(3)], axis=1)
    np.testing.assert_allclose(grad, -normal, atol=1e-6)
    # on the axis 1.25 m from the camera: the near plane (0.8 m) is 0.45 m away, the top
    # face 1.25 sin(atan(119.5 / 262.5)) = 0.518 m, the sides 0.649 m
    h0, n0 = KINECT.boundary(np.array([[1.0, 0.0, 0.96]]))
    assert h0[0] == pytest.approx(0.45, abs=1e-9)
    np.testing.assert_allclose(n0[0], [1.0, 0.0, 0.0], atol=1e-12)  # out toward the camera
    h1, n1 = KINECT.boundary(np.array([[0.5, 0.0, 1.06]]))  # 1.75 m, 0.1 m above the axis
    half = np.arctan(119.5 / 262.5)  # the top face's half angle
    assert h1[0] == pytest.approx((1.75 * np.tan(half) - 0.1) * np.cos(half), abs=1e-9)
    assert n1[0][2] > 0.9  # out through the top
    volume = SeenVolume.of([KINECT])
    hv, _ = volume.boundary(points)
    np.testing.assert_allclose(hv, h)
    assert SeenVolume.of([]).boundary(points[:3])[0].tolist() == [-np.inf] * 3


def test_a_frustum_has_twelve_edges_between_its_corners():
    edges = frustum_edges(KINECT)
    assert edges.shape == (12, 2, 3)
    corners = KINECT.corners()
    for a, b in edges:
        assert min(np.linalg.norm(corners - a, axis=1)) < 1e-12
        assert min(np.linalg.norm(corners - b, axis=1)) < 1e-12
    # a volume's edges are its frusta's, in order; none without cameras
    both = seen_volume_edges(SeenVolume.of([KINECT, KINECT]))
    np.testing.assert_array_equal(both, np.concatenate([edges, edges]))
    assert seen_volume_edges(SeenVolume.of([])).shape == (0, 2, 3)


def _ray_passes_ball(c: np.ndarray, x: np.ndarray, o: np.ndarray, rho: float) -> bool:
    """Whether the segment from c to x meets the ball (o, rho): x is hidden behind it."""
    seg = x - c
    t = np.clip(np.dot(o - c, seg) / np.dot(seg, seg), 0.0, 1.0)
    return bool(np.linalg.norm(c + t * seg - o) < rho)


def test_an_occluders_shadow_is_what_its_ball_hides_and_its_normal_points_in():
    """(V4): h_o < 0 exactly where the ray from the camera to the point passes through the
    ball (points clearly behind it), and the outward normal is -dh/dx by differences."""
    c = KINECT.extrinsics.position
    o, rho = np.array([1.6, 0.1, 1.0]), 0.1
    rng = np.random.default_rng(3)
    points = rng.uniform([-0.5, -0.6, 0.4], [1.2, 0.8, 1.6], size=(4000, 3))  # behind o
    h, normal = shadow_boundary(c, o[None], rho, points)
    hidden = np.array([_ray_passes_ball(c, x, o, rho) for x in points])
    assert hidden.sum() > 50
    np.testing.assert_array_equal(h < 0.0, hidden)
    e = 1e-6
    grad = np.stack([(shadow_boundary(c, o[None], rho, points + e * ax)[0]
                      - shadow_boundary(c, o[None], rho, points - e * ax)[0]) / (2 * e)
                     for ax in np.eye(3)], axis=1)
    off_axis = np.linalg.norm(np.cross(points - c, o - c), axis=1) > 1e-3
    np.testing.assert_allclose(normal[off_axis], -grad[off_axis], atol=1e-6)
    # nothing in front of the camera's side of the ball is shadowed by it
    front = np.array([[2.0, 0.1, 1.0], [1.75, 0.1, 1.0]])
    assert np.isinf(shadow_boundary(c, o[None], rho, front)[0]).all()


def test_occluders_shrink_the_seen_volume_for_every_camera():
    c = KINECT.extrinsics.position
    behind = np.array([0.5, 0.0, 0.96])  # on the Kinect's axis, seen when nothing is between
    person = np.array([[1.5, 0.0, 0.96]])
    h0, _ = SeenVolume.of([KINECT]).boundary(behind[None])
    h1, n1 = SeenVolume.of([KINECT]).boundary(behind[None], person, 0.1)
    assert h0[0] > 0.0 and h1[0] < 0.0
    # on the axis: the normal is across it (any way out of the shadow is the shortest)
    assert abs(np.dot(n1[0], (behind - c) / np.linalg.norm(behind - c))) < 0.2
    # a second camera from the side still sees the point: the union keeps it
    side = Frustum(MODEL, Extrinsics(rpy_to_matrix(-np.pi / 2, 0.0, np.pi),
                                     np.array([0.5, 2.5, 0.96])), 0.8, 4.0)
    assert side.contains(behind[None])[0]
    h2, _ = SeenVolume.of([KINECT, side]).boundary(behind[None], person, 0.1)
    assert h2[0] > 0.0
    # without occluders, or with radius 0, the frusta alone
    np.testing.assert_array_equal(SeenVolume.of([KINECT]).boundary(behind[None], None, 0.1)[0],
                                  h0)


def test_the_union_reports_the_face_of_the_frustum_that_sees_best():
    """SeenVolume.faces: h and the normal as (V3), and the face index of that frustum
    (0-3 image edges, 4 near, 5 far = FAR_FACE)."""
    from dia10_avoidance.core.perception.seen_volume import FAR_FACE

    pts = np.array([[-1.7, 0.0, 0.96],    # 3.95 m deep on the axis: the far plane
                    [1.2, 0.0, 1.4]])     # just above the top edge at 1.05 m
    h, face, normal = SeenVolume.of([KINECT]).faces(pts)
    hb, nb = SeenVolume.of([KINECT]).boundary(pts)
    np.testing.assert_allclose(h, hb)
    np.testing.assert_allclose(normal, nb)
    assert face[0] == FAR_FACE and face[1] in (2, 3) and normal[1, 2] > 0.5
    h0, _, _ = SeenVolume.of([]).faces(pts)
    assert np.isneginf(h0).all()
