"""Train the PPO reach policy on fsm_handover.scenarios.h2r.env:HandoverReachEnv (not run in CI).

Needs the ``learn`` extra (torch, stable-baselines3)::

    pip install -e '.[learn]'
    python scripts/train_ppo.py --steps 800000 --tilt random --out-dir runs/ppo

The original work trained PPO for 800k steps. The run writes into ``--out-dir``: the SB3
model (``model.zip``) and its observation statistics (``vecnormalize.pkl``), the episodes
(``episodes.csv``: steps, return, length, success), the learning curve (``curve.png``) and
the numpy actor (``ppo_reach.npz``, read by ``PolicyReach`` without torch). Plug it in::

    fsm-handover run examples/human_to_robot.yaml \\
        --set controllers.reach=policy --set controllers.policy_path=runs/ppo/ppo_reach.npz

Training uses one core: ``torch.set_num_threads(1)`` and ``--envs`` environments stepped in
this process (``DummyVecEnv``).
"""

from __future__ import annotations

import argparse
import csv
import json
import time
from pathlib import Path

import numpy as np


def plot_curve(csv_path: Path, png_path: Path, window: int = 200) -> None:
    """Episode return and success rate (moving averages over ``window`` episodes) against
    environment steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(csv_path.open()))
    if not rows:
        return
    steps = np.array([int(r["steps"]) for r in rows])
    ret = np.array([float(r["return"]) for r in rows])
    succ = np.array([float(r["success"]) for r in rows])
    length = np.array([float(r["length"]) for r in rows])
    w = max(1, min(window, len(rows) // 10 or 1))
    k = np.ones(w) / w
    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    a1.plot(steps, ret, ".", ms=1, alpha=0.2, color="0.6")
    a1.plot(steps[w - 1:], np.convolve(ret, k, "valid"), color="C0")
    a1.set_ylabel("episode return")
    a2.plot(steps[w - 1:], 100 * np.convolve(succ, k, "valid"), color="C2")
    a2.set_ylabel(f"success [%] ({w}-episode mean)")
    a2.set_ylim(0, 100)
    a3.plot(steps[w - 1:], np.convolve(length, k, "valid"), color="C3")
    a3.set_ylabel("episode length [steps]")
    a3.set_xlabel("environment steps")
    a1.set_title("PPO reach, HandoverReachEnv (bottle, random tilt)")
    fig.tight_layout()
    fig.savefig(png_path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=800_000)
    ap.add_argument("--tilt", default="random", help="roll in degrees, or 'random' (0-90)")
    ap.add_argument("--object", default="bottle", choices=("bottle", "banana"))
    ap.add_argument("--envs", type=int, default=4, help="environments (one process)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--w-d", type=float, default=1.0)
    ap.add_argument("--w-o", type=float, default=0.5)
    ap.add_argument("--w-c", type=float, default=-1.0)
    ap.add_argument("--max-steps", type=int, default=250)
    ap.add_argument("--n-steps", type=int, default=1024, help="PPO rollout length per env")
    ap.add_argument("--out-dir", default="runs/ppo")
    ap.add_argument("--save-every", type=int, default=50_000,
                    help="write the model, the numpy actor and the curve every so many steps")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from fsm_handover.scenarios.h2r.env import (
        ACTION_DELTA_RAD,
        HandoverReachEnv,
        NormalizedReachAction,
        RewardWeights,
    )
    from fsm_handover.scenarios.h2r.numpy_policy import export_sb3

    torch.set_num_threads(1)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    tilt = None if args.tilt == "random" else float(args.tilt)
    weights = RewardWeights(args.w_d, args.w_o, args.w_c)

    def make(i: int):
        def f():
            env = HandoverReachEnv(args.object, tilt, max_steps=args.max_steps, weights=weights)
            return Monitor(NormalizedReachAction(env), info_keywords=("success",))
        return f

    venv = DummyVecEnv([make(i) for i in range(args.envs)])
    venv.seed(args.seed)
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=0.99)
    ep_csv = out / "episodes.csv"

    class Log(BaseCallback):
        def _on_training_start(self) -> None:
            self.f = ep_csv.open("w", newline="")
            self.w = csv.writer(self.f)
            self.w.writerow(["steps", "return", "length", "success", "wall_s"])
            self.t0 = time.monotonic()

        def _on_step(self) -> bool:
            for info in self.locals["infos"]:
                ep = info.get("episode")
                if ep is not None:
                    self.w.writerow([self.num_timesteps, f"{ep['r']:.4f}", ep["l"],
                                     int(bool(info.get("success"))),
                                     f"{time.monotonic() - self.t0:.1f}"])
            return True

        def _on_rollout_end(self) -> None:
            self.f.flush()

        def _on_training_end(self) -> None:
            self.f.close()

    model = PPO("MlpPolicy", venv, verbose=1, seed=args.seed, n_steps=args.n_steps,
                batch_size=256, device="cpu")
    t0 = time.monotonic()

    def save() -> None:
        wall_s = time.monotonic() - t0
        model.save(out / "model.zip")
        venv.save(str(out / "vecnormalize.pkl"))
        plot_curve(ep_csv, out / "curve.png")
        meta = {"steps": str(model.num_timesteps), "seed": str(args.seed), "tilt": args.tilt,
                "object": args.object, "envs": str(args.envs), "wall_s": f"{wall_s:.0f}",
                "weights": json.dumps({"w_d": args.w_d, "w_o": args.w_o, "w_c": args.w_c}),
                "max_steps": str(args.max_steps), "n_steps": str(args.n_steps),
                "delta_rad": json.dumps(ACTION_DELTA_RAD)}
        export_sb3(model, venv, out / "ppo_reach.npz", ACTION_DELTA_RAD, meta)
        (out / "run.json").write_text(json.dumps(meta, indent=1))
        print(f"saved {out}/model.zip, ppo_reach.npz, curve.png at {model.num_timesteps} "
              f"steps ({wall_s:.0f} s)", flush=True)

    class Checkpoint(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.next = args.save_every

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                self.next += args.save_every
                save()
            return True

    model.learn(total_timesteps=args.steps, callback=[Log(), Checkpoint()])
    save()


if __name__ == "__main__":
    main()
