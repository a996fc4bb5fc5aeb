"""Perception subcommands of the ``fsm-handover`` CLI (dataset, eval-detector, calibrate)."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def add_parsers(sub: argparse._SubParsersAction, add_set: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add the perception subcommands to the CLI's subparsers."""
