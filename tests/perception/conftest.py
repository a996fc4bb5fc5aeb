"""Shared fixtures of the perception tests."""

from __future__ import annotations

import pytest

from fsm_handover.perception.dataset import SceneGenerator


@pytest.fixture(scope="module")
def gen():
    """One rendered-scene generator (one pybullet backend) per test module."""
    g = SceneGenerator()
    yield g
    g.close()
