"""One robot's control stack, composed per 1 kHz tick.

Data flow of :meth:`AgentController.tick`::

    JointState(q, dq, tau)  -> RobotModel.terms(q, dq)
                            -> MomentumObserver.update  -> wrench_ee (dead-zoned)
    MotionGoal (set_goal)   -> MinJerkSE3 from the current reference to the goal, then hold
                            -> T_plan, planned twist
    mode "rigid"            -> ClikQP.step(q_ref, T_plan)
    mode "compliant"/"giver"-> AdmittanceQP.step(q_ref, T_plan, wrench_ee, S)
                            -> dq_ref; q_ref += dq_ref dt   (kinematic reference, joint limits)
                            -> JointImpedance(q, dq, q_ref, dq_ref) -> tau_Nm

The IK runs on the integrated kinematic reference ``q_ref`` (not on the measured ``q``)
so that the impedance has a real position error to act on. Time is counted in ticks of
``dt_s`` (simulation time), never read from a clock. A QP failure holds ``q_ref`` (zero
velocity) for that tick and is flagged in :attr:`status` (``qp_failed``); the caller's
state machine decides what to do.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from fsm_handover.errors import ConfigError, SolverError
from fsm_handover.plugins import register
from fsm_handover.sim_backends.base import JointState

from ._records import fast_constructor
from ._validate import as_selection, as_transform, one_of, positive
from .admittance_qp import AdmittanceQP
from .assets_path import panda_urdf_path
from .clik_qp import ClikQP
from .joint_impedance import JointImpedance
from .momentum_observer import MomentumObserver, ObserverOutput
from .robot_model import RobotModel
from .trajectory import MinJerkSE3

MODES = ("rigid", "compliant", "giver")
_ZERO6 = (0.0,) * 6


def _frozen(values: tuple[float, ...]) -> np.ndarray:
    a = np.array(values, dtype=float)
    a.flags.writeable = False
    return a


# the selections a status can carry in modes "rigid" and "giver" (read-only, shared)
_S_RIGID = _frozen(_ZERO6)
_S_GIVER = {s: _frozen((s, 0.0, 0.0, 0.0, 0.0, 0.0)) for s in (0.0, 0.5, 1.0)}


@dataclass(frozen=True, eq=False)
class MotionGoal:
    """What a state asks of the arm.

    Attributes:
        T_base_goal: goal pose of the ee in the base frame (4, 4) [m].
        S: selection diagonal (6,) in the ee frame for ``mode="compliant"`` (1 compliant,
            0 rigid); must be all zero for ``"rigid"``; ignored for ``"giver"``.
        mode: ``"rigid"`` (pure CLIK), ``"compliant"`` (admittance with ``S``) or
            ``"giver"`` (admittance with the giver's ``S`` of eq. 9 from the measured f_x).
        v_max_mps: trajectory peak linear speed [m/s].
        a_max_mps2: trajectory peak linear acceleration [m/s^2].
        w_max_radps: trajectory peak angular speed [rad/s].
        alpha_max_radps2: trajectory peak angular acceleration [rad/s^2].
        min_duration_s: lower bound on the trajectory duration [s].
        clik_gain_1ps: CLIK pose gain for this goal [1/s], ``None`` for the controller's.
        label: free text carried into the trace.
    """

    T_base_goal: np.ndarray
    S: np.ndarray | tuple[float, ...] = _ZERO6
    mode: str = "rigid"
    v_max_mps: float = 0.2
    a_max_mps2: float = 0.5
    w_max_radps: float = 0.6
    alpha_max_radps2: float = 1.5
    min_duration_s: float = 0.0
    clik_gain_1ps: float | None = None
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_base_goal", as_transform(self.T_base_goal, "T_base_goal"))
        S = as_selection(self.S, "S")
        one_of(self.mode, MODES, "mode")
        if self.mode == "rigid" and np.any(S != 0.0):
            raise ConfigError(f"mode 'rigid' needs S = 0, got {S.tolist()}", key="S")
        S.flags.writeable = False
        self.T_base_goal.flags.writeable = False
        object.__setattr__(self, "S", S)
        for name in ("v_max_mps", "a_max_mps2", "w_max_radps", "alpha_max_radps2"):
            object.__setattr__(self, name, positive(getattr(self, name), name))
        object.__setattr__(
            self, "min_duration_s", positive(self.min_duration_s, "min_duration_s", allow_zero=True)
        )
        if self.clik_gain_1ps is not None:
            object.__setattr__(
                self,
                "clik_gain_1ps",
                positive(self.clik_gain_1ps, "clik_gain_1ps", allow_zero=True),
            )

    def same_motion(self, other: MotionGoal) -> bool:
        """True if ``other`` asks for the same motion (target, limits and mode)."""
        return (
            self.mode == other.mode
            and np.allclose(self.T_base_goal, other.T_base_goal, rtol=0.0, atol=1e-9)
            and (self.v_max_mps, self.a_max_mps2, self.w_max_radps, self.alpha_max_radps2)
            == (other.v_max_mps, other.a_max_mps2, other.w_max_radps, other.alpha_max_radps2)
            and self.min_duration_s == other.min_duration_s
        )


@dataclass(frozen=True, slots=True)
class ControllerStatus:
    """What the controller did at one tick.

    ``t_s`` [s]; ``q_ref_rad`` [rad] (n,); ``dq_ref_radps`` [rad/s] (n,); ``T_plan`` and
    ``T_ref`` (4, 4): planned and admittance reference poses; ``T_base_ee`` (4, 4): the
    measured ee pose; ``err_twist`` (6,) [m, rad]: IK pose error (ee frame); ``S`` (6,);
    ``observer``: the :class:`ObserverOutput`; ``tau_Nm`` (n,) [Nm]; ``saturated``;
    ``qp_failed``; ``trajectory_done``.
    """

    t_s: float
    q_ref_rad: np.ndarray
    dq_ref_radps: np.ndarray
    T_plan: np.ndarray
    T_ref: np.ndarray
    T_base_ee: np.ndarray
    err_twist: np.ndarray
    S: np.ndarray
    observer: ObserverOutput
    tau_Nm: np.ndarray
    saturated: bool
    qp_failed: bool
    trajectory_done: bool


_make_status = fast_constructor(ControllerStatus)


@register("controller", "agent")
class AgentController:
    """Observer + trajectory + (admittance) IK QP + joint impedance for one arm.

    Args:
        model: the arm model.
        observer: the contact-wrench observer.
        ik: the differential-IK QP (used in mode ``"rigid"``).
        impedance: the joint impedance.
        admittance_qp: the admittance QP for compliant modes (default: built on ``ik``).
        tau_source: ``"measured"`` feeds the observer ``JointState.tau_Nm`` (the torque
            the backend applied); ``"commanded"`` feeds it this controller's last command.
        posture: ``"initial"`` sets the IK posture to the configuration measured at the
            first tick (no null-space motion at start-up); ``"keep"`` leaves ``ik``'s.
    """

    def __init__(
        self,
        model: RobotModel,
        observer: MomentumObserver,
        ik: ClikQP,
        impedance: JointImpedance,
        admittance_qp: AdmittanceQP | None = None,
        *,
        tau_source: str = "measured",
        posture: str = "initial",
    ) -> None:
        for name, obj, cls in (
            ("model", model, RobotModel),
            ("observer", observer, MomentumObserver),
            ("ik", ik, ClikQP),
            ("impedance", impedance, JointImpedance),
        ):
            if not isinstance(obj, cls):
                raise ConfigError(
                    f"{name} must be a {cls.__name__}, got {type(obj).__name__}", key=name
                )
        if ik.model is not model:
            raise ConfigError("ik must be built on the same RobotModel", key="ik")
        aqp = AdmittanceQP(ik) if admittance_qp is None else admittance_qp
        if not isinstance(aqp, AdmittanceQP) or aqp.clik is not ik:
            # one IK part in every mode (its gain is set per goal; an override is used)
            raise ConfigError(
                "admittance_qp must be an AdmittanceQP built on this controller's ik",
                key="admittance_qp",
            )
        if impedance.n != model.nv:
            raise ConfigError(
                f"impedance has {impedance.n} joints, the model {model.nv}", key="impedance"
            )
        dts = {"ik": ik.dt_s, "observer": observer.dt_s, "admittance": aqp.admittance.dt_s}
        if max(dts.values()) - min(dts.values()) > 1e-12:
            raise ConfigError(f"all parts must share one dt_s, got {dts}", key="dt_s")
        self._model = model
        self._observer = observer
        self._ik = ik
        self._aqp = aqp
        self._imp = impedance
        self._dt = ik.dt_s
        self._tau_source = one_of(tau_source, ("measured", "commanded"), "tau_source")
        self._posture = one_of(posture, ("initial", "keep"), "posture")
        self._default_gain = ik.gain
        self._n = model.nv
        self._shape = (model.nv,)
        self._zeros = np.zeros(self._n)
        self.reset()

    @classmethod
    def for_panda(
        cls,
        urdf_path: str | os.PathLike[str] | None = None,
        *,
        dt_s: float = 0.001,
        solver: str = "daqp",
        K_o: float = 100.0,
        bias_ticks: int = 0,
        clik_gain: float = 10.0,
        tau_source: str = "measured",
    ) -> AgentController:
        """A controller with the Panda defaults (example-robot-data URDF unless given)."""
        model = RobotModel(panda_urdf_path() if urdf_path is None else urdf_path)
        ik = ClikQP(model, dt_s=dt_s, gain=clik_gain, solver=solver)
        return cls(
            model,
            MomentumObserver(K_o=K_o, dt_s=dt_s, bias_ticks=bias_ticks),
            ik,
            JointImpedance(tau_max=model.tau_max_Nm, dt_s=dt_s),
            tau_source=tau_source,
        )

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Forget the goal and the references; the next tick re-initialises from the robot."""
        self._k = 0
        self._q_ref: np.ndarray | None = None
        self._goal: MotionGoal | None = None
        self._pending: MotionGoal | None = None
        self._traj: MinJerkSE3 | None = None
        self._T_hold: np.ndarray | None = None
        self._T_ref_last: np.ndarray | None = None
        self._status: ControllerStatus | None = None
        self._s_goal: MotionGoal | None = None  # the goal whose S is in _s_vals
        self._s_vals: list[float] = list(_ZERO6)
        self._last_tau = self._zeros.copy()
        self._observer.reset()
        self._aqp.reset()
        self._imp.reset()
        self._ik.gain = self._default_gain

    @property
    def model(self) -> RobotModel:
        """The arm model."""
        return self._model

    @property
    def observer(self) -> MomentumObserver:
        """The wrench observer."""
        return self._observer

    @property
    def dt_s(self) -> float:
        """Control period [s]."""
        return self._dt

    @property
    def t_s(self) -> float:
        """Time of the last tick [s] (ticks * dt_s; -dt_s before the first)."""
        return (self._k - 1) * self._dt

    @property
    def goal(self) -> MotionGoal | None:
        """The active goal."""
        return self._goal if self._pending is None else self._pending

    @property
    def status(self) -> ControllerStatus | None:
        """What the last tick did (``None`` before the first)."""
        return self._status

    @property
    def wrench_ee(self) -> np.ndarray:
        """Last dead-zoned wrench estimate on the ee, ee axes [N, Nm] (6,)."""
        return np.zeros(6) if self._status is None else self._status.observer.wrench_ee.copy()

    @property
    def wrench_base(self) -> np.ndarray:
        """Last dead-zoned wrench estimate on the ee, base axes [N, Nm] (6,)."""
        return np.zeros(6) if self._status is None else self._status.observer.wrench_base.copy()

    @property
    def trajectory_done(self) -> bool:
        """True when no motion is in progress (holding the goal or the initial pose)."""
        return self._traj is None or self._traj.done(self.t_s)

    def pose_error(self) -> tuple[float, float]:
        """``(position error [m], rotation error [rad])`` of the measured ee pose to the goal."""
        if self._status is None:
            return float("inf"), float("inf")
        T_goal = self._T_hold if self.goal is None else self.goal.T_base_goal
        T = self._status.T_base_ee
        dp = float(np.linalg.norm(T[:3, 3] - T_goal[:3, 3]))
        c = 0.5 * (np.trace(T[:3, :3].T @ T_goal[:3, :3]) - 1.0)
        return dp, float(np.arccos(np.clip(c, -1.0, 1.0)))

    # ------------------------------------------------------------------ goals
    def set_goal(self, goal: MotionGoal) -> None:
        """Start a min-jerk motion from the current reference pose to ``goal`` (then hold it).

        Re-sending the same motion (same target, limits and mode, see
        :meth:`MotionGoal.same_motion`) only updates ``S``, the gain and the label, so a
        state may call this every tick. A new motion resets the admittance displacement
        and starts from the last reference pose, so there is no jump.
        """
        if not isinstance(goal, MotionGoal):
            raise ConfigError(f"expected a MotionGoal, got {type(goal).__name__}", key="goal")
        self._ik.gain = self._default_gain if goal.clik_gain_1ps is None else goal.clik_gain_1ps
        current = self.goal
        if current is not None and goal.same_motion(current):
            if self._pending is not None:
                self._pending = goal
            else:
                self._goal = goal
            return
        if self._T_ref_last is None:
            self._pending = goal
            return
        self._start(goal)

    def _start(self, goal: MotionGoal) -> None:
        self._goal = goal
        self._pending = None
        self._aqp.reset()
        self._traj = MinJerkSE3(
            self._T_ref_last,
            goal.T_base_goal,
            goal.v_max_mps,
            goal.a_max_mps2,
            goal.w_max_radps,
            goal.alpha_max_radps2,
            min_duration_s=goal.min_duration_s,
            t0_s=self._k * self._dt,
        )

    # ------------------------------------------------------------------ tick
    def tick(self, joint_state: JointState) -> np.ndarray:
        """One control step: the joint torques to apply for the next period [Nm] (n,).

        The joint state is checked here, once, where it enters the stack (the parts take
        float arrays of the right shape and do not check again).
        """
        q = np.asarray(joint_state.q_rad, dtype=float)
        dq = np.asarray(joint_state.dq_radps, dtype=float)
        if self._tau_source == "measured":
            tau_applied = np.asarray(joint_state.tau_Nm, dtype=float)
        else:
            tau_applied = self._last_tau
        if q.shape != self._shape or dq.shape != self._shape or tau_applied.shape != self._shape:
            raise ConfigError(
                f"expected a JointState of {self._n} joints, got q {q.shape}, dq {dq.shape}, "
                f"tau {tau_applied.shape}",
                key="joint_state",
            )
        terms = self._model.terms(q, dq)
        if self._q_ref is None:
            self._q_ref = q.copy()
            if self._posture == "initial":
                self._ik.q_posture = q
            self._T_hold = terms.T_base_ee.copy()
            self._T_ref_last = self._T_hold
            if self._pending is not None:
                self._start(self._pending)
        obs = self._observer.update(q, dq, tau_applied, terms)
        t = self._k * self._dt
        traj = self._traj
        if traj is not None:
            done = traj.done(t)
            T_plan, twist_ff = traj.sample(t)
            if done:
                twist_ff = None
        else:
            T_plan, twist_ff, done = self._T_hold, None, True
        goal = self._goal
        mode = "rigid" if goal is None else goal.mode
        q_ref = self._q_ref
        failed = False
        try:
            if mode == "rigid":
                S = _S_RIGID
                ik = self._ik.step(q_ref, T_plan, twist_ff)
                T_ref = T_plan
            else:
                if mode == "compliant":
                    S = goal.S
                    if goal is not self._s_goal:  # its values as floats, once per goal
                        self._s_goal, self._s_vals = goal, S.tolist()
                    s_vals = self._s_vals
                else:  # eq. (9): S_11 = (1 - sgn f_x) / 2, as giver_selection gives it
                    f_x = float(obs.wrench_ee[0])
                    s_x = 0.5 * (1.0 - (f_x > 0.0) + (f_x < 0.0))
                    S = _S_GIVER[s_x]
                    s_vals = [s_x, 0.0, 0.0, 0.0, 0.0, 0.0]
                ik = self._aqp.step(q_ref, T_plan, obs.wrench_ee, s_vals, twist_ff)
                T_ref = ik.T_ref
            dq_ref, err = ik.dq_radps, ik.err_twist
            self._q_ref = q_ref = ik.q_ref_rad
        except SolverError:
            failed = True
            dq_ref, err, T_ref = self._zeros, np.full(6, np.nan), self._T_ref_last
        self._T_ref_last = T_ref
        cmd = self._imp.step(q, dq, q_ref, terms, dq_ref)
        tau = cmd.tau_Nm
        self._last_tau = tau
        self._status = _make_status(
            t, q_ref, dq_ref, T_plan, T_ref, terms.T_base_ee, err, S, obs,
            tau, cmd.saturated, failed, done,
        )  # fmt: skip
        self._k += 1
        return tau
