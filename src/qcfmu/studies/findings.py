"""The paper's eight findings (docs/studies.md, docs/findings.md), each decided by a test on
study data.

Every decision function takes curves ``{label: (x, y)}`` (x ascending) and
returns a :class:`Finding`: whether the data show the claim, the exact test,
and the numbers that decide it.  The thresholds are module constants so the
report can state them.  Units: speeds km/h, C_s N.s/m, accelerations m/s2,
displacements m.

1. RMS head acceleration rises with speed, then levels off or falls (fig. 6).
   Per bump length: the maximum is not at the lowest speed and exceeds the
   value there; the least-squares slope over the top ``EDGE`` fraction of the
   speed range is <= ``LEVEL_RATIO`` x the slope over the bottom fraction.
2. Road holding (max |tire deflection|) worsens with speed, most sharply for
   the narrowest bump (fig. 7).  Per length: higher at the top speed than at
   the lowest and rising on >= ``MONOTONE_FRACTION`` of the grid steps; the
   narrowest bump has the largest rise (top speed minus lowest speed).
3. Head displacement (max |z_h|) peaks at a moderate speed, 10-20 km/h in the
   paper, then falls; it is larger for narrower bumps at low speed (fig. 8).
   Per length: the peak lies in ``PEAK_SPEEDS``, it is at least ``PEAK_RISE``
   (relative) above the value at the lowest speed and the value at the top
   speed is at least ``FALL`` below it; at the lowest speed the values strictly
   decrease as the length grows.
4. Against C_s, the RMS head acceleration is a bathtub with its minimum near
   1500 N.s/m (fig. 9, stated for every spring): per spring, the minimum lies
   in ``BATHTUB_WINDOW`` and both ends are >= ``BATHTUB_RISE`` above it; the
   softest spring (2500 N/m) is below every other curve at every C_s.
5. Head displacement falls steeply with C_s up to the knee (``KNEE`` = 1500)
   and then stays nearly flat (fig. 11).  Per spring: the drop from the
   lowest C_s to the knee is >= ``STEEP_DROP`` of the starting value, and the
   range (max - min) for C_s >= knee is <= ``FLAT_RATIO`` x that drop.
6. Road holding against C_s is best (least max |tire deflection|) at about
   C_s = 1500 N.s/m, best for the soft spring and worst for the hard one
   (fig. 10).  Per spring: the argmin over C_s lies in ``BATHTUB_WINDOW``; the
   softest spring is below and the stiffest above every other curve at every
   C_s.  The numbers also give the argmin of the RMS tire deflection.
7. Head displacement is smallest for the soft spring (fig. 11); the paper's
   conclusion says the soft spring comes "at the cost of high head
   displacement".  Shown (fig. 11's reading) if the softest spring's max |z_h|
   is the least of all springs at >= ``MAJORITY`` of the common C_s values; the
   conclusion's reading holds if it is the largest there.
8. The conclusion: K_s = 2500 N/m with C_s = 1500 N.s/m gives the best ride
   comfort and road holding.  Shown if, at that setting (the grid point
   nearest to it, which must be within ``NEAR`` of it), both RMS a_h and max
   |tire deflection| are within ``BEST_TOLERANCE`` of their minimum over the
   whole (K_s, C_s) grid.  The note says what each spring means for a car
   (:func:`spring_facts`) and flags the cars no one builds
   (:func:`qcfmu.reference.plausibility_warning`).

The paper does not say which bump its damping study used: :func:`evaluate` decides
findings 4-8 on each bump length of the damping study's rows (``Finding.condition``
says which); findings 1-3 compare the speed study's lengths in one test.  :data:`FINDINGS`
lists the decision functions, so a count of the findings comes from the code.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from qcfmu.core.parameters import car_parameters

EDGE = 0.25
LEVEL_RATIO = 0.25
MONOTONE_FRACTION = 0.8
FALL = 0.05
#: Where the paper places the peak of the head displacement against speed [km/h].
PEAK_SPEEDS = (10.0, 20.0)
PEAK_RISE = 0.05
BATHTUB_WINDOW = (1250.0, 1750.0)
BATHTUB_RISE = 0.02
KNEE = 1500.0
STEEP_DROP = 0.05
FLAT_RATIO = 0.3
MAJORITY = 0.8
BEST_TOLERANCE = 0.02
#: The setting the paper's conclusion recommends (K_s [N/m], C_s [N.s/m]).
RECOMMENDED = (2500.0, 1500.0)
#: How near (relative) the grid's spring must be to the recommended one to stand for it.
NEAR = 0.1
#: The damping study's springs in the paper [N/m].
PAPER_STIFFNESSES = (2500.0, 10000.0, 20000.0)

Curves = Mapping[float, tuple]
#: Each finding's claim and the paper's figure that shows it, by number.
CLAIMS = {
    1: ("RMS acceleration rises with speed, then levels off or falls", "fig06"),
    2: ("Road holding worsens with speed, most sharply for the 1 m bump", "fig07"),
    3: (
        "Head displacement peaks at a moderate speed (10-20 km/h), then falls; larger for "
        "narrower bumps at low speed",
        "fig08",
    ),
    4: (
        "RMS acceleration against C_s is a bathtub with its minimum near 1500 N.s/m; the soft "
        "spring (2500 N/m) gives the lowest RMS acceleration",
        "fig09",
    ),
    5: (
        "Head displacement falls steeply with C_s up to about 1500 N.s/m, then stays nearly flat",
        "fig11",
    ),
    6: (
        "Road holding against C_s is best (least tire deflection) at about C_s = 1500 "
        "N.s/m, best for the soft spring (2500 N/m) and worst for the hard one",
        "fig10",
    ),
    7: (
        "Head displacement is smallest for the soft spring (fig. 11), although the "
        "conclusion says the soft spring comes at the cost of high head displacement",
        "fig11",
    ),
    8: (
        "The conclusion: K_s = 2500 N/m with C_s = 1500 N.s/m gives the best ride comfort "
        "and road holding",
        "figs. 9-10",
    ),
}
#: How a finding's note names a curve of the speed study and of the damping study.
PER_LENGTH, PER_SPRING = "L = {:g} m", "K_s = {:g} N/m"
_TWO_SPRINGS = "needs at least 2 spring stiffnesses"


@dataclass
class Finding:
    """One claim, its test and the numbers that decide it."""

    number: int
    claim: str
    figure: str
    test: str
    shown: bool
    numbers: list = field(default_factory=list)
    note: str = ""  # e.g. which curves pass when not all do
    condition: str = ""  # the data it was decided on, e.g. "L = 1 m" (the damping study's)
    decided: bool = True  # False: the data cannot decide it (``shown`` is then False)

    @property
    def verdict(self) -> str:
        if not self.decided:
            return "not decided"
        return "shown" if self.shown else "not shown"


def _found(number: int, test: str, shown, numbers, note: str = "", **kw) -> Finding:
    """Finding ``number`` (its claim and figure from :data:`CLAIMS`)."""
    return Finding(number, *CLAIMS[number], test, bool(shown), numbers, note, **kw)


def _note(per_curve: dict, fmt: str) -> str:
    """'holds for X only' / 'fails for Y' when the per-curve verdicts differ."""
    good = [fmt.format(k) for k, v in per_curve.items() if v]
    bad = [fmt.format(k) for k, v in per_curve.items() if not v]
    if good and bad:
        return f"holds for {', '.join(good)}; not for {', '.join(bad)}"
    return ""


def _arrays(curves: Curves) -> dict:
    out = {}
    for label, (x, y) in curves.items():
        x, y = np.asarray(x, float), np.asarray(y, float)
        order = np.argsort(x)
        out[label] = (x[order], y[order])
    return out


def _slope(x, y) -> float:
    return float(np.polyfit(x, y, 1)[0]) if len(x) >= 2 else float("nan")


def finding1(curves: Curves) -> Finding:
    """RMS acceleration vs speed: rises, then levels off or falls (per bump length)."""
    test = (
        f"per length: argmax not at the lowest speed and max > value there; LSQ slope over "
        f"the top {EDGE:.0%} of the speed range <= {LEVEL_RATIO:g} x the slope over the "
        f"bottom {EDGE:.0%}"
    )
    nums, ok, per = [], bool(curves), {}
    for L, (x, y) in _arrays(curves).items():
        if len(x) < 4:
            nums.append(f"L={L:g} m: {len(x)} speeds, at least 4 needed")
            ok = False
            continue
        span = x[-1] - x[0]
        lo, hi = x <= x[0] + EDGE * span, x >= x[-1] - EDGE * span
        i = int(np.argmax(y))
        s_lo, s_hi = _slope(x[lo], y[lo]), _slope(x[hi], y[hi])
        rises = i > 0 and y[i] > y[0] and s_lo > 0
        levels = s_hi <= LEVEL_RATIO * s_lo
        per[L] = bool(rises and levels)
        nums.append(
            f"L={L:g} m: max {y[i]:.4g} m/s2 at {x[i]:g} km/h (vs {y[0]:.4g} at "
            f"{x[0]:g}); slope bottom {s_lo:.3g}, top {s_hi:.3g} m/s2 per km/h "
            f"(ratio {s_hi / s_lo if s_lo else float('nan'):.3g}) -> "
            f"{'yes' if rises and levels else 'no'}"
        )
    return _found(1, test, ok and all(per.values()), nums, _note(per, PER_LENGTH))


def finding2(curves: Curves) -> Finding:
    """Road holding vs speed: worsens, most sharply for the narrowest bump."""
    test = (
        f"per length: max |tire deflection| higher at the top speed than at the lowest and "
        f"rising on >= {MONOTONE_FRACTION:.0%} of the speed steps; the narrowest bump has "
        f"the largest rise (top minus lowest speed)"
    )
    arr = _arrays(curves)
    nums, ok, rise, per = [], len(arr) >= 2, {}, {}
    if len(arr) < 2:
        nums.append("needs at least 2 bump lengths")
    for L, (x, y) in arr.items():
        if len(x) < 2:
            nums.append(f"L={L:g} m: needs at least 2 speeds")
            ok = False
            continue
        frac = float(np.mean(np.diff(y) > 0))
        rise[L] = y[-1] - y[0]
        worse = rise[L] > 0 and frac >= MONOTONE_FRACTION
        per[L] = bool(worse)
        nums.append(
            f"L={L:g} m: {y[0] * 1e3:.3g} -> {y[-1] * 1e3:.3g} mm ({x[0]:g} -> "
            f"{x[-1]:g} km/h), rise {rise[L] * 1e3:.3g} mm, rising on {frac:.0%} of "
            f"steps -> {'yes' if worse else 'no'}"
        )
    if len(rise) >= 2:
        narrow = min(rise)
        sharpest = max(rise, key=rise.get)
        ok &= narrow == sharpest
        nums.append(
            f"largest rise: L={sharpest:g} m (narrowest L={narrow:g} m) -> "
            f"{'yes' if narrow == sharpest else 'no'}"
        )
    return _found(2, test, ok and all(per.values()), nums, _note(per, PER_LENGTH))


def finding3(curves: Curves) -> Finding:
    """Head displacement vs speed: a peak at 10-20 km/h, then a fall; narrower bumps higher
    at low speed."""
    lo_v, hi_v = PEAK_SPEEDS
    test = (
        f"per length: max |z_h| peaks at {lo_v:g}-{hi_v:g} km/h, >= {PEAK_RISE:.0%} above its "
        f"value at the lowest speed, and the value at the top speed is >= {FALL:.0%} below "
        f"the peak; at the lowest speed max |z_h| strictly decreases as the length grows"
    )
    arr = _arrays(curves)
    nums, ok, per = [], len(arr) >= 2, {}
    for L, (x, y) in arr.items():
        if len(x) < 3:
            nums.append(f"L={L:g} m: needs at least 3 speeds")
            ok = False
            continue
        i = int(np.argmax(y))
        rise = y[i] / y[0] - 1
        fall = 1 - y[-1] / y[i]
        where = lo_v <= x[i] <= hi_v
        good = where and rise >= PEAK_RISE and fall >= FALL
        per[L] = bool(good)
        near = x[y >= 0.99 * y[i]]  # where it is within 1 % of the peak
        nums.append(
            f"L={L:g} m: peak {y[i] * 1e3:.4g} mm at {x[i]:g} km/h "
            f"({'in' if where else 'outside'} {lo_v:g}-{hi_v:g}; within 1 % of it from "
            f"{near.min():g} to {near.max():g} km/h), {rise:.1%} above {x[0]:g} km/h, "
            f"{fall:.1%} lower at {x[-1]:g} km/h -> {'yes' if good else 'no'}"
        )
    if len(arr) >= 2:
        v0 = max(x[0] for x, _ in arr.values())  # lowest speed every curve has
        at = {L: float(np.interp(v0, x, y)) for L, (x, y) in sorted(arr.items())}
        vals = list(at.values())
        order = all(a > b for a, b in zip(vals, vals[1:]))
        ok &= order
        nums.append(
            f"at {v0:g} km/h: "
            + ", ".join(f"L={L:g} m {v * 1e3:.4g} mm" for L, v in at.items())
            + f" -> {'narrower is larger' if order else 'not ordered'}"
        )
    else:
        nums.append("needs at least 2 bump lengths")
    return _found(3, test, ok and all(per.values()), nums, _note(per, PER_LENGTH))


def _order_at_every_x(arr, k_ref, below: bool):
    """([(other K_s, count where k_ref is below (above) it, common points, largest k_ref's
    value minus the other's there (nan without common points))], whether k_ref is below
    (above) every other curve at every common point)."""
    xs, ys = arr[k_ref]
    out = []
    for k, (xo, yo) in arr.items():
        if k == k_ref:
            continue
        common = np.intersect1d(xs, xo)
        a, b = np.interp(common, xs, ys), np.interp(common, xo, yo)
        most = float(np.max(a - b)) if common.size else float("nan")
        out.append((k, int(np.sum(a < b) if below else np.sum(a > b)), len(common), most))
    return out, all(n == m and m > 0 for _, n, m, _ in out)


def finding4(curves: Curves) -> Finding:
    """RMS acceleration vs C_s: a bathtub near 1500 for every spring; the softest lowest."""
    lo_w, hi_w = BATHTUB_WINDOW
    test = (
        f"per spring: argmin of RMS a_h over C_s interior and in [{lo_w:g}, {hi_w:g}] "
        f"N.s/m, both ends >= {BATHTUB_RISE:.0%} above the minimum; softest spring below "
        f"every other curve at every C_s"
    )
    arr = _arrays(curves)
    if len(arr) < 2:
        return _found(4, test, False, [_TWO_SPRINGS])
    nums, per = [], {}
    for k, (x, y) in arr.items():
        i = int(np.argmin(y))
        per[k] = bool(
            0 < i < len(x) - 1
            and lo_w <= x[i] <= hi_w
            and min(y[0], y[-1]) >= (1 + BATHTUB_RISE) * y[i]
        )
        where = (
            "the lowest C_s tried"
            if i == 0
            else "the highest C_s tried"
            if i == len(x) - 1
            else f"C_s={x[i]:g} N.s/m"
        )
        nums.append(
            f"K_s={k:g} N/m: min {y[i]:.4g} m/s2 at {where}; ends {y[0]:.4g} (C_s={x[0]:g}) "
            f"and {y[-1]:.4g} (C_s={x[-1]:g}) -> {'bathtub' if per[k] else 'no'}"
        )
    k_soft = min(arr)
    below, lowest = _order_at_every_x(arr, k_soft, below=True)
    nums += [
        f"K_s={k_soft:g} below K_s={k:g} at {n}/{m} C_s values ("
        + (
            f"at least {-d:.3g} m/s2 lower everywhere"
            if d < 0
            else f"up to {d:.3g} m/s2 higher where it is not below"
        )
        + ")"
        for k, n, m, d in below
    ]
    ok = all(per.values()) and lowest
    return _found(4, test, ok, nums, _note(per, PER_SPRING))


def finding5(curves: Curves) -> Finding:
    """Head displacement vs C_s: steep fall up to the knee, then nearly flat (every spring)."""
    test = (
        f"per spring: max |z_h| drops from the lowest C_s to C_s={KNEE:g} by >= "
        f"{STEEP_DROP:.0%} of its starting value, and for C_s >= {KNEE:g} its range "
        f"(max - min) is <= {FLAT_RATIO:g} x that drop"
    )
    arr = _arrays(curves)
    nums, ok, per = [], bool(arr), {}
    for k, (x, y) in arr.items():
        if not (x[0] < KNEE < x[-1]):
            nums.append(f"K_s={k:g} N/m: the C_s grid must span {KNEE:g} N.s/m")
            ok = False
            continue
        y_knee = float(np.interp(KNEE, x, y))
        drop = y[0] - y_knee
        after = np.concatenate(([y_knee], y[x > KNEE]))
        rng = float(after.max() - after.min())
        good = drop >= STEEP_DROP * y[0] and rng <= FLAT_RATIO * drop
        per[k] = bool(good)
        change = (
            f"falls by {drop * 1e3:.3g} mm ({drop / y[0]:.1%})"
            if drop > 0
            else f"rises by {-drop * 1e3:.3g} mm ({-drop / y[0]:.1%})"
        )
        spread = f"{rng / drop:.2g} x the fall" if drop > 0 else "while it should have fallen"
        nums.append(
            f"K_s={k:g} N/m: {y[0] * 1e3:.4g} mm at C_s={x[0]:g} -> {y_knee * 1e3:.4g} "
            f"mm at {KNEE:g}: it {change}; above {KNEE:g} it varies by "
            f"{rng * 1e3:.3g} mm ({spread}) -> {'yes' if good else 'no'}"
        )
    return _found(5, test, ok and all(per.values()), nums, _note(per, PER_SPRING))


def finding6(curves: Curves, rms_curves: Curves | None = None) -> Finding:
    """Road holding vs C_s: best near 1500, best for the soft spring, worst for the hard one."""
    lo_w, hi_w = BATHTUB_WINDOW
    test = (
        f"per spring: argmin over C_s of max |tire deflection| in [{lo_w:g}, {hi_w:g}] "
        f"N.s/m; the softest spring below and the stiffest above every other curve at "
        f"every C_s"
    )
    arr = _arrays(curves)
    if len(arr) < 2:
        return _found(6, test, False, [_TWO_SPRINGS])
    nums, per = [], {}
    rms = _arrays(rms_curves) if rms_curves else {}
    for k, (x, y) in arr.items():
        i = int(np.argmin(y))
        per[k] = bool(0 < i < len(x) - 1 and lo_w <= x[i] <= hi_w)
        extra = ""
        if k in rms:
            xr, yr = rms[k]
            extra = (
                f"; least RMS tire deflection {yr.min() * 1e3:.4g} mm at C_s={xr[np.argmin(yr)]:g}"
            )
        nums.append(
            f"K_s={k:g} N/m: least max |tire deflection| {y[i] * 1e3:.4g} mm at "
            f"C_s={x[i]:g} N.s/m{extra} -> {'yes' if per[k] else 'no'}"
        )
    k_soft, k_hard = min(arr), max(arr)
    soft, soft_best = _order_at_every_x(arr, k_soft, below=True)
    hard, hard_worst = _order_at_every_x(arr, k_hard, below=False)
    nums += [f"K_s={k_soft:g} below K_s={k:g} at {n}/{m} C_s values" for k, n, m, _ in soft]
    nums += [f"K_s={k_hard:g} above K_s={k:g} at {n}/{m} C_s values" for k, n, m, _ in hard]
    ok = all(per.values()) and soft_best and hard_worst
    return _found(6, test, ok, nums, _note(per, PER_SPRING))


def finding7(curves: Curves) -> Finding:
    """Head displacement vs spring: least for the soft spring (fig. 11) or largest (conclusion)?"""
    test = (
        f"the softest spring's max |z_h| is the least of all springs at >= {MAJORITY:.0%} "
        f"of the common C_s values (fig. 11's reading; the conclusion's reading, 'at the "
        f"cost of high head displacement', needs it to be the largest)"
    )
    arr = _arrays(curves)
    if len(arr) < 2:
        return _found(7, test, False, [_TWO_SPRINGS])
    k_soft = min(arr)
    common = functools.reduce(np.intersect1d, [x for x, _ in arr.values()])
    vals = {k: np.interp(common, x, y) for k, (x, y) in arr.items()}
    stack = np.array([vals[k] for k in sorted(vals)])  # row 0: the softest spring
    least = float(np.mean(np.argmin(stack, axis=0) == 0)) if common.size else 0.0
    most = float(np.mean(np.argmax(stack, axis=0) == 0)) if common.size else 0.0
    nums = [
        f"K_s={k:g} N/m: max |z_h| {v.min() * 1e3:.4g} to {v.max() * 1e3:.4g} mm over "
        f"C_s {common[0]:g}-{common[-1]:g}"
        for k, v in sorted(vals.items())
    ]
    nums.append(
        f"K_s={k_soft:g} N/m has the least head displacement at {least:.0%} and the "
        f"largest at {most:.0%} of {common.size} C_s values"
    )
    shown = common.size > 0 and least >= MAJORITY
    if shown:
        note = "fig. 11 is right; the conclusion's 'cost of high head displacement' is not"
    elif most >= MAJORITY:
        note = "the conclusion is right ('high head displacement'); fig. 11's caption is not"
    else:
        note = "neither reading holds at most C_s values"
    return _found(7, test, shown, nums, note)


def spring_facts(stiffnesses, params: Mapping | None = None):
    """{K_s: (body natural frequency [Hz], static suspension deflection [m])}.

    Both from :mod:`qcfmu.reference`: the body frequency is that of the undamped
    car's body mode (:func:`qcfmu.reference.body_frequency`), the static deflection
    (M_h + M_b + M_s) g / K_s is how far the body's weight compresses the spring
    (:func:`qcfmu.reference.static_deflection`).
    """
    from qcfmu.reference import body_frequency, static_deflection  # heavy: scipy

    cars = {float(k): car_parameters({**dict(params or {}), "K_s": float(k)}) for k in stiffnesses}
    return {k: (body_frequency(p), static_deflection(p)) for k, p in cars.items()}


def spring_note(stiffnesses, params: Mapping | None = None, facts: bool = True) -> str:
    """Which springs no car has (:func:`qcfmu.reference.implausibility`) and what that
    means for the findings; with ``facts``, first one sentence per K_s: body natural
    frequency and static suspension deflection."""
    from qcfmu.reference import (  # heavy: scipy
        BODY_FREQUENCY_RANGE,
        MAX_STATIC_DEFLECTION,
        implausibility,
    )

    known = spring_facts(stiffnesses, params)
    parts = [
        f"K_s = {k:g} N/m: body mode {f:.2f} Hz, static deflection "
        + (f"{d * 1e3:.0f} mm" if d < 10 else f"{d:.4g} m")  # mm below 10 m
        for k, (f, d) in sorted(known.items())
    ]
    said = ["; ".join(parts) + " (static deflection = (M_h + M_b + M_s) g / K_s)"] if facts else []
    odd = [k for k in sorted(known) if implausibility({**dict(params or {}), "K_s": k})]
    if odd:
        lo, hi = BODY_FREQUENCY_RANGE
        car = (
            f"a car's body mode is {lo:g}-{hi:g} Hz and its static deflection at most "
            f"{MAX_STATIC_DEFLECTION:g} m; passenger cars have about 1-1.5 Hz and 0.1-0.25 m"
        )
        soft = min(known)
        if soft in odd:
            f, d = known[soft]
            sag = f"{d:.2g}" if d < 10 else f"{d:.0f}"
            said.append(
                f"K_s = {soft:g} N/m means a {sag} m static sag and a {f:.2g} Hz body "
                f"mode: no car has such a spring ({car}), so its being 'best' is a property "
                f"of the model, not advice"
            )
        others = [f"{k:g}" for k in odd if k != soft]
        if others:
            said.append(
                f"no car has K_s = {', '.join(others)} N/m either"
                if soft in odd
                else f"no car has K_s = {', '.join(others)} N/m ({car})"
            )
        if soft < 1000:
            said.append(f"K_s is in N/m: {soft:g} kN/m would be K_s = {soft * 1000:g}")
    return ". ".join(x[0].upper() + x[1:] for x in said)


def finding8(rms_rows, params: Mapping | None = None) -> Finding:
    """The conclusion's setting: best ride comfort and road holding at once?"""
    k0, c0 = RECOMMENDED
    test = (
        f"at the grid point nearest K_s = {k0:g} N/m, C_s = {c0:g} N.s/m (within "
        f"{NEAR:.0%} of both), both RMS a_h and max |tire deflection| within "
        f"{BEST_TOLERANCE:.0%} of their minimum over the whole (K_s, C_s) grid"
    )
    rows = list(rms_rows or [])
    if not rows:
        return _found(8, test, False, ["needs damping-study rows"])
    ks = sorted({r["K_s"] for r in rows})
    k_near = min(ks, key=lambda k: abs(k - k0))
    at_k = [r for r in rows if r["K_s"] == k_near]
    pick = min(at_k, key=lambda r: abs(r["C_s"] - c0))
    note = spring_note(ks, params, facts=False)
    nums = [f"setting: K_s = {pick['K_s']:g} N/m, C_s = {pick['C_s']:g} N.s/m"]
    far = [
        f"{name} = {got:g} {unit} is the grid's nearest to the paper's {want:g} {unit}"
        for name, got, want, unit in (
            ("K_s", pick["K_s"], k0, "N/m"),
            ("C_s", pick["C_s"], c0, "N.s/m"),
        )
        if abs(got - want) > NEAR * want
    ]
    if far:
        nums.append(
            f"{'; '.join(far)}: the grid does not hold the conclusion's setting, so it "
            f"cannot decide it (K_s is in N/m, C_s in N.s/m)"
        )
        return _found(8, test, False, nums, note, decided=False)
    ok = True
    for metric, unit, scale in (("rms_a_h", "m/s2", 1.0), ("max_abs_tire_deflection", "mm", 1e3)):
        best = min(rows, key=lambda r: r[metric])
        excess = pick[metric] / best[metric] - 1.0
        good = excess <= BEST_TOLERANCE
        ok &= good
        nums.append(
            f"{metric}: {pick[metric] * scale:.4g} {unit} there; grid minimum "
            f"{best[metric] * scale:.4g} {unit} at K_s = {best['K_s']:g}, C_s = "
            f"{best['C_s']:g} ({excess:+.1%}) -> {'yes' if good else 'no'}"
        )
    return _found(8, test, ok, nums, note)


def curves_of(rows, group: str, x: str, *ys: str) -> dict:
    """{group value: (x array, y array, ...)} from study rows (a y array per column of
    ``ys``), x ascending."""
    out: dict = {}
    for r in rows:
        out.setdefault(r[group], []).append((r[x], *(r[y] for y in ys)))
    return {g: tuple(np.array(v) for v in zip(*sorted(pts))) for g, pts in out.items()}


def evaluate(speed_rows=None, damping_rows=None, params: Mapping | None = None) -> list[Finding]:
    """The findings the given study rows can decide: 1-3 from the speed study's, 4-8 from
    the damping study's, each of those once per bump length of its rows (longest first;
    ``Finding.condition`` names the length), in the order of their numbers.

    ``params``: the damping study's fixed car parameters (for finding 8's note).
    """
    out = []
    if speed_rows:
        vs_speed = functools.partial(curves_of, speed_rows, "length", "speed_kmh")
        out.append(finding1(vs_speed("rms_a_h")))
        out.append(finding2(vs_speed("max_abs_tire_deflection")))
        out.append(finding3(vs_speed("max_abs_z_h")))
    if damping_rows:
        per_length = []
        for L in sorted({r["length"] for r in damping_rows}, reverse=True):
            rows = [r for r in damping_rows if r["length"] == L]
            vs_damping = functools.partial(curves_of, rows, "K_s", "C_s")
            found = [
                finding4(vs_damping("rms_a_h")),
                finding5(vs_damping("max_abs_z_h")),
                finding6(vs_damping("max_abs_tire_deflection"), vs_damping("rms_tire_deflection")),
                finding7(vs_damping("max_abs_z_h")),
                finding8(rows, params),
            ]
            for f in found:
                f.condition = f"L = {L:g} m"
            per_length += found
        out += sorted(per_length, key=lambda f: f.number)  # stable: lengths stay in order
    return out


#: The paper's findings, by number: the decision function of each.
FINDINGS = (finding1, finding2, finding3, finding4, finding5, finding6, finding7, finding8)
