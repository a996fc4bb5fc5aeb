"""Small pieces shared by the generated assets of both cells: number formatting for URDF /
OBJ text, the ``<inertial>`` and ``<material>`` elements, and the atomic
write of a cache file (several worker processes may build the same asset at once)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def num(x: float) -> str:
    """A number as URDF text (9 significant digits)."""
    return f"{x:.9g}"


def vec(v) -> str:
    """Numbers as space-separated URDF text."""
    return " ".join(num(float(x)) for x in v)


def inertial_xml(mass: float, diag=(0.0, 0.0, 0.0), xyz=(0.0, 0.0, 0.0)) -> str:
    """``<inertial>`` with a diagonal inertia ``diag`` [kg m^2] about ``xyz`` [m]."""
    return (
        f'<inertial><origin xyz="{vec(xyz)}" rpy="0 0 0"/><mass value="{num(mass)}"/>'
        f'<inertia ixx="{num(diag[0])}" ixy="0" ixz="0" iyy="{num(diag[1])}" iyz="0" '
        f'izz="{num(diag[2])}"/></inertial>'
    )


def material_xml(name: str, rgba) -> str:
    """``<material>`` with a colour."""
    return f'<material name="{name}"><color rgba="{vec(rgba)}"/></material>'


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` unless it exists, through a temporary file and a rename."""
    if path.is_file():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
