"""Scenario file validation and the sweep parser."""

import pytest

from fsm_handover.errors import ConfigError
from fsm_handover.h2r import load_h2r_scenario, parse_sweep

EXAMPLE = "examples/human_to_robot.yaml"


def test_example_is_valid():
    """The example scenario validates with its documented values."""
    sc = load_h2r_scenario(EXAMPLE)
    assert sc.object == "bottle"
    assert sc.spawn.phi_deg == (255.0, 285.0)


def test_bad_value_names_file_and_key():
    """An out-of-range tilt is refused naming the file and the key."""
    with pytest.raises(ConfigError) as e:
        load_h2r_scenario(EXAMPLE, ["tilt_deg=120"])
    assert "human_to_robot.yaml" in str(e.value)
    assert "tilt_deg" in str(e.value)


def test_tilt_random_alias():
    """tilt_deg=random selects the random tilt mode (the sweep's value)."""
    assert load_h2r_scenario(EXAMPLE, ["tilt_deg=random"]).tilt_mode == "random"


def test_sweep_rejects_non_scalar_keys():
    """--sweep refuses unknown keys and sections, accepts scalar keys."""
    sc = load_h2r_scenario(EXAMPLE)
    assert parse_sweep("human.approach_s=0.5,1", sc) == ("human.approach_s", ["0.5", "1"])
    with pytest.raises(ConfigError):
        parse_sweep("spawn=1,2", sc)
    with pytest.raises(ConfigError):
        parse_sweep("tilt=1,2", sc)
