"""The physics step's cost at moments of the main job, per engine setting; prints one line per
moment and a JSON object last.

Usage::

    python tools/step_cost.py [STEP ...]      # default: 3000 14000 23000

Runs the README's main job (CSI example, seed 1); at each given physics step it saves the
pybullet state and, for each setting below, restores it, applies the setting, and times 200
steps (no control in between: the contacts of that moment, held torques cleared), best of 3
[us per step]; also ``collision-only`` (200 ``performCollisionDetection`` calls). Then the
state is restored and the episode goes on with the defaults. ``contacts``: the world's contact
points at that step. A probe, not a benchmark: the other core's load moves its figures.
"""

from __future__ import annotations

import json
import sys
import time
import warnings

import pybullet as p

CONFIGS = [("it1", {"numSolverIterations": 1}), ("default", {}),
           ("it25", {"numSolverIterations": 25}), ("it10", {"numSolverIterations": 10}),
           ("res1e-4", {"solverResidualThreshold": 1e-4}), ("cone0", {"enableConeFriction": 0}),
           ("it10+cone0", {"numSolverIterations": 10, "enableConeFriction": 0})]
DEFAULTS = {"numSolverIterations": 50, "solverResidualThreshold": 1e-7, "enableConeFriction": 1,
            "deterministicOverlappingPairs": 1}


def main() -> int:
    warnings.filterwarnings("ignore")
    import fsm_handover.sim_backends.pybullet_backend as pb
    from fsm_handover import load_scenario, run_episode

    at = [int(a) for a in sys.argv[1:]] or [3000, 14000, 23000]
    orig = p.stepSimulation
    n = [0]
    out = {}

    def timed(cid, fn) -> float:
        t0 = time.perf_counter()
        for _ in range(200):
            fn(physicsClientId=cid)
        return (time.perf_counter() - t0) / 200 * 1e6

    def step(*a, **k):
        cid = k.get("physicsClientId", 0)
        n[0] += 1
        if n[0] in at:
            sid = p.saveState(physicsClientId=cid)
            row = {"contacts": len(p.getContactPoints(physicsClientId=cid))}
            for name, kw in CONFIGS:
                best = float("inf")
                for _ in range(3):
                    p.restoreState(sid, physicsClientId=cid)
                    p.setPhysicsEngineParameter(physicsClientId=cid, **{**DEFAULTS, **kw})
                    best = min(best, timed(cid, orig))
                row[name] = round(best)
            p.restoreState(sid, physicsClientId=cid)
            row["collision-only"] = round(timed(cid, p.performCollisionDetection))
            p.setPhysicsEngineParameter(physicsClientId=cid, **DEFAULTS)
            p.restoreState(sid, physicsClientId=cid)
            out[n[0]] = row
            print(f"step {n[0]}: {row}", file=sys.stderr, flush=True)
        return orig(*a, **k)

    pb.p.stepSimulation = step
    root = __import__("pathlib").Path(pb.__file__).resolve().parents[1]
    s = run_episode(load_scenario(root / "examples" / "shaft_handover_csi.yaml")).summary
    print(json.dumps({"outcome": s["outcome"], "us_per_step": out}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
