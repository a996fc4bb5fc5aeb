"""The human-to-robot handover cell in pybullet: a UR3 with an Allegro hand, a fixed RGB-D
camera beside it, and a simulated human who presents an object and lets go of it when it
feels the robot take the load.

World layout: a floor at z = 0, the UR3 on a pedestal with its base frame at
``cfg.base_xyz_m`` (yaw ``cfg.base_yaw_rad``). All poses handed to agents are in the robot
base frame (``T_base_*``); the truth handle also speaks world coordinates.

**The human** is a kinematic actor: its hand is a dynamic body pinned by a fixed constraint to
a moving frame (a min-jerk approach from a start pose to the presentation pose, then a small
tremor). It holds the object by a second fixed constraint (its grip). Its only input is its
own force sense: the force its grip constraint applies to the object. It lets go when the
upward support it provides falls below ``release_fraction`` of the object's weight for
``release_hold_s`` (the robot has taken the load), or when the pull on its grip exceeds
``release_pull_N``; then it withdraws. Nothing tells it that the robot has grasped.

**The robot** has six arm joints under torque control (default motors off, no damping,
URDF inertias) or, for learning (``arm_mode="position"``), under pybullet's position
motors; sixteen hand joints under position control with a force limit; a tactile sense of
which of its own links touch something (the paper's link-collision, hand-collision and
grip-point contact flags); and the fixed camera.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pybullet as p

from fsm_handover.frames import inv_T, make_T, rot_z
from fsm_handover.sim_backends.base import JointState, RGBDFrame
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError
from fsm_handover.sim_backends.h2r_assets import (
    ARM_JOINTS,
    ARM_LINKS,
    FINGER_JOINTS,
    GRIP_FRAME,
    HAND_OPEN_RAD,
    PALM_LINKS,
    H2RAssetPaths,
    ObjectSpec,
    build_h2r_assets,
    object_spec,
)
from fsm_handover.sim_backends.pybullet_camera import (
    add_noise,
    projection_matrix,
    zbuffer_to_depth,
)

_GL_FROM_OPT = np.diag([1.0, -1.0, -1.0, 1.0])
ARM_MODES = ("torque", "position")
HUMAN_PHASES = ("waiting", "approach", "present", "withdraw", "gone")


def quat_from_R(R: np.ndarray) -> list[float]:
    """pybullet quaternion ``(x, y, z, w)`` of a rotation matrix (3, 3)."""
    m = np.asarray(R, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s]
    return [float(v) for v in q]


def T_from_pos_quat(pos, quat) -> np.ndarray:
    """Homogeneous transform from a pybullet position and ``(x, y, z, w)`` quaternion."""
    return make_T(np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3), pos)


@dataclass(frozen=True)
class FixedCameraConfig:
    """An RGB-D camera fixed beside the robot, looking at ``target_base_m``.

    ``xyz_base_m``: optical centre in the robot base frame [m]; ``target_base_m``: the point
    it looks at [m]; image up is the base +z as far as possible. ``hfov_deg``: horizontal field
    of view; ``rate_hz``: most frames per second; noise in 8-bit levels / metres.
    """

    xyz_base_m: tuple[float, float, float] = (0.45, 0.05, 0.40)
    target_base_m: tuple[float, float, float] = (0.0, -0.34, 0.10)
    width_px: int = 192
    height_px: int = 144
    hfov_deg: float = 60.0
    near_m: float = 0.05
    far_m: float = 3.0
    rate_hz: float = 10.0
    pixel_noise_std: float = 0.0
    depth_noise_std_m: float = 0.0


@dataclass(frozen=True)
class HumanConfig:
    """The simulated human.

    ``start_delay_s``: time before it starts moving [s]; ``approach_s``: duration of the
    min-jerk approach [s]; ``start_offset_m``: start pose relative to the presentation pose,
    along (object -x, world z) [m]; ``tremor_amplitude_m``: amplitude of the hand tremor per
    axis [m]; ``tremor_freq_hz``: its frequency band [Hz]; ``grip_force_N``: most force its
    grip constraint can apply [N]; ``release_fraction``: it lets go when the upward support
    it gives falls below this fraction of the object's weight ...; ``release_hold_s``: ... for
    this long [s]; ``release_pull_N``: or when the force on its grip exceeds this [N];
    ``withdraw_m`` / ``withdraw_s``: how far and how fast it then pulls its hand back.
    """

    start_delay_s: float = 0.2
    approach_s: float = 1.0
    start_offset_m: tuple[float, float] = (0.22, -0.10)
    tremor_amplitude_m: float = 0.0015
    tremor_freq_hz: tuple[float, float] = (0.5, 2.0)
    grip_force_N: float = 60.0
    release_fraction: float = 0.35
    release_hold_s: float = 0.08
    release_pull_N: float = 12.0
    withdraw_m: float = 0.18
    withdraw_s: float = 0.8
    force_filter_s: float = 0.02


@dataclass(frozen=True)
class HandConfig:
    """The Allegro hand's position motors: force limit [Nm], speed [rad/s], gain."""

    force_limit_Nm: float = 0.4
    max_velocity_radps: float = 6.0
    position_gain: float = 0.3
    joint_damping: float = 0.05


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

    def __post_init__(self) -> None:
        if self.arm_mode not in ARM_MODES:
            raise BackendError(f"arm_mode must be one of {ARM_MODES}, got {self.arm_mode!r}")
        object_spec(self.object_name)
        T = np.asarray(self.T_base_obj_present, dtype=float)
        if T.shape != (4, 4) or not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
            raise BackendError("T_base_obj_present must be a 4x4 rigid transform")
        if len(self.q0_rad) != 6:
            raise BackendError(f"q0_rad must have 6 values, got {len(self.q0_rad)}")


# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TactileReading:
    """What the robot's own skin feels: which of its links touch something, at ``t_s``.

    ``links``: names of the robot links in contact with anything that is not the robot;
    ``grip``: the grip pad is in contact (the paper's ``g``); ``arm``: an arm link is in
    contact (``c_link``); ``hand_other``: a hand part other than the palm/grip pad is in
    contact (``c_hand``); ``fingers``: number of distinct fingers (0-3, thumb = 3) touching.
    """

    t_s: float
    links: tuple[str, ...]
    grip: bool
    palm: bool
    arm: bool
    hand_other: bool
    fingers: int


FINGER_OF_LINK = {
    **{f"link_{i}.0": 0 for i in range(0, 4)},
    "link_3.0_tip": 0,
    **{f"link_{i}.0": 1 for i in range(4, 8)},
    "link_7.0_tip": 1,
    **{f"link_{i}.0": 2 for i in range(8, 12)},
    "link_11.0_tip": 2,
    **{f"link_{i}.0": 3 for i in range(12, 16)},
    "link_15.0_tip": 3,
}


class AllegroHand:
    """The Allegro hand: 16 joints under position control with a force limit."""

    def __init__(self, cell: H2RCell, joint_ids: list[int], cfg: HandConfig) -> None:
        self._cell = cell
        self._ids = joint_ids
        self._cfg = cfg
        infos = [p.getJointInfo(cell.robot_uid, j, physicsClientId=cell.cid) for j in joint_ids]
        self.q_min_rad = np.array([i[8] for i in infos])
        self.q_max_rad = np.array([i[9] for i in infos])
        self.target_rad = np.zeros(16)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 16 joint names, in command order."""
        return FINGER_JOINTS

    def command(self, q_rad: np.ndarray, force_limit_Nm: float | None = None) -> None:
        """Drive the 16 joints to ``q_rad`` [rad] (clipped to the limits) with a force limit."""
        q = np.clip(np.asarray(q_rad, dtype=float), self.q_min_rad, self.q_max_rad)
        if q.shape != (16,):
            raise BackendError(f"hand command must have shape (16,), got {q.shape}")
        f = self._cfg.force_limit_Nm if force_limit_Nm is None else float(force_limit_Nm)
        if not (np.isfinite(f) and f > 0.0):
            raise BackendError(f"hand force limit must be > 0 Nm, got {force_limit_Nm!r}")
        cid, uid = self._cell.cid, self._cell.robot_uid
        for j, v in zip(self._ids, q, strict=True):
            p.setJointMotorControl2(
                uid, j, p.POSITION_CONTROL, targetPosition=float(v), force=f,
                positionGain=self._cfg.position_gain,
                maxVelocity=self._cfg.max_velocity_radps, physicsClientId=cid,
            )
        self.target_rad = q

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] and velocities [rad/s], (16,) each."""
        st = p.getJointStates(self._cell.robot_uid, self._ids, physicsClientId=self._cell.cid)
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])


class FixedCamera:
    """The RGB-D camera beside the robot (see :class:`FixedCameraConfig`)."""

    def __init__(self, cell: H2RCell, cfg: FixedCameraConfig, seed: int) -> None:
        self._cell = cell
        self.config = cfg
        w, h = cfg.width_px, cfg.height_px
        f = (w / 2.0) / math.tan(math.radians(cfg.hfov_deg) / 2.0)
        self.K = np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])
        self.K.flags.writeable = False
        self._proj = projection_matrix(self.K, w, h, cfg.near_m, cfg.far_m).T.flatten().tolist()
        eye = np.asarray(cfg.xyz_base_m, dtype=float)
        fwd = np.asarray(cfg.target_base_m, dtype=float) - eye
        if np.linalg.norm(fwd) < 1e-6:
            raise BackendError("camera target must differ from its position")
        z = fwd / np.linalg.norm(fwd)
        up = np.array([0.0, 0.0, 1.0])
        x = np.cross(z, up) if abs(z @ up) < 0.99 else np.array([1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        self.T_base_cam = make_T(np.column_stack([x, y, z]), eye)
        self.T_base_cam.flags.writeable = False
        T_world_cam = cell.T_world_base @ self.T_base_cam
        self._view = inv_T(T_world_cam @ _GL_FROM_OPT).T.flatten().tolist()
        self._rng = np.random.default_rng(seed)
        self._last: RGBDFrame | None = None
        self.n_rendered = 0

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Render now: (rgb uint8 (H, W, 3), metric depth float32 (H, W), 0 = no return)."""
        cfg = self.config
        _, _, rgba, zbuf, _ = p.getCameraImage(
            cfg.width_px, cfg.height_px, viewMatrix=self._view, projectionMatrix=self._proj,
            renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, shadow=0,
            lightDirection=[0.3, 0.6, 1.0], physicsClientId=self._cell.cid,
        )
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(cfg.height_px, cfg.width_px, 4)[:, :, :3]
        zb = np.asarray(zbuf, dtype=np.float32).reshape(cfg.height_px, cfg.width_px)
        depth = zbuffer_to_depth(zb, cfg.near_m, cfg.far_m)
        depth[depth > 0.98 * cfg.far_m] = 0.0
        return np.ascontiguousarray(rgb), depth

    def capture(self) -> RGBDFrame:
        """The latest frame: rendered now unless one was rendered less than 1/rate ago."""
        t = self._cell.t_s
        last = self._last
        if last is not None and t - last.t_s < 1.0 / self.config.rate_hz - 1e-9:
            return last
        rgb, depth = self.render()
        cfg = self.config
        rgb, depth = add_noise(rgb, depth, cfg, self._rng)
        rgb.flags.writeable = False
        depth.flags.writeable = False
        frame = RGBDFrame(rgb=rgb, depth_m=depth, K=self.K, T_base_cam=self.T_base_cam, t_s=t)
        self._last = frame
        self.n_rendered += 1
        return frame


class UR3HandRobot:
    """The receiver: UR3 arm, Allegro hand, tactile sense, the fixed camera."""

    name = "receiver"

    def __init__(self, cell: H2RCell, arm_ids: list[int], hand: AllegroHand,
                 camera: FixedCamera) -> None:
        self._cell = cell
        self._arm = arm_ids
        self._hand = hand
        self._camera = camera
        infos = [p.getJointInfo(cell.robot_uid, j, physicsClientId=cell.cid) for j in arm_ids]
        self.q_min_rad = np.array([i[8] for i in infos])
        self.q_max_rad = np.array([i[9] for i in infos])
        self.tau_max_Nm = np.array([i[10] for i in infos])
        self.dq_max_radps = np.array([i[11] for i in infos])
        self._tau = np.zeros(6)
        self._tau_list = [0.0] * 6
        self._q_pos: list[float] | None = None
        self._pos_force = [float(t) for t in self.tau_max_Nm]

    # -- RobotInterface -------------------------------------------------------------------
    def read(self) -> JointState:
        """Arm joint positions [rad], velocities [rad/s], applied torques [Nm], (6,) each."""
        st = p.getJointStates(self._cell.robot_uid, self._arm, physicsClientId=self._cell.cid)
        q = np.array([s[0] for s in st])
        dq = np.array([s[1] for s in st])
        if self._cell.cfg.arm_mode == "position":
            tau = np.array([s[3] for s in st])
        else:
            tau = self._tau.copy()
        return JointState(q_rad=q, dq_radps=dq, tau_Nm=tau)

    def command_torque(self, tau_Nm: np.ndarray) -> None:
        """Hold ``tau_Nm`` [Nm] (6,) from the next step on, clipped to the joint limits."""
        if self._cell.cfg.arm_mode != "torque":
            raise BackendError("command_torque needs arm_mode='torque'")
        tau = np.asarray(tau_Nm, dtype=float)
        if tau.shape != (6,) or not np.all(np.isfinite(tau)):
            raise BackendError(f"torque must be 6 finite values, got {tau!r}")
        self._tau = np.clip(tau, -self.tau_max_Nm, self.tau_max_Nm)
        self._tau_list = self._tau.tolist()

    def command_positions(self, q_rad: np.ndarray) -> None:
        """Desired arm joint positions [rad] (6,) for pybullet's position motors."""
        if self._cell.cfg.arm_mode != "position":
            raise BackendError("command_positions needs arm_mode='position'")
        q = np.clip(np.asarray(q_rad, dtype=float), self.q_min_rad, self.q_max_rad)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise BackendError(f"joint targets must be 6 finite values, got {q_rad!r}")
        self._q_pos = q.tolist()

    @property
    def hand(self) -> AllegroHand:
        """The Allegro hand."""
        return self._hand

    @property
    def gripper(self) -> AllegroHand:
        """Alias of :attr:`hand` (the protocol's name)."""
        return self._hand

    @property
    def cameras(self) -> dict[str, FixedCamera]:
        """The cameras by name (``"side"``)."""
        return {"side": self._camera}

    def tactile(self) -> TactileReading:
        """Which robot links touch anything else now (the robot's own contact sense)."""
        cell = self._cell
        names = cell.robot_link_names
        touched: set[str] = set()
        for c in p.getContactPoints(bodyA=cell.robot_uid, physicsClientId=cell.cid):
            if c[2] == cell.robot_uid:
                continue
            touched.add(names.get(c[3], str(c[3])))
        links = tuple(sorted(touched))
        fingers = {FINGER_OF_LINK[n] for n in links if n in FINGER_OF_LINK}
        return TactileReading(
            t_s=cell.t_s,
            links=links,
            grip="grip_pad" in touched,
            palm=bool(touched & set(PALM_LINKS)),
            arm=bool(touched & (set(ARM_LINKS) | {"base_link", "ee_link"})),
            hand_other=bool(touched - set(PALM_LINKS) - set(ARM_LINKS) - {"base_link"}),
            fingers=len(fingers),
        )

    # -- used by the cell -------------------------------------------------------------------
    def _apply(self) -> None:
        cell = self._cell
        if cell.cfg.arm_mode == "torque":
            p.setJointMotorControlArray(
                cell.robot_uid, self._arm, p.TORQUE_CONTROL, forces=self._tau_list,
                physicsClientId=cell.cid,
            )
        elif self._q_pos is not None:
            p.setJointMotorControlArray(
                cell.robot_uid, self._arm, p.POSITION_CONTROL, targetPositions=self._q_pos,
                forces=self._pos_force, positionGains=[0.05] * 6, physicsClientId=cell.cid,
            )
            self._q_pos = None

    def reset_joints(self, q_rad: np.ndarray) -> None:
        """Teleport the arm to ``q_rad`` (6,) at rest (setup only)."""
        for j, v in zip(self._arm, np.asarray(q_rad, dtype=float), strict=True):
            p.resetJointState(self._cell.robot_uid, j, float(v), 0.0,
                              physicsClientId=self._cell.cid)


# ---------------------------------------------------------------------------------------
def _min_jerk(tau: float) -> float:
    t = min(max(tau, 0.0), 1.0)
    return t * t * t * (10.0 - 15.0 * t + 6.0 * t * t)


class HumanActor:
    """The simulated human (see the module docstring); stepped by the cell before physics."""

    def __init__(self, cell: H2RCell, cfg: HumanConfig, spec: ObjectSpec,
                 T_world_obj: np.ndarray, rng: np.random.Generator) -> None:
        self._cell = cell
        self.cfg = cfg
        self.spec = spec
        self.T_world_present = np.array(T_world_obj, dtype=float)
        x_obj = self.T_world_present[:3, 0]
        back = -np.array([x_obj[0], x_obj[1], 0.0])
        back /= max(np.linalg.norm(back), 1e-9)
        off = back * cfg.start_offset_m[0] + np.array([0.0, 0.0, cfg.start_offset_m[1]])
        self.T_world_start = self.T_world_present.copy()
        self.T_world_start[:3, 3] += off
        self._back = back
        # after letting go the hand slides off the object's end (-z_obj) and backs away
        away = back - self.T_world_present[:3, 2]
        self._away = away / max(np.linalg.norm(away), 1e-9)
        lo, hi = cfg.tremor_freq_hz
        self._freq = rng.uniform(lo, hi, size=(2, 3))
        self._phase = rng.uniform(0.0, 2 * math.pi, size=(2, 3))
        self.phase = "waiting"
        self.t_released_s: float | None = None
        self.release_reason: str | None = None
        self._below_since: float | None = None
        self._f_filt: np.ndarray | None = None
        self.support_N = 0.0
        self.force_on_obj_N = np.zeros(3)
        self.T_world_hand = self.T_world_start.copy()
        self.phase_log: list[tuple[float, str, str]] = []

    def _tremor(self, t: float) -> np.ndarray:
        a = self.cfg.tremor_amplitude_m
        if a <= 0.0:
            return np.zeros(3)
        w = 2 * math.pi * self._freq
        return a * 0.5 * np.sin(w * t + self._phase).sum(axis=0)

    def _set_phase(self, t: float, phase: str, why: str) -> None:
        self.phase_log.append((t, phase, why))
        self.phase = phase

    def desired_pose(self, t: float) -> np.ndarray:
        """Pose of the hand (= held-object frame) the human drives to at time ``t`` [s]."""
        c = self.cfg
        T = self.T_world_present.copy()
        if self.phase in ("waiting", "approach"):
            s = _min_jerk((t - c.start_delay_s) / c.approach_s)
            T[:3, 3] = (1 - s) * self.T_world_start[:3, 3] + s * self.T_world_present[:3, 3]
        elif self.phase in ("withdraw", "gone"):
            t0 = self.t_released_s if self.t_released_s is not None else t
            s = _min_jerk((t - t0) / c.withdraw_s)
            T[:3, 3] = self.T_world_present[:3, 3] + s * c.withdraw_m * self._away
        T[:3, 3] += self._tremor(t)
        return T

    def update(self, t: float) -> None:
        """Advance the human's behaviour to time ``t`` [s] (before the physics step)."""
        c = self.cfg
        cell = self._cell
        if self.phase == "waiting" and t >= c.start_delay_s:
            self._set_phase(t, "approach", "start")
        if self.phase == "approach" and t >= c.start_delay_s + c.approach_s:
            self._set_phase(t, "present", "arrived")
        # force sense: the force the grip constraint applies (filtered)
        if cell.grip_cid is not None:
            f = np.array(p.getConstraintState(cell.grip_cid, physicsClientId=cell.cid)[:3])
            a = min(1.0, cell.dt_s / max(c.force_filter_s, 1e-6))
            self._f_filt = f if self._f_filt is None else self._f_filt + a * (f - self._f_filt)
            self.force_on_obj_N = self._f_filt.copy()
            self.support_N = float(self._support(self._f_filt))
            if self.phase == "present":
                weight = self.spec.mass_kg * cell.cfg.gravity_mps2
                # pulled away from the human: its grip must hold the object back (+back)
                pull = float(cell.grip_sign * self._f_filt @ self._back)
                if self.support_N < c.release_fraction * weight:
                    if self._below_since is None:
                        self._below_since = t
                    if t - self._below_since >= c.release_hold_s:
                        self._release(t, "load_taken")
                else:
                    self._below_since = None
                if self.phase == "present" and pull > c.release_pull_N:
                    self._release(t, "pulled")
        if self.phase == "withdraw" and t - (self.t_released_s or t) >= c.withdraw_s:
            self._set_phase(t, "gone", "withdrawn")
        T = self.desired_pose(t)
        self.T_world_hand = T
        p.changeConstraint(
            cell.drive_cid, jointChildPivot=T[:3, 3].tolist(),
            jointChildFrameOrientation=quat_from_R(T[:3, :3]), maxForce=400.0,
            physicsClientId=cell.cid,
        )

    def _support(self, f: np.ndarray) -> float:
        """Upward force the human's grip gives the object [N] (sign fixed at start-up)."""
        return float(self._cell.grip_sign * f[2])

    def _release(self, t: float, why: str) -> None:
        cell = self._cell
        cell._remove_grip()
        self.t_released_s = t
        self.release_reason = why
        self._set_phase(t, "withdraw", why)


# ---------------------------------------------------------------------------------------
class H2RTruth:
    """Ground truth of the cell (oracles and metrics only; never handed to an agent)."""

    def __init__(self, cell: H2RCell) -> None:
        self._cell = cell

    def body_pose(self, name: str) -> np.ndarray:
        """World pose of ``"object"`` or ``"human_hand"`` (their link frames)."""
        cell = self._cell
        uid = {"object": cell.object_uid, "human_hand": cell.human_uid}.get(name)
        if uid is None:
            raise UnknownNameError("body", name, ["object", "human_hand"])
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cell.cid)
        return T_from_pos_quat(pos, orn)

    def T_base_object(self) -> np.ndarray:
        """Object pose in the robot base frame."""
        return self._cell.T_base_world @ self.body_pose("object")

    def T_base_human(self) -> np.ndarray:
        """Human-hand frame (= its held-object frame) in the robot base frame."""
        return self._cell.T_base_world @ self.body_pose("human_hand")

    def T_base_grip(self) -> np.ndarray:
        """Pose of the robot's grip frame in its base frame (from the simulator)."""
        cell = self._cell
        st = p.getLinkState(cell.robot_uid, cell.robot_links[GRIP_FRAME],
                            computeForwardKinematics=True, physicsClientId=cell.cid)
        return cell.T_base_world @ T_from_pos_quat(st[4], st[5])

    def p_base_grasp_m(self) -> np.ndarray:
        """The object's true grasp point (on its axis) in the base frame [m]."""
        T = self.T_base_object()
        return T[:3, 3] + T[:3, 2] * self._cell.spec.grasp_s_m

    def robot_contacts(self, other: str) -> tuple[str, ...]:
        """Robot links touching ``"object"``, ``"human_hand"``, ``"floor"`` or ``"pedestal"``."""
        cell = self._cell
        uid = {"object": cell.object_uid, "human_hand": cell.human_uid,
               "floor": cell.floor_uid, "pedestal": cell.pedestal_uid}.get(other)
        if uid is None:
            raise UnknownNameError("body", other, ["object", "human_hand", "floor", "pedestal"])
        pts = p.getContactPoints(bodyA=cell.robot_uid, bodyB=uid, physicsClientId=cell.cid)
        return tuple(sorted({cell.robot_link_names.get(c[3], str(c[3])) for c in pts}))

    def object_touches(self, other: str) -> bool:
        """Whether the object touches ``"floor"``, ``"pedestal"`` or ``"human_hand"``."""
        cell = self._cell
        uid = {"floor": cell.floor_uid, "pedestal": cell.pedestal_uid,
               "human_hand": cell.human_uid}[other]
        return bool(p.getContactPoints(bodyA=cell.object_uid, bodyB=uid, physicsClientId=cell.cid))

    def human_phase(self) -> str:
        """The human's phase (``waiting``, ``approach``, ``present``, ``withdraw``, ``gone``)."""
        return self._cell.human.phase

    def human_holding(self) -> bool:
        """Whether the human still holds the object."""
        return self._cell.grip_cid is not None

    def object_weight_N(self) -> float:
        """The object's weight in the simulator [N] (its mass there times gravity)."""
        cell = self._cell
        mass = p.getDynamicsInfo(cell.object_uid, -1, physicsClientId=cell.cid)[0]
        return float(mass) * cell.cfg.gravity_mps2

    def object_box_px(self, camera: FixedCamera) -> np.ndarray | None:
        """Bounding box ``[x0, y0, x1, y1]`` [px] of the object's projection, or ``None``."""
        cell = self._cell
        T_cam_obj = inv_T(camera.T_base_cam) @ self.T_base_object()
        pts = cell.object_surface_points_obj
        pc = pts @ T_cam_obj[:3, :3].T + T_cam_obj[:3, 3]
        pc = pc[pc[:, 2] > camera.config.near_m]
        if pc.shape[0] == 0:
            return None
        uv = (pc[:, :2] / pc[:, 2:3]) @ camera.K[:2, :2].T + camera.K[:2, 2]
        w, h = camera.config.width_px, camera.config.height_px
        x0, y0 = np.clip(uv.min(axis=0), 0, [w, h])
        x1, y1 = np.clip(uv.max(axis=0), 0, [w, h])
        if x1 - x0 < 1 or y1 - y0 < 1:
            return None
        return np.array([x0, y0, x1, y1])


# ---------------------------------------------------------------------------------------
class H2RCell:
    """The human-to-robot handover cell (see the module docstring)."""

    def __init__(self, cfg: H2RCellConfig | None = None, *, gui: bool = False) -> None:
        self.cfg = cfg if cfg is not None else H2RCellConfig()
        c = self.cfg
        self.spec = object_spec(c.object_name)
        self.cid = p.connect(p.GUI if gui else p.DIRECT)
        if self.cid < 0:
            raise BackendError("could not connect to pybullet")
        self._closed = False
        self._n = 0
        self._dt = float(c.dt_s)
        cid = self.cid
        try:
            self._build()
        except BaseException:
            p.disconnect(physicsClientId=cid)
            self._closed = True
            raise

    def _build(self) -> None:
        c, cid = self.cfg, self.cid
        p.resetSimulation(physicsClientId=cid)
        p.setTimeStep(self._dt, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -c.gravity_mps2, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            numSolverIterations=c.num_solver_iterations, deterministicOverlappingPairs=1,
            physicsClientId=cid,
        )
        from pathlib import Path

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
        p.setJointMotorControlArray(uid, arm_ids, p.VELOCITY_CONTROL, forces=[0.0] * 6,
                                    physicsClientId=cid)
        # the robot never collides with the pedestal it stands on (base link only)
        p.setCollisionFilterPair(uid, self.pedestal_uid, self.robot_links["base_link"], -1, 0,
                                 physicsClientId=cid)
        self.hand = AllegroHand(self, hand_ids, c.hand)
        self.camera = FixedCamera(self, c.camera, c.seed + 1)
        self.robot = UR3HandRobot(self, arm_ids, self.hand, self.camera)
        self.robot.reset_joints(np.asarray(c.q0_rad))
        for j, v in zip(hand_ids, HAND_OPEN_RAD, strict=True):
            p.resetJointState(uid, j, float(v), 0.0, physicsClientId=cid)
        self.hand.command(np.array(HAND_OPEN_RAD))
        # object and human
        T_world_obj = self.T_world_base @ np.asarray(c.T_base_obj_present, dtype=float)
        rng = np.random.default_rng(c.seed)
        self.human = HumanActor(self, c.human, self.spec, T_world_obj, rng)
        T0 = self.human.desired_pose(0.0)
        q0 = quat_from_R(T0[:3, :3])
        self.object_uid = p.loadURDF(str(self.assets.object_urdf[c.object_name]),
                                     T0[:3, 3].tolist(), q0, physicsClientId=cid)
        p.changeDynamics(self.object_uid, -1, lateralFriction=c.object_lateral_friction,
                         spinningFriction=c.object_spinning_friction, linearDamping=0.0,
                         angularDamping=0.0, physicsClientId=cid)
        self.human_uid = p.loadURDF(str(self.assets.human_urdf[c.object_name]),
                                    T0[:3, 3].tolist(), q0, physicsClientId=cid)
        p.changeDynamics(self.human_uid, -1, linearDamping=0.0, angularDamping=0.0,
                         physicsClientId=cid)
        for other in (self.object_uid, self.floor_uid, self.pedestal_uid):
            p.setCollisionFilterPair(self.human_uid, other, -1, -1, 0, physicsClientId=cid)
        self.drive_cid = p.createConstraint(
            self.human_uid, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
            T0[:3, 3].tolist(), childFrameOrientation=q0, physicsClientId=cid,
        )
        p.changeConstraint(self.drive_cid, maxForce=400.0, physicsClientId=cid)
        self.grip_cid: int | None = p.createConstraint(
            self.human_uid, -1, self.object_uid, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
            [0, 0, 0], physicsClientId=cid,
        )
        p.changeConstraint(self.grip_cid, maxForce=c.human.grip_force_N, physicsClientId=cid)
        self.grip_sign = 1.0
        self.object_surface_points_obj = _surface_points(self.spec)
        self.truth = H2RTruth(self)
        self._calibrate_grip_sign()

    def _calibrate_grip_sign(self) -> None:
        """Fix the sign of the grip force so that holding the object up reads positive."""
        p.stepSimulation(physicsClientId=self.cid)
        f = p.getConstraintState(self.grip_cid, physicsClientId=self.cid)
        self.grip_sign = 1.0 if f[2] >= 0.0 else -1.0
        # undo the calibration step: put everything back at rest
        T0 = self.human.desired_pose(0.0)
        for uid in (self.object_uid, self.human_uid):
            p.resetBasePositionAndOrientation(uid, T0[:3, 3].tolist(), quat_from_R(T0[:3, :3]),
                                              physicsClientId=self.cid)
            p.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0], physicsClientId=self.cid)
        self.robot.reset_joints(np.asarray(self.cfg.q0_rad))

    def _remove_grip(self) -> None:
        if self.grip_cid is not None:
            p.removeConstraint(self.grip_cid, physicsClientId=self.cid)
            self.grip_cid = None

    # -- backend protocol -----------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Simulation time [s]."""
        return self._n * self._dt

    @property
    def dt_s(self) -> float:
        """Physics step [s]."""
        return self._dt

    @property
    def n_steps(self) -> int:
        """Physics steps taken."""
        return self._n

    def step(self) -> None:
        """Human behaviour, robot commands, one physics step, clock."""
        if self._closed:
            raise BackendError("the cell is closed")
        self.human.update(self.t_s)
        self.robot._apply()
        p.stepSimulation(physicsClientId=self.cid)
        self._n += 1

    def robot_interface(self, name: str = "receiver") -> UR3HandRobot:
        """The robot's interface (the only one an agent gets)."""
        if name != "receiver":
            raise UnknownNameError("robot", name, ["receiver"])
        return self.robot

    robot_named = robot_interface

    def close(self) -> None:
        """Disconnect from pybullet (idempotent)."""
        if not self._closed:
            p.disconnect(physicsClientId=self.cid)
            self._closed = True

    def __enter__(self) -> H2RCell:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def T_world_robot_base(self) -> np.ndarray:
        """World pose of the robot base."""
        return self.T_world_base.copy()


def _surface_points(spec: ObjectSpec, n_ring: int = 12, n_len: int = 9) -> np.ndarray:
    """Points on the object's surface in its frame [m] (for projected truth boxes)."""
    from fsm_handover.sim_backends.h2r_assets import banana_points

    if spec.name == "banana":
        centres = banana_points(spec, n_len - 1)
    else:
        z = np.linspace(-0.5 * spec.length_m, 0.5 * spec.length_m, n_len)
        centres = np.column_stack([np.zeros_like(z), np.zeros_like(z), z])
    a = np.linspace(0, 2 * math.pi, n_ring, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)]) * spec.radius_m
    return (centres[:, None, :] + ring[None, :, :]).reshape(-1, 3)


ClockFn = Callable[[], float]
