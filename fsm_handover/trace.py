"""The trace: frozen records of transitions and sampled signals, written as JSON Lines.

Every line is one JSON object with a ``"type"`` of ``"transition"`` or ``"signal"``.
Floats are written with ``repr`` precision, so reading a trace back gives records equal to
the ones written (lossless round trip). Plots, timelines and metrics read records, never
log text.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np

SignalValue = float | int | bool | str | tuple


def _freeze(value: Any) -> Any:
    """Normalise a value to an immutable JSON-compatible form (tuples, floats, str)."""
    if isinstance(value, np.ndarray):
        return tuple(_freeze(v) for v in value.tolist())
    if isinstance(value, (list, tuple)):
        return tuple(_freeze(v) for v in value)
    if isinstance(value, Mapping):
        return tuple(sorted((str(k), _freeze(v)) for k, v in value.items()))
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if value is None or isinstance(value, str):
        return value
    raise TypeError(f"trace values must be numbers, strings, sequences or mappings, got {value!r}")


@dataclass(frozen=True)
class TransitionRecord:
    """One transition of one agent's machine.

    ``tick``: the machine's tick counter; ``t_s``: simulation time [s]; ``source`` and
    ``target``: dotted state paths; ``detail``: optional immutable extra data.
    """

    tick: int
    t_s: float
    agent: str
    source: str
    outcome: str
    target: str
    detail: Any = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "detail", _freeze(self.detail))


@dataclass(frozen=True)
class SignalRecord:
    """One sample of a named signal of one agent at simulation time ``t_s`` [s]."""

    t_s: float
    agent: str
    name: str
    value: SignalValue

    def __post_init__(self) -> None:
        object.__setattr__(self, "value", _freeze(self.value))


Record = TransitionRecord | SignalRecord


def _to_json(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return {"__float__": repr(value)}
    if isinstance(value, tuple):
        return [_to_json(v) for v in value]
    return value


def _from_json(value: Any) -> Any:
    if isinstance(value, dict) and set(value) == {"__float__"}:
        return float(value["__float__"])
    if isinstance(value, list):
        return tuple(_from_json(v) for v in value)
    return value


def record_to_dict(record: Record) -> dict[str, Any]:
    """The JSON object of one record (with its ``type``)."""
    kind = "transition" if isinstance(record, TransitionRecord) else "signal"
    return {"type": kind, **{k: _to_json(v) for k, v in asdict(record).items()}}


def record_from_dict(obj: Mapping[str, Any]) -> Record:
    """Inverse of :func:`record_to_dict`."""
    data = {k: _from_json(v) for k, v in obj.items() if k != "type"}
    kind = obj.get("type")
    if kind == "transition":
        return TransitionRecord(**data)
    if kind == "signal":
        return SignalRecord(**data)
    raise ValueError(f"unknown trace record type {kind!r}")


class TraceWriter:
    """Writes records as JSON Lines; usable as a machine listener (``writer(record)``)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] | None = self.path.open("w", encoding="utf-8")

    def __call__(self, record: Record) -> None:
        self.write(record)

    def write(self, record: Record) -> None:
        if self._fh is None:
            raise ValueError(f"trace {self.path} is closed")
        self._fh.write(json.dumps(record_to_dict(record), separators=(",", ":")) + "\n")

    def signal(self, t_s: float, agent: str, name: str, value: SignalValue) -> None:
        self.write(SignalRecord(t_s, agent, name, value))

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TraceRecorder:
    """Keeps records in memory; usable as a machine listener."""

    def __init__(self) -> None:
        self.records: list[Record] = []

    def __call__(self, record: Record) -> None:
        self.records.append(record)

    def signal(self, t_s: float, agent: str, name: str, value: SignalValue) -> None:
        self.records.append(SignalRecord(t_s, agent, name, value))

    @property
    def transitions(self) -> list[TransitionRecord]:
        return [r for r in self.records if isinstance(r, TransitionRecord)]


def write_trace(path: str | Path, records: Iterable[Record]) -> None:
    """Write ``records`` to ``path`` as JSON Lines."""
    with TraceWriter(path) as w:
        for r in records:
            w.write(r)


def iter_trace(path: str | Path) -> Iterator[Record]:
    """Records of a JSON Lines trace, in file order."""
    with Path(path).open(encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                yield record_from_dict(json.loads(line))
            except (ValueError, TypeError) as exc:
                raise ValueError(f"{path}:{lineno}: not a trace record: {exc}") from exc


def read_trace(path: str | Path) -> list[Record]:
    """All records of a JSON Lines trace."""
    return list(iter_trace(path))
