"""PullAway: move back along the shaft axis, compliant (S_r = I6), until the load is ours.

The pull travels ``handover.pull_distance_m``, shortened where the arm would come within
:data:`~fsm_handover.states.motion.REACH_MARGIN` of its elbow singularity (an exchange pose far
from the base): there the joint rates that a straight line needs grow without bound, and under
joint friction and a lagging reference the arm would hit its velocity reflex
(``pull.shortened`` records the travel).

While the giver still holds, the pull stretches both admittances and the estimated force
along z_e grows with the travel; once the giver has let go it no longer depends on the
motion and settles at the shaft's weight. ``holding`` when, after a pull was felt
(f_z > ``pull_felt_N``) and the planned pull is over, the means of f_z over the two halves of
the last ``settle_s`` differ by no more than ``steady_band_N`` while carrying something (both
above ``carry_min_N``): half means, so that a torque sensor's noise does not hide a load
that has stopped changing.
"""

from __future__ import annotations

from typing import Any

from fsm_handover.controllers import MotionGoal
from fsm_handover.machine import State
from fsm_handover.states.motion import current_pose, reachable_travel_m

S_R = (1.0,) * 6
LOST_WIDTH_M = 0.006


class PullAway(State):
    """Pull; ``holding`` once the giver has let go, ``lost`` if the fingers close on air."""

    outcomes = ("holding", "lost")

    def __init__(self, name: str = "pull_away", *, settle_s: float = 0.4,
                 steady_band_N: float = 0.6, pull_felt_N: float = 1.0, carry_min_N: float = 0.5,
                 timeout_s: float | None = None) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.settle_s, self.band, self.felt, self.carry_min = (settle_s, steady_band_N,
                                                              pull_felt_N, carry_min_N)
        self._pulled = False
        self._window: list[tuple[float, float]] = []

    def on_enter(self, ctx: Any) -> None:
        T = current_pose(ctx)
        want = ctx.cfg.handover.pull_distance_m
        travel = reachable_travel_m(ctx.control.model, ctx.robot.read().q_rad, -T[:3, 2], want)
        if travel < want:
            ctx.note("pull.shortened", f"{travel:.3f} m of {want:.3f} m (arm reach)")
        T[:3, 3] -= T[:3, 2] * travel
        ctx.control.set_goal(MotionGoal(T, S=S_R, mode="compliant", label="pull",
                                        v_max_mps=ctx.cfg.handover.pull_speed_mps))
        self._pulled = False
        self._window = []
        ctx.blackboard["peak_pull_N"] = 0.0

    def step(self, ctx: Any) -> str | None:
        if ctx.robot.gripper.width_m < LOST_WIDTH_M:
            return "lost"
        f_z = float(ctx.control.wrench_ee[2])
        ctx.blackboard["peak_pull_N"] = max(ctx.blackboard["peak_pull_N"], f_z)
        self._pulled = self._pulled or f_z > self.felt
        if not (self._pulled and ctx.control.trajectory_done):
            return None
        self._window.append((ctx.t_s, f_z))
        while self._window and ctx.t_s - self._window[0][0] > self.settle_s:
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
