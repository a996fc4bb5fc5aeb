"""The two agents of a shaft handover, each from its own robot interface and prior knowledge.

No agent holds a reference to another agent, to the backend or to the simulator's truth;
the ``oracle`` detector is the one plugin that is handed a projection of the truth.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from fsm_handover import plugins
from fsm_handover.agent import Agent, AgentContext, Knowledge, Perception
from fsm_handover.errors import ConfigError
from fsm_handover.frames import inv_T, make_T, pose_from_xyz_rpy
from fsm_handover.reality import agent_view
from fsm_handover.scenarios.shaft_r2r.cell import (
    MARKER_RPY_IN_HAND_RAD,
    MARKER_XYZ_IN_HAND_M,
    TCP_IN_HAND_M,
    T_world_base,
)
from fsm_handover.scenarios.shaft_r2r.schema import ShaftScenario


def make_plugin(kind: str, name: str, key: str, *args: Any, **kw: Any) -> Any:
    """Build plugin ``name`` of ``kind`` with the built-in's arguments; a plugin that does not
    take them is a :class:`ConfigError` naming the key."""
    cls = plugins.get(kind, name, key=key)
    try:
        return cls(*args, **kw)
    except TypeError as exc:
        raise ConfigError(f"{kind} plugin '{name}' does not take the arguments of this slot: "
                          f"{exc}", key=key) from None


def build_controller(sc: ShaftScenario) -> Any:
    """One arm's control stack from the scenario's ``controllers`` section.

    Each part is the plugin named in the scenario (built-ins: observer ``momentum``, ik
    ``clik_qp``, admittance ``qp``, controller ``joint_impedance``), constructed with the
    built-in's arguments, so a plugin that takes the same arguments can replace it.
    """
    from fsm_handover.controllers import Admittance, AdmittanceQP, AgentController, RobotModel
    from fsm_handover.controllers.assets_path import panda_urdf_path

    c, dt = sc.controllers, sc.backend.dt_s
    model = RobotModel(panda_urdf_path())
    obs = make_plugin(
        "observer", c.observer.name, "controllers.observer.name",
        K_o=c.observer.K_o_per_s, dt_s=dt, deadzone_N=c.observer.deadzone_N,
        deadzone_Nm=c.observer.deadzone_Nm, bias_ticks=int(round(c.observer.bias_s / dt)),
    )
    ik = make_plugin(
        "ik", c.ik.name, "controllers.ik.name",
        model, dt_s=dt, gain=c.ik.gain_per_s, solver=c.ik.solver, damping=c.ik.damping,
        posture_weight=c.ik.posture_weight,
    )
    imp = make_plugin(
        "controller", c.impedance.name, "controllers.impedance.name",
        K_p=c.impedance.kp, K_d=c.impedance.kd, tau_max=model.tau_max_Nm, dt_s=dt,
    )
    adm_cls = plugins.get("admittance", c.admittance.name, key="controllers.admittance.name")
    if not (isinstance(adm_cls, type) and issubclass(adm_cls, AdmittanceQP)):
        raise ConfigError(
            f"admittance plugin '{c.admittance.name}' is not a QP admittance (the controller "
            "needs one QP per tick); use 'qp'", key="controllers.admittance.name",
        )
    adm = Admittance(np.diag(c.admittance.M_a), np.diag(c.admittance.D_a),
                     np.diag(c.admittance.K_a), dt_s=dt)
    return AgentController(model, obs, ik, imp, adm_cls(ik, adm))


def build_detector(sc: ShaftScenario, truth: Any) -> Any:
    """The giver's detector plugin; ``truth`` only for the ``oracle``, else None."""
    d = sc.perception.detector
    cls = plugins.get("detector", d.name, key="perception.detector.name")
    if d.name == "oracle":
        from fsm_handover.perception import Detection

        def project() -> list:
            return [Detection(b.class_name, b.box_xyxy_px, 1.0)
                    for b in truth.gt_boxes("giver")]

        det = cls(project, miss_rate=0.0, jitter_px=0.0, false_positive_rate=0.0, seed=sc.seed)
    elif d.name == "dnn" and not d.config_path:
        # ONNX: the given file or the kind's shipped model, sized by its model card
        from fsm_handover.perception.dnn_detector import learned_detector

        return learned_detector(d.model_path or None, "shaft_r2r",
                                conf_threshold=d.score_threshold)
    elif d.name == "dnn":
        from fsm_handover.perception.dnn_detector import DEFAULT_SCORE

        det = cls(d.model_path, d.config_path or None,
                  conf_threshold=DEFAULT_SCORE if d.score_threshold is None else d.score_threshold)
    else:
        det = cls()
    if hasattr(det, "setup"):
        det.setup()
    return det


def build_agents(sc: ShaftScenario, backend: Any) -> tuple[Agent, Agent]:
    """The giver and the receiver, each from its own robot interface and prior knowledge."""
    from fsm_handover.perception import GraspEstimator, MarkerTracker, StabilityMonitor
    from fsm_handover.perception.calibration_scene import camera_models
    from fsm_handover.sim_backends.assets import SHAFT_SPECS, marker_spec
    from fsm_handover.states.machines import giver_machine, receiver_machine

    T_wb_g = T_world_base(sc.robots.giver)
    T_world_box = pose_from_xyz_rpy(sc.scene.box.xyz_m, np.radians(sc.scene.box.rpy_deg))
    T_ex = pose_from_xyz_rpy(sc.scene.exchange.xyz_m, np.radians(sc.scene.exchange.rpy_deg))
    T_hand_tcp = make_T(np.eye(3), [0.0, 0.0, TCP_IN_HAND_M])
    models, notes = camera_models(backend, ("giver", "receiver"),
                                  sc.perception.camera_calibration, T_hand_tcp)
    K_cam, T_tcp_cam = models["giver"]
    giver_kn = Knowledge(
        T_base_box_nominal=inv_T(T_wb_g) @ T_world_box,
        T_base_exchange=T_ex,
        shaft_specs=dict(SHAFT_SPECS),
        T_tcp_cam=T_tcp_cam,
        K_cam=K_cam,
    )
    ms = marker_spec(sc.perception.marker.id, sc.perception.marker.length_m, 0.0,
                     MARKER_XYZ_IN_HAND_M, MARKER_RPY_IN_HAND_RAD)
    receiver_kn = Knowledge(T_marker_tcp=inv_T(ms.T_hand_marker) @ T_hand_tcp,
                            shaft_specs=dict(SHAFT_SPECS), K_cam=models["receiver"][0],
                            T_tcp_cam=models["receiver"][1])
    truth = backend.truth if sc.perception.detector.name == "oracle" else None
    giver_p = Perception(
        detector=build_detector(sc, truth),
        grasp_estimator=GraspEstimator(grasp_ratio={"CSE": 0.5, "CSI": 0.7},
                                       shaft_radius_m=0.0125),
    )
    mk = sc.perception.marker
    tracker = MarkerTracker(marker_length_m=mk.length_m, dictionary=mk.dictionary,
                            marker_ids=[mk.id])
    tracker.setup()
    receiver_p = Perception(marker_tracker=tracker,
                            stability=StabilityMonitor(mk.stable_threshold_m, hold_s=mk.hold_s))
    agents = []
    view = agent_view(sc)
    for name, perception, kn, machine in (
        ("giver", giver_p, giver_kn, giver_machine(view)),
        ("receiver", receiver_p, receiver_kn, receiver_machine(view)),
    ):
        robot = backend.robot(name)
        ctx = AgentContext(t_s=backend.t_s, agent=name, cfg=view, robot=robot,
                           control=build_controller(sc), camera=robot.cameras["wrist"],
                           perception=perception, knowledge=kn)
        agents.append(Agent(name, ctx, machine))
    for agent in agents:
        if agent.name in notes:
            agent.ctx.note(*notes[agent.name])
    return agents[0], agents[1]
