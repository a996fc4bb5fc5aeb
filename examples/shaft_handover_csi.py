"""Robot-to-robot handover of the CSI shaft through the public API: one headless episode.

    python examples/shaft_handover_csi.py [--seed N] [--out DIR] [--set key=value ...]

Load the scenario (its ``kind: shaft_r2r`` picks the schema, the cell and the judge), run
one episode on simulation time and print what the summary says. The run writes
``trace.jsonl``, ``summary.json``, ``scenario.json``, ``forces.png``, ``timeline.png`` and
``machines.mmd``. Exit code 0 on a successful handover, 1 on a failed one, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import fsm_handover as fh

SCENARIO = Path(__file__).with_suffix(".yaml")


def main(argv: list[str] | None = None, scenario: Path = SCENARIO) -> int:
    ap = argparse.ArgumentParser(description=f"One headless episode of {scenario.name}.")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default=f"runs/{scenario.stem}")
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    try:
        # 1. the scenario: the YAML, overrides validated like the file
        sc = fh.load_scenario(scenario, args.overrides)
    except fh.ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # 2. the two agents' machines, as data: what the episode will run
    for name, machine in fh.get_kind(sc.kind).machines(sc).items():
        print(f"{name}: {' -> '.join(machine.states)}")
    # 3. one episode: giver detects, grasps, carries, holds; receiver waits for the stable
    #    marker, aligns, approaches until contact, closes, pulls; the giver releases when
    #    it feels the pull. Judged from the simulator's truth.
    result = fh.run_episode(sc, seed=args.seed, out_dir=args.out, progress=True)
    s = result.summary
    print(f"{s['outcome']}: {s['duration_s']} s simulated, giver released at "
          f"{s['release_force_N']} N of pull, receiver touched at {s['contact_time_s']} s")
    print(f"phases: {s['phase_durations_s']}")
    print(f"wrote {args.out}/")
    return 0 if s["success"] else 1


if __name__ == "__main__":
    sys.exit(main())
