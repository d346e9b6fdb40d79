"""Where the linear tire stops being right: wheel lift-off in a study, and the two tire models.

The paper's tire is a linear spring: where its force K_t (delta_st + z_y - z_u)
would be negative it pulls the wheel down, which no tire does.  A study row
with ``contact_lost = 1`` is such a case.  :func:`lift_off_lines` says for which
lengths and speeds (or springs and dampings) it happens; :func:`model_changes`
compares each figure's metric between the linear tire and the unilateral tire
(``tire_contact = unilateral``, the wheel leaves the road) case by case.
"""

from __future__ import annotations

from qcfmu.studies.figures import _AXES, FIGURES

#: The headline metrics compared between the two tire models (figs. 6-11 and the tire).
HEADLINE = ("rms_a_h", "max_abs_tire_deflection", "max_abs_z_h", "min_tire_force", "contact_lost_s")
#: Relative change above which two cases "differ" (the two references take different
#: integration paths, so identical physics agrees to ~1e-11 only).
DIFFER = 1e-9
_UNITS = {
    "rms_a_h": ("m/s²", 1.0),
    "max_abs_tire_deflection": ("mm", 1e3),
    "max_abs_z_h": ("mm", 1e3),
    "min_tire_force": ("N", 1.0),
    "contact_lost_s": ("ms", 1e3),
    "max_touchdown_velocity": ("m/s", 1.0),
}


def _ranges(values) -> str:
    """'15-40' style runs of consecutive grid values."""
    v = sorted(values)
    if not v:
        return "none"
    return ", ".join(f"{a:g}" if a == b else f"{a:g} to {b:g}" for a, b in _runs(v))


def _runs(v):
    steps = sorted({round(b - a, 9) for a, b in zip(v, v[1:])})
    step = steps[0] if steps else 0.0
    out, start = [], v[0]
    for a, b in zip(v, v[1:]):
        if round(b - a, 9) > step:
            out.append((start, a))
            start = b
    out.append((start, v[-1]))
    return out


def lift_off_lines(study: str, rows) -> list[str]:
    """Markdown bullet lines: per curve, the grid values where the wheel leaves the road."""
    group, x, _, fmt = _AXES[study]
    unit = "km/h" if study == "speed" else "N·s/m"
    by = {}
    for r in rows:
        by.setdefault(r[group], []).append(r)
    lines = []
    total = sum(int(bool(r["contact_lost"])) for r in rows)
    lines.append(
        f"The wheel leaves the road (the linear tire pulls, F_t < 0) in {total} of "
        f"{len(rows)} cases."
    )
    for g, rs in sorted(by.items()):
        lost = [r for r in rs if r["contact_lost"]]
        label = fmt.format(g).replace("$", "")
        if not lost:
            lines.append(
                f"- {label}: never (least tire force {min(r['min_tire_force'] for r in rs):.0f} N)"
            )
            continue
        worst = min(lost, key=lambda r: r["min_tire_force"])
        longest = max(lost, key=lambda r: r["contact_lost_s"])
        lines.append(
            f"- {label}: at {_ranges([r[x] for r in lost])} {unit} ({len(lost)} of "
            f"{len(rs)}); least tire force {worst['min_tire_force']:.0f} N at "
            f"{worst[x]:g} {unit}; longest time off the road "
            f"{longest['contact_lost_s'] * 1e3:.1f} ms at {longest[x]:g} {unit}"
        )
    return lines


def model_changes(study: str, linear_rows, unilateral_rows, metrics=HEADLINE) -> list[dict]:
    """Per metric: the largest change unilateral - linear (exact reference values) over the
    cases both have, where it is, and in how many cases the two differ at all."""
    group, x, _, _ = _AXES[study]
    uni = {(r[group], r[x]): r for r in unilateral_rows}
    out = []
    for m in metrics:
        best, n_diff, n = None, 0, 0
        for r in linear_rows:
            u = uni.get((r[group], r[x]))
            if u is None:
                continue
            n += 1
            a, b = r[f"ref_{m}"], u[f"ref_{m}"]
            d = b - a
            if abs(d) > DIFFER * max(abs(a), abs(b), 1e-300):
                n_diff += 1
            if best is None or abs(d) > abs(best["change"]):
                best = {
                    "metric": m,
                    "change": d,
                    "linear": a,
                    "unilateral": b,
                    group: r[group],
                    x: r[x],
                }
        if best is not None:
            best.update(cases=n, differ=n_diff)
            out.append(best)
    return out


def model_change_lines(study: str, linear_rows, unilateral_rows) -> list[str]:
    """A Markdown table of :func:`model_changes`, one row per headline metric."""
    group, x, _, fmt = _AXES[study]
    figs = {f[1]: f"fig. {f[0]}" for f in FIGURES[study]}
    changes = model_changes(study, linear_rows, unilateral_rows)
    if changes and not any(c["differ"] for c in changes):
        return [
            f"The two tire models agree in all {changes[0]['cases']} cases (the wheel never "
            f"leaves the road; largest relative difference below {DIFFER:g})."
        ]
    lines = [
        "| metric | figure | cases that differ | largest change (unilateral − linear) | "
        "where | linear → unilateral |",
        "|---|---|---|---|---|---|",
    ]
    for c in changes:
        unit, scale = _UNITS[c["metric"]]
        rel = f" ({c['change'] / abs(c['linear']):+.1%})" if c["linear"] else ""
        where = (
            f"{fmt.format(c[group])}, {c[x]:g} {'km/h' if study == 'speed' else 'N·s/m'}"
        ).replace("$", "")
        lines.append(
            f"| {c['metric']} | {figs.get(c['metric'], '–')} | {c['differ']} of "
            f"{c['cases']} | {c['change'] * scale:+.4g} {unit}{rel} | {where} | "
            f"{c['linear'] * scale:.4g} → {c['unilateral'] * scale:.4g} {unit} |"
        )
    return lines
