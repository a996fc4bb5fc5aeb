"""The ``fsm-handover`` command line: the same commands for every scenario kind.

Exit codes: 0 success, 1 a run that finished without success, 2 bad input (the message,
naming the file and key, goes to stderr; no traceback), 130 a campaign stopped by Ctrl-C.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from collections.abc import Sequence
from pathlib import Path

from fsm_handover import __version__
from fsm_handover.errors import ConfigError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_INTERRUPTED = 130  # Ctrl-C (a campaign says how to resume)
EXIT_TERMINATED = 143  # SIGTERM (128 + 15): a campaign stops as on Ctrl-C


def _add_set(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY.PATH=VALUE",
        help="override a scenario key (value parsed as YAML); repeatable",
    )


def cmd_validate(args: argparse.Namespace) -> int:
    from fsm_handover.scenarios import kind_of, load_scenario

    sc = load_scenario(args.file, args.overrides)
    kind = kind_of(sc)
    print(f"{args.file}: valid {kind.name} scenario '{sc.name}' ({kind.describe(sc)}, "
          f"{len(args.overrides)} override(s))")
    return EXIT_OK


def print_summary(s: dict) -> None:
    """The common summary line of a run and the kind's own lines."""
    from fsm_handover.scenarios import get_kind

    finals = ", ".join(f"{k} -> {v}" for k, v in s["finals"].items())
    print(f"{s['scenario']} ({s['kind']}) seed {s['seed']}: {s['outcome'].upper()} in "
          f"{s['duration_s']:.2f} s sim, {s['wall_s']:.1f} s wall (rtf {s['rtf']}), {finals}, "
          f"peak RSS {s['peak_rss_mb']} MB")
    for line in get_kind(s["kind"]).summary_lines(s):
        print(line)


def cmd_run(args: argparse.Namespace) -> int:
    from fsm_handover.runner import OUTPUT_FILES, run_episode
    from fsm_handover.scenarios import load_scenario

    overrides = list(args.overrides) + (["backend.gui=true"] if args.gui else [])
    sc = load_scenario(args.scenario, overrides)
    view = _live_view(args, sc)
    seed = sc.seed if args.seed is None else args.seed
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}_seed{seed}"
    res = run_episode(sc, seed=seed, out_dir=out, progress=True,
                      scenario_name=str(args.scenario), view=view)
    print_summary(res.summary)
    print(f"  wrote {out}/{', '.join(OUTPUT_FILES)}")
    if args.video:
        print(f"  wrote {args.video} ({view.views[-1].frames} frames at {args.video_fps:g} "
              "frames per simulated second)")
    return EXIT_OK if res.summary["success"] else EXIT_FAILED


def _live_view(args: argparse.Namespace, sc: object):
    """The window (checked to have a display before pybullet connects) and the video."""
    from fsm_handover.live import GuiView, VideoView, Views, check_display

    views = []
    if getattr(getattr(sc, "backend", None), "gui", False):
        check_display()
        views.append(GuiView())
    if args.video:
        views.append(VideoView(args.video, fps=args.video_fps))
    return Views(*views) if views else None


def cmd_campaign(args: argparse.Namespace) -> int:
    from fsm_handover.campaign import CampaignInterrupted, format_table, run_campaign

    if args.address and args.executor != "ray":
        raise ConfigError("--address is the Ray cluster's: it needs --executor ray",
                          key="--address")
    opts = {"trials": args.trials, "overrides": args.overrides or None, "sweep": args.sweep,
            "seed": args.seed}
    scenario = args.scenario
    if args.resume:  # what is not given again comes from the campaign's plan
        from fsm_handover.campaign import PLAN_FILE

        plan_file = Path(args.resume) / PLAN_FILE
        if not plan_file.is_file():
            raise ConfigError("not a campaign folder (no campaign.json)", file=args.resume,
                              key="--resume")
        plan = json.loads(plan_file.read_text())
        scenario = scenario or plan["scenario"]
        opts = {k: plan["trials_per_group" if k == "trials" else k] if v is None else v
                for k, v in opts.items()}
        if args.out and Path(args.out) != Path(args.resume):
            raise ConfigError("--out and --resume name different folders", key="--out")
        args.out = args.resume
    if scenario is None:
        raise ConfigError("a scenario file is required (or --resume DIR)", key="SCENARIO")
    # SIGTERM (kill, a batch system's stop) takes Ctrl-C's path: the workers are stopped
    # and the trials so far kept (by default the driver would die and leave its workers
    # running)
    terminated = []

    def on_term(signum, frame):
        terminated.append(signum)
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    try:
        s = run_campaign(scenario, trials=10 if opts["trials"] is None else opts["trials"],
                         overrides=opts["overrides"] or [], sweep=opts["sweep"],
                         workers=args.workers, seed=opts["seed"] or 0, out_dir=args.out,
                         executor=args.executor, address=args.address,
                         resume=bool(args.resume))
    except CampaignInterrupted as exc:
        print(f"\nfsm-handover campaign: {exc}", file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGTERM, old)
    print(format_table(s))
    d, w = s["duration_s"], s["wall_s"]
    extra = "".join(f", {k} {v}" for k, v in s.items()
                    if k in ("peak_force_N", "time_to_grasp_s", "human_contact_trials"))
    print(f"duration median {d['median']} s, p95 {d['p95']} s; wall per trial median "
          f"{w['median']} s{extra}")
    out = args.out or f"runs/campaign_{Path(scenario).stem}"
    print(f"wrote {out}/campaign.json, trials.jsonl, summary.json and report.html")
    return EXIT_OK if s["success_rate"] == 1.0 else EXIT_FAILED


def cmd_report(args: argparse.Namespace) -> int:
    from fsm_handover.report import write_report

    print(f"wrote {write_report(Path(args.dir))}")
    return EXIT_OK


def cmd_diagram(args: argparse.Namespace) -> int:
    from fsm_handover.diagram import to_dot, to_mermaid
    from fsm_handover.scenarios import default_scenario, get_kind, kinds, load_scenario

    if args.scenario:
        scenarios = [load_scenario(args.scenario, args.overrides)]
    else:
        scenarios = [default_scenario(k) for k in ([args.kind] if args.kind else kinds())]
    found = False
    for sc in scenarios:
        machines = get_kind(sc.kind).machines(sc)
        if args.agent is not None and args.agent not in machines:
            continue
        for name, machine in machines.items():
            if args.agent is not None and name != args.agent:
                continue
            found = True
            title = f"{sc.kind}/{name}"
            print(f"%% {title}" if args.format == "mermaid" else f"// {title}")
            print(to_mermaid(machine, title=title) if args.format == "mermaid"
                  else to_dot(machine), end="")
    if not found:
        raise ConfigError(f"no machine named {args.agent!r} in "
                          f"{', '.join(sc.kind for sc in scenarios)}", key="--agent")
    return EXIT_OK


def cmd_plugins(args: argparse.Namespace) -> int:
    from fsm_handover import plugins

    for kind in plugins.KINDS:
        print(f"{kind:11s} {', '.join(plugins.names(kind)) or '-'}")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    from fsm_handover.trace import read_trace
    from fsm_handover.viz import plot_forces, plot_timeline

    path = Path(args.trace)
    if not path.is_file():
        raise ConfigError("trace file not found", file=str(path))
    try:
        records = read_trace(path)
    except (ValueError, OSError) as exc:
        raise ConfigError(f"not a trace: {exc}", file=str(path)) from None
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(plot_forces(records, out / "forces.png"))
    print(plot_timeline(records, out / "timeline.png"))
    return EXIT_OK


def cmd_schema(args: argparse.Namespace) -> int:
    from fsm_handover.config import field_docs
    from fsm_handover.scenarios import get_kind, kinds

    if args.kind is None:
        print("scenario kinds (every key of one: fsm-handover schema --kind KIND):")
        for name in kinds():
            print(f"  {name:12s} {(get_kind(name).__doc__ or '').strip().splitlines()[0]}")
        return EXIT_OK
    kind = get_kind(args.kind)
    for key, tp, default, doc in field_docs(kind.schema):
        print(f"{key:42s} {tp:30s} {default!s:28s} {doc}".rstrip())
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fsm-handover",
        description="Robot object handover without explicit communication: "
        "hierarchical state machines on a physics backend.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser("validate", help="check a scenario file (exit 2 with the reason if invalid)")
    p.add_argument("file", help="scenario YAML file")
    _add_set(p)
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("run", help="run one handover episode (headless)")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--seed", type=int, default=None, help="episode seed (default: the file's)")
    p.add_argument("--out", default=None, help="output folder (default runs/<name>_seed<N>)")
    p.add_argument("--gui", action="store_true",
                   help="open the pybullet window (framed on the cell, states and forces "
                   "as text); exit 2 without a display")
    p.add_argument("--video", default=None, metavar="FILE.mp4|FILE.gif",
                   help="record the episode headless from a fixed viewpoint")
    p.add_argument("--video-fps", type=float, default=10.0,
                   help="video frames per simulated second (default 10)")
    _add_set(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("campaign", help="run N seeded trials (per sweep value) in workers")
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario YAML file (with --resume: the campaign's by default)")
    p.add_argument("--trials", type=int, default=None, help="trials per group (default 10)")
    p.add_argument("--workers", type=int, default=None, help="default: the number of cores")
    p.add_argument("--seed", type=int, default=None, help="campaign seed (default 0)")
    p.add_argument("--out", default=None, help="output folder (default runs/campaign_<name>)")
    p.add_argument("--sweep", default=None, action="append", metavar="KEY=V1,V2,...",
                   help="one group of trials per value of a scalar scenario key; repeat for "
                   "several keys, swept one at a time (not a grid): each value of each key "
                   "is one group, the other swept keys keeping the scenario's value")
    p.add_argument("--executor", choices=("process", "ray"), default="process",
                   help="local worker processes (default) or Ray tasks")
    p.add_argument("--address", default=None, metavar="auto|HOST:PORT",
                   help="the Ray cluster to run on (default: a local Ray instance)")
    p.add_argument("--resume", default=None, metavar="DIR",
                   help="continue the interrupted campaign in DIR (same plan only)")
    _add_set(p)
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("report", help="(re)write report.html of a campaign or run folder")
    p.add_argument("dir", help="a campaign folder (trials.jsonl) or a run folder (trace.jsonl)")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("diagram", help="print the machines as Mermaid or Graphviz DOT")
    p.add_argument("scenario", nargs="?", default=None,
                   help="scenario file whose machines to draw (default: every kind's)")
    p.add_argument("--kind", default=None, help="only this scenario kind's machines")
    p.add_argument("--agent", default=None, help="only this agent's machine")
    p.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    _add_set(p)
    p.set_defaults(func=cmd_diagram)

    p = sub.add_parser("plugins", help="list the registered plugins by kind")
    p.set_defaults(func=cmd_plugins)

    p = sub.add_parser("plot", help="redraw forces.png and timeline.png from a trace alone")
    p.add_argument("trace", help="trace.jsonl written by a run")
    p.add_argument("--out", default=".", help="output folder (default: current folder)")
    p.set_defaults(func=cmd_plot)

    from fsm_handover import cli_perception

    cli_perception.add_parsers(sub, _add_set)
    from fsm_handover import selftest

    selftest.add_parser(sub)

    p = sub.add_parser("schema", help="list the scenario kinds, or every key of one kind "
                       "with its type, default and doc")
    p.add_argument("--kind", default=None, help="the scenario kind")
    p.set_defaults(func=cmd_schema)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args))
    except ConfigError as exc:
        print(f"fsm-handover {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
