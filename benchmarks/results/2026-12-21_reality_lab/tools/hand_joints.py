"""Every 50 ms of a human-to-robot episode's grasp: the Allegro hand joint that turns fastest,
its speed, and the 16 joint positions (the hand's encoders). Usage:
python tools/hand_joints.py SEED [KEY=VALUE ...], e.g. 233227757 controllers.hand_force_limit_Nm=0.2
(the bottle of examples/human_to_robot.yaml; with the patch ../../2026-12-18_reality_lab/tools/
two_stage_close.patch applied, controllers.hand_preload_Nm=0.2 too)."""

import sys
from pathlib import Path

import numpy as np

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

# the project's examples, wherever this is run from
EXAMPLES = str(Path(__file__).resolve().parents[4] / "examples")


class View:
    def start(self, ep, rec):
        pass

    def close(self):
        pass

    def sample(self, ep, rec, t):
        a = ep.agents[0]
        if a.machine.active_path != "grasp" or round(t * 100) % 5:
            return
        q, dq = a.ctx.robot.robot.gripper.read()
        k = int(np.argmax(np.abs(dq)))
        print(f"{t:.2f} fastest joint {k}: {dq[k]:.1f} rad/s  q={np.round(q, 2)}", flush=True)


sc = load_scenario(EXAMPLES + "/human_to_robot.yaml", ["object=bottle", *sys.argv[2:]])
print(run_episode(sc, seed=int(sys.argv[1]), view=View()).summary["outcome"])
