"""fsm_handover.states package."""
