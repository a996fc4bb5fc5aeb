"""DLT calibration of the giver's wrist camera against a rendered 3D ArUco target.

The target is :meth:`CalibrationTarget.cube_corner` (default: a 0.30 m cube corner with
3 x 3 markers of 55 mm on each of its faces ``x = a``, ``y = a``, ``z = a``, ids from
:data:`TARGET_FIRST_ID` so that they differ from the hand marker's id 7). Each face
becomes one thin textured OBJ plate (the same plate as the hand's ArUco marker) on a
grey cube, placed on the table at a known pose ``T_world_target`` (the giver's base
frame measures it, as a physical target would be measured). :func:`calibrate_giver_camera`

1. teleports the giver's arm (IK) so that its wrist camera looks at the cube's centre
   along the cube's diagonal from ``distance_m``, so that all three faces show;
2. renders the camera, finds the marker corners (:func:`detect_target_points_precise`), runs
   the DLT (:func:`calibrate_dlt`) and decomposes ``P`` into ``K``, ``R``, ``t``;
3. turns the target pose in the camera into the camera's mount on the hand:
   ``T_hand_cam = inv(T_base_hand) @ T_base_target @ inv(T_cam_target)``, with
   ``T_base_hand`` from the arm's own kinematics.

The result compares ``K`` and ``T_hand_cam`` with the renderer's truth, and
:meth:`CalibrationResult.calibration` is the record that
:func:`~.camera_calibration.save_calibration` writes;
:func:`load_camera_model` reads it back as ``(K, T_hand_cam)`` for the giver's pipeline.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsm_handover.errors import ConfigError, FsmHandoverError
from fsm_handover.frames import inv_T, make_T, rot_z

from .calibration_target import CalibrationTarget, TargetPoints, detect_target_points
from .camera_calibration import CameraCalibration, load_calibration
from .dlt_calibration import CalibrationError, DltResult, calibrate_dlt

TARGET_FIRST_ID = 10
TARGET_EDGE_M = 0.30
TARGET_XY_M = (0.62, -0.33)
"""Default place of the target's corner on the table, world frame [m] (the side of the
giver opposite the box)."""


def default_target() -> CalibrationTarget:
    """The cube-corner target: 0.30 m, 3 x 3 markers per face, ids 10-36."""
    return CalibrationTarget.cube_corner(TARGET_EDGE_M, 3, first_id=TARGET_FIRST_ID)


def face_plates(target: CalibrationTarget, px_per_m: float = 6000.0):
    """One :class:`~fsm_handover.sim_backends.scene_extras.TexturedPlate` per face.

    Markers are grouped by their plane (normal and offset); each face's texture is
    white with the markers' images (black border included, side ``marker_length_m``)
    at their poses. Faces are squares spanning the markers' extent plus one pitch.
    """
    import cv2

    from fsm_handover.sim_backends.scene_extras import TexturedPlate

    from ._aruco import get_dictionary

    dictionary = get_dictionary(target.dictionary)
    groups: dict[tuple, list[int]] = {}
    for mid, T in target.marker_poses.items():
        n = np.round(T[:3, 2], 6)
        off = round(float(n @ T[:3, 3]), 6)
        groups.setdefault((*n.tolist(), off), []).append(mid)
    plates = []
    L = target.marker_length_m
    for key, ids in groups.items():
        Ts = [target.marker_poses[i] for i in ids]
        ux, uy, n = Ts[0][:3, 0], Ts[0][:3, 1], Ts[0][:3, 2]
        P = np.array([T[:3, 3] for T in Ts])
        cx, cy = P @ ux, P @ uy
        # square face: the markers' extent plus half a pitch of margin on each side
        pitch = min(
            [
                np.min(np.abs(np.diff(np.unique(np.round(c, 6)))))
                for c in (cx, cy)
                if len(np.unique(np.round(c, 6))) > 1
            ]
            or [2 * L]
        )
        side = max(cx.max() - cx.min(), cy.max() - cy.min()) + pitch
        mx, my = 0.5 * (cx.max() + cx.min()), 0.5 * (cy.max() + cy.min())
        origin = mx * ux + my * uy + key[3] * n
        N = int(round(side * px_per_m))
        tex = np.full((N, N), 255, dtype=np.uint8)
        mpx = int(round(L * px_per_m))
        for mid, T in zip(ids, Ts, strict=True):
            img = cv2.aruco.generateImageMarker(dictionary, int(mid), mpx, borderBits=1)
            x = (T[:3, 3] - origin) @ ux
            y = (T[:3, 3] - origin) @ uy
            col0 = int(round((x + side / 2) * px_per_m - mpx / 2))
            row0 = int(round((side / 2 - y) * px_per_m - mpx / 2))
            if col0 < 0 or row0 < 0 or col0 + mpx > N or row0 + mpx > N:
                raise FsmHandoverError(f"marker {mid} does not fit on its face")
            tex[row0 : row0 + mpx, col0 : col0 + mpx] = img
        T_face = np.eye(4)
        T_face[:3, :3] = np.column_stack([ux, uy, n])
        T_face[:3, 3] = origin
        plates.append(TexturedPlate(T_face, float(side), tex))
    return plates


def target_pose_on_table(
    xy_m: tuple[float, float] = TARGET_XY_M, towards_xy_m: tuple[float, float] = (0.0, 0.0)
) -> np.ndarray:
    """``T_world_target`` of a cube corner standing on the table (z = 0) at ``xy_m``, its
    visible diagonal turned towards ``towards_xy_m`` (the giver's base)."""
    d = np.asarray(towards_xy_m, dtype=float) - np.asarray(xy_m, dtype=float)
    yaw = math.atan2(d[1], d[0]) - math.pi / 4
    # the cube [0, a]^3 with its (+x, +y) corner toward the viewer: put its centre at xy
    T = make_T(rot_z(yaw), [0.0, 0.0, 0.0])
    centre = T[:3, :3] @ np.array([TARGET_EDGE_M / 2, TARGET_EDGE_M / 2, 0.0])
    T[:3, 3] = [xy_m[0] - centre[0], xy_m[1] - centre[1], 0.0]
    return T


def add_calibration_target(
    backend,
    target: CalibrationTarget | None = None,
    T_world_target: np.ndarray | None = None,
    edge_m: float = TARGET_EDGE_M,
) -> int:
    """Add the textured target body (and a grey cube behind its faces); its body id."""
    from fsm_handover.sim_backends.scene_extras import add_textured_plates

    tgt = target if target is not None else default_target()
    T = target_pose_on_table() if T_world_target is None else np.asarray(T_world_target)
    inset = 0.0025
    T_box = make_T(np.eye(3), [edge_m / 2 - inset, edge_m / 2 - inset, edge_m / 2 - inset])
    return add_textured_plates(
        backend,
        "calib_target",
        T,
        face_plates(tgt),
        backing_box=(T_box, (edge_m - 2 * inset,) * 3),
    )


APRILTAG_PIXEL_OFFSET_PX = 0.5
"""OpenCV's AprilTag corner refinement reports corners with pixel centres at +0.5 (the
AprilTag convention); measured on the rendered target: +0.44 px in u and v."""


def detect_target_points_precise(rgb: np.ndarray, target: CalibrationTarget) -> TargetPoints:
    """The target's corners with AprilTag-style corner refinement (edge lines fitted along
    the marker border, then intersected), shifted into OpenCV's pixel-centre convention.

    On the rendered cube-corner target the usual sub-pixel refinement (a saddle-point
    search, biased on a lone square corner seen obliquely) leaves 0.8 px RMS against the
    true projections; this one 0.28 px. Falls back to :func:`detect_target_points` if it
    finds fewer than 12 corners.
    """
    import cv2

    from ._aruco import get_dictionary
    from ._validate import check_rgb, frozen_array

    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    params.aprilTagQuadDecimate = 1.0
    detector = cv2.aruco.ArucoDetector(get_dictionary(target.dictionary), params)
    grey = cv2.cvtColor(check_rgb(rgb), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = detector.detectMarkers(grey)
    ids_list = [] if ids is None else [int(i) for i in np.asarray(ids).reshape(-1)]
    seen = sorted(
        (i, np.asarray(c, dtype=float).reshape(4, 2) - APRILTAG_PIXEL_OFFSET_PX)
        for c, i in zip(corners, ids_list, strict=True)
        if i in target.marker_poses and ids_list.count(i) == 1
    )
    if 4 * len(seen) < 12:
        return detect_target_points(rgb, target)
    return TargetPoints(
        np.array([i for i, _ in seen], dtype=int),
        frozen_array(np.vstack([target.corners_m(i) for i, _ in seen]), (-1, 3), "points_m"),
        frozen_array(np.vstack([c for _, c in seen]), (-1, 2), "points_px"),
    )


def _rot_angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """A calibration of the giver's wrist camera and its errors against the renderer.

    ``K`` / ``K_true`` (3, 3) [px]; ``T_hand_cam`` / ``T_hand_cam_true`` (4, 4);
    ``dlt`` the DLT result; ``points`` the correspondences; ``image_size_wh`` [px];
    ``T_world_target`` where the target stood; ``T_base_hand`` the hand and
    ``T_world_cam`` the camera at the capture; ``rgb`` the image used.
    """

    K: np.ndarray
    K_true: np.ndarray
    T_hand_cam: np.ndarray
    T_hand_cam_true: np.ndarray
    dlt: DltResult
    points: TargetPoints
    image_size_wh: tuple[int, int]
    T_world_target: np.ndarray
    T_base_hand: np.ndarray
    T_world_cam: np.ndarray
    rgb: np.ndarray

    @property
    def rms_px(self) -> float:
        """Reprojection RMS [px]."""
        return self.dlt.rms_px

    @property
    def focal_error_rel(self) -> tuple[float, float]:
        """Relative errors of ``fx`` and ``fy``."""
        return (
            float(self.K[0, 0] / self.K_true[0, 0] - 1.0),
            float(self.K[1, 1] / self.K_true[1, 1] - 1.0),
        )

    @property
    def principal_point_error_px(self) -> tuple[float, float]:
        """Errors of ``cx`` and ``cy`` [px]."""
        return (
            float(self.K[0, 2] - self.K_true[0, 2]),
            float(self.K[1, 2] - self.K_true[1, 2]),
        )

    @property
    def skew(self) -> float:
        """``K[0, 1]`` (0 for the renderer)."""
        return float(self.K[0, 1])

    @property
    def position_error_m(self) -> float:
        """Distance between the estimated and the true camera mount positions [m]."""
        return float(np.linalg.norm(self.T_hand_cam[:3, 3] - self.T_hand_cam_true[:3, 3]))

    @property
    def rotation_error_deg(self) -> float:
        """Angle between the estimated and the true mount orientations [deg]."""
        return _rot_angle_deg(self.T_hand_cam[:3, :3].T @ self.T_hand_cam_true[:3, :3])

    def calibration(self) -> CameraCalibration:
        """The record to save (``K``, ``T_hand_cam``, RMS, image size)."""
        return CameraCalibration(
            K=self.K,
            T_hand_cam=self.T_hand_cam,
            rms_px=self.rms_px,
            image_size_wh=self.image_size_wh,
        )

    def summary(self) -> dict[str, float | int]:
        """The figures as a flat JSON-friendly mapping."""
        fe = self.focal_error_rel
        pe = self.principal_point_error_px
        return {
            "points": len(self.points),
            "markers": int(len(self.points.marker_ids)),
            "rms_px": round(self.rms_px, 4),
            "fx_px": round(float(self.K[0, 0]), 3),
            "fy_px": round(float(self.K[1, 1]), 3),
            "f_true_px": round(float(self.K_true[0, 0]), 3),
            "focal_error_pct": round(100 * max(abs(fe[0]), abs(fe[1])), 4),
            "cx_error_px": round(pe[0], 3),
            "cy_error_px": round(pe[1], 3),
            "skew_px": round(self.skew, 4),
            "position_error_mm": round(1000 * self.position_error_m, 3),
            "rotation_error_deg": round(self.rotation_error_deg, 4),
        }


def _orthonormalise(T: np.ndarray) -> np.ndarray:
    U, _, Vt = np.linalg.svd(T[:3, :3])
    R = U @ Vt
    if np.linalg.det(R) < 0:  # pragma: no cover - decompose_projection guarantees det > 0
        R = U @ np.diag([1.0, 1.0, -1.0]) @ Vt
    out = T.copy()
    out[:3, :3] = R
    return out


def camera_models(backend, robots, calibration: str, T_hand_tcp: np.ndarray):
    """Each wrist camera's model as a robot starts with it, from the scenario's
    ``perception.camera_calibration``: ``"startup"`` (DLT of each robot's own camera on the
    target, :func:`calibrate_camera`, as a lab does before the trial), a file from
    ``fsm-handover calibrate`` (the giver's camera; the others keep their nominal model), or
    ``""`` (the driver's nominal model: ``(None, None)``).

    Returns ``(models, notes)``: ``models[name] = (K (3, 3) or None, T_tcp_cam (4, 4) or
    None)`` and ``notes[name] = (event, value)`` for the robot's event list (a failed
    calibration leaves the nominal model and says why: recorded, not fatal).
    """
    models = {name: (None, None) for name in robots}
    notes: dict[str, tuple[str, object]] = {}
    T_tcp_hand = inv_T(np.asarray(T_hand_tcp, dtype=float))
    if calibration == "startup":
        for name in robots:
            try:
                res = calibrate_camera(backend, name)
            except CalibrationError as exc:
                notes[name] = ("camera_calibration_failed", str(exc))
                continue
            models[name] = (np.asarray(res.K), T_tcp_hand @ res.T_hand_cam)
            notes[name] = ("camera_calibrated", {"rms_px": round(res.rms_px, 3),
                                                 "points": len(res.points)})
    elif calibration:
        K, T_hand_cam = load_camera_model(calibration)
        models["giver"] = (K, T_tcp_hand @ T_hand_cam)
    return models, notes


def calibrate_giver_camera(backend, **kw) -> CalibrationResult:
    """:func:`calibrate_camera` of the giver's wrist camera."""
    return calibrate_camera(backend, "giver", **kw)


def calibrate_camera(
    backend,
    robot: str = "giver",
    *,
    target: CalibrationTarget | None = None,
    T_world_target: np.ndarray | None = None,
    distance_m: float = 0.62,
    lighting=None,
    keep_target: bool = False,
) -> CalibrationResult:
    """Calibrate ``robot``'s wrist camera by DLT on the rendered target (module docstring).

    The target stands where it stands for the giver, relative to ``robot``'s base (both
    Pandas of the cell face each other, so it is on the table for either). The arm is put
    back where it was afterwards; the target body is removed unless ``keep_target``.
    Raises :class:`CalibrationError` if too few corners are found.
    """
    from fsm_handover.sim_backends.errors import BackendError
    from fsm_handover.sim_backends.scene_extras import place_camera, remove_body, render_view

    from .synthetic_render import look_at

    tgt = target if target is not None else default_target()
    giver = backend.robot(robot)
    if T_world_target is None:
        T_base_target = inv_T(backend.robot("giver").T_world_base) @ target_pose_on_table()
        T_wt = giver.T_world_base @ T_base_target
    else:
        T_wt = np.asarray(T_world_target)
    cam = giver.cameras["wrist"]
    q_save = giver.read().q_rad
    uid = add_calibration_target(backend, tgt, T_wt)
    try:
        a = TARGET_EDGE_M
        centre = (T_wt @ np.array([a / 2, a / 2, a / 2, 1.0]))[:3]
        diag = T_wt[:3, :3] @ (np.ones(3) / math.sqrt(3.0))
        T_wc = None
        for d, lift in ((distance_m, 0.0), (distance_m, 0.15), (0.9 * distance_m, 0.25)):
            view_dir = diag + np.array([0.0, 0.0, lift])
            view_dir /= np.linalg.norm(view_dir)
            goal = look_at(centre + d * view_dir, centre, up=np.array([0.0, 0.0, 1.0]))
            try:
                q0 = np.array(getattr(backend.cell, robot).q0_rad)
                place_camera(backend, robot, goal, [q_save, q0])
            except BackendError:
                continue
            T_wc = goal
            break
        if T_wc is None:
            raise CalibrationError("the giver's camera cannot reach a view of the target")
        if lighting is None:  # the camera's own image: the true camera, whatever its model
            rgb = cam.render()[0]
            T_world_cam = cam.T_world_cam()
        else:
            view = render_view(backend, robot, lighting=lighting, segmentation=False)
            rgb, T_world_cam = view.rgb, view.T_world_cam
        T_world_hand = giver.T_world_link("panda_hand")
        T_base_hand = inv_T(giver.T_world_base) @ T_world_hand
        pts = detect_target_points_precise(rgb, tgt)
        if len(pts) < 12:
            raise CalibrationError(
                f"only {len(pts)} target corners found in the giver's image (need >= 12)"
            )
        res = calibrate_dlt(pts.points_m, pts.points_px)
    finally:
        giver.reset_joints(q_save)
        if not keep_target:
            remove_body(backend, uid)
    T_base_target = inv_T(giver.T_world_base) @ T_wt
    T_base_cam = T_base_target @ res.T_target_cam
    T_hand_cam = _orthonormalise(inv_T(T_base_hand) @ T_base_cam)
    cfg = cam.config
    return CalibrationResult(
        K=np.asarray(res.K),
        K_true=np.asarray(cam.K_true),
        T_hand_cam=T_hand_cam,
        T_hand_cam_true=cam.T_hand_cam_true,
        dlt=res,
        points=pts,
        image_size_wh=(cfg.width_px, cfg.height_px),
        T_world_target=T_wt,
        T_base_hand=T_base_hand,
        T_world_cam=T_world_cam,
        rgb=rgb,
    )


def load_camera_model(path: str | os.PathLike[str]) -> tuple[np.ndarray, np.ndarray]:
    """``(K (3, 3) [px], T_hand_cam (4, 4))`` from a calibration YAML file.

    The giver's pipeline calls this when its scenario names a calibration file; the
    camera pose in the base is then ``T_base_hand @ T_hand_cam``. Raises
    :class:`~fsm_handover.errors.ConfigError` naming the file if it lacks ``T_hand_cam``.
    """
    calib = load_calibration(path)
    if calib.T_hand_cam is None:
        raise ConfigError(
            "the calibration has no T_hand_cam (an eye-in-hand camera needs one)",
            file=str(Path(path)),
            key="T_hand_cam",
        )
    return np.array(calib.K), np.array(calib.T_hand_cam)


def cell_config_for_scenario(scenario):
    """The backend cell the scenario's episodes run in (its cameras, their mounts, the arms),
    drawn for the scenario's own seed, so that the calibration is of the camera the
    pipeline uses."""
    from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode

    try:
        return cell_config(scenario, draw_episode(scenario, scenario.seed))
    except FsmHandoverError as exc:
        raise ConfigError(f"the scenario's cameras do not fit the backend: {exc}") from exc
