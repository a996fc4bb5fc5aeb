"""Reach: QP CLIK of the grip point to the grasp point (thumb on the object's axis, a margin
to the human's hand, the arm links kept off the object) in three legs: to an entry point
``pre_m + entry_back_m`` back along the approach direction (``entry``; the whole hand keeps
off the object while it turns), to the pre-grasp point ``pre_m`` back (``pre``), then in a
straight line along the palm normal at ``approach_speed_mps`` until the palm touches
(``approach``), as a guarded move: a touch of the palm or the grip pad ends it at once,
wherever the goal was, with the arm stopped where it is (holding the reference, which runs a
few millimetres ahead of the arm, would keep pressing: under the `lab` reality that push
reached the person's 12 N release threshold, or lifted a banana out of the person's hand,
before the fingers closed); a last leg that arrives without a touch goes on ``seek_m``
farther at ``seek_speed_mps`` (the camera put the surface nearer than it is: fingers that
close on an object short of the palm drag it towards the palm, which the person feels as a
pull).

The goal is frozen from the estimate that ended Track (the human holds still). With
``moved_m`` set, the camera keeps watching through the entry and pre-grasp legs: when
``moved_frames`` estimates in a row put the grasp point more than ``moved_m`` from where the
goal was planned (the person withdraws the object or presents it elsewhere), Reach ends
``moved`` and the machine tracks again (the last leg, with the hand in front of the object,
is not watched). It is off by default: with the arm in the side camera's image, the colour
tracker's estimate of a partly hidden object jumps by up to 17 cm (three frames in a row,
ideal world, tilt 0, seed 3757552657), which aborts good reaches; a person who takes the
object back is met by Grasp's retry instead. By default
(``approach="front"``) the palm faces the object from the robot's side, with the hand's roll
about the axis chosen by :func:`~.geometry.front_approach`, and the grasp point is moved
``shift_m`` along the axis away from the human's hand. A trained policy can replace the QP:
see :mod:`fsm_handover.states.h2r.policy_reach` (``PolicyReach``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState
from fsm_handover.states.h2r.agent import (
    ALIGN_APPROACH_RAD,
    ALIGN_AXIS_RAD,
    PROGRESS_STEP_M,
    ReachLeg,
    reach_progress_m,
)
from fsm_handover.states.h2r.geometry import grasp_goals, pre_grasp_point, reach_distance_m


class Reach(H2RState):
    """Outcomes: ``reached`` (the palm or the grip pad touched during the last leg, or it
    arrived ``seek_m`` past the goal without a touch, or it stalled within ``preview_tol_m``
    of the goal, aligned, or anywhere on the way past it), ``moved`` (the object moved more than
    ``moved_m`` [m] from the planned grasp point; ``None``: not watched), ``unreachable``
    (outside the workspace, QP failure, or no progress), ``wrong_contact`` (an arm link or a
    hand part other than the palm touched something), ``timeout``.

    ``pre_m``: pre-grasp distance [m]; ``approach_speed_mps``: speed of the last part [m/s];
    ``seek_m`` / ``seek_speed_mps``: how much farther [m], and how fast [m/s], the last leg
    goes on when it arrives (or stalls within ``preview_tol_m`` of the goal) without a touch
    (0: it does not; ``None``: the perceived class's own, ``ClassModel.seek_m``); it
    starts once the last leg is within ``seek_from_m`` [m] of the goal untouched (rather than
    on its slow exponential tail); ``seek_stall_s``: the no-progress
    window there and during the seek;
    ``press_m``: how far the goal lies inside the surface [m]; ``max_reach_m``,
    ``min_reach_m``: workspace test from the shoulder [m]; ``stall_s``: no-progress window;
    ``approach``: ``front`` or ``side`` (see :func:`~.geometry.grasp_goal`); ``obj_extent_m``:
    the object's capsule along its axis from the grasp point (top, bottom) [m] that the arm
    keeps off (``None``: not used); ``entry_tol_m`` / ``pre_tol_m``: how close the via points
    must be reached [m]; ``entry_fingers``: how much of the entry offset lies along the
    fingers (0: all along the approach direction); ``shift_m``: grasp point shift [m]
    (``None``: the perceived class's own, ``ClassModel.grasp_shift_m``);
    ``candidates``: how many hand rolls about the object's axis are considered, best scored
    first (:func:`~.geometry.grasp_goals`), with the goal moved ``finger_shift_m`` [m] along
    the fingers (so the closing fingers do not pull the object back onto the wrist's flange)
    and then, as fallbacks, without it: the first whose kinematic rollout on the robot's
    model (:meth:`~.agent.ReceiverAgent.preview_reach`, the last leg to within
    ``preview_tol_m``) arrives is taken, so a goal the arm cannot reach within its joint
    limits, posture window and margins is never started; if none arrives, the candidates are
    tried again with the arm allowed ``relaxed_obj_margin_m`` [m] to the object's capsule
    (``None``: no such pass), and if still none does, the one that got farthest is taken.
    """

    outcomes = ("reached", "moved", "unreachable", "wrong_contact")
    failures = ("unreachable", "wrong_contact")

    def __init__(self, name: str = "reach", *, pre_m: float = 0.05, entry_back_m: float = 0.06,
                 approach_speed_mps: float = 0.15, press_m: float = 0.004,
                 min_reach_m: float = 0.12, max_reach_m: float = 0.62, stall_s: float = 1.5,
                 seek_m: float | None = 0.02, seek_speed_mps: float = 0.1,
                 seek_stall_s: float = 0.3, seek_from_m: float = 0.008,
                 timeout_s: float = 8.0,
                 approach: str = "front",
                 obj_extent_m: tuple[float, float] | None = (0.12, 0.18),
                 entry_tol_m: float = 0.03, pre_tol_m: float = 0.012,
                 entry_fingers: float = 0.0, shift_m: float | None = 0.03,
                 candidates: int = 6, relaxed_obj_margin_m: float | None = 0.0,
                 preview_tol_m: float = 0.010, finger_shift_m: float = 0.01,
                 moved_m: float | None = None, moved_frames: int = 3) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.moved_m, self.moved_frames = moved_m, int(moved_frames)
        self._est0 = None
        self._away = 0
        self._seen_t: float | None = None
        self.pre_m, self.approach_speed_mps, self.press_m = pre_m, approach_speed_mps, press_m
        self.entry_back_m = entry_back_m
        self.approach = approach
        self.obj_extent_m = obj_extent_m
        self.entry_tol_m, self.pre_tol_m = float(entry_tol_m), float(pre_tol_m)
        self.entry_fingers = float(entry_fingers)
        self.shift_m = None if shift_m is None else float(shift_m)
        self._shift_m = 0.0 if shift_m is None else float(shift_m)  # this reach's (on_enter)
        self.candidates = max(1, int(candidates))
        self.relaxed_obj_margin_m = relaxed_obj_margin_m
        self.preview_tol_m = float(preview_tol_m)
        self.finger_shift_m = float(finger_shift_m)
        self.min_reach_m, self.max_reach_m = min_reach_m, max_reach_m
        self.stall_s = stall_s
        self.seek_m = None if seek_m is None else float(seek_m)
        self.seek_speed_mps = float(seek_speed_mps)
        self._seek_m = 0.0 if seek_m is None else float(seek_m)  # this reach's (on_enter)
        self.seek_stall_s = float(seek_stall_s)
        self.seek_from_m = float(seek_from_m)
        self._seeking = False
        self._phase = "pre"
        self._best = float("inf")
        self._best_t = 0.0
        self._goal = None

    def on_enter(self, ctx: AgentContext) -> None:
        est = ctx.blackboard.get("estimate") or ctx.robot.latest
        ctx.robot.perception_on(self.moved_m is not None)
        self._est0, self._away, self._seen_t = est, 0, None
        self._goal = None
        self._phase = "entry"
        self._seeking = False
        self._best, self._best_t = float("inf"), ctx.t_s
        if est is None:
            return
        self._shift_m, self._seek_m = self.shift_m, self.seek_m
        if self._shift_m is None or self._seek_m is None:  # the perceived class's own
            model = ctx.robot.class_model(est.class_name)
            self._shift_m = model.grasp_shift_m if self._shift_m is None else self._shift_m
            self._seek_m = model.seek_m if self._seek_m is None else self._seek_m
        passes = self._passes(est)
        if not passes:
            return
        self._goal = self._choose(ctx, passes)
        ctx.robot.commit_class(est.class_name)
        ctx.robot.zero_load()
        ctx.robot.reach(self._goal, self._entry_point(self._goal))
        ctx.blackboard["goal"] = self._goal

    def _passes(self, est) -> list[list]:
        """Candidate goals in the order they are tried: the ranked hand rolls with the
        finger shift, then without it (it costs reach), then those with the relaxed object
        margin. Goals outside the workspace test are left out."""
        def ranked(finger_shift_m: float) -> list:
            goals = grasp_goals(est, self.press_m, self.approach, self.obj_extent_m,
                                self._shift_m, k=self.candidates,
                                finger_shift_m=finger_shift_m)
            return [g for g in goals if
                    self.min_reach_m <= reach_distance_m(g.p_base_grip_m) <= self.max_reach_m]

        passes = [ranked(self.finger_shift_m)]
        if self.finger_shift_m:
            passes.append(ranked(0.0))
        last = passes[-1]
        if self.relaxed_obj_margin_m is not None and last and last[0].p_base_obj_seg_m is not None:
            passes.append([replace(g, obj_margin_m=self.relaxed_obj_margin_m) for g in last])
        return [ps for ps in passes if ps]

    def _legs(self, goal) -> list[ReachLeg]:
        return [ReachLeg(self._entry_point(goal), None, self.entry_tol_m),
                ReachLeg(pre_grasp_point(goal, self.pre_m), None, self.pre_tol_m),
                ReachLeg(None, self.approach_speed_mps, self.preview_tol_m)]

    def _choose(self, ctx: AgentContext, passes: list[list]):
        """The first goal whose rollout arrives; else the one that got farthest."""
        if len(passes) == 1 and len(passes[0]) == 1:
            return passes[0][0]
        best, best_key, tried = passes[0][0], None, 0
        for cands in passes:
            for g in cands:
                prev = ctx.robot.preview_reach(g, self._legs(g))
                tried += 1
                if prev.ok:
                    ctx.blackboard["reach_candidates_tried"] = tried
                    return g
                key = (prev.legs_done, -prev.err_m)
                if best_key is None or key > best_key:
                    best, best_key = g, key
        ctx.blackboard["reach_candidates_tried"] = tried
        return best

    def _moved(self, ctx: AgentContext) -> bool:
        """``moved_frames`` new estimates in a row put the grasp point ``moved_m`` from the
        planned one."""
        if self.moved_m is None:
            return False
        est, est0 = ctx.robot.latest, self._est0
        if (self._phase == "approach" or est is None or est0 is None
                or est.t_s <= est0.t_s or est.class_name != est0.class_name):
            return False
        if self._seen_t == est.t_s:
            return self._away >= self.moved_frames
        self._seen_t = est.t_s
        d = float(np.linalg.norm(est.p_base_grasp_m - est0.p_base_grasp_m))
        self._away = self._away + 1 if d > self.moved_m else 0
        if self._away >= self.moved_frames:
            ctx.blackboard["reach_fault"] = f"object moved {d:.3f} m from the planned grasp"
            ctx.note("reach.moved", f"{d:.3f} m")
            return True
        return False

    def _seek(self, ctx: AgentContext) -> None:
        """Arrived (or stalled at the goal) without a touch: the surface lies farther, go on
        slowly to find it."""
        self._seeking = True
        self._best, self._best_t = float("inf"), ctx.t_s
        ctx.robot.reach(self._seek_goal(self._goal), speed_mps=self.seek_speed_mps)
        ctx.note("reach.seek", f"{self._seek_m:.3f} m")
        return None

    def _seek_goal(self, g):
        """The goal ``seek_m`` farther along the approach, under the hypothesis that the
        object lies that much farther than the camera put it: its capsule (kept off the arm)
        moves with it; the perceived human hand's points stay where they were seen."""
        d = self._seek_m * np.asarray(g.n_base_approach)
        seg = None if g.p_base_obj_seg_m is None else g.p_base_obj_seg_m + d
        return replace(g, p_base_grip_m=g.p_base_grip_m + d, p_base_obj_seg_m=seg)

    def _entry_point(self, g):
        fingers = np.cross(g.n_base_approach, g.u_base_axis)
        c = self.entry_fingers
        d = c * fingers + np.sqrt(max(1.0 - c * c, 0.0)) * g.n_base_approach
        return pre_grasp_point(g, self.pre_m) - self.entry_back_m * d

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        goal = ctx.blackboard.get("goal")
        if self._goal is None or goal is not self._goal:
            return "unreachable"
        tac = io.tactile()
        if tac.arm or tac.hand_other:
            ctx.blackboard["wrong_links"] = tac.links
            ctx.blackboard["wrong_phase"] = self._phase
            return "wrong_contact"
        if self._moved(ctx):
            return "moved"
        st = io.reach_status()
        if st.failed:
            return "unreachable"
        if self._phase == "approach" and (tac.grip or tac.palm):
            io.hold(at_measured=True)  # a guarded move: stop at the touch
            ctx.blackboard["reach_touch"] = True
            return "reached"
        err = reach_progress_m(st.pos_err_m, st.axis_err_rad, st.approach_err_rad)
        aligned = st.axis_err_rad < ALIGN_AXIS_RAD and st.approach_err_rad < ALIGN_APPROACH_RAD
        near = st.pos_err_m < self.preview_tol_m and aligned
        # at the goal (or seeking past it at a known, slow speed) a short stall says enough
        short = self._phase == "approach" and self._seek_m > 0 and (near or self._seeking)
        stall_s = self.seek_stall_s if short else self.stall_s
        if err < self._best - PROGRESS_STEP_M:
            self._best, self._best_t = err, ctx.t_s
        elif ctx.t_s - self._best_t > stall_s:
            if self._phase == "approach" and near and not self._seeking and self._seek_m > 0:
                return self._seek(ctx)  # stalled short of the goal with no touch: seek too
            if self._phase == "approach" and (self._seeking or near):
                ctx.blackboard["reach_touch"] = False  # close enough: the fingers close it
                return "reached"
            return "unreachable"
        if self._phase == "entry":
            if st.pos_err_m < self.entry_tol_m and aligned:
                self._phase = "pre"
                self._best, self._best_t = float("inf"), ctx.t_s
                io.reach(self._goal, pre_grasp_point(self._goal, self.pre_m))
            return None
        if self._phase == "pre":
            if st.pos_err_m < self.pre_tol_m and aligned:
                self._phase = "approach"
                self._best, self._best_t = float("inf"), ctx.t_s
                io.perception_on(False)  # the hand is in front of the object now
                io.reach(self._goal, speed_mps=self.approach_speed_mps)
            return None
        if (self._seek_m > 0 and not self._seeking and aligned
                and (st.done or st.pos_err_m < self.seek_from_m)):
            return self._seek(ctx)
        if st.done:
            ctx.blackboard["reach_touch"] = False
            return "reached"
        return None
