"""The human-to-robot cell and the receiver agent of one episode.

The receiver is built from its robot interface alone (its joints, its hand, its camera, its
clock); the ``oracle`` detector is the one plugin handed a projection of the truth.
"""

from __future__ import annotations

from typing import Any

from fsm_handover import plugins
from fsm_handover.agent import Agent, AgentContext
from fsm_handover.errors import RobotReflex
from fsm_handover.reality import agent_view, nominal_friction
from fsm_handover.scenarios.h2r.presentation import Presentation
from fsm_handover.scenarios.h2r.schema import HumanToRobotScenario

# the reach QP's joint window (lo, hi) [rad] (None: the URDF limit): shoulder pan towards the
# presentation side, upper arm above the horizontal and elbow up, so the arm stays in one
# posture family and never swings its upper arm down past the object; wrist 2 stays clear of
# its singularity at 0 (wrist 1 and wrist 3 axes aligned), through which the hand would flip
REACH_Q_WINDOW_RAD = ((-2.9, -0.2), (-3.0, 0.0), (0.2, 2.9), (None, None), (None, -0.3),
                      (None, None))


def mount_capsule(height_m: float) -> tuple[tuple[tuple[float, ...], ...], float]:
    """The robot's own mount in its base frame: the pedestal from the floor up to the base,
    as ``((p0, p1), radius)`` [m] (what the robot knows of where it stands)."""
    from fsm_handover.sim_backends.h2r_assets import PEDESTAL_RADIUS_M

    return ((0.0, 0.0, -float(height_m)), (0.0, 0.0, 0.0)), PEDESTAL_RADIUS_M


def cell_config(sc: HumanToRobotScenario, pres: Presentation, seed: int) -> Any:
    """The cell's configuration for one presentation."""
    from fsm_handover.reality import world_draw
    from fsm_handover.sim_backends.allegro_hand import HandConfig
    from fsm_handover.sim_backends.h2r_cell import H2RCellConfig
    from fsm_handover.sim_backends.human import HumanConfig
    from fsm_handover.sim_backends.pybullet_camera import FixedCameraConfig

    h, c = sc.human, sc.robots.receiver.camera
    return H2RCellConfig(
        object_name=pres.object_name,
        T_base_obj_present=tuple(map(tuple, pres.T_base_obj)),
        q0_rad=sc.robots.receiver.q0_rad,
        dt_s=sc.backend.dt_s,
        num_solver_iterations=sc.backend.num_solver_iterations,
        camera=FixedCameraConfig(
            xyz_base_m=c.xyz_base_m, target_base_m=c.target_base_m, width_px=c.width_px,
            height_px=c.height_px, hfov_deg=c.hfov_deg, rate_hz=c.rate_hz,
            depth_noise_std_m=c.depth_noise_std_m, pixel_noise_std=c.pixel_noise_std,
        ),
        human=HumanConfig(
            start_delay_s=h.start_delay_s, approach_s=h.approach_s,
            tremor_amplitude_m=h.tremor_amplitude_m, tremor_freq_hz=h.tremor_freq_hz,
            release_fraction=h.release_fraction, release_hold_s=h.release_hold_s,
            release_pull_N=h.release_pull_N, grip_force_N=h.grip_force_N,
            behaviour=h.behaviour, drift_speed_mps=h.drift_speed_mps, drift_max_m=h.drift_max_m,
            late_release_s=h.late_release_s, touch_N=h.touch_N,
            withdraw_after_s=h.withdraw_after_s, pull_back_m=h.pull_back_m,
            represent_pause_s=h.represent_pause_s, represent_shift_m=h.represent_shift_m,
        ),
        hand=HandConfig(force_limit_Nm=sc.controllers.hand_force_limit_Nm,
                        max_velocity_radps=sc.controllers.hand_speed_radps),
        seed=int(seed),
        reality=world_draw(sc.reality, seed),
    )


def build_detector(sc: HumanToRobotScenario, cell: Any, seed: int) -> Any:
    """The receiver's detector plugin (the ``oracle`` projects the truth's object box)."""
    from fsm_handover.perception import Detection

    d = sc.perception.detector
    cls = plugins.get("detector", d.name, key="perception.detector.name")
    if d.name == "oracle":
        name, camera, truth = cell.spec.name, cell.robot("receiver").cameras["side"], cell.truth

        def project() -> list:
            box = truth.object_box_px(camera)
            return [] if box is None else [Detection(name, box)]

        return cls(project, miss_rate=d.miss_rate, jitter_px=d.jitter_px, seed=int(seed) + 2)
    if d.name == "dnn":  # the given ONNX file or the shipped model, sized by its card
        from fsm_handover.perception.detection import H2R_CLASSES
        from fsm_handover.perception.dnn_detector import learned_detector

        return learned_detector(d.model_path or None, "h2r", H2R_CLASSES,
                                conf_threshold=d.score_threshold)
    return cls()


def build_receiver_machine_for(sc: HumanToRobotScenario) -> Any:
    """The receiver's machine with the scenario's state parameters and reach."""
    from fsm_handover.states.h2r.machine import build_receiver_machine

    st = sc.states
    params = {
        "detect": {"timeout_s": st.detect_timeout_s},
        "track": {"speed_mps": st.still_speed_mps, "hold_s": st.still_hold_s,
                  "lost_after_s": st.lost_after_s},
        "reach": {"pre_m": st.pre_grasp_m, "approach_speed_mps": st.approach_speed_mps,
                  "timeout_s": st.reach_timeout_s, "moved_m": st.reach_watch_moved_m,
                  "seek_m": st.reach_seek_m, "shift_m": st.reach_shift_m},
        "grasp": {"yield_s": st.grasp_yield_s or None},
        "take_load": {"lift_m": st.lift_m, "load_fraction": st.load_fraction,
                      "timeout_s": st.take_load_timeout_s},
    }
    reach_state = None
    if sc.controllers.reach == "policy":
        from fsm_handover.states.h2r.policy_reach import PolicyReach, load_policy

        reach_state = PolicyReach(load_policy(sc.controllers.policy_path),
                                  timeout_s=st.reach_timeout_s)
    return build_receiver_machine(params, reach_state, max_chain=sc.fsm.max_chain)


class H2RAgent(Agent):
    """The receiver: its :class:`~fsm_handover.states.h2r.agent.ReceiverAgent` (``ctx.robot``)
    perceives before each machine tick and runs its own 1 kHz control tick."""

    def fsm_tick(self, t_s: float) -> str | None:
        self.ctx.t_s = t_s
        self.ctx.robot.perceive()
        return self.machine.tick(self.ctx)

    def control_tick(self) -> None:
        if self.fault is not None and self.fault.startswith("reflex"):
            return
        try:
            self.ctx.robot.control_tick()
        except RobotReflex as exc:
            self.reflex(exc)


LEARNED_BOX_MARGIN_PX = 8
COLOUR_BOX_MARGIN_PX = 3


def tracker_box_margin_px(d: Any) -> int:
    """The tracker's box margin [px] for detector config ``d`` (its ``box_margin_px``, or
    by the detector: a learned box's edges jitter, a colour blob's box is the blob's)."""
    if d.box_margin_px is not None:
        return int(d.box_margin_px)
    return LEARNED_BOX_MARGIN_PX if d.name == "dnn" else COLOUR_BOX_MARGIN_PX


def build_receiver(sc: HumanToRobotScenario, cell: Any, seed: int) -> H2RAgent:
    """The receiver agent of one episode (it sees only its robot interface)."""
    from fsm_handover.perception.object_tracker import ObjectTracker
    from fsm_handover.states.h2r.agent import ArmGains, ReceiverAgent

    c = sc.controllers
    io = ReceiverAgent(
        cell.robot("receiver"), str(cell.assets.robot_urdf), build_detector(sc, cell, seed),
        dt_s=sc.backend.dt_s, ik_every=c.ik_every, q_home_rad=sc.robots.receiver.q0_rad,
        gains=ArmGains(compliant_scale=c.compliant_scale),
        reach_qp_kwargs={"margin_m": c.margin_m, "q_window_rad": REACH_Q_WINDOW_RAD,
                         "obstacles": (mount_capsule(cell.cfg.base_xyz_m[2]),)},
        hand_force_limit_Nm=c.hand_force_limit_Nm, hand_hold_force_Nm=c.hand_hold_force_Nm,
        friction_model=nominal_friction("ur3") if c.friction_compensation else None,
        reach_accel_radps2=c.reach_accel_radps2,
        tracker=ObjectTracker(box_margin_px=tracker_box_margin_px(sc.perception.detector)),
    )
    ctx = AgentContext(t_s=cell.t_s, agent="receiver", cfg=agent_view(sc), robot=io)
    return H2RAgent("receiver", ctx, build_receiver_machine_for(sc))
