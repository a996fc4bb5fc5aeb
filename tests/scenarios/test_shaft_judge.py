"""The shaft handover's truth monitor: every physics step checked, true forces on windows."""

from __future__ import annotations

import numpy as np
import pytest

from fsm_handover.scenarios.shaft_r2r.judge import ARM_LINKS, FINGERS, HandoverMonitor, judge

UID = {"shaft": 1, "giver": 2, "receiver": 3, "table": 4, "box": 5}
LINK = {name: i for i, name in enumerate((*ARM_LINKS, *FINGERS))}
NAME = {v: k for k, v in UID.items()}
AXIS = np.array([1.0, 0.0, 0.0])  # the shaft's axis (world x)


def point(a: str, b: str, link_a: int = -1, link_b: int = -1, force=(0.0, 0.0, 0.0)) -> tuple:
    """A pybullet contact tuple in which ``b`` pushes ``a`` with ``force`` (all normal)."""
    f = np.asarray(force, dtype=float)
    fn = float(np.linalg.norm(f))
    n = tuple(f / fn) if fn > 0 else (0.0, 0.0, 1.0)
    z = (0.0, 0.0, 0.0)
    return (0, UID[a], UID[b], link_a, link_b, z, z, n, 0.0, fn, 0.0, z, 0.0, z)


class ScriptedTruth:
    """The truth handle's monitor interface, replaying scripted contacts step by step."""

    def __init__(self) -> None:
        self.step: dict[str, list[tuple]] = {}
        self.z_m = 0.5

    def uid(self, name: str) -> int:
        return UID[name]

    def link_index(self, body: str, link: str) -> int:
        return LINK[link]

    def name_of(self, uid: int, link: int) -> str:
        name = NAME[uid]
        if name in ("giver", "receiver"):
            return f"{name}/{(*ARM_LINKS, *FINGERS)[link]}"
        return name

    def link_names(self, body: str) -> tuple[str, ...]:
        return (*ARM_LINKS, *FINGERS)

    def body_mass_kg(self, name: str) -> float:
        return 0.5

    def body_pose(self, name: str) -> np.ndarray:
        T = np.eye(4)
        T[2, 3] = self.z_m
        return T

    def raw_contacts(self) -> tuple:
        return tuple(c for pts in self.step.values() for c in pts)


def holding(truth: ScriptedTruth, robots=("giver",), axial_N: dict | None = None) -> None:
    """Both fingers of each robot on the shaft (optionally pushing it along its axis)."""
    pts = []
    for r in robots:
        f = (axial_N or {}).get(r, 0.0) / 2 * AXIS
        pts += [point("shaft", r, -1, LINK[fg], f) for fg in FINGERS]
    truth.step = {"shaft": pts}


def run(mon: HandoverMonitor, truth: ScriptedTruth, n: int, t0_s: float, script=None) -> float:
    t = t0_s
    for k in range(n):
        if script is not None:
            script(k)
        t = round(t + 0.001, 6)
        mon.observe(t)
    return t


def test_a_single_step_collision_is_recorded():
    """An arm link touching the table on one physics step only (shorter than the former
    10 ms sampling) is a recorded collision, at that step's time."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)

    def script(k: int) -> None:
        truth.step = ({"receiver": [point("receiver", "table", LINK["panda_link3"], -1,
                                          (0.0, 0.0, 5.0))]} if k == 7 else {})

    run(mon, truth, 20, 0.0, script)
    assert mon.collisions == [(0.008, "receiver/panda_link3", "table")]


def test_a_drop_between_samples_is_seen():
    """The shaft lifted by the giver, then resting on the table with nobody touching it for a
    few steps, is a drop at the first such step."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)
    holding(truth)
    t = run(mon, truth, 5, 0.0)
    assert mon.lifted
    assert mon.giver_holds
    assert not mon.dropped
    truth.step = {"shaft": [point("shaft", "table", force=(0.0, 0.0, 4.9))]}
    run(mon, truth, 3, t)
    assert mon.dropped
    assert mon.t_drop_s == pytest.approx(t + 0.001)


def test_an_episode_that_ends_while_the_shaft_falls_is_a_drop():
    """Handed over, then out of the receiver's fingers and touching nothing when both
    machines have ended (lab CSE seed 2810115999 of the committed 100-trial campaign: the
    episode ended 0.15 s after the shaft left the fingers, before it landed, and was judged
    `failed`): a drop, and the summary's `object_dropped`."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)
    holding(truth, ("giver", "receiver"))
    t = run(mon, truth, 5, 0.0)
    holding(truth, ("receiver",))
    t = run(mon, truth, 5, t)
    finals = {"giver": "done", "receiver": "done"}
    assert judge(mon, finals, False) == "success"
    truth.step = {}
    run(mon, truth, 3, t)
    assert not mon.dropped
    assert mon.in_free_fall
    assert judge(mon, finals, False) == "drop"


def test_a_receiver_that_closed_on_nothing_while_the_giver_holds_missed():
    """The receiver's machine ends ``grasp_failed`` (its hand closed without the shaft, lab
    CSE seed 3982638140), the giver still holds the shaft: ``receiver_missed``, not a bare
    ``failed``; the same final with the shaft in the receiver's fingers too is the giver's
    ``giver_withheld`` (it ended ``receiver_absent`` and holds the shaft)."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)
    holding(truth)
    t = run(mon, truth, 5, 0.0)
    finals = {"giver": "receiver_absent", "receiver": "grasp_failed"}
    assert judge(mon, finals, False) == "receiver_missed"
    holding(truth, ("giver", "receiver"))
    run(mon, truth, 5, t)
    assert judge(mon, finals, False) == "giver_withheld"


@pytest.mark.parametrize("receiver_final", ["done", "giver_kept", "marker_never_stable"])
def test_a_giver_that_kept_the_shaft_withheld_it(receiver_final):
    """The giver's hold ended ``receiver_absent`` (its estimate too noisy to release on:
    `harsh` CSI seed 2987300412 with damping 0.6 x, where the receiver's machine ended
    ``done`` with both hands on the shaft) and in truth it still holds the shaft:
    ``giver_withheld``, not a bare ``failed``, whatever the receiver's machine concluded (a
    receiver failure judged from its own final comes first); a giver that let go in the end
    is not one."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)
    holding(truth, ("giver", "receiver"))
    t = run(mon, truth, 5, 0.0)
    finals = {"giver": "receiver_absent", "receiver": receiver_final}
    want = "marker_never_stable" if receiver_final == "marker_never_stable" else "giver_withheld"
    assert judge(mon, finals, False) == want
    holding(truth, ("receiver",))
    run(mon, truth, 5, t)
    assert judge(mon, finals, False) != "giver_withheld"


def test_a_receiver_whose_grip_slipped_is_judged_so():
    """The receiver's pull ended ``grip_slipping`` and it kept the shaft, the giver having let
    go and retreated (lab CSE seed 2429370086 under a payload 80 % heavier than its CAD):
    ``grip_slipped``, not a bare ``failed``; with the giver still holding, ``giver_withheld``
    comes first."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001)
    holding(truth, ("giver", "receiver"))
    t = run(mon, truth, 5, 0.0)
    finals = {"giver": "receiver_absent", "receiver": "grip_slipping"}
    assert judge(mon, finals, False) == "giver_withheld"
    holding(truth, ("receiver",))
    run(mon, truth, 5, t)
    assert judge(mon, {"giver": "done", "receiver": "grip_slipping"}, False) == "grip_slipped"


@pytest.mark.parametrize(("pull_N", "tug"), [(50.0, True), (30.0, False)])
def test_tug_of_war_is_judged_on_the_true_window_mean(pull_N, tug):
    """Both robots pulling the shaft apart with a chattering force (twice the mean every
    other step, as rigid contacts do): the internal force is the window mean, and a tug of
    war needs it above the 40 N limit for more than 1 s; chatter peaks alone do not count."""
    truth = ScriptedTruth()
    mon = HandoverMonitor(truth, dt_s=0.001, tug_limit_N=40.0, tug_hold_s=1.0)

    def script(k: int) -> None:
        f = 2 * pull_N if k % 2 == 0 else 0.0
        holding(truth, ("giver", "receiver"), {"giver": -f, "receiver": f})

    run(mon, truth, 1500, 0.0, script)
    assert mon.max_internal_N == pytest.approx(pull_N, rel=1e-9)
    assert mon.tug_of_war is tug
    assert mon.on_shaft_N["receiver"] == pytest.approx(pull_N * AXIS)
