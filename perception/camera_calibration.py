"""A camera calibration record and its YAML file.

The file is plain YAML (read with ``yaml.safe_load``, written with ``yaml.safe_dump``)::

    K: [[fx, s, cx], [0, fy, cy], [0, 0, 1]]       # intrinsics [px]
    T_base_cam: [[...4 rows...]]                     # fixed camera: pose in the base [m]
    T_hand_cam: [[...4 rows...]]                     # eye-in-hand: pose in the hand frame [m]
    rms_px: 0.21                                     # reprojection RMS of the calibration
    image_size_wh: [640, 480]

``T_base_cam`` and ``T_hand_cam`` are each optional (an eye-in-hand camera has the
second), ``image_size_wh`` too. Bad files raise :class:`~fsm_handover.errors.ConfigError`
naming the file and the key.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsm_handover.errors import ConfigError, FsmHandoverError
from fsm_handover.frames import inv_T

from ._validate import check_K, check_T

KEYS = ("K", "T_base_cam", "T_hand_cam", "rms_px", "image_size_wh")


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """Intrinsics and extrinsics of one camera.

    ``K``: (3, 3) intrinsics [px]; ``T_base_cam``: (4, 4) optical frame in the robot base
    [m] or None; ``T_hand_cam``: (4, 4) optical frame in the hand (flange/ee) frame [m] or
    None; ``rms_px``: reprojection RMS of the calibration [px] (nan if unknown);
    ``image_size_wh``: image size [px] or None.
    """

    K: np.ndarray
    T_base_cam: np.ndarray | None = None
    T_hand_cam: np.ndarray | None = None
    rms_px: float = float("nan")
    image_size_wh: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", check_K(self.K))
        for name in ("T_base_cam", "T_hand_cam"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, check_T(v, name))
        object.__setattr__(self, "rms_px", float(self.rms_px))
        if self.image_size_wh is not None:
            wh = tuple(int(v) for v in self.image_size_wh)
            if len(wh) != 2 or min(wh) < 1:
                raise FsmHandoverError(f"image_size_wh must be (width, height), got {wh}")
            object.__setattr__(self, "image_size_wh", wh)

    def to_dict(self) -> dict[str, object]:
        """Plain lists and floats, as written to YAML (None entries left out)."""
        out: dict[str, object] = {"K": self.K.tolist()}
        for name in ("T_base_cam", "T_hand_cam"):
            v = getattr(self, name)
            if v is not None:
                out[name] = v.tolist()
        if not math.isnan(self.rms_px):
            out["rms_px"] = self.rms_px
        if self.image_size_wh is not None:
            out["image_size_wh"] = list(self.image_size_wh)
        return out


def camera_pose_from_target(T_cam_target: np.ndarray, T_base_target: np.ndarray) -> np.ndarray:
    """``T_base_cam = T_base_target @ inv(T_cam_target)`` (target pose known in the base)."""
    Tc = check_T(T_cam_target, "T_cam_target")
    return check_T(T_base_target, "T_base_target") @ inv_T(Tc)


def save_calibration(path: str | os.PathLike[str], calib: CameraCalibration) -> Path:
    """Write ``calib`` to ``path`` as YAML; returns the path."""
    import yaml

    p = Path(path)
    p.write_text(yaml.safe_dump(calib.to_dict(), sort_keys=False), encoding="utf-8")
    return p


def load_calibration(path: str | os.PathLike[str]) -> CameraCalibration:
    """Read a calibration YAML file (see the module docstring)."""
    import yaml

    p = Path(path)
    if not p.is_file():
        raise ConfigError("calibration file does not exist", file=str(p))
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", file=str(p)) from exc
    if not isinstance(data, dict):
        raise ConfigError(
            f"expected a mapping with keys {list(KEYS)}, got {type(data).__name__}", file=str(p)
        )
    unknown = sorted(set(data) - set(KEYS))
    if unknown:
        raise ConfigError(f"unknown keys {unknown}; allowed: {list(KEYS)}", file=str(p))
    if "K" not in data:
        raise ConfigError("missing required key", file=str(p), key="K")
    kwargs: dict[str, object] = {}
    for key in KEYS:
        if key not in data or data[key] is None:
            continue
        value = data[key]
        try:
            if key == "K":
                kwargs[key] = check_K(value)
            elif key in ("T_base_cam", "T_hand_cam"):
                kwargs[key] = check_T(value, key)
            elif key == "rms_px":
                kwargs[key] = float(value)
            else:
                kwargs[key] = tuple(int(v) for v in value)
        except (FsmHandoverError, TypeError, ValueError) as exc:
            detail = exc.args[0] if exc.args else str(exc)
            raise ConfigError(f"invalid value: {detail}", file=str(p), key=key) from exc
    try:
        return CameraCalibration(**kwargs)  # type: ignore[arg-type]
    except FsmHandoverError as exc:
        raise ConfigError(str(exc), file=str(p)) from exc
