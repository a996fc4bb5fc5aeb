"""Assets of the human-to-robot cell, built at run time into a cache folder.

- **UR3 + Allegro hand**: example-robot-data's ``ur3_robot.urdf`` with its right Allegro hand
  (four fingers, one a thumb) fixed on ``tool0``, in *one* URDF so that Pinocchio and pybullet
  read the same model. ``package://`` paths are made absolute. Extra massless links:
  ``grip_frame`` (the grip point, on the palm surface 3.6 cm below the first finger joints,
  its y axis along the thumb, x out of the palm, z along the fingers), ``grip_pad`` (a thin
  contact pad at the grip point: the paper's grip-point contact sensor) and ``palm_corner_*``
  frames used as collision-avoidance points.
- **Objects**: a bottle (cylinder body, neck, cap) and a banana-like object (an arc of
  cylinders). The object frame has its origin at mid-length, **z along the long axis**
  towards the end away from where the human holds it.
- **Human hand**: a C-shaped grip (palm slab behind the object, two side slabs) with a
  forearm, open towards the robot; its frame is the object frame of the held object.

Files are content-addressed (``<stem>_<sha1>.urdf``) and written atomically, so concurrent
worker processes can share the cache.
"""

from __future__ import annotations

import hashlib
import math
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsm_handover.controllers.assets_path import erd_robot_path, erd_share_dir
from fsm_handover.sim_backends._urdf import inertial_xml as _inertial
from fsm_handover.sim_backends._urdf import material_xml as _material
from fsm_handover.sim_backends._urdf import num as _f
from fsm_handover.sim_backends._urdf import vec as _v
from fsm_handover.sim_backends._urdf import write_atomic
from fsm_handover.sim_backends.errors import BackendError

H2R_ASSET_VERSION = "h2r-3"
UR3_URDF_REL = "ur_description/urdf/ur3_robot.urdf"
ALLEGRO_URDF_REL = "allegro_hand_description/urdf/allegro_right_hand.urdf"

ARM_JOINTS: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
ARM_LINKS: tuple[str, ...] = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
FINGER_JOINTS: tuple[str, ...] = tuple(f"joint_{i}.0" for i in range(16))
THUMB_JOINTS: tuple[str, ...] = ("joint_12.0", "joint_13.0", "joint_14.0", "joint_15.0")
# the open hand: every joint at 0 but the thumb's rotation at its lower limit
HAND_OPEN_RAD: tuple[float, ...] = tuple(0.263 if j == "joint_12.0" else 0.0 for j in FINGER_JOINTS)
PALM_LINKS: tuple[str, ...] = ("palm_link", "grip_pad")
FINGERTIP_LINKS: tuple[str, ...] = (
    "link_3.0_tip",
    "link_7.0_tip",
    "link_11.0_tip",
    "link_15.0_tip",
)
GRIP_FRAME = "grip_frame"

# Palm geometry (palm_link frame): palm face at x = +0.0111, first finger joints at z ~ 0,
# proximal flexion joints at z = 0.0164.
PALM_FACE_X_M = 0.0111
GRIP_Z_M = -0.025  # 2.5 cm below the first finger joints, 4.1 cm below the flexion joints
HAND_MOUNT_Z_M = 0.095  # palm bottom on the flange
GRIP_PAD_THICKNESS_M = 0.002

SKIN_RGBA = (0.93, 0.72, 0.58, 1.0)
BOTTLE_RGBA = (0.10, 0.55, 0.85, 1.0)
BANANA_RGBA = (0.95, 0.85, 0.10, 1.0)


@dataclass(frozen=True)
class ObjectSpec:
    """Geometry of a graspable object (object frame: origin mid-length, z = long axis).

    ``length_m``: end-to-end length along z [m]; ``radius_m``: radius of the graspable part
    [m]; ``mass_kg`` [kg]; ``hold_s_m``: where the human's hand centre sits along z [m]
    (negative: the lower end); ``grasp_from_top_m``: the grasp point's distance from the
    top end along z [m]; ``rgba`` its colour (the colour detector's class model).
    """

    name: str
    length_m: float
    radius_m: float
    mass_kg: float
    hold_s_m: float
    grasp_from_top_m: float
    rgba: tuple[float, float, float, float]

    @property
    def grasp_s_m(self) -> float:
        """Grasp point along z [m]."""
        return 0.5 * self.length_m - self.grasp_from_top_m


BOTTLE = ObjectSpec("bottle", 0.28, 0.032, 0.30, -0.112, 0.110, BOTTLE_RGBA)
BANANA = ObjectSpec("banana", 0.25, 0.019, 0.15, -0.097, 0.080, BANANA_RGBA)
OBJECTS: dict[str, ObjectSpec] = {"bottle": BOTTLE, "banana": BANANA}

# The human hand (C-grip) extent along the object axis [m] and its slab thickness [m].
HUMAN_GRIP_LENGTH_M = 0.05
HUMAN_SLAB_M = 0.022


def object_spec(name: str) -> ObjectSpec:
    """The :class:`ObjectSpec` of ``name`` (``bottle`` or ``banana``)."""
    if name not in OBJECTS:
        raise BackendError(f"unknown object '{name}'; known: {', '.join(sorted(OBJECTS))}")
    return OBJECTS[name]


def h2r_asset_dir() -> Path:
    """Cache folder of the generated files (inside the system temp folder)."""
    return Path(tempfile.gettempdir()) / "fsm_handover_assets" / "h2r"


def _write_cached(root: Path, stem: str, ext: str, text: str) -> Path:
    data = (H2R_ASSET_VERSION + "\n").encode() + text.encode()
    digest = hashlib.sha1(data).hexdigest()[:12]
    path = root / f"{stem}_{digest}.{ext}"
    write_atomic(path, text.encode("utf-8"))
    return path


def _body_and_links(text: str) -> str:
    """The content between ``<robot ...>`` and ``</robot>``."""
    start = text.index(">", text.index("<robot")) + 1
    end = text.rindex("</robot>")
    return text[start:end]


def _absolute_paths(text: str) -> str:
    root = str(erd_share_dir()).rstrip("/") + "/"
    out = text.replace("package://", root)
    if "package://" in out:
        raise BackendError("unresolved package:// path left in an example-robot-data URDF")
    return out


_INERTIA_RE = re.compile(r"<inertia\s+([^/>]*)/>")


def _sanitize_inertias(text: str) -> str:
    """Replace each inertia tensor by an isotropic one (the largest principal moment).

    Some Allegro distal links have tensors that violate the triangle inequality; pybullet
    would zero them and Pinocchio keep them, so the two models would disagree.
    """

    def fix(match: re.Match) -> str:
        attrs = dict(re.findall(r'(\w+)="([^"]*)"', match.group(1)))
        M = np.array(
            [
                [
                    float(attrs.get("ixx", 0)),
                    float(attrs.get("ixy", 0)),
                    float(attrs.get("ixz", 0)),
                ],
                [
                    float(attrs.get("ixy", 0)),
                    float(attrs.get("iyy", 0)),
                    float(attrs.get("iyz", 0)),
                ],
                [
                    float(attrs.get("ixz", 0)),
                    float(attrs.get("iyz", 0)),
                    float(attrs.get("izz", 0)),
                ],
            ]
        )
        i = float(max(np.max(np.abs(np.linalg.eigvalsh(M))), 1e-7))
        return f'<inertia ixx="{_f(i)}" ixy="0" ixz="0" iyy="{_f(i)}" iyz="0" izz="{_f(i)}"/>'

    return _INERTIA_RE.sub(fix, text)


def ur3_allegro_urdf_text() -> str:
    """The combined UR3 + right Allegro hand URDF (see the module docstring)."""
    ur3 = _absolute_paths(erd_robot_path(UR3_URDF_REL).read_text())
    hand = _absolute_paths(erd_robot_path(ALLEGRO_URDF_REL).read_text())
    # drop the UR3's gazebo/transmission noise is not needed: both parsers ignore them
    body = _body_and_links(ur3)
    # the UR3's root is the massless "world" link; keep it (fixed base in pybullet)
    hand_body = _sanitize_inertias(_body_and_links(hand))
    pad_x = PALM_FACE_X_M + 0.5 * GRIP_PAD_THICKNESS_M
    corners = {
        "palm_corner_top_index": (PALM_FACE_X_M, 0.050, 0.000),
        "palm_corner_top_ring": (PALM_FACE_X_M, -0.050, 0.000),
        "palm_corner_bottom_index": (PALM_FACE_X_M, 0.050, -0.085),
        "palm_corner_bottom_ring": (PALM_FACE_X_M, -0.050, -0.085),
        "palm_back_centre": (-0.030, 0.0, -0.045),
    }
    extra = [
        '<joint name="hand_mount_joint" type="fixed"><parent link="tool0"/>'
        f'<child link="palm_link"/><origin xyz="0 0 {_f(HAND_MOUNT_Z_M)}" rpy="0 0 0"/></joint>',
        f'<link name="{GRIP_FRAME}">' + _inertial(0.0) + "</link>",
        f'<joint name="grip_frame_joint" type="fixed"><parent link="palm_link"/>'
        f'<child link="{GRIP_FRAME}"/><origin xyz="{_f(PALM_FACE_X_M)} 0 {_f(GRIP_Z_M)}" '
        'rpy="0 0 0"/></joint>',
        '<link name="grip_pad">' + _inertial(0.0) + '<visual><geometry><box size="'
        f'{_f(GRIP_PAD_THICKNESS_M)} 0.04 0.03"/></geometry>'
        + _material("pad_mat", (0.85, 0.15, 0.15, 1.0))
        + '</visual><collision><geometry><box size="'
        f'{_f(GRIP_PAD_THICKNESS_M)} 0.04 0.03"/></geometry></collision></link>',
        '<joint name="grip_pad_joint" type="fixed"><parent link="palm_link"/>'
        f'<child link="grip_pad"/><origin xyz="{_f(pad_x)} 0 {_f(GRIP_Z_M)}" rpy="0 0 0"/>'
        "</joint>",
    ]
    for name, xyz in corners.items():
        extra.append(f'<link name="{name}">' + _inertial(0.0) + "</link>")
        extra.append(
            f'<joint name="{name}_joint" type="fixed"><parent link="palm_link"/>'
            f'<child link="{name}"/><origin xyz="{_v(xyz)}" rpy="0 0 0"/></joint>'
        )
    return (
        '<?xml version="1.0"?>\n<robot name="ur3_allegro">\n'
        + body
        + "\n"
        + hand_body
        + "\n"
        + "\n".join(extra)
        + "\n</robot>\n"
    )


def _cyl_inertia(m: float, r: float, h: float) -> tuple[float, float, float]:
    ixx = m * (3 * r * r + h * h) / 12.0
    return (ixx, ixx, 0.5 * m * r * r)


def bottle_urdf_text(spec: ObjectSpec = BOTTLE) -> str:
    """A bottle along z: body cylinder, neck and cap (one rigid link, several shapes)."""
    L, r = spec.length_m, spec.radius_m
    body_len = 0.78 * L
    neck_len = L - body_len - 0.012
    neck_r = 0.42 * r
    z_body = -0.5 * L + 0.5 * body_len
    z_neck = -0.5 * L + body_len + 0.5 * neck_len
    z_cap = 0.5 * L - 0.006
    shapes = [
        (z_body, r, body_len, spec.rgba),
        (z_neck, neck_r, neck_len, spec.rgba),
        (z_cap, neck_r + 0.002, 0.012, (0.95, 0.95, 0.95, 1.0)),
    ]
    parts = []
    for i, (z, rad, h, rgba) in enumerate(shapes):
        geo = f'<geometry><cylinder radius="{_f(rad)}" length="{_f(h)}"/></geometry>'
        org = f'<origin xyz="0 0 {_f(z)}" rpy="0 0 0"/>'
        parts.append(f"<visual>{org}{geo}{_material(f'bottle_{i}', rgba)}</visual>")
        parts.append(f"<collision>{org}{geo}</collision>")
    inertia = _cyl_inertia(spec.mass_kg, r, L)
    # the centre of mass is put at the frame origin (pybullet's base frame is the inertial
    # frame; keeping them equal keeps every pose in this module a link-frame pose)
    return (
        '<?xml version="1.0"?>\n<robot name="bottle"><link name="bottle">'
        + _inertial(spec.mass_kg, inertia)
        + "".join(parts)
        + "</link></robot>\n"
    )


def banana_points(spec: ObjectSpec = BANANA, n: int = 5) -> np.ndarray:
    """Centres (n+1, 3) of the banana's arc in the object frame [m] (bent towards -x)."""
    L = spec.length_m
    sag = 0.12 * L  # arc height
    # circle through the ends (0, 0, -L/2), (0, 0, L/2) and the mid-point (-sag, 0, 0)
    R = (0.25 * L * L + sag * sag) / (2.0 * sag)
    half = math.asin(0.5 * L / R)
    out = []
    for k in range(n + 1):
        a = -half + 2.0 * half * k / n
        out.append((-(R * math.cos(a) - (R - sag)), 0.0, R * math.sin(a)))
    pts = np.array(out)
    pts[:, 0] -= pts[:, 0].mean()  # centre the arc on the frame
    return pts


def banana_urdf_text(spec: ObjectSpec = BANANA) -> str:
    """A banana-like object: cylinders along an arc bent away from the robot (towards -x)."""
    pts = banana_points(spec)
    parts = []
    for i in range(len(pts) - 1):
        a, b = pts[i], pts[i + 1]
        mid = 0.5 * (a + b)
        d = b - a
        seg = float(np.linalg.norm(d))
        pitch = math.atan2(d[0], d[2])
        taper = 0.75 if i in (0, len(pts) - 2) else 1.0
        geo = (
            f'<geometry><cylinder radius="{_f(spec.radius_m * taper)}" '
            f'length="{_f(seg + 0.004)}"/></geometry>'
        )
        org = f'<origin xyz="{_v(mid)}" rpy="0 {_f(pitch)} 0"/>'
        parts.append(f"<visual>{org}{geo}{_material(f'banana_{i}', spec.rgba)}</visual>")
        parts.append(f"<collision>{org}{geo}</collision>")
    inertia = _cyl_inertia(spec.mass_kg, spec.radius_m, spec.length_m)
    return (
        '<?xml version="1.0"?>\n<robot name="banana"><link name="banana">'
        + _inertial(spec.mass_kg, inertia, (0.0, 0.0, 0.0))
        + "".join(parts)
        + "</link></robot>\n"
    )


def human_hand_boxes(spec: ObjectSpec) -> list[tuple[str, tuple, tuple]]:
    """``(name, centre xyz, size xyz)`` of the human hand's boxes in the object frame [m].

    A C-grip around the object at ``z = hold_s_m``: a palm slab behind it (-x, the human's
    side) and two side slabs (fingers and thumb) at +-y, open towards +x (the robot).
    """
    r = spec.radius_m
    t = HUMAN_SLAB_M
    h = HUMAN_GRIP_LENGTH_M
    z = spec.hold_s_m
    w = 2 * r + 2 * t
    return [
        ("palm", (-(r + 0.5 * t), 0.0, z), (t, w, h)),
        ("fingers", (0.0, r + 0.5 * t, z), (2 * r * 0.9, t, h)),
        ("thumb", (0.0, -(r + 0.5 * t), z), (2 * r * 0.9, t, h)),
    ]


def human_hand_urdf_text(spec: ObjectSpec) -> str:
    """The human hand + forearm holding ``spec`` (frame: the held object's frame)."""
    parts = []
    for name, c, s in human_hand_boxes(spec):
        geo = f'<geometry><box size="{_v(s)}"/></geometry>'
        org = f'<origin xyz="{_v(c)}" rpy="0 0 0"/>'
        parts.append(f"<visual>{org}{geo}{_material('skin_' + name, SKIN_RGBA)}</visual>")
        parts.append(f"<collision>{org}{geo}</collision>")
    # forearm: a cylinder from behind the palm slab towards the human (-x) and down
    r = spec.radius_m
    fa_len = 0.22
    fa_r = 0.03
    start = np.array([-(r + HUMAN_SLAB_M), 0.0, spec.hold_s_m])
    direction = np.array([-math.cos(math.radians(25)), 0.0, -math.sin(math.radians(25))])
    mid = start + direction * (0.5 * fa_len + 0.01)
    pitch = math.atan2(direction[0], direction[2])
    geo = f'<geometry><cylinder radius="{_f(fa_r)}" length="{_f(fa_len)}"/></geometry>'
    org = f'<origin xyz="{_v(mid)}" rpy="0 {_f(pitch)} 0"/>'
    parts.append(f"<visual>{org}{geo}{_material('skin_arm', SKIN_RGBA)}</visual>")
    parts.append(f"<collision>{org}{geo}</collision>")
    return (
        '<?xml version="1.0"?>\n<robot name="human_hand"><link name="human_hand">'
        + _inertial(0.8, (0.004, 0.004, 0.004))
        + "".join(parts)
        + "</link></robot>\n"
    )


def floor_urdf_text() -> str:
    """A static floor slab (top at z = 0) and nothing else."""
    return (
        '<?xml version="1.0"?>\n<robot name="floor"><link name="floor">'
        + _inertial(0.0)
        + '<visual><origin xyz="0 0 -0.01"/><geometry><box size="4 4 0.02"/></geometry>'
        + _material("floor_mat", (0.55, 0.55, 0.55, 1.0))
        + '</visual><collision><origin xyz="0 0 -0.01"/><geometry><box size="4 4 0.02"/>'
        "</geometry></collision></link></robot>\n"
    )


PEDESTAL_RADIUS_M = 0.08


def pedestal_urdf_text(height_m: float, radius_m: float = PEDESTAL_RADIUS_M) -> str:
    """A static pedestal cylinder under the robot base (top at z = 0 of its frame)."""
    return (
        '<?xml version="1.0"?>\n<robot name="pedestal"><link name="pedestal">'
        + _inertial(0.0)
        + f'<visual><origin xyz="0 0 {_f(-height_m / 2)}"/><geometry>'
        f'<cylinder radius="{_f(radius_m)}" '
        f'length="{_f(height_m)}"/></geometry>'
        + _material("ped_mat", (0.35, 0.35, 0.38, 1.0))
        + f'</visual><collision><origin xyz="0 0 {_f(-height_m / 2)}"/><geometry>'
        f'<cylinder radius="{_f(radius_m)}" length="{_f(height_m)}"/></geometry></collision>'
        "</link></robot>\n"
    )


@dataclass(frozen=True)
class H2RAssetPaths:
    """Paths of the generated files."""

    robot_urdf: Path
    object_urdf: dict
    human_urdf: dict
    floor_urdf: Path
    pedestal_urdf: Path


def build_h2r_assets(root: Path | None = None, pedestal_height_m: float = 0.8) -> H2RAssetPaths:
    """Write (or reuse) every asset of the cell under ``root`` and return their paths."""
    root = Path(root) if root is not None else h2r_asset_dir()
    objects = {
        "bottle": _write_cached(root, "bottle", "urdf", bottle_urdf_text(BOTTLE)),
        "banana": _write_cached(root, "banana", "urdf", banana_urdf_text(BANANA)),
    }
    humans = {
        name: _write_cached(root, f"human_{name}", "urdf", human_hand_urdf_text(spec))
        for name, spec in OBJECTS.items()
    }
    return H2RAssetPaths(
        robot_urdf=_write_cached(root, "ur3_allegro", "urdf", ur3_allegro_urdf_text()),
        object_urdf=objects,
        human_urdf=humans,
        floor_urdf=_write_cached(root, "floor", "urdf", floor_urdf_text()),
        pedestal_urdf=_write_cached(
            root, "pedestal", "urdf", pedestal_urdf_text(pedestal_height_m)
        ),
    )
