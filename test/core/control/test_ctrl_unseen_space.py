"""Keeping the yield and the escape out of space no camera sees (unseen_space.py, U1-U2)."""

from __future__ import annotations

from ctrl_sim import Sim, controller
import numpy as np
import pytest

from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.unseen_space import UnseenGuard, seen_volume_of
from dia10_avoidance.core.perception.depth_projection import CameraModel, Extrinsics
from dia10_avoidance.core.perception.seen_volume import Frustum, SeenVolume

# optical axes in the base frame: x_o = -y, y_o = +z, z_o = -x (a camera looking along -x)
LOOK_BACK = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
WIDE = CameraModel(320, 240, 120.0, 120.0, 159.5, 119.5)


def blob(centre, n=300, radius=0.05, seed=0):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d *= (radius * rng.random(n) ** (1 / 3) / np.linalg.norm(d, axis=1))[:, None]
    return np.asarray(centre, dtype=float) + d


def camera_in_front(tool, behind):
    """A wide camera 1 m in front of the tool (+x) looking back at it, whose far plane lies
    ``behind`` m beyond the tool: what is farther back (-x) nobody sees."""
    return SeenVolume.of([Frustum(WIDE, Extrinsics(LOOK_BACK, tool + np.array([1.0, 0, 0])),
                                  0.3, 1.0 + behind)])


def test_a_push_far_from_the_boundary_passes_and_none_leads_out_beyond_it(robot, profile):
    ctrl = controller(robot, profile)
    frame = Sim(ctrl).step().frame
    tool = frame.tool_position
    radii = ctrl.points.radii
    back = np.array([-0.3, 0.0, 0.0])
    far = UnseenGuard(camera_in_front(tool, 5.0), radii, 0.15, 0.5)  # everything well seen
    np.testing.assert_array_equal(far.limit(frame, back), back)
    # the arm behind the tool is already unseen: whatever is left of the push moves no
    # guarded point farther out
    near = UnseenGuard(camera_in_front(tool, 0.05), radii, 0.15, 0.5)
    rows, allowed = near._constraints(frame)
    assert rows is not None and (allowed == 0.0).any()
    out = near.limit(frame, back)
    assert np.all(rows[allowed == 0.0] @ out <= 1e-9)
    assert np.linalg.norm(out) < np.linalg.norm(back)
    # a point 0.1 m inside moves out at most 0.1 / 0.5 m/s: a slow push passes, a fast one
    # is held to (U1)
    inside = UnseenGuard(camera_in_front(tool, 5.0), radii, 10.0, 0.5)
    h, _ = inside.volume.boundary(np.vstack([frame.centres, tool[None]]))
    assert (h - inside.radii > 0.0).all()
    rows, allowed = inside._constraints(frame)
    fast = np.array([0.0, 0.0, 50.0])
    held = inside.limit(frame, fast)
    assert np.all(rows @ held <= allowed + 1e-9) and 0.0 < np.linalg.norm(held) < 50.0
    slow = np.array([0.0, 0.0, 1e-4])
    np.testing.assert_array_equal(inside.limit(frame, slow), slow)
    assert near.limit(frame, None) is None
    np.testing.assert_array_equal(near.limit(frame, np.zeros(3)), np.zeros(3))


def test_the_yield_does_not_take_the_tool_out_of_view(robot, profile):
    """A hand 0.15 m in front of the tool pushes it back (-x), toward a far plane 6 cm
    behind it. Without the guard the yielding reference takes the tool past the plane; with
    it the tool stops short of it, and the arm still gives way where it is seen."""
    ctrl0 = controller(robot, profile)
    tool = Sim(ctrl0).step().frame.tool_position
    hand = tool + np.array([0.15, 0.0, 0.0])
    volume = camera_in_front(tool, 0.06)
    depth = {}
    for guarded in (False, True):
        ctrl = controller(robot, profile, **{'ee_yield.enabled': True, 'obstacles.min_points': 5,
                                             'unseen.enabled': guarded})
        if guarded:
            ctrl.set_seen_volume(volume)
        sim = Sim(ctrl, cloud=lambda t: blob(hand, seed=int(t * 30)))
        sim.run(2.0)
        h, _ = volume.boundary(np.array(sim.tool()[0])[None])
        depth[guarded] = float(h[0])
    assert depth[False] < 0.0, depth  # the unguarded yield goes out of view
    assert depth[True] > 0.0, depth


def test_the_cameras_of_the_section_make_the_seen_volume(profile):
    cfg = profile['controller'].unseen
    import dataclasses

    two = dataclasses.replace(cfg, camera_positions=(2.25, 0.0, 0.96, -2.0, 0.0, 1.0),
                              camera_rpys=(-np.pi / 2, 0.0, np.pi / 2, -np.pi / 2, 0.0,
                                           -np.pi / 2),
                              camera_intrinsics=(320, 240, 262.5, 262.5, 159.5, 119.5) * 2)
    volume = seen_volume_of(two)
    assert len(volume.frusta) == 2
    assert volume.contains(np.array([[1.0, 0.0, 0.96], [-0.5, 0.0, 1.0]])).all()
    assert volume.frusta[0].model.width == 320
    with pytest.raises(ConfigError, match='camera_rpys'):
        dataclasses.replace(cfg, camera_positions=(0.0, 0.0, 1.0)).validate()


def test_the_limit_takes_out_only_what_crosses(robot, profile):
    """(U3): a push that would move a guarded point out faster than (U1) allows keeps its
    part along the boundary; the result obeys (U1) for every guarded point."""
    ctrl = controller(robot, profile)
    frame = Sim(ctrl).step().frame
    tool = frame.tool_position
    guard = UnseenGuard(camera_in_front(tool, 5.0), ctrl.points.radii, 10.0, 0.5)
    rows, allowed = guard._constraints(frame)
    rng = np.random.default_rng(5)
    kept = 0
    for _ in range(50):
        w = rng.normal(0.0, 2.0, 3)
        out = guard.limit(frame, w)
        assert np.all(rows @ out <= allowed + 1e-9)
        if np.all(rows @ w <= allowed):
            np.testing.assert_allclose(out, w)  # nothing crossed: unchanged
        else:  # (U2) alone would scale the whole push by lambda
            speeds = rows @ w
            up = speeds > 0.0
            scale = min(1.0, float(np.min(allowed[up] / speeds[up])))
            kept += np.linalg.norm(out) > 0.2 * np.linalg.norm(w) * scale
    assert kept > 0  # the projection keeps more than the scale alone would
    assert guard.limit(frame, None) is None


def test_the_yield_does_not_take_the_tool_into_an_obstacles_shadow(robot, profile):
    """(V4) with occlusion on: a hand beside the tool pushes it sideways (+y), toward the
    space that a person nearer the camera hides from it. Without occlusion the yield takes
    the tool into that shadow; with it the tool stops outside, and still gives way. The same
    person within occluder_min_distance of the arm casts no shadow here (U5)."""
    ctrl0 = controller(robot, profile)
    tool = Sim(ctrl0).step().frame.tool_position
    camera = tool + np.array([3.0, 0.0, 0.0])
    volume = SeenVolume.of([Frustum(WIDE, Extrinsics(LOOK_BACK, camera), 0.3, 6.0)])
    hand = tool + np.array([0.0, -0.15, 0.0])
    # 1.5 m from the tool, half way to the camera: beyond the fields' reach and beyond
    # occluder_min_distance (U5); its shadow at the tool's depth spans about 0.14-0.46 m in y
    person = tool + np.array([1.5, 0.15, 0.0])
    cloud = lambda t: np.vstack([blob(hand, seed=int(t * 30)),  # noqa: E731
                                 blob(person, n=600, radius=0.06, seed=7)])
    # the shadows as the guard makes them, to measure where the tool ends
    shadows = UnseenGuard(volume, np.zeros(0), 0.15, 0.5, occluder_cell=0.04)
    shadows.set_occluders(cloud(0.0))
    end, moved = {}, {}
    for occlusion in (False, True):
        ctrl = controller(robot, profile, **{'ee_yield.enabled': True, 'obstacles.min_points': 5,
                                             'ee_yield.max_offset': 0.4,
                                             'unseen.enabled': True,
                                             'unseen.occlusion': occlusion,
                                             'unseen.occluder_cell': 0.04})
        ctrl.set_seen_volume(volume)
        sim = Sim(ctrl, cloud=cloud)
        sim.run(2.5)
        at = np.array(sim.tool()[0])
        guard = ctrl.unseen
        assert (guard.occluders is not None) == occlusion
        h, _ = volume.boundary(at[None], shadows.occluders, shadows.occluder_radius)
        end[occlusion], moved[occlusion] = float(h[0]), float(at[1] - tool[1])
    assert end[False] < 0.0, end  # into the shadow
    assert end[True] > 0.0, end
    assert moved[True] > 0.01, moved  # it still gave way, in view


def test_only_obstacles_away_from_the_arm_cast_shadows(robot, profile):
    """(U5): occluder cells nearer than occluder_min_distance to a control point are left
    to the fields; the cells are the centres of the occupied cells of side e."""
    ctrl = controller(robot, profile)
    frame = Sim(ctrl).step().frame
    tool = frame.tool_position
    guard = UnseenGuard(camera_in_front(tool, 5.0), ctrl.points.radii, 0.15, 0.5,
                        occluder_cell=0.1, occluder_min_distance=1.0)
    near, far = tool + np.array([0.3, 0.0, 0.0]), tool + np.array([2.0, 0.0, 0.0])
    guard.set_occluders(np.vstack([near, far]))
    assert len(guard.occluders) == 2  # without the frame: both
    guard.set_occluders(np.vstack([near, far]), frame)
    assert guard.occluders.shape == (1, 3)
    np.testing.assert_allclose(guard.occluders[0], (np.floor(far / 0.1) + 0.5) * 0.1)
    assert np.linalg.norm(guard.occluders[0] - far) <= guard.occluder_radius
    guard.set_occluders(near[None], frame)
    assert guard.occluders is None


def test_the_guard_builds_once_per_frame_and_merges_a_new_set_only_when_asked(robot, profile):
    ctrl = controller(robot, profile)
    sim = Sim(ctrl)
    frame = sim.step().frame
    tool = frame.tool_position
    guard = UnseenGuard(camera_in_front(tool, 5.0), ctrl.points.radii, 10.0, 0.5,
                        occluder_cell=0.1, occluder_min_distance=1.0)
    first = guard._constraints(frame)
    assert guard._constraints(frame)[0] is first[0]  # the escape and the yield share it
    person = blob(tool + np.array([0.6, 0.0, 0.0]), n=200, radius=0.1)
    guard.observe(person + np.array([1.2, 0.0, 0.0]))  # 1.8 m out: beyond D_o
    assert guard.occluders is None  # nothing merged until a limit is asked for
    again = guard._constraints(frame)
    assert guard.occluders is not None and again[0] is not first[0]
    later = sim.step().frame
    assert guard._constraints(later)[0] is not again[0]  # a new frame: built anew
    off = UnseenGuard(camera_in_front(tool, 5.0), ctrl.points.radii, 10.0, 0.5)
    off.observe(person)
    off._constraints(frame)
    assert off.occluders is None  # occlusion off: observe is ignored
