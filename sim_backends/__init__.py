"""fsm_handover.sim_backends: the backend protocol and the two pybullet cells.

Both cells implement :class:`~.base.Backend` (``robot(name)``, ``truth``, the clock) from
the same parts, a module per concept: :mod:`.clock` (the simulation clock and the step
guard), :mod:`.pybullet_robot` (one arm class for any joint count), :mod:`.panda_gripper`
and :mod:`.allegro_hand` (the two :class:`~.base.EndEffector` s), :mod:`.pybullet_camera`
(one camera on a world or link mount), :mod:`.tactile`; the robot-to-robot cell is
:mod:`.pybullet_backend` with :mod:`.pybullet_truth`, the human-to-robot one
:mod:`.h2r_cell` with :mod:`.human` and :mod:`.h2r_truth`.

The pybullet backend registers itself as backend plugin ``"pybullet"`` when pybullet
imports; without pybullet only the protocol (:mod:`.base`) is available.
"""

import ctypes
import os
import sys


def _import_pybullet_quietly() -> None:
    """Import pybullet with its C-level "pybullet build time" banner sent to /dev/null,
    so that command output (a diagram, a JSON line, an error message) stays clean."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = (os.dup(1), os.dup(2))
    except (OSError, ValueError, AttributeError):  # no real stdio: nothing to protect
        return
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        try:
            import pybullet  # noqa: F401
        except ImportError:
            pass
        try:
            ctypes.CDLL(None).fflush(None)
        except (OSError, AttributeError):
            pass
    finally:
        for fd, dup in zip((1, 2), saved, strict=True):
            os.dup2(dup, fd)
            os.close(dup)
        os.close(null)


_import_pybullet_quietly()

from fsm_handover.sim_backends.base import (  # noqa: E402
    Backend,
    Camera,
    EndEffector,
    EndEffectorState,
    Gripper,
    JointState,
    RGBDFrame,
    RobotInterface,
    Truth,
)

try:  # import-guarded: registered only when pybullet is installed  # noqa: E402
    from fsm_handover.sim_backends.cell_config import CameraConfig, CellConfig, RobotConfig
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend
except ImportError:  # pragma: no cover - pybullet missing
    PybulletBackend = None  # type: ignore[assignment,misc]

__all__ = [
    "Backend",
    "Camera",
    "CameraConfig",
    "CellConfig",
    "EndEffector",
    "EndEffectorState",
    "Gripper",
    "JointState",
    "PybulletBackend",
    "RGBDFrame",
    "RobotConfig",
    "RobotInterface",
    "Truth",
]
