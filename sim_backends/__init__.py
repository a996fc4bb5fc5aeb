"""fsm_handover.sim_backends: the backend protocol and the pybullet backend.

The pybullet backend registers itself as backend plugin ``"pybullet"`` when pybullet
imports; without pybullet only the protocol (:mod:`.base`) is available.
"""

from fsm_handover.sim_backends.base import (
    Backend,
    Camera,
    Gripper,
    JointState,
    RGBDFrame,
    RobotInterface,
    Truth,
)

try:  # import-guarded: registered only when pybullet is installed
    from fsm_handover.sim_backends.cell_config import CameraConfig, CellConfig, RobotConfig
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend
except ImportError:  # pragma: no cover - pybullet missing
    PybulletBackend = None  # type: ignore[assignment,misc]

__all__ = [
    "Backend",
    "Camera",
    "CameraConfig",
    "CellConfig",
    "Gripper",
    "JointState",
    "PybulletBackend",
    "RGBDFrame",
    "RobotConfig",
    "RobotInterface",
    "Truth",
]
