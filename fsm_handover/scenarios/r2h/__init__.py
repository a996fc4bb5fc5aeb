"""Kind ``r2h``: the robot-to-human handover (the Panda giver hands the shaft to a person).

The giver is the robot-to-robot giver: the same machine table
(:func:`~fsm_handover.states.machines.giver_machine`, with its ``plan_exchange`` hook),
releasing only when it feels the pull (f̂_g,x < ``handover.release_threshold_N``). It does
not know where the person will be: it sees the hand with its wrist camera (the
``hand_color`` detector) and plans the exchange pose from it. The person is
:class:`~fsm_handover.sim_backends.taking_human.TakingHuman`. Schema in :mod:`.schema`, the
seeded draw and the cell in :mod:`.cell`, the giver in :mod:`.build`, the judge from the
simulator's truth in :mod:`.judge` (outcome categories there).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

import fsm_handover.perception.hand_detector  # noqa: F401  (registers "hand_color")
from fsm_handover import plugins
from fsm_handover.scenarios import Episode, ScenarioKind
from fsm_handover.scenarios.r2h.judge import OUTCOMES, R2HMonitor, judge
from fsm_handover.scenarios.r2h.schema import RobotToHumanScenario
from fsm_handover.trace import Record, SignalRecord, TransitionRecord

EXPECTED_OUTCOME = {"never_takes": "not_taken"}


class R2HEpisode(Episode):
    """A built robot-to-human episode: the one-arm cell with the person, the giver, the
    truth monitor."""

    def __init__(self, sc: RobotToHumanScenario, cell: Any, giver: Any, draw: Any) -> None:
        super().__init__(cell, (giver,))
        self.sc, self.draw, self.giver = sc, draw, giver
        self.monitor = R2HMonitor(cell.truth)
        self.human_phase = cell.human.phase
        self.peak_N = 0.0
        self.transport_outcome: str | None = None

        def on_transition(r: Record) -> None:  # judged from the truth at that instant
            if not isinstance(r, TransitionRecord) or r.agent != "giver":
                return
            if r.outcome == "pulled":
                self.monitor.giver_decided_release(r.t_s)
            elif r.source == "plan_exchange" and r.outcome == "planned":
                self.monitor.giver_planned()
            elif r.source.split(".")[0] == "transport":
                self.transport_outcome = r.outcome

        giver.machine.add_listener(on_transition)

    def start(self, rec: Any) -> None:
        h = self.sc.handover
        rec.signal(0.0, "giver", "release_threshold_N", h.release_threshold_N)
        rec.signal(0.0, "human", "pull_bound_N", h.pull_bound_N)
        rec.signal(0.0, "giver", "force_panel", ("wrench_ee_N", 0, "release_threshold_N",
                                                 r"$\hat f_{g,x}$ [N]"))
        rec.signal(0.0, "human", "force_panel", ("pull_N", -1, "pull_bound_N",
                                                 "true pull of the hand [N]"))

    def sample(self, rec: Any, t_s: float) -> None:
        cell, a = self.backend, self.giver
        self.monitor.sample(t_s)
        human = cell.human
        if human.phase != self.human_phase:
            rec(TransitionRecord(a.machine.tick_count, t_s, "human", self.human_phase,
                                 human.phase_log[-1][2], human.phase))
            self.human_phase = human.phase
        w = a.ctx.control.wrench_ee
        self.peak_N = max(self.peak_N, float(np.linalg.norm(w[:3])))
        rec.records.append(SignalRecord(t_s, "giver", "wrench_ee_N", w))
        rec.records.append(SignalRecord(t_s, "giver", "gripper_width_m",
                                        a.ctx.robot.gripper.width_m))
        rec.records.append(SignalRecord(t_s, "giver", "state", a.machine.active_path or ""))
        f = cell.truth.human_grip_force_N()
        rec.records.append(SignalRecord(t_s, "human", "pull_N",
                                        float(f @ human.pull_direction)))
        rec.records.append(SignalRecord(t_s, "human", "grip_force_N", float(np.linalg.norm(f))))
        rec.records.append(SignalRecord(t_s, "human", "desired_pull_N", human.desired_pull_N))

    def finish(self, rec: Any, timed_out: bool) -> tuple[str, dict[str, Any]]:
        m, cell, h = self.monitor, self.backend, self.sc.handover
        t_end = cell.t_s
        m.sample(t_end)
        bb = self.giver.ctx.blackboard
        final = self.giver.machine.outcome
        planned = "T_base_exchange" in bb
        outcome = judge(m, final, planned, timed_out, t_end, h.human_hold_s, h.slip_limit_m,
                        h.pull_bound_N)
        t_rel = m.t_giver_released_s
        human = cell.human
        p_seen = bb.get("p_base_hand_m")
        locate_err = None
        if p_seen is not None and m.hand_at_plan_base_m is not None:
            locate_err = round(float(np.linalg.norm(np.asarray(p_seen) - m.hand_at_plan_base_m)),
                               4)
        T_ex = bb.get("T_base_exchange")
        d = self.draw

        def rnd(v: float | None) -> float | None:
            return None if v is None else round(float(v), 4)

        fields = {
            "behaviour": d.taker.behaviour,
            "shaft_type": d.scene.shaft_type,
            "hand_place_m": [round(v, 4) for v in d.p_world_place_m],
            "pull_peak_N": round(d.taker.pull_peak_N, 3),
            "expected_outcome": EXPECTED_OUTCOME.get(d.taker.behaviour, "success"),
            "plan_feasible": None if self.transport_outcome is None
            else self.transport_outcome == "arrived",
            "exchange_xyz_m": None if T_ex is None else [round(float(v), 4) for v in T_ex[:3, 3]],
            "hand_seen_base_m": None if p_seen is None else [round(float(v), 4) for v in p_seen],
            "hand_locate_error_m": locate_err,
            "reached": m.t_hand_touch_s is not None,
            "t_hand_placed_s": rnd(m.t_hand_placed_s),
            "t_hand_touch_s": rnd(m.t_hand_touch_s),
            "t_giver_released_s": rnd(t_rel),
            "time_touch_to_release_s": (None if t_rel is None or m.t_hand_touch_s is None
                                        else round(t_rel - m.t_hand_touch_s, 4)),
            "release_force_N": bb.get("release_force_N"),
            # the scatter (std) of the giver's f_x in its hold's noise check [N]
            "giver_hold_noise_N": bb.get("hold_noise_N"),
            "pull_at_release_N": m.pull_at_release_N,
            "released_while_human_held": m.released_while_human_held,
            "held_after_release_s": round(m.held_for_s(t_end), 4),
            "max_grip_force_N": round(m.max_grip_force_N, 3),
            "max_grip_force_50ms_N": round(m.max_grip_force_avg_N, 3),
            "max_slip_m": round(m.max_slip_m, 4),
            "affordance_gap_m": m.affordance_gap_m,
            "robot_human_contacts": [list(c) for c in m.robot_human_contacts],
            "object_dropped": m.fell,
            "human_grips": human.n_grips,
            "human_phases": [[round(t, 3), ph, why] for t, ph, why in human.phase_log],
            "peak_force_N": {"giver": round(self.peak_N, 3)},
        }
        return outcome, fields


@plugins.register("scenario", "r2h")
class RobotToHuman(ScenarioKind):
    """Robot-to-human handover (the Panda giver, a simulated person taking the shaft)."""

    name = "r2h"
    schema = RobotToHumanScenario
    # the person holds the shaft this long after the giver's machine has ended
    settle_after_done_s = 2.0
    safety_outcomes = ("unsafe_contact", "drop", "premature_release", "excess_force")

    def build(self, sc: RobotToHumanScenario, seed: int) -> R2HEpisode:
        from fsm_handover.scenarios.r2h.build import build_giver
        from fsm_handover.scenarios.r2h.cell import T_world_place, cell_config, draw_r2h
        from fsm_handover.sim_backends.r2h_cell import R2HCell

        if sc.backend.name != "pybullet":
            from fsm_handover.errors import ConfigError

            raise ConfigError("the robot-to-human cell exists for the pybullet backend only",
                              key="backend.name")
        draw = draw_r2h(sc, seed)
        cell = R2HCell(cell_config(sc, draw), draw.taker, T_world_place(sc, draw), seed)
        try:
            giver = build_giver(sc, cell)
        except BaseException:
            cell.close()
            raise
        return R2HEpisode(sc, cell, giver, draw)

    def machines(self, sc: RobotToHumanScenario) -> dict[str, Any]:
        from fsm_handover.scenarios.r2h.build import giver_machine_for

        return {"giver": giver_machine_for(sc)}

    def describe(self, sc: RobotToHumanScenario) -> str:
        r = sc.human.region
        return (f"seed {sc.seed}, shaft {sc.scene.shaft}, person {sc.human.behaviour} in "
                f"{list(r.xyz_min_m)}..{list(r.xyz_max_m)}"
                f"{'' if r.part == 'all' else f' ({r.part})'}, detectors "
                f"{sc.perception.detector.name} + {sc.perception.hand.name}")

    def summary_lines(self, s: Mapping[str, Any]) -> list[str]:
        rel = s.get("release_force_N")
        rel_text = "-" if rel is None else f"{rel:.2f} N"
        tt = s.get("time_touch_to_release_s")
        return [f"  person {s['behaviour']} at {s['hand_place_m']}, exchange at "
                f"{s['exchange_xyz_m']}; touch -> release {'-' if tt is None else f'{tt:.2f} s'}"
                f"; release at f_x {rel_text} (true pull {s['pull_at_release_N']} N); held "
                f"{s['held_after_release_s']} s after; max grip force "
                f"{s['max_grip_force_50ms_N']} N (50 ms; peak {s['max_grip_force_N']} N); slip "
                f"{s['max_slip_m']} m; robot-human contacts "
                f"{len(s['robot_human_contacts'])}; dropped {s['object_dropped']}"]

    def campaign_fields(self, trials: list[dict[str, Any]]) -> dict[str, Any]:
        from fsm_handover.stats import median_max

        tt = [t["time_touch_to_release_s"] for t in trials
              if t.get("time_touch_to_release_s") is not None]
        return {
            "expected_outcome_rate": (sum(1 for t in trials
                                          if t.get("outcome") == t.get("expected_outcome"))
                                      / len(trials)) if trials else None,
            "time_touch_to_release_s": median_max(tt) if tt else None,
            "max_grip_force_N": median_max([t["max_grip_force_N"] for t in trials
                                            if "max_grip_force_N" in t]),
            "max_grip_force_50ms_N": median_max([t["max_grip_force_50ms_N"] for t in trials
                                                 if "max_grip_force_50ms_N" in t]),
            "drops": sum(1 for t in trials if t.get("object_dropped")),
            "premature_releases": sum(1 for t in trials if t.get("outcome")
                                      == "premature_release"),
            "robot_human_contact_trials": sum(1 for t in trials
                                              if t.get("robot_human_contacts")),
        }


__all__ = ["OUTCOMES", "R2HEpisode", "RobotToHuman", "RobotToHumanScenario"]
