"""Grasp candidates of the reach and the kinematic rollout that picks among them."""

import numpy as np
import pytest

from fsm_handover.h2r import _cell_config, build_receiver, load_h2r_scenario, sample_presentation
from fsm_handover.sim_backends.h2r_cell import H2RCell
from fsm_handover.states.h2r._base import H2RContext
from fsm_handover.states.h2r.agent import ReachLeg, ReachPreview
from fsm_handover.states.h2r.geometry import front_approach, front_approaches
from fsm_handover.states.h2r.reach import Reach
from fsm_handover.states.h2r.reach_qp import ReachGoal
from fsm_handover.states.h2r.tracker import ObjectEstimate

EXAMPLE = "examples/human_to_robot.yaml"


def _score(n, u, u0, p, w=(1.0, 1.0, 0.3, 2.0, 0.0)):
    r = np.array([p[0], p[1], 0.0]) / np.linalg.norm(p[:2])
    f = np.cross(n, u)
    return w[0] * n @ r - w[1] * f[2] + w[2] * f @ r + w[3] * np.sign(u @ u0)


@pytest.mark.parametrize("u0", [(0.0, 0.0, 1.0), (0.8, 0.2, 0.56), (0.97, 0.25, 0.0)])
def test_front_approaches_are_ranked_distinct_grasps_of_the_axis(u0):
    """The first candidate is front_approach's; all keep the thumb on the axis and the palm
    normal perpendicular to it; scores never increase; same-sign rolls are >= 30 deg apart."""
    u0 = np.array(u0) / np.linalg.norm(u0)
    p = np.array([0.05, -0.3, 0.15])
    cands = front_approaches(p, u0, k=6)
    assert len(cands) == 6
    n1, u1 = front_approach(p, u0)
    np.testing.assert_allclose(cands[0][0], n1)
    np.testing.assert_allclose(cands[0][1], u1)
    scores = []
    for n, u in cands:
        assert abs(abs(u @ u0) - 1.0) < 1e-12
        assert abs(n @ u) < 1e-9
        assert abs(np.linalg.norm(n) - 1.0) < 1e-9
        scores.append(_score(n, u, u0, p))
    assert all(a >= b - 1e-9 for a, b in zip(scores, scores[1:], strict=False))
    for i, (ni, ui) in enumerate(cands):
        for nj, uj in cands[:i]:
            if ui @ uj > 0:
                assert ni @ nj < np.cos(np.radians(30.0)) + 1e-9


@pytest.fixture(scope="module")
def agent():
    sc = load_h2r_scenario(EXAMPLE)
    pres = sample_presentation(sc, 5)
    cell = H2RCell(_cell_config(sc, pres, 5))
    a, _ = build_receiver(sc, cell, 5)
    yield a
    cell.close()


def _goal_at(agent, q):
    """A goal the arm reaches exactly at joint positions ``q``: the grip pose there."""
    T = agent.qp.grip_pose(q)
    return ReachGoal(T[:3, 3], T[:3, 1], T[:3, 0], np.zeros((0, 3)))


def test_preview_arrives_at_a_pose_the_arm_has(agent):
    """A goal made from a configuration inside the posture window previews as reachable,
    and the preview moves nothing (the reference, the QP's speed)."""
    q_ref, e_max = agent.q_ref.copy(), agent.qp.e_max
    q_goal = q_ref + np.array([0.3, 0.25, -0.3, 0.2, 0.25, 0.4])
    goal = _goal_at(agent, q_goal)
    prev = agent.preview_reach(goal, [ReachLeg(None, None, 0.004, 0.03, 0.03)])
    assert prev.ok
    assert prev.legs_done == 1
    assert prev.err_m < 0.004
    assert 0.0 < prev.t_s < 3.0
    np.testing.assert_array_equal(agent.q_ref, q_ref)
    assert agent.qp.e_max == e_max


def test_preview_fails_where_the_arm_cannot_go(agent):
    """A point out of reach (1 m from the shoulder), and a reachable pose with the human's
    hand right there (the QP keeps the margin), both stall in the rollout."""
    far = ReachGoal(np.array([0.0, -1.0, 0.2]), np.array([0.0, 0.0, 1.0]),
                    np.array([0.0, -1.0, 0.0]), np.zeros((0, 3)))
    prev = agent.preview_reach(far, [ReachLeg(None, None, 0.01)])
    assert not prev.ok
    assert prev.legs_done == 0
    assert prev.err_m > 0.3
    q_goal = agent.q_ref + np.array([0.3, 0.25, -0.3, 0.2, 0.25, 0.4])
    free = _goal_at(agent, q_goal)
    hand = free.p_base_grip_m + 0.01 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]])
    blocked = ReachGoal(free.p_base_grip_m, free.u_base_axis, free.n_base_approach, hand)
    prev = agent.preview_reach(blocked, [ReachLeg(None, None, 0.004, 0.03, 0.03)])
    assert not prev.ok
    assert prev.err_m > agent.qp.margin_m


class _PreviewIO:
    """Previews fail for the first ``n_bad`` goals asked about."""

    def __init__(self, n_bad):
        self.n_bad, self.asked, self.reached = n_bad, [], None

    def perception_on(self, on):
        pass

    def zero_load(self):
        pass

    def preview_reach(self, goal, legs):
        self.asked.append(goal)
        ok = len(self.asked) > self.n_bad
        return ReachPreview(ok, len(legs) if ok else len(self.asked) % 3, 0.02, 1.0)

    def reach(self, goal, p_goal_m=None, speed_mps=None):
        self.reached = goal


def _estimate():
    p = np.array([0.05, -0.32, 0.15])
    return ObjectEstimate(0.0, "bottle", p, np.array([0.0, 0.0, 1.0]), p, 0.032,
                          np.zeros((0, 3)), 100)


@pytest.mark.parametrize("n_bad", [0, 2, 8, 20])
def test_reach_takes_the_first_candidate_whose_rollout_arrives(n_bad):
    """Reach asks for previews in rank order, then again with the relaxed object margin,
    and commands the first that arrives; when none does it takes the one that got through
    the most legs."""
    io = _PreviewIO(n_bad)
    ctx = H2RContext(io=io)
    ctx.blackboard["estimate"] = _estimate()
    state = Reach(candidates=6, relaxed_obj_margin_m=0.0)
    state.on_enter(ctx)
    asked = io.asked
    assert [g.obj_margin_m for g in asked] == ([None] * 6 + [0.0] * 6)[:len(asked)]
    for a, b in zip(asked[:6], asked[6:], strict=False):  # the same goals, relaxed
        np.testing.assert_array_equal(a.p_base_grip_m, b.p_base_grip_m)
        np.testing.assert_array_equal(a.n_base_approach, b.n_base_approach)
    if n_bad < 12:
        assert len(asked) == n_bad + 1
        assert io.reached is asked[-1]
    else:
        assert len(asked) == 12
        legs = [(i + 1) % 3 for i in range(12)]
        assert io.reached is asked[int(np.argmax(legs))]
    assert ctx.blackboard["goal"] is io.reached
    assert ctx.blackboard["reach_candidates_tried"] == len(asked)
