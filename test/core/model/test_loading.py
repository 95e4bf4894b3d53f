"""Any arm from its URDF: package paths, locked joints, base frames, mesh and box shapes.

The Franka Panda (collision meshes, prismatic fingers, one a mimic joint) and the dual-arm
Baxter (meshes, boxes, spheres and cylinders; one arm controlled, the rest locked) of
example-robot-data, vendored under test/data with their licences.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from dia10_avoidance.core.config.controller import ControllerConfig
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.robot import RobotConfig
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.control.controller import ReactiveController
from dia10_avoidance.core.model.body import sphere_layout
from dia10_avoidance.core.model.collision_shapes import mesh_arrays
from dia10_avoidance.core.model.control_points import ControlPoints
from dia10_avoidance.core.model.kinematics import matrix_to_quaternion
from dia10_avoidance.core.model.loading import load_robot, resolve_meshes
from dia10_avoidance.core.model.reach import unreachable
from dia10_avoidance.core.model.shape_cache import cached_fit
from dia10_avoidance.core.model.shape_fit import FitOptions, coverage, fit_capsules

DATA = Path(__file__).resolve().parents[2] / 'data'
ROBOTS = DATA / 'example-robot-data' / 'robots'
PANDA_URDF = ROBOTS / 'panda_description' / 'urdf' / 'panda.urdf'
BAXTER_URDF = ROBOTS / 'baxter_description' / 'urdf' / 'baxter.urdf'
PANDA_JOINTS = tuple(f'panda_joint{i}' for i in range(1, 8))
LEFT = tuple(f'left_{n}' for n in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2'))
RIGHT = tuple(f'right_{n}' for n in ('s0', 's1', 'e0', 'e1', 'w0', 'w1', 'w2'))

PANDA = RobotConfig(urdf_file=str(PANDA_URDF), package_dirs=(str(DATA),),
                    base_frame='panda_link0', tool_frame='panda_hand_tcp',
                    joints=PANDA_JOINTS, controlled_joints=PANDA_JOINTS,
                    start_configuration=(0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785))
BAXTER = RobotConfig(urdf_file=str(BAXTER_URDF), package_dirs=(str(DATA),),
                     base_frame='base', tool_frame='left_gripper', joints=LEFT,
                     controlled_joints=LEFT,
                     start_configuration=(0.0, -0.55, 0.0, 0.75, 0.0, 1.26, 0.0),
                     locked_joints=(*RIGHT, 'l_gripper_l_finger_joint'),
                     locked_positions=(0.6, -0.5, 0.0, 1.5, 0.0, 0.5, 0.0, 0.01))


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv('DIA10_SHAPE_CACHE', str(tmp_path_factory.getbasetemp() / 'shapes'))


@pytest.fixture(scope='module')
def panda():
    return load_robot(PANDA)


@pytest.fixture(scope='module')
def baxter():
    return load_robot(BAXTER)


# package paths -------------------------------------------------------------------------------
def test_package_uri_found_in_a_package_dir_and_beside_the_urdf(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.delenv('ROS_PACKAGE_PATH', raising=False)
    uri = 'package://example-robot-data/robots/panda_description/meshes/collision/hand.stl'
    assert resolve(uri, [DATA]).is_file()
    assert resolve(uri, near=PANDA_URDF).is_file()  # the URDF's folder and its parents
    monkeypatch.setenv('ROS_PACKAGE_PATH', str(DATA))
    assert resolve(uri).is_file()


def test_unknown_package_names_every_place_searched(monkeypatch):
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.setenv('ROS_PACKAGE_PATH', '/nowhere/ros')
    with pytest.raises(FileNotFoundError) as err:
        resolve('package://no_such_pkg/urdf/x.urdf', ['/nowhere/dirs'], near=PANDA_URDF)
    text = str(err.value)
    for expected in ('no_such_pkg', '/nowhere/dirs', '/nowhere/ros', 'AMENT_PREFIX_PATH',
                     'the URDF folder'):
        assert expected in text


def test_ament_index_is_searched(monkeypatch, tmp_path):
    share = tmp_path / 'share' / 'example-robot-data'
    share.parent.mkdir(parents=True)
    share.symlink_to(DATA / 'example-robot-data')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path))
    monkeypatch.delenv('ROS_PACKAGE_PATH', raising=False)
    path = resolve('package://example-robot-data/robots/panda_description/urdf/panda.urdf')
    assert path.samefile(PANDA_URDF)


def test_missing_mesh_is_an_error_naming_it(monkeypatch):
    monkeypatch.delenv('ROS_PACKAGE_PATH', raising=False)
    xml = PANDA_URDF.read_text().replace('collision/hand.stl', 'collision/nohand.stl')
    with pytest.raises(FileNotFoundError, match=r'nohand\.stl'):
        resolve_meshes(xml, [DATA])


# locked joints, frames ------------------------------------------------------------------------
def test_panda_fingers_are_locked_and_the_kinematics_compile(panda):
    assert panda.joint_names == PANDA_JOINTS  # the fingers (one a mimic joint) are gone
    points = ControlPoints(panda, 0.1)
    assert points.kernel_supported
    q = panda.neutral()
    q[:] = PANDA.start_configuration
    compiled = points.evaluate(q, kernel=True)
    reference = points.evaluate(q, kernel=False)
    np.testing.assert_allclose(compiled.centres, reference.centres, atol=1e-12)
    np.testing.assert_allclose(compiled.jacobian, reference.jacobian, atol=1e-12)
    # the fingers' boxes are still part of the body, on the hand's joint
    assert {s.link for s in panda.shapes} >= {'panda_leftfinger', 'panda_rightfinger'}


def test_baxter_locked_arm_is_in_the_body_at_its_locked_pose(baxter):
    assert baxter.joint_names == LEFT
    right = [s for s in baxter.shapes if s.link.startswith('right_')]
    assert right and all(s.joint == 0 for s in right)  # fixed to the world once locked
    full = pin.buildModelFromUrdf(str(BAXTER_URDF))
    q = pin.neutral(full)
    for name, value in zip(RIGHT, BAXTER.locked_positions, strict=False):
        q[full.joints[full.getJointId(name)].idx_q] = value
    data = full.createData()
    pin.framesForwardKinematics(full, data, q)
    wrist = data.oMf[full.getFrameId('right_wrist')].translation
    reduced = baxter.model.frames[baxter.model.getFrameId('right_wrist')].placement
    np.testing.assert_allclose(reduced.translation, wrist, atol=1e-12)
    assert ControlPoints(baxter, 0.1).kernel_supported


def test_tool_chain_spheres_leave_out_the_locked_arm(baxter):
    points = ControlPoints(baxter, 0.1)
    links = np.array(points.layout.links)
    assert points.arm_spheres.any()
    assert not points.arm_spheres[np.char.startswith(links, 'right_')].any()


def test_base_frame_not_the_root_reexpresses_every_output(panda):
    root = panda
    q = np.array(PANDA.start_configuration)
    base = load_robot(replace(PANDA, base_frame='panda_link1', joints=PANDA_JOINTS[1:],
                              controlled_joints=PANDA_JOINTS[1:],
                              start_configuration=PANDA.start_configuration[1:],
                              locked_joints=('panda_joint1',), locked_positions=(0.3,)))
    q_full = q.copy()
    q_full[0] = 0.3
    p_root, _ = root.tool_pose(q_full)
    p_base, _ = base.tool_pose(q[1:])
    link1 = root.compute(q_full, jacobians=False)
    frame = root.model.frames[root.model.getFrameId('panda_link1')]
    world_link1 = pin.SE3(link1.rotations[frame.parentJoint],
                          link1.origins[frame.parentJoint]) * frame.placement
    np.testing.assert_allclose(world_link1.actInv(p_root), p_base, atol=1e-12)


@pytest.mark.parametrize('change, match', [
    ({'base_frame': 'no_frame'}, 'base frame'),
    ({'base_frame': 'panda_link3'}, 'moves with joint'),
    ({'locked_joints': ('nope',), 'locked_positions': (0.0,)}, 'locked_joints'),
])
def test_bad_frames_and_joints_are_start_up_errors(change, match):
    with pytest.raises(ValueError, match=match):
        load_robot(replace(PANDA, **change))


# fitted shapes ----------------------------------------------------------------------------------
@pytest.mark.parametrize('which', ['panda', 'baxter'])
def test_every_mesh_vertex_is_inside_the_padded_shapes(which, request):
    robot = request.getfixturevalue(which)
    cfg = PANDA if which == 'panda' else BAXTER
    xml = resolve_meshes(Path(cfg.urdf_file).read_text(), cfg.package_dirs)
    model = pin.buildModelFromXML(xml)
    geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
    checked = 0
    for g in geom.geometryObjects:
        if type(g.geometry).__name__ in ('Cylinder', 'Capsule', 'Sphere'):
            continue
        vertices, _ = mesh_arrays(g.geometry)
        link_frame = model.frames[g.parentFrame]
        # the vertices in the link frame, then in the reduced model's joint frame
        reduced_link = robot.model.frames[robot.model.getFrameId(link_frame.name)]
        local = np.array([reduced_link.placement.act(link_frame.placement.actInv(
            g.placement.act(v))) for v in vertices])
        shapes = [s for s in robot.shapes if s.name.startswith(g.name)]
        assert shapes, g.name
        a = np.array([s.a for s in shapes])
        b = np.array([s.b for s in shapes])
        radii = np.array([s.radius for s in shapes])
        # inside the capsules by the padding, and inside the spheres made of them
        margin = coverage(local, a, b, radii)
        assert margin <= -cfg.shape_padding + 1e-9, (g.name, margin)
        layout = sphere_layout(shapes, cfg.sphere_spacing)
        assert coverage(local, layout.local, layout.local, layout.radii) < 0.0, g.name
        checked += 1
    assert checked >= (9 if which == 'panda' else 8)


def test_fit_splits_a_bent_link_and_covers_it():
    # an L of two 0.4 m bars, 0.04 m thick: one capsule would hold a 0.4 m square
    bar = np.array([[x, y, z] for x in (0.0, 0.4) for y in (-0.02, 0.02)
                    for z in (-0.02, 0.02)])
    ell = np.vstack([bar, bar[:, [1, 0, 2]] + [0.0, 0.0, 0.0]])
    caps = fit_capsules(ell, None, FitOptions(padding=0.0, volume_ratio=3.0))
    assert len(caps) >= 2
    a = np.array([c.a for c in caps])
    b = np.array([c.b for c in caps])
    assert coverage(ell, a, b, np.array([c.radius for c in caps])) <= 1e-12
    assert max(c.radius for c in caps) < 0.1


def test_cache_returns_the_same_fit(tmp_path, monkeypatch):
    monkeypatch.setenv('DIA10_SHAPE_CACHE', str(tmp_path))
    rng = np.random.default_rng(3)
    points = rng.normal(size=(50, 3)) * [0.2, 0.05, 0.05]
    first = cached_fit(points, None, FitOptions())
    assert len(list(tmp_path.glob('*.json'))) == 1
    second = cached_fit(points, None, FitOptions())
    for x, y in zip(first, second, strict=True):
        np.testing.assert_array_equal(x.a, y.a)
        assert x.radius == y.radius
    cached_fit(points * 1.01, None, FitOptions())  # another mesh: another entry
    assert len(list(tmp_path.glob('*.json'))) == 2


def test_override_file_replaces_a_links_shapes(tmp_path):
    file = tmp_path / 'shapes.yaml'
    file.write_text('panda_hand:\n  - {a: [0, -0.08, 0.05], b: [0, 0.08, 0.05], '
                    'radius: 0.05}\n')
    robot = load_robot(replace(PANDA, shape_overrides=str(file)))
    hand = [s for s in robot.shapes if s.link == 'panda_hand']
    assert len(hand) == 1 and hand[0].radius == 0.05
    assert hand[0].name == 'panda_hand_override_0'
    file.write_text('no_link:\n  - {a: [0, 0, 0], radius: 0.1}\n')
    with pytest.raises(ValueError, match='no_link'):
        load_robot(replace(PANDA, shape_overrides=str(file)))


# goals ----------------------------------------------------------------------------------------
def test_the_start_pose_is_reachable_and_a_far_point_is_not(panda):
    q = np.array(PANDA.start_configuration)
    position, _ = panda.tool_pose(q)
    rotation = panda.compute(q, jacobians=False).tool_rotation
    assert unreachable(panda, q, [position, position + np.array([0.1, 0.0, -0.1])], rotation) == []
    far = unreachable(panda, q, [position + np.array([2.0, 0.0, 0.0])], rotation)
    assert [i for i, *_ in far] == [0] and far[0][1] > 1.0


def test_the_dia10_goal_is_refused_for_the_panda(panda):
    q = np.array(PANDA.start_configuration)
    cfg = ControllerConfig()  # goal_position: the DIA10's p0, 1.3 m up
    with pytest.raises(ValueError, match=r'controller\.goal_position'):
        ReactiveController(panda, cfg, 0.1, q)
    position, _ = panda.tool_pose(q)
    rotation = panda.compute(q, jacobians=False).tool_rotation
    ok = replace(cfg, goal_position=tuple(position),
                 goal_orientation=tuple(matrix_to_quaternion(rotation)))
    assert ReactiveController(panda, ok, 0.1, q).n == 7


def test_load_errors_name_the_parameter(tmp_path, monkeypatch):
    monkeypatch.delenv('ROS_PACKAGE_PATH', raising=False)
    moved = tmp_path / 'panda.urdf'  # the URDF alone: its meshes are not beside it
    moved.write_text(PANDA_URDF.read_text())
    with pytest.raises(ConfigError, match=r"'robot\.package_dirs'.*link0\.stl"):
        load_robot(replace(PANDA, urdf_file=str(moved), package_dirs=()))
    with pytest.raises(ConfigError, match=r"'robot\.urdf_file'"):
        load_robot(replace(PANDA, urdf_file='package://nothing/x.urdf'))
    with pytest.raises(ConfigError, match=r"'robot\.tool_frame'"):
        load_robot(replace(PANDA, tool_frame='no_tool'))
