"""The scatter of the giver's force estimate f_x in the first 0.5 s of its hold (after the
re-estimation), raw and dead-zoned, on CSI seed 3767400454, per torque-noise value (`lab`
for the profile's own). Offline tool: it reads the giver's controller status.
Usage: python tools/hold_noise.py lab 0.4 1.6 3.2 6.4"""

import sys
from pathlib import Path

import numpy as np

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

# the project's examples, wherever this is run from
EXAMPLES = str(Path(__file__).resolve().parents[4] / "examples")


class View:
    def start(self, ep, rec):
        self.raw = []
        self.dz = []
        self.t_hold = None

    def close(self):
        pass

    def sample(self, ep, rec, t):
        g = [a for a in ep.agents if a.ctx.agent == "giver"][0]
        if g.machine.active_path != "hold":
            return
        c = g.ctx.control
        if c.observer.calibrating:
            return
        if self.t_hold is None:
            self.t_hold = t
        if t - self.t_hold < 0.5:
            self.raw.append(float(c.status.observer.wrench_ee_raw[0]))
            self.dz.append(float(c.wrench_ee[0]))


for n in sys.argv[1:]:
    sets = ["episode_timeout_s=16"] + ([f"reality.torque_noise_Nm={n}"] if n != "lab" else [])
    sc = load_scenario(EXAMPLES + "/shaft_handover_csi.yaml", sets)
    v = View()
    run_episode(sc, seed=3767400454, view=v)
    r = np.array(v.raw)
    d = np.array(v.dz)
    print(
        n,
        len(r),
        f"raw mean {r.mean():.2f} std {r.std():.2f} min {r.min():.2f} | "
        f"dz std {d.std():.2f} frac<-3 {(d < -3).mean():.3f}",
        flush=True,
    )
