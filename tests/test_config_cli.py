"""Scenario validation through the CLI: exit 2 and a message naming the file and the key."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from fsm_handover import config
from fsm_handover.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "shaft_handover_csi.yaml"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "fsm_handover", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def write(tmp_path: Path, text: str, name: str = "s.yaml") -> str:
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_valid_file_passes_with_one_line_summary():
    """A valid example exits 0 and prints one summary line."""
    r = cli("validate", str(EXAMPLE))
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("\n") == 1
    assert "valid scenario 'shaft_handover_csi'" in r.stdout


@pytest.mark.parametrize(
    ("text", "expect"),
    [
        ("robots: [1, 2\n", ["not valid YAML at line"]),
        ("", ["the file is empty"]),
        ("- 1\n- 2\n", ["expected a mapping", "found [1, 2] (list)"]),
        ("robots:\n  giver:\n    bsae: {}\n", ["key 'robots.giver.bsae'", "did you mean 'base'"]),
        (
            "robots:\n  giver:\n    base: {xyz_m: abc}\n",
            ["key 'robots.giver.base.xyz_m'", "expected a list of 3 numbers", "found 'abc'"],
        ),
        ("fsm:\n  rate_hz: -5\n", ["key 'fsm.rate_hz'", "expected a value >= 1", "found -5.0"]),
        (
            "perception:\n  detector: {name: yolo9000}\n",
            ["key 'perception.detector.name'", "unknown detector plugin 'yolo9000'", "known:"],
        ),
        ("scene: {shaft: XYZ}\n", ["key 'scene.shaft'", "expected one of CSE, CSI, random"]),
        ("backend: {gui: 3}\n", ["key 'backend.gui'", "expected true or false"]),
    ],
    ids=["not-yaml", "empty", "non-mapping", "unknown-key", "wrong-type", "out-of-range",
         "unknown-plugin", "bad-enum", "bad-bool"],
)
def test_bad_files_exit_2_naming_key(tmp_path, text, expect):
    """Each kind of bad file gives exit 2, no traceback, and a message naming file and key."""
    path = write(tmp_path, text)
    r = cli("validate", path)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert path in r.stderr
    for part in expect:
        assert part in r.stderr, r.stderr


def test_missing_file_exits_2():
    """A file that does not exist is named in the error."""
    r = cli("validate", "no/such/file.yaml")
    assert r.returncode == 2
    assert "no/such/file.yaml: file not found" in r.stderr


@pytest.mark.parametrize(
    ("override", "expect"),
    [
        ("fsm.rate_hz", "--set expects key.path=value"),
        ("fsm.rate_hzz=5", "key 'fsm.rate_hzz': unknown key; did you mean 'rate_hz'"),
        ("fsm.rate_hz=[1, 2", "is not valid YAML"),
        ("fsm.rate_hz=fast", "key 'fsm.rate_hz': expected a number, found 'fast'"),
        ("seed.x=1", "'seed' is 1 (int), not a mapping"),
    ],
)
def test_bad_set_exits_2(override, expect):
    """A bad --set override is refused like a bad file, naming the key."""
    r = cli("validate", str(EXAMPLE), "--set", override)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert expect in r.stderr, r.stderr


def test_set_override_is_applied_and_validated():
    """--set values are parsed as YAML and land in the validated scenario."""
    r = cli("validate", str(EXAMPLE), "--set", "seed=42", "--set", "scene.shaft=CSE")
    assert r.returncode == 0, r.stderr
    assert "seed 42" in r.stdout
    assert "shaft CSE" in r.stdout
    sc = config.load_scenario(EXAMPLE, ["robots.giver.base.xyz_m=[0.1, 0.2, 0.3]"])
    assert sc.robots.giver.base.xyz_m == (0.1, 0.2, 0.3)
    assert sc.robots.receiver.base.xyz_m == (1.1, 0.0, 0.0)


def test_defaults_are_the_papers_numbers():
    """An empty-but-valid scenario gets the papers' thresholds and gains."""
    sc = config.validate({"name": "x"})
    assert sc.handover.contact_threshold_N == -1.0
    assert sc.handover.release_threshold_N == -3.0
    assert sc.controllers.admittance.M_a == (15.0, 15.0, 15.0, 0.5, 0.5, 0.5)
    assert sc.controllers.admittance.D_a == (30.0, 30.0, 30.0, 1.0, 1.0, 1.0)
    assert sc.controllers.admittance.K_a == (45.0, 45.0, 45.0, 1.5, 1.5, 1.5)
    assert sc.controllers.observer.deadzone_N == 3.0
    assert sc.controllers.observer.deadzone_Nm == 1.0
    assert sc.perception.marker.hold_s == 0.5


def test_partial_nested_section_keeps_other_defaults():
    """Giving one key of a section keeps the section's other defaults, also non-class ones."""
    sc = config.validate({"robots": {"receiver": {"grip_force_N": 30}}})
    assert sc.robots.receiver.grip_force_N == 30.0
    assert sc.robots.receiver.base.xyz_m == (1.1, 0.0, 0.0)
    assert sc.robots.receiver.camera.hfov_deg == 70.0


def test_config_error_carries_file_and_key():
    """ConfigError exposes the file and key path as attributes."""
    with pytest.raises(ConfigError) as info:
        config.validate({"handover": {"release_threshold_N": 5}}, file="f.yaml")
    assert info.value.file == "f.yaml"
    assert info.value.key == "handover.release_threshold_N"


def test_help_lists_subcommands():
    """--help lists the subcommands that exist."""
    r = cli("--help")
    assert r.returncode == 0
    for name in ("validate", "plugins", "schema"):
        assert name in r.stdout
