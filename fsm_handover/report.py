"""``report.html``: one self-contained page (images embedded as base64, no network) to look at
a campaign or a single run.

- A campaign folder (``trials.jsonl``, ``campaign.json``): the success rate with its
  Wilson 95 % interval per group (and ``curves.png``, success rate against the swept value,
  one panel per swept key, when swept), outcome bars, the distributions of every numeric
  field the trial records have (duration, peak forces, time to grasp, ...), the slowest
  and the failed trials with their seeds and the command that replays each one, and the
  resolved scenario. Computed from ``trials.jsonl`` and the plan alone
  (:func:`write_campaign_report`).
- A run folder (``trace.jsonl``): the summary's figures, the timeline, the force plot, each
  machine's diagram with the states it visited and the edges it took highlighted (with
  their counts and first times), and the event list. The visualisation is computed from
  ``trace.jsonl`` alone; the machines' structure comes from ``scenario.json``
  (:func:`write_run_report`). Diagrams are drawn by Graphviz's ``dot`` when it is
  installed, else shown as DOT text.
"""

from __future__ import annotations

import base64
import html
import io
import json
import shlex
import shutil
import subprocess
import tempfile
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from fsm_handover.errors import ConfigError  # noqa: E402
from fsm_handover.stats import wilson_interval  # noqa: E402

REPORT_FILE = "report.html"
# trial fields that are bookkeeping, not figures to plot
_NOT_FIGURES = {"index", "seed", "steps", "peak_rss_mb", "rtf", "success"}
_CSS = """
body{font-family:system-ui,Helvetica,Arial,sans-serif;margin:1.5em auto;max-width:1100px;
color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;margin:.5em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:3px 8px;text-align:left;vertical-align:top}
th{background:#f2f2f2}td.num{text-align:right;font-variant-numeric:tabular-nums}
pre,code{background:#f7f7f7;font-size:.85em}pre{padding:.6em;overflow:auto;max-height:30em}
img,svg{max-width:100%;height:auto}.bad{color:#b00}.ok{color:#070}
"""


def write_report(folder: str | Path) -> Path:
    """``report.html`` of a campaign folder or of a run folder; its path."""
    d = Path(folder)
    if (d / "trials.jsonl").is_file():
        return write_campaign_report(d)
    if (d / "trace.jsonl").is_file():
        return write_run_report(d)
    raise ConfigError("neither a campaign folder (trials.jsonl) nor a run folder "
                      "(trace.jsonl)", file=str(d))


def _page(title: str, body: Sequence[str]) -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n<body>\n"
            + "\n".join(body) + "\n</body></html>\n")


def _png(fig: Any, path: Path | None = None) -> str:
    """An ``<img>`` with the figure embedded (and the figure saved to ``path``)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    if path is not None:
        path.write_bytes(buf.getvalue())
    return _img(buf.getvalue())


def _img(png: bytes, alt: str = "") -> str:
    return (f'<img alt="{html.escape(alt)}" '
            f'src="data:image/png;base64,{base64.b64encode(png).decode()}">')


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def cell(v: Any) -> str:
        num = isinstance(v, (int, float)) and not isinstance(v, bool)
        return f'<td class="num">{_fmt(v)}</td>' if num else f"<td>{_fmt(v)}</td>"

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(cell(v) for v in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _fmt(v: Any) -> str:
    if isinstance(v, str) and v.startswith("<code>"):
        return v  # already escaped markup
    if isinstance(v, float):
        return html.escape(f"{v:.4g}")
    if isinstance(v, (dict, list)):
        return html.escape(json.dumps(v))
    return html.escape("" if v is None else str(v))


def _code(text: str) -> str:
    return f"<code>{html.escape(text)}</code>"


# -- campaigns ---------------------------------------------------------------------------


def replay_command(plan: dict[str, Any], trial: dict[str, Any]) -> str:
    """The ``fsm-handover run`` command that replays one trial of a campaign."""
    group = _group_of(plan, trial)
    sets = "".join(f" --set {shlex.quote(o)}" for o in (group["overrides"] if group else []))
    return f"fsm-handover run {shlex.quote(plan['scenario'])} --seed {trial['seed']}{sets}"


def _group_of(plan: dict[str, Any], trial: dict[str, Any]) -> dict[str, Any] | None:
    return next((g for g in plan["groups"] if g["params"] == trial.get("params", {})), None)


def numeric_fields(trials: Sequence[dict[str, Any]]) -> dict[str, list[float]]:
    """Every numeric field of the trial records (dicts of numbers flattened to
    ``field.key``), except bookkeeping and run fields; the values of the trials that
    have it."""
    from fsm_handover.campaign import RUN_FIELDS

    out: dict[str, list[float]] = {}
    for t in trials:
        for k, v in t.items():
            if k in _NOT_FIGURES or (k in RUN_FIELDS and k != "wall_s"):
                continue
            items = v.items() if isinstance(v, dict) else [(None, v)]
            for sub, x in items:
                if isinstance(x, (int, float)) and not isinstance(x, bool) and np.isfinite(x):
                    out.setdefault(k if sub is None else f"{k}.{sub}", []).append(float(x))
    return {k: v for k, v in out.items() if len(set(v)) > 1 or k == "duration_s"}


def _group_rows(plan: dict[str, Any], trials: Sequence[dict[str, Any]]):
    for g in plan["groups"]:
        ts = [t for t in trials if t.get("params", {}) == g["params"]]
        wins = sum(1 for t in ts if t.get("success"))
        lo, hi = wilson_interval(wins, len(ts))
        yield g, ts, wins, lo, hi


def _panels(n: int, size_in: tuple[float, float]) -> tuple[Any, list[Any]]:
    """A figure of ``n`` panels of ``size_in`` inches, three to a row (the rest hidden)."""
    cols = min(3, n)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(size_in[0] * cols, size_in[1] * rows),
                             squeeze=False)
    for ax in axes.flat[n:]:
        ax.set_visible(False)
    return fig, list(axes.flat[:n])


def _curves(plan: dict[str, Any], trials: Sequence[dict[str, Any]], path: Path) -> str:
    """Success rate with its 95 % interval against the swept value, one panel per swept
    key (in the order swept; with several, the other keys at the scenario's value); a key
    whose values are all numbers has a numeric axis, any other its values in order."""
    rows = list(_group_rows(plan, trials))
    keys = list(dict.fromkeys(k for g in plan["groups"] for k in g["params"]))
    fig, axes = _panels(len(keys), (5.5, 3.6))
    for ax, key in zip(axes, keys, strict=True):
        mine = [r for r in rows if key in r[0]["params"]]
        labels = [str(g["params"][key]) for g, *_ in mine]
        try:
            x = np.array([float(v) for v in labels])
        except ValueError:
            x = np.arange(len(labels), dtype=float)
        rate = np.array([w / len(ts) if ts else np.nan for _, ts, w, _, _ in mine])
        lo = np.array([r[3] for r in mine])
        hi = np.array([r[4] for r in mine])
        yerr = [100 * (rate - lo), 100 * (hi - rate)]  # wilson_interval keeps rate in [lo, hi]
        ax.errorbar(x, 100 * rate, yerr=yerr, fmt="o-", capsize=4, color="tab:blue",
                    label="success (95 % CI)")
        ax.set_xticks(x, labels)
        ax.set_xlabel(key)
        if len(keys) > 1:
            ax.set_title("other swept keys at the scenario's value", fontsize=8)
        ax.set_ylabel("success rate [%]")
        ax.set_ylim(-5, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    return _png(fig, path)


def _outcome_bars(plan: dict[str, Any], trials: Sequence[dict[str, Any]]) -> str:
    rows = list(_group_rows(plan, trials))
    outcomes = sorted({str(t.get("outcome")) for t in trials})
    labels = [",".join(f"{k}={v}" for k, v in g["params"].items()) or "all" for g, *_ in rows]
    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(rows) + 3), 3.4))
    bottom = np.zeros(len(rows))
    cmap = plt.get_cmap("tab10")
    for i, o in enumerate(outcomes):
        n = np.array([sum(1 for t in ts if str(t.get("outcome")) == o) for _, ts, *_ in rows])
        colour = "tab:green" if o == "success" else cmap((i + 1) % 10)
        ax.bar(labels, n, bottom=bottom, label=o, color=colour)
        bottom += n
    ax.set_ylabel("trials")
    ax.legend(fontsize=8, bbox_to_anchor=(1.01, 1), loc="upper left")
    ax.tick_params(axis="x", labelsize=8)
    if max(map(len, labels)) > 18:  # wider than a bar's slot at 8 pt: slanted
        plt.setp(ax.get_xticklabels(), rotation=25, ha="right", rotation_mode="anchor")
    fig.tight_layout()
    return _png(fig)


def _distributions(fields: dict[str, list[float]]) -> str:
    names = list(fields)
    fig, axes = _panels(len(names), (4.2, 2.8))
    for ax, name in zip(axes, names, strict=True):
        v = np.asarray(fields[name])
        ax.hist(v, bins=min(30, max(5, v.size // 3)), color="tab:blue", alpha=0.8)
        ax.axvline(float(np.median(v)), color="k", ls="--", lw=1)
        ax.set_title(f"{name} (n={v.size}, median {np.median(v):.3g})", fontsize=8)
        ax.tick_params(labelsize=7)
    fig.tight_layout()
    return _png(fig)


def write_campaign_report(folder: str | Path) -> Path:
    """``report.html`` (and ``curves.png`` when swept) of a campaign folder, from its
    ``trials.jsonl`` and ``campaign.json``."""
    from fsm_handover.campaign import PLAN_FILE, TRIALS_FILE, read_trials, sweep_texts

    d = Path(folder)
    if not (d / PLAN_FILE).is_file():
        raise ConfigError("campaign folder without campaign.json (its plan)", file=str(d))
    plan = json.loads((d / PLAN_FILE).read_text())
    trials = read_trials(d / TRIALS_FILE)
    total, wins = len(trials), sum(1 for t in trials if t.get("success"))
    lo, hi = wilson_interval(wins, total)
    planned = len(plan["trials"])
    body = [f"<h1>Campaign: {html.escape(plan['name'])} ({html.escape(plan['kind'])})</h1>",
            _table(["scenario", "overrides", "sweep", "campaign seed", "trials", "success",
                    "success rate", "95 % CI"],
                   [[plan["scenario"], " ".join(plan["overrides"]) or "-",
                     "; ".join(sweep_texts(plan["sweep"])) or "-", plan["seed"],
                     f"{total} of {planned}" if total != planned else total, wins,
                     f"{100 * wins / total:.1f} %" if total else "-",
                     f"[{100 * lo:.1f}, {100 * hi:.1f}] %"]])]
    if total < planned:
        body.append(f'<p class="bad">{planned - total} planned trials are not recorded yet: '
                    f"{_code('fsm-handover campaign --resume ' + str(d))}</p>")
    body.append("<h2>Success rate per group</h2>")
    rows = []
    for g, ts, w, glo, ghi in _group_rows(plan, trials):
        rows.append([",".join(f"{k}={v}" for k, v in g["params"].items()) or "all", len(ts), w,
                     f"{100 * w / len(ts):.1f} %" if ts else "-",
                     f"[{100 * glo:.1f}, {100 * ghi:.1f}] %",
                     dict(sorted(Counter(str(t.get('outcome')) for t in ts).items()))])
    body.append(_table(["group", "trials", "success", "rate", "95 % CI", "outcomes"], rows))
    if plan["sweep"]:
        body.append(_curves(plan, trials, d / "curves.png"))
    if trials:
        body += ["<h2>Outcomes</h2>", _outcome_bars(plan, trials)]
        fields = numeric_fields(trials)
        if fields:
            body += ["<h2>Distributions</h2>", _distributions(fields)]
        head = ["index", "seed", "params", "outcome", "duration_s", "replay"]

        def trial_row(t: dict[str, Any]) -> list[Any]:
            return [t["index"], t["seed"], t.get("params", {}),
                    t.get("outcome") + (f" ({t['crash']})" if t.get("crash") else ""),
                    t.get("duration_s"), _code(replay_command(plan, t))]

        slow = sorted((t for t in trials if t.get("duration_s") is not None),
                      key=lambda t: -t["duration_s"])[:5]
        body += ["<h2>Slowest trials (simulated duration)</h2>",
                 _table(head, [trial_row(t) for t in slow])]
        failed = [t for t in trials if not t.get("success")]
        body.append(f"<h2>Failed trials ({len(failed)})</h2>")
        body.append(_table(head, [trial_row(t) for t in failed[:200]]) if failed
                    else '<p class="ok">none</p>')
    body.append("<h2>Resolved scenario</h2>")
    for g in plan["groups"]:
        label = ",".join(f"{k}={v}" for k, v in g["params"].items())
        if label:
            body.append(f"<h3>{html.escape(label)}</h3>")
        body.append(f"<pre>{html.escape(yaml.safe_dump(g['scenario'], sort_keys=False))}</pre>")
        if not label:
            break
    out = d / REPORT_FILE
    out.write_text(_page(f"campaign {plan['name']}", body))
    return out


# -- single runs -------------------------------------------------------------------------


def trace_highlights(machine: Any, transitions: Sequence[Any]
                     ) -> tuple[dict[str, tuple[int, float]], dict[tuple[str, str, str],
                                                                  tuple[int, float]]]:
    """The states a machine visited and the edges of its table it took, from its trace's
    transitions: ``{state path: (entries, first time [s])}`` and
    ``{(source path, outcome, target path): (count, first time [s])}`` (paths dotted as in
    the trace; a bubbled outcome counts for the edge of the level that took it)."""
    from fsm_handover.machine import CompositeState

    visits: dict[str, tuple[int, float]] = {}
    taken: dict[tuple[str, str, str], tuple[int, float]] = {}

    def bump(d: dict, key: Any, t: float) -> None:
        n, t0 = d.get(key, (0, t))
        d[key] = (n + 1, min(t0, t))

    def within(path: str, node: str) -> bool:
        return path == node or path.startswith(node + ".")

    edges: list[tuple[str, str, str]] = []

    def level(m: Any, prefix: str) -> None:
        for (src, outcome), branches in m.table.items():
            for b in branches:
                edges.append((prefix + src, outcome, prefix + b.target))
        for name, s in m.states.items():
            if isinstance(s, CompositeState):
                level(s.machine, f"{prefix}{name}.")

    level(machine, "")
    first = transitions[0].t_s if transitions else 0.0
    path, m = "", machine  # the initial states, down the composites
    while True:
        path += m.initial
        bump(visits, path, 0.0 if first > 0 else first)
        s = m.states[m.initial]
        if not isinstance(s, CompositeState):
            break
        path, m = path + ".", s.machine
    for tr in transitions:
        parts = tr.target.split(".")
        for i in range(len(parts)):  # the target and the composites it is inside
            p = ".".join(parts[: i + 1])
            if i == len(parts) - 1 or not within(tr.source, p):
                bump(visits, p, tr.t_s)
        for e in edges:
            if e[1] == tr.outcome and within(tr.source, e[0]) and within(tr.target, e[2]):
                bump(taken, e, tr.t_s)
                break
    return visits, taken


def _svg(dot_text: str) -> str | None:
    exe = shutil.which("dot")
    if exe is None:
        return None
    res = subprocess.run([exe, "-Tsvg"], input=dot_text, capture_output=True, text=True,
                         timeout=60, check=False)
    if res.returncode != 0:
        return None
    svg = res.stdout
    return svg[svg.index("<svg"):] if "<svg" in svg else None


def write_run_report(folder: str | Path) -> Path:
    """``report.html`` of a run folder, from its ``trace.jsonl`` (and ``summary.json``,
    ``scenario.json`` for the figures and the machines)."""
    from fsm_handover.diagram import to_dot
    from fsm_handover.scenarios import get_kind, validate_scenario
    from fsm_handover.trace import TransitionRecord, read_trace
    from fsm_handover.viz import plot_forces, plot_timeline

    d = Path(folder)
    try:
        records = read_trace(d / "trace.jsonl")
    except (ValueError, OSError) as exc:
        raise ConfigError(f"not a trace: {exc}", file=str(d / "trace.jsonl")) from None
    summary = json.loads((d / "summary.json").read_text()) if (
        d / "summary.json").is_file() else {}
    scenario = json.loads((d / "scenario.json").read_text()) if (
        d / "scenario.json").is_file() else None
    transitions = [r for r in records if isinstance(r, TransitionRecord)]
    title = f"Run: {summary.get('scenario', d.name)} seed {summary.get('seed', '?')}"
    body = [f"<h1>{html.escape(title)}</h1>"]
    if summary:
        scalars = [[k, v] for k, v in summary.items()
                   if k not in ("events", "phase_durations_s") and not isinstance(v, list)]
        body += ["<h2>Summary</h2>", _table(["field", "value"], scalars)]
        if summary.get("phase_durations_s"):
            body += ["<h3>Time in each phase [s]</h3>",
                     _table(["agent", "phase durations"],
                            [[a, p] for a, p in summary["phase_durations_s"].items()])]
    with tempfile.TemporaryDirectory() as tmp:
        body += ["<h2>Timeline</h2>",
                 _img(plot_timeline(records, Path(tmp) / "t.png").read_bytes(), "timeline"),
                 "<h2>Forces</h2>",
                 _img(plot_forces(records, Path(tmp) / "f.png").read_bytes(), "forces")]
    if scenario is not None:
        sc = validate_scenario(scenario, file=str(d / "scenario.json"))
        body.append("<h2>Machines (visited states and taken edges highlighted)</h2>")
        for agent, machine in get_kind(sc.kind).machines(sc).items():
            mine = [t for t in transitions if t.agent == agent]
            visits, taken = trace_highlights(machine, mine)
            dot_text = to_dot(machine, name=agent, visits=visits, taken=taken)
            svg = _svg(dot_text)
            body.append(f"<h3>{html.escape(agent)}</h3>")
            body.append(svg if svg else "<p>(Graphviz's <code>dot</code> is not installed: "
                        f"the diagram as DOT text)</p><pre>{html.escape(dot_text)}</pre>")
            body.append(_table(["edge taken", "count", "first at [s]"],
                               [[f"{s} --{o}--> {t}", n, t0]
                                for (s, o, t), (n, t0) in sorted(taken.items(),
                                                                 key=lambda kv: kv[1][1])]))
    body.append("<h2>Events</h2>")
    events = [[tr.t_s, tr.agent, "transition", f"{tr.source} --{tr.outcome}--> {tr.target}"]
              for tr in transitions]
    for agent, evs in (summary.get("events") or {}).items():
        events += [[t, agent, name, value] for t, name, value in evs]
    body.append(_table(["t [s]", "agent", "event", "detail"],
                       sorted(events, key=lambda e: e[0])))
    if scenario is not None:
        body += ["<h2>Resolved scenario</h2>",
                 f"<pre>{html.escape(yaml.safe_dump(scenario, sort_keys=False))}</pre>"]
    out = d / REPORT_FILE
    out.write_text(_page(title, body))
    return out
