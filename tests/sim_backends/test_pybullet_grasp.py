"""A torque-controlled Panda grasps a shaft and carries it 0.5 m without slipping."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.controllers.trajectory import min_jerk
from fsm_handover.frames import inv_T, make_T
from fsm_handover.sim_backends._kin import computed_torque, solve_ik
from fsm_handover.sim_backends.assets import T_hand_shaft_grasp
from fsm_handover.sim_backends.cell_config import CameraConfig, CellConfig, RobotConfig
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

R_HAND_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def _min_jerk(t: float, T: float) -> tuple[float, float, float]:
    """Min-jerk position, speed [1/s] and acceleration [1/s^2] at ``t`` of a motion of
    ``T`` [s], held at rest before and after it."""
    s, ds, dds = min_jerk(min(max(t / T, 0.0), 1.0))
    return s, ds / T, dds / T**2


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))))


@pytest.mark.parametrize("shaft", ["CSE", "CSI"])
def test_grasped_shaft_slips_less_than_5mm_and_3deg_over_a_fast_move(shaft):
    """Closed at 20 N on the grasp point, the shaft moves < 5 mm / 3 deg in the hand over 0.5 m."""
    cam = CameraConfig(width_px=16, height_px=12)
    base = CellConfig()
    cell = CellConfig(
        shaft_type=shaft,
        giver=RobotConfig(
            base.giver.base_xyz_m, base.giver.base_rpy_rad, base.giver.q0_rad, camera=cam
        ),
        receiver=RobotConfig(
            base.receiver.base_xyz_m, base.receiver.base_rpy_rad, base.receiver.q0_rad, camera=cam
        ),
    )
    b = PybulletBackend(cell)
    try:
        g = b.robot("giver")
        q_init = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
        p_a, p_b = np.array([0.45, -0.25, 0.35]), np.array([0.45, 0.25, 0.35])
        q_a = solve_ik(g, "panda_hand_tcp", make_T(R_HAND_DOWN, p_a), q_init)
        q_b = solve_ik(g, "panda_hand_tcp", make_T(R_HAND_DOWN, p_b), q_a)
        spec = b.truth.shaft_spec()
        g.reset_joints(q_a, gripper_width_m=2 * spec.radius_m + 0.002)
        b.set_body_pose("shaft", b.truth.ee_pose("giver") @ T_hand_shaft_grasp(spec))
        g.gripper.close(20.0)
        for _ in range(300):
            g.command_torque(computed_torque(g, q_a))
            b.step()
        assert set(b.truth.touching("shaft")) == {
            "giver/panda_leftfinger",
            "giver/panda_rightfinger",
        }
        T_hand_shaft_0 = inv_T(b.truth.ee_pose("giver")) @ b.truth.body_pose("shaft")
        duration_s = 1.5
        slip_m, slip_deg, v_max = 0.0, 0.0, 0.0
        p_prev = b.truth.ee_pose("giver", "panda_hand_tcp")[:3, 3]
        for k in range(int(duration_s / b.dt_s) + 200):
            s, ds, dds = _min_jerk(k * b.dt_s, duration_s)
            g.command_torque(
                computed_torque(g, q_a + s * (q_b - q_a), ds * (q_b - q_a), dds * (q_b - q_a))
            )
            b.step()
            p_tcp = b.truth.ee_pose("giver", "panda_hand_tcp")[:3, 3]
            v_max = max(v_max, np.linalg.norm(p_tcp - p_prev) / b.dt_s)
            p_prev = p_tcp
            T_hand_shaft = inv_T(b.truth.ee_pose("giver")) @ b.truth.body_pose("shaft")
            slip_m = max(slip_m, np.linalg.norm(T_hand_shaft[:3, 3] - T_hand_shaft_0[:3, 3]))
            slip_deg = max(slip_deg, _angle_deg(T_hand_shaft_0[:3, :3].T @ T_hand_shaft[:3, :3]))
        assert np.linalg.norm(p_prev - p_b) < 0.005
        assert 0.5 <= v_max <= 0.8
        assert slip_m <= 0.005, slip_m
        assert slip_deg <= 3.0, slip_deg
    finally:
        b.close()
