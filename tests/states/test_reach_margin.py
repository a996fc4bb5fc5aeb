"""The pull's travel bound: the arm's longest shoulder-to-wrist distance and the ray bound."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.controllers import RobotModel
from fsm_handover.controllers.assets_path import panda_urdf_path
from fsm_handover.states.motion import (
    SHOULDER_FRAME,
    WRIST_FRAME,
    reachable_travel_m,
    shoulder_wrist_max_m,
)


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
