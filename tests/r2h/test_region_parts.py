"""The person's hand region is sweepable: `human.region.part` draws the hand point in one
half of the region's box (along a world axis), `all` in the whole box as before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fsm_handover.campaign import parse_sweep
from fsm_handover.errors import ConfigError
from fsm_handover.scenarios import load_scenario
from fsm_handover.scenarios.r2h.cell import draw_r2h

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "robot_to_human.yaml"


def places(part: str, n: int = 40) -> np.ndarray:
    sc = load_scenario(EXAMPLE, [f"human.region.part={part}"])
    return np.array([draw_r2h(sc, s).p_world_place_m for s in range(n)])


def test_each_half_holds_its_points_and_all_spans_both():
    sc = load_scenario(EXAMPLE)
    lo = np.array(sc.human.region.xyz_min_m)
    hi = np.array(sc.human.region.xyz_max_m)
    mid = 0.5 * (lo + hi)
    every = places("all")
    assert np.all(every >= lo)
    assert np.all(every <= hi)
    for axis, name in enumerate("xyz"):
        low, high = places(f"{name}_low"), places(f"{name}_high")
        assert np.all(low[:, axis] <= mid[axis])
        assert np.all(high[:, axis] >= mid[axis])
        assert np.all(low >= lo)
        assert np.all(high <= hi)
        assert (every[:, axis] < mid[axis]).any()
        assert (every[:, axis] > mid[axis]).any()


def test_part_is_sweepable_and_checked():
    sc = load_scenario(EXAMPLE)
    assert parse_sweep("human.region.part=y_low,y_high", sc) == ("human.region.part",
                                                                 ["y_low", "y_high"])
    with pytest.raises(ConfigError) as e:
        load_scenario(EXAMPLE, ["human.region.part=left"])
    assert "human.region.part" in str(e.value)
