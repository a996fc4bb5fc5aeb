"""The shipped PPO reach policy in a whole human-to-robot episode (default install, numpy)."""

from pathlib import Path

import pytest

from fsm_handover import run_episode
from fsm_handover.scenarios import load_scenario
from fsm_handover.trace import TransitionRecord

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "human_to_robot.yaml"

NOT_REACHING = (
    "the shipped policy (PPO, trained for a fraction of the paper's 800k steps on a shared "
    "2-core machine) does not reach the presented object; see fsm_handover/models/ppo_reach.md")


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=NOT_REACHING)
def test_shipped_policy_reaches_the_presented_object():
    """controllers.reach: policy with no policy_path: the receiver's reach, driven by the
    shipped policy, ends with the grip pad on the object (reach --reached--> grasp) and the
    truth finds the object taken from the human, nobody touched wrongly."""
    sc = load_scenario(EXAMPLE, ["controllers.reach=policy", "tilt_deg=0",
                                 "episode_timeout_s=9"])
    res = run_episode(sc, seed=2)
    reach = [r for r in res.records if isinstance(r, TransitionRecord)
             and r.agent == "receiver" and r.source == "reach"]
    assert [r.outcome for r in reach] == ["reached"], reach
    s = res.summary
    assert s["human_contacts"] == []
    assert s["wrong_contacts"] == []
    assert s["outcome"] == "success", s["failure"]
