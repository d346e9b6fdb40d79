"""Faults in the parameter studies (docs/faults.md, section 3).

Real faults, not mocks: worker processes killed with SIGKILL from outside, a
case the FMU itself refuses (in range, but too stiff for the 1 ms step), the
whole run killed with SIGKILL, and a file replace that fails.  Checked: the
failure is reported with the case's parameters and the FMU's message, the
other cases complete, finished rows stay on disk, a rerun computes only what
is missing, and no file is ever left half-written.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import psutil
import pytest

from helpers import assert_cli_error
from qcfmu.cli import app as cli
from qcfmu.studies import cases as studies
from qcfmu.studies import runner
from qcfmu.studies import store as study_store
from qcfmu.studies.store import read_rows

SPEEDS = "5:12:1"  # 8 cases of about half a second each
N_CASES = 8


def _cli(out, *extra, workers=2):
    return [
        sys.executable,
        "-m",
        "qcfmu",
        "study",
        "speed",
        "--lengths",
        "1",
        "--speeds",
        SPEEDS,
        "--out",
        str(out),
        "--no-progress",
        "--workers",
        str(workers),
        *extra,
    ]


def _rows(csv):
    return read_rows(csv)[1] if csv.exists() else []


def _wait_rows(csv, n, proc, timeout=180):
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if len(_rows(csv)) >= n:
            return True
        time.sleep(0.05)
    return False


def _pool_workers(pid):
    """Pool worker processes of the run ``pid``: the children of its forkserver.

    Only real workers: the run's own children (the forkserver, the resource
    tracker) are never returned, so killing what this returns cannot kill the
    forkserver.  [] while no worker exists.
    """
    try:
        servers = [
            k for k in psutil.Process(pid).children() if "forkserver" in " ".join(k.cmdline())
        ]
        return [w for s in servers for w in s.children()]
    except psutil.Error:  # gone, or a zombie, meanwhile
        return []


def _wait_workers(pid, proc, timeout=120):
    """The pool workers of ``pid`` once at least one exists ([] if the run ended first)."""
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        workers = _pool_workers(pid)
        if workers:
            return workers
        time.sleep(0.02)
    return []


# -- a case the FMU refuses ------------------------------------------------------------------


@pytest.mark.slow
def test_failing_case_is_reported_with_its_parameters_and_the_fmu_message(tmp_path, capsys):
    """M_u = M_s = 0.1 g is in range; with C_s = 1e7 N.s/m the car is too stiff for 1 ms."""
    spec = studies.make_spec(
        "damping", (1.0,), (10.0,), (20000.0,), (1500.0, 1e7), params={"M_u": 1e-4, "M_s": 1e-4}
    )
    summary = runner.run([spec], tmp_path, workers=2, progress=False)
    assert summary.failed["damping"] == 1 and summary.computed["damping"] == 1
    assert not summary.ok
    (f,) = json.loads((tmp_path / "damping.failures.json").read_text())
    assert (f["length"], f["speed_kmh"], f["K_s"], f["C_s"]) == (1.0, 10.0, 20000.0, 1e7)
    assert f["type"] == "FmuError" and "fmi2DoStep" in f["error"]
    assert any("too stiff for this step" in m and "M_u = 0.0001 kg" in m for m in f["messages"])
    err = capsys.readouterr().err
    assert "case failed: damping L=1 m, v=10 km/h, K_s=20000 N/m, C_s=1e+07 N.s/m" in err
    assert "too stiff" in err
    rows = read_rows(tmp_path / "damping.csv")[1]
    assert [r["C_s"] for r in rows] == [1500.0]  # the other case completed


@pytest.mark.slow
def test_failing_case_through_the_cli_exits_1_and_resume_keeps_the_good_row(
    tmp_path, capsys, monkeypatch, count_cases
):
    args = [
        "study",
        "damping",
        "--stiffnesses",
        "20000",
        "--dampings",
        "1500,1e7",
        "--other-lengths",
        "none",
        "--param",
        "M_u=1e-4",
        "--param",
        "M_s=1e-4",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(args) == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err and "too stiff" in err and "C_s=1e+07" in err
    calls = count_cases()
    assert cli.main(args) == 1  # still failing, but...
    assert calls == [(1.0, 10.0, 20000.0, 1e7)]  # ...only that case reran


# -- killed workers ----------------------------------------------------------------------------


@pytest.mark.slow
def test_a_killed_worker_s_case_is_rerun_and_the_run_completes(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(_cli(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert _wait_rows(out / "speed.csv", 1, proc), proc.communicate()
        victims = _wait_workers(proc.pid, proc)
        assert victims, "no pool worker found"
        victims[0].send_signal(signal.SIGKILL)  # one worker dies mid-run
        _, err = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    rows = _rows(out / "speed.csv")
    assert sorted(r["speed_kmh"] for r in rows) == [float(v) for v in range(5, 13)]
    assert not (out / "speed.failures.json").exists()
    assert "Traceback" not in err


@pytest.mark.slow
def test_workers_killed_again_and_again_are_reported_as_failed_cases(
    tmp_path, monkeypatch, count_cases
):
    """After MAX_POOL_RESTARTS pool restarts the unfinished cases are failures, with parameters."""
    out = tmp_path / "run"
    proc = subprocess.Popen(_cli(out), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop = threading.Event()

    def killer():
        while not stop.is_set() and proc.poll() is None:
            for w in _pool_workers(proc.pid):
                try:
                    w.send_signal(signal.SIGKILL)
                except psutil.Error:
                    pass
            time.sleep(0.05)

    try:
        assert _wait_rows(out / "speed.csv", 1, proc), proc.communicate()
        t = threading.Thread(target=killer, daemon=True)
        t.start()
        _, err = proc.communicate(timeout=300)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    failures = json.loads((out / "speed.failures.json").read_text())
    done = {r["speed_kmh"] for r in _rows(out / "speed.csv")}
    assert failures and len(done) + len(failures) == N_CASES
    for f in failures:
        assert f["type"] == "RuntimeError" and "worker process died" in f["error"]
        assert f["length"] == 1.0 and f["speed_kmh"] not in done
    assert "case failed: speed L=1 m" in err and "worker process died" in err
    # the rerun (no killing) computes exactly the failed cases
    calls = count_cases()
    assert (
        cli.main(
            [
                "study",
                "speed",
                "--lengths",
                "1",
                "--speeds",
                SPEEDS,
                "--out",
                str(out),
                "--no-progress",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    assert sorted(k[1] for k in calls) == sorted(f["speed_kmh"] for f in failures)
    assert len(_rows(out / "speed.csv")) == N_CASES
    assert not (out / "speed.failures.json").exists()


# -- the whole run killed -----------------------------------------------------------------------


def _alive(pids):
    out = []
    for p in pids:
        try:
            if psutil.Process(p).status() != psutil.STATUS_ZOMBIE:
                out.append(p)
        except psutil.Error:
            pass
    return out


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    """A 2-worker study run SIGKILLed after 2 rows; its surviving children, then cleaned up."""
    out = tmp_path_factory.mktemp("killed") / "run"
    out.parent.mkdir(exist_ok=True)
    with open(out.parent / "log.txt", "w") as log:  # files, not pipes: nothing to block on
        proc = subprocess.Popen(_cli(out), stdout=log, stderr=log)
    family = []
    try:
        assert _wait_rows(out / "speed.csv", 2, proc), (out.parent / "log.txt").read_text()
        family = [k.pid for k in psutil.Process(proc.pid).children(recursive=True)]
        proc.send_signal(signal.SIGKILL)  # no handler, no cleanup
        proc.wait(timeout=60)
        deadline = time.time() + 10
        while time.time() < deadline and _alive(family):
            time.sleep(0.1)
        survivors = _alive(family)
    finally:
        if proc.poll() is None:
            proc.kill()
        for p in _alive(family):  # only what this run started
            try:
                psutil.Process(p).kill()
            except psutil.Error:
                pass
    return out, {r["speed_kmh"] for r in _rows(out / "speed.csv")}, survivors


@pytest.mark.slow
def test_sigkill_of_the_run_keeps_finished_rows_and_rerun_resumes(
    killed_run, monkeypatch, count_cases
):
    out, kept, _ = killed_run
    assert 2 <= len(kept) < N_CASES  # a partial line is dropped
    calls = count_cases()
    assert (
        cli.main(
            [
                "study",
                "speed",
                "--lengths",
                "1",
                "--speeds",
                SPEEDS,
                "--out",
                str(out),
                "--no-progress",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    assert {k[1] for k in calls} == {float(v) for v in range(5, 13)} - kept
    rows = _rows(out / "speed.csv")
    assert [r["speed_kmh"] for r in rows] == [float(v) for v in range(5, 13)]  # sorted, unique
    assert not list(out.glob(".*"))  # no temporary file left


def test_sigkill_of_the_run_leaves_no_orphan_processes(killed_run):
    _, _, survivors = killed_run
    assert not survivors, f"{len(survivors)} processes of the killed run still alive after 10 s"


# -- atomic files -------------------------------------------------------------------------------


def test_a_failing_rewrite_leaves_the_old_file_whole(tmp_path, monkeypatch):
    cols = ["length", "speed_kmh", "K_s", "C_s", "x"]
    store = study_store.RowStore(tmp_path, "t", cols, {"a": 1})
    store.append({"length": 1.0, "speed_kmh": 10.0, "K_s": 2.0, "C_s": 3.0, "x": 0.5})
    store.finalize()
    before = (tmp_path / "t.csv").read_bytes()
    store = study_store.RowStore(tmp_path, "t", cols, {"a": 1})
    store.append({"length": 1.0, "speed_kmh": 20.0, "K_s": 2.0, "C_s": 3.0, "x": 0.25})

    def broken_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(study_store.os, "replace", broken_replace)
    with pytest.raises(OSError, match="No space left"):
        store.finalize()
    monkeypatch.undo()
    text = (tmp_path / "t.csv").read_bytes()
    # the appended row is on disk (appends are flushed), the sorted rewrite did not happen,
    # and nothing is truncated or half-written
    assert text.startswith(before) and text.endswith(b"\n")
    assert len(read_rows(tmp_path / "t.csv")[1]) == 2
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]
    assert read_rows(tmp_path / "t.csv")[2] == 0  # no dropped (partial) line


# -- bad study input ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["study", "speed", "--speeds", "0:10:1"], "speed = 0.0 km/h is outside"),
        (["study", "speed", "--speeds", "5:40:0"], "STEP > 0"),
        (["study", "speed", "--lengths", "nan"], "--lengths"),
        (["study", "speed", "--param", "M_h=0"], "M_h = 0.0 is outside"),
        (["study", "speed", "--param", "Ks=1"], "did you mean K_s?"),
        (["study", "speed", "--comm-step", "0"], "--comm-step"),
        (["study", "speed", "--comm-step", "0.005"], "the largest step is 0.002 s"),
        (["study", "roughness", "--comm-step", "0.005"], "the largest step is 0.002 s"),
        (["paper", "--comm-step", "0.004"], "the largest step is 0.002 s"),
        (["study", "damping", "--dampings=-1,100"], "C_s = -1.0 is outside"),
        (["study", "speed", "--car-fmu", "/nonexistent.fmu"], "does not exist"),
    ],
)
def test_bad_study_input_is_one_line_exit_2(argv, needle, tmp_path, capsys):
    code = cli.main([*argv, "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2, err
    assert_cli_error(err, needle)
    assert not (tmp_path / "out" / "speed.csv").exists()


def test_study_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert (
        cli.main(
            ["study", "speed", "--lengths", "1", "--speeds", "10", "--out", str(f), "--no-progress"]
        )
        == 2
    )
    assert "exists and is not a directory" in capsys.readouterr().err
