"""ArUco dictionary lookup and detector construction shared by the marker modules (internal)."""

from __future__ import annotations

from typing import Any

from fsm_handover.errors import FsmHandoverError

CORNER_REFINE = ("none", "subpix", "contour", "apriltag")


def dictionary_names() -> list[str]:
    """The predefined ArUco dictionary names this OpenCV knows (``DICT_...``)."""
    import cv2

    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_"))


def check_dictionary_name(name: str) -> str:
    """``name`` if it names a predefined dictionary; raises with the valid names otherwise."""
    known = dictionary_names()
    if name not in known:
        raise FsmHandoverError(f"unknown ArUco dictionary '{name}'; known: {', '.join(known)}")
    return name


def get_dictionary(name: str) -> Any:
    """The predefined ``cv2.aruco.Dictionary`` called ``name`` (e.g. ``"DICT_4X4_50"``)."""
    import cv2

    check_dictionary_name(name)
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def make_detector(name: str, corner_refine: str = "subpix") -> Any:
    """An ``ArucoDetector`` for dictionary ``name`` with the given corner refinement."""
    import cv2

    if corner_refine not in CORNER_REFINE:
        raise FsmHandoverError(
            f"corner_refine must be one of {CORNER_REFINE}, got {corner_refine!r}"
        )
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = getattr(cv2.aruco, f"CORNER_REFINE_{corner_refine.upper()}")
    return cv2.aruco.ArucoDetector(get_dictionary(name), params)


def marker_size_bits(name: str) -> int:
    """Bits per side of the dictionary's markers (without the border)."""
    return int(get_dictionary(name).markerSize)
