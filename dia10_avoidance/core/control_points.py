"""The control points of the controller: spheres on the controlled links and the tool.

The spheres are the body filter's layout (:func:`~.body.sphere_layout`, Steps 1-6 of section
V-B) on the shapes of the links that a controlled joint moves: a link L_j of length l and
radius r carries n_p = l / d + 1 centres, r_s^2 = (d/2)^2 + r^2, and distances are measured
from the sphere surface, eta' = eta - r_s (Step 6).

Per cycle :meth:`ControlPoints.evaluate` runs Pinocchio once (joint Jacobians, the tool
frame) and returns a :class:`ControlFrame` with the tool pose, the tool Jacobian J (6 x n,
eq. 4) and the sphere centres. The gradient of a distance eta = ||c - o|| from an obstacle
point o to a centre c fixed on link j is grad eta = J_c^T n with n = (c - o) / ||c - o|| and
J_c the point Jacobian (:meth:`KinematicState.point_jacobians`). It is evaluated without
forming J_c: in Pinocchio's WORLD convention a joint column [v; w] moves a point p at
v + w x p, so J_c^T n = mask_j * (V^T n + W^T (p x n)), mask_j the joints supporting link j.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .body import SphereLayout, sphere_layout
from .kinematics import RobotModel

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class ControlFrame:
    """Kinematics of the control points at one configuration."""

    q: np.ndarray  # (nq,) full configuration
    tool_position: np.ndarray  # (3,)
    tool_rotation: np.ndarray  # (3, 3)
    jacobian: np.ndarray  # (6, n) eq. (4), LOCAL_WORLD_ALIGNED
    centres: np.ndarray  # (m, 3) sphere centres, base frame
    _world_jacobian: np.ndarray  # (6, n) WORLD-frame joint columns
    _mask: np.ndarray  # (m, n) 1 where column c moves sphere k

    def distance_gradients(self, spheres: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """grad eta = J_c^T n (k x n) for the spheres ``spheres`` and unit normals (k x 3)."""
        p = self.centres[spheres]
        n = normals
        # [n, p x n] (k x 6) times the 6 x n WORLD columns: one product (np.cross and two
        # products cost more than the rest together).
        g = np.empty((n.shape[0], 6))
        g[:, :3] = n
        np.subtract(p[:, _YZX] * n[:, _ZXY], p[:, _ZXY] * n[:, _YZX], out=g[:, 3:])
        return self._mask[spheres] * np.dot(g, self._world_jacobian)


_YZX = np.array([1, 2, 0])
_ZXY = np.array([2, 0, 1])


class ControlPoints:
    """Control spheres of the controlled links and the per-cycle kinematics."""

    def __init__(self, robot: RobotModel, spacing: float) -> None:
        self.robot = robot
        self.model = robot.model
        self.data = robot.model.createData()  # a work area of our own
        # Every link a controlled joint moves: the controlled arm's, and the other arm's too
        # (the torso joint carries it). An uncontrolled link that moves with the torso must
        # be watched, or a self-motion or evasion could swing it into a person.
        controlled = {int(j) for j in robot.controlled_pin_joints}
        shapes = [s for s in robot.shapes
                  if controlled & {int(j) for j in self.model.supports[s.joint]}]
        self.shapes = tuple(shapes)
        self.layout: SphereLayout = sphere_layout(shapes, spacing)
        self.radii = self.layout.radii
        joints = self.layout.joints
        # mask[k, c] = 1 if controlled joint c supports the joint moving sphere k.
        supports = [set(self.model.supports[int(j)]) for j in joints]
        self._mask = np.array([[1.0 if int(c) in sup else 0.0
                                for c in robot.controlled_pin_joints] for sup in supports])
        self._mask.setflags(write=False)
        # Spheres grouped by link (the shape they come from), padded with -1, for the
        # link-obstacle distance eta_L,O = min over the link's spheres (eq. 16).
        index = self.layout.shape_index
        groups = [np.flatnonzero(index == i) for i in range(len(shapes))]
        width = max(len(g) for g in groups)
        self.link_groups = np.full((len(groups), width), -1, dtype=int)
        for i, g in enumerate(groups):
            self.link_groups[i, :len(g)] = g
        # The same, padded with the group's first sphere instead of -1: a minimum over a
        # row is unchanged and needs no padding row (link_repulsion.py).
        self.link_groups_filled = np.where(self.link_groups < 0, self.link_groups[:, :1],
                                           self.link_groups)
        self.link_names = tuple(s.link for s in shapes)
        # Per cycle only the placements of the joints that carry spheres are read.
        self._joints, self._joint_of = np.unique(self.layout.joints, return_inverse=True)
        self._joint_list = [int(j) for j in self._joints]
        self._local = np.ascontiguousarray(self.layout.local, dtype=float)
        # The controlled velocity columns: a slice when contiguous (cheaper than an index).
        v = np.asarray(robot.ctrl_v)
        contiguous = v.size > 0 and np.array_equal(v, np.arange(v[0], v[0] + v.size))
        self._columns = slice(int(v[0]), int(v[0]) + v.size) if contiguous else v

    def __len__(self) -> int:
        return len(self.layout)

    def evaluate(self, q: np.ndarray) -> ControlFrame:
        """Tool pose, J and sphere centres at the full configuration ``q`` (nq,)."""
        model, data, robot = self.model, self.data, self.robot
        q = np.asarray(q, dtype=float)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacement(model, data, robot.tool_frame_id)
        tool = data.oMf[robot.tool_frame_id]
        cols = self._columns
        jac = pin.getFrameJacobian(model, data, robot.tool_frame_id, _LWA)[:, cols]
        world = data.J[:, cols].copy()  # Pinocchio's own buffer: copied
        # One 4 x 4 per sphere-carrying joint (far cheaper than .rotation and .translation).
        placements = data.oMi.tolist()
        h = np.array([placements[j].homogeneous for j in self._joint_list])[self._joint_of]
        centres = np.einsum('kij,kj->ki', h[:, :3, :3], self._local) + h[:, :3, 3]
        tool_h = tool.homogeneous
        return ControlFrame(q, tool_h[:3, 3], tool_h[:3, :3], jac, centres, world,
                            self._mask)
