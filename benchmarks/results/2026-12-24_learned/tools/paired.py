"""Two human-to-robot campaigns on the same seeds, trial by trial.

Usage: python tools/paired.py NEW/trials.jsonl OLD/trials.jsonl

Pairs trials by (sweep parameters, seed) and prints how many succeed in both, only in NEW,
only in OLD, in neither (and the unpaired count), each trial that fails in either with both
outcomes, and NEW's median time to grasp and observer error (median of the per-trial
medians / of the per-trial p95 of the receiver's error against the true force).
"""

from __future__ import annotations

import json
import statistics
import sys


def load(path: str) -> dict:
    out = {}
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            d = json.loads(line)
            out[(json.dumps(d.get("params"), sort_keys=True), d["seed"])] = d
    return out


def main(new_path: str, old_path: str) -> None:
    new, old = load(new_path), load(old_path)
    counts = {"both": 0, "only new": 0, "only old": 0, "neither": 0, "unpaired": 0}
    for key, d in new.items():
        if key not in old:
            counts["unpaired"] += 1
            continue
        s1, s0 = d["outcome"] == "success", old[key]["outcome"] == "success"
        counts[{(True, True): "both", (True, False): "only new", (False, True): "only old",
                (False, False): "neither"}[(s1, s0)]] += 1
        if not (s1 and s0):
            print(f"  {key[0]} seed {key[1]}: new {d['outcome']} ({d.get('failure')}), "
                  f"old {old[key]['outcome']} ({old[key].get('failure')})")
    print(counts)
    ttg = [d["time_to_grasp_s"] for d in new.values() if d.get("time_to_grasp_s") is not None]
    err = [d["observer_force_error_N"]["receiver"] for d in new.values()
           if (d.get("observer_force_error_N") or {}).get("receiver")]
    print(f"new: median time to grasp {statistics.median(ttg):.2f} s; observer error "
          f"{statistics.median(e['median'] for e in err):.2f} / "
          f"{statistics.median(e['p95'] for e in err):.2f} N")


if __name__ == "__main__":
    main(*sys.argv[1:3])
