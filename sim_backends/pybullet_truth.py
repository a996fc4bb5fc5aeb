"""Ground truth of the pybullet cell: poses, contacts, segmentation, test wrenches.

For oracle plugins, metrics, dataset labels and tests only: the default pipeline never
hands this object to an agent. Everything is in the world frame unless a name says
otherwise. Names are those of :mod:`.pybullet_backend` (``"shaft"``, ``"giver/panda_hand"``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pybullet as p

from fsm_handover.frames import T_from_pos_quat, inv_T
from fsm_handover.sim_backends.base import contact_force_N
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError

if TYPE_CHECKING:
    from fsm_handover.sim_backends.assets import MarkerSpec, ShaftSpec
    from fsm_handover.sim_backends.pybullet_backend import PybulletBackend


def mask_box(mask: np.ndarray) -> tuple[np.ndarray, bool]:
    """Bounding box ``[x0, y0, x1, y1]`` [px] of a non-empty boolean mask (pixel centres at
    integer coordinates, so the box reaches half a pixel beyond the outer pixels) and whether
    it touches the image border."""
    vs, us = np.nonzero(mask)
    h, w = mask.shape
    box = np.array([us.min() - 0.5, vs.min() - 0.5, us.max() + 0.5, vs.max() + 0.5])
    trunc = bool(us.min() == 0 or vs.min() == 0 or us.max() == w - 1 or vs.max() == h - 1)
    return box, trunc


@dataclass(frozen=True)
class ContactSummary:
    """Contacts between two named bodies/links at the last physics step.

    ``points_world_m`` (n, 3): contact points on ``a``; ``normals_world`` (n, 3): contact
    normals pointing from ``b`` toward ``a``; ``normal_forces_N`` (n,): normal force of each
    point [N]; ``normal_force_N``: their sum [N]; ``force_on_a_world_N`` (3,): total contact
    force (normal and friction) that ``b`` exerts on ``a`` [N].
    """

    a: str
    b: str
    points_world_m: np.ndarray
    normals_world: np.ndarray
    normal_forces_N: np.ndarray
    normal_force_N: float
    force_on_a_world_N: np.ndarray

    @property
    def n_points(self) -> int:
        """Number of contact points."""
        return int(self.normal_forces_N.shape[0])

    @property
    def in_contact(self) -> bool:
        """True if there is at least one contact point."""
        return self.n_points > 0


@dataclass(frozen=True)
class SegmentationFrame:
    """Ground-truth segmentation of one camera view, rendered at ``t_s``.

    ``body_id`` (H, W) int32: pybullet body id per pixel, -1 for background;
    ``link_index`` (H, W) int32: link index (-1 = the body's base link). ``K``,
    ``T_base_cam``, ``T_world_cam``: the camera at that instant.
    """

    body_id: np.ndarray
    link_index: np.ndarray
    K: np.ndarray
    T_base_cam: np.ndarray
    T_world_cam: np.ndarray
    t_s: float
    names: dict

    def mask(self, name: str) -> np.ndarray:
        """Boolean (H, W) mask of a body (``"shaft"``) or a link (``"shaft/cogwheel"``)."""
        if name not in self.names:
            raise UnknownNameError("segmentation name", name, list(self.names))
        uid, link = self.names[name]
        m = self.body_id == uid
        if link is not None:
            m &= self.link_index == link
        return m


@dataclass(frozen=True)
class GtBox:
    """A ground-truth bounding box.

    ``class_name``: "CSE", "CSI" or "RB"; ``box_xyxy_px``: ``[x_min, y_min, x_max, y_max]``
    [px], OpenCV convention (origin at the centre of the top-left pixel), enclosing the
    visible pixels' squares (so a single pixel at (u, v) is ``[u-.5, v-.5, u+.5, v+.5]``);
    ``n_pixels``: visible pixels; ``source``: the body or link it came from;
    ``truncated``: touches the image border.
    """

    class_name: str
    box_xyxy_px: np.ndarray
    n_pixels: int
    source: str
    truncated: bool





def _link_ok(link: int, want: int | None) -> bool:
    return want is None or link == want


class PybulletTruth:
    """Ground truth of a :class:`PybulletBackend` (world frame)."""

    def __init__(self, backend: PybulletBackend) -> None:
        self._b = backend
        self._cid = backend.client_id

    # -- poses ----------------------------------------------------------------------------
    @property
    def body_names(self) -> tuple[str, ...]:
        """Names of all bodies."""
        return tuple(self._b._bodies)

    def link_names(self, body: str) -> tuple[str, ...]:
        """Link names of ``body`` (its base link first)."""
        return tuple(self._b.body(body).links)

    def body_pose(self, name: str) -> np.ndarray:
        """World pose (4x4) of a body's frame (``"shaft"``, ``"giver"``) or a link's frame.

        A robot name gives its base (``panda_link0``); a shaft gives the shaft frame (origin
        on the axis at mid-length, x along the axis toward the cogwheel).
        """
        body, link = self._b.resolve(name)
        if body.kind == "robot":
            robot = self._b.robot(body.name)
            if link is None or link < 0:
                return robot.T_world_base
            return robot.T_world_link(body.link_names[link])
        if link is None or link < 0:
            pos, orn = p.getBasePositionAndOrientation(body.uid, physicsClientId=self._cid)
            return T_from_pos_quat(pos, orn)
        st = p.getLinkState(
            body.uid, link, computeForwardKinematics=True, physicsClientId=self._cid
        )
        return T_from_pos_quat(st[4], st[5])

    def body_velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """(linear [m/s], angular [rad/s]) velocity of a free body's base, world frame."""
        body = self._b.body(name)
        v, w = p.getBaseVelocity(body.uid, physicsClientId=self._cid)
        return np.array(v), np.array(w)

    def base_pose(self, robot: str) -> np.ndarray:
        """World pose of a robot's base frame."""
        return self._b.robot(robot).T_world_base

    def ee_pose(self, robot: str, link: str = "panda_hand") -> np.ndarray:
        """World pose of a robot's end-effector link (``panda_hand`` or ``panda_hand_tcp``)."""
        return self._b.robot(robot).T_world_link(link)

    def link_pose(self, robot: str, link: str) -> np.ndarray:
        """World pose of any link frame of a robot."""
        return self._b.robot(robot).T_world_link(link)

    def T_base_body(self, robot: str, name: str) -> np.ndarray:
        """Pose of body/link ``name`` in ``robot``'s base frame."""
        return inv_T(self.base_pose(robot)) @ self.body_pose(name)

    def shaft_spec(self, name: str = "shaft") -> ShaftSpec:
        """Geometry of the shaft body ``name``."""
        if name not in self._b.shaft_specs:
            raise UnknownNameError("shaft", name, list(self._b.shaft_specs))
        return self._b.shaft_specs[name]

    @property
    def marker(self) -> MarkerSpec:
        """The giver's marker: id, size and ``T_hand_marker``."""
        return self._b.marker

    def marker_pose(self) -> np.ndarray:
        """World pose of the marker frame (OpenCV convention) on the giver's hand."""
        return self.ee_pose("giver") @ self._b.marker.T_hand_marker

    # -- contacts -------------------------------------------------------------------------
    def _name_of(self, uid: int, link: int) -> str:
        for body in self._b._bodies.values():
            if body.uid == uid:
                if body.kind == "robot":
                    return f"{body.name}/{body.link_names.get(link, str(link))}"
                return body.name
        return f"<body {uid}>"

    def contacts(self, a: str, b: str) -> ContactSummary:
        """Contacts between ``a`` and ``b`` (bodies or ``body/link``) at the last step."""
        body_a, link_a = self._b.resolve(a)
        body_b, link_b = self._b.resolve(b)
        kw = {}
        if link_a is not None:
            kw["linkIndexA"] = link_a
        if link_b is not None:
            kw["linkIndexB"] = link_b
        pts, f = [], np.zeros(3)
        for c in p.getContactPoints(bodyA=body_a.uid, bodyB=body_b.uid,
                                    physicsClientId=self._cid, **kw) or ():
            pts.append(c)
        # the force from the solver's own order (see raw_contacts): A's force on B negated
        for c in self.raw_contacts():
            if (c[1], c[2]) == (body_a.uid, body_b.uid) and _link_ok(c[3], link_a) and \
                    _link_ok(c[4], link_b):
                f += np.array(contact_force_N(c))
            elif (c[2], c[1]) == (body_a.uid, body_b.uid) and _link_ok(c[4], link_a) and \
                    _link_ok(c[3], link_b):
                f -= np.array(contact_force_N(c))
        n = len(pts)
        pos = np.array([c[5] for c in pts], dtype=float).reshape(n, 3)
        nrm = np.array([c[7] for c in pts], dtype=float).reshape(n, 3)
        fn = np.array([c[9] for c in pts], dtype=float).reshape(n)
        return ContactSummary(a, b, pos, nrm, fn, float(fn.sum()), f)

    def uid(self, name: str) -> int:
        """pybullet body id of a body (``"shaft"``, ``"giver"``, ``"table"``)."""
        return self._b.body(name).uid

    def body_mass_kg(self, name: str) -> float:
        """Total mass of a body in the simulator [kg] (all its links)."""
        uid = self._b.body(name).uid
        n = p.getNumJoints(uid, physicsClientId=self._cid)
        return float(sum(p.getDynamicsInfo(uid, i, physicsClientId=self._cid)[0]
                         for i in range(-1, n)))

    def link_index(self, body: str, link: str) -> int:
        """Link index of ``link`` on ``body`` (-1: the base link)."""
        return self._b.resolve(f"{body}/{link}")[1]

    def name_of(self, uid: int, link: int) -> str:
        """Name of a body id and link index: ``"giver/panda_hand"``, or a body's name."""
        return self._name_of(uid, link)

    def raw_contacts(self) -> tuple:
        """Every contact point of the world at the last step in one query, as pybullet gives
        them (for a monitor that runs after every physics step): tuples ``(flag, uid_a, uid_b,
        link_a, link_b, pos_a, pos_b, normal_b_to_a, distance, normal_force, friction1, dir1,
        friction2, dir2)`` in the solver's own order of the two bodies, in which the force that
        B exerts on A is ``normal_force * normal + friction1 * dir1 + friction2 * dir2`` [N],
        world frame (:func:`~.base.contact_force_N`), and A's on B its opposite. (A query
        filtered by body reorders the pair so that the body asked for is A and flips the
        normal, but not the friction terms: their sign is then unknown.)"""
        return p.getContactPoints(physicsClientId=self._cid) or ()

    def touching(self, name: str) -> tuple[str, ...]:
        """Sorted names of what touches ``name`` (robots by link, other bodies whole)."""
        body, link = self._b.resolve(name)
        kw = {} if link is None else {"linkIndexA": link}
        pts = p.getContactPoints(bodyA=body.uid, physicsClientId=self._cid, **kw) or ()
        return tuple(sorted({self._name_of(c[2], c[4]) for c in pts}))

    # -- test wrenches --------------------------------------------------------------------
    def apply_external_force(
        self,
        robot: str,
        link: str,
        force_world_N,
        point_link_m=(0.0, 0.0, 0.0),
        torque_world_Nm=(0.0, 0.0, 0.0),
    ) -> None:
        """Hold an external wrench on ``robot``'s ``link`` until changed or cleared.

        ``force_world_N`` (3,) [N] world frame, applied at ``point_link_m`` (3,) [m] given in
        the link frame (it moves with the link); ``torque_world_Nm`` (3,) [Nm]. ``step()``
        re-applies it before every physics step (pybullet clears forces after each step).
        A zero wrench removes it. ``robot`` may also be a shaft's name (link its part).
        """
        body, idx = self._b.resolve(f"{robot}/{link}")
        if idx is None:
            raise BackendError(f"'{robot}/{link}': a link name is required")
        vecs = []
        for label, v in (
            ("force_world_N", force_world_N),
            ("point_link_m", point_link_m),
            ("torque_world_Nm", torque_world_Nm),
        ):
            arr = np.asarray(v, dtype=float)
            if arr.shape != (3,) or not np.all(np.isfinite(arr)):
                raise BackendError(f"{label} must be 3 finite numbers, got {v!r}")
            vecs.append(arr)
        self._b._set_wrench(body.uid, idx, vecs[0], vecs[1], vecs[2])

    def clear_external_forces(self) -> None:
        """Remove every held test wrench."""
        self._b._wrenches.clear()

    # -- segmentation ---------------------------------------------------------------------
    def _names(self) -> dict:
        out = {}
        for body in self._b._bodies.values():
            out[body.name] = (body.uid, None)
            for link_name, idx in body.links.items():
                out[f"{body.name}/{link_name}"] = (body.uid, idx)
        return out

    def segmentation(self, robot: str, camera: str = "wrist") -> SegmentationFrame:
        """Render the ground-truth segmentation of ``robot``'s ``camera`` now."""
        cams = self._b.robot(robot).cameras
        if camera not in cams:
            raise UnknownNameError(f"camera of '{robot}'", camera, list(cams))
        cam = cams[camera]
        _, _, seg = cam.render(segmentation=True)
        body_id = np.where(seg >= 0, seg & ((1 << 24) - 1), -1).astype(np.int32)
        link = np.where(seg >= 0, (seg >> 24) - 1, -1).astype(np.int32)
        return SegmentationFrame(
            body_id=body_id,
            link_index=link,
            K=cam.K,
            T_base_cam=cam.T_base_cam(),
            T_world_cam=cam.T_world_cam(),
            t_s=self._b.t_s,
            names=self._names(),
        )

    def gt_boxes(
        self,
        robot: str,
        camera: str = "wrist",
        *,
        min_pixels: int = 10,
        seg: SegmentationFrame | None = None,
    ) -> list[GtBox]:
        """Ground-truth boxes of the shafts (class CSE/CSI) and their bearings (RB).

        Renders a segmentation unless ``seg`` is given; parts seen by fewer than
        ``min_pixels`` pixels are left out.
        """
        seg = seg if seg is not None else self.segmentation(robot, camera)
        out: list[GtBox] = []
        for name, spec in self._b.shaft_specs.items():
            sources = [(spec.name, name)]
            sources += [("RB", f"{name}/{p_.name}") for p_ in spec.parts if p_.kind == "bearing"]
            for cls, src in sources:
                m = seg.mask(src)
                n = int(m.sum())
                if n < min_pixels:
                    continue
                box, trunc = mask_box(m)
                box.flags.writeable = False
                out.append(GtBox(cls, box, n, src, trunc))
        return out
