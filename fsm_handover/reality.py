"""The reality gap: how the simulated world differs from what the robots believe.

Every scenario kind has a ``reality:`` section (:class:`RealityCfg`). Only the backend reads
it: the controllers keep the URDF and CAD model, the perception keeps the nominal camera
intrinsics and hand-eye pose, and none of the agents' objects hold the section or its draw
(the object-graph tests check it). :func:`draw` turns the section and an episode seed into one
:class:`RealityDraw` of concrete numbers (per-joint friction factors, per-link mass errors,
the payload's error, the camera's errors, the torque sensors' biases), seeded apart from the
rest of the episode so that adding a reality gap moves nothing else.

Profiles (``reality.profile``); every quantity can also be set on its own (a value given
replaces the profile's, so ``--sweep reality.torque_noise_Nm=0,0.1,0.2`` works):

``ideal``
    today's world: the simulator is the model (every quantity 0, friction scale 0).
``lab``
    figures for a Panda, a UR3 and a D435 / L515 class camera as a lab meets them; the
    source of each figure is in :data:`PROFILES`. Figures marked *stated* are this project's
    engineering estimates (no datasheet gives them); the others cite their source.
``harsh``
    each ``lab`` magnitude doubled (the latency too).

Joint friction of the Panda: the model identified by Gaz, Cognetti, Oliva, Robuffo Giordano
and De Luca, "Dynamic identification of the Franka Emika Panda robot with retrieval of
feasible parameters using penalty-based optimization", RA-L 4(4), 2019 (:data:`PANDA_PHI`),
scaled by ``joint_friction_scale`` and, with ``joint_friction_spread`` > 0, by a seeded
per-joint factor drawn uniformly in ``[1 - spread, 1 + spread]`` (a real arm differs from the
identified mean). The UR3's model is *stated* (:data:`UR3_FRICTION`): no identified model of
its joint friction is published with parameters; Coulomb ``0.025 x`` its rated torque,
smoothed by ``tanh(dq / 0.02 rad/s)``, plus a viscous term.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Literal

import numpy as np

from fsm_handover.config import spec

PROFILE_NAMES = ("ideal", "lab", "harsh")

# Gaz et al. 2019, Table of friction parameters (phi_1, phi_2, phi_3 per joint).
PANDA_PHI = (
    (0.54615, 0.87224, 0.64068, 1.2794, 0.83904, 0.30301, 0.56489),
    (5.1181, 9.0657, 10.136, 5.5903, 8.3469, 17.133, 10.336),
    (0.039533, 0.025882, -0.04607, 0.036194, 0.026226, -0.021047, 0.0035526),
)

# Stated UR3 model: tau_f = c * tanh(dq / v_s) + b * dq; rated torques 56, 56, 28, 12, 12, 12 Nm
# (Universal Robots UR3 technical specifications, joint sizes 1/1/1/0/0/0).
UR3_FRICTION = {
    "coulomb_Nm": (1.4, 1.4, 0.7, 0.3, 0.3, 0.3),
    "viscous_Nms": (0.6, 0.6, 0.4, 0.15, 0.15, 0.15),
    "v_s_radps": 0.02,
}

#: The figures of each profile, with their sources (``harsh`` is ``lab`` doubled).
PROFILES: dict[str, dict[str, float]] = {
    "ideal": {},
    "lab": {
        # Gaz et al. 2019 identified friction (scale 1) with a per-joint spread of 0.7-1.3
        # (stated: the spread between individual arms is not published).
        "joint_friction_scale": 1.0,
        "joint_friction_spread": 0.3,
        # stated: CAD / URDF link masses against a real arm; Gaz et al. 2019 report identified
        # masses that differ from the URDF's by this order.
        "link_mass_error_frac": 0.05,
        # stated: a machined shaft against its CAD mass (material density, bores, coating).
        "payload_mass_error_frac": 0.10,
        # stated: offset of a strain-gauge joint torque sensor after warm-up, per joint
        # (uniform in +-bias), and its white noise (standard deviation).
        "torque_bias_Nm": 0.2,
        "torque_noise_Nm": 0.05,
        # stated: a 19-bit absolute encoder's step (2 pi / 2^19) and white noise of a tenth of
        # it (measured here: 1e-5 rad of white noise, differentiated at 1 kHz, is 3 N of
        # force noise on the observer, more than a real Panda's estimate shows).
        "encoder_noise_rad": 1e-6,
        "encoder_resolution_rad": 1.2e-5,
        # Franka Control Interface: commands are applied in the next 1 kHz cycle.
        "latency_ticks": 1,
        # stated: factory intrinsics of a D435 / L515 class camera against a calibrated model.
        "camera_focal_error_frac": 0.01,
        "camera_center_error_px": 3.0,
        # stated: a camera bracket made from CAD, before hand-eye calibration.
        "hand_eye_error_mm": 2.0,
        "hand_eye_error_deg": 0.5,
        # Intel RealSense D400 datasheet: depth RMS error < 2 % at 2 m; 0.5 % at the 0.3-0.6 m
        # of these scenes (stated, scaled with z^2 of a stereo camera) ~ 2 mm.
        "depth_noise_std_m": 0.002,
        # stated: sensor noise of a consumer RGB camera in 8-bit levels.
        "pixel_noise_std": 2.0,
        # stated: lighting changes between episodes (direction spread, fraction of intensity).
        "lighting_variation": 0.3,
        # stated: frames in which the marker is hidden (a passing arm, a reflection).
        "marker_dropout_rate": 0.05,
    },
}
PROFILES["harsh"] = {k: (2 * v if k != "latency_ticks" else 2 * int(v))
                     for k, v in PROFILES["lab"].items()}


def _q(*, hi: float, doc: str):
    return spec(None, lo=0.0, hi=hi, doc=doc)


@dataclass(frozen=True)
class RealityCfg:
    """The reality gap (read by the backend only). A quantity left out takes the profile's."""

    profile: Literal[PROFILE_NAMES] = spec(  # type: ignore[valid-type]
        "ideal", doc="ideal (the simulator is the model), lab (a real cell), harsh (lab x 2)"
    )
    joint_friction_scale: float | None = _q(
        hi=20.0, doc="identified joint friction (Gaz et al. 2019 for the Panda) x this")
    joint_friction_spread: float | None = _q(
        hi=0.9, doc="seeded per-joint friction factor in [1 - spread, 1 + spread]")
    link_mass_error_frac: float | None = _q(
        hi=0.9, doc="arm link mass and inertia errors, uniform in +-this (seeded)")
    payload_mass_error_frac: float | None = _q(
        hi=0.9, doc="object mass error against its CAD value, uniform in +-this (seeded)")
    torque_bias_Nm: float | None = _q(hi=20.0, doc="joint torque sensor bias, uniform in +-this")
    torque_noise_Nm: float | None = _q(hi=20.0, doc="joint torque sensor white noise (std)")
    encoder_noise_rad: float | None = _q(hi=0.1, doc="joint encoder white noise (std)")
    encoder_resolution_rad: float | None = _q(hi=0.1, doc="joint encoder step (0 = none)")
    latency_ticks: int | None = spec(
        None, lo=0, hi=100, doc="torque commands act this many control ticks late")
    camera_focal_error_frac: float | None = _q(
        hi=0.5, doc="true focal length off the nominal by this fraction (sign seeded)")
    camera_center_error_px: float | None = _q(
        hi=100.0, doc="true principal point off the nominal by this much (direction seeded)")
    hand_eye_error_mm: float | None = _q(
        hi=100.0, doc="true camera mount off the nominal by this distance (direction seeded)")
    hand_eye_error_deg: float | None = _q(
        hi=30.0, doc="true camera mount turned off the nominal by this angle (axis seeded)")
    depth_noise_std_m: float | None = _q(hi=0.1, doc="depth white noise (std) added")
    pixel_noise_std: float | None = _q(hi=50.0, doc="RGB white noise (std, 8-bit levels) added")
    lighting_variation: float | None = _q(
        hi=1.0, doc="light direction and intensity change between episodes (fraction)")
    marker_dropout_rate: float | None = _q(
        hi=1.0, doc="fraction of camera frames in which the giver's marker is hidden")


QUANTITIES = tuple(f.name for f in fields(RealityCfg) if f.name != "profile")


@dataclass(frozen=True)
class CameraError:
    """How one true camera differs from its nominal model."""

    focal_scale: float = 1.0
    center_offset_px: tuple[float, float] = (0.0, 0.0)
    T_nominal_true: tuple[tuple[float, ...], ...] = tuple(map(tuple, np.eye(4)))
    light_direction: tuple[float, float, float] | None = None
    light_gain: float = 1.0
    pixel_noise_std: float = 0.0
    depth_noise_std_m: float = 0.0

    @property
    def is_ideal(self) -> bool:
        return (self.focal_scale == 1.0 and self.center_offset_px == (0.0, 0.0)
                and np.array_equal(np.array(self.T_nominal_true), np.eye(4))
                and self.light_direction is None and self.pixel_noise_std == 0.0
                and self.depth_noise_std_m == 0.0)


@dataclass(frozen=True)
class JointDraw:
    """One arm's drawn joint-level reality (n joints)."""

    friction: str  # "panda" | "ur3" | "none"
    friction_factor: tuple[float, ...]
    torque_bias_Nm: tuple[float, ...]
    torque_noise_Nm: float
    encoder_noise_rad: float
    encoder_resolution_rad: float
    latency_ticks: int
    link_mass_factor: tuple[float, ...]  # per link, arm links in order of the body
    seed: int

    @property
    def is_ideal(self) -> bool:
        return (self.friction == "none" and not any(self.torque_bias_Nm)
                and self.torque_noise_Nm == 0.0 and self.encoder_noise_rad == 0.0
                and self.encoder_resolution_rad == 0.0 and self.latency_ticks == 0)


@dataclass(frozen=True)
class RealityDraw:
    """The reality of one episode: resolved quantities and the seeded draws of each part."""

    values: dict[str, float]
    seed: int

    def value(self, name: str) -> float:
        return self.values[name]

    @property
    def is_ideal(self) -> bool:
        return all(v == 0 for v in self.values.values())

    def rng(self, *tags: str) -> np.random.Generator:
        """A generator for one part of the world (``"giver"``, ``"camera"``, ...)."""
        words = [self.seed] + [sum((i + 1) * ord(c) for i, c in enumerate(t)) for t in tags]
        return np.random.default_rng(np.random.SeedSequence(words))

    def joints(self, robot: str, n_joints: int, n_links: int, friction: str) -> JointDraw:
        """The drawn joint-level reality of arm ``robot`` (``friction``: its model's name)."""
        g = self.rng(robot, "joints")
        v = self.values
        spread = v["joint_friction_spread"]
        factor = v["joint_friction_scale"] * (1.0 + spread * g.uniform(-1.0, 1.0, n_joints))
        bias = v["torque_bias_Nm"] * g.uniform(-1.0, 1.0, n_joints)
        mass = 1.0 + v["link_mass_error_frac"] * g.uniform(-1.0, 1.0, n_links)
        return JointDraw(
            friction=friction if v["joint_friction_scale"] > 0 else "none",
            friction_factor=tuple(float(x) for x in factor),
            torque_bias_Nm=tuple(float(x) for x in bias),
            torque_noise_Nm=v["torque_noise_Nm"],
            encoder_noise_rad=v["encoder_noise_rad"],
            encoder_resolution_rad=v["encoder_resolution_rad"],
            latency_ticks=int(v["latency_ticks"]),
            link_mass_factor=tuple(float(x) for x in mass),
            seed=int(g.integers(2**31)),
        )

    def payload_mass_factor(self, name: str) -> float:
        """True mass / CAD mass of object ``name``."""
        return float(1.0 + self.values["payload_mass_error_frac"]
                     * self.rng(name, "payload").uniform(-1.0, 1.0))

    def camera(self, name: str, width_px: int) -> CameraError:
        """The drawn errors of camera ``name`` (image width, for the centre offset's scale)."""
        from fsm_handover.frames import make_T

        v = self.values
        g = self.rng(name, "camera")
        sign = 1.0 if g.uniform() < 0.5 else -1.0
        focal = 1.0 + sign * v["camera_focal_error_frac"]
        ang = g.uniform(0.0, 2 * math.pi)
        c = v["camera_center_error_px"] * width_px / 640.0
        center = (float(c * math.cos(ang)), float(c * math.sin(ang)))
        d = g.normal(size=3)
        d /= np.linalg.norm(d)
        axis = g.normal(size=3)
        axis /= np.linalg.norm(axis)
        th = math.radians(v["hand_eye_error_deg"])
        K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        R = np.eye(3) + math.sin(th) * K + (1 - math.cos(th)) * (K @ K)
        T = make_T(R, d * v["hand_eye_error_mm"] * 1e-3)
        light = None
        gain = 1.0
        lv = v["lighting_variation"]
        if lv > 0:
            base = np.array([0.3, 0.2, 1.0])
            light_d = base / np.linalg.norm(base) + lv * g.normal(size=3)
            light_d[2] = abs(light_d[2]) + 0.2  # the light stays above the table
            light = tuple(float(x) for x in light_d / np.linalg.norm(light_d))
            gain = float(np.clip(1.0 + lv * g.uniform(-1.0, 1.0) * 0.5, 0.3, 1.7))
        return CameraError(
            focal_scale=float(focal),
            center_offset_px=center,
            T_nominal_true=tuple(map(tuple, T)),
            light_direction=light,
            light_gain=gain,
            pixel_noise_std=v["pixel_noise_std"],
            depth_noise_std_m=v["depth_noise_std_m"],
        )


def resolve(cfg: RealityCfg) -> dict[str, float]:
    """The value of every quantity: the one set, else the profile's, else 0."""
    prof = PROFILES[cfg.profile]
    out: dict[str, float] = {}
    for name in QUANTITIES:
        v = getattr(cfg, name)
        out[name] = prof.get(name, 0) if v is None else v
    out["latency_ticks"] = int(out["latency_ticks"])
    return out


def draw(cfg: RealityCfg, seed: int) -> RealityDraw:
    """The reality of the episode of seed ``seed``."""
    return RealityDraw(values=resolve(cfg), seed=int(seed) ^ 0x5EA1)


def world_draw(cfg: RealityCfg, seed: int) -> RealityDraw | None:
    """The backend's draw of the episode of seed ``seed`` (None in the ideal world)."""
    d = draw(cfg, seed)
    return None if d.is_ideal else d


def ideal(cfg: RealityCfg | None = None) -> RealityCfg:
    """``cfg`` with every quantity zero (the ``ideal`` profile, nothing set)."""
    return replace(cfg or RealityCfg(), profile="ideal", **{q: None for q in QUANTITIES})


def agent_view(sc):
    """The scenario as an agent may know it: without its ``reality:`` section (a robot knows
    its task and its model, not how the world departs from the model)."""
    return replace(sc, reality=None)


# -------------------------------------------------------------------- friction models


_P1, _P2, _P3 = (np.asarray(a, dtype=float) for a in PANDA_PHI)
_P_REST = _P1 / (1.0 + np.exp(-_P2 * _P3))  # each joint's sigmoid at rest, taken off
_EXP_MAX = 700.0  # exp beyond it overflows; the sigmoid there is 0 to double precision


def panda_friction(dq: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """Gaz et al. 2019 joint friction torque [Nm] at joint velocities ``dq`` [rad/s] (7,),
    each joint's term multiplied by ``factor`` (7,); zero at rest."""
    tau = _P1 / (1.0 + np.exp(np.minimum(-_P2 * (dq + _P3), _EXP_MAX))) - _P_REST
    return factor * tau


_UR3_C = np.asarray(UR3_FRICTION["coulomb_Nm"], dtype=float)
_UR3_B = np.asarray(UR3_FRICTION["viscous_Nms"], dtype=float)


def ur3_friction(dq: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """The stated UR3 friction torque [Nm] (:data:`UR3_FRICTION`) at ``dq`` [rad/s] (6,)."""
    return factor * (_UR3_C * np.tanh(dq / UR3_FRICTION["v_s_radps"]) + _UR3_B * dq)


FRICTION_MODELS = {"panda": panda_friction, "ur3": ur3_friction}


def nominal_friction(arm: str):
    """The published (or stated) friction model of ``arm`` at its nominal magnitude, as a
    controller that compensates friction knows it: ``dq [rad/s] -> tau [Nm]``. A simulated
    arm under ``lab`` differs from it by its seeded per-joint factor, unknown to the robot."""
    model = FRICTION_MODELS[arm]

    def friction(dq: np.ndarray) -> np.ndarray:
        return model(np.asarray(dq, dtype=float), 1.0)

    return friction
