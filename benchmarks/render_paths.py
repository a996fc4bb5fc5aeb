"""Rendering paths of the receiver's wrist camera side by side: cost and marker accuracy.

Usage::

    python benchmarks/render_paths.py            # 40 views per path
    python benchmarks/render_paths.py --quick    # 4 views (a smoke test)
    python benchmarks/render_paths.py --egl      # the same with pybullet's EGL plugin loaded

The cell is the README's main job (CSI example, seed 1). The giver's hand is put at the
exchange pose and at ``--views`` seeded perturbations of it (±3 cm, ±8°, through the arm's
own inverse kinematics, nothing steps); for each view every path renders the receiver's
camera, the receiver's marker tracker estimates the marker pose, and the estimate is
compared with the simulator's marker pose. Paths: TinyRenderer (pybullet's CPU renderer, the
default) with and without the segmentation mask, with and without shadows, at 640x480,
480x360, 320x240, each of 640x480 and 320x240 also with the frustum culling the cameras use
(``_culled``: the links that cannot appear in the view are not drawn,
``sim_backends/render_cull.py``); with ``--egl`` the hardware-OpenGL path of the EGL plugin
(Mesa here). The other paths draw every link, as the cameras did before the culling.

Per path: ``render_ms`` (median and best over the views), the marker's ``pos_err_mm`` and
``normal_err_deg`` (median, p95, max over the views where it was found), ``found`` (views
with the marker found), and ``pixels_differ`` (fraction of RGB pixels that differ from
the 640x480 default path in the same view; 0 = the same image). The last line printed is
one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time

import numpy as np
import pybullet as p

from fsm_handover.frames import inv_T, make_T


def _patch_egl() -> None:
    """Make every pybullet client of this process load the EGL plugin on connect."""
    import pkgutil

    connect = p.connect
    egl = pkgutil.get_loader("eglRenderer")
    if egl is None:
        raise SystemExit("pybullet's eglRenderer plugin is not installed")

    def connect_egl(*args, **kw):
        cid = connect(*args, **kw)
        if p.loadPlugin(egl.get_filename(), "_eglRendererPlugin", physicsClientId=cid) < 0:
            raise SystemExit("the EGL plugin did not load")
        return cid

    p.connect = connect_egl


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(axis * angle).as_matrix()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--egl", action="store_true", help="load the EGL plugin (hardware path)")
    ap.add_argument("--views", type=int, default=None)
    args = ap.parse_args()
    n_views = args.views or (4 if args.quick or os.environ.get("RENDER_PATHS_QUICK") else 40)
    if args.egl:
        _patch_egl()

    from pathlib import Path

    from fsm_handover import load_scenario
    from fsm_handover.scenarios import kind_of

    root = Path(__file__).resolve().parents[1]
    sc = load_scenario(root / "examples" / "shaft_handover_csi.yaml")
    ep = kind_of(sc).build(sc, sc.seed)
    backend = ep.backend
    giver, receiver = ep.agents
    cid = backend.client_id
    truth = backend.truth
    cam = receiver.ctx.camera
    tracker = receiver.ctx.perception.marker_tracker
    marker_id = sc.perception.marker.id
    g_robot = backend.robot("giver")
    T_wb_g = truth.base_pose("giver")
    T_wb_r = truth.base_pose("receiver")
    T_ex = giver.ctx.knowledge.T_base_exchange
    body = backend.body("giver")
    tcp_link = body.links["panda_hand_tcp"]
    arm = list(g_robot._arm)
    rng = np.random.default_rng(0)

    def place(T_base_tcp: np.ndarray) -> None:
        from scipy.spatial.transform import Rotation

        T_w = T_wb_g @ T_base_tcp
        q = p.calculateInverseKinematics(
            body.uid, tcp_link, T_w[:3, 3], Rotation.from_matrix(T_w[:3, :3]).as_quat(),
            maxNumIterations=200, residualThreshold=1e-6, physicsClientId=cid)
        for j, qj in zip(arm, q[:7], strict=True):  # the arm joints come first in q
            p.resetJointState(body.uid, j, qj, physicsClientId=cid)

    views = [T_ex]
    for _ in range(n_views - 1):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        R = _rot(ax, np.radians(rng.uniform(-8, 8))) @ T_ex[:3, :3]
        views.append(make_T(R, T_ex[:3, 3] + rng.uniform(-0.03, 0.03, 3)))

    tiny, no_seg = p.ER_TINY_RENDERER, p.ER_NO_SEGMENTATION_MASK
    paths = {"tiny_640x480": (640, 480, tiny, no_seg, 0, False),
             "tiny_640x480_seg": (640, 480, tiny, 0, 0, False),
             "tiny_640x480_shadow": (640, 480, tiny, no_seg, 1, False),
             "tiny_640x480_culled": (640, 480, tiny, no_seg, 0, True),
             "tiny_480x360": (480, 360, tiny, no_seg, 0, False),
             "tiny_320x240": (320, 240, tiny, no_seg, 0, False),
             "tiny_320x240_culled": (320, 240, tiny, no_seg, 0, True)}
    if args.egl:
        paths.update({
            "egl_640x480": (640, 480, p.ER_BULLET_HARDWARE_OPENGL, no_seg, 0, False),
            "egl_320x240": (320, 240, p.ER_BULLET_HARDWARE_OPENGL, no_seg, 0, False),
        })
    from contextlib import nullcontext
    from dataclasses import replace

    from fsm_handover.sim_backends.base import RGBDFrame
    from fsm_handover.sim_backends.pybullet_camera import (
        _GL_FROM_OPT,
        TINY_RENDERER_SHIFT_PX,
        intrinsics,
        projection_matrix,
    )
    from fsm_handover.sim_backends.render_cull import hidden_outside

    stats: dict[str, dict[str, list]] = {k: {"ms": [], "pos": [], "nrm": [], "diff": []}
                                         for k in paths}
    for T in views:
        place(T)
        T_world_cam = cam.T_world_cam()
        V = inv_T(T_world_cam @ _GL_FROM_OPT)
        view = V.T.flatten().tolist()
        T_base_marker_true = inv_T(T_wb_r) @ truth.marker_pose()
        ref = None
        for name, (w, h, renderer, flags, shadow, cull) in paths.items():
            cfg = replace(cam.config, width_px=w, height_px=h)
            K = intrinsics(cfg)
            shift = TINY_RENDERER_SHIFT_PX if renderer == p.ER_TINY_RENDERER else (0.0, 0.0)
            P = projection_matrix(K, w, h, cfg.near_m, cfg.far_m, shift)
            proj = P.T.flatten().tolist()
            t0 = time.perf_counter()
            with hidden_outside(cid, V, P) if cull else nullcontext():
                _, _, rgba, _, _ = p.getCameraImage(
                    w, h, viewMatrix=view, projectionMatrix=proj, renderer=renderer,
                    flags=flags, shadow=shadow, lightDirection=[0.3, 0.2, 1.0],
                    physicsClientId=cid)
            stats[name]["ms"].append(1e3 * (time.perf_counter() - t0))
            rgb = np.ascontiguousarray(np.asarray(rgba, np.uint8).reshape(h, w, 4)[:, :, :3])
            if name == "tiny_640x480":
                ref = rgb
            if rgb.shape == ref.shape:
                stats[name]["diff"].append(float(np.any(rgb != ref, axis=2).mean()))
            frame = RGBDFrame(rgb=rgb, depth_m=np.zeros((h, w), np.float32), K=K,
                              T_base_cam=inv_T(T_wb_r) @ T_world_cam, t_s=0.0)
            est = tracker.track(frame, marker_id)
            if est is None:
                continue
            T_bm = frame.T_base_cam @ est.T_cam_marker
            stats[name]["pos"].append(1e3 * float(np.linalg.norm(
                T_bm[:3, 3] - T_base_marker_true[:3, 3])))
            c = float(np.clip(T_bm[:3, 2] @ T_base_marker_true[:3, 2], -1, 1))
            stats[name]["nrm"].append(float(np.degrees(np.arccos(c))))
    backend.close()

    def summ(v: list) -> dict:
        if not v:
            return {}
        a = np.asarray(v)
        return {"median": round(float(np.median(a)), 3),
                "p95": round(float(np.percentile(a, 95)), 3), "max": round(float(a.max()), 3)}

    out = {"views": len(views), "egl": args.egl, "paths": {}}
    for name, s in stats.items():
        out["paths"][name] = {
            "render_ms": {"median": round(statistics.median(s["ms"]), 1),
                          "best": round(min(s["ms"]), 1)},
            "found": len(s["pos"]),
            "pos_err_mm": summ(s["pos"]),
            "normal_err_deg": summ(s["nrm"]),
            "pixels_differ": summ(s["diff"]),
        }
        print(f"{name:22s} render {out['paths'][name]['render_ms']} found {len(s['pos'])}/"
              f"{len(views)} pos_err_mm {summ(s['pos'])} normal_err_deg {summ(s['nrm'])} "
              f"pixels_differ {summ(s['diff'])}", file=sys.stderr)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
