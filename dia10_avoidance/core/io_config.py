"""Parameters of the robot I/O nodes: hsc_bridge, mock_nx100 and mock_robot."""

from __future__ import annotations

from dataclasses import dataclass

from .params import param


@dataclass(frozen=True)
class MockRobotConfig:
    """The ROS-level simulated arm: integrates theta_dot = u (eq. 1) for the controlled joints
    and holds the others at their start positions."""

    rate_hz: float = param(500.0, 'integration and joint_states rate', low=10.0,
                           high=2000.0, unit='Hz')
    command_topic: str = param('forward_velocity_controller/commands',
                               'joint velocity command (std_msgs/Float64MultiArray, rad/s, '
                               'robot.controlled_joints order)')
    joint_states_topic: str = param('joint_states', 'published joint states (all joints)')
    watchdog_cycles: int = param(3, 'cycles without a valid command before ramping to rest',
                                 low=1, high=1000)
    max_deceleration: float = param(5.0, 'deceleration of the watchdog ramp to rest',
                                    low=0.0, low_open=True, high=100.0, unit='rad/s^2')
    initial_positions: tuple[float, ...] = param(
        (), 'start positions overriding robot.start_configuration (empty: use it), '
        'in robot.joints order', unit='rad')
