"""How much the receiver's grip narrowed during its pull (robot-to-robot runs): the gripper
width at the start of `pull_away`, its smallest value before the giver's release and over
the whole pull [mm]. Usage: python tools/grip_narrowing.py RUN/trace.jsonl, where RUN comes
from `fsm-handover run examples/shaft_handover_cse.yaml --seed S --out RUN`."""

import json
import sys

rows = [json.loads(line) for line in open(sys.argv[1])]
rec = [r for r in rows if r["type"] == "transition" and r["agent"] == "receiver"]
t0 = next(r["t_s"] for r in rec if r["target"] == "pull_away")
t1 = next(r["t_s"] for r in rec if r["source"] == "pull_away")
released = [r["t_s"] for r in rows if r["type"] == "transition" and r["agent"] == "giver"
            and r["target"] == "release"]
t_rel = released[0] if released else float("inf")
w = [(r["t_s"], r["value"]) for r in rows if r["type"] == "signal"
     and r["name"] == "gripper_width_m" and r["agent"] == "receiver" and t0 <= r["t_s"] <= t1]
w0 = w[0][1]
before = [v for t, v in w if t < t_rel]
print(f"width at the pull's start {w0 * 1e3:.2f} mm; narrowed before the giver's release "
      f"{(w0 - min(before)) * 1e3:.2f} mm, over the pull {(w0 - min(v for _, v in w)) * 1e3:.2f} mm"
      f"; pull {t0:.2f}-{t1:.2f} s, giver's release {t_rel:.2f} s")
