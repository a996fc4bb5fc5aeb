"""Retract: carry the object back towards the robot, stiff again."""

from __future__ import annotations

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.states.h2r._base import H2RState


class Retract(H2RState):
    """Outcomes: ``done`` (the motion ended with the object still in the hand), ``dropped``,
    ``tug`` (someone still holds the object, and carrying on would be a tug-of-war; the
    machine holds, compliant), ``timeout``. ``back_m`` [m] along the approach direction,
    ``up_m`` [m] upwards.

    A tug is judged in two steps. While the arm moves, the force on the hand that resists the
    motion, against its value at the start, exceeding ``tug_N`` [N] for ``tug_hold_s`` [s],
    is a *suspected* tug: only the component against the motion counts, and only while it
    lasts, because the estimate's error under the `lab` arm's joint friction and model error
    (a wrist joint that sticks as its reference starts, the dynamics at 2 rad/s) swings by
    10-15 N in any direction for a few tens of milliseconds. The arm then stops where it is
    and, after ``check_s`` [s] at a standstill, judges again: a person who holds on still
    pulls; joint friction that the robot's model does not know (an arm with 4x the
    identified friction read that as a tug in every trial) acts only while the joints move
    and is gone. A pull that remains is ``tug``; otherwise the retract goes on to its goal,
    and from then on a suspected tug counts against the force seen in motion before the
    stop, at most ``checks`` times (after that a suspicion is a tug). Each restart from a
    standstill meets the friction's start transient and its viscous part at speed again (an
    arm with twice the identified friction stopped five times on one retract, each time
    with no pull left), so the bound is generous: the state's timeout ends an arm that
    cannot get on (at four times the friction, in a safe hold)."""

    outcomes = ("done", "dropped", "tug")
    failures = ("dropped", "tug")

    def __init__(self, name: str = "retract", *, back_m: float = 0.12, up_m: float = 0.04,
                 speed_mps: float = 0.2, tug_N: float = 15.0, tug_hold_s: float = 0.03,
                 check_s: float = 0.2, checks: int = 10, timeout_s: float = 4.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.back_m, self.up_m, self.speed_mps = back_m, up_m, speed_mps
        self.tug_N, self.tug_hold_s = float(tug_N), float(tug_hold_s)
        self.check_s, self.checks = float(check_s), int(checks)
        self._f0 = np.zeros(3)  # the force at the start, at a standstill
        self._f_ref = np.zeros(3)  # what a suspected tug counts against while moving
        self._u = np.zeros(3)  # the motion's unit direction
        self._p_goal = np.zeros(3)
        self._tug_since: float | None = None
        self._check_since: float | None = None
        self._checked = 0

    def on_enter(self, ctx: AgentContext) -> None:
        ctx.robot.set_compliant(False)
        self._f0 = ctx.robot.hand_force_N()
        self._f_ref = self._f0
        goal = ctx.blackboard.get("goal")
        n = np.zeros(3) if goal is None else np.asarray(goal.n_base_approach)
        dp = -self.back_m * n + np.array([0.0, 0.0, self.up_m])
        norm = float(np.linalg.norm(dp))
        self._u = dp / norm if norm > 0.0 else np.zeros(3)
        self._p_goal = np.asarray(ctx.robot.grip_pose())[:3, 3] + dp
        self._tug_since = self._check_since = None
        self._checked = 0
        ctx.robot.move_linear(dp, self.speed_mps)

    def _against(self, f: np.ndarray, ref: np.ndarray) -> float:
        """The force [N] resisting the motion, against ``ref``."""
        return -float((f - ref) @ self._u)

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        tac = io.tactile()
        if tac.fingers == 0 and not tac.palm:
            return "dropped"
        f = io.hand_force_N()
        if self._check_since is not None:  # stopped: does the pull remain?
            if ctx.t_s - self._check_since < self.check_s - 1e-9:
                return None
            pulled = self._against(f, self._f0)
            ctx.note("retract.tug_check", f"{pulled:.1f} N at a standstill")
            self._check_since = None
            if pulled > self.tug_N:
                ctx.blackboard["tug_N"] = pulled
                return "tug"
            dp = self._p_goal - np.asarray(io.grip_pose())[:3, 3]
            io.move_linear(dp, self.speed_mps)
            return None
        pulled = self._against(f, self._f_ref)
        if pulled <= self.tug_N:
            self._tug_since = None
        else:
            if self._tug_since is None:
                self._tug_since = ctx.t_s
            if ctx.t_s - self._tug_since >= self.tug_hold_s - 1e-9:
                self._tug_since = None
                io.hold(at_measured=True)
                if self._checked >= self.checks:
                    ctx.blackboard["tug_N"] = pulled
                    return "tug"
                self._checked += 1
                self._check_since = ctx.t_s
                self._f_ref = f  # if no pull remains, the friction seen in motion is no tug
                return None
        if io.reach_status().done:
            return "done"
        return None
