"""qcfmu plot FILE.csv."""

from __future__ import annotations

from qcfmu.cli import app as cli


def test_plot_reference_csv(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    assert (
        cli.main(
            [
                "reference",
                "--speed-kmh",
                "40",
                "--distance",
                "0",
                "--param",
                "tire_contact=unilateral",
                "--out",
                str(csv),
            ]
        )
        == 0
    )
    assert cli.main(["plot", str(csv)]) == 0
    png = tmp_path / "run.png"
    assert png.stat().st_size > 20_000 and str(png) in capsys.readouterr().out
    out = tmp_path / "other.png"
    assert cli.main(["plot", str(csv), "--out", str(out), "--title", "x"]) == 0
    assert out.is_file()


def test_plot_partial_and_bad_csv(tmp_path, capsys):
    part = tmp_path / "part.csv"
    part.write_text("time,z_h,a_h\n0,0,0\n0.001,1e-4,0.5\n0.002,2e-4,0.4\n")
    assert cli.main(["plot", str(part)]) == 0  # panels of the columns present
    bad = tmp_path / "bad.csv"
    bad.write_text("t,z_h\n0,0\n1,1\n")
    assert cli.main(["plot", str(bad)]) == 2
    assert "'time'" in capsys.readouterr().err
    none = tmp_path / "none.csv"
    none.write_text("time,foo\n0,0\n1,1\n")
    assert cli.main(["plot", str(none)]) == 2
    assert cli.main(["plot", str(tmp_path / "missing.csv")]) == 2


def test_plot_and_comfort_read_what_qcfmu_run_writes(tmp_path, capsys):
    """`qcfmu run` writes component.variable columns; plot and comfort read them as
    simulate's names (road.z is z_y, car.a_h is a_h)."""
    from qcfmu.cosim.system import data_file

    csv = tmp_path / "run.csv"
    assert cli.main(["run", str(data_file("QuarterCarOnBump.ssp")), "--out", str(csv)]) == 0
    header = csv.read_text().splitlines()[0].split(",")
    assert "car.z_h" in header and "road.z" in header and "z_h" not in header
    assert cli.main(["plot", str(csv), "--out", str(tmp_path / "run.png")]) == 0
    assert (tmp_path / "run.png").stat().st_size > 10_000
    assert cli.main(["comfort", str(csv), "--signal", "a_h", "--json"]) == 0
    assert '"a_w"' in capsys.readouterr().out


def _drawn(monkeypatch):
    """{path: figure} of the figures `qcfmu plot` saves."""
    from qcfmu import plots

    drawn = {}
    monkeypatch.setattr(plots, "save", lambda fig, path: drawn.setdefault(path, fig) and path)
    return drawn


def test_plot_title_and_legend_come_from_the_runs_settings(tmp_path, monkeypatch, capsys):
    """A unilateral run's figure names its tire in the title and never says that the linear
    tire pulls; a run whose wheel stays on the road has no lift-off entry at all."""
    drawn = _drawn(monkeypatch)
    runs = {
        "flies.csv": ["--param", "tire_contact=unilateral", "--speed-kmh", "40"],
        "stays.csv": ["--speed-kmh", "10"],
    }
    for name, options in runs.items():
        csv = tmp_path / name
        assert cli.main(["reference", *options, "--distance", "0", "--out", str(csv)]) == 0
        assert cli.main(["plot", str(csv), "--out", str(tmp_path / f"{name}.png")]) == 0
    capsys.readouterr()

    def words(name):
        fig = drawn[tmp_path / f"{name}.png"]
        legend = [
            t.get_text() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
        ]
        return fig.axes[0].get_title(), legend

    title, legend = words("flies.csv")
    assert title.startswith("flies.csv: exact reference") and "L = 1 m) at 40 km/h" in title
    assert "unilateral tire" in title
    assert "wheel off the road (in the air: unilateral tire)" in legend
    assert not any("linear tire pulls" in t for t in legend)
    title, legend = words("stays.csv")
    assert "the paper's linear car" in title
    assert not any("wheel off the road" in t for t in legend)  # it never leaves the road
