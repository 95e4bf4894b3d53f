"""Obstacle velocity estimation: known motions, noise, occlusion, life cycle, queries."""

from __future__ import annotations

import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from dia10_avoidance.core.config.safety import EscapeConfig, SsmConfig, TrackerConfig
from dia10_avoidance.core.config.schema import ConfigError, build, leaves, section
from dia10_avoidance.core.safety.tracking import ObstacleTracker, cluster_points

RATE = 30.0  # Hz, the Kinect's frame rate


def blob(rng: np.random.Generator, centre, n: int = 1500, radius: float = 0.2,
         noise: float = 0.01, visible=None) -> np.ndarray:
    """The camera-facing half of a sphere, freshly sampled each frame (as a depth image is),
    with Gaussian noise; ``visible(points) -> mask`` hides a part (an occlusion)."""
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    d[:, 0] = np.abs(d[:, 0])  # the camera looks along -x from x = 2.25 m
    pts = np.asarray(centre, float) + radius * d + rng.normal(0.0, noise, (n, 3))
    if visible is not None:
        pts = pts[visible(pts - np.asarray(centre, float))]
    return pts


def confirmed(tracker: ObstacleTracker):
    return [t for t in tracker.tracks if t.confirmed]


def run_constant_velocity(v, seconds=1.5, noise=0.01, seed=0, config=None, start=(1.8, 0.2, 1.0)):
    rng = np.random.default_rng(seed)
    tracker = ObstacleTracker(config or TrackerConfig())
    v = np.asarray(v, float)
    for k in range(int(seconds * RATE)):
        t = 100.0 + k / RATE  # any origin
        tracker.update(blob(rng, np.asarray(start) + v * (k / RATE), noise=noise), t)
    return tracker


@pytest.mark.parametrize('v', [(0.0, 0.0, 0.0), (-0.3, 0.0, 0.0), (-1.0, 0.5, 0.0),
                               (-1.6, 0.0, 0.2), (0.2, -0.8, -0.4)])
def test_a_known_constant_velocity_is_recovered(v):
    tracker = run_constant_velocity(v)
    tracks = confirmed(tracker)
    assert len(tracks) == 1
    track = tracks[0]
    assert track.track_id == 0  # one identity from the first frame to the last
    np.testing.assert_allclose(track.velocity, v, atol=0.1)
    # the filtered position is the mean of the voxel centres of the half sphere: the
    # centre shifted by about r/2 toward the camera
    expected = np.array([1.8, 0.2, 1.0]) + np.asarray(v) * (44 / RATE) + [0.1, 0.0, 0.0]
    np.testing.assert_allclose(track.position, expected, atol=0.03)
    assert 0.0 < track.speed_sigma < 0.5
    assert track.covariance.shape == (6, 6)
    np.testing.assert_allclose(track.covariance, track.covariance.T)
    assert np.isclose(track.age, 44 / RATE)
    assert track.hits == 45 and track.misses == 0
    assert track.point_count == 1500


@settings(max_examples=12, deadline=None, derandomize=True)
@given(speed=st.floats(0.0, 2.0), azimuth=st.floats(-np.pi, np.pi),
       elevation=st.floats(-0.5, 0.5), seed=st.integers(0, 2 ** 16))
def test_any_constant_velocity_up_to_2_m_s_is_recovered(speed, azimuth, elevation, seed):
    v = speed * np.array([np.cos(elevation) * np.cos(azimuth),
                          np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    tracker = run_constant_velocity(v, seconds=1.2, seed=seed, start=(0.0, 0.0, 1.0))
    (track,) = confirmed(tracker)
    assert np.linalg.norm(track.velocity - v) < 0.15


def test_a_still_obstacle_reads_still_despite_heavy_noise():
    rng = np.random.default_rng(3)
    tracker = ObstacleTracker()
    speeds = []
    for k in range(90):
        tracker.update(blob(rng, (1.5, 0.0, 1.2), noise=0.03), k / RATE)
        tracks = confirmed(tracker)
        if k >= 15:
            speeds.append(tracks[0].speed)
    assert max(speeds) < 0.1


def test_a_velocity_step_is_followed_within_a_few_frames():
    rng = np.random.default_rng(4)
    tracker = ObstacleTracker()
    x = np.array([1.8, 0.0, 1.0])
    caught_up = None
    for k in range(60):
        v = np.zeros(3) if k < 30 else np.array([-1.5, 0.0, 0.0])
        x = x + v / RATE
        tracker.update(blob(rng, x), k / RATE)
        if k >= 30 and caught_up is None and confirmed(tracker)[0].velocity[0] < -1.35:
            caught_up = (k - 30) / RATE
    assert caught_up is not None and caught_up <= 0.2  # 90 % of the step within 6 frames


def _occluded_run(gain: float) -> float:
    """A person walking at 0.8 m/s; frames 30-44 lose the half with y > 0 (an arm in front
    of the camera). Returns the largest velocity error after confirmation."""
    rng = np.random.default_rng(5)
    config = dataclasses.replace(TrackerConfig(), occlusion_gain=gain)
    tracker = ObstacleTracker(config)
    v = np.array([-0.8, 0.0, 0.0])
    worst = 0.0
    for k in range(75):
        hidden = (lambda p: p[:, 1] < 0.0) if 30 <= k < 45 else None
        tracker.update(blob(rng, np.array([2.0, 0.0, 1.0]) + v * k / RATE, n=2000,
                            visible=hidden), k / RATE)
        if k >= 20:
            (track,) = confirmed(tracker)
            worst = max(worst, float(np.linalg.norm(track.velocity - v)))
    return worst


def test_a_partial_occlusion_does_not_fake_a_velocity():
    # hiding half of a sphere moves the mean of its voxel centres by ~ 4r / (3 pi) = 8.5 cm
    # within one frame: 2.5 m/s if it were motion
    with_model = _occluded_run(gain=TrackerConfig().occlusion_gain)
    without = _occluded_run(gain=0.0)
    assert with_model < 0.2
    assert without > 0.6 and without > 4.0 * with_model  # (T1) keeps the estimate steady


def test_two_crossing_obstacles_keep_their_identities_and_velocities():
    rng = np.random.default_rng(6)
    tracker = ObstacleTracker()
    va, vb = np.array([0.0, 0.8, 0.0]), np.array([0.0, -0.8, 0.0])
    ids = set()
    for k in range(60):
        s = k / RATE
        pts = np.vstack([blob(rng, np.array([1.5, -0.8, 1.0]) + va * s, radius=0.12),
                         blob(rng, np.array([1.5, 0.8, 1.4]) + vb * s, radius=0.12)])
        tracker.update(pts, s)
        tracks = confirmed(tracker)
        if k >= 5:
            assert len(tracks) == 2
            ids.update(t.track_id for t in tracks)
    assert ids == {0, 1}
    by_id = {t.track_id: t for t in confirmed(tracker)}
    np.testing.assert_allclose(by_id[0].velocity, va, atol=0.1)
    np.testing.assert_allclose(by_id[1].velocity, vb, atol=0.1)


def test_tracks_are_confirmed_after_three_frames_and_deleted_after_misses():
    rng = np.random.default_rng(7)
    config = TrackerConfig()
    tracker = ObstacleTracker(config)
    probe = np.array([0.8, 0.6, 1.3])
    for k in range(3):
        tracker.update(blob(rng, (1.5, 0.6, 1.3)), k / RATE)
        (track,) = tracker.tracks
        assert track.confirmed == (k == 2)
        near = tracker.velocity_near(probe)
        if k < 2:  # a tentative track: its speed is unknown
            assert near.track_id[0] == -1 and np.isinf(near.speed_sigma[0])
            assert tracker.approach_speed(probe) is None
        else:
            assert near.track_id[0] == 0
            assert tracker.approach_speed(probe) is not None
    # the obstacle vanishes: the confirmed track coasts for max_misses frames, then dies
    for k in range(3, 3 + config.max_misses):
        tracker.update(np.zeros((0, 3)), k / RATE)
        (track,) = tracker.tracks
        assert track.misses == k - 2 and track.confirmed
        assert tracker.velocity_near(probe).track_id[0] == -1  # no points of it in the frame
    tracker.update(np.zeros((0, 3)), (3 + config.max_misses) / RATE)
    assert tracker.tracks == []
    # a flicker (one frame) dies at its first miss
    tracker.update(blob(rng, (1.5, -0.6, 1.3)), 1.0)
    assert len(tracker.tracks) == 1 and not tracker.tracks[0].confirmed
    tracker.update(np.zeros((0, 3)), 1.0 + 1 / RATE)
    assert tracker.tracks == []
    assert tracker.approach_speed(probe) == 0.0  # nobody there


def wall(rng: np.random.Generator, gap=None, step: float = 0.02) -> np.ndarray:
    """A wall behind the robot (x = -1.5 m, 2 m x 1 m), freshly noisy each frame; ``gap``
    (y0, y1) hides a vertical strip of it (the arm in front of it, seen from the camera)."""
    y, z = np.meshgrid(np.arange(-1.0, 1.0, step), np.arange(0.5, 1.5, step))
    pts = np.column_stack([np.full(y.size, -1.5), y.ravel(), z.ravel()])
    pts += rng.normal(0.0, 0.005, pts.shape)
    if gap is not None:
        pts = pts[(pts[:, 1] < gap[0]) | (pts[:, 1] > gap[1])]
    return pts


def _split_wall(config: TrackerConfig) -> ObstacleTracker:
    rng = np.random.default_rng(11)
    tracker = ObstacleTracker(config)
    for k in range(10):
        tracker.update(wall(rng), k / RATE)
    assert len(confirmed(tracker)) == 1 and len(tracker.tracks) == 1
    tracker.update(wall(rng, gap=(0.2, 0.45)), 10 / RATE)  # cut in two: a new cluster
    return tracker


def test_a_piece_that_splits_off_a_confirmed_track_keeps_its_velocity():
    """(T5): the unclaimed piece of a wall cut in two is confirmed at once, still, so the
    monitor does not take it for a person of unknown speed."""
    probe = np.array([0.0, 0.3, 1.0])
    tracker = _split_wall(TrackerConfig())
    assert len(tracker.tracks) == 2 and all(t.confirmed for t in tracker.tracks)
    assert not tracker.motion.tentative_in_view
    assert tracker.approach_speed(probe) == pytest.approx(0.0, abs=0.1)
    piece = max(tracker.tracks, key=lambda t: t.track_id)
    assert piece.track_id == 1 and np.linalg.norm(piece.velocity) < 0.1
    # with the rule off, the piece is new, of unknown speed
    off = _split_wall(TrackerConfig(split_share=0.0))
    assert off.motion.tentative_in_view and off.approach_speed(probe) is None
    assert sum(t.confirmed for t in off.tracks) == 1


def test_a_moving_obstacle_that_splits_gives_both_pieces_its_velocity():
    rng = np.random.default_rng(12)
    tracker = ObstacleTracker(TrackerConfig())
    v = np.array([-0.8, 0.0, 0.0])
    start = np.array([1.8, 0.2, 1.0])
    for k in range(20):
        tracker.update(blob(rng, start + v * (k / RATE)), k / RATE)
    centre = start + v * (20 / RATE)
    cut = blob(rng, centre, visible=lambda d: np.abs(d[:, 1]) > 0.06)  # two halves
    tracker.update(cut, 20 / RATE)
    assert len(tracker.tracks) == 2 and all(t.confirmed for t in tracker.tracks)
    for track in tracker.tracks:
        np.testing.assert_allclose(track.velocity, v, atol=0.2)


def test_something_new_beside_a_confirmed_track_is_still_of_unknown_speed():
    """A cluster where no confirmed track was a frame before (a person coming into view
    0.3 m in front of the wall, or where only a tentative track was) starts tentative."""
    rng = np.random.default_rng(13)
    tracker = ObstacleTracker(TrackerConfig())
    for k in range(10):
        tracker.update(wall(rng), k / RATE)
    person = blob(rng, (-1.0, 0.0, 1.0), radius=0.15, n=800)
    tracker.update(np.concatenate([wall(rng), person]), 10 / RATE)
    assert tracker.motion.tentative_in_view
    assert tracker.approach_speed(np.array([0.0, 0.0, 1.0])) is None
    new = [t for t in tracker.tracks if not t.confirmed]
    assert len(new) == 1 and np.linalg.norm(new[0].position - [-0.95, 0.0, 1.0]) < 0.1
    # the next frame it is cut in two: neither piece inherits from a tentative track
    halves = blob(rng, (-1.0, 0.0, 1.0), radius=0.15, n=800,
                  visible=lambda d: np.abs(d[:, 2]) > 0.06)
    tracker.update(np.concatenate([wall(rng), halves]), 11 / RATE)
    assert tracker.motion.tentative_in_view
    assert sum(not t.confirmed for t in tracker.tracks) >= 1


def test_a_gap_longer_than_the_coast_time_deletes_every_track():
    tracker = run_constant_velocity((-0.5, 0.0, 0.0), seconds=0.5)
    assert len(confirmed(tracker)) == 1
    rng = np.random.default_rng(8)
    tracker.update(blob(rng, (1.0, 0.2, 1.0)), tracker.time + 0.6)
    (track,) = tracker.tracks
    assert track.track_id == 1 and not track.confirmed


def test_sparse_noise_and_non_finite_points_are_ignored():
    rng = np.random.default_rng(9)
    tracker = ObstacleTracker()
    for k in range(10):
        noise = rng.uniform([0.5, -1.5, 0.0], [3.0, 1.5, 2.0], (40, 3))  # isolated speckles
        bad = np.full((5, 3), np.nan)
        bad[:, 0] = 1.0
        pts = np.vstack([blob(rng, (1.5, 0.0, 1.0), n=800), noise, bad,
                         [[np.inf, 0.0, 0.0]]])
        tracker.update(pts, k / RATE)
    assert len(tracker.tracks) == 1
    clusters = cluster_points(np.vstack([noise, bad]), TrackerConfig())
    assert len(clusters.centres) == 0


def test_velocity_near_returns_the_velocity_of_the_nearest_obstacle():
    rng = np.random.default_rng(10)
    tracker = ObstacleTracker()
    va, vb = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.5])
    for k in range(30):
        s = k / RATE
        pts = np.vstack([blob(rng, np.array([2.0, -0.7, 1.0]) + va * s),
                         blob(rng, np.array([1.2, 0.9, 0.5]) + vb * s)])
        tracker.update(pts, s)
    queries = np.array([[1.6, -0.7, 1.0], [1.2, 0.9, 1.2], [1.5, 1.3, 0.75], [np.nan, 0, 0]])
    near = tracker.velocity_near(queries)
    np.testing.assert_allclose(near.velocity[0], va, atol=0.1)
    np.testing.assert_allclose(near.velocity[1], vb, atol=0.1)
    np.testing.assert_allclose(near.velocity[2], vb, atol=0.1)
    assert near.track_id[0] != near.track_id[1] == near.track_id[2]
    assert near.track_id[3] == -1 and np.isinf(near.distance[3])
    # the distance is to the nearest voxel centre: about the gap to the sphere's surface
    surface_a = np.array([2.0, -0.7, 1.0]) + va * 29 / RATE
    assert abs(near.distance[0] - (np.linalg.norm(queries[0] - surface_a) - 0.2)) < 0.06
    single = tracker.velocity_near(queries[0])
    np.testing.assert_array_equal(single.velocity[0], near.velocity[0])


def test_approach_speed_is_the_largest_speed_toward_the_point():
    rng = np.random.default_rng(11)
    tracker = ObstacleTracker()
    robot = np.array([0.0, 0.0, 1.0])
    toward = np.array([-1.2, 0.0, 0.0])  # from x = 2.5 straight at the robot
    away = np.array([0.0, 0.9, 0.0])  # beside the robot, walking off sideways and away
    for k in range(30):
        s = k / RATE
        pts = np.vstack([blob(rng, np.array([2.5, 0.0, 1.0]) + toward * s),
                         blob(rng, np.array([0.0, 1.0, 1.0]) + away * s)])
        tracker.update(pts, s)
    v_h = tracker.approach_speed(robot)
    assert v_h == pytest.approx(1.2, abs=0.1)
    assert tracker.approach_speed(robot, n_sigma=2.0) > v_h
    behind = np.array([3.5, 0.0, 1.0])  # the walker moves away from this point
    assert tracker.approach_speed(behind) < 0.15


def test_time_must_advance_and_reset_forgets():
    rng = np.random.default_rng(12)
    tracker = ObstacleTracker()
    tracker.update(blob(rng, (1.5, 0.0, 1.0)), 5.0)
    for t in (5.0, 4.9, float('nan')):
        with pytest.raises(ValueError):
            tracker.update(blob(rng, (1.5, 0.0, 1.0)), t)
    tracker.reset()
    assert tracker.tracks == [] and tracker.time is None
    tracker.update(blob(rng, (1.5, 0.0, 1.0)), 1.0)
    assert tracker.tracks[0].track_id == 0


def test_the_schemas_validate_and_nest_into_a_controller_section():
    @dataclasses.dataclass(frozen=True)
    class Parent:
        # section() is a dataclasses.field(default_factory=...), hence the noqa
        tracker: TrackerConfig = section(TrackerConfig, 'tracking')  # noqa: RUF009
        escape: EscapeConfig = section(EscapeConfig, 'escape')  # noqa: RUF009
        ssm: SsmConfig = section(SsmConfig, 'speed and separation')  # noqa: RUF009

    names = {leaf.name for leaf in leaves(Parent)}
    assert {'tracker.cluster_radius', 'escape.rate_threshold', 'escape.slope',
            'ssm.unknown_person_speed'} <= names
    for leaf in leaves(Parent):
        assert leaf.spec.description
    built = build(Parent, {'tracker.confirm_hits': 2, 'ssm.slow_margin': 0.5})
    assert built.tracker.confirm_hits == 2 and built.ssm.slow_margin == 0.5
    assert (built.escape.rate_threshold, built.escape.slope) == (1.0, 9.0)  # the paper's
    assert built.ssm.unknown_person_speed == 1.6  # the standard's
    for bad in ({'tracker.cluster_radius': 0.0}, {'tracker.confirm_hits': 0},
                {'escape.preferred_side': [0.0, 0.0, 0.0]}, {'ssm.resume_time': 0.0},
                {'ssm.unknown_person_speed': -1.6}):
        with pytest.raises(ConfigError):
            build(Parent, bad)
