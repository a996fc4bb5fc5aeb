"""Scenario kinds: each handover direction is a plugin of kind ``scenario``.

A scenario YAML names its ``kind:``; the kind brings its schema (frozen dataclasses with the
papers' defaults), how it builds the cell and the agents of one episode, and its judge. The
CLI, the episode loop (:func:`fsm_handover.runner.run_episode`), campaigns, traces, plots and
summaries are written once and serve every kind.

Built-in kinds: ``shaft_r2r`` (robot-to-robot shaft handover, two Pandas), ``r2h``
(robot-to-human, the same giver and a simulated person) and ``h2r``
(human-to-robot, UR3 + Allegro hand). A third-party kind subclasses :class:`ScenarioKind` and
registers it with ``fsm_handover.plugins.register("scenario", NAME)``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from fsm_handover import plugins
from fsm_handover.config import apply_overrides, read_yaml, validate
from fsm_handover.errors import ConfigError, PluginError


@dataclass
class Episode:
    """One built episode: the backend (the simulated cell), the agents and the kind's
    bookkeeping. The loop calls :meth:`start` once, :meth:`observe` after every physics
    step, :meth:`sample` at the signal rate and :meth:`finish` once; a kind overrides them.

    ``backend``: implements :class:`~fsm_handover.sim_backends.base.Backend` (``t_s``,
    ``dt_s``, ``step``, ``close``); ``agents``: the :class:`~fsm_handover.agent.Agent` of
    every robot (none of them holds the backend or the truth).
    """

    backend: Any
    agents: tuple[Any, ...]

    def start(self, rec: Any) -> None:
        """Record what the plots need at ``t = 0`` (e.g. thresholds)."""

    def observe(self, t_s: float) -> None:
        """Check the truth after every physics step (contacts, drops: nothing is missed)."""

    def sample(self, rec: Any, t_s: float) -> None:
        """Sample the truth monitor and the signals at the signal rate."""

    def cameras(self) -> list[Any]:
        """The cameras of the episode (the loop reads their ``render_s`` for ``profile_s``)."""
        return [a.ctx.camera for a in self.agents if getattr(a.ctx, "camera", None) is not None]

    def perception_hosts(self) -> list[tuple[Any, tuple[str, ...]]]:
        """``(object, attribute names)`` of the perception plugins (timed for ``profile_s``)."""
        return [(a.ctx.perception, ("detector", "grasp_estimator", "marker_tracker",
                                    "stability")) for a in self.agents]

    def finish(self, rec: Any, timed_out: bool) -> tuple[str, dict[str, Any]]:
        """The outcome judged from the simulator's truth and the kind's summary fields."""
        raise NotImplementedError


class ScenarioKind:
    """A scenario kind: ``schema``, :meth:`build`, the judge inside its :class:`Episode`.

    Subclasses set ``name`` and ``schema`` and implement :meth:`build` and
    :meth:`machines`; the rest has defaults.
    """

    name: ClassVar[str] = ""
    schema: ClassVar[type]
    # how long the loop keeps simulating after every machine has ended (the judge then sees
    # whether the object stays where it is) [s]
    settle_after_done_s: ClassVar[float] = 0.0
    # judged outcomes that an arm's fault never masks: a drop, a premature release or an
    # unsafe contact stays the episode's outcome even when a machine also ended in a fault
    safety_outcomes: ClassVar[tuple[str, ...]] = ()

    def normalize_overrides(self, overrides: list[str]) -> list[str]:
        """``--set`` / sweep values a kind spells differently (e.g. ``tilt_deg=random``)."""
        return overrides

    def build(self, sc: Any, seed: int) -> Episode:
        """The cell and the agents of one episode with ``seed``."""
        raise NotImplementedError

    def machines(self, sc: Any) -> dict[str, Any]:
        """Every agent's machine (for diagrams), by agent name."""
        raise NotImplementedError

    def describe(self, sc: Any) -> str:
        """One line about a valid scenario (for ``validate``)."""
        return f"seed {sc.seed}"

    def summary_lines(self, summary: Mapping[str, Any]) -> list[str]:
        """The kind's lines under the common summary line of ``run``."""
        return []

    def group_fields(self, key: str, value: str) -> dict[str, Any]:
        """Extra fields of one sweep group of a campaign (e.g. the paper's figure)."""
        return {}

    def campaign_fields(self, trials: list[dict[str, Any]]) -> dict[str, Any]:
        """The kind's extra figures of a group of trials."""
        return {}


def kinds() -> list[str]:
    """Names of the registered scenario kinds."""
    return plugins.names("scenario")


def get_kind(name: str, *, file: str | None = None) -> ScenarioKind:
    """The registered kind ``name``; a :class:`ConfigError` naming the key ``kind`` otherwise."""
    try:
        cls = plugins.get("scenario", name, key="kind", file=file)
    except PluginError as exc:
        raise ConfigError(f"unknown scenario kind {name!r}; known kinds: "
                          f"{', '.join(kinds())}", key="kind", file=file) from exc
    return cls()


def kind_of(sc: Any) -> ScenarioKind:
    """The kind of a validated scenario."""
    return get_kind(sc.kind)


def _kind_of_data(data: Any, file: str | None) -> ScenarioKind:
    """The kind a parsed scenario mapping names (``kind`` required)."""
    if not isinstance(data, Mapping) or "kind" not in data:
        raise ConfigError(f"missing required key (expected one of {', '.join(kinds())})",
                          key="kind", file=file)
    name = data["kind"]
    if not isinstance(name, str):
        raise ConfigError(f"expected one of {', '.join(kinds())}, found {name!r}", key="kind",
                          file=file)
    return get_kind(name, file=file)


def validate_scenario(data: Any, *, file: str | None = None) -> Any:
    """Validate a parsed scenario mapping into its kind's schema (``kind`` required)."""
    return validate(data, file=file, cls=_kind_of_data(data, file).schema)


def load_scenario(path: str | Path, overrides: Iterable[str] = ()) -> Any:
    """Read a scenario file, apply ``--set`` overrides, validate it into its kind's schema."""
    data = read_yaml(path)
    kind = _kind_of_data(data, str(path))
    data = apply_overrides(data, kind.normalize_overrides(list(overrides)), file=str(path))
    return validate_scenario(data, file=str(path))


def default_scenario(kind: str) -> Any:
    """The scenario of ``kind`` with every default."""
    return validate_scenario({"kind": kind})
