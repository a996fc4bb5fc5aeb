"""Human-to-robot handover: the receiver machine, its states and their helpers."""
