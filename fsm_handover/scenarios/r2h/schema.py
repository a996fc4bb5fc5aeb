"""The schema of the robot-to-human handover (kind ``r2h``).

The shared sections are the robot-to-robot kind's types (``backend``, ``robots.giver``,
``controllers``, ``fsm``, ``perception.detector``, the giver's ``handover`` thresholds), so
that the giver's machine reads the same keys in both kinds; ``scene`` is the shaft cell's
box and shaft without a fixed exchange pose (the giver plans it from the hand it sees);
``human`` is the simulated person: where its hand comes to (a seeded point in ``region``)
and how it takes the object (``behaviour`` and its seeded force profile).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fsm_handover.config import ControllersCfg, DetectorCfg, FsmCfg, PoseCfg, spec
from fsm_handover.reality import RealityCfg
from fsm_handover.scenarios.shaft_r2r.schema import (
    SHAFTS,
    RobotCfg,
    ShaftBackendCfg,
    noise_check_spec,
    noise_limit_spec,
    rebias_spec,
    release_confirm_spec,
)
from fsm_handover.sim_backends.taking_human import BEHAVIOURS


@dataclass(frozen=True)
class R2HRobotsCfg:
    """The one arm: the giver (D435-like wrist camera)."""

    giver: RobotCfg = spec(RobotCfg(base=PoseCfg((0.0, 0.0, 0.0), (0.0, 0.0, 0.0))))


@dataclass(frozen=True)
class HandDetectorCfg:
    """The giver's hand detector (camera only)."""

    name: str = spec("hand_color", plugin="detector")
    min_pixels: int = spec(40, lo=1, hi=100000)
    min_height_m: float = spec(0.06, lo=0.0, hi=1.0, doc="points below this over the table "
                                                         "are not the hand")


@dataclass(frozen=True)
class R2HPerceptionCfg:
    """Perception plugins of the giver."""

    detector: DetectorCfg = spec(DetectorCfg())
    detect_retries: int = spec(3, lo=0, hi=20)
    camera_calibration: str = spec(
        "startup",
        doc="giver camera model: 'startup' (DLT on the calibration target as the cell starts), "
            "a YAML from `fsm-handover calibrate`, or '' (the driver's nominal K and CAD mount)",
    )
    hand: HandDetectorCfg = spec(HandDetectorCfg())


@dataclass(frozen=True)
class R2HHandoverCfg:
    """The giver's exchange: thresholds (the robot-to-robot paper's), planning, judging."""

    release_threshold_N: float = spec(-3.0, lo=-100.0, hi=0.0, doc="giver f_x below this")
    rebias_s: float = rebias_spec("the giver entering hold; the person waits for the object to "
                                  "be still for 0.5 s, then reaches for 1 s")
    noise_check_s: float = noise_check_spec("the person waits for the object to be still "
                                            "for 0.5 s, then reaches for 1 s")
    noise_limit_N: float = noise_limit_spec()
    release_confirm_s: float = release_confirm_spec()
    transport_speed_mps: float = spec(0.25, lo=0.01, hi=1.5)
    hold_timeout_s: float = spec(15.0, lo=0.1, hi=600.0, doc="no pull within this: the "
                                                             "giver keeps holding")
    look_timeout_s: float = spec(20.0, lo=0.1, hi=600.0, doc="no hand seen within this")
    camera_look_xyz_m: tuple[float, float, float] = spec(
        (0.45, 0.0, 0.65), doc="giver camera position when it looks for the hand (its base)")
    reach_gap_m: float = spec(0.08, lo=0.0, hi=0.5, doc="free end this far short of the hand")
    height_above_hand_m: float = spec(0.0, lo=-0.3, hi=0.3)
    workspace_min_m: tuple[float, float, float] = spec(
        (0.38, -0.30, 0.20), doc="comfortable exchange workspace of the TCP (its base), low")
    workspace_max_m: tuple[float, float, float] = spec((0.62, 0.30, 0.42), doc="... high")
    human_hold_s: float = spec(1.0, lo=0.0, hi=30.0, doc="judge: the person holds it this "
                                                         "long after the release")
    slip_limit_m: float = spec(0.01, lo=0.0, hi=0.2, doc="judge: most slip in the hand")
    pull_bound_N: float = spec(25.0, lo=1.0, hi=500.0, doc="judge: true force on the hand")
    release_clear_m: float | None = spec(
        0.02, lo=0.001, hi=0.08,
        doc="the giver's release ends (and its retreat starts) once the fingers stand "
        "this much wider than they held the shaft, before the gripper is fully open: a "
        "partner drawing the shaft out through them brings no wider part to them first; "
        "none: once fully open and still")


@dataclass(frozen=True)
class R2HSceneCfg:
    """The box on the table and the shaft inside it (as in the shaft cell)."""

    shaft: Literal[SHAFTS] = "CSI"  # type: ignore[valid-type]
    box: PoseCfg = spec(PoseCfg((0.40, 0.35, 0.0), (0.0, 0.0, 0.0)))
    box_pose_error_m: float = spec(0.03, lo=0.0, hi=0.2, doc="true box offset, each of x, y")
    box_yaw_error_deg: float = spec(15.0, lo=0.0, hi=180.0, doc="true box yaw offset")
    shaft_margin_m: float = spec(0.03, lo=0.0, hi=0.2, doc="shaft placement margin in the box")


REGION_PARTS = ("all", "x_low", "x_high", "y_low", "y_high", "z_low", "z_high")


@dataclass(frozen=True)
class RegionCfg:
    """Where the person's hand comes to: a point drawn uniformly in this box (world) [m]."""

    xyz_min_m: tuple[float, float, float] = (0.78, -0.22, 0.26)
    xyz_max_m: tuple[float, float, float] = (0.92, 0.18, 0.40)
    part: Literal[REGION_PARTS] = spec(  # type: ignore[valid-type]
        "all", doc="the half of the box the point is drawn in, along a world axis (a sweepable "
        "hand region: e.g. y_low / y_high, the person's left / right of the robot)")


@dataclass(frozen=True)
class HumanCfg:
    """The simulated person (ranges ``[lo, hi]`` are drawn per episode from the seed)."""

    behaviour: Literal[BEHAVIOURS] = "steady"  # type: ignore[valid-type]
    region: RegionCfg = spec(RegionCfg())
    start_delay_s: tuple[float, float] = spec((0.5, 2.0), lo=0.0, hi=60.0)
    pull_peak_N: tuple[float, float] = spec((9.0, 13.0), lo=0.0, hi=100.0)
    pull_ramp_s: tuple[float, float] = spec((0.4, 0.8), lo=0.01, hi=10.0)
    weak_pull_N: tuple[float, float] = spec((1.0, 2.5), lo=0.0, hi=100.0,
                                            doc="weak_then_strong: the first pull")
    weak_s: float = spec(2.0, lo=0.0, hi=30.0)
    sideways_deg: tuple[float, float] = spec((30.0, 50.0), lo=0.0, hi=90.0,
                                             doc="sideways: pull angle from the axis")
    hesitate_s: tuple[float, float] = spec((0.5, 1.2), lo=0.0, hi=30.0)
    grip_force_N: float = spec(40.0, lo=1.0, hi=500.0, doc="most force its grip holds")
    arm_damping_Nspm: float = spec(120.0, lo=1.0, hi=10000.0)
    tremor_amplitude_m: float = spec(0.001, lo=0.0, hi=0.05)


@dataclass(frozen=True)
class RobotToHumanScenario:
    """A robot-to-human handover: the giver Panda hands the shaft to a simulated person."""

    kind: Literal["r2h"] = spec("r2h", doc="the scenario kind")
    name: str = "scenario"
    seed: int = spec(0, lo=0, hi=2**32 - 1)
    episode_timeout_s: float = spec(60.0, lo=0.1, hi=3600.0)
    backend: ShaftBackendCfg = spec(ShaftBackendCfg())
    robots: R2HRobotsCfg = spec(R2HRobotsCfg())
    controllers: ControllersCfg = spec(ControllersCfg())
    fsm: FsmCfg = spec(FsmCfg())
    perception: R2HPerceptionCfg = spec(R2HPerceptionCfg())
    handover: R2HHandoverCfg = spec(R2HHandoverCfg())
    scene: R2HSceneCfg = spec(R2HSceneCfg())
    human: HumanCfg = spec(HumanCfg())
    reality: RealityCfg = spec(
        RealityCfg(), doc="how the simulated world differs from the robot's model")
