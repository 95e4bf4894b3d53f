"""The robot model of a profile's robot section, for any arm described by a URDF.

1. The URDF: ``robot_description`` or ``urdf_file`` (a path or a ``package://`` URI); the
   collision meshes' ``package://`` and relative file names are resolved
   (:func:`~dia10_avoidance.core.config.resources.resolve`: this package,
   ``robot.package_dirs``, ``ROS_PACKAGE_PATH``, the ament index, the URDF's folder), with
   an error naming every place searched.
2. Locked joints: the URDF joints not in ``robot.joints`` are removed by Pinocchio's
   ``buildReducedModel`` at fixed positions (``robot.locked_joints`` / ``locked_positions``;
   otherwise 0 clipped to the limits, a mimic joint multiplier * its master + offset), so
   prismatic fingers, mimic, continuous and planar joints cost nothing per cycle and the
   kinematics of the remaining (revolute) joints compile. Their links stay in the body.
3. The base frame: it must exist and be fixed to the world; when it is not the URDF's root
   the model is re-expressed in it (the world frame of the model becomes the base frame),
   so every output is in the base frame.
4. The collision geometry as link shapes (:mod:`.collision_shapes`).
"""

from __future__ import annotations

from pathlib import Path
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin

from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.robot import RobotConfig
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.model.collision_shapes import link_shapes, read_overrides
from dia10_avoidance.core.model.kinematics import RobotModel
from dia10_avoidance.core.model.shape_fit import FitOptions


def urdf_source(robot: RobotConfig) -> tuple[str, Path | None]:
    """The URDF text and the file it came from (None for ``robot_description``)."""
    if robot.robot_description.strip():
        return robot.robot_description, None
    path = resolve(robot.urdf_file, robot.package_dirs)
    return path.read_text(encoding='utf-8'), path


def resolve_meshes(xml: str, package_dirs=(), near: Path | None = None) -> str:
    """The URDF with every collision mesh file name made an absolute path (unchanged when
    it has no collision meshes). FileNotFoundError names the mesh and what was searched."""
    root = ET.fromstring(xml)
    meshes = [m for c in root.iter('collision') for m in c.iter('mesh')]
    if not meshes:
        return xml
    for mesh in meshes:
        name = mesh.get('filename', '')
        try:
            mesh.set('filename', str(resolve(name, package_dirs, near).resolve()))
        except FileNotFoundError as exc:
            raise FileNotFoundError(f'collision mesh {name!r}: {exc}') from None
    return ET.tostring(root, encoding='unicode')


def mimic_relations(xml: str) -> dict[str, tuple[str, float, float]]:
    """{mimic joint: (master, multiplier, offset)} of a URDF."""
    out = {}
    for joint in ET.fromstring(xml).iter('joint'):
        mimic = joint.find('mimic')
        if mimic is not None:
            out[joint.get('name')] = (mimic.get('joint'), float(mimic.get('multiplier', 1.0)),
                                      float(mimic.get('offset', 0.0)))
    return out


def locked_configuration(model: pin.Model, robot: RobotConfig,
                         mimic: dict[str, tuple[str, float, float]]) -> tuple[list, np.ndarray]:
    """The Pinocchio ids of the joints to lock and the configuration they are locked at."""
    names = [model.names[j] for j in range(1, model.njoints)]
    unknown = [j for j in robot.locked_joints if j not in names]
    if unknown:
        raise ValueError(f'robot.locked_joints not in the URDF: {unknown}; URDF has {names}')
    values = dict(zip(robot.locked_joints, robot.locked_positions, strict=True))
    for joint, (master, mult, offset) in mimic.items():
        if joint not in values and master in values:
            values[joint] = mult * values[master] + offset
    q = pin.neutral(model)
    locked = []
    for j in range(1, model.njoints):
        name = model.names[j]
        joint = model.joints[j]
        if name in robot.joints:
            if joint.nq != 1 or joint.nv != 1:
                raise ValueError(
                    f'joint {name!r} ({joint.shortname()}) has {joint.nq} coordinates: only '
                    'revolute and prismatic joints can be in robot.joints; lock it (leave it '
                    'out of robot.joints)')
            continue
        locked.append(j)
        value = values.get(name, 0.0)
        if joint.nq == 1:
            lo = model.lowerPositionLimit[joint.idx_q]
            hi = model.upperPositionLimit[joint.idx_q]
            q[joint.idx_q] = min(max(value, lo), hi)
        elif joint.nq == 2 and joint.nv == 1:  # continuous: (cos, sin)
            q[joint.idx_q:joint.idx_q + 2] = (np.cos(value), np.sin(value))
    return locked, q


def rebase(model: pin.Model, collision: pin.GeometryModel, base_frame: str) -> None:
    """Re-express the model in ``base_frame`` (in place): ValueError when it is missing or
    moves with a joint."""
    if not model.existFrame(base_frame):
        frames = sorted({model.frames[i].name for i in range(model.nframes)})
        raise ValueError(f'base frame {base_frame!r} not in the URDF; frames: {frames}')
    frame = model.frames[model.getFrameId(base_frame)]
    if frame.parentJoint != 0:
        raise ValueError(f'base frame {base_frame!r} moves with joint '
                         f'{model.names[frame.parentJoint]!r}: it must be fixed to the world')
    world_base = pin.SE3(frame.placement)
    if world_base.isIdentity(0.0):
        return
    inverse = world_base.inverse()
    for j in range(1, model.njoints):
        if model.parents[j] == 0:
            model.jointPlacements[j] = inverse * model.jointPlacements[j]
    for i in range(model.nframes):
        if model.frames[i].parentJoint == 0:
            model.frames[i].placement = inverse * model.frames[i].placement
    for g in collision.geometryObjects:
        if g.parentJoint == 0:
            g.placement = inverse * g.placement


def fit_options(robot: RobotConfig) -> FitOptions:
    return FitOptions(robot.shape_padding, robot.shape_volume_ratio, robot.shape_max_pieces)


def load_robot(robot: RobotConfig) -> RobotModel:
    """The :class:`RobotModel` of a robot section (steps 1-4 of the module docstring).

    Raises ConfigError (a ValueError) naming the parameter at fault: robot.urdf_file (not
    found), robot.package_dirs (a mesh not found), robot.joints / robot.locked_joints,
    robot.base_frame, robot.tool_frame, robot.shape_overrides.
    """
    def fail(name: str, value, exc: Exception) -> ConfigError:
        return ConfigError(name, value, str(exc), 'robot')

    try:
        xml, path = urdf_source(robot)
    except FileNotFoundError as exc:
        raise fail('urdf_file', robot.urdf_file, exc) from None
    near = path.parent if path is not None else None
    try:
        xml = resolve_meshes(xml, robot.package_dirs, near)
    except FileNotFoundError as exc:
        raise fail('package_dirs', list(robot.package_dirs), exc) from None
    model = pin.buildModelFromXML(xml)
    collision = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
    try:
        locked, q_locked = locked_configuration(model, robot, mimic_relations(xml))
    except ValueError as exc:
        raise fail('locked_joints' if 'locked' in str(exc) else 'joints',
                   list(robot.locked_joints) if 'locked' in str(exc) else list(robot.joints),
                   exc) from None
    if locked:
        model, collision = pin.buildReducedModel(model, collision, locked, q_locked)
    try:
        rebase(model, collision, robot.base_frame)
    except ValueError as exc:
        raise fail('base_frame', robot.base_frame, exc) from None
    overrides = None
    try:
        if robot.shape_overrides:
            overrides = read_overrides(resolve(robot.shape_overrides, robot.package_dirs,
                                               near))
        shapes, _ = link_shapes(model, collision, fit_options(robot), overrides)
    except (FileNotFoundError, ValueError) as exc:
        raise fail('shape_overrides', robot.shape_overrides, exc) from None
    try:
        return RobotModel(model, collision, robot.controlled_joints, robot.tool_frame,
                          robot.base_frame, shapes=shapes)
    except ValueError as exc:
        name = 'tool_frame' if 'tool frame' in str(exc) else 'controlled_joints'
        raise fail(name, getattr(robot, name), exc) from None
