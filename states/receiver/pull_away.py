"""PullAway: move back along the shaft axis, compliant (S_r = I6), until the load is ours.

The pull travels ``handover.pull_distance_m``, shortened where the arm would come within
:data:`~fsm_handover.states.motion.REACH_MARGIN` of its elbow singularity (an exchange pose far
from the base): there the joint rates that a straight line needs grow without bound, and under
joint friction and a lagging reference the arm would hit its velocity reflex
(``pull.shortened`` records the travel).

Where the pull's end lies beyond :data:`LOAD_CHECK_MARGIN` of that reach and the load check
has not concluded there within a window (:data:`BACK_OFF_AFTER_S`), the arm comes back along
the same line to that margin (at most half the travel, ``pull.backed_off``) and judges the
load there: near the elbow singularity the estimate along the stretched arm is
ill-conditioned, and a light shaft's weight vanishes into the dead zone while the
admittance follows the false force (lab seed 3138027851 of the CSI example).

While the giver still holds, the pull stretches both admittances and the estimated force
along z_e grows with the travel; once the giver has let go it no longer depends on the
motion and settles at the shaft's weight. ``holding`` when, after a pull was felt
(f_z > ``pull_felt_N``) and the planned pull is over, the means of f_z over the two halves of
the last ``settle_s`` differ by no more than ``steady_band_N`` while carrying something (both
above ``carry_min_N``): half means, so that a torque sensor's noise does not hide a load
that has stopped changing.

``slipping`` when, before that, the gripper's width has fallen more than ``slip_m`` below
its width at the pull's start (event ``pull.slipping``): fingers that close on the shaft's
edge or its taper slide along it as the pull loads them, and a grip that slides while the
giver still holds drops the shaft when the giver lets go (lab seed 3982638140 of the CSE
example: 44.6 mm at the pull's start, 3 mm less 2.1 s later, 10.5 mm less at the giver's
release 0.4 s after that; the shaft fell 30 ms later). The machine then stops pulling and
keeps the grip, so the giver, feeling no pull, keeps the shaft (its hold ends
``receiver_absent``). Successful pulls narrowed the grip by 0.12 mm (the CSI example),
0.15 mm (CSE seed 2605417566) and 2.3 mm (CSI seed 1146676384, ideal world, the box placed
roughly: the grip settled on the cogwheel), hence 3 mm.
"""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.machine import State
from fsm_handover.states.motion import current_pose, reachable_travel_m

S_R = (1.0,) * 6
LOST_WIDTH_M = 0.006
BACK_OFF_AFTER_S = 0.1
"""The way back starts this long after one ``settle_s`` window at the pull's end in which the
load check has not concluded: a load well above the dead zone (the CSE shaft) is judged where
the pull ended, as before. Coming back down always (not only when the check fails) lost 3
CSE shafts in 78 lab trials: they slid out of the fingers on the way back."""
LOAD_CHECK_MARGIN = 0.92
"""Fraction of the arm's longest shoulder-to-wrist distance within which the receiver judges
the load. Measured on the pull of lab seed 3138027851 (CSI, true load 4.3 N): the smallest
singular value of the Jacobian fell from 0.17 at 0.79 of the reach to 0.10 at 0.94 and 0.05 at
0.98; the raw estimate of the load along z_e averaged 4.6 N between 0.80 and 0.90, 3.9 N
between 0.90 and 0.96 and 3.0 N beyond 0.97 (0 at 0.99, under the 3 N dead zone)."""


class PullAway(State):
    """Pull; ``holding`` once the giver has let go, ``lost`` if the fingers close on air."""

    outcomes = ("holding", "lost", "slipping")

    def __init__(self, name: str = "pull_away", *, settle_s: float = 0.4,
                 steady_band_N: float = 0.6, pull_felt_N: float = 1.0, carry_min_N: float = 0.5,
                 slip_m: float = 0.003, timeout_s: float | None = None) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.slip_m = float(slip_m)
        self._w0: float | None = None  # the grip's width at the pull's first tick
        self.settle_s, self.band, self.felt, self.carry_min = (settle_s, steady_band_N,
                                                              pull_felt_N, carry_min_N)
        self._pulled = False
        self._window: list[tuple[float, float]] = []
        self._back: tuple[MotionGoal, str] | None = None  # come back to judge the load
        self._end_s: float | None = None  # when the pull's motion ended

    def on_enter(self, ctx: Any) -> None:
        T = current_pose(ctx)
        want = ctx.cfg.handover.pull_distance_m
        q = ctx.robot.read().q_rad
        travel = reachable_travel_m(ctx.control.model, q, -T[:3, 2], want)
        if travel < want:
            ctx.note("pull.shortened", f"{travel:.3f} m of {want:.3f} m (arm reach)")
        check = reachable_travel_m(ctx.control.model, q, -T[:3, 2], want,
                                   margin=LOAD_CHECK_MARGIN)
        self._back = None
        self._end_s = None
        if check < travel:
            at = max(check, 0.5 * travel)
            B = T.copy()
            B[:3, 3] -= T[:3, 2] * at
            self._back = (MotionGoal(B, S=S_R, mode="compliant", label="pull_back",
                                     v_max_mps=ctx.cfg.handover.pull_speed_mps),
                          f"{travel - at:.3f} m back to {at:.3f} m (load check within "
                          f"{LOAD_CHECK_MARGIN:.2f} of the arm reach)")
        T[:3, 3] -= T[:3, 2] * travel
        ctx.control.set_goal(MotionGoal(T, S=S_R, mode="compliant", label="pull",
                                        v_max_mps=ctx.cfg.handover.pull_speed_mps))
        self._pulled = False
        self._window = []
        self._w0 = None
        ctx.blackboard["peak_pull_N"] = 0.0

    def step(self, ctx: Any) -> str | None:
        w = float(ctx.robot.gripper.width_m)
        if w < LOST_WIDTH_M:
            return "lost"
        if self._w0 is None:
            self._w0 = w
        if self._w0 - w > self.slip_m:
            ctx.note("pull.slipping", f"{self._w0 * 1e3:.1f} mm -> {w * 1e3:.1f} mm")
            return "slipping"
        f_z = float(ctx.control.wrench_ee[2])
        ctx.blackboard["peak_pull_N"] = max(ctx.blackboard["peak_pull_N"], f_z)
        self._pulled = self._pulled or f_z > self.felt
        if self._back is not None and ctx.control.trajectory_done:
            # the pull is over beyond the load-check margin and the load check has not
            # concluded there within a window and a bit: come back within the margin
            if self._end_s is None:
                self._end_s = ctx.t_s
            elif ctx.t_s - self._end_s >= self.settle_s + BACK_OFF_AFTER_S - 1e-9:
                (back, why), self._back = self._back, None
                ctx.note("pull.backed_off", why)
                ctx.control.set_goal(back)
                self._window = []
                return None
        if not (self._pulled and ctx.control.trajectory_done):
            return None
        self._window.append((ctx.t_s, f_z))
        while self._window and ctx.t_s - self._window[0][0] > self.settle_s + 1e-9:
            self._window.pop(0)
        values = [f for _, f in self._window]
        spanned = ctx.t_s - self._window[0][0] >= self.settle_s - 1e-9
        if spanned and _steady(values, self.band) and min(_halves(values)) > self.carry_min:
            ctx.blackboard["carried_N"] = f_z
            # identify the payload from the raw (not dead-zoned) estimate along z_e
            raw = float(ctx.control.status.observer.wrench_ee_raw[2])
            ctx.blackboard["payload_kg"] = max(0.0, raw / 9.81)
            return "holding"
        return None


def _halves(values: list[float]) -> tuple[float, float]:
    """Means of the first and the second half of ``values``."""
    h = len(values) // 2
    return (sum(values[:h]) / max(h, 1), sum(values[h:]) / max(len(values) - h, 1))


def _steady(values: list[float], band: float) -> bool:
    """The window's two half means differ by no more than ``band``: the force no longer
    depends on the motion (a sensor's noise averages out; a stretch that grows does not)."""
    a, b = _halves(values)
    return len(values) >= 2 and abs(b - a) <= band


def stop_pulling(ctx: Any, record: Any) -> None:
    """Transition action to the safe final state: stop where it is, keep the grip."""
    ctx.control.set_goal(MotionGoal(current_pose(ctx), label="stop_pulling"))
