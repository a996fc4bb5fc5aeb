"""``fsm-handover campaign``: seeded trials of a scenario (optionally swept over one key).

Robot-to-robot scenarios run here; human-to-robot scenarios (files with a top-level
``object`` or ``tilt_deg`` key) are handed to :func:`fsm_handover.h2r.cli_campaign`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from fsm_handover.campaign import TrialJob, run_trials, summarize, trial_seeds
from fsm_handover.config import load_scenario, parse_override, read_yaml
from fsm_handover.errors import ConfigError

H2R_KEYS = ("object", "tilt_deg")


def is_h2r(path: str) -> bool:
    """True for a human-to-robot scenario file."""
    data = read_yaml(path)
    return any(k in data for k in H2R_KEYS)


def r2r_trial(job: TrialJob) -> dict[str, Any]:
    """One robot-to-robot episode in a worker process; its summary."""
    from fsm_handover.runner import run_episode

    sc = load_scenario(job.scenario, job.overrides)
    out = None if job.out_dir is None else Path(job.out_dir) / f"trial_{job.index:04d}"
    s = run_episode(sc, seed=job.seed, out_dir=out, scenario_name=job.scenario).summary
    s["index"] = job.index
    s["params"] = dict(job.params)
    return s


def parse_sweep(text: str | None) -> tuple[str | None, list[str]]:
    """``key=v1,v2,...`` -> (key, [values as text])."""
    if not text:
        return None, []
    if "=" not in text:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key=text)
    key, _, values = text.partition("=")
    vals = [v.strip() for v in values.split(",") if v.strip()]
    if not key.strip() or not vals:
        raise ConfigError(f"--sweep expects KEY=V1,V2,..., found {text!r}", key=key or text)
    return key.strip(), vals


def run_campaign_command(args: argparse.Namespace) -> int:
    """The CLI command; exit 0 when every trial succeeded, 1 otherwise."""
    if args.trials < 1:
        raise ConfigError(f"--trials must be >= 1, found {args.trials}", key="--trials")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, found {args.workers}", key="--workers")
    if is_h2r(args.scenario):
        from fsm_handover.h2r import cli_campaign

        return cli_campaign(args.scenario, list(args.overrides), args.sweep, args.trials,
                            args.workers, args.seed, args.out)
    key, values = parse_sweep(args.sweep)
    groups: list[tuple[tuple[str, ...], dict[str, Any]]] = []
    if key is None:
        groups.append(((), {}))
    else:
        for v in values:
            parse_override(f"{key}={v}")
            groups.append(((f"{key}={v}",), {key: v}))
    sc = load_scenario(args.scenario, list(args.overrides) + list(groups[0][0]))
    for extra, _ in groups[1:]:  # every group must be valid before anything runs
        load_scenario(args.scenario, list(args.overrides) + list(extra))
    out = Path(args.out) if args.out else Path("runs") / f"campaign_{sc.name}"
    out.mkdir(parents=True, exist_ok=True)
    seeds = trial_seeds(args.seed, args.trials)
    jobs = [
        TrialJob(str(args.scenario), s, gi * args.trials + i,
                 tuple(args.overrides) + extra, None, tuple(params.items()))
        for gi, (extra, params) in enumerate(groups)
        for i, s in enumerate(seeds)
    ]
    with (out / "trials.jsonl").open("w") as fh:  # one line per trial as it finishes

        def write(t: dict[str, Any]) -> None:
            fh.write(json.dumps(t) + "\n")
            fh.flush()

        trials = run_trials(r2r_trial, jobs, workers=args.workers, on_result=write)
    summary: dict[str, Any] = {"scenario": str(args.scenario), "seed": args.seed,
                               **summarize(trials)}
    if key is not None:
        summary["groups"] = [
            {"params": params, **summarize([t for t in trials if t["params"] == params])}
            for _, params in groups
        ]
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    _print(summary)
    print(f"wrote {out}/trials.jsonl and {out}/summary.json")
    return 0 if summary["success_rate"] == 1.0 else 1


def _print(s: dict[str, Any]) -> None:
    lo, hi = s["success_ci95"]
    print(f"{s['trials']} trials: success {100 * s['success_rate']:.1f} % "
          f"(95 % CI {100 * lo:.1f}-{100 * hi:.1f} %), outcomes {s['outcomes']}")
    d, f = s["duration_s"], s["peak_force_N"]
    print(f"duration median {d['median']} s, p95 {d['p95']} s; "
          f"peak estimated force median {f['median']} N, max {f['max']} N")
    for g in s.get("groups", []):
        print(f"  {g['params']}: {100 * g['success_rate']:.1f} % of {g['trials']}, "
              f"{g['outcomes']}")
