"""ArUco marker detection and pose estimation.

Markers are found with ``cv2.aruco.ArucoDetector`` (default dictionary ``DICT_4X4_50``,
sub-pixel corner refinement) and their pose solved with ``cv2.solvePnP`` and
``SOLVEPNP_IPPE_SQUARE``. The marker frame is ArUco's: origin at the marker centre,
``x`` to the marker's right, ``y`` up, ``z`` out of the printed face towards the viewer;
the corners are, in order, top-left, top-right, bottom-right, bottom-left, i.e.
``(-L/2, L/2, 0), (L/2, L/2, 0), (L/2, -L/2, 0), (-L/2, -L/2, 0)`` for side ``L`` (the
black square, without the white quiet zone).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._aruco import check_dictionary_name, make_detector
from ._validate import (
    check_K,
    check_positive,
    check_rgb,
    check_T,
    frozen_array,
)

if TYPE_CHECKING:
    from fsm_handover.sim_backends.base import RGBDFrame


def marker_object_points(marker_length_m: float) -> np.ndarray:
    """(4, 3) corners [m] of a square marker in its own frame, in ArUco corner order."""
    h = marker_length_m / 2.0
    return np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])


@dataclass(frozen=True, eq=False)
class MarkerEstimate:
    """One marker seen in one frame.

    ``marker_id``: dictionary id; ``T_cam_marker``: (4, 4) pose of the marker frame in the
    camera optical frame [m]; ``corners_px``: (4, 2) detected corners [px] in ArUco order;
    ``t_s``: capture time [s]; ``reprojection_error_px``: RMS corner reprojection error.
    """

    marker_id: int
    T_cam_marker: np.ndarray
    corners_px: np.ndarray
    t_s: float
    reprojection_error_px: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_cam_marker", check_T(self.T_cam_marker, "T_cam_marker"))
        object.__setattr__(self, "corners_px", frozen_array(self.corners_px, (4, 2), "corners_px"))

    @property
    def p_cam_marker_m(self) -> np.ndarray:
        """Marker centre in the camera frame [m], shape (3,)."""
        return self.T_cam_marker[:3, 3].copy()

    def T_base_marker(self, T_base_cam: np.ndarray) -> np.ndarray:
        """The marker pose in the base frame: ``T_base_cam @ T_cam_marker``."""
        return check_T(T_base_cam, "T_base_cam") @ self.T_cam_marker


class MarkerTracker:
    """Detects ArUco markers and estimates their poses.

    ``marker_length_m``: side of the black square [m] (default 0.10); ``dictionary``: a
    predefined ArUco dictionary name; ``marker_ids``: ids to report (None: all);
    ``dist_coeffs``: lens distortion (None: an ideal pinhole, as rendered);
    ``corner_refine``: ``"subpix"`` (default), ``"none"``, ``"contour"`` or
    ``"apriltag"``.
    """

    def __init__(
        self,
        marker_length_m: float = 0.10,
        dictionary: str = "DICT_4X4_50",
        marker_ids: Iterable[int] | None = None,
        dist_coeffs: np.ndarray | None = None,
        corner_refine: str = "subpix",
    ) -> None:
        self.marker_length_m = check_positive(marker_length_m, "marker_length_m")
        self.dictionary = check_dictionary_name(dictionary)
        self.marker_ids = None if marker_ids is None else frozenset(int(i) for i in marker_ids)
        self.dist_coeffs = (
            np.zeros(5) if dist_coeffs is None else np.asarray(dist_coeffs, dtype=float).ravel()
        )
        self.corner_refine = corner_refine
        self._detector: Any = None
        self._object_points = marker_object_points(self.marker_length_m)

    def setup(self) -> None:
        """Build the OpenCV detector."""
        self._detector = make_detector(self.dictionary, self.corner_refine)

    def detect(self, rgb: np.ndarray, K: np.ndarray, t_s: float = 0.0) -> list[MarkerEstimate]:
        """All markers in ``rgb`` (uint8 (H, W, 3)) with poses, sorted by id.

        ``K``: 3x3 intrinsics [px]; ``t_s``: capture time [s], copied into the estimates.
        An id seen more than once in the frame is reported once per sighting.
        """
        import cv2

        if self._detector is None:
            raise FsmHandoverError("MarkerTracker.detect called before setup()")
        rgb = check_rgb(rgb)
        K = check_K(K)
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        corners, ids, _ = self._detector.detectMarkers(grey)
        if ids is None:
            return []
        out = []
        for c, marker_id in zip(corners, np.asarray(ids).reshape(-1), strict=True):
            if self.marker_ids is not None and int(marker_id) not in self.marker_ids:
                continue
            img_pts = np.asarray(c, dtype=float).reshape(4, 2)
            ok, rvec, tvec = cv2.solvePnP(
                self._object_points,
                img_pts,
                K,
                self.dist_coeffs,
                flags=cv2.SOLVEPNP_IPPE_SQUARE,
            )
            if not ok:
                continue
            R, _ = cv2.Rodrigues(rvec)
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = np.asarray(tvec).reshape(3)
            proj, _ = cv2.projectPoints(self._object_points, rvec, tvec, K, self.dist_coeffs)
            err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - img_pts) ** 2, axis=1))))
            out.append(MarkerEstimate(int(marker_id), T, img_pts, float(t_s), err))
        out.sort(key=lambda m: m.marker_id)
        return out

    def detect_frame(self, frame: RGBDFrame) -> list[MarkerEstimate]:
        """:meth:`detect` on an ``RGBDFrame`` (its ``rgb``, ``K`` and ``t_s``)."""
        return self.detect(frame.rgb, frame.K, frame.t_s)

    def track(self, frame: RGBDFrame, marker_id: int) -> MarkerEstimate | None:
        """The estimate of ``marker_id`` in ``frame`` (lowest reprojection error), or None."""
        found = [m for m in self.detect_frame(frame) if m.marker_id == marker_id]
        return min(found, key=lambda m: m.reprojection_error_px) if found else None
