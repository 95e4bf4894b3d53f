"""Thin rclpy nodes: parameters -> core objects, messages <-> numpy arrays.

One Node subclass per file; files starting with an underscore are shared helpers.
"""
