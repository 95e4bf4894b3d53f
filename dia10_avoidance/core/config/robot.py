"""The robot-wide configuration shared by every node (the ``/**`` section of a profile)."""

from __future__ import annotations

from dataclasses import dataclass

from dia10_avoidance.core.config.schema import ConfigError, param

DIA10_JOINTS = (
    'torso_joint_b1',
    'arm_left_joint_1_s', 'arm_left_joint_2_l', 'arm_left_joint_3_e', 'arm_left_joint_4_u',
    'arm_left_joint_5_r', 'arm_left_joint_6_b', 'arm_left_joint_7_t',
    'arm_right_joint_1_s', 'arm_right_joint_2_l', 'arm_right_joint_3_e', 'arm_right_joint_4_u',
    'arm_right_joint_5_r', 'arm_right_joint_6_b', 'arm_right_joint_7_t',
)
DIA10_CONTROLLED = DIA10_JOINTS[:8]

# q0 of Experiment 1: the tool at p0 = [0.816, 0.656, 1.337] m with R0 = I (test_kinematics
# checks it); the right arm parked down beside the torso.
DIA10_START = (
    -1.011403867, 0.667953193, 0.55403575, -0.532525326, 0.746978893, -0.211271758,
    -1.189476527, 0.815239505,
    0.0, 1.4, 0.0, 1.0, 0.0, 0.5, 0.0,
)


@dataclass(frozen=True)
class RobotConfig:
    """Which robot, which joints are controlled, and where it starts."""

    urdf_file: str = param(
        'package://dia10_avoidance/urdf/dia10.urdf',
        'URDF of the robot (package:// URI or path); ignored when robot_description is set')
    robot_description: str = param(
        '', 'URDF XML of the robot; when not empty it is used instead of urdf_file')
    package_dirs: tuple[str, ...] = param(
        (), 'folders searched for package:// URIs (a folder holding <pkg>/ or named <pkg>), '
        'before ROS_PACKAGE_PATH, the ament index and the URDF folder')
    base_frame: str = param(
        'base_link', 'base frame of the robot, fixed to the world; every output is in it')
    tool_frame: str = param('tool0', 'frame of the controlled end effector')
    joints: tuple[str, ...] = param(
        DIA10_JOINTS, 'every robot joint, in the order joint_states are published',
        min_length=1)
    controlled_joints: tuple[str, ...] = param(
        DIA10_CONTROLLED, 'the controlled chain (n joints, eq. 1), in command order',
        min_length=1)
    locked_joints: tuple[str, ...] = param(
        (), 'URDF joints not in robot.joints held at locked_positions (any type); every '
        'other URDF joint not in robot.joints is held at 0 (clipped to its limits), a mimic '
        'joint at multiplier * its master + offset')
    locked_positions: tuple[float, ...] = param(
        (), 'positions of locked_joints, in that order', unit='rad or m')
    shape_overrides: str = param(
        '', 'YAML file of hand-made capsules per link, in the link frame '
        "({link: [{a: [x, y, z], b: [x, y, z], radius: r}]}); they replace that link's "
        'collision geometry')
    shape_padding: float = param(
        0.01, 'margin added to the capsules fitted to meshes and boxes (URDF cylinders, '
        'capsules and spheres are kept as they are)', low=0.0, high=0.2, unit='m')
    shape_volume_ratio: float = param(
        1.6, 'meshes are split into more capsules while their volume exceeds this times the '
        "convex hull's", low=1.0, high=100.0)
    shape_max_pieces: int = param(6, 'most capsules fitted to one mesh or box', low=1,
                                  high=64)
    start_configuration: tuple[float, ...] = param(
        DIA10_START, 'start position of every joint, in the order of joints', unit='rad')
    sphere_spacing: float = param(
        0.1, 'largest distance d between sphere centres along a link (Step 3: '
        'lambda = ceil(l / sphere_spacing), d = l / lambda)', low=0.01, high=1.0, unit='m')

    def validate(self) -> None:
        if len(set(self.joints)) != len(self.joints):
            raise ConfigError('joints', list(self.joints), 'names must not repeat')
        missing = [j for j in self.controlled_joints if j not in self.joints]
        if missing:
            raise ConfigError('controlled_joints', list(self.controlled_joints),
                              f'every name must be in robot.joints; missing: {missing}')
        if len(set(self.controlled_joints)) != len(self.controlled_joints):
            raise ConfigError('controlled_joints', list(self.controlled_joints),
                              'names must not repeat')
        clash = [j for j in self.locked_joints if j in self.joints]
        if clash:
            raise ConfigError('locked_joints', list(self.locked_joints),
                              f'joints not in robot.joints; in it: {clash}')
        if len(self.locked_positions) != len(self.locked_joints):
            raise ConfigError('locked_positions', list(self.locked_positions),
                              f'one value per locked joint ({len(self.locked_joints)} values)')
        if len(self.start_configuration) != len(self.joints):
            raise ConfigError('start_configuration', list(self.start_configuration),
                              f'one value per joint ({len(self.joints)} values)')
