"""Hierarchical state machines on simulation time.

A machine is data: a list of states, a transition table ``{(state, outcome): target}``, an
initial state and a set of final states. The table is validated when the machine is built
(:class:`~fsm_handover.errors.InvalidDefinition`), drives :meth:`StateMachine.tick`, and
renders the diagram (:mod:`fsm_handover.diagram`).

Semantics
---------
- A :class:`State` declares its outcomes. ``on_enter(ctx)`` runs on each fresh entry,
  ``step(ctx)`` returns an outcome or ``None`` (still running; it must not block), and
  ``on_exit(ctx, outcome)`` runs when the state is left, also when an enclosing composite
  state is pre-empted. A state with ``timeout_s`` yields the outcome ``"timeout"`` once
  ``ctx.t_s - t_entered_s >= timeout_s`` (simulation time only).
- A :class:`CompositeState` holds a nested machine. Entry runs parent then child, exit child
  then parent. When the nested machine reaches one of its final states ``F``, the composite
  yields outcome ``F``. A leaf outcome the child table does not map bubbles up: it becomes
  an outcome of the composite, looked up in the parent's table. Paths are dotted
  (``grasp.close``).
- A table value is a target name, or a sequence of :class:`Branch` (target, guard, action):
  the first branch whose guard holds is taken; when none holds the state stays active and is
  stepped again on the next tick. Guards are pure predicates of the context; actions run
  between the source's exit and the target's entry.
- :meth:`StateMachine.tick` checks timeouts (outermost first), steps the active leaf and
  performs the resulting transitions; a newly entered state is stepped in the same tick
  (run to completion) until a state returns ``None`` or a final state is reached. More than
  ``max_chain`` transitions in one tick raises :class:`TransitionChainExceeded`.
- Listeners receive a frozen :class:`~fsm_handover.trace.TransitionRecord` for every
  transition, including the entry into a final state.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from fsm_handover.errors import InvalidDefinition, TransitionChainExceeded, UndeclaredOutcome
from fsm_handover.trace import TransitionRecord

TIMEOUT = "timeout"


class Context(Protocol):
    """What a machine needs of its context: the simulation clock."""

    t_s: float


class State:
    """A leaf state: small class with declared outcomes and a non-blocking ``step``.

    Subclasses set ``outcomes`` (class attribute or constructor argument) and override
    :meth:`on_enter`, :meth:`step` and :meth:`on_exit`.

    Args:
        name: unique name of the state inside its machine.
        outcomes: the outcomes ``step`` may return (``"timeout"`` is added when
            ``timeout_s`` is set).
        timeout_s: optional timeout [s] on the simulation clock, measured from entry.
    """

    outcomes: tuple[str, ...] = ()

    def __init__(
        self,
        name: str,
        *,
        outcomes: Iterable[str] | None = None,
        timeout_s: float | None = None,
        initial: bool = False,
    ) -> None:
        if not isinstance(name, str) or not name or "." in name:
            raise InvalidDefinition(
                f"state name must be a non-empty string without '.', got {name!r}"
            )
        if timeout_s is not None and not timeout_s > 0:
            raise InvalidDefinition(f"state '{name}': timeout_s must be > 0, got {timeout_s!r}")
        self.name = name
        if outcomes is not None:
            self.outcomes = tuple(outcomes)
        self.timeout_s = timeout_s
        self.initial = initial
        self.t_entered_s = 0.0

    @property
    def declared_outcomes(self) -> tuple[str, ...]:
        """All outcomes of this state, ``"timeout"`` included when a timeout is set."""
        outs = tuple(self.outcomes)
        if self.timeout_s is not None and TIMEOUT not in outs:
            outs = (*outs, TIMEOUT)
        return outs

    def on_enter(self, ctx: Any) -> None:  # noqa: B027 - optional hook
        """Called on each fresh entry."""

    def step(self, ctx: Any) -> str | None:
        """One non-blocking step: an outcome, or ``None`` while still running."""
        return None

    def on_exit(self, ctx: Any, outcome: str) -> None:  # noqa: B027 - optional hook
        """Called when the state is left with ``outcome`` (also when pre-empted)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


@dataclass(frozen=True)
class Branch:
    """One guarded branch of a transition.

    ``guard(ctx) -> bool`` must be a pure predicate; ``action(ctx, record)`` runs between
    the source's exit and the target's entry.
    """

    target: str
    guard: Callable[[Any], bool] | None = None
    action: Callable[[Any, TransitionRecord], None] | None = None


Target = str | Branch | Sequence[Branch]


class CompositeState(State):
    """A state holding a nested :class:`StateMachine`.

    Its outcomes are the nested machine's final states plus the leaf outcomes the nested
    table leaves unmapped (they bubble up to the parent's table).
    """

    def __init__(
        self,
        name: str,
        machine: StateMachine,
        *,
        timeout_s: float | None = None,
        initial: bool = False,
    ) -> None:
        if not isinstance(machine, StateMachine):
            raise InvalidDefinition(f"composite state '{name}': expected a StateMachine")
        super().__init__(name, outcomes=machine.exit_outcomes, timeout_s=timeout_s, initial=initial)
        self.machine = machine

    def step(self, ctx: Any) -> str | None:  # pragma: no cover - the machine steps children
        raise InvalidDefinition(f"composite state '{self.name}' is stepped by its machine")


class StateMachine:
    """A (possibly nested) state machine built from a validated transition table.

    Args:
        states: the states of this level (names must be unique).
        transitions: ``{(state_name, outcome): target}``; a target is a state name, a final
            state name, a :class:`Branch` or a sequence of branches.
        initial: name of the initial state (alternatively flag exactly one state with
            ``initial=True``).
        final: names of the final states (plain names, not :class:`State` objects).
        name: the machine's name (the agent's name for a top-level machine).
        max_chain: most transitions allowed in one tick.
        nested: a nested machine may leave leaf outcomes unmapped (they bubble up); a
            top-level machine may not.
    """

    def __init__(
        self,
        states: Sequence[State],
        transitions: Mapping[tuple[str, str], Target],
        *,
        initial: str | None = None,
        final: Iterable[str] = ("done",),
        name: str = "machine",
        max_chain: int = 32,
        nested: bool = False,
    ) -> None:
        self.name = name
        self.max_chain = int(max_chain)
        if self.max_chain < 1:
            raise InvalidDefinition(f"machine '{name}': max_chain must be >= 1, got {max_chain}")
        self.nested = nested
        self.final = tuple(final)
        self.states: dict[str, State] = {}
        for s in states:
            if not isinstance(s, State):
                raise InvalidDefinition(f"machine '{name}': {s!r} is not a State")
            if s.name in self.states or s.name in self.final:
                raise InvalidDefinition(f"machine '{name}': duplicate state name '{s.name}'")
            self.states[s.name] = s
        if len(set(self.final)) != len(self.final):
            raise InvalidDefinition(f"machine '{name}': duplicate final state in {self.final}")
        self.initial = self._resolve_initial(initial)
        self.table: dict[tuple[str, str], tuple[Branch, ...]] = {
            key: self._branches(key, value) for key, value in transitions.items()
        }
        self.exit_outcomes = self._validate()
        # run-time state
        self.active: str | None = None
        self.outcome: str | None = None
        self.tick_count = 0
        self._listeners: list[Callable[[TransitionRecord], None]] = []
        self._agent = name
        self._prefix = ""
        self._chain = 0

    # ------------------------------------------------------------------ definition
    def _resolve_initial(self, initial: str | None) -> str:
        flagged = [s.name for s in self.states.values() if s.initial]
        designated = ([initial] if initial is not None else []) + flagged
        unique = sorted(set(designated))
        if not unique:
            raise InvalidDefinition(
                f"machine '{self.name}': missing initial state; pass initial= one of "
                f"{sorted(self.states)}"
            )
        if len(unique) > 1 or len(flagged) > 1:
            raise InvalidDefinition(
                f"machine '{self.name}': more than one initial state: {sorted(designated)}"
            )
        if unique[0] not in self.states:
            raise InvalidDefinition(
                f"machine '{self.name}': initial state '{unique[0]}' is not a state; "
                f"known: {sorted(self.states)}"
            )
        return unique[0]

    def _branches(self, key: tuple[str, str], value: Target) -> tuple[Branch, ...]:
        if isinstance(value, str):
            return (Branch(value),)
        if isinstance(value, Branch):
            return (value,)
        if isinstance(value, Sequence) and value and all(isinstance(b, Branch) for b in value):
            return tuple(value)
        raise InvalidDefinition(
            f"machine '{self.name}': transition {key} must map to a state name, a Branch or "
            f"a non-empty sequence of Branch, got {value!r}"
        )

    def _validate(self) -> tuple[str, ...]:
        names = set(self.states)
        targets_ok = names | set(self.final)
        for (src, outcome), branches in self.table.items():
            if src not in names:
                raise InvalidDefinition(
                    f"machine '{self.name}': transition ({src!r}, {outcome!r}) from unknown "
                    f"state '{src}'; known: {sorted(names)}"
                )
            if outcome not in self.states[src].declared_outcomes:
                raise InvalidDefinition(
                    f"machine '{self.name}': state '{src}' does not declare outcome "
                    f"'{outcome}'; declared: {list(self.states[src].declared_outcomes)}"
                )
            for b in branches:
                if b.target not in targets_ok:
                    raise InvalidDefinition(
                        f"machine '{self.name}': transition ({src!r}, {outcome!r}) -> unknown "
                        f"target '{b.target}'; known: {sorted(targets_ok)}"
                    )
        exits: list[str] = list(self.final)
        for s in self.states.values():
            outs = s.declared_outcomes
            if not outs:
                raise InvalidDefinition(
                    f"machine '{self.name}': non-final state '{s.name}' has no way out "
                    "(declares no outcome)"
                )
            for o in outs:
                if (s.name, o) not in self.table:
                    if not self.nested:
                        raise InvalidDefinition(
                            f"machine '{self.name}': unmapped outcome '{o}' of state "
                            f"'{s.name}'"
                        )
                    if o not in exits:
                        exits.append(o)
        # reachability from the initial state
        graph: dict[str, set[str]] = {n: set() for n in targets_ok}
        for (src, _), branches in self.table.items():
            graph[src].update(b.target for b in branches)
        seen = {self.initial}
        todo = [self.initial]
        while todo:
            for nxt in graph[todo.pop()]:
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        for n in self.states:
            if n not in seen:
                raise InvalidDefinition(
                    f"machine '{self.name}': state '{n}' is unreachable from '{self.initial}'"
                )
        # every state must be able to leave the machine (reach a final or bubble out)
        can_leave = set(self.final)
        for s in self.states.values():
            if any((s.name, o) not in self.table for o in s.declared_outcomes):
                can_leave.add(s.name)
        changed = True
        while changed:
            changed = False
            for n in self.states:
                if n not in can_leave and graph[n] & can_leave:
                    can_leave.add(n)
                    changed = True
        for n in self.states:
            if n not in can_leave:
                raise InvalidDefinition(
                    f"machine '{self.name}': non-final state '{n}' has no way out (no path to "
                    f"a final state {list(self.final)})"
                )
        return tuple(exits)

    # ------------------------------------------------------------------ listeners
    def add_listener(self, listener: Callable[[TransitionRecord], None]) -> None:
        """Register ``listener(record)`` for every transition of this machine and its children."""
        self._listeners.append(listener)

    def _bind(self, agent: str, prefix: str, listeners: list, root: StateMachine) -> None:
        self._agent = agent
        self._prefix = prefix
        self._listeners = listeners
        self._root = root
        for s in self.states.values():
            if isinstance(s, CompositeState):
                s.machine._bind(agent, f"{prefix}{s.name}.", listeners, root)

    # ------------------------------------------------------------------ run time
    @property
    def done(self) -> bool:
        """True once the machine has reached a final state."""
        return self.outcome is not None

    @property
    def active_path(self) -> str | None:
        """Dotted path of the active leaf (or the final state reached), ``None`` before start."""
        if self.outcome is not None:
            return f"{self._prefix}{self.outcome}"
        if self.active is None:
            return None
        s = self.states[self.active]
        if isinstance(s, CompositeState):
            return s.machine.active_path
        return f"{self._prefix}{s.name}"

    def start(self, ctx: Any, *, agent: str | None = None, at: str | None = None) -> None:
        """Enter the initial state (parent before child). Called by the first :meth:`tick`.

        ``at``: a dotted state path to start in instead (scripted tests, resuming); its
        composite ancestors are entered first, a composite target enters its initial child.
        """
        if agent is not None:
            self.name = agent
        self._bind(agent or self.name, "", self._listeners, self)
        self.tick_count = 0
        self.outcome = None
        if at is None:
            self._enter(ctx, self.initial)
            return
        m = self
        parts = at.split(".")
        for part in parts[:-1]:
            s = m.states.get(part)
            if not isinstance(s, CompositeState):
                raise InvalidDefinition(f"machine '{self.name}': '{at}' is not a state path")
            m.active = part
            s.t_entered_s = float(ctx.t_s)
            s.on_enter(ctx)
            m = s.machine
            m.outcome = None
        if parts[-1] not in m.states:
            raise InvalidDefinition(
                f"machine '{self.name}': '{at}' is not a state path; known at that level: "
                f"{sorted(m.states)}"
            )
        m._enter(ctx, parts[-1])

    def _enter(self, ctx: Any, name: str) -> None:
        self.active = name
        s = self.states[name]
        s.t_entered_s = float(ctx.t_s)
        s.on_enter(ctx)
        if isinstance(s, CompositeState):
            s.machine.outcome = None
            s.machine._enter(ctx, s.machine.initial)

    def _exit_active(self, ctx: Any, outcome: str) -> None:
        """Exit the active state with ``outcome``: children first, then this level's state."""
        s = self.states[self.active]  # type: ignore[index]
        if isinstance(s, CompositeState) and s.machine.active is not None:
            if s.machine.outcome is None:
                s.machine._exit_active(ctx, outcome)
        s.on_exit(ctx, outcome)

    def tick(self, ctx: Any) -> str | None:
        """Advance the machine by one tick; returns the final outcome once reached."""
        if getattr(self, "_root", None) is None or (self.active is None and self.outcome is None):
            self.start(ctx)
        if self.outcome is not None:
            return self.outcome
        self.tick_count += 1
        self._chain = 0
        while self.outcome is None:
            res = self._step_active(ctx)
            if res is None:
                break
            if res[0] == "bubble":  # impossible at the top level: validated at construction
                raise InvalidDefinition(f"machine '{self.name}': outcome '{res[1]}' unmapped")
        return self.outcome

    def _step_active(self, ctx: Any) -> tuple[str, str, str] | None:
        """Step the active state of this level.

        Returns ``None`` when nothing moved, ``("moved", outcome, source)`` when a transition
        happened at this level or below, or ``("bubble", outcome, source)`` when the outcome
        is not mapped here and leaves this machine (nothing has been exited yet then).
        """
        s = self.states[self.active]  # type: ignore[index]
        if s.timeout_s is not None and float(ctx.t_s) - s.t_entered_s >= s.timeout_s:
            return self._handle(ctx, s, TIMEOUT, self._path_of(s))
        if isinstance(s, CompositeState):
            sub = s.machine
            if sub.outcome is not None:  # reached a final earlier; a guard held us here
                return self._handle(ctx, s, sub.outcome, self._path_of(s))
            res = sub._step_active(ctx)
            if res is None:
                return None
            kind, outcome, source = res
            if kind == "bubble":
                return self._handle(ctx, s, outcome, source)
            if sub.outcome is not None:
                # the nested machine reached a final state: the composite yields it
                handled = self._handle(ctx, s, sub.outcome, self._path_of(s))
                return handled or res
            return res
        outcome = s.step(ctx)
        if outcome is None:
            return None
        if outcome not in s.declared_outcomes:
            raise UndeclaredOutcome(
                f"state '{self._path_of(s)}' returned undeclared outcome {outcome!r}; "
                f"declared: {list(s.declared_outcomes)}"
            )
        return self._handle(ctx, s, outcome, self._path_of(s))

    def _path_of(self, s: State) -> str:
        return f"{self._prefix}{s.name}"

    def _handle(
        self, ctx: Any, s: State, outcome: str, source: str
    ) -> tuple[str, str, str] | None:
        """Take the transition ``(s, outcome)`` of this level, or report it as bubbling."""
        branches = self.table.get((s.name, outcome))
        if branches is None:
            return ("bubble", outcome, source)
        branch = next((b for b in branches if b.guard is None or b.guard(ctx)), None)
        if branch is None:
            return None  # no guard holds: stay, step again next tick
        self._count_chain()
        self._exit_active(ctx, outcome)
        record = TransitionRecord(
            tick=self._root_tick(),
            t_s=float(ctx.t_s),
            agent=self._agent,
            source=source,
            outcome=outcome,
            target=f"{self._prefix}{branch.target}",
            detail=None,
        )
        if branch.action is not None:
            branch.action(ctx, record)
        for listener in self._listeners:
            listener(record)
        if branch.target in self.final:
            self.active = None
            self.outcome = branch.target
        else:
            self._enter(ctx, branch.target)
        return ("moved", outcome, source)

    def _root_tick(self) -> int:
        root = getattr(self, "_root", self)
        return root.tick_count

    def _count_chain(self) -> None:
        root = getattr(self, "_root", self)
        root._chain += 1
        if root._chain > root.max_chain:
            raise TransitionChainExceeded(
                f"machine '{root.name}': more than {root.max_chain} transitions in one tick "
                f"(tick {root.tick_count}); a state keeps finishing at once"
            )

    def stop(self, ctx: Any, outcome: str = "preempted") -> None:
        """Exit the active states (child first) without a transition, e.g. at episode end."""
        if self.active is not None and self.outcome is None:
            self._exit_active(ctx, outcome)
            self.active = None

