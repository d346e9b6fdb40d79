"""The metrics of a run: one RMS, one window, one name per metric (docs/metrics.md).

:func:`ride_metrics` computes every metric of a :class:`~qcfmu.results.Result`
over its window, for every study, the optimiser and ``qcfmu validate``.  The
window starts when the wheel meets the profile (``RoadSpec.t_enter``) and ends
at the end of the run, unless the caller gives its ends (the random-road
studies leave out a warm-up); the window is returned with the figures.

One RMS: ``rms(x) = sqrt((1/T) * integral of x(t)^2 dt)`` over the window, the
integral by the trapezoidal rule on the output grid (:func:`rms`).  The ISO
2631-1 figures use it too: a_w is the RMS of the weighted acceleration, VDV
the fourth root of the trapezoidal integral of its fourth power, MTVV the
largest RMS over a 1 s window sliding over the record.

A metric is named ``<statistic>_<signal>`` after its :data:`qcfmu.results.COLUMNS`
signal (``rms_a_h``, ``max_abs_suspension_travel``), the ISO 2631-1 figures
``aw_<body>``, ``vdv_<body>``, ``mtvv_<body>`` (h head, b lower body and seat,
s sprung mass, the seat's floor).  :data:`METRICS` lists every metric with its
unit and meaning; :data:`RENAMED` maps old names to today's, refused with a
"did you mean" (:func:`check_metric`).  A new metric is a line of
:data:`METRICS` and its figure in :func:`ride_metrics`.
"""

from __future__ import annotations

import itertools
import math
import warnings
from collections.abc import Iterable, Mapping

import numpy as np

from qcfmu.comfort import (
    CREST_FACTOR_LIMIT,
    DEFAULT_EXPOSURE_HOURS,
    MTVV_WINDOW,
    CrestFactorWarning,
    Weighting,
    check_exposure_hours,
    comfort_bands,
    exposure_verdict,
    get_weighting,
    ratio_rule,
    sample_rate,
    weighted,
)
from qcfmu.core.parameters import (
    LAWS,
    ON,
    SEMI_ACTIVE_LAWS,
    UNILATERAL,
    ParameterError,
    car_parameters,
    static_seat_deflection,
    static_tire_deflection,
    unknown_name_message,
)
from qcfmu.results import Result

#: The trapezoidal integral (numpy < 2 has only trapz).
trapezoid = getattr(np, "trapezoid", None) or np.trapz

#: Every metric of a run: name -> (unit, meaning).  The order is that of the CSV columns.
METRICS: dict[str, tuple[str, str]] = {
    "rms_a_h": ("m/s2", "RMS head acceleration"),
    "rms_a_b": ("m/s2", "RMS lower-body (seat) acceleration"),
    "rms_a_s": ("m/s2", "RMS sprung-mass acceleration"),
    "rms_a_u": ("m/s2", "RMS wheel acceleration"),
    "max_abs_z_h": ("m", "largest head displacement from equilibrium, either sign"),
    "rms_tire_deflection": ("m", "RMS dynamic tire deflection z_y - z_u"),
    "max_abs_tire_deflection": ("m", "largest |z_y - z_u|"),
    "max_tire_compression": ("m", "largest z_y - z_u"),
    "max_tire_extension": ("m", "largest z_u - z_y (lift-off where above delta_st)"),
    "min_tire_force": ("N", "smallest road force on the wheel, static load included"),
    "contact_lost_s": ("s", "time the wheel is off the road"),
    "min_seat_force": (
        "N",
        "smallest push of the seat cushion on the occupant, static load included",
    ),
    "seat_contact_lost_s": ("s", "time the seat cushion does not push on the occupant"),
    "max_stop_force": ("N", "largest force |stop_force| of a suspension stop"),
    "stop_contact_s": ("s", "time the suspension is on a stop"),
    "max_abs_suspension_travel": ("m", "largest suspension travel |z_s - z_u|"),
    "max_touchdown_velocity": ("m/s", "fastest landing v_y - v_u of the unilateral tire"),
    "rms_z_y": ("m", "RMS road height under the tire"),
    "rms_wheel_load_variation": (
        "1",
        "RMS wheel-load variation: dynamic tire force over the static wheel load",
    ),
    "aw_h": ("m/s2", "ISO 2631-1 Wk-weighted RMS head acceleration"),
    "vdv_h": ("m/s1.75", "ISO 2631-1 vibration dose value of the head, Wk"),
    "mtvv_h": ("m/s2", "ISO 2631-1 maximum transient vibration value of the head, Wk"),
    "mtvv_ratio_h": (
        "1",
        "MTVV / a_w of the head (ISO 2631-1 6.3.3: above 1.5 a_w underestimates)",
    ),
    "vdv_ratio_h": ("1", "VDV / (a_w T^(1/4)) of the head (6.3.3: above 1.75 a_w underestimates)"),
    "aw_b": ("m/s2", "Wk-weighted RMS acceleration of the seat surface (lower body)"),
    "vdv_b": ("m/s1.75", "ISO 2631-1 vibration dose value at the seat surface, Wk"),
    "mtvv_b": ("m/s2", "ISO 2631-1 maximum transient vibration value at the seat surface, Wk"),
    "mtvv_ratio_b": ("1", "MTVV / a_w at the seat surface (6.3.3: above 1.5 a_w underestimates)"),
    "vdv_ratio_b": ("1", "VDV / (a_w T^(1/4)) at the seat surface (6.3.3: above 1.75 likewise)"),
    "a8_b": ("m/s2", "daily exposure A(8) = aw_b sqrt(T_exp / 8 h) at the seat surface"),
    "vdv_daily_b": ("m/s1.75", "daily VDV = vdv_b (T_exp / T)^(1/4) at the seat surface"),
    "aw_s": ("m/s2", "Wk-weighted RMS acceleration of the seat's floor (sprung mass)"),
    "max_abs_F_act": ("N", "largest |F_act|, the actuator force"),
    "mean_power": ("W", "time-mean actuator power F_act (v_s - v_u)"),
    "dissipated_energy": ("J", "energy the suspension damper dissipates"),
}
METRIC_UNITS = {k: u for k, (u, _) in METRICS.items()}
#: The ride metrics of a bump study row, of the co-simulation and of the reference: those
#: before ``rms_z_y``.
METRIC_NAMES = tuple(itertools.takewhile(lambda k: k != "rms_z_y", METRICS))
#: The time each link of :func:`link_margins` is out of contact (a case where it is > 0 is
#: marked in the figures): the wheel off the road, the occupant off the seat, on a stop.
CONTACT_TIMES = {"tire": "contact_lost_s", "seat": "seat_contact_lost_s", "stops": "stop_contact_s"}
#: The links' contact figures (docs/hardware.md): the cushion's and the stops'.
LINK_METRICS = ("min_seat_force", "seat_contact_lost_s", "max_stop_force", "stop_contact_s")
#: The ISO 2631-1 figures (``comfort=True``); ``comfort_h``, ``comfort_b``: the Annex C
#: reactions (text).
COMFORT_METRICS = tuple(k for k in METRICS if k.startswith(("aw_", "vdv_", "mtvv_", "a8_")))
#: The health figures, for a daily exposure (``exposure_hours``).
HEALTH_METRICS = ("a8_b", "vdv_daily_b")
#: Old metric names and today's (refused with a "did you mean").
RENAMED = {
    "a_w_h": "aw_h",
    "a_w_head": "aw_h",
    "rms_a_head": "rms_a_h",
    "rms_road": "rms_z_y",
    "rms_td": "rms_tire_deflection",
    "max_td": "max_abs_tire_deflection",
    "max_travel": "max_abs_suspension_travel",
    "peak_F": "max_abs_F_act",
    "dissipated_J": "dissipated_energy",
    "a_w_floor": "aw_s",
    "a_w_seat": "aw_b",
}


def check_metric(name: str, valid: Iterable[str], what: str = "metric") -> str:
    """``name`` if it is one of ``valid``, else ParameterError with a "did you mean"."""
    valid = list(valid)
    if name in valid:
        return name
    new = RENAMED.get(name)
    if new in valid:
        raise ParameterError(
            f"unknown {what} {name!r}; did you mean {new!r}? ({name} is the old name of {new}; "
            f"valid: {', '.join(valid)})"
        )
    raise ParameterError(unknown_name_message(what, name, valid))


def relative_gap(value: float, reference: float) -> float:
    """|value - reference| / |reference| [-]: how far an engine's figure is from the exact
    reference's (a reference of 0 divides by 1e-300, so any difference counts)."""
    return abs(value - reference) / max(abs(reference), 1e-300)


def rms(t: np.ndarray, x: np.ndarray) -> float:
    """sqrt(1/T integral x^2 dt) by the trapezoidal rule; T = t[-1] - t[0] > 0."""
    return math.sqrt(time_mean(t, x * x))


def time_mean(t: np.ndarray, x: np.ndarray) -> float:
    """(1/T) integral x dt by the trapezoidal rule; T = t[-1] - t[0] > 0."""
    T = float(t[-1] - t[0])
    if not T > 0:
        raise ValueError("RMS needs a window of positive length")
    return float(trapezoid(x, t)) / T


def time_below_zero(t: np.ndarray, x: np.ndarray) -> float:
    """Total time [s] with x < 0, crossings by linear interpolation."""
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.size < 2:
        return 0.0
    a, b, dt = x[:-1], x[1:], np.diff(t)
    na, nb = a < 0, b < 0
    total = float(dt[na & nb].sum())
    cross = na != nb  # the segment crosses zero
    if cross.any():
        frac = a[cross] / (a[cross] - b[cross])  # where, as a fraction of the segment
        total += float((dt[cross] * np.where(na[cross], frac, 1.0 - frac)).sum())
    return total


def window(result: Result, t_from: float | None = None, t_to: float | None = None):
    """Boolean mask of samples in [t_from, t_to] (default: the road's t_enter to the end)."""
    t = result.time
    if t_from is None:
        road = result.meta.get("road")
        t_from = road.t_enter if road is not None else float(t[0])
    if t_to is None:
        t_to = float(t[-1])
    m = (t >= t_from - 1e-12) & (t <= t_to + 1e-12)
    if m.sum() < 2:
        raise ValueError(f"metric window [{t_from:g}, {t_to:g}] s holds fewer than 2 samples")
    return m, float(t[m][0]), float(t[m][-1])


# ------------------------------------------------------------- ISO 2631-1


def comfort_figures(
    aw: np.ndarray, fs: float, exposure_hours: float = DEFAULT_EXPOSURE_HOURS
) -> dict:
    """a_w, VDV, MTVV, their ratios, crest factor, comfort bands and the daily exposure
    of an already weighted signal.

    ``aw`` [m/s2] sampled at ``fs`` [Hz] (the record spans T = (N - 1) / fs);
    ``exposure_hours``: the daily exposure of the health figures; keys as
    :func:`comfort_metrics` without ``weighting``.  Issues CrestFactorWarning if
    the crest factor > 9.
    """
    aw = np.asarray(aw, dtype=float)
    n = aw.size
    dt = 1.0 / float(fs)
    t = np.arange(n) * dt
    sq = aw * aw
    a_rms = rms(t, aw)
    vdv = float(trapezoid(sq * sq, t)) ** 0.25
    peak = float(np.max(np.abs(aw)))
    notes: list[str] = []
    warns: list[str] = []
    n_win = int(round(MTVV_WINDOW * fs))  # intervals in a window
    if n - 1 < n_win:
        mtvv, mtvv_window, mtvv_time = a_rms, n * dt, n * dt
        notes.append(
            f"record ({n * dt:g} s) is shorter than the {MTVV_WINDOW:g} s MTVV window; "
            f"MTVV is the RMS of the whole record"
        )
    else:  # the trapezoidal RMS of every window of n_win intervals
        c = np.concatenate(([0.0], np.cumsum((sq[:-1] + sq[1:]) / 2)))
        running = (c[n_win:] - c[:-n_win]) / n_win
        k = int(np.argmax(running))
        mtvv = math.sqrt(max(float(running[k]), 0.0))
        mtvv_window = n_win * dt
        mtvv_time = (k + n_win) * dt  # end of the window, from the first sample
    if not a_rms > 0:
        warns.append(
            "the weighted signal is zero throughout (did the run end before the "
            "wheel reached the road profile?): a_w, VDV and MTVV are 0 and the crest "
            "factor is undefined"
        )
    crest = peak / a_rms if a_rms > 0 else float("nan")
    crest_warning = bool(a_rms > 0 and crest > CREST_FACTOR_LIMIT)
    if crest_warning:
        msg = (
            f"crest factor {crest:.3g} exceeds {CREST_FACTOR_LIMIT:g}: the RMS a_w may "
            f"underestimate the vibration (ISO 2631-1 6.2.1); use VDV and MTVV"
        )
        warns.append(msg)
        warnings.warn(msg, CrestFactorWarning, stacklevel=3)
    span = (n - 1) * dt  # T of the integrals
    mtvv_ratio = mtvv / a_rms if a_rms > 0 else float("nan")
    vdv_ratio = vdv / (a_rms * span**0.25) if a_rms > 0 else float("nan")
    return {
        "a_w": a_rms,
        "vdv": vdv,
        "mtvv": mtvv,
        "mtvv_ratio": mtvv_ratio,
        "vdv_ratio": vdv_ratio,
        "ratio_rule": ratio_rule(mtvv_ratio, vdv_ratio),
        "crest_factor": crest,
        "comfort": comfort_bands(a_rms),
        "crest_warning": crest_warning,
        **health_figures(a_rms, vdv, span, exposure_hours),
        "fs": float(fs),
        "peak": peak,
        "duration": n * dt,
        "n_samples": int(n),
        "mtvv_window": mtvv_window,
        "mtvv_time": mtvv_time,
        "notes": notes,
        "warnings": warns,
    }


def health_figures(a_w: float, vdv: float, duration: float, exposure_hours: float) -> dict:
    """The daily exposure of a record measured over ``duration`` [s], repeated for
    ``exposure_hours`` a day (Directive 2002/44/EC, ISO 2631-1 Annex B).

    ``a8`` = a_w sqrt(T_exp / 8 h) [m/s2]; ``vdv_daily`` = VDV (T_exp / T_meas)^(1/4)
    [m/s^1.75]; ``health``: both against the Directive's action and limit values
    (:func:`qcfmu.comfort.exposure_verdict`); ``exposure_hours`` as given.
    """
    hours = check_exposure_hours(exposure_hours)
    if not duration > 0:
        raise ValueError("the daily VDV needs a record of positive length")
    a8 = a_w * math.sqrt(hours / 8.0)
    vdv_daily = vdv * (hours * 3600.0 / duration) ** 0.25
    return {
        "exposure_hours": hours,
        "a8": a8,
        "vdv_daily": vdv_daily,
        "health": exposure_verdict(a8, vdv_daily),
    }


def comfort_metrics(
    time, accel, weighting: str | Weighting = "Wk", exposure_hours: float = DEFAULT_EXPOSURE_HOURS
) -> dict:
    """ISO 2631-1 figures of an acceleration record [m/s2] (``qcfmu comfort``).

    Returns ``a_w`` [m/s2], ``vdv`` [m/s^1.75], ``mtvv`` [m/s2], ``mtvv_ratio``
    (MTVV / a_w) and ``vdv_ratio`` (VDV / (a_w T^(1/4)), T the record's span [s]),
    ``ratio_rule`` (None when the basic method suffices, else why not: ISO 2631-1
    6.3.3, :func:`qcfmu.comfort.ratio_rule`), ``crest_factor``, ``comfort`` (the
    ISO 2631-1 Annex C band names), ``crest_warning`` (bool), the daily exposure
    for ``exposure_hours`` a day (``exposure_hours``, ``a8`` [m/s2], ``vdv_daily``
    [m/s^1.75], ``health``: :func:`health_figures`), ``weighting`` (name), ``fs``
    [Hz], and also ``peak`` (max |a_w|), ``duration`` (N/fs) [s], ``n_samples``,
    ``mtvv_window`` [s] (1, or the record length N/fs if shorter), ``mtvv_time``
    [s after the first sample, end of the MTVV window], ``notes`` and
    ``warnings`` (lists of strings).  The crest factor and the ratios are NaN for
    an all-zero record.  ``time`` [s] must be uniformly sampled (ValueError
    otherwise).
    """
    w = get_weighting(weighting)
    check_exposure_hours(exposure_hours)
    figures = comfort_figures(weighted(time, accel, w), sample_rate(time), exposure_hours)
    return {**figures, "weighting": w.name}


# ------------------------------------------------------------------ a run


def ride_metrics(
    result: Result,
    t_from: float | None = None,
    t_to: float | None = None,
    comfort: bool = True,
    exposure_hours: float = DEFAULT_EXPOSURE_HOURS,
) -> dict:
    """Every metric of :data:`METRICS` of ``result`` over its window, plus ``contact_lost``
    (bool), ``window_start``/``window_end`` [s] and, with ``comfort``, ``comfort_h`` and
    ``comfort_b``.

    ``comfort``: the ISO 2631-1 figures, the accelerations Wk-weighted from the
    start of the record (the car at rest), which must be uniformly sampled at
    500 Hz or more; without, the run's metrics need no weighting.  The seat
    surface's figures (``*_b``) are those of the lower body's acceleration a_b,
    the seat pan's motion while the occupant sits on it; its health figures are for
    the window repeated ``exposure_hours`` a day (:func:`health_figures`).  The actuator
    figures are zero for a run without ``F_act``; the dissipated energy is that
    of the passive damper C_s (v_s - v_u)^2, or, for a semi-active law, of the
    controlled damper: minus the integral of the power.
    """
    m, t0, t1 = window(result, t_from, t_to)
    t = result.time[m]
    s = {k: result[k][m] for k in ("tire_deflection", "tire_force")}
    params = result.meta.get("params") or {}
    if params.get("tire_contact") == UNILATERAL:  # in the air the force is 0: use the gap
        lost = time_below_zero(t, s["tire_deflection"] + static_tire_deflection(params))
    else:
        lost = time_below_zero(t, s["tire_force"])
    landing = result.signals.get("touchdown_velocity")
    out = {
        **{f"rms_{a}": rms(t, result[a][m]) for a in ("a_h", "a_b", "a_s", "a_u")},
        "max_abs_z_h": _max_abs(result["z_h"][m]),
        "rms_tire_deflection": rms(t, s["tire_deflection"]),
        "max_abs_tire_deflection": _max_abs(s["tire_deflection"]),
        "max_tire_compression": float(s["tire_deflection"].max()),
        "max_tire_extension": float(-s["tire_deflection"].min()),
        "min_tire_force": float(s["tire_force"].min()),
        "contact_lost_s": lost,
        "max_abs_suspension_travel": _max_abs(result["suspension_travel"][m]),
        "max_touchdown_velocity": float(max(landing[m].max(), 0.0)) if landing is not None else 0.0,
        "rms_z_y": rms(t, result["z_y"][m]),
        "rms_wheel_load_variation": rms(t, s["tire_force"] / static_wheel_load(params) - 1.0),
        **_links(result, m, params),
        **_actuator(result, m, params),
    }
    if comfort:
        out.update(_comfort(result, m, exposure_hours))
    out["contact_lost"] = bool(lost > 0)
    out["window_start"], out["window_end"] = t0, t1
    return out


def static_wheel_load(params: Mapping) -> float:
    """The static wheel load (M_h + M_b + M_s + M_u) g = K_t delta_st [N] (NaN if unknown)."""
    return float(params["K_t"]) * static_tire_deflection(params) if "K_t" in params else math.nan


def link_margins(result: Result, params: Mapping | None = None) -> dict[str, np.ndarray]:
    """Each link's contact margin over the run [N or m], below zero while it is off.

    ``tire``: the tire's compression d_t = delta_st + z_y - z_u [m] (the linear tire
    pulls, the unilateral one is in the air, where it is < 0); ``seat`` [N]: the linear
    cushion's push ``seat_force`` F_c (it pulls where < 0), for the unilateral cushion
    min(K_c d_c, F_c) with d_c = (M_h + M_b) g / K_c + z_s - z_b: below zero while it
    does not push, the occupant *released* (d_c > 0, F_c <= 0: rising faster than the
    cushion's damper lets it follow) or *separated* (d_c <= 0); ``stops``:
    min(s + stop_clearance_compression, stop_clearance_rebound - s) [m], s = z_s - z_u,
    with the stops on (on a stop where < 0), absent with them off.  ``params``: the
    run's car parameters (default: ``result.meta['params']``).
    """
    p = car_parameters(result.meta.get("params") if params is None else params)
    out = {"tire": static_tire_deflection(p) + result["tire_deflection"]}
    if p["seat_contact"] == UNILATERAL:
        d_c = static_seat_deflection(p) + result["z_s"] - result["z_b"]
        F_c = p["K_c"] * d_c + p["C_c"] * (result["v_s"] - result["v_b"])
        out["seat"] = np.minimum(p["K_c"] * d_c, F_c)
    else:
        out["seat"] = result["seat_force"]
    if p["bump_stops"] == ON:
        s = result["suspension_travel"]
        out["stops"] = np.minimum(
            s + p["stop_clearance_compression"], p["stop_clearance_rebound"] - s
        )
    return out


def _links(result: Result, m: np.ndarray, params: Mapping) -> dict:
    """The seat cushion's and the stops' figures of :data:`LINK_METRICS`."""
    t = result.time[m]
    margins = link_margins(result, params)
    stops = margins.get("stops")
    return {
        "min_seat_force": float(result["seat_force"][m].min()),
        "seat_contact_lost_s": time_below_zero(t, margins["seat"][m]),
        "max_stop_force": _max_abs(result["stop_force"][m]),
        "stop_contact_s": time_below_zero(t, stops[m]) if stops is not None else 0.0,
    }


def _max_abs(x: np.ndarray) -> float:
    return float(np.abs(x).max())


def _comfort(result: Result, m: np.ndarray, exposure_hours: float) -> dict:
    fs = sample_rate(result.time)
    out = {}
    for body in ("h", "b", "s"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", CrestFactorWarning)  # a_w is still reported
            w = weighted(result.time, result[f"a_{body}"], "Wk")[m]
            c = comfort_figures(w, fs, exposure_hours)
        out[f"aw_{body}"] = c["a_w"]
        if body == "s":  # the seat's floor: SEAT's denominator only
            continue
        for k in ("vdv", "mtvv", "mtvv_ratio", "vdv_ratio"):
            out[f"{k}_{body}"] = c[k]
        out[f"comfort_{body}"] = " / ".join(c["comfort"])
        if body == "b":  # health at the seat surface
            out.update(a8_b=c["a8"], vdv_daily_b=c["vdv_daily"])
    return out


def _actuator(result: Result, m: np.ndarray, params: Mapping) -> dict:
    t = result.time[m]
    force = result.signals.get("F_act")
    power = result.signals.get("power")
    law = (result.meta.get("controller") or {}).get("law")
    if power is not None and law is not None and LAWS[int(law) - 1] in SEMI_ACTIVE_LAWS:
        dissipated = -float(trapezoid(power[m], t))
    else:
        v_r = (result["v_s"] - result["v_u"])[m]
        dissipated = float(trapezoid(float(params.get("C_s", 0.0)) * v_r * v_r, t))
    return {
        "max_abs_F_act": _max_abs(force[m]) if force is not None else 0.0,
        "mean_power": time_mean(t, power[m]) if power is not None else 0.0,
        "dissipated_energy": dissipated,
    }
