"""fsm-handover: robot object handover without explicit communication.

Hierarchical state machines (one per agent) compose pluggable controllers and
perception plugins and run against a physics backend on simulation time.
"""

from fsm_handover.errors import (
    ConfigError,
    FsmHandoverError,
    InvalidDefinition,
    TransitionChainExceeded,
    UndeclaredOutcome,
)

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "FsmHandoverError",
    "InvalidDefinition",
    "TransitionChainExceeded",
    "UndeclaredOutcome",
    "__version__",
]
