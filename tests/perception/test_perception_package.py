"""Tests of the perception package surface: exports, registration, cheap import."""

import subprocess
import sys

import fsm_handover.perception as perception
from fsm_handover import plugins


def test_public_names_are_exported():
    """Every name in __all__ exists in the package."""
    missing = [n for n in perception.__all__ if not hasattr(perception, n)]
    assert missing == []


def test_import_registers_detectors_without_loading_opencv():
    """A fresh import registers "color", "dnn", "frcnn_onnx", "h2r_color" and "oracle" and
    imports neither cv2, yaml, pybullet nor onnxruntime."""
    code = (
        "import sys, fsm_handover.perception, fsm_handover.plugins as p;"
        "print(sorted(p._REGISTRY['detector']), 'cv2' in sys.modules, 'yaml' in sys.modules,"
        " 'pybullet' in sys.modules, 'onnxruntime' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["['color',", "'dnn',", "'frcnn_onnx',", "'h2r_color',",
                                  "'oracle']", "False", "False", "False", "False"]
    assert plugins.get("detector", "dnn") is perception.DnnDetector
