"""Configuration profiles: params-file YAML -> validated, frozen dataclasses.

A profile (``config/<profile>.yaml``) is a ROS 2 ``--params-file``: the robot-wide
:class:`RobotConfig` under ``/**`` (so every node gets it) as the nested ``robot`` group,
and one section per node under the node's name, each holding ``ros__parameters``.

:func:`load_profile` is the ROS-free loader used by the tools and the tests; the nodes
declare the same schemas as ROS parameters (``nodes/_params.py``) and end in the same
:func:`dia10_avoidance.core.config.schema.build`, so both report errors the same way. A section
schema lives beside the code that uses it; :data:`SECTIONS` maps node names to them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
import xml.etree.ElementTree as ET

import yaml

from dia10_avoidance.core.config.inputs import InputsConfig
from dia10_avoidance.core.config.resources import resolve
from dia10_avoidance.core.config.robot import RobotConfig
from dia10_avoidance.core.config.schema import ConfigError, build, flatten_mapping

WILDCARD = '/**'
ROS_BUILTINS = ('use_sim_time', 'start_type_description_service')  # rclpy's own parameters


def _sections() -> dict[str, type]:
    """Node name -> section schema. Imported lazily so each schema stays with its code."""
    from dia10_avoidance.core.config import sections as section_registry

    return dict(section_registry.SECTIONS)


@dataclass(frozen=True)
class Profile:
    """A loaded, validated profile: the robot section and one section per node."""

    path: str
    robot: RobotConfig
    sections: Mapping[str, Any] = field(default_factory=dict)

    def __getitem__(self, node: str) -> Any:
        return self.sections[node]


def urdf_xml(robot: RobotConfig) -> str:
    """The URDF text of a robot configuration (robot_description wins over urdf_file)."""
    if robot.robot_description.strip():
        return robot.robot_description
    return resolve(robot.urdf_file, robot.package_dirs).read_text(encoding='utf-8')


def urdf_joint_limits(xml: str) -> dict[str, tuple[float, float]]:
    """Movable joints of a URDF and their position limits (no kinematics library needed)."""
    root = ET.fromstring(xml)
    out = {}
    for joint in root.iter('joint'):
        if joint.get('type') in ('revolute', 'prismatic'):
            limit = joint.find('limit')
            lo = float(limit.get('lower', '-inf')) if limit is not None else float('-inf')
            hi = float(limit.get('upper', 'inf')) if limit is not None else float('inf')
            out[joint.get('name')] = (lo, hi)
        elif joint.get('type') == 'continuous':
            out[joint.get('name')] = (float('-inf'), float('inf'))
    return out


def check_robot_against_urdf(robot: RobotConfig) -> None:
    """Every configured joint exists in the URDF and the start configuration is in limits."""
    try:
        xml = urdf_xml(robot)
    except FileNotFoundError as exc:
        raise ConfigError('robot.urdf_file', robot.urdf_file, str(exc)) from None
    try:
        limits = urdf_joint_limits(xml)
    except ET.ParseError as exc:
        raise ConfigError('robot.urdf_file', robot.urdf_file, f'valid URDF XML ({exc})') from None
    missing = [j for j in robot.joints if j not in limits]
    if missing:
        raise ConfigError('robot.joints', list(robot.joints),
                          f'joints of the URDF; not in it: {missing}')
    for name, value in zip(robot.joints, robot.start_configuration, strict=True):
        lo, hi = limits[name]
        if not lo <= value <= hi:
            raise ConfigError('robot.start_configuration', list(robot.start_configuration),
                              f'{name} = {value} must be in [{lo:.4f}, {hi:.4f}] rad')


def build_robot(values: Mapping[str, Any], check_urdf: bool = True) -> RobotConfig:
    """Validate the flat ``robot.*`` values of a profile (keys without the prefix)."""
    robot = build(RobotConfig, values, 'robot')
    if check_urdf:
        check_robot_against_urdf(robot)
    return robot


def read_params_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a params file into {node name: flat dotted parameters}."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text(encoding='utf-8'))
    except yaml.YAMLError as exc:
        raise ConfigError('<file>', str(path), f'valid YAML ({exc})') from None
    return params_from_document(doc, str(path))


def params_from_document(doc: Any, source: str = '<document>') -> dict[str, dict[str, Any]]:
    """A parsed params-file document -> {node name: flat dotted parameters}."""
    if not isinstance(doc, Mapping):
        raise ConfigError('<file>', source, 'a mapping of node names to ros__parameters')
    out: dict[str, dict[str, Any]] = {}
    for node, body in doc.items():
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'}:
            raise ConfigError(str(node), body, 'a mapping with only the key ros__parameters')
        params = body['ros__parameters'] or {}
        if not isinstance(params, Mapping):
            raise ConfigError(f'{node}.ros__parameters', params, 'a mapping of parameters')
        out[str(node).lstrip('/')] = flatten_mapping(params)
    return out


def split_robot(flat: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Separate ``robot.*`` parameters from a node's own ones."""
    robot = {k[len('robot.'):]: v for k, v in flat.items() if k.startswith('robot.')}
    own = {k: v for k, v in flat.items() if not k.startswith('robot.')}
    return robot, own


def _check_inputs(flat: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check the ``inputs.*`` parameters every node takes (core/config/inputs.py); returns
    the other parameters."""
    inputs = {k[len('inputs.'):]: v for k, v in flat.items() if k.startswith('inputs.')}
    build(InputsConfig, inputs, f'{where.lstrip("/")}.inputs')
    return {k: v for k, v in flat.items() if not k.startswith('inputs.')}


def load_profile(path: str | Path, check_urdf: bool = True) -> Profile:
    """Load and validate a whole profile; raises ConfigError naming the first bad value."""
    path = resolve(path)
    return profile_from_params(read_params_file(path), str(path), check_urdf)


def profile_from_params(raw: Mapping[str, Mapping[str, Any]], path: str = '<document>',
                        check_urdf: bool = True) -> Profile:
    """Validate {node name: flat parameters} (:func:`read_params_file`) into a Profile."""
    raw = {node: dict(flat) for node, flat in raw.items()}
    sections = _sections()
    common = raw.pop(WILDCARD.lstrip('/'), {})
    robot_common, rest = split_robot(common)
    rest = _check_inputs(rest, WILDCARD)
    if rest:
        key = sorted(rest)[0]
        raise ConfigError(key, rest[key], 'only robot.* parameters belong under /**')
    robot = build_robot(robot_common, check_urdf)
    built: dict[str, Any] = {}
    for node, flat in raw.items():
        if node not in sections:
            raise ConfigError(node, '<section>',
                              'a node of this package: ' + ', '.join(sorted(sections)))
        robot_override, own = split_robot(flat)
        own = _check_inputs(own, node)
        # every rclpy node declares these itself (a bag replay runs on its /clock)
        own = {k: v for k, v in own.items() if k not in ROS_BUILTINS}
        if robot_override:
            key = sorted(robot_override)[0]
            raise ConfigError(f'robot.{key}', robot_override[key],
                              'robot.* parameters belong under /** so every node agrees')
        built[node] = build(sections[node], own, node)
    return Profile(str(path), robot, built)


def load_section(path: str | Path, node: str, check_urdf: bool = True) -> tuple[RobotConfig, Any]:
    """The robot section and one node's section of a profile (defaults when absent)."""
    profile = load_profile(path, check_urdf)
    sections = _sections()
    if node not in sections:
        raise ConfigError(node, '<section>', 'a node of this package: '
                          + ', '.join(sorted(sections)))
    return profile.robot, profile.sections.get(node) or build(sections[node], {}, node)
