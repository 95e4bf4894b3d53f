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

``evaluate(q, kernel=True)`` (the controller's loop, where numba is installed) computes the
same in one compiled call for a model of revolute joints (the DIA10's): the placements
oMi = oMi_parent jointPlacement R(axis, q) as Pinocchio composes them, the WORLD joint
columns [p x w; w] (w = R axis, p the joint's origin), the tool's LOCAL_WORLD_ALIGNED
columns [v + w x p_tool; w] of the joints supporting it, and the sphere centres; Pinocchio
is the reference (tested to 1e-12). Pinocchio's Python calls and the 4 x 4 per joint cost
about 30 us a cycle, the kernel about 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from dia10_avoidance.core.control.compiled import AVAILABLE as KERNEL_AVAILABLE
from dia10_avoidance.core.control.compiled import compiled
from dia10_avoidance.core.model.body import SphereLayout, sphere_layout
from dia10_avoidance.core.model.kinematics import RobotModel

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

    @property
    def world_jacobian(self) -> np.ndarray:
        """(6, n) the joint columns in the WORLD frame (what distance_gradients uses)."""
        return self._world_jacobian

    @property
    def support_mask(self) -> np.ndarray:
        """(m, n) 1 where controlled joint c moves sphere k."""
        return self._mask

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
        # Every link a controlled joint moves, on the tool's chain or not (another arm or a
        # head carried by a controlled joint): a self-motion or evasion could swing it into
        # a person, so it is watched.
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
        # The arm's own spheres: on the chain from the base to the tool, and moved by some
        # controlled joint (not on the axis of every joint that moves them, as a column
        # turning in place). The tool giving way moves these; spheres off the chain (another
        # arm, a head) are left to the null space.
        self.arm_spheres = _tool_chain_spheres(robot, self.layout)
        self.arm_spheres.setflags(write=False)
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

        self._chain = (_revolute_chain(self.model, robot, self.layout.joints)
                       if KERNEL_AVAILABLE else None)

    def __len__(self) -> int:
        return len(self.layout)

    @property
    def kernel_supported(self) -> bool:
        """Whether ``evaluate(q, kernel=True)`` runs the compiled kinematics (numba is
        installed and every joint is revolute with one coordinate)."""
        return self._chain is not None

    def evaluate(self, q: np.ndarray, kernel: bool = False) -> ControlFrame:
        """Tool pose, J and sphere centres at the full configuration ``q`` (nq,); by the
        compiled kinematics when ``kernel`` and :attr:`kernel_supported`, else Pinocchio."""
        model, data, robot = self.model, self.data, self.robot
        q = np.asarray(q, dtype=float)
        if kernel and self._chain is not None:
            c = self._chain
            tool_p, tool_r, jac, centres, world = _kinematics(
                q, c.parents, c.idx_q, c.axes, c.rotations, c.translations, c.tool_joint,
                c.tool_rotation, c.tool_translation, c.tool_supported, c.columns,
                c.sphere_joints, self._local)
            return ControlFrame(q, tool_p, tool_r, jac, centres, world, self._mask)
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


def _tool_chain_spheres(robot: RobotModel, layout: SphereLayout) -> np.ndarray:
    """(m,) bool: spheres on the tool's chain that a controlled joint moves, judged by their
    point Jacobians at the middle of the joint ranges and at the neutral configuration."""
    model = robot.model
    chain = {int(j) for j in model.supports[int(model.frames[robot.tool_frame_id].parentJoint)]}
    on_chain = np.array([int(j) in chain for j in layout.joints], dtype=bool)
    moving = np.zeros(len(layout), dtype=bool)
    middle = robot.neutral()
    lo, hi = robot.theta_lower, robot.theta_upper
    finite = np.isfinite(lo) & np.isfinite(hi)
    mid = np.where(finite, 0.5 * (lo + hi), 0.0)
    for q in (robot.with_controlled(middle, mid), middle):
        state = robot.compute(q)
        speeds = np.abs(state.point_jacobians(layout.joints, layout.local)).max(axis=(1, 2))
        moving |= speeds > 1e-9
    return on_chain & moving


@dataclass(frozen=True)
class _Chain:
    """The model's fixed data for the compiled kinematics (joint 0 is the universe)."""

    parents: np.ndarray  # (J,) parent joint
    idx_q: np.ndarray  # (J,) the joint's coordinate in q (-1: the universe)
    axes: np.ndarray  # (J, 3) rotation axis in the joint frame
    rotations: np.ndarray  # (J, 3, 3) jointPlacement
    translations: np.ndarray  # (J, 3)
    tool_joint: int
    tool_rotation: np.ndarray  # (3, 3) the tool frame in its joint's frame
    tool_translation: np.ndarray  # (3,)
    tool_supported: np.ndarray  # (n,) bool: controlled column c moves the tool
    columns: np.ndarray  # (n,) the joint of each controlled velocity column
    sphere_joints: np.ndarray  # (m,) the joint moving each sphere


_AXES = {'JointModelRX': (1.0, 0.0, 0.0), 'JointModelRY': (0.0, 1.0, 0.0),
         'JointModelRZ': (0.0, 0.0, 1.0)}


def _revolute_chain(model, robot: RobotModel, sphere_joints: np.ndarray) -> _Chain | None:
    """The :class:`_Chain` of ``model``, None if a joint is not revolute (nq = nv = 1)."""
    count = model.njoints
    axes = np.zeros((count, 3))
    idx_q = np.full(count, -1, dtype=np.int64)
    by_v = {}
    for j in range(1, count):
        joint = model.joints[j]
        name = joint.shortname()
        if joint.nq != 1 or joint.nv != 1:
            return None
        if name in _AXES:
            axes[j] = _AXES[name]
        elif name == 'JointModelRevoluteUnaligned':
            axes[j] = np.asarray(joint.extract().axis, dtype=float)
        else:
            return None
        idx_q[j] = joint.idx_q
        by_v[joint.idx_v] = j
    rotations = np.array([np.asarray(m.rotation) for m in model.jointPlacements])
    translations = np.array([np.asarray(m.translation) for m in model.jointPlacements])
    frame = model.frames[robot.tool_frame_id]
    tool_joint = int(frame.parentJoint)
    columns = np.array([by_v[int(v)] for v in np.asarray(robot.ctrl_v)], dtype=np.int64)
    supports = {int(j) for j in model.supports[tool_joint]}
    return _Chain(np.array([int(p) for p in model.parents], dtype=np.int64), idx_q, axes,
                  np.ascontiguousarray(rotations), np.ascontiguousarray(translations),
                  tool_joint, np.array(frame.placement.rotation, dtype=float),
                  np.array(frame.placement.translation, dtype=float),
                  np.array([int(c) in supports for c in columns]), columns,
                  np.asarray(sphere_joints, dtype=np.int64))


@compiled
def _compose(r_parent, p_parent, r_placement, p_placement, r_joint, r_out,
             p_out):  # pragma: no cover - compiled
    """r_out = r_parent (r_placement r_joint), p_out = r_parent p_placement + p_parent."""
    local = np.empty((3, 3))
    for i in range(3):
        for k in range(3):
            local[i, k] = (r_placement[i, 0] * r_joint[0, k] + r_placement[i, 1] * r_joint[1, k]
                           + r_placement[i, 2] * r_joint[2, k])
    for i in range(3):
        for k in range(3):
            r_out[i, k] = (r_parent[i, 0] * local[0, k] + r_parent[i, 1] * local[1, k]
                           + r_parent[i, 2] * local[2, k])
        p_out[i] = (r_parent[i, 0] * p_placement[0] + r_parent[i, 1] * p_placement[1]
                    + r_parent[i, 2] * p_placement[2]) + p_parent[i]


@compiled
def _kinematics(q, parents, idx_q, axes, rotations, translations, tool_joint, tool_rotation,
                tool_translation, tool_supported, columns, sphere_joints,
                local):  # pragma: no cover - compiled
    """Pinocchio's computeJointJacobians, the tool frame's placement and LOCAL_WORLD_ALIGNED
    Jacobian, and the sphere centres, for revolute joints (the module docstring)."""
    count = parents.shape[0]
    rot = np.empty((count, 3, 3))
    pos = np.empty((count, 3))
    rot[0] = np.eye(3)
    pos[0] = 0.0
    joint = np.empty((3, 3))
    for j in range(1, count):  # oMi = oMi[parent] * (jointPlacement * R(axis, q))
        angle = q[idx_q[j]]
        c, s = np.cos(angle), np.sin(angle)
        x, y, z = axes[j, 0], axes[j, 1], axes[j, 2]
        t = 1.0 - c  # Rodrigues: exact for the unit axes of RX, RY, RZ
        joint[0, 0] = c + x * x * t
        joint[0, 1] = x * y * t - z * s
        joint[0, 2] = x * z * t + y * s
        joint[1, 0] = y * x * t + z * s
        joint[1, 1] = c + y * y * t
        joint[1, 2] = y * z * t - x * s
        joint[2, 0] = z * x * t - y * s
        joint[2, 1] = z * y * t + x * s
        joint[2, 2] = c + z * z * t
        p = parents[j]
        _compose(rot[p], pos[p], rotations[j], translations[j], joint, rot[j], pos[j])
    n = columns.shape[0]
    world = np.empty((6, n))
    tool_r = np.empty((3, 3))
    tool_p = np.empty(3)
    _compose(rot[tool_joint], pos[tool_joint], tool_rotation, tool_translation, np.eye(3),
             tool_r, tool_p)
    jac = np.zeros((6, n))
    w = np.empty(3)
    for col in range(n):
        j = columns[col]
        for i in range(3):
            w[i] = (rot[j, i, 0] * axes[j, 0] + rot[j, i, 1] * axes[j, 1]
                    + rot[j, i, 2] * axes[j, 2])
        o = pos[j]
        world[0, col] = o[1] * w[2] - o[2] * w[1]  # v = p x w: the origin's velocity
        world[1, col] = o[2] * w[0] - o[0] * w[2]
        world[2, col] = o[0] * w[1] - o[1] * w[0]
        world[3, col] = w[0]
        world[4, col] = w[1]
        world[5, col] = w[2]
        if tool_supported[col]:  # the tool point's velocity, v + w x p_tool
            jac[0, col] = world[0, col] + (w[1] * tool_p[2] - w[2] * tool_p[1])
            jac[1, col] = world[1, col] + (w[2] * tool_p[0] - w[0] * tool_p[2])
            jac[2, col] = world[2, col] + (w[0] * tool_p[1] - w[1] * tool_p[0])
            jac[3, col] = w[0]
            jac[4, col] = w[1]
            jac[5, col] = w[2]
    m = sphere_joints.shape[0]
    centres = np.empty((m, 3))
    for k in range(m):
        j = sphere_joints[k]
        for i in range(3):
            centres[k, i] = (rot[j, i, 0] * local[k, 0] + rot[j, i, 1] * local[k, 1]
                             + rot[j, i, 2] * local[k, 2]) + pos[j, i]
    return tool_p, tool_r, jac, centres, world
