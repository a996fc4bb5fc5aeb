"""The Gymnasium reach environment."""

import numpy as np
from gymnasium.utils.env_checker import check_env

from fsm_handover.scenarios.h2r.env import HandoverReachEnv


def test_env_checker_passes():
    """gymnasium's env checker accepts HandoverReachEnv."""
    env = HandoverReachEnv(tilt_deg=30.0, max_steps=10)
    try:
        check_env(env, skip_render_check=True)
    finally:
        env.close()
    assert env.observation_space.shape == (22,)


def test_same_seed_same_observations():
    """Two resets with the same seed give the same observation and rewards."""
    env = HandoverReachEnv(tilt_deg=0.0, max_steps=10)
    try:
        runs = []
        for _ in range(2):
            obs, _ = env.reset(seed=5)
            rs = [env.step(obs[:6])[1] for _ in range(3)]
            runs.append((obs, rs))
    finally:
        env.close()
    assert np.array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]
