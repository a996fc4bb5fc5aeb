"""Backend protocol: the simulation clock, robot interfaces, grippers, cameras and truth.

Agents see only a :class:`RobotInterface` (their own joints, gripper and cameras).
Ground truth lives behind a separate :class:`Truth` handle meant for oracle plugins and
metrics; the default pipeline never hands it to an agent.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class JointState:
    """Measured joint state of one arm.

    ``q_rad``: joint positions [rad], shape (n,); ``dq_radps``: joint velocities [rad/s],
    shape (n,); ``tau_Nm``: the torques applied at the last step [Nm], shape (n,).
    """

    q_rad: np.ndarray
    dq_radps: np.ndarray
    tau_Nm: np.ndarray


@dataclass(frozen=True)
class RGBDFrame:
    """One camera frame.

    ``rgb``: uint8 (H, W, 3); ``depth_m``: float32 (H, W) metric depth along the optical
    axis [m]; ``K``: 3x3 intrinsics [px]; ``T_base_cam``: pose of the optical frame
    (x right, y down, z forward) in the robot base frame; ``t_s``: capture time [s].
    """

    rgb: np.ndarray
    depth_m: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    t_s: float


@runtime_checkable
class Gripper(Protocol):
    """A parallel gripper."""

    def open(self) -> None: ...

    def close(self, force_N: float) -> None: ...

    @property
    def width_m(self) -> float: ...


@runtime_checkable
class Camera(Protocol):
    """A camera rendered on demand."""

    def capture(self) -> RGBDFrame: ...


@runtime_checkable
class RobotInterface(Protocol):
    """What an agent may touch of its robot: joints, gripper, cameras."""

    name: str

    def read(self) -> JointState: ...

    def command_torque(self, tau_Nm: np.ndarray) -> None: ...

    @property
    def gripper(self) -> Gripper: ...

    @property
    def cameras(self) -> dict[str, Camera]: ...


@runtime_checkable
class Truth(Protocol):
    """Ground truth of the simulator, for oracles and metrics only (world frame)."""

    def body_pose(self, name: str) -> np.ndarray: ...


@runtime_checkable
class Backend(Protocol):
    """A physics backend: clock, stepping, one interface per robot, a truth handle."""

    @property
    def t_s(self) -> float: ...

    @property
    def dt_s(self) -> float: ...

    def step(self) -> None: ...

    def robot(self, name: str) -> RobotInterface: ...

    @property
    def truth(self) -> Truth: ...

    def close(self) -> None: ...
