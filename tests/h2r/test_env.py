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


def test_cheap_reset_equals_a_fresh_build():
    """After episodes in one cell, reset(seed) restarts it to what a freshly built cell with
    that seed gives: the same observation and the same rewards for the same actions."""
    rng = np.random.default_rng(3)
    actions = rng.uniform(-0.05, 0.05, size=(15, 6))

    def run(env, seed):
        obs, info = env.reset(seed=seed)
        out = [obs]
        for a in actions:
            o, r, term, trunc, _ = env.step(obs[:6] + a)
            out.append(np.append(o, r))
            if term or trunc:
                break
        return info["seed"], out

    used = HandoverReachEnv(tilt_deg=None, max_steps=40)
    fresh = HandoverReachEnv(tilt_deg=None, max_steps=40, cheap_reset=False)
    try:
        run(used, 11)
        cell = used._cell
        for _ in range(2):
            used.reset()
            for _ in range(20):  # push the arm about so the next restart has work to undo
                used.step(used.last_obs[:6] + rng.uniform(-0.3, 0.3, size=6))
        s_used, tr_used = run(used, 5)
        assert used._cell is cell  # restarted, not rebuilt
        s_fresh, tr_fresh = run(fresh, 5)
    finally:
        used.close()
        fresh.close()
    assert s_used == s_fresh
    assert len(tr_used) == len(tr_fresh)
    np.testing.assert_array_equal(tr_used[0], tr_fresh[0])
    for a, b in zip(tr_used[1:], tr_fresh[1:], strict=True):
        np.testing.assert_allclose(a, b, atol=1e-6)


def test_normalized_action_maps_around_the_current_joints():
    """The learning wrapper turns a in [-1, 1]^6 into q + delta * clip(a) (desired joint
    positions), checked against the environment's own joint reading."""
    from fsm_handover.scenarios.h2r.env import NormalizedReachAction, to_joint_targets

    env = NormalizedReachAction(HandoverReachEnv(tilt_deg=0.0, max_steps=5), delta_rad=0.02)
    try:
        obs, _ = env.reset(seed=1)
        a = np.array([1.0, -1.0, 0.5, 3.0, -3.0, 0.0])
        q_des = env.action(a)
        np.testing.assert_allclose(q_des - obs[:6], [0.02, -0.02, 0.01, 0.02, -0.02, 0.0],
                                   atol=1e-7)
        np.testing.assert_allclose(to_joint_targets(obs, a, 0.02), q_des)
        assert env.action_space.shape == (6,)
        assert float(env.action_space.high[0]) == 1.0
    finally:
        env.close()
