"""Tests of the plugin registries."""

from __future__ import annotations

import pytest

from fsm_handover import plugins
from fsm_handover.errors import PluginError


def test_register_and_get():
    """A registered plugin is found by kind and name and listed."""

    @plugins.register("detector", "test_dummy_detector")
    class Dummy:
        pass

    assert plugins.get("detector", "test_dummy_detector") is Dummy
    assert "test_dummy_detector" in plugins.names("detector")


def test_unknown_name_lists_known():
    """An unknown plugin name raises PluginError listing the known ones."""
    with pytest.raises(PluginError, match="unknown backend plugin 'nope'; known: .*pybullet"):
        plugins.get("backend", "nope")


def test_unknown_kind_and_double_registration():
    """Unknown kinds and a second class under a taken name are refused."""
    with pytest.raises(PluginError, match="unknown plugin kind"):
        plugins.register("gadget", "x")
    plugins.register("ik", "test_twice")(int)
    with pytest.raises(PluginError, match="already registered"):
        plugins.register("ik", "test_twice")(float)
