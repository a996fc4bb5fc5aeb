"""``fsm-handover train-detector``: train a detector on our datasets, export it to ONNX.

Two architectures (both trained from scratch: nothing is downloaded):

- ``yolo``: :class:`~.yolo_net.TinyYolo` (ours, BSD-3), exported with its decode as rows
  ``[cx, cy, w, h, obj, p_1 .. p_C]`` in input pixels, so that the ``dnn`` plugin
  (OpenCV DNN) runs it with no torch; a model card ``MODEL.json`` beside it holds the
  classes and the input size the plugin reads;
- ``frcnn``: torchvision's ``fasterrcnn_mobilenet_v3_large_320_fpn`` (BSD-3,
  ``weights=None, weights_backbone=None``), exported to ONNX and run by onnxruntime
  (:class:`~.frcnn_onnx.OnnxFasterRcnnDetector`, plugin ``frcnn_onnx``).

Images are letterboxed exactly as :func:`~.dnn_detector.letterbox` does at run time.
Training augments with random horizontal and vertical flips and a brightness/contrast
jitter. The learning rate warms up, then follows a cosine to 2 % of ``lr`` over the
planned steps or, with ``max_minutes``, over that wall time if it ends first (training then
stops at the step that spends it, within its epoch: that epoch's log line gives its
``steps``, and the card the epochs begun). Every ``eval_every`` epochs the model is scored
(VOC mAP@0.5, :mod:`.average_precision`) on the validation images and a JSON line is logged
(``MODEL.log.jsonl``): epoch, mean loss, mAP, wall time. The exported model is the last
epoch's; its torch weights are saved beside it as ``MODEL.pt`` (with the architecture,
width, classes and input size), and ``init`` (``--init MODEL.pt``) starts a training from
such a file instead of from scratch: fine-tuning a model on more data, or a lab's own
images, for the classes it was trained for (an exported ONNX cannot be a start: its batch
norms are folded into the convolutions). Needs the ``learn`` extra (torch, torchvision,
onnx; onnxruntime for frcnn). Wall-clock times here are for the log and the model card only.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsm_handover.errors import ConfigError

from .detection import CLASSES, Detection
from .dnn_detector import LetterboxInfo, decode_yolo, letterbox, nms_per_class

ARCHS = ("yolo", "frcnn")
YOLO_INPUT_WH = (384, 288)
FRCNN_INPUT_WH = (320, 240)


@dataclass
class TrainConfig:
    """Training options (see :func:`train`)."""

    arch: str = "yolo"
    epochs: int = 30
    batch: int = 16
    lr: float = 2e-3
    width: int = 16
    seed: int = 0
    threads: int = 1
    eval_every: int = 2
    max_val_images: int = 100
    max_minutes: float | None = None
    classes: tuple[str, ...] = CLASSES
    input_wh: tuple[int, int] | None = None
    """Network input (width, height) [px], multiples of 32 (default: the arch's)."""
    init: str | None = None
    """A checkpoint ``MODEL.pt`` written by an earlier training to start from."""


def _load(roots: Sequence[str | Path], split: str, size_wh, classes):
    """Letterboxed uint8 images (N, H, W, 3), per-image targets [class, cx, cy, w, h]
    [canvas px], the (letterbox info, original (W, H)) pairs and the original truths."""
    from .dataset import load_split

    imgs, targets, infos, truths = [], [], [], []
    for r in roots:
        for it in load_split(r, split):
            canvas, info = letterbox(it.load_rgb(), size_wh)
            t = []
            for d in it.truths:
                if d.class_name not in classes:
                    continue
                b = d.box_xyxy_px
                x0, x1 = b[0] * info.scale_x + info.pad_x_px, b[2] * info.scale_x + info.pad_x_px
                y0, y1 = b[1] * info.scale_y + info.pad_y_px, b[3] * info.scale_y + info.pad_y_px
                t.append([classes.index(d.class_name), (x0 + x1) / 2, (y0 + y1) / 2,
                          x1 - x0, y1 - y0])
            imgs.append(canvas)
            targets.append(np.asarray(t, dtype=np.float32).reshape(-1, 5))
            infos.append((info, it.load_rgb().shape[1::-1]))
            truths.append(list(it.truths))
    return np.stack(imgs) if imgs else np.zeros((0,)), targets, infos, truths


def _flip(batch, targets, size_wh, rng):
    """Random horizontal/vertical flips of a uint8 batch (B, H, W, 3) and its targets."""
    W, H = size_wh
    out_t = []
    for k in range(len(batch)):
        t = targets[k].copy()
        if rng.random() < 0.5:
            batch[k] = batch[k, :, ::-1]
            t[:, 1] = (W - 1) - t[:, 1]
        if rng.random() < 0.5:
            batch[k] = batch[k, ::-1, :]
            t[:, 2] = (H - 1) - t[:, 2]
        out_t.append(t)
    return batch, out_t


def _to_tensor(batch, rng, jitter: bool):
    import torch

    x = torch.from_numpy(np.ascontiguousarray(batch)).permute(0, 3, 1, 2).float() / 255.0
    if jitter:
        b = len(x)
        gain = torch.from_numpy(rng.uniform(0.75, 1.3, (b, 1, 1, 1)).astype(np.float32))
        bias = torch.from_numpy(rng.uniform(-0.08, 0.08, (b, 1, 1, 1)).astype(np.float32))
        x = ((x - 0.5) * gain + 0.5 + bias).clamp(0.0, 1.0)
    return x


def yolo_detections(rows: np.ndarray, info: LetterboxInfo, image_wh, classes, size_wh,
                    conf: float = 0.05, nms: float = 0.45) -> list[Detection]:
    """Detections of one image from the exported rows, as the ``dnn`` plugin decodes them."""
    boxes, scores, ids = decode_yolo([rows], len(classes), layout="yolov4", box_units="pixels",
                                     input_size_wh=size_wh, conf_threshold=conf)
    if len(scores) == 0:
        return []
    boxes = info.to_image(boxes)
    w, h = image_wh
    boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0.0, float(w))
    boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0.0, float(h))
    keep = nms_per_class(boxes, scores, ids, conf, nms)
    return [Detection(classes[ids[i]], boxes[i], float(min(scores[i], 1.0))) for i in keep]


def _evaluate(predict, imgs, infos, truths, classes, limit: int) -> float:
    """mAP@0.5 on up to ``limit`` evenly spaced validation images."""
    from .average_precision import mean_average_precision

    pick = np.unique(np.linspace(0, len(imgs) - 1, min(len(imgs), limit)).round().astype(int))
    dets = [predict(imgs[i], infos[i]) for i in pick]
    res = mean_average_precision(dets, [truths[i] for i in pick], classes, 0.5)
    return float(res.map)


def train(
    datasets: Sequence[str | Path],
    out: str | Path,
    cfg: TrainConfig,
    *,
    val_datasets: Sequence[str | Path] | None = None,
    log=print,
) -> dict:
    """Train ``cfg.arch`` on the train splits of ``datasets``, export to ``out`` (.onnx).

    Validation: the test splits of ``val_datasets`` (default: of ``datasets``). Returns
    the summary written into the model card.
    """
    try:
        import torch
    except ImportError:
        raise ConfigError(
            "training needs torch: pip install -e '.[learn]'", key="train-detector"
        ) from None
    if cfg.arch not in ARCHS:
        raise ConfigError(f"unknown arch {cfg.arch!r}; expected one of {list(ARCHS)}", key="--arch")
    out = Path(out)
    if out.suffix.lower() != ".onnx":
        raise ConfigError("the model file must end in .onnx", file=str(out), key="--out")
    torch.set_num_threads(int(cfg.threads))
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    classes = tuple(cfg.classes)
    size_wh = YOLO_INPUT_WH if cfg.arch == "yolo" else FRCNN_INPUT_WH
    if cfg.input_wh is not None:
        size_wh = (int(cfg.input_wh[0]), int(cfg.input_wh[1]))
        if min(size_wh) < 32 or size_wh[0] % 32 or size_wh[1] % 32:
            raise ConfigError(f"expected a width and height that are multiples of 32, got "
                              f"{size_wh[0]}x{size_wh[1]}", key="--input")
    # a checkpoint that does not fit is refused before the datasets load (minutes for large ones)
    start = None if cfg.init is None else _load_checkpoint(cfg.init, cfg.arch, cfg.width,
                                                           classes, size_wh)
    t0 = time.perf_counter()
    imgs, targets, _, _ = _load(datasets, "train", size_wh, classes)
    if len(targets) == 0:
        raise ConfigError("no training images", file=str(datasets[0]))
    v_imgs, _, v_infos, v_truths = _load(val_datasets or datasets, "test", size_wh, classes)
    log(f"loaded {len(targets)} training / {len(v_truths)} validation images "
        f"in {time.perf_counter() - t0:.0f} s")
    if cfg.arch == "yolo":
        from .yolo_net import TinyYolo, yolo_loss

        model = TinyYolo(len(classes), width=cfg.width)

        def step_loss(x, tgts):
            tt = [torch.from_numpy(t) for t in tgts]
            return yolo_loss(model, model(x), tt)

        def predict(img, info_wh):
            model.eval()
            with torch.no_grad():
                x = torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1)[None].float()
                rows = model(x / 255.0, export=True)[0].numpy()
            return yolo_detections(rows, info_wh[0], info_wh[1], classes, size_wh)
    else:
        model = _frcnn_model(len(classes), size_wh)

        def step_loss(x, tgts):
            tt = []
            for t in tgts:
                b = np.column_stack([t[:, 1] - t[:, 3] / 2, t[:, 2] - t[:, 4] / 2,
                                     t[:, 1] + t[:, 3] / 2, t[:, 2] + t[:, 4] / 2])
                tt.append({"boxes": torch.from_numpy(b.astype(np.float32)).reshape(-1, 4),
                           "labels": torch.from_numpy(t[:, 0].astype(np.int64) + 1)})
            parts = model(list(x), tt)
            loss = sum(parts.values())
            return loss * len(x), {k: float(v) for k, v in parts.items()}

        def predict(img, info_wh):
            model.eval()
            with torch.no_grad():
                x = torch.from_numpy(np.ascontiguousarray(img)).permute(2, 0, 1).float() / 255.0
                o = model([x])[0]
            return _frcnn_detections(o["boxes"].numpy(), o["scores"].numpy(),
                                     o["labels"].numpy(), info_wh[0], info_wh[1], classes)

    if start is not None:
        model.load_state_dict(start["state_dict"])
        log(f"starting from {cfg.init} ({start.get('epochs_total', '?')} epochs on "
            f"{start.get('train_images', '?')} images)")
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=5e-4)
    n = len(targets)
    steps_per_epoch = max(1, math.ceil(n / cfg.batch))
    total = steps_per_epoch * cfg.epochs
    warm = min(100, total // 10 + 1)
    budget_s = None if cfg.max_minutes is None else 60.0 * cfg.max_minutes
    curve = []
    t_train = time.perf_counter()
    step = 0
    epochs_done = 0

    def progress() -> float:
        p = step / total
        if budget_s is not None:
            p = max(p, (time.perf_counter() - t_train) / budget_s)
        return min(p, 1.0)

    for epoch in range(1, cfg.epochs + 1):
        if progress() >= 1.0:
            break
        model.train()
        order = rng.permutation(n)
        losses = []
        for k in range(steps_per_epoch):
            sel = order[k * cfg.batch : (k + 1) * cfg.batch]
            batch, tgts = _flip(imgs[sel].copy(), [targets[i] for i in sel], size_wh, rng)
            x = _to_tensor(batch, rng, jitter=True)
            loss, _parts = step_loss(x, tgts)
            factor = min(1.0, (step + 1) / warm) * (
                0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * progress()))
            )
            for g in opt.param_groups:
                g["lr"] = cfg.lr * factor
            opt.zero_grad()
            (loss / len(sel)).backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            step += 1
            losses.append(float(loss.detach()) / len(sel))
            if budget_s is not None and time.perf_counter() - t_train >= budget_s:
                break  # the budget is spent: stop within the epoch, not after it
        epochs_done = epoch
        last = epoch == cfg.epochs or progress() >= 1.0
        row = {"epoch": epoch, "loss": round(float(np.mean(losses)), 5),
               "lr": round(cfg.lr * factor, 6), "wall_s": round(time.perf_counter() - t_train, 1)}
        if len(losses) < steps_per_epoch:
            row["steps"] = len(losses)  # a partial last epoch: the budget ended it
        if epoch % cfg.eval_every == 0 or last:
            row["val_map50"] = round(
                _evaluate(predict, v_imgs, v_infos, v_truths, classes, cfg.max_val_images), 4
            )
        curve.append(row)
        log(json.dumps(row))
    wall = time.perf_counter() - t_train
    out.parent.mkdir(parents=True, exist_ok=True)
    model.eval()
    if cfg.arch == "yolo":
        _export_yolo(model, out, size_wh)
    else:
        _export_frcnn(model, out, size_wh)
    before = 0 if start is None else int(start.get("epochs_total", 0))
    torch.save({"arch": cfg.arch, "width": cfg.width, "classes": list(classes),
                "input_size_wh": list(size_wh), "epochs_total": before + epochs_done,
                "train_images": n, "state_dict": model.state_dict()},
               str(out.with_suffix(".pt")))
    return {
        "arch": cfg.arch,
        "classes": list(classes),
        "input_size_wh": list(size_wh),
        "epochs": epochs_done,
        "epochs_planned": cfg.epochs,
        "max_minutes": cfg.max_minutes,
        "batch": cfg.batch,
        "lr": cfg.lr,
        "width": cfg.width,
        "seed": cfg.seed,
        "threads": cfg.threads,
        "train_images": n,
        "train_wall_s": round(wall, 1),
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "curve": curve,
        "datasets": [str(d) for d in datasets],
        **({} if start is None else {"init": str(cfg.init), "epochs_before_init": before}),
    }


def _load_checkpoint(path: str | Path, arch: str, width: int, classes: tuple[str, ...],
                     size_wh: tuple[int, int]) -> dict:
    """A checkpoint written by :func:`train`, checked against this training's model (a
    ConfigError naming the file and what differs)."""
    import torch

    path = Path(path)
    if not path.is_file():
        raise ConfigError("no such checkpoint", file=str(path), key="--init")
    try:
        ck = torch.load(str(path), map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is the same user error
        raise ConfigError(f"not a checkpoint written by train-detector ({exc})",
                          file=str(path), key="--init") from None
    if not isinstance(ck, dict) or "state_dict" not in ck:
        raise ConfigError("not a checkpoint written by train-detector", file=str(path),
                          key="--init")
    want = {"arch": arch, "classes": list(classes), "input_size_wh": list(size_wh)}
    if arch == "yolo":
        want["width"] = width
    for key, value in want.items():
        if ck.get(key) != value:
            raise ConfigError(f"the checkpoint's {key} is {ck.get(key)!r}, this training's "
                              f"{value!r}", file=str(path), key="--init")
    return ck


def _export_yolo(model, out: Path, size_wh) -> None:
    import torch

    class Export(torch.nn.Module):
        def __init__(self, m):
            super().__init__()
            self.m = m

        def forward(self, x):
            return self.m(x, export=True)

    W, H = size_wh
    torch.onnx.export(
        Export(model).eval(), torch.zeros(1, 3, H, W), str(out), opset_version=12,
        input_names=["images"], output_names=["rows"], dynamo=False,
    )


def _frcnn_model(num_classes: int, size_wh):
    from torchvision.models.detection import fasterrcnn_mobilenet_v3_large_320_fpn

    return fasterrcnn_mobilenet_v3_large_320_fpn(
        weights=None, weights_backbone=None, num_classes=num_classes + 1,
        min_size=min(size_wh), max_size=max(size_wh), box_score_thresh=0.05,
    )


def _frcnn_detections(boxes, scores, labels, info, image_wh, classes) -> list[Detection]:
    if len(scores) == 0:
        return []
    b = info.to_image(np.asarray(boxes, dtype=float))
    w, h = image_wh
    b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0.0, float(w))
    b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0.0, float(h))
    out = []
    for box, s, lab in zip(b, scores, labels, strict=True):
        if 1 <= int(lab) <= len(classes):
            out.append(Detection(classes[int(lab) - 1], box, float(min(s, 1.0))))
    return out


def _export_frcnn(model, out: Path, size_wh) -> None:
    import torch

    W, H = size_wh
    torch.onnx.export(
        model, ([torch.zeros(3, H, W)],), str(out), opset_version=17,
        input_names=["image"], output_names=["boxes", "labels", "scores"], dynamo=False,
    )


def write_card(out: Path, summary: dict, extra: dict | None = None) -> Path:
    """The model card ``MODEL.json`` beside ``MODEL.onnx``."""
    card = {**summary, **(extra or {})}
    path = out.with_suffix(".json")
    path.write_text(json.dumps(card, indent=2) + "\n")
    return path
