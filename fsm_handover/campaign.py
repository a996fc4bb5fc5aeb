"""Campaigns: many seeded trials of a scenario of any kind, optionally swept over one key.

Trial ``i`` of a campaign with seed ``S`` gets a seed derived from ``(S, i)`` alone
(``numpy.random.SeedSequence(S).spawn``), so the per-trial results do not depend on the
number of workers or on the order in which the trials finish; every sweep group runs the
same seeds. ``trials.jsonl`` gets one line per trial as it finishes; ``summary.json`` has
the same core for every kind (``success_rate``, its Wilson 95 % interval, ``outcomes``,
``groups`` when swept, timings) plus the kind's figures.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover.config import parse_override
from fsm_handover.errors import ConfigError
from fsm_handover.scenarios import kind_of, load_scenario
from fsm_handover.stats import median_p95, wilson_interval


def trial_seeds(seed: int, trials: int) -> list[int]:
    """Independent 32-bit seeds of ``trials`` trials, a function of ``seed`` alone."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(trials)]


@dataclass(frozen=True)
class TrialJob:
    """One trial: the scenario file, its overrides, the trial's seed and index."""

    scenario: str
    seed: int
    index: int
    overrides: tuple[str, ...] = ()
    out_dir: str | None = None
    params: tuple[tuple[str, Any], ...] = field(default_factory=tuple)


def run_trial(job: TrialJob) -> dict[str, Any]:
    """One episode of ``job`` (in a worker process); its summary with ``index`` and
    ``params``."""
    from fsm_handover.runner import run_episode

    sc = load_scenario(job.scenario, job.overrides)
    out = None if job.out_dir is None else Path(job.out_dir) / f"trial_{job.index:04d}"
    s = run_episode(sc, seed=job.seed, out_dir=out, scenario_name=job.scenario).summary
    s["index"] = job.index
    s["params"] = dict(job.params)
    return s


def run_trials(
    trial_fn: Callable[[TrialJob], dict[str, Any]],
    jobs: Sequence[TrialJob],
    *,
    workers: int | None = None,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``trial_fn`` on every job, in ``workers`` processes; results in job order.

    ``on_result(result)`` is called as each trial finishes (in completion order).
    """
    from tqdm import tqdm

    workers = workers or os.cpu_count() or 1
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    with tqdm(total=len(jobs), unit="trial", disable=not progress) as bar:

        def done(i: int, r: dict[str, Any]) -> None:
            results[i] = r
            if on_result:
                on_result(r)
            bar.set_postfix_str(str(r.get("outcome", "")))
            bar.update()

        if workers <= 1 or len(jobs) <= 1:
            for i, job in enumerate(jobs):
                done(i, trial_fn(job))
        else:
            ctx = get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
                futures = {ex.submit(trial_fn, job): i for i, job in enumerate(jobs)}
                for fut in as_completed(futures):
                    done(futures[fut], fut.result())
    return [r for r in results if r is not None]


def parse_sweep(text: str | None, sc: Any, *, file: str | None = None
                ) -> tuple[str | None, list[str]]:
    """``key=v1,v2,...`` -> (key, values as text); the key must be a scalar key of the
    scenario ``sc``'s schema."""
    if not text:
        return None, []
    if "=" not in text:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key="--sweep",
                          file=file)
    key, _, vals = text.partition("=")
    key = key.strip()
    values = [v.strip() for v in vals.split(",") if v.strip()]
    if not key or not values:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key=key or "--sweep",
                          file=file)
    node: Any = sc
    for part in key.split("."):
        names = [f.name for f in dataclasses.fields(node)] if dataclasses.is_dataclass(
            node) else []
        if part not in names:
            raise ConfigError(f"--sweep: unknown key (valid here: {', '.join(names)})",
                              file=file, key=key)
        node = getattr(node, part)
    if dataclasses.is_dataclass(node) or isinstance(node, tuple):
        raise ConfigError("--sweep works on scalar keys only", file=file, key=key)
    for v in values:
        parse_override(f"{key}={v}")
    return key, values


def summarize(trials: Sequence[dict[str, Any]], kind: Any) -> dict[str, Any]:
    """The campaign core of a group of trials (success rate with its Wilson 95 % interval,
    outcome counts, durations and wall times) plus the kind's figures."""
    n = len(trials)
    wins = sum(1 for t in trials if t.get("success"))
    return {
        "trials": n,
        "success_rate": wins / n if n else 0.0,
        "success_ci95": list(wilson_interval(wins, n)),
        "outcomes": dict(sorted(Counter(str(t.get("outcome")) for t in trials).items())),
        "duration_s": median_p95([t.get("duration_s") for t in trials]),
        "wall_s": median_p95([t.get("wall_s") for t in trials]),
        **kind.campaign_fields(list(trials)),
    }


def run_campaign(
    scenario: str | Path,
    *,
    trials: int,
    overrides: Sequence[str] = (),
    sweep: str | None = None,
    workers: int | None = None,
    seed: int = 0,
    out_dir: str | Path | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run ``trials`` seeded episodes of ``scenario`` (per sweep value); write
    ``trials.jsonl`` and ``summary.json`` into ``out_dir``; return the summary.

    Every group and override is validated before anything runs (a :class:`ConfigError`
    names the key).
    """
    if trials < 1:
        raise ConfigError(f"--trials must be >= 1, found {trials}", key="--trials")
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, found {workers}", key="--workers")
    path = str(scenario)
    base = load_scenario(path, list(overrides))
    kind = kind_of(base)
    key, values = parse_sweep(sweep, base, file=path)
    groups: list[tuple[tuple[str, ...], dict[str, Any]]] = (
        [((f"{key}={v}",), {key: v}) for v in values] if key else [((), {})])
    for extra, _ in groups:  # every group must be valid before anything runs
        load_scenario(path, [*overrides, *extra])
    out = Path(out_dir) if out_dir else Path("runs") / f"campaign_{base.name}"
    out.mkdir(parents=True, exist_ok=True)
    seeds = trial_seeds(seed, trials)
    jobs = [TrialJob(path, s, gi * trials + i, (*overrides, *extra), None,
                     tuple(params.items()))
            for gi, (extra, params) in enumerate(groups) for i, s in enumerate(seeds)]
    with (out / "trials.jsonl").open("w") as fh:  # one line per trial as it finishes

        def write(t: dict[str, Any]) -> None:
            fh.write(json.dumps(t) + "\n")
            fh.flush()

        results = run_trials(run_trial, jobs, workers=workers, progress=progress,
                             on_result=write)
    summary: dict[str, Any] = {
        "kind": kind.name, "scenario": path, "overrides": list(overrides), "seed": seed,
        "sweep": sweep, "trials_per_group": trials, **summarize(results, kind),
    }
    if key is not None:
        summary["groups"] = [
            {"params": params, **summarize([t for t in results if t["params"] == params], kind),
             **kind.group_fields(key, params[key])}
            for _, params in groups
        ]
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    return summary


def format_table(summary: dict[str, Any]) -> str:
    """The campaign as a table: one row per group (and one for all trials)."""
    rows = ["group                       trials  success  95% CI        paper  outcomes"]
    groups = summary.get("groups") or []
    for g in [*groups, {"params": {"all": ""}, **summary}] if groups else [summary]:
        label = ",".join(f"{k}={v}" if v != "" else k for k, v in g.get("params", {}).items())
        lo, hi = g["success_ci95"]
        paper = g.get("paper_success_rate")
        rows.append(f"{label or 'all':26s} {g['trials']:7d}  {100 * g['success_rate']:5.1f} %  "
                    f"[{100 * lo:4.0f}, {100 * hi:4.0f}] %  "
                    f"{'    -' if paper is None else f'{100 * paper:3.0f} %'}  {g['outcomes']}")
    return "\n".join(rows)
