"""The full control stack (AgentController per arm) driving the pybullet cell at 1 kHz.

Every check compares the controller against an independent truth from the simulator: the
wrench pybullet applies (``truth.apply_external_force``), the link poses pybullet computes
(``truth.ee_pose`` / ``truth.body_pose``), or a closed-form static response. Both arms are
under torque control by their own :class:`AgentController` in every test (the one not under
test holds its pose), as in a handover run.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from fsm_handover.controllers import (
    Admittance,
    AdmittanceQP,
    AgentController,
    ClikQP,
    JointImpedance,
    MomentumObserver,
    MotionGoal,
    RobotModel,
    panda_urdf_path,
)
from fsm_handover.controllers.joint_impedance import PANDA_KP_NMPRAD
from fsm_handover.frames import inv_T, make_T
from fsm_handover.sim_backends._kin import solve_ik
from fsm_handover.sim_backends.assets import ShaftSpec, T_hand_shaft_grasp
from fsm_handover.sim_backends.cell_config import CameraConfig, CellConfig, RobotConfig
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend

TCP = "panda_hand_tcp"
# hand pointing down, x_hand along base x (so ee axes are base axes up to sign)
R_HAND_DOWN = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
Q_SEED = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])
DEADZONE_N = 3.0  # MomentumObserver's default force dead zone


# --------------------------------------------------------------------------- helpers
def small_cell(**kw) -> CellConfig:
    """The default cell with tiny cameras (nothing is rendered in these tests)."""
    cam = CameraConfig(width_px=16, height_px=12)
    base = CellConfig()
    robots = {
        name: RobotConfig(r.base_xyz_m, r.base_rpy_rad, r.q0_rad, r.gripper_width0_m, camera=cam)
        for name, r in (("giver", base.giver), ("receiver", base.receiver))
    }
    return CellConfig(**robots, **kw)


def angle_deg(R: np.ndarray) -> float:
    """Rotation angle of ``R`` (3, 3) [deg]."""
    return float(np.degrees(np.arccos(np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0))))


class Stack:
    """Both arms of a :class:`PybulletBackend`, each driven by its own :class:`AgentController`.

    ``tick()`` is one control period: read both arms, run both controllers, call ``probe``
    (the measured state, the controllers' status and the truth all refer to the same
    instant), command the torques and step the physics.
    """

    def __init__(
        self, backend: PybulletBackend, controllers: dict[str, AgentController] | None = None
    ) -> None:
        self.b = backend
        self.ac = {name: AgentController.for_panda() for name in backend.robot_names}
        self.ac.update(controllers or {})
        self.robots = {name: backend.robot(name) for name in backend.robot_names}

    def tick(self, probe: Callable[[], None] | None = None) -> None:
        taus = {name: self.ac[name].tick(r.read()) for name, r in self.robots.items()}
        if probe is not None:
            probe()
        for name, r in self.robots.items():
            r.command_torque(taus[name])
        self.b.step()

    def run(self, n: int, probe: Callable[[], None] | None = None) -> None:
        for _ in range(n):
            self.tick(probe)

    def T_base_tcp(self, robot: str) -> np.ndarray:
        """Truth: pose of the TCP link in the robot's base frame."""
        return self.b.truth.T_base_body(robot, f"{robot}/{TCP}")


@pytest.fixture
def backend():
    b = PybulletBackend(small_cell())
    yield b
    b.close()


def place_tcp(b: PybulletBackend, robot: str, p_world_m, gripper_width_m: float | None = None):
    """Teleport ``robot`` so that its TCP is at ``p_world_m`` pointing down; returns q [rad]."""
    r = b.robot(robot)
    T_world_goal = r.T_world_base @ make_T(R_HAND_DOWN, np.zeros(3))
    T_world_goal[:3, 3] = p_world_m
    q = solve_ik(r, TCP, T_world_goal, Q_SEED)
    r.reset_joints(q, gripper_width_m)
    return q


def test_solve_ik_puts_the_tcp_on_reachable_goals_within_the_limits(backend):
    """solve_ik (one QP of the controllers' IK core per iteration) lands the TCP, as pybullet
    itself places it, within 0.1 mm / 1 mrad of reachable goals, from a seed at a joint
    limit too, with every joint inside its limits."""
    r = backend.robot("giver")
    seeds = [Q_SEED, np.where(np.arange(7) == 5, r.q_max_rad, Q_SEED)]  # joint 6 at its limit
    for k, p_base in enumerate([(0.45, -0.1, 0.3), (0.35, 0.15, 0.2), (0.55, 0.0, 0.45)]):
        T_world_goal = r.T_world_base @ make_T(R_HAND_DOWN, np.array(p_base))
        q = solve_ik(r, TCP, T_world_goal, seeds[k % 2])
        assert np.all(q >= r.q_min_rad)
        assert np.all(q <= r.q_max_rad)
        r.reset_joints(q)
        T = backend.truth.ee_pose("giver", TCP)
        assert np.linalg.norm(T[:3, 3] - T_world_goal[:3, 3]) < 1e-4
        assert np.radians(angle_deg(T[:3, :3].T @ T_world_goal[:3, :3])) < 1e-3


# --------------------------------------------------------------------------- observer
def _observer_errors(b: PybulletBackend, robot: str, forces_base_N) -> list[dict]:
    """Hold ``robot`` still, apply each force at the TCP in turn; errors from 0.3 s on.

    The force is given in the robot's base frame, converted into the world frame for
    pybullet, and the estimate (before the dead zone) is compared with it in the base frame
    and, through the truth's hand orientation, in the ee frame.
    """
    stack = Stack(b)
    ac = stack.ac[robot]
    R_world_base = b.truth.base_pose(robot)[:3, :3]
    stack.run(200)  # observer started, arm at rest
    rows = []
    for f_base in forces_base_N:
        f_base = np.asarray(f_base, dtype=float)
        b.truth.apply_external_force(robot, TCP, R_world_base @ f_base)
        err_f, err_f_ee, err_m, err_dz = [], [], [], []

        def probe(f_base=f_base, err_f=err_f, err_f_ee=err_f_ee, err_m=err_m, err_dz=err_dz):
            obs = ac.status.observer
            R_world_ee = b.truth.ee_pose(robot, TCP)[:3, :3]
            f_ee = R_world_ee.T @ R_world_base @ f_base
            err_f.append(np.abs(obs.wrench_base_raw[:3] - f_base).max())
            err_f_ee.append(np.abs(obs.wrench_ee_raw[:3] - f_ee).max())
            err_m.append(np.abs(obs.wrench_base_raw[3:]).max())  # force through the origin
            dz = np.sign(f_base) * np.maximum(np.abs(f_base) - DEADZONE_N, 0.0)
            err_dz.append(np.abs(obs.wrench_base[:3] - dz).max())

        stack.run(300)  # 0.3 s after the force starts
        stack.run(200, probe)
        b.truth.clear_external_forces()
        stack.run(150)
        rows.append(
            {
                "f_base_N": f_base.tolist(),
                "err_N": max(err_f),
                "err_ee_N": max(err_f_ee),
                "moment_Nm": max(err_m),
                "err_deadzoned_N": max(err_dz),
                "residual_after_N": float(np.abs(ac.status.observer.wrench_base_raw[:3]).max()),
            }
        )
    return rows


def _check_observer_rows(rows: list[dict]) -> None:
    for row in rows:
        assert row["err_N"] <= 0.5, row
        assert row["err_ee_N"] <= 0.5, row
        assert row["moment_Nm"] <= 0.1, row
        assert row["err_deadzoned_N"] <= 0.5, row
        assert row["residual_after_N"] <= 0.5, row


def test_observer_matches_known_ee_forces_on_the_turned_receiver(backend):
    """5/10/20 N at the receiver's TCP (base turned by pi): estimate within 0.5 N from 0.3 s on."""
    forces = [(5.0, 0.0, 0.0), (0.0, -10.0, 0.0), (0.0, 0.0, 20.0)]
    rows = _observer_errors(backend, "receiver", forces)
    print("observer rows:", rows)
    _check_observer_rows(rows)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["giver", "receiver"])
def test_observer_matches_all_nine_base_axis_forces(backend, robot):
    """5, 10 and 20 N along each base axis (both signs): estimate within 0.5 N from 0.3 s on."""
    forces = [s * m * e for e in np.eye(3) for m in (5.0, 10.0, 20.0) for s in (1.0, -1.0)]
    rows = _observer_errors(backend, robot, forces)
    print(f"observer rows ({robot}):", max(r["err_N"] for r in rows))
    _check_observer_rows(rows)


def test_deadzoned_estimate_is_zero_along_a_fast_free_motion(backend):
    """Along a 2 s min-jerk move peaking at 0.5 m/s the dead-zoned wrench is exactly zero."""
    b = backend
    place_tcp(b, "giver", [0.45, -0.27, 0.40])
    stack = Stack(b)
    ac = stack.ac["giver"]
    stack.run(50)
    length_m = 0.5 * 2.0 / 1.875  # min-jerk peak speed 1.875 L / T = 0.5 m/s over T = 2 s
    T_goal = ac.status.T_plan.copy()
    T_goal[1, 3] += length_m
    ac.set_goal(MotionGoal(T_goal, v_max_mps=0.5, a_max_mps2=1.0))
    raw_f, raw_m, nonzero, speeds = [], [], [], []
    prev = [stack.T_base_tcp("giver")[:3, 3]]

    def probe():
        obs = ac.status.observer
        raw_f.append(np.abs(obs.wrench_base_raw[:3]).max())
        raw_m.append(np.abs(obs.wrench_base_raw[3:]).max())
        nonzero.append(bool(np.any(obs.wrench_base) or np.any(obs.wrench_ee)))
        p = stack.T_base_tcp("giver")[:3, 3]
        speeds.append(np.linalg.norm(p - prev[0]) / b.dt_s)
        prev[0] = p

    stack.run(2200, probe)
    print(
        f"free motion: peak speed {max(speeds):.3f} m/s, raw |f| <= {max(raw_f):.3f} N, "
        f"raw |m| <= {max(raw_m):.3f} Nm"
    )
    assert 0.47 <= max(speeds) <= 0.55
    assert ac.trajectory_done
    assert max(raw_f) <= 0.5  # the raw estimate is far inside the 3 N dead zone
    assert not any(nonzero)
    assert not np.any(ac.wrench_ee)


# --------------------------------------------------------------------------- tracking
def _track(b: PybulletBackend, robot: str, delta_base_m, v_max_mps: float, a_max_mps2: float):
    """Move ``robot``'s TCP by ``delta_base_m`` (base axes); tracking and settling figures."""
    stack = Stack(b)
    ac = stack.ac[robot]
    stack.run(50)
    T_goal = ac.status.T_plan.copy()
    T_goal[:3, 3] += delta_base_m
    ac.set_goal(MotionGoal(T_goal, v_max_mps=v_max_mps, a_max_mps2=a_max_mps2))
    err_m, err_deg, goal_err = [], [], []

    def probe():
        T_meas = stack.T_base_tcp(robot)
        T_plan = ac.status.T_plan
        err_m.append(np.linalg.norm(T_meas[:3, 3] - T_plan[:3, 3]))
        err_deg.append(angle_deg(T_plan[:3, :3].T @ T_meas[:3, :3]))
        goal_err.append(np.linalg.norm(T_meas[:3, 3] - T_goal[:3, 3]))

    n_move = 0
    while n_move == 0 or not ac.trajectory_done:
        stack.tick(probe)
        n_move += 1
    duration_s = n_move * b.dt_s
    stack.run(500, probe)
    goal_err = np.array(goal_err)
    outside = np.flatnonzero(goal_err > 1e-3)
    settle_s = max((outside[-1] + 1) * b.dt_s - duration_s, 0.0) if outside.size else 0.0
    return {
        "duration_s": duration_s,
        "max_err_mm": 1e3 * max(err_m),
        "max_err_deg": max(err_deg),
        "final_err_mm": 1e3 * goal_err[-1],
        "settle_after_end_s": settle_s,
    }


def test_tracks_a_20cm_min_jerk_move_within_5mm_and_settles_within_1mm(backend):
    """The measured TCP (truth) stays within 5 mm of the plan over 0.2 m and settles to 1 mm."""
    place_tcp(backend, "giver", [0.40, -0.10, 0.35])
    direction = np.array([0.6, 0.6, 0.4]) / np.linalg.norm([0.6, 0.6, 0.4])
    res = _track(backend, "giver", 0.2 * direction, 0.2, 0.5)
    print("tracking:", res)
    assert res["max_err_mm"] <= 5.0
    assert res["max_err_deg"] <= 1.0
    assert res["final_err_mm"] <= 1.0
    assert res["settle_after_end_s"] <= 0.5


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["giver", "receiver"])
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_tracks_20cm_moves_along_each_base_axis(backend, robot, axis):
    """0.2 m along each base axis, either arm: within 5 mm of the plan, settled to 1 mm."""
    if robot == "giver":
        place_tcp(backend, robot, [0.40, -0.10, 0.35])
    delta = np.zeros(3)
    delta[axis] = 0.2 if robot == "giver" else -0.2
    res = _track(backend, robot, delta, 0.2, 0.5)
    print(f"tracking {robot} axis {axis}:", res)
    assert res["max_err_mm"] <= 5.0
    assert res["final_err_mm"] <= 1.0
    assert res["settle_after_end_s"] <= 0.5


# --------------------------------------------------------------------------- grasp
def shaft_payload(spec: ShaftSpec, s_grasp_m: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], com in the TCP frame [m], inertia about the com in TCP axes [kg m^2]).

    The grasped shaft lies along x_hand with the TCP on its axis at ``s_grasp_m``; every
    part is a solid cylinder about x.
    """
    com_s = spec.com_s_m
    inertia = np.zeros((3, 3))
    for part in spec.parts:
        mi, r, h, d = part.mass_kg, part.radius_m, part.length_m, part.s_m - com_s
        i_perp = mi * (3 * r * r + h * h) / 12 + mi * d * d  # about y and z, at the com
        inertia += np.diag([0.5 * mi * r * r, i_perp, i_perp])
    return spec.mass_kg, np.array([com_s - s_grasp_m, 0.0, 0.0]), inertia


@pytest.mark.parametrize("shaft", ["CSE", "CSI"])
def test_agent_controller_carries_a_grasped_shaft_with_little_slip(shaft):
    """Closed at 20 N on its grasp point, the shaft slips < 5 mm / 3 deg over 0.5 m at 0.5 m/s."""
    b = PybulletBackend(small_cell(shaft_type=shaft))
    try:
        spec = b.truth.shaft_spec()
        place_tcp(b, "giver", [0.45, -0.25, 0.35], gripper_width_m=2 * spec.radius_m + 0.002)
        b.set_body_pose("shaft", b.truth.ee_pose("giver") @ T_hand_shaft_grasp(spec))
        giver = AgentController.for_panda()
        giver.model.set_finger_opening(2 * spec.radius_m)
        mass, com, inertia = shaft_payload(spec, spec.giver_grasp_s_m)
        giver.model.set_payload(mass, com, inertia)
        stack = Stack(b, {"giver": giver})
        b.robot("giver").gripper.close(20.0)
        stack.run(300)
        assert set(b.truth.touching("shaft")) == {
            "giver/panda_leftfinger",
            "giver/panda_rightfinger",
        }
        T_hand_shaft_0 = inv_T(b.truth.ee_pose("giver")) @ b.truth.body_pose("shaft")
        T_goal = giver.status.T_plan.copy()
        T_goal[1, 3] += 0.5
        giver.set_goal(MotionGoal(T_goal, v_max_mps=0.5, a_max_mps2=1.0))
        slip_m, slip_deg, speeds = [0.0], [0.0], []
        prev = [stack.T_base_tcp("giver")[:3, 3]]

        def probe():
            T_hand_shaft = inv_T(b.truth.ee_pose("giver")) @ b.truth.body_pose("shaft")
            dp = T_hand_shaft[:3, 3] - T_hand_shaft_0[:3, 3]
            slip_m[0] = max(slip_m[0], float(np.linalg.norm(dp)))
            dR = T_hand_shaft_0[:3, :3].T @ T_hand_shaft[:3, :3]
            slip_deg[0] = max(slip_deg[0], angle_deg(dR))
            p = stack.T_base_tcp("giver")[:3, 3]
            speeds.append(np.linalg.norm(p - prev[0]) / b.dt_s)
            prev[0] = p

        stack.run(int(math.ceil(1.875 / b.dt_s)) + 300, probe)
        final_mm = 1e3 * np.linalg.norm(stack.T_base_tcp("giver")[:3, 3] - T_goal[:3, 3])
        print(
            f"grasp {shaft}: slip {1e3 * slip_m[0]:.2f} mm, {slip_deg[0]:.2f} deg, "
            f"peak speed {max(speeds):.3f} m/s, final error {final_mm:.2f} mm"
        )
        assert giver.trajectory_done
        assert 0.47 <= max(speeds) <= 0.55
        assert final_mm <= 1.0
        assert slip_m[0] <= 0.005
        assert slip_deg[0] <= 3.0
        assert "giver/panda_leftfinger" in b.truth.touching("shaft")
    finally:
        b.close()


# --------------------------------------------------------------------------- admittance
def _compliant_controller(M_a, D_a, K_a) -> AgentController:
    model = RobotModel(panda_urdf_path())
    ik = ClikQP(model, dt_s=0.001, gain=10.0)
    adm = AdmittanceQP(ik, Admittance(M_a, D_a, K_a, dt_s=0.001))
    imp = JointImpedance(tau_max=model.tau_max_Nm, dt_s=0.001)
    return AgentController(model, MomentumObserver(dt_s=0.001), ik, imp, adm)


def _admittance_displacement(b, ac, f_base_N, K_a, settle_ticks):
    """Apply ``f_base_N`` at the TCP with S = I6; measured and predicted displacements [m].

    Returns ``(measured, predicted, F/K alone)`` TCP displacements in base axes (3,) each.

    Prediction: the admittance's static response ``K_a^-1 (f_ee - dead zone)`` (ee axes,
    turned into base axes) plus the arm's own joint-stiffness deflection
    ``J K_p^-1 J^T f`` (the impedance tracks ``q_ref`` with stiffness ``K_p``).
    """
    stack = Stack(b, {"giver": ac})
    stack.run(50)
    T_plan = ac.status.T_plan.copy()
    ac.set_goal(MotionGoal(T_plan, S=np.ones(6), mode="compliant"))
    stack.run(50)
    f_base = np.asarray(f_base_N, dtype=float)
    b.truth.apply_external_force("giver", TCP, b.truth.base_pose("giver")[:3, :3] @ f_base)
    stack.run(settle_ticks)
    T_meas = stack.T_base_tcp("giver")
    R = T_plan[:3, :3]
    f_ee = R.T @ f_base
    f_dz = np.sign(f_ee) * np.maximum(np.abs(f_ee) - DEADZONE_N, 0.0)
    dp_adm = R @ np.linalg.solve(np.asarray(K_a)[:3, :3], f_dz)
    q = b.robot("giver").read().q_rad
    J = ac.model.jacobian(q, "local_world_aligned")[:3]
    dp_arm = J @ (J.T @ f_base / np.array(PANDA_KP_NMPRAD))
    return T_meas[:3, 3] - T_plan[:3, 3], dp_adm + dp_arm, dp_adm


def test_admittance_in_the_loop_settles_near_f_over_k(backend):
    """With S = I6 a constant 10 N at the TCP settles the measured displacement at F/K_a."""
    place_tcp(backend, "giver", [0.45, 0.0, 0.40])
    K_a = np.diag([200.0] * 3 + [10.0] * 3)
    ac = _compliant_controller(np.diag([2.0] * 3 + [0.1] * 3), np.diag([40.0] * 3 + [2.0] * 3), K_a)
    meas, pred, adm_only = _admittance_displacement(backend, ac, [0.0, 10.0, 0.0], K_a, 1200)
    print(
        f"admittance: measured {1e3 * meas} mm, predicted {1e3 * pred} mm, "
        f"F/K alone {1e3 * adm_only} mm"
    )
    assert np.linalg.norm(meas - pred) <= 1e-3
    # the admittance's F/K is most of it; the joints' stiffness adds its deflection in series
    assert np.linalg.norm(meas - adm_only) <= 0.25 * np.linalg.norm(adm_only)
    assert meas[1] > adm_only[1]


@pytest.mark.slow
def test_admittance_with_the_papers_matrices_settles_near_f_over_k(backend):
    """With the default M_a, D_a, K_a and S = I6, 6 N along base x settles at (6 - 3) / 45 m."""
    place_tcp(backend, "giver", [0.40, 0.0, 0.40])
    ac = _compliant_controller(None, None, None)
    K_a = ac._aqp.admittance.stiffness
    meas, pred, adm_only = _admittance_displacement(backend, ac, [6.0, 0.0, 0.0], K_a, 9000)
    print(f"admittance (paper): measured {1e3 * meas} mm, predicted {1e3 * pred} mm")
    assert np.linalg.norm(meas - pred) <= 2e-3
