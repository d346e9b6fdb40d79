"""Frequency response of the car: transmissibility of every body from the road.

The car is linear, so a road ``z_y = h sin(2 pi f t)`` drives, in steady
state, each body at the same frequency with gain ``|G(f)|`` and phase
``arg G(f)``.  ``G`` comes from the exact state space of the reference solver
(:func:`qcfmu.reference.state_space`, ``x' = A x + b z_y``) by python-control:
``G(j w) = C (j w I - A)^-1 b + D`` for the outputs

- ``z_h z_b z_s z_u`` [m per m of road]: displacement transmissibility,
- ``a_h`` [m/s2 per m of road]: head acceleration (``-w^2 G_z_h``).

Phases are in degrees, unwrapped along the frequency axis from the lowest
frequency (the displacements start near 0 deg, the acceleration near 180 deg).
:func:`weighted_head` multiplies the head's acceleration by the ISO 2631-1 Wk
weighting (:mod:`qcfmu.comfort`): the part of the road the occupant feels.

:func:`sine_dwell_response` extracts the steady-state gain and phase from a
time record of a sine road (profile ``sine`` of :class:`qcfmu.core.road.RoadSpec`),
by a least-squares fit of ``alpha sin + beta cos + const`` over whole periods;
the tests check the FMUs' co-simulation against :func:`response` with it.

:func:`seat_transmissibility` gives SEAT (seat effective amplitude
transmissibility): the ratio of the Wk-weighted RMS acceleration of the lower
body (on the seat) to that of the sprung mass (the floor), from the frequency
response times a road's displacement PSD.

With piecewise-linear links (docs/hardware.md) the response is that of the car
linearised about rest (:func:`about_rest`): the tire and the cushion linear, the
stops off, the bilinear damper replaced by its small-amplitude describing function.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from qcfmu.comfort import analog_magnitude
from qcfmu.core.parameters import BILINEAR, car_parameters, nonlinear_links
from qcfmu.metrics import trapezoid
from qcfmu.reference import modes, state_space
from qcfmu.results import write_csv_atomic

#: The responses of :func:`response`, in CSV order.
SIGNALS: tuple[str, ...] = ("z_h", "z_b", "z_s", "z_u", "a_h")
#: All outputs the state-space model provides (SIGNALS plus the other accelerations).
_ALL = ("z_h", "z_b", "z_s", "z_u", "a_h", "a_b", "a_s", "a_u")
UNITS = {
    **{s: "m/m" for s in ("z_h", "z_b", "z_s", "z_u")},
    **{s: "(m/s2)/m" for s in ("a_h", "a_b", "a_s", "a_u")},
}
#: Default band [Hz] and number of log-spaced frequencies.
F_MIN, F_MAX, N_FREQUENCIES = 0.1, 80.0, 400
#: Highest frequency accepted [Hz] (far above any mode; keeps j w I - A well scaled).
_F_LIMIT = 1.0e5


def frequencies(f_min: float = F_MIN, f_max: float = F_MAX, n: int = N_FREQUENCIES) -> np.ndarray:
    """``n`` log-spaced frequencies [Hz] from ``f_min`` to ``f_max`` (both included)."""
    for what, f in (("lowest frequency", f_min), ("highest frequency", f_max)):
        if not (isinstance(f, (int, float)) and math.isfinite(f) and 0 < f <= _F_LIMIT):
            raise ValueError(f"{what} = {f!r} Hz is outside its allowed range (0, {_F_LIMIT:g}] Hz")
    if not f_max > f_min:
        raise ValueError(
            f"highest frequency {f_max!r} Hz must exceed lowest frequency {f_min!r} Hz"
        )
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= 100_000:
        raise ValueError(f"number of frequencies = {n!r} is outside its allowed range [2, 100000]")
    return np.logspace(math.log10(f_min), math.log10(f_max), n)


def check_frequencies(f: Sequence[float] | np.ndarray) -> np.ndarray:
    """``f`` as a 1-D array of finite frequencies in (0, 1e5] Hz, ascending."""
    try:
        arr = np.asarray(f, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("frequencies must be a 1-D sequence of numbers [Hz]") from None
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError("frequencies must be a non-empty 1-D sequence [Hz]")
    bad = arr[~(np.isfinite(arr) & (arr > 0) & (arr <= _F_LIMIT))]
    if bad.size:
        raise ValueError(
            f"frequency {bad[0]!r} Hz is outside its allowed range (0, {_F_LIMIT:g}] Hz"
        )
    if np.any(np.diff(arr) <= 0):
        raise ValueError("frequencies must be strictly ascending")
    return arr


def _ignored(p: Mapping[str, float]) -> dict[str, str]:
    """What the linearisation about rest drops, per piecewise-linear link."""
    return {
        "tire": "the unilateral tire's lift-off (the tire is K_t d_t: valid while the wheel "
        "stays on the road)",
        "seat_cushion": "the unilateral seat cushion's release and separation (the cushion is "
        "K_c d_c + C_c (v_s - v_b): valid while the occupant stays on the seat)",
        "damper": f"the bilinear damper's asymmetry and its high slopes beyond v_knee = "
        f"{p['v_knee']:g} m/s (the damper is C_s = (C_s_rebound + C_s_compression) / 2 = "
        f"{_mean_slope(p):g} N.s/m, its describing function below the knee)",
        "bump_stops": f"the bump stops (off at rest: the suspension is free within "
        f"{p['stop_clearance_compression'] * 1e3:g} mm of compression and "
        f"{p['stop_clearance_rebound'] * 1e3:g} mm of extension)",
    }


def _mean_slope(p: Mapping[str, float]) -> float:
    """The bilinear damper's describing function below the knee [N.s/m]: the in-phase
    fundamental of C_s_rebound w (w > 0), C_s_compression w (w < 0) under w = W sin(wt)."""
    return 0.5 * (p["C_s_rebound"] + p["C_s_compression"])


def about_rest(params: Mapping[str, float] | None = None) -> tuple[dict, str | None]:
    """The car linearised about rest (its static equilibrium) and what that ignores.

    Returns (parameters, note): for the paper's linear links the parameters unchanged and
    None; with piecewise-linear links (docs/hardware.md) the parameters whose linear terms
    are those at rest (C_s the bilinear damper's mean low-speed slope) and a sentence
    naming each link's behaviour the linear model leaves out.
    """
    p = car_parameters(params)
    links = nonlinear_links(p)
    if not links:
        return p, None
    q = dict(p)
    if p["damper"] == BILINEAR:
        q["C_s"] = _mean_slope(p)
    ignored = _ignored(p)
    note = (
        "linearises the car about rest (its static equilibrium), so it ignores "
        + "; ".join(ignored[link] for link in links)
        + ". The time-domain commands (simulate, reference, the studies) solve these links."
    )
    return q, note


def system(params: Mapping[str, float] | None = None):
    """The car as a python-control StateSpace: input z_y [m], outputs ``_ALL``."""
    import control  # heavy optional-looking dependency: imported on first use (~1 s)

    A, b = state_space(car_parameters(params))
    n = A.shape[0] // 2
    C = np.zeros((len(_ALL), 2 * n))
    D = np.zeros((len(_ALL), 1))
    C[:n, :n] = np.eye(n)  # displacements
    C[n:, :] = A[n:, :]  # accelerations: rows of x'' = A x + b z_y
    D[n:, 0] = b[n:]
    return control.ss(A, b[:, None], C, D, inputs=["z_y"], outputs=list(_ALL))


@dataclass
class FrequencyResponse:
    """Complex transmissibility ``G[signal]`` at ``frequency`` [Hz] (see UNITS)."""

    frequency: np.ndarray
    G: dict[str, np.ndarray]
    params: dict

    def gain(self, signal: str) -> np.ndarray:
        return np.abs(self.G[signal])

    def phase(self, signal: str) -> np.ndarray:
        """Phase [deg], unwrapped from the lowest frequency."""
        return np.degrees(np.unwrap(np.angle(self.G[signal])))

    def table(self) -> dict[str, np.ndarray]:
        """The CSV columns: frequency, then <signal>_gain and <signal>_phase per SIGNALS."""
        out = {"frequency": self.frequency}
        for s in SIGNALS:
            out[f"{s}_gain"] = self.gain(s)
            out[f"{s}_phase"] = self.phase(s)
        return out

    def to_csv(self, path) -> Path:
        return write_csv_atomic(path, self.table())

    def natural_frequencies(self) -> list[tuple[float, float]]:
        """(f_n [Hz], damping ratio) of the car's oscillatory modes."""
        return [(f, z) for f, z, ev in modes(self.params) if abs(ev.imag) > 0]

    def weighted_head(self) -> np.ndarray:
        """|Wk(f)| |a_h / z_y| [(m/s2)/m]: the Wk-weighted head transmissibility."""
        return analog_magnitude("Wk", self.frequency) * self.gain("a_h")


def response(
    params: Mapping[str, float] | None = None, freqs: Sequence[float] | np.ndarray | None = None
) -> FrequencyResponse:
    """The car's frequency response from the road at ``freqs`` [Hz] (default 0.1-80 Hz),
    linearised about rest (:func:`about_rest`)."""
    p, _ = about_rest(params)
    f = frequencies() if freqs is None else check_frequencies(freqs)
    resp = system(p).frequency_response(2.0 * math.pi * f)
    H = np.asarray(resp.complex).reshape(len(_ALL), f.size)  # (outputs, freqs), one input
    return FrequencyResponse(f, {s: H[i] for i, s in enumerate(_ALL)}, p)


def sine_dwell_response(
    time: np.ndarray,
    signal: np.ndarray,
    frequency: float,
    amplitude: float,
    t_start: float,
    periods: int | None = None,
) -> complex:
    """Steady-state complex gain of ``signal`` to the road ``amplitude sin(w (t - t_start))``.

    Fits ``alpha sin(w tau) + beta cos(w tau) + c`` (tau = t - t_start) by least
    squares to the last ``periods`` whole periods of the record (default: as many
    as fit in its second half); returns ``(alpha + j beta) / amplitude``, i.e.
    ``|G| exp(j phase)`` with ``signal = amplitude |G| sin(w tau + phase)``.
    """
    t = np.asarray(time, dtype=float)
    y = np.asarray(signal, dtype=float)
    if not (math.isfinite(frequency) and frequency > 0 and amplitude > 0):
        raise ValueError("frequency and amplitude must be positive and finite")
    T = 1.0 / frequency
    span = t[-1] - max(t[0], t_start)
    if periods is None:
        periods = int(math.floor(0.5 * span / T))
    if periods < 1 or periods * T > span * (1 + 1e-12):
        raise ValueError(
            f"the record ({span:g} s after the road starts) holds fewer than one "
            f"period of {frequency:g} Hz"
        )
    m = t >= t[-1] - periods * T - 1e-9 * T
    w = 2.0 * math.pi * frequency
    tau = t[m] - t_start
    X = np.column_stack([np.sin(w * tau), np.cos(w * tau), np.ones(tau.size)])
    (alpha, beta, _), *_ = np.linalg.lstsq(X, y[m], rcond=None)
    return complex(alpha, beta) / amplitude


def seat_transmissibility(
    params: Mapping[str, float] | None,
    speed: float,
    road_psd,
    n_min: float,
    n_max: float,
    points: int = 4000,
) -> dict:
    """SEAT and the Wk-weighted a_w of seat and floor for a random road, from the FRF.

    ``road_psd(n)`` is the one-sided displacement PSD [m^3] at spatial frequency
    n [cycles/m]; at speed v [m/s] the temporal PSD is ``Gd(f / v) / v`` [m^2/Hz]
    with f = v n, over n_min..n_max.  a_w^2 = integral |Wk|^2 |G_a|^2 G_t df
    (trapezoidal rule on ``points`` log-spaced frequencies).  SEAT = a_w(a_b) / a_w(a_s).
    """
    f = np.logspace(math.log10(n_min * speed), math.log10(n_max * speed), points)
    fr = response(params, f)
    Gt = np.asarray(road_psd(f / speed), dtype=float) / speed
    wk2 = analog_magnitude("Wk", f) ** 2
    aw = {
        f"aw_{s[-1]}": math.sqrt(float(trapezoid(wk2 * np.abs(fr.G[s]) ** 2 * Gt, f)))
        for s in ("a_b", "a_s", "a_h")
    }
    return {**aw, "seat": aw["aw_b"] / aw["aw_s"]}
