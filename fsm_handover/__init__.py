"""fsm-handover: robot object handover without explicit communication.

Hierarchical state machines (one per agent) compose pluggable controllers and
perception plugins and run against a physics backend on simulation time. The public API::

    from fsm_handover import load_scenario, run_episode, run_campaign
    sc = load_scenario("examples/shaft_handover_csi.yaml", ["seed=3"])
    result = run_episode(sc, out_dir="runs/csi")        # any scenario kind
    summary = run_campaign("examples/human_to_robot.yaml", trials=5,
                           sweep="tilt_deg=0,30,60,90,random")

and, to write machines, :class:`State`, :class:`CompositeState`, :class:`StateMachine`,
:class:`Branch` and :class:`AgentContext`.
"""

from fsm_handover.agent import Agent, AgentContext
from fsm_handover.campaign import run_campaign
from fsm_handover.errors import (
    ConfigError,
    FsmHandoverError,
    InvalidDefinition,
    PluginError,
    SolverError,
    TransitionChainExceeded,
    UndeclaredOutcome,
)
from fsm_handover.machine import Branch, CompositeState, State, StateMachine
from fsm_handover.plugins import register
from fsm_handover.runner import EpisodeResult, run_episode
from fsm_handover.scenarios import Episode, ScenarioKind, get_kind, kinds, load_scenario

__version__ = "0.1.0"

__all__ = [
    "Agent",
    "AgentContext",
    "Branch",
    "CompositeState",
    "ConfigError",
    "Episode",
    "EpisodeResult",
    "FsmHandoverError",
    "InvalidDefinition",
    "PluginError",
    "ScenarioKind",
    "SolverError",
    "State",
    "StateMachine",
    "TransitionChainExceeded",
    "UndeclaredOutcome",
    "__version__",
    "get_kind",
    "kinds",
    "load_scenario",
    "register",
    "run_campaign",
    "run_episode",
]
