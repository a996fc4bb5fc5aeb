"""Episode judging from the simulator's truth (never from the agents' beliefs).

:class:`HandoverMonitor` checks the truth handle (contacts, poses) after every physics
step and records the physical events and the true forces of the exchange; :func:`judge`
turns them and the machines' final states into one outcome category:

``success`` (receiver holds the shaft, giver released it and retreated, nothing dropped),
``drop`` (the lifted shaft touches no robot and lies on the table or the box, or is still
falling when the episode ends), ``premature_release``, ``tug_of_war``, ``collision``,
``marker_never_stable``, ``no_contact``, ``detect_failed``, ``grasp_failed``,
``retreat_failed`` (the receiver has the shaft, but the giver's open hand could not get clear
of it), ``receiver_missed`` (the receiver's machine ended ``grasp_failed``, its hand
closed without the shaft, and in truth the giver still holds the shaft alone),
``handover_unconfirmed``
(in truth the receiver holds the shaft and the giver has let go, but the receiver's machine
concluded that the giver kept it: ``giver_kept``), ``giver_withheld`` (the giver's machine
ended ``receiver_absent``: no pull came within its hold's timeout, or its estimate scattered
too much to release on, and it keeps the shaft; in truth it still holds it, whatever the
receiver's machine believes), ``grip_slipped`` (the receiver's machine ended
``grip_slipping``: its grip narrowed along the shaft during the pull, so it stopped pulling
and kept what grip it had; nothing fell, and the giver, if it let go, had felt the pull
first), ``timeout``, ``fault`` (a state raised, or
an arm's safety reflex stopped it: set by the episode loop); plus ``failed`` for any other
failure final state of a machine.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fsm_handover.sim_backends.base import contact_force_N

ROBOTS = ("giver", "receiver")
FINGERS = ("panda_leftfinger", "panda_rightfinger")
ARM_LINKS = ("panda_link1", "panda_link2", "panda_link3", "panda_link4", "panda_link5",
             "panda_link6", "panda_link7", "panda_hand")
# the links that do not move with the hand: contacts there are no force on the end effector
ARM_BODY_LINKS = ("panda_link0", "panda_link1", "panda_link2", "panda_link3", "panda_link4",
                  "panda_link5", "panda_link6", "panda_link7")
ENVIRONMENT = ("table", "box")
OUTCOMES = ("success", "drop", "premature_release", "tug_of_war", "collision",
            "marker_never_stable", "no_contact", "detect_failed", "grasp_failed",
            "retreat_failed", "receiver_missed", "handover_unconfirmed", "giver_withheld",
            "grip_slipped", "timeout", "fault", "failed")


def _add(acc: list[float], f: tuple[float, float, float], sign: float) -> None:
    acc[0] += sign * f[0]
    acc[1] += sign * f[1]
    acc[2] += sign * f[2]


@dataclass
class HandoverMonitor:
    """Checks the truth of one episode after every physics step and records its physical
    events and its true forces.

    :meth:`observe` runs after every physics step with three batched contact queries (all
    points of the shaft, of the giver and of the receiver), so a contact or a drop of a
    single step is not missed. True forces [N] (world frame): the contact force on the shaft
    from each robot, the contact force on each robot from everything else (its true external
    force) and the force between the two robots; each is averaged over windows of
    ``window_s`` (rigid contacts chatter between steps: the window mean is the impulse over
    the window divided by its length), and the latest window's means are :attr:`on_shaft_N`,
    :attr:`on_robot_N`. The internal force of the exchange is judged on the window means:
    the smaller of the two robots' axial forces on the shaft when they pull (or push) against
    each other; above ``tug_limit_N`` for more than ``tug_hold_s`` it is a tug of war.
    """

    truth: Any
    dt_s: float = 0.001
    tug_limit_N: float = 40.0
    tug_hold_s: float = 1.0
    window_s: float = 0.01
    lifted: bool = False
    t_lift_s: float | None = None
    t_giver_released_s: float | None = None
    released_while_receiver_held: bool | None = None
    dropped: bool = False
    t_drop_s: float | None = None
    # lifted, and touching nothing at the latest step: falling (an episode that ends while
    # the shaft falls out of a hand is a drop, though it has not landed yet)
    in_free_fall: bool = False
    collisions: list[tuple[float, str, str]] = field(default_factory=list)
    tug_t0_s: float | None = None
    tug_of_war: bool = False
    max_internal_N: float = 0.0
    max_robot_robot_N: float = 0.0
    giver_holds: bool = False
    receiver_holds: bool = False
    shaft_on_env: bool = True
    contact_log: list[tuple[float, tuple[str, ...]]] = field(default_factory=list)
    on_shaft_N: dict[str, np.ndarray] = field(default_factory=dict)
    on_robot_N: dict[str, np.ndarray] = field(default_factory=dict)
    touches: dict[str, bool] = field(default_factory=dict)
    n_steps: int = 0

    def __post_init__(self) -> None:
        tr = self.truth
        self._shaft = tr.uid("shaft")
        self._robot_uid = {r: tr.uid(r) for r in ROBOTS}
        self._robot_of = {u: r for r, u in self._robot_uid.items()}
        self._fingers = {r: frozenset(tr.link_index(r, f) for f in FINGERS) for r in ROBOTS}
        self._arm = {r: frozenset(tr.link_index(r, lk) for lk in ARM_LINKS) for r in ROBOTS}
        self._hand = {r: frozenset(tr.link_index(r, lk) for lk in tr.link_names(r)
                                   if lk not in ARM_BODY_LINKS) for r in ROBOTS}
        self._env = {tr.uid(e): e for e in ENVIRONMENT}
        self._mass_kg = tr.body_mass_kg("shaft")
        self._n_win = max(1, int(round(self.window_s / self.dt_s)))
        self._acc = {k: [0.0, 0.0, 0.0] for k in ("shaft/giver", "shaft/receiver", "giver",
                                                  "receiver", "robots")}
        self._k = 0
        self._touching: set[tuple[int, int]] | None = None
        self._pairs: set[tuple[str, str]] = set()
        self._names: dict[tuple[int, int], str] = {}
        for r in ROBOTS:
            self.on_shaft_N[r] = np.zeros(3)
            self.on_robot_N[r] = np.zeros(3)
            self.touches[r] = False

    @property
    def shaft_mass_kg(self) -> float:
        """The shaft's mass in the simulator [kg]."""
        return self._mass_kg

    def holds(self, robot: str) -> bool:
        """True if both fingers of ``robot`` touched the shaft at the last step (truth)."""
        return self.receiver_holds if robot == "receiver" else self.giver_holds

    def giver_opened(self) -> None:
        """The giver's machine decided to release: record whether the receiver held then."""
        if self.released_while_receiver_held is None:
            self.released_while_receiver_held = self.holds("receiver")

    def observe(self, t_s: float) -> None:
        """Check the truth after the physics step that ended at ``t_s`` [s] (one query of
        every contact point of the world)."""
        tr, acc = self.truth, self._acc
        shaft, robot_of, env = self._shaft, self._robot_of, self._env
        fingers_touching = {"giver": set(), "receiver": set()}
        touch = {"giver": False, "receiver": False}
        on_env = False
        names = set()
        for c in tr.raw_contacts():
            ua, ub = c[1], c[2]
            if ua == shaft or ub == shaft:
                # the other body, its link, and the sign that turns A's force into the shaft's
                other, link, sign = (ub, c[4], 1.0) if ua == shaft else (ua, c[3], -1.0)
                robot = robot_of.get(other)
                if robot is not None:
                    touch[robot] = True
                    if link in self._fingers[robot]:
                        fingers_touching[robot].add(link)
                    f = contact_force_N(c)
                    _add(acc["shaft/" + robot], f, sign)
                    if link in self._hand[robot]:
                        _add(acc[robot], f, -sign)  # the shaft pushes the hand back
                elif other in env:
                    on_env = True
                names.add((other, link if robot is not None else -1))
                continue
            ra, rb = robot_of.get(ua), robot_of.get(ub)
            if ra is None and rb is None:
                continue  # the box on the table
            if ra is not None and rb is not None:
                if ra == rb:
                    continue
                f = contact_force_N(c)  # on ra from rb
                if c[3] in self._hand[ra]:
                    _add(acc[ra], f, 1.0)
                if c[4] in self._hand[rb]:
                    _add(acc[rb], f, -1.0)
                _add(acc["robots"], f, 1.0 if ra == "giver" else -1.0)  # on the giver
                self._collide(t_s, "giver", "receiver")  # any links
                continue
            robot, me, link, other, sign = ((ra, ua, c[3], ub, 1.0) if ra is not None
                                            else (rb, ub, c[4], ua, -1.0))
            if link in self._hand[robot]:
                _add(acc[robot], contact_force_N(c), sign)
            if other in env and link in self._arm[robot]:
                self._collide(t_s, (me, link), env[other])
        if names != self._touching:  # names only when what touches the shaft changes
            self._touching = names
            self.contact_log.append((round(t_s, 3),
                                     tuple(sorted({self._name(u, lk) for u, lk in names}))))
        self.giver_holds = len(fingers_touching["giver"]) == len(FINGERS)
        self.receiver_holds = len(fingers_touching["receiver"]) == len(FINGERS)
        self.touches = touch
        self.shaft_on_env = on_env
        g_touch, r_touch = touch["giver"], touch["receiver"]
        if not self.lifted and self.giver_holds and not on_env:
            self.lifted, self.t_lift_s = True, t_s
        if self.lifted:
            if self.t_giver_released_s is None and not g_touch:
                self.t_giver_released_s = t_s
            if not self.dropped and not (g_touch or r_touch):
                if on_env or float(tr.body_pose("shaft")[2, 3]) < 0.0:
                    self.dropped, self.t_drop_s = True, t_s
            self.in_free_fall = not (g_touch or r_touch or on_env)
        self.n_steps += 1
        self._k += 1
        if self._k == self._n_win:
            self._close_window(t_s)

    @property
    def fell(self) -> bool:
        """Dropped, or falling when the latest step was observed (not landed yet)."""
        return self.dropped or self.in_free_fall

    def _name(self, uid: int, link: int) -> str:
        key = (uid, link)
        name = self._names.get(key)
        if name is None:
            name = self._names[key] = self.truth.name_of(uid, link)
        return name

    def _collide(self, t_s: float, a: str | tuple[int, int], b: str) -> None:
        """Record the first contact of pair (a, b); ``a``: a name or (body id, link index)."""
        if (a, b) in self._pairs:
            return
        self._pairs.add((a, b))
        name = a if isinstance(a, str) else self._name(*a)
        if not any(c[1] == name and c[2] == b for c in self.collisions):
            self.collisions.append((t_s, name, b))

    def _close_window(self, t_s: float) -> None:
        """Window means of the true forces; the internal force and the tug-of-war test."""
        n, acc = self._k, self._acc
        mean = {k: np.array(v) / n for k, v in acc.items()}
        for v in acc.values():
            v[0] = v[1] = v[2] = 0.0
        self._k = 0
        for r in ROBOTS:
            self.on_shaft_N[r] = mean["shaft/" + r]
            self.on_robot_N[r] = mean[r]
        self.max_robot_robot_N = max(self.max_robot_robot_N, float(np.linalg.norm(
            mean["robots"])))
        if self.lifted and self.touches["giver"] and self.touches["receiver"]:
            axis = self.truth.body_pose("shaft")[:3, 0]
            fg = float(mean["shaft/giver"] @ axis)
            fr = float(mean["shaft/receiver"] @ axis)
            internal = min(abs(fg), abs(fr)) if fg * fr < 0 else 0.0
            self.max_internal_N = max(self.max_internal_N, internal)
            if internal > self.tug_limit_N:
                self.tug_t0_s = t_s if self.tug_t0_s is None else self.tug_t0_s
                if t_s - self.tug_t0_s > self.tug_hold_s:
                    self.tug_of_war = True
            else:
                self.tug_t0_s = None
        else:
            self.tug_t0_s = None


def judge(monitor: HandoverMonitor, finals: dict[str, str | None], timed_out: bool) -> str:
    """One outcome category for the episode (see the module docstring)."""
    m = monitor
    if m.fell:
        return "premature_release" if m.released_while_receiver_held is False else "drop"
    if m.released_while_receiver_held is False:
        return "premature_release"
    if m.tug_of_war:
        return "tug_of_war"
    if m.collisions:
        return "collision"
    g, r = finals.get("giver"), finals.get("receiver")
    for final, category in (
        (g, {"detect_failed": "detect_failed", "grasp_failed": "grasp_failed",
             "retreat_failed": "retreat_failed"}),
        (r, {"marker_never_stable": "marker_never_stable", "no_contact": "no_contact"}),
    ):
        if final in category:
            return category[final]
    if timed_out and (g is None or r is None):
        return "timeout"
    if r == "grasp_failed" and m.giver_holds and not m.receiver_holds:
        return "receiver_missed"
    handed = (m.receiver_holds and not m.giver_holds and not m.shaft_on_env
              and m.t_giver_released_s is not None)
    if r == "giver_kept" and handed:
        return "handover_unconfirmed"
    if g == "receiver_absent" and m.giver_holds:
        return "giver_withheld"
    if r == "grip_slipping":
        return "grip_slipped"
    success = (
        g == "done" and r == "done" and m.receiver_holds and not m.giver_holds
        and not m.shaft_on_env and m.t_giver_released_s is not None
    )
    return "success" if success else "failed"
