"""The simulated human of the H2R cell: a part of the cell with its own small interface.

The human is a kinematic actor: its hand is a dynamic body pinned by a fixed constraint (the
drive) to a moving frame (a min-jerk approach from a start pose to the presentation pose,
then a small tremor). It holds the object by a second fixed constraint (its grip). Its only
input is its own force sense: the force its grip constraint applies to the object. It lets
go when the upward support it provides falls below ``release_fraction`` of the object's
weight for ``release_hold_s`` (the robot has taken the load), or when the pull on its grip
exceeds ``release_pull_N``; then it withdraws. Nothing tells it that the robot has grasped.

Its ``behaviour`` (seeded, sweepable) changes what it does once it presents:

- ``steady``: holds the object still (with its tremor) until it lets go as above;
- ``drift``: its hand keeps drifting at ``drift_speed_mps`` in a seeded horizontal direction
  (up to ``drift_max_m``) while the robot reaches;
- ``late_release``: lets go ``late_release_s`` after the moment a steady person would (a
  pull above ``release_pull_N`` still opens its hand at once);
- ``early_release``: lets go as soon as it feels the robot touch the object (its grip force
  departs from the object's weight by ``touch_N``), before the robot holds it;
- ``withdraw``: ``withdraw_after_s`` (seeded in its range) after presenting it pulls the
  object back by ``pull_back_m`` and keeps it there;
- ``represent``: withdraws the same way, waits ``represent_pause_s``, presents it again
  (``represent_shift_m`` away from the first pose, seeded) and then holds it steadily.

The cell builds it, calls :meth:`SimulatedHuman.spawn` once the object exists and
:meth:`SimulatedHuman.update` before every physics step; metrics read its :class:`Human`
interface (``phase``, ``holding``, ``release_reason``, ``phase_log``, ``support_N``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np
import pybullet as p

from fsm_handover.controllers.trajectory import min_jerk
from fsm_handover.frames import quat_from_R
from fsm_handover.sim_backends.errors import BackendError
from fsm_handover.sim_backends.h2r_assets import ObjectSpec

HUMAN_PHASES = ("waiting", "approach", "present", "pull_back", "away", "withdraw", "gone")
BEHAVIOURS = ("steady", "drift", "late_release", "early_release", "withdraw", "represent")
DRIVE_MAX_FORCE_N = 400.0


@dataclass(frozen=True)
class HumanConfig:
    """The simulated human.

    ``start_delay_s``: time before it starts moving [s]; ``approach_s``: duration of the
    min-jerk approach [s]; ``start_offset_m``: start pose relative to the presentation pose,
    along (object -x, world z) [m]; ``tremor_amplitude_m``: amplitude of the hand tremor per
    axis [m]; ``tremor_freq_hz``: its frequency band [Hz]; ``grip_force_N``: most force its
    grip constraint can apply [N]; ``release_fraction``: it lets go when the upward support
    it gives falls below this fraction of the object's weight ...; ``release_hold_s``: ... for
    this long [s]; ``release_pull_N``: or when the force on its grip exceeds this [N];
    ``withdraw_m`` / ``withdraw_s``: how far and how fast it then pulls its hand back;
    ``force_filter_s``: time constant of its force sense [s]. ``behaviour`` and its
    parameters: see the module docstring (``withdraw_after_s`` is a range [s] drawn per
    episode).
    """

    start_delay_s: float = 0.2
    approach_s: float = 1.0
    start_offset_m: tuple[float, float] = (0.22, -0.10)
    tremor_amplitude_m: float = 0.0015
    tremor_freq_hz: tuple[float, float] = (0.5, 2.0)
    grip_force_N: float = 60.0
    release_fraction: float = 0.35
    release_hold_s: float = 0.08
    release_pull_N: float = 12.0
    withdraw_m: float = 0.18
    withdraw_s: float = 0.8
    force_filter_s: float = 0.02
    behaviour: str = "steady"
    drift_speed_mps: float = 0.01
    drift_max_m: float = 0.06
    late_release_s: float = 1.0
    touch_N: float = 1.0
    withdraw_after_s: tuple[float, float] = (1.5, 2.5)
    pull_back_m: float = 0.25
    represent_pause_s: float = 1.5
    represent_shift_m: float = 0.03

    def __post_init__(self) -> None:
        if self.behaviour not in BEHAVIOURS:
            raise ValueError(f"unknown human behaviour {self.behaviour!r}: one of {BEHAVIOURS}")


@runtime_checkable
class Human(Protocol):
    """What the cell and the metrics see of a simulated human."""

    @property
    def phase(self) -> str: ...

    @property
    def holding(self) -> bool: ...

    def update(self, t_s: float) -> None: ...


def _clamped_min_jerk(tau: float) -> float:
    """Min-jerk position ``s`` at ``tau`` held at 0 before and 1 after the motion."""
    return min_jerk(min(max(tau, 0.0), 1.0))[0]


class SimulatedHuman:
    """The human (see the module docstring).

    Args:
        client: pybullet physics client id.
        cfg: its behaviour.
        spec: the object it presents.
        T_world_obj: the presentation pose of the object (= its hand frame) in the world.
        rng: draws its tremor.
        dt_s: the physics step [s] (its force-sense filter).
        gravity_mps2: gravity [m/s^2] (the object's weight it expects).
    """

    def __init__(self, *, client: int, cfg: HumanConfig, spec: ObjectSpec,
                 T_world_obj: np.ndarray, rng: np.random.Generator, dt_s: float,
                 gravity_mps2: float) -> None:
        self._cid = client
        self.cfg = cfg
        self.spec = spec
        self._dt_s = float(dt_s)
        self._weight_N = spec.mass_kg * float(gravity_mps2)
        self.T_world_present = np.array(T_world_obj, dtype=float)
        x_obj = self.T_world_present[:3, 0]
        back = -np.array([x_obj[0], x_obj[1], 0.0])
        back /= max(np.linalg.norm(back), 1e-9)
        off = back * cfg.start_offset_m[0] + np.array([0.0, 0.0, cfg.start_offset_m[1]])
        self.T_world_start = self.T_world_present.copy()
        self.T_world_start[:3, 3] += off
        self._back = back
        # after letting go the hand slides off the object's end (-z_obj) and backs away
        away = back - self.T_world_present[:3, 2]
        self._away = away / max(np.linalg.norm(away), 1e-9)
        lo, hi = cfg.tremor_freq_hz
        self._freq = rng.uniform(lo, hi, size=(2, 3))
        self._phase = rng.uniform(0.0, 2 * math.pi, size=(2, 3))
        # the behaviour's draws (always drawn, so that every behaviour sees the same tremor)
        a = rng.uniform(0.0, 2 * math.pi)
        self._drift_dir = np.array([math.cos(a), math.sin(a), 0.0])
        self._withdraw_after = float(rng.uniform(*cfg.withdraw_after_s))
        b = rng.uniform(0.0, 2 * math.pi)
        self._shift = cfg.represent_shift_m * np.array([math.cos(b), math.sin(b), 0.0])
        self._t_present: float | None = None
        self._t_move: float | None = None  # start of the current pull-back / re-approach
        self._T_from = self.T_world_present.copy()
        self._presented = 0
        self._late_since: float | None = None
        self._state = "waiting"
        self.t_released_s: float | None = None
        self.release_reason: str | None = None
        self._below_since: float | None = None
        self._f_filt: np.ndarray | None = None
        self.support_N = 0.0
        self.force_on_obj_N = np.zeros(3)
        self.T_world_hand = self.T_world_start.copy()
        self.phase_log: list[tuple[float, str, str]] = []
        self.hand_uid: int | None = None
        self._object_uid: int | None = None
        self._drive_cid: int | None = None
        self._grip_cid: int | None = None
        self._grip_sign = 1.0

    # -- Human ----------------------------------------------------------------------------
    @property
    def phase(self) -> str:
        """``waiting``, ``approach``, ``present``, ``withdraw`` or ``gone``."""
        return self._state

    @property
    def holding(self) -> bool:
        """Whether its grip still holds the object."""
        return self._grip_cid is not None

    def update(self, t: float) -> None:
        """Advance the human's behaviour to time ``t`` [s] (before the physics step)."""
        c = self.cfg
        if self._state == "waiting" and t >= c.start_delay_s:
            self._set_phase(t, "approach", "start")
        if self._state == "approach" and self._approach_done(t):
            self._set_phase(t, "present", "arrived")
            self._t_present = t
            self._presented += 1
        if (self._state == "present" and c.behaviour in ("withdraw", "represent")
                and self._presented == 1 and t - self._t_present >= self._withdraw_after):
            self._T_from = self.desired_pose(t)
            self._t_move = t
            self._set_phase(t, "pull_back", "withdraws")
        if self._state == "pull_back" and t - self._t_move >= c.withdraw_s:
            self._set_phase(t, "away", "withdrawn")
        if (self._state == "away" and c.behaviour == "represent"
                and t - self._t_move - c.withdraw_s >= c.represent_pause_s):
            self._T_from = self.desired_pose(t)
            self._t_move = t
            self.T_world_present[:3, 3] += self._shift
            self._set_phase(t, "approach", "presents again")
        # force sense: the force the grip constraint applies (filtered)
        if self._grip_cid is not None:
            f = np.array(p.getConstraintState(self._grip_cid, physicsClientId=self._cid)[:3])
            a = min(1.0, self._dt_s / max(c.force_filter_s, 1e-6))
            self._f_filt = f if self._f_filt is None else self._f_filt + a * (f - self._f_filt)
            self.force_on_obj_N = self._f_filt.copy()
            self.support_N = float(self._grip_sign * self._f_filt[2])
            if self._state == "present":
                # pulled away from the human: its grip must hold the object back (+back)
                pull = float(self._grip_sign * self._f_filt @ self._back)
                felt = self._grip_sign * self._f_filt - np.array([0.0, 0.0, self._weight_N])
                if (c.behaviour == "early_release" and t - self._t_present > 0.3
                        and float(np.linalg.norm(felt)) > c.touch_N):
                    self._release(t, "early")
                elif self.support_N < c.release_fraction * self._weight_N:
                    if self._below_since is None:
                        self._below_since = t
                    if t - self._below_since >= c.release_hold_s:
                        self._let_go(t, "load_taken")
                else:
                    self._below_since = None
                if self._state == "present" and pull > c.release_pull_N:
                    self._release(t, "pulled")  # a hard pull opens even a late hand
            if self._late_since is not None and t - self._late_since >= c.late_release_s:
                self._release(t, "late")
        if self._state == "withdraw" and t - (self.t_released_s or t) >= c.withdraw_s:
            self._set_phase(t, "gone", "withdrawn")
        T = self.desired_pose(t)
        self.T_world_hand = T
        p.changeConstraint(
            self._drive_cid, jointChildPivot=T[:3, 3].tolist(),
            jointChildFrameOrientation=quat_from_R(T[:3, :3]), maxForce=DRIVE_MAX_FORCE_N,
            physicsClientId=self._cid,
        )

    # -- the cell's side ------------------------------------------------------------------
    def desired_pose(self, t: float) -> np.ndarray:
        """Pose of the hand (= held-object frame) the human drives to at time ``t`` [s]."""
        c = self.cfg
        T = self.T_world_present.copy()
        if self._state == "waiting" or (self._state == "approach" and self._t_move is None):
            s = _clamped_min_jerk((t - c.start_delay_s) / c.approach_s)
            T[:3, 3] = (1 - s) * self.T_world_start[:3, 3] + s * self.T_world_present[:3, 3]
        elif self._state == "approach":  # presenting again, from where it withdrew to
            s = _clamped_min_jerk((t - self._t_move) / c.approach_s)
            T[:3, 3] = (1 - s) * self._T_from[:3, 3] + s * self.T_world_present[:3, 3]
            return T
        elif self._state == "present":
            T[:3, 3] += self._drift(t)
        elif self._state in ("pull_back", "away"):
            s = _clamped_min_jerk((t - self._t_move) / c.withdraw_s)
            T[:3, 3] = self._T_from[:3, 3] + s * c.pull_back_m * self._back
            return T
        elif self._state in ("withdraw", "gone"):
            t0 = self.t_released_s if self.t_released_s is not None else t
            s = _clamped_min_jerk((t - t0) / c.withdraw_s)
            T[:3, 3] = self._T_from[:3, 3] + s * c.withdraw_m * self._away
            return T
        T[:3, 3] += self._tremor(t)
        return T

    def _approach_done(self, t: float) -> bool:
        t0 = self.cfg.start_delay_s if self._t_move is None else self._t_move
        return t >= t0 + self.cfg.approach_s

    def _drift(self, t: float) -> np.ndarray:
        """The drifting hand's offset from the presentation pose [m] (zero unless drifting)."""
        if self.cfg.behaviour != "drift" or self._t_present is None:
            return np.zeros(3)
        d = min(self.cfg.drift_speed_mps * (t - self._t_present), self.cfg.drift_max_m)
        return d * self._drift_dir

    def spawn(self, hand_urdf: Path | str, object_uid: int,
              no_collision_with: Iterable[int] = ()) -> int:
        """Load its hand at the start pose holding ``object_uid`` (its drive and grip
        constraints); the hand collides with neither the object nor ``no_collision_with``.
        Returns the hand's body id."""
        if self.hand_uid is not None:
            raise BackendError("the human is already spawned")
        cid = self._cid
        T0 = self.desired_pose(0.0)
        q0 = quat_from_R(T0[:3, :3])
        uid = p.loadURDF(str(hand_urdf), T0[:3, 3].tolist(), q0, physicsClientId=cid)
        if uid < 0:
            raise BackendError(f"pybullet could not load {hand_urdf}")
        p.changeDynamics(uid, -1, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid)
        for other in (object_uid, *no_collision_with):
            p.setCollisionFilterPair(uid, other, -1, -1, 0, physicsClientId=cid)
        self._hold(uid, object_uid)
        return uid

    def take_over(self, other: SimulatedHuman) -> int:
        """Take over the hand and the object of ``other`` (spawned earlier in the same client):
        its constraints are removed, this human's drive and grip hold them from this human's
        start pose (a cell restarting an episode without reloading bodies). Returns the hand's
        body id."""
        if self.hand_uid is not None:
            raise BackendError("the human is already spawned")
        if other.hand_uid is None or other._object_uid is None:
            raise BackendError("the human to take over was never spawned")
        for c in (other._drive_cid, other._grip_cid):
            if c is not None:
                p.removeConstraint(c, physicsClientId=self._cid)
        other._drive_cid = other._grip_cid = None
        uid = other.hand_uid
        self._hold(uid, other._object_uid)
        self.reset_to_start()
        return uid

    def _hold(self, uid: int, object_uid: int) -> None:
        """Its drive (hand ``uid`` pinned to the start pose) and its grip on ``object_uid``."""
        cid = self._cid
        T0 = self.desired_pose(0.0)
        q0 = quat_from_R(T0[:3, :3])
        self.hand_uid = uid
        self._object_uid = object_uid
        self._drive_cid = p.createConstraint(
            uid, -1, -1, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
            T0[:3, 3].tolist(), childFrameOrientation=q0, physicsClientId=cid,
        )
        p.changeConstraint(self._drive_cid, maxForce=DRIVE_MAX_FORCE_N, physicsClientId=cid)
        self._grip_cid = p.createConstraint(
            uid, -1, object_uid, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0],
            [0, 0, 0], physicsClientId=cid,
        )
        p.changeConstraint(self._grip_cid, maxForce=self.cfg.grip_force_N, physicsClientId=cid)

    def grip_force_N(self) -> np.ndarray:
        """The force its grip applies to the object at the last physics step, world frame
        [N] (3,) (unfiltered, signed so that holding the object up is +z); zero once it let go."""
        if self._grip_cid is None:
            return np.zeros(3)
        f = p.getConstraintState(self._grip_cid, physicsClientId=self._cid)
        return self._grip_sign * np.array(f[:3])

    def calibrate_grip_sign(self) -> None:
        """Fix the sign of its force sense so that holding the object up reads positive
        (call after one physics step with the object held)."""
        f = p.getConstraintState(self._grip_cid, physicsClientId=self._cid)
        self._grip_sign = 1.0 if f[2] >= 0.0 else -1.0

    def reset_to_start(self) -> None:
        """Put the held object and the hand back at the start pose, at rest."""
        T0 = self.desired_pose(0.0)
        for uid in (self._object_uid, self.hand_uid):
            p.resetBasePositionAndOrientation(uid, T0[:3, 3].tolist(), quat_from_R(T0[:3, :3]),
                                              physicsClientId=self._cid)
            p.resetBaseVelocity(uid, [0, 0, 0], [0, 0, 0], physicsClientId=self._cid)

    # -- internals ------------------------------------------------------------------------
    def _tremor(self, t: float) -> np.ndarray:
        a = self.cfg.tremor_amplitude_m
        if a <= 0.0:
            return np.zeros(3)
        w = 2 * math.pi * self._freq
        return a * 0.5 * np.sin(w * t + self._phase).sum(axis=0)

    def _set_phase(self, t: float, phase: str, why: str) -> None:
        self.phase_log.append((t, phase, why))
        self._state = phase

    def _let_go(self, t: float, why: str) -> None:
        """Its release condition holds: let go now, or ``late_release_s`` later."""
        if self.cfg.behaviour == "late_release":
            if self._late_since is None:
                self._late_since = t
            return
        self._release(t, why)

    def _release(self, t: float, why: str) -> None:
        self._T_from = self.desired_pose(t)  # withdraws from where the hand is
        if self._grip_cid is not None:
            p.removeConstraint(self._grip_cid, physicsClientId=self._cid)
            self._grip_cid = None
        self.t_released_s = t
        self.release_reason = why
        self._set_phase(t, "withdraw", why)
