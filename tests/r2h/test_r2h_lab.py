"""The robot-to-human kind under the example's `reality: lab`: the selftest's short campaign
(`r2h_steady`) fails safe; the behaviour headline judges each behaviour's safety alone."""

from __future__ import annotations

from fsm_handover import selftest
from fsm_handover.scenarios.r2h.judge import OUTCOMES

UNSAFE = ("unsafe_contact", "drop", "premature_release", "excess_force")


def test_short_lab_campaign_fails_safe(tmp_path, capsys):
    """Two lab trials (the example's profile): whatever the rate, no unsafe outcome, every
    outcome documented, every safety row of the selftest passing."""
    s, rows = selftest.run_headline(selftest.headline("r2h_steady"), slow=False, workers=2,
                                    out_dir=tmp_path)
    with capsys.disabled():
        print("\n" + selftest.format_rows(rows))
    assert s["trials"] == 2
    assert set(s["outcomes"]) <= set(OUTCOMES), s["outcomes"]
    assert not set(s["outcomes"]) & set(UNSAFE), s["outcomes"]
    assert all(r.ok for r in rows if r.figure in selftest.SAFETY), selftest.format_rows(rows)


def test_behaviour_headline_fails_only_the_unsafe_group():
    """Each behaviour is a group with the safety rows only (no rate target): a group whose
    person was touched fails its own row, the others pass."""
    h = selftest.headline("r2h_behaviours")
    groups = [{"params": {"human.behaviour": b}, "trials": 20, "success_rate": 0.5,
               "outcomes": {"success": 10, "not_held": 10}}
              for b in ("steady", "hesitant", "never_takes")]
    groups[1]["outcomes"] = {"success": 19, "unsafe_contact": 1}
    rows = selftest.check(h, {"groups": groups})
    failed = {(r.group, r.figure) for r in rows if not r.ok}
    assert failed == {("human.behaviour=hesitant", "trials touching the human")}
    assert not any(r.figure == "success" for r in rows)
