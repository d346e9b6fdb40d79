"""qcfmu optimize: inputs, engineering figures, the front, resume, the CLI, the grid check."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from qcfmu.cli.app import main
from qcfmu.core.parameters import UNILATERAL, ParameterError
from qcfmu.studies import optimize as opt
from qcfmu.studies.optimize_report import where_is
from qcfmu.studies.runner import Engine
from qcfmu.studies.store import read_rows

# ------------------------------------------------------------------ inputs


def test_parse_variable():
    v = opt.parse_variable("K_s=5000:40000")
    assert (v.name, v.lo, v.hi, v.unit) == ("K_s", 5000.0, 40000.0, "N/m")
    with pytest.raises(ParameterError, match="did you mean K_s"):
        opt.parse_variable("k_s=1:2")
    with pytest.raises(ParameterError, match="empty"):
        opt.parse_variable("C_s=3000:3000")
    with pytest.raises(ParameterError, match="outside its allowed range"):
        opt.parse_variable("M_s=-1:10")
    with pytest.raises(ParameterError, match="NAME=LO:HI"):
        opt.parse_variable("K_s=5000")
    v = opt.parse_variable("c_sky=0:8000")
    assert (v.unit, v.of_controller, v.log) == ("N.s/m", True, False)
    v = opt.parse_variable("w_road=1e9:1e13:log")
    assert v.log and v.search_bounds == (9.0, 13.0) and v.value(11.0) == pytest.approx(1e11)
    with pytest.raises(ParameterError, match="LO > 0"):
        opt.parse_variable("c_sky=0:8000:log")
    with pytest.raises(ParameterError, match="a choice .* --param tire_contact"):
        opt.parse_variable("tire_contact=1:2")
    with pytest.raises(ParameterError, match="did you mean c_sky"):
        opt.parse_variable("c_skyy=0:1")


def test_parse_objectives_and_constraints():
    assert opt.parse_objectives("rms_a_h,aw_h") == ("rms_a_h", "aw_h")
    with pytest.raises(ParameterError, match="larger is better"):
        opt.parse_objectives("min_tire_force")
    with pytest.raises(ParameterError, match="unknown objective"):
        opt.parse_objectives("comfort")
    c = opt.parse_constraint("f_body>=0.9")
    assert (c.name, c.upper, c.bound) == ("f_body", False, 0.9)
    assert c.g(1.0) < 0 < c.g(0.8)
    c = opt.parse_constraint("max_abs_suspension_travel <= 0.1")
    assert c.upper and c.g(0.05) < 0 < c.g(0.2)
    with pytest.raises(ParameterError, match="unknown metric"):
        opt.parse_constraint("travel<=0.1")
    with pytest.raises(ParameterError, match="NAME<=VALUE"):
        opt.parse_constraint("f_body=1")


def test_setup_refuses_a_variable_that_is_also_fixed():
    with pytest.raises(ParameterError, match="--param K_s is a design variable"):
        opt.Setup(opt.default_variables(), params={"K_s": 1000.0})


def test_the_default_problem():
    """What an engineer accepts: car-like constraints, seat damping down to 50 N.s/m, the
    unilateral tire on the city bump at 10 km/h and a seeded class C road at 60 km/h."""
    s = opt.Setup(opt.default_variables())
    assert s.constraint_labels == ["f_body>=1", "static_deflection<=0.25"]
    assert s.params["tire_contact"] == UNILATERAL
    bounds = {v.name: (v.lo, v.hi) for v in s.variables}
    assert bounds["C_c"][0] <= 50.0 and set(bounds) == {"K_s", "C_s", "K_c", "C_c"}
    bump, road = s.cases
    assert (bump.road.profile, bump.road.speed_kmh, bump.road.height) == (
        "bump",
        pytest.approx(10.0),
        0.1,
    )
    assert (road.road.profile, road.road.roughness, road.road.seed) == ("iso8608", 3, 0)
    assert road.road.speed_kmh == pytest.approx(60.0)
    assert road.stop_time == road.road.t_leave and road.window[0] == road.road.t_enter + 2.0
    assert s.objectives == ("aw_h", "rms_wheel_load_variation", "max_abs_suspension_travel")


def test_default_constraints_are_changed_or_dropped():
    labels = lambda cs: [c.label for c in cs]  # noqa: E731
    assert labels(opt.constraints_with_defaults()) == ["f_body>=1", "static_deflection<=0.25"]
    assert labels(opt.constraints_with_defaults(["f_body>=0.8"])) == [
        "static_deflection<=0.25",
        "f_body>=0.8",
    ]
    assert labels(opt.constraints_with_defaults(["f_body<=1.5"])) == [
        "f_body>=1",
        "static_deflection<=0.25",
        "f_body<=1.5",
    ]
    assert labels(opt.constraints_with_defaults((), ["f_body"])) == ["static_deflection<=0.25"]
    assert labels(opt.constraints_with_defaults(["contact_lost_s<=0"], ["all"])) == [
        "contact_lost_s<=0"
    ]
    with pytest.raises(ParameterError, match="not a default constraint"):
        opt.constraints_with_defaults((), ["travel"])


def test_controller_gains_are_the_variables():
    s = opt.Setup(opt.default_variables("lqr-active"), controller="lqr-active")
    assert s.names == ["w_body", "w_occupant", "w_road", "w_travel"]
    assert all(v.log for v in s.variables)
    (x,) = s.values([[v.search_bounds[0] for v in s.variables]])
    assert x == pytest.approx(tuple(s.lower), rel=1e-12)
    assert s.control(x)["w_road"] == pytest.approx(1e9) and s.control(x)["law"] == 7
    semi = opt.Setup(opt.default_variables("skyhook-semi"), controller="skyhook-semi")
    assert semi.params["C_s"] == 0.0  # the controlled damper is the whole damper
    with pytest.raises(ParameterError, match="skyhook-active does not read c_gnd"):
        opt.Setup([opt.Variable("c_gnd", 0, 1000)], controller="skyhook-active")
    with pytest.raises(ParameterError, match="needs --controller LAW"):
        opt.Setup([opt.Variable("c_sky", 0, 1000)])
    with pytest.raises(ParameterError, match="no gains"):
        opt.Setup(opt.default_variables(), controller="passive")
    with pytest.raises(ParameterError, match="c_min .* above c_max"):
        opt.Setup([opt.Variable("c_min", 0, 5000)], controller="skyhook-semi")


def test_cases_file(tmp_path):
    f = tmp_path / "cases.json"
    f.write_text(
        json.dumps(
            {
                "aggregate": "worst",
                "cases": [
                    {"road": "bump", "height": 0.05, "length": 2, "speed_kmh": 20},
                    {
                        "road": "iso8608",
                        "roughness": "C",
                        "length": 50,
                        "speed_kmh": 60,
                        "seeds": [0, 1],
                        "warmup": 1.5,
                    },
                ],
            }
        )
    )
    cases, agg = opt.read_cases_file(f)
    assert agg == "worst"
    assert [c.name for c in cases] == ["bump_20kmh", "iso8608_60kmh_seed0", "iso8608_60kmh_seed1"]
    assert cases[0].road.height == 0.05 and cases[0].warmup == 0.0
    assert cases[2].road.seed == 1 and cases[2].warmup == 1.5
    assert cases[2].window == (cases[2].road.t_enter + 1.5, cases[2].road.t_leave)
    f.write_text(json.dumps({"cases": [{"road": "bump", "speed": 10}]}))
    with pytest.raises(ParameterError, match="unknown key 'speed'"):
        opt.read_cases_file(f)
    f.write_text(json.dumps({"cases": [{"speed_kmh": 40, "liftoff": "allowed"}]}))
    with pytest.raises(ParameterError, match="lift-off is physics now"):
        opt.read_cases_file(f)
    f.write_text(json.dumps({"cases": [{"road": "iso8608", "length": 20, "speed_kmh": 60}]}))
    with pytest.raises(ParameterError, match="warmup = 2.0 s is outside its allowed range"):
        opt.read_cases_file(f)


def test_figure_axes_are_the_metrics_meanings_with_units():
    from qcfmu.studies.optimize_report import axis_label

    words = {o: axis_label(o).replace("\n", " ") for o in opt.DEFAULT_OBJECTIVES}
    assert words["aw_h"] == "ISO 2631-1 Wk-weighted RMS head acceleration [m/s²]"
    assert words["max_abs_suspension_travel"].startswith("largest suspension travel")
    assert words["rms_wheel_load_variation"].endswith("[-]")  # a ratio
    assert not any(o in text for o, text in words.items())  # no raw identifier
    assert axis_label("f_body").replace("\n", " ").endswith("[Hz]")


def test_pareto_figure_axes_are_words_with_units(tmp_path, monkeypatch):
    """pareto.png: every axis says what it shows and its unit, no raw metric name."""
    from qcfmu.studies import optimize_report as report

    res = opt.optimize(_small(generations=1), tmp_path / "o", workers=1, progress=False)
    figures = []
    monkeypatch.setattr(report, "save", lambda fig, path: figures.append(fig) or path)
    report.pareto_figure(res, tmp_path / "pareto.png")
    labels = {ax.get_xlabel().replace("\n", " ") for ax in figures[0].axes} | {
        ax.get_ylabel().replace("\n", " ") for ax in figures[0].axes
    }
    labels.discard("evaluation")
    assert labels == {report.axis_label(o).replace("\n", " ") for o in opt.DEFAULT_OBJECTIVES}
    assert all(label.endswith(("[m/s²]", "[m]", "[-]")) for label in labels), labels
    assert not any(o in label for o in opt.DEFAULT_OBJECTIVES for label in labels)


# --------------------------------------------------------------- the front


def test_nondominated_knee_and_where():
    F = np.array([[1, 5], [2, 2], [5, 1], [3, 3], [2, 2]], dtype=float)
    assert sorted(opt.nondominated(F).tolist()) == [0, 1, 2]
    rows = [{"a": a, "b": b, "feasible": 1} for a, b in F]
    front = opt.pareto_front(rows, ("a", "b"))
    assert [(r["a"], r["b"]) for r in front] == [(1, 5), (2, 2), (5, 1)]
    assert (opt.knee_point(front, ("a", "b"))["a"]) == 2
    assert where_is({"a": 2, "b": 2, "feasible": 1}, front, ("a", "b"))[0] == "on"
    assert where_is({"a": 2.2, "b": 2.2, "feasible": 1}, front, ("a", "b"))[0] == "near"
    assert where_is({"a": 4, "b": 4, "feasible": 1}, front, ("a", "b"))[0] == "far"
    # a hypervolume that can fail: the front beats a dominated point set
    ideal, nadir = np.array([1.0, 1.0]), np.array([5.0, 5.0])
    assert opt.hypervolume(F[:3], ideal, nadir) > opt.hypervolume(F[3:4], ideal, nadir) > 0


# -------------------------------------------------------- runs and resume


def _small(**kw):
    base = dict(
        engine="reference",
        pop_size=6,
        generations=3,
        seed=7,
        cases=[opt.bump_case(40.0)],
        constraints=[],
        params={"tire_contact": "linear"},
    )
    base.update(kw)
    return opt.Setup([opt.Variable("K_s", 2500, 40000), opt.Variable("C_s", 500, 4000)], **base)


def test_interrupted_run_continues_to_the_same_result(tmp_path, monkeypatch):
    ref = opt.optimize(_small(), tmp_path / "a", workers=1, progress=False)
    calls = {"n": 0}
    real = opt.evaluate_design

    def flaky(task):
        calls["n"] += 1
        if calls["n"] == 11:  # in the second generation
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(opt, "evaluate_design", flaky)
    with pytest.raises(KeyboardInterrupt):
        opt.optimize(_small(), tmp_path / "b", workers=1, progress=False)
    monkeypatch.setattr(opt, "evaluate_design", real)
    again = opt.optimize(_small(), tmp_path / "b", workers=1, progress=False)
    assert again.resumed_generations == 1 and again.reused_evaluations >= 2
    key = [("K_s", "C_s", *opt.DEFAULT_OBJECTIVES)]
    rows = lambda res: sorted(tuple(r[k] for k in key[0]) for r in res.rows)  # noqa: E731
    assert rows(again) == rows(ref)
    assert len(ref.rows) == 18
    # other settings: refused, not mixed
    with pytest.raises(ValueError, match="other settings"):
        opt.optimize(_small(seed=8), tmp_path / "b", workers=1, progress=False)


def test_cli_bad_inputs_are_one_line_errors(capsys):
    for argv, what in (
        (["--var", "K_x=1:2"], "unknown car parameter 'K_x'"),
        (["--var", "K_s=40000:5000"], "bound range is empty"),
        (["--objectives", "nope"], "unknown objective"),
        (["--constraint", "f_body<1"], "NAME<=VALUE"),
        (["--allow-liftoff"], "lift-off is physics now"),
        (["--drop-constraint", "travel"], "not a default constraint"),
        (["--var", "c_sky=0:100"], "needs --controller LAW"),
    ):
        assert main(["optimize", "--out", "unused", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and what in err, err


def _small_run(out, *argv) -> int:
    """``qcfmu optimize`` into ``out`` with a budget of 4 x 1 in this process."""
    small = ["--pop", "4", "--generations", "1", "--workers", "1", "--no-progress"]
    return main(["optimize", "--out", str(out), *small, *argv])


def test_cli_constraint_nothing_meets(tmp_path, capsys):
    out = tmp_path / "o"
    code = _small_run(
        out,
        "--engine",
        "reference",
        "--speed-kmh",
        "10",
        "--constraint",
        "max_abs_suspension_travel<=0.001",
    )
    assert code == 1
    assert "no design met the constraints" in capsys.readouterr().out
    report = (out / "report.md").read_text()
    assert "No design met the constraints" in report
    assert (out / "pareto.csv").read_text().count("\n") == 1  # header only


def test_the_default_problem_through_the_fmus_meets_its_constraints(tmp_path, capsys):
    """``qcfmu optimize`` with the default problem (a small budget): exit 0, and every front
    design has a body mode of at least 1 Hz and at most 0.25 m of static deflection."""
    from qcfmu.reference import body_frequency, static_deflection

    out = tmp_path / "o"
    # seed 3: the first population has a spring of 10075 N/m (0.87 Hz, 0.30 m), softer and
    # better in comfort than the front, which only the constraints keep off it
    argv = ["optimize", "--out", str(out), "--pop", "6", "--generations", "2", "--seed", "3"]
    code = main([*argv, "--workers", "1", "--no-progress"])
    assert code == 0, capsys.readouterr().err
    for f in (
        "evaluations.csv",
        "pareto.csv",
        "pareto.png",
        "parallel.png",
        "knee.png",
        "report.md",
        "checkpoint.pkl",
    ):
        assert (out / f).is_file(), f
    _, front, _ = read_rows(out / "pareto.csv")
    assert front and sum(r["knee"] for r in front) == 1
    for r in front:
        car = {n: r[n] for n in ("K_s", "C_s", "K_c", "C_c")}
        assert body_frequency(car) >= 1.0 and r["f_body"] == body_frequency(car)
        assert static_deflection(car) <= 0.25 and r["static_deflection"] == static_deflection(car)
        assert r["g:f_body>=1"] <= 0 and r["g:static_deflection<=0.25"] <= 0
    assert all(r["max_rel_gap"] < 1e-5 for r in front)  # FMUs against the reference
    assert not any(r["check_error"] for r in front)  # every design could be checked
    _, rows, _ = read_rows(out / "evaluations.csv")
    assert {r["source"] for r in rows} == {"ga", "reference-design"}
    ga = [r for r in rows if r["source"] == "ga"]
    F = np.array([[r[o] for o in opt.DEFAULT_OBJECTIVES] for r in ga])
    assert any(ga[i]["feasible"] == 0 for i in opt.nondominated(F))  # the constraints decide
    paper = next(r for r in rows if r["K_s"] == 2500.0)
    assert paper["feasible"] == 0 and paper["g:f_body>=1"] > 0  # the paper's spring: 0.45 Hz
    text = (out / "report.md").read_text()
    assert "Knee point" in text and "paper: K_s = 2500" in text
    # the knee design as an engineer reads it: its own figures, per load case
    (knee,) = [r for r in front if r["knee"]]
    (knee_row,) = [r for r in rows if r["eval"] == knee["eval"]]
    assert f"body mode (undamped car): {knee['f_body']:.3f} Hz" in text
    assert f"static suspension deflection {knee['static_deflection'] * 1e3:.1f} mm" in text
    for case in ("bump_10kmh", "iso8608_C_60kmh"):
        travel = knee_row[f"max_abs_suspension_travel[{case}]"]
        load = knee_row[f"rms_wheel_load_variation[{case}]"]
        assert f"- `{case}`: max suspension travel {travel * 1e3:.1f} mm; " in text
        assert f"static load) {load * 100:.1f} %" in text
    assert "Each constraint's worst value on the front: `f_body>=1`" in text


def test_controller_gains_through_the_three_fmus(tmp_path, capsys):
    """--controller skyhook-active designs c_sky through the controller FMU; the front is
    checked against the exact sampled-data loop."""
    out = tmp_path / "o"
    code = _small_run(out, "--controller", "skyhook-active", "--speed-kmh", "10")
    assert code == 0, capsys.readouterr().err
    _, rows, _ = read_rows(out / "evaluations.csv")
    ga = [r for r in rows if r["source"] == "ga"]
    assert len({r["c_sky"] for r in ga}) == 4 and all(0 <= r["c_sky"] <= 8000 for r in ga)
    assert all(r["max_abs_F_act[bump_10kmh]"] > 0 for r in ga if r["c_sky"] > 0)
    _, front, _ = read_rows(out / "pareto.csv")
    assert front and all(r["max_rel_gap"] < 1e-5 for r in front)


def test_hardware_parameters_are_design_variables(tmp_path, capsys):
    """The bilinear damper's slopes and the stops' clearance as variables (docs/hardware.md),
    through the FMUs, the front checked by the links' exact reference."""
    out = tmp_path / "o"
    variables = ["--var", "C_s_rebound=800:4000", "--var", "stop_clearance_compression=0.03:0.1"]
    options = ["--param", "damper=bilinear", "--param", "bump_stops=on", "--speed-kmh", "10"]
    code = _small_run(out, *variables, *options)
    assert code == 0, capsys.readouterr().err
    _, rows, _ = read_rows(out / "evaluations.csv")
    ga = [r for r in rows if r["source"] == "ga"]
    assert all(800 <= r["C_s_rebound"] <= 4000 for r in ga)
    assert len({r["aw_h"] for r in ga}) == len(ga)  # the variables move the car
    _, front, _ = read_rows(out / "pareto.csv")
    assert front and all(r["max_rel_gap"] < 1e-5 for r in front)
    # a variable the car does not use with its options is refused
    assert main(["optimize", "--out", "unused", "--var", "K_stop=1e5:1e6"]) == 2
    assert "only with bump_stops = on" in capsys.readouterr().err
    assert main(["optimize", "--out", "unused", "--param", "damper=bilinear"]) == 2
    assert "uses C_s only with damper = linear" in capsys.readouterr().err


def test_acts_with_is_where_the_car_uses_a_parameter():
    """C_s moves the car only with the linear damper, C_s_rebound only with the bilinear one."""
    from qcfmu import reference
    from qcfmu.core.parameters import ACTS_WITH
    from qcfmu.core.road import RoadSpec

    road = RoadSpec.from_kmh(40.0)
    times = reference.output_times(0.6, 1e-3)

    def moves(name, damper):
        a = reference.solve(road, times, {"damper": damper})["z_s"]
        b = reference.solve(road, times, {"damper": damper, name: 3000.0})["z_s"]
        return bool(np.abs(a - b).max() > 1e-6)

    assert ACTS_WITH["C_s"] == ("damper", 1) and ACTS_WITH["C_s_rebound"] == ("damper", 2)
    assert moves("C_s", "linear") and not moves("C_s", "bilinear")
    assert moves("C_s_rebound", "bilinear") and not moves("C_s_rebound", "linear")


def test_exact_case_has_no_answer_once_the_wheel_leaves_a_random_road_or_the_loop():
    car = opt.Setup(opt.default_variables()).params
    with pytest.raises(ValueError, match="the wheel leaves the road"):
        opt.exact_case(opt.bump_case(40.0), car, {"law": "skyhook-active"}, 1e-3)
    res = opt.exact_case(opt.bump_case(40.0), car, None, 1e-3)  # open loop: lift-off solved
    assert res.meta["params"]["tire_contact"] == UNILATERAL and res["contact"].min() == 0.0


@pytest.mark.slow
def test_grid_verification_small(tmp_path):
    """The GA-through-the-FMUs vs dense-grid-by-the-reference check, in small."""
    setup = opt.verification_setup(pop_size=8, generations=3)
    res = opt.optimize(setup, tmp_path / "ga", workers=1, progress=False)
    with Engine(tmp_path / "grid", workers=1, progress=False) as engine:
        rows = opt.grid_rows(engine, setup, 8)
    obj = list(setup.objectives)
    gfront = opt.pareto_front(rows, obj)
    Fg = np.array([[r[o] for o in obj] for r in gfront])
    Fa = np.array([[r[o] for o in obj] for r in res.front])
    ideal, nadir = Fg.min(axis=0), Fg.max(axis=0)
    hv_grid = opt.hypervolume(Fg, ideal, nadir)
    assert res.max_gap <= opt.MATCH_TOL
    assert len(gfront) > 5 and len(res.front) > 3
    assert math.isfinite((opt.hypervolume(Fa, ideal, nadir) - hv_grid) / hv_grid) and hv_grid > 0


def test_paper_section(tmp_path):
    from qcfmu.studies.optimize_report import paper_section, paper_setup

    with Engine(tmp_path, workers=1, progress=False) as engine:
        res = opt.run_on(engine, paper_setup(), "optimize")
    text = paper_section(res)
    assert text.startswith("## Multi-objective design") and "### Knee point" in text
    assert "![Objective planes](optimize/pareto.png)" in text
    assert (tmp_path / "optimize" / "pareto.png").is_file() and res.front
    assert res.setup.check_engine == "fmpy" and res.max_gap < 1e-5  # front through the FMUs


def test_cli_road_options_choose_one_other_case(tmp_path):
    from qcfmu.cli.app import build_parser
    from qcfmu.cli.optimize import setup_from_args

    def setup(*argv):
        return setup_from_args(build_parser().parse_args(["optimize", *argv]))

    s = setup()
    assert [c.name for c in s.cases] == ["bump_10kmh", "iso8608_C_60kmh"]
    assert s.aggregate == "mean" and s.params["tire_contact"] == UNILATERAL
    s = setup(
        "--road",
        "iso8608",
        "--roughness",
        "D",
        "--length",
        "100",
        "--speed-kmh",
        "60",
        "--road-seed",
        "3",
        "--seed",
        "5",
        "--aggregate",
        "worst",
    )
    (case,) = s.cases
    assert (case.road.profile, case.road.roughness, case.road.seed, case.road.speed_kmh) == (
        "iso8608",
        4,
        3,
        pytest.approx(60.0),
    )
    assert s.seed == 5 and s.aggregate == "worst" and s.params["tire_contact"] == UNILATERAL
    assert case.window == (case.road.t_enter + 2.0, case.road.t_leave)
    f = tmp_path / "c.json"
    f.write_text(json.dumps([{"speed_kmh": 20}]))
    with pytest.raises(ValueError, match="exclude each other"):
        setup("--cases", str(f), "--speed-kmh", "30")
    assert [c.name for c in setup("--cases", str(f)).cases] == ["bump_20kmh"]
