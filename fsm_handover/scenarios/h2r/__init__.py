"""Kind ``h2r``: the human-to-robot handover (a UR3 with an Allegro hand takes an object
that a simulated human presents at a random pose and tilt).

Schema in :mod:`.schema`, the seeded presentation in :mod:`.presentation`, the cell and the
receiver in :mod:`.build`; the judge (from the simulator's truth, never the agent's belief)
is :meth:`H2REpisode.finish`:

- ``wrong_contact``: the robot touched the human, or touched the object with an arm link
  before the grasp;
- ``success``: the machine ended in ``done``, the human let go, the object is in the robot's
  hand (touching it, not the floor);
- ``miss``: the machine ended but the object is not in the hand;
- ``human_let_go_early``: the person let go of the object before the robot held it (its
  ``early_release`` behaviour: at the robot's first touch) and it is not in the robot's hand:
  not the robot's doing;
- ``human_kept``: the person withdrew the object and still holds it, away from the robot
  (``withdraw``), and the robot's machine ended in a safe failure;
- ``robot_dropped``: the person let go in reaction to the robot (on the pull it felt, on the
  load taken off its hand, or late after that) and the object lies on the floor, not in the
  robot's hand: a drop of the robot's doing (a palm that lifts the object out of the
  person's hand before the fingers hold it, then lets it slide off, is one);
- otherwise the machine's failure (``lost_track``, ``unreachable``, ``tug``: the retract felt
  someone still hold the object and the robot held it, compliant, instead of pulling on;
  ``timeout_<state>``, ...),
  ``episode_timeout`` when the machine had not ended, ``fault`` when a state raised.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from fsm_handover import plugins
from fsm_handover.scenarios import Episode, ScenarioKind
from fsm_handover.scenarios.h2r.presentation import Presentation, sample_presentation
from fsm_handover.scenarios.h2r.schema import HumanToRobotScenario
from fsm_handover.sim_backends.base import contact_force_N
from fsm_handover.trace import SignalRecord, TransitionRecord

PAPER_SUCCESS = {"0": 0.81, "30": 0.77, "60": 0.54, "90": 0.0, "random": 0.63}
GRIP_LINKS = ("palm_link", "grip_pad")
ARM_LINKS = ("forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link")
OUTCOMES = ("success", "wrong_contact", "miss", "human_let_go_early", "human_kept",
            "robot_dropped", "tug",
            "unreachable", "lost_track", "timeout_detect",
            "timeout_track", "timeout_reach", "timeout_grasp", "timeout_take_load",
            "timeout_retract", "episode_timeout", "fault")
GRAVITY_MPS2 = 9.81


def judge_outcome(*, fault: bool, touched: bool, machine_outcome: str | None, in_hand: bool,
                  released: bool, release_reason: str | None, human_away_holding: bool,
                  on_floor: bool, failure: str | None) -> str:
    """The episode's outcome (module docstring) from the simulator's truth at its end: a
    fault, a wrong contact, the machine's final outcome, whether the object is in the robot's
    hand and off the floor, why the person let go (``early``, ``pulled``, ``load_taken``,
    ``late``; None while it holds), whether it holds the object away from the robot, and
    the machine's recorded ``state:reason`` failure."""
    # the safety outcomes first: a fault never masks a contact or a drop of the robot's doing
    if touched:
        return "wrong_contact"
    if release_reason not in (None, "early") and not in_hand and on_floor:
        return "robot_dropped"  # the person let go because of the robot: pulled, load taken
    if fault:
        return "fault"
    if machine_outcome == "done" and in_hand and released:
        return "success"
    if release_reason == "early" and not in_hand:
        return "human_let_go_early"
    if human_away_holding and machine_outcome == "failed":
        return "human_kept"
    if machine_outcome == "done":
        return "miss"
    if failure:
        state, reason = failure.split(":", 1)
        return {"dropped": "miss", "timeout": f"timeout_{state}",
                "timeout_touching": f"timeout_{state}",
                "wrong_contact_gripping": "wrong_contact",
                "partial_grip": "miss"}.get(reason, reason)
    return "episode_timeout"


class H2REpisode(Episode):
    """A built human-to-robot episode: the cell, the receiver and the truth bookkeeping."""

    def __init__(self, sc: HumanToRobotScenario, cell: Any, receiver: Any,
                 pres: Presentation) -> None:
        super().__init__(cell, (receiver,))
        self.sc, self.pres, self.receiver = sc, pres, receiver
        self.human_contacts: set[str] = set()
        self.wrong_contacts: set[str] = set()
        self.human_phase = cell.human.phase
        self._n = 0
        tr = cell.truth
        self._uid = {n: tr.uid(n) for n in ("robot", "object", "human_hand")}
        self._win_n = max(1, int(round(0.01 / cell.dt_s)))  # 10 ms windows of true forces
        self._acc = {"robot": np.zeros(3), "human": np.zeros(3)}
        self._k = 0
        self.true_on_object_N = {"robot": np.zeros(3), "human": np.zeros(3)}
        self.true_peak_on_object_N = {"robot": 0.0, "human": 0.0}
        self.robot_touches_object = False
        self.load_error_N: list[float] = []
        self._grip_links = frozenset(cell.robot_links[n] for n in GRIP_LINKS
                                     if n in cell.robot_links)

    def start(self, rec: Any) -> None:
        rec.signal(0.0, "receiver", "force_panel",
                   ("load_N", -1, "load_threshold_N", "load felt in the hand [N]",
                    "true_load_N"))

    def observe(self, t_s: float) -> None:
        """After every physics step: the robot's contacts with the human and (before the
        grasp) with the object, and the true forces on the object (two batched queries)."""
        tr = self.backend.truth
        human, obj, robot = self._uid["human_hand"], self._uid["object"], self._uid["robot"]
        touches = False
        acc = self._acc
        for c in tr.raw_contacts():  # every contact point, in the solver's order
            pair = (c[1], c[2])
            if robot in pair:
                r_link, other = (c[3], c[2]) if c[1] == robot else (c[4], c[1])
                if other == human:
                    self.human_contacts.add(tr.robot_link_name(r_link))
                elif other == obj:
                    touches = True
                    if r_link not in self._grip_links and self._before_grasp():
                        self.wrong_contacts.add(tr.robot_link_name(r_link))
            if obj in pair:
                other, sign = (c[2], 1.0) if c[1] == obj else (c[1], -1.0)
                who = "robot" if other == robot else "human" if other == human else None
                if who is not None:
                    acc[who] += sign * np.array(contact_force_N(c))
        self.robot_touches_object = touches
        acc["human"] += tr.human_grip_force_N()  # the human holds it by its grip
        self._k += 1
        if self._k == self._win_n:
            for who in acc:
                self.true_on_object_N[who] = acc[who] / self._k
                self.true_peak_on_object_N[who] = max(self.true_peak_on_object_N[who], float(
                    np.linalg.norm(self.true_on_object_N[who])))
                acc[who] = np.zeros(3)
            self._k = 0

    def _before_grasp(self) -> bool:
        """The receiver has not yet started its grasp (an arm or finger contact with the
        object is then a wrong contact)."""
        path = self.receiver.machine.active_path or "detect"
        return path.split(".")[0] in ("detect", "track", "reach")

    def sample(self, rec: Any, t_s: float) -> None:
        cell, io, machine = self.backend, self.receiver.ctx.robot, self.receiver.machine
        true_load = float(self.true_on_object_N["robot"][2])  # the robot's upward push
        if self.robot_touches_object:
            self.load_error_N.append(abs(io.load_N() - true_load))
        human = cell.human
        if human.phase != self.human_phase:
            rec(TransitionRecord(machine.tick_count, t_s, "human", self.human_phase,
                                 human.phase_log[-1][2], human.phase))
            self.human_phase = human.phase
        if self._n % 10 == 0:
            rec(SignalRecord(t_s, "receiver", "p_base_grip_m", cell.truth.T_base_grip()[:3, 3]))
            rec(SignalRecord(t_s, "human", "support_N", human.support_N))
            rec(SignalRecord(t_s, "human", "true_support_N",
                             float(self.true_on_object_N["human"][2])))
            rec(SignalRecord(t_s, "receiver", "load_N", io.load_N()))
            rec(SignalRecord(t_s, "receiver", "true_load_N", true_load))
            threshold = self.sc.states.load_fraction * io.class_mass_kg * GRAVITY_MPS2
            rec(SignalRecord(t_s, "receiver", "load_threshold_N", threshold))
        self._n += 1

    def cameras(self) -> list[Any]:
        return [self.backend.camera]

    def perception_hosts(self) -> list[tuple[Any, tuple[str, ...]]]:
        return [(self.receiver.ctx.robot, ("detector", "tracker"))]

    def finish(self, rec: Any, timed_out: bool) -> tuple[str, dict[str, Any]]:
        cell, agent = self.backend, self.receiver
        ctx, machine, io = agent.ctx, agent.machine, agent.ctx.robot
        if not machine.done and agent.fault is None:
            machine.stop(ctx, "episode_timeout")
        outcome_fsm = machine.outcome
        held = cell.truth.robot_contacts("object")
        hand_links = [n for n in held if n not in ARM_LINKS]
        in_hand = bool(hand_links) and not cell.truth.object_touches("floor")
        released = not cell.truth.human_holding()
        bb = ctx.blackboard
        failure = bb.get("failure")
        outcome = judge_outcome(
            fault=bool(agent.fault), touched=bool(self.human_contacts or self.wrong_contacts),
            machine_outcome=outcome_fsm, in_hand=in_hand, released=released,
            release_reason=cell.human.release_reason,
            human_away_holding=cell.human.holding and cell.human.phase == "away",
            on_floor=cell.truth.object_touches("floor"), failure=failure)
        t_det, t_grasp = bb.get("t_detected_s"), bb.get("t_grasped_s")
        grip_err = None
        if bb.get("goal") is not None:
            grip_err = float(np.linalg.norm(cell.truth.T_base_grip()[:3, 3]
                                            - cell.truth.p_base_grasp_m()))
        pres = self.pres
        fields = {
            "failure": failure,
            "fault": agent.fault,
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
            "human_contacts": sorted(self.human_contacts),
            "wrong_contacts": sorted(self.wrong_contacts),
            "human_behaviour": self.sc.human.behaviour,
            "human_release": cell.human.release_reason,
            "load_at_release_N": bb.get("load_N"),
            "object_weight_N": cell.truth.object_weight_N(),
            "object_in_hand_links": list(held),
            "grip_to_grasp_m_end": grip_err,
            "n_frames": io.n_frames,
            "true_peak_force_on_object_N": {k: round(v, 3)
                                            for k, v in self.true_peak_on_object_N.items()},
            "observer_force_error_N": {"receiver": (
                {"median": round(float(np.median(self.load_error_N)), 3),
                 "p95": round(float(np.percentile(self.load_error_N, 95)), 3),
                 "n": len(self.load_error_N)} if self.load_error_N
                else {"median": None, "p95": None, "n": 0})},
        }
        return outcome, fields


@plugins.register("scenario", "h2r")
class HumanToRobot(ScenarioKind):
    """Human-to-robot handover (UR3 + Allegro hand, a simulated human presenting)."""

    name = "h2r"
    schema = HumanToRobotScenario
    settle_after_done_s = 0.0
    safety_outcomes = ("wrong_contact", "robot_dropped")

    def normalize_overrides(self, overrides: list[str]) -> list[str]:
        """``tilt_deg=random`` means ``tilt_mode=random`` (the tilt sweep's value); a number
        sets ``tilt_mode=fixed``."""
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

    def build(self, sc: HumanToRobotScenario, seed: int) -> H2REpisode:
        from fsm_handover.scenarios.h2r.build import build_receiver, cell_config
        from fsm_handover.sim_backends.h2r_cell import H2RCell

        pres = sample_presentation(sc, seed)
        cell = H2RCell(cell_config(sc, pres, seed), gui=sc.backend.gui)
        try:
            receiver = build_receiver(sc, cell, seed)
        except BaseException:
            cell.close()
            raise
        return H2REpisode(sc, cell, receiver, pres)

    def machines(self, sc: HumanToRobotScenario) -> dict[str, Any]:
        from fsm_handover.scenarios.h2r.build import build_receiver_machine_for

        return {"receiver": build_receiver_machine_for(sc)}

    def describe(self, sc: HumanToRobotScenario) -> str:
        tilt = "random 0-90" if sc.tilt_mode == "random" else f"{sc.tilt_deg:g}"
        return (f"seed {sc.seed}, object {sc.object}, tilt {tilt} deg, detector "
                f"{sc.perception.detector.name}, reach {sc.controllers.reach}, reality "
                f"{sc.reality.profile}")

    def summary_lines(self, s: Mapping[str, Any]) -> list[str]:
        ttg = s["time_to_grasp_s"]
        return [f"  {s['object']} at tilt {s['tilt_deg']:.0f} deg; detection -> grasp "
                f"{'-' if ttg is None else f'{ttg:.2f} s'} (simulated); failure "
                f"{s['failure']}; human contacts {len(s['human_contacts'])}; human let go: "
                f"{s['human_release']}"]

    def group_fields(self, key: str, value: str) -> dict[str, Any]:
        if key != "tilt_deg":
            return {}
        try:
            label = f"{float(value):g}"
        except ValueError:
            label = value
        return {"paper_success_rate": PAPER_SUCCESS.get(label)}

    def campaign_fields(self, trials: list[dict[str, Any]]) -> dict[str, Any]:
        ttg = [t["time_to_grasp_s"] for t in trials if t.get("time_to_grasp_s") is not None]
        return {
            "time_to_grasp_s": float(np.median(ttg)) if ttg else None,
            "human_contact_trials": sum(1 for t in trials if t.get("human_contacts")),
        }


__all__ = ["H2REpisode", "HumanToRobot", "HumanToRobotScenario"]
