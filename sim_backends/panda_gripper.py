"""The Panda's parallel gripper in pybullet (an :class:`~.base.EndEffector` with a width).

Both finger joints are under position control with a force limit (the cell couples them
with a gear constraint). ``close(force_N)`` drives them shut at ``speed_mps`` (of the
width) and squeezes with ``force_N`` once they meet the object; ``open()`` drives them apart
with the opening force; ``state()`` reports like the Franka gripper does (width, grasped).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from fsm_handover.sim_backends.base import EndEffectorState
from fsm_handover.sim_backends.errors import BackendError

FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")
FINGER_MAX_M = 0.04
# a closed gripper holds something when it stopped at least this wide [m]; it moves while
# its width changes faster than this [m/s]
HOLDING_MIN_WIDTH_M = 0.001
MOVING_SPEED_MPS = 0.002


@dataclass(frozen=True)
class GripperState(EndEffectorState):
    """:class:`~.base.EndEffectorState` plus the distance between the finger pads
    ``width_m`` [m] and the opening the fingers are driven to, ``target_width_m`` [m]."""

    width_m: float
    target_width_m: float


class PybulletGripper:
    """The Panda gripper (see the module docstring). ``width_m``: distance between the
    finger pads [m]; ``target_width_m`` / ``force_N``: the last command."""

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

    def state(self) -> GripperState:
        """Width, closed fraction, whether it holds something and still moves."""
        st = p.getJointStates(self._body, self._joints, physicsClientId=self._cid)
        width = float(st[0][0] + st[1][0])
        speed = abs(float(st[0][1] + st[1][1]))
        moving = speed > MOVING_SPEED_MPS
        closing = self.target_width_m <= 0.0
        return GripperState(
            closed_fraction=float(np.clip(1.0 - width / (2 * FINGER_MAX_M), 0.0, 1.0)),
            holding=closing and not moving and width > HOLDING_MIN_WIDTH_M,
            moving=moving,
            width_m=width,
            target_width_m=self.target_width_m,
        )

    def reset_width(self, width_m: float) -> None:
        """Teleport the fingers to the opening ``width_m`` [m] at rest (setup and tests)."""
        half = float(np.clip(width_m / 2.0, 0.0, FINGER_MAX_M))
        for j in self._joints:
            p.resetJointState(self._body, j, half, 0.0, physicsClientId=self._cid)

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
