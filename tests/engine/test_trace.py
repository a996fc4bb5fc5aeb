"""Tests of the trace records and their JSON Lines round trip."""

from __future__ import annotations

import math

import numpy as np

from fsm_handover.trace import SignalRecord, TransitionRecord, read_trace, write_trace


def test_round_trip_is_lossless(tmp_path):
    """Records written and read back compare equal, floats bit for bit."""
    rng = np.random.default_rng(3)
    records = [
        TransitionRecord(1, 0.01, "giver", "detect", "found", "grasp.pregrasp", {"n": 2}),
        TransitionRecord(7, 1 / 3, "receiver", "approach", "contact", "close"),
        SignalRecord(0.1, "giver", "wrench_ee_N", rng.normal(size=6)),
        SignalRecord(float(rng.random()), "receiver", "state", "approach"),
        SignalRecord(0.2, "giver", "gripper_width_m", 0.0123456789012345),
        SignalRecord(0.3, "giver", "nan", math.inf),
        SignalRecord(0.4, "giver", "flag", True),
    ]
    path = tmp_path / "trace.jsonl"
    write_trace(path, records)
    back = read_trace(path)
    assert back == records
    assert back[2].value == tuple(records[2].value)
    assert path.read_text().count("\n") == len(records)


def test_numpy_values_are_frozen_to_tuples():
    """Array values become tuples of floats so records stay immutable and hashable."""
    r = SignalRecord(0.0, "a", "x", np.array([1.0, 2.0]))
    assert r.value == (1.0, 2.0)
    assert isinstance(r.value[0], float)
    hash(r)
