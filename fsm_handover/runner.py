"""One robot-to-robot handover episode: build the cell and the two agents, run the loop.

The loop is multi-rate on simulation time: physics and control at ``1/backend.dt_s``
(1 kHz), the machines at ``fsm.rate_hz`` (100 Hz), signals and the truth monitor at
100 Hz, cameras rendered only when a state asks (at most at the camera's rate). The two
agents share nothing but the physics: each is built from its own robot interface.
"""

from __future__ import annotations

import json
import math
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover import plugins
from fsm_handover.agent import Agent, AgentContext, Knowledge, Perception
from fsm_handover.config import Scenario, to_dict
from fsm_handover.diagram import to_mermaid
from fsm_handover.errors import ConfigError
from fsm_handover.frames import inv_T, make_T, pose_from_xyz_rpy
from fsm_handover.metrics import HandoverMonitor, judge
from fsm_handover.scene import (
    MARKER_RPY_IN_HAND_RAD,
    MARKER_XYZ_IN_HAND_M,
    T_world_base,
    apply_scene_options,
    cell_config,
    draw_episode,
)
from fsm_handover.trace import Record, SignalRecord, TraceRecorder, TransitionRecord

SIGNAL_RATE_HZ = 100.0
SETTLE_AFTER_DONE_S = 0.5
TCP_IN_HAND_M = 0.1034


def _make(kind: str, name: str, key: str, *args: Any, **kw: Any) -> Any:
    """Build plugin ``name`` of ``kind`` with the built-in's arguments; a plugin that does not
    take them is a :class:`ConfigError` naming the key."""
    cls = plugins.get(kind, name, key=key)
    try:
        return cls(*args, **kw)
    except TypeError as exc:
        raise ConfigError(f"{kind} plugin '{name}' does not take the arguments of this slot: "
                          f"{exc}", key=key) from None


def build_controller(sc: Scenario) -> Any:
    """One arm's control stack from the scenario's ``controllers`` section.

    Each part is the plugin named in the scenario (built-ins: observer ``momentum``, ik
    ``clik_qp``, admittance ``qp``, controller ``joint_impedance``), constructed with the
    built-in's arguments, so a plugin that takes the same arguments can replace it.
    """
    from fsm_handover.controllers import Admittance, AdmittanceQP, AgentController, RobotModel
    from fsm_handover.controllers.assets_path import panda_urdf_path

    c, dt = sc.controllers, sc.backend.dt_s
    model = RobotModel(panda_urdf_path())
    obs = _make(
        "observer", c.observer.name, "controllers.observer.name",
        K_o=c.observer.K_o_per_s, dt_s=dt, deadzone_N=c.observer.deadzone_N,
        deadzone_Nm=c.observer.deadzone_Nm, bias_ticks=int(round(c.observer.bias_s / dt)),
    )
    ik = _make(
        "ik", c.ik.name, "controllers.ik.name",
        model, dt_s=dt, gain=c.ik.gain_per_s, solver=c.ik.solver, damping=c.ik.damping,
        posture_weight=c.ik.posture_weight,
    )
    imp = _make(
        "controller", c.impedance.name, "controllers.impedance.name",
        K_p=c.impedance.kp, K_d=c.impedance.kd, tau_max=model.tau_max_Nm, dt_s=dt,
    )
    adm_cls = plugins.get("admittance", c.admittance.name, key="controllers.admittance.name")
    if not (isinstance(adm_cls, type) and issubclass(adm_cls, AdmittanceQP)):
        raise ConfigError(
            f"admittance plugin '{c.admittance.name}' is not a QP admittance (the controller "
            "needs one QP per tick); use 'qp'", key="controllers.admittance.name",
        )
    adm = Admittance(np.diag(c.admittance.M_a), np.diag(c.admittance.D_a),
                     np.diag(c.admittance.K_a), dt_s=dt)
    return AgentController(model, obs, ik, imp, adm_cls(ik, adm))


def _detector(sc: Scenario, truth: Any) -> Any:
    d = sc.perception.detector
    cls = plugins.get("detector", d.name, key="perception.detector.name")
    if d.name == "oracle":
        from fsm_handover.perception import Detection

        def project() -> list:
            return [Detection(b.class_name, b.box_xyxy_px, 1.0)
                    for b in truth.gt_boxes("giver")]

        det = cls(project, miss_rate=0.0, jitter_px=0.0, false_positive_rate=0.0, seed=sc.seed)
    elif d.name == "dnn":
        det = cls(d.model_path, d.config_path or None, conf_threshold=d.score_threshold)
    else:
        det = cls()
    if hasattr(det, "setup"):
        det.setup()
    return det


def build_agents(sc: Scenario, backend: Any) -> tuple[Agent, Agent]:
    """The giver and the receiver, each from its own robot interface and prior knowledge."""
    from fsm_handover.perception import GraspEstimator, MarkerTracker, StabilityMonitor
    from fsm_handover.sim_backends.assets import SHAFT_SPECS, marker_spec
    from fsm_handover.states.machines import giver_machine, receiver_machine

    T_wb_g = T_world_base(sc.robots.giver)
    T_world_box = pose_from_xyz_rpy(sc.scene.box.xyz_m, np.radians(sc.scene.box.rpy_deg))
    T_ex = pose_from_xyz_rpy(sc.scene.exchange.xyz_m, np.radians(sc.scene.exchange.rpy_deg))
    T_hand_tcp = make_T(np.eye(3), [0.0, 0.0, TCP_IN_HAND_M])
    K_cam = T_tcp_cam = None
    if sc.perception.camera_calibration:  # the DLT calibration replaces the renderer's truth
        from fsm_handover.perception.calibration_scene import load_camera_model

        K_cam, T_hand_cam = load_camera_model(sc.perception.camera_calibration)
        T_tcp_cam = inv_T(T_hand_tcp) @ T_hand_cam
    giver_kn = Knowledge(
        T_base_box_nominal=inv_T(T_wb_g) @ T_world_box,
        T_base_exchange=T_ex,
        shaft_specs=dict(SHAFT_SPECS),
        T_tcp_cam=T_tcp_cam,
        K_cam=K_cam,
    )
    ms = marker_spec(sc.perception.marker.id, sc.perception.marker.length_m, 0.0,
                     MARKER_XYZ_IN_HAND_M, MARKER_RPY_IN_HAND_RAD)
    receiver_kn = Knowledge(T_marker_tcp=inv_T(ms.T_hand_marker) @ T_hand_tcp,
                            shaft_specs=dict(SHAFT_SPECS))
    truth = backend.truth if sc.perception.detector.name == "oracle" else None
    giver_p = Perception(
        detector=_detector(sc, truth),
        grasp_estimator=GraspEstimator(grasp_ratio={"CSE": 0.5, "CSI": 0.7},
                                       shaft_radius_m=0.0125),
    )
    mk = sc.perception.marker
    tracker = MarkerTracker(marker_length_m=mk.length_m, dictionary=mk.dictionary,
                            marker_ids=[mk.id])
    tracker.setup()
    receiver_p = Perception(marker_tracker=tracker,
                            stability=StabilityMonitor(mk.stable_threshold_m, hold_s=mk.hold_s))
    agents = []
    for name, perception, kn, machine in (
        ("giver", giver_p, giver_kn, giver_machine(sc)),
        ("receiver", receiver_p, receiver_kn, receiver_machine(sc)),
    ):
        robot = backend.robot(name)
        ctx = AgentContext(t_s=backend.t_s, agent=name, cfg=sc, robot=robot,
                           control=build_controller(sc), camera=robot.cameras["wrist"],
                           perception=perception, knowledge=kn)
        agents.append(Agent(name, ctx, machine))
    return agents[0], agents[1]


@dataclass
class EpisodeResult:
    """What one episode produced: its summary and its trace records."""

    summary: dict[str, Any]
    records: list[Record] = field(default_factory=list)


def _phase_durations(records: list[Record], agent: str) -> dict[str, float]:
    """Time spent in each top-level state of ``agent`` [s], from its transitions."""
    out: dict[str, float] = {}
    t0, state = 0.0, None
    for r in records:
        if isinstance(r, TransitionRecord) and r.agent == agent:
            top = r.source.split(".")[0]
            out[top] = out.get(top, 0.0) + (r.t_s - t0)
            t0, state = r.t_s, r.target.split(".")[0]
    if state is not None and state not in out:
        out[state] = 0.0
    return {k: round(v, 4) for k, v in out.items()}


class _Progress:
    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def __call__(self, r: Record) -> None:
        if isinstance(r, TransitionRecord) and "." not in r.source and "." not in r.target:
            self.stream.write(f"[{r.t_s:7.2f} s] {r.agent:8s} {r.source} --{r.outcome}--> "
                              f"{r.target}\n")
            self.stream.flush()


def run_episode(
    sc: Scenario,
    *,
    seed: int | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
    scenario_name: str | None = None,
) -> EpisodeResult:
    """Run one handover episode; write trace, summary and plots when ``out_dir`` is given."""
    wall0 = time.perf_counter()
    seed = sc.seed if seed is None else int(seed)
    draw = draw_episode(sc, seed)
    backend_cls = plugins.get("backend", sc.backend.name, key="backend.name")
    backend = backend_cls(cell_config(sc, draw))
    rec = TraceRecorder()
    try:
        apply_scene_options(sc, backend)
        giver, receiver = build_agents(sc, backend)
        agents = (giver, receiver)
        for a in agents:
            a.machine.add_listener(rec)
            if progress:
                a.machine.add_listener(_Progress(sys.stderr))
        rec.signal(0.0, "giver", "release_threshold_N", sc.handover.release_threshold_N)
        rec.signal(0.0, "receiver", "contact_threshold_N", sc.handover.contact_threshold_N)
        monitor = HandoverMonitor(backend.truth, tug_limit_N=sc.handover.tug_of_war_N)

        def on_release(r: Record) -> None:  # judged from the truth at that instant
            if isinstance(r, TransitionRecord) and r.agent == "giver" and r.outcome == "pulled":
                monitor.giver_opened()

        giver.machine.add_listener(on_release)
        dt = backend.dt_s
        n_fsm = max(1, int(round(1.0 / (sc.fsm.rate_hz * dt))))
        n_sig = max(1, int(round(1.0 / (SIGNAL_RATE_HZ * dt))))
        n_max = int(math.ceil(sc.episode_timeout_s / dt))
        peak = {a.name: 0.0 for a in agents}
        t_all_done: float | None = None
        k = 0
        for k in range(n_max):
            t = backend.t_s
            if k % n_fsm == 0:
                for a in agents:
                    if not a.done:
                        a.fsm_tick(t)
            for a in agents:
                a.control_tick()
            backend.step()
            if k % n_sig == 0:
                ts = backend.t_s
                monitor.sample(ts)
                for a in agents:
                    w = a.ctx.control.wrench_ee
                    peak[a.name] = max(peak[a.name], float(np.linalg.norm(w[:3])))
                    rec.records.append(SignalRecord(ts, a.name, "wrench_ee_N", w))
                    rec.records.append(SignalRecord(ts, a.name, "gripper_width_m",
                                                    a.ctx.robot.gripper.width_m))
                    rec.records.append(SignalRecord(ts, a.name, "state",
                                                    a.machine.active_path or ""))
            if all(a.done for a in agents):
                t_all_done = backend.t_s if t_all_done is None else t_all_done
                if backend.t_s - t_all_done >= SETTLE_AFTER_DONE_S:
                    break
        monitor.sample(backend.t_s)
        t_end = backend.t_s
        timed_out = t_all_done is None
        finals = {a.name: a.machine.outcome for a in agents}
        outcome = judge(monitor, finals, timed_out)
        wall = time.perf_counter() - wall0
        contact = next((r for r in rec.transitions
                        if r.agent == "receiver" and r.outcome == "contact"), None)
        summary = {
            "scenario": scenario_name or sc.name,
            "seed": seed,
            "success": outcome == "success",
            "outcome": outcome,
            "finals": finals,
            "shaft_type": draw.shaft_type,
            "duration_s": round(t_end, 4),
            "phase_durations_s": {a.name: _phase_durations(rec.records, a.name)
                                  for a in agents},
            "peak_force_N": {k_: round(v, 3) for k_, v in peak.items()},
            "release_force_N": giver.ctx.blackboard.get("release_force_N"),
            "contact_time_s": None if contact is None else contact.t_s,
            "object_dropped": monitor.dropped,
            "collisions": [list(c) for c in monitor.collisions],
            "max_internal_force_N": round(monitor.max_internal_N, 3),
            "shaft_contacts": [[t_, list(c)] for t_, c in monitor.contact_log],
            "events": {a.name: [[round(t_, 4), n, str(v)] for t_, n, v in a.ctx.events]
                       for a in agents},
            "wall_s": round(wall, 3),
            "rtf": round(t_end / wall, 3) if wall > 0 else None,
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "steps": k + 1,
        }
        result = EpisodeResult(summary, rec.records)
        if out_dir is not None:
            write_outputs(result, Path(out_dir), sc, agents)
        return result
    finally:
        backend.close()


def write_outputs(result: EpisodeResult, out: Path, sc: Scenario, agents: tuple) -> None:
    """trace.jsonl, summary.json, forces.png, timeline.png, machines.mmd, scenario.json."""
    from fsm_handover.trace import write_trace
    from fsm_handover.viz import plot_forces, plot_timeline

    out.mkdir(parents=True, exist_ok=True)
    write_trace(out / "trace.jsonl", result.records)
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    (out / "scenario.json").write_text(json.dumps(to_dict(sc), indent=2) + "\n")
    plot_forces(result.records, out / "forces.png")
    plot_timeline(result.records, out / "timeline.png")
    text = "".join(f"%% {a.name}\n{to_mermaid(a.machine, title=a.name)}\n" for a in agents)
    (out / "machines.mmd").write_text(text)
