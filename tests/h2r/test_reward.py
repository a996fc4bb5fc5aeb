"""Reward terms of the reach environment against hand-computed values."""

import numpy as np
import pytest

from fsm_handover.scenarios.h2r.env import RewardWeights, reward_terms


def test_distance_term_is_minus_the_distance():
    """Away from the object r_d is minus the grip-to-target distance (3-4-0 triangle: 0.05 m)."""
    t = reward_terms(np.zeros(3), np.array([0.03, 0.04, 0.0]), np.eye(3), np.array([0, 1.0, 0]),
                     False, False)
    assert t.r_d == pytest.approx(-0.05)
    assert t.r_o == pytest.approx(0.0)
    assert t.total == pytest.approx(-0.05)


def test_success_gives_two_and_needs_contact():
    """Within 9 cm and touching, r_d = 2; within 9 cm but not touching, it stays -d."""
    ok = reward_terms(np.zeros(3), np.array([0.08, 0, 0]), np.eye(3), np.array([0, 1.0, 0]),
                      True, False)
    no = reward_terms(np.zeros(3), np.array([0.08, 0, 0]), np.eye(3), np.array([0, 1.0, 0]),
                      False, False)
    assert ok.success
    assert ok.r_d == 2.0
    assert not no.success
    assert no.r_d == pytest.approx(-0.08)


def test_orientation_term_is_cosine_minus_one():
    """r_o = u_t,z . u_g,y - 1: 60 degrees between them gives -0.5, opposite gives -2."""
    u = np.array([0.0, np.cos(np.pi / 3), np.sin(np.pi / 3)])
    t = reward_terms(np.zeros(3), np.zeros(3), np.eye(3), u, False, False)
    assert t.r_o == pytest.approx(-0.5)
    assert reward_terms(np.zeros(3), np.zeros(3), np.eye(3), np.array([0, -1.0, 0]), False,
                        False).r_o == pytest.approx(-2.0)


def test_weighted_sum_with_collision():
    """r = w_d r_d + w_o r_o + w_c r_c with r_c = 1 on a collision."""
    w = RewardWeights(w_d=2.0, w_o=0.5, w_c=-3.0)
    u = np.array([0.0, np.cos(np.pi / 3), np.sin(np.pi / 3)])
    t = reward_terms(np.zeros(3), np.array([0.1, 0, 0]), np.eye(3), u, False, True, w)
    assert t.r_c == 1.0
    assert t.total == pytest.approx(2.0 * -0.1 + 0.5 * -0.5 - 3.0)
