"""Where the linear tire stops being right: wheel lift-off in a study, and the two tire models.

The paper's tire is a linear spring: where its force K_t (delta_st + z_y - z_u)
would be negative it pulls the wheel down, which no tire does.  A study row
with ``contact_lost = 1`` is such a case.  :func:`contact_lines` says for which
lengths and speeds (or springs and dampings) it happens; :func:`model_changes`
compares each figure's metric between the linear tire and the unilateral tire
(``tire_contact = unilateral``, the wheel leaves the road) case by case.
"""

from __future__ import annotations

from qcfmu.metrics import CONTACT_TIMES, METRIC_UNITS
from qcfmu.plots import contact_words
from qcfmu.results import markdown_table
from qcfmu.studies.figures import _AXES, FIGURES

#: The headline metrics compared between the two tire models (figs. 6-11 and the tire).
HEADLINE = ("rms_a_h", "max_abs_tire_deflection", "max_abs_z_h", "min_tire_force", "contact_lost_s")
#: Relative change above which two cases "differ" (the two references take different
#: integration paths, so identical physics agrees to ~1e-11 only).
DIFFER = 1e-9
#: How the tables write a metric of each SI unit of :data:`qcfmu.metrics.METRIC_UNITS`:
#: (display unit, scale from SI).
_DISPLAY = {"m/s2": ("m/s²", 1.0), "m": ("mm", 1e3), "N": ("N", 1.0), "s": ("ms", 1e3)}


def _unit(metric: str) -> tuple[str, float]:
    """(display unit, scale) of ``metric`` (a unit not in :data:`_DISPLAY` as it is)."""
    si = METRIC_UNITS[metric]
    return _DISPLAY.get(si, (si, 1.0))


def _ranges(values) -> str:
    """'15-40' style runs of consecutive grid values."""
    v = sorted(values)
    if not v:
        return "none"
    return ", ".join(f"{a:g}" if a == b else f"{a:g} to {b:g}" for a, b in _runs(v))


def _runs(v):
    step = min((round(b - a, 9) for a, b in zip(v, v[1:])), default=0.0)
    out, start = [], v[0]
    for a, b in zip(v, v[1:]):
        if round(b - a, 9) > step:
            out.append((start, a))
            start = b
    out.append((start, v[-1]))
    return out


#: Per link: its extreme force and the words for it and for its contact time
#: (:data:`qcfmu.metrics.CONTACT_TIMES`; see :func:`contact_lines`).
_CONTACT = {
    "tire": ("min_tire_force", "least tire force", "longest time off the road"),
    "seat": ("min_seat_force", "least seat force", "longest time off the seat"),
    "stops": ("max_stop_force", "largest stop force", "longest time on a stop"),
}


def contact_lines(study: str, rows, kind: str = "tire", params=None) -> list[str]:
    """Markdown lines: in how many cases link ``kind`` ('tire', 'seat', 'stops') was out of
    contact (its contact time > 0), then per curve where, its extreme force and its
    longest time out; ``params``: the study's car (the words of its links' models)."""
    time_col, (force_col, force_words, time_words) = CONTACT_TIMES[kind], _CONTACT[kind]
    group, x, _, fmt = _AXES[study]
    unit = "km/h" if study == "speed" else "N·s/m"
    extreme = max if kind == "stops" else min
    by: dict = {}
    for r in rows:
        by.setdefault(r[group], []).append(r)
    what = contact_words(kind, params)
    total = sum(r[time_col] > 0 for r in rows)
    lines = [f"{what[0].upper()}{what[1:]} in {total} of {len(rows)} cases."]
    for g, rs in sorted(by.items()):
        lost = [r for r in rs if r[time_col] > 0]
        label = fmt.format(g).replace("$", "")
        worst = extreme(lost or rs, key=lambda r: r[force_col])
        if not lost:
            lines.append(f"- {label}: never ({force_words} {worst[force_col]:.0f} N)")
            continue
        longest = max(lost, key=lambda r: r[time_col])
        lines.append(
            f"- {label}: at {_ranges([r[x] for r in lost])} {unit} ({len(lost)} of "
            f"{len(rs)}); {force_words} {worst[force_col]:.0f} N at "
            f"{worst[x]:g} {unit}; {time_words} "
            f"{longest[time_col] * 1e3:.1f} ms at {longest[x]:g} {unit}"
        )
    return lines


def model_changes(study: str, linear_rows, unilateral_rows, metrics=HEADLINE) -> list[dict]:
    """Per metric: the largest change other - base (exact reference values) over the
    cases both have, where it is, and in how many cases the two differ at all (the base:
    ``linear_rows``, the other: ``unilateral_rows``; keys ``linear``, ``unilateral``)."""
    group, x, _, _ = _AXES[study]
    uni = {(r[group], r[x]): r for r in unilateral_rows}
    pairs = [(r, uni[(r[group], r[x])]) for r in linear_rows if (r[group], r[x]) in uni]
    out = []
    for m in metrics:
        best, n_diff = None, 0
        for r, u in pairs:
            a, b = r[f"ref_{m}"], u[f"ref_{m}"]
            d = b - a
            if abs(d) > DIFFER * max(abs(a), abs(b), 1e-300):
                n_diff += 1
            if best is None or abs(d) > abs(best["change"]):
                best = dict(
                    metric=m, change=d, linear=a, unilateral=b, **{group: r[group], x: r[x]}
                )
        if best is not None:
            best.update(cases=len(pairs), differ=n_diff)
            out.append(best)
    return out


def model_change_lines(
    study: str, linear_rows, unilateral_rows, labels=("linear", "unilateral"), metrics=HEADLINE
) -> list[str]:
    """A Markdown table of :func:`model_changes`, one row per metric; ``labels``: the
    words of the base and the other model (the tire's by default)."""
    group, x, _, fmt = _AXES[study]
    base, other = labels
    figs = {f[1]: f"fig. {f[0]}" for f in FIGURES[study]}
    changes = model_changes(study, linear_rows, unilateral_rows, metrics)
    if changes and not any(c["differ"] for c in changes):
        tire = labels == ("linear", "unilateral")
        return [
            f"The two {'tire models' if tire else 'models'} agree in all {changes[0]['cases']} "
            f"cases ({'the wheel never leaves the road; ' if tire else ''}largest relative "
            f"difference below {DIFFER:g})."
        ]
    header = [
        "metric",
        "figure",
        "cases that differ",
        f"largest change ({other} − {base})",
        "where",
        f"{base} → {other}",
    ]
    cells = []
    for c in changes:
        unit, scale = _unit(c["metric"])
        rel = f" ({c['change'] / abs(c['linear']):+.1%})" if c["linear"] else ""
        where = (
            f"{fmt.format(c[group])}, {c[x]:g} {'km/h' if study == 'speed' else 'N·s/m'}"
        ).replace("$", "")
        cells.append(
            [
                c["metric"],
                figs.get(c["metric"], "–"),
                f"{c['differ']} of {c['cases']}",
                f"{c['change'] * scale:+.4g} {unit}{rel}",
                where,
                f"{c['linear'] * scale:.4g} → {c['unilateral'] * scale:.4g} {unit}",
            ]
        )
    return markdown_table(header, cells)


def change_ranges(study: str, base_rows, other_rows, metrics=HEADLINE) -> list[str]:
    """A Markdown table: per metric and per curve, the least and the largest change of
    ``other_rows`` against ``base_rows`` over the grid values both have (exact reference
    values): relative for the metrics in m, m/s² (other / base - 1), in their unit for
    forces and contact times (other - base), which may be 0 or change sign."""
    group, x, _, fmt = _AXES[study]
    other = {(r[group], r[x]): r for r in other_rows}
    curves = sorted({r[group] for r in base_rows})
    table = []
    for m in metrics:
        unit, scale = _unit(m)
        relative = unit not in ("N", "ms")
        cells = [m]
        for g in curves:
            pairs = [
                (r[f"ref_{m}"], other[(g, r[x])][f"ref_{m}"])
                for r in base_rows
                if r[group] == g and (g, r[x]) in other
            ]
            if relative:
                d = [b / a - 1.0 for a, b in pairs if a]
                cells.append(f"{min(d):+.1%} to {max(d):+.1%}" if d else "–")
            else:
                d = [(b - a) * scale for a, b in pairs]
                cells.append(f"{min(d):+.4g} to {max(d):+.4g} {unit}" if d else "–")
        table.append(cells)
    return markdown_table(["metric", *(fmt.format(g).replace("$", "") for g in curves)], table)
