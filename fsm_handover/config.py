"""Scenario configuration: YAML (``yaml.safe_load`` only) validated into typed dataclasses.

Every error is a :class:`~fsm_handover.errors.ConfigError` naming the file, the key path
(``robots.giver.base.xyz_m``), what was expected and what was found. Unknown keys are
refused with the nearest valid key suggested; enum and plugin names list the allowed values.
``--set key.path=value`` overrides are parsed as YAML and validated like the file.

Defaults are the numbers of the two papers (``shared/DESIGN.md``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

from fsm_handover import plugins
from fsm_handover.errors import ConfigError, PluginError

# ---------------------------------------------------------------------------- field helpers


def spec(
    default: Any = dataclasses.MISSING,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    plugin: str | None = None,
    doc: str = "",
) -> Any:
    """A dataclass field with validation metadata.

    ``lo``/``hi``: inclusive bounds (``lo_open`` makes the lower bound exclusive), applied to
    a number or to every element of a tuple; ``plugin``: the value must name a registered
    plugin of that kind.
    """
    meta = {"lo": lo, "hi": hi, "lo_open": lo_open, "plugin": plugin, "doc": doc}
    if isinstance(default, (list, dict)):
        raise TypeError("mutable defaults are not allowed; use a tuple")
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        return field(default_factory=lambda d=default: d, metadata=meta)
    return field(default=default, metadata=meta)


def vec(n: int) -> Any:
    """Type of a tuple of ``n`` floats."""
    return tuple[(float,) * n]  # type: ignore[misc]


# ---------------------------------------------------------------------------- schema


@dataclass(frozen=True)
class PoseCfg:
    """A pose: position [m] and roll-pitch-yaw [deg] (fixed axes x, y, z)."""

    xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy_deg: tuple[float, float, float] = spec((0.0, 0.0, 0.0), lo=-360.0, hi=360.0)


@dataclass(frozen=True)
class CameraCfg:
    """An eye-in-hand RGB-D camera rendered on demand."""

    width_px: int = spec(640, lo=16, hi=4096)
    height_px: int = spec(480, lo=16, hi=4096)
    hfov_deg: float = spec(69.0, lo=10.0, hi=150.0, doc="horizontal field of view")
    near_m: float = spec(0.05, lo=0.001, lo_open=True, hi=1.0)
    far_m: float = spec(3.0, lo=0.1, hi=100.0)
    rate_hz: float = spec(10.0, lo=0.0, lo_open=True, hi=1000.0)
    pixel_noise_std: float = spec(0.0, lo=0.0, hi=50.0, doc="Gaussian RGB noise [0-255 levels]")
    depth_noise_std_m: float = spec(0.0, lo=0.0, hi=0.1)


@dataclass(frozen=True)
class BackendCfg:
    """The physics backend (a kind may add its own keys)."""

    name: str = spec("pybullet", plugin="backend")
    gui: bool = False
    dt_s: float = spec(0.001, lo=1e-5, hi=0.01)


@dataclass(frozen=True)
class ObserverCfg:
    """Generalized-momentum observer (equations 1-6 of the robot-to-robot paper)."""

    name: str = spec("momentum", plugin="observer")
    K_o_per_s: float = spec(100.0, lo=0.0, lo_open=True, hi=10000.0)
    deadzone_N: float = spec(3.0, lo=0.0, hi=100.0)
    deadzone_Nm: float = spec(1.0, lo=0.0, hi=100.0)
    bias_s: float = spec(0.1, lo=0.0, hi=10.0, doc="start-up window for bias removal")


@dataclass(frozen=True)
class AdmittanceCfg:
    """Admittance M_a, D_a, K_a diagonals (translation [kg, Ns/m, N/m], rotation [kgm², ...])."""

    name: str = spec("qp", plugin="admittance")
    M_a: vec(6) = spec((15.0, 15.0, 15.0, 0.5, 0.5, 0.5), lo=0.0, lo_open=True)
    D_a: vec(6) = spec((30.0, 30.0, 30.0, 1.0, 1.0, 1.0), lo=0.0)
    K_a: vec(6) = spec((45.0, 45.0, 45.0, 1.5, 1.5, 1.5), lo=0.0)


QP_SOLVERS = ("daqp", "osqp", "quadprog", "proxqp", "clarabel", "cvxopt", "ecos", "highs")


@dataclass(frozen=True)
class IkCfg:
    """One-step QP closed-loop inverse kinematics."""

    name: str = spec("clik_qp", plugin="ik")
    solver: Literal[QP_SOLVERS] = "daqp"  # type: ignore[valid-type]
    gain_per_s: float = spec(10.0, lo=0.0, lo_open=True, hi=1000.0)
    damping: float = spec(1e-6, lo=0.0, hi=1.0)
    posture_weight: float = spec(1e-5, lo=0.0, hi=10.0)


@dataclass(frozen=True)
class ImpedanceCfg:
    """Joint impedance gains [Nm/rad], [Nms/rad]."""

    name: str = spec("joint_impedance", plugin="controller")
    kp: vec(7) = spec((600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0), lo=0.0)
    kd: vec(7) = spec((15.0, 15.0, 9.0, 15.0, 3.6, 3.0, 0.9), lo=0.0,
                      doc="stable at 1 kHz with a tick of latency")


@dataclass(frozen=True)
class ControllersCfg:
    """The per-robot control stack."""

    observer: ObserverCfg = spec(ObserverCfg())
    admittance: AdmittanceCfg = spec(AdmittanceCfg())
    ik: IkCfg = spec(IkCfg())
    impedance: ImpedanceCfg = spec(ImpedanceCfg())


@dataclass(frozen=True)
class FsmCfg:
    """State machine rates and limits."""

    rate_hz: float = spec(100.0, lo=1.0, hi=1000.0)
    max_chain: int = spec(32, lo=1, hi=10000)


@dataclass(frozen=True)
class DetectorCfg:
    """The shaft/bearing detector plugin (``dnn`` with an empty ``model_path``: the shipped
    one-stage model of the scenario's kind, sized by its model card)."""

    name: str = spec("color", plugin="detector")
    model_path: str = ""
    config_path: str = ""
    score_threshold: float | None = spec(
        None, lo=0.0, hi=1.0, doc="dnn: boxes scored this or more are kept; none: the model "
        "card's operating point (its score_threshold, chosen on validation images), else 0.5")


# ---------------------------------------------------------------------------- validation


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in typing.get_args(tp) if a is not type(None)]
        return f"{_type_name(inner[0])} or null"
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} {_type_name(args[0])}s"
    if dataclasses.is_dataclass(tp):
        return "a mapping"
    return {float: "number", int: "integer", bool: "boolean", str: "string"}.get(tp, str(tp))


def _found(value: Any) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{text} ({type(value).__name__})"


class _Ctx:
    def __init__(self, file: str | None) -> None:
        self.file = file

    def fail(self, key: str, msg: str) -> ConfigError:
        return ConfigError(msg, file=self.file, key=key or "<top level>")


def _check_range(ctx: _Ctx, key: str, value: float, meta: Mapping[str, Any]) -> None:
    lo, hi, lo_open = meta.get("lo"), meta.get("hi"), meta.get("lo_open")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        rel = ">" if lo_open else ">="
        bound = f"{rel} {lo:g}" + (f" and <= {hi:g}" if hi is not None else "")
        raise ctx.fail(key, f"expected a value {bound}, found {value!r}")
    if hi is not None and value > hi:
        bound = f"<= {hi:g}" + (f" and >= {lo:g}" if lo is not None else "")
        raise ctx.fail(key, f"expected a value {bound}, found {value!r}")


def _convert(ctx: _Ctx, key: str, tp: Any, value: Any, meta: Mapping[str, Any]) -> Any:
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        return _convert(ctx, key, inner[0], value, meta)
    if dataclasses.is_dataclass(tp):
        return _build_with_defaults(ctx, tp, value, key, None)
    if origin is Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ctx.fail(
                key, f"expected one of {', '.join(map(str, allowed))}; found {_found(value)}"
            )
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise ctx.fail(key, f"expected {_type_name(tp)}, found {_found(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            elem = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise ctx.fail(
                    key, f"expected {_type_name(tp)}, found {len(value)} items: {_found(value)}"
                )
            elem = list(args)
        return tuple(
            _convert(ctx, f"{key}[{i}]", t, v, meta)
            for i, (t, v) in enumerate(zip(elem, value, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            raise ctx.fail(key, f"expected true or false, found {_found(value)}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ctx.fail(key, f"expected an integer, found {_found(value)}")
        _check_range(ctx, key, value, meta)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ctx.fail(key, f"expected a number, found {_found(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ctx.fail(key, f"expected a finite number, found {value!r}")
        _check_range(ctx, key, value, meta)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ctx.fail(key, f"expected a string, found {_found(value)}")
        kind = meta.get("plugin")
        if kind:
            try:
                plugins.get(kind, value)
            except PluginError as exc:
                raise ctx.fail(key, exc.detail) from None
        return value
    raise TypeError(f"unsupported schema type {tp!r} at {key}")  # a bug in the schema


def validate(data: Any, *, cls: type, file: str | None = None) -> Any:
    """Validate a parsed mapping into the schema dataclass ``cls``."""
    ctx = _Ctx(file)
    if data is None:
        raise ctx.fail("", "the file is empty; expected a mapping of scenario keys")
    return _build_with_defaults(ctx, cls, data, "", None)


def _build_with_defaults(ctx: _Ctx, cls: type, data: Any, prefix: str, default: Any) -> Any:
    """Like :func:`_build` but nested sections missing keys inherit the field's default."""
    if not isinstance(data, Mapping):
        raise ctx.fail(prefix, f"expected a mapping, found {_found(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for k in data:
        if k not in fields:
            key = f"{prefix}.{k}" if prefix else str(k)
            near = difflib.get_close_matches(str(k), list(fields), n=1, cutoff=0.5)
            hint = f"; did you mean '{near[0]}'?" if near else ""
            raise ctx.fail(key, f"unknown key{hint} (valid keys: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        key = f"{prefix}.{name}" if prefix else name
        tp = hints[name]
        if default is not None:
            field_default = getattr(default, name)
        elif f.default_factory is not dataclasses.MISSING:
            field_default = f.default_factory()
        else:
            field_default = f.default
        if name in data:
            if dataclasses.is_dataclass(tp):
                kwargs[name] = _build_with_defaults(ctx, tp, data[name], key, field_default)
            else:
                kwargs[name] = _convert(ctx, key, tp, data[name], f.metadata)
        elif field_default is dataclasses.MISSING:
            raise ctx.fail(key, f"missing required key (expected {_type_name(tp)})")
        else:
            kwargs[name] = field_default
    return cls(**kwargs)


# ---------------------------------------------------------------------------- loading


def parse_override(text: str) -> tuple[str, Any]:
    """Split ``key.path=value`` and parse the value as YAML."""
    if "=" not in text:
        raise ConfigError(f"--set expects key.path=value, found {text!r}", key=text)
    key, _, raw = text.partition("=")
    import yaml  # imported where it is used: `import fsm_handover` stays light

    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"--set expects key.path=value, found {text!r}", key=key or text)
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"--set value {raw!r} is not valid YAML: {exc}", key=key) from None
    return key, value


def apply_overrides(data: Any, overrides: Iterable[str], *, file: str | None = None) -> Any:
    """Apply ``--set`` overrides to a parsed mapping (a copy is returned)."""
    overrides = list(overrides)
    if not overrides:
        return data
    if data is None:
        data = {}
    if not isinstance(data, Mapping):
        raise ConfigError(f"expected a mapping at the top level, found {_found(data)}", file=file)
    root = _deepcopy(data)
    for text in overrides:
        key, value = parse_override(text)
        node = root
        parts = key.split(".")
        for i, part in enumerate(parts[:-1]):
            nxt = node.get(part)
            if nxt is None:
                nxt = node[part] = {}
            elif not isinstance(nxt, dict):
                raise ConfigError(
                    f"--set {key}: '{'.'.join(parts[: i + 1])}' is {_found(nxt)}, not a mapping",
                    file=file,
                    key=key,
                )
            node = nxt
        node[parts[-1]] = value
    return root


def _deepcopy(data: Any) -> Any:
    if isinstance(data, Mapping):
        return {k: _deepcopy(v) for k, v in data.items()}
    if isinstance(data, list):
        return [_deepcopy(v) for v in data]
    return data


def read_yaml(path: str | Path) -> Any:
    """Parse a YAML file with ``yaml.safe_load``; errors name the file (and line)."""
    import yaml

    p = Path(path)
    if not p.exists():
        raise ConfigError("file not found", file=str(p))
    if p.is_dir():
        raise ConfigError("is a directory, expected a YAML file", file=str(p))
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read the file: {exc}", file=str(p)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError(f"not valid YAML{where}: {problem}", file=str(p)) from None
    if data is None:
        raise ConfigError("the file is empty; expected a mapping of scenario keys", file=str(p))
    if not isinstance(data, Mapping):
        raise ConfigError(
            f"expected a mapping of scenario keys at the top level, found {_found(data)}",
            file=str(p),
        )
    return data


def to_dict(cfg: Any) -> Any:
    """Plain-data (YAML/JSON-serialisable) form of a validated configuration."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, tuple):
        return [to_dict(v) for v in cfg]
    return cfg


def field_docs(cls: type, prefix: str = "", default: Any = None
               ) -> list[tuple[str, str, Any, str]]:
    """``(key path, type, default, doc)`` of every leaf key of the schema ``cls``; nested
    sections report the defaults their parent gives them (``default``: an instance)."""
    out: list[tuple[str, str, Any, str]] = []
    hints = typing.get_type_hints(cls)
    default = cls() if default is None else default
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = hints[f.name]
        value = getattr(default, f.name)
        if dataclasses.is_dataclass(tp):
            out.extend(field_docs(tp, key + ".", value))
        else:
            out.append((key, _type_name(tp), to_dict(value), f.metadata.get("doc", "")))
    return out
