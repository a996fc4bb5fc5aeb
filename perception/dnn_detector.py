"""A YOLO detector run through OpenCV DNN.

Model formats:

- **ONNX** (``model_path`` ends in ``.onnx``, ``config_path`` None): read with
  ``cv2.dnn.readNetFromONNX``. This is the format to use with OpenCV 5.x.
- **Darknet** (``.weights`` + ``.cfg``, in either argument order): read with
  ``cv2.dnn.readNetFromDarknet`` where the installed OpenCV still has it (4.x). OpenCV 5
  dropped the Darknet importer; a clear error says so and asks for an ONNX export.

Pre-processing is a *letterbox*: the image is scaled by ``s = min(W_in / W, H_in / H)``
(aspect kept), centred on a ``W_in x H_in`` canvas of grey 114, scaled to [0, 1] and fed
as NCHW float32 in RGB order (set ``swap_rb=True`` for a BGR-trained network). A box
``x_in`` on the canvas maps back to the image by ``x = (x_in - pad_x) / s_x`` (the
half-pixel term of the resize's pixel-centre mapping, under 0.5 px, is ignored, as in the
YOLO reference code).

Output rows are ``[cx, cy, w, h, ...]`` (box centre and size, in input pixels or
normalised to [0, 1] of the input size) followed by one of three tails:

- ``"yolov4"``: ``[obj, p_1 .. p_C]``; score = ``obj * max_c p_c``. The row layout of the
  YOLOv3/v4/v5/v7 ONNX exports, shape (1, N, 5 + C) (a (1, 5 + C, N) output is transposed).
- ``"darknet"``: the same row, but the class columns already multiplied by the
  objectness, as OpenCV's Darknet region layer writes them; score = ``max_c p_c``;
  one (N_i, 5 + C) output per ``[yolo]`` layer, boxes normalised.
- ``"yolov8"``: ``[p_1 .. p_C]`` with no objectness (anchor-free YOLOv8/v11 heads);
  score = ``max_c p_c``; shape (1, 4 + C, N), transposed to rows.

``layout="auto"`` picks ``"darknet"`` for a Darknet model; for ONNX it is resolved in
``setup()`` from a dry forward pass: ``"yolov4"`` if the rows along the last axis have
5 + C values, else ``"yolov8"`` if the first (batch-less) axis has 4 + C channels; a
model whose output fits neither is refused, naming the class counts it would fit.
``box_units="auto"`` means normalised for Darknet models and input pixels for ONNX.

Non-maximum suppression runs per class with ``cv2.dnn.NMSBoxes``: a box is dropped when
its IoU with a higher-scored box of the same class exceeds ``nms_threshold``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover.errors import FsmHandoverError
from fsm_handover.plugins import register

from ._validate import check_fraction, check_rgb
from .detection import CLASSES, H2R_CLASSES, Detection

LAYOUTS = ("auto", "yolov4", "darknet", "yolov8")
BOX_UNITS = ("auto", "pixels", "normalized")
PAD_VALUE = 114


@dataclass(frozen=True)
class LetterboxInfo:
    """How an image was placed on the network canvas.

    ``scale_x``, ``scale_y``: resized size over original size (equal up to rounding);
    ``pad_x_px``, ``pad_y_px``: left and top padding [px] on the canvas.
    """

    scale_x: float
    scale_y: float
    pad_x_px: int
    pad_y_px: int

    def to_image(self, boxes_xyxy_in: np.ndarray) -> np.ndarray:
        """Map canvas boxes (N, 4) [px] back to the original image [px]."""
        b = np.asarray(boxes_xyxy_in, dtype=float).reshape(-1, 4).copy()
        b[:, [0, 2]] = (b[:, [0, 2]] - self.pad_x_px) / self.scale_x
        b[:, [1, 3]] = (b[:, [1, 3]] - self.pad_y_px) / self.scale_y
        return b


def letterbox(
    image: np.ndarray, size_wh: tuple[int, int], pad_value: int = PAD_VALUE
) -> tuple[np.ndarray, LetterboxInfo]:
    """Scale ``image`` (H, W, C) into a ``size_wh`` canvas keeping its aspect, centred, padded.

    Returns the canvas (same dtype) and the :class:`LetterboxInfo` to map boxes back.
    """
    import cv2

    h, w = image.shape[:2]
    W, H = int(size_wh[0]), int(size_wh[1])
    s = min(W / w, H / h)
    new_w, new_h = max(1, round(w * s)), max(1, round(h * s))
    resized = (
        image
        if (new_w, new_h) == (w, h)
        else cv2.resize(image, (new_w, new_h), interpolation=cv2.INTER_LINEAR)
    )
    pad_x, pad_y = (W - new_w) // 2, (H - new_h) // 2
    canvas = np.full((H, W) + image.shape[2:], pad_value, dtype=image.dtype)
    canvas[pad_y : pad_y + new_h, pad_x : pad_x + new_w] = resized
    return canvas, LetterboxInfo(new_w / w, new_h / h, pad_x, pad_y)


def _rows_for(output: np.ndarray, width: int, prefer_transposed: bool) -> np.ndarray | None:
    """The (N, width) rows of one batch-squeezed output, or None if no axis has ``width``."""
    a = np.asarray(output, dtype=float)
    if a.ndim == 1:
        a = a.reshape(1, -1)
    if a.ndim != 2:
        return None
    rows_ok, cols_ok = a.shape[1] == width, a.shape[0] == width
    if cols_ok and (prefer_transposed or not rows_ok):
        return a.T
    if rows_ok:
        return a
    return None


def _squeeze_batch(output: np.ndarray) -> np.ndarray:
    a = np.asarray(output)
    while a.ndim > 2 and a.shape[0] == 1:
        a = a[0]
    return a


def resolve_layout(outputs: Sequence[np.ndarray], num_classes: int, layout: str = "auto") -> str:
    """The concrete layout of ``outputs``: ``layout`` itself unless it is ``"auto"``.

    ``"auto"`` gives ``"yolov4"`` when every output has rows of 5 + C values along its last
    axis, else ``"yolov8"`` when every output has 4 + C channels along its first
    (batch-less) axis; anything else is refused as a class-count mismatch. Other
    orientations need an explicit ``layout``.
    """
    if layout not in LAYOUTS:
        raise FsmHandoverError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    arrays = [_squeeze_batch(o) for o in outputs]
    if not arrays:
        raise FsmHandoverError("the network returned no output")
    if layout != "auto":
        return layout
    if all(a.ndim == 2 and a.shape[1] == 5 + num_classes for a in arrays):
        return "yolov4"
    if all(a.ndim == 2 and a.shape[0] == 4 + num_classes for a in arrays):
        return "yolov8"
    raise _class_mismatch(arrays, num_classes, layout)


def decode_yolo(
    outputs: Sequence[np.ndarray],
    num_classes: int,
    *,
    layout: str = "auto",
    box_units: str = "pixels",
    input_size_wh: tuple[int, int] = (416, 416),
    conf_threshold: float = 0.25,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Decode raw YOLO outputs into canvas boxes, scores and class ids.

    ``outputs``: the network's output arrays (one or several, see the module docstring);
    ``layout``: one of :data:`LAYOUTS` (``"auto"``: see :func:`resolve_layout`);
    ``box_units``: ``"pixels"`` or ``"normalized"`` (of ``input_size_wh``).
    Returns ``boxes_xyxy`` (N, 4) [canvas px], ``scores`` (N,), ``class_ids`` (N,) int,
    keeping the rows whose score is at least ``conf_threshold``.
    """
    if layout not in LAYOUTS:
        raise FsmHandoverError(f"layout must be one of {LAYOUTS}, got {layout!r}")
    if box_units not in ("pixels", "normalized"):
        raise FsmHandoverError(f"box_units must be 'pixels' or 'normalized', got {box_units!r}")
    if num_classes < 1:
        raise FsmHandoverError(f"num_classes must be >= 1, got {num_classes}")
    arrays = [_squeeze_batch(o) for o in outputs]
    chosen = resolve_layout(arrays, num_classes, layout)
    width = 4 + num_classes if chosen == "yolov8" else 5 + num_classes
    rows_list = []
    for a in arrays:
        rows = _rows_for(a, width, prefer_transposed=(chosen == "yolov8"))
        if rows is None:
            raise _class_mismatch(arrays, num_classes, chosen)
        rows_list.append(rows)
    rows = np.concatenate(rows_list, axis=0).astype(float)
    if chosen == "yolov8":
        cls = rows[:, 4:]
        class_ids = np.argmax(cls, axis=1)
        scores = cls[np.arange(len(rows)), class_ids]
    else:
        cls = rows[:, 5:]
        class_ids = np.argmax(cls, axis=1)
        scores = cls[np.arange(len(rows)), class_ids]
        if chosen == "yolov4":
            scores = scores * rows[:, 4]
    keep = scores >= conf_threshold
    rows, scores, class_ids = rows[keep], scores[keep], class_ids[keep]
    cxcywh = rows[:, :4].copy()
    if box_units == "normalized":
        cxcywh[:, [0, 2]] *= input_size_wh[0]
        cxcywh[:, [1, 3]] *= input_size_wh[1]
    boxes = np.column_stack(
        [
            cxcywh[:, 0] - cxcywh[:, 2] / 2.0,
            cxcywh[:, 1] - cxcywh[:, 3] / 2.0,
            cxcywh[:, 0] + cxcywh[:, 2] / 2.0,
            cxcywh[:, 1] + cxcywh[:, 3] / 2.0,
        ]
    )
    return boxes.reshape(-1, 4), scores, class_ids.astype(int)


def _class_mismatch(arrays: list[np.ndarray], num_classes: int, layout: str) -> FsmHandoverError:
    shapes = [tuple(int(d) for d in a.shape) for a in arrays]
    fits = sorted({d for s in shapes for d in s[-2:]})
    options = ", ".join(f"{d} values: {d - 5} classes (yolov4) or {d - 4} (yolov8)" for d in fits)
    return FsmHandoverError(
        f"model output shape(s) {shapes} do not fit {num_classes} classes with layout "
        f"'{layout}': a row needs 5 + C = {5 + num_classes} values (yolov4/darknet) or "
        f"4 + C = {4 + num_classes} (yolov8); the output axes would give {options}. "
        "Check class_names against the model."
    )


def nms_per_class(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    class_ids: np.ndarray,
    conf_threshold: float,
    nms_threshold: float,
) -> np.ndarray:
    """Indices kept by per-class NMS (``cv2.dnn.NMSBoxes``), highest score first."""
    import cv2

    boxes = np.asarray(boxes_xyxy, dtype=float).reshape(-1, 4)
    scores = np.asarray(scores, dtype=float).reshape(-1)
    class_ids = np.asarray(class_ids).reshape(-1)
    kept: list[int] = []
    for c in np.unique(class_ids):
        idx = np.flatnonzero(class_ids == c)
        xywh = [
            [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])] for b in boxes[idx]
        ]
        sel = cv2.dnn.NMSBoxes(
            xywh, [float(s) for s in scores[idx]], float(conf_threshold), float(nms_threshold)
        )
        kept.extend(int(idx[i]) for i in np.asarray(sel, dtype=int).reshape(-1))
    kept.sort(key=lambda i: (-scores[i], i))
    return np.asarray(kept, dtype=int)


@register("detector", "dnn")
class DnnDetector:
    """YOLO through OpenCV DNN (see the module docstring for formats and layouts).

    ``model_path``: ``.onnx`` file, or Darknet ``.weights`` (with ``config_path`` the
    ``.cfg``); ``class_names``: the labels in the model's class order;
    ``input_size``: network input side [px] (int) or ``(width, height)``;
    ``conf_threshold``: minimum score kept; ``nms_threshold``: IoU above which a
    lower-scored box of the same class is suppressed; ``layout`` / ``box_units``: see the
    module docstring; ``swap_rb``: feed BGR instead of RGB.
    """

    def __init__(
        self,
        model_path: str | os.PathLike[str],
        config_path: str | os.PathLike[str] | None = None,
        class_names: Sequence[str] = CLASSES,
        input_size: int | tuple[int, int] = 416,
        conf_threshold: float = 0.25,
        nms_threshold: float = 0.45,
        *,
        layout: str = "auto",
        box_units: str = "auto",
        swap_rb: bool = False,
    ) -> None:
        self.model_path = Path(model_path)
        self.config_path = None if config_path is None else Path(config_path)
        for label, p in (("model_path", self.model_path), ("config_path", self.config_path)):
            if p is not None and not p.is_file():
                raise FsmHandoverError(f"{label}: model file '{p}' does not exist or is not a file")
        suffixes = {self.model_path.suffix.lower()}
        if self.config_path is not None:
            suffixes.add(self.config_path.suffix.lower())
        if suffixes == {".onnx"}:
            self.format = "onnx"
        elif suffixes == {".weights", ".cfg"}:
            self.format = "darknet"
        else:
            raise FsmHandoverError(
                f"cannot tell the model format of '{self.model_path}'"
                + (f" with config '{self.config_path}'" if self.config_path else "")
                + ": expected an .onnx file alone, or a Darknet .weights + .cfg pair"
            )
        self.class_names = tuple(str(c) for c in class_names)
        if not self.class_names or len(set(self.class_names)) != len(self.class_names):
            raise FsmHandoverError(
                f"class_names must be non-empty and unique, got {list(class_names)}"
            )
        if isinstance(input_size, int):
            size = (input_size, input_size)
        else:
            size = tuple(int(v) for v in input_size)
        if len(size) != 2 or min(size) < 1:
            raise FsmHandoverError(
                f"input_size must be a side or (width, height), got {input_size}"
            )
        self.input_size_wh: tuple[int, int] = (int(size[0]), int(size[1]))
        self.conf_threshold = check_fraction(conf_threshold, "conf_threshold")
        self.nms_threshold = check_fraction(nms_threshold, "nms_threshold")
        if layout not in LAYOUTS:
            raise FsmHandoverError(f"layout must be one of {LAYOUTS}, got {layout!r}")
        if box_units not in BOX_UNITS:
            raise FsmHandoverError(f"box_units must be one of {BOX_UNITS}, got {box_units!r}")
        if layout == "auto" and self.format == "darknet":
            layout = "darknet"
        if box_units == "auto":
            box_units = "normalized" if self.format == "darknet" else "pixels"
        self.layout = layout
        self.box_units = box_units
        self.swap_rb = bool(swap_rb)
        self._net: Any = None
        self._out_names: list[str] = []

    def setup(self) -> None:
        """Load the network and check, with one forward pass, that its output fits the classes."""
        import cv2

        try:
            if self.format == "onnx":
                net = cv2.dnn.readNetFromONNX(str(self.model_path))
            else:
                if not hasattr(cv2.dnn, "readNetFromDarknet"):
                    raise FsmHandoverError(
                        f"OpenCV {cv2.__version__} has no Darknet importer; cannot read "
                        f"'{self.model_path}' + '{self.config_path}'. Export the model to ONNX."
                    )
                paths = [self.model_path, self.config_path]
                cfg = next(p for p in paths if p is not None and p.suffix.lower() == ".cfg")
                weights = next(p for p in paths if p is not None and p.suffix.lower() == ".weights")
                net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
        except cv2.error as exc:
            raise FsmHandoverError(
                f"OpenCV DNN could not read the model '{self.model_path}': {exc}"
            ) from exc
        if net is None or (hasattr(net, "empty") and net.empty()):
            raise FsmHandoverError(f"OpenCV DNN read an empty network from '{self.model_path}'")
        out_names = list(net.getUnconnectedOutLayersNames())
        W, H = self.input_size_wh
        outputs = self._forward(np.zeros((1, 3, H, W), dtype=np.float32), net, out_names)
        try:
            layout = resolve_layout(outputs, len(self.class_names), self.layout)
            decode_yolo(
                outputs,
                len(self.class_names),
                layout=layout,
                box_units=self.box_units,
                input_size_wh=self.input_size_wh,
                conf_threshold=1.1,
            )
        except FsmHandoverError as exc:
            raise FsmHandoverError(f"model '{self.model_path}': {exc}") from exc
        self._net, self._out_names, self.layout = net, out_names, layout

    def _forward(self, blob: np.ndarray, net: Any, out_names: list[str]) -> list[np.ndarray]:
        import cv2

        try:
            net.setInput(blob)
            outs = net.forward(out_names) if out_names else net.forward()
        except cv2.error as exc:
            raise FsmHandoverError(
                f"forward pass of '{self.model_path}' failed on input {blob.shape}: {exc}"
            ) from exc
        if isinstance(outs, np.ndarray):
            return [outs]
        return [np.asarray(o) for o in outs]

    def blob(self, rgb: np.ndarray) -> tuple[np.ndarray, LetterboxInfo]:
        """The NCHW float32 input for ``rgb`` and its letterbox placement."""
        canvas, info = letterbox(check_rgb(rgb), self.input_size_wh)
        if self.swap_rb:
            canvas = canvas[:, :, ::-1]
        blob = np.ascontiguousarray(canvas.transpose(2, 0, 1)[None], dtype=np.float32) / 255.0
        return blob, info

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """Detections in ``rgb`` (uint8 (H, W, 3)), highest score first, boxes clipped to it."""
        if self._net is None:
            raise FsmHandoverError("DnnDetector.detect called before setup()")
        blob, info = self.blob(rgb)
        boxes, scores, class_ids = decode_yolo(
            self._forward(blob, self._net, self._out_names),
            len(self.class_names),
            layout=self.layout,
            box_units=self.box_units,
            input_size_wh=self.input_size_wh,
            conf_threshold=self.conf_threshold,
        )
        if len(scores) == 0:
            return []
        boxes = info.to_image(boxes)
        h, w = rgb.shape[:2]
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0.0, float(w))
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0.0, float(h))
        keep = nms_per_class(boxes, scores, class_ids, self.conf_threshold, self.nms_threshold)
        return [
            Detection(self.class_names[class_ids[i]], boxes[i], float(np.clip(scores[i], 0.0, 1.0)))
            for i in keep
        ]


# ---------------------------------------------------------------------------------- shipped

SHIPPED_MODELS = {"shaft_r2r": "shaft_r2r_yolo.onnx", "h2r": "h2r_yolo.onnx"}
"""The shipped one-stage model of each scenario kind, in :mod:`fsm_handover.models`."""

DEFAULT_SCORE = 0.5
"""The score threshold of a model whose card states none."""

KIND_CLASSES = {"shaft_r2r": tuple(CLASSES), "h2r": H2R_CLASSES}
"""The detector classes of each scenario kind, in model order."""


def kind_of_classes(classes: Sequence[str]) -> str:
    """The scenario kind whose detector has ``classes`` (ConfigError if none has)."""
    from fsm_handover.errors import ConfigError

    for kind, names in KIND_CLASSES.items():
        if tuple(classes) == names:
            return kind
    raise ConfigError(f"no scenario kind detects the classes {list(classes)} (known: "
                      f"{ {k: list(v) for k, v in KIND_CLASSES.items()} })",
                      key="classes.txt")


def shipped_model(kind: str) -> Path:
    """The path of the shipped detector of scenario ``kind`` (ConfigError if it has none)."""
    from fsm_handover.errors import ConfigError
    from fsm_handover.models import path

    if kind not in SHIPPED_MODELS:
        raise ConfigError(
            f"no shipped dnn detector for the kind '{kind}' (shipped: {sorted(SHIPPED_MODELS)}); "
            "give perception.detector.model_path",
            key="perception.detector.model_path",
        )
    return path(SHIPPED_MODELS[kind])


def model_card(model_path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The model card ``MODEL.json`` beside ``MODEL.onnx`` (None if there is none)."""
    import json

    from fsm_handover.errors import ConfigError

    card = Path(model_path).with_suffix(".json")
    if not card.is_file():
        return None
    try:
        data = json.loads(card.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"not a readable model card: {exc}", file=str(card)) from None
    if not isinstance(data, dict):
        raise ConfigError("a model card must be a JSON object", file=str(card))
    return data


def learned_detector(
    model_path: str | os.PathLike[str] | None,
    kind: str = "shaft_r2r",
    class_names: Sequence[str] = CLASSES,
    *,
    key: str = "perception.detector.model_path",
    **kwargs: Any,
) -> DnnDetector:
    """A set-up :class:`DnnDetector` for ``model_path`` (default: the shipped model of
    ``kind``), with the input size of its model card when it has one.

    ``conf_threshold=None``: the card's ``score_threshold`` (the operating point chosen on
    validation images, ``benchmarks/detector_threshold.py``), else :data:`DEFAULT_SCORE`.

    Bad input raises :class:`~fsm_handover.errors.ConfigError` naming the file: a missing
    file, a card whose classes are not ``class_names``, a network whose output does not
    fit ``len(class_names)`` classes.
    """
    from fsm_handover.errors import ConfigError

    path = Path(model_path) if model_path else shipped_model(kind)
    if not path.is_file():
        raise ConfigError("model file does not exist", file=str(path), key=key)
    card = model_card(path)
    names = tuple(class_names)
    if card is not None:
        card_classes = tuple(card.get("classes", ()))
        if card_classes != names:
            raise ConfigError(
                f"the model's {len(card_classes)} classes {list(card_classes)} (its card) do "
                f"not fit the scenario's {len(names)} classes {list(names)}",
                file=str(path),
                key=key,
            )
        if "input_size_wh" in card:
            kwargs.setdefault("input_size", tuple(int(v) for v in card["input_size_wh"]))
    if "conf_threshold" in kwargs and kwargs["conf_threshold"] is None:  # the card's, else 0.5
        kwargs["conf_threshold"] = float((card or {}).get("score_threshold", DEFAULT_SCORE))
    try:
        det = DnnDetector(path, class_names=names, **kwargs)
        det.setup()
    except FsmHandoverError as exc:
        raise ConfigError(str(exc), file=str(path), key=key) from None
    return det
