"""Timing of the control stack and of the pybullet cell; the last line printed is one JSON object.

Usage::

    python benchmarks/control_tick.py            # full run (about 40 s on 2 cores)
    python benchmarks/control_tick.py --quick    # tiny repetition counts (a smoke test)

(``CONTROL_TICK_QUICK=1`` in the environment is the same as ``--quick``.)

Keys of the JSON object. The components, ``tick_per_robot_us``, ``rtf_two_robots`` and
``render_ms`` are measured in several repetitions and the least disturbed one is reported
(as :mod:`timeit` does): another process on the machine only ever adds time, so the best
repetition is the cost of the computation itself, and it stays put where a median over all
repetitions drifts with the load (on a shared 2-core machine by 10-50 %). Within a
repetition, tick times are medians over its ticks, component times means over many calls.
``tick_in_loop_us``, ``io_us`` and ``step_us`` come from one closed-loop run (medians over
its ticks):

- ``model_us``: :meth:`RobotModel.terms` (FK, both Jacobians, M, C, g) per call [us];
- ``observer_us``: :meth:`MomentumObserver.update` [us];
- ``admittance_us``: :meth:`Admittance.step` (the ODE filter, integrating) [us];
- ``admittance_qp_us``: :meth:`AdmittanceQP.step` with the giver's selection (one rigid
  pattern with equalities) [us];
- ``clik_us``: :meth:`ClikQP.step` per QP solver reached through qpsolvers, plus
  ``daqp_direct`` (``daqp.solve`` called directly, the default) [us];
- ``tick_per_robot_us``: a whole :meth:`AgentController.tick` of one arm (default solver)
  per mode ``rigid`` / ``compliant`` / ``giver``, each with a motion in progress and, in
  the compliant modes, a 6 N test force on the TCP [us]: the joint states and goals the
  giver's controller saw in the closed loop, fed again to a fresh controller (the same
  computation, timed without the physics step in between);
- ``tick_in_loop_us``: the same ticks timed inside the closed loop, where each follows a
  physics step (which evicts the controller's code and data from the caches) [us];
- ``io_us``: ``read`` + ``command_torque`` of one arm [us]; ``step_us``: one physics step
  of the whole cell [us];
- ``rtf_two_robots``: simulated seconds per wall-clock second with both arms under full
  control at 1 kHz (read, tick, command, step; no rendering): the fastest of several
  runs of 2 s of simulated time, each the run's simulated over its wall-clock time;
- ``render_ms``: one wrist-camera frame (``capture``, TinyRenderer) at ``640x480`` and
  ``320x240``, the fastest of several [ms];
- ``stat``: for each figure above, which statistic it is and over how many repetitions
  (e.g. ``"rtf_two_robots": "max of 15 runs of 2000 ticks"``); ``repetitions``: the
  repetition counts themselves.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import platform
import statistics
import sys
import time
import warnings
from collections.abc import Callable

import numpy as np
import qpsolvers

from fsm_handover.controllers import (
    Admittance,
    AdmittanceQP,
    AgentController,
    ClikQP,
    MomentumObserver,
    MotionGoal,
    RobotModel,
    panda_urdf_path,
)
from fsm_handover.sim_backends.cell_config import CameraConfig, CellConfig, RobotConfig
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

TCP = "panda_hand_tcp"
_pc = time.perf_counter


def best_us(fn: Callable[[], object], number: int, repeat: int) -> float:
    """Lowest over ``repeat`` runs of the mean time of ``number`` calls of ``fn`` [us]."""
    fn()
    runs = []
    for _ in range(repeat):
        t0 = _pc()
        for _ in range(number):
            fn()
        runs.append((_pc() - t0) / number)
    return 1e6 * min(runs)


def make_cell() -> CellConfig:
    """The default cell; giver's camera 640x480, receiver's 320x240."""
    base = CellConfig()
    cams = {"giver": CameraConfig(), "receiver": CameraConfig(width_px=320, height_px=240)}
    robots = {
        name: RobotConfig(
            r.base_xyz_m, r.base_rpy_rad, r.q0_rad, r.gripper_width0_m, camera=cams[name]
        )
        for name, r in (("giver", base.giver), ("receiver", base.receiver))
    }
    return CellConfig(**robots)


class Loop:
    """Both arms under their own AgentController; ``tick()`` is one 1 kHz period.

    The first arm's joint states and goals are recorded (``record``, ``events``), so that
    :func:`replay_ticks` can feed the very same sequence to a fresh controller.
    """

    def __init__(self, backend: PybulletBackend) -> None:
        self.b = backend
        self.names = backend.robot_names
        self.robots = [backend.robot(n) for n in self.names]
        self.acs = [AgentController.for_panda() for _ in self.names]
        self.T0 = [None] * len(self.names)
        self.record: list = []  # JointState of arm 0 at every tick
        self.events: dict[int, MotionGoal] = {}  # tick index -> goal given to arm 0

    def set_goal(self, i: int, goal: MotionGoal) -> None:
        if i == 0:
            self.events[len(self.record)] = goal
        self.acs[i].set_goal(goal)

    def tick(self, timed: int | None = None, out: list[float] | None = None) -> None:
        for i, (r, ac) in enumerate(zip(self.robots, self.acs, strict=True)):
            js = r.read()
            if i == 0:
                self.record.append(js)
            if i == timed:
                t0 = _pc()
                tau = ac.tick(js)
                out.append(_pc() - t0)
            else:
                tau = ac.tick(js)
            r.command_torque(tau)
        self.b.step()

    def tick_parts(self, parts: dict[str, list[float]]) -> None:
        """One tick timing its parts: first arm's read + command (``io``), the ``step``."""
        for i, (r, ac) in enumerate(zip(self.robots, self.acs, strict=True)):
            t0 = _pc()
            js = r.read()
            t1 = _pc()
            if i == 0:
                self.record.append(js)
            tau = ac.tick(js)
            t2 = _pc()
            r.command_torque(tau)
            t3 = _pc()
            if i == 0:
                parts["io"].append(t1 - t0 + t3 - t2)
        t0 = _pc()
        self.b.step()
        parts["step"].append(_pc() - t0)

    def run(self, n: int, timed: int | None = None, out: list[float] | None = None) -> None:
        for _ in range(n):
            self.tick(timed, out)

    def start(self) -> None:
        self.run(20)
        self.T0 = [ac.status.T_plan.copy() for ac in self.acs]

    def goal(self, i: int, dy_m: float, mode: str, S=(0.0,) * 6) -> MotionGoal:
        T = self.T0[i].copy()
        T[1, 3] += dy_m
        return MotionGoal(T, S=S, mode=mode, v_max_mps=0.25, a_max_mps2=1.0)


MODES = {
    # label: (mode, S, test force on the TCP in ee axes [N] or None)
    "rigid": ("rigid", (0.0,) * 6, None),
    "compliant": ("compliant", (1.0, 1.0, 1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -6.0)),
    "giver": ("giver", (0.0,) * 6, (-6.0, 0.0, 0.0)),
}


def run_modes(loop: Loop, n_ticks: int) -> tuple[dict[str, float], dict[str, tuple[int, int]]]:
    """Arm 0 in each mode for ``n_ticks`` ticks, moving back and forth 0.1 m.

    Returns the median tick time of arm 0's controller inside the closed loop per mode
    [us] and each mode's span of ticks in ``loop.record``.
    """
    b, i = loop.b, 0
    out: dict[str, float] = {}
    spans: dict[str, tuple[int, int]] = {}
    sign = 1.0
    for label, (mode, S, f_ee) in MODES.items():
        times: list[float] = []
        first = len(loop.record)
        left = n_ticks
        while left > 0:  # a new goal every 0.5 s, so a trajectory is always being sampled
            loop.set_goal(i, loop.goal(i, 0.05 * sign, mode, S))
            sign = -sign
            if f_ee is not None:
                R = b.truth.ee_pose(loop.names[i], TCP)[:3, :3]
                b.truth.apply_external_force(loop.names[i], TCP, R @ np.array(f_ee))
            chunk = min(left, 500)
            loop.run(chunk, i, times)
            left -= chunk
        b.truth.clear_external_forces()
        skip = min(50, len(times) // 4)  # the mode switch itself
        out[label] = 1e6 * statistics.median(times[skip:])
        spans[label] = (first + skip, len(loop.record))
    loop.set_goal(i, loop.goal(i, 0.0, "rigid"))
    loop.run(300)
    return out, spans


def replay_ticks(loop: Loop, spans: dict[str, tuple[int, int]], repeat: int) -> dict[str, float]:
    """Median tick time per mode [us] of a fresh controller fed arm 0's recorded sequence.

    Same joint states and goals at the same ticks, so the same computation as in the loop
    (the controller is deterministic), without the physics step between ticks. The median
    of each of ``repeat`` replays; the lowest of them.
    """
    best = {label: math.inf for label in spans}
    which: list[list[float] | None] = [None] * len(loop.record)
    for _ in range(repeat):
        times: dict[str, list[float]] = {label: [] for label in spans}
        for label, (a, b) in spans.items():
            which[a:b] = [times[label]] * (b - a)
        ac = AgentController.for_panda()
        for k, js in enumerate(loop.record):
            goal = loop.events.get(k)
            if goal is not None:
                ac.set_goal(goal)
            t0 = _pc()
            ac.tick(js)
            dt = _pc() - t0
            if which[k] is not None:
                which[k].append(dt)
        for label, v in times.items():
            best[label] = min(best[label], statistics.median(v))
    return {label: 1e6 * v for label, v in best.items()}


def bench_rtf(loop: Loop, n_ticks: int, repeat: int) -> float:
    """Highest simulated-to-wall time ratio of ``repeat`` runs of ``n_ticks`` ticks."""
    ratios = []
    sign = 1.0
    for _ in range(repeat):
        for i in range(len(loop.acs)):
            loop.set_goal(i, loop.goal(i, 0.05 * sign, "rigid"))
        sign = -sign
        t0 = _pc()
        loop.run(n_ticks)
        ratios.append(n_ticks * loop.b.dt_s / (_pc() - t0))
    return max(ratios)


def bench_render(backend: PybulletBackend, repeat: int) -> dict[str, float]:
    """Lowest ``capture`` time per resolution [ms] (time advanced past the camera rate)."""
    out = {}
    for name in ("giver", "receiver"):
        cam = backend.robot(name).cameras["wrist"]
        gap = int(np.ceil(1.0 / (cam.config.rate_hz * backend.dt_s))) + 1
        times = []
        for _ in range(repeat + 1):
            for _ in range(gap):
                backend.step()
            t0 = _pc()
            cam.capture()
            times.append(_pc() - t0)
        w, h = cam.resolution
        out[f"{w}x{h}"] = 1e3 * min(times[1:])
    return out


def bench_components(loop: Loop, number: int, repeat: int) -> dict[str, object]:
    """Per-call times of the model, observer, admittance and CLIK at a state of the loop."""
    r = loop.robots[0]
    js = r.read()
    q, dq, tau = js.q_rad, js.dq_radps, js.tau_Nm
    model = RobotModel(panda_urdf_path())
    terms = model.terms(q, dq)
    obs = MomentumObserver(K_o=100.0, dt_s=0.001)
    obs.update(q, dq, tau, terms)
    T_ref = terms.T_base_ee.copy()
    T_ref[:3, 3] += (0.002, -0.001, 0.001)
    twist = np.array([0.05, -0.02, 0.01, 0.0, 0.01, 0.0])
    adm = Admittance(dt_s=0.001)
    wrench = np.array([-4.0, 1.0, 0.5, 0.1, -0.2, 0.05])
    S_all = [1.0] * 6
    res: dict[str, object] = {
        "model_us": best_us(lambda: model.terms(q, dq), number, repeat),
        "observer_us": best_us(lambda: obs.update(q, dq, tau, terms), number, repeat),
        "admittance_us": best_us(lambda: adm.step(T_ref, wrench, S_all), number, repeat),
    }
    aqp = AdmittanceQP(ClikQP(model, dt_s=0.001))
    S_giver = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    res["admittance_qp_us"] = best_us(
        lambda: aqp.step(q, T_ref, wrench, S_giver, twist), number, repeat
    )
    clik: dict[str, float] = {}
    for solver in qpsolvers.available_solvers:
        ik = ClikQP(model, dt_s=0.001, solver=solver, direct_daqp=False)
        try:
            ik.step(q, T_ref, twist)
        except Exception as exc:  # a solver that cannot take this problem is reported, not fatal
            print(f"clik {solver}: {type(exc).__name__}: {exc}", file=sys.stderr)
            continue
        # heavy solvers (OSQP through qpsolvers rebuilds its problem) get fewer calls
        n = max(2, number // 20) if solver not in ("daqp", "quadprog") else number
        clik[solver] = best_us(lambda ik=ik: ik.step(q, T_ref, twist), n, repeat)
    ik = ClikQP(model, dt_s=0.001, solver="daqp", direct_daqp=True)
    clik["daqp_direct"] = best_us(lambda: ik.step(q, T_ref, twist), number, repeat)
    res["clik_us"] = clik
    return res


def bench_loop_parts(loop: Loop, n_ticks: int) -> dict[str, float]:
    """Median read + command time of one arm and physics step time, in the closed loop."""
    parts: dict[str, list[float]] = {"io": [], "step": []}
    for i in range(len(loop.acs)):
        loop.set_goal(i, loop.goal(i, -0.05, "rigid"))
    for _ in range(n_ticks):
        loop.tick_parts(parts)
    return {f"{k}_us": 1e6 * statistics.median(v) for k, v in parts.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="tiny repetition counts")
    args = parser.parse_args(argv)
    quick = args.quick or os.environ.get("CONTROL_TICK_QUICK", "") not in ("", "0")
    number, repeat = (20, 3) if quick else (2000, 15)
    n_ticks = 200 if quick else 3000
    replay_repeat = 1 if quick else 15
    rtf_ticks, rtf_repeat = (200, 2) if quick else (2000, 15)
    render_repeat = 1 if quick else 9

    warnings.filterwarnings("ignore")  # OSQP's notices through qpsolvers
    backend = PybulletBackend(make_cell())
    try:
        loop = Loop(backend)
        loop.start()
        result: dict[str, object] = {}
        result.update(bench_components(loop, number, repeat))
        in_loop, spans = run_modes(loop, n_ticks)
        solver = inspect.signature(AgentController.for_panda).parameters["solver"].default
        result["tick_per_robot_us"] = {"solver": solver, **replay_ticks(loop, spans, replay_repeat)}
        result["tick_in_loop_us"] = in_loop
        result.update(bench_loop_parts(loop, n_ticks))
        result["rtf_two_robots"] = bench_rtf(loop, rtf_ticks, rtf_repeat)
        result["render_ms"] = bench_render(backend, render_repeat)
        heavy = max(2, number // 20)
        result["stat"] = {
            "model_us": f"min over {repeat} repeats of the mean of {number} calls",
            "observer_us": f"min over {repeat} repeats of the mean of {number} calls",
            "admittance_us": f"min over {repeat} repeats of the mean of {number} calls",
            "admittance_qp_us": f"min over {repeat} repeats of the mean of {number} calls",
            "clik_us": f"min over {repeat} repeats of the mean of {number} calls "
            f"({heavy} calls for solvers other than daqp and quadprog)",
            "tick_per_robot_us": f"min over {replay_repeat} replays of the median over the "
            f"mode's replayed ticks ({n_ticks} ticks per mode, the first 50 skipped)",
            "tick_in_loop_us": f"median over the mode's ticks of one closed-loop run "
            f"({n_ticks} ticks per mode, the first 50 skipped)",
            "io_us": f"median over the {n_ticks} ticks of one closed-loop run",
            "step_us": f"median over the {n_ticks} ticks of one closed-loop run",
            "rtf_two_robots": f"max of {rtf_repeat} runs of {rtf_ticks} ticks",
            "render_ms": f"min of {render_repeat} captures per resolution",
        }
        result["repetitions"] = {
            "component_calls": number,
            "component_repeats": repeat,
            "ticks_per_mode": n_ticks,
            "replays": replay_repeat,
            "rtf_runs": rtf_repeat,
            "rtf_ticks": rtf_ticks,
            "render_captures": render_repeat,
        }
        result["quick"] = quick
        result["python"] = platform.python_version()
        result["cpu_count"] = os.cpu_count()
    finally:
        backend.close()

    for key, value in result.items():
        if isinstance(value, dict):
            inner = ", ".join(
                f"{k} {v:.1f}" if isinstance(v, float) else f"{k} {v}" for k, v in value.items()
            )
            print(f"{key:>18}: {inner}")
        else:
            print(f"{key:>18}: {value:.2f}" if isinstance(value, float) else f"{key:>18}: {value}")
    print(json.dumps(result, sort_keys=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
