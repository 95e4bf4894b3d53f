"""The robot every node builds from the /** robot section: its model and start positions."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dia10_avoidance.core.config.robot import RobotConfig
from dia10_avoidance.core.config.schema import ConfigError
from dia10_avoidance.core.model.kinematics import RobotModel
from dia10_avoidance.core.model.loading import load_robot


def robot_model(robot: RobotConfig) -> RobotModel:
    """The RobotModel of the robot section: its URDF, controlled chain, tool and base frames."""
    return load_robot(robot)


def start_positions(robot: RobotConfig, initial: Sequence[float], section: str) -> np.ndarray:
    """Positions of every robot joint at start (rad): a node's ``initial_positions``, or
    robot.start_configuration when that is empty; ConfigError naming ``section`` when the
    count is not one per robot joint."""
    start = np.array(initial or robot.start_configuration, dtype=float)
    if start.shape[0] != len(robot.joints):
        raise ConfigError('initial_positions', list(initial),
                          f'empty or one value per robot joint ({len(robot.joints)})', section)
    return start
