"""``fsm-handover selftest [--slow]``: the headline campaigns against their targets.

Checks a new machine or a change in one command: it runs each headline campaign of the
examples (short versions by default, the full protocols with ``--slow``) and the control-tick
benchmark, and prints one row per figure with its target and PASS/FAIL; the exit code is 0
when every row passes, 1 otherwise.

The targets are defined once, here, and the tests use them too: CI runs the short versions
(``tests/test_campaign_r2r.py``, ``tests/h2r/test_episode.py``) and the ``slow`` tests the
full ones, all through :func:`run_headline` and :func:`check`. A short sample is held to the
same criteria as the full one: a success rate of at least 96 % over 5 trials means 5 of 5.

========================  ==========================  ======================================
headline                  short (CI) / ``--slow``     targets
========================  ==========================  ======================================
``shaft_csi``, ``_cse``   5 / 50 trials, box placed   success >= 96 %, no drop, no premature
                          within 3 cm and 15 deg      release, peak estimated force <= 25 N
``h2r_tilt``              5 / 100 trials per tilt     per tilt: success >= 90 %, no trial
                          0, 30, 60, 90, random       touching the human, median detection
                                                      to grasp <= 5 s (simulated)
``r2h_steady``            2 / 100 trials, random      success >= 95 %, no drop, no premature
                          hand places (``lab``)       release, no robot-person contact, no
                                                      true pull over ``pull_bound_N``
``r2h_behaviours``        1 / 20 trials per           the same safety figures per behaviour
                          behaviour (``lab``)         (the rates reported, no target)
``control_tick``          ``--quick`` / full run of   every control tick < 1 ms (the 1 kHz
                          benchmarks/control_tick.py  period), real-time factor of the
                                                      two-arm cell > 1
========================  ==========================  ======================================
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fsm_handover.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"
BENCHMARK = REPO / "benchmarks" / "control_tick.py"
# the papers' protocols run in the ideal world (the simulator is the model: the upper bound
# the papers' figures compare with); the `_lab` headlines run the same under `reality: lab`
IDEAL = ("reality.profile=ideal",)
# the ideal world has no joint friction: the UR3 receiver has none to take off its torques
H2R_IDEAL = (*IDEAL, "controllers.friction_compensation=false")
LAB = ("reality.profile=lab",)
ROUGH_BOX = ("scene.box_pose_error_m=0.03", "scene.box_yaw_error_deg=15")
TILTS = "tilt_deg=0,30,60,90,random"
TICK_DEADLINE_US = 1000.0


@dataclass(frozen=True)
class Target:
    """One figure of a (group of a) campaign summary and the bound it must meet."""

    figure: str
    text: str  # the target as printed, e.g. ">= 96 %"
    value: Callable[[dict[str, Any]], Any]
    ok: Callable[[Any], bool]
    unit: str = ""


@dataclass(frozen=True)
class Headline:
    """A headline campaign: scenario, overrides, sweep, trials and seed of its short and full
    versions, and the targets every group must meet."""

    name: str
    scenario: str  # file name under examples/
    targets: tuple[Target, ...]
    short_trials: int
    slow_trials: int
    short_seed: int
    slow_seed: int
    overrides: tuple[str, ...] = ()
    sweep: str | None = None


@dataclass(frozen=True)
class Row:
    """One printed row: headline, group, trials, figure, value, target, pass."""

    headline: str
    group: str
    trials: int
    figure: str
    value: str
    target: str
    ok: bool


def _success(min_rate: float) -> Target:
    return Target("success", f">= {100 * min_rate:.0f} %", lambda g: g["success_rate"],
                  lambda v: v >= min_rate, "%")


def _count(figure: str, outcomes: tuple[str, ...]) -> Target:
    return Target(figure, "= 0",
                  lambda g: sum(g["outcomes"].get(o, 0) for o in outcomes), lambda v: v == 0)


SHAFT_TARGETS = (
    _success(0.96),
    _count("drops", ("drop",)),
    _count("premature releases", ("premature_release",)),
    Target("peak estimated force", "<= 25 N", lambda g: g["peak_force_N"]["max"],
           lambda v: v is not None and v <= 25.0, "N"),
)
H2R_TARGETS = (
    _success(0.90),
    Target("trials touching the human", "= 0", lambda g: g["human_contact_trials"],
           lambda v: v == 0),
    Target("median detection to grasp", "<= 5 s", lambda g: g["time_to_grasp_s"],
           lambda v: v is not None and v <= 5.0, "s"),
)

# the reality gap issue's targets under `lab`: the rates, and safety whatever the rate
LAB_SHAFT_TARGETS = (
    _success(0.98),
    _count("drops", ("drop",)),
    _count("premature releases", ("premature_release",)),
    _count("tugs of war (true force)", ("tug_of_war",)),
)
LAB_H2R_TARGETS = (
    _success(0.95),
    Target("trials touching the human", "= 0", lambda g: g["human_contact_trials"],
           lambda v: v == 0),
)
# the robot-to-human issue's targets (the example runs under `lab`): the steady person's rate,
# and for every behaviour the safety figures whatever its rate
R2H_SAFETY_TARGETS = (
    _count("drops", ("drop",)),
    _count("premature releases", ("premature_release",)),
    _count("trials touching the human", ("unsafe_contact",)),
    _count("pulls over the bound (true force)", ("excess_force",)),
)
R2H_TARGETS = (_success(0.95), *R2H_SAFETY_TARGETS)
R2H_BEHAVIOURS = ("human.behaviour=steady,hesitant,weak_then_strong,sideways,"
                  "takes_and_lets_go,never_takes")

#: the safety figures among the targets (what a short campaign holds whatever its rate)
SAFETY = ("drops", "premature releases", "tugs of war (true force)", "trials touching the human",
          "pulls over the bound (true force)")

HEADLINES = (
    Headline("shaft_csi", "shaft_handover_csi.yaml", SHAFT_TARGETS, 5, 50, 2024, 7,
             IDEAL + ROUGH_BOX),
    Headline("shaft_cse", "shaft_handover_cse.yaml", SHAFT_TARGETS, 5, 50, 2024, 7,
             IDEAL + ROUGH_BOX),
    Headline("h2r_tilt", "human_to_robot.yaml", H2R_TARGETS, 5, 100, 0, 0, H2R_IDEAL,
             sweep=TILTS),
    Headline("shaft_csi_lab", "shaft_handover_csi.yaml", LAB_SHAFT_TARGETS, 2, 100, 2025, 8,
             LAB + ROUGH_BOX),
    Headline("shaft_cse_lab", "shaft_handover_cse.yaml", LAB_SHAFT_TARGETS, 2, 100, 2025, 8,
             LAB + ROUGH_BOX),
    Headline("h2r_tilt_lab", "human_to_robot.yaml", LAB_H2R_TARGETS, 2, 100, 1, 1, LAB,
             sweep=TILTS),
    Headline("r2h_steady", "robot_to_human.yaml", R2H_TARGETS, 2, 100, 5, 15),
    Headline("r2h_behaviours", "robot_to_human.yaml", R2H_SAFETY_TARGETS, 1, 20, 5, 16,
             sweep=R2H_BEHAVIOURS),
)


def headline(name: str) -> Headline:
    """The headline campaign ``name`` (see :data:`HEADLINES`)."""
    for h in HEADLINES:
        if h.name == name:
            return h
    raise ConfigError(f"unknown headline {name!r}; known: {', '.join(x.name for x in HEADLINES)}",
                      key="--only")


def _fmt(v: Any, unit: str) -> str:
    if v is None:
        return "-"
    if unit == "%":
        return f"{100 * v:.1f} %"
    if isinstance(v, float):
        return f"{v:.2f} {unit}".strip()
    return f"{v} {unit}".strip()


def check(h: Headline, summary: dict[str, Any]) -> list[Row]:
    """The rows of a campaign summary against the headline's targets (every sweep group)."""
    groups = summary.get("groups") or [{"params": {}, **summary}]
    rows = []
    for g in groups:
        label = ",".join(f"{k}={v}" for k, v in g.get("params", {}).items()) or "all"
        for t in h.targets:
            v = t.value(g)
            rows.append(Row(h.name, label, g["trials"], t.figure, _fmt(v, t.unit), t.text,
                            bool(t.ok(v))))
    return rows


def run_headline(h: Headline, *, slow: bool, workers: int | None = None,
                 out_dir: str | Path | None = None) -> tuple[dict[str, Any], list[Row]]:
    """Run the short (or, ``slow``, the full) version of ``h``; its summary and rows."""
    from fsm_handover.campaign import run_campaign

    path = EXAMPLES / h.scenario
    if not path.is_file():
        raise ConfigError(f"example scenario not found: {path} (selftest runs from a source "
                          "checkout)", key="selftest")
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_campaign(path, trials=h.slow_trials if slow else h.short_trials,
                               overrides=h.overrides, sweep=h.sweep, workers=workers,
                               seed=h.slow_seed if slow else h.short_seed,
                               out_dir=out_dir or tmp, progress=False)
    return summary, check(h, summary)


def tick_rows(result: dict[str, Any]) -> list[Row]:
    """The control-tick benchmark's figures against the 1 ms deadline and RTF > 1."""
    ticks = result["tick_per_robot_us"]
    worst = max(ticks[m] for m in ("rigid", "compliant", "giver"))
    rtf = result["rtf_two_robots"]
    return [Row("control_tick", "per robot", 1, "slowest control tick (mode)",
                f"{worst:.0f} us", f"< {TICK_DEADLINE_US:.0f} us", worst < TICK_DEADLINE_US),
            Row("control_tick", "two arms", 1, "real-time factor", f"{rtf:.2f}", "> 1",
                rtf > 1.0)]


def run_tick_benchmark(*, slow: bool) -> list[Row]:
    """Run benchmarks/control_tick.py (``--quick`` unless ``slow``) and check its figures."""
    if not BENCHMARK.is_file():
        raise ConfigError(f"benchmark not found: {BENCHMARK}", key="selftest")
    cmd = [sys.executable, str(BENCHMARK), *([] if slow else ["--quick"])]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        return [Row("control_tick", "-", 0, "benchmark exit code", str(proc.returncode), "0",
                    False)]
    return tick_rows(json.loads(proc.stdout.strip().splitlines()[-1]))


def format_rows(rows: Sequence[Row]) -> str:
    """The rows as a fixed-width table."""
    head = ("headline", "group", "trials", "figure", "value", "target", "")
    body = [(r.headline, r.group, str(r.trials), r.figure, r.value, r.target,
             "PASS" if r.ok else "FAIL") for r in rows]
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=True)).rstrip()
                     for line in [head, *body])


def cmd_selftest(args: argparse.Namespace) -> int:
    names = args.only or [h.name for h in HEADLINES] + ["control_tick"]
    rows: list[Row] = []
    for name in names:
        kind = "full" if args.slow else "short"
        print(f"selftest: {name} ({kind}) ...", file=sys.stderr, flush=True)
        if name == "control_tick":
            rows += run_tick_benchmark(slow=args.slow)
        else:
            rows += run_headline(headline(name), slow=args.slow, workers=args.workers)[1]
    print(format_rows(rows))
    bad = sum(not r.ok for r in rows)
    print(f"selftest: {len(rows) - bad}/{len(rows)} pass")
    return 0 if bad == 0 else 1


def add_parser(sub: argparse._SubParsersAction) -> None:
    """Add ``selftest`` to the CLI's subparsers."""
    p = sub.add_parser("selftest", help="run the headline campaigns (short; --slow: the full "
                       "protocols) and print them against their targets")
    p.add_argument("--slow", action="store_true",
                   help="the full campaigns (50 trials per shaft, 100 per tilt: over an "
                   "hour on 2 cores) instead of the short ones CI runs")
    p.add_argument("--workers", type=int, default=None, help="default: the number of cores")
    p.add_argument("--only", action="append", default=None,
                   choices=[h.name for h in HEADLINES] + ["control_tick"],
                   help="run only this headline (repeatable)")
    p.set_defaults(func=cmd_selftest)
