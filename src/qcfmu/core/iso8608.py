"""ISO 8608 random road: the roughness classes and the deterministic wave table.

This module defines the *input* of the ``iso8608`` road profile: which cosine
waves make up the road.  It does not evaluate the road; the road FMU
(:mod:`qcfmu.core.road`) and the exact reference (:mod:`qcfmu.reference`) each
evaluate the same wave table their own way.  It is bundled into
RoadProfile.fmu.

Displacement PSD (ISO 8608, one-sided, spatial frequency n in cycles/m)::

    Gd(n) = Gd(n0) (n / n0)**-w,    n0 = 0.1 cycles/m,  waviness w = 2

with Gd(n0) the *geometric mean* of the class (:data:`GD0`): A 16e-6,
B 64e-6, C 256e-6, D 1024e-6, E 4096e-6, F 16384e-6, G 65536e-6,
H 262144e-6 m^3 (each class spans a factor 4, from GD0/2 to 2 GD0; its limits
are :func:`class_limits`).

The wave table -- the generator's contract
------------------------------------------
From (roughness class k = 1..8, seed, number of waves N, band [n_min, n_max])
the table is, for i = 0 .. N-1::

    dn    = (n_max - n_min) / N                      [cycles/m]
    n_i   = n_min + (i + 1/2) dn                     (bin mid-points)
    A_i   = sqrt(2 Gd(n_i) dn)                       [m]  (one-sided PSD)
    phi_i = 2 pi u_i,   u_i = (r_i >> 11) * 2**-53   [rad]

where r_0, r_1, ... are the first N 64-bit outputs of numpy's PCG64 bit
generator seeded through ``numpy.random.SeedSequence(seed)``, i.e.
``u = numpy.random.default_rng(seed).random(N)`` (the 53-bit doubles of the
PCG64 stream; nothing else is drawn).  The phases depend on (seed, N) only,
so the same seed gives the same road *shape* at every class, scaled by
sqrt(GD0[k] / GD0[A]) = 2**(k-1); amplitudes depend on (class, band, N).

The raw profile is ``z(x) = sum_i A_i cos(2 pi n_i x + phi_i)``; its variance
is ``sum_i A_i**2 / 2 = sum_i Gd(n_i) dn``, the mid-point rule for the integral
of Gd over the band.  The road profile of :mod:`qcfmu.core.road` starts it at zero
(``z(x) - z(0)``); see there.

The default band is ISO 8608's, 0.011 to 2.83 cycles/m (wavelengths 91 m to
0.35 m); the default 1000 waves give dn = 2.82e-3 cycles/m, so the profile
repeats (up to a common phase shift of every wave) after 1/dn = 355 m: use
sections shorter than that, or more waves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .parameters import road_spec

#: Class letters in the order of their integer codes (roughness 1 = A, ... 8 = H).
CLASSES = "ABCDEFGH"
#: Reference spatial frequency [cycles/m].
N0 = 0.1
#: Waviness (exponent of the PSD).
WAVINESS = 2.0
#: Geometric-mean Gd(n0) of each class [m^3]: 16e-6 * 4**(k-1).
GD0: dict[str, float] = {c: 16.0e-6 * 4.0**i for i, c in enumerate(CLASSES)}
#: ISO 8608's spatial band [cycles/m] and the default number of waves (the
#: defaults of the road parameters n_min, n_max, waves in qcfmu.core.parameters).
N_MIN = road_spec("n_min").default
N_MAX = road_spec("n_max").default
WAVES = int(road_spec("waves").default)


def class_code(roughness: int | str) -> int:
    """Integer code 1..8 of a class given as 1..8 or 'A'..'H' (any case)."""
    if isinstance(roughness, str):
        s = roughness.strip().upper()
        if len(s) == 1 and s in CLASSES:
            return CLASSES.index(s) + 1
        if s.isdigit():
            roughness = int(s)
    if isinstance(roughness, (int, np.integer)) and not isinstance(roughness, bool):
        if 1 <= int(roughness) <= len(CLASSES):
            return int(roughness)
    raise ValueError(f"roughness = {roughness!r} is outside its allowed range: 1..8 or A..H")


def class_letter(roughness: int | str) -> str:
    return CLASSES[class_code(roughness) - 1]


def gd0(roughness: int | str) -> float:
    """Geometric-mean Gd(n0) [m^3] of a class (1..8 or 'A'..'H')."""
    return GD0[class_letter(roughness)]


def class_limits(roughness: int | str) -> tuple[float, float]:
    """(lower, upper) Gd(n0) limits of a class [m^3]: GD0/2 and 2 GD0."""
    g = gd0(roughness)
    return g / 2.0, g * 2.0


def psd(n, roughness: int | str):
    """ISO 8608 displacement PSD Gd(n) [m^3] at spatial frequency n [cycles/m]."""
    return gd0(roughness) * (np.asarray(n, dtype=float) / N0) ** (-WAVINESS)


def band_variance(roughness: int | str, n_min: float = N_MIN, n_max: float = N_MAX) -> float:
    """Exact integral of Gd over [n_min, n_max] [m^2] (w = 2): Gd0 n0^2 (1/n_min - 1/n_max)."""
    return gd0(roughness) * N0**2 * (1.0 / n_min - 1.0 / n_max)


def phases(seed: int, waves: int) -> np.ndarray:
    """The N phases [rad] of the contract: 2 pi * default_rng(seed).random(N)."""
    raw = np.random.PCG64(np.random.SeedSequence(int(seed))).random_raw(int(waves))
    u = (np.asarray(raw, dtype=np.uint64) >> np.uint64(11)).astype(np.float64) * 2.0**-53
    return 2.0 * math.pi * u


@dataclass(frozen=True, eq=False)
class WaveTable:
    """The cosine waves of an ISO 8608 road (read-only arrays, length ``waves``)."""

    roughness: int
    seed: int
    waves: int
    n_min: float
    n_max: float
    dn: float
    n: np.ndarray  # spatial frequencies [cycles/m]
    amplitude: np.ndarray  # [m]
    phase: np.ndarray  # [rad]

    @property
    def variance(self) -> float:
        """sum A_i^2 / 2 [m^2] (the raw profile's mean square)."""
        return float(np.sum(self.amplitude**2) / 2.0)


@lru_cache(maxsize=64)
def _table(roughness: int, seed: int, waves: int, n_min: float, n_max: float) -> WaveTable:
    dn = (n_max - n_min) / waves
    n = n_min + (np.arange(waves) + 0.5) * dn
    amp = np.sqrt(2.0 * psd(n, roughness) * dn)
    ph = phases(seed, waves)
    for a in (n, amp, ph):
        a.setflags(write=False)
    return WaveTable(roughness, seed, waves, n_min, n_max, dn, n, amp, ph)


def wave_table(
    roughness: int | str, seed: int, waves: int = WAVES, n_min: float = N_MIN, n_max: float = N_MAX
) -> WaveTable:
    """The wave table of the contract above (cached; arrays are read-only)."""
    k = class_code(roughness)
    if isinstance(seed, bool) or int(seed) != seed or not 0 <= int(seed) <= 2**31 - 1:
        raise ValueError(f"seed = {seed!r} is outside its allowed range [0, 2147483647]")
    if isinstance(waves, bool) or int(waves) != waves or int(waves) < 1:
        raise ValueError(f"waves = {waves!r} is outside its allowed range [1, inf)")
    n_min, n_max = float(n_min), float(n_max)
    if not (math.isfinite(n_min) and math.isfinite(n_max) and 0.0 < n_min < n_max):
        raise ValueError(
            f"band [n_min, n_max] = [{n_min!r}, {n_max!r}] cycles/m must satisfy 0 < n_min < n_max"
        )
    return _table(k, int(seed), int(waves), n_min, n_max)
