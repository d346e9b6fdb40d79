"""The parameter studies: CSV rows, resume, failures, parallel backends, findings, outputs."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from helpers import interruptible
from qcfmu.cli import app as cli
from qcfmu.core.parameters import ParameterError
from qcfmu.cosim.master import FmuError
from qcfmu.cosim.system import CAR_FMU, ROAD_FMU
from qcfmu.studies import cases as studies
from qcfmu.studies import executor as study_exec
from qcfmu.studies import findings, runner
from qcfmu.studies.grid import parse_grid
from qcfmu.studies.store import RowStore, read_rows

REQUIRED = (
    "length speed_kmh K_s C_s rms_a_h rms_a_b rms_a_s max_abs_z_h rms_tire_deflection "
    "max_abs_tire_deflection min_tire_force contact_lost_s"
).split()
NUMERIC_SKIP = {"comfort_h", "comfort_b"}


def speed_spec(speeds=(10.0, 30.0), lengths=(2.0, 1.0), **kw):
    return studies.make_spec("speed", lengths, speeds, **kw)


def damping_spec(dampings=(600.0, 1500.0), stiffnesses=(2500.0, 20000.0), **kw):
    return studies.make_spec("damping", (1.0,), (10.0,), stiffnesses, dampings, **kw)


def run(specs, out, validation=None, **kw):
    kw.setdefault("workers", 1)
    kw.setdefault("progress", False)
    side = (
        [studies.ValidationTask(str(Path(out) / "validation"), True, CAR_FMU, ROAD_FMU)]
        if validation
        else []
    )
    return runner.run(specs, out, side, **kw)


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """A 2x2 speed study and a 2x2 damping study, run in this process."""
    out = tmp_path_factory.mktemp("small")
    summary = run([speed_spec(), damping_spec()], out)
    return out, summary


# ------------------------------------------------------------------ grids


def test_parse_grid_forms_and_errors():
    chk = studies.check_speed_kmh
    assert parse_grid("5:40:1", "--speeds", chk) == tuple(float(v) for v in range(5, 41))
    assert parse_grid("0.5:1.5:0.25", "--x", float) == (0.5, 0.75, 1.0, 1.25, 1.5)
    assert parse_grid("3.7,2,1", "--lengths", float) == (3.7, 2.0, 1.0)
    assert parse_grid("10", "--speeds", chk) == (10.0,)
    with pytest.raises(ParameterError, match=r"--speeds.*speed = -5.0 km/h.*\(0, 360\] km/h"):
        parse_grid("-5:10:5", "--speeds", chk)
    with pytest.raises(ParameterError, match="--speeds '5:1:1'.*START <= STOP"):
        parse_grid("5:1:1", "--speeds", chk)
    with pytest.raises(ParameterError, match="--lengths 'abc' is not a grid"):
        parse_grid("abc", "--lengths", float)


def test_bad_input_is_one_line_exit_2(capsys, tmp_path):
    assert (
        cli.main(
            [
                "study",
                "damping",
                "--dampings",
                "500:3000:50",
                "--param",
                "C_s=10",
                "--out",
                str(tmp_path / "x"),
            ]
        )
        == 2
    )
    assert "grid variable of the damping study" in capsys.readouterr().err
    assert cli.main(["study", "speed", "--lengths", "1,-2", "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert "--lengths" in err and "length" in err and "allowed range" in err
    assert cli.main(["study", "speed", "--workers", "0", "--out", str(tmp_path / "z")]) == 2
    assert "--workers" in capsys.readouterr().err


# ------------------------------------------------------------------- rows


@pytest.mark.slow
def test_csv_columns_and_values(small):
    out, summary = small
    for name, n in (("speed", 4), ("damping", 4)):
        header, rows, dropped = read_rows(out / f"{name}.csv")
        assert dropped == 0 and len(rows) == n
        assert set(REQUIRED) <= set(header)
        assert {
            "rms_a_u",
            "max_abs_suspension_travel",
            "window_start",
            "window_end",
            "ref_rms_a_h",
            "ref_max_abs_z_h",
            "ref_max_abs_tire_deflection",
        } <= set(header)
        keys = [(r["length"], r["speed_kmh"], r["K_s"], r["C_s"]) for r in rows]
        assert keys == sorted(keys)  # rewritten sorted
        for r in rows:
            for c in header:
                if c not in NUMERIC_SKIP:
                    assert np.isfinite(r[c]), c
            assert r["window_start"] == pytest.approx(1.0 / (r["speed_kmh"] / 3.6))
            assert r["window_end"] == pytest.approx(
                (1.0 + r["length"]) / (r["speed_kmh"] / 3.6) + 3.0, abs=1.5e-3
            )
    assert summary.ok and summary.computed == {"speed": 4, "damping": 4}


def test_comfort_columns(small):
    out, _ = small
    header, rows, _ = read_rows(out / "speed.csv")
    assert {"aw_h", "vdv_h", "comfort_h"} <= set(header)
    for r in rows:
        assert 0 < r["aw_h"] < r["rms_a_h"] * 2 and r["vdv_h"] > 0 and r["comfort_h"]


def test_cosim_curves_lie_on_reference_curves(small):
    out, _ = small
    for name in ("speed", "damping"):
        _, rows, _ = read_rows(out / f"{name}.csv")
        for r in rows:
            for m in studies.GAP_METRICS:
                assert abs(r[m] - r[f"ref_{m}"]) <= 1e-4 * abs(r[f"ref_{m}"]), (m, r)
            assert r["max_rel_gap"] <= 1e-4


# ----------------------------------------------------------------- resume


def test_resume_recomputes_only_missing_rows(tmp_path, monkeypatch, count_cases):
    calls = count_cases()
    spec = speed_spec(speeds=(10.0, 20.0, 30.0), lengths=(1.0,))
    run([spec], tmp_path)
    assert len(calls) == 3
    csv = tmp_path / "speed.csv"
    before = read_rows(csv)[1]
    lines = csv.read_text().splitlines(keepends=True)
    # Drop the 20 km/h row and leave half a row at the end, as a killed writer would.
    csv.write_text(lines[0] + lines[1] + lines[3] + lines[2][: len(lines[2]) // 2])
    summary = run([spec], tmp_path)
    assert calls[3:] == [(1.0, 20.0, 20000.0, 1649.03)]  # only the missing case
    assert summary.reused["speed"] == 2 and summary.computed["speed"] == 1
    assert read_rows(csv)[1] == before  # bit for bit
    run([spec], tmp_path)
    assert len(calls) == 4  # all done: nothing runs


def test_resume_refuses_other_settings_unless_restart(tmp_path, monkeypatch, count_cases):
    calls = count_cases()
    run([speed_spec(speeds=(10.0,), lengths=(1.0,))], tmp_path)
    with pytest.raises(
        ValueError,
        match=r"other settings \(height_m: file has 0.1, this run "
        r"has 0.05\).*--restart",
    ):
        run([speed_spec(speeds=(10.0,), lengths=(1.0,), height=0.05)], tmp_path)
    s = run([speed_spec(speeds=(10.0,), lengths=(1.0,), height=0.05)], tmp_path, restart=True)
    assert s.computed["speed"] == 1 and len(calls) == 2
    assert json.loads((tmp_path / "speed.settings.json").read_text())["height_m"] == 0.05


@pytest.mark.slow
def test_interrupted_cli_run_keeps_rows_and_resumes(tmp_path, monkeypatch, count_cases):
    out = tmp_path / "run"
    args = [
        "study",
        "speed",
        "--lengths",
        "1",
        "--speeds",
        "5:12:1",
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "qcfmu", *args, "--workers", "2"],
        **interruptible(stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True),
    )
    csv = out / "speed.csv"
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None:
        if csv.exists() and len(read_rows(csv)[1]) >= 2:
            break
        time.sleep(0.05)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)  # Ctrl-C
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "rerun the same command to resume" in err
    kept = {r["speed_kmh"] for r in read_rows(csv)[1]}
    assert 2 <= len(kept) < 8
    calls = count_cases()
    assert cli.main([*args, "--workers", "1"]) == 0
    assert {k[1] for k in calls} == set(np.arange(5.0, 13.0)) - kept  # no recomputation
    assert len(read_rows(csv)[1]) == 8


def _descendants(pid):
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            continue
        out += [int(k) for k in kids]
        todo += [int(k) for k in kids]
    return out


def _running(pid):
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
@pytest.mark.slow
def test_sigkill_of_the_run_leaves_no_workers_behind(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "qcfmu",
            "study",
            "speed",
            "--lengths",
            "1",
            "--speeds",
            "5:12:1",
            "--out",
            str(out),
            "--no-progress",
            "--workers",
            "2",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    csv = out / "speed.csv"
    deadline = time.time() + 120
    while (
        time.time() < deadline and proc.poll() is None and not (csv.exists() and read_rows(csv)[1])
    ):
        time.sleep(0.05)
    family = _descendants(proc.pid)
    assert proc.poll() is None and len(family) >= 3  # forkserver, tracker, workers
    proc.kill()
    proc.wait(timeout=30)
    deadline = time.time() + 20
    while time.time() < deadline and any(_running(p) for p in family):
        time.sleep(0.1)
    assert not [p for p in family if _running(p)]


def _die_on_three(x):
    if x == 3:
        os._exit(7)  # the worker process dies, as if killed
    return x * x


@pytest.mark.slow
def test_killed_worker_loses_nothing_else():
    got = dict(study_exec.execute(_die_on_three, list(range(8)), workers=2))
    assert {k: v for k, v in got.items() if k != 3} == {k: k * k for k in range(8) if k != 3}
    assert isinstance(got[3], study_exec.WorkerDied)
    assert "died while running this task, 3 times" in got[3].message


def _die_once(arg):
    x, marker = arg
    if x == 3 and not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(7)  # killed once, e.g. from outside
    return x * x


@pytest.mark.slow
def test_case_of_a_worker_killed_once_is_rerun(tmp_path):
    marker = str(tmp_path / "died")
    got = dict(study_exec.execute(_die_once, [(x, marker) for x in range(6)], workers=2))
    assert {k[0]: v for k, v in got.items()} == {x: x * x for x in range(6)}
    assert os.path.exists(marker)


# --------------------------------------------------------------- failures


@pytest.mark.slow
def test_failed_case_is_reported_and_others_complete(tmp_path, monkeypatch, capsys):
    real = studies.simulate_case

    def flaky(case):
        if case.speed_kmh == 20.0:
            raise FmuError("car", "fmi2DoStep(t=0.5, h=0.001)", 3, ["state is not finite"])
        return real(case)

    monkeypatch.setattr(studies, "simulate_case", flaky)
    code = cli.main(
        [
            "study",
            "speed",
            "--lengths",
            "1",
            "--speeds",
            "10,20,30",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(tmp_path),
        ]
    )
    assert code == 1
    err = capsys.readouterr().err
    assert "case failed: speed L=1 m, v=20 km/h" in err and "state is not finite" in err
    failures = json.loads((tmp_path / "speed.failures.json").read_text())
    assert len(failures) == 1
    f = failures[0]
    assert (f["length"], f["speed_kmh"], f["K_s"], f["C_s"]) == (1.0, 20.0, 20000.0, 1649.03)
    assert f["type"] == "FmuError" and f["messages"] == ["state is not finite"]
    assert "fmi2DoStep" in f["error"]
    assert sorted(r["speed_kmh"] for r in read_rows(tmp_path / "speed.csv")[1]) == [10.0, 30.0]
    monkeypatch.setattr(studies, "simulate_case", real)  # rerun: the failed case
    s = run([speed_spec(speeds=(10.0, 20.0, 30.0), lengths=(1.0,))], tmp_path)
    assert s.computed["speed"] == 1 and s.ok
    assert not (tmp_path / "speed.failures.json").exists()


# ---------------------------------------------------------------- backends


def _numeric(rows):
    return [{k: v for k, v in r.items() if k not in NUMERIC_SKIP} for r in rows]


@pytest.mark.slow
def test_process_pool_and_dask_local_cluster_equal_serial(tmp_path):
    pytest.importorskip("distributed")
    specs = [
        speed_spec(speeds=(10.0, 30.0), lengths=(1.0,)),
        damping_spec(dampings=(1500.0,), stiffnesses=(2500.0,)),
    ]
    ser = run(specs, tmp_path / "serial")
    serial = {n: _numeric(ser.stores[n].sorted_rows()) for n in ("speed", "damping")}
    pool = run(specs, tmp_path / "pool", workers=2)
    dask = run(specs, tmp_path / "dask", workers=2, scheduler="local")
    for got in (pool, dask):
        for n in serial:
            rows = _numeric(got.stores[n].sorted_rows())
            assert len(rows) == len(serial[n])
            for a, b in zip(rows, serial[n]):
                for k in a:
                    assert a[k] == b[k] or abs(a[k] - b[k]) <= 1e-12 * abs(b[k]), (n, k)
    assert "dask" in dask.backend and pool.backend == "process pool"


# ---------------------------------------------------------------- findings


def _speed_curves(f):
    v = np.arange(5.0, 41.0)
    return {L: (v, f(v, L)) for L in (3.7, 2.0, 1.0)}


def test_finding1_decision():
    levels_off = _speed_curves(lambda v, L: np.tanh(v / (4 * L)))
    assert findings.finding1(levels_off).shown
    rise_fall = _speed_curves(lambda v, L: np.tanh(v / (4 * L)) - 0.01 * v)
    assert findings.finding1(rise_fall).shown
    keeps_rising = _speed_curves(lambda v, L: v / L)
    f = findings.finding1(keeps_rising)
    assert not f.shown and "ratio 1" in f.numbers[0]
    falls = _speed_curves(lambda v, L: 50 - v)
    assert not findings.finding1(falls).shown


def test_finding2_decision():
    assert findings.finding2(_speed_curves(lambda v, L: v / L)).shown
    widest_sharpest = _speed_curves(lambda v, L: v * L)
    f = findings.finding2(widest_sharpest)
    assert not f.shown and "largest rise: L=3.7 m" in f.numbers[-1]
    improves = _speed_curves(lambda v, L: 1 / (v * L))
    assert not findings.finding2(improves).shown


def test_finding3_decision():
    peaks = _speed_curves(lambda v, L: np.exp(-(((v - 8 - 3 * L) / 10) ** 2)) / L)
    assert findings.finding3(peaks).shown
    wide_high = _speed_curves(lambda v, L: np.exp(-(((v - 15) / 10) ** 2)) * L)
    f = findings.finding3(wide_high)
    assert not f.shown and f.numbers[-1].endswith("not ordered")
    monotone = _speed_curves(lambda v, L: v / L)
    assert not findings.finding3(monotone).shown


def _damping_curves(f):
    c = np.arange(500.0, 3001.0, 50.0)
    return {k: (c, f(c, k)) for k in (2500.0, 10000.0, 20000.0)}


def test_finding4_decision():
    ok = _damping_curves(lambda c, k: k / 1e4 * (1 + ((c - 1500) / 1500) ** 2))
    assert findings.finding4(ok).shown
    min_at_ends = _damping_curves(lambda c, k: k / 1e4 * (1 + c / 3000))
    assert not findings.finding4(min_at_ends).shown
    min_off = _damping_curves(lambda c, k: k / 1e4 * (1 + ((c - 2400) / 1500) ** 2))
    assert not findings.finding4(min_off).shown
    soft_not_lowest = _damping_curves(
        lambda c, k: (1 + ((c - 1500) / 1500) ** 2) * (3 if k == 2500 else k / 1e4)
    )
    f = findings.finding4(soft_not_lowest)
    assert not f.shown and "at 0/51" in " ".join(f.numbers)


def test_finding5_decision():
    knee = _damping_curves(lambda c, k: k * (1 + 0.4 * np.exp(-(c - 500) / 300)))
    assert findings.finding5(knee).shown
    rising = _damping_curves(lambda c, k: k * (1 + c / 3000))
    assert not findings.finding5(rising).shown
    steady_fall = _damping_curves(lambda c, k: k * (2 - c / 3000))
    f = findings.finding5(steady_fall)
    assert not f.shown and "x the fall" in f.numbers[0]
    # plain words: no "inf x drop" for a curve that rises, no negative "excess"
    text = " ".join(findings.finding5(rising).numbers)
    assert "inf" not in text and "rises by" in text and "while it should have fallen" in text
    f4 = " ".join(findings.finding4(_damping_curves(lambda c, k: k * (1 + c / 3000))).numbers)
    assert "excess" not in f4 and ("lower everywhere" in f4 or "higher where" in f4)
    mixed = dict(knee)
    mixed[2500.0] = rising[2500.0]
    f = findings.finding5(mixed)
    assert not f.shown and f.note.startswith("holds for K_s = 10000 N/m, K_s = 20000 N/m")


# ------------------------------------------------------------------ outputs


@pytest.mark.slow
def test_figures_written(small, tmp_path):
    from qcfmu.studies.figures import study_figures

    out, summary = small
    paths = []
    for name in ("speed", "damping"):
        paths += study_figures(
            name,
            summary.stores[name].sorted_rows(),
            tmp_path,
            note="note",
            static_deflection=0.0209,
        )
    assert [p.name for p in paths] == [f"fig{n:02d}.png" for n in range(6, 12)]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000


@pytest.mark.slow
def test_paper_writes_report_figures_and_csvs(tmp_path, capsys, monkeypatch):
    from qcfmu.studies import roughness

    # the quick roughness grid of the report, smaller: classes A-E at one speed and seed
    monkeypatch.setattr(roughness, "QUICK", {"speeds_kmh": (60.0,), "seeds": (0,)})
    out = tmp_path / "paper"
    code = cli.main(
        [
            "paper",
            "--lengths",
            "2,1",
            "--speeds",
            "10,30",
            "--dampings",
            "600,2400",
            "--stiffnesses",
            "2500,20000",
            "--other-dampings",
            "600,2400",
            "--validation",
            "none",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    names = {p.name for p in out.iterdir()}
    assert {"speed.csv", "damping.csv", "report.md", "roughness"} | {
        f"fig{n:02d}.png" for n in range(6, 12)
    } <= names
    text = (out / "report.md").read_text()
    for needle in (
        "## Settings",
        "## Metric averaging window",
        "## Validation",
        "### Finding 1",
        "### Finding 5",
        "![fig06](fig06.png)",
        "![fig11](fig11.png)",
        "window",
        "### Finding 8",
        "## Where the wheel leaves the road",
        "static deflection",
        "## What the damping study's springs mean for a car",
        "## Semi-active and active suspension against the passive one",
    ):
        assert needle in text, needle
    # findings 1-3 once, 4-8 on each of the damping study's 3 bump lengths (1, 3.7, 2 m)
    verdicts = sum(text.count(f"**{v}**") for v in ("shown", "not shown", "not decided"))
    assert verdicts == 3 + 5 * 3
    assert "| # | finding | figure | L = 3.7 m | L = 2 m | L = 1 m |" in text
    assert "aw_h" in text and "Wk" in text
    # the roughness study: its own section, figure and files, run on the same executor
    for needle in (
        "## ISO 8608 random roads: the study the paper did not do",
        "![ISO 8608 roughness study](roughness/roughness.png)",
        "### Ride comfort and road holding on ISO 8608 random roads",
        "5 co-simulations through the FMUs: classes A, B, C, D, E x 1 speeds",
        "`roughness/roughness.csv` (5 rows)",
    ):
        assert needle in text, needle
    # the time of each section (tests/studies/test_sections.py): these three ran
    for section in ("roughness", "control", "optimisation"):
        assert re.search(rf"^\| {section} \| [0-9.]+ \| [0-9.]+ \|$", text, re.M), section
    rows = read_rows(out / "roughness" / "roughness.csv")[1]
    assert [r["roughness"] for r in rows] == [1, 2, 3, 4, 5]
    assert all(r["speed_kmh"] == 60.0 and r["seed"] == 0 for r in rows)
    for f in ("roughness_summary.csv", "roughness.png", "roughness.md", "roughness.settings.json"):
        assert (out / "roughness" / f).is_file(), f


def test_paper_without_roughness(tmp_path, capsys):
    out = tmp_path / "paper"
    code = cli.main(
        [
            "paper",
            "--lengths",
            "1",
            "--speeds",
            "10",
            "--dampings",
            "600",
            "--stiffnesses",
            "2500",
            "--damping-other-lengths",
            "none",
            "--validation",
            "none",
            "--roughness",
            "none",
            "--optimize",
            "none",
            "--control",
            "none",
            "--workers",
            "1",
            "--no-progress",
            "--out",
            str(out),
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert not (out / "roughness").exists() and not (out / "control").exists()
    assert "ISO 8608" not in (out / "report.md").read_text()


def test_report_validation_section(small, tmp_path):
    import dataclasses

    from qcfmu.studies.report import bump_report

    class FakeValidation:
        passed = True
        results = [object()] * 3
        files = [str(tmp_path / "validation" / "validation_convergence.png")]

        def text(self):
            return "PASSED"

    out, summary = small
    checked = dataclasses.replace(summary, side={"validation": FakeValidation()})
    text = bump_report(tmp_path, [speed_spec(), damping_spec()], checked)
    assert "on 3 cases: **PASSED**" in text
    assert "![validation_convergence](validation/validation_convergence.png)" in text


def test_store_roundtrip_is_exact(tmp_path):
    cols = ["length", "speed_kmh", "K_s", "C_s", "x", "contact_lost", "comfort_h"]
    s = RowStore(tmp_path, "t", cols, {"a": 1})
    row = {
        "length": 1.0,
        "speed_kmh": 10.0,
        "K_s": 2.0,
        "C_s": 3.0,
        "x": 0.1 + 0.2,
        "contact_lost": 1,
        "comfort_h": "a little uncomfortable / fairly uncomfortable",
    }
    s.append(row)
    s.finalize()
    assert read_rows(tmp_path / "t.csv")[1] == [row]
    assert (1.0, 10.0, 2.0, 3.0) in RowStore(tmp_path, "t", cols, {"a": 1})
    with pytest.raises(ValueError, match="a: file has 1, this run has 2"):
        RowStore(tmp_path, "t", cols, {"a": 2})


def test_validation_error_is_reported_not_raised(tmp_path, monkeypatch):
    from qcfmu import validate

    def broken(*a, **kw):
        raise FmuError("road", "fmi2DoStep", 3, ["bad road"])

    monkeypatch.setattr(validate, "validate_case", broken)
    monkeypatch.setattr(validate, "validate_closed_loop", broken)
    s = run([speed_spec(speeds=(10.0,), lengths=(1.0,))], tmp_path, validation="quick")
    assert s.computed["speed"] == 1 and not s.ok
    assert "bad road" in s.validation.text() and s.validation.passed is False


def test_a_narrower_rerun_reports_and_plots_only_its_own_grid(tmp_path, monkeypatch, capsys):
    from qcfmu.studies import figures

    base = [
        "study",
        "speed",
        "--lengths",
        "1",
        "--workers",
        "1",
        "--no-progress",
        "--out",
        str(tmp_path),
    ]
    assert cli.main([*base, "--speeds", "10,20"]) == 0
    plotted = []
    real = figures.study_figures

    def spy(study, rows, *a, **kw):
        plotted.append(sorted(r["speed_kmh"] for r in rows))
        return real(study, rows, *a, **kw)

    monkeypatch.setattr(figures, "study_figures", spy)
    capsys.readouterr()
    assert cli.main([*base, "--speeds", "10"]) == 0
    out = capsys.readouterr().out
    assert plotted == [[10.0]]
    assert "speed: 1 rows" in out and "1 more row(s) of other grids kept in the file" in out
    assert len(read_rows(tmp_path / "speed.csv")[1]) == 2  # the store keeps both
    import json

    settings = json.loads((tmp_path / "speed.settings.json").read_text())
    assert settings["units"]["rms_a_h"] == "m/s2" and settings["units"]["speed_kmh"] == "km/h"
    assert settings["text_columns"] == ["comfort_h", "comfort_b"]
