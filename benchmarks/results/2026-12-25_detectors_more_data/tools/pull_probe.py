"""The robot-to-robot receiver's PullAway, every 0.1 s: its force estimate and where its hand is.

Usage (the arguments of ``fsm-handover run``)::

    python tools/pull_probe.py run examples/shaft_handover_csi.yaml \\
        --set handover.release_threshold_N=-100 --out /tmp/p

Prints the pull axis at entry, then per 0.1 s whether the pull's trajectory is done, the
dead-zoned force estimate in the end-effector frame and in the base frame [N], the hand's
position in the base frame [m], and the state's outcome when it returns one. The probe only
reads: the state runs unchanged.
"""

from __future__ import annotations

import sys

import numpy as np

from fsm_handover import cli
from fsm_handover.states.motion import current_pose
from fsm_handover.states.receiver import pull_away as pull_mod

_enter, _step = pull_mod.PullAway.on_enter, pull_mod.PullAway.step


def on_enter(self, ctx) -> None:
    print(f"pull_away entered t={ctx.t_s:.2f} z_e (base) {np.round(current_pose(ctx)[:3, 2], 3)}")
    _enter(self, ctx)


def step(self, ctx):
    out = _step(self, ctx)
    if int(round(ctx.t_s * 1000)) % 100 == 0 or out:
        p = current_pose(ctx)[:3, 3]
        print(f"t={ctx.t_s:.2f} done={int(ctx.control.trajectory_done)} "
              f"f_ee={np.round(ctx.control.wrench_ee[:3], 2).tolist()} "
              f"f_base={np.round(ctx.control.wrench_base[:3], 2).tolist()} "
              f"p={np.round(p, 3).tolist()} {out or ''}")
    return out


pull_mod.PullAway.on_enter, pull_mod.PullAway.step = on_enter, step

if __name__ == "__main__":
    sys.exit(cli.main(sys.argv[1:]))
