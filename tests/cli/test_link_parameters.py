"""``--param`` sets the piecewise-linear links' parameters in every command that runs the car:
each short run below turns the bump stops on with a 10 mm compression clearance, and the
command's record (CSV sidecar or study settings) and its rows show that the run used them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from qcfmu.cli import app as cli
from qcfmu.core.parameters import ON
from qcfmu.results import read_csv, read_sidecar

CLEARANCE = 0.01  # m: the compression stop is met at 10 km/h on the city bump (default 0.07)
LINKS = ["--param", "bump_stops=on", "--param", f"stop_clearance_compression={CLEARANCE}"]
QUIET = " --workers 1 --no-progress"
BUMP = " --speeds 10 --lengths 1"
DAMPING = " --dampings 1000 --stiffnesses 20000"
NOTHING_ELSE = " --validation none --roughness none --control none --optimize none"

#: command line (before the links' options), settings file, the key of its car parameters,
#: the CSV of its rows (None: no stop metric in it).
COMMANDS = {
    "simulate": ("simulate --stop-time 1", "run.csv", None, "run.csv"),
    "reference": ("reference --stop-time 1", "run.csv", None, "run.csv"),
    "study speed": (
        "study speed" + BUMP + QUIET,
        "speed.settings.json",
        "car_parameters",
        "speed.csv",
    ),
    "study damping": (
        "study damping --other-lengths none" + DAMPING + QUIET,
        "damping.settings.json",
        "car_parameters",
        "damping.csv",
    ),
    "study hardware": (
        "study hardware" + BUMP + QUIET,
        "hardware/speed.settings.json",
        "car_parameters",
        "hardware/speed.csv",
    ),
    "study roughness": (
        "study roughness --speeds 30 --classes D --seeds 0 --duration 2 --warmup 0.5" + QUIET,
        "roughness.settings.json",
        "car_parameters",
        "roughness.csv",
    ),
    "study control": (
        "study control --roads 1 --seeds 0 --dampings 1000" + QUIET,
        "control.settings.json",
        "car",
        None,
    ),
    "seat": (
        "seat --classes C --seeds 0" + QUIET,
        "seat_runs.settings.json",
        "car_parameters",
        None,
    ),
    "optimize": (
        "optimize --var K_s=10000:30000 --pop 4 --generations 1 --engine fmpy --allow-liftoff"
        + QUIET,
        "evaluations.settings.json",
        "car_parameters",
        None,
    ),
    "paper": (
        "paper --damping-other-lengths none" + BUMP + DAMPING + NOTHING_ELSE + QUIET,
        "speed.settings.json",
        "car_parameters",
        "speed.csv",
    ),
}


@pytest.mark.parametrize("command", list(COMMANDS))
def test_link_parameters_reach_the_run(command, tmp_path, capsys):
    argv, settings, key, rows = COMMANDS[command]
    target = tmp_path / ("run.csv" if key is None else "out")
    links = LINKS[2:] if command == "study hardware" else LINKS  # it turns the stops on itself
    status = cli.main([*argv.split(), *links, "--out", str(target)])
    assert status == 0 or command == "seat"  # seat: the FRF is linearised, its check may fail
    if command == "seat":
        assert "note: its FRF side linearises the car about rest" in capsys.readouterr().err
    if key is None:  # a run's CSV: its sidecar holds the car's parameters
        car = read_sidecar(target)["car_parameters"]
        stop_force = read_csv(target)["stop_force"]
        assert stop_force.max() > 0.0  # the compression stop pushed
    else:
        car = json.loads((target / settings).read_text())[key]
    assert car["bump_stops"] == ON and car["stop_clearance_compression"] == CLEARANCE
    if rows is not None and key is not None:
        table = read_csv(target / rows)
        assert np.all(table["stop_contact_s"] > 0.0)  # the 10 mm clearance was met
