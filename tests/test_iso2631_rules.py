"""ISO 2631-1 as the standard applies it: the seat surface's figures, the ratio rule of its
section 6.3.3 and the daily exposure against Directive 2002/44/EC, each on a signal whose
answer is known in closed form."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from qcfmu import comfort, metrics
from qcfmu.cli.app import main
from qcfmu.core.parameters import ParameterError
from qcfmu.results import Result, write_csv_atomic

FS = 1000.0
DT = 1.0 / FS


def _burst(c: float, on: float, record: float):
    """An already weighted record of ``record`` s: ``c`` for ``on`` s in its middle, else 0.

    Returns the signal and the closed-form figures.  With the trapezoidal integrals a
    burst of n samples holds c^2 n dt of the square's integral (n - 1 whole steps and two
    half steps ramping to zero), so tau = n dt is its effective length: a_w =
    c sqrt(tau / T), VDV = c tau^(1/4) and, for tau < 1 s, MTVV = c sqrt(tau / 1 s) (the
    1 s window holds the whole burst and its ramps); for a burst longer than the window
    and its ramps, MTVV = c.
    """
    x = np.zeros(int(round(record * FS)) + 1)
    n = int(round(on * FS))
    i0 = (x.size - n) // 2
    x[i0 : i0 + n] = c
    T, tau = (x.size - 1) * DT, n * DT
    window = int(round(comfort.MTVV_WINDOW * FS))  # steps in the 1 s window
    assert n + 1 <= window or n - 1 >= window, "a burst of the window's length"
    mtvv = c * math.sqrt(tau) if n + 1 <= window else c
    return x, {"a_w": c * math.sqrt(tau / T), "vdv": c * tau**0.25, "mtvv": mtvv, "T": T}


def test_constant_record_ratios_are_one_and_the_basic_method_suffices():
    c = np.full(4001, 0.6)  # 4 s of 0.6 m/s2, already weighted
    m = metrics.comfort_figures(c, FS)
    assert m["a_w"] == pytest.approx(0.6) and m["mtvv"] == pytest.approx(0.6)
    assert m["vdv"] == pytest.approx(0.6 * 4.0**0.25)
    assert m["mtvv_ratio"] == pytest.approx(1.0) and m["vdv_ratio"] == pytest.approx(1.0)
    assert m["ratio_rule"] is None


@pytest.mark.parametrize(
    "on, record, mtvv_over, vdv_over",
    [
        (2.0, 10.0, True, False),  # MTVV/a_w = sqrt(5) = 2.24, VDV ratio 5^(1/4) = 1.50
        (0.1, 2.0, False, True),  # MTVV/a_w = sqrt(2) = 1.41, VDV ratio 20^(1/4) = 2.11
        (0.9, 16.0, True, True),  # sqrt(16) = 4, (16 / 0.9)^(1/4) = 2.05
        (3.0, 4.0, False, False),  # sqrt(4/3) = 1.15, (4/3)^(1/4) = 1.07
    ],
)
def test_ratio_rule_on_bursts(on, record, mtvv_over, vdv_over):
    x, want = _burst(1.3, on, record)
    m = metrics.comfort_figures(x, FS)
    for k in ("a_w", "vdv", "mtvv"):
        assert m[k] == pytest.approx(want[k], rel=1e-9), k
    assert m["mtvv_ratio"] == pytest.approx(want["mtvv"] / want["a_w"], rel=1e-9)
    assert m["vdv_ratio"] == pytest.approx(
        want["vdv"] / (want["a_w"] * want["T"] ** 0.25), rel=1e-9
    )
    rule = m["ratio_rule"]
    assert (rule is not None) == (mtvv_over or vdv_over)
    if rule:
        assert "basic method (a_w) underestimates" in rule and "judge by VDV and MTVV" in rule
        assert ("MTVV/a_w" in rule) == mtvv_over and ("VDV/(a_w T^1/4)" in rule) == vdv_over


def test_ratio_rule_limits_are_those_of_iso_2631_1():
    assert comfort.MTVV_RATIO_LIMIT == 1.5 and comfort.VDV_RATIO_LIMIT == 1.75
    assert comfort.ratio_rule(1.5, 1.75) is None  # "greater than" both
    assert "MTVV/a_w = 1.51 > 1.5" in comfort.ratio_rule(1.51, 1.0)
    assert "VDV/(a_w T^1/4) = 1.76 > 1.75" in comfort.ratio_rule(1.0, 1.76)
    assert comfort.ratio_rule(math.nan, math.nan) is None  # an all-zero record decides nothing


@pytest.mark.parametrize(
    "c, hours, a8, a8_word, vdv_word",
    [
        (0.6, 8.0, 0.6, "above the action value 0.5", "within the action value 9.1"),
        (0.6, 2.0, 0.3, "within the action value 0.5", "within the action value 9.1"),
        (1.2, 8.0, 1.2, "above the limit value 1.15", "above the action value 9.1"),
        (2.0, 8.0, 2.0, "above the limit value 1.15", "above the limit value 21"),
    ],
)
def test_daily_exposure_of_a_constant_against_the_directive(c, hours, a8, a8_word, vdv_word):
    """A(8) = a_w sqrt(T_exp / 8 h); the daily VDV of a constant c repeated for T_exp is
    c T_exp^(1/4) whatever the record's length (VDV (T_exp / T)^(1/4), VDV = c T^(1/4))."""
    x = np.full(10001, c)  # 10 s
    m = metrics.comfort_figures(x, FS, exposure_hours=hours)
    assert m["exposure_hours"] == hours
    assert m["a8"] == pytest.approx(a8, rel=1e-12)
    assert m["vdv_daily"] == pytest.approx(c * (hours * 3600.0) ** 0.25, rel=1e-12)
    assert f"A(8) {a8:.3g} m/s2 {a8_word}" in m["health"]
    assert f"m/s^1.75 {vdv_word}" in m["health"] and "Directive 2002/44/EC" in m["health"]


def test_directive_values():
    assert (comfort.A8_ACTION, comfort.A8_LIMIT) == (0.5, 1.15)
    assert (comfort.VDV_ACTION, comfort.VDV_LIMIT) == (9.1, 21.0)
    assert comfort.DEFAULT_EXPOSURE_HOURS == 8.0
    for bad in (0.0, -1.0, 25.0, math.nan, math.inf, "x"):
        with pytest.raises(ParameterError, match=r"daily exposure .* allowed range \(0, 24\] h"):
            comfort.check_exposure_hours(bad)


def _seat_run(a_b: np.ndarray, t: np.ndarray) -> Result:
    """A run whose only motion is the seat surface's acceleration a_b."""
    zero = np.zeros_like(t)
    names = ("a_h", "a_s", "a_u", "z_h", "tire_deflection", "suspension_travel", "z_y")
    signals = {k: zero for k in (*names, "v_s", "v_u")}
    signals.update(a_b=a_b, tire_force=np.full_like(t, 3000.0), seat_force=np.full_like(t, 700.0))
    signals.update(stop_force=zero)
    return Result(t, signals)


def test_seat_surface_figures_of_a_sine_through_wk():
    """a_b = A sin(2 pi f t) at f = 10^0.8 Hz, where |Wk| = 1.054 (ISO 2631-1 Table 3):
    past the filter's start-up, a_w = A |Wk| / sqrt2, VDV = A |Wk| (3 T / 8)^(1/4) for whole
    periods, MTVV = a_w sqrt(1 + |sin(w 1 s)| / (w 1 s)) (the running mean of sin^2)."""
    f, A = 10**0.8, 0.8
    t = np.arange(int(40 * FS) + 1) * DT
    m = metrics.ride_metrics(_seat_run(A * np.sin(2 * np.pi * f * t), t), 20.0, 40.0, True, 2.0)
    B = A * comfort.analog_magnitude("Wk", f)
    assert comfort.analog_magnitude("Wk", f) == pytest.approx(1.054, rel=5e-3)
    T = m["window_end"] - m["window_start"]
    wt = 2 * np.pi * f
    assert m["aw_b"] == pytest.approx(B / math.sqrt(2), rel=2e-3)
    assert m["vdv_b"] == pytest.approx(B * (3 * T / 8) ** 0.25, rel=2e-3)
    assert m["mtvv_b"] == pytest.approx(
        B / math.sqrt(2) * math.sqrt(1 + abs(math.sin(wt)) / wt), rel=2e-3
    )
    # the ratio rule: a sine is judged by a_w (MTVV/a_w ~ 1, VDV ratio (3/8)^(1/4) sqrt2)
    assert m["mtvv_ratio_b"] == pytest.approx(m["mtvv_b"] / m["aw_b"], rel=1e-12)
    assert m["vdv_ratio_b"] == pytest.approx((3 / 8) ** 0.25 * math.sqrt(2), rel=2e-3)
    # health for 2 h a day
    assert m["a8_b"] == pytest.approx(m["aw_b"] * math.sqrt(2.0 / 8.0), rel=1e-12)
    assert m["vdv_daily_b"] == pytest.approx(m["vdv_b"] * (7200.0 / T) ** 0.25, rel=1e-12)
    assert m["aw_h"] == 0.0 and m["comfort_b"] == " / ".join(comfort.comfort_bands(m["aw_b"]))
    for k in metrics.COMFORT_METRICS:
        assert k in metrics.METRICS and k in m, k


@pytest.mark.filterwarnings("ignore::qcfmu.comfort.CrestFactorWarning")
def test_qcfmu_comfort_leads_with_vdv_when_the_rule_says_so(tmp_path, capsys):
    t = np.arange(int(20 * FS) + 1) * DT
    steady = 0.5 * np.sin(2 * np.pi * 4.0 * t)
    bump = np.where(np.abs(t - 10.0) < 0.25, 6.0 * np.sin(2 * np.pi * 4.0 * t), 0.0)
    path = tmp_path / "run.csv"
    write_csv_atomic(path, {"time": t, "a_b": steady, "a_h": bump})
    assert main(["comfort", str(path), "--signal", "a_b", "--exposure-hours", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    first = next(i for i, line in enumerate(out) if line.split()[0] in ("a_w", "VDV"))
    assert out[first].split()[0] == "a_w"  # a steady sine: the basic method
    assert any("the basic method (a_w) suffices" in line for line in out)
    m = metrics.comfort_metrics(t, steady, "Wk", 2.0)
    assert any(f"2 h a day: A(8) {m['a8']:.4g} m/s2" in line for line in out)
    assert main(["comfort", str(path), "--signal", "a_h"]) == 0
    out = capsys.readouterr().out.splitlines()
    first = next(i for i, line in enumerate(out) if line.split()[0] in ("a_w", "VDV"))
    assert out[first].split()[0] == "VDV" and out[first + 1].split()[0] == "MTVV"
    assert any("underestimates here" in line for line in out)
    assert main(["comfort", str(path), "--signal", "a_h", "--json", "--exposure-hours", "4"]) == 0
    obj = json.loads(capsys.readouterr().out)
    m = metrics.comfort_metrics(t, bump, "Wk", 4.0)
    for k in ("mtvv_ratio", "vdv_ratio", "a8", "vdv_daily"):
        assert obj[k] == pytest.approx(m[k], rel=1e-12), k
    assert obj["ratio_rule"] == m["ratio_rule"] and obj["exposure_hours"] == 4.0
    assert main(["comfort", str(path), "--signal", "a_h", "--exposure-hours", "0"]) == 2
    assert "--exposure-hours: daily exposure = 0.0 h" in capsys.readouterr().err
