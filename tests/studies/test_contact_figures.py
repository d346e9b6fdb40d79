"""The figures mark every link out of contact beside its point, and keep curves apart.

Study figures (figs. 6-11), ``roughness.png`` and ``qcfmu plot``: the figure objects and
the small functions that decide them, not pixels.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pytest

from qcfmu.core.parameters import car_parameters
from qcfmu.metrics import CONTACT_TIMES, METRIC_NAMES
from qcfmu.plots import CONTACT_MARKS, contact_words, out_of_contact, run_overview
from qcfmu.studies import figures, roughness

UNILATERAL_TIRE = car_parameters({"tire_contact": "unilateral"})


def speed_rows(lengths=(3.7, 2.0, 1.0), speeds=range(5, 41), same=False):
    """Rows of a speed study: the metrics a smooth function of speed and length (``same``:
    one curve for every length), the wheel off the road above 25 km/h on the 1 m bump and
    the occupant off the seat above 20 km/h."""
    rows = []
    for L in lengths:
        for v in speeds:
            y = 0.001 * v * (1.0 if same else 1.0 / L)
            row = {"length": L, "speed_kmh": float(v), "K_s": 20000.0, "C_s": 1649.03}
            for m in (*METRIC_NAMES, "max_tire_extension"):
                row[m] = row[f"ref_{m}"] = y
            lost = L == 1.0 and v > 25
            row["contact_lost"] = int(lost)
            row["contact_lost_s"] = 0.01 if lost else 0.0
            row["seat_contact_lost_s"] = 0.02 if L == 1.0 and v > 20 else 0.0
            row["stop_contact_s"] = 0.0
            rows.append(row)
    return rows


def damping_rows(same=True):
    """Rows of a damping study whose three springs give the same curve (``same``)."""
    rows = []
    for k in (2500.0, 10000.0, 20000.0):
        for c in range(500, 3001, 50):
            y = 0.013 + 1e-6 * c * (1.0 if same else k / 1e4)
            row = {"length": 1.0, "speed_kmh": 10.0, "K_s": k, "C_s": float(c)}
            for m in (*METRIC_NAMES, "max_tire_extension"):
                row[m] = row[f"ref_{m}"] = y
            row.update(contact_lost=0, contact_lost_s=0.0, seat_contact_lost_s=0.0)
            rows.append(row)
    return rows


@pytest.fixture(autouse=True)
def _close_figures():
    yield
    plt.close("all")


def _style(handle):
    marker = handle.get_marker()
    return (str(handle.get_color()), handle.get_linestyle(), "" if marker == "None" else marker)


def test_fig7_legend_is_short_and_every_entry_looks_different():
    """The unilateral comparison of fig. 7: one entry per curve, the dashed comparison,
    the dotted extension and one per kind of contact; the threshold is labelled beside
    the axes, the line/marker convention under the figure, not as legend entries."""
    rows = speed_rows()
    fig = figures.draw_study_figure(
        "speed", 7, rows, static_deflection=0.0209, compare_rows=speed_rows(), params=None
    )
    ax = fig.axes[0]
    handles = ax.get_legend().legend_handles
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert len(handles) == 7, labels
    assert len({_style(h) for h in handles}) == len(handles), labels
    assert labels[:3] == ["L = 3.7 m", "L = 2 m", "L = 1 m"]
    assert labels[3].startswith("dashed: ") and labels[4].startswith("dotted: ")
    assert labels[5] == "wheel off the road (15 cases)"
    assert labels[6] == "occupant off the seat (20 cases)"
    assert not any("threshold" in t or "reference" in t for t in labels)
    texts = [t.get_text() for t in ax.texts]
    assert any("lift-off\nthreshold\n20.9 mm" == t for t in texts)
    assert any(
        t.startswith("lines: exact reference; open markers: FMU co-simulation") for t in texts
    )


def test_the_unilateral_runs_figure_says_so_in_its_title_and_marks():
    fig = figures.draw_study_figure("speed", 7, speed_rows(), params=UNILATERAL_TIRE)
    ax = fig.axes[0]
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "wheel off the road (in the air: unilateral tire) (15 cases)" in labels
    assert not any("linear tire pulls" in t for t in labels)
    assert ax.get_title().endswith("with the unilateral tire")
    linear = figures.draw_study_figure("speed", 7, speed_rows(), params=car_parameters())
    assert "wheel off the road (the linear tire pulls) (15 cases)" in [
        t.get_text() for t in linear.axes[0].get_legend().get_texts()
    ]
    assert "\n" not in linear.axes[0].get_title()  # the paper's car: no links named


def test_fig10_curves_that_coincide_stay_distinguishable():
    """Three springs with one curve: each has its own marker and line width, and their
    co-simulation markers sit at different C_s, so none hides another."""
    fig = figures.draw_study_figure("damping", 10, damping_rows(same=True))
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines() if ln.get_gid()}
    refs = [lines[f"reference-{j}"] for j in range(3)]
    marks = [lines[f"cosim-{j}"] for j in range(3)]
    assert len({ln.get_linewidth() for ln in refs}) == 3
    assert len({ln.get_marker() for ln in marks}) == 3
    xs = [set(np.asarray(ln.get_xdata()).tolist()) for ln in marks]
    assert all(xs) and not (xs[0] & xs[1] or xs[0] & xs[2] or xs[1] & xs[2])
    assert set().union(*xs) == {float(c) for c in range(500, 3001, 50)}


def test_contact_marks_sit_beside_the_points_not_on_them():
    """Red lift-off marks used to cover the co-simulation markers: each mark is drawn
    CONTACT_MARKS' offset away from its point, in the link's colour."""
    rows = speed_rows()
    fig = figures.draw_study_figure("speed", 6, rows)
    ax = fig.axes[0]
    fig.canvas.draw()
    for kind, n in (("tire", 15), ("seat", 20)):
        (marks,) = [ln for ln in ax.get_lines() if ln.get_gid() == f"contact-{kind}"]
        color, marker, offset = CONTACT_MARKS[kind]
        assert marks.get_marker() == marker and marks.get_color() == color
        x, y = np.asarray(marks.get_xdata()), np.asarray(marks.get_ydata())
        assert len(x) == n
        drawn = marks.get_transform().transform(np.column_stack([x, y]))
        at = ax.transData.transform(np.column_stack([x, y]))
        points = (drawn[:, 1] - at[:, 1]) * 72.0 / fig.dpi
        assert np.allclose(points, offset) and abs(offset) >= 5
        assert np.allclose(drawn[:, 0], at[:, 0])
    assert not [ln for ln in ax.get_lines() if ln.get_gid() == "contact-stops"]


def test_flagged_rows_are_those_with_a_contact_time():
    rows = speed_rows()
    assert len(figures.flagged(rows, "tire")) == 15 and len(figures.flagged(rows, "seat")) == 20
    assert figures.flagged([{"speed_kmh": 1.0}], "stops") == []  # rows without the column
    assert set(CONTACT_TIMES) == set(CONTACT_MARKS)


def _table(unilateral: bool) -> dict:
    """A run's columns: the wheel off the road for 0.1 s, the occupant off the seat."""
    t = np.linspace(0.0, 1.0, 101)
    off = (t > 0.4) & (t < 0.5)
    force = np.where(off, 0.0 if unilateral else -100.0, 3000.0)
    return {
        "time": t,
        "tire_force": force,
        "contact": (~off).astype(float),
        "seat_force": np.where(off, -50.0, 600.0),
        "seat_contact": (~off).astype(float),
        "suspension_travel": 0.01 * np.sin(6 * t),
        "stop_force": np.zeros_like(t),
    }


def test_plot_legend_says_what_the_runs_links_do(tmp_path, monkeypatch):
    """`qcfmu plot` of a unilateral run no longer says "the linear tire pulls"."""
    from qcfmu import plots

    drawn = {}
    monkeypatch.setattr(plots, "save", lambda fig, path: drawn.setdefault(path, fig) and path)
    run_overview(_table(True), "t", tmp_path / "u.png", 3000.0, UNILATERAL_TIRE)
    run_overview(_table(False), "t", tmp_path / "l.png", 3000.0, car_parameters())
    run_overview(_table(False), "t", tmp_path / "n.png", 3000.0, None)

    def texts(name):
        fig = drawn[tmp_path / name]
        return [t.get_text() for ax in fig.axes for t in ax.get_legend().get_texts()]

    uni, lin, unknown = texts("u.png"), texts("l.png"), texts("n.png")
    assert "wheel off the road (in the air: unilateral tire)" in uni
    assert not any("pulls" in t for t in uni if "wheel" in t or "tire" in t)
    assert "wheel off the road (the linear tire pulls)" in lin
    assert "occupant off the seat (the linear cushion pulls)" in lin + uni
    assert "wheel off the road" in unknown and "occupant off the seat" in unknown
    assert not any("suspension on a" in t for t in uni + lin)  # the stops never touched
    for name in ("u.png", "l.png"):
        shaded = [c.get_gid() for ax in drawn[tmp_path / name].axes for c in ax.collections]
        assert "contact-tire" in shaded and "contact-seat" in shaded


def test_out_of_contact_reads_the_runs_columns():
    off = out_of_contact(_table(True))
    assert set(off) == {"tire", "seat", "stops"}
    assert off["tire"].sum() == 9 and not off["stops"].any()
    assert out_of_contact({"time": np.zeros(2)}) == {}
    assert contact_words("stops") == "suspension on a bump or rebound stop"
    with pytest.raises(ValueError, match="unknown link 'wheel'"):
        contact_words("wheel")


def _summary(lost_cells):
    """A roughness summary of classes C, D at 40 and 80 km/h; the wheel off the road in
    a seed at ``lost_cells`` ((class code, speed), ...)."""
    codes, speeds = [3, 4], [40.0, 80.0]
    cells = [(c, v) for c in codes for v in speeds]
    out = {"roughness": np.array([c for c, _ in cells], float)}
    out["speed_kmh"] = np.array([v for _, v in cells])
    for k in roughness.METRICS:
        for stat in ("mean", "std", "min", "max"):
            out[f"{k}_{stat}"] = np.full(len(cells), 0.5)
    for column in CONTACT_TIMES.values():
        out[f"{column}_max"] = np.zeros(len(cells))
    out["contact_lost_s_max"] = np.array([0.02 if c in lost_cells else 0.0 for c in cells])
    return out, codes


def test_roughness_figure_marks_the_lift_off_cells():
    summary, codes = _summary({(4, 80.0)})
    assert roughness.contact_cells(summary, codes) == {"tire": [(4, 80.0)]}
    fig = roughness.draw_figure(summary, codes, "Wk", 2, car_parameters())
    for ax in fig.axes:
        (marks,) = [ln for ln in ax.get_lines() if ln.get_gid() == "contact-tire"]
        assert list(marks.get_xdata()) == [80.0]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert "wheel off the road (the linear tire pulls), in a seed (1 points)" in labels
    none, _ = _summary(set())
    assert roughness.contact_cells(none, codes) == {}
    quiet = roughness.draw_figure(none, codes, "Wk", 2)
    assert not [ln for ax in quiet.axes for ln in ax.get_lines() if ln.get_gid()]
