"""Robot-to-human episodes judged from the simulator's truth, as R2HandoverSim judges them.

:class:`R2HMonitor` samples the truth handle at the signal rate and records the physical
events of the exchange; :func:`judge` turns them and the giver's final state into one
outcome category (:data:`OUTCOMES`), checked in this order:

``unsafe_contact`` (safety: a robot link touched the person's hand or arm; touching the
object they both hold is not a contact), ``drop`` (the shaft fell with neither holding it),
``premature_release`` (safety: the giver decided to let go while the person did not hold
the shaft), ``excess_force`` (safety: the true force of the person's grip on the shaft,
averaged over :data:`FORCE_WINDOW_S` (a quasi-static pull, as ISO/TS 15066 separates it
from transients; the raw peak is reported beside it), exceeded
``handover.pull_bound_N``), ``slip`` (grasp stability: the shaft moved more than
``handover.slip_limit_m`` in the person's hand), ``wrong_affordance`` (the person's hand
closed on the part the robot holds: closer along the axis than
:data:`AFFORDANCE_MIN_GAP_M` to the giver's TCP), ``not_taken`` (the person never took it;
the giver kept holding it, safely: the outcome this kind expects of ``never_takes``),
``hand_not_seen`` (the giver never saw a hand and kept still), ``plan_infeasible``
(planning feasibility: the planned exchange pose was not reached), ``detect_failed``,
``grasp_failed``, ``object_lost``, ``timeout``, ``not_held`` (released, but the person did
not hold it for ``handover.human_hold_s`` after the release), ``success`` (the giver
released only after the person held the shaft, retreated, and the person holds it, without
slip, ``human_hold_s`` after the release), ``failed`` (anything else).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fsm_handover.frames import inv_T

FINGERS = ("panda_leftfinger", "panda_rightfinger")
ENVIRONMENT = ("table", "box")
HUMAN = "human_hand"
# the person's palm centre at least this far along the axis from the giver's TCP: the
# finger pads' half width (1 cm) plus the palm's half length (4 cm) [m]
AFFORDANCE_MIN_GAP_M = 0.05
# the window of the judged (quasi-static) grip force [s]: 5 samples at the signal rate
FORCE_WINDOW_S = 0.05
OUTCOMES = ("success", "unsafe_contact", "drop", "premature_release", "excess_force", "slip",
            "wrong_affordance", "not_taken", "hand_not_seen", "plan_infeasible",
            "detect_failed", "grasp_failed", "object_lost", "timeout", "not_held", "failed")


@dataclass
class R2HMonitor:
    """Samples the truth of one robot-to-human episode and records its physical events."""

    truth: Any
    lifted: bool = False
    t_giver_released_s: float | None = None
    released_while_human_held: bool | None = None
    t_release_decided_s: float | None = None
    dropped: bool = False
    t_drop_s: float | None = None
    in_free_fall: bool = False  # lifted and touching nothing at the latest step
    robot_human_contacts: list[tuple[float, str]] = field(default_factory=list)
    max_grip_force_N: float = 0.0
    max_grip_force_avg_N: float = 0.0
    _recent_N: list[float] = field(default_factory=list)
    max_slip_m: float = 0.0
    affordance_gap_m: float | None = None
    t_hand_touch_s: float | None = None
    t_hand_closed_s: float | None = None
    t_hand_placed_s: float | None = None
    held_since_s: float | None = None
    human_holds: bool = False
    giver_holds: bool = False
    shaft_on_env: bool = True
    pull_at_release_N: float | None = None
    hand_at_plan_base_m: np.ndarray | None = None

    def _giver_touches(self) -> bool:
        return any(self.truth.contacts("shaft", f"giver/{f}").in_contact for f in FINGERS)

    def giver_decided_release(self, t_s: float) -> None:
        """The giver's machine decided to let go: whether the person held the shaft then."""
        if self.released_while_human_held is None:
            self.released_while_human_held = bool(self.truth.human_holding())
            self.t_release_decided_s = t_s
            h = self.truth.human
            self.pull_at_release_N = round(float(
                self.truth.human_grip_force_N() @ h.pull_direction), 3)

    def giver_planned(self) -> None:
        """The giver planned its exchange: where the person's hand truly was (base frame)."""
        T = inv_T(self.truth.base_pose("giver")) @ self.truth.body_pose(HUMAN)
        self.hand_at_plan_base_m = T[:3, 3]

    def sample(self, t_s: float) -> None:
        """Record the truth at time ``t_s``."""
        tr = self.truth
        human = tr.human
        for name in tr.touching(HUMAN):
            if name.startswith("giver/") and not any(c[1] == name
                                                     for c in self.robot_human_contacts):
                self.robot_human_contacts.append((round(t_s, 3), name))
        if self.t_hand_placed_s is None and human.phase == "ready":
            self.t_hand_placed_s = t_s
        if self.t_hand_touch_s is None and human.t_first_touch_s is not None:
            self.t_hand_touch_s = human.t_first_touch_s
        g_touch = self._giver_touches()
        self.giver_holds = all(tr.contacts("shaft", f"giver/{f}").in_contact for f in FINGERS)
        self.human_holds = bool(tr.human_holding())
        self.shaft_on_env = any(tr.contacts("shaft", e).in_contact for e in ENVIRONMENT)
        if self.human_holds:
            if self.t_hand_closed_s is None:
                self.t_hand_closed_s = human.t_closed_s
                self._affordance()
            self.held_since_s = t_s if self.held_since_s is None else self.held_since_s
            f = float(np.linalg.norm(tr.human_grip_force_N()))
            self.max_grip_force_N = max(self.max_grip_force_N, f)
            self._recent_N = [*self._recent_N[-4:], f]
            if len(self._recent_N) == 5:
                self.max_grip_force_avg_N = max(self.max_grip_force_avg_N,
                                                float(np.mean(self._recent_N)))
            T_hand_obj = inv_T(tr.body_pose(HUMAN)) @ tr.body_pose("shaft")
            slip = float(np.linalg.norm(T_hand_obj[:3, 3] - human.T_hand_obj_at_grip[:3, 3]))
            self.max_slip_m = max(self.max_slip_m, slip)
        else:
            self.held_since_s = None
            self._recent_N = []
        if not self.lifted and self.giver_holds and not self.shaft_on_env:
            self.lifted = True
        if self.lifted:
            if self.t_giver_released_s is None and not g_touch:
                self.t_giver_released_s = t_s
            z = float(tr.body_pose("shaft")[2, 3])
            if (not self.dropped and not g_touch and not self.human_holds
                    and (self.shaft_on_env or z < 0.02)):
                self.dropped, self.t_drop_s = True, t_s
            # touching nothing: falling (a drop, though it has not landed when the episode ends)
            self.in_free_fall = not (g_touch or self.human_holds or self.shaft_on_env)

    @property
    def fell(self) -> bool:
        """Dropped, or falling when the latest step was observed (not landed yet)."""
        return self.dropped or self.in_free_fall

    def _affordance(self) -> None:
        """Where the person's hand closed along the shaft's axis, from the giver's TCP."""
        tr = self.truth
        T_shaft = tr.body_pose("shaft")
        x = T_shaft[:3, 0]
        s_hand = float((tr.body_pose(HUMAN)[:3, 3] - T_shaft[:3, 3]) @ x)
        s_tcp = float((tr.ee_pose("giver", "panda_hand_tcp")[:3, 3] - T_shaft[:3, 3]) @ x)
        self.affordance_gap_m = round(abs(s_hand - s_tcp), 4)

    def held_for_s(self, t_end_s: float) -> float:
        """How long the person has held the shaft since the giver let go [s] (0 if not)."""
        if self.held_since_s is None or self.t_giver_released_s is None:
            return 0.0
        return t_end_s - max(self.held_since_s, self.t_giver_released_s)


def judge(m: R2HMonitor, final: str | None, planned: bool, timed_out: bool, t_end_s: float,
          hold_s: float, slip_limit_m: float, pull_bound_N: float) -> str:
    """One outcome category for the episode (see the module docstring)."""
    if m.robot_human_contacts:
        return "unsafe_contact"
    if m.fell:
        return "premature_release" if m.released_while_human_held is False else "drop"
    if m.released_while_human_held is False:
        return "premature_release"
    if m.max_grip_force_avg_N > pull_bound_N:
        return "excess_force"
    if m.max_slip_m > slip_limit_m:
        return "slip"
    if m.affordance_gap_m is not None and m.affordance_gap_m < AFFORDANCE_MIN_GAP_M:
        return "wrong_affordance"
    if final == "receiver_absent":
        held = m.giver_holds and not m.shaft_on_env
        if not planned:
            return "hand_not_seen"
        return "not_taken" if held else "failed"
    simple = {"transport_failed": "plan_infeasible", "detect_failed": "detect_failed",
              "grasp_failed": "grasp_failed", "object_lost": "object_lost"}
    if final in simple:
        return simple[final]
    if timed_out or final is None:
        return "timeout"
    if final == "done" and m.t_giver_released_s is not None:
        if m.human_holds and not m.shaft_on_env and m.held_for_s(t_end_s) >= hold_s:
            return "success"
        return "not_held"
    return "failed"
