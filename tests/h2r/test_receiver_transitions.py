"""One test per transition of the receiver machine, driven by a scripted robot double."""

from dataclasses import replace

import numpy as np
import pytest

from fsm_handover.agent import AgentContext
from fsm_handover.perception.object_tracker import ClassModel, ObjectEstimate
from fsm_handover.sim_backends.tactile import TactileReading
from fsm_handover.states.h2r.agent import HandStatus, ReachPreview, ReachStatus
from fsm_handover.states.h2r.machine import TRANSITIONS, build_receiver_machine

NONE = TactileReading(0.0, (), False, False, False, False, 0)
GRIP = replace(NONE, links=("grip_pad", "palm_link"), grip=True, palm=True)
HELD = replace(GRIP, fingers=3)
ARM = replace(NONE, links=("forearm_link",), arm=True)
FINGER = replace(NONE, links=("link_3.0",), hand_other=True, fingers=1)


def estimate(t_s: float, p=(0.0, -0.35, 0.1)) -> ObjectEstimate:
    return ObjectEstimate(t_s, "bottle", np.array(p), np.array([0.0, 0.0, 1.0]),
                          np.array(p) + [0, 0, 0.03], 0.032, np.zeros((0, 3)), 100)


class ScriptedIO:
    """A robot double whose senses are set by the test (nothing moves by itself)."""

    def __init__(self) -> None:
        self.latest = None
        self.last_seen_s = None
        self.class_mass_kg = 0.3
        self.class_models = {"bottle": ClassModel(0.032, 0.3, 0.098, seek_m=0.04)}
        self.status = ReachStatus("reach", 0.1, 0.5, 1.0, False, False, 0.5)
        self.hand = HandStatus(False, False, 1.0)
        self.touch = NONE
        self.load = 0.0
        self.force = (0.0, 0.0, -3.0)
        self.calls: list[str] = []
        self.reach_goals: list = []

    def perception_on(self, on):
        self.calls.append(f"perception_{on}")

    def reach(self, goal, p_goal_m=None, speed_mps=None):
        self.calls.append("reach")
        self.reach_goals.append((goal, p_goal_m, speed_mps))

    def reach_status(self):
        return self.status

    def preview_reach(self, goal, legs):
        self.calls.append("preview")
        return ReachPreview(True, len(legs), 0.0, 1.0)

    def grip_pose(self):
        return np.eye(4)

    def hold(self, at_measured=False):
        self.calls.append("hold_measured" if at_measured else "hold")

    def lift(self, dz_m, speed_mps):
        self.calls.append("lift")

    def yield_to_contact(self, tau_s, max_m):
        self.calls.append("yield")

    def move_linear(self, dp, speed_mps):
        self.calls.append("move_linear")

    def zero_load(self):
        self.calls.append("zero_load")

    def commit_class(self, name):
        self.calls.append(f"class_{name}")

    def class_model(self, name):
        return self.class_models[name]

    def retract(self, duration_s):
        self.calls.append("retract")

    def open_hand(self):
        self.calls.append("open")

    def close_hand(self):
        self.calls.append("close")

    def squeeze_hand(self):
        self.calls.append("squeeze")

    def hand_status(self):
        return self.hand

    def tactile(self):
        return self.touch

    def load_N(self):
        return self.load

    def hand_force_N(self):
        return np.array(self.force)

    def set_compliant(self, on):
        self.calls.append(f"compliant_{on}")


WATCHING = {"reach": {"moved_m": 0.12}}  # the reach's watch on (off by default)


def run_state(name: str, setup, steps: int = 400, dt: float = 0.01, params=None,
              io=None):
    """Enter ``name`` of a fresh machine (``params`` for the states, default ``WATCHING``),
    apply ``setup(io, ctx, t)`` each tick, return the first transition leaving that state."""
    m = build_receiver_machine(WATCHING if params is None else params)
    io = ScriptedIO() if io is None else io
    ctx = AgentContext(agent="receiver", robot=io)
    records = []
    m.add_listener(records.append)
    m.start(ctx)
    ctx.blackboard["estimate"] = estimate(0.0)
    if name != "detect":
        m.states["detect"].on_exit(ctx, "x")
        m._enter(ctx, name)
    for k in range(steps):
        ctx.t_s = k * dt
        setup(io, ctx, ctx.t_s)
        m.tick(ctx)
        out = [r for r in records if r.source == name]
        if out:
            return out[0], io, ctx
    raise AssertionError(f"state {name} did not leave within {steps} ticks")


def _goal_ctx(io, ctx, t):
    if "estimate" not in ctx.blackboard:
        ctx.blackboard["estimate"] = estimate(t)


def _reached(io, ctx, t):
    _goal_ctx(io, ctx, t)
    io.status = ReachStatus("reach", 0.002, 0.01, 1.0, True, False, 0.01)
    io.touch = GRIP


def _stall(io, ctx, t):
    _goal_ctx(io, ctx, t)
    io.status = ReachStatus("reach", 0.2, 1.0, 1.0, False, False, 1.0)


def _object_moved(io, ctx, t):  # the person takes the object 0.1 m away during the reach
    _goal_ctx(io, ctx, t)
    io.status = ReachStatus("reach", 0.2, 1.0, 1.0, False, False, 0.2)
    if t > 0.05:
        io.latest, io.last_seen_s = estimate(t, (0.0, -0.50, 0.1)), t


def _wrong(io, ctx, t):
    _goal_ctx(io, ctx, t)
    io.touch = FINGER


def _slow(io, ctx, t):  # keeps improving, never arrives
    _goal_ctx(io, ctx, t)
    io.status = ReachStatus("reach", 1.0 - 0.1 * t, 0.5, 1.0, False, False, 0.5)


def _detected(io, ctx, t):
    if t > 0.05:
        io.latest, io.last_seen_s = estimate(t), t


def _still(io, ctx, t):  # brought in at 0.3 m/s, then held still from t = 0.3 s
    io.latest, io.last_seen_s = estimate(t, (0.0, -0.35 - 0.3 * max(0.3 - t, 0.0), 0.1)), t


def _lost(io, ctx, t):
    io.latest, io.last_seen_s = estimate(0.0), 0.0


def _moving(io, ctx, t):  # never still, never lost
    io.latest, io.last_seen_s = estimate(t, (0.3 * t, -0.35, 0.1)), t


def _grasped(io, ctx, t):
    io.touch, io.hand = HELD, HandStatus(True, True, 0.0)


def _miss(io, ctx, t):
    io.touch, io.hand = NONE, HandStatus(True, True, 0.0)


def _miss_again(io, ctx, t):  # the retry is spent
    ctx.blackboard["grasp_retries"] = 1
    _miss(io, ctx, t)


def _partial(io, ctx, t):  # settled with one finger on the object: no grip, kept
    io.touch, io.hand = replace(GRIP, fingers=1), HandStatus(True, True, 0.0)


def _arm_touch(io, ctx, t):
    io.touch = ARM


def _arm_touch_gripping(io, ctx, t):  # the wrist knocks what three fingers and the palm hold
    io.touch = replace(HELD, links=(*HELD.links, "wrist_3_link"), arm=True)


def _closing(io, ctx, t):  # one finger touching, the hand never settles: no grip, no end
    io.touch, io.hand = replace(GRIP, fingers=1), HandStatus(True, False, 1.0)


def _closing_on_nothing(io, ctx, t):  # nothing touching, the hand never settles
    io.touch, io.hand = NONE, HandStatus(True, False, 1.0)


def _released(io, ctx, t):
    io.touch, io.load = HELD, 3.0
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)


def _dropped(io, ctx, t):
    io.touch = NONE


def _holding(io, ctx, t):  # the human never lets go
    io.touch, io.load = HELD, 0.5
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)


def _done_motion(io, ctx, t):
    io.touch = HELD
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)


def _busy(io, ctx, t):
    io.touch = HELD
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, False, False)


def _tugged(io, ctx, t):  # someone holds on: the force against the lift grows 40 N/s
    _busy(io, ctx, t)
    io.force = (5.0, 0.0, -3.0 - 40.0 * t)


def _retreat_done(io, ctx, t):  # the hand has opened, the motion has ended
    io.hand = HandStatus(False, True, 0.0)
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)


def _retreat_busy(io, ctx, t):
    io.status = ReachStatus("lift", 0.0, 0.0, 1.0, False, False)


CASES = {
    ("detect", "detected"): (_detected, 100),
    ("detect", "timeout"): (lambda io, ctx, t: None, 1100),
    ("track", "still"): (_still, 150),
    ("track", "lost_track"): (_lost, 100),
    ("track", "timeout"): (_moving, 1100),
    ("reach", "reached"): (_reached, 100),
    ("reach", "moved"): (_object_moved, 100),
    ("reach", "unreachable"): (_stall, 400),
    ("reach", "wrong_contact"): (_wrong, 100),
    ("reach", "timeout"): (_slow, 900),
    ("grasp", "grasped"): (_grasped, 100),
    ("grasp", "retry"): (_miss, 100),
    ("grasp", "miss"): (_miss_again, 100),
    ("grasp", "partial_grip"): (_partial, 100),
    ("back_off", "done"): (_retreat_done, 100),
    ("back_off", "timeout"): (_retreat_busy, 400),
    ("grasp", "wrong_contact"): (_arm_touch, 100),
    ("grasp", "wrong_contact_gripping"): (_arm_touch_gripping, 100),
    ("grasp", "timeout"): (_closing_on_nothing, 300),
    ("grasp", "timeout_touching"): (_closing, 300),
    ("take_load", "released"): (_released, 100),
    ("take_load", "dropped"): (_dropped, 100),
    ("take_load", "timeout"): (_holding, 600),
    ("retract", "done"): (_done_motion, 100),
    ("retract", "dropped"): (_dropped, 100),
    ("retract", "tug"): (_tugged, 100),
    ("retract", "timeout"): (_busy, 500),
    ("safe_retreat", "done"): (_retreat_done, 100),
    ("safe_retreat", "timeout"): (_retreat_busy, 400),
    ("safe_hold", "done"): (lambda io, ctx, t: None, 100),
}


# the edges these tests drive, for the coverage meta-test (tests/test_edge_coverage.py):
# (kind, agent, source path, outcome, target path) -> (scripted senses, most ticks)
EDGE_TESTS = {("h2r", "receiver", state, outcome, TRANSITIONS[(state, outcome)]): case
              for (state, outcome), case in CASES.items()}


@pytest.mark.parametrize("edge", sorted(EDGE_TESTS), ids=lambda e: f"{e[2]}-{e[3]}")
def test_transition(edge):
    """The scripted senses drive the state out by this edge, to the table's target."""
    _, _, state, outcome, target = edge
    setup, steps = EDGE_TESTS[edge]
    rec, io, ctx = run_state(state, setup, steps)
    assert (rec.source, rec.outcome, rec.target) == (state, outcome, target)


def test_reach_does_not_end_moved_on_one_stray_estimate_or_a_small_drift():
    """Two estimates 0.15 m off, then estimates 7 cm off (an object partly hidden by the
    arm): Reach goes on (it stalls out later)."""
    def setup(io, ctx, t):
        _stall(io, ctx, t)
        p = (0.0, -0.50, 0.1) if 0.05 < t < 0.07 else (0.0, -0.42, 0.1)
        io.latest, io.last_seen_s = estimate(t, p), t

    rec, _, _ = run_state("reach", setup, 400)
    assert rec.outcome == "unreachable"


def test_track_waits_while_the_object_is_out_of_reach():
    """Held still 1 m from the shoulder the object is never 'still' for Track: it times out;
    brought back within reach, the same stillness ends Track."""
    def far(io, ctx, t):
        io.latest, io.last_seen_s = estimate(t, (0.0, -1.0, 0.1)), t

    rec, _, _ = run_state("track", far, 1100)
    assert rec.outcome == "timeout"
    rec, _, _ = run_state("track", _still, 150)
    assert rec.outcome == "still"


def test_safe_retreat_backs_away_only_once_the_hand_has_opened():
    """SafeRetreat holds still while the hand opens: no motion while its fingers still move
    (they would drag the object out of the person's grip), the back-away once they settle,
    and after ``open_max_s`` even if they never do."""
    moves = {}

    def opening(io, ctx, t):
        io.hand = HandStatus(False, t >= 0.4, 0.0 if t >= 0.4 else 2.0)
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)
        if "move_linear" in io.calls and "t" not in moves:
            moves["t"] = t

    rec, io, _ = run_state("safe_retreat", opening, 200)
    assert rec.outcome == "done"
    assert io.calls.index("open") < io.calls.index("move_linear")
    assert moves["t"] == pytest.approx(0.41, abs=0.011)  # the first tick after settling

    moves.clear()

    def never_settles(io, ctx, t):
        io.hand = HandStatus(False, False, 2.0)
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)
        if "move_linear" in io.calls and "t" not in moves:
            moves["t"] = t

    rec, io, _ = run_state("safe_retreat", never_settles, 200)
    assert rec.outcome == "done"
    assert moves["t"] == pytest.approx(1.01, abs=0.011)


def test_back_off_opens_the_hand_and_keeps_watching_for_the_second_try():
    """BackOff opens the hand, backs away, leaves the camera on and forgets the old estimate;
    a second closing on nothing is a miss (one retry per episode)."""
    rec, io, ctx = run_state("back_off", _retreat_done, 100)
    assert rec.target == "track"
    assert "open" in io.calls
    assert "move_linear" in io.calls
    assert [c for c in io.calls if c.startswith("perception")][-1] == "perception_True"
    assert "estimate" not in ctx.blackboard
    rec, _, ctx = run_state("grasp", _miss, 100)
    assert (rec.outcome, ctx.blackboard["grasp_retries"]) == ("retry", 1)


def test_take_load_does_not_carry_off_an_object_pressed_against_a_holding_hand():
    """A load far above the expected weight (the lift presses against a person who still
    holds the object) is not 'released': TakeLoad waits out its timeout (a safe hold)."""
    def pressing(io, ctx, t):
        _released(io, ctx, t)
        io.load = 10.0  # 3.4 x the 2.94 N expected

    rec, _, _ = run_state("take_load", pressing, 600)
    assert rec.outcome == "timeout"


def test_after_a_retry_track_waits_for_the_object_to_be_presented_again():
    """After a grasp on nothing, an object held still (where the person took it back) is not
    reached for again: Track times out; brought in and held still, it ends Track."""
    def held_still(io, ctx, t):
        ctx.blackboard["grasp_retries"] = 1
        io.latest, io.last_seen_s = estimate(t), t

    def presented(io, ctx, t):
        ctx.blackboard["grasp_retries"] = 1
        _still(io, ctx, t)

    rec, _, _ = run_state("track", held_still, 1100)
    assert rec.outcome == "timeout"
    rec, _, _ = run_state("track", presented, 150)
    assert rec.outcome == "still"


def test_retract_takes_no_swing_of_the_estimate_for_a_tug():
    """What the `lab` arm's estimate does while the retract moves, with nobody holding on: a
    20 N swing against the motion for 20 ms (a joint that sticks as its reference starts), and
    a 30 N change across it, are no tug; the retract ends ``done``. The same 20 N held against
    the motion is one."""
    def swing(io, ctx, t):
        io.touch = HELD
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, t > 0.5, False)
        against = -20.0 if 0.1 <= t < 0.12 else 0.0
        io.force = (30.0 * min(t, 0.3) / 0.3, 0.0, -3.0 + against)

    rec, _, _ = run_state("retract", swing, 100)
    assert rec.outcome == "done"

    def held_on(io, ctx, t):
        _busy(io, ctx, t)
        io.force = (0.0, 0.0, -3.0 - (20.0 if t >= 0.1 else 0.0))

    rec, _, ctx = run_state("retract", held_on, 100)
    assert rec.outcome == "tug"
    assert ctx.blackboard["tug_N"] == pytest.approx(20.0)


def test_retract_stops_to_tell_joint_friction_from_a_tug():
    """Joint friction the robot's model does not know reads as a steady 20 N against the
    motion while the arm moves, and as nothing once it stands still (h2r fault sweep,
    friction x4): Retract stops, finds no pull at a standstill, goes on to its goal against
    the force seen in motion, and ends ``done``. A person who holds on pulls at a standstill
    too: ``tug``."""
    def moving(io) -> bool:
        last = [c for c in io.calls if c in ("move_linear", "hold_measured")]
        return bool(last) and last[-1] == "move_linear"

    def friction(io, ctx, t):
        io.touch = HELD
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, t > 1.0 and moving(io), False)
        io.force = (0.0, 0.0, -3.0 - (20.0 if moving(io) and t >= 0.05 else 0.0))

    rec, io, ctx = run_state("retract", friction, 200)
    assert rec.outcome == "done"
    assert io.calls.count("move_linear") == 2
    assert "hold_measured" in io.calls
    assert [name for _, name, _ in ctx.events].count("retract.tug_check") == 1

    def growing(io, ctx, t):  # a larger reading against the motion after each restart
        io.touch = HELD
        runs = io.calls.count("move_linear")
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, runs >= 6 and moving(io), False)
        io.force = (0.0, 0.0, -3.0 - (20.0 * runs if moving(io) and t >= 0.05 else 0.0))

    rec, io, ctx = run_state("retract", growing, 400)
    assert rec.outcome == "done"
    assert [name for _, name, _ in ctx.events].count("retract.tug_check") == 5

    def person(io, ctx, t):
        friction(io, ctx, t)
        if t >= 0.05:
            io.force = (0.0, 0.0, -3.0 - 20.0)

    rec, io, ctx = run_state("retract", person, 200)
    assert rec.outcome == "tug"
    assert ctx.blackboard["tug_N"] == pytest.approx(20.0)
    assert io.calls.count("move_linear") == 1


def test_grasp_closes_the_hand_with_a_compliant_arm():
    """Grasp holds, switches the arm soft and closes the hand, in that order (the reference
    holds: the yield is off by default), and squeezes at the holding force only once the
    grip holds."""
    rec, io, _ = run_state("grasp", _grasped, 100)
    assert rec.outcome == "grasped"
    i = io.calls.index("hold")
    assert io.calls[i:i + 3] == ["hold", "compliant_True", "close"]
    assert "yield" not in io.calls
    # the squeeze comes after the close, then TakeLoad's lift
    assert io.calls[i + 3:].count("squeeze") == 1
    assert io.calls.index("squeeze") < io.calls.index("lift")


@pytest.mark.parametrize(("touch", "outcome"), [
    (replace(ARM, links=("wrist_3_link", "link_15.0"), fingers=1), "wrong_contact_gripping"),
    (replace(ARM, links=("wrist_3_link", "palm_link"), palm=True), "wrong_contact_gripping"),
    (ARM, "wrong_contact")])
def test_grasp_keeps_a_hand_that_touches_the_object_when_the_arm_touches(touch, outcome):
    """An arm link's touch during the close opens the hand only when neither the palm nor a
    finger touches the object: a hand that touches it may hold an object the person has let
    go of (it was sliding in a three-finger grip), and opening drops it."""
    def setup(io, ctx, t):
        io.touch = touch if t >= 0.1 else NONE
        io.hand = HandStatus(True, False, 1.0)

    rec, io, _ = run_state("grasp", setup, 100)
    assert rec.outcome == outcome
    after_close = io.calls[io.calls.index("close"):]
    # SafeHold squeezes and keeps the hand shut; SafeRetreat opens it
    assert ("open" in after_close) == (outcome == "wrong_contact")


def test_safe_hold_squeezes_the_grip():
    """SafeHold keeps the grip at the holding force, the arm compliant, and never opens."""
    rec, io, _ = run_state("safe_hold", lambda io, ctx, t: None, 100)
    assert rec.outcome == "done"
    entered = io.calls[io.calls.index("compliant_True"):]  # the start opened the hand
    assert entered == ["compliant_True", "hold", "squeeze"]


@pytest.mark.parametrize(("load_N", "outcome"), [(4.6, "released"), (5.3, "timeout"),
                                                 (0.9, "timeout")])
def test_take_load_bounds_a_light_objects_load_by_the_estimates_error(load_N, outcome):
    """A 0.15 kg object (1.47 N, the banana): the load estimate's lab error of a few newtons
    is more than its weight, so the bound above is the weight plus ``load_margin_N`` (3.5 N:
    4.97 N), not twice the weight (2.94 N); 5.3 N is still a lift against a hand that holds
    on, and 0.9 N (under 0.7 of the weight) a person still carrying it."""
    def setup(io, ctx, t):
        io.class_mass_kg = 0.15
        io.touch, io.load = HELD, load_N
        io.status = ReachStatus("lift", 0.0, 0.0, 1.0, True, False)

    rec, _, _ = run_state("take_load", setup, 600)
    assert rec.outcome == outcome


def test_reach_stops_where_the_arm_is_at_a_touch_before_the_goal():
    """A palm touch in the last leg, 3 cm short of the goal (the camera put the surface
    farther than it is), ends Reach at once, the arm held where it is: holding the reference,
    which runs ahead of the arm, would keep pressing into the object and the person's hand."""
    def setup(io, ctx, t):
        _goal_ctx(io, ctx, t)
        in_last_leg = io.calls.count("reach") >= 3  # entry, pre-grasp, then the last leg
        io.status = ReachStatus("reach", 0.03 if in_last_leg else 0.002, 0.01, 1.0,
                                not in_last_leg, False, 0.01)
        io.touch = replace(NONE, links=("palm_link",), palm=True) if in_last_leg else NONE

    rec, io, ctx = run_state("reach", setup, 100)
    assert rec.outcome == "reached"
    assert io.calls.index("hold_measured") < io.calls.index("close")  # before Grasp's
    assert ctx.blackboard["reach_touch"] is True


def test_reach_that_arrives_without_a_touch_seeks_the_surface_farther_on():
    """The last leg arrives and nothing touches: Reach goes on ``seek_m`` along the approach,
    slowly, with the object's capsule moved the same way (the arm may come that much nearer
    to where the object was seen); arriving there without a touch too, the fingers close."""
    def setup(io, ctx, t):
        _goal_ctx(io, ctx, t)
        io.status = ReachStatus("reach", 0.002, 0.01, 1.0, True, False, 0.01)

    rec, io, ctx = run_state("reach", setup, 100)
    assert rec.outcome == "reached"
    assert ctx.blackboard["reach_touch"] is False
    assert io.calls.count("reach") == 4  # entry, pre-grasp, last leg, seek
    goal = ctx.blackboard["goal"]
    seek_goal, p_goal, speed = io.reach_goals[-1]
    state = build_receiver_machine().states["reach"]
    d = seek_goal.p_base_grip_m - goal.p_base_grip_m
    np.testing.assert_allclose(d, state.seek_m * goal.n_base_approach, atol=1e-12)
    if goal.p_base_obj_seg_m is not None:
        np.testing.assert_allclose(seek_goal.p_base_obj_seg_m - goal.p_base_obj_seg_m,
                                   [d, d], atol=1e-12)
    np.testing.assert_array_equal(seek_goal.p_base_human_m, goal.p_base_human_m)
    assert p_goal is None
    assert speed == state.seek_speed_mps
    assert any(name == "reach.seek" for _, name, _ in ctx.events)


@pytest.mark.parametrize(("seek_m", "shift_m"), [(0.0, 0.03), (0.05, 0.015)])
def test_reach_without_its_own_seek_and_shift_takes_the_perceived_class_s(seek_m, shift_m):
    """``seek_m=None`` and ``shift_m=None`` (the scenario's defaults): the reach seeks as far
    and shifts the grasp point as far along the axis as the perceived class's model says (the
    banana's seek of 0 leaves out the seek: its fingers close where the last leg arrived)."""
    def setup(io, ctx, t):
        _goal_ctx(io, ctx, t)
        io.status = ReachStatus("reach", 0.002, 0.01, 1.0, True, False, 0.01)

    io = ScriptedIO()
    io.class_models = {"bottle": ClassModel(0.032, 0.3, 0.098, seek_m=seek_m,
                                            grasp_shift_m=shift_m)}
    params = {**WATCHING, "reach": {**WATCHING["reach"], "seek_m": None, "shift_m": None}}
    rec, io, ctx = run_state("reach", setup, 100, params=params, io=io)
    assert rec.outcome == "reached"
    assert ctx.blackboard["reach_touch"] is False
    assert io.calls.count("reach") == (4 if seek_m else 3)
    goal = ctx.blackboard["goal"]
    d = io.reach_goals[-1][0].p_base_grip_m - goal.p_base_grip_m
    np.testing.assert_allclose(d, seek_m * goal.n_base_approach, atol=1e-12)
    assert any(name == "reach.seek" for _, name, _ in ctx.events) == bool(seek_m)
    # the grasp point lies shift_m along the axis (z) past the estimate's
    est = ctx.blackboard["estimate"]
    along = (goal.p_base_grip_m - est.p_base_grasp_m) @ est.u_base_axis
    assert along == pytest.approx(shift_m, abs=1e-9)


def test_reach_that_stalls_at_the_goal_without_a_touch_seeks_before_it_closes():
    """The last leg stalls within ``preview_tol_m`` of the goal (a constraint holds it) with
    nothing touching: Reach seeks first, and closes only when the seek stalls too."""
    def setup(io, ctx, t):
        _goal_ctx(io, ctx, t)
        in_last_leg = io.calls.count("reach") >= 3
        io.status = ReachStatus("reach", 0.006 if in_last_leg else 0.002, 0.01, 1.0,
                                not in_last_leg, False, 0.01)

    rec, io, ctx = run_state("reach", setup, 500)
    assert rec.outcome == "reached"
    assert io.calls.count("reach") == 4
    assert ctx.blackboard["reach_touch"] is False


def test_grasp_with_yield_lets_the_arm_follow_the_hand_before_it_closes():
    """``states.grasp_yield_s: 0.05`` (``yield_s=0.05``): the arm yields to the hand's
    contacts from before the fingers close."""
    m = build_receiver_machine({"grasp": {"yield_s": 0.05}})
    io = ScriptedIO()
    ctx = AgentContext(agent="receiver", robot=io)
    m.start(ctx)
    m.states["detect"].on_exit(ctx, "x")
    m._enter(ctx, "grasp")
    i = io.calls.index("hold")
    assert io.calls[i:i + 4] == ["hold", "compliant_True", "yield", "close"]
