"""The reach alone, as the original work's tilt protocol measures PPO: success rate of a policy
(deterministic) in HandoverReachEnv per tilt, on seeds the training never drew.

    python scripts/eval_ppo.py fsm_handover/models/ppo_reach.npz --episodes 50

Success is the environment's: the grip point within 0.09 m of the grasping point and touching
the object, before a collision and before ``max_steps``. Numpy only (no torch).
"""

from __future__ import annotations

import argparse

import numpy as np

from fsm_handover.scenarios.h2r.env import HandoverReachEnv
from fsm_handover.states.h2r.policy_reach import load_policy
from fsm_handover.stats import wilson_interval


def evaluate(policy, tilt: float | None, episodes: int, seed0: int,
             max_steps: int = 250) -> dict[str, float]:
    env = HandoverReachEnv("bottle", tilt, max_steps=max_steps)
    n_ok = n_col = 0
    steps = []
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed0 + k)
            n, done = 0, False
            while not done:
                obs, _, term, trunc, info = env.step(policy(obs))
                n, done = n + 1, term or trunc
            n_ok += bool(info["success"])
            n_col += bool(info["collision"])
            if info["success"]:
                steps.append(n)
    finally:
        env.close()
    lo, hi = wilson_interval(n_ok, episodes)
    return {"success": n_ok / episodes, "lo": lo, "hi": hi, "collision": n_col / episodes,
            "median_steps": float(np.median(steps)) if steps else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", nargs="?", default="", help="npz/zip (default: the shipped one)")
    ap.add_argument("--episodes", type=int, default=50)
    ap.add_argument("--tilts", default="0,30,60,90,random")
    ap.add_argument("--seed", type=int, default=1_000_000, help="first episode seed")
    args = ap.parse_args()
    pol = load_policy(args.policy)
    print("| tilt | success | 95 % CI | collision | median steps to success |")
    print("|---|---|---|---|---|")
    for t in args.tilts.split(","):
        tilt = None if t == "random" else float(t)
        r = evaluate(pol, tilt, args.episodes, args.seed)
        print(f"| {t} | {100 * r['success']:.0f} % ({args.episodes}) | "
              f"{100 * r['lo']:.0f}-{100 * r['hi']:.0f} % | {100 * r['collision']:.0f} % | "
              f"{r['median_steps']:g} |", flush=True)


if __name__ == "__main__":
    main()
