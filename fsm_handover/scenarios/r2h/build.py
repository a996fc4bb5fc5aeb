"""The giver of a robot-to-human handover, from its own robot interface and prior knowledge.

It is the robot-to-robot giver (same control stack, same shaft detector and grasp
estimator, same machine table from :func:`~fsm_handover.states.machines.giver_machine`)
with one more perception plugin, the hand detector, and one more state, ``plan_exchange``,
through the table's hook. It holds no reference to the cell, the person or the truth.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from fsm_handover.agent import Agent, AgentContext, Knowledge, Perception
from fsm_handover.frames import inv_T, make_T, pose_from_xyz_rpy
from fsm_handover.reality import agent_view
from fsm_handover.scenarios.r2h.cell import region_centre_base_m
from fsm_handover.scenarios.r2h.schema import RobotToHumanScenario
from fsm_handover.scenarios.shaft_r2r.build import build_controller, build_detector, make_plugin
from fsm_handover.scenarios.shaft_r2r.cell import TCP_IN_HAND_M, T_world_base


@dataclass
class R2HPerception(Perception):
    """The giver's perception plugins plus its ``hand_detector``."""

    hand_detector: Any = None


@dataclass(frozen=True)
class R2HKnowledge(Knowledge):
    """The giver's prior knowledge plus where people come to the cell and the exchange
    planning's parameters (no exchange pose: it is planned from what the camera sees).

    ``p_base_look_m``: the middle of the place people come to (base frame) [m];
    ``p_base_camera_look_m``: where the camera looks from [m]; ``reach_gap_m``,
    ``height_above_hand_m``, ``workspace_min_m`` / ``workspace_max_m``: see
    :func:`~fsm_handover.states.r2h.plan_exchange.exchange_pose`.
    """

    p_base_look_m: tuple[float, float, float] = (0.85, 0.0, 0.33)
    p_base_camera_look_m: tuple[float, float, float] = (0.45, 0.0, 0.65)
    reach_gap_m: float = 0.08
    height_above_hand_m: float = 0.0
    workspace_min_m: tuple[float, float, float] = (0.38, -0.30, 0.20)
    workspace_max_m: tuple[float, float, float] = (0.62, 0.30, 0.42)


def giver_machine_for(sc: RobotToHumanScenario) -> Any:
    """The giver's machine: the robot-to-robot table with the ``plan_exchange`` hook."""
    from fsm_handover.states.machines import giver_machine
    from fsm_handover.states.r2h.plan_exchange import PlanExchange

    return giver_machine(sc, plan_exchange=PlanExchange(
        "plan_exchange", timeout_s=sc.handover.look_timeout_s))


def build_hand_detector(sc: RobotToHumanScenario) -> Any:
    """The hand detector plugin named in ``perception.hand``."""
    h = sc.perception.hand
    det = make_plugin("detector", h.name, "perception.hand.name", min_pixels=h.min_pixels,
                      min_height_m=h.min_height_m)
    if not hasattr(det, "locate"):
        from fsm_handover.errors import ConfigError

        raise ConfigError(f"detector plugin '{h.name}' has no locate(frame) (a hand detector "
                          "returns a 3D point); use 'hand_color'", key="perception.hand.name")
    det.setup()
    return det


def build_giver(sc: RobotToHumanScenario, backend: Any) -> Agent:
    """The giver agent from its robot interface and prior knowledge."""
    from fsm_handover.perception import GraspEstimator
    from fsm_handover.sim_backends.assets import SHAFT_SPECS

    T_wb = T_world_base(sc.robots.giver)
    T_world_box = pose_from_xyz_rpy(sc.scene.box.xyz_m, np.radians(sc.scene.box.rpy_deg))
    from fsm_handover.perception.calibration_scene import camera_models

    models, notes = camera_models(backend, ("giver",), sc.perception.camera_calibration,
                                  make_T(np.eye(3), [0.0, 0.0, TCP_IN_HAND_M]))
    K_cam, T_tcp_cam = models["giver"]
    h = sc.handover
    kn = R2HKnowledge(
        T_base_box_nominal=inv_T(T_wb) @ T_world_box,
        shaft_specs=dict(SHAFT_SPECS),
        T_tcp_cam=T_tcp_cam,
        K_cam=K_cam,
        p_base_look_m=tuple(float(v) for v in region_centre_base_m(sc)),
        p_base_camera_look_m=h.camera_look_xyz_m,
        reach_gap_m=h.reach_gap_m,
        height_above_hand_m=h.height_above_hand_m,
        workspace_min_m=h.workspace_min_m,
        workspace_max_m=h.workspace_max_m,
    )
    truth = backend.truth if sc.perception.detector.name == "oracle" else None
    perception = R2HPerception(
        detector=build_detector(sc, truth),
        grasp_estimator=GraspEstimator(grasp_ratio={"CSE": 0.5, "CSI": 0.7},
                                       shaft_radius_m=0.0125),
        hand_detector=build_hand_detector(sc),
    )
    robot = backend.robot("giver")
    view = agent_view(sc)
    ctx = AgentContext(t_s=backend.t_s, agent="giver", cfg=view, robot=robot,
                       control=build_controller(sc), camera=robot.cameras["wrist"],
                       perception=perception, knowledge=kn)
    for event in notes.values():
        ctx.note(*event)
    return Agent("giver", ctx, giver_machine_for(view))


__all__ = ["R2HKnowledge", "R2HPerception", "build_giver", "giver_machine_for"]
