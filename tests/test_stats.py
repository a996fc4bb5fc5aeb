"""Tests of the summary statistics."""

from __future__ import annotations

import pytest

from fsm_handover.stats import median_max, median_p95, wilson_interval


def test_wilson_matches_hand_computed_values():
    """Wilson 95 % bounds match values computed by hand (and published tables)."""
    lo, hi = wilson_interval(48, 50)
    assert lo == pytest.approx(0.8654, abs=1e-4)
    assert hi == pytest.approx(0.9890, abs=1e-4)
    lo, hi = wilson_interval(0, 10)
    assert lo == 0.0
    assert hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0)


def test_wilson_rejects_bad_counts():
    """More successes than trials is refused."""
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)


def test_median_p95_and_max():
    """Order statistics of a known sequence."""
    assert median_p95([1.0, 2.0, 3.0, 4.0, 5.0]) == {"median": 3.0, "p95": 4.8}
    assert median_max([3.0, None, 1.0]) == {"median": 2.0, "max": 3.0}
    assert median_p95([]) == {"median": None, "p95": None}


def test_wilson_bounds_are_exact_at_all_or_none():
    """At n of n successes the upper bound is exactly 1 (not 1 - 1e-16 below the rate, which
    made the campaign report's error bars negative), at 0 of n the lower bound exactly 0."""
    from fsm_handover.stats import wilson_interval

    for n in (1, 7, 10, 100):
        assert wilson_interval(n, n)[1] == 1.0
        assert wilson_interval(0, n)[0] == 0.0
        assert wilson_interval(n, n)[0] < 1.0
