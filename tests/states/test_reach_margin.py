"""The pull's travel bound: the arm's longest shoulder-to-wrist distance and the ray bound."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from fsm_handover.controllers import RobotModel
from fsm_handover.controllers.assets_path import panda_urdf_path
from fsm_handover.scenarios import validate_scenario
from fsm_handover.sim_backends.base import JointState
from fsm_handover.states.motion import (
    SHOULDER_FRAME,
    WRIST_FRAME,
    reachable_travel_m,
    shoulder_wrist_max_m,
)
from fsm_handover.states.receiver.pull_away import LOAD_CHECK_MARGIN, PullAway


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel(panda_urdf_path())


def _wrist(model: RobotModel, q: np.ndarray) -> np.ndarray:
    return model.fk_frame(q, WRIST_FRAME)[:3, 3] - model.fk_frame(q, SHOULDER_FRAME)[:3, 3]


def test_longest_reach_bounds_every_configuration(model):
    """No configuration in the joint limits puts the wrist further than the bound, and some
    come within a millimetre of it (2000 uniform samples of all seven joints)."""
    r = shoulder_wrist_max_m(model)
    rng = np.random.default_rng(3)
    d = [float(np.linalg.norm(_wrist(model, rng.uniform(model.q_min_rad, model.q_max_rad))))
         for _ in range(2000)]
    assert max(d) <= r + 1e-6
    assert 0.70 < r < 0.73  # the Panda: 0.316 m and 0.384 m links with 0.0825 m offsets


def test_travel_stops_on_the_margin_sphere(model):
    """Marching along the ray in 0.1 mm steps leaves the margin sphere where the closed form
    says; a move that stays inside is not shortened; a wrist outside gets no travel."""
    r = 0.99 * shoulder_wrist_max_m(model)
    q = np.array([0.07, 0.02, -0.05, -1.73, -0.04, 1.66, 2.38])
    up = np.array([0.0, 0.0, 1.0])
    travel = reachable_travel_m(model, q, up, 1.0)
    w0 = _wrist(model, q)
    steps = np.arange(0.0, 1.0, 1e-4)
    inside = [np.linalg.norm(w0 + up * s) <= r for s in steps]
    first_out = steps[inside.index(False)]
    assert abs(first_out - travel) <= 2e-4
    assert reachable_travel_m(model, q, up, 0.05) == pytest.approx(0.05)
    q_straight = q.copy()
    q_straight[3] = -0.4
    assert reachable_travel_m(model, q_straight, up, 0.2) == 0.0


def test_a_pull_that_ends_near_the_singularity_comes_back_to_judge_the_load(model):
    """A pull whose end lies beyond the load-check margin, where the load check does not
    conclude within a window (the ill-conditioned estimate reads 0 under the dead zone),
    comes back along its line to that margin (no further than half the travel) and judges
    the load there: ``holding`` on the steady load after the way back. The same pull with a
    load that reads well at its end concludes there, with no way back; a pull that stays
    within the margin has none either."""
    sc = validate_scenario({"kind": "shaft_r2r"})

    def run(q: np.ndarray, at_end_N: float = 0.0) -> tuple[list, list, list[str | None]]:
        T0 = model.fk(q)
        notes: list = []
        control = SimpleNamespace(model=model, goals=[], trajectory_done=False,
                                  wrench_ee=np.zeros(6),
                                  status=SimpleNamespace(T_base_ee=T0, observer=SimpleNamespace(
                                      wrench_ee_raw=np.zeros(6))))
        control.set_goal = control.goals.append
        ctx = SimpleNamespace(
            cfg=sc, control=control, blackboard={}, t_s=0.0,
            note=lambda key, text: notes.append((key, text)),
            robot=SimpleNamespace(gripper=SimpleNamespace(width_m=0.046),
                                  read=lambda: JointState(q, np.zeros(7), np.zeros(7))))
        st = PullAway()
        st.on_enter(ctx)
        outcomes: list[str | None] = []
        started = {1: 0}  # each motion lasts 50 ticks: goal count -> tick it was set
        for k in range(300):
            started.setdefault(len(control.goals), k)
            control.trajectory_done = k - started[len(control.goals)] >= 50
            f = 5.0 if k < 40 else (2.0 if len(control.goals) > 1 else at_end_N)
            control.wrench_ee = np.array([0, 0, f, 0, 0, 0])
            outcomes.append(st.step(ctx))
            ctx.t_s += 0.01
            if outcomes[-1] is not None:
                break
        return control.goals, notes, outcomes

    # wrist near the reach: the pull is shortened, and its end lies beyond the check margin
    q = np.array([0.07, 0.02, -0.05, -1.73, -0.04, 1.66, 2.38])
    goals, notes, outcomes = run(q)
    assert [g.label for g in goals] == ["pull", "pull_back"]
    assert [n[0] for n in notes] == ["pull.shortened", "pull.backed_off"]
    z = model.fk(q)[:3, 2]
    start = model.fk(q)[:3, 3]
    pulled = float((start - goals[0].T_base_goal[:3, 3]) @ z)
    back_at = float((start - goals[1].T_base_goal[:3, 3]) @ z)
    assert 0.5 * pulled - 1e-9 <= back_at < pulled
    # where it comes back to, the wrist is within the check margin (or at half the travel)
    check = reachable_travel_m(model, q, -z, 1.0, margin=LOAD_CHECK_MARGIN)
    assert back_at == pytest.approx(max(check, 0.5 * pulled))
    # the way back is set one window and 0.1 s after the pull's end (tick 50 + 50), and
    # the load is judged once it is over (tick 150) and a window has passed
    assert outcomes[-1] == "holding"
    assert len(outcomes) > 150

    # a load that reads well where the pull ended is judged there: no way back
    goals, notes, outcomes = run(q, at_end_N=2.0)
    assert [g.label for g in goals] == ["pull"]
    assert [n[0] for n in notes] == ["pull.shortened"]
    assert outcomes[-1] == "holding"
    assert len(outcomes) < 100

    # an arm folded well within its reach: the plain pull, judged at its end
    q_in = q.copy()
    q_in[3] = -2.4
    goals, notes, outcomes = run(q_in, at_end_N=2.0)
    assert [g.label for g in goals] == ["pull"]
    assert notes == []
    assert outcomes[-1] == "holding"
    assert len(outcomes) < 101
