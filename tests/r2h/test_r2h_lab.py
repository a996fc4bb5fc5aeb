"""The robot-to-human kind under the example's `reality: lab`: a short campaign fails safe."""

from __future__ import annotations

from pathlib import Path

from fsm_handover.campaign import run_campaign
from fsm_handover.scenarios.r2h.judge import OUTCOMES

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot_to_human.yaml"
UNSAFE = ("unsafe_contact", "drop", "premature_release", "excess_force")


def test_short_lab_campaign_fails_safe(tmp_path):
    """Two lab trials (the example's profile): whatever the rate, no unsafe outcome, every
    outcome documented."""
    s = run_campaign(EXAMPLE, trials=2, workers=2, seed=5, out_dir=tmp_path, progress=False)
    assert set(s["outcomes"]) <= set(OUTCOMES), s["outcomes"]
    assert not set(s["outcomes"]) & set(UNSAFE), s["outcomes"]
    print(f"\nr2h lab: {s['success_rate']:.0%} of {s['trials']} ({s['outcomes']})")
