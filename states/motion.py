"""Motion primitives shared by the phase states: move to a pose, wait for the gripper.

Poses are computed on entry from the agent's context (its blackboard, its own model) and
handed to the agent's controller as a :class:`~fsm_handover.controllers.MotionGoal`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from fsm_handover.controllers import MotionGoal
from fsm_handover.frames import make_T
from fsm_handover.machine import InvalidDefinition, State

PoseFn = Callable[[Any], np.ndarray]


def current_pose(ctx: Any) -> np.ndarray:
    """The agent's measured TCP pose in its base frame (from its own model)."""
    st = ctx.control.status
    if st is None:
        q = ctx.robot.read().q_rad
        return ctx.control.model.fk(q)
    return st.T_base_ee.copy()


SHOULDER_FRAME = "panda_link2"
WRIST_FRAME = "panda_link6"
REACH_MARGIN = 0.99
"""Fraction of the arm's longest shoulder-to-wrist distance that a straight move may reach:
that distance is the elbow singularity, where joint rates grow without bound. Measured on the
receiver's pull of lab seed 1146676384: the largest joint rate was 0.42 rad/s at 0.97 of the
reach, 0.52 at 0.98, 1.17 at 0.995 (then the reflex). A smaller margin shortens the pull so
much that in the ideal world the giver never feels its 3 N: at 0.92 the CI's ideal CSE
campaign failed 5 of 5 trials, at 0.97 1 of 5; at 0.99 all pass and that lab seed succeeds."""


def shoulder_wrist_max_m(model: Any, n: int = 181) -> float:
    """The longest shoulder-to-wrist distance [m] of ``model`` over its elbow joint's range
    (the distance depends on the elbow angle alone: the other joints move both points
    rigidly or turn about the line between them)."""
    q = 0.5 * (model.q_min_rad + model.q_max_rad)
    elbow = model.joint_names.index("panda_joint4")
    best = 0.0
    for a in np.linspace(model.q_min_rad[elbow], model.q_max_rad[elbow], n):
        q[elbow] = a
        d = model.fk_frame(q, WRIST_FRAME)[:3, 3] - model.fk_frame(q, SHOULDER_FRAME)[:3, 3]
        best = max(best, float(np.linalg.norm(d)))
    return best


def reachable_travel_m(model: Any, q_rad: np.ndarray, direction: np.ndarray,
                       distance_m: float, margin: float = REACH_MARGIN) -> float:
    """How far [m] (at most ``distance_m``) the hand can translate along the unit vector
    ``direction`` (base axes) at its current orientation, from configuration ``q_rad``,
    before the wrist leaves ``margin`` x the arm's longest shoulder-to-wrist distance.

    The wrist moves rigidly with the hand, so the bound is where the ray from the wrist
    meets that sphere around the shoulder; 0 if the wrist is already outside it. A model
    without the Panda's shoulder and wrist frames gets ``distance_m`` unchanged."""
    if not {SHOULDER_FRAME, WRIST_FRAME} <= set(model.frame_names):
        return float(distance_m)
    w = (model.fk_frame(q_rad, WRIST_FRAME)[:3, 3]
         - model.fk_frame(q_rad, SHOULDER_FRAME)[:3, 3])
    u = np.asarray(direction, dtype=float)
    u = u / np.linalg.norm(u)
    r = margin * shoulder_wrist_max_m(model)
    b = float(w @ u)
    disc = b * b - float(w @ w) + r * r
    if disc < 0.0 or float(w @ w) > r * r:
        return 0.0
    return float(min(distance_m, max(0.0, -b + np.sqrt(disc))))


def translated(T: np.ndarray, d_base_m: np.ndarray) -> np.ndarray:
    """``T`` moved by ``d_base_m`` [m] (base axes)."""
    out = T.copy()
    out[:3, 3] = out[:3, 3] + np.asarray(d_base_m, dtype=float)
    return out


def frame_from_axes(p_m: np.ndarray, x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Right-handed pose with z along ``z`` and x along ``x`` made orthogonal to it."""
    z = np.asarray(z, dtype=float) / np.linalg.norm(z)
    x = np.asarray(x, dtype=float) - np.dot(x, z) * z
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    return make_T(np.column_stack([x, y, z]), p_m)


class MoveTo(State):
    """Move the TCP to a pose computed on entry; ``arrived`` once there and settled.

    ``unreachable`` when the motion has ended but the pose error stays above tolerance for
    ``stall_s``. ``mode``/``S`` choose rigid or compliant (admittance) motion.
    """

    outcomes = ("arrived", "unreachable")

    def __init__(
        self,
        name: str,
        target: PoseFn,
        *,
        speed_mps: float | Callable[[Any], float] = 0.2,
        w_max_radps: float = 0.6,
        mode: str = "rigid",
        S: tuple[float, ...] = (0.0,) * 6,
        tol_m: float = 0.004,
        tol_rad: float = 0.03,
        settle_s: float = 0.1,
        stall_s: float = 1.5,
        timeout_s: float | None = None,
    ) -> None:
        super().__init__(name, timeout_s=timeout_s)
        self.target, self.speed, self.mode, self.S = target, speed_mps, mode, S
        self.w_max = w_max_radps
        self.tol_m, self.tol_rad, self.settle_s, self.stall_s = tol_m, tol_rad, settle_s, stall_s
        self._t_end: float | None = None

    def on_enter(self, ctx: Any) -> None:
        T = self.target(ctx)
        speed = self.speed(ctx) if callable(self.speed) else self.speed
        ctx.blackboard[f"{self.name}.goal"] = T
        ctx.control.set_goal(
            MotionGoal(T, S=self.S, mode=self.mode, v_max_mps=speed, w_max_radps=self.w_max,
                       alpha_max_radps2=2.5 * self.w_max, a_max_mps2=max(0.5, 2.0 * speed),
                       label=self.name)
        )
        self._t_end = None

    def step(self, ctx: Any) -> str | None:
        if not ctx.control.trajectory_done:
            return None
        if self._t_end is None:
            self._t_end = ctx.t_s
        dp, dr = ctx.control.pose_error()
        if dp <= self.tol_m and dr <= self.tol_rad and ctx.t_s - self._t_end >= self.settle_s:
            return "arrived"
        if ctx.t_s - self._t_end >= self.stall_s:
            ctx.note(f"{self.name}.stalled", (dp, dr))
            return "unreachable"
        return None


class WaitGripper(State):
    """Command the gripper on entry, then wait until its width has settled.

    ``action``: ``"open"`` or ``"close"`` (with ``force_N``). Outcomes: ``settled``, and for
    a close also ``empty`` when the fingers closed on nothing (width below ``min_width_m``).
    """

    def __init__(
        self,
        name: str,
        action: str,
        *,
        force_N: Callable[[Any], float] | float = 20.0,
        min_width_m: float = 0.008,
        still_s: float = 0.25,
        timeout_s: float = 3.0,
    ) -> None:
        if action not in ("open", "close"):
            raise InvalidDefinition(f"WaitGripper '{name}': action must be 'open' or 'close'")
        outcomes = ("settled", "empty") if action == "close" else ("settled",)
        super().__init__(name, outcomes=outcomes, timeout_s=timeout_s)
        self.action, self.force = action, force_N
        self.min_width_m, self.still_s = min_width_m, still_s
        self._w = 0.0
        self._t_still = 0.0

    def on_enter(self, ctx: Any) -> None:
        if self.action == "open":
            ctx.robot.gripper.open()
        else:
            f = self.force(ctx) if callable(self.force) else self.force
            ctx.robot.gripper.close(f)
        self._w = ctx.robot.gripper.width_m
        self._t_still = ctx.t_s

    def step(self, ctx: Any) -> str | None:
        w = ctx.robot.gripper.width_m
        if abs(w - self._w) > 2e-4:
            self._w, self._t_still = w, ctx.t_s
            return None
        if ctx.t_s - self._t_still < self.still_s or ctx.t_s - self.t_entered_s < 0.1:
            return None
        ctx.blackboard[f"{self.name}.width_m"] = w
        if self.action == "close" and w < self.min_width_m:
            return "empty"
        return "settled"


class Sustained:
    """Whether a condition has held at every FSM tick for ``window_s`` [s] of simulation
    time: a threshold crossed and kept, not a single tick of a noisy or ringing estimate
    (the giver's release, the receiver's contact). ``since``: when the current run began
    (None while the condition does not hold)."""

    def __init__(self, window_s: float) -> None:
        self.window_s = float(window_s)
        self.since: float | None = None

    def reset(self) -> None:
        self.since = None

    def update(self, holds: bool, t_s: float) -> bool:
        """Feed this tick's condition; True once it has held for the whole window."""
        if not holds:
            self.since = None
            return False
        if self.since is None:
            self.since = t_s
        return t_s - self.since >= self.window_s - 1e-9


def start_rebias(ctx: Any) -> bool:
    """Re-estimate the observer's bias over ``handover.rebias_s`` from now, while the robot
    stands still with no partner touching (the model's error at this pose and load is not an
    external force). Returns whether a re-estimation started."""
    window = float(getattr(ctx.cfg.handover, "rebias_s", 0.0))
    observer = ctx.control.observer
    n = int(round(window / observer.dt_s))
    if n <= 0:
        return False
    observer.calibrate_bias(n)
    return True


def calibrated_frame(ctx: Any, frame: Any) -> Any:
    """``frame`` with the agent's calibrated camera model (``knowledge.K_cam`` and the
    camera's pose from the arm's own kinematics and ``knowledge.T_tcp_cam``) in place of the
    camera driver's nominal one (binned like the frame); the frame itself when the agent has
    no calibration."""
    from dataclasses import replace

    kn = ctx.knowledge
    if kn.K_cam is None or kn.T_tcp_cam is None:
        return frame
    K = np.array(kn.K_cam, dtype=float)
    d = ctx.camera.config.width_px / frame.rgb.shape[1]  # a binned frame: K binned alike
    if d != 1:
        K[:2, :2] /= d
        K[:2, 2] = (K[:2, 2] + 0.5) / d - 0.5
    T_tcp = ctx.control.model.fk(ctx.robot.read().q_rad)
    return replace(frame, K=K, T_base_cam=T_tcp @ kn.T_tcp_cam)
