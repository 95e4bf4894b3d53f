"""Pure maths and logic: numpy, Pinocchio and scipy in, numpy out.

Nothing in this package imports rclpy or reads a clock: time comes in as an argument.
"""
