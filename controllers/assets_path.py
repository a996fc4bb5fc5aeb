"""Locate example-robot-data's installed models (URDFs and their ``package://`` root).

The pip package ``example-robot-data`` ships no Python module, only files under
``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``. Its URDFs refer to
meshes as ``package://example-robot-data/robots/...``, so the package directory to give
Pinocchio (or pybullet's search path) is ``.../cmeel.prefix/share``.
"""

from __future__ import annotations

import sys
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from fsm_handover.errors import ConfigError

_DIST = "example-robot-data"
_SHARE_REL = Path("cmeel.prefix") / "share"
PANDA_URDF_REL = "panda_description/urdf/panda.urdf"


@lru_cache(maxsize=1)
def erd_share_dir() -> Path:
    """The ``share`` directory holding ``example-robot-data/robots`` (the ``package://`` root)."""
    candidates: list[Path] = []
    try:
        dist = metadata.distribution(_DIST)
        candidates.append(Path(str(dist.locate_file(str(_SHARE_REL)))))
    except metadata.PackageNotFoundError:
        pass
    candidates.extend(Path(p) / _SHARE_REL for p in sys.path if p)
    for share in candidates:
        if (share / "example-robot-data" / "robots").is_dir():
            return share.resolve()
    raise ConfigError(
        f"cannot find '{_DIST}' models (looked for {_SHARE_REL}/example-robot-data/robots in "
        f"{[str(c) for c in candidates[:4]]}...); install it with 'pip install {_DIST}'"
    )


def erd_robot_path(relative: str) -> Path:
    """Absolute path of ``robots/<relative>`` inside example-robot-data (must exist)."""
    robots = erd_share_dir() / "example-robot-data" / "robots"
    path = robots / relative
    if not path.is_file():
        available = sorted(p.name for p in robots.iterdir() if p.is_dir())
        raise ConfigError(
            f"no file '{relative}' in {robots}; robot folders: {', '.join(available)}",
            key="urdf",
        )
    return path


def panda_urdf_path() -> Path:
    """Path of example-robot-data's ``panda_description/urdf/panda.urdf``."""
    return erd_robot_path(PANDA_URDF_REL)
