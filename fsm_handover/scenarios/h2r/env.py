"""The original work's reach as a Gymnasium environment and its reward (the policy Reach state,
``PolicyReach``, is in :mod:`fsm_handover.states.h2r.policy_reach`).

``HandoverReachEnv`` (``fsm_handover.scenarios.h2r.env:HandoverReachEnv``) has the paper's

- **state** (22,): UR3 joint positions (6) [rad] and velocities (6) [rad/s], the link-collision
  flag ``c_link``, the hand-collision flag ``c_hand`` (a hand part other than the palm touches),
  the grip-point contact flag ``g``, and the object's 7-D pose (position [m], quaternion
  ``x, y, z, w``) in the base frame;
- **action** (6,): desired joint positions [rad] (pybullet position motors, 125 Hz);
- **reward** ``r = w_d r_d + w_o r_o + w_c r_c`` with ``r_d = -d`` (``d`` the distance between the
  grip point and the target grasping point [m]; the paper's "distance" term enters with a
  minus sign so that a positive ``w_d`` rewards approaching) and ``r_d = 2`` when
  ``d < 0.09 m`` and the grip point touches the object; ``r_o = u_t,z . u_g,y - 1`` (object z
  axis against the grip y axis, along the thumb); ``r_c = 1`` on a collision (an arm link or a
  non-palm part of the hand touches something), else 0;
- **termination**: a collision ends the episode; so does success (``d < 0.09 m`` and the grip
  point touching the object); ``max_steps`` truncates.

The object is presented in the original spawn region with a seeded roll in ``tilt_deg``.

**Reset.** The pybullet cell is built once; each later ``reset`` restarts it
(:meth:`~fsm_handover.sim_backends.h2r_cell.H2RCell.restart`: the physics state saved after
the build is restored, the arm teleported home, the human re-placed at the new presentation
pose), which gives the observation a freshly built cell gives for the same seed
(``cheap_reset=False`` rebuilds the cell every episode instead).

**For learning** (:class:`NormalizedReachAction`, used by ``scripts/train_ppo.py``): the
policy's action ``a`` in ``[-1, 1]^6`` is mapped affinely to the environment's action, the
desired joint positions ``q_des = q + delta_rad * clip(a, -1, 1)`` around the current joint
positions ``q`` (the first six entries of the observation), ``delta_rad`` =
:data:`ACTION_DELTA_RAD` per 8 ms step (per joint: 0.01 rad for the shoulder, 0.015 rad for
the elbow and the wrist). The observation and reward are
the paper's; the trainer normalises observations with running statistics (stable-baselines3
``VecNormalize``), which the exported policy carries with it. The state, action and reward
above are unchanged: the environment still receives desired joint positions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from fsm_handover.errors import ConfigError

DISTANCE_THRESHOLD_M = 0.09
ACTION_DELTA_RAD = (0.01, 0.01, 0.015, 0.015, 0.015, 0.015)
"""The largest joint step of one normalised action [rad] per 8 ms step (1.25 rad/s for the
shoulder joints, 1.9 rad/s for the elbow and the wrist): a min-jerk joint motion of one step
(``PolicyReach``) peaks at 1.875 times that in the reference, below the UR3's reflex
(1.25 x its rated 2.16 / 3.15 / 3.2 rad/s) -- but the measured joint overshoots the reference:
the shipped policy's saturated, alternating steps trip the reflex of the elbow and wrist 1
(about 4.0 rad/s, see ``fsm_handover/models/ppo_reach.md``)."""


@dataclass(frozen=True)
class RewardWeights:
    """``w_d``, ``w_o``, ``w_c`` of the paper's reward (``w_c`` negative: a penalty)."""

    w_d: float = 1.0
    w_o: float = 0.5
    w_c: float = -1.0


@dataclass(frozen=True)
class RewardTerms:
    """The three terms, the total, and the success flag of one step."""

    r_d: float
    r_o: float
    r_c: float
    total: float
    success: bool


def reward_terms(p_base_grip_m: np.ndarray, p_base_target_m: np.ndarray,
                 R_base_grip: np.ndarray, u_base_obj_z: np.ndarray, grip_contact: bool,
                 collision: bool, weights: RewardWeights = RewardWeights(),
                 threshold_m: float = DISTANCE_THRESHOLD_M) -> RewardTerms:
    """The reward of one step (see the module docstring)."""
    d = float(np.linalg.norm(np.asarray(p_base_target_m, float) - np.asarray(p_base_grip_m, float)))
    success = bool(grip_contact and d < threshold_m)
    r_d = 2.0 if success else -d
    u_gy = np.asarray(R_base_grip, dtype=float)[:, 1]
    r_o = float(np.dot(np.asarray(u_base_obj_z, dtype=float), u_gy)) - 1.0
    r_c = 1.0 if collision else 0.0
    total = weights.w_d * r_d + weights.w_o * r_o + weights.w_c * r_c
    return RewardTerms(r_d, r_o, r_c, float(total), success)


def _gym():
    try:
        import gymnasium
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise ConfigError("the RL environment needs 'gymnasium' (pip install gymnasium)") from exc
    return gymnasium


gym = _gym()


class HandoverReachEnv(gym.Env):
    """The paper's reach environment (see the module docstring).

    Args:
        object_name: ``bottle`` or ``banana``; tilt_deg: the roll [deg] or ``None`` for a
            random roll in [0, 90]; max_steps: truncation; control_hz: action rate [Hz];
        weights: reward weights; q_home_rad: start configuration (6,).
    """

    metadata = {"render_modes": []}

    def __init__(self, object_name: str = "bottle", tilt_deg: float | None = None,
                 max_steps: int = 250, control_hz: float = 125.0,
                 weights: RewardWeights = RewardWeights(),
                 q_home_rad: tuple[float, ...] | None = None, cheap_reset: bool = True) -> None:
        from fsm_handover.scenarios.h2r.schema import H2R_Q_HOME_RAD, SpawnCfg

        super().__init__()
        self.object_name = object_name
        self.tilt_deg = tilt_deg
        self.max_steps = int(max_steps)
        self.weights = weights
        self.cheap_reset = bool(cheap_reset)
        self.spawn = SpawnCfg()
        self.q_home = np.array(q_home_rad if q_home_rad is not None
                               else H2R_Q_HOME_RAD, dtype=float)
        self._substeps = max(1, int(round(1000.0 / control_hz)))
        q_lo = np.array([-2 * math.pi] * 6, dtype=np.float32)
        q_lo[2] = -math.pi
        self.action_space = gym.spaces.Box(q_lo, -q_lo, dtype=np.float32)
        lo = np.concatenate([q_lo, -np.full(6, 10.0), np.zeros(3), -np.full(3, 2.0),
                             -np.ones(4)]).astype(np.float32)
        hi = np.concatenate([-q_lo, np.full(6, 10.0), np.ones(3), np.full(3, 2.0),
                             np.ones(4)]).astype(np.float32)
        self.observation_space = gym.spaces.Box(lo, hi, dtype=np.float32)
        self._cell = None
        self._steps = 0
        self.last_obs: np.ndarray | None = None

    # ------------------------------------------------------------------ helpers
    def _presentation(self, seed: int) -> np.ndarray:
        """The presentation pose ``T_base_obj`` (4, 4) drawn from ``seed``."""
        from fsm_handover.scenarios.h2r.presentation import presentation_pose

        rng = np.random.default_rng([seed, 7])
        s = self.spawn
        phi = math.radians(rng.uniform(*s.phi_deg))
        th = math.radians(rng.uniform(*s.theta_deg))
        rho = rng.uniform(*s.rho_m)
        tilt = rng.uniform(0.0, 90.0) if self.tilt_deg is None else float(self.tilt_deg)
        return presentation_pose(phi, th, rho, math.radians(tilt), s.origin_z_m)

    def _make_cell(self, seed: int):
        from fsm_handover.sim_backends.h2r_cell import H2RCell, H2RCellConfig
        from fsm_handover.sim_backends.human import HumanConfig

        T = self._presentation(seed)
        cfg = H2RCellConfig(
            object_name=self.object_name, T_base_obj_present=tuple(map(tuple, T)),
            q0_rad=tuple(self.q_home), arm_mode="position", seed=int(seed),
            human=HumanConfig(start_delay_s=0.0, approach_s=0.1, start_offset_m=(0.0, 0.0),
                              tremor_amplitude_m=0.0, release_pull_N=1e6, release_fraction=0.0),
        )
        return H2RCell(cfg)
    def _obs(self) -> tuple[np.ndarray, dict[str, Any]]:
        from fsm_handover.frames import quat_from_R

        cell = self._cell
        js = cell.robot("receiver").read()
        tac = cell.robot("receiver").tactile()
        T = cell.truth.T_base_object()
        pose7 = np.concatenate([T[:3, 3], quat_from_R(T[:3, :3])])
        obs = np.concatenate([js.q_rad, js.dq_radps,
                              [float(tac.arm), float(tac.hand_other), float(tac.grip)], pose7])
        obs = np.clip(obs, self.observation_space.low, self.observation_space.high)
        return obs.astype(np.float32), {"tactile": tac, "T_base_obj": T}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        s = int(self.np_random.integers(0, 2**31 - 1))
        if self._cell is not None and self.cheap_reset:
            self._cell.restart(self._presentation(s), s)
        else:
            if self._cell is not None:
                self._cell.close()
            self._cell = self._make_cell(s)
        self._steps = 0
        obs, info = self._obs()
        self.last_obs = obs
        return obs, {"seed": s}

    def step(self, action):
        if self._cell is None:
            raise ConfigError("call reset() before step()")
        a = np.clip(np.asarray(action, dtype=float), self.action_space.low, self.action_space.high)
        cell = self._cell
        for _ in range(self._substeps):
            cell.robot("receiver").command_positions(a)
            cell.step()
        self._steps += 1
        obs, extra = self._obs()
        self.last_obs = obs
        tac = extra["tactile"]
        T_obj = extra["T_base_obj"]
        T_grip = cell.truth.T_base_grip()
        target = cell.truth.p_base_grasp_m()
        collision = bool(tac.arm or tac.hand_other)
        terms = reward_terms(T_grip[:3, 3], target, T_grip[:3, :3], T_obj[:3, 2],
                             bool(tac.grip), collision, self.weights)
        terminated = collision or terms.success
        truncated = self._steps >= self.max_steps and not terminated
        info = {"r_d": terms.r_d, "r_o": terms.r_o, "r_c": terms.r_c, "success": terms.success,
                "collision": collision}
        return obs, float(terms.total), bool(terminated), bool(truncated), info

    def close(self) -> None:
        if self._cell is not None:
            self._cell.close()
            self._cell = None


class NormalizedReachAction(gym.ActionWrapper):
    """The policy's action ``a`` in ``[-1, 1]^6`` as desired joint positions
    ``q + delta_rad * clip(a, -1, 1)`` around the current joint positions ``q`` (see the
    module docstring); the wrapped environment is a :class:`HandoverReachEnv`."""

    def __init__(self, env: HandoverReachEnv,
                 delta_rad: float | tuple[float, ...] = ACTION_DELTA_RAD) -> None:
        super().__init__(env)
        d = np.broadcast_to(np.asarray(delta_rad, dtype=float), (6,)).copy()
        if not np.all(d > 0):
            raise ConfigError(f"delta_rad must be > 0, got {delta_rad!r}")
        self.delta_rad = d
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(6,), dtype=np.float32)

    def action(self, action):
        return to_joint_targets(self.env.unwrapped.last_obs, action, self.delta_rad)


def to_joint_targets(obs: np.ndarray, action: np.ndarray,
                     delta_rad: float | tuple[float, ...] = ACTION_DELTA_RAD) -> np.ndarray:
    """Desired joint positions [rad] (6,) from a normalised action in ``[-1, 1]^6`` and the
    observation (its first six entries are the joint positions) (see the module docstring)."""
    a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
    return np.asarray(obs, dtype=float)[:6] + np.asarray(delta_rad, dtype=float) * a
