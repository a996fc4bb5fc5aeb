"""Frustum culling leaves every image as it was: each frame of whole episodes of every kind
rendered with and without it, compared bit for bit (RGB, depth buffer and segmentation); and
it does hide what is out of view (the counts say what was hidden)."""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from fsm_handover import load_scenario, run_episode
from fsm_handover.sim_backends import render_cull
from fsm_handover.sim_backends.cell_config import CellConfig
from fsm_handover.sim_backends.pybullet_backend import PybulletBackend
from fsm_handover.sim_backends.pybullet_camera import PybulletCamera

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture
def both_ways(monkeypatch):
    """Every render done twice, culled and not; the pairs and the hidden counts kept."""
    seen = {"frames": 0, "hidden": [], "diff": []}
    orig = PybulletCamera.render
    orig_hide = render_cull.hidden_outside

    @contextmanager
    def counting(cid, view, proj):
        with orig_hide(cid, view, proj) as n:
            seen["hidden"].append(n)
            yield n

    monkeypatch.setattr("fsm_handover.sim_backends.pybullet_camera.hidden_outside", counting)

    def render(self, **kw):
        self.cull = True
        a = orig(self, **{**kw, "segmentation": True})
        self.cull = False
        b = orig(self, **{**kw, "segmentation": True})
        self.cull = True
        seen["frames"] += 1
        for x, y in zip(a, b, strict=True):
            if not np.array_equal(x, y):
                seen["diff"].append((seen["frames"], int(np.sum(x != y))))
        rgb, zbuf, seg = a
        return rgb, zbuf, (seg if kw.get("segmentation") else None)

    monkeypatch.setattr(PybulletCamera, "render", render)
    return seen


def test_robot_to_robot_episode_same_images(both_ways):
    """The main job's every frame (the giver's detection, the receiver's marker search and
    its full frames, at the exchange with the giver's arm in view) is the unculled image."""
    run_episode(load_scenario(EXAMPLES / "shaft_handover_csi.yaml"))
    assert both_ways["frames"] >= 20
    assert both_ways["diff"] == []
    assert max(both_ways["hidden"]) >= 10  # most of the two arms, in most frames
    assert min(both_ways["hidden"]) >= 1


@pytest.mark.parametrize("overrides", [["tilt_deg=60"], ["object=banana", "tilt_deg=90"]])
def test_human_to_robot_episode_same_images(both_ways, overrides):
    """The human-to-robot side camera (the arm, the hand and the person in view)."""
    run_episode(load_scenario(EXAMPLES / "human_to_robot.yaml", overrides))
    assert both_ways["frames"] >= 10
    assert both_ways["diff"] == []


def test_robot_to_human_episode_same_images(both_ways):
    """The robot-to-human giver's wrist camera: the shaft in the box, then the person's hand."""
    run_episode(load_scenario(EXAMPLES / "robot_to_human.yaml"))
    assert both_ways["frames"] >= 3  # the shaft's detection and the hand's
    assert both_ways["diff"] == []


def test_hidden_links_come_back_with_their_colours():
    """After a culled render every visual shape has its colour of before (a recoloured one
    too), and the links out of its view were invisible during it."""
    b = PybulletBackend(CellConfig())
    try:
        cid = b.client_id
        shaft = b.body("shaft")
        p.changeVisualShape(shaft.uid, -1, rgbaColor=[0.2, 0.7, 0.3, 1.0], physicsClientId=cid)
        before = [p.getVisualShapeData(p.getBodyUniqueId(i, physicsClientId=cid),
                                       physicsClientId=cid)
                  for i in range(p.getNumBodies(physicsClientId=cid))]
        cam = b.robot("giver").cameras["wrist"]
        V = np.linalg.inv(cam.T_world_cam() @ np.diag([1.0, -1.0, -1.0, 1.0]))
        P = np.reshape(cam._view(1)[2], (4, 4)).T
        with render_cull.hidden_outside(cid, V, P) as n:
            assert n >= 5
            during = [v[7][3] for i in range(p.getNumBodies(physicsClientId=cid))
                      for v in p.getVisualShapeData(p.getBodyUniqueId(i, physicsClientId=cid),
                                                    physicsClientId=cid)]
            assert during.count(0.0) == n  # hidden: alpha 0, as many as it says
        after = [p.getVisualShapeData(p.getBodyUniqueId(i, physicsClientId=cid),
                                      physicsClientId=cid)
                 for i in range(p.getNumBodies(physicsClientId=cid))]
        assert after == before
    finally:
        b.close()


def test_outside_frustum_planes():
    """The clip-space test against a closed-form frustum: 90° FOV, near 0.1, far 10."""
    n, f = 0.1, 10.0
    P = np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0], [0, 0, -(f + n) / (f - n), -2 * f * n / (f - n)],
                  [0, 0, -1.0, 0]])
    box = np.array([0.1, 0.1, 0.1])

    def out(c):
        c = np.asarray(c, dtype=float)
        return render_cull.outside_frustum(c - box, c + box, P)

    assert not out([0, 0, -1])            # in front of the camera (it looks along -z)
    assert out([0, 0, 1])                 # behind it
    assert out([3, 0, -1])
    assert out([0, -3, -1])
    assert not out([1.05, 0, -1])         # straddles the 45° edge
    assert out([0, 0, -20])               # beyond the far plane
    assert not out([0, 0, -0.05])         # straddles the near plane
