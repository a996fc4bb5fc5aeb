"""A trained reach policy evaluated with numpy alone (the run-time form of the PPO actor).

The ``.npz`` holds a multilayer perceptron and what surrounds it at training time:

- ``obs_mean``, ``obs_var`` (22,), ``obs_clip``, ``obs_eps``: the observation normalisation
  (stable-baselines3 ``VecNormalize``): ``x = clip((obs - mean) / sqrt(var + eps), +-clip)``;
- ``W0, b0, W1, b1, ...``: the layers, ``h = tanh(W h + b)`` for all but the last, which is
  linear: its output is the mean of the Gaussian policy (the deterministic action);
- ``delta_rad`` (scalar or per joint, 6): the action mapping of
  :class:`~fsm_handover.scenarios.h2r.env.NormalizedReachAction`: the desired joint positions
  are ``obs[:6] + delta_rad * clip(mean, -1, 1)`` [rad].

:func:`export_sb3` writes such a file from a stable-baselines3 PPO model and its
``VecNormalize`` (training side, needs the ``learn`` extra); :class:`NumpyPolicy` reads it
(default install).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover.errors import ConfigError

FORMAT = "fsm_handover.ppo_reach.v1"


class NumpyPolicy:
    """The policy of an ``.npz`` (see the module docstring): ``obs (n,) -> q_des (6,)`` [rad].

    ``key`` names the configuration key of the file in errors.
    """

    def __init__(self, path: str | Path, key: str = "controllers.policy_path") -> None:
        self.path = Path(path)
        try:
            with np.load(self.path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ConfigError(f"{self.path}: not a readable policy .npz ({exc})", key=key) from exc
        need = ("obs_mean", "obs_var", "obs_clip", "obs_eps", "delta_rad", "W0", "b0")
        missing = [k for k in need if k not in data]
        if missing:
            raise ConfigError(f"{self.path}: policy .npz lacks {missing}", key=key)
        self.layers: list[tuple[np.ndarray, np.ndarray]] = []
        while f"W{len(self.layers)}" in data:
            i = len(self.layers)
            W, b = np.asarray(data[f"W{i}"], float), np.asarray(data[f"b{i}"], float)
            n_in = W.shape[1] if i == 0 else self.layers[-1][0].shape[0]
            if W.ndim != 2 or b.shape != (W.shape[0],) or W.shape[1] != n_in:
                raise ConfigError(f"{self.path}: layer {i} has shapes {W.shape}, {b.shape}",
                                  key=key)
            self.layers.append((W, b))
        self.obs_mean = np.asarray(data["obs_mean"], float)
        self.obs_std = np.sqrt(np.asarray(data["obs_var"], float) + float(data["obs_eps"]))
        self.obs_clip = float(data["obs_clip"])
        self.delta_rad = np.broadcast_to(np.asarray(data["delta_rad"], float), (6,)).copy()
        self.obs_size = int(self.layers[0][0].shape[1])
        self.act_size = int(self.layers[-1][0].shape[0])
        if self.obs_mean.shape != (self.obs_size,) or self.obs_std.shape != (self.obs_size,):
            raise ConfigError(f"{self.path}: normalisation statistics of shape "
                              f"{self.obs_mean.shape} for an input of {self.obs_size}", key=key)

    def mean_action(self, obs: np.ndarray) -> np.ndarray:
        """The actor's deterministic output (the Gaussian's mean, before clipping)."""
        x = np.clip((np.asarray(obs, float) - self.obs_mean) / self.obs_std,
                    -self.obs_clip, self.obs_clip)
        for W, b in self.layers[:-1]:
            x = np.tanh(W @ x + b)
        W, b = self.layers[-1]
        return W @ x + b

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Desired joint positions [rad] (6,) for the observation ``obs``."""
        a = np.clip(self.mean_action(obs), -1.0, 1.0)
        return np.asarray(obs, float)[:6] + self.delta_rad * a


def export_sb3(model: Any, vecnorm: Any, path: str | Path, delta_rad: Any,
               meta: dict[str, str] | None = None) -> Path:
    """Write the actor of a stable-baselines3 PPO ``MlpPolicy`` (tanh layers) and the
    observation statistics of its ``VecNormalize`` as an ``.npz`` (the module docstring)."""
    sd = {k: v.detach().cpu().numpy() for k, v in model.policy.state_dict().items()}
    names = sorted({k.rsplit(".", 1)[0] for k in sd if k.startswith("mlp_extractor.policy_net")},
                   key=lambda n: int(n.rsplit(".", 1)[1]))
    arrays: dict[str, np.ndarray] = {}
    for i, n in enumerate([*names, "action_net"]):
        arrays[f"W{i}"] = sd[f"{n}.weight"].astype(np.float64)
        arrays[f"b{i}"] = sd[f"{n}.bias"].astype(np.float64)
    rms = vecnorm.obs_rms
    arrays.update(obs_mean=np.asarray(rms.mean, np.float64),
                  obs_var=np.asarray(rms.var, np.float64),
                  obs_clip=np.float64(vecnorm.clip_obs), obs_eps=np.float64(vecnorm.epsilon),
                  delta_rad=np.asarray(delta_rad, np.float64), format=np.array(FORMAT))
    for k, v in (meta or {}).items():
        arrays[f"meta_{k}"] = np.array(str(v))
    out = Path(path)
    np.savez(out, **arrays)
    return out
