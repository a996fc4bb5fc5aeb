"""Scene assets built at run time (nothing downloaded): shafts, box, table, marker, robots.

The two shafts are modelled on an engine's counter-rotating balance shafts, exhaust side
(CSE) and intake side (CSI): a steel shaft with two roller bearings (RB), a cogwheel near
one end and a balance collar or flange, each part its own link so that segmentation tells
the parts apart. :class:`ShaftSpec` carries the geometry that perception and the states
use. The shaft frame has its origin on the axis at mid-length and **x along the axis toward
the cogwheel end**; ``s`` is the coordinate along that axis [m].

Files are written into a content-addressed cache folder, atomically, so concurrent
processes can share it.
"""

from __future__ import annotations

import hashlib
import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fsm_handover.frames import R_to_rpy, inv_T, pose_from_xyz_rpy
from fsm_handover.sim_backends._erd import erd_share_dir, panda_urdf_path
from fsm_handover.sim_backends._urdf import inertial_xml as _inertial_xml
from fsm_handover.sim_backends._urdf import material_xml as _material
from fsm_handover.sim_backends._urdf import num as _f
from fsm_handover.sim_backends._urdf import vec as _xyz
from fsm_handover.sim_backends._urdf import write_atomic as _write_atomic
from fsm_handover.sim_backends.errors import BackendError, UnknownNameError

ASSET_VERSION = "1"

STEEL_RGBA = (0.62, 0.63, 0.66, 1.0)
DARK_STEEL_RGBA = (0.30, 0.31, 0.34, 1.0)
# The CSI's thin flange is anodised magenta so that the two shaft types differ visibly in
# every view (the CSE keeps its dark-steel collar).
CSI_COLLAR_RGBA = (0.62, 0.10, 0.55, 1.0)
BEARING_RGBA = (0.86, 0.66, 0.16, 1.0)
COGWHEEL_RGBA = (0.10, 0.42, 0.20, 1.0)
BOX_RGBA = (0.15, 0.30, 0.65, 1.0)
TABLE_RGBA = (0.72, 0.60, 0.45, 1.0)

# The Panda hand: the finger pads' centre (TCP) and the palm's lowest point along z_hand.
PANDA_TCP_Z_M = 0.1034
PANDA_PALM_Z_M = 0.069
PANDA_MAX_WIDTH_M = 0.08


@dataclass(frozen=True)
class ShaftPart:
    """One coaxial part of a shaft.

    ``kind``: "body", "bearing", "cogwheel" or "collar"; ``s_m``: centre along the axis [m];
    ``length_m``: extent along the axis [m]; ``radius_m``: outer radius [m] (tooth tip radius
    of a cogwheel); ``mass_kg`` [kg]; ``rgba`` its colour.
    """

    name: str
    kind: str
    s_m: float
    length_m: float
    radius_m: float
    mass_kg: float
    rgba: tuple[float, float, float, float]

    @property
    def s_range_m(self) -> tuple[float, float]:
        """(start, end) of the part along the axis [m]."""
        return (self.s_m - self.length_m / 2, self.s_m + self.length_m / 2)


@dataclass(frozen=True)
class ShaftSpec:
    """Geometry and mass of a shaft type, in the shaft frame (x along the axis).

    ``giver_grasp_s_m``: where the giver's finger pads should close (CSE: midway between the
    bearings; CSI: closer to the cogwheel). ``receiver_grasp_s_m``: where the receiver's pads
    close when it approaches along the axis from the cogwheel end until the shaft's tip
    touches its palm (the pads then sit on the cogwheel). ``cog_teeth`` and
    ``cog_root_radius_m`` shape the cogwheel's visual profile (its collision is the tip
    cylinder).
    """

    name: str
    length_m: float
    radius_m: float
    parts: tuple[ShaftPart, ...]
    giver_grasp_s_m: float
    receiver_grasp_s_m: float
    cog_teeth: int
    cog_root_radius_m: float

    def part(self, name: str) -> ShaftPart:
        """The part called ``name`` ("body", "bearing_0", "bearing_1", "cogwheel", ...)."""
        for p in self.parts:
            if p.name == name:
                return p
        raise UnknownNameError("shaft part", name, [p.name for p in self.parts])

    @property
    def mass_kg(self) -> float:
        """Total mass [kg]."""
        return float(sum(p.mass_kg for p in self.parts))

    @property
    def com_s_m(self) -> float:
        """Centre of mass along the axis [m]."""
        return float(sum(p.mass_kg * p.s_m for p in self.parts) / self.mass_kg)

    @property
    def bearing_s_m(self) -> tuple[float, float]:
        """Centres of the two roller bearings along the axis [m], in increasing s."""
        s = sorted(p.s_m for p in self.parts if p.kind == "bearing")
        return (s[0], s[1])

    @property
    def bearing_radius_m(self) -> float:
        """Outer radius of the roller bearings [m]."""
        return max(p.radius_m for p in self.parts if p.kind == "bearing")

    @property
    def bearing_width_m(self) -> float:
        """Width of a roller bearing along the axis [m]."""
        return max(p.length_m for p in self.parts if p.kind == "bearing")

    @property
    def cogwheel_s_m(self) -> float:
        """Centre of the cogwheel along the axis [m] (on the +x side)."""
        return self.part("cogwheel").s_m

    @property
    def cogwheel_radius_m(self) -> float:
        """Tooth tip radius of the cogwheel [m]."""
        return self.part("cogwheel").radius_m

    @property
    def max_radius_m(self) -> float:
        """Largest radius of any part [m]: the shaft lies on parts of this radius."""
        return max(p.radius_m for p in self.parts)

    @property
    def cog_end_s_m(self) -> float:
        """Axis coordinate of the shaft's tip on the cogwheel side [m] (= length / 2)."""
        return self.length_m / 2

    def point_shaft_m(self, s_m: float) -> np.ndarray:
        """Point on the axis at ``s_m``, in the shaft frame [m], shape (3,)."""
        return np.array([float(s_m), 0.0, 0.0])


def _cse() -> ShaftSpec:
    L, r = 0.30, 0.013
    parts = (
        ShaftPart("body", "body", 0.0, L, r, 0.36, STEEL_RGBA),
        ShaftPart("bearing_0", "bearing", -0.08, 0.018, 0.026, 0.06, BEARING_RGBA),
        ShaftPart("bearing_1", "bearing", 0.04, 0.018, 0.026, 0.06, BEARING_RGBA),
        ShaftPart("cogwheel", "cogwheel", L / 2 - 0.035, 0.024, 0.025, 0.10, COGWHEEL_RGBA),
        ShaftPart("collar", "collar", -L / 2 + 0.0175, 0.035, 0.019, 0.12, DARK_STEEL_RGBA),
    )
    return ShaftSpec(
        name="CSE",
        length_m=L,
        radius_m=r,
        parts=parts,
        giver_grasp_s_m=-0.02,
        receiver_grasp_s_m=L / 2 - (PANDA_TCP_Z_M - PANDA_PALM_Z_M),
        cog_teeth=24,
        cog_root_radius_m=0.0215,
    )


def _csi() -> ShaftSpec:
    L, r = 0.25, 0.012
    parts = (
        ShaftPart("body", "body", 0.0, L, r, 0.26, STEEL_RGBA),
        ShaftPart("bearing_0", "bearing", -0.07, 0.016, 0.024, 0.05, BEARING_RGBA),
        ShaftPart("bearing_1", "bearing", 0.03, 0.016, 0.024, 0.05, BEARING_RGBA),
        ShaftPart("cogwheel", "cogwheel", L / 2 - 0.035, 0.024, 0.023, 0.08, COGWHEEL_RGBA),
        ShaftPart("collar", "collar", -L / 2 + 0.004, 0.008, 0.021, 0.04, CSI_COLLAR_RGBA),
    )
    return ShaftSpec(
        name="CSI",
        length_m=L,
        radius_m=r,
        parts=parts,
        giver_grasp_s_m=0.0,
        receiver_grasp_s_m=L / 2 - (PANDA_TCP_Z_M - PANDA_PALM_Z_M),
        cog_teeth=18,
        cog_root_radius_m=0.0195,
    )


SHAFT_SPECS: dict[str, ShaftSpec] = {"CSE": _cse(), "CSI": _csi()}


def shaft_spec(name: str) -> ShaftSpec:
    """The :class:`ShaftSpec` of shaft type ``name`` ("CSE" or "CSI")."""
    if name not in SHAFT_SPECS:
        raise UnknownNameError("shaft type", name, list(SHAFT_SPECS))
    return SHAFT_SPECS[name]


@dataclass(frozen=True)
class MarkerSpec:
    """The ArUco marker plate on the giver's hand.

    ``T_hand_marker``: pose of the marker frame (OpenCV's: origin at the square's centre on
    the visible face, x right, y up as the marker image is seen, z out of the face) in the
    ``panda_hand`` frame. ``size_m``: side of the black square (what ``solvePnP`` needs);
    ``border_m``: the white margin around it.
    """

    marker_id: int
    size_m: float
    border_m: float
    T_hand_marker: np.ndarray

    @property
    def plate_size_m(self) -> float:
        """Side of the whole plate, border included [m]."""
        return self.size_m + 2 * self.border_m

    def T_marker_shaft(self, T_hand_shaft: np.ndarray) -> np.ndarray:
        """Shaft pose in the marker frame for a given grasp ``T_hand_shaft`` (4x4)."""
        return inv_T(self.T_hand_marker) @ T_hand_shaft


def marker_spec(
    marker_id: int, size_m: float, border_m: float, xyz_m: Sequence[float], rpy_rad: Sequence[float]
) -> MarkerSpec:
    """A :class:`MarkerSpec` from the cell's marker fields."""
    T = pose_from_xyz_rpy(xyz_m, rpy_rad)
    return MarkerSpec(int(marker_id), float(size_m), float(border_m), T)


def T_hand_shaft_grasp(spec: ShaftSpec, s_m: float | None = None) -> np.ndarray:
    """Nominal giver grasp: shaft axis along x_hand at the TCP, pads at ``s_m``.

    ``s_m`` defaults to ``spec.giver_grasp_s_m``; the shaft frame's z is the hand's z
    (so that the cogwheel end points along +x_hand, where the marker faces).
    """
    s = spec.giver_grasp_s_m if s_m is None else float(s_m)
    T = np.eye(4)
    T[:3, 3] = [-s, 0.0, PANDA_TCP_Z_M]
    return T


# ---------------------------------------------------------------------------------------
# File writing


def default_asset_dir() -> Path:
    """The cache folder for generated assets (inside the system temp dir)."""
    return Path(tempfile.gettempdir()) / "fsm_handover_assets"


def _cache_path(root: Path, stem: str, ext: str, content: bytes) -> Path:
    digest = hashlib.sha1(ASSET_VERSION.encode() + content).hexdigest()[:12]
    return root / f"{stem}_{digest}.{ext}"


def gear_obj_text(tip_radius_m: float, root_radius_m: float, width_m: float, teeth: int) -> str:
    """OBJ text of a spur gear along z (centred), with per-face normals."""
    n = int(teeth)
    pts: list[tuple[float, float]] = []
    for k in range(n):
        a0 = 2 * math.pi * k / n
        da = 2 * math.pi / n
        for frac, rad in (
            (0.0, root_radius_m),
            (0.15, tip_radius_m),
            (0.45, tip_radius_m),
            (0.6, root_radius_m),
        ):
            a = a0 + frac * da
            pts.append((rad * math.cos(a), rad * math.sin(a)))
    m = len(pts)
    h = width_m / 2
    lines = ["# spur gear generated by fsm_handover.sim_backends.assets", "o gear"]
    for z in (-h, h):
        lines.append(f"v 0 0 {_f(z)}")
        for x, y in pts:
            lines.append(f"v {_f(x)} {_f(y)} {_f(z)}")
    # vertex ids: bottom centre 1, bottom ring 2..m+1, top centre m+2, top ring m+3..2m+2
    lines.append("vn 0 0 -1")
    lines.append("vn 0 0 1")
    for i in range(m):
        x0, y0 = pts[i]
        x1, y1 = pts[(i + 1) % m]
        nx, ny = y1 - y0, -(x1 - x0)
        norm = math.hypot(nx, ny) or 1.0
        lines.append(f"vn {_f(nx / norm)} {_f(ny / norm)} 0")
    for i in range(m):
        j = (i + 1) % m
        b0, b1 = 2 + i, 2 + j
        t0, t1 = m + 3 + i, m + 3 + j
        lines.append(f"f 1//1 {b1}//1 {b0}//1")
        lines.append(f"f {m + 2}//2 {t0}//2 {t1}//2")
        lines.append(f"f {b0}//{3 + i} {b1}//{3 + i} {t1}//{3 + i}")
        lines.append(f"f {b0}//{3 + i} {t1}//{3 + i} {t0}//{3 + i}")
    return "\n".join(lines) + "\n"


def marker_image(marker_id: int, size_m: float, border_m: float, px_per_m: float = 5000.0):
    """Marker plate texture (uint8 grey image): DICT_4X4_50 ``marker_id`` with white margin."""
    import cv2

    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    side_px = int(round(size_m * px_per_m / 6)) * 6
    img = cv2.aruco.generateImageMarker(dictionary, int(marker_id), side_px, borderBits=1)
    pad = int(round(border_m / size_m * side_px))
    return cv2.copyMakeBorder(img, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=255)


def plate_obj_text(plate_size_m: float, thickness_m: float, mtl_name: str) -> str:
    """OBJ text of a square plate: front face z = 0 textured (u right, v up), back at -t.

    The rest of the plate maps to a white corner of the texture.
    """
    a = plate_size_m / 2
    t = thickness_m
    lines = [f"mtllib {mtl_name}", "o marker_plate", "usemtl marker"]
    corners = [(-a, -a), (a, -a), (a, a), (-a, a)]
    for z in (0.0, -t):
        for x, y in corners:
            lines.append(f"v {_f(x)} {_f(y)} {_f(z)}")
    lines += ["vt 0 0", "vt 1 0", "vt 1 1", "vt 0 1", "vt 0.005 0.005"]
    lines += ["vn 0 0 1", "vn 0 0 -1", "vn 1 0 0", "vn -1 0 0", "vn 0 1 0", "vn 0 -1 0"]
    lines += ["f 1/1/1 2/2/1 3/3/1", "f 1/1/1 3/3/1 4/4/1"]  # front, textured
    w = 5
    lines += [f"f 5/{w}/2 7/{w}/2 6/{w}/2", f"f 5/{w}/2 8/{w}/2 7/{w}/2"]  # back
    sides = [((2, 6, 7, 3), 3), ((1, 4, 8, 5), 4), ((4, 3, 7, 8), 5), ((1, 5, 6, 2), 6)]
    for (i0, i1, i2, i3), nrm in sides:
        lines.append(f"f {i0}/{w}/{nrm} {i1}/{w}/{nrm} {i2}/{w}/{nrm}")
        lines.append(f"f {i0}/{w}/{nrm} {i2}/{w}/{nrm} {i3}/{w}/{nrm}")
    return "\n".join(lines) + "\n"


def _inertia_cylinder_x(m: float, r: float, h: float) -> tuple[float, float, float]:
    ixx = 0.5 * m * r * r
    iyy = m * (3 * r * r + h * h) / 12.0
    return ixx, iyy, iyy


def shaft_urdf_text(spec: ShaftSpec, gear_obj_path: Path) -> str:
    """URDF of a shaft: base link "body" (the shaft frame), one fixed link per other part."""
    rot = f'rpy="0 {_f(math.pi / 2)} 0"'
    out = [f'<?xml version="1.0"?>\n<robot name="shaft_{spec.name}">']
    for part in spec.parts:
        inertia = _inertia_cylinder_x(part.mass_kg, part.radius_m, part.length_m)
        if part.kind == "cogwheel":
            geom = f'<mesh filename="{gear_obj_path}" scale="1 1 1"/>'
        else:
            geom = f'<cylinder radius="{_f(part.radius_m)}" length="{_f(part.length_m)}"/>'
        coll = f'<cylinder radius="{_f(part.radius_m)}" length="{_f(part.length_m)}"/>'
        out.append(
            f'<link name="{part.name}">{_inertial_xml(part.mass_kg, inertia)}'
            f'<visual><origin xyz="0 0 0" {rot}/><geometry>{geom}</geometry>'
            f"{_material(part.name + '_mat', part.rgba)}</visual>"
            f'<collision><origin xyz="0 0 0" {rot}/><geometry>{coll}</geometry></collision>'
            "</link>"
        )
        if part.name != "body":
            out.append(
                f'<joint name="{part.name}_joint" type="fixed"><parent link="body"/>'
                f'<child link="{part.name}"/><origin xyz="{_f(part.s_m)} 0 0" rpy="0 0 0"/>'
                "</joint>"
            )
    out.append("</robot>\n")
    return "\n".join(out)


def box_urdf_text(inner: tuple[float, float, float], wall: float) -> str:
    """URDF of an open-top box; its frame at the centre of the floor's underside."""
    lx, ly, hz = inner
    ox, oy = lx + 2 * wall, ly + 2 * wall
    pieces = [
        ((0.0, 0.0, wall / 2), (ox, oy, wall)),
        ((+(lx + wall) / 2, 0.0, wall + hz / 2), (wall, oy, hz)),
        ((-(lx + wall) / 2, 0.0, wall + hz / 2), (wall, oy, hz)),
        ((0.0, +(ly + wall) / 2, wall + hz / 2), (lx, wall, hz)),
        ((0.0, -(ly + wall) / 2, wall + hz / 2), (lx, wall, hz)),
    ]
    out = ['<?xml version="1.0"?>\n<robot name="box"><link name="box">']
    out.append(_inertial_xml(0.0, (0.0, 0.0, 0.0)))
    for xyz, size in pieces:
        g = (
            f'<origin xyz="{_xyz(xyz)}" rpy="0 0 0"/>'
            f'<geometry><box size="{_xyz(size)}"/></geometry>'
        )
        out.append(f"<visual>{g}{_material('box_mat', BOX_RGBA)}</visual>")
        out.append(f"<collision>{g}</collision>")
    out.append("</link></robot>\n")
    return "\n".join(out)


def table_urdf_text(size_xy: tuple[float, float], thickness: float) -> str:
    """URDF of the table slab; its frame at the centre of the top face (z = 0)."""
    g = (
        f'<origin xyz="0 0 {_f(-thickness / 2)}" rpy="0 0 0"/>'
        f'<geometry><box size="{_f(size_xy[0])} {_f(size_xy[1])} {_f(thickness)}"/></geometry>'
    )
    return (
        '<?xml version="1.0"?>\n<robot name="table"><link name="table">'
        + _inertial_xml(0.0, (0.0, 0.0, 0.0))
        + f"<visual>{g}{_material('table_mat', TABLE_RGBA)}</visual><collision>{g}</collision>"
        + "</link></robot>\n"
    )


def _origin_xml(T: np.ndarray) -> str:
    return f'<origin xyz="{_xyz(T[:3, 3])}" rpy="{_xyz(R_to_rpy(T[:3, :3]))}"/>'


_ZERO_INERTIAL = _inertial_xml(0.0, (0.0, 0.0, 0.0))


def panda_urdf_text(T_hand_cam: np.ndarray, marker_obj: Path | None, T_hand_marker) -> str:
    """example-robot-data's Panda, mesh paths made absolute, plus massless extra links.

    Extra links (all mass 0, so the dynamics equal the original URDF's): ``wrist_camera``
    (a visual box behind the lens), ``wrist_camera_optical`` (the optical frame), and for
    the giver ``aruco_marker`` (the marker frame, with the textured plate).
    """
    src = panda_urdf_path().read_text()
    root = str(erd_share_dir()).rstrip("/") + "/"
    text = src.replace("package://example-robot-data/", root)
    if "package://" in text:
        raise BackendError(f"unresolved package:// path left in {panda_urdf_path()}")
    body_T = np.eye(4)
    body_T[:3, 3] = [0.0, 0.0, -0.0135]  # camera housing 25 mm deep, lens face at the optics
    extra = [
        '<link name="wrist_camera_optical">' + _ZERO_INERTIAL + "</link>",
        '<joint name="wrist_camera_optical_joint" type="fixed"><parent link="panda_hand"/>'
        f'<child link="wrist_camera_optical"/>{_origin_xml(T_hand_cam)}</joint>',
        '<link name="wrist_camera">' + _ZERO_INERTIAL + f"<visual>{_origin_xml(body_T)}"
        '<geometry><box size="0.09 0.025 0.025"/></geometry>'
        + _material("camera_mat", (0.12, 0.12, 0.13, 1.0))
        + "</visual></link>",
        '<joint name="wrist_camera_joint" type="fixed"><parent link="wrist_camera_optical"/>'
        '<child link="wrist_camera"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>',
    ]
    if marker_obj is not None:
        extra += [
            '<link name="aruco_marker">' + _ZERO_INERTIAL + '<visual><origin xyz="0 0 0" '
            f'rpy="0 0 0"/><geometry><mesh filename="{marker_obj}" scale="1 1 1"/></geometry>'
            "</visual></link>",
            '<joint name="aruco_marker_joint" type="fixed"><parent link="panda_hand"/>'
            f'<child link="aruco_marker"/>{_origin_xml(T_hand_marker)}</joint>',
        ]
    idx = text.rfind("</robot>")
    return text[:idx] + "\n".join(extra) + "\n" + text[idx:]


@dataclass(frozen=True)
class AssetPaths:
    """Paths of the generated files."""

    root: Path
    giver_urdf: Path
    receiver_urdf: Path
    shaft_urdf: dict[str, Path]
    box_urdf: Path
    table_urdf: Path
    marker_obj: Path
    marker_png: Path


def build_assets(
    *,
    root: Path,
    marker: MarkerSpec,
    T_hand_cam_giver: np.ndarray,
    T_hand_cam_receiver: np.ndarray,
    box_inner_size_m: tuple[float, float, float],
    box_wall_m: float,
    table_size_xy_m: tuple[float, float],
    table_thickness_m: float,
) -> AssetPaths:
    """Write (or reuse) every asset file under ``root`` and return their paths."""
    import cv2

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    img = marker_image(marker.marker_id, marker.size_m, marker.border_m)
    ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))
    if not ok:
        raise BackendError("could not encode the marker texture as PNG")
    png_bytes = png.tobytes()
    png_path = _cache_path(root, f"marker_{marker.marker_id}", "png", png_bytes)
    _write_atomic(png_path, png_bytes)
    mtl = (
        f"newmtl marker\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nNs 1\nd 1\nillum 1\nmap_Kd {png_path.name}\n"
    ).encode()
    mtl_path = _cache_path(root, f"marker_{marker.marker_id}", "mtl", mtl)
    _write_atomic(mtl_path, mtl)
    obj = plate_obj_text(marker.plate_size_m, 0.002, mtl_path.name).encode()
    obj_path = _cache_path(root, f"marker_{marker.marker_id}", "obj", obj)
    _write_atomic(obj_path, obj)

    shaft_paths = {}
    for name, spec in SHAFT_SPECS.items():
        cog = spec.part("cogwheel")
        gear = gear_obj_text(
            cog.radius_m, spec.cog_root_radius_m, cog.length_m, spec.cog_teeth
        ).encode()
        gear_path = _cache_path(root, f"gear_{name}", "obj", gear)
        _write_atomic(gear_path, gear)
        urdf = shaft_urdf_text(spec, gear_path).encode()
        urdf_path = _cache_path(root, f"shaft_{name}", "urdf", urdf)
        _write_atomic(urdf_path, urdf)
        shaft_paths[name] = urdf_path

    def _urdf(stem: str, text: str) -> Path:
        data = text.encode()
        path = _cache_path(root, stem, "urdf", data)
        _write_atomic(path, data)
        return path

    return AssetPaths(
        root=root,
        giver_urdf=_urdf(
            "panda_giver", panda_urdf_text(T_hand_cam_giver, obj_path, marker.T_hand_marker)
        ),
        receiver_urdf=_urdf("panda_receiver", panda_urdf_text(T_hand_cam_receiver, None, None)),
        shaft_urdf=shaft_paths,
        box_urdf=_urdf("box", box_urdf_text(box_inner_size_m, box_wall_m)),
        table_urdf=_urdf("table", table_urdf_text(table_size_xy_m, table_thickness_m)),
        marker_obj=obj_path,
        marker_png=png_path,
    )
