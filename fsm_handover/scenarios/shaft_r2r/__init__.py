"""Kind ``shaft_r2r``: the robot-to-robot shaft handover between two Franka Panda arms.

Schema in :mod:`.schema`, the cell (seeded draw of the box and shaft, the backend's cell
config, fault-injection options) in :mod:`.cell`, the agents in :mod:`.build`, the judge
from the simulator's truth in :mod:`.judge`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fsm_handover import plugins
from fsm_handover.scenarios import Episode, ScenarioKind
from fsm_handover.scenarios.shaft_r2r.judge import HandoverMonitor, judge
from fsm_handover.scenarios.shaft_r2r.schema import ShaftScenario
from fsm_handover.trace import Record, SignalRecord, TransitionRecord


class ShaftEpisode(Episode):
    """A built shaft-handover episode: the two-Panda cell, giver and receiver, the monitor.

    Beside the estimate-based ``peak_force_N`` its summary has the true forces from the
    simulator's contacts (10 ms means, see :class:`HandoverMonitor`):
    ``true_peak_internal_force_N`` (what ``tug_of_war`` is judged on),
    ``true_peak_force_on_shaft_N`` and ``true_peak_external_force_N`` per robot,
    ``true_peak_robot_robot_force_N``, and ``observer_force_error_N`` per robot: the norm of
    the observer's raw force estimate minus :meth:`true_external_ee_N`, median and p95 over
    the 100 Hz samples of its contact phase (the giver: while both robots touch the shaft;
    the receiver: while it touches the shaft).
    """

    def __init__(self, sc: ShaftScenario, backend: Any, agents: tuple, draw: Any) -> None:
        super().__init__(backend, agents)
        self.sc, self.draw = sc, draw
        self.monitor = HandoverMonitor(backend.truth, dt_s=backend.dt_s,
                                       tug_limit_N=sc.handover.tug_of_war_N)
        self.peak_N = {a.name: 0.0 for a in agents}
        self.true_peak_on_shaft_N = {a.name: 0.0 for a in agents}
        self.true_peak_external_N = {a.name: 0.0 for a in agents}
        self.observer_error_N: dict[str, list[float]] = {a.name: [] for a in agents}
        self._g_up_N = -np.asarray(backend.cell.gravity_mps2, dtype=float) * \
            self.monitor.shaft_mass_kg
        giver = agents[0]

        def on_release(r: Record) -> None:  # judged from the truth at that instant
            if isinstance(r, TransitionRecord) and r.agent == "giver" and r.outcome == "pulled":
                self.monitor.giver_opened()

        giver.machine.add_listener(on_release)

    def start(self, rec: Any) -> None:
        h = self.sc.handover
        rec.signal(0.0, "giver", "release_threshold_N", h.release_threshold_N)
        rec.signal(0.0, "receiver", "contact_threshold_N", h.contact_threshold_N)
        # what forces.png draws: the component of the estimated ee wrench each machine
        # thresholds, with its threshold signal and the true force it estimates
        rec.signal(0.0, "giver", "force_panel", ("wrench_ee_N", 0, "release_threshold_N",
                                                 r"$f_{g,x}$ [N]", "true_force_ee_N"))
        rec.signal(0.0, "receiver", "force_panel", ("wrench_ee_N", 2, "contact_threshold_N",
                                                    r"$f_{r,z}$ [N]", "true_force_ee_N"))

    def observe(self, t_s: float) -> None:
        self.monitor.observe(t_s)

    def true_external_ee_N(self, robot: str) -> np.ndarray:
        """The true external force the robot's observer estimates, ee axes [N] (3,): the
        contact forces on the robot (window mean), less the held shaft's weight while the giver
        holds it (its model carries the shaft as a payload from the grasp to the release)."""
        m = self.monitor
        f_w = m.on_robot_N[robot]
        if robot == "giver" and m.giver_holds:
            f_w = f_w + self._g_up_N
        R = self.backend.truth.ee_pose(robot, "panda_hand_tcp")[:3, :3]
        return R.T @ f_w

    def sample(self, rec: Any, t_s: float) -> None:
        m = self.monitor
        exchange = m.touches["giver"] and m.touches["receiver"]
        for a in self.agents:
            w = a.ctx.control.wrench_ee
            self.peak_N[a.name] = max(self.peak_N[a.name], float(np.linalg.norm(w[:3])))
            f_true = self.true_external_ee_N(a.name)
            self.true_peak_external_N[a.name] = max(self.true_peak_external_N[a.name],
                                                    float(np.linalg.norm(f_true)))
            self.true_peak_on_shaft_N[a.name] = max(self.true_peak_on_shaft_N[a.name], float(
                np.linalg.norm(m.on_shaft_N[a.name])))
            # contact phases: the exchange for the giver, any touch of the shaft for the receiver
            if exchange or (a.name == "receiver" and m.touches["receiver"]):
                status = a.ctx.control.status
                if status is not None:
                    self.observer_error_N[a.name].append(float(np.linalg.norm(
                        status.observer.wrench_ee_raw[:3] - f_true)))
            rec.records.append(SignalRecord(t_s, a.name, "wrench_ee_N", w))
            rec.records.append(SignalRecord(t_s, a.name, "true_force_ee_N", f_true))
            rec.records.append(SignalRecord(t_s, a.name, "gripper_width_m",
                                            a.ctx.robot.gripper.width_m))
            rec.records.append(SignalRecord(t_s, a.name, "state", a.machine.active_path or ""))

    def finish(self, rec: Any, timed_out: bool) -> tuple[str, dict[str, Any]]:
        m = self.monitor  # checked after the last physics step already
        errors = {}
        for name, e in self.observer_error_N.items():
            errors[name] = ({"median": round(float(np.median(e)), 4),
                             "p95": round(float(np.percentile(e, 95)), 4), "n": len(e)}
                            if e else {"median": None, "p95": None, "n": 0})
        finals = {a.name: a.machine.outcome for a in self.agents}
        contact = next((r for r in rec.transitions
                        if r.agent == "receiver" and r.outcome == "contact"), None)
        fields = {
            "shaft_type": self.draw.shaft_type,
            # the simulated shaft's mass (its CAD mass times the reality's payload error)
            "true_shaft_mass_kg": round(_body_mass_kg(self.backend, "shaft"), 6),
            "reality": _reality_values(self.sc),
            "peak_force_N": {k: round(v, 3) for k, v in self.peak_N.items()},
            "release_force_N": self.agents[0].ctx.blackboard.get("release_force_N"),
            # the scatter (std) of the giver's f_x in its hold's noise check [N]
            "giver_hold_noise_N": self.agents[0].ctx.blackboard.get("hold_noise_N"),
            "contact_time_s": None if contact is None else contact.t_s,
            "object_dropped": m.fell,
            "collisions": [list(c) for c in m.collisions],
            "true_peak_internal_force_N": round(m.max_internal_N, 3),
            "true_peak_force_on_shaft_N": {k: round(v, 3)
                                           for k, v in self.true_peak_on_shaft_N.items()},
            "true_peak_external_force_N": {k: round(v, 3)
                                           for k, v in self.true_peak_external_N.items()},
            "true_peak_robot_robot_force_N": round(m.max_robot_robot_N, 3),
            "observer_force_error_N": errors,
            "shaft_contacts": [[t_, list(c)] for t_, c in m.contact_log],
        }
        return judge(m, finals, timed_out), fields


def _reality_values(sc: Any) -> dict[str, Any]:
    """The reality gap the episode ran under: its profile and every resolved quantity."""
    from fsm_handover.reality import resolve

    return {"profile": sc.reality.profile, **resolve(sc.reality)}


def _body_mass_kg(backend: Any, name: str) -> float:
    """Mass of body ``name`` in the simulation [kg] (every link)."""
    import pybullet as p

    body = backend.body(name)
    return float(sum(p.getDynamicsInfo(body.uid, link, physicsClientId=backend.client_id)[0]
                     for link in body.links.values()))


@plugins.register("scenario", "shaft_r2r")
class ShaftR2R(ScenarioKind):
    """Robot-to-robot shaft handover (two Pandas, wrist cameras, ArUco marker)."""

    name = "shaft_r2r"
    schema = ShaftScenario
    settle_after_done_s = 0.5
    safety_outcomes = ("drop", "premature_release", "tug_of_war", "collision")

    def build(self, sc: ShaftScenario, seed: int) -> ShaftEpisode:
        from fsm_handover.scenarios.shaft_r2r.build import build_agents
        from fsm_handover.scenarios.shaft_r2r.cell import (
            apply_scene_options,
            cell_config,
            draw_episode,
        )

        draw = draw_episode(sc, seed)
        backend = plugins.get("backend", sc.backend.name, key="backend.name")(
            cell_config(sc, draw))
        try:
            apply_scene_options(sc, backend)
            agents = build_agents(sc, backend)
        except BaseException:
            backend.close()
            raise
        return ShaftEpisode(sc, backend, agents, draw)

    def machines(self, sc: ShaftScenario) -> dict[str, Any]:
        from fsm_handover.states.machines import giver_machine, receiver_machine

        return {"giver": giver_machine(sc), "receiver": receiver_machine(sc)}

    def describe(self, sc: ShaftScenario) -> str:
        g, r = sc.robots.giver.base.xyz_m, sc.robots.receiver.base.xyz_m
        return (f"seed {sc.seed}, backend {sc.backend.name}, shaft {sc.scene.shaft}, detector "
                f"{sc.perception.detector.name}, reality {sc.reality.profile}, giver at {list(g)}, "
                f"receiver at {list(r)}")

    def summary_lines(self, s: Mapping[str, Any]) -> list[str]:
        rel = s.get("release_force_N")
        rel_text = "-" if rel is None else f"{rel:.2f} N"
        pk = s["peak_force_N"]
        err = s.get("observer_force_error_N", {})
        return [f"  shaft {s['shaft_type']}, contact at {s['contact_time_s']} s, release force "
                f"{rel_text}, peak estimated force giver {pk.get('giver')} N / receiver "
                f"{pk.get('receiver')} N, dropped {s['object_dropped']}",
                f"  true peak internal force {s.get('true_peak_internal_force_N')} N; observer "
                f"error during contact (median / p95) giver "
                f"{err.get('giver', {}).get('median')} / {err.get('giver', {}).get('p95')} N, "
                f"receiver {err.get('receiver', {}).get('median')} / "
                f"{err.get('receiver', {}).get('p95')} N"]

    def campaign_fields(self, trials: list[dict[str, Any]]) -> dict[str, Any]:
        from fsm_handover.stats import median_max

        peaks = [max(t["peak_force_N"].values()) for t in trials if t.get("peak_force_N")]
        return {"peak_force_N": median_max(peaks)}


__all__ = ["ShaftEpisode", "ShaftR2R", "ShaftScenario"]
