"""Human-to-robot handover: one episode of examples/human_to_robot.yaml.

    python examples/human_to_robot.py [--seed N] [--out DIR] [--set key=value ...]

Prints the outcome (judged from the simulator's truth) and, with --out, writes the trace
(trace.jsonl) and the summary (summary.json). Exit code 0 on a successful handover.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from fsm_handover.errors import ConfigError
from fsm_handover.h2r import cli_run

HERE = Path(__file__).resolve().parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default=str(HERE / "human_to_robot.yaml"))
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--set", dest="overrides", action="append", default=[])
    args = ap.parse_args(argv)
    try:
        return cli_run(args.file, args.overrides, args.seed, args.out)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
