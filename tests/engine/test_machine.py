"""Tests of the hierarchical state machine engine."""

from __future__ import annotations

import pytest

from fsm_handover.agent import AgentContext
from fsm_handover.errors import InvalidDefinition, TransitionChainExceeded, UndeclaredOutcome
from fsm_handover.machine import Branch, CompositeState, State, StateMachine
from fsm_handover.trace import TraceRecorder


class Scripted(State):
    """A test double returning a scripted sequence of results, logging its lifecycle."""

    def __init__(self, name, script=(), *, outcomes=("ok",), log=None, **kw):
        super().__init__(name, outcomes=outcomes, **kw)
        self.script = list(script)
        self.log = log if log is not None else []
        self.i = 0

    def on_enter(self, ctx):
        self.log.append(f"enter {self.name}")
        self.i = 0

    def step(self, ctx):
        self.log.append(f"step {self.name}")
        r = self.script[self.i] if self.i < len(self.script) else None
        self.i += 1
        return r

    def on_exit(self, ctx, outcome):
        self.log.append(f"exit {self.name} {outcome}")


class Hook(CompositeState):
    """A composite that logs its own entry and exit."""

    def __init__(self, name, machine, log, **kw):
        super().__init__(name, machine, **kw)
        self.log = log

    def on_enter(self, ctx):
        self.log.append(f"enter {self.name}")

    def on_exit(self, ctx, outcome):
        self.log.append(f"exit {self.name} {outcome}")


def run(machine, ctx, ticks, dt=0.01):
    for _ in range(ticks):
        if machine.tick(ctx) is not None:
            break
        ctx.t_s += dt
    return machine.outcome


def test_flat_machine_runs_to_final():
    """A two-state machine goes a -> b -> done following the table."""
    a = Scripted("a", [None, "ok"])
    b = Scripted("b", ["ok"])
    m = StateMachine([a, b], {("a", "ok"): "b", ("b", "ok"): "done"}, initial="a")
    ctx = AgentContext()
    assert run(m, ctx, 10) == "done"
    assert m.done
    assert m.active_path == "done"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"transitions": {("a", "ok"): "b"}}, "unmapped outcome 'ok' of state 'b'"),
        ({"transitions": {("a", "ok"): "zz", ("b", "ok"): "done"}}, "unknown target 'zz'"),
        ({"transitions": {("a", "ok"): "done", ("b", "ok"): "done"}}, "'b' is unreachable"),
        ({"initial": None}, "missing initial state"),
        ({"initial": "nope"}, "initial state 'nope' is not a state"),
        (
            {"transitions": {("a", "ok"): "b", ("b", "ok"): "done", ("a", "bad"): "b"}},
            "does not declare outcome 'bad'",
        ),
        (
            {"transitions": {("a", "ok"): "b", ("b", "ok"): "done", ("x", "ok"): "b"}},
            "unknown state 'x'",
        ),
    ],
)
def test_invalid_definitions_raise_naming_state_and_outcome(kwargs, match):
    """Each inconsistency of a definition raises InvalidDefinition naming the culprit."""
    args = {
        "transitions": {("a", "ok"): "b", ("b", "ok"): "done"},
        "initial": "a",
    }
    args.update(kwargs)
    with pytest.raises(InvalidDefinition, match=match):
        StateMachine([Scripted("a"), Scripted("b")], args["transitions"], initial=args["initial"])


def test_duplicate_state_names_raise():
    """Two states with one name are refused."""
    with pytest.raises(InvalidDefinition, match="duplicate state name 'a'"):
        StateMachine([Scripted("a"), Scripted("a")], {("a", "ok"): "done"}, initial="a")


def test_second_initial_state_raises():
    """Two initial designations (argument and flag, or two flags) are refused."""
    with pytest.raises(InvalidDefinition, match="more than one initial"):
        StateMachine(
            [Scripted("a"), Scripted("b", initial=True)],
            {("a", "ok"): "b", ("b", "ok"): "done"},
            initial="a",
        )
    with pytest.raises(InvalidDefinition, match="more than one initial"):
        StateMachine(
            [Scripted("a", initial=True), Scripted("b", initial=True)],
            {("a", "ok"): "b", ("b", "ok"): "done"},
        )


def test_trap_state_raises():
    """A non-final state that cannot leave the machine is refused."""
    with pytest.raises(InvalidDefinition, match="'b' has no way out"):
        StateMachine(
            [Scripted("a", outcomes=("ok", "loop")), Scripted("b")],
            {("a", "ok"): "done", ("a", "loop"): "b", ("b", "ok"): "b"},
            initial="a",
        )
    with pytest.raises(InvalidDefinition, match="'b' has no way out"):
        StateMachine(
            [Scripted("a"), Scripted("b", outcomes=())], {("a", "ok"): "b"}, initial="a"
        )


def test_undeclared_outcome_raises():
    """A step returning an outcome it did not declare raises UndeclaredOutcome."""
    m = StateMachine([Scripted("a", ["weird"])], {("a", "ok"): "done"}, initial="a")
    with pytest.raises(UndeclaredOutcome, match="'a' returned undeclared outcome 'weird'"):
        m.tick(AgentContext())


def _nested(log, inner_script, outer_table_extra=None):
    inner = StateMachine(
        [
            Scripted("open", [None, "ok"], log=log),
            Scripted("close", inner_script, outcomes=("ok", "missed"), log=log),
        ],
        {("open", "ok"): "close", ("close", "ok"): "held"},
        initial="open",
        final=("held",),
        name="grasp",
        nested=True,
    )
    grasp = Hook("grasp", inner, log)
    retreat = Scripted("retreat", ["ok"], log=log)
    table = {("grasp", "held"): "done", ("grasp", "missed"): "retreat", ("retreat", "ok"): "failed"}
    return StateMachine(
        [grasp, retreat], table, initial="grasp", final=("done", "failed"), name="giver"
    )


def test_composite_entry_parent_first_and_exit_child_first():
    """Entering a composite runs parent then child; leaving runs child then parent."""
    log = []
    m = _nested(log, ["ok"])
    rec = TraceRecorder()
    m.add_listener(rec)
    assert run(m, AgentContext(), 10) == "done"
    assert log[:2] == ["enter grasp", "enter open"]
    i = log.index("exit close ok")
    assert log[i + 1] == "exit grasp held"
    assert [(r.source, r.outcome, r.target) for r in rec.transitions] == [
        ("grasp.open", "ok", "grasp.close"),
        ("grasp.close", "ok", "grasp.held"),
        ("grasp", "held", "done"),
    ]


def test_unmapped_child_outcome_bubbles_to_parent():
    """A leaf outcome the child table does not map is taken by the parent's table."""
    log = []
    m = _nested(log, ["missed"])
    rec = TraceRecorder()
    m.add_listener(rec)
    assert run(m, AgentContext(), 10) == "failed"
    assert ("grasp.close", "missed", "retreat") in [
        (r.source, r.outcome, r.target) for r in rec.transitions
    ]
    i = log.index("exit close missed")
    assert log[i + 1 : i + 3] == ["exit grasp missed", "enter retreat"]


def test_bubbled_outcome_unmapped_at_top_level_is_invalid():
    """An outcome that bubbles out of the top-level machine unmapped is refused at build."""
    inner = StateMachine(
        [Scripted("x", outcomes=("ok", "lost"))], {("x", "ok"): "fin"}, initial="x",
        final=("fin",), nested=True,
    )
    with pytest.raises(InvalidDefinition, match="unmapped outcome 'lost' of state 'c'"):
        StateMachine([CompositeState("c", inner)], {("c", "fin"): "done"}, initial="c")


def test_timeout_on_simulation_time():
    """A state with timeout_s yields 'timeout' once the fake clock has advanced that long."""
    a = Scripted("a", [], timeout_s=0.5)
    m = StateMachine([a], {("a", "ok"): "done", ("a", "timeout"): "late"}, initial="a",
                     final=("done", "late"))
    rec = TraceRecorder()
    m.add_listener(rec)
    ctx = AgentContext(t_s=10.0)
    m.tick(ctx)  # enters at 10.0
    ctx.t_s = 10.49
    assert m.tick(ctx) is None
    ctx.t_s = 10.5
    assert m.tick(ctx) == "late"
    assert rec.transitions[-1].t_s == 10.5


def test_composite_timeout_preempts_child():
    """A composite's timeout exits the running child first, then the composite."""
    log = []
    inner = StateMachine([Scripted("w", [], log=log)], {("w", "ok"): "fin"}, initial="w",
                         final=("fin",), nested=True)
    c = Hook("c", inner, log, timeout_s=1.0)
    m = StateMachine([c], {("c", "fin"): "done", ("c", "timeout"): "late"}, initial="c",
                     final=("done", "late"))
    ctx = AgentContext()
    m.tick(ctx)
    ctx.t_s = 1.0
    assert m.tick(ctx) == "late"
    assert log[-2:] == ["exit w timeout", "exit c timeout"]


def test_guards_select_branch_and_hold_when_false():
    """The first branch whose guard holds is taken; with none holding the state stays."""
    ctx = AgentContext()
    ctx.blackboard["go"] = None
    a = Scripted("a", ["ok"] * 5)
    m = StateMachine(
        [a, Scripted("b", [None]), Scripted("c", [None])],
        {
            ("a", "ok"): [
                Branch("b", guard=lambda c: c.blackboard["go"] == "b"),
                Branch("c", guard=lambda c: c.blackboard["go"] == "c"),
            ],
            ("b", "ok"): "done",
            ("c", "ok"): "done",
        },
        initial="a",
    )
    m.tick(ctx)
    assert m.active_path == "a"
    ctx.blackboard["go"] = "c"
    m.tick(ctx)
    assert m.active_path == "c"


def test_transition_action_runs_between_exit_and_entry():
    """A branch action sees the record and runs after the source exits, before the target enters."""
    log = []
    m = StateMachine(
        [Scripted("a", ["ok"], log=log), Scripted("b", [None], log=log)],
        {("a", "ok"): Branch("b", action=lambda c, r: log.append(f"action {r.source}->{r.target}")),
         ("b", "ok"): "done"},
        initial="a",
    )
    m.tick(AgentContext())
    assert log == ["enter a", "step a", "exit a ok", "action a->b", "enter b", "step b"]


def test_chain_bound_raises():
    """Instantaneous transition chains longer than max_chain raise."""
    a = Scripted("a", ["ok"] * 100, outcomes=("ok", "stop"))
    b = Scripted("b", ["ok"] * 100)
    m = StateMachine([a, b], {("a", "ok"): "b", ("b", "ok"): "a", ("a", "stop"): "done"},
                     initial="a", max_chain=5)
    with pytest.raises(TransitionChainExceeded, match="more than 5 transitions"):
        m.tick(AgentContext())


def test_listener_records_are_frozen_and_complete():
    """Listeners get one frozen record per transition with tick, time, agent and paths."""
    m = StateMachine([Scripted("a", [None, "ok"])], {("a", "ok"): "done"}, initial="a",
                     name="giver")
    rec = TraceRecorder()
    m.add_listener(rec)
    ctx = AgentContext(t_s=0.0)
    run(m, ctx, 5, dt=0.25)
    (r,) = rec.transitions
    got = (r.tick, r.t_s, r.agent, r.source, r.outcome, r.target)
    assert got == (2, 0.25, "giver", "a", "ok", "done")
    with pytest.raises(AttributeError):
        r.outcome = "x"


def test_same_inputs_same_trace():
    """Two runs with the same scripted inputs give identical traces."""
    traces = []
    for _ in range(2):
        log = []
        m = _nested(log, [None, None, "missed"])
        rec = TraceRecorder()
        m.add_listener(rec)
        run(m, AgentContext(), 20)
        traces.append(rec.records)
    assert traces[0] == traces[1]
    assert len(traces[0]) == 3


def test_start_at_a_nested_state():
    """start(at=...) enters the composite ancestors, then the named child."""
    log = []
    m = _nested(log, ["ok"])
    m.start(AgentContext(), at="grasp.close")
    assert m.active_path == "grasp.close"
    assert log == ["enter grasp", "enter close"]
    with pytest.raises(InvalidDefinition, match="not a state path"):
        m.start(AgentContext(), at="grasp.nope")
