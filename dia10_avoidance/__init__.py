"""dia10_avoidance: reactive obstacle avoidance for a redundant arm working beside people.

Sub-packages follow shared/design.md: ``core`` (pure maths, no ROS, no clock), ``nodes`` (thin
rclpy nodes), ``sim`` (simulated arm, camera and people) and ``tools`` (command-line tools).
"""

__version__ = '0.1.0'
