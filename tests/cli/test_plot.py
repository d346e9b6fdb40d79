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
