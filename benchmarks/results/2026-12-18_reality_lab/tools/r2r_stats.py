"""Robot-to-robot campaign figures from a trials.jsonl: outcomes, drops, true internal force,
the observer's error (median of the per-trial medians / of the per-trial p95), and the
giver's hold noise. Usage: python tools/r2r_stats.py DIR/trials.jsonl"""

import json
import statistics as st
import sys

rs = [json.loads(line) for line in open(sys.argv[1])]
print(len(rs), {o: sum(r["outcome"] == o for r in rs) for o in sorted({r["outcome"] for r in rs})})
print(
    "drops",
    sum(bool(r.get("object_dropped")) for r in rs),
    "premature",
    sum(r["outcome"] == "premature_release" for r in rs),
)
ti = [
    r["true_peak_internal_force_N"] for r in rs if r.get("true_peak_internal_force_N") is not None
]
print(f"true internal peak max {max(ti):.2f} median {st.median(ti):.2f}")
for a in ("giver", "receiver"):
    m = [
        r["observer_force_error_N"][a]["median"]
        for r in rs
        if r["observer_force_error_N"][a]["median"] is not None
    ]
    p = [
        r["observer_force_error_N"][a]["p95"]
        for r in rs
        if r["observer_force_error_N"][a]["p95"] is not None
    ]
    if m:
        print(a, f"obs err median of medians {st.median(m):.2f}, median of p95 {st.median(p):.2f}")
hn = [r["giver_hold_noise_N"] for r in rs if r.get("giver_hold_noise_N") is not None]
if hn:
    print(f"giver_hold_noise_N max {max(hn):.3f} median {st.median(hn):.3f}")
