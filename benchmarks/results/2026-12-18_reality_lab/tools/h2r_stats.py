"""Human-to-robot campaign figures per group from trials.jsonl files: success with its
Wilson 95 % interval, outcomes, trials touching the person, and why the person let go.
Usage: python tools/h2r_stats.py DIR/trials.jsonl [...]"""

import collections
import json
import sys

from fsm_handover.stats import wilson_interval

for f in sys.argv[1:]:
    rs = [json.loads(line) for line in open(f)]
    groups = collections.OrderedDict()
    for r in rs:
        key = " ".join(f"{k}={v}" for k, v in r.get("params", {}).items()) or "all"
        groups.setdefault(key, []).append(r)
    print(f, len(rs), "let go:", dict(collections.Counter(r["human_release"] for r in rs)))
    for k, v in groups.items():
        n, s = len(v), sum(r["outcome"] == "success" for r in v)
        lo, hi = wilson_interval(s, n)
        oc = collections.Counter(r["outcome"] for r in v)
        hc = sum(bool(r.get("human_contacts")) for r in v)
        print(
            f"  {k:40s} {s}/{n} ({100 * lo:.0f}-{100 * hi:.0f} %) {dict(oc)} "
            f"human_contact_trials={hc}"
        )
