"""Rerun trials and print, per trial, its outcome now and the grip Grasp concluded on.

Usage (the project's venv; the trial list is JSON lines with ``seed`` and ``params``, as a
campaign's ``trials.jsonl`` has them; the trailing arguments are ``--set`` overrides)::

    python tools/grip_at_grasp.py SCENARIO.yaml tools/drop_seeds.jsonl object=bottle [K=V ...]

Environment: ``SEEK_M`` replaces every Reach's ``seek_m`` (before ``states.reach_seek_m``
existed). Each line: ``was`` (the list's outcome), ``now``, ``failure``, ``release`` (why
the person let go), ``grasp`` (time, fingers, palm, grip pad, links touching at
``grasped``), and over TakeLoad the fewest fingers touching and the ticks without the palm.
"""
import json
import os
import sys

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario
from fsm_handover.states.h2r import reach as _reach
from fsm_handover.states.h2r.grasp import Grasp
from fsm_handover.states.h2r.take_load import TakeLoad

REC: dict = {}

if os.environ.get("SEEK_M"):
    _init = _reach.Reach.__init__

    def _i(self, *a, **k):
        _init(self, *a, **k)
        self.seek_m = float(os.environ["SEEK_M"])

    _reach.Reach.__init__ = _i

_g = Grasp.step


def gstep(self, ctx):
    r = _g(self, ctx)
    if r == "grasped":
        tac = ctx.robot.tactile()
        REC["grasp"] = (round(ctx.t_s, 2), tac.fingers, tac.palm, tac.grip, sorted(tac.links))
    return r


_t = TakeLoad.step


def tstep(self, ctx):
    r = _t(self, ctx)
    tac = ctx.robot.tactile()
    REC["tl_min_fingers"] = min(REC.get("tl_min_fingers", 9), tac.fingers)
    REC["tl_nopalm"] = REC.get("tl_nopalm", 0) + int(not tac.palm)
    REC["tl_ticks"] = REC.get("tl_ticks", 0) + 1
    return r


Grasp.step, TakeLoad.step = gstep, tstep

if __name__ == "__main__":
    yaml, path, extra = sys.argv[1], sys.argv[2], sys.argv[3:]
    for line in open(path):
        tr = json.loads(line)
        sets = list(extra) + [f"{k}={v}" for k, v in tr.get("params", {}).items()]
        REC.clear()
        s = run_episode(load_scenario(yaml, sets), seed=tr["seed"]).summary
        print(json.dumps({"seed": tr["seed"], "params": tr.get("params"),
                          "was": tr.get("outcome"), "now": s["outcome"],
                          "failure": s.get("failure"), "release": s.get("human_release"),
                          **REC}), flush=True)
