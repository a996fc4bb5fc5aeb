"""Private locator of example-robot-data's installed files (the Panda URDF and meshes).

Prefers ``fsm_handover.controllers.assets_path`` when it exists, so that pybullet and the
Pinocchio model read the very same URDF; falls back to searching the installed package.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

from fsm_handover.sim_backends.errors import BackendError

_REL_PANDA = Path("robots/panda_description/urdf/panda.urdf")


@lru_cache(maxsize=1)
def erd_share_dir() -> Path:
    """Folder ``.../share/example-robot-data`` (holds ``robots/``)."""
    try:
        from fsm_handover.controllers.assets_path import erd_share_dir as _ctrl_share
    except ImportError:
        _ctrl_share = None
    if _ctrl_share is not None:
        found = Path(_ctrl_share())
        if (found / _REL_PANDA).is_file():
            return found
    candidates: list[Path] = []
    try:
        import example_robot_data  # noqa: F401  (cmeel puts its data beside site-packages)
    except ImportError:
        pass
    for entry in sys.path:
        if entry:
            candidates.append(Path(entry) / "cmeel.prefix" / "share" / "example-robot-data")
    candidates.append(Path(sys.prefix) / "share" / "example-robot-data")
    for cand in candidates:
        if (cand / _REL_PANDA).is_file():
            return cand
    raise BackendError(
        "example-robot-data's panda.urdf not found; looked in: "
        + ", ".join(str(c) for c in candidates)
        + " (install the 'example-robot-data' package)"
    )


def panda_urdf_path() -> Path:
    """Installed ``panda_description/urdf/panda.urdf`` of example-robot-data."""
    return erd_share_dir() / _REL_PANDA
