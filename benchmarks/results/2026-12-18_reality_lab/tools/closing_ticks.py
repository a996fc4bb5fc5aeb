"""Per-tick print (every 20 ms from T0) of a human-to-robot episode during reach, grasp and
take-load: the person's felt pull and support, the robot's tactile sense, load and hand
force, and the grip point in the object's frame (simulator truth: an offline tool).
Usage: python tools/closing_ticks.py SEED TILT OBJECT T0, e.g. 2220145842 30 bottle 3.7"""

import sys
from pathlib import Path

import numpy as np

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

# the project's examples, wherever this is run from
EXAMPLES = str(Path(__file__).resolve().parents[4] / "examples")


class View:
    def start(self, ep, rec):
        self.ep = ep

    def close(self):
        pass

    def sample(self, ep, rec, t):
        a = ep.agents[0]
        path = a.machine.active_path
        if path not in ("grasp", "take_load", "reach"):
            return
        if t < float(sys.argv[4]) or (round(t * 100) % 2):
            return
        io = a.ctx.robot
        tac = io.tactile()
        h = ep.backend.human
        tr = ep.backend.truth
        To = tr.T_base_object()
        Tg = tr.T_base_grip()
        p_obj = np.linalg.inv(To) @ np.r_[Tg[:3, 3], 1]
        pull = float(h._grip_sign * h._f_filt @ h._back) if h._f_filt is not None else 0
        print(
            f"{t:.2f} {path:9s} pull={pull:5.1f} sup={h.support_N:5.1f} hold={h.holding} "
            f"f={tac.fingers} palm={tac.palm} load={io.load_N():5.1f} "
            f"hf={np.round(io.hand_force_N(), 1)} grip_obj={np.round(p_obj[:3] * 1000, 0)}"
        )


seed = int(sys.argv[1])
tilt = sys.argv[2]
obj = sys.argv[3]
sc = load_scenario(EXAMPLES + "/human_to_robot.yaml", [f"object={obj}", f"tilt_deg={tilt}"])
r = run_episode(sc, seed=seed, view=View())
print(r.summary["outcome"])
