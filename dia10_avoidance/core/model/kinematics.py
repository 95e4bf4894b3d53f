"""Forward kinematics and Jacobians of the robot, built on Pinocchio from the URDF.

Conventions (used by every module of the package):

- Frames follow REP-103: everything is expressed in the base frame ``base_link``.
- ``q`` is the full configuration of all robot joints in :attr:`RobotModel.joint_names`
  order (15 for the DIA10); ``theta`` is the controlled sub-vector (n = 8) in
  :attr:`RobotModel.controlled_joints` order, as in eq. (1) of the paper.
- Quaternions are arrays ``[x, y, z, w]`` (ROS and Pinocchio coefficient order). The paper
  writes them scalar first, ``q = [q_s, q_v]``; ``q_s = w`` and ``q_v = [x, y, z]``.
- The geometric Jacobian of eq. (4) maps ``theta_dot`` to ``v = [p_dot; omega]`` (linear
  velocity of the tool point and angular velocity, both in the base frame): Pinocchio's
  ``LOCAL_WORLD_ALIGNED`` convention.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


@dataclass(frozen=True)
class LinkShape:
    """A collision shape of one link as a segment with a radius (a capsule or cylinder core).

    ``a`` and ``b`` are the segment's end points in the frame of ``joint`` (the Pinocchio
    joint that moves the link; 0 is the fixed base). A sphere is a segment with ``a == b``.
    """

    name: str
    link: str
    joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float
    kind: str = 'Capsule'  # the URDF shape: 'Cylinder', 'Sphere', or 'Capsule' (also fitted)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.b - self.a))


class RobotModel:
    """The kinematic model of the robot and the controlled chain.

    Build it from a profile's robot section with :func:`~.loading.load_robot` (any URDF:
    locked joints, meshes, package paths), or from a URDF whose joints are all revolute
    or prismatic with :meth:`from_urdf_file` or :meth:`from_urdf_string`. It holds no state
    but a Pinocchio ``Data`` work area; :meth:`compute` returns an immutable
    :class:`KinematicState` for one configuration.
    """

    def __init__(
        self,
        model: pin.Model,
        collision: pin.GeometryModel,
        controlled_joints: Sequence[str],
        tool_frame: str = 'tool0',
        base_frame: str = 'base_link',
        shapes: Sequence[LinkShape] | None = None,
    ) -> None:
        self.model = model
        self.data = model.createData()
        self.collision = collision
        names = [model.names[j] for j in range(1, model.njoints)]
        for j in range(1, model.njoints):
            if model.joints[j].nq != 1 or model.joints[j].nv != 1:
                raise ValueError(f'joint {model.names[j]!r} is not a 1-DoF joint (lock it: '
                                 'core/model/loading.py)')
        self.joint_names: tuple[str, ...] = tuple(names)
        missing = [j for j in controlled_joints if j not in names]
        if missing:
            raise ValueError(f'controlled joints not in the URDF: {missing}; URDF has {names}')
        if len(set(controlled_joints)) != len(controlled_joints):
            raise ValueError(f'controlled joints repeat a name: {list(controlled_joints)}')
        self.controlled_joints: tuple[str, ...] = tuple(controlled_joints)
        self.controlled_pin_joints = np.array(
            [model.getJointId(j) for j in controlled_joints], dtype=int)
        self.ctrl_q = np.array([model.joints[int(j)].idx_q for j in self.controlled_pin_joints])
        self.ctrl_v = np.array([model.joints[int(j)].idx_v for j in self.controlled_pin_joints])
        if not model.existFrame(tool_frame):
            raise ValueError(f'tool frame {tool_frame!r} not in the URDF')
        if not model.existFrame(base_frame):
            raise ValueError(f'base frame {base_frame!r} not in the URDF')
        base = model.frames[model.getFrameId(base_frame)]
        if base.parentJoint != 0 or not base.placement.isIdentity(1e-12):
            raise ValueError(f'base frame {base_frame!r} is not the URDF root: outputs would '
                             'not be in it (load_robot re-expresses the model in it)')
        self.tool_frame = tool_frame
        self.base_frame = base_frame
        self.tool_frame_id = model.getFrameId(tool_frame)
        self.lower_limits = model.lowerPositionLimit.copy()
        self.upper_limits = model.upperPositionLimit.copy()
        self.velocity_limits = model.velocityLimit.copy()
        if shapes is None:
            from dia10_avoidance.core.model.collision_shapes import link_shapes

            shapes = link_shapes(model, collision)[0]
        self.shapes: tuple[LinkShape, ...] = tuple(shapes)

    # construction -------------------------------------------------------------------------
    @classmethod
    def from_urdf_file(cls, path: str | Path, controlled_joints: Sequence[str],
                       tool_frame: str = 'tool0', base_frame: str = 'base_link') -> RobotModel:
        path = str(path)
        model = pin.buildModelFromUrdf(path)
        collision = pin.buildGeomFromUrdf(model, path, pin.GeometryType.COLLISION)
        return cls(model, collision, controlled_joints, tool_frame, base_frame)

    @classmethod
    def from_urdf_string(cls, xml: str, controlled_joints: Sequence[str],
                         tool_frame: str = 'tool0', base_frame: str = 'base_link') -> RobotModel:
        model = pin.buildModelFromXML(xml)
        collision = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION)
        return cls(model, collision, controlled_joints, tool_frame, base_frame)

    # dimensions and limits ----------------------------------------------------------------
    @property
    def nq(self) -> int:
        return self.model.nq

    @property
    def n(self) -> int:
        """Number of controlled joints (n of eq. 1)."""
        return len(self.controlled_joints)

    @property
    def theta_lower(self) -> np.ndarray:
        return self.lower_limits[self.ctrl_q]

    @property
    def theta_upper(self) -> np.ndarray:
        return self.upper_limits[self.ctrl_q]

    @property
    def theta_velocity_limits(self) -> np.ndarray:
        return self.velocity_limits[self.ctrl_v]

    def joint_index(self, names: Sequence[str]) -> np.ndarray:
        """Indices of ``names`` into the full configuration ``q``."""
        return np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in names])

    def controlled(self, q: np.ndarray) -> np.ndarray:
        """theta: the controlled sub-vector of a full configuration."""
        return np.asarray(q, dtype=float)[self.ctrl_q]

    def with_controlled(self, q: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """A copy of the full configuration ``q`` with the controlled joints set to theta."""
        out = np.array(q, dtype=float)
        out[self.ctrl_q] = theta
        return out

    def neutral(self) -> np.ndarray:
        return pin.neutral(self.model)

    # kinematics ---------------------------------------------------------------------------
    def compute(self, q: np.ndarray, jacobians: bool = True) -> KinematicState:
        """Forward kinematics (and joint Jacobians) at the full configuration ``q``."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.model.nq,):
            raise ValueError(f'q has shape {q.shape}, expected ({self.model.nq},)')
        model, data = self.model, self.data
        if jacobians:
            pin.computeJointJacobians(model, data, q)
        else:
            pin.forwardKinematics(model, data, q)
        pin.updateFramePlacement(model, data, self.tool_frame_id)
        origins = np.array([m.translation for m in data.oMi])
        rotations = np.array([m.rotation for m in data.oMi])
        tool = data.oMf[self.tool_frame_id]
        joint_jac = None
        tool_jac = None
        if jacobians:
            # Columns of the world Jacobian for the controlled joints; per Pinocchio joint,
            # the 6 x n Jacobian of its frame origin in LOCAL_WORLD_ALIGNED.
            joint_jac = np.zeros((model.njoints, 6, self.n))
            for j in range(1, model.njoints):
                joint_jac[j] = pin.getJointJacobian(model, data, j, _LWA)[:, self.ctrl_v]
            tool_jac = pin.getFrameJacobian(
                model, data, self.tool_frame_id, _LWA)[:, self.ctrl_v]
        return KinematicState(
            q=q.copy(),
            origins=origins,
            rotations=rotations,
            tool_position=tool.translation.copy(),
            tool_rotation=tool.rotation.copy(),
            jacobian=tool_jac,
            joint_jacobians=joint_jac,
        )

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (m) and unit quaternion [x, y, z, w] in the base frame."""
        state = self.compute(q, jacobians=False)
        return state.tool_position, state.tool_quaternion

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The geometric Jacobian J (6 x n) of eq. (4) at ``q``."""
        return self.compute(q).jacobian

    def shape_segments(self, q: np.ndarray,
                       state: KinematicState | None = None) -> tuple[np.ndarray, ...]:
        """End points (k x 3, k x 3) and radii (k,) of every link shape in the base frame."""
        state = state or self.compute(q, jacobians=False)
        joints = np.array([s.joint for s in self.shapes])
        a = np.array([s.a for s in self.shapes])
        b = np.array([s.b for s in self.shapes])
        radii = np.array([s.radius for s in self.shapes])
        return state.points(joints, a), state.points(joints, b), radii


@dataclass(frozen=True)
class KinematicState:
    """Forward kinematics of one configuration (arrays only; no Pinocchio objects)."""

    q: np.ndarray
    origins: np.ndarray  # (njoints, 3) joint frame origins, base frame
    rotations: np.ndarray  # (njoints, 3, 3) joint frame orientations
    tool_position: np.ndarray  # (3,)
    tool_rotation: np.ndarray  # (3, 3)
    jacobian: np.ndarray | None  # (6, n) tool Jacobian, eq. (4)
    joint_jacobians: np.ndarray | None  # (njoints, 6, n)

    @property
    def tool_quaternion(self) -> np.ndarray:
        """Unit quaternion [x, y, z, w] of the tool orientation (w >= 0)."""
        coeffs = pin.Quaternion(self.tool_rotation).normalized().coeffs().copy()
        return -coeffs if coeffs[3] < 0 else coeffs

    def points(self, joints: np.ndarray, local: np.ndarray) -> np.ndarray:
        """Base-frame positions (k x 3) of points given in the frames of ``joints``."""
        joints = np.asarray(joints, dtype=int)
        local = np.asarray(local, dtype=float).reshape(-1, 3)
        return np.einsum('kij,kj->ki', self.rotations[joints], local) + self.origins[joints]

    def point_jacobians(self, joints: np.ndarray, local: np.ndarray) -> np.ndarray:
        """Linear-velocity Jacobians (k x 3 x n) of points fixed on the links of ``joints``.

        For a point p on the body of joint j with origin o: p_dot = v_o + omega x (p - o),
        so J_p = J_v + [J_omega columns] x (p - o).
        """
        if self.joint_jacobians is None:
            raise ValueError('this state was computed without Jacobians')
        joints = np.asarray(joints, dtype=int)
        pts = self.points(joints, local)
        r = pts - self.origins[joints]  # (k, 3)
        jac = self.joint_jacobians[joints]  # (k, 6, n)
        jv = jac[:, :3, :]
        jw = jac[:, 3:, :]
        # cross(J_omega[:, :, c], r) for every column c
        cross = np.cross(jw, r[:, :, None], axisa=1, axisb=1, axisc=1)
        return jv + cross


def rotation_error(rotation: np.ndarray, target: np.ndarray) -> float:
    """Angle (rad) of the rotation taking ``target`` to ``rotation``."""
    return float(np.linalg.norm(pin.log3(target.T @ rotation)))


def quaternion_to_matrix(quat_xyzw: Sequence[float]) -> np.ndarray:
    """Rotation matrix of a quaternion [x, y, z, w] (normalised first)."""
    x, y, z, w = (float(c) for c in quat_xyzw)
    return pin.Quaternion(w, x, y, z).normalized().toRotationMatrix()


def matrix_to_quaternion(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion [x, y, z, w] (w >= 0) of a rotation matrix."""
    coeffs = pin.Quaternion(np.asarray(rotation, dtype=float)).normalized().coeffs().copy()
    return -coeffs if coeffs[3] < 0 else coeffs


def rpy_to_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll) (URDF / ROS fixed-axis convention)."""
    return pin.rpy.rpyToMatrix(float(roll), float(pitch), float(yaw))


def solve_ik(
    robot: RobotModel,
    position: np.ndarray,
    rotation: np.ndarray,
    q_start: np.ndarray,
    *,
    iterations: int = 500,
    tolerance: float = 1e-9,
    damping: float = 1e-4,
    centering: float = 0.1,
) -> tuple[np.ndarray, float]:
    """Damped least-squares inverse kinematics of the controlled chain.

    Each step solves ``J dtheta = e`` with ``e = [p_d - p; log3(R_d R^T)]`` by damped least
    squares, adds a step towards the middle of the joint ranges projected on the null space
    of J (``I - J^+ J``), and clamps to the joint limits. Returns the full configuration
    and the final position error (m).
    """
    q = np.array(q_start, dtype=float)
    lo, hi = robot.theta_lower, robot.theta_upper
    mid = 0.5 * (lo + hi)
    err = np.inf
    for _ in range(iterations):
        state = robot.compute(q)
        e_p = position - state.tool_position
        e_o = pin.log3(rotation @ state.tool_rotation.T)
        e = np.concatenate([e_p, e_o])
        err = float(np.linalg.norm(e_p))
        if err < tolerance and np.linalg.norm(e_o) < tolerance:
            break
        jac = state.jacobian
        jj = jac @ jac.T + damping * np.eye(6)
        step = jac.T @ np.linalg.solve(jj, e)
        theta = robot.controlled(q)
        null = np.eye(robot.n) - np.linalg.pinv(jac) @ jac
        step += null @ (centering * (mid - theta))
        theta = np.clip(theta + step, lo, hi)
        q = robot.with_controlled(q, theta)
    return q, err
