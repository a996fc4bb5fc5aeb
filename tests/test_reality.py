"""The reality gap: profiles, draws, the arm's joint reality, and what it does in the cells."""

from __future__ import annotations

import math

import numpy as np
import pybullet as p
import pytest

from fsm_handover.reality import (
    PANDA_PHI,
    PROFILES,
    QUANTITIES,
    RealityCfg,
    draw,
    panda_friction,
    resolve,
    ur3_friction,
)
from fsm_handover.scenarios import validate_scenario
from fsm_handover.sim_backends.joint_reality import JointReality


def test_profiles_resolve_and_a_set_value_replaces_the_profiles():
    assert all(v == 0 for v in resolve(RealityCfg()).values())
    lab = resolve(RealityCfg(profile="lab"))
    harsh = resolve(RealityCfg(profile="harsh"))
    assert set(lab) == set(QUANTITIES) == set(PROFILES["lab"])
    for k, v in lab.items():
        assert harsh[k] == 2 * v, k
    mixed = resolve(RealityCfg(profile="lab", torque_noise_Nm=0.4, latency_ticks=0))
    assert mixed["torque_noise_Nm"] == 0.4
    assert mixed["latency_ticks"] == 0
    assert mixed["torque_bias_Nm"] == lab["torque_bias_Nm"]


def test_every_kind_has_the_section_and_bad_values_name_the_key():
    from fsm_handover.errors import ConfigError

    for kind in ("shaft_r2r", "h2r"):
        sc = validate_scenario({"kind": kind, "reality": {"profile": "lab"}})
        assert sc.reality.profile == "lab"
        for key, bad in (("profile", "lab2"), ("torque_noise_Nm", -0.1),
                         ("latency_ticks", 1.5), ("latency_ticks", -1)):
            with pytest.raises(ConfigError, match=f"reality.{key}"):
                validate_scenario({"kind": kind, "reality": {key: bad}})


def test_draws_are_seeded_and_within_their_bounds():
    cfg = RealityCfg(profile="lab")
    a, b, c = draw(cfg, 3), draw(cfg, 3), draw(cfg, 4)
    ja, jb, jc = (d.joints("giver", 7, 11, "panda") for d in (a, b, c))
    assert ja == jb
    assert ja != jc
    spread, frac = PROFILES["lab"]["joint_friction_spread"], PROFILES["lab"]["link_mass_error_frac"]
    assert all(1 - spread <= f <= 1 + spread for f in ja.friction_factor)
    assert all(1 - frac <= m <= 1 + frac for m in ja.link_mass_factor)
    assert all(abs(x) <= PROFILES["lab"]["torque_bias_Nm"] for x in ja.torque_bias_Nm)
    assert a.joints("receiver", 7, 11, "panda") != ja  # each arm its own
    k = a.payload_mass_factor("shaft")
    assert abs(k - 1) <= PROFILES["lab"]["payload_mass_error_frac"]
    assert k != 1
    cam = a.camera("giver.wrist", 640)
    assert abs(cam.focal_scale - 1) == pytest.approx(PROFILES["lab"]["camera_focal_error_frac"])
    assert math.hypot(*cam.center_offset_px) == pytest.approx(3.0)
    T = np.array(cam.T_nominal_true)
    assert np.linalg.norm(T[:3, 3]) == pytest.approx(2e-3)
    ang = math.degrees(math.acos((np.trace(T[:3, :3]) - 1) / 2))
    assert ang == pytest.approx(0.5, abs=1e-6)
    assert draw(RealityCfg(), 3).is_ideal


def test_panda_friction_is_the_identified_model():
    """Against the formula of Gaz et al. 2019 written out joint by joint."""
    dq = np.array([0.3, -0.2, 0.0, 1.0, -1.0, 0.05, -0.5])
    got = panda_friction(dq, np.ones(7))
    for i in range(7):
        p1, p2, p3 = (PANDA_PHI[k][i] for k in range(3))
        want = p1 / (1 + math.exp(-p2 * (dq[i] + p3))) - p1 / (1 + math.exp(-p2 * p3))
        assert got[i] == pytest.approx(want, rel=1e-12)
    assert got[2] == 0.0  # zero at rest
    assert np.all(np.sign(got[dq != 0]) == np.sign(dq[dq != 0]))  # it opposes the motion
    assert np.allclose(panda_friction(dq, 2 * np.ones(7)), 2 * got)
    u = ur3_friction(np.array([1.0, -1.0, 0.0, 0.1, 0.0, 0.0]), np.ones(6))
    assert u[0] > 0 > u[1]
    assert u[2] == 0.0


def _jr(**kw):
    cfg = RealityCfg(**{q: 0 for q in QUANTITIES} | kw)
    return JointReality(draw(cfg, 1).joints("giver", 3, 3, "panda"), 3)


def test_latency_applies_the_command_of_n_ticks_ago():
    jr = _jr(latency_ticks=2)
    cmds = [np.full(3, float(i)) for i in range(1, 6)]
    applied = [jr.torque_to_apply(c, None)[0] for c in cmds]
    assert applied == [1.0, 1.0, 1.0, 2.0, 3.0]  # the queue starts with the first command


def test_torque_sensor_link_side_sees_friction_motor_side_does_not():
    cfg = RealityCfg(joint_friction_scale=1.0, **{q: 0 for q in QUANTITIES
                                                  if q != "joint_friction_scale"})
    d = draw(cfg, 1).joints("giver", 7, 7, "panda")
    dq = np.full(7, 0.5)
    tau = np.full(7, 2.0)
    for sensor in ("link", "motor"):
        jr = JointReality(d, 7, sensor=sensor)
        applied = np.array(jr.torque_to_apply(tau, dq))
        np.testing.assert_allclose(applied, tau - panda_friction(dq, np.ones(7)))
        _, _, meas = jr.measure(0.001, np.zeros(7), dq)
        np.testing.assert_allclose(meas, applied if sensor == "link" else tau)


def test_sensor_noise_bias_and_encoders():
    jr = _jr(torque_bias_Nm=0.3, torque_noise_Nm=0.1, encoder_noise_rad=1e-4,
             encoder_resolution_rad=1e-3)
    taus, qs = [], []
    q = np.array([0.1234567, -0.5, 1.0])
    for k in range(4000):
        jr.torque_to_apply(np.zeros(3), None)
        qm, dqm, tm = jr.measure(k * 1e-3, q, np.zeros(3))
        assert jr.measure(k * 1e-3, q, np.zeros(3))[2].tolist() == tm.tolist()  # one per t
        taus.append(tm)
        qs.append(qm)
    taus, qs = np.array(taus), np.array(qs)
    assert np.all(np.abs(taus.mean(axis=0)) <= 0.3 + 0.01)
    assert np.abs(taus.mean(axis=0)).max() > 0.01  # a bias is there
    assert np.allclose(taus.std(axis=0), 0.1, rtol=0.08)
    steps = np.round(qs / 1e-3)
    assert np.allclose(qs, steps * 1e-3)  # quantized
    assert np.allclose(qs.mean(axis=0), q, atol=6e-4)


def test_cell_applies_masses_and_the_robot_reports_measurements():
    """In the built shaft cell: link and shaft masses differ from the URDF by the drawn
    factors, and the arm's reported torque is no longer the held command."""
    from fsm_handover.plugins import get
    from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode

    ideal = validate_scenario({"kind": "shaft_r2r"})
    lab = validate_scenario({"kind": "shaft_r2r", "reality": {"profile": "lab"}})
    masses = {}
    for name, sc in (("ideal", ideal), ("lab", lab)):
        b = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 0)))
        try:
            cid = b.client_id
            giver = b.robot("giver")
            shaft = b.body("shaft").uid
            masses[name] = (
                [p.getDynamicsInfo(giver.body_id, j, physicsClientId=cid)[0]
                 for j in range(p.getNumJoints(giver.body_id, physicsClientId=cid))],
                p.getDynamicsInfo(shaft, -1, physicsClientId=cid)[0],
            )
            tau = np.linspace(-1, 1, 7)
            giver.command_torque(tau)
            b.step()
            read = giver.read().tau_Nm
            if name == "ideal":
                assert read.tolist() == tau.tolist()
            else:
                assert not np.allclose(read, tau, atol=1e-3)
                assert np.allclose(read, tau, atol=1.0)
        finally:
            b.close()
    d = draw(lab.reality, draw_episode(lab, 0).seed)
    k = d.payload_mass_factor("shaft")
    assert masses["lab"][1] == pytest.approx(masses["ideal"][1] * k)
    ratio = [m1 / m0 for m0, m1 in zip(*(masses[n][0] for n in ("ideal", "lab")), strict=True)
             if m0 > 0]
    assert max(abs(r - 1) for r in ratio) <= 0.05 + 1e-9
    assert max(abs(r - 1) for r in ratio) > 0.005


def test_camera_renders_the_true_camera_but_reports_the_nominal_one():
    from fsm_handover.plugins import get
    from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode

    sc = validate_scenario({"kind": "shaft_r2r", "reality": {
        "profile": "ideal", "camera_focal_error_frac": 0.05, "camera_center_error_px": 10.0}})
    b = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 0)))
    try:
        cam = b.robot("giver").cameras["wrist"]
        frame = cam.capture()
        K_true = cam.K_true
        assert np.array_equal(frame.K, cam.K)
        assert abs(K_true[0, 0] / frame.K[0, 0] - 1) == pytest.approx(0.05)
        off = K_true[:2, 2] - frame.K[:2, 2]
        assert np.hypot(*off) == pytest.approx(10.0)
    finally:
        b.close()


def _hold(reality: dict, ticks: int, kd: tuple | None = None):
    """Both arms of the shaft cell holding their start pose under their own controllers."""
    from fsm_handover.plugins import get
    from fsm_handover.scenarios.shaft_r2r.build import build_agents
    from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode

    data = {"kind": "shaft_r2r", "reality": reality}
    if kd is not None:
        data["controllers"] = {"impedance": {"kd": list(kd)}}
    sc = validate_scenario(data)
    b = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 1)))
    agents = build_agents(sc, b)
    peak = 0.0
    try:
        for k in range(ticks):
            for a in agents:
                a.control_tick()
            b.step()
            if k > 300:
                st = p.getJointStates(b.robot("giver").body_id, list(range(7)),
                                      physicsClientId=b.client_id)
                peak = max(peak, max(abs(s[1]) for s in st))
        return agents, b.robot("giver"), peak
    finally:
        b.close()


def test_default_gains_hold_still_with_the_lab_latency_and_encoders():
    """A tick of command latency and filtered encoder velocities (the `lab` profile): the
    default joint damping keeps both arms still (true joint speeds, after 0.3 s of settling
    from the mass errors)."""
    agents, giver, peak = _hold({"profile": "lab"}, 1500)
    assert giver.reflex is None
    assert all(a.fault is None for a in agents)
    assert peak < 0.1


def test_an_unstable_arm_stops_on_its_reflex_and_the_machine_ends_in_fault():
    """Damping beyond the delayed loop's margin (the gains of before the reality gap, x 2,
    with a tick of latency) makes the arm diverge: its reflex brakes it before anything
    flies, the agent's machine ends in `fault` with the reason as an event, and no further
    command is taken."""
    agents, giver, peak = _hold({"profile": "ideal", "latency_ticks": 1}, 800,
                                   kd=(50.0, 50.0, 30.0, 50.0, 12.0, 10.0, 3.0))
    assert giver.reflex is not None
    assert "beyond its limit" in giver.reflex
    g = agents[0]
    assert g.fault.startswith("reflex")
    assert g.done
    assert any(name == "reflex" for _, name, _ in g.ctx.events)
    assert peak < 2 * 2.61  # braked: never far beyond the fastest joint's limit


def _leaks(root, banned: tuple) -> list[str]:
    """The reference chains from ``root`` to every reachable instance of ``banned`` (classes,
    modules and a function's module globals, which are shared code rather than state, are
    not followed; a function's closure and defaults are)."""
    import gc
    import types

    parent = {id(root): None}
    objs = {id(root): root}
    todo, out = [root], []
    while todo:
        obj = todo.pop()
        if isinstance(obj, banned):
            chain, i = [], id(obj)
            while i is not None:
                chain.append(type(objs[i]).__name__)
                i = parent[i]
            out.append(" <- ".join(chain))
        refs = gc.get_referents(obj)
        if isinstance(obj, types.FunctionType):  # code: its closure and defaults are state,
            refs = [*(c.cell_contents for c in obj.__closure__ or ()),  # its module is not
                    *(obj.__defaults__ or ()), *(obj.__kwdefaults__ or {}).values()]
        for ref in refs:
            if isinstance(ref, (type, types.ModuleType)) or id(ref) in parent:
                continue
            parent[id(ref)] = id(obj)
            objs[id(ref)] = ref
            todo.append(ref)
    return out


def test_no_agent_reaches_the_reality_section_or_its_draw():
    """Under the `lab` profile, nothing reachable from any agent of any kind is the
    scenario's reality section, its draw, or a drawn part (the robots' sensors report
    measurements; the numbers of the gap live in the simulated world only)."""
    from fsm_handover.plugins import get
    from fsm_handover.reality import CameraError, JointDraw, RealityDraw
    from fsm_handover.scenarios.h2r.build import build_receiver
    from fsm_handover.scenarios.h2r.build import cell_config as h2r_cell_config
    from fsm_handover.scenarios.h2r.presentation import sample_presentation
    from fsm_handover.scenarios.shaft_r2r.build import build_agents
    from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode
    from fsm_handover.sim_backends.h2r_cell import H2RCell

    banned = (RealityCfg, RealityDraw, JointDraw, CameraError)
    sc = validate_scenario({"kind": "shaft_r2r", "reality": {"profile": "lab"}})
    b = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 0)))
    try:
        assert b.cell.reality is not None  # the world has it ...
        for agent in build_agents(sc, b):  # ... no agent does
            assert _leaks(agent, banned) == [], agent.name
            assert agent.ctx.robot._reality is not None  # its arm is not ideal
    finally:
        b.close()
    hs = validate_scenario({"kind": "h2r", "reality": {"profile": "lab"},
                            "perception": {"detector": {"name": "h2r_color"}}})
    with H2RCell(h2r_cell_config(hs, sample_presentation(hs, 2), 2)) as cell:
        assert cell.cfg.reality is not None
        agent = build_receiver(hs, cell, 2)
        assert _leaks(agent, banned) == []
    from fsm_handover.scenarios.r2h.build import build_giver
    from fsm_handover.scenarios.r2h.cell import cell_config as r2h_cell_config
    from fsm_handover.scenarios.r2h.cell import draw_r2h

    rs = validate_scenario({"kind": "r2h", "reality": {"profile": "lab"}})
    b = get("backend", "pybullet")(r2h_cell_config(rs, draw_r2h(rs, 3)))
    try:
        assert b.cell.reality is not None
        agent = build_giver(rs, b)
        assert _leaks(agent, banned) == []
        assert agent.ctx.robot._reality is not None
        assert agent.ctx.knowledge.K_cam is not None  # calibrated at start-up
    finally:
        b.close()


def test_giver_calibrates_its_camera_at_startup_against_the_true_camera():
    """Under `lab` the camera driver reports the nominal K and CAD mount (1 % focal, 3 px,
    2 mm, 0.5 deg off); the default pipeline's start-up DLT on the calibration target gives
    the giver a model within 0.2 % / 1 px / 1 mm of the true camera, and the arm is back in
    its start configuration."""
    from fsm_handover.plugins import get
    from fsm_handover.scenarios.shaft_r2r.build import build_agents
    from fsm_handover.scenarios.shaft_r2r.cell import TCP_IN_HAND_M, cell_config, draw_episode

    sc = validate_scenario({"kind": "shaft_r2r", "reality": {"profile": "lab"}})
    assert sc.perception.camera_calibration == "startup"
    b = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 1)))
    try:
        giver = b.robot("giver")
        q0 = giver.read().q_rad
        cam = giver.cameras["wrist"]
        g, _ = build_agents(sc, b)
        kn = g.ctx.knowledge
        assert abs(cam.K[0, 0] / cam.K_true[0, 0] - 1) > 0.009  # the nominal is off ...
        assert abs(kn.K_cam[0, 0] / cam.K_true[0, 0] - 1) < 0.002  # ... the calibrated not
        assert np.abs(kn.K_cam[:2, 2] - cam.K_true[:2, 2]).max() < 1.0
        T_hand_cam = np.array(kn.T_tcp_cam)
        T_hand_cam[2, 3] += TCP_IN_HAND_M  # T_hand_tcp is a pure z offset
        err_mm = 1e3 * np.linalg.norm(T_hand_cam[:3, 3] - cam.T_hand_cam_true[:3, 3])
        assert err_mm < 1.0
        assert any(name == "camera_calibrated" for _, name, _ in g.ctx.events)
        assert np.allclose(giver.read().q_rad, q0, atol=1e-4)
    finally:
        b.close()
