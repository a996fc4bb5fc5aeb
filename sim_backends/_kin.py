"""Kinematic helpers on the pybullet model, for scene setup and tests (not for control).

:func:`solve_ik` is a damped least-squares inverse kinematics on pybullet's own Jacobian,
each iteration one QP of the controllers' IK core (a frame task and damping over
:meth:`QPSolver.solve`), the step clipped to the joint limits; it teleports the arm while
iterating and restores nothing, so use it before stepping.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from fsm_handover.frames import T_from_pos_quat
from fsm_handover.sim_backends.errors import BackendError
from fsm_handover.sim_backends.pybullet_robot import PybulletRobot


def _rot_err(R_cur: np.ndarray, R_goal: np.ndarray) -> np.ndarray:
    """Rotation vector (world frame) taking ``R_cur`` to ``R_goal``."""
    R = R_goal @ R_cur.T
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    ang = np.arccos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if ang < 1e-9:
        return 0.5 * v
    if np.pi - ang < 1e-6:
        w, vecs = np.linalg.eigh((R + R.T) / 2)
        axis = vecs[:, np.argmax(w)]
        return ang * axis
    return ang / (2.0 * np.sin(ang)) * v


def link_frame(robot: PybulletRobot, link: int) -> np.ndarray:
    """World pose of link ``link`` (pybullet index) of ``robot``'s body."""
    st = p.getLinkState(
        robot.body_id, link, computeForwardKinematics=True, physicsClientId=robot._cid
    )
    return T_from_pos_quat(st[4], st[5])


def solve_ik(
    robot: PybulletRobot,
    link: str,
    T_world_goal: np.ndarray,
    q_init: np.ndarray,
    *,
    iters: int = 500,
    tol_m: float = 1e-4,
    tol_rad: float = 1e-3,
    damping: float = 1e-4,
) -> np.ndarray:
    """Arm configuration (7,) [rad] putting ``link``'s frame at ``T_world_goal``.

    Each iteration solves ``min ||J dq - e||^2 + damping ||dq||^2`` (``e`` the pose error in
    world axes), scales the step to at most 0.2 rad per joint and clips the result to the
    joint limits (the views of the calibration and evaluation scenes depend on this path).
    Raises :class:`BackendError` if it does not converge within the joint limits.
    """
    # the controllers' IK core (imported here: the backends do not need the controllers)
    from fsm_handover.controllers import DampingTask, FrameTask, QPSolver

    idx = robot.link_id(link)
    cid = robot._cid
    q = np.clip(np.asarray(q_init, dtype=float), robot.q_min_rad, robot.q_max_rad)
    arm = [robot.joint_index[f"panda_joint{i}"] for i in range(1, 8)]
    fingers = [robot.joint_index["panda_finger_joint1"], robot.joint_index["panda_finger_joint2"]]
    n_dof = len(arm) + len(fingers)
    err = np.full(6, np.inf)
    qp = QPSolver(len(arm))
    H_damp = DampingTask(len(arm), damping).H
    unbounded = np.full(len(arm), -np.inf), np.full(len(arm), np.inf)
    for _ in range(iters):
        robot.reset_joints(q)
        T = link_frame(robot, idx)
        err = np.concatenate(
            [T_world_goal[:3, 3] - T[:3, 3], _rot_err(T[:3, :3], T_world_goal[:3, :3])]
        )
        if np.linalg.norm(err[:3]) < tol_m and np.linalg.norm(err[3:]) < tol_rad:
            return q
        qf = [p.getJointState(robot.body_id, j, physicsClientId=cid)[0] for j in fingers]
        jl, ja = p.calculateJacobian(
            robot.body_id,
            idx,
            [0.0, 0.0, 0.0],
            [*q.tolist(), *qf],
            [0.0] * n_dof,
            [0.0] * n_dof,
            physicsClientId=cid,
        )
        R_wb = robot.T_world_base[:3, :3]  # pybullet's Jacobian is in the base frame
        J = np.vstack([R_wb @ np.array(jl)[:, :7], R_wb @ np.array(ja)[:, :7]])
        obj = FrameTask.objective(J, err)
        dq = qp.solve(obj.H + H_damp, obj.c, *unbounded)
        step = np.max(np.abs(dq))
        if step > 0.2:
            dq *= 0.2 / step
        q = np.clip(q + dq, robot.q_min_rad, robot.q_max_rad)
    raise BackendError(
        f"IK for {robot.name}/{link} did not converge: position error "
        f"{np.linalg.norm(err[:3]):.2e} m, rotation error {np.linalg.norm(err[3:]):.2e} rad"
    )


def inverse_dynamics(robot: PybulletRobot, q_rad, dq_radps, ddq_radps2) -> np.ndarray:
    """pybullet's inverse dynamics of the arm (7,) [Nm], fingers at rest where they are."""
    fingers = robot.gripper.finger_positions_m.tolist()
    tau = p.calculateInverseDynamics(
        robot.body_id,
        [*np.asarray(q_rad, dtype=float).tolist(), *fingers],
        [*np.asarray(dq_radps, dtype=float).tolist(), 0.0, 0.0],
        [*np.asarray(ddq_radps2, dtype=float).tolist(), 0.0, 0.0],
        physicsClientId=robot._cid,
    )
    return np.asarray(tau[:7])


def gravity_torque(robot: PybulletRobot) -> np.ndarray:
    """Gravity torque g(q) (7,) [Nm] at the robot's current configuration."""
    q = robot.read().q_rad
    return inverse_dynamics(robot, q, np.zeros(7), np.zeros(7))


def computed_torque(
    robot: PybulletRobot,
    q_ref_rad,
    dq_ref_radps=None,
    ddq_ref_radps2=None,
    *,
    wn_radps: float = 30.0,
    zeta: float = 1.0,
) -> np.ndarray:
    """Computed-torque joint PD (7,) [Nm]: M (ddq_ref + Kp e + Kd de) + C dq + g.

    Gains are in acceleration units (natural frequency ``wn_radps``), so every joint is
    equally well damped. A plain torque PD with the real Panda's wrist damping
    (Kd ~ 10 Nms/rad) is numerically unstable on the wrist's small inertia at 1 kHz in
    pybullet (no motor armature is simulated): the hand jitters and grasped objects creep.
    """
    js = robot.read()
    z = np.zeros(7)
    dq_ref = z if dq_ref_radps is None else np.asarray(dq_ref_radps, dtype=float)
    ddq_ref = z if ddq_ref_radps2 is None else np.asarray(ddq_ref_radps2, dtype=float)
    a = (
        ddq_ref
        + wn_radps**2 * (np.asarray(q_ref_rad, dtype=float) - js.q_rad)
        + 2.0 * zeta * wn_radps * (dq_ref - js.dq_radps)
    )
    return inverse_dynamics(robot, js.q_rad, js.dq_radps, a)
