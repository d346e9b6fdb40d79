"""Ride comfort as ISO 2631-1 measures it: frequency weighting and metrics.

Frequency weightings (ISO 2631-1 section 6 / ISO 8041; Wb from BS 6841 /
ISO 2631-4) are defined as analog filters, the cascade of

- a band-limiting high-pass, ``1 / (1 + w1/(Q s) + (w1/s)^2)``, Q = 1/sqrt2,
- a band-limiting low-pass, ``1 / (1 + s/(Q w2) + (s/w2)^2)``, Q = 1/sqrt2,
- the acceleration-velocity transition
  ``K (1 + s/w3) / (1 + s/(Q4 w4) + (s/w4)^2)``,
- the upward step
  ``(1 + s/(Q5 w5) + (s/w5)^2) / (1 + s/(Q6 w6) + (s/w6)^2) (w5/w6)^2``,

with ``w = 2 pi f`` and the constants of :data:`WEIGHTINGS` (Wk: vertical,
seated/standing/recumbent; Wd: horizontal; Wb: vertical, railway/BS 6841).
:func:`analog_response` evaluates the cascade exactly; e.g. ``|Wk(6.31 Hz)| =
1.054`` (the ISO 8041 table value).

Discretisation (how :func:`digital_filter` turns the analog cascade into a
causal IIR filter for a uniformly sampled signal, sample rate ``fs``)
-------------------------------------------------------------------------
The filter is designed by a *magnitude-matching frequency mapping*: with
``u = sin^2(pi f / fs)``, the digital magnitude at frequency ``f`` equals the
analog magnitude at the mapped frequency ``F(f)`` given by

    (2 pi F / (2 fs))^2 = u / (1 - u/3)

which is the (1,1) Pade approximant of the exact relation
``(2 pi f / (2 fs))^2 = arcsin^2(sqrt u) = u + u^2/3 + 8 u^3/45 + ...``.
Because ``u/(1 - u/3)`` is a bilinear function of ``u`` and ``|H(j w)|^2`` of
each analog section is a ratio of polynomials in ``w^2`` of degree <= 2, the
mapped squared magnitude is again that of a digital biquad; its minimum-phase
factor is found root by root (an analog pole or zero ``s_k`` gives the
``u``-root ``r = -s_k^2 / (4 fs^2 - s_k^2 / 3)``; the digital root is the
solution of ``z^2 - (2 - 4 r) z + 1 = 0`` inside the unit circle; every excess
pole of a section adds a zero at ``u = 3``, ``z = 2 sqrt6 - 5``).  Compared
with the bilinear transform (frequency error ``tan(x)/x - 1 ~ x^2/3`` with
``x = pi f/fs``: 2.2 % at 80 Hz, 1000 Hz, i.e. a 1.4 % magnitude error for
Wk even with per-section pre-warping) the frequency error is

    F(f)/f - 1 = -x^4/30 + O(x^6)       (x = pi f / fs)

e.g. -1.3e-4 at 80 Hz for fs = 1000 Hz.  The magnitude error is that times the
local log-log slope of the weighting (|slope| < 2): at fs = 1000 Hz the digital
magnitude is within 0.022 % (0.0019 dB) of the analog cascade from 0.5 to
80 Hz for Wk, Wd and Wb, and within 0.07 % up to 100 Hz; at the minimum sample
rate :func:`min_sample_rate` (500 Hz = 5 f2) within 0.36 % (0.031 dB) to
80 Hz and 1.2 % to 100 Hz.  The tests check these bounds against the analog
cascade.  Above about fs/4 the mapping compresses: the Nyquist frequency shows
the analog magnitude at ``F = sqrt(1.5)/pi fs = 0.39 fs``, where every
weighting is below 0.03 for fs >= 500 Hz.

Phase: the minimum-phase digital filter runs about 1.15 samples *ahead* of the
analog one (1.2 samples as fs grows); a one-sample delay is part of the
filter, so the digital phase is the analog phase to within a lead of about
0.15-0.2 samples: within 5 degrees from 0.5 to 80 Hz at fs = 1000 Hz (6 degrees
at 500 Hz).  The comfort metrics do not depend on a constant time shift.

The filter starts from rest (zero state): the signal is taken as zero before
the first sample, so a record that starts with a non-zero or moving
acceleration produces a start-up transient (the 0.4 Hz high-pass decays as
exp(-1.78 t), ~8 s to 1e-6).

The comfort figures of a weighted signal (a_w, VDV, MTVV, crest factor) are
computed in :mod:`qcfmu.metrics` (:func:`qcfmu.metrics.comfort_metrics`), with
the one RMS of qcfmu; this module gives them the weighting, the constants
(:data:`MTVV_WINDOW`, :data:`CREST_FACTOR_LIMIT`) and the ISO 2631-1 Annex C
reactions (:func:`comfort_bands`, :data:`COMFORT_BANDS`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from qcfmu.core.parameters import ParameterError, unknown_name_message

_Q_BUTTER = 1.0 / math.sqrt(2.0)


@dataclass(frozen=True)
class Weighting:
    """Constants of one frequency weighting [Hz, -]; ``f5 = None`` means no upward step."""

    name: str
    description: str
    f1: float
    f2: float
    f3: float
    f4: float
    Q4: float
    f5: float | None = None
    Q5: float | None = None
    f6: float | None = None
    Q6: float | None = None
    K: float = 1.0

    def sections(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Analog sections as (numerator, denominator) polynomials in s, highest power first."""
        w1, w2, w3, w4 = (2 * math.pi * f for f in (self.f1, self.f2, self.f3, self.f4))
        q = _Q_BUTTER
        secs = [
            # high-pass  (s/w1)^2 / ((s/w1)^2 + s/(q w1) + 1)
            ([1 / w1**2, 0.0, 0.0], [1 / w1**2, 1 / (q * w1), 1.0]),
            # low-pass   1 / ((s/w2)^2 + s/(q w2) + 1)
            ([1.0], [1 / w2**2, 1 / (q * w2), 1.0]),
            # acceleration-velocity transition
            ([self.K / w3, self.K], [1 / w4**2, 1 / (self.Q4 * w4), 1.0]),
        ]
        if self.f5 is not None:
            w5, w6 = 2 * math.pi * self.f5, 2 * math.pi * self.f6
            g = (w5 / w6) ** 2
            secs.append(([g / w5**2, g / (self.Q5 * w5), g], [1 / w6**2, 1 / (self.Q6 * w6), 1.0]))
        return [(np.asarray(b, float), np.asarray(a, float)) for b, a in secs]


#: The constants of each weighting (ISO 2631-1: Wk, Wd; BS 6841: Wb): f1, f2, f3, f4 [Hz],
#: Q4, then those of the upward step, f5 [Hz], Q5, f6 [Hz], Q6, and K (Wd has no step).
_CONSTANTS = {
    "Wk": (0.4, 100.0, 12.5, 12.5, 0.63, 2.37, 0.91, 3.35, 0.91, 1.0),
    "Wd": (0.4, 100.0, 2.0, 2.0, 0.63),
    "Wb": (0.4, 100.0, 16.0, 16.0, 0.55, 2.5, 0.9, 4.0, 0.95, 1.024),
}
_DESCRIPTIONS = {
    "Wk": "vertical (z) whole-body vibration, ISO 2631-1",
    "Wd": "horizontal (x, y) whole-body vibration, ISO 2631-1",
    "Wb": "vertical vibration, railway vehicles (BS 6841, ISO 2631-4)",
}
#: The frequency weightings, by name.
WEIGHTINGS: dict[str, Weighting] = {
    name: Weighting(name, _DESCRIPTIONS[name], *constants) for name, constants in _CONSTANTS.items()
}

#: ISO 2631-1 Annex C comfort reactions: (name, lower, upper) in m/s2.  A band
#: with both limits contains lower <= a_w <= upper; the first contains
#: a_w < 0.315 ("less than") and the last a_w > 2 ("greater than").
COMFORT_BANDS: tuple[tuple[str, float | None, float | None], ...] = (
    ("not uncomfortable", None, 0.315),
    ("a little uncomfortable", 0.315, 0.63),
    ("fairly uncomfortable", 0.5, 1.0),
    ("uncomfortable", 0.8, 1.6),
    ("very uncomfortable", 1.25, 2.5),
    ("extremely uncomfortable", 2.0, None),
)

#: Crest factor above which ISO 2631-1 says the RMS method may underestimate.
CREST_FACTOR_LIMIT = 9.0
#: Running-RMS integration time of the MTVV [s].
MTVV_WINDOW = 1.0
#: ISO 2631-1 6.3.3: above either ratio the basic method (a_w) underestimates the
#: vibration's effect and the additional methods (VDV, MTVV) are to be used:
#: MTVV / a_w and VDV / (a_w T^(1/4)), T the measurement duration [s].
MTVV_RATIO_LIMIT = 1.5
VDV_RATIO_LIMIT = 1.75
#: Directive 2002/44/EC, whole-body vibration: the daily exposure action and limit
#: values, as A(8) [m/s2] and as the daily VDV [m/s^1.75].
A8_ACTION = 0.5
A8_LIMIT = 1.15
VDV_ACTION = 9.1
VDV_LIMIT = 21.0
#: Daily exposure [h] of the health figures unless another is given: the Directive's
#: reference day of 8 h (for which A(8) equals a_w).
DEFAULT_EXPOSURE_HOURS = 8.0
#: Largest accepted relative deviation of a time step from the mean step.
MAX_JITTER = 1.0e-6
#: Fewest samples a record may have.
MIN_SAMPLES = 4
#: Highest sample rate the filter design is verified for [Hz].
MAX_SAMPLE_RATE = 1.0e6
#: min_sample_rate = this factor times the low-pass corner f2.
_MIN_FS_FACTOR = 5.0
#: Pade coefficient of the frequency mapping (see the module docstring).
_BETA = 1.0 / 3.0


class CrestFactorWarning(UserWarning):
    """The weighted signal's crest factor exceeds 9: prefer VDV / MTVV to a_w."""


def get_weighting(name: str | Weighting) -> Weighting:
    """The :class:`Weighting` called ``name``; ParameterError suggests the nearest name."""
    if isinstance(name, Weighting):
        return name
    try:
        return WEIGHTINGS[name]
    except (KeyError, TypeError):
        raise ParameterError(
            unknown_name_message("frequency weighting", str(name), WEIGHTINGS)
        ) from None


def analog_response(weighting: str | Weighting, f: np.ndarray | float) -> np.ndarray:
    """Complex analog response W(j 2 pi f) of the weighting at frequencies ``f`` [Hz]."""
    w = get_weighting(weighting)
    s = 2j * math.pi * np.asarray(f, dtype=float)
    h = np.ones_like(s)
    for b, a in w.sections():
        h = h * np.polyval(b, s) / np.polyval(a, s)
    return h


def analog_magnitude(weighting: str | Weighting, f: np.ndarray | float) -> np.ndarray:
    """|W(j 2 pi f)| of the analog weighting at ``f`` [Hz]."""
    return np.abs(analog_response(weighting, f))


def mapped_frequency(f: np.ndarray | float, fs: float) -> np.ndarray:
    """The analog frequency F [Hz] whose magnitude the digital filter shows at ``f``.

    ``(pi F / fs)^2 = u / (1 - u/3)``, ``u = sin^2(pi f / fs)``; F/f - 1 ~ -(pi f/fs)^4/30.
    """
    u = np.sin(np.pi * np.asarray(f, dtype=float) / fs) ** 2
    return fs / np.pi * np.sqrt(u / (1.0 - _BETA * u))


def min_sample_rate(weighting: str | Weighting) -> float:
    """Lowest accepted sample rate [Hz]: 5 f2 (500 Hz), so the digital magnitude is
    within 0.4 % of the analog one up to 80 Hz (and 1.2 % up to f2 = 100 Hz)."""
    return _MIN_FS_FACTOR * get_weighting(weighting).f2


def max_sample_interval(weighting: str | Weighting = "Wk") -> float:
    """Largest sampling interval [s] the weighting accepts: 1 / :func:`min_sample_rate`."""
    return 1.0 / min_sample_rate(weighting)


def check_sample_interval(h: float) -> float:
    """``h`` [s] if a signal sampled every ``h`` can be Wk-weighted, else ParameterError.

    The message names ``--comm-step``, the value and the largest allowed interval.
    """
    top = max_sample_interval()
    if not (isinstance(h, (int, float)) and math.isfinite(h) and 0 < h <= top * (1 + 1e-12)):
        raise ParameterError(
            f"--comm-step: communication step = {h!r} s is outside its allowed range "
            f"(0, {top:g}] s here: the comfort columns (ISO 2631-1 weighting Wk) need a "
            f"sample rate of at least {min_sample_rate('Wk'):g} Hz, so the largest step is "
            f"{top:g} s"
        )
    return float(h)


def _check_fs(w: Weighting, fs: float) -> float:
    try:
        fs = float(fs)
    except (TypeError, ValueError):
        raise ValueError(f"sample rate fs = {fs!r} is not a number") from None
    lo = min_sample_rate(w)
    if not math.isfinite(fs) or fs < lo or fs > MAX_SAMPLE_RATE:
        raise ValueError(
            f"sample rate {fs:g} Hz is outside the allowed range [{lo:g}, {MAX_SAMPLE_RATE:g}] Hz "
            f"for weighting {w.name} (the digital filter needs fs >= {_MIN_FS_FACTOR:g} x its "
            f"{w.f2:g} Hz band limit to stay within 0.4 % of ISO 2631-1 up to 80 Hz); "
            f"resample the record"
        )
    return fs


def _digital_root(s_roots: np.ndarray, fs: float) -> np.ndarray:
    """Digital roots (inside or on the unit circle) for analog roots ``s_roots``."""
    rv = -(np.asarray(s_roots, dtype=complex) ** 2)  # roots in w^2
    r = rv / (4.0 * fs * fs + _BETA * rv)  # roots in u = sin^2(w T / 2)
    sq = 2.0 * np.sqrt(r * r - r)
    z1, z2 = (1.0 - 2.0 * r) - sq, (1.0 - 2.0 * r) + sq  # z^2 - (2 - 4r) z + 1 = 0
    return np.where(np.abs(z1) <= np.abs(z2), z1, z2)


def digital_filter(weighting: str | Weighting, fs: float) -> np.ndarray:
    """Second-order sections (scipy ``sos``) of the weighting at sample rate ``fs`` [Hz].

    Magnitude-matching frequency mapping plus a one-sample delay; see the
    module docstring for the method and its error.  ValueError if ``fs`` is
    below :func:`min_sample_rate` or above :data:`MAX_SAMPLE_RATE`.
    """
    w = get_weighting(weighting)
    return _digital_filter(w, _check_fs(w, fs)).copy()


@functools.lru_cache(maxsize=64)
def _digital_filter(w: Weighting, fs: float) -> np.ndarray:
    """:func:`digital_filter` of a checked weighting and rate, designed once per pair."""
    z_inf = 2.0 * math.sqrt(6.0) - 5.0  # image of s = infinity (u = 3)
    zeros, poles = [], []
    for b, a in w.sections():
        sz = np.roots(np.trim_zeros(b, "f"))
        sp = np.roots(a)
        zeros.extend(_digital_root(sz, fs))
        zeros.extend([z_inf] * (len(sp) - len(sz)))
        poles.extend(_digital_root(sp, fs))
    zeros, poles = np.array(zeros), np.array(poles)
    # gain: match the analog magnitude at the mapped frequency of f_ref (exact identity)
    f_ref = math.sqrt(w.f1 * w.f2)
    e = np.exp(2j * math.pi * f_ref / fs)
    h_unit = np.abs(np.prod(1.0 - zeros / e) / np.prod(1.0 - poles / e))
    gain = float(analog_magnitude(w, mapped_frequency(f_ref, fs))) / h_unit
    from scipy.signal import zpk2sos  # heavy: scipy (~1 s to import)

    sos = zpk2sos(zeros, poles, gain)
    delay = np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0]])  # z^-1
    return np.vstack([sos, delay])


def digital_response(weighting: str | Weighting, fs: float, f: np.ndarray | float) -> np.ndarray:
    """Complex response of :func:`digital_filter` at frequencies ``f`` [Hz]."""
    f = np.asarray(f, dtype=float)
    from scipy.signal import sosfreqz  # heavy: scipy

    _, h = sosfreqz(digital_filter(weighting, fs), worN=np.atleast_1d(f), fs=fs)
    return h.reshape(f.shape)


def sample_rate(time: Sequence[float] | np.ndarray) -> float:
    """Sample rate [Hz] of a uniformly sampled, increasing time vector [s].

    ValueError if it has fewer than MIN_SAMPLES samples, is not 1-D, not finite,
    not increasing, or its steps deviate from the mean step by more than
    MAX_JITTER (relative).
    """
    t = _as_1d("time", time)
    if t.size < MIN_SAMPLES:
        raise ValueError(f"time has {t.size} samples; at least {MIN_SAMPLES} are needed")
    _check_finite("time", t, t)
    dt_all = np.diff(t)
    if np.any(dt_all <= 0):
        i = int(np.argmax(dt_all <= 0))
        raise ValueError(
            f"time must be strictly increasing; it goes from {t[i]:.9g} s to "
            f"{t[i + 1]:.9g} s at index {i + 1}"
        )
    dt = (t[-1] - t[0]) / (t.size - 1)
    jitter = np.abs(dt_all - dt) / dt
    i = int(np.argmax(jitter))
    if jitter[i] > MAX_JITTER:
        raise ValueError(
            f"time is not uniformly sampled: step {dt_all[i]:.9g} s at index {i + 1} differs from the "
            f"mean step {dt:.9g} s by {jitter[i]:.3g} (relative); allowed at most {MAX_JITTER:g}"
        )
    return 1.0 / dt


def _as_1d(what: str, x: object) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a 1-D array of numbers") from None
    if a.ndim != 1:
        raise ValueError(f"{what} must be a 1-D array; got shape {a.shape}")
    return a


def _check_finite(what: str, x: np.ndarray, t: np.ndarray) -> None:
    bad = ~np.isfinite(x)
    if bad.any():
        i = int(np.argmax(bad))
        where = f" (time {t[i]:.9g} s)" if what != "time" and np.isfinite(t[i]) else ""
        raise ValueError(
            f"{what} contains {np.count_nonzero(bad)} non-finite value(s) (NaN or inf); "
            f"first at index {i}{where}"
        )


def _validate(time, accel) -> tuple[np.ndarray, float]:
    fs = sample_rate(time)
    t = np.asarray(time, dtype=float)
    a = _as_1d("accel", accel)
    if a.shape != t.shape:
        raise ValueError(f"accel has {a.size} samples but time has {t.size}")
    _check_finite("accel", a, t)
    return a, fs


def weighted(time, accel, weighting: str | Weighting = "Wk") -> np.ndarray:
    """The frequency-weighted acceleration [m/s2], same length as ``accel``.

    ``time`` [s] must be uniformly sampled; the filter starts from rest.
    """
    w = get_weighting(weighting)
    a, fs = _validate(time, accel)
    from scipy.signal import sosfilt  # heavy: scipy

    return sosfilt(digital_filter(w, fs), a)


def comfort_bands(a_w: float) -> list[str]:
    """Names of the ISO 2631-1 Annex C reactions whose range contains ``a_w`` [m/s2]."""
    x = float(a_w)
    if not math.isfinite(x) or x < 0:
        raise ValueError(f"a_w = {a_w!r} must be a finite number >= 0 m/s2")
    return [
        name
        for name, lo, hi in COMFORT_BANDS
        if (x < hi if lo is None else x > lo if hi is None else lo <= x <= hi)
    ]


def ratio_rule(mtvv_ratio: float, vdv_ratio: float) -> str | None:
    """ISO 2631-1 6.3.3: None if the basic method (a_w) suffices, else why it does not.

    ``mtvv_ratio`` = MTVV / a_w, ``vdv_ratio`` = VDV / (a_w T^(1/4)) (T in s).  When
    MTVV / a_w > 1.5 or VDV / (a_w T^(1/4)) > 1.75 the basic method underestimates and
    the record is judged by VDV and MTVV (the sentence says so and gives the ratios).
    A ratio that is not a number (an all-zero record) decides nothing.
    """
    over = []
    if mtvv_ratio > MTVV_RATIO_LIMIT:
        over.append(f"MTVV/a_w = {mtvv_ratio:.3g} > {MTVV_RATIO_LIMIT:g}")
    if vdv_ratio > VDV_RATIO_LIMIT:
        over.append(f"VDV/(a_w T^1/4) = {vdv_ratio:.3g} > {VDV_RATIO_LIMIT:g}")
    if not over:
        return None
    return (
        f"{' and '.join(over)}: the basic method (a_w) underestimates (ISO 2631-1 6.3.3); "
        f"judge by VDV and MTVV"
    )


def check_exposure_hours(hours: float, option: str = "--exposure-hours") -> float:
    """The daily exposure [h] if it is in (0, 24], else ParameterError naming ``option``."""
    try:
        h = float(hours)
    except (TypeError, ValueError):
        h = math.nan
    if not (math.isfinite(h) and 0 < h <= 24):
        raise ParameterError(
            f"{option}: daily exposure = {hours!r} h is outside its allowed range (0, 24] h"
        )
    return h


#: How a daily exposure compares with the Directive's values, in the order of severity.
EXPOSURE_LEVELS = ("within the action value", "above the action value", "above the limit value")


def exposure_level(x: float, action: float, limit: float) -> int:
    """0 if ``x`` <= ``action``, 1 if above it (the employer must act), 2 if above ``limit``
    (no worker may be exposed to it): an index into :data:`EXPOSURE_LEVELS`."""
    return 2 if x > limit else 1 if x > action else 0


def exposure_verdict(a8: float, vdv_daily: float) -> str:
    """The daily exposure against Directive 2002/44/EC: A(8) [m/s2] and the daily VDV
    [m/s^1.75] each within the action value, above it, or above the limit value."""
    parts = []
    for name, x, unit, action, limit in (
        ("A(8)", a8, "m/s2", A8_ACTION, A8_LIMIT),
        ("daily VDV", vdv_daily, "m/s^1.75", VDV_ACTION, VDV_LIMIT),
    ):
        level = exposure_level(x, action, limit)
        parts.append(
            f"{name} {x:.3g} {unit} {EXPOSURE_LEVELS[level]} {(action, action, limit)[level]:g}"
        )
    return "; ".join(parts) + " (Directive 2002/44/EC)"
