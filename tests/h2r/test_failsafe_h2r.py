"""Human-to-robot episodes that once ended with the robot dropping the banana: the closing
fingers settled on it without a grip (one finger or the palm on it) after their pull had made
the person let go, or after the robot had taken its load, and the machine opened the hand to
try again (Grasp ``retry``, BackOff). The grasp now ends ``partial_grip`` and keeps the hand
closed (``safe_hold``): the banana stays in the hand, judged ``miss``. Seeds from the camera
sweep of 2026-12-24 (``benchmarks/results/2026-12-24_reality_lab/h2r_faults_b45_banana/``),
where all four had dropped."""

from __future__ import annotations

from pathlib import Path

import pytest

from fsm_handover.runner import run_episode
from fsm_handover.scenarios import load_scenario

ROOT = Path(__file__).resolve().parents[2]
CASES = [
    (3389259093, "reality.hand_eye_error_mm=25"),  # the person let go on the close's pull
    (2165957773, "reality.depth_noise_std_m=0.03"),  # ... once the robot took its load
    (3389259093, "reality.depth_noise_std_m=0.03"),
    (1559739231, "reality.depth_noise_std_m=0.03"),
]


def _episode(seed: int, override: str) -> dict:
    sc = load_scenario(str(ROOT / "examples" / "human_to_robot.yaml"),
                       ["object=banana", override])
    return run_episode(sc, seed=seed).summary


def _kept(s: dict) -> None:
    assert s["outcome"] == "miss", (s["outcome"], s["failure"])
    assert s["failure"] == "grasp:partial_grip"
    assert s["human_release"] is not None  # the person had let go: the hand holds it
    assert s["object_in_hand_links"], "the banana is no longer in the hand"
    assert not s["human_contacts"]


def test_a_grasp_that_settles_without_a_grip_keeps_the_object_the_person_let_go_of():
    _kept(_episode(*CASES[0]))


@pytest.mark.slow
@pytest.mark.parametrize(("seed", "override"), CASES[1:])
def test_the_other_dropping_partial_grips_keep_the_banana(seed, override):
    _kept(_episode(seed, override))
