"""One test per transition of the giver's and the receiver's machines, with scripted doubles.

Every edge ``(state, outcome) -> target`` of both machines, inside the composites too, is
driven by a scripted sensor sequence (controller readouts, gripper width, camera frames,
detections, marker poses, estimated wrenches) from the state it leaves, and the recorded
transition is checked against the edge written here. ``EDGE_TESTS`` lists them for the
coverage meta-test (``tests/test_edge_coverage.py``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from fsm_handover.agent import AgentContext, Knowledge, Perception
from fsm_handover.frames import make_T, rot_x, rot_y
from fsm_handover.machine import StateMachine
from fsm_handover.perception import StabilityMonitor
from fsm_handover.scenarios import validate_scenario
from fsm_handover.sim_backends.assets import SHAFT_SPECS
from fsm_handover.sim_backends.base import JointState, RGBDFrame
from fsm_handover.states.machines import giver_machine, receiver_machine
from fsm_handover.trace import TraceRecorder

SC = validate_scenario({"kind": "shaft_r2r",
                        "handover": {"hold_timeout_s": 5.0, "marker_timeout_s": 5.0}})


class FakeModel:
    """Kinematics double: identity pose, payload calls recorded, no named frames."""

    frame_names: list[str] = []

    def __init__(self) -> None:
        self.payload: list[Any] = []

    def fk(self, q: np.ndarray) -> np.ndarray:
        return np.eye(4)

    def set_payload(self, mass_kg: float, *args: Any) -> None:
        self.payload.append(mass_kg)


class FakeObserver:
    """Observer double: bias re-estimations are recorded; ``calibrating`` is scripted."""

    dt_s = 0.001

    def __init__(self) -> None:
        self.calibrations: list[int] = []
        self.calibrating = False

    def calibrate_bias(self, n_ticks: int) -> None:
        self.calibrations.append(n_ticks)


class FakeControl:
    """Controller double: scripted motion-done flag, pose error and wrench."""

    def __init__(self) -> None:
        self.observer = FakeObserver()
        self.model = FakeModel()
        self.goal = None
        self.goals: list[Any] = []
        self.trajectory_done = False
        self.error = (0.0, 0.0)
        self.wrench_ee = np.zeros(6)
        raw = np.zeros(6)
        self.status = SimpleNamespace(T_base_ee=np.eye(4),
                                      observer=SimpleNamespace(wrench_ee_raw=raw))

    def set_goal(self, goal: Any) -> None:
        self.goal = goal
        self.goals.append(goal)

    def pose_error(self) -> tuple[float, float]:
        return self.error


class FakeGripper:
    """Gripper double: the width is scripted, commands are recorded."""

    def __init__(self, width: float = 0.08) -> None:
        self.width_m = width
        self.commands: list[str] = []

    def open(self) -> None:
        self.commands.append("open")

    def close(self, force_N: float) -> None:
        self.commands.append(f"close {force_N:g}")


@dataclass
class FakeRobot:
    """Robot double: joints at zero, the fake gripper."""

    gripper: FakeGripper = field(default_factory=FakeGripper)

    def read(self) -> JointState:
        z = np.zeros(7)
        return JointState(z, z, z)


class FakeCamera:
    """A camera that returns a new frame stamped with the context's time at every call."""

    def __init__(self, ctx_ref: list) -> None:
        self.ctx_ref = ctx_ref

    def capture(self, downscale: int = 1) -> RGBDFrame:
        t = self.ctx_ref[0].t_s
        return RGBDFrame(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32),
                         np.eye(3), np.eye(4), t)


class ScriptedDetector:
    """Detector double returning a scripted list."""

    def __init__(self) -> None:
        self.result: list = []

    def detect(self, rgb: np.ndarray) -> list:
        return list(self.result)


class ScriptedEstimator:
    """Grasp-estimator double: returns the scripted estimate, or raises when it is None."""

    def __init__(self) -> None:
        self.estimate = None

    def estimate_frame(self, dets: list, frame: RGBDFrame) -> Any:
        if self.estimate is None:
            raise ValueError("no shaft")
        return self.estimate


class ScriptedTracker:
    """Marker-tracker double: a fixed marker pose facing the camera, or nothing."""

    def __init__(self) -> None:
        self.visible = False
        self.p_m = np.array([0.0, 0.0, 0.4])
        self.R = rot_x(np.pi)  # z of the marker toward the camera

    def track(self, frame: RGBDFrame, marker_id: int) -> Any:
        if not self.visible:
            return None
        return SimpleNamespace(T_cam_marker=make_T(self.R, self.p_m))


GRASP = SimpleNamespace(class_name="CSI", cogwheel_dir_base=np.array([1.0, 0.0, 0.0]),
                        p_base_grasp_m=np.array([0.4, 0.3, 0.03]))


def make_ctx(agent: str) -> AgentContext:
    ref: list = []
    perception = Perception(detector=ScriptedDetector(), grasp_estimator=ScriptedEstimator(),
                            marker_tracker=ScriptedTracker(),
                            stability=StabilityMonitor(0.005, hold_s=0.5))
    kn = Knowledge(T_base_box_nominal=np.eye(4), T_base_exchange=np.eye(4),
                   T_marker_tcp=make_T(rot_y(np.pi / 2), [0.0, 0.0, 0.0]),
                   shaft_specs=dict(SHAFT_SPECS), T_tcp_cam=np.eye(4))
    ctx = AgentContext(0.0, agent, SC, FakeRobot(), FakeControl(), FakeCamera(ref), perception,
                       kn)
    ref.append(ctx)
    return ctx


def enter(machine: StateMachine, ctx: AgentContext, path: str, rec: TraceRecorder) -> None:
    """Start ``machine`` directly in the state at dotted ``path``."""
    machine.add_listener(rec)
    machine.start(ctx, at=path)


def run_until(machine: StateMachine, ctx: AgentContext, rec: TraceRecorder, script, *,
              max_ticks: int = 4000, dt: float = 0.01) -> Any:
    """Tick at 100 Hz, calling ``script(ctx, k)`` before each tick, until a transition."""
    n0 = len(rec.transitions)
    for k in range(max_ticks):
        script(ctx, k)
        machine.tick(ctx)
        if len(rec.transitions) > n0:
            return rec.transitions[n0]
        ctx.t_s += dt
    raise AssertionError(f"no transition after {max_ticks} ticks")


def arrive(ctx: AgentContext, k: int) -> None:
    ctx.control.trajectory_done = True
    ctx.control.error = (0.0, 0.0)


def stall(ctx: AgentContext, k: int) -> None:
    ctx.control.trajectory_done = True
    ctx.control.error = (0.2, 0.5)


def moving(ctx: AgentContext, k: int) -> None:
    ctx.control.trajectory_done = False


def width(w: float, then=None):
    def script(ctx: AgentContext, k: int) -> None:
        ctx.robot.gripper.width_m = w
        if then is not None:
            then(ctx, k)
    return script


def detect_found(ctx, k):
    arrive(ctx, k)
    ctx.perception.grasp_estimator.estimate = GRASP


def detect_none(ctx, k):
    arrive(ctx, k)
    ctx.perception.grasp_estimator.estimate = None


QUIET_TICKS = round(SC.handover.noise_check_s / 0.01) + 5  # the hold's check of its estimate


def pulled(ctx, k):  # a pull once the giver has checked its estimate's scatter
    ctx.robot.gripper.width_m = 0.024
    ctx.control.wrench_ee = np.array([-4.0 if k > QUIET_TICKS else 0.0, 0, 0, 0, 0, 0])


def holding_still(ctx, k):
    ctx.robot.gripper.width_m = 0.024
    ctx.control.wrench_ee = np.zeros(6)


def scattering(ctx, k):  # +-2 N, tick by tick, through the hold's noise check
    holding_still(ctx, k)
    ctx.control.wrench_ee = np.array([2.0 if k % 2 else -2.0, 0, 0, 0, 0, 0])


def marker_visible(ctx, k):
    ctx.perception.marker_tracker.visible = True


def marker_hidden(ctx, k):
    ctx.perception.marker_tracker.visible = False


def contact(ctx, k):
    ctx.control.trajectory_done = False
    ctx.control.wrench_ee = np.array([0, 0, -2.0 if k > 3 else 0.0, 0, 0, 0])


def travel_done(ctx, k):
    ctx.control.trajectory_done = k > 3
    ctx.control.wrench_ee = np.zeros(6)


def pull_then_release(ctx, k):
    ctx.robot.gripper.width_m = 0.046
    ctx.control.trajectory_done = k > 50
    f = 5.0 if k < 40 else 2.0
    ctx.control.wrench_ee = np.array([0, 0, f, 0, 0, 0])
    ctx.control.status.observer.wrench_ee_raw[:] = [0, 0, f + 3.0, 0, 0, 0]


def slipping(ctx, k):
    """The pull loads a grip that slides along the shaft: the width narrows 0.1 mm a tick."""
    ctx.robot.gripper.width_m = 0.046 - 1e-4 * k
    ctx.control.trajectory_done = False
    ctx.control.wrench_ee = np.array([0, 0, 5.0, 0, 0, 0])


def pull_forever(ctx, k):
    ctx.robot.gripper.width_m = 0.046
    ctx.control.trajectory_done = False
    ctx.control.wrench_ee = np.array([0, 0, 5.0 + 0.01 * k, 0, 0, 0])


def oscillating(lo: float, hi: float):
    """A gripper width that never settles (alternates every tick)."""
    def script(ctx: AgentContext, k: int) -> None:
        ctx.robot.gripper.width_m = lo + (hi - lo) * (k % 2)
    return script


CSI = SHAFT_SPECS["CSI"]
CSI_WIDTH_M = 2 * CSI.radius_m


def shaft_on_board(ctx: AgentContext) -> None:
    """A detected CSI shaft on the blackboard, as Detect leaves it."""
    ctx.blackboard["grasp"] = GRASP
    ctx.blackboard["descend.goal"] = np.eye(4)


def marker_on_board(ctx: AgentContext) -> None:
    """A stable marker pose on the blackboard, as WaitStableMarker leaves it."""
    ctx.blackboard["T_base_marker"] = make_T(rot_x(np.pi), [0.5, 0.0, 0.35])


def no_payload_change(ctx: AgentContext) -> None:
    assert ctx.control.model.payload == []


def csi_payload_set(ctx: AgentContext) -> None:
    assert ctx.control.model.payload == [pytest.approx(CSI.mass_kg)]


def payload_cleared(ctx: AgentContext) -> None:
    assert ctx.control.model.payload == [0.0]


@dataclass(frozen=True)
class Drive:
    """How a test drives one edge: the state path it starts in, the scripted sensors, what
    is put on the blackboard first, and what else it checks after the transition."""

    start: str
    script: Callable[[AgentContext, int], None]
    prep: Callable[[AgentContext], None] | None = None
    check: Callable[[AgentContext], None] | None = None


def shaft(start: str, script, check=None) -> Drive:
    return Drive(start, script, shaft_on_board, check)


def marker(start: str, script) -> Drive:
    return Drive(start, script, marker_on_board)


# every edge (source path, outcome, target path) of the two machines, at every depth
GIVER_EDGES = {
    ("detect", "found", "grasp"): Drive("detect", detect_found),
    ("detect", "not_found", "detect_failed"): Drive("detect", detect_none),
    ("detect", "timeout", "detect_failed"): Drive("detect", moving),
    ("grasp.pregrasp", "arrived", "grasp.descend"): shaft("grasp.pregrasp", arrive),
    ("grasp.pregrasp", "unreachable", "recover"): shaft("grasp.pregrasp", stall),
    ("grasp.pregrasp", "timeout", "recover"): shaft("grasp.pregrasp", moving),
    ("grasp.descend", "arrived", "grasp.close"): shaft("grasp.descend", arrive),
    ("grasp.descend", "unreachable", "recover"): shaft("grasp.descend", stall),
    ("grasp.descend", "timeout", "recover"): shaft("grasp.descend", moving),
    ("grasp.close", "settled", "grasp.verify"): shaft("grasp.close", width(CSI_WIDTH_M)),
    ("grasp.close", "empty", "grasp.missed_grip"): shaft("grasp.close", width(0.0)),
    ("grasp.close", "timeout", "grasp.missed_grip"): shaft("grasp.close",
                                                            oscillating(0.02, 0.04)),
    ("grasp.verify", "held", "grasp.lift"): shaft("grasp.verify", width(CSI_WIDTH_M),
                                                   csi_payload_set),
    ("grasp.verify", "missed", "grasp.missed_grip"): shaft("grasp.verify",
                                                            width(CSI_WIDTH_M + 0.015),
                                                            no_payload_change),
    ("grasp.lift", "arrived", "grasp.grasped"): shaft("grasp.lift", arrive),
    ("grasp.lift", "unreachable", "recover"): shaft("grasp.lift", stall),
    ("grasp.lift", "timeout", "recover"): shaft("grasp.lift", moving),
    ("grasp", "grasped", "transport"): shaft("grasp.lift", arrive),
    ("grasp", "missed_grip", "recover"): shaft("grasp.verify", width(0.0), no_payload_change),
    ("recover", "settled", "grasp_failed"): Drive("recover", width(0.08)),
    ("recover", "timeout", "grasp_failed"): Drive("recover", oscillating(0.0, 0.08)),
    ("transport", "arrived", "hold"): Drive("transport", width(0.024, arrive)),
    ("transport", "unreachable", "transport_failed"): Drive("transport", width(0.024, stall)),
    ("transport", "timeout", "transport_failed"): Drive("transport", width(0.024, moving)),
    ("transport", "lost", "object_lost"): Drive("transport", width(0.0, moving)),
    ("hold", "pulled", "release"): Drive("hold", pulled),
    ("hold", "lost", "object_lost"): Drive("hold", width(0.0)),
    ("hold", "timeout", "receiver_absent"): Drive("hold", holding_still),
    ("hold", "too_noisy", "receiver_absent"): Drive("hold", scattering),
    ("release", "settled", "retreat"): Drive("release", width(0.08), check=payload_cleared),
    ("release", "timeout", "retreat"): Drive("release", oscillating(0.02, 0.08)),
    ("retreat", "arrived", "done"): Drive("retreat", arrive),
    ("retreat", "unreachable", "retreat_failed"): Drive("retreat", stall),
    ("retreat", "timeout", "retreat_failed"): Drive("retreat", moving),
}

RECEIVER_EDGES = {
    ("wait_marker", "stable", "align"): Drive("wait_marker", marker_visible),
    ("wait_marker", "timeout", "marker_never_stable"): Drive("wait_marker", marker_hidden),
    ("align.orient", "arrived", "align.onto_axis"): marker("align.orient", arrive),
    ("align.orient", "unreachable", "align_failed"): marker("align.orient", stall),
    ("align.orient", "timeout", "align_failed"): marker("align.orient", moving),
    ("align.onto_axis", "arrived", "align.aligned"): marker("align.onto_axis", arrive),
    ("align.onto_axis", "unreachable", "align_failed"): marker("align.onto_axis", stall),
    ("align.onto_axis", "timeout", "align_failed"): marker("align.onto_axis", moving),
    ("align", "aligned", "approach"): marker("align.onto_axis", arrive),
    ("approach", "contact", "close"): Drive("approach", contact),
    ("approach", "no_contact", "back_off"): Drive("approach", travel_done),
    ("back_off", "arrived", "no_contact"): Drive("back_off", arrive),
    ("back_off", "unreachable", "no_contact"): Drive("back_off", stall),
    ("back_off", "timeout", "no_contact"): Drive("back_off", moving),
    ("close", "settled", "pull_away"): Drive("close", width(0.046)),
    ("close", "empty", "open_empty"): Drive("close", width(0.0)),
    ("close", "timeout", "open_empty"): Drive("close", oscillating(0.02, 0.04)),
    ("open_empty", "settled", "grasp_failed"): Drive("open_empty", width(0.08)),
    ("open_empty", "timeout", "grasp_failed"): Drive("open_empty", oscillating(0.02, 0.08)),
    ("pull_away", "holding", "done"): Drive("pull_away", pull_then_release),
    ("pull_away", "lost", "object_lost"): Drive("pull_away", width(0.0)),
    ("pull_away", "slipping", "grip_slipping"): Drive("pull_away", slipping),
    ("pull_away", "timeout", "giver_kept"): Drive("pull_away", pull_forever),
}

MACHINES = {"giver": giver_machine, "receiver": receiver_machine}

# the edges these tests drive, for the coverage meta-test (tests/test_edge_coverage.py):
# (kind, agent, source path, outcome, target path) -> how
EDGE_TESTS = {("shaft_r2r", agent, *edge): drive
              for agent, table in (("giver", GIVER_EDGES), ("receiver", RECEIVER_EDGES))
              for edge, drive in table.items()}


@pytest.mark.parametrize("edge", list(EDGE_TESTS), ids=lambda e: f"{e[1]}-{e[2]}-{e[3]}")
def test_transition(edge):
    """Started in the edge's state, under the scripted sensors, the machine leaves that state
    with the edge's outcome into the edge's target (bubbling through composites)."""
    _, agent, path, outcome, target = edge
    drive_edge(MACHINES[agent](SC), make_ctx(agent), agent, path, outcome, target,
               EDGE_TESTS[edge])


def drive_edge(machine: StateMachine, ctx: AgentContext, agent: str, path: str, outcome: str,
               target: str, drive: Drive) -> None:
    """Drive ``machine`` from ``drive.start`` under ``drive.script``; assert that ``path``
    leaves with ``outcome`` into ``target`` (and ``drive.check``). Shared by every kind whose
    machine has these states (the robot-to-human giver's tests too)."""
    rec = TraceRecorder()
    if drive.prep is not None:
        drive.prep(ctx)
    enter(machine, ctx, drive.start, rec)
    # children may move first (a composite edge starts in one of its children)
    for _ in range(10):
        run_until(machine, ctx, rec, drive.script)
        mine = [r for r in rec.transitions if r.source == path]
        if mine:
            break
    else:
        raise AssertionError(f"no transition from {path}: {rec.transitions}")
    r = mine[0]
    assert (r.source, r.outcome, r.target, r.agent) == (path, outcome, target, agent)
    if drive.check is not None:
        drive.check(ctx)


def test_marker_seen_edge_on_never_counts():
    """A still marker whose normal is 80 deg off the line of sight (edge-on, as the giver
    carries it) never makes the receiver stable: it times out with no marker seen; the same
    marker facing the camera is stable."""
    machine = receiver_machine(SC)
    ctx = make_ctx("receiver")
    rec = TraceRecorder()
    tracker = ctx.perception.marker_tracker
    tracker.visible = True
    tracker.R = rot_x(np.pi) @ rot_y(np.radians(80.0))
    enter(machine, ctx, "wait_marker", rec)
    r = run_until(machine, ctx, rec, lambda c, k: None)
    assert (r.outcome, r.target) == ("timeout", "marker_never_stable")
    assert ctx.blackboard["marker_seen"] == 0
    tracker.R = rot_x(np.pi) @ rot_y(np.radians(20.0))  # within the allowed view angle
    machine = receiver_machine(SC)
    rec = TraceRecorder()
    enter(machine, ctx, "wait_marker", rec)
    r = run_until(machine, ctx, rec, lambda c, k: None)
    assert (r.outcome, r.target) == ("stable", "align")
    assert ctx.blackboard["marker_seen"] > 0


def test_hold_never_releases_on_timeout():
    """A hold that times out keeps the gripper closed and commands a rigid hold."""
    machine = giver_machine(SC)
    ctx = make_ctx("giver")
    rec = TraceRecorder()
    enter(machine, ctx, "hold", rec)
    r = run_until(machine, ctx, rec, holding_still)
    assert r.target == "receiver_absent"
    assert "open" not in ctx.robot.gripper.commands
    assert ctx.control.goal.mode == "rigid"


def test_release_only_below_threshold():
    """The giver does not release at -2.9 N (above the -3 N threshold) but does at -3.1 N,
    once it has read it at every FSM tick over handover.release_confirm_s."""
    machine = giver_machine(SC)
    ctx = make_ctx("giver")
    rec = TraceRecorder()
    enter(machine, ctx, "hold", rec)

    def weak(c, k):
        holding_still(c, k)
        c.control.wrench_ee = np.array([-2.9, 0, 0, 0, 0, 0])

    for _ in range(100):
        weak(ctx, 0)
        machine.tick(ctx)
        ctx.t_s += 0.01
    assert not rec.transitions
    ctx.control.wrench_ee = np.array([-3.1, 0, 0, 0, 0, 0])
    confirm_ticks = round(SC.handover.release_confirm_s / 0.01)
    assert confirm_ticks >= 2
    t0 = ctx.t_s
    r = run_until(machine, ctx, rec, lambda c, k: None)  # the clock stops at the transition
    assert round((ctx.t_s - t0) / 0.01) == confirm_ticks
    assert r.outcome == "pulled"
    assert ctx.blackboard["release_force_N"] == pytest.approx(-3.1)
    assert ctx.blackboard["release_confirmed_s"] == pytest.approx(SC.handover.release_confirm_s)


def test_a_ringing_estimate_is_no_pull():
    """An estimate that crosses the release threshold for single ticks, however deep (an
    arm ringing under latency, torque-sensor noise), never releases the shaft; the count
    starts again at each tick above the threshold. release_confirm_s=0 is the paper's
    first-tick release."""
    from dataclasses import replace

    def ring(c, k):  # -8 N every third tick, +6 N between, after a quiet check
        holding_still(c, k)
        if k > QUIET_TICKS:
            c.control.wrench_ee = np.array([-8.0 if k % 3 == 0 else 6.0, 0, 0, 0, 0, 0])

    for confirm_s, released in ((SC.handover.release_confirm_s, False), (0.0, True)):
        sc = replace(SC, handover=replace(SC.handover, release_confirm_s=confirm_s))
        machine = giver_machine(sc)
        ctx = make_ctx("giver")
        rec = TraceRecorder()
        enter(machine, ctx, "hold", rec)
        for k in range(1, 301 + QUIET_TICKS):
            ring(ctx, k)
            machine.tick(ctx)
            ctx.t_s += 0.01
            if rec.transitions:
                break
        assert bool(rec.transitions) == released, confirm_s


def test_gripper_open_never_reports_empty():
    """WaitGripper opening reports 'settled' even when the width stays small."""
    from fsm_handover.states.motion import WaitGripper

    st = WaitGripper("w", "open", still_s=0.1)
    ctx = make_ctx("giver")
    ctx.robot.gripper.width_m = 0.0
    st.on_enter(ctx)
    out = None
    for _ in range(100):
        ctx.t_s += 0.01
        out = st.step(ctx)
        if out:
            break
    assert out == "settled"


def test_hold_rebiases_at_standstill_and_never_releases_meanwhile():
    """Entering hold re-estimates the observer's bias over handover.rebias_s (200 ticks at
    1 kHz); while it runs even a strong f_x is no pull; after it the threshold acts."""
    machine = giver_machine(SC)
    ctx = make_ctx("giver")
    rec = TraceRecorder()
    ctx.control.observer.calibrating = True
    enter(machine, ctx, "hold", rec)
    assert ctx.control.observer.calibrations == [round(SC.handover.rebias_s / 0.001)]
    ctx.control.wrench_ee = np.array([-10.0, 0, 0, 0, 0, 0])
    for _ in range(20):
        machine.tick(ctx)
        ctx.t_s += 0.01
    assert not rec.transitions
    ctx.control.observer.calibrating = False
    check = round(SC.handover.noise_check_s / 0.01) + 1  # a steady -10 N scatters by 0 N
    for _ in range(check + round(SC.handover.release_confirm_s / 0.01) + 1):
        assert not rec.transitions
        machine.tick(ctx)
        ctx.t_s += 0.01
    assert rec.transitions[-1].outcome == "pulled"


def test_a_giver_whose_estimate_scatters_never_releases():
    """The hold measures its estimate's scatter over handover.noise_check_s after the
    re-estimation: scattering more than handover.noise_limit_N (+-2 N, std 2 N over a 1 N
    limit) it notes hold.too_noisy and leaves by `too_noisy` to receiver_absent with the
    keep-holding action, never through a release, however the estimate goes on. Within the
    limit (+-0.5 N) a lasting -10 N after the check releases it."""
    for amp, released in ((2.0, False), (0.5, True)):
        machine = giver_machine(SC)
        ctx = make_ctx("giver")
        rec = TraceRecorder()
        enter(machine, ctx, "hold", rec)

        def script(c, k, amp=amp):
            holding_still(c, k)
            f = (amp if k % 2 else -amp) if k <= QUIET_TICKS else -10.0
            c.control.wrench_ee = np.array([f, 0, 0, 0, 0, 0])

        r = run_until(machine, ctx, rec, script, max_ticks=QUIET_TICKS + 100)
        if released:
            assert (r.outcome, r.target) == ("pulled", "release")
            assert ctx.blackboard["hold_noise_N"] == pytest.approx(0.5, abs=0.02)
            assert not any(e[1] == "hold.too_noisy" for e in ctx.events)
        else:
            assert (r.outcome, r.target) == ("too_noisy", "receiver_absent")
            assert r.t_s == pytest.approx(SC.handover.noise_check_s, abs=0.011)
            assert ctx.blackboard["hold_noise_N"] == pytest.approx(2.0, abs=0.02)
            assert [e[1] for e in ctx.events] == ["hold.too_noisy"]
            assert ctx.control.goal.label == "keep_holding"
            assert "open" not in ctx.robot.gripper.commands


def test_release_with_a_clearance_leaves_before_the_gripper_is_fully_open():
    """`handover.release_clear_m`: the release settles as soon as the fingers stand that much
    wider than they held the shaft, while the gripper still opens; without it (the
    robot-to-robot default) only once it is fully open and still."""
    from dataclasses import replace

    def opening(ctx, k):  # 2.4 cm held, opening at 0.1 m/s to 8 cm
        ctx.robot.gripper.width_m = min(0.08, 0.024 + 0.001 * k)

    for clear, want_w in ((0.02, 0.044), (None, 0.08)):
        sc = replace(SC, handover=replace(SC.handover, release_clear_m=clear))
        machine = giver_machine(sc)
        ctx = make_ctx("giver")
        ctx.robot.gripper.width_m = 0.024
        rec = TraceRecorder()
        enter(machine, ctx, "release", rec)
        r = run_until(machine, ctx, rec, opening)
        assert (r.source, r.outcome, r.target) == ("release", "settled", "retreat")
        assert ctx.robot.gripper.width_m == pytest.approx(want_w, abs=1.5e-3), clear


def test_approach_stands_still_while_rebiasing_then_moves():
    """The receiver's approach holds its pose while the bias is re-estimated, then moves
    along z_e; a contact force during the re-estimation is not a contact."""
    machine = receiver_machine(SC)
    ctx = make_ctx("receiver")
    rec = TraceRecorder()
    ctx.control.observer.calibrating = True
    enter(machine, ctx, "approach", rec)
    assert ctx.control.goal.label == "rebias"
    ctx.control.wrench_ee = np.array([0, 0, -5.0, 0, 0, 0])
    for _ in range(5):
        machine.tick(ctx)
    assert not rec.transitions
    assert ctx.control.goal.label == "rebias"
    ctx.control.observer.calibrating = False
    ctx.control.wrench_ee = np.zeros(6)
    machine.tick(ctx)
    assert ctx.control.goal.label == "approach"
    assert not rec.transitions


def test_a_noisy_estimate_is_no_contact():
    """The approach concludes contact only on an estimate beyond the contact threshold at
    every FSM tick over handover.contact_confirm_s: single-tick dips to -4 N (torque-sensor
    noise) never do, a lasting -1.5 N does, after that window; 0 is the first tick."""
    from dataclasses import replace

    confirm_ticks = round(SC.handover.contact_confirm_s / 0.01)
    assert confirm_ticks >= 2
    for confirm_s in (SC.handover.contact_confirm_s, 0.0):
        sc = replace(SC, handover=replace(SC.handover, contact_confirm_s=confirm_s))
        machine = receiver_machine(sc)
        ctx = make_ctx("receiver")
        ctx.control.observer.calibrating = False
        rec = TraceRecorder()
        enter(machine, ctx, "approach", rec)
        ctx.control.trajectory_done = False
        for k in range(1, 200):
            ctx.control.wrench_ee = np.array([0, 0, -4.0 if k % 3 == 0 else 0.5, 0, 0, 0])
            machine.tick(ctx)
            ctx.t_s += 0.01
            if rec.transitions:
                break
        assert bool(rec.transitions) == (confirm_s == 0.0), confirm_s
        if confirm_s == 0.0:
            continue
        ctx.control.wrench_ee = np.array([0, 0, -1.5, 0, 0, 0])
        t0 = ctx.t_s
        r = run_until(machine, ctx, rec, lambda c, k: None)
        assert round((ctx.t_s - t0) / 0.01) == confirm_ticks
        assert r.outcome == "contact"
        assert ctx.blackboard["contact_force_N"] == pytest.approx(-1.5)
        assert ctx.blackboard["contact_t_s"] == pytest.approx(t0)


def _pull_steps(ctx, machine, rec, f_of_k, n=400):
    ctx.robot.gripper.width_m = 0.046
    for k in range(n):
        ctx.control.trajectory_done = k > 50
        f = f_of_k(k)
        ctx.control.wrench_ee = np.array([0, 0, f, 0, 0, 0])
        ctx.control.status.observer.wrench_ee_raw[:] = [0, 0, f + 3.0, 0, 0, 0]
        machine.tick(ctx)
        ctx.t_s += 0.01
        if rec.transitions:
            return rec.transitions[-1]
    return None


def test_pull_away_concludes_holding_through_sensor_noise_but_not_while_stretching():
    """After the giver lets go, a dead-zoned f_z of 2.2 N with 0.9 N of white noise (what the
    `lab` torque sensors and encoders give) is a steady load: `holding`. A load that keeps
    growing by 5 N/s (the arms still moving apart against the giver's admittance) is not,
    noise or not."""
    rng = np.random.default_rng(0)
    for name, f_of_k, want in (
        ("noisy load", lambda k: 5.0 if k < 40 else max(0.0, 2.2 + rng.normal(0, 0.9)),
         "holding"),
        ("stretching", lambda k: 2.0 + 0.05 * k + rng.normal(0, 0.3), None),
    ):
        machine = receiver_machine(SC)
        ctx = make_ctx("receiver")
        rec = TraceRecorder()
        enter(machine, ctx, "pull_away", rec)
        r = _pull_steps(ctx, machine, rec, f_of_k)
        assert (None if r is None else r.outcome) == want, name


def test_sustained_needs_the_condition_at_every_tick_of_its_window():
    """`Sustained` (the giver's release and the receiver's contact confirmation): True at the
    first tick that ends an unbroken run spanning its window; a tick without the condition
    starts the run again; a window of 0 is the first tick."""
    from fsm_handover.states.motion import Sustained

    s = Sustained(0.03)
    assert [s.update(c, 0.01 * k) for k, c in enumerate([1, 1, 0, 1, 1, 1, 1])] == [
        False, False, False, False, False, False, True]
    assert s.since == pytest.approx(0.03)
    s.reset()
    assert s.since is None
    assert Sustained(0.0).update(True, 5.0)


def test_pull_away_takes_a_narrowing_grip_for_a_slip_and_stops_pulling():
    """The grip narrowing 3 mm below its width at the pull's start is a slip (the shaft
    sliding in the fingers: the giver must not be made to let go); 2.9 mm (a grip settling
    onto the shaft: 2.3 mm in a successful CSI pull) is not. On a slip the machine stops
    pulling where it is and keeps the grip."""
    for drop_m, want in ((0.0031, "slipping"), (0.0029, None)):
        machine = receiver_machine(SC)
        ctx = make_ctx("receiver")
        rec = TraceRecorder()
        ctx.robot.gripper.width_m = 0.046
        enter(machine, ctx, "pull_away", rec)
        out = None
        for k in range(60):
            ctx.t_s += 0.01
            ctx.robot.gripper.width_m = 0.046 - min(drop_m, 1e-4 * k)
            ctx.control.trajectory_done = False
            ctx.control.wrench_ee = np.array([0, 0, 5.0, 0, 0, 0])
            machine.tick(ctx)
            left = [r for r in rec.transitions if r.source == "pull_away"]
            if left:
                out = left[0]
                break
        assert (None if out is None else out.outcome) == want, drop_m
        if want:
            assert out.target == "grip_slipping"
            assert ctx.control.goal.label == "stop_pulling"
