"""The receiver agent of the human-to-robot handover: what its states may ask of the robot.

:class:`ReceiverAgent` composes, for the UR3 + Allegro hand behind a robot interface:

- perception: the fixed camera, a detector plugin and the
  :class:`~fsm_handover.perception.object_tracker.ObjectTracker`, run at the camera rate
  while switched on;
- the arm: a kinematic reference ``q_ref`` driven by the
  :class:`~fsm_handover.controllers.reach_qp.ReachQP` (reach),
  a straight Cartesian lift, or a min-jerk joint motion (retract), tracked by joint impedance
  (gravity and Coriolis compensated, Pinocchio model of the same URDF) with stiff or
  compliant gains; a :class:`~fsm_handover.controllers.MomentumObserver` estimates the wrench
  the world exerts on the hand (the load it carries);
- the hand: open / close (position control with a force limit), settled when it stops;
- its own tactile sense.

The states see it through the small :class:`ReceiverIO` protocol, so that tests can script
it. Time is the backend's simulation time only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from fsm_handover.controllers import JointImpedance, MomentumObserver, RobotModel
from fsm_handover.controllers.reach_qp import ReachGoal, ReachOutput, ReachQP
from fsm_handover.controllers.trajectory import min_jerk
from fsm_handover.errors import ConfigError, SolverError
from fsm_handover.perception.object_tracker import ClassModel, ObjectEstimate, ObjectTracker
from fsm_handover.sim_backends.allegro_hand import HAND_CLOSED_RAD
from fsm_handover.sim_backends.h2r_assets import FINGER_JOINTS, HAND_OPEN_RAD
from fsm_handover.sim_backends.tactile import TactileReading

# the pre-shape of the reach (the hand's open posture, its ``open()``): fingers straight,
# thumb along the palm's +y (towards the object's free end), below the grip point: nothing
# in the way of the object; the power grasp HAND_CLOSED_RAD is the hand's ``close()``
HAND_PRESHAPE_RAD: tuple[float, ...] = HAND_OPEN_RAD
__all__ = ["HAND_CLOSED_RAD", "HAND_PRESHAPE_RAD", "ReceiverAgent", "ReceiverIO"]


@dataclass(frozen=True)
class ReachStatus:
    """Progress of the arm's current motion.

    ``mode``: ``"idle"``, ``"reach"``, ``"lift"``, ``"joint"``, ``"hold"``; ``pos_err_m`` /
    ``axis_err_rad``: reach errors (0 in other modes); ``clearance_m``: smallest distance to
    the perceived human hand [m]; ``done``: the motion has arrived; ``failed``: the QP could
    not be solved.
    """

    mode: str
    pos_err_m: float
    axis_err_rad: float
    clearance_m: float
    done: bool
    failed: bool
    approach_err_rad: float = 0.0


# a reach is aligned when the thumb is within ALIGN_AXIS_RAD of the object's axis and the
# palm normal within ALIGN_APPROACH_RAD of the approach direction; it makes progress while
# reach_progress_m drops by PROGRESS_STEP_M
ALIGN_AXIS_RAD = 0.08
ALIGN_APPROACH_RAD = 0.12
PROGRESS_STEP_M = 0.003


def reach_progress_m(pos_err_m: float, axis_err_rad: float, approach_err_rad: float) -> float:
    """How far a reach is from its goal [m]: position error plus 5 cm per radian of the two
    orientation errors (the measure by which Reach and its preview tell a stall)."""
    return pos_err_m + 0.05 * (axis_err_rad + approach_err_rad)


@dataclass(frozen=True)
class ReachLeg:
    """One leg of a reach for :meth:`ReceiverAgent.preview_reach`: the grip point to
    ``p_goal_m`` (``None``: the goal itself) at ``speed_mps`` (``None``: cruise speed),
    arrived when within ``tol_m`` [m] and aligned (axis and approach errors below
    ``axis_tol_rad`` / ``approach_tol_rad``)."""

    p_goal_m: np.ndarray | None
    speed_mps: float | None
    tol_m: float
    axis_tol_rad: float = ALIGN_AXIS_RAD
    approach_tol_rad: float = ALIGN_APPROACH_RAD


@dataclass(frozen=True)
class ReachPreview:
    """What a kinematic rollout of the reach predicts: ``ok`` (every leg arrived),
    ``legs_done``, the last leg's remaining error ``err_m`` [m] and the rollout's length
    ``t_s`` [s] of simulated motion."""

    ok: bool
    legs_done: int
    err_m: float
    t_s: float


@dataclass(frozen=True)
class HandStatus:
    """The hand: ``closing`` (a close was commanded), ``settled`` (its joints have stopped),
    ``speed_radps`` (largest joint speed)."""

    closing: bool
    settled: bool
    speed_radps: float


@runtime_checkable
class ReceiverIO(Protocol):
    """What the receiver's states use (scripted in the tests)."""

    def perception_on(self, on: bool) -> None: ...

    @property
    def latest(self) -> ObjectEstimate | None: ...

    @property
    def last_seen_s(self) -> float | None: ...

    @property
    def class_mass_kg(self) -> float: ...

    # what the receiver knows of class name (how to grasp it)
    def class_model(self, name: str) -> ClassModel: ...

    def reach(self, goal: ReachGoal, p_goal_m: np.ndarray | None = None,
              speed_mps: float | None = None) -> None: ...

    def reach_status(self) -> ReachStatus: ...

    def preview_reach(self, goal: ReachGoal, legs: list[ReachLeg]) -> ReachPreview: ...

    def grip_pose(self) -> np.ndarray: ...

    # at_measured: stop where the arm is instead of where its reference is
    def hold(self, at_measured: bool = False) -> None: ...

    def lift(self, dz_m: float, speed_mps: float) -> None: ...

    # let the hand be moved by what it touches, up to max_m
    def yield_to_contact(self, tau_s: float, max_m: float) -> None: ...

    def move_linear(self, dp_base_m: np.ndarray, speed_mps: float) -> None: ...

    def zero_load(self) -> None: ...

    # expect the load of this class from now on (None: the latest estimate's)
    def commit_class(self, name: str | None) -> None: ...

    def retract(self, duration_s: float) -> None: ...

    # a min-jerk joint motion to q_goal_rad (6,) [rad] in duration_s [s] (PolicyReach)
    def move_joints(self, q_goal_rad: np.ndarray, duration_s: float) -> None: ...

    # the measured arm JointState: q_rad, dq_radps, tau_Nm, each (6,) (PolicyReach)
    def joint_state(self) -> Any: ...

    def open_hand(self) -> None: ...

    def close_hand(self) -> None: ...

    # squeeze the closed hand at the holding force
    def squeeze_hand(self) -> None: ...

    def hand_status(self) -> HandStatus: ...

    def tactile(self) -> TactileReading: ...

    def load_N(self) -> float: ...

    # the force on the hand from outside [N] (3,), base frame
    def hand_force_N(self) -> np.ndarray: ...

    def set_compliant(self, on: bool) -> None: ...


@dataclass(frozen=True)
class ArmGains:
    """Joint impedance gains of the UR3 [Nm/rad], [Nm s/rad], stiff and compliant."""

    kp: tuple[float, ...] = (500.0, 500.0, 300.0, 80.0, 80.0, 40.0)
    # 0.6 x the damping that was stable without delay: a real arm's command acts a 1 kHz tick
    # late, which halves the explicit damping loop's margin (see joint_impedance.py); the
    # former (35, 35, 20, 3, 3, 1.5) ran into the UR3's reflex under the `lab` reality
    kd: tuple[float, ...] = (21.0, 21.0, 12.0, 1.8, 1.8, 0.9)
    compliant_scale: float = 0.25


# the reach reference's joint acceleration bound [rad/s^2]: 1.7 rad/s (the reach QP's
# velocity limit, 0.8 x the UR3's rated 2.16 rad/s of its wrist-less joints) is reached in
# about 0.1 s
REACH_ACCEL_RADPS2 = 15.0

# a joint whose reference moves slower than this [rad/s] counts as standing still
STILL_REF_RADPS = 1e-3


def _clamped_min_jerk(tau: float) -> float:
    """Min-jerk position ``s`` at ``tau``, held at 0 before and 1 after the motion."""
    return min_jerk(min(max(tau, 0.0), 1.0))[0]


class ReceiverAgent:
    """The receiver's controllers and perception behind :class:`ReceiverIO`.

    Args:
        robot: the robot interface, the only part of the cell the agent gets (``read``,
            ``command_torque``, ``t_s``, ``gripper``: the hand as an end effector,
            ``cameras["side"]``, ``tactile``).
        urdf_path: the robot's URDF (the same file the backend loaded).
        detector: a detector plugin instance (``setup``/``detect``).
        clock: returns simulation time [s]; default: the robot interface's ``t_s`` (pass
            nothing that refers to the cell: the agent must not reach it).
        dt_s: control period [s]; ik_every: QP every this many control ticks.
        q_home_rad: home (and retract) configuration (6,).
        reach_qp_kwargs: extra :class:`ReachQP` arguments.
        friction_model: the arm's identified joint friction, ``dq [rad/s] (6,) -> tau [Nm]
            (6,)``, or ``None``. The UR3 estimates its joint torques from motor currents, so
            the observer would read the friction of every motion as a load on the hand; with
            a model, the friction of the commanded joint velocity (the reference, not the
            noisy measured one: at rest nothing is subtracted) is taken off the measured
            torques before the observer.
        reach_accel_radps2: the most each joint's reference velocity changes per second
            while it reaches [rad/s^2] (``inf``: the QP's velocity is taken as it comes). The
            velocity QP's solution jumps where a leg ends and the next begins (or a
            constraint comes in): the reference then reversed from -1.0 to +1.7 rad/s within
            one solve, the joint impedance followed with a torque step, and the UR3's
            velocity reflex stopped the arm (lab, banana at 0 deg, seed 2102420755). The
            bound is a box in the reach QP (:meth:`ReachQP.step`), so the distance dampers
            still hold (bounding the QP's output after it instead let an arm link touch the
            bottle, ideal world, seed 673228719 at 0 deg); the preview's rollout bounds it
            the same way, so it still predicts the reach.
    """

    def __init__(
        self,
        robot: Any,
        urdf_path: str,
        detector: Any,
        clock: Callable[[], float] | None = None,
        *,
        dt_s: float = 0.001,
        ik_every: int = 4,
        q_home_rad: np.ndarray | tuple[float, ...] = (0.0,) * 6,
        gains: ArmGains | None = None,
        reach_qp_kwargs: dict | None = None,
        tracker: ObjectTracker | None = None,
        observer_K_per_s: float = 60.0,
        hand_force_limit_Nm: float | None = None,
        hand_hold_force_Nm: float | None = None,
        reach_tol_m: float = 0.004,
        reach_tol_rad: float = 0.05,
        friction_model: Callable[[np.ndarray], np.ndarray] | None = None,
        reach_accel_radps2: float = REACH_ACCEL_RADPS2,
    ) -> None:
        if not reach_accel_radps2 > 0:
            raise ConfigError(f"reach_accel_radps2 must be > 0, got {reach_accel_radps2!r}",
                              key="reach_accel_radps2")
        self.reach_accel_radps2 = float(reach_accel_radps2)
        self.robot = robot
        self.friction_model = friction_model
        self.clock = clock if clock is not None else _clock_of(robot)
        self.dt_s = float(dt_s)
        self.ik_every = int(ik_every)
        if self.ik_every < 1:
            raise ConfigError(f"ik_every must be >= 1, got {ik_every}", key="ik_every")
        self.q_home = np.array(q_home_rad, dtype=float)
        self.model = RobotModel(urdf_path, "grip_frame",
                                dict(zip(FINGER_JOINTS, HAND_PRESHAPE_RAD, strict=True)))
        kw = {"q_posture": self.q_home}
        kw.update(reach_qp_kwargs or {})
        self.qp = ReachQP(self.model, self.dt_s * self.ik_every, **kw)
        self._e_max0 = self.qp.e_max
        g = gains if gains is not None else ArmGains()
        self.gains = g
        tau_max = np.minimum(self.model.tau_max_Nm, 150.0)
        self._imp_stiff = JointImpedance(g.kp, g.kd, tau_max, 1e5, self.dt_s)
        s = g.compliant_scale
        self._imp_soft = JointImpedance(
            tuple(k * s for k in g.kp), tuple(k * np.sqrt(s) for k in g.kd), tau_max, 1e5,
            self.dt_s,
        )
        self._imp = self._imp_stiff
        # no dead zone; the wrench through the damped pseudo-inverse of J^T at the grip frame:
        # the object's weight acts off the grip point, and a force-only fit would fold its
        # moment into the force
        self.observer = MomentumObserver(observer_K_per_s, self.dt_s, 0.0, 0.0,
                                         pinv_damping=0.01)
        self.detector = detector
        self.detector.setup()
        self.tracker = tracker if tracker is not None else ObjectTracker()
        self.camera = robot.cameras["side"]
        self.reach_tol_m, self.reach_tol_rad = float(reach_tol_m), float(reach_tol_rad)
        self._hand_force = hand_force_limit_Nm
        self._hold_force = hand_hold_force_Nm
        # run-time state
        js = robot.read()
        self.q_ref = js.q_rad.copy()
        self._q_meas = js.q_rad.copy()  # the last tick's measured joints
        self._dq_ref = np.zeros(6)
        self._mode = "hold"
        self._goal: ReachGoal | None = None
        self._p_goal: np.ndarray | None = None
        self._last_out: ReachOutput | None = None
        self._qp_failed = False
        self._tick = 0
        self._lift: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self._yield: tuple[float, float, np.ndarray] | None = None
        self._joint: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self._perceive = False
        self._latest: ObjectEstimate | None = None
        self._class: str | None = None
        self._last_seen: float | None = None
        self._last_frame_t: float | None = None
        self._closing = False
        self._hand_still_since: float | None = None
        self._hand_speed = 0.0
        self._wrench = np.zeros(6)
        self._load_f = 0.0
        self._force_f = np.zeros(3)
        self._load_bias = 0.0
        self.n_frames = 0
        self.n_detections = 0

    # ------------------------------------------------------------------ perception
    def perception_on(self, on: bool) -> None:
        """Switch the camera pipeline on or off (rendering costs)."""
        self._perceive = bool(on)

    @property
    def latest(self) -> ObjectEstimate | None:
        """The most recent estimate (``None`` before the first)."""
        return self._latest

    @property
    def last_seen_s(self) -> float | None:
        """Time [s] of the frame that gave the most recent estimate."""
        return self._last_seen

    @property
    def class_mass_kg(self) -> float:
        """Expected mass [kg] of the class the reach was planned for (:meth:`commit_class`),
        else of the latest estimate's class (0 before a detection)."""
        name = self._class if self._class is not None else (
            None if self._latest is None else self._latest.class_name)
        return 0.0 if name is None else self.tracker.classes[name].mass_kg

    def class_model(self, name: str) -> ClassModel:
        """What the receiver knows of class ``name``: radius, mass, grasp point, the reach's
        shift and seek (:class:`~fsm_handover.perception.object_tracker.ClassModel`)."""
        return self.tracker.classes[name]

    def commit_class(self, name: str | None) -> None:
        """Expect the load of class ``name`` from now on, whatever later frames say (a frame
        with the arm in front of the object may be misread); ``None``: follow the latest."""
        self._class = name

    def perceive(self) -> None:
        """Process a new camera frame if perception is on and one is due."""
        if not self._perceive:
            return
        t = self.clock()
        rate = self.camera.config.rate_hz
        if self._last_frame_t is not None and t - self._last_frame_t < 1.0 / rate - 1e-9:
            return
        frame = self.camera.capture()
        self._last_frame_t = t
        self.n_frames += 1
        dets = self.detector.detect(frame.rgb)
        est = self.tracker.update(frame, dets)
        if est is not None:
            self._latest = est
            self._last_seen = frame.t_s
            self.n_detections += 1

    # ------------------------------------------------------------------ arm
    def reach(self, goal: ReachGoal, p_goal_m: np.ndarray | None = None,
              speed_mps: float | None = None) -> None:
        """Reach the grip point to ``goal`` (or to ``p_goal_m`` with ``goal``'s axes), at most
        at about ``speed_mps`` [m/s] (default: the QP's cruise speed)."""
        self.qp.e_max = self._e_max0 if speed_mps is None else float(speed_mps) / self.qp.kp
        self._goal = goal
        self._p_goal = None if p_goal_m is None else np.array(p_goal_m, dtype=float)
        self._mode = "reach"
        self._qp_failed = False
        self._last_out = None

    def reach_status(self) -> ReachStatus:
        """Progress of the current motion."""
        out = self._last_out
        if self._mode == "reach":
            if out is None:
                return ReachStatus("reach", float("inf"), float("inf"), float("inf"), False,
                                   self._qp_failed, float("inf"))
            done = out.pos_err_m < self.reach_tol_m and out.axis_err_rad < self.reach_tol_rad
            return ReachStatus("reach", out.pos_err_m, out.axis_err_rad, out.clearance_m, done,
                               self._qp_failed, out.approach_err_rad)
        if self._mode == "lift" and self._lift is not None:
            done = self.clock() >= self._lift[3]
            return ReachStatus("lift", 0.0, 0.0, float("inf"), done, False)
        if self._mode == "joint" and self._joint is not None:
            speed = float(np.abs(self.robot.read().dq_radps).max())
            done = self.clock() >= self._joint[3] and speed < 0.05
            return ReachStatus("joint", 0.0, 0.0, float("inf"), done, False)
        return ReachStatus(self._mode, 0.0, 0.0, float("inf"), True, False)

    def preview_reach(self, goal: ReachGoal, legs: list[ReachLeg], *, max_leg_s: float = 3.0,
                      stall_s: float = 0.6) -> ReachPreview:
        """Roll the reach QP out on the robot's own model, from the present reference, through
        ``legs`` (nothing moves): the reference follows exactly these steps when the reach is
        commanded, so a leg that stalls here (a joint limit, the posture window, a
        constraint) stalls on the robot too. A leg fails when it makes less than 3 mm of
        progress in ``stall_s`` [s] or takes longer than ``max_leg_s`` [s]."""
        qp, dt = self.qp, self.qp.dt_s
        e_max0 = qp.e_max
        q = self.q_ref.copy()
        dq = self._dq_ref.copy()  # what the commanded reach's first solve is bounded from
        t, err = 0.0, float("inf")
        try:
            for i, leg in enumerate(legs):
                qp.e_max = self._e_max0 if leg.speed_mps is None else leg.speed_mps / qp.kp
                best, best_t, t0 = float("inf"), t, t
                while True:
                    try:
                        out = qp.step(q, goal, leg.p_goal_m, dq_prev=dq,
                                      max_dv_radps=self.reach_accel_radps2 * dt)
                    except SolverError:
                        return ReachPreview(False, i, err, t)
                    err = out.pos_err_m
                    if (err < leg.tol_m and out.axis_err_rad < leg.axis_tol_rad
                            and out.approach_err_rad < leg.approach_tol_rad):
                        break
                    progress = reach_progress_m(err, out.axis_err_rad, out.approach_err_rad)
                    if progress < best - PROGRESS_STEP_M:
                        best, best_t = progress, t
                    elif t - best_t > stall_s or t - t0 > max_leg_s:
                        return ReachPreview(False, i, err, t)
                    dq = out.dq_radps
                    q = q + dq * dt
                    t += dt
        finally:
            qp.e_max = e_max0
        return ReachPreview(True, len(legs), err, t)

    def grip_pose(self) -> np.ndarray:
        """``T_base_grip`` from the measured joints (model forward kinematics)."""
        return self.qp.grip_pose(self.robot.read().q_rad)

    def hold(self, at_measured: bool = False) -> None:
        """Stop where the reference is, or (``at_measured``) where the arm is: a guarded
        move's stop on contact, where the reference runs a few millimetres ahead of the arm
        (the impedance's tracking lag) and holding it would keep pressing into what was
        touched."""
        if at_measured:
            self.q_ref = self._q_meas.copy()
            self._dq_ref = np.zeros(6)
        self._mode = "hold"

    def yield_to_contact(self, tau_s: float, max_m: float) -> None:
        """Let what the hand touches move it: the reference follows the measured joints with
        the time constant ``tau_s`` [s], and the arm's stated friction at the measured joint
        velocity is fed forward (with a friction model), until the reference's grip point has
        moved ``max_m`` [m] (then it holds there: a load the arm does not resist, or a gravity
        model error, would otherwise carry it off).

        Why: fingers that close on an object off the hand's centre pull the hand to it. A
        held reference, or an arm whose joint friction resists the motion, makes that a pull
        of the object towards the robot, and under the `lab` reality it reached the person's
        12 N release threshold before the grip held: the person let go of a bottle that the
        hand did not yet hold (8 drops in 8 such trials; with the reference following but no
        friction fed forward, 6 of 8).
        """
        if not (tau_s > 0 and max_m >= 0):
            raise ConfigError(f"yield_to_contact: tau_s must be > 0 and max_m >= 0, got "
                              f"{tau_s!r}, {max_m!r}", key="grasp_yield_s")
        self._yield = (min(1.0, self.dt_s / float(tau_s)), float(max_m),
                       self.qp.grip_pose(self.q_ref)[:3, 3].copy())
        self._dq_ref = np.zeros(6)
        self._mode = "yield"

    def lift(self, dz_m: float, speed_mps: float) -> None:
        """Move the grip point straight up by ``dz_m`` [m] at ``speed_mps`` [m/s] (min-jerk)."""
        self.move_linear(np.array([0.0, 0.0, float(dz_m)]), speed_mps)

    def move_linear(self, dp_base_m: np.ndarray, speed_mps: float) -> None:
        """Move the grip point by ``dp_base_m`` [m] (3,) on a straight line at about
        ``speed_mps`` [m/s] peak (min-jerk), keeping the hand's orientation."""
        T0 = self.qp.grip_pose(self.q_ref)
        T1 = T0.copy()
        dp = np.asarray(dp_base_m, dtype=float)
        T1[:3, 3] += dp
        t0 = self.clock()
        dur = max(1.875 * float(np.linalg.norm(dp)) / max(speed_mps, 1e-6), 0.2)
        self._lift = (T0, T1, t0, t0 + dur)
        self._mode = "lift"

    def retract(self, duration_s: float) -> None:
        """Min-jerk joint motion from the reference to the home configuration."""
        t0 = self.clock()
        self._joint = (self.q_ref.copy(), self.q_home.copy(), t0, t0 + float(duration_s))
        self._mode = "joint"

    def move_joints(self, q_goal_rad: np.ndarray, duration_s: float) -> None:
        """Min-jerk joint motion of the reference to ``q_goal_rad`` (6,) in ``duration_s``."""
        t0 = self.clock()
        q = np.clip(np.asarray(q_goal_rad, dtype=float), self.model.q_min_rad,
                    self.model.q_max_rad)
        self._joint = (self.q_ref.copy(), q, t0, t0 + max(float(duration_s), self.dt_s))
        self._mode = "joint"

    def joint_state(self):
        """The measured joint state (q [rad], dq [rad/s], tau [Nm])."""
        return self.robot.read()

    def set_compliant(self, on: bool) -> None:
        """Soft (``compliant_scale`` of the gains) or stiff joint impedance.

        The switch is bumpless: the reference moves towards (or away from) the measured
        joints so that the spring's torque ``K_p (q_ref - q)`` is the same under the new
        gains. A hand that sags under a load it holds compliantly would otherwise be yanked
        back by four times that torque when it stiffens (a lurch that the `lab` arm's joint
        friction turns into a false 15 N on the hand: a `tug` at the start of the retract),
        and would drop by the difference when it softens."""
        imp = self._imp_soft if on else self._imp_stiff
        if imp is not self._imp:
            s = self.gains.compliant_scale  # soft K_p = s x stiff K_p
            ratio = 1.0 / s if on else s  # old K_p over new K_p
            self.q_ref = self._q_meas + ratio * (self.q_ref - self._q_meas)
            imp.reset(self._imp.last_tau_Nm)
            self._imp = imp

    # ------------------------------------------------------------------ hand
    def open_hand(self) -> None:
        """Open the hand into the reach pre-shape (its ``open()``, at its own force limit)."""
        self.robot.gripper.open()
        self._closing = False
        self._hand_still_since = None

    def close_hand(self) -> None:
        """Close the hand in a power grasp (each joint stops at its force limit: the agent's
        ``hand_force_limit_Nm``, or the hand's own when that is None)."""
        self.robot.gripper.close(self._hand_force)
        self._closing = True
        self._hand_still_since = None

    def squeeze_hand(self) -> None:
        """Squeeze the closed hand at the holding force (the agent's ``hand_hold_force_Nm``;
        None: the closing force stays): the fingers close gently, so that they pull little on
        an object a person still holds, and then grip it firmly enough to carry it."""
        if self._hold_force is not None:
            self.robot.gripper.close(self._hold_force)
            self._closing = True

    def hand_status(self) -> HandStatus:
        """Closing flag, settled (joints still for 0.1 s) and the largest joint speed."""
        t = self.clock()
        settled = self._hand_still_since is not None and t - self._hand_still_since >= 0.1
        return HandStatus(self._closing, settled, self._hand_speed)

    # ------------------------------------------------------------------ senses
    def tactile(self) -> TactileReading:
        """The robot's own contact sense."""
        return self.robot.tactile()

    def load_N(self) -> float:
        """Vertical load the hand carries [N] (observer, filtered; > 0 = pulled down)."""
        return self._load_f - self._load_bias

    def hand_force_N(self) -> np.ndarray:
        """The force on the hand from outside [N] (3,), base frame (observer, filtered like
        the load; not zeroed)."""
        return self._force_f.copy()

    def zero_load(self) -> None:
        """Take the present load as zero (before taking an object)."""
        self._load_bias = self._load_f

    # ------------------------------------------------------------------ the 1 kHz tick
    def control_tick(self) -> None:
        """Read the joints, advance the reference, command the torques, update estimates.

        The joint state is checked here, once, where it enters the receiver's stack (the
        controller parts do not check again)."""
        js = self.robot.read()
        q = np.asarray(js.q_rad, dtype=float)
        dq = np.asarray(js.dq_radps, dtype=float)
        if q.shape != self.q_home.shape or dq.shape != self.q_home.shape:
            raise ConfigError(f"expected a JointState of {self.q_home.size} arm joints, got q "
                              f"{q.shape}, dq {dq.shape}", key="joint_state")
        t = self.clock()
        self._tick += 1
        self._q_meas = q
        mode = self._mode
        if mode == "reach" and self._goal is not None:
            if self._tick % self.ik_every == 0 or self._last_out is None:
                try:
                    out = self.qp.step(self.q_ref, self._goal, self._p_goal,
                                       dq_prev=self._dq_ref,
                                       max_dv_radps=self.reach_accel_radps2 * self.qp.dt_s)
                except SolverError:
                    self._qp_failed = True
                    self._dq_ref = np.zeros(6)
                else:
                    self._last_out = out
                    self._dq_ref = out.dq_radps
            self.q_ref = self.q_ref + self._dq_ref * self.dt_s
        elif mode == "lift" and self._lift is not None:
            T0, T1, t0, t1 = self._lift
            s = _clamped_min_jerk((t - t0) / max(t1 - t0, 1e-9))
            p_goal = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
            if self._tick % self.ik_every == 0:
                goal = ReachGoal(p_goal, T0[:3, 1], T0[:3, 0], np.zeros((0, 3)))
                try:
                    out = self.qp.step(self.q_ref, goal)
                    self._dq_ref = out.dq_radps
                except SolverError:
                    self._dq_ref = np.zeros(6)
            self.q_ref = self.q_ref + self._dq_ref * self.dt_s
        elif mode == "yield" and self._yield is not None:
            a, max_m, p0 = self._yield
            step = a * (q - self.q_ref)
            self._dq_ref = step / self.dt_s
            self.q_ref = self.q_ref + step
            if (self._tick % self.ik_every == 0
                    and np.linalg.norm(self.qp.grip_pose(self.q_ref)[:3, 3] - p0) > max_m):
                self._dq_ref = np.zeros(6)
                self._mode = "hold"
        elif mode == "joint" and self._joint is not None:
            qa, qb, t0, t1 = self._joint
            s = _clamped_min_jerk((t - t0) / max(t1 - t0, 1e-9))
            q_new = qa + s * (qb - qa)
            self._dq_ref = (q_new - self.q_ref) / self.dt_s
            self.q_ref = q_new
        else:
            self._dq_ref = np.zeros(6)
        terms = self.model.terms(q, dq)
        cmd = self._imp.step(q, dq, self.q_ref, terms, self._dq_ref)
        tau_cmd = cmd.tau_Nm
        if self._mode == "yield" and self.friction_model is not None:
            tau_cmd = tau_cmd + self.friction_model(dq)  # the arm moves freely
        self.robot.command_torque(tau_cmd)
        tau = js.tau_Nm
        if self.friction_model is not None:
            # the commanded velocity while the reference moves (the encoders' is noisy
            # around the Coulomb model's sign change); the measured one where it stands
            # still, so that an arm still settling onto it is not read as a load
            v = np.where(np.abs(self._dq_ref) > STILL_REF_RADPS, self._dq_ref, dq)
            tau = tau - self.friction_model(v)
        obs = self.observer.update(q, dq, tau, terms)
        self._wrench = w = obs.wrench_base_raw
        f = w[:3]
        a = min(1.0, self.dt_s / 0.03)
        self._load_f += a * (-float(f[2]) - self._load_f)
        self._force_f += a * (f - self._force_f)
        # hand settling
        if self._tick % 10 == 0:
            hand = self.robot.gripper.state()
            self._hand_speed = hand.speed_radps
            if not hand.moving:
                if self._hand_still_since is None:
                    self._hand_still_since = t
            else:
                self._hand_still_since = None


def _clock_of(robot: Any) -> Callable[[], float]:
    """The simulation time of ``robot``'s interface as a clock callable."""
    return lambda: robot.t_s
