"""The operating point of a learned detector: precision, recall and F1 at IoU 0.5 against the
score threshold, on a dataset split; the last line printed is one JSON object.

Usage::

    python benchmarks/detector_threshold.py MODEL.onnx DATASET[:SPLIT] [--write-card]

The detector runs once per image at a low threshold (0.05); the detections are then cut at
each threshold of 0.05, 0.10, ..., 0.95, and each class's precision and recall are those at
the end of its VOC AP curve (:mod:`fsm_handover.perception.average_precision`: a detection
is true when it overlaps an unmatched truth of its class by IoU >= 0.5). ``best`` is the
threshold of the highest F1 averaged over the classes (the lowest such threshold on a tie).
``--write-card`` stores it in the model card as ``score_threshold``, the operating point a
scenario's ``perception.detector.score_threshold: null`` (the default) uses. Choose it on a
validation split, not on the held-back set the card reports.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

THRESHOLDS = tuple(round(0.05 * k, 2) for k in range(1, 20))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("dataset", help="DIR or DIR:SPLIT (train, test, all; default test)")
    ap.add_argument("--write-card", action="store_true")
    args = ap.parse_args(argv)

    from fsm_handover.perception.average_precision import mean_average_precision
    from fsm_handover.perception.dataset import dataset_classes, load_split
    from fsm_handover.perception.dnn_detector import (
        kind_of_classes,
        learned_detector,
        model_card,
    )

    root, _, split = args.dataset.partition(":")
    classes = dataset_classes(root)
    det = learned_detector(args.model, kind_of_classes(classes), classes, conf_threshold=0.05)
    items = load_split(root, split or "test")
    dets, truths = [], []
    for it in items:
        dets.append(det.detect(it.load_rgb()))
        truths.append(list(it.truths))
    rows = []
    for t in THRESHOLDS:
        cut = [[d for d in ds if d.score >= t] for ds in dets]
        res = mean_average_precision(cut, truths, classes, 0.5)
        per = {}
        for c, r in res.per_class.items():
            p = float(r.precision[-1]) if r.n_detections else 1.0
            rc = float(r.recall[-1]) if r.n_detections else 0.0
            f1 = 0.0 if p + rc == 0 else 2 * p * rc / (p + rc)
            per[c] = {"precision": round(p, 4), "recall": round(rc, 4), "f1": round(f1, 4)}
        f1_mean = float(np.mean([v["f1"] for v in per.values()]))
        rows.append({"threshold": t, "f1_mean": round(f1_mean, 4), "per_class": per})
    best = max(rows, key=lambda r: (r["f1_mean"], -r["threshold"]))
    print(f"{args.model} on {root} [{split or 'test'}] ({len(items)} images)")
    print(f"{'threshold':>9s} " + " ".join(f"{c + ' P/R':>13s}" for c in classes) + "  mean F1")
    for r in rows:
        cells = " ".join(f"{r['per_class'][c]['precision']:6.3f}/{r['per_class'][c]['recall']:.3f}"
                         for c in classes)
        mark = "  <- best" if r is best else ""
        print(f"{r['threshold']:9.2f} {cells}  {r['f1_mean']:.3f}{mark}")
    if args.write_card:
        card_path = Path(args.model).with_suffix(".json")
        card = model_card(args.model) or {}
        card["score_threshold"] = best["threshold"]
        card["score_threshold_from"] = (f"highest mean F1 at IoU 0.5 on {root} "
                                        f"[{split or 'test'}], {len(items)} images "
                                        "(benchmarks/detector_threshold.py)")
        card_path.write_text(json.dumps(card, indent=2) + "\n")
        print(f"wrote score_threshold {best['threshold']} into {card_path}")
    print(json.dumps({"best": best, "rows": rows, "images": len(items)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
