"""The one episode loop of every scenario kind, and the files a run writes.

The loop is multi-rate on simulation time: physics and control at ``1/backend.dt_s``
(1 kHz), the truth monitor after every physics step (:meth:`Episode.observe`), the machines
at ``fsm.rate_hz`` (100 Hz), signals at ``SIGNAL_RATE_HZ``, cameras rendered only when a
state asks (at most at the rate it declares). The summary's ``profile_s`` splits the
episode's wall time into :data:`PROFILE_PHASES` (``time.perf_counter`` around each phase;
rendering and perception are timed where they happen, inside the machines' or the
controllers' ticks, and taken out of those).
The agents share nothing but the physics: the kind builds each from its own robot
interface. A state that raises ends its machine with the outcome ``fault`` (recorded, judged
as the kind's ``fault`` outcome): a run never crashes on a runtime fault.
"""

from __future__ import annotations

import json
import math
import resource
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from fsm_handover.config import to_dict
from fsm_handover.diagram import to_mermaid
from fsm_handover.scenarios import kind_of
from fsm_handover.trace import Record, TraceRecorder, TransitionRecord

SIGNAL_RATE_HZ = 100.0
OUTPUT_FILES = ("trace.jsonl", "summary.json", "scenario.json", "forces.png", "timeline.png",
                "machines.mmd", "report.html")
SUMMARY_CORE = ("kind", "scenario", "seed", "success", "outcome", "finals", "duration_s",
                "phase_durations_s", "events", "wall_s", "rtf", "peak_rss_mb", "steps",
                "profile_s")
PROFILE_PHASES = ("physics", "control", "render", "perception", "fsm", "truth", "trace",
                  "other")


class _Timed:
    """A perception plugin whose method calls add their wall time to ``acc[0]`` [s]."""

    def __init__(self, obj: Any, acc: list[float]) -> None:
        self._obj, self._acc = obj, acc

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self._obj, name)
        if not callable(attr):
            return attr
        acc = self._acc

        def timed(*args: Any, **kw: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return attr(*args, **kw)
            finally:
                acc[0] += time.perf_counter() - t0

        return timed


def _instrument(ep: Any) -> tuple[list[Any], list[list[float]]]:
    """The episode's cameras (each counts its own ``render_s``) and one accumulator per host
    of perception plugins (nothing shared between agents), their calls timed through
    :class:`_Timed`."""
    accs = []
    for host, names in ep.perception_hosts():
        acc = [0.0]
        accs.append(acc)
        for name in names:
            obj = getattr(host, name, None)
            if obj is not None:
                setattr(host, name, _Timed(obj, acc))
    return [c for c in ep.cameras() if hasattr(c, "render_s")], accs


@dataclass
class EpisodeResult:
    """What one episode produced: its summary, its trace records and the agents' machines."""

    summary: dict[str, Any]
    records: list[Record] = field(default_factory=list)
    machines: dict[str, Any] = field(default_factory=dict)


def phase_durations(records: list[Record], agent: str) -> dict[str, float]:
    """Time spent in each top-level state of ``agent`` [s], from its transitions."""
    out: dict[str, float] = {}
    t0, state = 0.0, None
    for r in records:
        if isinstance(r, TransitionRecord) and r.agent == agent:
            top = r.source.split(".")[0]
            out[top] = out.get(top, 0.0) + (r.t_s - t0)
            t0, state = r.t_s, r.target.split(".")[0]
    if state is not None and state not in out:
        out[state] = 0.0
    return {k: round(v, 4) for k, v in out.items()}


def _phase_line(r: Record) -> None:
    """Print a top-level transition (above the progress bar, if one is drawn)."""
    from tqdm import tqdm

    if isinstance(r, TransitionRecord) and "." not in r.source and "." not in r.target:
        tqdm.write(f"[{r.t_s:7.2f} s] {r.agent:8s} {r.source} --{r.outcome}--> {r.target}",
                   file=sys.stderr)


def _fsm_tick(agent: Any, t_s: float) -> None:
    try:
        agent.fsm_tick(t_s)
    except Exception as exc:  # a runtime fault ends as an outcome, never as a crash
        agent.ctx.note("fault", f"{type(exc).__name__}: {exc}")
        agent.machine.stop(agent.ctx, "fault")
        agent.fault = f"{type(exc).__name__}: {exc}"


def run_episode(
    sc: Any,
    *,
    seed: int | None = None,
    out_dir: str | Path | None = None,
    progress: bool = False,
    scenario_name: str | None = None,
    view: Any = None,
) -> EpisodeResult:
    """Run one episode of scenario ``sc`` (any kind); write the run's files into ``out_dir``.

    ``seed``: the episode seed (default: the scenario's); ``progress``: a progress bar on
    stderr (on a terminal) and a line per top-level transition; ``scenario_name``: what the
    summary calls the scenario (default ``sc.name``).
    """
    from tqdm import tqdm

    wall0 = time.perf_counter()
    kind = kind_of(sc)
    seed = sc.seed if seed is None else int(seed)
    ep = kind.build(sc, seed)
    backend, agents = ep.backend, ep.agents
    rec = TraceRecorder()
    bar = tqdm(total=round(sc.episode_timeout_s, 3), unit="s", desc=f"{sc.name} seed {seed}",
               disable=not (progress and sys.stderr.isatty()), leave=False,
               bar_format="{desc}: {n:.1f}/{total} s sim [{elapsed}, {rate_fmt}]")
    try:
        for a in agents:
            a.machine.add_listener(rec)
            if progress:
                a.machine.add_listener(_phase_line)
        ep.start(rec)
        cams, perc = _instrument(ep)

        def perception_s() -> float:
            return sum(acc[0] for acc in perc)

        def seen_s() -> float:  # rendering + perception so far
            return sum(c.render_s for c in cams) + perception_s()

        pc = time.perf_counter
        t_fsm = t_ctl = t_phys = t_truth = t_trace = rp_fsm = 0.0
        if view is not None:
            view.start(ep, rec)
        dt = backend.dt_s
        n_fsm = max(1, int(round(1.0 / (sc.fsm.rate_hz * dt))))
        n_sig = max(1, int(round(1.0 / (SIGNAL_RATE_HZ * dt))))
        n_bar = max(1, int(round(0.5 / dt)))
        n_max = int(math.ceil(sc.episode_timeout_s / dt))
        t_all_done: float | None = None
        k = 0
        for k in range(n_max):
            t = backend.t_s
            if k % n_sig == 0:
                # the signals the machines are about to read: the estimate of the last control
                # tick and the truth up to t, so a trace value at t is the FSM's input at t
                t_s0 = pc()
                ep.sample(rec, t)
                t_trace += pc() - t_s0
            t0 = pc()
            if k % n_fsm == 0:
                rp0 = seen_s()
                for a in agents:
                    if not a.done:
                        _fsm_tick(a, t)
                rp_fsm += seen_s() - rp0
            t1 = pc()
            for a in agents:
                a.control_tick()
            t2 = pc()
            backend.step()
            t3 = pc()
            ep.observe(backend.t_s)
            t4 = pc()
            t_fsm += t1 - t0
            t_ctl += t2 - t1
            t_phys += t3 - t2
            t_truth += t4 - t3
            if k % n_sig == 0 and view is not None:
                view.sample(ep, rec, backend.t_s)
            if k % n_bar == 0:
                bar.update(round(backend.t_s - bar.n, 3))
            if all(a.done for a in agents):
                t_all_done = backend.t_s if t_all_done is None else t_all_done
                if backend.t_s - t_all_done >= kind.settle_after_done_s:
                    break
        timed_out = t_all_done is None
        outcome, fields = ep.finish(rec, timed_out)
        if any(a.fault for a in agents) and outcome not in kind.safety_outcomes:
            outcome = "fault"
        t_end = backend.t_s
        wall = time.perf_counter() - wall0
        render = sum(c.render_s for c in cams)
        perception = perception_s()
        rp_ctl = render + perception - rp_fsm  # what rendered or perceived in control ticks
        profile = {"physics": t_phys, "control": t_ctl - rp_ctl, "render": render,
                   "perception": perception, "fsm": t_fsm - rp_fsm, "truth": t_truth,
                   "trace": t_trace}
        profile["other"] = wall - sum(profile.values())  # build, judge, loop overhead
        summary = {
            "kind": kind.name,
            "scenario": scenario_name or sc.name,
            "seed": seed,
            "success": outcome == "success",
            "outcome": outcome,
            "finals": {a.name: a.machine.outcome for a in agents},
            "duration_s": round(t_end, 4),
            "phase_durations_s": {a.name: phase_durations(rec.records, a.name)
                                  for a in agents},
            "events": {a.name: [[round(t_, 4), n, str(v)] for t_, n, v in a.ctx.events]
                       for a in agents},
            "wall_s": round(wall, 3),
            "rtf": round(t_end / wall, 3) if wall > 0 else None,
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "steps": k + 1,
            "profile_s": {k_: round(profile[k_], 3) for k_ in PROFILE_PHASES},
            "frames_rendered": sum(c.n_rendered for c in cams),
            **fields,
        }
        result = EpisodeResult(summary, rec.records, {a.name: a.machine for a in agents})
    finally:
        bar.close()
        if view is not None:
            view.close()
        backend.close()
    if out_dir is not None:
        write_outputs(result, Path(out_dir), sc)
    return result


def write_outputs(result: EpisodeResult, out: Path, sc: Any) -> list[Path]:
    """The run's files (:data:`OUTPUT_FILES`) in ``out``; returns their paths."""
    from fsm_handover.report import write_run_report
    from fsm_handover.trace import write_trace
    from fsm_handover.viz import plot_forces, plot_timeline

    out.mkdir(parents=True, exist_ok=True)
    write_trace(out / "trace.jsonl", result.records)
    (out / "summary.json").write_text(json.dumps(result.summary, indent=2) + "\n")
    (out / "scenario.json").write_text(json.dumps(to_dict(sc), indent=2) + "\n")
    plot_forces(result.records, out / "forces.png")
    plot_timeline(result.records, out / "timeline.png")
    text = "".join(f"%% {name}\n{to_mermaid(m, title=name)}\n"
                   for name, m in result.machines.items())
    (out / "machines.mmd").write_text(text)
    write_run_report(out)
    return [out / f for f in OUTPUT_FILES]
