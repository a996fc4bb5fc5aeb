"""Grasp candidates of the reach and the kinematic rollout that picks among them."""

from pathlib import Path

import numpy as np
import pytest

from fsm_handover.agent import AgentContext
from fsm_handover.controllers.reach_qp import ReachGoal, ReachQP
from fsm_handover.errors import ConfigError
from fsm_handover.perception.object_tracker import ObjectEstimate
from fsm_handover.scenarios import load_scenario
from fsm_handover.scenarios.h2r.build import build_receiver, cell_config
from fsm_handover.scenarios.h2r.presentation import sample_presentation
from fsm_handover.sim_backends.h2r_cell import H2RCell
from fsm_handover.sim_backends.tactile import TactileReading
from fsm_handover.states.h2r.agent import ReachLeg, ReachPreview, ReachStatus
from fsm_handover.states.h2r.geometry import front_approach, front_approaches
from fsm_handover.states.h2r.reach import Reach

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "human_to_robot.yaml"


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
    sc = load_scenario(EXAMPLE)
    pres = sample_presentation(sc, 5)
    cell = H2RCell(cell_config(sc, pres, 5))
    a = build_receiver(sc, cell, 5).ctx.robot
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

    def commit_class(self, name):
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


@pytest.mark.parametrize("n_bad", [0, 2, 8, 14, 20])
def test_reach_takes_the_first_candidate_whose_rollout_arrives(n_bad):
    """Reach asks for previews in rank order (with the finger shift, then without it, then
    with the relaxed object margin) and commands the first that arrives; when none does it
    takes the one that got through the most legs."""
    io = _PreviewIO(n_bad)
    ctx = AgentContext(agent="receiver", robot=io)
    ctx.blackboard["estimate"] = _estimate()
    state = Reach(candidates=6, relaxed_obj_margin_m=0.0, finger_shift_m=0.01)
    state.on_enter(ctx)
    asked = io.asked
    assert [g.obj_margin_m for g in asked] == ([None] * 12 + [0.0] * 6)[:len(asked)]
    for a, b, c in zip(asked[:6], asked[6:12], asked[12:], strict=False):
        # the same hand roll; shifted 1 cm along the fingers, then not, then relaxed
        np.testing.assert_array_equal(a.n_base_approach, b.n_base_approach)
        fingers = np.cross(a.n_base_approach, a.u_base_axis)
        np.testing.assert_allclose(b.p_base_grip_m - a.p_base_grip_m, 0.01 * fingers,
                                   atol=1e-12)
        np.testing.assert_array_equal(b.p_base_grip_m, c.p_base_grip_m)
    if n_bad < 18:
        assert len(asked) == n_bad + 1
        assert io.reached is asked[-1]
    else:
        assert len(asked) == 18
        legs = [(i + 1) % 3 for i in range(18)]
        assert io.reached is asked[int(np.argmax(legs))]
    assert ctx.blackboard["goal"] is io.reached
    assert ctx.blackboard["reach_candidates_tried"] == len(asked)


class _StallIO(_PreviewIO):
    """Previews arrive; then the reach stays ``err_m`` short of the goal, aligned, untouched."""

    def __init__(self, err_m):
        super().__init__(0)
        self.err_m = err_m

    def reach_status(self):
        return ReachStatus("reach", self.err_m, 0.01, 1.0, False, False, 0.01)

    def tactile(self):
        return TactileReading(0.0, (), False, False, False, False, 0)


@pytest.mark.parametrize(("err_m", "seek_m", "outcome", "t_min_s"), [
    (0.009, 0.0, "reached", 0.5), (0.02, 0.0, "unreachable", 0.5),
    (0.009, 0.02, "reached", 0.3 + 0.3), (0.007, 0.02, "reached", 0.3),
    (0.02, 0.02, "unreachable", 0.5)])
def test_a_stalled_last_leg_close_to_the_goal_grasps(err_m, seek_m, outcome, t_min_s):
    """When the straight last leg stalls within preview_tol_m of the goal (aligned), the hand
    is close enough for the fingers: reached; farther off it is unreachable. With the seek
    on, a leg that stalls near the goal untouched first seeks the surface (after
    ``seek_stall_s``; at once within ``seek_from_m``), and a seek that stalls too ends
    reached after another ``seek_stall_s``."""
    io = _StallIO(err_m)
    ctx = AgentContext(agent="receiver", robot=io)
    ctx.blackboard["estimate"] = _estimate()
    state = Reach(candidates=6, stall_s=0.5, preview_tol_m=0.010, seek_m=seek_m,
                  seek_stall_s=0.3, seek_from_m=0.008)
    state.on_enter(ctx)
    state._phase = "approach"  # the two via points are behind it
    out = None
    for k in range(200):
        ctx.t_s = 0.01 * k
        out = state.step(ctx)
        if out:
            break
    assert out == outcome
    assert ctx.t_s >= t_min_s - 1e-9
    assert state._seeking == (seek_m > 0 and outcome == "reached")


def test_arm_keeps_off_a_fixed_obstacle(agent):
    """A capsule put across the forearm's unconstrained path (as the robot's mount is given
    to the QP) is never approached closer than the margin along the constrained rollout."""
    import pinocchio as pin

    pm = agent.model.pin_model
    data = pm.createData()
    fa, fb = pm.getFrameId("forearm_link"), pm.getFrameId("wrist_1_link")

    def forearm_mid(q):
        pin.framesForwardKinematics(pm, data, q)
        return 0.5 * (data.oMf[fa].translation + data.oMf[fb].translation)

    q0 = agent.q_ref.copy()
    goal = _goal_at(agent, q0 + np.array([0.3, 0.25, -0.3, 0.2, 0.25, 0.4]))
    free = ReachQP(agent.model, agent.qp.dt_s, q_posture=agent.q_home)
    q, path = q0.copy(), []
    for _ in range(400):
        q = q + free.step(q, goal).dq_radps * free.dt_s
        path.append(forearm_mid(q))
    mid = path[len(path) // 2]
    seg = np.array([mid - [0.0, 0.0, 0.1], mid + [0.0, 0.0, 0.1]])
    r_obs, r_pt = 0.02, 0.04  # the forearm points' spheres are 4 cm
    qp = ReachQP(agent.model, agent.qp.dt_s, q_posture=agent.q_home, obstacles=((seg, r_obs),))
    d_start = None
    q = q0.copy()
    for _ in range(400):
        q = q + qp.step(q, goal).dq_radps * qp.dt_s
        p_mid = forearm_mid(q)
        ab = seg[1] - seg[0]
        s = np.clip((p_mid - seg[0]) @ ab / (ab @ ab), 0.0, 1.0)
        d = np.linalg.norm(p_mid - (seg[0] + s * ab)) - r_obs - r_pt
        d_start = d if d_start is None else d_start
        assert d >= min(qp.obj_margin_m, d_start) - 2e-3
    with pytest.raises(ConfigError):
        ReachQP(agent.model, obstacles=(((0.0, 0.0, 0.0), 0.1),))


def test_the_acceleration_box_bounds_the_step_and_yields_to_the_joint_limits(agent):
    """With the previous solution and a bound, each joint's velocity changes by at most the
    bound per solve (the free QP's first step from rest is far larger); a previous velocity
    outside the joint limits' box leaves the QP to those limits alone (no infeasible box)."""
    q0 = agent.q_ref.copy()
    goal = _goal_at(agent, q0 + np.array([0.3, 0.25, -0.3, 0.2, 0.25, 0.4]))
    qp = ReachQP(agent.model, agent.qp.dt_s, q_posture=agent.q_home)
    free = qp.step(q0, goal).dq_radps
    dv = 0.05
    assert np.abs(free).max() > 10 * dv
    prev, q = np.zeros(6), q0.copy()
    for _ in range(50):
        dq = qp.step(q, goal, dq_prev=prev, max_dv_radps=dv).dq_radps
        assert np.abs(dq - prev).max() <= dv + 1e-9
        q, prev = q + dq * qp.dt_s, dq
    assert np.abs(prev).max() > 10 * dv  # it did speed up, within the bound
    fast = np.full(6, 100.0)  # beyond every joint's velocity limit
    np.testing.assert_allclose(qp.step(q0, goal, dq_prev=fast, max_dv_radps=dv).dq_radps,
                               free, atol=1e-9)
