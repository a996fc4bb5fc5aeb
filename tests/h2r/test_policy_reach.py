"""PolicyReach in the receiver machine: one test per outcome edge, driven by a scripted robot
double and a scripted policy (a plain function obs -> action)."""

import sys

import numpy as np
import pytest
from test_receiver_transitions import ARM, FINGER, GRIP, NONE, ScriptedIO, estimate

from fsm_handover.agent import AgentContext
from fsm_handover.errors import ConfigError
from fsm_handover.sim_backends.base import JointState
from fsm_handover.states.h2r.agent import ReceiverAgent, ReceiverIO
from fsm_handover.states.h2r.machine import TRANSITIONS, build_receiver_machine
from fsm_handover.states.h2r.policy_reach import (
    PolicyReach,
    load_policy,
    policy_observation,
)

DT_S = 0.01  # the FSM rate, 100 Hz
EST = estimate(0.0)  # grasp point (0, -0.35, 0.13): 0.35 m from the shoulder
P_GRASP = np.asarray(EST.p_base_grasp_m)
Q0 = np.array([0.1, -1.2, 1.0, -0.4, 0.2, 0.0])


class PolicyIO(ScriptedIO):
    """The receiver double with the arm senses and command a policy reach uses: the test
    sets ``q`` and ``p_grip_m``; ``move_joints`` only records what was commanded."""

    def __init__(self) -> None:
        super().__init__()
        self.q = Q0.copy()
        self.p_grip_m = P_GRASP + [0.3, 0.0, 0.0]
        self.moves: list[tuple[np.ndarray, float]] = []

    def joint_state(self):
        return JointState(q_rad=self.q.copy(), dq_radps=np.full(6, 0.5), tau_Nm=np.zeros(6))

    def move_joints(self, q_goal_rad, duration_s):
        self.calls.append("move_joints")
        self.moves.append((np.array(q_goal_rad, dtype=float), float(duration_s)))

    def grip_pose(self):
        T = np.eye(4)
        T[:3, 3] = self.p_grip_m
        return T


class ScriptedPolicy:
    """A policy that records each observation and answers ``q + 0.01`` (or ``answer(obs)``)."""

    def __init__(self, answer=None) -> None:
        self.answer = answer or (lambda obs: obs[:6].astype(float) + 0.01)
        self.seen: list[np.ndarray] = []

    def __call__(self, obs):
        self.seen.append(np.array(obs))
        return self.answer(obs)


def run_reach(setup, *, policy=None, est=EST, steps=1000, **kwargs):
    """Enter the policy reach of a fresh receiver machine, apply ``setup(io, t)`` each tick,
    return (transition out of reach, io, ctx, policy, calls at that transition)."""
    policy = policy or ScriptedPolicy()
    m = build_receiver_machine(reach_state=PolicyReach(policy, **kwargs))
    io = PolicyIO()
    ctx = AgentContext(agent="receiver", robot=io)
    out: list = []
    m.add_listener(lambda r: out.append((r, list(io.calls))) if r.source == "reach" else None)
    m.start(ctx)
    if est is not None:
        ctx.blackboard["estimate"] = est
    m.states["detect"].on_exit(ctx, "x")
    io.calls.clear()
    m._enter(ctx, "reach")
    for k in range(steps):
        ctx.t_s = k * DT_S
        setup(io, ctx.t_s)
        m.tick(ctx)
        if out:
            rec, calls = out[0]
            return rec, io, ctx, policy, calls
    raise AssertionError(f"the policy reach did not end within {steps} ticks")


def _moves_then(calls, n_moves):
    return ["perception_False", "class_bottle", "zero_load"] + ["move_joints"] * n_moves


def test_outcomes_are_the_reach_edges_of_the_table():
    """PolicyReach's outcomes are a subset of what the machine table maps for the reach."""
    mapped = {o for (s, o) in TRANSITIONS if s == "reach"}
    assert set(PolicyReach(ScriptedPolicy()).declared_outcomes) <= mapped


def test_receiver_io_declares_what_policy_reach_calls():
    """ReceiverIO declares joint_state and move_joints, and ReceiverAgent implements them."""
    for name in ("joint_state", "move_joints", "tactile", "grip_pose", "zero_load",
                 "perception_on", "latest"):
        assert hasattr(ReceiverIO, name)
        assert hasattr(ReceiverAgent, name)


def test_reached_when_the_grip_pad_touches():
    """reach -> grasp on a grip-pad touch; one policy action per tick until then, each sent
    as a joint motion of ``period_s``, none on the touching tick."""
    def setup(io, t):
        io.p_grip_m = P_GRASP + [0.3 - 0.1 * t, 0.0, 0.0]
        io.touch = GRIP if t >= 0.25 else NONE

    rec, io, ctx, pol, calls = run_reach(setup)
    assert (rec.outcome, rec.target) == ("reached", "grasp")
    assert rec.t_s == pytest.approx(0.25)
    assert calls == _moves_then(calls, 25)
    assert all(np.allclose(q, Q0 + 0.01) and d == 0.008 for q, d in io.moves)
    assert len(pol.seen) == 25
    assert ctx.blackboard["reach_touch"] is True


def test_wrong_contact_on_a_finger_or_arm_touch():
    """reach -> safe_retreat when a non-palm hand part touches; the links are recorded."""
    def setup(io, t):
        io.p_grip_m = P_GRASP + [0.3 - 0.1 * t, 0.0, 0.0]
        io.touch = FINGER if t >= 0.1 else NONE

    rec, io, ctx, _, calls = run_reach(setup)
    assert (rec.outcome, rec.target) == ("wrong_contact", "safe_retreat")
    assert calls == _moves_then(calls, 10)
    assert ctx.blackboard["wrong_links"] == FINGER.links
    assert ctx.blackboard["failure"] == "reach:wrong_contact"


def test_wrong_contact_on_an_arm_touch():
    """An arm link touching ends the reach as wrong_contact before any action is sent."""
    def setup(io, t):
        io.touch = ARM

    rec, io, _, pol, calls = run_reach(setup)
    assert rec.outcome == "wrong_contact"
    assert calls == ["perception_False", "class_bottle", "zero_load"]
    assert pol.seen == []


def test_unreachable_when_the_policy_stalls():
    """reach -> safe_retreat when the grip point gets no closer for ``stall_s``; the policy
    was asked every tick until then."""
    def setup(io, t):  # the arm moves, but not towards the object
        io.p_grip_m = P_GRASP + [0.3, 0.02 * np.sin(10 * t), 0.0]

    rec, io, ctx, pol, calls = run_reach(setup, stall_s=1.0)
    assert (rec.outcome, rec.target) == ("unreachable", "safe_retreat")
    assert rec.t_s == pytest.approx(1.01)
    assert calls == _moves_then(calls, 101)
    assert "no progress for 1.0 s" in ctx.blackboard["reach_fault"]
    assert ctx.blackboard["failure"] == "reach:unreachable"


def test_unreachable_when_the_grasp_point_is_out_of_reach():
    """A grasp point farther than ``max_reach_m`` from the shoulder is unreachable at once,
    with no action sent."""
    far = estimate(0.0, (0.0, -0.9, 0.1))
    rec, io, ctx, pol, calls = run_reach(lambda io, t: None, est=far)
    assert (rec.outcome, rec.t_s) == ("unreachable", 0.0)
    assert calls == ["perception_False", "class_bottle", "zero_load"]
    assert pol.seen == []
    assert "outside [0.12, 0.62] m" in ctx.blackboard["reach_fault"]


def test_unreachable_without_an_estimate():
    """No estimate on the blackboard nor from perception: unreachable, nothing sent."""
    rec, io, ctx, pol, calls = run_reach(lambda io, t: None, est=None)
    assert rec.outcome == "unreachable"
    assert io.moves == []
    assert ctx.blackboard["reach_fault"] == "no object estimate"


def test_unreachable_on_a_non_finite_action():
    """A policy answering NaN ends the reach as unreachable; the NaN is never commanded."""
    pol = ScriptedPolicy(lambda obs: np.full(6, np.nan))
    rec, io, ctx, _, calls = run_reach(lambda io, t: None, policy=pol)
    assert rec.outcome == "unreachable"
    assert io.moves == []
    assert "not finite" in ctx.blackboard["reach_fault"]


def test_timeout_when_the_policy_approaches_but_never_touches():
    """reach -> safe_retreat on the timeout while the grip keeps approaching without a touch;
    one action per tick all along."""
    def setup(io, t):
        io.p_grip_m = P_GRASP + [0.5 - 0.05 * t, 0.0, 0.0]

    rec, io, _, pol, calls = run_reach(setup, timeout_s=2.0)
    assert (rec.outcome, rec.target) == ("timeout", "safe_retreat")
    assert rec.t_s == pytest.approx(2.0)
    assert calls == _moves_then(calls, 200)


def test_observation_is_the_environments_layout():
    """The observation is q (6), dq (6), the three tactile flags and the estimate's pose7."""
    io = PolicyIO()
    io.touch = FINGER
    obs = policy_observation(io, EST)
    assert obs.shape == (22,)
    assert obs.dtype == np.float32
    assert np.allclose(obs[:6], Q0)
    assert np.allclose(obs[6:12], 0.5)
    assert obs[12:15].tolist() == [0.0, 1.0, 0.0]
    assert np.allclose(obs[15:], EST.pose7(), atol=1e-6)
    assert np.allclose(policy_observation(io)[15:], 0.0)  # no latest estimate: zeros


def test_wrong_action_shape_is_a_config_error():
    """A policy answering other than six joint positions raises a ConfigError naming it."""
    with pytest.raises(ConfigError, match=r"6 joint positions, got shape \(7,\)"):
        run_reach(lambda io, t: None, policy=ScriptedPolicy(lambda obs: np.zeros(7)))


def test_load_policy_refuses_a_missing_file(tmp_path):
    """A policy path that is not a file is a ConfigError on key controllers.policy_path."""
    for name in ("nope.zip", "nope.npz"):
        with pytest.raises(ConfigError, match=f"policy file not found.*{name}") as e:
            load_policy(str(tmp_path / name))
        assert e.value.key == "controllers.policy_path"


def test_load_policy_without_stable_baselines3_is_a_clear_config_error(tmp_path, monkeypatch):
    """Without the rl extra, loading a policy names stable-baselines3 and how to install it."""
    path = tmp_path / "ppo.zip"
    path.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)  # import raises ImportError
    with pytest.raises(ConfigError, match=r"stable-baselines3.*fsm-handover\[rl\]"):
        load_policy(str(path))


@pytest.mark.parametrize("kwargs", [{"period_s": 0.0}, {"stall_s": -1.0},
                                    {"min_reach_m": 0.7, "max_reach_m": 0.6}])
def test_bad_parameters_are_refused(kwargs):
    """Non-positive periods or an empty workspace interval raise at construction."""
    with pytest.raises(ConfigError, match="PolicyReach"):
        PolicyReach(ScriptedPolicy(), **kwargs)
