"""The figures read plainly: step ticks in ms as numbers, legends off the data, mm where the
report says mm, the validation's worst case shown and named."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from qcfmu import plots, validate


@pytest.fixture
def drawn(monkeypatch):
    """The figures handed to plots.save, kept open for inspection."""
    figs = []
    real = plots.save

    def keep(fig, path):
        figs.append(fig)
        fig.canvas.draw()
        return real.__wrapped__(fig, path) if hasattr(real, "__wrapped__") else path

    monkeypatch.setattr(plots, "save", keep)
    return figs


def test_convergence_ticks_are_plain_ms_and_the_legend_is_outside(drawn, tmp_path):
    results = [
        SimpleNamespace(
            orders={h: 1e-9 * (h / 1e-3) ** 3 * k for h in (5e-4, 1e-3, 2e-3)},
            observed_order=3.0,
            case=SimpleNamespace(name=f"case {k}"),
        )
        for k in (1, 2)
    ]
    plots.convergence(SimpleNamespace(results=results), tmp_path / "c.png")
    (fig,) = drawn
    ax = fig.axes[0]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0.5", "1", "2"]
    legend = ax.get_legend()
    assert legend.get_bbox_to_anchor().x0 >= ax.get_window_extent().x1 - 1  # right of the axes
    guides = [ln for ln in ax.get_lines() if "guide" in (ln.get_label() or "")]
    hs = sorted(results[0].orders)
    lowest = [min(r.orders[h] for r in results) for h in hs]  # per step
    assert guides and all(y < lo for ln in guides for y, lo in zip(ln.get_ydata(), lowest))


def test_roughness_figure_shows_tire_deflection_in_mm(drawn, tmp_path):
    import numpy as np

    from qcfmu.studies import roughness

    summ = {"roughness": np.array([1, 1]), "speed_kmh": np.array([30.0, 60.0])}
    for k in roughness.METRICS:
        for stat in ("mean", "min", "max", "std"):
            summ[f"{k}_{stat}"] = np.array([0.002, 0.003])
    roughness._figure(summ, [1], tmp_path / "r.png", "Wk", 2)
    (fig,) = drawn
    assert "[mm]" in fig.axes[1].get_ylabel()
    assert max(fig.axes[1].get_lines()[0].get_ydata()) == pytest.approx(3.0)  # 0.003 m
    labels = [t.get_text() for t in fig.axes[1].get_yticklabels() if t.get_text()]
    assert labels and not any("10^" in t or "times" in t for t in labels)


def test_validation_figure_shows_the_worst_case_by_name(monkeypatch, tmp_path):
    titles = []
    monkeypatch.setattr(
        plots, "validation_timeseries", lambda sim, ref, title, path: titles.append(title) or path
    )
    monkeypatch.setattr(plots, "convergence", lambda report, path: path)
    cases = validate.default_cases(quick=True)[:3]
    report = validate.run_validation(out_dir=tmp_path, cases=cases, quick=True, progress=False)
    worst = max(report.results, key=validate._max_displacement_error)
    (title,) = titles
    assert title.startswith(worst.case.name) and f"the worst of {len(cases)} cases" in title
