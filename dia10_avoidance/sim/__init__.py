"""Simulation: the simulated arm, the simulated Kinect (ray casting), people, scenarios."""
