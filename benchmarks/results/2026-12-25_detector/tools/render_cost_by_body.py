"""What a TinyRenderer frame of the robot-to-robot cell costs with and without the arms in
the world; the last line printed is one JSON object.

Usage::

    python tools/render_cost_by_body.py

The default cell (CellConfig()), one fixed view over the box; best of 5 renders [ms] at
640x480, 320x240 and 160x120 with everything, then with the receiver removed, then with both
arms removed. No culling here (raw ``getCameraImage``): this is what the culling works on.
"""

from __future__ import annotations

import json
import time
import warnings

import pybullet as p


def main() -> int:
    warnings.filterwarnings("ignore")
    from fsm_handover.sim_backends.cell_config import CellConfig
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

    b = PybulletBackend(CellConfig())
    cid = b.client_id
    view = p.computeViewMatrix([0.3, 0.3, 0.8], [0.4, 0.35, 0.0], [0, 1, 0])
    proj = p.computeProjectionMatrixFOV(60, 4 / 3, 0.05, 5)

    def best_ms(w: int, h: int) -> float:
        ts = []
        for _ in range(6):
            t0 = time.perf_counter()
            p.getCameraImage(w, h, viewMatrix=view, projectionMatrix=proj,
                             renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK,
                             shadow=0, physicsClientId=cid)
            ts.append(time.perf_counter() - t0)
        return round(1e3 * min(ts[1:]), 1)

    sizes = ((640, 480), (320, 240), (160, 120))
    out = {"all": {f"{w}x{h}": best_ms(w, h) for w, h in sizes}}
    p.removeBody(b.body("receiver").uid, physicsClientId=cid)
    out["without_receiver"] = {f"{w}x{h}": best_ms(w, h) for w, h in sizes}
    p.removeBody(b.body("giver").uid, physicsClientId=cid)
    out["without_arms"] = {f"{w}x{h}": best_ms(w, h) for w, h in sizes}
    b.close()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
