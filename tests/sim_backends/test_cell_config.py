"""Tests of the work-cell configuration record."""

from __future__ import annotations

import dataclasses

import pytest

from fsm_handover.errors import ConfigError
from fsm_handover.sim_backends.cell_config import (
    CameraConfig,
    CellConfig,
    RobotConfig,
    ShaftPlacement,
    cell_config_from_dict,
)


def test_defaults_describe_two_facing_pandas():
    """The default cell has the receiver 1.2-1.4 m from the giver, turned to face it."""
    cell = CellConfig()
    dx = cell.receiver.base_xyz_m[0] - cell.giver.base_xyz_m[0]
    assert 1.2 <= dx <= 1.4
    assert cell.receiver.base_rpy_rad[2] == pytest.approx(3.141592653589793)
    assert cell.dt_s == 0.001
    assert cell.gui is False
    assert cell.giver.camera.model == "D435"
    assert cell.receiver.camera.model == "L515"
    assert (cell.giver.camera.width_px, cell.giver.camera.height_px) == (640, 480)


def test_config_is_frozen():
    """A CellConfig cannot be mutated after construction."""
    with pytest.raises(dataclasses.FrozenInstanceError):
        CellConfig().dt_s = 0.002  # type: ignore[misc]


@pytest.mark.parametrize(
    ("make", "key"),
    [
        (lambda: CellConfig(dt_s=0.0), "dt_s"),
        (lambda: CellConfig(shaft_type="XYZ"), "shaft_type"),
        (lambda: CellConfig(marker_id=50), "marker_id"),
        (lambda: CellConfig(contact_stiffness_Npm=None), "contact_stiffness_Npm"),
        (lambda: CellConfig(shaft_sleeping="yes"), "shaft_sleeping"),
        (lambda: CellConfig(gui=1), "gui"),
        (lambda: CameraConfig(hfov_deg=200.0), "camera.hfov_deg"),
        (lambda: CameraConfig(near_m=1.0, far_m=0.5), "camera.far_m"),
        (lambda: RobotConfig(q0_rad=(0.0,) * 7), "robot.q0_rad[3]"),
        (lambda: RobotConfig(gripper_width0_m=0.1), "robot.gripper_width0_m"),
        (lambda: ShaftPlacement("CSE", (0.0, 0.0)), "shaft.xy_yaw_in_box"),
    ],
)
def test_bad_values_raise_config_error_naming_the_key(make, key):
    """Invalid fields raise ConfigError carrying the offending key."""
    with pytest.raises(ConfigError) as err:
        make()
    assert err.value.key == key


def test_shafts_lists_main_then_extras():
    """``shafts`` puts the main shaft first, then the extra ones."""
    cell = CellConfig(shaft_type="CSI", extra_shafts=(ShaftPlacement("CSE", (0.0, 0.08, 0.1)),))
    assert [s.shaft_type for s in cell.shafts] == ["CSI", "CSE"]


def test_from_dict_builds_nested_records_and_keeps_robot_defaults():
    """A YAML-like mapping builds the cell; partial robot entries keep their defaults."""
    cell = cell_config_from_dict(
        {
            "shaft_type": "CSI",
            "box_xy_m": [0.4, 0.3],
            "receiver": {"camera": {"width_px": 320, "height_px": 240}},
            "extra_shafts": [{"shaft_type": "CSE", "xy_yaw_in_box": [0.0, 0.08, 0.0]}],
        }
    )
    default = CellConfig()
    assert cell.shaft_type == "CSI"
    assert cell.box_xy_m == (0.4, 0.3)
    assert cell.receiver.camera.width_px == 320
    assert cell.receiver.camera.model == "L515"
    assert cell.receiver.base_xyz_m == default.receiver.base_xyz_m
    assert cell.extra_shafts[0].shaft_type == "CSE"


def test_from_dict_refuses_unknown_keys_and_lists_valid_ones():
    """An unknown key raises ConfigError naming the key path and the valid keys."""
    with pytest.raises(ConfigError, match="valid: .*width_px") as err:
        cell_config_from_dict({"giver": {"camera": {"widht_px": 3}}})
    assert err.value.key == "giver.camera.widht_px"
