"""Plot a detector's training curve from the log train-detector writes beside the model.

Usage::

    python tools/curve.py MODEL.log.jsonl OUT.png --title "shaft_r2r_yolo: training curve"

Left axis: the epoch's mean loss; right axis: the validation mAP@0.5 where it was measured.
"""

from __future__ import annotations

import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("out")
    ap.add_argument("--title", default="training curve")
    args = ap.parse_args()
    rows = [json.loads(line) for line in open(args.log, encoding="utf-8") if line.strip()]
    rows = [r for r in rows if "epoch" in r]
    fig, ax = plt.subplots(figsize=(4.8, 2.7), dpi=100)
    ax.plot([r["epoch"] for r in rows], [r["loss"] for r in rows], color="mediumblue")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss", color="mediumblue")
    ax2 = ax.twinx()
    val = [r for r in rows if "val_map50" in r]
    ax2.plot([r["epoch"] for r in val], [r["val_map50"] for r in val], ".-", color="red")
    ax2.set_ylim(0.0, 1.0)
    ax2.set_ylabel("validation mAP@0.5", color="red")
    ax.set_title(args.title, fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
