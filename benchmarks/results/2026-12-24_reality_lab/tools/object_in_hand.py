"""Print, every 10 ms of a human-to-robot episode within [T0, T1], where the object is in the
receiver's hand and who pushes it: a diagnosis tool (it reads the simulator's truth, offline).

Usage (the project's venv, from the repository root)::

    python benchmarks/results/2026-12-24_reality_lab/tools/object_in_hand.py \
        SEED T0 T1 [KEY=VALUE ...]

Columns: simulated time, the receiver's active state, the object's centre in the grip frame
[mm] (``rel_mm``), the object's axis in the grip frame, the true force of the robot and of the
person on the object [N] (10 ms means), the load the receiver estimates [N] and the robot links
touching the object with their normal forces [N].
"""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pybullet as p

from fsm_handover import load_scenario, run_episode
from fsm_handover.scenarios.h2r import H2REpisode


def main(argv: list[str]) -> int:
    seed, t0, t1, overrides = int(argv[0]), float(argv[1]), float(argv[2]), argv[3:]
    warnings.filterwarnings("ignore")
    sc = load_scenario("examples/human_to_robot.yaml", overrides)
    observe = H2REpisode.observe
    n = [0]

    def traced(self: H2REpisode, t_s: float) -> None:
        observe(self, t_s)
        n[0] += 1
        if not (t0 <= t_s <= t1) or n[0] % 10:
            return
        tr, cid = self.backend.truth, self.backend.client_id
        obj, robot = self._uid["object"], self._uid["robot"]
        pos, quat = p.getBasePositionAndOrientation(obj, physicsClientId=cid)
        io = self.receiver.ctx.robot
        T = io.grip_pose()  # base frame, from the receiver's own model
        links: dict[str, float] = {}
        for c in tr.raw_contacts():
            if (c[1], c[2]) in ((robot, obj), (obj, robot)):
                name = tr.robot_link_name(c[3] if c[1] == robot else c[4])
                links[name] = links.get(name, 0.0) + c[9]
        T_base_world = np.linalg.inv(self.backend.T_world_robot_base)
        p_base = (T_base_world @ np.r_[pos, 1.0])[:3]
        rel = T[:3, :3].T @ (p_base - T[:3, 3])
        axis = T[:3, :3].T @ (T_base_world[:3, :3]
                              @ np.array(p.getMatrixFromQuaternion(quat)).reshape(3, 3)[:, 2])
        print(f"{t_s:.3f} {self.receiver.machine.active_path:12s} rel_mm={np.round(rel * 1e3, 1)} "
              f"axis={np.round(axis, 2)} robot_N={np.round(self.true_on_object_N['robot'], 1)} "
              f"person_N={np.round(self.true_on_object_N['human'], 1)} "
              f"load_est_N={io.load_N():.1f} links={ {k: round(v, 1) for k, v in links.items()} }")

    H2REpisode.observe = traced
    s = run_episode(sc, seed=seed).summary
    print(s["outcome"], s.get("failure"), s["events"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
