"""The spread of a detector's mAP@0.5 over random small subsets of a dataset split: what a CI
test on a handful of fresh images can hold it to. The last line printed is one JSON object.

Usage::

    python tools/subsets.py MODEL.onnx DATASET[:SPLIT] [--size 8] [--n 300] [--seed 0]

The detector runs once per image (threshold 0.05, as eval-detector scores AP); ``n`` subsets
of ``size`` images are drawn without replacement within each (seeded), and the mAP@0.5 of
each is computed (fsm_handover.perception.average_precision). Prints the whole split's mAP
and the subsets' min, 1st and 5th percentile and median.
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model")
    ap.add_argument("dataset")
    ap.add_argument("--size", type=int, default=8)
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()

    from fsm_handover.perception.average_precision import mean_average_precision
    from fsm_handover.perception.dataset import dataset_classes, load_split
    from fsm_handover.perception.dnn_detector import kind_of_classes, learned_detector

    root, _, split = args.dataset.partition(":")
    classes = dataset_classes(root)
    det = learned_detector(args.model, kind_of_classes(classes), classes, conf_threshold=0.05)
    items = load_split(root, split or "test")
    dets = [det.detect(it.load_rgb()) for it in items]
    truths = [list(it.truths) for it in items]
    whole = mean_average_precision(dets, truths, classes, 0.5).map
    rng = np.random.default_rng(args.seed)
    maps = []
    for _ in range(args.n):
        idx = rng.choice(len(items), size=args.size, replace=False)
        maps.append(mean_average_precision([dets[i] for i in idx], [truths[i] for i in idx],
                                           classes, 0.5).map)
    a = np.asarray(maps)
    print(json.dumps({"map": round(float(whole), 4), "images": len(items), "subsets": args.n,
                      "subset_size": args.size, "subset_min": round(float(a.min()), 4),
                      "subset_p1": round(float(np.percentile(a, 1)), 4),
                      "subset_p5": round(float(np.percentile(a, 5)), 4),
                      "subset_median": round(float(np.median(a)), 4)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
