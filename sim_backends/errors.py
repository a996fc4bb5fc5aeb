"""Errors raised by the simulation backends."""

from __future__ import annotations

from fsm_handover.errors import FsmHandoverError


class BackendError(FsmHandoverError):
    """A backend was asked for something it cannot do (unknown name, bad shape, closed)."""


class UnknownNameError(BackendError):
    """A body, link, robot or camera name is unknown; the message lists the valid names."""

    def __init__(self, kind: str, name: str, valid: list[str]) -> None:
        self.kind = kind
        self.name = name
        self.valid = sorted(valid)
        super().__init__(f"unknown {kind} '{name}'; valid: {', '.join(self.valid) or '(none)'}")
