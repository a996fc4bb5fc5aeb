"""End-to-end robot-to-robot episodes in headless pybullet, judged from the simulator's truth."""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from fsm_handover.runner import OUTPUT_FILES, PROFILE_PHASES, SUMMARY_CORE, run_episode
from fsm_handover.scenarios import load_scenario, validate_scenario
from fsm_handover.scenarios.shaft_r2r.build import build_agents
from fsm_handover.scenarios.shaft_r2r.cell import cell_config, draw_episode
from fsm_handover.trace import SignalRecord, TransitionRecord, read_trace

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = str(ROOT / "examples" / "shaft_handover_csi.yaml")
FAST = ["handover.hold_timeout_s=4", "handover.marker_timeout_s=4", "episode_timeout_s=40"]


def _reachable(root) -> list:
    """Every object reachable from ``root`` through references (classes and modules, which
    are shared code rather than state, are not followed)."""
    seen, todo, out = {id(root)}, [root], []
    while todo:
        obj = todo.pop()
        out.append(obj)
        for ref in gc.get_referents(obj):
            if isinstance(ref, (type, types.ModuleType)) or id(ref) in seen:
                continue
            seen.add(id(ref))
            todo.append(ref)
    return out


def test_no_explicit_communication():
    """Nothing reachable from one agent refers to the other agent, the backend or the truth."""
    from fsm_handover.plugins import get

    sc = validate_scenario({"kind": "shaft_r2r", "perception": {"detector": {"name": "color"}}})
    backend = get("backend", "pybullet")(cell_config(sc, draw_episode(sc, 0)))
    try:
        giver, receiver = build_agents(sc, backend)
        forbidden = {id(backend), id(backend.truth)}
        for me, other in ((giver, receiver), (receiver, giver)):
            theirs = {id(other), id(other.ctx), id(other.ctx.robot), id(other.ctx.control),
                      id(other.machine), id(other.ctx.camera), id(other.ctx.robot.gripper)}
            ids = {id(o) for o in _reachable(me)}
            assert not ids & theirs, f"{me.name} can reach {other.name}'s objects"
            assert not ids & forbidden, f"{me.name} can reach the backend or its truth"
    finally:
        backend.close()


@pytest.fixture(scope="module")
def nominal(tmp_path_factory):
    """The CSI example script run to its end, as a user would."""
    out = tmp_path_factory.mktemp("csi")
    r = subprocess.run([sys.executable, str(ROOT / "examples" / "shaft_handover_csi.py"), "--out",
                        str(out)],
                       capture_output=True, text=True, timeout=900)
    return r, out


def test_example_script_writes_outputs(nominal):
    """The example exits 0 and writes trace, summary, plots and diagrams."""
    r, out = nominal
    assert r.returncode == 0, r.stdout + r.stderr
    assert "success:" in r.stdout
    for name in OUTPUT_FILES:
        assert (out / name).stat().st_size > 0, name
    records = read_trace(out / "trace.jsonl")
    agents = {rec.agent for rec in records if isinstance(rec, TransitionRecord)}
    assert agents == {"giver", "receiver"}
    t = [rec.t_s for rec in records
         if isinstance(rec, SignalRecord) and rec.agent == "giver" and rec.name == "wrench_ee_N"]
    assert len(t) > 100
    assert max(b - a for a, b in zip(t, t[1:], strict=False)) <= 0.0101  # >= 100 Hz


def test_nominal_handover_succeeds(nominal):
    """The CSI example hands the shaft over: received, released, nothing dropped."""
    s = json.loads((nominal[1] / "summary.json").read_text())
    assert s["outcome"] == "success", s
    assert s["finals"] == {"giver": "done", "receiver": "done"}
    assert not s["object_dropped"]
    assert s["contact_time_s"] is not None
    assert max(s["peak_force_N"].values()) <= 25.0
    for key in (*SUMMARY_CORE, "contact_time_s"):
        assert s[key] is not None, key
    assert s["kind"] == "shaft_r2r"
    assert s["peak_rss_mb"] <= 800


def test_profile_adds_up_to_the_wall_time(nominal):
    """``profile_s`` has every phase, none negative, and its phases add up to ``wall_s``."""
    s = json.loads((nominal[1] / "summary.json").read_text())
    assert tuple(s["profile_s"]) == PROFILE_PHASES
    assert min(s["profile_s"].values()) >= 0.0
    assert sum(s["profile_s"].values()) == pytest.approx(s["wall_s"], abs=0.02)
    assert s["frames_rendered"] >= 3  # the giver's detection, the receiver's marker


def test_true_forces_against_the_shafts_weight(nominal):
    """At the end the receiver holds the shaft still: the true external force on it is the
    simulated shaft's weight m g, downward; the summary has the true internal force (below the
    tug-of-war limit) and the observer's error during contact."""
    from fsm_handover.sim_backends.assets import SHAFT_SPECS

    s = json.loads((nominal[1] / "summary.json").read_text())
    records = read_trace(nominal[1] / "trace.jsonl")
    true = [r for r in records if isinstance(r, SignalRecord) and r.agent == "receiver"
            and r.name == "true_force_ee_N"]
    # the simulated shaft (its CAD mass times the example's `lab` payload error)
    weight_N = s["true_shaft_mass_kg"] * 9.81
    assert s["true_shaft_mass_kg"] == pytest.approx(SHAFT_SPECS[s["shaft_type"]].mass_kg,
                                                    rel=s["reality"]["payload_mass_error_frac"])
    assert np.linalg.norm(true[-1].value) == pytest.approx(weight_N, rel=0.02)
    assert 0.0 < s["true_peak_internal_force_N"] < 40.0
    assert s["true_peak_force_on_shaft_N"]["receiver"] >= weight_N * 0.98
    for agent in ("giver", "receiver"):
        err = s["observer_force_error_N"][agent]
        assert err["n"] > 10
        assert 0.0 <= err["median"] <= err["p95"]


def test_release_at_the_first_fsm_tick_that_confirms_the_pull(nominal):
    """The giver releases at the first FSM tick that ends a run of ticks, each with the
    estimated f_x beyond the release threshold, spanning handover.release_confirm_s; on that
    tick's value (no late, lagged or mis-signed threshold test). The trace's signals at t are
    what the machines read at their tick at t, so this is exact: a dip of the estimate between
    two ticks is not seen by the 100 Hz machine, and must not count."""
    out = nominal[1]
    s = json.loads((out / "summary.json").read_text())
    sc = json.loads((out / "scenario.json").read_text())
    threshold = sc["handover"]["release_threshold_N"]
    tick_s = 1.0 / sc["fsm"]["rate_hz"]
    run = round(sc["handover"]["release_confirm_s"] / tick_s) + 1  # ticks in a confirmed pull
    records = read_trace(out / "trace.jsonl")
    giver = [r for r in records if isinstance(r, TransitionRecord) and r.agent == "giver"]
    t_hold = next(r.t_s for r in giver if r.target == "hold")
    release = next(r for r in giver if r.source == "hold")
    assert (release.outcome, release.target) == ("pulled", "release")
    assert s["release_force_N"] < threshold
    # the hold's noise check found the estimate quiet enough to be trusted with a release
    assert 0.0 <= s["giver_hold_noise_N"] <= sc["handover"]["noise_limit_N"]
    f_x = {round(r.t_s / tick_s): r.value[0] for r in records if isinstance(r, SignalRecord)
           and r.agent == "giver" and r.name == "wrench_ee_N"
           and t_hold < r.t_s <= release.t_s + 1e-9}
    assert len(f_x) > 10, "no force samples in the hold"
    k_release = round(release.t_s / tick_s)
    assert f_x[k_release] == pytest.approx(s["release_force_N"], abs=1e-3)

    def confirmed(k: int) -> bool:
        return all(k - i in f_x and f_x[k - i] < threshold for i in range(run))

    assert confirmed(k_release)
    early = [k * tick_s for k in f_x if k < k_release and confirmed(k)]
    assert not early, (release.t_s, threshold, early)


def test_receiver_never_comes_giver_keeps_holding():
    """With the receiver looking for another marker, the giver holds on: no drop, no release."""
    sc = load_scenario(EXAMPLE, [*FAST, "perception.detector.name=color",
                                 "perception.marker.id=3"])
    s = run_episode(sc, seed=2).summary
    assert s["finals"]["giver"] == "receiver_absent"
    assert s["finals"]["receiver"] == "marker_never_stable"
    assert s["outcome"] == "marker_never_stable"
    assert not s["object_dropped"]
    last = s["shaft_contacts"][-1][1]
    assert {"giver/panda_leftfinger", "giver/panda_rightfinger"} <= set(last)


def test_marker_occluded():
    """A plate hiding the marker leaves the receiver waiting; it times out safely."""
    sc = load_scenario(EXAMPLE, [*FAST, "perception.detector.name=color",
                                 "scene.occlude_marker=true"])
    s = run_episode(sc, seed=3).summary
    assert s["outcome"] == "marker_never_stable"
    assert s["finals"]["giver"] == "receiver_absent"
    assert not s["object_dropped"]


def test_no_shaft_detected():
    """With no shaft in view the giver gives up after its retries; nothing moves the shaft."""
    sc = load_scenario(EXAMPLE, [*FAST, "perception.detector.name=color",
                                 "scene.shaft_present=false"])
    s = run_episode(sc, seed=4).summary
    assert s["finals"]["giver"] == "detect_failed"
    assert s["outcome"] == "detect_failed"
    tries = [e for e in s["events"]["giver"] if e[1] == "detect.failed"]
    assert len(tries) == sc.perception.detect_retries + 1


def test_controller_plugins_come_from_the_scenario():
    """The control stack is built from the plugins the scenario names; a misfit is refused."""
    from fsm_handover.errors import ConfigError
    from fsm_handover.scenarios.shaft_r2r.build import build_controller

    ctrl = build_controller(validate_scenario({"kind": "shaft_r2r",
                                               "controllers": {"ik": {"solver": "osqp"}}}))
    assert type(ctrl).__name__ == "AgentController"
    for override, key in (({"admittance": {"name": "ode"}}, "controllers.admittance.name"),
                          ({"impedance": {"name": "agent"}}, "controllers.impedance.name")):
        with pytest.raises(ConfigError, match=key):
            build_controller(validate_scenario({"kind": "shaft_r2r", "controllers": override}))
