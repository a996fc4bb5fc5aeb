"""The numpy form of a reach policy (.npz): its forward pass against a closed form, its
checks, the shipped one, and bad policy files through the CLI (exit 2 naming the file)."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fsm_handover.errors import ConfigError
from fsm_handover.models import path as model_path
from fsm_handover.scenarios.h2r.numpy_policy import NumpyPolicy
from fsm_handover.states.h2r.policy_reach import SHIPPED_POLICY, load_policy

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "human_to_robot.yaml"


def tiny_policy(tmp_path: Path, n_obs: int = 22, name: str = "tiny.npz") -> Path:
    """22 -> 2 (tanh) -> 6: hidden h0 = tanh(x0 + 0.5), h1 = tanh(2 x1); out_j = h0 - j h1 + 0.1 j;
    obs entry 1 has mean 1 and var 4 - eps (std 2); clip at 3; delta 0.02 rad."""
    W0 = np.zeros((2, n_obs))
    W0[0, 0], W0[1, 1] = 1.0, 2.0
    b0 = np.array([0.5, 0.0])
    W1 = np.stack([[1.0, -float(j)] for j in range(6)])
    b1 = 0.1 * np.arange(6)
    mean = np.zeros(n_obs)
    mean[1] = 1.0
    eps = 1e-8
    var = np.full(n_obs, 1.0 - eps)
    var[1] = 4.0 - eps
    p = tmp_path / name
    np.savez(p, W0=W0, b0=b0, W1=W1, b1=b1, obs_mean=mean, obs_var=var, obs_clip=3.0,
             obs_eps=eps, delta_rad=0.02)
    return p


def test_forward_pass_is_the_closed_form(tmp_path):
    """mean_j = tanh(x0 + 0.5) - j tanh(2 (obs1 - 1) / 2) + 0.1 j with x0 clipped to +-3;
    the joint targets are obs[:6] + 0.02 clip(mean, -1, 1)."""
    pol = NumpyPolicy(tiny_policy(tmp_path))
    obs = np.zeros(22)
    obs[0], obs[1] = 0.3, 1.5  # x1 = (1.5 - 1) / 2 = 0.25
    h0, h1 = math.tanh(0.8), math.tanh(0.5)
    want = [h0 - j * h1 + 0.1 * j for j in range(6)]
    np.testing.assert_allclose(pol.mean_action(obs), want, rtol=1e-12)
    np.testing.assert_allclose(pol(obs), obs[:6] + 0.02 * np.clip(want, -1, 1), rtol=1e-12)
    obs[0] = 50.0  # clipped to 3 by the normalisation
    assert pol.mean_action(obs)[0] == pytest.approx(math.tanh(3.5) - 0.0 * h1)
    assert (pol.obs_size, pol.act_size) == (22, 6)


def test_wrong_observation_size_is_refused_naming_the_file(tmp_path):
    """A policy for 20 observations does not fit the environment's 22: ConfigError naming the
    file and controllers.policy_path."""
    bad = tiny_policy(tmp_path, n_obs=20, name="small.npz")
    with pytest.raises(ConfigError, match=r"small\.npz.*observation of 20.*has 22") as e:
        load_policy(str(bad))
    assert e.value.key == "controllers.policy_path"


def test_broken_npz_is_refused(tmp_path):
    """A file that is no npz, or one that lacks the statistics, is a ConfigError."""
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ConfigError, match="junk.npz: not a readable policy"):
        load_policy(str(junk))
    part = tmp_path / "part.npz"
    np.savez(part, W0=np.zeros((6, 22)), b0=np.zeros(6))
    with pytest.raises(ConfigError, match=r"part.npz: policy .npz lacks \['obs_mean'"):
        load_policy(str(part))


def test_the_shipped_policy_loads_without_torch():
    """controllers.policy_path empty: the shipped policy, 22 -> 6 joint targets near the
    current joints, and loading it imported no torch."""
    assert model_path(SHIPPED_POLICY).is_file()
    code = ("import sys, numpy as np\n"
            "from fsm_handover.states.h2r.policy_reach import load_policy\n"
            "q = load_policy('')(np.zeros(22, np.float32))\n"
            "assert q.shape == (6,) and np.all(np.abs(q) <= 0.0200001), q\n"
            "assert 'torch' not in sys.modules\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr


def cli_run(*sets: str) -> subprocess.CompletedProcess:
    args = [sys.executable, "-m", "fsm_handover", "run", str(EXAMPLE),
            "--set", "controllers.reach=policy", "--set", "episode_timeout_s=1"]
    for s in sets:
        args += ["--set", s]
    return subprocess.run(args, capture_output=True, text=True, timeout=300)


def test_cli_exits_2_on_a_bad_or_missing_policy(tmp_path):
    """run with a policy of the wrong observation size, or a missing one: exit 2, the file
    and the key named."""
    bad = tiny_policy(tmp_path, n_obs=10, name="BAD.npz")
    r = cli_run(f"controllers.policy_path={bad}")
    assert r.returncode == 2, r.stderr
    assert "BAD.npz" in r.stderr
    assert "controllers.policy_path" in r.stderr
    assert "observation of 10" in r.stderr
    r = cli_run(f"controllers.policy_path={tmp_path / 'gone.npz'}")
    assert r.returncode == 2, r.stderr
    assert "gone.npz" in r.stderr
    assert "policy file not found" in r.stderr
