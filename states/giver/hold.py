"""Hold at the exchange pose under admittance with the giver's selection matrix.

On entering, the giver re-estimates its observer's bias over ``handover.rebias_s`` while it
stands still (the receiver cannot touch before it has seen the marker stable for
``perception.marker.hold_s``): the model error at the exchange pose with the payload is not
a pull. The giver stays rigid except along x_e, which becomes compliant when the estimated force
along it is negative (S_g(1,1) = (1 - sgn f_x)/2, eq. 9), and it releases only when
f_x < ``handover.release_threshold_N`` at every FSM tick over ``handover.release_confirm_s``
(the threshold crossed and kept: a partner's pull builds and lasts, while a noisy or ringing
estimate crosses it for a tick). A timeout keeps the shaft held (never a drop).

Before it trusts its estimate with a release, the giver measures the estimate's own scatter
over ``handover.noise_check_s`` after the re-estimation, while no partner can touch yet (the
receiver waits for the marker to be still for 0.5 s and then aligns for seconds). Where the
standard deviation of f_x exceeds ``handover.noise_limit_N`` a pull cannot be told from the
sensor's noise: the giver notes ``hold.too_noisy`` and leaves the hold by the outcome
``too_noisy`` without a release (the machine keeps the object: held where it is for a robot
partner, withdrawn from a person, who would otherwise pull on an object that is never let
go). Measured on CSI seed 3767400454 over 0.5 s: 0.03 N under `lab`, 0.19 / 0.79 / 2.17 N at
1.6 / 3.2 / 6.4 Nm of torque noise; at 6.4 Nm two of four givers released to nobody even with
the 30 ms confirmation.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fsm_handover.controllers import MotionGoal
from fsm_handover.machine import State
from fsm_handover.states.giver.transport import LOST_WIDTH_M
from fsm_handover.states.motion import Sustained, current_pose, start_rebias


class Hold(State):
    """Wait for the receiver's pull; ``pulled`` when f_x crosses the release threshold (and
    stays beyond it); ``too_noisy`` when the noise check finds no usable pull sensor."""

    outcomes = ("pulled", "lost", "too_noisy")

    def __init__(self, name: str = "hold", *, confirm_s: float = 0.0,
                 noise_check_s: float = 0.0, noise_limit_N: float = float("inf"),
                 timeout_s: float | None = None) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self._pull = Sustained(confirm_s)
        self.noise_check_s, self.noise_limit_N = float(noise_check_s), float(noise_limit_N)
        self._check: list[float] = []
        self._check_t0: float | None = None
        self._trusted: bool | None = None

    def on_enter(self, ctx: Any) -> None:
        self._pull.reset()
        self._check, self._check_t0 = [], None
        self._trusted = None if self.noise_check_s > 0 else True
        T = ctx.control.goal.T_base_goal if ctx.control.goal is not None else current_pose(ctx)
        ctx.control.set_goal(MotionGoal(T, mode="giver", label="hold"))
        ctx.blackboard["min_fx_N"] = 0.0
        start_rebias(ctx)

    def step(self, ctx: Any) -> str | None:
        if ctx.control.observer.calibrating:  # standing still: the bias is re-estimated
            return None
        f_x = float(ctx.control.wrench_ee[0])
        ctx.blackboard["min_fx_N"] = min(ctx.blackboard["min_fx_N"], f_x)
        if ctx.robot.gripper.width_m < LOST_WIDTH_M:
            return "lost"
        if self._trusted is None:  # still measuring the estimate's scatter
            if self._check_t0 is None:
                self._check_t0 = ctx.t_s
            self._check.append(f_x)
            if ctx.t_s - self._check_t0 >= self.noise_check_s - 1e-9:
                sd = float(np.std(self._check))
                ctx.blackboard["hold_noise_N"] = sd
                self._trusted = sd <= self.noise_limit_N
                if not self._trusted:
                    ctx.note("hold.too_noisy", f"f_x std {sd:.2f} N over "
                                               f"{self.noise_check_s:.2f} s")
                    return "too_noisy"
            return None
        if self._pull.update(f_x < ctx.cfg.handover.release_threshold_N, ctx.t_s):
            ctx.blackboard["release_force_N"] = f_x
            ctx.blackboard["release_confirmed_s"] = ctx.t_s - self._pull.since
            return "pulled"
        return None



def keep_holding(ctx: Any, record: Any) -> None:
    """Transition action to the safe final state: hold the shaft rigidly where it is."""
    ctx.control.set_goal(MotionGoal(current_pose(ctx), label="keep_holding"))


def withdraw_object(ctx: Any, record: Any, back_m: float = 0.15) -> None:
    """Transition action to the safe final state when a person is the partner: keep the
    object and take it ``back_m`` [m] back towards the robot's base, level, at a walking
    pace (a person reaching for it sees it leave and stops: the taker gives up on an object
    that moved 3 cm)."""
    T = current_pose(ctx)
    d = -np.array([T[0, 3], T[1, 3], 0.0])
    d /= max(float(np.linalg.norm(d)), 1e-9)
    T[:3, 3] += back_m * d
    ctx.control.set_goal(MotionGoal(T, v_max_mps=0.1, label="withdraw"))
