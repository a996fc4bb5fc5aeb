"""The one episode loop with a scenario kind added from outside the engine (a test double)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from fsm_handover import (
    Agent,
    AgentContext,
    Episode,
    ScenarioKind,
    State,
    StateMachine,
    register,
    run_episode,
)
from fsm_handover.config import FsmCfg, spec
from fsm_handover.runner import OUTPUT_FILES, SUMMARY_CORE
from fsm_handover.scenarios import kinds, validate_scenario
from fsm_handover.trace import SignalRecord, TransitionRecord


@dataclass(frozen=True)
class ToyScenario:
    kind: Literal["toy"] = "toy"
    name: str = "toy"
    seed: int = 0
    episode_timeout_s: float = spec(1.0, lo=0.01, hi=10.0)
    raise_at_s: float = spec(-1.0, lo=-1.0, hi=10.0, doc="< 0: the state never raises")
    finish_at_s: float = spec(0.3, lo=0.0, hi=10.0)
    judged: str = spec("", doc="the judge's outcome, whatever the machine did ('': its own)")
    fsm: FsmCfg = spec(FsmCfg())


class ToyBackend:
    """A clock and a counter of physics steps (the Backend protocol's time part)."""

    dt_s = 0.001

    def __init__(self) -> None:
        self.n, self.closed = 0, False

    @property
    def t_s(self) -> float:
        return self.n * self.dt_s

    def step(self) -> None:
        self.n += 1

    def close(self) -> None:
        self.closed = True


class Work(State):
    outcomes = ("finished",)

    def __init__(self, sc: ToyScenario) -> None:
        super().__init__("work")
        self.sc = sc

    def step(self, ctx):
        if 0.0 <= self.sc.raise_at_s <= ctx.t_s:
            raise RuntimeError("sensor unplugged")
        return "finished" if ctx.t_s >= self.sc.finish_at_s else None


class ToyAgent(Agent):
    def control_tick(self) -> None:
        self.ctx.blackboard["ticks"] = self.ctx.blackboard.get("ticks", 0) + 1


class ToyEpisode(Episode):
    def start(self, rec) -> None:
        rec.signal(0.0, "worker", "force_panel", ("ticks", -1, "limit", "ticks"))

    def sample(self, rec, t_s: float) -> None:
        rec.signal(t_s, "worker", "ticks", self.agents[0].ctx.blackboard.get("ticks", 0))

    def finish(self, rec, timed_out: bool):
        ok = self.agents[0].machine.outcome == "done"
        judged = self.agents[0].ctx.cfg.judged
        ticks = self.agents[0].ctx.blackboard.get("ticks", 0)
        return judged or ("success" if ok else "timeout"), {"toy_ticks": ticks}


def machine(sc: ToyScenario) -> StateMachine:
    return StateMachine([Work(sc)], {("work", "finished"): "done"}, initial="work",
                        final=("done",), name="worker")


class Toy(ScenarioKind):
    """A toy kind: one agent counting its control ticks."""

    name = "toy"
    schema = ToyScenario
    settle_after_done_s = 0.1
    safety_outcomes = ("drop",)

    backends: list[ToyBackend] = []

    def build(self, sc, seed):
        ctx = AgentContext(agent="worker", cfg=sc)
        Toy.backends.append(ToyBackend())
        return ToyEpisode(Toy.backends[-1], (ToyAgent("worker", ctx, machine(sc)),))

    def machines(self, sc):
        return {"worker": machine(sc)}


if "toy" not in kinds():
    register("scenario", "toy")(Toy)


def test_a_kind_registered_outside_the_engine_runs_and_writes_the_run_files(tmp_path):
    """A kind that a user registers runs through the one loop: the summary core, its own
    fields, the six files, and the settle time after the machines end."""
    res = run_episode(validate_scenario({"kind": "toy"}), out_dir=tmp_path)
    s = res.summary
    assert set(SUMMARY_CORE) <= set(s)
    assert (s["kind"], s["outcome"], s["success"]) == ("toy", "success", True)
    assert s["finals"] == {"worker": "done"}
    assert s["duration_s"] == pytest.approx(0.3 + 0.1, abs=2e-3)
    assert s["toy_ticks"] == s["steps"]
    for name in OUTPUT_FILES:
        assert (tmp_path / name).stat().st_size > 0, name
    ticks = [r for r in res.records if isinstance(r, SignalRecord) and r.name == "ticks"]
    assert ticks[1].t_s - ticks[0].t_s == pytest.approx(0.01)  # signals at 100 Hz


def test_a_state_that_raises_ends_as_the_outcome_fault():
    """A runtime exception in a state stops its machine and is judged `fault`: no crash,
    the backend closed, the error in the agent's events."""
    res = run_episode(validate_scenario({"kind": "toy", "raise_at_s": 0.05}))
    s = res.summary
    assert s["outcome"] == "fault"
    assert s["finals"] == {"worker": None}
    assert [e[1:] for e in s["events"]["worker"]] == [["fault", "RuntimeError: sensor unplugged"]]
    assert s["events"]["worker"][0][0] == pytest.approx(0.05)
    assert s["duration_s"] == pytest.approx(0.05 + 0.1, abs=2e-3)  # stopped, then settled
    assert not [r for r in res.records if isinstance(r, TransitionRecord)]
    assert Toy.backends[-1].closed


@pytest.mark.parametrize(("judged", "outcome"), [("drop", "drop"), ("timeout", "fault")])
def test_a_fault_never_masks_a_safety_outcome(judged, outcome):
    """A machine that ends in a fault makes the episode `fault`, unless the judge found one
    of the kind's safety outcomes (a drop: harsh-profile CSI seed 532280377 had its receiver
    stop on its reflex while the giver let the shaft fall, and was reported `fault`)."""
    s = run_episode(validate_scenario({"kind": "toy", "raise_at_s": 0.05,
                                       "judged": judged})).summary
    assert s["outcome"] == outcome
    assert s["events"]["worker"][0][1] == "fault"


def test_episode_timeout_when_the_machine_never_ends():
    """A machine that does not end by ``episode_timeout_s`` leaves the judge a timed-out
    episode."""
    s = run_episode(validate_scenario({"kind": "toy", "finish_at_s": 5.0})).summary
    assert s["outcome"] == "timeout"
    assert s["steps"] == 1000
