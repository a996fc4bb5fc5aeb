"""Several ``--sweep`` in one campaign: one key at a time (not a grid), the plan, the
summary, curves.png with a panel per key, resume refusing another sweep list, bad input
through the CLI, and a campaign folder written before several sweeps existed (resumed and
rebuilt by this code)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import dice_kind  # noqa: F401 - registers the `dice` kind
import pytest
from run_fields import strip
from test_report import CHROMIUM, check_page

from fsm_handover import report
from fsm_handover.campaign import (
    campaign_plan,
    campaign_summary,
    read_trials,
    run_campaign,
    trial_seeds,
)
from fsm_handover.cli import main
from fsm_handover.config import to_dict
from fsm_handover.scenarios import load_scenario
from fsm_handover.stats import wilson_interval

TESTS = Path(__file__).resolve().parent
H2R = TESTS.parent / "examples" / "human_to_robot.yaml"
OLD = TESTS / "data" / "campaign_before_sweeps"
NOISE, LATENCY = "reality.torque_noise_Nm=0,0.1,0.2", "reality.latency_ticks=0,1,2"


def at(d: dict, key: str):
    for part in key.split("."):
        d = d[part]
    return d


def test_two_sweeps_are_one_key_at_a_time_with_the_others_at_the_scenarios_value():
    """Two keys of 3 values: 6 groups (3 + 3, not a 3 x 3 grid) labelled key=value, each
    setting its own key only (the other at the scenario's value, read from the file alone),
    the value equal to the scenario's a group under each key, the same seeds per group."""
    plan = campaign_plan(H2R, trials=2, sweep=[NOISE, LATENCY], seed=7)
    base = to_dict(load_scenario(H2R))
    assert plan["sweep"] == [NOISE, LATENCY]
    assert [g["params"] for g in plan["groups"]] == [
        {"reality.torque_noise_Nm": v} for v in ("0", "0.1", "0.2")] + [
        {"reality.latency_ticks": v} for v in ("0", "1", "2")]
    for g in plan["groups"]:
        (key, value), = g["params"].items()
        other = LATENCY.split("=")[0] if key == NOISE.split("=")[0] else NOISE.split("=")[0]
        assert g["overrides"] == [f"{key}={value}"]
        assert at(g["scenario"], key) == float(value)
        assert at(g["scenario"], other) == at(base, other)
    seeds = trial_seeds(7, 2)
    assert plan["trials"] == [[g * 2 + i, s] for g in range(6) for i, s in enumerate(seeds)]


def test_one_sweep_keeps_the_plan_layout_of_a_single_sweep():
    """One --sweep (a list of one) gives the plan a single sweep text gives: ``sweep`` is
    that text, as in the campaign folders written before several sweeps."""
    one = campaign_plan(H2R, trials=1, sweep=[LATENCY])
    assert one == campaign_plan(H2R, trials=1, sweep=LATENCY)
    assert one["sweep"] == LATENCY
    old = json.loads((OLD / "campaign.json").read_text())
    assert set(one) == set(old)
    assert [set(g) for g in one["groups"]] == [set(g) for g in old["groups"][:1]] * 3


def test_summary_counts_the_outcomes_of_each_value_of_each_key():
    """campaign_summary on made-up trials: each group's counts and Wilson interval are
    those of its own trials (same seeds in both keys' groups, told apart by params)."""
    plan = campaign_plan(H2R, trials=3, sweep=["tilt_deg=0,random", LATENCY])
    outcomes = ["success", "success", "no_grasp"]
    trials = [{"index": i, "seed": s, "params": plan["groups"][i // 3]["params"],
               "success": outcomes[(i + i // 3) % 3] == "success",
               "outcome": outcomes[(i + i // 3) % 3], "duration_s": 1.0}
              for i, s in plan["trials"]]
    s = campaign_summary(plan, trials)
    assert s["sweep"] == ["tilt_deg=0,random", LATENCY]
    assert s["trials"] == 15
    for gi, g in enumerate(s["groups"]):
        mine = [outcomes[(i + gi) % 3] for i in range(gi * 3, gi * 3 + 3)]
        assert g["params"] == plan["groups"][gi]["params"]
        assert g["outcomes"] == {o: mine.count(o) for o in sorted(set(mine))}
        assert g["success_ci95"] == list(wilson_interval(mine.count("success"), 3))
    assert s["groups"][0]["paper_success_rate"] is not None  # the tilt's own group field
    assert "paper_success_rate" not in s["groups"][2]


def test_curves_have_a_panel_per_key_numeric_or_categorical(monkeypatch, tmp_path):
    """curves.png: one panel per key, in the order swept; the tilt (a value `random`) on a
    categorical axis, the latency at its values; each point the group's rate, its error
    bar the Wilson interval."""
    plan = campaign_plan(H2R, trials=4, sweep=["tilt_deg=0,30,random", "reality.latency_ticks=0,2"])
    wins = [4, 2, 0, 3, 1]
    trials = [{"index": i, "seed": s, "params": plan["groups"][i // 4]["params"],
               "success": i % 4 < wins[i // 4], "outcome": "x"} for i, s in plan["trials"]]
    figs = []
    monkeypatch.setattr(report, "_png", lambda fig, path=None: figs.append(fig) or "")
    report._curves(plan, trials, tmp_path / "curves.png")
    axes = [a for a in figs[0].axes if a.get_visible()]
    assert [a.get_xlabel() for a in axes] == ["tilt_deg", "reality.latency_ticks"]
    for ax, xs, w in ((axes[0], [0, 1, 2], wins[:3]), (axes[1], [0, 2], wins[3:])):
        line = ax.lines[0]
        assert list(line.get_xdata()) == xs
        assert list(line.get_ydata()) == pytest.approx([100 * n / 4 for n in w])
        assert [t.get_text() for t in ax.get_xticklabels()] == [
            str(g["params"][ax.get_xlabel()]) for g in plan["groups"]
            if ax.get_xlabel() in g["params"]]
        bars = ax.collections[0].get_segments()  # the error bars, bottom to top
        for seg, n in zip(bars, w, strict=True):
            lo, hi = wilson_interval(n, 4)
            assert [seg[0][1], seg[1][1]] == pytest.approx([100 * lo, 100 * hi])


@pytest.mark.parametrize(("sweeps", "expect"), [
    ((LATENCY, "reality.latency_ticks=3,4"),
     "key 'reality.latency_ticks': --sweep: this key is swept twice"),
    ((NOISE, "reality.torque_noize_Nm=1,2"), "key 'reality.torque_noize_Nm': --sweep: unknown key"),
    ((NOISE, "reality=1,2"), "key 'reality': --sweep works on scalar keys only"),
    ((NOISE, "reality.latency_ticks=0,1,0"), "key 'reality.latency_ticks': --sweep: value(s) 0 "
                                             "given more than once"),
    ((NOISE, "reality.latency_ticks=0,1.5"), "key 'reality.latency_ticks'"),
])
def test_bad_sweeps_exit_2_naming_the_key_before_anything_runs(tmp_path, capsys, sweeps,
                                                               expect):
    """A key swept twice, an unknown key, a section, a value given twice for a key, a bad
    value of the second sweep: exit 2 naming the key; no trial runs."""
    args = [x for s in sweeps for x in ("--sweep", s)]
    assert main(["campaign", str(H2R), "--trials", "1", "--workers", "1", "--out",
                 str(tmp_path / "c"), *args]) == 2
    err = capsys.readouterr().err
    assert expect in err, err
    assert not (tmp_path / "c").exists()


def test_resume_refuses_another_sweep_list_and_runs_the_same_one(tmp_path, capsys):
    """--resume with a sweep missing, another added, other values or another order: exit 2
    saying what differs, nothing run; with the same list it runs the trials not recorded
    (without --sweep: the folder from before several sweeps, below)."""
    path = tmp_path / "dice.yaml"
    path.write_text("kind: dice\n")
    out = tmp_path / "c"
    a, b = "p_success=0.2,0.9", "episode_timeout_s=1,2"
    run_campaign(path, trials=1, sweep=[a, b], workers=1, out_dir=out, progress=False,
                 report=False)
    before = (out / "trials.jsonl").read_text()
    for sweeps, expect in (
            ([a], "sweep: episode_timeout_s swept in the campaign, not now"),
            ([a, b, "seed=1,2"], "sweep: seed swept now, not in the campaign"),
            ([a, "episode_timeout_s=1,3"],
             "sweep episode_timeout_s: values 1,2 in the campaign, 1,3 now"),
            ([b, a], "sweep: keys in the order p_success, episode_timeout_s in the campaign, "
                     "episode_timeout_s, p_success now")):
        args = [x for s in sweeps for x in ("--sweep", s)]
        assert main(["campaign", "--resume", str(out), *args]) == 2
        assert expect in capsys.readouterr().err
    assert (out / "trials.jsonl").read_text() == before
    lines = before.splitlines(keepends=True)
    (out / "trials.jsonl").write_text("".join(lines[:2]))
    assert main(["campaign", "--resume", str(out), "--workers", "1", "--sweep", a,
                 "--sweep", b]) == 1
    assert [strip(json.loads(x)) for x in (out / "trials.jsonl").read_text().splitlines()] == [
        strip(json.loads(x)) for x in lines]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sweep"] == [a, b]
    assert [g["params"] for g in summary["groups"]] == [
        {"p_success": "0.2"}, {"p_success": "0.9"}, {"episode_timeout_s": "1"},
        {"episode_timeout_s": "2"}]


def test_a_campaign_folder_from_before_several_sweeps_resumes_and_rebuilds(tmp_path,
                                                                           monkeypatch):
    """The folder written by the code before several sweeps (tests/data, its scenario path
    relative): with two trials removed, --resume runs them and ends with that code's
    trials.jsonl and summary.json; `report` rebuilds its report.html, the same page as that
    code's up to the embedded images."""
    out = tmp_path / "old"
    shutil.copytree(OLD, out)
    shutil.move(out / "dice.yaml", tmp_path / "dice.yaml")
    monkeypatch.chdir(tmp_path)  # the plan names its scenario as `dice.yaml`
    lines = (OLD / "trials.jsonl").read_text().splitlines(keepends=True)
    (out / "trials.jsonl").write_text("".join(lines[:1] + lines[3:]))
    assert main(["campaign", "--resume", str(out), "--workers", "1"]) == 1
    assert [strip(t) for t in read_trials(out / "trials.jsonl")] == [
        strip(json.loads(x)) for x in lines]
    assert strip(json.loads((out / "summary.json").read_text())) == strip(
        json.loads((OLD / "summary.json").read_text()))
    assert json.loads((out / "campaign.json").read_text()) == json.loads(
        (OLD / "campaign.json").read_text())
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0

    def text(p: Path) -> str:
        return re.sub(r'src="data:image/png;base64,[^"]+"', "", p.read_text())

    assert text(out / "report.html") == text(OLD / "report.html")


@pytest.mark.skipif(CHROMIUM is None, reason="needs chromium (installed by .ci/run)")
def test_a_two_key_campaign_report_renders_with_every_groups_numbers(tmp_path):
    """A two-key campaign's report.html in headless Chromium: it renders, its images decode,
    each group's label, rate and interval as in summary.json, both sweeps named; the
    rebuilt page is the same; curves.png has two panels side by side."""
    from PIL import Image

    path = tmp_path / "dice.yaml"
    path.write_text("kind: dice\n")
    out = tmp_path / "c"
    s = run_campaign(path, trials=3, sweep=["p_success=0.1,0.9", "episode_timeout_s=1,2"],
                     workers=1, out_dir=out, progress=False)
    assert [g["trials"] for g in s["groups"]] == [3] * 4
    before = (out / "report.html").read_text()
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").read_text() == before
    dom = check_page(out / "report.html")
    assert "p_success=0.1,0.9; episode_timeout_s=1,2" in dom
    for g in s["groups"]:
        (k, v), = g["params"].items()
        lo, hi = g["success_ci95"]
        assert (f"<td>{k}={v}</td><td class=\"num\">3</td>"
                f"<td class=\"num\">{round(3 * g['success_rate'])}</td>"
                f"<td>{100 * g['success_rate']:.1f} %</td>"
                f"<td>[{100 * lo:.1f}, {100 * hi:.1f}] %</td>") in dom
    w1 = Image.open(out / "curves.png").size[0]
    assert w1 == 2 * 550  # two panels of 5.5 in at 100 dpi
    assert dom.count("<img") == 3  # curves, outcome bars, distributions
