"""View-frustum culling for pybullet's TinyRenderer: the same image, fewer triangles.

TinyRenderer transforms and rasterises every triangle of every visual shape in the world
for every image, whether or not it can land in the view; the Panda's visual meshes are
most of that work (a 160x120 frame of the robot-to-robot cell costs about 15 times more
with the two arms in it than without them). For one render, :func:`hidden_outside` makes
invisible (alpha 0, which TinyRenderer skips) each link whose bounds lie wholly outside the
view frustum, and restores its colour afterwards: nothing that is hidden could have put a
pixel in the image, so the image and the depth buffer are those of the full scene
(``tests/sim_backends/test_render_cull.py`` renders episodes both ways and compares them bit for
bit).

A link's bounds are its collision AABB grown by :data:`MARGIN_M`; a link without a
collision shape, or with more than one visual shape (whose colours one call could not
restore), is never hidden. Not for renders with shadows: a hidden object could cast one
into the view.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pybullet as p

MARGIN_M = 0.03  # bounds: the collision AABB grown by this on every side [m]

# the eight corners of a unit box, as selectors of (lo, hi) per axis
_CORNERS = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=bool)


def outside_frustum(lo: np.ndarray, hi: np.ndarray, clip_from_world: np.ndarray) -> bool:
    """True if the box [lo, hi] (world) lies wholly outside one plane of the clip volume.

    ``clip_from_world``: projection @ view (4x4, column vectors, OpenGL clip space).
    """
    pts = np.where(_CORNERS, hi, lo)  # (8, 3)
    c = pts @ clip_from_world[:, :3].T + clip_from_world[:, 3]  # (8, 4) clip coordinates
    w = c[:, 3]
    for k in range(3):
        if np.all(c[:, k] < -w) or np.all(c[:, k] > w):
            return True
    return False


def _candidates(cid: int, uid: int) -> list[tuple[int, tuple[float, ...]]]:
    """(link, rgba) of the links of ``uid`` that may be hidden: one visual shape, opaque or
    translucent but not already invisible, and a collision shape to bound it."""
    shapes: dict[int, list] = {}
    for v in p.getVisualShapeData(uid, physicsClientId=cid):
        shapes.setdefault(v[1], []).append(v)
    out = []
    for link, vs in shapes.items():
        if len(vs) != 1 or vs[0][7][3] <= 0.0:
            continue
        if not p.getCollisionShapeData(uid, link, physicsClientId=cid):
            continue
        out.append((link, tuple(vs[0][7])))
    return out


@contextmanager
def hidden_outside(cid: int, view: np.ndarray, proj: np.ndarray) -> Iterator[int]:
    """Hide, while the block runs, every link that cannot appear through ``proj @ view``;
    yields how many were hidden. Colours are read just before and restored exactly."""
    M = np.asarray(proj, dtype=float) @ np.asarray(view, dtype=float)
    hidden: list[tuple[int, int, tuple[float, ...]]] = []
    try:
        for i in range(p.getNumBodies(physicsClientId=cid)):
            uid = p.getBodyUniqueId(i, physicsClientId=cid)
            for link, rgba in _candidates(cid, uid):
                lo, hi = p.getAABB(uid, link, physicsClientId=cid)
                if outside_frustum(np.asarray(lo) - MARGIN_M, np.asarray(hi) + MARGIN_M, M):
                    p.changeVisualShape(uid, link, rgbaColor=[*rgba[:3], 0.0],
                                        physicsClientId=cid)
                    hidden.append((uid, link, rgba))
        yield len(hidden)
    finally:
        for uid, link, rgba in hidden:
            p.changeVisualShape(uid, link, rgbaColor=list(rgba), physicsClientId=cid)
