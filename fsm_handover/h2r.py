"""The human-to-robot handover scenario: schema, episode runner, tilt sweep and CLI glue.

One episode: a seeded presentation pose in the original spawn region (azimuth
17/12 pi <= phi <= 19/12 pi in x-y, elevation 0 <= theta <= pi/6 in x-z, distance ``rho`` from
the UR3's base), the object rolled by ``tilt_deg`` about the robot-to-object direction; the
human presents it, the receiver machine (``states/h2r``) takes it. Physics and control run
at ``1 / backend_dt_s``, the machine at ``fsm.rate_hz``, the camera at ``camera.rate_hz``,
all on simulation time.

The outcome is judged from the simulator's truth, not the agent's belief:

- ``wrong_contact``: the robot touched the human, or touched the object with an arm link
  before the grasp;
- ``success``: the machine ended in ``done``, the human let go, the object is in the robot's
  hand (touching it, not the floor);
- ``miss``: the machine ended but the object is not in the hand;
- otherwise the machine's failure (``lost_track``, ``unreachable``, ``timeout``, ...).
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from fsm_handover.config import apply_overrides, read_yaml, spec, to_dict, validate
from fsm_handover.errors import ConfigError
from fsm_handover.frames import make_T, rot_x
from fsm_handover.stats import wilson_interval

PAPER_SUCCESS = {"0": 0.81, "30": 0.77, "60": 0.54, "90": 0.0, "random": 0.63}
OBJECT_NAMES = ("bottle", "banana", "random")
# the reach QP's joint window (lo, hi) [rad] (None: the URDF limit): shoulder pan towards the
# presentation side, upper arm above the horizontal and elbow up, so the arm stays in one
# posture family and never swings its upper arm down past the object; wrist 2 stays clear of
# its singularity at 0 (wrist 1 and wrist 3 axes aligned), through which the hand would flip
REACH_Q_WINDOW_RAD = ((-2.9, -0.2), (-3.0, 0.0), (0.2, 2.9), (None, None), (None, -0.3),
                      (None, None))


def mount_capsule(height_m: float) -> tuple[tuple[tuple[float, ...], ...], float]:
    """The robot's own mount in its base frame: the pedestal from the floor up to the base,
    as ``((p0, p1), radius)`` [m] (what the robot knows of where it stands)."""
    from fsm_handover.sim_backends.h2r_assets import PEDESTAL_RADIUS_M

    return ((0.0, 0.0, -float(height_m)), (0.0, 0.0, 0.0)), PEDESTAL_RADIUS_M


# ---------------------------------------------------------------------------- schema
@dataclass(frozen=True)
class SpawnCfg:
    """The spawn region (the paper's, in the UR3 base frame) [deg], [m]."""

    phi_deg: tuple[float, float] = spec((255.0, 285.0), lo=0.0, hi=360.0)
    theta_deg: tuple[float, float] = spec((0.0, 30.0), lo=-30.0, hi=60.0)
    rho_m: tuple[float, float] = spec((0.30, 0.40), lo=0.15, hi=0.6)
    origin_z_m: float = spec(0.0, lo=-0.3, hi=0.5)


@dataclass(frozen=True)
class HumanCfg:
    """The simulated human (see :class:`~fsm_handover.sim_backends.h2r_cell.HumanConfig`)."""

    start_delay_s: float = spec(0.2, lo=0.0, hi=10.0)
    approach_s: float = spec(1.0, lo=0.1, hi=10.0)
    tremor_amplitude_m: float = spec(0.0015, lo=0.0, hi=0.02)
    tremor_freq_hz: tuple[float, float] = spec((0.5, 2.0), lo=0.0, hi=20.0)
    release_fraction: float = spec(0.35, lo=0.0, hi=1.0)
    release_hold_s: float = spec(0.08, lo=0.0, hi=2.0)
    release_pull_N: float = spec(12.0, lo=0.5, hi=200.0)
    grip_force_N: float = spec(60.0, lo=1.0, hi=500.0)


@dataclass(frozen=True)
class H2RCameraCfg:
    """The RGB-D camera fixed beside the robot (base frame) [m], [px], [deg], [Hz]."""

    xyz_base_m: tuple[float, float, float] = (0.45, 0.05, 0.40)
    target_base_m: tuple[float, float, float] = (0.0, -0.36, 0.08)
    width_px: int = spec(192, lo=32, hi=1280)
    height_px: int = spec(144, lo=24, hi=960)
    hfov_deg: float = spec(60.0, lo=10.0, hi=150.0)
    rate_hz: float = spec(10.0, lo=0.5, lo_open=False, hi=60.0)
    depth_noise_std_m: float = spec(0.0, lo=0.0, hi=0.05)
    pixel_noise_std: float = spec(0.0, lo=0.0, hi=50.0)


@dataclass(frozen=True)
class H2RDetectorCfg:
    """The detector plugin (``oracle``: truth boxes with imperfections; ``h2r_color``)."""

    name: str = spec("oracle", plugin="detector")
    miss_rate: float = spec(0.0, lo=0.0, hi=1.0)
    jitter_px: float = spec(0.5, lo=0.0, hi=20.0)


@dataclass(frozen=True)
class H2RControlCfg:
    """Arm and hand control."""

    ik_every: int = spec(4, lo=1, hi=50)
    hand_force_limit_Nm: float = spec(0.4, lo=0.05, hi=5.0)
    margin_m: float = spec(0.03, lo=0.0, hi=0.2, doc="kept from the human hand")
    compliant_scale: float = spec(0.25, lo=0.01, hi=1.0)
    q_home_rad: tuple[float, float, float, float, float, float] = (
        -1.57, -2.5, 2.2, -1.2, -1.57, -1.57,
    )
    reach_controller: Literal["qp", "policy"] = "qp"
    policy_path: str = ""


@dataclass(frozen=True)
class H2RStatesCfg:
    """Parameters of the receiver's states."""

    still_speed_mps: float = spec(0.03, lo=0.001, hi=1.0)
    still_hold_s: float = spec(0.3, lo=0.0, hi=5.0)
    lost_after_s: float = spec(0.6, lo=0.05, hi=10.0)
    pre_grasp_m: float = spec(0.05, lo=0.0, hi=0.3)
    approach_speed_mps: float = spec(0.15, lo=0.005, hi=0.5)
    reach_timeout_s: float = spec(8.0, lo=0.5, hi=60.0)
    lift_m: float = spec(0.04, lo=0.0, hi=0.2)
    load_fraction: float = spec(0.7, lo=0.05, hi=2.0)
    take_load_timeout_s: float = spec(5.0, lo=0.5, hi=60.0)
    detect_timeout_s: float = spec(10.0, lo=0.5, hi=120.0)


@dataclass(frozen=True)
class HumanToRobotScenario:
    """A human-to-robot handover scenario (defaults: the paper's protocol)."""

    name: str = "human_to_robot"
    seed: int = spec(0, lo=0, hi=2**32 - 1)
    object: Literal[OBJECT_NAMES] = "bottle"  # type: ignore[valid-type]
    tilt_deg: float = spec(0.0, lo=0.0, hi=90.0, doc="roll of the object")
    tilt_mode: Literal["fixed", "random"] = "fixed"
    episode_timeout_s: float = spec(20.0, lo=1.0, hi=600.0)
    backend_dt_s: float = spec(0.001, lo=1e-4, hi=0.005)
    fsm_rate_hz: float = spec(100.0, lo=10.0, hi=1000.0)
    num_solver_iterations: int = spec(50, lo=5, hi=500)
    spawn: SpawnCfg = spec(SpawnCfg())
    human: HumanCfg = spec(HumanCfg())
    camera: H2RCameraCfg = spec(H2RCameraCfg())
    detector: H2RDetectorCfg = spec(H2RDetectorCfg())
    control: H2RControlCfg = spec(H2RControlCfg())
    states: H2RStatesCfg = spec(H2RStatesCfg())


def _register_plugins() -> None:
    import fsm_handover.perception.object_color_detector  # noqa: F401  (registers h2r_color)


def load_h2r_scenario(path: str | Path, overrides: list[str] | tuple[str, ...] = ()
                      ) -> HumanToRobotScenario:
    """Read, override and validate a human-to-robot scenario file."""
    _register_plugins()
    data = read_yaml(path)
    data = apply_overrides(data, _alias_overrides(list(overrides)), file=str(path))
    return validate(data, file=str(path), cls=HumanToRobotScenario)


def _alias_overrides(overrides: list[str]) -> list[str]:
    """``tilt_deg=random`` means ``tilt_mode=random`` (the sweep's value)."""
    out = []
    for o in overrides:
        key, _, val = o.partition("=")
        if key.strip() == "tilt_deg" and val.strip() == "random":
            out.append("tilt_mode=random")
        elif key.strip() == "tilt_deg":
            out.extend([o, "tilt_mode=fixed"])
        else:
            out.append(o)
    return out


# ---------------------------------------------------------------------------- sampling
@dataclass(frozen=True)
class Presentation:
    """A sampled presentation: object, angles [rad], distance [m], tilt [deg], pose."""

    object_name: str
    phi_rad: float
    theta_rad: float
    rho_m: float
    tilt_deg: float
    T_base_obj: np.ndarray


def presentation_pose(phi_rad: float, theta_rad: float, rho_m: float, tilt_rad: float,
                      origin_z_m: float = 0.0) -> np.ndarray:
    """``T_base_obj`` at azimuth ``phi`` / elevation ``theta`` / distance ``rho`` from the base,
    object x towards the robot (horizontal), z up, then rolled by ``tilt`` about x."""
    c = math.cos(theta_rad)
    p = np.array([rho_m * c * math.cos(phi_rad), rho_m * c * math.sin(phi_rad),
                  origin_z_m + rho_m * math.sin(theta_rad)])
    x = -np.array([p[0], p[1], 0.0])
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    R = np.column_stack([x, np.cross(z, x), z]) @ rot_x(tilt_rad)
    return make_T(R, p)


def sample_presentation(sc: HumanToRobotScenario, seed: int) -> Presentation:
    """The seeded presentation of one episode."""
    rng = np.random.default_rng([int(seed), 6])
    s = sc.spawn
    obj = sc.object if sc.object != "random" else ("bottle", "banana")[int(rng.integers(2))]
    phi = math.radians(rng.uniform(*s.phi_deg))
    theta = math.radians(rng.uniform(*s.theta_deg))
    rho = float(rng.uniform(*s.rho_m))
    tilt = float(rng.uniform(0.0, 90.0)) if sc.tilt_mode == "random" else float(sc.tilt_deg)
    T = presentation_pose(phi, theta, rho, math.radians(tilt), s.origin_z_m)
    return Presentation(obj, phi, theta, rho, tilt, T)


# ---------------------------------------------------------------------------- episode
def _cell_config(sc: HumanToRobotScenario, pres: Presentation, seed: int):
    from fsm_handover.sim_backends.h2r_cell import (
        FixedCameraConfig,
        H2RCellConfig,
        HandConfig,
        HumanConfig,
    )

    h, c = sc.human, sc.camera
    return H2RCellConfig(
        object_name=pres.object_name,
        T_base_obj_present=tuple(map(tuple, pres.T_base_obj)),
        q0_rad=sc.control.q_home_rad,
        dt_s=sc.backend_dt_s,
        num_solver_iterations=sc.num_solver_iterations,
        camera=FixedCameraConfig(
            xyz_base_m=c.xyz_base_m, target_base_m=c.target_base_m, width_px=c.width_px,
            height_px=c.height_px, hfov_deg=c.hfov_deg, rate_hz=c.rate_hz,
            depth_noise_std_m=c.depth_noise_std_m, pixel_noise_std=c.pixel_noise_std,
        ),
        human=HumanConfig(
            start_delay_s=h.start_delay_s, approach_s=h.approach_s,
            tremor_amplitude_m=h.tremor_amplitude_m, tremor_freq_hz=h.tremor_freq_hz,
            release_fraction=h.release_fraction, release_hold_s=h.release_hold_s,
            release_pull_N=h.release_pull_N, grip_force_N=h.grip_force_N,
        ),
        hand=HandConfig(force_limit_Nm=sc.control.hand_force_limit_Nm),
        seed=int(seed),
    )


def _detector(sc: HumanToRobotScenario, cell, seed: int):
    from fsm_handover import plugins
    from fsm_handover.perception import Detection

    _register_plugins()
    cls = plugins.get("detector", sc.detector.name, key="detector.name")
    if sc.detector.name == "oracle":
        name = cell.spec.name

        def project() -> list:
            box = cell.truth.object_box_px(cell.camera)
            return [] if box is None else [Detection(name, box)]

        return cls(project, miss_rate=sc.detector.miss_rate, jitter_px=sc.detector.jitter_px,
                   seed=int(seed) + 2)
    return cls()


def build_receiver(sc: HumanToRobotScenario, cell, seed: int):
    """The receiver agent and its machine for one episode (the agent sees only the robot)."""
    from fsm_handover.states.h2r.agent import ArmGains, ReceiverAgent
    from fsm_handover.states.h2r.machine import build_receiver_machine

    agent = ReceiverAgent(
        cell.robot, str(cell.assets.robot_urdf), _detector(sc, cell, seed), lambda: cell.t_s,
        dt_s=sc.backend_dt_s, ik_every=sc.control.ik_every, q_home_rad=sc.control.q_home_rad,
        gains=ArmGains(compliant_scale=sc.control.compliant_scale),
        reach_qp_kwargs={"margin_m": sc.control.margin_m, "q_window_rad": REACH_Q_WINDOW_RAD,
                         "obstacles": (mount_capsule(cell.cfg.base_xyz_m[2]),)},
        hand_force_limit_Nm=sc.control.hand_force_limit_Nm,
    )
    st = sc.states
    params = {
        "detect": {"timeout_s": st.detect_timeout_s},
        "track": {"speed_mps": st.still_speed_mps, "hold_s": st.still_hold_s,
                  "lost_after_s": st.lost_after_s},
        "reach": {"pre_m": st.pre_grasp_m, "approach_speed_mps": st.approach_speed_mps,
                  "timeout_s": st.reach_timeout_s},
        "take_load": {"lift_m": st.lift_m, "load_fraction": st.load_fraction,
                      "timeout_s": st.take_load_timeout_s},
    }
    reach_state = None
    if sc.control.reach_controller == "policy":
        from fsm_handover.rl import PolicyReach, load_policy

        reach_state = PolicyReach(load_policy(sc.control.policy_path),
                                  timeout_s=st.reach_timeout_s)
    return agent, build_receiver_machine(params, reach_state)


def run_h2r_episode(scenario: HumanToRobotScenario, seed: int | None = None,
                    out_dir: str | Path | None = None) -> dict[str, Any]:
    """Run one episode; returns its summary (and writes ``trace.jsonl`` / ``summary.json``
    into ``out_dir`` if given). Runtime faults end as outcomes, never as exceptions."""
    from fsm_handover.agent import AgentContext
    from fsm_handover.sim_backends.h2r_cell import H2RCell
    from fsm_handover.trace import SignalRecord, TraceRecorder, TransitionRecord, write_trace

    sc = scenario
    seed = int(sc.seed if seed is None else seed)
    wall0 = time.perf_counter()
    pres = sample_presentation(sc, seed)
    cell = H2RCell(_cell_config(sc, pres, seed))
    rec = TraceRecorder()
    human_contacts: set[str] = set()
    wrong_contacts: set[str] = set()
    result: dict[str, Any] = {}
    try:
        agent, machine = build_receiver(sc, cell, seed)
        machine.add_listener(rec)
        ctx = AgentContext(t_s=0.0, agent="receiver", cfg=sc, robot=agent)
        every = max(1, int(round(1.0 / (sc.fsm_rate_hz * sc.backend_dt_s))))
        human_phase = cell.human.phase
        outcome = None
        crashed = None
        while cell.t_s < sc.episode_timeout_s:
            cell.step()
            agent.control_tick()
            if cell.n_steps % every:
                continue
            ctx.t_s = cell.t_s
            agent.perceive()
            active = machine.active_path or "detect"
            # truth, for the metrics only
            human_contacts.update(cell.truth.robot_contacts("human_hand"))
            if active in ("detect", "track", "reach"):
                for link in cell.truth.robot_contacts("object"):
                    if link not in ("palm_link", "grip_pad"):
                        wrong_contacts.add(link)
            if cell.human.phase != human_phase:
                rec(TransitionRecord(machine.tick_count, cell.t_s, "human", human_phase,
                                     cell.human.phase_log[-1][2], cell.human.phase))
                human_phase = cell.human.phase
            if cell.n_steps % (every * 10) == 0:
                T = cell.truth.T_base_grip()
                rec(SignalRecord(cell.t_s, "receiver", "p_base_grip_m", T[:3, 3]))
                rec(SignalRecord(cell.t_s, "human", "support_N", cell.human.support_N))
                rec(SignalRecord(cell.t_s, "receiver", "load_N", agent.load_N()))
            try:
                outcome = machine.tick(ctx)
            except Exception as exc:  # a fault must end as an outcome, never a crash
                crashed = f"{type(exc).__name__}: {exc}"
                machine.stop(ctx, "fault")
                break
            if outcome is not None:
                break
        if outcome is None and crashed is None:
            machine.stop(ctx, "episode_timeout")
        held = cell.truth.robot_contacts("object")
        hand_links = [n for n in held if n not in ("forearm_link", "wrist_1_link",
                                                   "wrist_2_link", "wrist_3_link")]
        in_hand = bool(hand_links) and not cell.truth.object_touches("floor")
        released = not cell.truth.human_holding()
        bb = ctx.blackboard
        failure = bb.get("failure")
        if crashed:
            truth_outcome = "fault"
        elif human_contacts or wrong_contacts:
            truth_outcome = "wrong_contact"
        elif outcome == "done" and in_hand and released:
            truth_outcome = "success"
        elif outcome == "done":
            truth_outcome = "miss"
        elif failure:
            reason = failure.split(":", 1)[1]
            truth_outcome = {"dropped": "miss", "timeout": f"timeout_{failure.split(':')[0]}"}.get(
                reason, reason)
        else:
            truth_outcome = "episode_timeout"
        t_det, t_grasp = bb.get("t_detected_s"), bb.get("t_grasped_s")
        grip_err = None
        if bb.get("goal") is not None:
            grip_err = float(np.linalg.norm(cell.truth.T_base_grip()[:3, 3]
                                            - cell.truth.p_base_grasp_m()))
        result = {
            "seed": seed,
            "outcome": truth_outcome,
            "success": truth_outcome == "success",
            "fsm_outcome": outcome,
            "failure": failure,
            "fault": crashed,
            "object": pres.object_name,
            "tilt_deg": pres.tilt_deg,
            "phi_deg": math.degrees(pres.phi_rad),
            "theta_deg": math.degrees(pres.theta_rad),
            "rho_m": pres.rho_m,
            "t_detected_s": t_det,
            "t_grasped_s": t_grasp,
            # both times are whole machine ticks: rounded so that a difference of 5.00 s is
            # 5.0 and not 5.000000000000001
            "time_to_grasp_s": (round(t_grasp - t_det, 6) if (t_det is not None and t_grasp)
                                else None),
            "duration_s": cell.t_s,
            "human_contacts": sorted(human_contacts),
            "wrong_contacts": sorted(wrong_contacts),
            "human_release": cell.human.release_reason,
            "load_at_release_N": bb.get("load_N"),
            "object_weight_N": cell.truth.object_weight_N(),
            "object_in_hand_links": list(held),
            "grip_to_grasp_m_end": grip_err,
            "n_frames": agent.n_frames,
            "wall_s": time.perf_counter() - wall0,
        }
    finally:
        cell.close()
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        write_trace(out / "trace.jsonl", rec.records)
        (out / "summary.json").write_text(json.dumps(result, indent=2))
    return result


# ---------------------------------------------------------------------------- campaigns
def h2r_trial(job) -> dict[str, Any]:
    """Campaign worker: one episode of ``job`` (a :class:`~fsm_handover.campaign.TrialJob`)."""
    sc = load_h2r_scenario(job.scenario, list(job.overrides))
    out = None if job.out_dir is None else Path(job.out_dir) / f"trial_{job.index:04d}"
    res = run_h2r_episode(sc, job.seed, out)
    res["params"] = dict(job.params)
    return res


def parse_sweep(text: str, scenario: HumanToRobotScenario, file: str | None = None
                ) -> tuple[str, list[str]]:
    """``key=v1,v2,...`` -> (key, values); the key must be a scalar key of the scenario."""
    if "=" not in text:
        raise ConfigError(f"--sweep expects key=v1,v2,..., found {text!r}", file=file,
                          key="--sweep")
    key, _, vals = text.partition("=")
    key = key.strip()
    values = [v.strip() for v in vals.split(",") if v.strip()]
    if not values:
        raise ConfigError("--sweep needs at least one value", file=file, key=key)
    node: Any = scenario
    for part in key.split("."):
        if not dataclasses.is_dataclass(node) or part not in {f.name for f in
                                                               dataclasses.fields(node)}:
            valid = [f.name for f in dataclasses.fields(node)] if dataclasses.is_dataclass(
                node) else []
            raise ConfigError(f"--sweep: unknown key (valid here: {', '.join(valid)})",
                              file=file, key=key)
        node = getattr(node, part)
    if dataclasses.is_dataclass(node) or isinstance(node, tuple):
        raise ConfigError("--sweep works on scalar keys only", file=file, key=key)
    return key, values


def summarize_group(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, its Wilson interval, outcome counts, median time to grasp, contacts."""
    n = len(trials)
    wins = sum(1 for t in trials if t.get("success"))
    ttg = [t["time_to_grasp_s"] for t in trials if t.get("time_to_grasp_s") is not None]
    return {
        "trials": n,
        "success_rate": wins / n if n else 0.0,
        "success_ci95": list(wilson_interval(wins, n)),
        "outcomes": dict(sorted(Counter(str(t.get("outcome")) for t in trials).items())),
        "time_to_grasp_s": float(np.median(ttg)) if ttg else None,
        "human_contact_trials": sum(1 for t in trials if t.get("human_contacts")),
        "wall_s_per_trial": float(np.mean([t.get("wall_s", 0.0) for t in trials])) if n else 0.0,
    }


def run_h2r_sweep(path: str | Path, overrides: list[str] | tuple[str, ...] = (),
                  sweep: str | None = None, trials: int = 5, workers: int | None = None,
                  seed: int = 0, out_dir: str | Path | None = None, progress: bool = True
                  ) -> dict[str, Any]:
    """Run ``trials`` episodes per sweep value (the same seeds in every group)."""
    from fsm_handover.campaign import TrialJob, run_trials, trial_seeds

    base = load_h2r_scenario(path, list(overrides))
    if trials < 1:
        raise ConfigError(f"--trials must be >= 1, got {trials}", key="--trials")
    if sweep:
        key, values = parse_sweep(sweep, base, str(path))
        for v in values:  # validate every group before running anything
            load_h2r_scenario(path, [*overrides, f"{key}={v}"])
    else:
        key, values = "", [""]
    seeds = trial_seeds(seed, trials)
    jobs = []
    for v in values:
        extra = [f"{key}={v}"] if key else []
        for _i, s in enumerate(seeds):
            jobs.append(TrialJob(
                scenario=str(path), seed=s, index=len(jobs), overrides=tuple([*overrides, *extra]),
                out_dir=None if out_dir is None else str(out_dir),
                params=((key, v),) if key else (),
            ))
    results = run_trials(h2r_trial, jobs, workers=workers, progress=progress)
    groups = []
    for v in values:
        rs = [r for r in results if (dict(r.get("params", {})).get(key) == v) or not key]
        g = {"params": {key: v} if key else {}, **summarize_group(rs)}
        if key == "tilt_deg":
            g["paper_success_rate"] = PAPER_SUCCESS.get(_tilt_label(v))
        groups.append(g)
    summary = {
        "scenario": str(path),
        "overrides": list(overrides),
        "sweep": sweep,
        "seed": seed,
        "trials_per_group": trials,
        "groups": groups,
        "all": summarize_group(results),
        "trials": results,
    }
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    return summary


def _tilt_label(v: str) -> str:
    try:
        return f"{float(v):g}"
    except ValueError:
        return v


def format_table(summary: dict[str, Any]) -> str:
    """The sweep table, ours beside the paper's PPO figures (for tilt sweeps)."""
    rows = ["group            trials  success  95% CI          paper(PPO)  t_grasp[s]  outcomes"]
    for g in summary["groups"]:
        label = ",".join(f"{k}={v}" for k, v in g["params"].items()) or "all"
        paper = g.get("paper_success_rate")
        ps = f"{paper * 100:5.0f} %" if paper is not None else "     -"
        lo, hi = g["success_ci95"]
        ttg = g["time_to_grasp_s"]
        rows.append(
            f"{label:16s} {g['trials']:6d}  {g['success_rate'] * 100:5.1f} %  "
            f"[{lo * 100:4.0f}, {hi * 100:4.0f}] %   {ps}    "
            f"{'   -' if ttg is None else f'{ttg:6.2f}'}      {g['outcomes']}"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------------------- CLI glue
def cli_run(path: str, overrides: list[str], seed: int | None, out_dir: str | None) -> int:
    """``fsm-handover run`` for a human-to-robot file: one episode; 0 on success, else 1."""
    sc = load_h2r_scenario(path, overrides)
    res = run_h2r_episode(sc, seed, out_dir)
    print(f"{path}: {res['object']} tilt {res['tilt_deg']:.0f} deg, seed {res['seed']}: "
          f"{res['outcome']} (machine: {res['fsm_outcome']}, failure: {res['failure']})")
    ttg = res["time_to_grasp_s"]
    print(f"  detection -> grasp: {'-' if ttg is None else f'{ttg:.2f} s'} (simulated); "
          f"episode {res['duration_s']:.2f} s simulated in {res['wall_s']:.1f} s wall; "
          f"human contacts: {len(res['human_contacts'])}; human let go: {res['human_release']}")
    if out_dir:
        print(f"  trace and summary in {out_dir}")
    return 0 if res["success"] else 1


def cli_campaign(path: str, overrides: list[str], sweep: str | None, trials: int,
                 workers: int | None, seed: int, out_dir: str | None) -> int:
    """``fsm-handover campaign`` for a human-to-robot file: prints the table; writes
    ``summary.json`` into ``out_dir``; 0 when it ran and something succeeded, else 1."""
    summary = run_h2r_sweep(path, overrides, sweep, trials, workers, seed, out_dir)
    print(format_table(summary))
    a = summary["all"]
    print(f"all: {a['trials']} trials, success {a['success_rate'] * 100:.1f} %, "
          f"trials with a human contact: {a['human_contact_trials']}, "
          f"median detection->grasp {a['time_to_grasp_s']} s, "
          f"{a['wall_s_per_trial']:.1f} s wall per trial")
    if out_dir:
        print(f"summary: {Path(out_dir) / 'summary.json'}")
    return 0 if a["success_rate"] > 0 else 1


def scenario_dict(sc: HumanToRobotScenario) -> dict[str, Any]:
    """Plain-data form of a scenario."""
    return to_dict(sc)
