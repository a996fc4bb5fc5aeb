"""Campaigns that are interrupted (Ctrl-C, a killed campaign, a worker that dies) and resumed:
every planned trial recorded exactly once, with the result an uninterrupted run gives."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import dice_kind  # noqa: F401 - registers the `dice` kind
import pytest

from fsm_handover.campaign import (
    RUN_FIELDS,
    campaign_plan,
    plan_jobs,
    read_trials,
    run_campaign,
    run_trial,
    trial_seeds,
)
from fsm_handover.cli import main

TESTS = Path(__file__).resolve().parent


def scenario(tmp_path: Path, **keys) -> Path:
    path = tmp_path / "dice.yaml"
    path.write_text("kind: dice\n" + "".join(f"{k}: {v}\n" for k, v in keys.items()))
    return path


def strip(t: dict) -> dict:
    return {k: v for k, v in t.items() if k not in RUN_FIELDS}


def expected(path: Path, trials: int, **kw) -> list[dict]:
    """Every trial run directly, one after the other, in this process (the truth)."""
    return [strip(run_trial(j)) for j in plan_jobs(campaign_plan(path, trials=trials, **kw))]


def start_cli(args: list[str]) -> subprocess.Popen:
    # SIGINT as in a terminal, also where the test runs in the background (which ignores it)
    code = ("import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
            "sys.path.insert(0, sys.argv[1]); import dice_kind; "
            "from fsm_handover.cli import main; sys.exit(main(sys.argv[2:]))")
    return subprocess.Popen([sys.executable, "-c", code, str(TESTS), *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def wait_for_lines(path: Path, n: int, proc: subprocess.Popen, timeout_s: float = 120) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if path.is_file() and path.read_text().count("\n") >= n:
            return
        if proc.poll() is not None:
            pytest.fail(f"the campaign ended before {n} trials: {proc.communicate()}")
        time.sleep(0.05)
    pytest.fail(f"fewer than {n} trials after {timeout_s} s")


def interrupt(proc: subprocess.Popen, sig: int, out: Path, *, group: bool, code: int,
              timeout_s: float = 60) -> None:
    """Send ``sig`` to the campaign (``group``: to its process group, as a terminal sends
    Ctrl-C; else to its process alone, as `kill PID` does); it must exit ``code`` and print
    the resume command."""
    (os.killpg if group else os.kill)(proc.pid, sig)
    _, err = proc.communicate(timeout=timeout_s)
    assert proc.returncode == code, err
    assert f"resume with: fsm-handover campaign --resume {out}" in err


def assert_each_trial_once(out: Path, path: Path, n: int, seed: int) -> list[dict]:
    """``out``'s trials are indices 0..n-1 once each, equal to the uninterrupted run."""
    got = [json.loads(line) for line in (out / "trials.jsonl").read_text().splitlines()]
    assert [t["index"] for t in got] == list(range(n))
    assert [strip(t) for t in got] == expected(path, n, seed=seed)
    return got


def test_an_interrupted_campaign_resumes_with_every_trial_exactly_once(tmp_path):
    """Ctrl-C after 2 of 8 trials (exit 130, the resume command printed), --resume, SIGKILL
    of the campaign and its workers after 4 (a line cut short left behind), --resume again:
    8 records, indices 0..7 once each, equal to the trials run without interruption."""
    path = scenario(tmp_path, wall_delay_s=0.3)
    out = tmp_path / "c"
    trials = out / "trials.jsonl"
    proc = start_cli(["campaign", str(path), "--trials", "8", "--workers", "1", "--seed", "3",
                      "--out", str(out)])
    wait_for_lines(trials, 2, proc)
    interrupt(proc, signal.SIGINT, out, group=True, code=130)
    n_stopped = len(read_trials(trials))
    assert 2 <= n_stopped < 8
    proc = start_cli(["campaign", "--resume", str(out), "--workers", "1"])
    wait_for_lines(trials, n_stopped + 2, proc)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    with trials.open("a") as fh:
        fh.write('{"index": 7, "seed": 1, "outc')  # a line cut short by the kill
    assert n_stopped + 2 <= len(read_trials(trials)) < 8
    assert main(["campaign", "--resume", str(out), "--workers", "2"]) in (0, 1)
    got = assert_each_trial_once(out, path, 8, seed=3)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["trials"] == 8
    assert summary["outcomes"] == {o: sum(t["outcome"] == o for t in got)
                                   for o in sorted({t["outcome"] for t in got})}


def session_processes(sid: int) -> list[int]:
    """The live processes of session ``sid`` (Linux /proc), zombies left out."""
    pids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[3]) == sid and fields[0] != "Z":  # state, ppid, pgrp, session
            pids.append(int(stat.parent.name))
    return pids


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs Linux /proc")
def test_sigterm_stops_a_campaign_and_its_workers_and_the_resume_completes_it(tmp_path):
    """SIGTERM to the campaign's process alone (as `kill PID` sends it) stops it as Ctrl-C
    does: exit 143, the resume command printed, no worker left running, the trials so far
    kept; --resume completes the campaign with every trial once."""
    path = scenario(tmp_path, wall_delay_s=0.3)
    out = tmp_path / "c"
    trials = out / "trials.jsonl"
    proc = start_cli(["campaign", str(path), "--trials", "6", "--workers", "2", "--seed", "4",
                      "--out", str(out)])
    wait_for_lines(trials, 2, proc)
    interrupt(proc, signal.SIGTERM, out, group=False, code=143)
    t0 = time.monotonic()
    while session_processes(proc.pid) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert session_processes(proc.pid) == []  # the workers ended with the campaign
    assert 2 <= len(read_trials(trials)) < 6
    assert main(["campaign", "--resume", str(out), "--workers", "1"]) in (0, 1)
    assert_each_trial_once(out, path, 6, seed=4)


def test_ctrl_c_of_a_ray_campaign_stops_it_and_the_resume_runs_each_trial_once(tmp_path):
    """Ctrl-C of a campaign on a local Ray instance (its tasks cancelled, Ray shut down, exit
    130, the resume command printed), then --resume with the process pool: 8 records,
    indices 0..7 once each, equal to the trials run without interruption."""
    pytest.importorskip("ray")
    path = scenario(tmp_path, wall_delay_s=0.5)
    out = tmp_path / "c"
    trials = out / "trials.jsonl"
    proc = start_cli(["campaign", str(path), "--trials", "8", "--workers", "1", "--seed", "5",
                      "--executor", "ray", "--out", str(out)])
    wait_for_lines(trials, 2, proc, timeout_s=240)
    interrupt(proc, signal.SIGINT, out, group=True, code=130, timeout_s=120)
    n_stopped = len(read_trials(trials))
    assert 2 <= n_stopped < 8
    assert main(["campaign", "--resume", str(out), "--workers", "2"]) in (0, 1)
    assert_each_trial_once(out, path, 8, seed=5)


def test_resume_refuses_a_different_plan_or_scenario(tmp_path, capsys):
    """--resume with another trial count, another override, or after the scenario file
    changed: exit 2, naming what differs; nothing is run."""
    path = scenario(tmp_path)
    out = tmp_path / "c"
    run_campaign(path, trials=2, workers=1, out_dir=out, progress=False, report=False)
    before = (out / "trials.jsonl").read_text()
    assert main(["campaign", "--resume", str(out), "--trials", "3"]) == 2
    assert "trials_per_group: 2 in the campaign, 3 now" in capsys.readouterr().err
    assert main(["campaign", "--resume", str(out), "--set", "p_success=0.1"]) == 2
    assert "overrides: [] in the campaign, ['p_success=0.1'] now" in capsys.readouterr().err
    path.write_text("kind: dice\np_success: 0.25\n")
    assert main(["campaign", "--resume", str(out)]) == 2
    assert "scenario key p_success: 0.6 in the campaign, 0.25 in the file now" in (
        capsys.readouterr().err)
    assert (out / "trials.jsonl").read_text() == before


def test_a_trial_whose_worker_dies_is_recorded_as_crashed_and_the_campaign_goes_on(tmp_path):
    """The trial whose episode kills its worker (SIGKILL) is recorded `crashed` with its
    seed; every other trial has the result it has without the crash, each once."""
    seeds = trial_seeds(0, 4)
    path = scenario(tmp_path, crash_seed=seeds[1])
    s = run_campaign(path, trials=4, workers=2, out_dir=tmp_path / "c", progress=False,
                     report=False)
    got = read_trials(tmp_path / "c" / "trials.jsonl")
    assert [t["index"] for t in got] == list(range(4))
    crashed = [t for t in got if t["outcome"] == "crashed"]
    assert [(t["index"], t["seed"]) for t in crashed] == [(1, seeds[1])]
    assert "worker died" in crashed[0]["crash"]
    truth = expected(scenario(tmp_path / "..", crash_seed=-1), 4)
    others = [strip(t) for t in got if t["index"] != 1]
    assert [{**t, "scenario": None} for t in others] == [
        {**t, "scenario": None} for t in truth if t["index"] != 1]
    assert s["outcomes"]["crashed"] == 1
    assert s["trials"] == 4


def test_each_trial_records_the_code_that_ran_it(tmp_path):
    """A trial's record and the summary name the package version and, from this checkout,
    its git commit; the field is a run field (not part of the trial's result)."""
    from fsm_handover import __version__
    from fsm_handover.campaign import code_version

    code_version.cache_clear()  # computed afresh: HEAD may have moved since an earlier test
    path = scenario(tmp_path)
    summary = run_campaign(path, trials=2, workers=1, progress=False, out_dir=tmp_path / "c",
                           report=False)
    code = code_version()
    assert code["version"] == __version__
    repo = subprocess.run(["git", "-C", str(TESTS.parent), "rev-parse", "HEAD"],
                          capture_output=True, text=True, check=False)
    if repo.returncode == 0:  # a checkout: the commit is HEAD's
        assert code["commit"] == repo.stdout.strip()
        assert isinstance(code["dirty"], bool)
    trials = read_trials(tmp_path / "c" / "trials.jsonl")
    assert [t["code"] for t in trials] == [code, code]
    assert summary["code"] == code
    assert "code" in RUN_FIELDS
