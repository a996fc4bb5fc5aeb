"""Tests of diagram export from a nested machine definition."""

from __future__ import annotations

from fsm_handover.diagram import to_dot, to_mermaid
from fsm_handover.machine import CompositeState, State, StateMachine


def _machine():
    inner = StateMachine(
        [State("open", outcomes=("ok",)), State("close", outcomes=("ok", "missed"), timeout_s=2.0)],
        {("open", "ok"): "close", ("close", "ok"): "held", ("close", "timeout"): "held"},
        initial="open",
        final=("held",),
        nested=True,
    )
    return StateMachine(
        [CompositeState("grasp", inner), State("retreat", outcomes=("ok",))],
        {("grasp", "held"): "done", ("grasp", "missed"): "retreat", ("retreat", "ok"): "failed"},
        initial="grasp",
        final=("done", "failed"),
        name="giver",
    )


def test_mermaid_nests_composites_marks_finals_and_timeouts():
    """Mermaid output has a nested state block, final markers and a timeout edge."""
    text = to_mermaid(_machine())
    lines = text.splitlines()
    assert lines[0] == "stateDiagram-v2"
    assert '    state "grasp" as grasp {' in lines
    assert '        state "close" as grasp__close' in lines
    assert "        grasp__close --> grasp__held: timeout (2 s)" in lines
    assert "        [*] --> grasp__open" in lines
    assert "    grasp --> retreat: missed" in lines
    assert "    done --> [*]" in lines
    assert "    failed --> [*]" in lines
    assert "    class grasp__held,done,failed final" in lines


def test_dot_uses_clusters_and_double_circles():
    """DOT output puts the composite in a cluster and finals in double circles."""
    text = to_dot(_machine())
    assert text.startswith('digraph "giver" {')
    assert "subgraph cluster_grasp {" in text
    assert 'done [label="done", shape=doublecircle];' in text
    assert 'grasp__close -> grasp__held [label="timeout (2 s)", style=dashed];' in text
    assert "ltail=cluster_grasp" in text
    assert text.count("{") == text.count("}")
