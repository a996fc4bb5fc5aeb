"""A torchvision Faster R-CNN exported to ONNX, run by onnxruntime (plugin ``frcnn_onnx``).

For the two-stage row of Table I (``eval-detector --detector frcnn_onnx --model M.onnx``):
the model written by ``fsm-handover train-detector --arch frcnn``. It takes one CHW float
image in [0, 1] letterboxed to its training size (read from the model card ``M.json``
beside it) and returns ``boxes`` (N, 4) [canvas px], ``labels`` (N,) (1-based class
ids: 0 is torchvision's background) and ``scores`` (N,). onnxruntime comes with the
``learn`` extra; the default install does not need this plugin.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from fsm_handover.errors import ConfigError
from fsm_handover.plugins import register

from ._validate import check_fraction, check_rgb
from .detection import Detection
from .dnn_detector import letterbox


@register("detector", "frcnn_onnx")
class OnnxFasterRcnnDetector:
    """``model_path``: the ``.onnx`` file (its card ``.json`` beside it gives ``classes`` and
    ``input_size_wh`` unless passed); ``conf_threshold``: minimum score kept."""

    def __init__(
        self,
        model_path: str | os.PathLike[str],
        class_names: Sequence[str] | None = None,
        input_size_wh: tuple[int, int] | None = None,
        conf_threshold: float = 0.05,
        threads: int = 1,
    ) -> None:
        self.model_path = Path(model_path)
        if not self.model_path.is_file():
            raise ConfigError("model file does not exist", file=str(self.model_path))
        card_path = self.model_path.with_suffix(".json")
        card: dict[str, Any] = {}
        if card_path.is_file():
            card = json.loads(card_path.read_text())
        names = class_names if class_names is not None else card.get("classes")
        size = input_size_wh if input_size_wh is not None else card.get("input_size_wh")
        if not names or not size:
            raise ConfigError(
                "needs class_names and input_size_wh, or a model card with 'classes' and "
                "'input_size_wh' beside the model",
                file=str(card_path),
            )
        self.class_names = tuple(str(c) for c in names)
        self.input_size_wh = (int(size[0]), int(size[1]))
        self.conf_threshold = check_fraction(conf_threshold, "conf_threshold")
        self.threads = int(threads)
        self._sess: Any = None

    def setup(self) -> None:
        """Open the onnxruntime session."""
        try:
            import onnxruntime as ort
        except ImportError:
            raise ConfigError(
                "the frcnn_onnx detector needs onnxruntime: pip install -e '.[learn]'"
            ) from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self.threads
        opts.inter_op_num_threads = 1
        self._sess = ort.InferenceSession(
            str(self.model_path), opts, providers=["CPUExecutionProvider"]
        )
        self._input = self._sess.get_inputs()[0].name

    def detect(self, rgb: np.ndarray) -> list[Detection]:
        """Detections in ``rgb`` (uint8 (H, W, 3)), highest score first."""
        img = check_rgb(rgb)
        canvas, info = letterbox(img, self.input_size_wh)
        x = np.ascontiguousarray(canvas.transpose(2, 0, 1), dtype=np.float32) / 255.0
        boxes, labels, scores = self._sess.run(None, {self._input: x})
        h, w = img.shape[:2]
        b = info.to_image(np.asarray(boxes, dtype=float))
        b[:, [0, 2]] = np.clip(b[:, [0, 2]], 0.0, float(w))
        b[:, [1, 3]] = np.clip(b[:, [1, 3]], 0.0, float(h))
        out = []
        for k in np.argsort(-np.asarray(scores), kind="stable"):
            s, lab = float(scores[k]), int(labels[k])
            if s >= self.conf_threshold and 1 <= lab <= len(self.class_names):
                out.append(Detection(self.class_names[lab - 1], b[k], min(s, 1.0)))
        return out
