"""The measured roads on the command line: docs/roads.md's example, run as written, and errors."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np

from helpers import assert_cli_error
from qcfmu.core.road import RoadSpec
from qcfmu.results import read_csv

ROADS_MD = Path(__file__).resolve().parents[2] / "docs" / "roads.md"
QCFMU = [sys.executable, "-m", "qcfmu"]


def refused(*args: str, needle: str) -> None:
    """``qcfmu ARGS`` exits with status 2 and one error line holding ``needle``."""
    done = subprocess.run([*QCFMU, *args], capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert_cli_error(done.stderr, needle, done.stdout)


def documented_commands() -> list[list[str]]:
    block = re.search(
        r"<!-- example:start -->\n```bash\n(.*?)```\n<!-- example:end -->",
        ROADS_MD.read_text(),
        re.S,
    )
    assert block, "docs/roads.md lacks its example block"
    return [shlex.split(line) for line in block.group(1).splitlines() if line.strip()]


def test_the_documented_export_and_read_back_runs_as_written(tmp_path):
    commands = documented_commands()
    assert [c[:2] for c in commands] == [
        ["qcfmu", "export-profile"],
        ["qcfmu", "simulate"],
        ["qcfmu", "simulate"],
        ["qcfmu", "road-fmu"],
        ["qcfmu", "simulate"],
    ]
    for words in commands:
        done = subprocess.run([*QCFMU, *words[1:]], cwd=tmp_path, capture_output=True, text=True)
        assert done.returncode == 0, (words, done.stderr)
    header = (tmp_path / "road.csv").read_text().splitlines()[0]
    assert header == "distance,elevation"
    measured, fmu, iso = (read_csv(tmp_path / n) for n in ("measured.csv", "fmu.csv", "iso.csv"))
    for name in ("z_h", "z_s", "z_u", "z_y", "a_h"):  # the road FMU: the same run, bit for bit
        assert np.array_equal(measured[name], fmu[name]), name
    # the 5 cm samples joined by chords follow the random road they were taken from
    t = iso["time"]
    z_h = np.interp(t, measured["time"], measured["z_h"])
    assert np.max(np.abs(z_h - iso["z_h"])) < 0.05 * np.max(np.abs(iso["z_h"]))
    assert np.max(np.abs(iso["z_h"])) > 1e-3


def test_export_profile_refuses_a_road_without_an_end_and_a_bad_spacing(tmp_path):
    out = str(tmp_path / "p.csv")
    refused("export-profile", "--road", "step", "--out", out, needle="the step has no end")
    refused(
        *("export-profile", "--road", "bump", "--spacing", "0", "--out", out),
        needle="spacing = 0.0 m is outside its allowed range",
    )
    refused(
        *("export-profile", "--road", "bump", "--spacing", "2", "--out", out),
        needle="(0, length = 1] m",
    )
    assert not (tmp_path / "p.csv").exists()


def test_a_bad_profile_file_is_one_line_naming_file_and_line(tmp_path):
    bad = tmp_path / "road.csv"
    bad.write_text("distance,elevation\n0,0\n1,0.1\n1,0.2\n")
    out = str(tmp_path / "s.csv")
    refused(
        *("simulate", "--road", "profile", "--profile", str(bad), "--out", out),
        needle=f"profile file {bad}: line 4: distance 1.0 m repeats",
    )
    refused("reference", "--road", "profile", "--out", out, needle="needs a profile file")
    refused(
        *("reference", "--road", "bump", "--profile", str(bad), "--out", out),
        needle="applies to the measured profile",
    )


README = ROADS_MD.parents[1] / "README.md"


def test_the_readme_drives_the_car_over_a_measured_road_as_it_says(measured_csv, tmp_path):
    """README's "Your measured road": its command runs on a profile CSV, the road-fmu line
    builds the FMU, and the obstacles' dimensions it quotes are RoadSpec's."""
    text = README.read_text()
    part = text[text.index("**Your measured road**") :]
    part = part[: part.index("\n\n", part.index("Standard obstacles"))]
    (command,) = re.search(r"```bash\n(.*?)\n```", part, re.S).group(1).splitlines()
    words = shlex.split(command)
    assert words[:2] == ["qcfmu", "simulate"] and "my_road.csv" in words
    (tmp_path / "my_road.csv").write_bytes(measured_csv.read_bytes())
    done = subprocess.run([*QCFMU, *words[1:]], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    run = read_csv(tmp_path / words[words.index("--out") + 1])
    assert np.max(np.abs(run["z_y"])) > 1e-3  # the wheel met the road
    build = shlex.split(re.search(r"`(qcfmu road-fmu [^`]+)`", part).group(1))
    done = subprocess.run([*QCFMU, *build[1:]], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / build[build.index("--out") + 1]).is_file()
    hump = re.search(r"`--road hump` \(round-top, ([\d.]+) m x ([\d.]+) mm\)", part)
    assert hump, part
    spec = RoadSpec(profile="hump")
    assert (float(hump[1]), float(hump[2]) / 1000) == (spec.length, spec.height)
    for name in ("table", "cushion"):
        assert f"`--road {name}`" in part and RoadSpec(profile=name).height == spec.height
