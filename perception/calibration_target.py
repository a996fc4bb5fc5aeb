"""A non-coplanar ArUco calibration target and the detection of its 3D-2D correspondences.

The target is a set of square ArUco markers of one side length, each at a known pose
``T_target_marker`` (marker frame as in :mod:`.marker_tracker`: ``x`` right, ``y`` up,
``z`` out of the face). Its corners, in ArUco order, are the target's 3D points. For the
DLT the markers must span more than one plane: :meth:`CalibrationTarget.cube_corner` puts
a grid of markers on the three faces of a cube seen from its outer corner.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import FsmHandoverError

from ._aruco import check_dictionary_name, make_detector
from ._validate import check_positive, check_rgb, check_T, frozen_array
from .marker_tracker import marker_object_points


@dataclass(frozen=True, eq=False)
class CalibrationTarget:
    """Markers at known poses on a rigid, non-planar target.

    ``marker_poses``: marker id → (4, 4) ``T_target_marker`` [m]; ``marker_length_m``:
    side of every marker's black square [m]; ``dictionary``: ArUco dictionary name.
    """

    marker_poses: Mapping[int, np.ndarray]
    marker_length_m: float
    dictionary: str = "DICT_4X4_50"

    def __post_init__(self) -> None:
        if not self.marker_poses:
            raise FsmHandoverError("a calibration target needs at least one marker")
        poses = {
            int(k): check_T(v, f"marker_poses[{k}]") for k, v in dict(self.marker_poses).items()
        }
        object.__setattr__(self, "marker_poses", poses)
        object.__setattr__(
            self, "marker_length_m", check_positive(self.marker_length_m, "marker_length_m")
        )
        check_dictionary_name(self.dictionary)

    @property
    def ids(self) -> tuple[int, ...]:
        """Marker ids, sorted."""
        return tuple(sorted(self.marker_poses))

    def corners_m(self, marker_id: int) -> np.ndarray:
        """(4, 3) corners of one marker in the target frame [m], ArUco order."""
        if marker_id not in self.marker_poses:
            raise FsmHandoverError(f"marker {marker_id} is not on the target; ids: {self.ids}")
        T = self.marker_poses[marker_id]
        return marker_object_points(self.marker_length_m) @ T[:3, :3].T + T[:3, 3]

    @property
    def points_m(self) -> np.ndarray:
        """(4 M, 3) all corners [m], markers in id order."""
        return np.vstack([self.corners_m(i) for i in self.ids])

    @classmethod
    def cube_corner(
        cls,
        edge_m: float = 0.30,
        markers_per_side: int = 3,
        marker_length_m: float | None = None,
        first_id: int = 0,
        dictionary: str = "DICT_4X4_50",
    ) -> CalibrationTarget:
        """Markers on the faces ``x = a``, ``y = a``, ``z = a`` of the cube ``[0, a]³``.

        Each face holds a ``markers_per_side``² grid (default side: 55 % of the grid
        pitch, leaving room for the quiet zones); ids run from ``first_id`` face by face
        (+x, +y, +z). Seen from ``(1, 1, 1)`` directions all three faces are visible.
        With the defaults (0.3 m, 3 x 3 per face: 27 markers of 55 mm, 108 corners) and
        0.2 px corner noise at 0.8-1.0 m the DLT focal error stays under 1 % (median 0.2 %).
        """
        a = check_positive(edge_m, "edge_m")
        n = int(markers_per_side)
        if n < 1:
            raise FsmHandoverError(f"markers_per_side must be >= 1, got {markers_per_side}")
        pitch = a / n
        length = 0.55 * pitch if marker_length_m is None else float(marker_length_m)
        if not 0 < length < pitch:
            raise FsmHandoverError(
                f"marker_length_m {length} must lie in (0, {pitch}) for {n} markers per side "
                f"on a {a} m face"
            )
        ex, ey, ez = np.eye(3)
        # (normal, in-plane x, in-plane y) with x × y = normal.
        faces = ((ex, ey, ez), (ey, ez, ex), (ez, ex, ey))
        poses: dict[int, np.ndarray] = {}
        mid = first_id
        for normal, ux, uy in faces:
            for i in range(n):
                for j in range(n):
                    T = np.eye(4)
                    T[:3, :3] = np.column_stack([ux, uy, normal])
                    T[:3, 3] = a * normal + (j + 0.5) * pitch * ux + (i + 0.5) * pitch * uy
                    poses[mid] = T
                    mid += 1
        return cls(poses, length, dictionary)


@dataclass(frozen=True, eq=False)
class TargetPoints:
    """Correspondences found in one image.

    ``marker_ids``: (M,) ids seen; ``points_m``: (4 M, 3) target-frame corners [m];
    ``points_px``: (4 M, 2) detected image corners [px], in the same order.
    """

    marker_ids: np.ndarray
    points_m: np.ndarray
    points_px: np.ndarray

    def __len__(self) -> int:
        return len(self.points_m)


def detect_target_points(
    rgb: np.ndarray, target: CalibrationTarget, corner_refine: str = "subpix"
) -> TargetPoints:
    """The target's marker corners found in ``rgb`` (uint8 (H, W, 3)) with their 3D points.

    Ids not on the target are ignored; an id seen twice is dropped (ambiguous).
    """
    import cv2

    grey = cv2.cvtColor(check_rgb(rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = make_detector(target.dictionary, corner_refine).detectMarkers(grey)
    if ids is None:
        ids_list: list[int] = []
    else:
        ids_list = [int(i) for i in np.asarray(ids).reshape(-1)]
    counts = {i: ids_list.count(i) for i in ids_list}
    seen = []
    for c, i in zip(corners, ids_list, strict=True):
        if i in target.marker_poses and counts[i] == 1:
            seen.append((i, np.asarray(c, dtype=float).reshape(4, 2)))
    seen.sort(key=lambda s: s[0])
    if not seen:
        return TargetPoints(np.zeros(0, dtype=int), np.zeros((0, 3)), np.zeros((0, 2)))
    X = np.vstack([target.corners_m(i) for i, _ in seen])
    x = np.vstack([c for _, c in seen])
    return TargetPoints(
        np.array([i for i, _ in seen], dtype=int),
        frozen_array(X, (-1, 3), "points_m"),
        frozen_array(x, (-1, 2), "points_px"),
    )
