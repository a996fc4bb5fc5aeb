"""The README's main job against the bare two-arm loop, in one sitting; the last line printed
is one JSON object.

Usage::

    python benchmarks/episode_speed.py             # 2 rounds
    python benchmarks/episode_speed.py --rounds 3
    python benchmarks/episode_speed.py --quick     # a smoke run (short episode, few ticks)
    python benchmarks/episode_speed.py --render-as-before   # also the episode rendered as
                                                            # before (every frame, full size)
    python benchmarks/episode_speed.py --unculled   # also the episode with every link drawn

Each round measures, back to back in this process, ``rtf_two_robots`` exactly as
``benchmarks/control_tick.py`` prints it (the fastest of 15 runs of 2000 ticks of both arms
under full control, no rendering) and one episode of the README's main job
(``examples/shaft_handover_csi.yaml``, its seed), whose ``rtf`` is simulated over wall time
of the whole episode and whose ``profile_s`` splits that wall time. Keys: ``rounds`` (per
round: ``rtf_two_robots``, ``rtf``, ``ratio`` = rtf / rtf_two_robots, ``wall_s``,
``profile_s``, ``frames_rendered``, ``outcome``; with ``--render-as-before`` also
``before``: the same figures of the episode with the receiver's ``wait_marker`` reading
every frame of its camera at full size, as it did before the search was made cheaper; with
``--unculled`` also ``unculled``: the episode with TinyRenderer drawing every link, as before
the frustum culling of ``sim_backends/render_cull.py``, whose images are the same) and
``median`` of ``rtf``, ``rtf_two_robots`` and ``ratio`` over the rounds. The machine is
shared: compare figures only within one sitting.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent


def _episode(sc, rtf_bare: float, patch: tuple | None = None) -> dict:
    """One episode's figures; ``patch`` = (class, attribute, value) set for that episode."""
    from fsm_handover import run_episode

    if patch is not None:
        cls, attr, value = patch
        saved = getattr(cls, attr)
        setattr(cls, attr, value)
    try:
        s = run_episode(sc).summary
    finally:
        if patch is not None:
            setattr(cls, attr, saved)
    return {"rtf": s["rtf"], "ratio": round(s["rtf"] / rtf_bare, 3), "wall_s": s["wall_s"],
            "profile_s": s["profile_s"], "frames_rendered": s["frames_rendered"],
            "outcome": s["outcome"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--render-as-before", action="store_true",
                    help="also run the episode with wait_marker reading every full frame")
    ap.add_argument("--unculled", action="store_true",
                    help="also run the episode without the renderer's frustum culling")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(HERE))
    import control_tick as ct

    from fsm_handover import load_scenario
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

    overrides = ["episode_timeout_s=3"] if args.quick else []
    sc = load_scenario(HERE.parent / "examples" / "shaft_handover_csi.yaml", overrides)
    ticks, repeat = (200, 2) if args.quick else (2000, 15)
    warnings.filterwarnings("ignore")
    rounds = []
    for i in range(args.rounds):
        backend = PybulletBackend(ct.make_cell())
        try:
            loop = ct.Loop(backend)
            loop.start()
            rtf_bare = ct.bench_rtf(loop, ticks, repeat)
        finally:
            backend.close()
        row = {"rtf_two_robots": round(rtf_bare, 3), **_episode(sc, rtf_bare)}
        if args.render_as_before:
            from fsm_handover.states.camera_use import CameraUse
            from fsm_handover.states.receiver.wait_stable_marker import WaitStableMarker

            row["before"] = _episode(sc, rtf_bare, (WaitStableMarker, "camera_use",
                                                    CameraUse("wrist")))
        if args.unculled:
            from fsm_handover.sim_backends.pybullet_camera import PybulletCamera

            row["unculled"] = _episode(sc, rtf_bare, (PybulletCamera, "cull", False))
        rounds.append(row)
        print(f"round {i + 1}: {json.dumps(row)}", file=sys.stderr)
    out = {"rounds": rounds, "median": {
        k: round(statistics.median(r[k] for r in rounds), 3)
        for k in ("rtf", "rtf_two_robots", "ratio")},
        "stat": {"rtf_two_robots": f"max of {repeat} runs of {ticks} ticks (control_tick.py)",
                 "rtf": "one whole episode per round"}}
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
