"""The simulated human's behaviours, measured on the simulator's truth (the object's pose,
the human's grip) in a cell whose robot stays at home."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

from fsm_handover.frames import make_T
from fsm_handover.sim_backends.h2r_cell import H2RCell, H2RCellConfig
from fsm_handover.sim_backends.human import HumanConfig

T_PRESENT = make_T(np.eye(3), [0.05, -0.40, 0.15])
QUICK = {"start_delay_s": 0.05, "approach_s": 0.2, "tremor_amplitude_m": 0.0}


def _cell(**human) -> H2RCell:
    return H2RCell(H2RCellConfig(arm_mode="position", T_base_obj_present=tuple(
        map(tuple, T_PRESENT)), human=HumanConfig(**{**QUICK, **human}), seed=4))


def _run(cell: H2RCell, t_end_s: float, push_N=None) -> list[tuple[float, np.ndarray]]:
    """Step to ``t_end_s`` [s] with the robot at home; ``push_N(t)``: a force on the object
    (world, at its centre) standing in for a robot; returns (t, object position) each 10 ms."""
    robot, q0, out = cell.robot("receiver"), np.asarray(cell.cfg.q0_rad), []
    uid = cell.object_uid
    while cell.t_s < t_end_s:
        robot.command_positions(q0)
        f = None if push_N is None else push_N(cell.t_s)
        if f is not None:
            pos = p.getBasePositionAndOrientation(uid, physicsClientId=cell.client_id)[0]
            p.applyExternalForce(uid, -1, list(f), pos, p.WORLD_FRAME,
                                 physicsClientId=cell.client_id)
        cell.step()
        if cell.n_steps % 10 == 0:
            out.append((cell.t_s, cell.truth.T_base_object()[:3, 3].copy()))
    return out


def _phase_t(cell: H2RCell, phase: str) -> float:
    return next(t for t, ph, _ in cell.human.phase_log if ph == phase)


def test_drift_moves_the_presented_object_at_its_speed_up_to_its_bound():
    with _cell(behaviour="drift", drift_speed_mps=0.02, drift_max_m=0.03) as cell:
        track = _run(cell, 3.0)
        t0 = _phase_t(cell, "present")
        at = {round(t, 2): x for t, x in track}
        v = np.linalg.norm(at[round(t0 + 1.0, 2)] - at[round(t0 + 0.5, 2)]) / 0.5
        assert v == pytest.approx(0.02, rel=0.1)
        moved = at[round(t0 + 2.5, 2)] - at[round(t0, 2)]
        assert np.linalg.norm(moved) == pytest.approx(0.03, abs=0.002)
        assert abs(moved[2]) < 0.003  # horizontal
        assert cell.human.holding


def test_withdraw_takes_the_object_back_and_keeps_it():
    with _cell(behaviour="withdraw", withdraw_after_s=(0.5, 0.8), pull_back_m=0.2,
               withdraw_s=0.5) as cell:
        track = _run(cell, 2.5)
        t0, t_back = _phase_t(cell, "present"), _phase_t(cell, "pull_back")
        assert 0.5 <= t_back - t0 <= 0.8 + 0.002
        p_present = next(x for t, x in track if t >= t0 + 0.1)
        assert np.linalg.norm(track[-1][1] - p_present) == pytest.approx(0.2, abs=0.01)
        assert cell.human.phase == "away"
        assert cell.human.holding


def test_represent_brings_the_object_back_near_the_first_pose():
    with _cell(behaviour="represent", withdraw_after_s=(0.3, 0.3), pull_back_m=0.2,
               withdraw_s=0.4, represent_pause_s=0.5, represent_shift_m=0.03) as cell:
        track = _run(cell, 3.0)
        t0 = _phase_t(cell, "present")
        p_first = next(x for t, x in track if t >= t0 + 0.1)
        assert [ph for _, ph, _ in cell.human.phase_log] == [
            "approach", "present", "pull_back", "away", "approach", "present"]
        assert np.linalg.norm(track[-1][1] - p_first) == pytest.approx(0.03, abs=0.004)
        assert cell.human.holding


def _carry(t0_s: float, mass_kg: float):
    """From ``t0_s`` on, push the object up with its own weight (a robot taking the load)."""
    def push(t):
        return None if t < t0_s else (0.0, 0.0, 9.81 * mass_kg)
    return push


@pytest.mark.parametrize(("behaviour", "delay_s"), [("steady", 0.0), ("late_release", 0.6)])
def test_late_release_lets_go_late_after_the_load_is_taken(behaviour, delay_s):
    with _cell(behaviour=behaviour, late_release_s=0.6) as cell:
        _run(cell, 2.0, _carry(0.6, cell.spec.mass_kg))
        t_let_go = _phase_t(cell, "withdraw")
        expected = 0.6 + cell.cfg.human.release_hold_s + delay_s
        assert t_let_go == pytest.approx(expected, abs=0.06)
        assert not cell.human.holding


@pytest.mark.parametrize(("behaviour", "lets_go"), [("steady", False), ("early_release", True)])
def test_early_release_lets_go_at_the_first_touch(behaviour, lets_go):
    """A 2 N sideways touch at 0.8 s (no load taken): the early person lets go at once."""
    with _cell(behaviour=behaviour, touch_N=1.0) as cell:
        _run(cell, 1.5, lambda t: (2.0, 0.0, 0.0) if 0.8 <= t < 0.9 else None)
        assert cell.human.holding is not lets_go
        if lets_go:
            assert cell.human.release_reason == "early"
            assert 0.8 <= _phase_t(cell, "withdraw") <= 0.85
