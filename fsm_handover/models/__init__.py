"""The shipped learned models (detectors as ONNX, the PPO reach policy as numpy weights), each
with its model card beside it; :func:`path` finds one inside the installed package."""

from __future__ import annotations

from pathlib import Path

DIR = Path(__file__).resolve().parent


def path(name: str) -> Path:
    """The path of the shipped model file ``name`` (it may not exist: callers check)."""
    return DIR / name
