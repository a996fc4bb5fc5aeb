"""The one IK QP core: the solve and its dispatch, the tasks' objectives, the limits' rows,
each checked against an independent truth (closed forms, KKT conditions, a simulated point)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from fsm_handover.controllers import (
    AxisAlignmentTask,
    ClikQP,
    DampingTask,
    DistanceDamper,
    FrameTask,
    JointLimits,
    PositionTask,
    PostureTask,
    QPSolver,
    segment_offset,
)
from fsm_handover.errors import ConfigError, SolverError

SOLVERS = [("daqp", True), ("daqp", False), ("osqp", False)]


def random_qp(rng, n=7):
    M = rng.normal(size=(n, n))
    return M @ M.T + 0.1 * np.eye(n), rng.normal(size=n)


def kkt_box_residual(H, c, x, lb, ub, tol=1e-7):
    """Largest violation of the KKT conditions of a box-constrained QP at ``x``."""
    g = H @ x + c
    viol = max(0.0, float(np.max(lb - x)), float(np.max(x - ub)))
    for gi, xi, lo, hi in zip(g, x, lb, ub, strict=True):
        if xi <= lo + tol:
            viol = max(viol, -gi)  # at the lower bound the gradient points inwards (>= 0)
        elif xi >= hi - tol:
            viol = max(viol, gi)
        else:
            viol = max(viol, abs(gi))
    return viol


@pytest.mark.parametrize(("solver", "direct"), SOLVERS)
def test_unconstrained_solution_is_the_damped_least_squares_closed_form(solver, direct):
    """A frame task plus damping with a loose box gives J^T (J J^T + lam I)^-1 v."""
    rng = np.random.default_rng(50)
    qp = QPSolver(7, solver, direct_daqp=direct)
    lam = 1e-3
    damping = DampingTask(7, lam)
    for _ in range(10):
        J, v = rng.normal(size=(6, 7)), rng.normal(size=6)
        obj = FrameTask.objective(J, v)
        x = qp.solve(obj.H + damping.H, obj.c, -1e3 * np.ones(7), 1e3 * np.ones(7))
        truth = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), v)
        np.testing.assert_allclose(x, truth, rtol=0, atol=1e-6 if solver == "osqp" else 1e-10)


def test_clik_step_away_from_the_limits_is_the_closed_form(model, q_home):
    """ClikQP.step near its target (no bound active) equals the damped least-squares step
    with the posture term, solved in closed form."""
    ik = ClikQP(model, dt_s=0.001, gain=10.0, damping=1e-4, posture_weight=1e-3)
    rng = np.random.default_rng(51)
    for _ in range(5):
        q = q_home + rng.uniform(-0.3, 0.3, 7)
        T_ref = model.fk(q + rng.uniform(-0.01, 0.01, 7))
        out = ik.step(q, T_ref)
        M, J = model.kinematics_se3(q)
        v = 10.0 * pin.log6(M.inverse() * pin.SE3(T_ref)).vector
        H = J.T @ J + (1e-4 + 1e-3) * np.eye(7)
        g = J.T @ v + 1e-3 * 1.0 * (ik.q_posture - q)
        np.testing.assert_allclose(out.dq_radps, np.linalg.solve(H, g), rtol=0, atol=1e-10)
        np.testing.assert_allclose(out.err_twist, v / 10.0, atol=1e-12)


@pytest.mark.parametrize(("solver", "direct"), SOLVERS)
def test_box_constrained_solutions_meet_the_kkt_conditions(solver, direct):
    """Random QPs with a tight box: the bounds hold and the KKT conditions are met."""
    rng = np.random.default_rng(52)
    qp = QPSolver(7, solver, direct_daqp=direct)
    n_active = 0
    for _ in range(20):
        H, c = random_qp(rng)
        lb, ub = -rng.uniform(0.05, 0.3, 7), rng.uniform(0.05, 0.3, 7)
        x = qp.solve(H, c, lb, ub)
        tol = 1e-5 if solver == "osqp" else 1e-9
        assert kkt_box_residual(H, c, x, lb, ub, tol=1e-6) < tol * 100
        n_active += int(np.sum(np.isclose(x, lb) | np.isclose(x, ub)))
    assert n_active > 10


@pytest.mark.parametrize(("solver", "direct"), SOLVERS)
def test_equality_and_inequality_rows_hold_and_agree_across_solvers(solver, direct):
    """A x = b and G x <= h hold; every backend gives the direct daqp solution."""
    rng = np.random.default_rng(53)
    qp = QPSolver(7, solver, direct_daqp=direct)
    ref = QPSolver(7, "daqp")
    for k in range(15):
        H, c = random_qp(rng)
        A, b = rng.normal(size=(2, 7)), 0.05 * rng.normal(size=2)
        G, h = rng.normal(size=(3, 7)), 0.02 * rng.uniform(0.0, 1.0, 3)
        lb, ub = -0.5 * np.ones(7), 0.5 * np.ones(7)
        args = (A, b, G, h) if k % 3 == 0 else ((A, b, None, None) if k % 3 == 1 else
                                                (None, None, G, h))
        x = qp.solve(H, c, lb, ub, *args)
        tol = 1e-5 if solver == "osqp" else 1e-9
        if args[0] is not None:
            np.testing.assert_allclose(A @ x, b, atol=tol)
        if args[2] is not None:
            assert np.all(G @ x <= h + tol)
        assert np.all(x >= lb - tol)
        assert np.all(x <= ub + tol)
        np.testing.assert_allclose(x, ref.solve(H, c, lb, ub, *args), atol=1e-4 if
                                   solver == "osqp" else 1e-9)


@pytest.mark.parametrize(("solver", "direct"), SOLVERS)
def test_infeasible_rows_raise_solver_error_keeping_the_problem(solver, direct):
    """Inequalities the box cannot meet raise SolverError with the qpsolvers Problem."""
    qp = QPSolver(3, solver, direct_daqp=direct)
    G = np.array([[-1.0, 0.0, 0.0]])
    with pytest.raises(SolverError) as info:
        qp.solve(np.eye(3), np.zeros(3), -np.ones(3), np.ones(3), G=G, h=np.array([-2.0]))
    assert info.value.problem.G.shape == (1, 3)
    assert info.value.problem.lb.tolist() == [-1.0, -1.0, -1.0]


def test_constant_box_is_copied_once_and_other_bounds_every_time():
    """The declared constant box is reused from the buffers; a fresh box replaces it."""
    rng = np.random.default_rng(54)
    qp, ref = QPSolver(7), QPSolver(7, direct_daqp=False)
    lo, hi = -0.2 * np.ones(7), 0.2 * np.ones(7)
    qp.constant_box(lo, hi)
    for k in range(12):
        H, c = random_qp(rng)
        A, b = rng.normal(size=(1, 7)), np.array([0.01])
        box = (lo, hi) if k % 3 else (-0.1 * np.ones(7), 0.3 * np.ones(7))
        np.testing.assert_allclose(qp.solve(H, c, *box, A, b), ref.solve(H, c, *box, A, b),
                                   atol=1e-10)


def test_daqp_takes_non_contiguous_and_read_only_arrays():
    """A Fortran-ordered H and read-only bounds give the solution of their C copies."""
    rng = np.random.default_rng(56)
    H, c = random_qp(rng)
    lb, ub = -0.1 * np.ones(7), 0.1 * np.ones(7)
    for a in (lb, ub, c):
        a.flags.writeable = False
    qp = QPSolver(7)
    x = qp.solve(np.asfortranarray(H), c, lb, ub)
    np.testing.assert_array_equal(x, qp.solve(np.ascontiguousarray(H), c.copy(), lb.copy(),
                                              ub.copy()))


def test_unknown_solver_lists_the_available_ones():
    """An unknown solver name is a ConfigError naming the available ones."""
    with pytest.raises(ConfigError, match="daqp"):
        QPSolver(7, "no-such-solver")


def test_joint_limits_return_or_stop_beyond_a_limit():
    """Near a limit the bound is (q_hi - q)/dt; beyond it "return" drives the joint back at
    the velocity limit, "stop" only forbids going further; away from the limits the box is
    the velocity limits themselves."""
    q_lo, q_hi, dq = -np.ones(3), np.ones(3), np.full(3, 2.0)
    back = JointLimits(q_lo, q_hi, dq, 0.01, beyond="return")
    stop = JointLimits(q_lo, q_hi, dq, 0.01, beyond="stop")
    for lim in (back, stop):
        lb, ub = lim.box(np.zeros(3))
        assert lb is lim.velocity_box[0]
        assert ub is lim.velocity_box[1]
        lb, ub = lim.box(np.array([0.995, 0.0, 0.0]))
        assert ub[0] == pytest.approx(0.5)
        assert lb[0] == -2.0
    lb, ub = back.box(np.array([1.1, -1.1, 0.0]))
    assert (lb[0], ub[0], lb[1], ub[1]) == (-2.0, -2.0, 2.0, 2.0)
    lb, ub = stop.box(np.array([1.1, -1.1, 0.0]))
    assert (lb[0], ub[0], lb[1], ub[1]) == (-2.0, 0.0, 0.0, 2.0)
    with pytest.raises(ConfigError, match="beyond"):
        JointLimits(q_lo, q_hi, dq, 0.01, beyond="bounce")


def test_distance_damper_keeps_a_point_off_a_capsule():
    """A point pulled straight through a capsule by a position task slows down and never
    comes closer than the margin; without the damper it goes through."""
    seg = np.array([[0.5, -0.2, 0.0], [0.5, 0.2, 0.0]])
    a0, ab = seg[0], seg[1] - seg[0]
    r_cap, margin, dt = 0.05, 0.02, 0.01
    task = PositionTask(4.0, 0.1)
    damper = DistanceDamper(5.0, 0.2)
    qp = QPSolver(3)
    J = np.eye(3)  # the point itself is the "joint" vector

    def run(with_damper):
        p, d_min = np.array([0.0, 0.01, 0.0]), np.inf
        for _ in range(800):
            v, _ = task.velocity(p, np.array([1.0, 0.01, 0.0]))
            obj = task.objective(J, v)
            off, dist = segment_offset(p, a0, ab, float(ab @ ab))
            d = dist - r_cap
            rows = [damper.row(off / dist, J, d, margin)] if damper.active(d, dist) else []
            ineq = damper.inequalities(rows) if with_damper else None
            H = obj.H + DampingTask(3, 1e-6).H
            x = qp.solve(H, obj.c, -np.ones(3), np.ones(3), *(
                (None, None, ineq.G, ineq.h) if ineq is not None else ()))
            p = p + dt * x
            d_min = min(d_min, float(segment_offset(p, a0, ab, float(ab @ ab))[1]) - r_cap)
        return p, d_min

    p, d_min = run(True)
    assert d_min >= margin - 1e-9
    assert p[0] < 0.5
    _, d_free = run(False)
    assert d_free < 0.0


def test_task_objectives_match_their_formulas():
    """Posture: H = w I, c = -w k (q_post - q); axis alignment: H = J^T W J with the axis an
    eigenvector of W (weight w_about) and the two others w_axis; position: the error clipped
    to e_max."""
    rng = np.random.default_rng(55)
    q, q_post = rng.normal(size=6), rng.normal(size=6)
    post = PostureTask(6, 0.01, 2.0, q_post).objective(q)
    np.testing.assert_allclose(post.H, 0.01 * np.eye(6))
    np.testing.assert_allclose(post.c, -0.02 * (q_post - q), atol=1e-15)
    R = pin.exp3(rng.normal(size=3))
    task = AxisAlignmentTask(5.0, 0.4, w_axis=0.1, w_about=0.05, axis=1)
    W = task.weights(R)
    np.testing.assert_allclose(W @ R[:, 1], 0.05 * R[:, 1], atol=1e-15)
    np.testing.assert_allclose(W @ R[:, 0], 0.1 * R[:, 0], atol=1e-15)
    Jw, w = rng.normal(size=(3, 6)), rng.normal(size=3)
    obj = task.objective(R, Jw, w)
    np.testing.assert_allclose(obj.H, Jw.T @ W @ Jw, atol=1e-14)
    np.testing.assert_allclose(obj.c, -Jw.T @ W @ w, atol=1e-14)
    w_des = task.velocity(R, np.eye(3))
    assert np.linalg.norm(w_des) <= 5.0 * 0.4 + 1e-12
    v, dist = PositionTask(6.0, 0.05).velocity(np.zeros(3), np.array([0.3, 0.0, 0.4]))
    assert dist == pytest.approx(0.5)
    np.testing.assert_allclose(v, 6.0 * 0.05 * np.array([0.6, 0.0, 0.8]))
