"""Campaigns: many seeded trials of a scenario of any kind, optionally swept over keys.

Trial ``i`` of a campaign with seed ``S`` gets a seed derived from ``(S, i)`` alone
(``numpy.random.SeedSequence(S).spawn``), so the per-trial results do not depend on the
executor, the number of workers or the order in which the trials finish; every sweep group
runs the same seeds.

Sweeps (``--sweep KEY=V1,V2,...``, several allowed) are one at a time, not a grid: each value
of each swept key is one group, whose ``params`` are ``{KEY: value}`` alone and whose scenario
sets that key only (every other swept key keeps the scenario's value). A value that is the
scenario's own value is a group of its own under each key (not merged across keys), so every
key's curve has all its points. A key swept twice, or a value given twice for one key, is
bad input.

A campaign folder holds:

- ``campaign.json``: the plan (scenario, overrides, sweep, seeds, each group's resolved
  scenario, every trial's index and seed); ``--resume`` accepts only the same plan. Its
  ``sweep`` is ``null`` (not swept), the ``KEY=V1,...`` text (one sweep, as before several
  were possible) or the list of those texts (several, in the order given): read it with
  :func:`sweep_texts`;
- ``trials.jsonl``: one complete JSON line per trial, appended and flushed as each trial
  finishes, rewritten in index order when the campaign ends (so it is the same file for
  any executor and worker count, up to :data:`RUN_FIELDS`);
- each trial's line and ``summary.json`` name the ``code`` that ran them (version, git commit
  and whether the checkout had changes: :func:`code_version`);
- ``summary.json``: the same core for every kind (``success_rate``, its Wilson 95 %
  interval, ``outcomes``, ``groups`` when swept, timings) plus the kind's figures;
- ``report.html`` (:mod:`fsm_handover.report`).

A trial whose worker dies, or whose code raises, is recorded with the outcome ``crashed``
(with its seed and the reason in ``crash``), and the campaign goes on; it counts as a
failure and is not run again on resume.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import json
import os
import subprocess
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover.config import parse_override, to_dict
from fsm_handover.errors import ConfigError, FsmHandoverError
from fsm_handover.scenarios import get_kind, kind_of, load_scenario
from fsm_handover.stats import median_p95, wilson_interval

PLAN_FILE, TRIALS_FILE = "campaign.json", "trials.jsonl"
CRASHED = "crashed"
# fields of a trial record or a campaign summary that depend on the machine and the
# executor, not on the trial: everything else is identical for any executor and worker count
RUN_FIELDS = ("wall_s", "rtf", "peak_rss_mb", "profile_s", "executor", "campaign_wall_s",
              "code")


def trial_seeds(seed: int, trials: int) -> list[int]:
    """Independent 32-bit seeds of ``trials`` trials, a function of ``seed`` alone."""
    return [int(s.generate_state(1)[0]) for s in np.random.SeedSequence(seed).spawn(trials)]


@dataclass(frozen=True)
class TrialJob:
    """One trial: the scenario file, its overrides, the trial's seed and index.

    ``kind_module``: the module that registers the scenario's kind, imported by the worker
    first (so that a kind registered by a script or a test, not only by an entry point, can
    run in a campaign).
    """

    scenario: str
    seed: int
    index: int
    overrides: tuple[str, ...] = ()
    out_dir: str | None = None
    params: tuple[tuple[str, Any], ...] = field(default_factory=tuple)
    kind_module: str | None = None


@functools.lru_cache(maxsize=1)
def code_version() -> dict[str, Any]:
    """The code that runs the trials: the package's ``version``, and where it runs from a git
    checkout (an editable install) the ``commit`` and whether tracked files differ from it
    (``dirty``); both ``None`` otherwise. A campaign resumed on other code mixes commits:
    each trial records its own."""
    from fsm_handover import __version__

    root = Path(__file__).resolve().parent.parent
    commit = dirty = None

    def git(*args: str) -> str | None:
        try:
            r = subprocess.run(["git", "-C", str(root), *args], capture_output=True,
                               text=True, timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
        return r.stdout.strip() if r.returncode == 0 else None

    top = git("rev-parse", "--show-toplevel")
    if top is not None and Path(top).resolve() == root:  # not some enclosing repository
        commit = git("rev-parse", "HEAD")
        status = git("status", "--porcelain", "--untracked-files=no")
        dirty = None if status is None else bool(status)
    return {"version": __version__, "commit": commit, "dirty": dirty}


def run_trial(job: TrialJob) -> dict[str, Any]:
    """One episode of ``job`` (in a worker process); its summary with ``index``, ``params``
    and the ``code`` that ran it (:func:`code_version`)."""
    from fsm_handover.runner import run_episode

    if job.kind_module and job.kind_module != "__main__":
        importlib.import_module(job.kind_module)
    sc = load_scenario(job.scenario, job.overrides)
    out = None if job.out_dir is None else Path(job.out_dir) / f"trial_{job.index:04d}"
    s = run_episode(sc, seed=job.seed, out_dir=out, scenario_name=job.scenario).summary
    s["index"] = job.index
    s["params"] = dict(job.params)
    s["code"] = code_version()
    return s


def run_trials(
    trial_fn: Callable[[TrialJob], dict[str, Any]],
    jobs: Sequence[TrialJob],
    *,
    workers: int | None = None,
    progress: bool = True,
    on_result: Callable[[dict[str, Any]], None] | None = None,
    executor: str = "process",
    address: str | None = None,
    kind: str | None = None,
) -> list[dict[str, Any]]:
    """Run ``trial_fn`` on every job with ``executor`` (:data:`~.executors.EXECUTORS`, in
    ``workers`` processes or CPUs); the results in job order.

    ``on_result(result)`` is called as each trial finishes (in completion order); a trial
    whose worker dies or whose function raises gives a :func:`crashed_record`. Ctrl-C
    re-raises ``KeyboardInterrupt`` after the workers are stopped.
    """
    from tqdm import tqdm

    from fsm_handover.executors import EXECUTORS, run_process_pool, run_ray

    if executor not in EXECUTORS:
        raise ConfigError(f"expected one of {', '.join(EXECUTORS)}, found {executor!r}",
                          key="--executor")
    workers = workers or os.cpu_count() or 1
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    with tqdm(total=len(jobs), unit="trial", disable=not progress) as bar:

        def done(i: int, r: dict[str, Any]) -> None:
            results[i] = r
            if on_result:
                on_result(r)
            bar.set_postfix_str(str(r.get("outcome", "")))
            bar.update()

        def crashed(i: int, reason: str) -> None:
            done(i, crashed_record(jobs[i], reason, kind))

        if executor == "ray":
            run_ray(trial_fn, jobs, workers, done, crashed, address=address)
        else:
            run_process_pool(trial_fn, jobs, workers, done, crashed)
    return [r for r in results if r is not None]


def crashed_record(job: TrialJob, reason: str, kind: str | None = None) -> dict[str, Any]:
    """The record of a trial whose worker died or whose code raised: outcome ``crashed``,
    with its seed (``fsm-handover run`` with that seed reproduces it) and the reason."""
    return {"kind": kind, "scenario": job.scenario, "seed": job.seed, "success": False,
            "outcome": CRASHED, "crash": reason, "index": job.index,
            "params": dict(job.params)}


def sweep_texts(sweep: str | Sequence[str] | None) -> list[str]:
    """The sweeps of a plan's (or a summary's) ``sweep`` field, or of ``run_campaign``'s
    argument, as a list of ``KEY=V1,...`` texts (``None`` or ``""``: none)."""
    if not sweep:
        return []
    return [sweep] if isinstance(sweep, str) else [str(t) for t in sweep]


def _split_sweep(text: str) -> tuple[str, list[str]]:
    key, _, vals = text.partition("=")
    return key.strip(), [v.strip() for v in vals.split(",") if v.strip()]


def parse_sweep(text: str | None, sc: Any, *, file: str | None = None
                ) -> tuple[str | None, list[str]]:
    """``key=v1,v2,...`` -> (key, values as text); the key must be a scalar key of the
    scenario ``sc``'s schema, each value given once."""
    if not text:
        return None, []
    if "=" not in text:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key="--sweep",
                          file=file)
    key, values = _split_sweep(text)
    if not key or not values:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key=key or "--sweep",
                          file=file)
    twice = sorted({v for v in values if values.count(v) > 1})
    if twice:
        raise ConfigError(f"--sweep: value(s) {', '.join(twice)} given more than once",
                          file=file, key=key)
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


def parse_sweeps(sweep: str | Sequence[str] | None, sc: Any, *, file: str | None = None
                 ) -> list[tuple[str, list[str]]]:
    """Every ``--sweep`` (:func:`parse_sweep`) as ``[(key, values), ...]`` in the order
    given; a key swept twice is a :class:`ConfigError` naming it."""
    out: list[tuple[str, list[str]]] = []
    for text in sweep_texts(sweep):
        key, values = parse_sweep(text, sc, file=file)
        if key is None:
            raise ConfigError("--sweep expects KEY=V1,V2,..., found ''", key="--sweep",
                              file=file)
        if any(k == key for k, _ in out):
            raise ConfigError("--sweep: this key is swept twice (give each key one --sweep "
                              "with all its values)", file=file, key=key)
        out.append((key, values))
    return out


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


class CampaignInterrupted(FsmHandoverError):
    """Ctrl-C stopped a campaign: ``done`` of ``total`` trials are in ``out``'s
    ``trials.jsonl``; ``fsm-handover campaign --resume OUT`` runs the rest."""

    def __init__(self, out: Path, done: int, total: int) -> None:
        self.out, self.done, self.total = out, done, total
        super().__init__(f"interrupted: {done} of {total} trials are in {out}/trials.jsonl; "
                         f"resume with: fsm-handover campaign --resume {out}")


def campaign_plan(scenario: str | Path, *, trials: int, overrides: Sequence[str] = (),
                  sweep: str | Sequence[str] | None = None, seed: int = 0) -> dict[str, Any]:
    """What a campaign runs, as plain data (written to ``campaign.json``): the scenario,
    its overrides, the sweeps, the seeds, every group's resolved scenario and every trial's
    ``[index, seed]``. A campaign resumes only under the same plan.

    ``sweep``: one ``KEY=V1,...`` text or several (one at a time, see the module's doc).
    Every group and override is validated here (a :class:`ConfigError` names the key).
    """
    if trials < 1:
        raise ConfigError(f"--trials must be >= 1, found {trials}", key="--trials")
    path = str(scenario)
    base = load_scenario(path, list(overrides))
    sweeps = parse_sweeps(sweep, base, file=path)
    texts = sweep_texts(sweep)
    groups = []
    for extra, params in ([((f"{key}={v}",), {key: v}) for key, values in sweeps
                           for v in values] or [((), {})]):
        sc = load_scenario(path, [*overrides, *extra])  # every group valid before a run
        groups.append({"params": params, "overrides": [*overrides, *extra],
                       "scenario": to_dict(sc)})
    seeds = trial_seeds(seed, trials)
    return {
        "kind": kind_of(base).name, "name": base.name, "scenario": path,
        "overrides": list(overrides),
        # one sweep: its text (the layout of campaigns from before several sweeps)
        "sweep": (texts[0] if len(texts) == 1 else texts) or None, "seed": seed,
        "trials_per_group": trials, "groups": groups,
        "trials": [[gi * trials + i, s] for gi in range(len(groups)) for i, s in
                   enumerate(seeds)],
    }


def plan_jobs(plan: dict[str, Any]) -> list[TrialJob]:
    """The :class:`TrialJob` of every trial of ``plan``, in index order."""
    n = plan["trials_per_group"]
    module = type(get_kind(plan["kind"])).__module__
    return [TrialJob(plan["scenario"], s, i, tuple(plan["groups"][i // n]["overrides"]), None,
                     tuple(plan["groups"][i // n]["params"].items()), module)
            for i, s in plan["trials"]]


def plan_differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between two plans, one line each (empty: the same campaign)."""
    lines = [f"{k}: {old.get(k)!r} in the campaign, {new.get(k)!r} now"
             for k in ("kind", "scenario", "overrides", "seed", "trials_per_group")
             if old.get(k) != new.get(k)]
    lines += sweep_differences(old.get("sweep"), new.get("sweep"))
    if lines:
        return lines
    for go, gn in zip(old["groups"], new["groups"], strict=False):
        for path, a, b in _dict_diff(go["scenario"], gn["scenario"]):
            label = ",".join(f"{k}={v}" for k, v in go["params"].items())
            lines.append(f"scenario key {path}{f' (group {label})' if label else ''}: {a!r} "
                         f"in the campaign, {b!r} in the file now")
    if not lines and old["trials"] != new["trials"]:
        lines.append("trial seeds differ")
    return lines


def sweep_differences(old: str | Sequence[str] | None, new: str | Sequence[str] | None
                      ) -> list[str]:
    """What differs between two campaigns' sweeps, one line each (the swept keys, their
    order, a key's values); texts that differ only in spacing are the same sweep."""
    a = [_split_sweep(t) for t in sweep_texts(old)]
    b = [_split_sweep(t) for t in sweep_texts(new)]
    if a == b:
        return []
    ka, kb = [k for k, _ in a], [k for k, _ in b]
    lines = []
    gone, added = [k for k in ka if k not in kb], [k for k in kb if k not in ka]
    if gone:
        lines.append(f"sweep: {', '.join(gone)} swept in the campaign, not now")
    if added:
        lines.append(f"sweep: {', '.join(added)} swept now, not in the campaign")
    va, vb = dict(a), dict(b)
    for k in ka:
        if k in vb and va[k] != vb[k]:
            lines.append(f"sweep {k}: values {','.join(va[k])} in the campaign, "
                         f"{','.join(vb[k])} now")
    if not lines:
        lines.append(f"sweep: keys in the order {', '.join(ka)} in the campaign, "
                     f"{', '.join(kb)} now")
    return lines


def _dict_diff(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _dict_diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if a == b else [(prefix, a, b)]


def read_trials(path: Path) -> list[dict[str, Any]]:
    """The complete trial records of a ``trials.jsonl`` (a line cut short by a kill is
    dropped), the first of each ``index``."""
    out: dict[int, dict[str, Any]] = {}
    if not path.is_file():
        return []
    for line in path.read_text().splitlines(keepends=True):
        if not line.endswith("\n"):
            break
        try:
            rec = json.loads(line)
        except ValueError:
            continue
        if isinstance(rec, dict) and isinstance(rec.get("index"), int):
            out.setdefault(rec["index"], rec)
    return [out[i] for i in sorted(out)]


def run_campaign(
    scenario: str | Path,
    *,
    trials: int,
    overrides: Sequence[str] = (),
    sweep: str | Sequence[str] | None = None,
    workers: int | None = None,
    seed: int = 0,
    out_dir: str | Path | None = None,
    progress: bool = True,
    executor: str = "process",
    address: str | None = None,
    resume: bool = False,
    report: bool = True,
) -> dict[str, Any]:
    """Run ``trials`` seeded episodes of ``scenario`` (per sweep value; ``sweep``: one
    ``KEY=V1,...`` text or several, one key at a time); write
    ``campaign.json`` (the plan), ``trials.jsonl`` (appended trial by trial),
    ``summary.json`` and ``report.html`` into ``out_dir``; return the summary.

    ``resume``: continue the campaign in ``out_dir`` (its trials already recorded are kept
    and not run again); refused with a :class:`ConfigError` saying what differs when the
    plan is not the one in ``campaign.json``. Ctrl-C raises :class:`CampaignInterrupted`.
    """
    if workers is not None and workers < 1:
        raise ConfigError(f"--workers must be >= 1, found {workers}", key="--workers")
    plan = campaign_plan(scenario, trials=trials, overrides=overrides, sweep=sweep, seed=seed)
    out = Path(out_dir) if out_dir else Path("runs") / f"campaign_{plan['name']}"
    plan_file, trials_file = out / PLAN_FILE, out / TRIALS_FILE
    kept: list[dict[str, Any]] = []
    if resume:
        if not plan_file.is_file():
            raise ConfigError("not a campaign folder (no campaign.json)", file=str(out),
                              key="--resume")
        diff = plan_differences(json.loads(plan_file.read_text()), plan)
        if diff:
            raise ConfigError("cannot resume a different campaign:\n  " + "\n  ".join(diff),
                              file=str(plan_file), key="--resume")
        planned = {i for i, _ in plan["trials"]}
        kept = [t for t in read_trials(trials_file) if t["index"] in planned]
    out.mkdir(parents=True, exist_ok=True)
    plan_file.write_text(json.dumps(plan, indent=2) + "\n")
    _write_lines(trials_file, kept)  # drops a line cut short, and duplicates
    have = {t["index"] for t in kept}
    jobs = [j for j in plan_jobs(plan) if j.index not in have]
    t0 = time.perf_counter()
    with trials_file.open("a") as fh:  # one complete line per trial as it finishes

        def write(t: dict[str, Any]) -> None:
            fh.write(json.dumps(t) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

        try:
            new = run_trials(run_trial, jobs, workers=workers, progress=progress,
                             on_result=write, executor=executor, address=address,
                             kind=plan["kind"])
        except KeyboardInterrupt:
            fh.flush()
            raise CampaignInterrupted(out, len(read_trials(trials_file)),
                                      len(plan["trials"])) from None
    results = sorted([*kept, *new], key=lambda t: t["index"])
    _write_lines(trials_file, results)  # in index order: the same file for any executor
    summary = campaign_summary(plan, results)
    summary["executor"] = executor
    summary["code"] = code_version()
    summary["campaign_wall_s"] = round(time.perf_counter() - t0, 3)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    if report:
        from fsm_handover.report import write_campaign_report

        write_campaign_report(out)
    return summary


def campaign_summary(plan: dict[str, Any], results: Sequence[dict[str, Any]]
                     ) -> dict[str, Any]:
    """The campaign's ``summary.json`` (without the run fields) from its plan and trials."""
    kind = get_kind(plan["kind"])
    summary: dict[str, Any] = {
        "kind": plan["kind"], "scenario": plan["scenario"], "overrides": plan["overrides"],
        "seed": plan["seed"], "sweep": plan["sweep"],
        "trials_per_group": plan["trials_per_group"], **summarize(results, kind),
    }
    if sweep_texts(plan["sweep"]):
        summary["groups"] = [
            {"params": g["params"],
             **summarize([t for t in results if t["params"] == g["params"]], kind),
             **{k: v for key, value in g["params"].items()
                for k, v in kind.group_fields(key, value).items()}}
            for g in plan["groups"]
        ]
    return summary


def _write_lines(path: Path, records: Sequence[dict[str, Any]]) -> None:
    """Replace ``path`` by ``records``, one JSON line each (atomically)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("".join(json.dumps(t) + "\n" for t in records))
    tmp.replace(path)


def format_table(summary: dict[str, Any]) -> str:
    """The campaign as a table: one row per group (and one for all trials)."""
    groups = summary.get("groups") or []
    shown = [*groups, {"params": {"all": ""}, **summary}] if groups else [summary]
    labels = [",".join(f"{k}={v}" if v != "" else k for k, v in g.get("params", {}).items())
              or "all" for g in shown]
    width = max(26, *(len(s) for s in labels))
    rows = [f"{'group':{width}s}  trials  success  95% CI        paper  outcomes"]
    for g, label in zip(shown, labels, strict=True):
        lo, hi = g["success_ci95"]
        paper = g.get("paper_success_rate")
        rows.append(f"{label:{width}s} {g['trials']:7d}  {100 * g['success_rate']:5.1f} %  "
                    f"[{100 * lo:4.0f}, {100 * hi:4.0f}] %  "
                    f"{'    -' if paper is None else f'{100 * paper:3.0f} %'}  {g['outcomes']}")
    return "\n".join(rows)
