"""The H2R cell behind the one backend protocol: robot(name), the end effector, the camera
mount, the human's interface, the clock; and the receiver agent built from the robot
interface alone (an object-graph test: it can reach neither the cell nor its truth)."""

from __future__ import annotations

import gc
import sys
import types

import numpy as np
import pytest

from fsm_handover.frames import make_T
from fsm_handover.perception import ObjectColorDetector
from fsm_handover.sim_backends import base
from fsm_handover.sim_backends.allegro_hand import AllegroHand, HandState
from fsm_handover.sim_backends.clock import SimClock
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError
from fsm_handover.sim_backends.h2r_cell import H2RCell, H2RCellConfig
from fsm_handover.sim_backends.h2r_truth import H2RTruth
from fsm_handover.sim_backends.human import Human, HumanConfig, SimulatedHuman
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend
from fsm_handover.sim_backends.pybullet_camera import WorldMount
from fsm_handover.sim_backends.pybullet_robot import PybulletRobot
from fsm_handover.sim_backends.tactile import TactileReading
from fsm_handover.states.h2r.agent import ReceiverAgent


def _reachable(root) -> list:
    """Every object reachable from ``root`` through references (classes, modules and module
    namespaces, e.g. a function's globals, are shared code rather than state: not followed;
    a closure is followed)."""
    code = {id(vars(m)) for m in list(sys.modules.values()) if m is not None}
    seen, todo, out = {id(root)}, [root], []
    while todo:
        obj = todo.pop()
        out.append(obj)
        for ref in gc.get_referents(obj):
            if isinstance(ref, (type, types.ModuleType)) or id(ref) in seen or id(ref) in code:
                continue
            seen.add(id(ref))
            todo.append(ref)
    return out


@pytest.fixture(scope="module")
def cell():
    """A cell whose arm holds its pose on position motors (so the tests need no controller)."""
    c = H2RCell(H2RCellConfig(arm_mode="position", seed=3))
    yield c
    c.close()


def _hold_and_step(cell: H2RCell, n: int) -> None:
    robot = cell.robot("receiver")
    q0 = np.asarray(cell.cfg.q0_rad)
    for _ in range(n):
        robot.command_positions(q0)
        cell.step()


def test_cell_implements_the_backend_protocol(cell):
    """H2RCell is a Backend: robot(name) gives the receiver's RobotInterface (the same
    PybulletRobot class as the robot-to-robot arms, six joints here), its end effector, its
    side camera and clock; an unknown robot name lists the known ones."""
    assert isinstance(cell, base.Backend)
    robot = cell.robot("receiver")
    assert isinstance(robot, PybulletRobot)
    assert isinstance(robot, base.RobotInterface)
    assert robot.n_joints == 6
    assert isinstance(robot.gripper, base.EndEffector)
    assert isinstance(robot.gripper, AllegroHand)
    assert isinstance(robot.cameras["side"], base.Camera)
    assert cell.robot_names == ("receiver",)
    assert robot.t_s == cell.t_s
    with pytest.raises(UnknownNameError, match="receiver"):
        cell.robot("giver")
    js = robot.read()
    assert js.q_rad.shape == js.dq_radps.shape == js.tau_Nm.shape == (6,)
    with pytest.raises(BackendError, match="mode='torque'"):
        robot.command_torque(np.zeros(6))


def test_one_arm_class_for_both_cells(cell):
    """The Panda of the robot-to-robot backend is the same class with seven joints, and its
    gripper is an end effector reporting its width like the Franka gripper."""
    with PybulletBackend() as b:
        panda = b.robot("giver")
        assert type(panda) is type(cell.robot("receiver"))
        assert panda.n_joints == 7
        g = panda.gripper
        assert isinstance(g, base.Gripper)
        assert isinstance(g, base.EndEffector)
        st = g.state()
        assert isinstance(st, base.EndEffectorState)
        assert st.width_m == pytest.approx(g.width_m)
        assert st.closed_fraction == pytest.approx(1.0 - g.width_m / 0.08)
        g.close(20.0)
        for _ in range(1500):
            b.step()
        st = g.state()
        assert st.width_m < 0.002
        assert st.closed_fraction > 0.97
        assert not st.moving
        assert not st.holding
        g.open()
        for _ in range(1500):
            b.step()
        st = g.state()
        assert st.width_m > 0.078
        assert not st.holding


def test_hand_is_an_end_effector_that_closes_and_opens(cell):
    """close() drives the hand into its power grasp (closed fraction up, stops moving; an
    empty hand holds nothing), open() back to the pre-shape; state() reports joints."""
    hand = cell.robot("receiver").gripper
    st = hand.state()
    assert isinstance(st, HandState)
    assert st.q_rad.shape == (16,)
    assert st.closed_fraction < 0.05
    assert not st.holding
    hand.close(0.4)
    _hold_and_step(cell, 50)
    assert hand.state().moving
    _hold_and_step(cell, 1200)
    st = hand.state()
    assert st.closed_fraction > 0.5
    assert not st.moving
    assert st.speed_radps == pytest.approx(float(np.abs(st.dq_radps).max()))
    hand.open()
    _hold_and_step(cell, 1200)
    st = hand.state()
    assert st.closed_fraction < 0.1
    assert not st.holding


def test_fixed_camera_is_a_camera_on_a_world_mount(cell):
    """The side camera is the one camera class on a world mount: its frames carry the
    configured look-at pose and the clock's time; it has no hand mount."""
    cam = cell.robot("receiver").cameras["side"]
    assert isinstance(cam.mount, WorldMount)
    np.testing.assert_allclose(cam.T_base_cam(), cell.cfg.camera.T_base_cam(), atol=1e-15)
    np.testing.assert_allclose(cam.T_world_cam(), cell.T_world_base @ cam.T_base_cam(),
                               atol=1e-12)
    frame = cam.capture()
    assert frame.t_s == cell.t_s
    assert frame.rgb.shape == (cell.cfg.camera.height_px, cell.cfg.camera.width_px, 3)
    np.testing.assert_array_equal(frame.T_base_cam, cam.T_base_cam())
    with pytest.raises(BackendError, match="T_hand_cam"):
        _ = cam.T_hand_cam


def test_human_is_a_part_with_its_own_interface():
    """The human is a Human: it approaches, presents, holds the object (the truth agrees),
    and its phase log records each change with its time."""
    T_present = make_T(np.eye(3), [0.05, -0.40, 0.15])  # in front of the robot
    cfg = H2RCellConfig(arm_mode="position", T_base_obj_present=tuple(map(tuple, T_present)),
                        human=HumanConfig(start_delay_s=0.05, approach_s=0.2))
    with H2RCell(cfg) as cell:
        human = cell.human
        assert isinstance(human, Human)
        assert isinstance(human, SimulatedHuman)
        assert human.phase == "waiting"
        assert human.holding
        _hold_and_step(cell, 400)
        assert human.phase == "present"
        assert human.holding
        assert cell.truth.human_holding()
        assert [ph for _, ph, _ in human.phase_log] == ["approach", "present"]
        assert human.phase_log[0][0] == pytest.approx(0.05)
        assert human.support_N > 0.0  # it carries the object's weight
        tac = cell.robot("receiver").tactile()
        assert isinstance(tac, TactileReading)
        assert tac.t_s == cell.t_s


def test_clock_and_step_guard():
    """t_s is steps times dt_s from the shared clock; a closed cell refuses to step."""
    clock = SimClock(0.002)
    clock.n = 3
    assert clock.now() == 3 * 0.002
    with pytest.raises(BackendError):
        SimClock(0.0)
    cell = H2RCell(H2RCellConfig(arm_mode="position", dt_s=0.002))
    try:
        for _ in range(5):
            cell.step()
        assert cell.n_steps == 5
        assert cell.t_s == 5 * 0.002
        assert cell.dt_s == 0.002
        assert cell.robot("receiver").t_s == cell.t_s
    finally:
        cell.close()
    cell.close()  # idempotent
    with pytest.raises(BackendError, match="closed H2RCell"):
        cell.step()


def _forbidden(cell: H2RCell) -> set[int]:
    return {id(cell), id(cell.truth), id(cell.human)}


def _owners(objs: list) -> list[str]:
    return [type(o).__name__ for o in objs
            if isinstance(o, (H2RCell, H2RTruth, SimulatedHuman, PybulletBackend))]


def test_receiver_agent_reaches_neither_the_cell_nor_its_truth():
    """The receiver agent built from the robot interface alone (its clock the robot's
    t_s) reaches no H2RCell, truth, human or backend object; a clock that closes over the
    cell would be caught (the walk is not blind)."""
    with H2RCell(H2RCellConfig(seed=4)) as cell:
        urdf = str(cell.assets.robot_urdf)
        for robot in (cell.robot("receiver"),):
            agent = ReceiverAgent(robot, urdf, ObjectColorDetector(),
                                  q_home_rad=cell.cfg.q0_rad)
            objs = _reachable(agent)
            ids = {id(o) for o in objs}
            assert id(cell.robot("receiver")) in ids  # it has its robot ...
            assert not ids & _forbidden(cell), "the agent can reach the cell or its truth"
            assert _owners(objs) == [], _owners(objs)
            assert agent.clock() == cell.t_s
        leaky = ReceiverAgent(cell.robot("receiver"), urdf, ObjectColorDetector(),
                              lambda: cell.t_s, q_home_rad=cell.cfg.q0_rad)
        assert "H2RCell" in _owners(_reachable(leaky))


def test_the_scenarios_receiver_reaches_neither_the_cell_nor_its_truth():
    """The receiver the h2r kind builds for an episode (its agent, context, machine and
    camera-only detector) reaches no cell, truth, human or backend object."""
    from pathlib import Path

    from fsm_handover.scenarios import load_scenario
    from fsm_handover.scenarios.h2r.build import build_receiver, cell_config
    from fsm_handover.scenarios.h2r.presentation import sample_presentation

    example = Path(__file__).resolve().parents[2] / "examples" / "human_to_robot.yaml"
    sc = load_scenario(example, ["perception.detector.name=h2r_color"])
    with H2RCell(cell_config(sc, sample_presentation(sc, 2), 2)) as cell:
        agent = build_receiver(sc, cell, 2)
        objs = _reachable(agent)
        assert id(cell.robot("receiver")) in {id(o) for o in objs}
        assert not {id(o) for o in objs} & _forbidden(cell)
        assert _owners(objs) == [], _owners(objs)


def test_the_robot_to_human_giver_reaches_neither_the_cell_nor_the_person():
    """The giver the r2h kind builds (agent, context, machine with plan_exchange, shaft and
    hand detectors) reaches no cell, truth, person or backend object: what it learns of the
    person comes through the physics and its camera; the person's eyes do reach the truth
    (the walk is not blind)."""
    from pathlib import Path

    from fsm_handover.scenarios import load_scenario
    from fsm_handover.scenarios.r2h.build import build_giver
    from fsm_handover.scenarios.r2h.cell import T_world_place, cell_config, draw_r2h
    from fsm_handover.sim_backends.r2h_cell import R2HCell, R2HTruth
    from fsm_handover.sim_backends.taking_human import TakingHuman

    example = Path(__file__).resolve().parents[2] / "examples" / "robot_to_human.yaml"
    sc = load_scenario(example)
    draw = draw_r2h(sc, 3)
    with R2HCell(cell_config(sc, draw), draw.taker, T_world_place(sc, draw), 3) as cell:
        agent = build_giver(sc, cell)
        objs = _reachable(agent)
        ids = {id(o) for o in objs}
        assert id(cell.robot("giver")) in ids
        assert not ids & {id(cell), id(cell.truth), id(cell.human)}
        owners = [type(o).__name__ for o in objs
                  if isinstance(o, (R2HCell, R2HTruth, TakingHuman, PybulletBackend))]
        assert owners == [], owners
        assert "R2HTruth" in [type(o).__name__ for o in _reachable(cell.human)]


def test_hold_at_measured_moves_the_reference_to_the_arm():
    """``hold()`` keeps the reference where it is (ahead of the arm in a motion); a guarded
    move's ``hold(at_measured=True)`` puts it on the measured joints, so that the joint
    springs stop pulling the arm on (into what it touched)."""
    with H2RCell(H2RCellConfig(seed=4)) as cell:
        robot = cell.robot("receiver")
        agent = ReceiverAgent(robot, str(cell.assets.robot_urdf), ObjectColorDetector(),
                              dt_s=cell.dt_s, q_home_rad=cell.cfg.q0_rad)

        def tick(n: int) -> None:
            for _ in range(n):
                agent.control_tick()
                cell.step()

        tick(20)
        agent.move_linear(np.array([0.0, 0.0, 0.1]), 0.2)
        tick(150)
        q_ref = agent.q_ref.copy()
        assert np.abs(q_ref - robot.read().q_rad).max() > 1e-5  # the reference leads
        agent.hold()
        np.testing.assert_array_equal(agent.q_ref, q_ref)
        tick(1)
        q_meas = np.asarray(robot.read().q_rad)
        agent.hold(at_measured=True)
        np.testing.assert_array_equal(agent.q_ref, agent._q_meas)
        np.testing.assert_allclose(agent.q_ref, q_meas, atol=0.01)


def test_friction_is_taken_off_at_the_measured_velocity_where_the_reference_stands_still():
    """The receiver takes its friction model off the measured torques at the commanded joint
    velocity while the reference moves, and at the measured one once it stands still: an arm
    still settling onto a held reference (a compliant arm sags under the object) feels its
    own Coulomb friction, which read at zero velocity would be taken for a load."""
    with H2RCell(H2RCellConfig(seed=4)) as cell:
        robot = cell.robot("receiver")
        agent = ReceiverAgent(robot, str(cell.assets.robot_urdf), ObjectColorDetector(),
                              dt_s=cell.dt_s, q_home_rad=cell.cfg.q0_rad)
        seen: list[np.ndarray] = []
        agent.friction_model = lambda v: seen.append(np.array(v)) or np.zeros(6)

        def tick() -> tuple[np.ndarray, np.ndarray]:
            agent.control_tick()
            dq_ref, dq = agent._dq_ref.copy(), np.asarray(robot.read().dq_radps)
            cell.step()
            return dq_ref, dq

        from fsm_handover.states.h2r.agent import STILL_REF_RADPS

        agent.move_linear(np.array([0.0, 0.0, 0.1]), 0.2)
        for _ in range(100):
            dq_ref, dq = tick()
        moving = np.abs(dq_ref) > STILL_REF_RADPS
        assert moving.any()
        assert not moving.all()
        # moving joints: the command's velocity; the others: the measured one
        np.testing.assert_array_equal(seen[-1][moving], dq_ref[moving])
        np.testing.assert_array_equal(seen[-1][~moving], dq[~moving])
        agent.hold()
        _, dq = tick()
        assert np.abs(dq).max() > 1e-3  # the arm has not stopped yet
        np.testing.assert_array_equal(seen[-1], dq)  # still reference: the measured one


def _pushed_hand(yield_to_contact: bool) -> tuple[float, float, str]:
    """A compliant receiver whose palm is pushed by 10 N along +x for 1 s: how far the
    hand and the reference's grip point moved along x [m], and the arm's mode at the end."""
    import pybullet as p

    with H2RCell(H2RCellConfig(seed=4)) as cell:
        robot = cell.robot("receiver")
        agent = ReceiverAgent(robot, str(cell.assets.robot_urdf), ObjectColorDetector(),
                              dt_s=cell.dt_s, q_home_rad=cell.cfg.q0_rad)
        cid, body = robot._cid, robot.body_id
        palm = next(j for j in range(p.getNumJoints(body, physicsClientId=cid))
                    if p.getJointInfo(body, j, physicsClientId=cid)[12] == b"palm_link")
        for _ in range(50):
            agent.control_tick()
            cell.step()
        agent.set_compliant(True)
        agent.hold()
        if yield_to_contact:
            agent.yield_to_contact(0.05, 0.02)
        x0 = agent.grip_pose()[0, 3]
        xr0 = agent.qp.grip_pose(agent.q_ref)[0, 3]
        for _ in range(1000):
            agent.control_tick()
            pos = p.getLinkState(body, palm, physicsClientId=cid)[0]
            p.applyExternalForce(body, palm, [10.0, 0.0, 0.0], pos, p.WORLD_FRAME,
                                 physicsClientId=cid)
            cell.step()
        return (agent.grip_pose()[0, 3] - x0, agent.qp.grip_pose(agent.q_ref)[0, 3] - xr0,
                agent.reach_status().mode)


def test_yield_to_contact_lets_a_push_move_the_hand_up_to_its_bound():
    """While the fingers close the arm yields to what the hand touches: under a steady push
    the reference follows the hand until its grip point has moved ``max_m`` (2 cm), then
    holds there; a held compliant reference lets the same push move the hand less (its
    spring pushes back)."""
    moved, ref_moved, mode = _pushed_hand(True)
    held, held_ref, held_mode = _pushed_hand(False)
    assert ref_moved == pytest.approx(0.02, abs=0.004)  # the bound, on the reference
    assert mode == "hold"
    assert held_mode == "hold"
    assert held_ref == pytest.approx(0.0, abs=1e-6)
    assert moved > held + 0.01


def _reversed_reach(accel_radps2: float) -> tuple[float, float, str | None]:
    """A reach 12 cm along +x, reversed after 0.25 s to a goal 12 cm along -x: the largest
    change of the reference's joint velocity between two ticks [rad/s], the bound's change
    over one QP solve [rad/s], and the arm's reflex (``None``: it did not trip)."""
    from fsm_handover.states.h2r.agent import ReachGoal

    with H2RCell(H2RCellConfig(seed=4)) as cell:
        robot = cell.robot("receiver")
        agent = ReceiverAgent(robot, str(cell.assets.robot_urdf), ObjectColorDetector(),
                              dt_s=cell.dt_s, q_home_rad=cell.cfg.q0_rad,
                              reach_accel_radps2=accel_radps2)
        T0 = agent.qp.grip_pose(agent.q_ref)

        def goal(dx: float) -> ReachGoal:
            return ReachGoal(T0[:3, 3] + np.array([dx, 0.0, 0.0]), T0[:3, 1], T0[:3, 0],
                             np.zeros((0, 3)))

        jumps, prev = [], np.zeros(6)
        for i in range(700):
            if i == 0:
                agent.reach(goal(0.12))
            elif i == 250:
                agent.reach(goal(-0.12))
            agent.control_tick()
            jumps.append(float(np.abs(agent._dq_ref - prev).max()))
            prev = agent._dq_ref.copy()
            cell.step()
        return max(jumps), accel_radps2 * agent.qp.dt_s, robot.reflex


def test_the_reach_reference_accelerates_within_its_bound():
    """The reach's reference velocity changes by at most the acceleration bound over each
    QP solve, through a reach's start and a goal that reverses mid-motion; without the
    bound the velocity QP's solution steps by far more there."""
    jump, bound, reflex = _reversed_reach(15.0)
    assert jump <= bound + 1e-9
    assert reflex is None
    jump_free, bound_free, _ = _reversed_reach(1e6)
    assert jump_free > 5 * bound  # the QP's own steps: what the bound takes out
