"""Ride metrics of a run: the one RMS and metric window of qcfmu (docs/metrics.md).

All metrics are computed over a window that starts when the wheel meets the
profile (``RoadSpec.t_enter``) and ends at the end of the run (by default 3 s
after the wheel leaves the profile); the window is returned with the figures.
Time integrals use the trapezoidal rule on the (uniform) output grid, so
``rms(x) = sqrt((1/T) * integral of x(t)^2 dt)``; every RMS of the studies
(bump and ISO 8608) is this one.

- ``rms_a_h``, ``rms_a_b``, ``rms_a_s``, ``rms_a_u`` [m/s2]: RMS vertical
  acceleration of head, lower body, sprung mass, wheel.  The head's is the
  headline ride-comfort figure.
- ``max_abs_z_h`` [m]: largest head displacement from equilibrium, either sign.
- ``rms_tire_deflection``, ``max_abs_tire_deflection`` [m]: dynamic tire
  deflection z_y - z_u (road holding; smaller is better).
- ``max_tire_compression``, ``max_tire_extension`` [m]: the largest z_y - z_u
  and the largest z_u - z_y (the two signs of max |tire deflection|).  The wheel
  leaves the road where the extension exceeds the static tire deflection
  delta_st = (M_h + M_b + M_s + M_u) g / K_t.
- ``min_tire_force`` [N]: smallest road force on the wheel, static load
  included; negative means the (linear) tire pulled, i.e. the wheel left the road.
- ``contact_lost_s`` [s]: total time the wheel is off the road (airborne
  time): with the linear tire the time with tire_force < 0 (it pulls), with
  the unilateral tire the time with the gap delta_st + z_y - z_u < 0 (in the
  air, tire_force = 0); crossings located by linear interpolation between
  samples; ``contact_lost`` is whether it is > 0.
- ``max_touchdown_velocity`` [m/s]: the fastest landing, the largest closing
  speed v_y - v_u at a touchdown of the unilateral tire (0 when it never lands
  again, and always 0 for the linear tire).
- ``max_abs_suspension_travel`` [m]: largest |z_s - z_u|.
"""

from __future__ import annotations

import math

import numpy as np

from qcfmu.core.parameters import UNILATERAL, static_tire_deflection
from qcfmu.results import Result

_trapezoid = getattr(np, "trapezoid", None) or np.trapz  # numpy < 2 has only trapz

METRIC_NAMES = (
    "rms_a_h",
    "rms_a_b",
    "rms_a_s",
    "rms_a_u",
    "max_abs_z_h",
    "rms_tire_deflection",
    "max_abs_tire_deflection",
    "max_tire_compression",
    "max_tire_extension",
    "min_tire_force",
    "contact_lost_s",
    "max_abs_suspension_travel",
    "max_touchdown_velocity",
)

METRIC_UNITS = {
    "rms_a_h": "m/s2",
    "rms_a_b": "m/s2",
    "rms_a_s": "m/s2",
    "rms_a_u": "m/s2",
    "max_abs_z_h": "m",
    "rms_tire_deflection": "m",
    "max_abs_tire_deflection": "m",
    "max_tire_compression": "m",
    "max_tire_extension": "m",
    "min_tire_force": "N",
    "contact_lost_s": "s",
    "max_abs_suspension_travel": "m",
    "max_touchdown_velocity": "m/s",
}


def rms(t: np.ndarray, x: np.ndarray) -> float:
    """sqrt(1/T integral x^2 dt) by the trapezoidal rule; T = t[-1] - t[0] > 0."""
    T = float(t[-1] - t[0])
    if not T > 0:
        raise ValueError("RMS needs a window of positive length")
    return math.sqrt(float(_trapezoid(x * x, t)) / T)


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


def ride_metrics(result: Result, t_from: float | None = None, t_to: float | None = None) -> dict:
    """All METRIC_NAMES of ``result`` plus ``window_start``/``window_end`` [s]."""
    m, t0, t1 = window(result, t_from, t_to)
    t = result.time[m]
    s = {
        k: result[k][m]
        for k in (
            "a_h",
            "a_b",
            "a_s",
            "a_u",
            "z_h",
            "tire_deflection",
            "tire_force",
            "suspension_travel",
        )
    }
    params = result.meta.get("params") or {}
    if params.get("tire_contact") == UNILATERAL:  # in the air the force is 0: use the gap
        gap = s["tire_deflection"] + static_tire_deflection(params)
        lost = time_below_zero(t, gap)
    else:
        lost = time_below_zero(t, s["tire_force"])
    landing = result.signals.get("touchdown_velocity")
    out = {
        "rms_a_h": rms(t, s["a_h"]),
        "rms_a_b": rms(t, s["a_b"]),
        "rms_a_s": rms(t, s["a_s"]),
        "rms_a_u": rms(t, s["a_u"]),
        "max_abs_z_h": float(np.abs(s["z_h"]).max()),
        "rms_tire_deflection": rms(t, s["tire_deflection"]),
        "max_abs_tire_deflection": float(np.abs(s["tire_deflection"]).max()),
        "max_tire_compression": float(s["tire_deflection"].max()),
        "max_tire_extension": float(-s["tire_deflection"].min()),
        "min_tire_force": float(s["tire_force"].min()),
        "contact_lost_s": lost,
        "max_abs_suspension_travel": float(np.abs(s["suspension_travel"]).max()),
        "max_touchdown_velocity": float(max(landing[m].max(), 0.0)) if landing is not None else 0.0,
    }
    out["contact_lost"] = bool(lost > 0)
    out["window_start"], out["window_end"] = t0, t1
    return out
