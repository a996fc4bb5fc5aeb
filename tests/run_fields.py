"""Campaign records without their run fields (:data:`fsm_handover.campaign.RUN_FIELDS`: wall
times, executor), at any depth: what must be equal across executors, worker counts and
resumes."""

from __future__ import annotations

from typing import Any

from fsm_handover.campaign import RUN_FIELDS


def strip(obj: Any) -> Any:
    """``obj`` without the run fields, at any depth."""
    if isinstance(obj, dict):
        return {k: strip(v) for k, v in obj.items() if k not in RUN_FIELDS}
    if isinstance(obj, list):
        return [strip(v) for v in obj]
    return obj
