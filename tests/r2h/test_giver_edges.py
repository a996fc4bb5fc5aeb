"""Every edge of the robot-to-human giver's machine, driven on that machine.

The r2h giver is the robot-to-robot giver's table with the ``plan_exchange`` hook
(``tests/r2h/test_r2h_giver.py`` proves it). Its shared edges are driven here by the same
scripted sensors as the robot-to-robot edges (``tests/states/test_transitions.py``), but on
the r2h machine; ``detect --found-->`` now leads to ``plan_exchange``, and the hook's own
edges are driven by the scripted hand of ``test_r2h_giver.py``. ``EDGE_TESTS`` lists them for
the coverage meta-test (``tests/test_edge_coverage.py``).
"""

from __future__ import annotations

import importlib.util
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from fsm_handover.scenarios import default_scenario
from fsm_handover.scenarios.r2h.build import R2HKnowledge, giver_machine_for
from fsm_handover.sim_backends.taking_human import TakerConfig

HERE = Path(__file__).resolve().parent


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


R2R_T = _load(HERE.parent / "states" / "test_transitions.py", "_r2h_edges_transitions")
R2H_T = _load(HERE / "test_r2h_giver.py", "_r2h_edges_giver")
R2H = default_scenario("r2h")

# the hook's edges: (source, outcome, target) -> the scripted hand position (None: no hand)
PLAN = {("plan_exchange", "planned", "grasp"): (0.85, -0.1, 0.33),
        ("plan_exchange", "timeout", "receiver_absent"): None}


def _shared() -> dict[tuple[str, str, str], object]:
    out = {}
    for (path, outcome, target), drive in R2R_T.GIVER_EDGES.items():
        if (path, outcome) == ("detect", "found"):
            target = "plan_exchange"
        out[(path, outcome, target)] = drive
    return out


SHARED = _shared()
EDGE_TESTS = {("r2h", "giver", *e): "shared" for e in SHARED} | {
    ("r2h", "giver", *e): "plan" for e in PLAN}


@pytest.mark.parametrize("edge", sorted(EDGE_TESTS), ids=lambda e: f"{e[2]}-{e[3]}")
def test_r2h_giver_transition(edge):
    """Started in the edge's state of the r2h giver, under the scripted sensors, the machine
    leaves that state with the edge's outcome into the edge's target."""
    _, agent, path, outcome, target = edge
    if EDGE_TESTS[edge] == "plan":
        r, _ = R2H_T._run(R2H_T._ctx(PLAN[(path, outcome, target)]))
        assert (r.source, r.outcome, r.target) == (path, outcome, target)
        return
    ctx = R2R_T.make_ctx(agent)
    kn = ctx.knowledge  # the r2h giver's prior knowledge: the same, plus where people come
    ctx.knowledge = R2HKnowledge(**{f.name: getattr(kn, f.name) for f in fields(kn)})
    R2R_T.drive_edge(giver_machine_for(R2H), ctx, agent, path, outcome, target,
                     SHARED[(path, outcome, target)])


def test_a_noisy_giver_takes_the_object_back_from_the_person():
    """On the r2h machine the hold's `too_noisy` (no usable pull sensor) ends in
    receiver_absent with the object kept and withdrawn 0.15 m towards the robot's base, level,
    never a release: a person would pull on an object that is never let go (at 6.4 Nm of
    torque noise the kept shaft met a pull over the 25 N bound, `excess_force`)."""
    ctx = R2R_T.make_ctx("giver")
    kn = ctx.knowledge
    ctx.knowledge = R2HKnowledge(**{f.name: getattr(kn, f.name) for f in fields(kn)})
    T0 = np.eye(4)
    T0[:3, 3] = [0.6, 0.3, 0.4]
    ctx.control.status.T_base_ee = T0
    machine = giver_machine_for(R2H)
    rec = R2R_T.TraceRecorder()
    R2R_T.enter(machine, ctx, "hold", rec)
    r = R2R_T.run_until(machine, ctx, rec, R2R_T.scattering, max_ticks=200)
    assert (r.source, r.outcome, r.target) == ("hold", "too_noisy", "receiver_absent")
    goal = ctx.control.goal
    assert goal.label == "withdraw"
    d = goal.T_base_goal[:3, 3] - T0[:3, 3]
    assert np.linalg.norm(d) == pytest.approx(0.15)
    assert d[2] == pytest.approx(0.0)
    assert np.dot(d[:2], T0[:2, 3]) < 0  # towards the base
    assert "open" not in ctx.robot.gripper.commands


def test_the_r2h_giver_rebiases_its_observer_on_entering_hold():
    """As the robot-to-robot giver, the r2h giver re-estimates its observer's bias at the
    exchange pose over handover.rebias_s before it measures the noise and arms the release
    (0.2 s + 0.3 s, before the person, who waits for 0.5 s of stillness and reaches for 1 s,
    can touch). Without it a 4 Nm torque-sensor bias read as f_x near -6 N at the hold, and the
    giver released the shaft to nobody (seed 66394455, `premature_release`)."""
    ctx = R2R_T.make_ctx("giver")
    ctx.cfg = R2H
    machine = giver_machine_for(R2H)
    R2R_T.enter(machine, ctx, "hold", R2R_T.TraceRecorder())
    assert R2H.handover.rebias_s > 0
    assert ctx.control.observer.calibrations == [round(R2H.handover.rebias_s / 0.001)]
    person = TakerConfig()  # its stillness wait and reach, before any touch
    assert R2H.handover.rebias_s + R2H.handover.noise_check_s < person.still_s + person.reach_s
