"""Rerun trials up to the Reach's choice of goal and print each candidate's rollout.

Usage (the project's venv; JSON lines with ``seed``, ``params`` and ``outcome``, as in a
campaign's ``trials.jsonl``; trailing arguments are ``--set`` overrides)::

    python tools/reach_fallback.py TRIALS.jsonl SCENARIO.yaml [K=V ...]

Each line: seed, params, the listed outcome, how many candidates were tried and, per
candidate, (ok, legs done, the last leg's error [m]) of the rollout on the robot's model
(:meth:`~fsm_handover.states.h2r.agent.ReceiverAgent.preview_reach`). No ``1`` in the first
place: no candidate arrived, and the Reach took the one that got farthest.
"""
import json
import sys

import fsm_handover.states.h2r.agent as agent_mod
from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

LOG: list = []


class Stop(Exception):
    pass


class View:
    """Stops the episode once the Reach has chosen its goal."""

    def start(self, ep, rec):
        self.ep = ep

    def sample(self, ep, rec, t):
        for a in ep.agents:
            if "goal" in a.ctx.blackboard:
                raise Stop(a.ctx.blackboard.get("reach_candidates_tried"))

    def close(self):
        pass


_preview = agent_mod.ReceiverAgent.preview_reach


def preview(self, *a, **k):
    r = _preview(self, *a, **k)
    LOG.append((int(bool(r.ok)), r.legs_done, round(r.err_m, 4)))
    return r


agent_mod.ReceiverAgent.preview_reach = preview

if __name__ == "__main__":
    path, yaml, extra = sys.argv[1], sys.argv[2], sys.argv[3:]
    for line in open(path):
        tr = json.loads(line)
        sets = list(extra) + [f"{k}={v}" for k, v in tr.get("params", {}).items()]
        LOG.clear()
        try:
            run_episode(load_scenario(yaml, sets), seed=tr["seed"], view=View())
            res = "no reach"
        except Stop as s:
            res = f"tried {s.args[0]} {LOG}"
        print(tr["seed"], tr.get("params"), tr["outcome"], res, flush=True)
