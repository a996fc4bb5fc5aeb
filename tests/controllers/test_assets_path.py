"""Tests of the example-robot-data locator."""

from __future__ import annotations

import pytest

from fsm_handover.controllers import erd_robot_path, erd_share_dir, panda_urdf_path
from fsm_handover.errors import ConfigError


def test_panda_urdf_is_found_under_share_dir():
    """The Panda URDF exists and lies under the package:// root (share/example-robot-data)."""
    urdf = panda_urdf_path()
    assert urdf.is_file()
    assert urdf.name == "panda.urdf"
    assert urdf.is_relative_to(erd_share_dir() / "example-robot-data" / "robots")
    assert "package://example-robot-data/robots/" in urdf.read_text()


def test_unknown_robot_file_lists_available_folders():
    """A missing robot file raises ConfigError naming the available robot folders."""
    with pytest.raises(ConfigError, match="panda_description"):
        erd_robot_path("no_such_robot/urdf/x.urdf")
