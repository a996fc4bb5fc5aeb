"""The ``fsm-handover`` command line.

Exit codes: 0 success, 1 a run that finished without success, 2 bad input (the message,
naming the file and key, goes to stderr; no traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from fsm_handover import __version__
from fsm_handover.errors import ConfigError

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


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
    from fsm_handover.config import load_scenario

    sc = load_scenario(args.file, args.overrides)
    g, r = sc.robots.giver.base.xyz_m, sc.robots.receiver.base.xyz_m
    print(
        f"{args.file}: valid scenario '{sc.name}' (seed {sc.seed}, backend {sc.backend.name}, "
        f"shaft {sc.scene.shaft}, detector {sc.perception.detector.name}, giver at {list(g)}, "
        f"receiver at {list(r)}, {len(args.overrides)} override(s))"
    )
    return EXIT_OK


def _print_summary(s: dict) -> None:
    fin = s.get("finals", {})
    print(
        f"{s['scenario']} seed {s['seed']} ({s.get('shaft_type')}): {s['outcome'].upper()} "
        f"in {s['duration_s']:.2f} s sim, {s['wall_s']:.1f} s wall (rtf {s['rtf']}), "
        f"giver -> {fin.get('giver')}, receiver -> {fin.get('receiver')}"
    )
    rel = s.get("release_force_N")
    rel_text = "-" if rel is None else f"{rel:.2f} N"
    print(
        f"  contact at {s['contact_time_s']} s, release force {rel_text}, peak force "
        f"giver {s['peak_force_N'].get('giver')} N / receiver {s['peak_force_N'].get('receiver')}"
        f" N, dropped {s['object_dropped']}, peak RSS {s['peak_rss_mb']} MB"
    )


def cmd_run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from fsm_handover.campaign_cli import is_h2r
    from fsm_handover.config import load_scenario
    from fsm_handover.runner import run_episode

    if is_h2r(args.scenario):
        from fsm_handover.h2r import cli_run

        return cli_run(args.scenario, list(args.overrides), args.seed, args.out)
    overrides = list(args.overrides) + (["backend.gui=true"] if args.gui else [])
    sc = load_scenario(args.scenario, overrides)
    out = Path(args.out) if args.out else Path("runs") / f"{sc.name}_seed{args.seed or sc.seed}"
    res = run_episode(sc, seed=args.seed, out_dir=out, progress=True,
                      scenario_name=str(args.scenario))
    _print_summary(res.summary)
    print(f"  wrote {out}/trace.jsonl, summary.json, forces.png, timeline.png, machines.mmd")
    return EXIT_OK if res.summary["success"] else EXIT_FAILED


def cmd_campaign(args: argparse.Namespace) -> int:
    from fsm_handover.campaign_cli import run_campaign_command

    return run_campaign_command(args)


def cmd_diagram(args: argparse.Namespace) -> int:
    from fsm_handover.config import load_scenario, validate
    from fsm_handover.diagram import to_dot, to_mermaid
    from fsm_handover.states.machines import giver_machine, receiver_machine

    sc = load_scenario(args.scenario, args.overrides) if args.scenario else validate({})
    machine = {"giver": giver_machine, "receiver": receiver_machine}[args.agent](sc)
    print(to_mermaid(machine, title=args.agent) if args.format == "mermaid" else to_dot(machine),
          end="")
    return EXIT_OK


def cmd_plugins(args: argparse.Namespace) -> int:
    from fsm_handover import plugins

    for kind in plugins.KINDS:
        print(f"{kind:11s} {', '.join(plugins.names(kind)) or '-'}")
    return EXIT_OK


def cmd_plot(args: argparse.Namespace) -> int:
    from pathlib import Path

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

    for key, tp, default in field_docs():
        print(f"{key:45s} {tp:32s} {default}")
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
    p.add_argument("--gui", action="store_true", help="open the pybullet window")
    _add_set(p)
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("campaign", help="run N seeded trials in worker processes")
    p.add_argument("scenario", help="scenario YAML file")
    p.add_argument("--trials", type=int, default=10)
    p.add_argument("--workers", type=int, default=None, help="default: the number of cores")
    p.add_argument("--seed", type=int, default=0, help="campaign seed")
    p.add_argument("--out", default=None, help="output folder (default runs/campaign_<name>)")
    p.add_argument("--sweep", default=None, metavar="KEY=V1,V2,...",
                   help="one group of trials per value of a scalar scenario key")
    _add_set(p)
    p.set_defaults(func=cmd_campaign)

    p = sub.add_parser("diagram", help="print a machine as Mermaid or Graphviz DOT")
    p.add_argument("agent", choices=("giver", "receiver"))
    p.add_argument("--format", choices=("mermaid", "dot"), default="mermaid")
    p.add_argument("--scenario", default=None, help="scenario whose limits to draw")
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

    p = sub.add_parser("schema", help="list every scenario key with its type and default")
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
