"""Where a campaign's trials run: a pool of local processes, or Ray tasks.

Both executors call ``trial_fn(job)`` once per job and report each result as it finishes
(``done(position, result)``), in completion order. A trial whose worker dies (a segfault,
the kernel's OOM killer, ``kill -9``) or whose function raises is reported through
``crashed(position, reason)``: it is recorded, not retried, and the campaign goes on.

- ``process`` (the default, no extra dependency): ``workers`` spawned processes. When a
  worker dies, :mod:`concurrent.futures` breaks the whole pool without telling which trial
  killed it; the trials that were running are then run again one at a time, each in a
  fresh one-worker pool, so that only the trial that kills its worker again is recorded as
  crashed (the others' results are kept, none is recorded twice).
- ``ray``: one Ray task per trial (``num_cpus=1``, ``max_retries=0``), on a local Ray
  instance with ``workers`` CPUs when no ``address`` is given, else on the cluster at
  ``address`` (``auto``: the cluster this machine belongs to). A task whose worker dies
  raises Ray's ``WorkerCrashedError``, which is recorded as the trial's crash.

Ctrl-C (``KeyboardInterrupt`` in the driver) stops the workers and is re-raised after
cleanup; the workers themselves ignore SIGINT so that the driver decides.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from typing import Any

from fsm_handover.errors import ConfigError

EXECUTORS = ("process", "ray")

Done = Callable[[int, dict[str, Any]], None]
Crashed = Callable[[int, str], None]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _describe(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}".strip().rstrip(":")


def run_process_pool(trial_fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any],
                     workers: int, done: Done, crashed: Crashed) -> None:
    """Run every job in ``workers`` spawned processes (see the module docstring)."""
    pending = list(range(len(jobs)))
    pending.reverse()  # pop() takes the lowest position first
    while pending:
        suspects = _pool_pass(trial_fn, jobs, pending, workers, done, crashed)
        for pos in suspects:  # one at a time: only the trial that kills its worker crashes
            _pool_pass(trial_fn, jobs, [pos], 1, done, crashed, isolated=True)


def _pool_pass(trial_fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any],
               pending: list[int], workers: int, done: Done, crashed: Crashed,
               isolated: bool = False) -> list[int]:
    """Run jobs from ``pending`` (popped) until it is empty or the pool breaks; the
    positions that were in flight when it broke (to run again in isolation)."""
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"),
                             initializer=_ignore_sigint)
    in_flight: dict[Future, int] = {}
    broken: list[int] = []
    dead = False  # the pool refused a submission: a worker died since the last wait
    try:
        while pending or in_flight:
            while pending and len(in_flight) < workers and not broken:
                pos = pending.pop()
                try:
                    in_flight[ex.submit(trial_fn, jobs[pos])] = pos
                except BrokenProcessPool:
                    pending.append(pos)  # not started: the next pass runs it
                    dead = True
                    break
            if not in_flight:
                break
            finished = set(in_flight) if dead else wait(in_flight,
                                                         return_when=FIRST_COMPLETED)[0]
            for fut in finished:
                pos = in_flight.pop(fut)
                exc = fut.exception()
                if isinstance(exc, BrokenProcessPool):
                    broken.append(pos)
                elif exc is not None:
                    crashed(pos, _describe(exc))
                else:
                    done(pos, fut.result())
            if broken or dead:  # the rest of the in-flight futures fail the same way at once
                for fut, pos in list(in_flight.items()):
                    exc = fut.exception()
                    if exc is None:
                        done(pos, fut.result())
                    elif isinstance(exc, BrokenProcessPool):
                        broken.append(pos)
                    else:
                        crashed(pos, _describe(exc))
                    del in_flight[fut]
                break
    except KeyboardInterrupt:
        _kill_workers(ex)
        raise
    finally:
        ex.shutdown(wait=not broken, cancel_futures=True)
    if isolated:
        for pos in broken:
            crashed(pos, "worker died (its process ended abruptly: a segfault, the OOM "
                         "killer or a kill signal)")
        return []
    return sorted(broken)


def _kill_workers(ex: ProcessPoolExecutor) -> None:
    for proc in list((getattr(ex, "_processes", None) or {}).values()):
        if proc.is_alive():
            proc.kill()


def run_ray(trial_fn: Callable[[Any], dict[str, Any]], jobs: Sequence[Any], workers: int,
            done: Done, crashed: Crashed, address: str | None = None) -> None:
    """Run every job as a Ray task (see the module docstring)."""
    try:
        import ray
        from ray.exceptions import RayError, RayTaskError
    except ImportError:
        raise ConfigError("--executor ray needs Ray: pip install 'fsm-handover[ray]'",
                          key="--executor") from None
    started = not ray.is_initialized()
    if started:
        if address is None:  # a local instance sees the driver's modules
            env = {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False,
                     runtime_env={"env_vars": env})
        else:
            try:
                ray.init(address=address, log_to_driver=False)
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise ConfigError(f"cannot connect to the Ray cluster: {exc}",
                                  key="--address") from None
    remote = ray.remote(num_cpus=1, max_retries=0)(trial_fn)
    refs = {remote.remote(job): pos for pos, job in enumerate(jobs)}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                pos = refs.pop(ref)
                try:
                    done(pos, ray.get(ref))
                except RayTaskError as exc:  # the trial function raised
                    crashed(pos, _describe(exc.cause) if exc.cause else str(exc))
                except RayError as exc:  # its worker died
                    crashed(pos, f"worker died: {type(exc).__name__}")
    except KeyboardInterrupt:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
