"""Human-to-robot scenario files: validation and the sweep key check."""

from pathlib import Path

import pytest

from fsm_handover.campaign import parse_sweep
from fsm_handover.errors import ConfigError
from fsm_handover.scenarios import load_scenario

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "human_to_robot.yaml"


def test_example_is_valid():
    """The example scenario validates with its documented values."""
    sc = load_scenario(EXAMPLE)
    assert sc.kind == "h2r"
    assert sc.object == "bottle"
    assert sc.spawn.phi_deg == (255.0, 285.0)
    assert sc.robots.receiver.camera.rate_hz == 10.0


def test_bad_value_names_file_and_key():
    """An out-of-range tilt is refused naming the file and the key."""
    with pytest.raises(ConfigError) as e:
        load_scenario(EXAMPLE, ["tilt_deg=120"])
    assert "human_to_robot.yaml" in str(e.value)
    assert "tilt_deg" in str(e.value)


def test_tilt_random_alias():
    """tilt_deg=random selects the random tilt mode (the sweep's value)."""
    assert load_scenario(EXAMPLE, ["tilt_deg=random"]).tilt_mode == "random"


@pytest.mark.parametrize("example", ["human_to_robot.yaml", "shaft_handover_csi.yaml"])
def test_sweep_rejects_non_scalar_keys(example):
    """--sweep refuses unknown keys and sections, accepts scalar keys, for every kind."""
    sc = load_scenario(EXAMPLE.parent / example)
    assert parse_sweep("seed=1,2", sc) == ("seed", ["1", "2"])
    assert parse_sweep("fsm.rate_hz=50, 100", sc) == ("fsm.rate_hz", ["50", "100"])
    with pytest.raises(ConfigError, match="scalar keys only"):
        parse_sweep("backend=1,2", sc)
    with pytest.raises(ConfigError, match="unknown key"):
        parse_sweep("tilt=1,2", sc)
    with pytest.raises(ConfigError, match="expects KEY=V1,V2"):
        parse_sweep("seed", sc)


def test_the_reach_watch_is_a_scenario_key():
    """`states.reach_watch_moved_m` turns the reach's object watch on (its `moved` edge
    leads back to tracking); by default the reach does not watch."""
    from fsm_handover.scenarios.h2r.build import build_receiver_machine_for

    def reach_of(sets):
        m = build_receiver_machine_for(load_scenario(EXAMPLE, sets))
        assert ("reach", "moved") in m.table
        return m.states["reach"].moved_m

    assert reach_of([]) is None
    assert reach_of(["states.reach_watch_moved_m=0.05"]) == 0.05


def test_the_hand_speed_is_a_scenario_key():
    """`controllers.hand_speed_radps` and `controllers.hand_force_limit_Nm` reach the hand's
    motor settings (pure configuration: no cell is built)."""
    from fsm_handover.scenarios.h2r.build import cell_config
    from fsm_handover.scenarios.h2r.presentation import sample_presentation

    sc = load_scenario(EXAMPLE, ["controllers.hand_speed_radps=1.5",
                                 "controllers.hand_force_limit_Nm=0.3"])
    hand = cell_config(sc, sample_presentation(sc, 1), 1).hand
    assert (hand.max_velocity_radps, hand.force_limit_Nm) == (1.5, 0.3)
    with pytest.raises(ConfigError, match="hand_speed_radps"):
        load_scenario(EXAMPLE, ["controllers.hand_speed_radps=0"])
