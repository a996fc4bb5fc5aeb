"""Perception subcommands of the ``fsm-handover`` CLI (dataset, eval-detector, calibrate).

- ``dataset --out DIR --images N --seed S [--augment] [--randomize]``: render a labelled
  shaft dataset from the giver's wrist camera (Pascal VOC + YOLO labels, train/test split;
  ``--randomize``: domain randomisation, :mod:`~fsm_handover.perception.domain_randomization`);
- ``eval-detector DIR[:SPLIT]... [--detector NAME]... [--split test|train|all] [--json FILE]``:
  VOC AP@0.5 per class, mAP and median time per image of each detector on each dataset,
  printed like the paper's Table I (``dnn`` without ``--model``: the shipped model);
- ``calibrate SCENARIO [--out FILE]``: DLT calibration of the giver's camera on a rendered
  3D target; prints the errors against the renderer's camera, writes the calibration YAML.

Bad input raises :class:`~fsm_handover.errors.ConfigError` (exit 2 with the message).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path

from fsm_handover.errors import ConfigError

EXIT_OK, EXIT_FAILED = 0, 1
EVAL_CONF = 0.05
"""Score threshold of the learned detectors for AP (VOC practice: low, the curve needs the
tail); a scenario's run uses its own ``perception.detector.score_threshold``."""


def _positive_int(text: str, flag: str) -> int:
    try:
        v = int(text)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a positive integer, found {text!r}", key=flag) from None
    if v < 1:
        raise ConfigError(f"expected a positive integer, found {v}", key=flag)
    return v


def _positive_float(text: str, flag: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a positive number, found {text!r}", key=flag) from None
    if not (v > 0 and math.isfinite(v)):
        raise ConfigError(f"expected a positive number, found {v}", key=flag)
    return v


def _cell_for(scenario_path: str | None, overrides: list[str]):
    """The backend cell with the scenario's camera values (or the defaults)."""
    from fsm_handover.perception.calibration_scene import cell_config_for_scenario
    from fsm_handover.sim_backends.cell_config import CellConfig

    if scenario_path is None:
        if overrides:
            raise ConfigError("--set needs --scenario FILE", key="--set")
        return CellConfig()
    from fsm_handover.scenarios import load_scenario

    return cell_config_for_scenario(load_scenario(scenario_path, overrides))


# -------------------------------------------------------------------------------- dataset


def cmd_dataset(args: argparse.Namespace) -> int:
    """Render the dataset; prints a summary line."""
    from fsm_handover.perception.dataset import SceneGenerator, generate_dataset
    from fsm_handover.sim_backends.cell_config import ShaftPlacement
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

    n = _positive_int(args.images, "--images")
    try:
        seed = int(args.seed)
    except ValueError:
        raise ConfigError(f"expected an integer, found {args.seed!r}", key="--seed") from None
    if seed < 0:
        raise ConfigError(f"expected a seed >= 0, found {seed}", key="--seed")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError("exists and is not a folder", file=str(out), key="--out")
    if out.is_dir() and (out / "train.txt").exists() and not args.force:
        raise ConfigError(
            "already holds a dataset (train.txt); choose another folder or pass --force",
            file=str(out),
            key="--out",
        )
    if args.kind == "h2r":
        summary = _h2r_dataset(args, out, n, seed)
    else:
        cell = _cell_for(args.scenario, args.overrides)
        from dataclasses import replace

        cell = replace(cell, shaft_type="CSE", extra_shafts=(ShaftPlacement("CSI"),))
        backend = PybulletBackend(cell)
        try:
            gen = SceneGenerator(backend, randomize=args.randomize)
            summary = generate_dataset(
                out, n, seed, augment_train=args.augment, progress=not args.quiet,
                generator=gen
            )
        finally:
            backend.close()
    counts = ", ".join(f"{k} {v}" for k, v in summary.box_counts.items())
    print(
        f"{out}: {summary.n_rendered} rendered images, {summary.n_train} train / "
        f"{summary.n_test} test{' (train augmented x4)' if args.augment else ''}"
        f"{' (domain-randomised)' if args.randomize else ''}; boxes: {counts}"
    )
    return EXIT_OK


def _h2r_dataset(args: argparse.Namespace, out: Path, n: int, seed: int):
    """The human-to-robot cell's side-camera dataset (``--kind h2r``)."""
    from fsm_handover.perception.dataset import generate_dataset
    from fsm_handover.perception.h2r_dataset import H2RSceneGenerator
    from fsm_handover.scenarios import load_scenario

    sc = None
    if args.scenario is not None:
        sc = load_scenario(args.scenario, args.overrides)
        if getattr(sc, "kind", None) != "h2r":
            raise ConfigError(f"--kind h2r needs a human-to-robot scenario, not kind "
                              f"{getattr(sc, 'kind', None)!r}", file=args.scenario, key="kind")
    elif args.overrides:
        raise ConfigError("--set needs --scenario FILE", key="--set")
    with H2RSceneGenerator(sc, randomize=args.randomize, seed=seed) as gen:
        return generate_dataset(out, n, seed, augment_train=args.augment,
                                progress=not args.quiet, generator=gen)


# -------------------------------------------------------------------------------- eval


def _detector_for(name: str, model: str | None, holder: dict, classes=None):
    from fsm_handover.perception.detection import CLASSES
    from fsm_handover.perception.evaluation import make_detector

    classes = tuple(CLASSES if classes is None else classes)
    if name == "oracle":  # fed from the labels of the image being evaluated
        return make_detector("oracle", project_fn=lambda: holder.get("truths", ()))
    if name == "dnn":  # --model or the shipped model of the dataset's kind
        from fsm_handover.perception.dnn_detector import kind_of_classes, learned_detector

        return learned_detector(model, kind_of_classes(classes), classes, key="--model",
                                conf_threshold=EVAL_CONF)
    if name == "frcnn_onnx":
        if not model:
            raise ConfigError("the frcnn_onnx detector needs --model FILE.onnx", key="--model")
        return make_detector("frcnn_onnx", model_path=model, conf_threshold=EVAL_CONF)
    if model:
        raise ConfigError(f"--model is only for the dnn detector, not '{name}'", key="--model")
    return make_detector(name)


def _dir_and_split(text: str, default: str) -> tuple[str, str]:
    """``DIR`` or ``DIR:SPLIT`` (SPLIT one of train, test, all)."""
    from fsm_handover.perception.dataset import SPLITS

    head, sep, tail = text.rpartition(":")
    if sep and tail in SPLITS and head:
        return head, tail
    return text, default


def _evaluate_one(name: str, model: str | None, items, quiet: bool, classes):
    from fsm_handover.perception.dataset import progress_bar
    from fsm_handover.perception.evaluation import evaluate_detector

    holder: dict = {}
    detector = _detector_for(name, model, holder, classes)
    bar = progress_bar(len(items), f"{name}", quiet=quiet)

    def images():
        for it in items:
            holder["truths"] = it.truths
            yield it.load_rgb(), it.truths

    try:
        return evaluate_detector(detector, images(), classes=classes,
                                 on_image=lambda i: bar.update())
    finally:
        bar.close()


def cmd_eval_detector(args: argparse.Namespace) -> int:
    """Evaluate detectors on dataset splits; prints Table I per dataset, writes JSON."""
    from fsm_handover.perception.dataset import dataset_classes, load_split
    from fsm_handover.perception.dnn_detector import kind_of_classes
    from fsm_handover.perception.evaluation import format_rows

    default_colour = {"shaft_r2r": "color", "h2r": "h2r_color"}
    models = {"dnn": args.model, "frcnn_onnx": args.frcnn_model}
    if args.model and "dnn" not in (args.detector or ()):
        raise ConfigError("--model is only for the dnn detector", key="--model")
    results = []
    for text in args.dir:
        root, split = _dir_and_split(text, args.split)
        items = load_split(root, split)
        if not items:
            raise ConfigError(f"the {split} split is empty", file=str(root))
        classes = dataset_classes(root)
        names = args.detector or [default_colour[kind_of_classes(classes)]]
        rows = []
        for name in names:
            ev = _evaluate_one(name, models.get(name), items, args.quiet, classes)
            rows.append((f"{name} (ours)", ev))
            results.append(
                {**ev.to_json(), "detector": name, "split": split, "dataset": str(root)}
            )
        print(f"{root} [{split}]")
        print(format_rows(rows, classes=classes))
        print()
    data = results[0] if len(results) == 1 else {"evaluations": results}
    if args.json:
        path = Path(args.json)
        try:
            path.write_text(json.dumps(data, indent=2) + "\n")
        except OSError as exc:
            raise ConfigError(f"cannot write: {exc}", file=str(path), key="--json") from None
        print(f"wrote {path}")
    return EXIT_OK


# -------------------------------------------------------------------------------- calibrate


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Calibrate the giver's camera; exit 1 if RMS > 0.5 px or focal error > 1 %."""
    from fsm_handover.perception.calibration_scene import calibrate_giver_camera
    from fsm_handover.perception.camera_calibration import save_calibration
    from fsm_handover.perception.dlt_calibration import CalibrationError
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

    cell = _cell_for(args.scenario, args.overrides)
    out = Path(args.out)
    if out.is_dir():
        raise ConfigError("is a folder; expected a YAML file name", file=str(out), key="--out")
    backend = PybulletBackend(cell)
    try:
        res = calibrate_giver_camera(backend)
    except CalibrationError as exc:
        print(f"fsm-handover calibrate: calibration failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        backend.close()
    s = res.summary()
    K, Kt = res.K, res.K_true
    n_pts, n_markers = s["points"], s["markers"]
    print(f"DLT calibration of the giver's wrist camera ({n_pts} corners of {n_markers} markers)")
    print(f"  reprojection RMS    {res.rms_px:.3f} px")
    print(
        f"  focal length        fx {K[0, 0]:.2f} px, fy {K[1, 1]:.2f} px "
        f"(renderer {Kt[0, 0]:.2f} px; error {s['focal_error_pct']:.3f} %)"
    )
    print(
        f"  principal point     ({K[0, 2]:.2f}, {K[1, 2]:.2f}) px (renderer ({Kt[0, 2]:.2f}, "
        f"{Kt[1, 2]:.2f}); error ({s['cx_error_px']:+.2f}, {s['cy_error_px']:+.2f}) px), "
        f"skew {s['skew_px']:+.3f} px"
    )
    print(
        f"  camera pose on hand error {s['position_error_mm']:.2f} mm, "
        f"{s['rotation_error_deg']:.3f} deg"
    )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        save_calibration(out, res.calibration())
    except OSError as exc:
        raise ConfigError(f"cannot write: {exc}", file=str(out), key="--out") from None
    print(f"wrote {out}")
    ok = res.rms_px <= 0.5 and s["focal_error_pct"] <= 1.0
    if not ok:
        print(
            "calibration outside the targets (RMS <= 0.5 px, focal error <= 1 %)", file=sys.stderr
        )
    return EXIT_OK if ok else EXIT_FAILED


# -------------------------------------------------------------------------------- parsers


def add_parsers(
    sub: argparse._SubParsersAction, add_set: Callable[[argparse.ArgumentParser], None]
) -> None:
    """Add the perception subcommands to the CLI's subparsers."""
    p = sub.add_parser(
        "dataset",
        help="render a labelled dataset (VOC + YOLO): shafts from the giver's wrist camera, "
        "or (--kind h2r) the presented bottle and banana from the receiver's side camera",
    )
    p.add_argument("--kind", choices=("shaft_r2r", "h2r"), default="shaft_r2r",
                   help="which cell and camera (default shaft_r2r)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--images", required=True, help="number of rendered images")
    p.add_argument("--seed", default="0", help="random seed (default 0)")
    p.add_argument(
        "--augment",
        action="store_true",
        help="add flipped, cropped and zoomed copies of the training images",
    )
    p.add_argument(
        "--randomize",
        action="store_true",
        help="domain randomisation: lighting, box/table/part colours, distractors, camera effects",
    )
    p.add_argument("--scenario", help="take the giver camera's values from this scenario")
    p.add_argument("--force", action="store_true", help="write into a folder holding a dataset")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_set(p)
    p.set_defaults(func=cmd_dataset)

    p = sub.add_parser(
        "eval-detector", help="VOC AP@0.5 per class, mAP and time per image on a dataset split"
    )
    p.add_argument(
        "dir", nargs="+", help="dataset folders written by 'fsm-handover dataset' (DIR:SPLIT "
        "overrides --split for one)"
    )
    p.add_argument(
        "--detector", action="append",
        help="detector plugin, repeatable: one row each (default: the kind's colour detector, "
        "color or h2r_color; dnn: the kind's shipped one-stage model unless --model; "
        "frcnn_onnx: --frcnn-model)",
    )
    p.add_argument("--model", help="model file for the dnn detector (.onnx)")
    p.add_argument("--frcnn-model", help="model file for the frcnn_onnx detector (.onnx)")
    p.add_argument("--split", default="test", choices=("test", "train", "all"))
    p.add_argument("--json", help="write the figures to this JSON file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_eval_detector)

    p = sub.add_parser(
        "calibrate",
        help="DLT-calibrate the giver's wrist camera on a rendered 3D target; write YAML",
    )
    p.add_argument("scenario", help="scenario YAML file (its giver camera values are used)")
    p.add_argument("--out", default="calibration.yaml", help="calibration file to write")
    add_set(p)
    p.set_defaults(func=cmd_calibrate)
    add_train_parser(sub)


# -------------------------------------------------------------------------------- train


def cmd_train_detector(args: argparse.Namespace) -> int:
    """Train a detector (needs the learn extra); writes MODEL.onnx and its card MODEL.json."""
    from fsm_handover.perception.train_detector import TrainConfig, train, write_card

    cfg = TrainConfig(
        arch=args.arch,
        epochs=_positive_int(args.epochs, "--epochs"),
        batch=_positive_int(args.batch, "--batch"),
        width=_positive_int(args.width, "--width"),
        seed=int(args.seed),
        threads=_positive_int(args.threads, "--threads"),
        eval_every=_positive_int(args.eval_every, "--eval-every"),
        max_minutes=None if args.minutes is None else _positive_float(args.minutes, "--minutes"),
        classes=_common_classes([*args.datasets, *(args.val or [])]),
        input_wh=None if args.input is None else _size_wh(args.input, "--input"),
        lr=_positive_float(args.lr, "--lr"),
        init=args.init,
    )
    out = Path(args.out)
    log_path = out.with_suffix(".log.jsonl")
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w", encoding="utf-8") as log_f:

        def log(line: str) -> None:
            print(line, flush=True)
            if line.startswith("{"):
                log_f.write(line + "\n")
                log_f.flush()

        summary = train(args.datasets, out, cfg, val_datasets=args.val or None, log=log)
    card = write_card(out, summary)
    print(f"wrote {out} and its card {card}; curve in {log_path}; weights (for --init) in "
          f"{out.with_suffix('.pt')}")
    return EXIT_OK


def _common_classes(roots: list[str]) -> tuple[str, ...]:
    """The classes every dataset in ``roots`` lists (ConfigError naming one that differs)."""
    from fsm_handover.perception.dataset import dataset_classes

    classes: tuple[str, ...] | None = None
    for d in roots:
        if not Path(d, "train.txt").is_file():
            raise ConfigError("not a dataset written by 'fsm-handover dataset'", file=str(d))
        these = dataset_classes(d)
        if classes is None:
            classes = these
        elif these != classes:
            raise ConfigError(f"its classes {list(these)} differ from {list(classes)} of "
                              f"{roots[0]}", file=str(Path(d, "classes.txt")))
    assert classes is not None
    return classes


def _size_wh(text: str, flag: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"expected WIDTHxHEIGHT, e.g. 256x192, found {text!r}",
                          key=flag) from None
    return w, h


def add_train_parser(sub: argparse._SubParsersAction) -> None:
    """The ``train-detector`` subcommand."""
    p = sub.add_parser(
        "train-detector",
        help="train a one-stage (yolo) or two-stage (frcnn) detector, export ONNX (learn extra)",
    )
    p.add_argument("datasets", nargs="+", help="dataset folders (their train splits)")
    p.add_argument("--arch", choices=("yolo", "frcnn"), default="yolo")
    p.add_argument("--out", required=True, help="model file to write (.onnx)")
    p.add_argument("--val", nargs="*", help="validation datasets (their test splits; default: "
                   "the training datasets')")
    p.add_argument("--epochs", default="30")
    p.add_argument("--batch", default="16")
    p.add_argument("--width", default="16", help="yolo: channels of the first stage")
    p.add_argument("--seed", default="0")
    p.add_argument("--threads", default="1", help="torch threads (default 1)")
    p.add_argument("--eval-every", default="2", help="epochs between validation mAPs")
    p.add_argument("--input", help="network input WIDTHxHEIGHT [px], multiples of 32 "
                   "(default: yolo 384x288, frcnn 320x240)")
    p.add_argument("--minutes", help="wall-time budget: the schedule ends and training stops "
                   "when it is spent, if before --epochs")
    p.add_argument("--lr", default="0.002", help="peak learning rate (AdamW, cosine schedule)")
    p.add_argument("--init", help="start from this checkpoint (MODEL.pt, written beside "
                   "every trained MODEL.onnx) instead of from scratch")
    p.set_defaults(func=cmd_train_detector)
