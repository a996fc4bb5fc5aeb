"""Robot-to-robot handover of the CSE shaft: one headless episode, its summary and plots.

Run: `python examples/shaft_handover_cse.py [--seed N] [--out DIR]` (same as
`fsm-handover run examples/shaft_handover_cse.yaml`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fsm_handover.config import load_scenario
from fsm_handover.runner import run_episode

HERE = Path(__file__).resolve().parent


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default="runs/shaft_handover_cse")
    args = ap.parse_args()
    sc = load_scenario(HERE / "shaft_handover_cse.yaml")
    s = run_episode(sc, seed=args.seed, out_dir=args.out, progress=True).summary
    print(f"{s['outcome']}: {s['duration_s']:.1f} s simulated, release at "
          f"{s['release_force_N']} N, peak forces {s['peak_force_N']}; plots in {args.out}")
    return 0 if s["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
