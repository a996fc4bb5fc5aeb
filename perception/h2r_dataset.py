"""Labelled renders of the human-to-robot cell (``fsm-handover dataset --kind h2r``).

The receiver's fixed side camera (:data:`~fsm_handover.sim_backends.h2r_cell.CAMERA_NAME`)
sees a simulated person presenting the bottle or the banana as in an episode: the
presentation is drawn as the scenario draws it (:func:`~fsm_handover.scenarios.h2r.
presentation.sample_presentation`, tilt uniform in 0-90°), and the frame is taken at a
random instant of the person's approach and presentation (0 to
``start_delay_s + approach_s + 1`` s, the tremor included), with the UR3 at its start pose
or moved towards the object along a part of the reach (so the arm and the hand sometimes
hide part of it). The boxes come from the renderer's segmentation of the object's visible
pixels, so occlusion by the person's hand or the arm is exact; an object showing fewer than
:data:`MIN_VISIBLE_PX` pixels gets no box.

The standard set keeps the cell's colours and the camera's lighting, with a small pixel
noise. ``randomize`` adds, per image, drawn from the image's own generator:

- **lighting**: :func:`~.domain_randomization.random_lighting_wide` (direction, ambient /
  diffuse / specular, shadows, colour temperature 2700-8000 K);
- **objects**: plausible finishes: the bottle in clear-blue, green, amber, white, red or
  dark plastic; the banana from green-yellow through yellow to ripe brown-yellow;
- **person and background**: the hand's skin tone (light to dark), the floor and the
  pedestal in any colour of moderate saturation;
- **backdrop**: 60 % of the images a wall of any colour behind the scene;
- **distractors**: 0-5 visual-only bodies (boxes, cylinders, spheres) floating in front of
  the background around the presentation, a quarter of them in the objects' own hues;
- **camera**: :func:`~.domain_randomization.camera_effects` (exposure, gamma, white balance,
  blur, shot and read noise, JPEG).

The cells are built once per object in position mode without a reality draw, so each image
costs a :meth:`~fsm_handover.sim_backends.h2r_cell.H2RCell.restart`, not a rebuild.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from fsm_handover.errors import FsmHandoverError

from .detection import H2R_CLASSES, Detection
from .domain_randomization import PARK_Z_M, _hsv

MIN_VISIBLE_PX = 12
"""Fewest visible object pixels that still get a box."""

MAX_DISTRACTORS = 5

BOTTLE_FINISHES = {
    "clear_blue": ((0.50, 0.58), (0.35, 0.8), (0.55, 0.95)),
    "green": ((0.25, 0.40), (0.5, 0.9), (0.25, 0.7)),
    "amber": ((0.05, 0.10), (0.6, 0.95), (0.3, 0.7)),
    "white": ((0.0, 1.0), (0.0, 0.1), (0.8, 0.98)),
    "red": ((0.97, 1.02), (0.6, 0.9), (0.5, 0.9)),
    "dark": ((0.0, 1.0), (0.0, 0.3), (0.08, 0.25)),
}
BANANA_FINISHES = {
    "green_yellow": ((0.17, 0.22), (0.6, 0.9), (0.6, 0.9)),
    "yellow": ((0.12, 0.16), (0.7, 0.95), (0.75, 0.98)),
    "ripe": ((0.09, 0.12), (0.6, 0.9), (0.45, 0.75)),
}
SKIN_HSV = ((0.03, 0.09), (0.25, 0.6), (0.25, 0.95))


@dataclass(frozen=True, eq=False)
class H2RSample:
    """One rendered image: ``rgb`` uint8 (H, W, 3), ``truths`` its boxes (score 1),
    ``truncated`` whether each touches the border, ``meta`` a JSON-friendly description."""

    rgb: np.ndarray
    truths: tuple[Detection, ...]
    truncated: tuple[bool, ...]
    meta: dict[str, Any] = field(default_factory=dict)


class H2RSceneGenerator:
    """Renders :class:`H2RSample` images of the human-to-robot cell (module docstring).

    ``scenario``: a loaded human-to-robot scenario (its camera, spawn region, person and
    start pose; default: ``examples/human_to_robot.yaml``'s defaults); ``objects``: the
    classes drawn, uniformly; ``randomize``: domain randomisation.
    """

    classes = H2R_CLASSES

    def __init__(self, scenario: Any = None, *, objects: tuple[str, ...] = H2R_CLASSES,
                 randomize: bool = False, seed: int = 0) -> None:
        from fsm_handover.scenarios.h2r.schema import HumanToRobotScenario

        self.sc = scenario if scenario is not None else HumanToRobotScenario()
        unknown = [o for o in objects if o not in H2R_CLASSES]
        if unknown or not objects:
            raise FsmHandoverError(f"objects must be among {list(H2R_CLASSES)}, got {objects}")
        self.objects = tuple(objects)
        self.randomize = bool(randomize)
        self._cells: dict[str, Any] = {}
        self._distractors: dict[str, list[tuple[int, str, float]]] = {}
        self._backdrops: dict[str, int] = {}
        self._seed = int(seed)

    # ------------------------------------------------------------------ cells
    def _cell(self, name: str):
        if name in self._cells:
            return self._cells[name]
        from fsm_handover.scenarios.h2r.build import cell_config
        from fsm_handover.scenarios.h2r.presentation import sample_presentation
        from fsm_handover.sim_backends.h2r_cell import H2RCell

        sc = replace(self.sc, object=name, tilt_mode="random")
        pres = sample_presentation(sc, 0)
        cfg = replace(cell_config(sc, pres, 0), arm_mode="position", reality=None)
        cell = H2RCell(cfg)
        self._cells[name] = cell
        self._distractors[name] = self._make_distractors(cell.cid, self._seed)
        self._backdrops[name] = self._make_backdrop(cell.cid)
        cell.save_restart_state()
        return cell

    @staticmethod
    def _make_distractors(cid: int, seed: int) -> list[tuple[int, str, float]]:
        import pybullet as p

        rng = np.random.default_rng([seed, 11])
        out = []
        for shape in ("box", "cylinder", "sphere", "box", "cylinder"):
            if shape == "box":
                half = rng.uniform(0.01, 0.06, 3)
                vs = p.createVisualShape(p.GEOM_BOX, halfExtents=half.tolist(),
                                         physicsClientId=cid)
                size = float(half.max())
            elif shape == "cylinder":
                r, h = rng.uniform(0.01, 0.04), rng.uniform(0.04, 0.22)
                vs = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h,
                                         physicsClientId=cid)
                size = float(h / 2)
            else:
                r = rng.uniform(0.015, 0.045)
                vs = p.createVisualShape(p.GEOM_SPHERE, radius=r, physicsClientId=cid)
                size = float(r)
            uid = p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1,
                                    baseVisualShapeIndex=vs, basePosition=[0, 0, PARK_Z_M],
                                    physicsClientId=cid)
            out.append((int(uid), shape, size))
        return out

    @staticmethod
    def _make_backdrop(cid: int) -> int:
        import pybullet as p

        vs = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.01, 3.0, 3.0], physicsClientId=cid)
        return int(p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=-1,
                                     baseVisualShapeIndex=vs, basePosition=[0, 0, PARK_Z_M],
                                     physicsClientId=cid))

    def close(self) -> None:
        """Disconnect every cell (idempotent)."""
        for cell in self._cells.values():
            cell.close()
        self._cells.clear()

    def __enter__(self) -> H2RSceneGenerator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ samples
    def sample(self, rng: np.random.Generator) -> H2RSample:
        """One image, everything drawn from ``rng``."""
        from fsm_handover.scenarios.h2r.presentation import sample_presentation

        name = self.objects[int(rng.integers(len(self.objects)))]
        cell = self._cell(name)
        seed = int(rng.integers(0, 2**31 - 1))
        pres = sample_presentation(replace(self.sc, object=name, tilt_mode="random"), seed)
        cell.restart(pres.T_base_obj, seed)
        h = self.sc.human
        t_end = h.start_delay_s + h.approach_s + 1.0
        n_steps = int(rng.uniform(0.0, t_end) / cell.dt_s)
        for _ in range(n_steps):
            cell.step()
        q_arm = self._arm_pose(cell, pres.T_base_obj, rng)
        cell.robot("receiver").reset_joints(q_arm)
        meta: dict[str, Any] = {"object": name, "tilt_deg": round(pres.tilt_deg, 2),
                                "t_s": round(n_steps * cell.dt_s, 3), "presentation_seed": seed}
        lighting = None
        if self.randomize:
            lighting, kelvin = self._randomize(cell, name, pres.T_base_obj, rng, meta)
            meta["lighting"] = {**lighting.to_dict(), "kelvin": round(kelvin, 1)}
        rgb, _, seg = cell.camera.render(segmentation=True, lighting=lighting)
        if self.randomize:
            from .domain_randomization import camera_effects

            rgb, cam_meta = camera_effects(rgb, rng)
            meta["camera"] = cam_meta
        else:
            sigma = float(rng.uniform(0.0, 3.0))
            noisy = rgb.astype(np.float32) + rng.normal(0.0, sigma, rgb.shape)
            rgb = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
            meta["pixel_noise"] = round(sigma, 2)
        truths, trunc = self._boxes(seg, cell.object_uid, name)
        proj = cell.truth.object_box_px(cell.camera)  # the whole object's, occlusion ignored
        meta["projected_box"] = None if proj is None else [round(float(v), 2) for v in proj]
        return H2RSample(rgb, truths, trunc, meta)

    def samples(self, n: int, seed: int):
        """``n`` samples from ``seed``."""
        rng = np.random.default_rng(seed)
        for _ in range(int(n)):
            yield self.sample(rng)

    # ------------------------------------------------------------------ parts
    def _arm_pose(self, cell, T_base_obj: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The start pose, or (half the time) a pose part of the way along a reach: the
        joints moved towards an inverse-kinematics solution near the object."""
        q0 = np.asarray(self.sc.robots.receiver.q0_rad, dtype=float)
        if rng.random() < 0.5:
            return q0 + rng.normal(0.0, 0.03, q0.shape)
        import pybullet as p

        robot = cell.robot("receiver")
        link = robot.link_index["palm_link"] if "palm_link" in robot.link_index else -1
        T_world_obj = cell.T_world_base @ T_base_obj
        goal = T_world_obj[:3, 3] + rng.normal(0.0, 0.05, 3) + np.array([0.0, 0.0, 0.05])
        q_all = p.calculateInverseKinematics(cell.robot_uid, link, goal.tolist(),
                                             maxNumIterations=50, physicsClientId=cell.cid)
        q_goal = np.asarray(q_all[:len(q0)], dtype=float)
        return q0 + rng.uniform(0.2, 0.9) * (q_goal - q0)

    def _randomize(self, cell, name: str, T_base_obj: np.ndarray, rng: np.random.Generator,
                   meta: dict) -> tuple[Any, float]:
        import pybullet as p

        from .domain_randomization import random_lighting_wide

        cid = cell.cid
        finishes = BOTTLE_FINISHES if name == "bottle" else BANANA_FINISHES
        finish = list(finishes)[int(rng.integers(len(finishes)))]
        rgb = _hsv(rng, *finishes[finish])
        p.changeVisualShape(cell.object_uid, -1, rgbaColor=[*rgb, 1.0],
                            specularColor=[float(rng.uniform(0.0, 1.0))] * 3,
                            physicsClientId=cid)
        skin = _hsv(rng, *SKIN_HSV)
        p.changeVisualShape(cell.human_uid, -1, rgbaColor=[*skin, 1.0], physicsClientId=cid)
        for uid in (cell.floor_uid, cell.pedestal_uid):
            p.changeVisualShape(uid, -1, rgbaColor=[*_hsv(rng, (0.0, 1.0), (0.0, 0.6),
                                                          (0.1, 0.95)), 1.0],
                                physicsClientId=cid)
        meta["finish"] = finish
        meta["skin"] = [round(v, 3) for v in skin]
        # distractors around the presentation, not on the object
        T_world_obj = cell.T_world_base @ T_base_obj
        centre = T_world_obj[:3, 3]
        ds = self._distractors[name]
        n = int(rng.integers(0, MAX_DISTRACTORS + 1))
        chosen = set(rng.choice(len(ds), size=n, replace=False).tolist())
        placed = []
        for k, (uid, shape, size) in enumerate(ds):
            if k not in chosen:
                p.resetBasePositionAndOrientation(uid, [0, 0, PARK_Z_M], [0, 0, 0, 1],
                                                  physicsClientId=cid)
                continue
            while True:
                off = rng.uniform(-0.45, 0.45, 3) * np.array([1.0, 1.0, 0.6])
                if np.linalg.norm(off[:2]) > 0.12 + size:
                    break
            q = p.getQuaternionFromEuler(rng.uniform(0, 2 * math.pi, 3).tolist())
            p.resetBasePositionAndOrientation(uid, (centre + off).tolist(), q,
                                              physicsClientId=cid)
            hues = BOTTLE_FINISHES["clear_blue"] if rng.random() < 0.5 else \
                BANANA_FINISHES["yellow"]
            col = (_hsv(rng, *hues) if rng.random() < 0.25
                   else _hsv(rng, (0.0, 1.0), (0.0, 1.0), (0.1, 0.95)))
            p.changeVisualShape(uid, -1, rgbaColor=[*col, 1.0], physicsClientId=cid)
            placed.append(shape)
        meta["distractors"] = placed
        # a wall of any colour behind the scene (else the renderer's pale background)
        wall = self._backdrops[name]
        if rng.random() < 0.6:
            T_world_cam = cell.camera.T_world_cam()
            axis = T_world_cam[:3, 2]
            pos = T_world_cam[:3, 3] + rng.uniform(1.3, 2.2) * axis
            yaw = math.atan2(axis[1], axis[0])
            q = p.getQuaternionFromEuler([0.0, 0.0, yaw + rng.uniform(-0.4, 0.4)])
            p.resetBasePositionAndOrientation(wall, pos.tolist(), q, physicsClientId=cid)
            wall_rgb = _hsv(rng, (0.0, 1.0), (0.0, 0.7), (0.1, 0.95))
            p.changeVisualShape(wall, -1, rgbaColor=[*wall_rgb, 1.0], physicsClientId=cid)
            meta["backdrop"] = [round(v, 3) for v in wall_rgb]
        else:
            p.resetBasePositionAndOrientation(wall, [0, 0, PARK_Z_M], [0, 0, 0, 1],
                                              physicsClientId=cid)
        return random_lighting_wide(rng)

    @staticmethod
    def _boxes(seg: np.ndarray, object_uid: int, name: str
               ) -> tuple[tuple[Detection, ...], tuple[bool, ...]]:
        from fsm_handover.sim_backends.pybullet_truth import mask_box

        body = np.where(seg >= 0, seg & ((1 << 24) - 1), -1)
        mask = body == object_uid
        if int(mask.sum()) < MIN_VISIBLE_PX:
            return (), ()
        box, trunc = mask_box(mask)  # as the robot-to-robot labels
        return (Detection(name, box.astype(float)),), (trunc,)
