"""Whether goal poses are within the arm's reach, checked once at start-up.

A goal is reachable when the damped least-squares inverse kinematics
(:func:`~.kinematics.solve_ik`, from the start configuration, inside the joint limits)
brings the tool within ``position_tolerance`` of the position and ``angle_tolerance`` of
the orientation. A goal out of reach would otherwise hold the arm at a joint limit or near
a singularity for the whole run.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dia10_avoidance.core.model.kinematics import RobotModel, rotation_error, solve_ik


def unreachable(robot: RobotModel, q_start: np.ndarray, positions: Sequence[Sequence[float]],
                rotation: np.ndarray, position_tolerance: float = 0.01,
                angle_tolerance: float = 0.05) -> list[tuple[int, float, float]]:
    """(index, position error m, angle error rad) of every goal the IK cannot reach."""
    out = []
    q = np.asarray(q_start, dtype=float)
    for i, p in enumerate(positions):
        p = np.asarray(p, dtype=float)
        q_ik, _ = solve_ik(robot, p, rotation, q, iterations=300, tolerance=1e-6)
        position, _ = robot.tool_pose(q_ik)
        state = robot.compute(q_ik, jacobians=False)
        e_p = float(np.linalg.norm(position - p))
        e_o = rotation_error(state.tool_rotation, rotation)
        if e_p > position_tolerance or e_o > angle_tolerance:
            out.append((i, e_p, e_o))
    return out
