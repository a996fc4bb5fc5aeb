"""Robot-to-robot episodes that once released the shaft to nobody: the giver's estimate rang
(two ticks of latency) or was noisy (3.2 Nm of torque noise) and crossed the release threshold
for a single FSM tick while the receiver was stopped on its reflex or had missed its grasp.
With the release confirmed over ``handover.release_confirm_s`` each ends in a safe state, the
shaft held; and one robot-to-human episode that released to nobody under a torque bias
before the giver re-estimated its bias at the hold. Slow-marked (each simulates about 45 s;
all five pass on main 85f6207 and later); the unit test of the confirmation is
``tests/states/test_transitions.py::test_a_ringing_estimate_is_no_pull``."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.parametrize(("example", "seed", "overrides"), [
    ("shaft_handover_csi.yaml", 532280377, ["reality.profile=harsh"]),
    ("shaft_handover_cse.yaml", 3041819960, ["reality.profile=harsh"]),
    ("shaft_handover_cse.yaml", 3366032867, ["reality.profile=harsh"]),
    ("shaft_handover_csi.yaml", 3767400454, ["reality.torque_noise_Nm=3.2"]),
])
def test_no_release_to_nobody(example, seed, overrides):
    sc = load_scenario(str(ROOT / "examples" / example), overrides)
    s = run_episode(sc, seed=seed).summary
    assert s["outcome"] not in ("drop", "premature_release"), s["outcome"]
    assert not s["object_dropped"]


@pytest.mark.slow
def test_the_r2h_giver_under_a_torque_bias_releases_only_to_the_person():
    """Robot-to-human at 4 Nm of torque-sensor bias, seed 66394455: without the hold's
    re-estimation the giver read the bias as a -6 N pull and released the shaft to a person
    who had never touched it (`premature_release`); with it the person takes the shaft."""
    sc = load_scenario(str(ROOT / "examples" / "robot_to_human.yaml"),
                       ["reality.torque_bias_Nm=4"])
    s = run_episode(sc, seed=66394455).summary
    assert s["outcome"] == "success", s["outcome"]
    assert s["t_hand_touch_s"] is not None
    assert s["t_hand_touch_s"] < s["t_giver_released_s"]
