"""Human-to-robot handover through the public API: one headless episode, then a small tilt
sweep.

    python examples/human_to_robot.py [--seed N] [--out DIR] [--set key=value ...] [--sweep N]

Load the scenario (``kind: h2r``: a UR3 with an Allegro hand takes an object that a
simulated human presents at a random pose and tilt), run one episode and print the outcome
the simulator's truth gives; with ``--sweep N`` also run N trials per tilt of the paper's
protocol (0, 30, 60, 90 degrees and random) and print the table beside the paper's PPO
figures. Exit code 0 on a successful handover, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fsm_handover as fh
from fsm_handover.campaign import format_table

SCENARIO = Path(__file__).with_suffix(".yaml")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default=f"runs/{SCENARIO.stem}")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    ap.add_argument("--sweep", type=int, default=0, metavar="N", help="trials per tilt")
    args = ap.parse_args(argv)
    try:
        sc = fh.load_scenario(SCENARIO, args.overrides)
    except fh.ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # the receiver's machine, as data
    machine = fh.get_kind(sc.kind).machines(sc)["receiver"]
    print(f"receiver: {' -> '.join(machine.states)}")
    # one episode: detect, track until the hand is still, reach (QP, thumb along the
    # object's axis), grasp, take the load until the human lets go, retract
    s = fh.run_episode(sc, seed=args.seed, out_dir=args.out, progress=True).summary
    print(f"{s['outcome']}: {s['object']} at tilt {s['tilt_deg']:.0f} deg, detection -> grasp "
          f"{s['time_to_grasp_s']} s simulated, load felt at release {s['load_at_release_N']} N "
          f"(object weight {s['object_weight_N']:.2f} N)")
    print(f"wrote {args.out}/")
    if args.sweep:
        summary = fh.run_campaign(SCENARIO, trials=args.sweep, overrides=args.overrides,
                                  sweep="tilt_deg=0,30,60,90,random",
                                  out_dir=f"{args.out}_sweep")
        print(format_table(summary))
    return 0 if s["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
