"""The stillness monitor of the human-to-robot tracker, on simulation time."""

import numpy as np
import pytest

from fsm_handover.errors import FsmHandoverError
from fsm_handover.perception import StillnessMonitor

DT_S = 1.0 / 30.0  # camera rate


def _feed(mon, points, t0_s=0.0):
    return [mon.update(t0_s + k * DT_S, p) for k, p in enumerate(points)]


def test_still_point_is_still_after_hold():
    """A fixed point reads still once ``hold_s`` has passed since its speed fell below the
    threshold (two samples give the first speed)."""
    mon = StillnessMonitor(speed_mps=0.03, hold_s=0.3, window_s=0.3)
    out = _feed(mon, [np.zeros(3)] * 20)
    first = out.index(True)
    assert not any(out[:first])
    assert all(out[first:])
    assert first * DT_S - DT_S == pytest.approx(0.3, abs=DT_S)


def test_millimetre_noise_does_not_read_as_motion():
    """Seeded 2 mm per-frame noise on a still point: the windowed speed stays below 3 cm/s."""
    rng = np.random.default_rng(0)
    mon = StillnessMonitor(speed_mps=0.03, hold_s=0.3, window_s=0.3)
    out = _feed(mon, rng.normal(0.0, 0.002, (60, 3)))
    assert all(out[-20:])


def test_moving_point_is_never_still():
    """A point moving at 0.1 m/s never reads still; its speed is measured as 0.1 m/s."""
    mon = StillnessMonitor(speed_mps=0.03, hold_s=0.3)
    out = _feed(mon, [np.array([0.1 * k * DT_S, 0.0, 0.0]) for k in range(60)])
    assert not any(out)
    assert mon.filtered_speed_mps == pytest.approx(0.1)


def test_motion_restarts_the_hold_and_reset_forgets():
    """A jump ends stillness; after ``reset`` the speed is unknown (``inf``) again."""
    mon = StillnessMonitor(speed_mps=0.03, hold_s=0.1, window_s=0.1)
    assert _feed(mon, [np.zeros(3)] * 10)[-1]
    assert not mon.update(10 * DT_S, [0.05, 0.0, 0.0])
    mon.reset()
    assert mon.filtered_speed_mps == float("inf")


@pytest.mark.parametrize("kwargs", [{"speed_mps": 0.0}, {"hold_s": -0.1}, {"window_s": 0.0}])
def test_bad_arguments_are_refused(kwargs):
    """A non-positive speed or window, or a negative hold, raises."""
    with pytest.raises(FsmHandoverError):
        StillnessMonitor(**kwargs)
