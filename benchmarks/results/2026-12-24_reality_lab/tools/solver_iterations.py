"""The README's main job with pybullet's solver iterations overridden, for the #13 analysis.

Usage, from the repository root::

    python benchmarks/results/2026-12-24_reality_lab/tools/solver_iterations.py N

Patches ``numSolverIterations`` to ``N`` wherever the cell sets it, times every
``stepSimulation`` call, runs ``fsm-handover run examples/shaft_handover_csi.yaml`` into
``runs/solver_iterations_N`` and prints one line: N, the exit code, the outcome, the wall
time of the whole run [s], the total and the mean time in ``stepSimulation`` [s, µs] and the
episode's ``profile_s``. One run per call: compare figures of one sitting only.
"""

import json
import sys
import time

import pybullet as p

N = int(sys.argv[1])
_set_params = p.setPhysicsEngineParameter


def _with_iterations(*args, **kwargs):
    if "numSolverIterations" in kwargs:
        kwargs["numSolverIterations"] = N
    return _set_params(*args, **kwargs)


_step = p.stepSimulation
acc = [0.0, 0]


def _timed_step(*args, **kwargs):
    t = time.perf_counter()
    out = _step(*args, **kwargs)
    acc[0] += time.perf_counter() - t
    acc[1] += 1
    return out


p.setPhysicsEngineParameter = _with_iterations
p.stepSimulation = _timed_step

from fsm_handover.cli import main  # noqa: E402  (after the patches)

out = f"runs/solver_iterations_{N}"
t0 = time.perf_counter()
rc = main(["run", "examples/shaft_handover_csi.yaml", "--out", out])
wall = time.perf_counter() - t0
s = json.load(open(f"{out}/summary.json"))
print("ITERS", N, "rc", rc, "outcome", s.get("outcome"), "wall", round(wall, 1),
      "step_total", round(acc[0], 2), "us/step", round(1e6 * acc[0] / max(acc[1], 1)),
      "profile", s.get("profile_s"))
