"""Tests of the marker stability monitor on scripted position sequences (simulation time)."""

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import StabilityMonitor

DT_S = 1.0 / 30.0
THRESHOLD_M = 0.005


def _run(monitor, times, positions):
    return [monitor.update(t, p) for t, p in zip(times, positions, strict=True)]


def test_still_marker_becomes_stable_after_hold():
    """A still position is stable from the first frame at or after hold_s, not before."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    times = [k * DT_S for k in range(30)]
    out = _run(mon, times, [np.array([0.5, 0.1, 0.8])] * 30)
    first = out.index(True)
    assert times[first] == pytest.approx(0.5)
    assert all(out[first:])
    assert not any(out[:first])
    assert mon.stable
    assert mon.run_start_s == 0.0


def test_jitter_above_threshold_is_never_stable():
    """Frame-to-frame changes at or above the threshold never become stable."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    rng = np.random.default_rng(0)
    pos = [np.array([0.0, 0.0, 1.0])]
    for _ in range(89):
        step = rng.normal(size=3)
        pos.append(pos[-1] + step / np.linalg.norm(step) * THRESHOLD_M * 1.2)
    assert not any(_run(mon, [k * DT_S for k in range(90)], pos))


def test_jitter_below_threshold_becomes_stable():
    """Noise well under the threshold does not prevent stability."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    rng = np.random.default_rng(1)
    base = np.array([0.3, -0.2, 0.9])
    pos = [base + rng.uniform(-1, 1, 3) * THRESHOLD_M * 0.25 for _ in range(30)]
    out = _run(mon, [k * DT_S for k in range(30)], pos)
    assert out[15]
    assert out[-1]
    assert not out[14]


def test_dropout_resets_and_needs_a_fresh_hold():
    """A missed frame makes it unstable; stability returns only hold_s after it resumes."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    p = np.array([0.1, 0.2, 0.3])
    times = [k * 0.1 for k in range(20)]
    seq = [p] * 8 + [None] + [p] * 11
    out = _run(mon, times, seq)
    assert out[5:8] == [True, True, True]
    assert out[8] is False
    # resumes at k = 9 (t = 0.9): stable again from t = 1.4 (k = 14)
    assert out[9:14] == [False] * 5
    assert out[14] is True
    assert mon.update(2.0, None) is False
    assert mon.last_position_m is None


def test_jump_restarts_the_hold_at_the_jump():
    """A jump above the threshold resets; the new run starts at the jumped-to detection."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    a, b = np.zeros(3), np.array([0.0, 0.0, 0.05])
    times = [k * 0.1 for k in range(16)]
    out = _run(mon, times, [a] * 7 + [b] * 9)
    assert out[6] is True
    assert out[7] is False
    assert mon.run_start_s == pytest.approx(0.7)
    assert out[11] is False
    assert out[12] is True


def test_exactly_at_hold_boundary_counts_as_stable():
    """A run of exactly hold_s is stable (also with accumulated float time); just under is not."""
    mon = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    p = np.ones(3)
    assert _run(mon, [0.0, 0.25, 0.5], [p, p, p]) == [False, False, True]
    mon2 = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    assert _run(mon2, [0.0, 0.25, 0.4999], [p, p, p]) == [False, False, False]
    mon3 = StabilityMonitor(THRESHOLD_M, hold_s=0.5)
    t, out = 0.0, []
    for _ in range(6):  # 0.1 added five times is 0.49999999999999994
        out.append(mon3.update(t, p))
        t += 0.1
    assert out == [False] * 5 + [True]


def test_change_exactly_at_threshold_is_a_jump():
    """A change equal to the threshold is not "less than" it and resets the run."""
    mon = StabilityMonitor(0.01, hold_s=0.2)
    out = _run(mon, [0.0, 0.1, 0.2, 0.3], [np.zeros(3)] * 3 + [np.array([0.01, 0, 0])])
    assert out == [False, False, True, False]


def test_bad_arguments_raise():
    """Non-positive threshold, negative hold and time going backwards raise clearly."""
    with pytest.raises(FsmHandoverError, match="threshold_m"):
        StabilityMonitor(0.0)
    with pytest.raises(FsmHandoverError, match="hold_s"):
        StabilityMonitor(0.01, hold_s=-1.0)
    mon = StabilityMonitor(0.01)
    mon.update(1.0, np.zeros(3))
    with pytest.raises(FsmHandoverError, match="backwards"):
        mon.update(0.5, np.zeros(3))
