"""Training smoke run of scripts/train_ppo.py (marker ``train``, needs the learn extra): a few
thousand PPO steps, then the exported numpy actor against stable-baselines3's own
``predict(deterministic=True)`` on random observations."""

from __future__ import annotations

import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.train

ROOT = Path(__file__).resolve().parents[2]


def test_short_training_run_exports_the_actor_sb3_predicts(tmp_path):
    pytest.importorskip("torch")
    sb3 = pytest.importorskip("stable_baselines3")
    from fsm_handover.scenarios.h2r.env import to_joint_targets
    from fsm_handover.states.h2r.policy_reach import load_policy

    out = tmp_path / "run"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "train_ppo.py"), "--steps", "2048",
                        "--envs", "2", "--save-every", "1024", "--out-dir", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    for name in ("model.zip", "vecnormalize.pkl", "episodes.csv", "curve.png", "ppo_reach.npz"):
        assert (out / name).stat().st_size > 0, name
    model = sb3.PPO.load(out / "model.zip", device="cpu")
    with (out / "vecnormalize.pkl").open("rb") as fh:
        vecnorm = pickle.load(fh)
    npz = load_policy(str(out / "ppo_reach.npz"))
    zipped = load_policy(str(out / "model.zip"))
    rng = np.random.default_rng(0)
    obs = np.concatenate([rng.uniform(-3, 3, (64, 12)), rng.integers(0, 2, (64, 3)),
                          rng.uniform(-1, 1, (64, 7))], axis=1).astype(np.float32)
    a, _ = model.predict(vecnorm.normalize_obs(obs), deterministic=True)
    want = np.array([to_joint_targets(o, ai) for o, ai in zip(obs, a, strict=True)])
    got = np.array([npz(o) for o in obs])
    np.testing.assert_allclose(got, want, atol=1e-6)
    np.testing.assert_allclose(np.array([zipped(o) for o in obs]), want, atol=1e-6)
    assert not np.allclose(got, obs[:, :6])  # the actor does something
