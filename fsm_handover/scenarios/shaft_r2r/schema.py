"""The schema of the robot-to-robot shaft handover (kind ``shaft_r2r``).

Defaults are the numbers of the robot-to-robot paper (``shared/DESIGN.md``); the shared
sections (``backend``, ``controllers``, ``fsm``, ``perception.detector``, cameras) are the
types of :mod:`fsm_handover.config`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fsm_handover.config import (
    BackendCfg,
    CameraCfg,
    ControllersCfg,
    DetectorCfg,
    FsmCfg,
    PoseCfg,
    spec,
)
from fsm_handover.reality import RealityCfg

# Giver: wrist camera above the box, looking down. Receiver: hand pointing down, its camera
# about 0.3 m above where the giver's marker will be at the exchange.
GIVER_Q0 = (0.7961, 0.0423, 0.0079, -1.7101, 0.0, 1.7524, 0.0186)
RECEIVER_Q0 = (-0.0665, -0.0898, -0.1257, -1.4185, -0.0116, 1.3293, 0.591)


@dataclass(frozen=True)
class RobotCfg:
    """One Panda arm of the cell."""

    base: PoseCfg = spec(PoseCfg())
    q0_rad: tuple[float, float, float, float, float, float, float] = GIVER_Q0
    camera: CameraCfg = spec(CameraCfg())
    grip_force_N: float = spec(30.0, lo=1.0, hi=140.0)


@dataclass(frozen=True)
class RobotsCfg:
    """The two arms: the giver (D435-like camera) and the receiver (L515-like camera)."""

    giver: RobotCfg = spec(RobotCfg(base=PoseCfg((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))))
    receiver: RobotCfg = spec(
        RobotCfg(
            base=PoseCfg((1.1, 0.0, 0.0), (0.0, 0.0, 180.0)),
            q0_rad=RECEIVER_Q0,
            camera=CameraCfg(hfov_deg=70.0, rate_hz=5.0),
            grip_force_N=60.0,
        )
    )


@dataclass(frozen=True)
class ShaftBackendCfg(BackendCfg):
    """The physics backend of the shaft cell."""

    shaft_sleeping: bool = spec(
        True, doc="a shaft at rest is deactivated until touched or moved (Bullet sleeping)"
    )


ARUCO_DICTS = ("DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_50", "DICT_6X6_50", "DICT_ARUCO_ORIGINAL")


@dataclass(frozen=True)
class MarkerCfg:
    """The ArUco marker on the giver's hand and its stability test."""

    dictionary: Literal[ARUCO_DICTS] = "DICT_4X4_50"  # type: ignore[valid-type]
    id: int = spec(7, lo=0, hi=999)
    length_m: float = spec(0.10, lo=0.01, hi=1.0)
    stable_threshold_m: float = spec(0.005, lo=0.0, lo_open=True, hi=0.5)
    hold_s: float = spec(0.5, lo=0.0, hi=30.0)
    max_view_angle_deg: float = spec(
        40.0, lo=1.0, hi=90.0, doc="only a marker facing the camera this squarely counts"
    )


@dataclass(frozen=True)
class PerceptionCfg:
    """Perception plugins."""

    detector: DetectorCfg = spec(DetectorCfg())
    marker: MarkerCfg = spec(MarkerCfg())
    detect_retries: int = spec(3, lo=0, hi=20)
    camera_calibration: str = spec(
        "startup",
        doc="giver camera model: 'startup' (DLT on the calibration target as the cell starts), "
            "a YAML from `fsm-handover calibrate`, or '' (the driver's nominal K and CAD mount)",
    )


def release_confirm_spec():
    """The giver's release confirmation (the robot-to-robot and robot-to-human kinds)."""
    return spec(
        0.03, lo=0.0, hi=1.0,
        doc="... at every FSM tick for this long before the giver releases (a pull lasts; "
            "a noisy or ringing estimate crosses the threshold for a tick); 0 = first tick")


def noise_check_spec(partner_waits: str):
    """The giver's check of its estimate's scatter; ``partner_waits``: why nobody touches."""
    return spec(
        0.3, lo=0.0, hi=5.0,
        doc="giver: after the hold's re-estimation, measure the scatter of f_x this long "
            f"before trusting it with a release ({partner_waits}); 0 = off")


def rebias_spec(when: str):
    """The standstill re-estimation of the observer's bias; ``when``: whose and when."""
    return spec(
        0.2, lo=0.0, hi=5.0,
        doc=f"standstill window re-estimating the observer's bias ({when}): the model error "
            "at that pose and load is not a force; 0 = off")


def noise_limit_spec():
    """The scatter beyond which the giver's estimate is no pull sensor."""
    return spec(
        1.0, lo=0.01, hi=100.0,
        doc="giver: f_x scattering more than this (std, N) is no pull sensor: it never "
            "releases on force, it keeps the object (event hold.too_noisy)")


@dataclass(frozen=True)
class HandoverCfg:
    """Thresholds and limits of the physical exchange (defaults: the paper's)."""

    noise_check_s: float = noise_check_spec("the receiver waits for a still marker, then "
                                            "aligns")
    noise_limit_N: float = noise_limit_spec()
    contact_threshold_N: float = spec(-1.0, lo=-100.0, hi=0.0, doc="receiver f_z below this")
    contact_confirm_s: float = spec(
        0.03, lo=0.0, hi=1.0,
        doc="... at every FSM tick for this long before the receiver's approach concludes "
            "contact (a touch lasts; torque-sensor noise crosses the threshold for a tick); "
            "0 = first tick")
    release_threshold_N: float = spec(-3.0, lo=-100.0, hi=0.0, doc="giver f_x below this")
    release_confirm_s: float = release_confirm_spec()
    approach_standoff_m: float = spec(
        0.21, lo=0.05, hi=1.0, doc="receiver TCP start, from the giver TCP along the shaft axis"
    )
    approach_speed_mps: float = spec(0.05, lo=0.001, hi=0.5)
    approach_travel_m: float = spec(0.16, lo=0.01, hi=1.0, doc="no contact after this travel")
    pull_distance_m: float = spec(
        0.22, lo=0.01, hi=1.0, doc="receiver pull travel, shortened within 0.99 of its reach")
    pull_speed_mps: float = spec(0.06, lo=0.001, hi=0.5)
    transport_speed_mps: float = spec(0.25, lo=0.01, hi=1.5)
    tug_of_war_N: float = spec(40.0, lo=1.0, hi=500.0)
    marker_timeout_s: float = spec(45.0, lo=0.1, hi=600.0)
    hold_timeout_s: float = spec(30.0, lo=0.1, hi=600.0)
    release_clear_m: float | None = spec(
        None, lo=0.001, hi=0.08,
        doc="the giver's release ends (and its retreat starts) once the fingers stand "
        "this much wider than they held the shaft, before the gripper is fully open: a "
        "partner drawing the shaft out through them brings no wider part to them first; "
        "none: once fully open and still")
    rebias_s: float = rebias_spec("giver entering hold, receiver before its approach")


SHAFTS = ("CSE", "CSI", "random")


@dataclass(frozen=True)
class SceneCfg:
    """The cell: box on the table, the shaft inside it, and how roughly the box is placed.

    Fault injection: ``shaft_present: false`` puts the shaft on the table out of the giver's
    view (nothing to detect); ``occlude_marker: true`` hangs a plate between the receiver's
    camera and the exchange pose of the marker (visual only, nothing collides with it).
    """

    shaft: Literal[SHAFTS] = "CSI"  # type: ignore[valid-type]
    box: PoseCfg = spec(PoseCfg((0.40, 0.35, 0.0), (0.0, 0.0, 0.0)))
    box_pose_error_m: float = spec(0.03, lo=0.0, hi=0.2, doc="true box offset, each of x, y")
    box_yaw_error_deg: float = spec(15.0, lo=0.0, hi=180.0, doc="true box yaw offset")
    shaft_margin_m: float = spec(0.03, lo=0.0, hi=0.2, doc="shaft placement margin in the box")
    shaft_present: bool = True
    occlude_marker: bool = False
    exchange: PoseCfg = spec(
        PoseCfg((0.55, 0.0, 0.35), (0.0, 90.0, -90.0)),
        doc="giver TCP at the exchange, in its base: x_e down (the shaft vertical), z_e along -y",
    )


@dataclass(frozen=True)
class ShaftScenario:
    """A robot-to-robot shaft handover: cell, robots, control stack, perception, limits."""

    kind: Literal["shaft_r2r"] = spec("shaft_r2r", doc="the scenario kind")
    name: str = "scenario"
    seed: int = spec(0, lo=0, hi=2**32 - 1)
    episode_timeout_s: float = spec(60.0, lo=0.1, hi=3600.0)
    backend: ShaftBackendCfg = spec(ShaftBackendCfg())
    robots: RobotsCfg = spec(RobotsCfg())
    controllers: ControllersCfg = spec(ControllersCfg())
    fsm: FsmCfg = spec(FsmCfg())
    perception: PerceptionCfg = spec(PerceptionCfg())
    handover: HandoverCfg = spec(HandoverCfg())
    scene: SceneCfg = spec(SceneCfg())
    reality: RealityCfg = spec(
        RealityCfg(), doc="how the simulated world differs from the robots' model")


