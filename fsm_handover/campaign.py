"""Campaigns: many seeded trials in worker processes, and their summary.

Trial ``i`` of a campaign with seed ``S`` gets a seed derived from ``(S, i)`` alone
(``numpy.random.SeedSequence(S).spawn``), so the per-trial results do not depend on the
number of workers or on the order in which the trials finish.
"""

from __future__ import annotations

import os
import sys
import time
from collections import Counter
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from typing import Any

import numpy as np

from fsm_handover.stats import median_max, median_p95, wilson_interval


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


class Progress:
    """A one-line progress bar on stderr (only redrawn when the count changes)."""

    def __init__(self, total: int, label: str = "trials", stream=None) -> None:
        self.total, self.label, self.done = total, label, 0
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        elapsed = time.perf_counter() - self.t0
        end = "\n" if self.done >= self.total else ""
        self.stream.write(
            f"\r{self.label} [{bar}] {self.done}/{self.total} {elapsed:6.1f}s {note[:40]:40s}{end}"
        )
        self.stream.flush()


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
    workers = workers or os.cpu_count() or 1
    bar = Progress(len(jobs)) if progress else None
    results: list[dict[str, Any] | None] = [None] * len(jobs)
    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs):
            results[i] = trial_fn(job)
            if on_result:
                on_result(results[i])
            if bar:
                bar.update(note=str(results[i].get("outcome", "")))
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as ex:
            futures = {ex.submit(trial_fn, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                i = futures[fut]
                results[i] = fut.result()
                if on_result:
                    on_result(results[i])
                if bar:
                    bar.update(note=str(results[i].get("outcome", "")))
    return [r for r in results if r is not None]


def summarize(trials: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rate with its Wilson 95 % interval, outcome counts and order statistics."""
    n = len(trials)
    wins = sum(1 for t in trials if t.get("success"))
    peaks = [max(t["peak_force_N"].values()) for t in trials if t.get("peak_force_N")]
    return {
        "trials": n,
        "success_rate": wins / n if n else 0.0,
        "success_ci95": list(wilson_interval(wins, n)),
        "outcomes": dict(sorted(Counter(str(t.get("outcome")) for t in trials).items())),
        "duration_s": median_p95([t.get("duration_s") for t in trials]),
        "peak_force_N": median_max(peaks),
    }
