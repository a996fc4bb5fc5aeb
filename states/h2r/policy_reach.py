"""PolicyReach: the reach driven by a trained policy instead of the QP (the original work's PPO).

A policy maps the reach environment's observation (:func:`policy_observation`, the state of
:class:`fsm_handover.scenarios.h2r.env.HandoverReachEnv`, built here from the receiver's own
senses and its object estimate, never from the simulator's truth) to desired joint positions
[rad] (6,), sent every ``period_s`` (the environment's 125 Hz) as a short joint motion.

It plugs into the receiver machine in place of :class:`~.reach.Reach`
(``build_receiver_machine(reach_state=...)``) and returns a subset of Reach's outcomes:

- ``reached``: the grip pad touches (``reach_touch`` on the blackboard);
- ``wrong_contact``: an arm link or a hand part other than the palm touches something
  (``wrong_links`` on the blackboard);
- ``unreachable``: there is no estimate to reach, its grasp point lies outside the arm's
  workspace (``min_reach_m`` .. ``max_reach_m`` from the shoulder, the test of Reach), or
  the policy stalls: the grip point has not come ``progress_m`` closer to the grasp point for
  ``stall_s`` of simulation time (``reach_fault`` on the blackboard says which);
- ``timeout``: the state's timeout.

:func:`load_policy` reads a numpy ``.npz`` (the shipped PPO actor, default install; see
:mod:`fsm_handover.scenarios.h2r.numpy_policy`) or a stable-baselines3 PPO ``.zip`` (the ``rl``
extra, imported only when such a policy is loaded).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from fsm_handover.agent import AgentContext
from fsm_handover.errors import ConfigError
from fsm_handover.states.h2r._base import H2RState
from fsm_handover.states.h2r.agent import PROGRESS_STEP_M
from fsm_handover.states.h2r.geometry import reach_distance_m

if TYPE_CHECKING:
    from fsm_handover.perception.object_tracker import ObjectEstimate
    from fsm_handover.states.h2r.agent import ReceiverIO

N_ARM_JOINTS = 6
OBSERVATION_SIZE = 22

Policy = Callable[[np.ndarray], np.ndarray]
"""A reach policy: observation (22,) float32 -> desired joint positions [rad] (6,)."""


SHIPPED_POLICY = "ppo_reach.npz"
POLICY_KEY = "controllers.policy_path"


def load_policy(path: str | None = None, obs_size: int = OBSERVATION_SIZE) -> Policy:
    """A trained policy as ``obs -> desired joint positions``.

    ``path``: a numpy ``.npz`` (:class:`~fsm_handover.scenarios.h2r.numpy_policy.NumpyPolicy`,
    default install) or a stable-baselines3 PPO ``.zip`` (the ``rl``/``learn`` extra; a
    ``vecnormalize.pkl`` beside it normalises the observation, and a policy acting in
    ``[-1, 1]^6`` is mapped as :class:`~fsm_handover.scenarios.h2r.env.NormalizedReachAction`
    does); empty or ``None``: the shipped :data:`SHIPPED_POLICY`.

    Raises :class:`~fsm_handover.errors.ConfigError` (key ``controllers.policy_path``, naming
    the file) when the file does not exist, cannot be read, takes an observation of another
    size than ``obs_size`` or returns another number of joints than 6, or when a ``.zip``
    needs stable-baselines3 and it is not installed.
    """
    if not path:
        from fsm_handover.models import path as model_path

        path = str(model_path(SHIPPED_POLICY))
    if not Path(path).is_file():
        raise ConfigError(f"policy file not found: {path!r}", key=POLICY_KEY)
    if Path(path).suffix == ".npz":
        from fsm_handover.scenarios.h2r.numpy_policy import NumpyPolicy

        pol = NumpyPolicy(path, key=POLICY_KEY)
        n_in, n_out = pol.obs_size, pol.act_size
        act: Policy = pol
    else:
        act, n_in, n_out = _load_sb3(path)
    if n_in != obs_size or n_out != N_ARM_JOINTS:
        raise ConfigError(
            f"{path}: the policy takes an observation of {n_in} and returns {n_out} values; "
            f"the reach environment's observation has {obs_size} and its action "
            f"{N_ARM_JOINTS} joint positions", key=POLICY_KEY)
    return act


def _load_sb3(path: str) -> tuple[Policy, int, int]:
    try:
        from stable_baselines3 import PPO
    except ImportError as exc:
        raise ConfigError(
            f"{path}: a stable-baselines3 policy needs stable-baselines3, which is not "
            "installed: pip install 'fsm-handover[rl]' (or use a .npz policy, or "
            "controllers.reach: qp)", key=POLICY_KEY,
        ) from exc
    from fsm_handover.scenarios.h2r.env import to_joint_targets

    model = PPO.load(path, device="cpu")
    stats = Path(path).with_name("vecnormalize.pkl")
    vecnorm = None
    if stats.is_file():
        import pickle

        with stats.open("rb") as fh:
            vecnorm = pickle.load(fh)
    lo, hi = model.action_space.low, model.action_space.high
    normalised = bool(np.all(lo == -1.0) and np.all(hi == 1.0))

    def act(obs: np.ndarray) -> np.ndarray:
        x = obs if vecnorm is None else vecnorm.normalize_obs(obs)
        a, _ = model.predict(x, deterministic=True)
        a = np.asarray(a, dtype=float)
        return to_joint_targets(obs, a) if normalised else a

    return act, int(model.observation_space.shape[0]), int(model.action_space.shape[0])


def policy_observation(io: ReceiverIO, est: ObjectEstimate | None = None) -> np.ndarray:
    """The environment's observation (22,) float32 from the receiver's own senses: joint
    positions [rad] (6) and velocities [rad/s] (6), the tactile flags ``arm``,
    ``hand_other``, ``grip``, and the object's 7-D pose (position [m], quaternion
    ``x, y, z, w``) from ``est`` (default: the receiver's latest estimate; zeros if none)."""
    js = io.joint_state()
    tac = io.tactile()
    est = io.latest if est is None else est
    pose7 = np.zeros(7) if est is None else est.pose7()
    return np.concatenate([js.q_rad, js.dq_radps,
                           [float(tac.arm), float(tac.hand_other), float(tac.grip)],
                           pose7]).astype(np.float32)


class PolicyReach(H2RState):
    """Reach driven by a policy (see the module docstring for the outcomes).

    ``policy``: observation -> desired joint positions [rad] (6,); ``period_s``: how often
    the policy is asked [s] (each answer is a joint motion of that duration);
    ``stall_s`` [s] / ``progress_m`` [m]: the no-progress test; ``min_reach_m`` /
    ``max_reach_m``: the workspace test of the grasp point from the shoulder [m].
    """

    outcomes = ("reached", "unreachable", "wrong_contact")
    failures = ("unreachable", "wrong_contact")

    def __init__(self, policy: Policy, name: str = "reach", *, period_s: float = 0.008,
                 stall_s: float = 1.5, progress_m: float = PROGRESS_STEP_M,
                 min_reach_m: float = 0.12, max_reach_m: float = 0.62,
                 timeout_s: float = 8.0) -> None:
        super().__init__(name, timeout_s=timeout_s)
        if not callable(policy):
            raise ConfigError(f"PolicyReach: policy must be callable obs -> action, got {policy!r}")
        if not (period_s > 0 and stall_s > 0 and progress_m >= 0
                and 0 <= min_reach_m < max_reach_m):
            raise ConfigError(
                "PolicyReach: need period_s > 0, stall_s > 0, progress_m >= 0 and "
                f"0 <= min_reach_m < max_reach_m, got {period_s!r}, {stall_s!r}, "
                f"{progress_m!r}, {min_reach_m!r}, {max_reach_m!r}"
            )
        self.policy = policy
        self.period_s = float(period_s)
        self.stall_s, self.progress_m = float(stall_s), float(progress_m)
        self.min_reach_m, self.max_reach_m = float(min_reach_m), float(max_reach_m)
        self._est: ObjectEstimate | None = None
        self._fault: str | None = None
        self._next_s = 0.0
        self._best_m = float("inf")
        self._best_t_s = 0.0

    def on_enter(self, ctx: AgentContext) -> None:
        io = ctx.robot
        self._est = ctx.blackboard.get("estimate") or io.latest
        io.perception_on(False)
        if self._est is not None:
            io.commit_class(self._est.class_name)
        io.zero_load()
        self._next_s = ctx.t_s
        self._best_m, self._best_t_s = float("inf"), ctx.t_s
        self._fault = None
        if self._est is None:
            self._fault = "no object estimate"
        else:
            r = reach_distance_m(self._est.p_base_grasp_m)
            if not self.min_reach_m <= r <= self.max_reach_m:
                self._fault = (f"grasp point {r:.3f} m from the shoulder, outside "
                               f"[{self.min_reach_m}, {self.max_reach_m}] m")

    def step(self, ctx: AgentContext) -> str | None:
        io = ctx.robot
        if self._fault is not None:
            ctx.blackboard["reach_fault"] = self._fault
            return "unreachable"
        tac = io.tactile()
        if tac.arm or tac.hand_other:
            ctx.blackboard["wrong_links"] = tac.links
            return "wrong_contact"
        if tac.grip:
            ctx.blackboard["reach_touch"] = True
            return "reached"
        d = float(np.linalg.norm(io.grip_pose()[:3, 3] - self._est.p_base_grasp_m))
        if d < self._best_m - self.progress_m:
            self._best_m, self._best_t_s = d, ctx.t_s
        elif ctx.t_s - self._best_t_s > self.stall_s:
            ctx.blackboard["reach_fault"] = (
                f"no progress for {self.stall_s} s (grip point {d:.3f} m from the grasp point)")
            return "unreachable"
        if ctx.t_s >= self._next_s:
            q_des = np.asarray(self.policy(policy_observation(io, self._est)), dtype=float)
            if q_des.shape != (N_ARM_JOINTS,):
                raise ConfigError(
                    f"the reach policy must return {N_ARM_JOINTS} joint positions, "
                    f"got shape {q_des.shape}", key=POLICY_KEY)
            if not np.all(np.isfinite(q_des)):
                ctx.blackboard["reach_fault"] = f"policy action not finite: {q_des.tolist()}"
                return "unreachable"
            io.move_joints(q_des, self.period_s)
            self._next_s = ctx.t_s + self.period_s
        return None
