"""Step and reset cost of HandoverReachEnv, rebuilt cell vs restarted cell (median of N).

    python scripts/bench_reach_env.py --n 30
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fsm_handover.scenarios.h2r.env import HandoverReachEnv


def bench(cheap: bool, n: int) -> tuple[float, float]:
    env = HandoverReachEnv(tilt_deg=None, cheap_reset=cheap)
    rng = np.random.default_rng(0)
    resets, steps = [], []
    env.reset(seed=0)
    try:
        for _ in range(n):
            t = time.perf_counter()
            obs, _ = env.reset()
            resets.append(time.perf_counter() - t)
            for _ in range(20):
                t = time.perf_counter()
                obs, _, term, trunc, _ = env.step(obs[:6] + rng.uniform(-0.02, 0.02, 6))
                steps.append(time.perf_counter() - t)
                if term or trunc:
                    break
    finally:
        env.close()
    return 1e3 * float(np.median(steps)), 1e3 * float(np.median(resets))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=30, help="episodes per variant")
    n = ap.parse_args().n
    for cheap in (False, True):
        s, r = bench(cheap, n)
        print(f"{'restart' if cheap else 'rebuild'}: step {s:.2f} ms, reset {r:.1f} ms "
              f"(medians, {n} resets)")


if __name__ == "__main__":
    main()
