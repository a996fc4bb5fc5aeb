"""The Allegro hand in pybullet: an :class:`~.base.EndEffector` of 16 position-controlled
joints with a force limit.

``open()`` drives it into the open pre-shape (:data:`HAND_OPEN_RAD`: fingers straight, thumb
along the palm), ``close(force_Nm)`` into a power grasp (:data:`HAND_CLOSED_RAD`: targets
beyond contact, so each joint stops on the object at its force limit); ``command`` drives
any posture. ``state()`` reports what its encoders tell: how far it has closed, whether it
has stopped short of the grasp (holding), the joint positions and speeds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from fsm_handover.sim_backends.base import EndEffectorState
from fsm_handover.sim_backends.errors import BackendError
from fsm_handover.sim_backends.h2r_assets import FINGER_JOINTS, HAND_OPEN_RAD

# a power grasp: fingers flexed, thumb opposed and flexed (targets beyond contact; the
# force limit stops each joint on the object)
HAND_CLOSED_RAD: tuple[float, ...] = (
    0.0, 1.5, 1.5, 1.2,  # index
    1.396, 0.9, 1.2, 1.2,  # thumb
    0.0, 1.5, 1.5, 1.2,  # middle
    0.0, 1.5, 1.5, 1.2,  # ring
)
if len(HAND_CLOSED_RAD) != len(FINGER_JOINTS):  # pragma: no cover - a definition bug
    raise BackendError("HAND_CLOSED_RAD must have one value per hand joint")
# the hand moves while a joint turns faster than this [rad/s]; a closed hand holds
# something when it stopped before this fraction of the grasp posture
MOVING_SPEED_RADPS = 0.05
HOLDING_BELOW_FRACTION = 0.95


@dataclass(frozen=True)
class HandConfig:
    """The Allegro hand's position motors: force limit [Nm], speed [rad/s], gain, and the
    joint damping [Nm s/rad] of the simulated joints."""

    force_limit_Nm: float = 0.4
    max_velocity_radps: float = 6.0
    position_gain: float = 0.3
    joint_damping: float = 0.05


@dataclass(frozen=True)
class HandState(EndEffectorState):
    """:class:`~.base.EndEffectorState` plus the 16 joint positions ``q_rad`` [rad],
    velocities ``dq_radps`` [rad/s] and the largest joint speed ``speed_radps`` [rad/s]."""

    q_rad: np.ndarray
    dq_radps: np.ndarray
    speed_radps: float


class AllegroHand:
    """The Allegro hand (see the module docstring).

    Args:
        client: pybullet physics client id.
        body: the robot's body id (the hand is part of the arm's URDF).
        joint_ids: pybullet indices of the 16 hand joints, in :data:`FINGER_JOINTS` order.
        cfg: motor settings.
    """

    def __init__(self, *, client: int, body: int, joint_ids: list[int], cfg: HandConfig) -> None:
        if len(joint_ids) != len(FINGER_JOINTS):
            raise BackendError(f"the hand needs {len(FINGER_JOINTS)} joints, got {joint_ids}")
        self._cid = client
        self._body = body
        self._ids = list(joint_ids)
        self._cfg = cfg
        infos = [p.getJointInfo(body, j, physicsClientId=client) for j in joint_ids]
        self.q_min_rad = np.array([i[8] for i in infos])
        self.q_max_rad = np.array([i[9] for i in infos])
        self.target_rad = np.zeros(16)
        self._q_open = np.array(HAND_OPEN_RAD)
        self._q_closed = np.clip(np.array(HAND_CLOSED_RAD), self.q_min_rad, self.q_max_rad)
        span = self._q_closed - self._q_open
        self._moving_joints = np.abs(span) > 1e-6
        self._span = span[self._moving_joints]
        self._closing = False

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 16 joint names, in command order."""
        return FINGER_JOINTS

    @property
    def joint_ids(self) -> tuple[int, ...]:
        """pybullet indices of the 16 joints, in command order."""
        return tuple(self._ids)

    # -- EndEffector ----------------------------------------------------------------------
    def open(self) -> None:
        """Drive into the open pre-shape with the configured force limit."""
        self.command(self._q_open)
        self._closing = False

    def close(self, force_Nm: float | None = None) -> None:
        """Close into the power grasp, each joint stopping on the object at ``force_Nm``
        [Nm] (default: the configured force limit)."""
        self.command(np.array(HAND_CLOSED_RAD), force_Nm)
        self._closing = True

    def state(self) -> HandState:
        """Closed fraction (mean over the joints the grasp moves), holding, moving, joints."""
        q, dq = self.read()
        speed = float(np.abs(dq).max())
        frac = float(np.clip((q - self._q_open)[self._moving_joints] / self._span, 0.0, 1.0)
                     .mean())
        moving = speed >= MOVING_SPEED_RADPS
        return HandState(
            closed_fraction=frac,
            holding=self._closing and not moving and frac < HOLDING_BELOW_FRACTION,
            moving=moving,
            q_rad=q,
            dq_radps=dq,
            speed_radps=speed,
        )

    # -- posture control ------------------------------------------------------------------
    def command(self, q_rad: np.ndarray, force_limit_Nm: float | None = None) -> None:
        """Drive the 16 joints to ``q_rad`` [rad] (clipped to the limits) with a force limit
        [Nm] (default: the configured one)."""
        q = np.asarray(q_rad, dtype=float)
        if q.shape != (16,):
            raise BackendError(f"hand command must have shape (16,), got {q.shape}")
        q = np.clip(q, self.q_min_rad, self.q_max_rad)
        f = self._cfg.force_limit_Nm if force_limit_Nm is None else float(force_limit_Nm)
        if not (np.isfinite(f) and f > 0.0):
            raise BackendError(f"hand force limit must be > 0 Nm, got {force_limit_Nm!r}")
        for j, v in zip(self._ids, q, strict=True):
            p.setJointMotorControl2(
                self._body, j, p.POSITION_CONTROL, targetPosition=float(v), force=f,
                positionGain=self._cfg.position_gain,
                maxVelocity=self._cfg.max_velocity_radps, physicsClientId=self._cid,
            )
        self.target_rad = q
        self._closing = False

    def read(self) -> tuple[np.ndarray, np.ndarray]:
        """Joint positions [rad] and velocities [rad/s], (16,) each."""
        st = p.getJointStates(self._body, self._ids, physicsClientId=self._cid)
        return np.array([s[0] for s in st]), np.array([s[1] for s in st])

    def reset(self, q_rad: np.ndarray) -> None:
        """Teleport the joints to ``q_rad`` [rad] (16,) at rest (setup only)."""
        for j, v in zip(self._ids, np.asarray(q_rad, dtype=float), strict=True):
            p.resetJointState(self._body, j, float(v), 0.0, physicsClientId=self._cid)
