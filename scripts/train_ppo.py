"""Train a PPO reach policy on fsm_handover.scenarios.h2r.env:HandoverReachEnv (not run in CI).

Needs the ``rl`` extra (stable-baselines3, gymnasium)::

    pip install -e '.[rl]'
    python scripts/train_ppo.py --steps 800000 --tilt random --out ppo_reach.zip

The original work trained PPO for 800k steps. Plug the result into the receiver's Reach:

    fsm-handover run examples/human_to_robot.yaml \
        --set control.reach_controller=policy --set control.policy_path=ppo_reach.zip
"""

from __future__ import annotations

import argparse


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=800_000)
    ap.add_argument("--tilt", default="random", help="roll in degrees, or 'random' (0-90)")
    ap.add_argument("--object", default="bottle", choices=("bottle", "banana"))
    ap.add_argument("--envs", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="ppo_reach.zip")
    args = ap.parse_args()
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    from fsm_handover.scenarios.h2r.env import HandoverReachEnv

    tilt = None if args.tilt == "random" else float(args.tilt)
    env = make_vec_env(lambda: HandoverReachEnv(args.object, tilt), n_envs=args.envs,
                       seed=args.seed)
    model = PPO("MlpPolicy", env, verbose=1, seed=args.seed, n_steps=1024, batch_size=256)
    model.learn(total_timesteps=args.steps)
    model.save(args.out)
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
