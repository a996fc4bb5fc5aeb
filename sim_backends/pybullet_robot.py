"""One Panda in pybullet under torque control: joints, gripper and wrist camera.

The 7 arm joints take torques (the default velocity motors are switched off, damping is
zero); the two finger joints are coupled by a gear constraint and driven by the gripper's
position motors with a force limit. A commanded torque is held (zero-order hold) and
applied at every physics step until the next command.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as p

from fsm_handover.frames import make_T
from fsm_handover.sim_backends.base import JointState
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError
from fsm_handover.sim_backends.pybullet_camera import PybulletCamera

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_MAX_M = 0.04


class PybulletGripper:
    """The Panda gripper: both fingers under position control with a force limit.

    ``close(force_N)`` drives the fingers shut at ``speed_mps`` (of the width) and squeezes
    with ``force_N`` once they meet the object; ``open()`` drives them apart with the
    opening force. ``width_m`` is the distance between the finger pads [m].
    """

    def __init__(
        self,
        *,
        client: int,
        body: int,
        finger_joints: tuple[int, int],
        speed_mps: float,
        open_force_N: float,
        max_force_N: float,
    ) -> None:
        self._cid = client
        self._body = body
        self._joints = list(finger_joints)
        self._speed = float(speed_mps)
        self._open_force = float(open_force_N)
        self._max_force = float(max_force_N)
        self.target_width_m = 2 * FINGER_MAX_M
        self.force_N = self._open_force

    def _drive(self, width_m: float, force_N: float) -> None:
        half = float(np.clip(width_m / 2.0, 0.0, FINGER_MAX_M))
        for j in self._joints:  # maxVelocity can only be set joint by joint
            p.setJointMotorControl2(
                self._body,
                j,
                p.POSITION_CONTROL,
                targetPosition=half,
                force=force_N,
                positionGain=0.3,
                maxVelocity=self._speed / 2.0,
                physicsClientId=self._cid,
            )
        self.target_width_m = 2 * half
        self.force_N = float(force_N)

    def open(self) -> None:
        """Open fully (0.08 m) with the opening force."""
        self._drive(2 * FINGER_MAX_M, self._open_force)

    def close(self, force_N: float) -> None:
        """Close and squeeze with ``force_N`` [N] per finger (the grip force on the object)."""
        f = float(force_N)
        if not (np.isfinite(f) and 0.0 < f <= self._max_force):
            raise BackendError(
                f"gripper force must be in (0, {self._max_force}] N, got {force_N!r}"
            )
        self._drive(0.0, f)

    def move(self, width_m: float, force_N: float | None = None) -> None:
        """Drive to the opening ``width_m`` [m] (0..0.08) with at most ``force_N`` [N]."""
        w = float(width_m)
        if not (np.isfinite(w) and 0.0 <= w <= 2 * FINGER_MAX_M):
            raise BackendError(f"gripper width must be in [0, 0.08] m, got {width_m!r}")
        self._drive(w, self._open_force if force_N is None else float(force_N))

    @property
    def finger_joints(self) -> tuple[int, int]:
        """pybullet joint indices of the two fingers."""
        return (self._joints[0], self._joints[1])

    @property
    def finger_positions_m(self) -> np.ndarray:
        """Positions of the two finger joints [m], shape (2,)."""
        st = p.getJointStates(self._body, self._joints, physicsClientId=self._cid)
        return np.array([st[0][0], st[1][0]])

    @property
    def width_m(self) -> float:
        """Distance between the finger pads [m]."""
        return float(self.finger_positions_m.sum())


class PybulletRobot:
    """A Panda arm behind :class:`~fsm_handover.sim_backends.base.RobotInterface`."""

    def __init__(
        self,
        *,
        name: str,
        client: int,
        body: int,
        link_index: dict[str, int],
        joint_index: dict[str, int],
        T_world_base: np.ndarray,
        gripper: PybulletGripper,
        cameras: dict[str, PybulletCamera],
    ) -> None:
        self.name = name
        self._cid = client
        self.body_id = body
        self.link_index = dict(link_index)
        self.joint_index = dict(joint_index)
        self._arm = [joint_index[j] for j in ARM_JOINTS]
        self._T_world_base = np.array(T_world_base, dtype=float)
        self._gripper = gripper
        self._cameras = dict(cameras)
        limits = [p.getJointInfo(body, j, physicsClientId=client) for j in self._arm]
        self.q_min_rad = np.array([li[8] for li in limits])
        self.q_max_rad = np.array([li[9] for li in limits])
        self.tau_max_Nm = np.array([li[10] for li in limits])
        self.dq_max_radps = np.array([li[11] for li in limits])
        self._tau_hi = self.tau_max_Nm.copy()
        self._tau_lo = -self.tau_max_Nm
        self._tau = np.zeros(7)
        self._tau_list = [0.0] * 7

    # -- RobotInterface -------------------------------------------------------------------
    def read(self) -> JointState:
        """Joint positions [rad], velocities [rad/s] and the torques applied [Nm], (7,) each."""
        st = p.getJointStates(self.body_id, self._arm, physicsClientId=self._cid)
        q = np.array([s[0] for s in st])
        dq = np.array([s[1] for s in st])
        return JointState(q_rad=q, dq_radps=dq, tau_Nm=self._tau.copy())

    def command_torque(self, tau_Nm: np.ndarray) -> None:
        """Hold ``tau_Nm`` [Nm] (7,) from the next step on, clipped to the joint limits."""
        tau = np.asarray(tau_Nm, dtype=float)
        if tau.shape != (7,):
            raise BackendError(f"{self.name}: torque must have shape (7,), got {tau.shape}")
        if not all(map(math.isfinite, tau.tolist())):
            raise BackendError(f"{self.name}: torque has non-finite entries: {tau.tolist()}")
        held = np.minimum(tau, self._tau_hi)  # a new array: the caller's is never held
        np.maximum(held, self._tau_lo, out=held)
        self._tau = held
        self._tau_list = held.tolist()

    @property
    def gripper(self) -> PybulletGripper:
        """The gripper."""
        return self._gripper

    @property
    def cameras(self) -> dict[str, PybulletCamera]:
        """The cameras by name (``"wrist"``)."""
        return dict(self._cameras)

    # -- extras ---------------------------------------------------------------------------
    @property
    def T_world_base(self) -> np.ndarray:
        """Pose of the robot base (``panda_link0``) in the world (fixed)."""
        return self._T_world_base.copy()

    def link_id(self, link: str) -> int:
        """pybullet link index of ``link`` (-1 for ``panda_link0``)."""
        if link not in self.link_index:
            raise UnknownNameError(f"link of robot '{self.name}'", link, list(self.link_index))
        return self.link_index[link]

    def T_world_link(self, link: str) -> np.ndarray:
        """Pose of the URDF frame of ``link`` in the world."""
        idx = self.link_id(link)
        if idx < 0:
            return self._T_world_base.copy()
        st = p.getLinkState(
            self.body_id, idx, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return make_T(np.array(p.getMatrixFromQuaternion(st[5])).reshape(3, 3), st[4])

    def _apply_torque(self) -> None:
        p.setJointMotorControlArray(
            self.body_id,
            self._arm,
            p.TORQUE_CONTROL,
            forces=self._tau_list,
            physicsClientId=self._cid,
        )

    def reset_joints(self, q_rad: np.ndarray, gripper_width_m: float | None = None) -> None:
        """Teleport the arm to ``q_rad`` (7,) at rest (setup and tests, not control)."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (7,):
            raise BackendError(f"{self.name}: q must have shape (7,), got {q.shape}")
        for j, v in zip(self._arm, q, strict=False):
            p.resetJointState(self.body_id, j, float(v), 0.0, physicsClientId=self._cid)
        if gripper_width_m is not None:
            half = float(np.clip(gripper_width_m / 2.0, 0.0, FINGER_MAX_M))
            for j in self._gripper.finger_joints:
                p.resetJointState(self.body_id, j, half, 0.0, physicsClientId=self._cid)
