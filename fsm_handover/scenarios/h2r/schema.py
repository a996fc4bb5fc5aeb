"""The schema of the human-to-robot handover (kind ``h2r``; defaults: the paper's protocol).

Shared sections have the names and meaning they have in every kind (``seed``,
``episode_timeout_s``, ``backend``, ``robots.<role>.camera``, ``controllers``,
``perception``, ``fsm``); the kind's own keys are ``object``, ``tilt_deg`` / ``tilt_mode``,
``spawn`` (the presentation region), ``human`` (the simulated person) and ``states``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from fsm_handover.config import FsmCfg, spec
from fsm_handover.reality import RealityCfg
from fsm_handover.sim_backends.human import BEHAVIOURS

OBJECT_NAMES = ("bottle", "banana", "random")
# the UR3's joints at rest, the hand up and away from the presentation region [rad]
H2R_Q_HOME_RAD = (-1.57, -2.5, 2.2, -1.2, -1.57, -1.57)


@dataclass(frozen=True)
class SpawnCfg:
    """The spawn region (the paper's, in the UR3 base frame) [deg], [m]."""

    phi_deg: tuple[float, float] = spec((255.0, 285.0), lo=0.0, hi=360.0,
                                        doc="azimuth range in x-y")
    theta_deg: tuple[float, float] = spec((0.0, 30.0), lo=-30.0, hi=60.0,
                                          doc="elevation range in x-z")
    rho_m: tuple[float, float] = spec((0.30, 0.40), lo=0.15, hi=0.6,
                                      doc="distance from the robot's base")
    origin_z_m: float = spec(0.0, lo=-0.3, hi=0.5)


@dataclass(frozen=True)
class HumanCfg:
    """The simulated human (see :class:`~fsm_handover.sim_backends.h2r_cell.HumanConfig`)."""

    start_delay_s: float = spec(0.2, lo=0.0, hi=10.0)
    approach_s: float = spec(1.0, lo=0.1, hi=10.0)
    tremor_amplitude_m: float = spec(0.0015, lo=0.0, hi=0.02)
    tremor_freq_hz: tuple[float, float] = spec((0.5, 2.0), lo=0.0, hi=20.0)
    release_fraction: float = spec(0.35, lo=0.0, hi=1.0,
                                   doc="lets go when the robot carries this much of the weight")
    release_hold_s: float = spec(0.08, lo=0.0, hi=2.0)
    release_pull_N: float = spec(12.0, lo=0.5, hi=200.0)
    grip_force_N: float = spec(60.0, lo=1.0, hi=500.0)
    behaviour: Literal[BEHAVIOURS] = "steady"  # type: ignore[valid-type]
    drift_speed_mps: float = spec(0.01, lo=0.0, hi=0.5, doc="drift: speed of the hand")
    drift_max_m: float = spec(0.06, lo=0.0, hi=0.5, doc="drift: how far it drifts")
    late_release_s: float = spec(1.0, lo=0.0, hi=30.0, doc="late_release: the delay")
    touch_N: float = spec(1.0, lo=0.05, hi=50.0, doc="early_release: the touch it feels")
    withdraw_after_s: tuple[float, float] = spec(
        (1.5, 2.5), lo=0.0, hi=60.0, doc="withdraw/represent: after presenting, drawn")
    pull_back_m: float = spec(0.25, lo=0.0, hi=1.0, doc="withdraw/represent: how far")
    represent_pause_s: float = spec(1.5, lo=0.0, hi=60.0, doc="represent: time away")
    represent_shift_m: float = spec(0.03, lo=0.0, hi=0.3, doc="represent: new pose offset")


@dataclass(frozen=True)
class H2RBackendCfg:
    """The physics backend: the human-to-robot cell on pybullet."""

    name: Literal["pybullet"] = "pybullet"
    gui: bool = False
    dt_s: float = spec(0.001, lo=1e-4, hi=0.005)
    num_solver_iterations: int = spec(50, lo=5, hi=500)


@dataclass(frozen=True)
class H2RCameraCfg:
    """The receiver's RGB-D camera, fixed beside the robot (base frame) [m], [px], [deg]."""

    xyz_base_m: tuple[float, float, float] = (0.45, 0.05, 0.40)
    target_base_m: tuple[float, float, float] = (0.0, -0.36, 0.08)
    width_px: int = spec(192, lo=32, hi=1280)
    height_px: int = spec(144, lo=24, hi=960)
    hfov_deg: float = spec(60.0, lo=10.0, hi=150.0)
    rate_hz: float = spec(10.0, lo=0.5, lo_open=False, hi=60.0)
    depth_noise_std_m: float = spec(0.0, lo=0.0, hi=0.05)
    pixel_noise_std: float = spec(0.0, lo=0.0, hi=50.0)


@dataclass(frozen=True)
class H2RRobotCfg:
    """The UR3 with the Allegro hand."""

    q0_rad: tuple[float, float, float, float, float, float] = spec(
        H2R_Q_HOME_RAD, doc="start and home posture of the arm")
    camera: H2RCameraCfg = spec(H2RCameraCfg())


@dataclass(frozen=True)
class H2RRobotsCfg:
    """The robots of the cell: the receiver."""

    receiver: H2RRobotCfg = spec(H2RRobotCfg())


@dataclass(frozen=True)
class H2RControllersCfg:
    """Arm and hand control of the receiver."""

    ik_every: int = spec(4, lo=1, hi=50, doc="control ticks per reach-QP solve")
    hand_force_limit_Nm: float = spec(
        0.4, lo=0.05, hi=5.0, doc="each hand joint's force limit while the fingers close: a "
                                  "firmer close pulls the object out of the person's hand")
    hand_hold_force_Nm: float = spec(
        0.7, lo=0.05, hi=5.0, doc="the hand's force limit once the grip holds (the squeeze "
                                  "that carries the object; the Allegro hand's joints are "
                                  "rated about 0.7 Nm): under 0.4 Nm a bottle held by three "
                                  "fingers slid out when the person let go")
    hand_speed_radps: float = spec(
        6.0, lo=0.1, hi=20.0, doc="the hand's joint speed limit, closing and opening: a slower "
                                  "close pushes the object less before the grip holds")
    margin_m: float = spec(0.03, lo=0.0, hi=0.2, doc="kept from the human hand")
    reach_accel_radps2: float = spec(
        15.0, lo=0.1, hi=1e4, doc="the reach reference's joint acceleration bound [rad/s^2] "
        "(the velocity QP's solution jumps where one leg ends and the next begins)")
    compliant_scale: float = spec(0.25, lo=0.01, hi=1.0)
    reach: Literal["qp", "policy"] = spec("qp", doc="the reach: model-based QP or a policy")
    policy_path: str = spec("", doc="reach: policy: a numpy .npz or stable-baselines3 .zip "
                                     "policy; empty: the shipped PPO policy")
    friction_compensation: bool = spec(
        False, doc="take the UR3's stated friction of the commanded motion off its torques")


@dataclass(frozen=True)
class H2RDetectorCfg:
    """The detector plugin (``oracle``: truth boxes with imperfections; ``h2r_color``: the
    objects' colours; ``dnn``: a learned one-stage model, with an empty ``model_path`` the
    shipped ``h2r_yolo.onnx``, keeping boxes scored ``score_threshold`` or more).
    ``miss_rate`` / ``jitter_px``: the oracle's imperfections."""

    name: str = spec("oracle", plugin="detector")
    miss_rate: float = spec(0.0, lo=0.0, hi=1.0)
    jitter_px: float = spec(0.5, lo=0.0, hi=20.0)
    model_path: str = spec("", doc="dnn: an ONNX model of the classes bottle, banana")
    box_margin_px: int | None = spec(
        None, lo=0, hi=30, doc="how far the tracker looks beyond the detector's box for the "
        "object's colour pixels [px]; none: 3 for a colour or oracle box, 8 for a learned one "
        "(its regressed edges jitter by up to 7 px between frames: the lab banana of seed "
        "443953831 at 0 deg, cut at one end or the other, never looked still)")
    score_threshold: float | None = spec(
        None, lo=0.0, hi=1.0, doc="dnn: boxes scored this or more are kept; none: the model "
        "card's operating point (its score_threshold, chosen on validation images), else 0.5")


@dataclass(frozen=True)
class H2RPerceptionCfg:
    """Perception plugins of the receiver."""

    detector: H2RDetectorCfg = spec(H2RDetectorCfg())


@dataclass(frozen=True)
class H2RStatesCfg:
    """Parameters of the receiver's states."""

    still_speed_mps: float = spec(0.03, lo=0.001, hi=1.0)
    still_hold_s: float = spec(0.3, lo=0.0, hi=5.0)
    lost_after_s: float = spec(0.6, lo=0.05, hi=10.0)
    pre_grasp_m: float = spec(0.05, lo=0.0, hi=0.3)
    approach_speed_mps: float = spec(0.15, lo=0.005, hi=0.5)
    reach_timeout_s: float = spec(8.0, lo=0.5, hi=60.0)
    reach_watch_moved_m: float | None = spec(
        None, lo=0.01, hi=1.0, doc="the reach watches the object and ends `moved` when it is "
        "this far from the planned grasp point (3 frames in a row); none: not watched (the "
        "colour tracker's estimate of an object the arm hides jumps by up to 17 cm)")
    reach_seek_m: float | None = spec(
        None, lo=0.0, hi=0.1, doc="a reach whose last leg arrives without a touch goes on "
        "this much farther [m], slowly, until the palm or the grip pad touches (0: it does "
        "not); none: the perceived class's own (bottle 0.04, banana 0: the thin banana, pushed "
        "on, meets the thumb's base with the palm). 0.04 for the bottle (0.02 before): a "
        "hand-eye error of 25 mm put it farther than the goal, the fingers closed on it "
        "short of the palm and dragged it out of the person's hand")
    reach_shift_m: float | None = spec(
        None, lo=0.0, hi=0.1, doc="the grasp point's shift along the object's axis away from "
        "the person's hand [m]; none: the perceived class's own (0.03 for both; at 0.015 the "
        "two lab presentations whose bottle slid out of the grip succeed, see "
        "ClassModel.grasp_shift_m)")
    grasp_yield_s: float = spec(
        0.2, lo=0.0, hi=1.0, doc="while the fingers close the arm's reference follows the "
        "hand (this time constant [s], the arm's stated friction fed forward, at most 2 cm), "
        "so that closing fingers move the hand to the object instead of pulling the object "
        "out of the person's hand; 0: the reference holds. 0.05 s failed one ideal-world "
        "trial of the CI sweep (an arm link touched the bottle while the hand closed)")
    lift_m: float = spec(0.04, lo=0.0, hi=0.2)
    load_fraction: float = spec(0.7, lo=0.05, hi=2.0)
    take_load_timeout_s: float = spec(5.0, lo=0.5, hi=60.0)
    detect_timeout_s: float = spec(10.0, lo=0.5, hi=120.0)


@dataclass(frozen=True)
class HumanToRobotScenario:
    """A human-to-robot handover scenario (defaults: the paper's protocol)."""

    kind: Literal["h2r"] = spec("h2r", doc="the scenario kind")
    name: str = "human_to_robot"
    seed: int = spec(0, lo=0, hi=2**32 - 1)
    episode_timeout_s: float = spec(20.0, lo=1.0, hi=600.0)
    backend: H2RBackendCfg = spec(H2RBackendCfg())
    robots: H2RRobotsCfg = spec(H2RRobotsCfg())
    controllers: H2RControllersCfg = spec(H2RControllersCfg())
    perception: H2RPerceptionCfg = spec(H2RPerceptionCfg())
    fsm: FsmCfg = spec(FsmCfg())
    object: Literal[OBJECT_NAMES] = "bottle"  # type: ignore[valid-type]
    tilt_deg: float = spec(0.0, lo=0.0, hi=90.0, doc="roll of the object")
    tilt_mode: Literal["fixed", "random"] = spec("fixed", doc="random: tilt drawn in 0-90 deg")
    spawn: SpawnCfg = spec(SpawnCfg())
    human: HumanCfg = spec(HumanCfg())
    states: H2RStatesCfg = spec(H2RStatesCfg())
    reality: RealityCfg = spec(
        RealityCfg(), doc="how the simulated world differs from the robots' model")
