"""The human-to-robot handover cell in pybullet: a UR3 with an Allegro hand, a fixed RGB-D
camera beside it, and a simulated human who presents an object and lets go of it when it
feels the robot take the load.

World layout: a floor at z = 0, the UR3 on a pedestal with its base frame at
``cfg.base_xyz_m`` (yaw ``cfg.base_yaw_rad``). All poses handed to agents are in the robot
base frame (``T_base_*``); the truth handle also speaks world coordinates.

The cell implements the :class:`~.base.Backend` protocol like the robot-to-robot one and is
built from the same parts, a file per concept: the arm is a
:class:`~.pybullet_robot.PybulletRobot` (six joints under torque control: default motors
off, no damping, URDF inertias; or, for learning, ``arm_mode="position"``) whose end
effector is the :class:`~.allegro_hand.AllegroHand`, whose camera is a
:class:`~.pybullet_camera.PybulletCamera` on a :class:`~.pybullet_camera.WorldMount` and
whose :class:`~.tactile.TactileSkin` tells which of its links touch something (the paper's
link-collision, hand-collision and grip-point contact flags); the person is the
:class:`~.human.SimulatedHuman`; the ground truth is :class:`~.h2r_truth.H2RTruth`. The
clock and the step guard are :class:`~.clock.SteppedCell`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import pybullet as p

from fsm_handover.frames import inv_T, make_T, quat_from_R, rot_z
from fsm_handover.sim_backends.allegro_hand import AllegroHand, HandConfig
from fsm_handover.sim_backends.clock import SteppedCell
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError
from fsm_handover.sim_backends.h2r_assets import (
    ARM_JOINTS,
    ARM_LINKS,
    FINGER_JOINTS,
    HAND_OPEN_RAD,
    PALM_LINKS,
    H2RAssetPaths,
    build_h2r_assets,
    object_spec,
)
from fsm_handover.sim_backends.h2r_truth import H2RTruth
from fsm_handover.sim_backends.human import HumanConfig, SimulatedHuman
from fsm_handover.sim_backends.joint_reality import attach_arm_reality, scale_body_mass
from fsm_handover.sim_backends.pybullet_camera import (
    FixedCameraConfig,
    PybulletCamera,
    WorldMount,
)
from fsm_handover.sim_backends.pybullet_robot import ARM_MODES, PybulletRobot
from fsm_handover.sim_backends.tactile import TactileSkin

ROBOT_NAME = "receiver"
CAMERA_NAME = "side"

__all__ = ["CAMERA_NAME", "ROBOT_NAME", "H2RCell", "H2RCellConfig"]


@dataclass(frozen=True)
class H2RCellConfig:
    """The whole cell. ``T_base_obj_present`` is where the human presents the object."""

    object_name: str = "bottle"
    T_base_obj_present: tuple = tuple(map(tuple, np.eye(4)))
    q0_rad: tuple[float, ...] = (0.0, -1.9, 1.9, -1.57, -1.57, 0.0)
    base_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.8)
    base_yaw_rad: float = 0.0
    dt_s: float = 0.001
    gravity_mps2: float = 9.81
    num_solver_iterations: int = 50
    arm_mode: str = "torque"
    camera: FixedCameraConfig = field(default_factory=FixedCameraConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    object_lateral_friction: float = 1.0
    object_spinning_friction: float = 0.01
    seed: int = 0
    asset_dir: str | None = None
    reality: Any = None  # a fsm_handover.reality.RealityDraw: how the world differs from the model

    def __post_init__(self) -> None:
        if self.arm_mode not in ARM_MODES:
            raise BackendError(f"arm_mode must be one of {ARM_MODES}, got {self.arm_mode!r}")
        object_spec(self.object_name)
        T = np.asarray(self.T_base_obj_present, dtype=float)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise BackendError("T_base_obj_present must be a 4x4 rigid transform")
        if len(self.q0_rad) != len(ARM_JOINTS):
            raise BackendError(f"q0_rad must have {len(ARM_JOINTS)} values, got {len(self.q0_rad)}")


class H2RCell(SteppedCell):
    """The human-to-robot handover cell (see the module docstring)."""

    def __init__(self, cfg: H2RCellConfig | None = None, *, gui: bool = False) -> None:
        self.cfg = cfg if cfg is not None else H2RCellConfig()
        c = self.cfg
        self.spec = object_spec(c.object_name)
        self.cid = p.connect(p.GUI if gui else p.DIRECT)
        if self.cid < 0:
            raise BackendError("could not connect to pybullet")
        self._start_clock(c.dt_s)
        cid = self.cid
        try:
            self._build()
        except BaseException:
            p.disconnect(physicsClientId=cid)
            self._mark_closed()
            raise

    def _build(self) -> None:
        c, cid = self.cfg, self.cid
        p.resetSimulation(physicsClientId=cid)
        p.setTimeStep(self.dt_s, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -c.gravity_mps2, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            numSolverIterations=c.num_solver_iterations, deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        self.assets: H2RAssetPaths = build_h2r_assets(
            Path(c.asset_dir) if c.asset_dir else None, pedestal_height_m=c.base_xyz_m[2]
        )
        self.T_world_base = make_T(rot_z(c.base_yaw_rad), c.base_xyz_m)
        self.T_base_world = inv_T(self.T_world_base)
        base_q = quat_from_R(self.T_world_base[:3, :3])
        self.floor_uid = p.loadURDF(str(self.assets.floor_urdf), [0, 0, 0], useFixedBase=True,
                                    physicsClientId=cid)
        self.pedestal_uid = p.loadURDF(str(self.assets.pedestal_urdf), list(c.base_xyz_m),
                                       base_q, useFixedBase=True, physicsClientId=cid)
        self.robot_uid = p.loadURDF(
            str(self.assets.robot_urdf), list(c.base_xyz_m), base_q, useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid,
        )
        uid = self.robot_uid
        self.robot_links: dict[str, int] = {
            p.getBodyInfo(uid, physicsClientId=cid)[0].decode(): -1
        }
        joints: dict[str, int] = {}
        for j in range(p.getNumJoints(uid, physicsClientId=cid)):
            info = p.getJointInfo(uid, j, physicsClientId=cid)
            self.robot_links[info[12].decode()] = j
            joints[info[1].decode()] = j
        self.robot_link_names = {v: k for k, v in self.robot_links.items()}
        arm_ids = [joints[n] for n in ARM_JOINTS]
        hand_ids = [joints[n] for n in FINGER_JOINTS]
        for link in range(-1, p.getNumJoints(uid, physicsClientId=cid)):
            p.changeDynamics(uid, link, linearDamping=0.0, angularDamping=0.0,
                             physicsClientId=cid)
        for j in arm_ids:
            p.changeDynamics(uid, j, jointDamping=0.0, physicsClientId=cid)
        for j in hand_ids:
            p.changeDynamics(uid, j, jointDamping=c.hand.joint_damping, lateralFriction=1.0,
                             physicsClientId=cid)
        for name in ("palm_link", "grip_pad"):
            p.changeDynamics(uid, self.robot_links[name], lateralFriction=1.0,
                             physicsClientId=cid)
        p.setJointMotorControlArray(uid, arm_ids, p.VELOCITY_CONTROL,
                                    forces=[0.0] * len(arm_ids), physicsClientId=cid)
        # the robot never collides with the pedestal it stands on (base link only)
        p.setCollisionFilterPair(uid, self.pedestal_uid, self.robot_links["base_link"], -1, 0,
                                 physicsClientId=cid)
        now = self._clock.now
        self.hand = AllegroHand(client=cid, body=uid, joint_ids=hand_ids, cfg=c.hand)
        self.camera = PybulletCamera(
            client=cid, mount=WorldMount(self.T_world_base, c.camera.T_base_cam()),
            cfg=c.camera, clock=now, seed=c.seed + 1, light_direction=(0.3, 0.6, 1.0),
            compensate_renderer_shift=False, far_cut_fraction=0.98,
            error=None if c.reality is None else c.reality.camera(CAMERA_NAME,
                                                                  c.camera.width_px),
        )
        skin = TactileSkin(client=cid, body=uid, link_names=self.robot_link_names, clock=now,
                           arm_links=ARM_LINKS, palm_links=PALM_LINKS)
        receiver = PybulletRobot(
            name=ROBOT_NAME, client=cid, body=uid, link_index=self.robot_links,
            joint_index=joints, T_world_base=self.T_world_base, gripper=self.hand,
            cameras={CAMERA_NAME: self.camera}, clock=now, arm_joints=ARM_JOINTS,
            mode=c.arm_mode, skin=skin,
        )
        self._robots = {ROBOT_NAME: receiver}
        self._robot_list = [receiver]
        if c.reality is not None and c.arm_mode == "torque":
            # the UR3 senses joint torque from its motor currents: friction is not taken off
            attach_arm_reality(receiver, c.reality, friction="ur3", sensor="motor")
        receiver.reset_joints(np.asarray(c.q0_rad))
        self.hand.reset(np.array(HAND_OPEN_RAD))
        self.hand.open()
        # object and human
        T_world_obj = self.T_world_base @ np.asarray(c.T_base_obj_present, dtype=float)
        rng = np.random.default_rng(c.seed)
        self.human = SimulatedHuman(client=cid, cfg=c.human, spec=self.spec,
                                    T_world_obj=T_world_obj, rng=rng, dt_s=self.dt_s,
                                    gravity_mps2=c.gravity_mps2)
        T0 = self.human.desired_pose(0.0)
        self.object_uid = p.loadURDF(str(self.assets.object_urdf[c.object_name]),
                                     T0[:3, 3].tolist(), quat_from_R(T0[:3, :3]),
                                     physicsClientId=cid)
        p.changeDynamics(self.object_uid, -1, lateralFriction=c.object_lateral_friction,
                         spinningFriction=c.object_spinning_friction, linearDamping=0.0,
                         angularDamping=0.0, physicsClientId=cid)
        if c.reality is not None:  # the true object against the mass the receiver expects
            scale_body_mass(cid, self.object_uid, [-1],
                            [c.reality.payload_mass_factor(c.object_name)])
        self.human_uid = self.human.spawn(self.assets.human_urdf[c.object_name],
                                          self.object_uid, (self.floor_uid, self.pedestal_uid))
        self._truth = H2RTruth(self)
        self._settle()
        if c.reality is not None and c.arm_mode == "torque":
            # the UR3 senses joint torque from its motor currents: friction is not taken off
            attach_arm_reality(receiver, c.reality, friction="ur3", sensor="motor")
        receiver.reset_joints(np.asarray(c.q0_rad))
        self._arm_ids = arm_ids
        self._snapshot = (p.saveState(physicsClientId=cid)
                          if c.arm_mode == "position" and c.reality is None else None)

    def _settle(self) -> None:
        """Fix the sign of the human's force sense with one step, then undo the step."""
        p.stepSimulation(physicsClientId=self.cid)
        self.human.calibrate_grip_sign()
        self.human.reset_to_start()

    def save_restart_state(self) -> None:
        """Save the state :meth:`restart` returns to again, now: for an offline tool that
        added bodies to the cell before its first restart (pybullet restores a state only
        into a world with the same bodies). Call it before stepping the cell."""
        self._check_open()
        if self._snapshot is None:
            raise BackendError("save_restart_state() is for position-mode cells without a "
                               "reality draw")
        if self.n_steps:
            raise BackendError("save_restart_state() must come before the first step")
        p.removeState(self._snapshot, physicsClientId=self.cid)
        self._snapshot = p.saveState(physicsClientId=self.cid)

    def restart(self, T_base_obj_present: np.ndarray, seed: int) -> None:
        """Start again at time 0 without reloading anything (learning environments): the
        physics state saved after the build is restored, the arm is back at ``q0_rad`` with
        its motors off and the hand open, and a new human (``seed``) presents the object at
        ``T_base_obj_present``. The result equals a cell built with that pose and seed (the
        camera's noise stream excepted). For a ``position``-mode arm without a reality draw."""
        self._check_open()
        c = self.cfg
        if self._snapshot is None:
            raise BackendError("restart() is for position-mode cells without a reality draw")
        self.cfg = c = replace(c, T_base_obj_present=tuple(map(tuple, np.asarray(
            T_base_obj_present, dtype=float))), seed=int(seed))
        cid = self.cid
        p.restoreState(stateId=self._snapshot, physicsClientId=cid)
        self._clock.n = 0
        receiver = self._robots[ROBOT_NAME]
        p.setJointMotorControlArray(self.robot_uid, self._arm_ids, p.VELOCITY_CONTROL,
                                    forces=[0.0] * len(self._arm_ids), physicsClientId=cid)
        receiver.reset_joints(np.asarray(c.q0_rad))
        self.hand.reset(np.array(HAND_OPEN_RAD))
        self.hand.open()
        human = SimulatedHuman(client=cid, cfg=c.human, spec=self.spec,
                               T_world_obj=self.T_world_base @ np.asarray(c.T_base_obj_present),
                               rng=np.random.default_rng(c.seed), dt_s=self.dt_s,
                               gravity_mps2=c.gravity_mps2)
        human.take_over(self.human)
        self.human = human
        self._settle()
        receiver.reset_joints(np.asarray(c.q0_rad))

    # -- Backend (t_s, dt_s, n_steps, clock: SteppedCell) ---------------------------------
    def step(self) -> None:
        """Human behaviour, robot commands, one physics step, clock."""
        self._check_open()
        self.human.update(self.t_s)
        for robot in self._robot_list:
            robot._apply()
        p.stepSimulation(physicsClientId=self.cid)
        self._tick()

    def robot(self, name: str) -> PybulletRobot:
        """The interface of robot ``name`` (``"receiver"``), the only thing an agent gets."""
        if name not in self._robots:
            raise UnknownNameError("robot", name, list(self._robots))
        return self._robots[name]

    @property
    def robot_names(self) -> tuple[str, ...]:
        """Names of the robots."""
        return tuple(self._robots)

    @property
    def truth(self) -> H2RTruth:
        """Ground truth (for oracles, metrics and tests; never handed to agents)."""
        return self._truth

    @property
    def client_id(self) -> int:
        """The pybullet physics client id (for debugging tools; not for agents)."""
        return self.cid

    def close(self) -> None:
        """Disconnect from pybullet (idempotent)."""
        if self._mark_closed():
            p.disconnect(physicsClientId=self.cid)

    def __enter__(self) -> H2RCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def T_world_robot_base(self) -> np.ndarray:
        """World pose of the robot base."""
        return self.T_world_base.copy()
