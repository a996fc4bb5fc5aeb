"""The human-to-robot Grasp state, every 10 ms: what the hand feels and what the person feels.

Usage (the arguments of ``fsm-handover run``)::

    python tools/grasp_timeline.py run examples/human_to_robot.yaml --seed 233227757 \\
        --set object=bottle --set tilt_deg=30 --out /tmp/g

One line per 10 ms of the receiver's ``grasp`` state: its tactile reading (fingers, palm,
pad grip, arm link), the hand's force estimate ``hand_force_N()`` [N], and from the
simulator's truth (an offline view: its latest update) the pull on
the person's grip along its withdraw direction [N], the support it gives the object [N] and
its phase (after it let go: ``withdraw:<reason>``). The probe only reads: the states' steps
run unchanged.
"""

from __future__ import annotations

import sys

import numpy as np

from fsm_handover import cli
from fsm_handover.sim_backends import human as human_mod
from fsm_handover.states.h2r import grasp as grasp_mod

LATEST: list[tuple[float, float, str]] = [(float("nan"), float("nan"), "?")]
_update = human_mod.SimulatedHuman.update
_step = grasp_mod.Grasp.step


def update(self, t: float) -> None:
    _update(self, t)
    if self.t_released_s is not None:
        LATEST[0] = (0.0, 0.0, f"{self._state}:{self.release_reason}")
    elif getattr(self, "_f_filt", None) is not None:
        pull = float(self._grip_sign * self._f_filt @ self._back)
        LATEST[0] = (pull, float(self.support_N), self._state)


def step(self, ctx):
    out = _step(self, ctx)
    if int(round(ctx.t_s * 1000)) % 10 == 0 or out:
        tac = ctx.robot.tactile()
        pull, support, phase = LATEST[0]
        f = np.round(ctx.robot.hand_force_N(), 1)
        print(f"t={ctx.t_s:.3f} fingers={tac.fingers} palm={int(tac.palm)} "
              f"grip={int(tac.grip)} arm={int(tac.arm)} hand_force_N={f.tolist()} "
              f"person_pull_N={pull:.1f} support_N={support:.1f} {phase} {out or ''}")
    return out


human_mod.SimulatedHuman.update = update
grasp_mod.Grasp.step = step

if __name__ == "__main__":
    sys.exit(cli.main(sys.argv[1:]))
