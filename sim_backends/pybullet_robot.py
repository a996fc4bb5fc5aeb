"""One pybullet arm of any joint count behind :class:`~.base.RobotInterface`.

Both cells use it: the Panda (7 joints, parallel gripper, wrist camera) and the UR3 (6
joints, Allegro hand, a fixed camera, a tactile skin). Its arm joints take torques
(``mode="torque"``: the default velocity motors are switched off by the cell, damping is
zero; a commanded torque is held, zero-order, and applied at every physics step until the
next command) or, for learning, joint position targets for pybullet's position motors
(``mode="position"``). The interface holds the physics client id, its own body's ids, its
parts and the simulation clock's ``now``; nothing of the cell, the truth or another robot.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pybullet as p

from fsm_handover.errors import RobotReflex
from fsm_handover.frames import T_from_pos_quat
from fsm_handover.sim_backends.base import EndEffector, JointState
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError
from fsm_handover.sim_backends.joint_reality import JointReality
from fsm_handover.sim_backends.panda_gripper import FINGER_JOINTS, FINGER_MAX_M, PybulletGripper
from fsm_handover.sim_backends.pybullet_camera import PybulletCamera
from fsm_handover.sim_backends.tactile import TactileReading, TactileSkin

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))  # the Panda's arm
ARM_MODES = ("torque", "position")
REFLEX_FACTOR = 1.25  # the reflex trips at this times a joint's rated velocity

__all__ = [
    "ARM_JOINTS",
    "ARM_MODES",
    "FINGER_JOINTS",
    "FINGER_MAX_M",
    "PybulletGripper",
    "PybulletRobot",
]


class PybulletRobot:
    """An arm in pybullet (see the module docstring).

    Args:
        name: the robot's name (``"giver"``, ``"receiver"``).
        client: pybullet physics client id.
        body: the robot's body id.
        arm_joints: names of the arm joints, in command order (any number).
        link_index: pybullet link index by link name (base = -1).
        joint_index: pybullet joint index by joint name.
        T_world_base: pose of the robot base in the world (fixed).
        gripper: its end effector (a parallel gripper or a hand).
        cameras: its cameras by name.
        clock: returns the simulation time [s] (the cell's ``SimClock.now``).
        mode: ``"torque"`` or ``"position"`` (see the module docstring).
        skin: its tactile sense, if it has one.
        position_gain: position motor gain in ``"position"`` mode.
    """

    def __init__(
        self,
        *,
        name: str,
        client: int,
        body: int,
        link_index: dict[str, int],
        joint_index: dict[str, int],
        T_world_base: np.ndarray,
        gripper: EndEffector,
        cameras: dict[str, PybulletCamera],
        clock: Callable[[], float],
        arm_joints: Sequence[str] = ARM_JOINTS,
        mode: str = "torque",
        skin: TactileSkin | None = None,
        position_gain: float = 0.05,
    ) -> None:
        if mode not in ARM_MODES:
            raise BackendError(f"arm mode must be one of {ARM_MODES}, got {mode!r}")
        missing = [j for j in arm_joints if j not in joint_index]
        if missing:
            raise UnknownNameError(f"joint of robot '{name}'", missing[0], list(joint_index))
        self.name = name
        self._cid = client
        self.body_id = body
        self.link_index = dict(link_index)
        self.joint_index = dict(joint_index)
        self.arm_joints = tuple(arm_joints)
        self._arm = [joint_index[j] for j in self.arm_joints]
        self.n_joints = len(self._arm)
        self._T_world_base = np.array(T_world_base, dtype=float)
        self._gripper = gripper
        self._cameras = dict(cameras)
        self._clock = clock
        self.mode = mode
        self._skin = skin
        limits = [p.getJointInfo(body, j, physicsClientId=client) for j in self._arm]
        self.q_min_rad = np.array([li[8] for li in limits])
        self.q_max_rad = np.array([li[9] for li in limits])
        self.tau_max_Nm = np.array([li[10] for li in limits])
        self.dq_max_radps = np.array([li[11] for li in limits])
        self._tau_hi = self.tau_max_Nm.copy()
        self._tau_lo = -self.tau_max_Nm
        self._tau = np.zeros(self.n_joints)
        self._tau_list = [0.0] * self.n_joints
        self._q_pos: list[float] | None = None
        self._pos_force = [float(t) for t in self.tau_max_Nm]
        self._pos_gains = [float(position_gain)] * self.n_joints
        self._apply = self._apply_torque if mode == "torque" else self._apply_position
        self._reality: JointReality | None = None
        self.reflex: str | None = None  # why the arm's safety reflex stopped it, if it did
        self.reflex_factor = REFLEX_FACTOR  # inf: no reflex (a bench test of other parts)

    def attach_reality(self, reality: JointReality) -> None:
        """Make the arm differ from its model (:mod:`.joint_reality`; torque mode only): the
        cell calls it at construction from the scenario's ``reality:`` draw."""
        if self.mode != "torque":
            raise BackendError(f"{self.name}: a joint reality needs mode='torque'")
        if reality.n != self.n_joints:
            raise BackendError(f"{self.name}: joint reality for {reality.n} joints, arm has "
                               f"{self.n_joints}")
        self._reality = reality
        self._dq_true: tuple[float, np.ndarray] | None = None
        self._apply = self._apply_torque_real

    # -- RobotInterface -------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Simulation time [s] (the robot's controller time base)."""
        return self._clock()

    @property
    def clock(self) -> Callable[[], float]:
        """The simulation clock: a callable returning ``t_s`` [s]."""
        return self._clock

    def read(self) -> JointState:
        """Joint positions [rad], velocities [rad/s] and torques [Nm], (n,) each: the held
        command in torque mode, the position motors' applied torques in position mode."""
        st = p.getJointStates(self.body_id, self._arm, physicsClientId=self._cid)
        q = np.array([s[0] for s in st])
        dq = np.array([s[1] for s in st])
        if self._reality is not None:
            t = self._clock()
            self._dq_true = (t, dq)  # the true velocity the friction of this step acts at
            q, dq, tau = self._reality.measure(t, q, dq)
        if self.reflex is None and self.mode == "torque":
            self._check_reflex(dq)
        if self._reality is not None:
            return JointState(q_rad=q, dq_radps=dq, tau_Nm=tau)
        if self.mode == "torque":
            tau = self._tau.copy()
        else:
            tau = np.array([s[3] for s in st])
        return JointState(q_rad=q, dq_radps=dq, tau_Nm=tau)

    def _check_reflex(self, dq: np.ndarray) -> None:
        """The arm's own safety reflex (its firmware, on its encoders): a joint faster than
        :data:`REFLEX_FACTOR` times its URDF velocity limit brakes the arm (velocity motors at
        zero speed, full torque). The factor keeps a brisk motion at the limit (which a
        controller may touch under latency and noise) from tripping it; a diverging loop
        passes it within milliseconds."""
        lim = self.reflex_factor * self.dq_max_radps
        fast = (lim > 0) & (np.abs(dq) > lim)
        if not fast.any():
            return
        j = int(np.argmax(fast))
        self.reflex = (f"joint {j + 1} at {dq[j]:.2f} rad/s beyond its limit "
                       f"{self.dq_max_radps[j]:.2f} rad/s x {self.reflex_factor:g}")
        p.setJointMotorControlArray(self.body_id, self._arm, p.VELOCITY_CONTROL,
                                    targetVelocities=[0.0] * self.n_joints,
                                    forces=[float(t) for t in self.tau_max_Nm],
                                    physicsClientId=self._cid)
        self._apply = self._apply_nothing

    def _apply_nothing(self) -> None:
        pass

    def command_torque(self, tau_Nm: np.ndarray) -> None:
        """Hold ``tau_Nm`` [Nm] (n,) from the next step on, clipped to the joint limits.

        Raises :class:`~fsm_handover.errors.RobotReflex` once the arm's reflex has stopped it.
        """
        if self.reflex is not None:
            raise RobotReflex(f"{self.name}: {self.reflex}")
        if self.mode != "torque":
            raise BackendError(f"{self.name}: command_torque needs mode='torque', not "
                               f"{self.mode!r}")
        tau = np.asarray(tau_Nm, dtype=float)
        if tau.shape != (self.n_joints,):
            raise BackendError(
                f"{self.name}: torque must have shape ({self.n_joints},), got {tau.shape}"
            )
        if not all(map(math.isfinite, tau.tolist())):
            raise BackendError(f"{self.name}: torque has non-finite entries: {tau.tolist()}")
        held = np.minimum(tau, self._tau_hi)  # a new array: the caller's is never held
        np.maximum(held, self._tau_lo, out=held)
        self._tau = held
        self._tau_list = held.tolist()

    def command_positions(self, q_rad: np.ndarray) -> None:
        """Joint position targets [rad] (n,) for pybullet's position motors (clipped to the
        joint limits), applied at the next step."""
        if self.mode != "position":
            raise BackendError(f"{self.name}: command_positions needs mode='position', not "
                               f"{self.mode!r}")
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
            raise BackendError(
                f"{self.name}: joint targets must be {self.n_joints} finite values, got {q_rad!r}"
            )
        self._q_pos = np.clip(q, self.q_min_rad, self.q_max_rad).tolist()

    @property
    def gripper(self) -> EndEffector:
        """The end effector (the Panda's gripper, the Allegro hand)."""
        return self._gripper

    @property
    def cameras(self) -> dict[str, PybulletCamera]:
        """The cameras by name (``"wrist"`` on a Panda, ``"side"`` in the H2R cell)."""
        return dict(self._cameras)

    def tactile(self) -> TactileReading:
        """What the robot's own skin feels now (a robot with a tactile skin only)."""
        if self._skin is None:
            raise BackendError(f"robot '{self.name}' has no tactile skin")
        return self._skin.read()

    # -- extras ---------------------------------------------------------------------------
    @property
    def T_world_base(self) -> np.ndarray:
        """Pose of the robot base in the world (fixed)."""
        return self._T_world_base.copy()

    def link_id(self, link: str) -> int:
        """pybullet link index of ``link`` (-1 for the base link)."""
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
        return T_from_pos_quat(st[4], st[5])

    def _apply_torque(self) -> None:
        p.setJointMotorControlArray(
            self.body_id,
            self._arm,
            p.TORQUE_CONTROL,
            forces=self._tau_list,
            physicsClientId=self._cid,
        )

    def _apply_torque_real(self) -> None:
        dq = None
        if self._reality.has_friction:
            read = self._dq_true
            self._dq_true = None  # used once: a state restored since the read is read again
            if read is not None and read[0] == self._clock():  # read since the last step
                dq = read[1]
            else:
                st = p.getJointStates(self.body_id, self._arm, physicsClientId=self._cid)
                dq = np.array([s[1] for s in st])
        p.setJointMotorControlArray(
            self.body_id,
            self._arm,
            p.TORQUE_CONTROL,
            forces=self._reality.torque_to_apply(self._tau, dq),
            physicsClientId=self._cid,
        )

    def _apply_position(self) -> None:
        if self._q_pos is None:
            return
        p.setJointMotorControlArray(
            self.body_id,
            self._arm,
            p.POSITION_CONTROL,
            targetPositions=self._q_pos,
            forces=self._pos_force,
            positionGains=self._pos_gains,
            physicsClientId=self._cid,
        )
        self._q_pos = None

    def reset_joints(self, q_rad: np.ndarray, gripper_width_m: float | None = None) -> None:
        """Teleport the arm to ``q_rad`` (n,) at rest, and a parallel gripper to the opening
        ``gripper_width_m`` [m] if given (setup and tests, not control)."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (self.n_joints,):
            raise BackendError(f"{self.name}: q must have shape ({self.n_joints},), got {q.shape}")
        for j, v in zip(self._arm, q, strict=True):
            p.resetJointState(self.body_id, j, float(v), 0.0, physicsClientId=self._cid)
        self._dq_true = None
        if gripper_width_m is not None:
            reset_width = getattr(self._gripper, "reset_width", None)
            if reset_width is None:
                raise BackendError(f"{self.name}: its end effector has no width to reset")
            reset_width(gripper_width_m)
