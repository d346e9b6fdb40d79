"""The documentation/ folder inside each FMU: an HTML page generated from the tables.

It also holds what each platform's binary of the FMUs needs from the machine
(:data:`LINUX_NEEDS`, :data:`WINDOWS_IMPORTS`, said in :func:`platforms_markdown`, the
README's platform list); tests/fmu/test_platforms.py reads the binaries and checks that these
are their real symbol versions and imports.
"""

from __future__ import annotations

import html
import re
import textwrap

from qcfmu.core.equations import EQUATIONS, LINK_EQUATIONS
from qcfmu.fmu.interface import FmuInfo

_ROAD = """\
bump:      z = h sin(pi v (t - t0) / L)   on [t0, t0 + L/v), else 0;  t0 = distance / speed
pothole:   z = -h sin(pi v (t - t0) / L)  on [t0, t0 + L/v), else 0
step:      z = h for t >= t0
trapezoid: linear ramp up over `ramp` metres, flat top at h, linear ramp down; 0 outside
iso8608:   ISO 8608 random road of class `roughness` (1..8 = A..H) over `length` metres:
           S(x) = sum_i A_i cos(2 pi n_i x + phi_i), x = speed (t - t0), A_i = sqrt(2 Gd(n_i) dn),
           Gd(n) = Gd(0.1) (n / 0.1)^-2, n_i the mid-points of `waves` bins of [n_min, n_max],
           phi_i = 2 pi numpy.random.default_rng(seed).random(waves)[i];
           z = S(x) - S(0) on the section, 0 before, S(length) - S(0) after (height ignored)
sine:      z = h sin(2 pi v (t - t0) / L) for t >= t0, else 0 (endless, wavelength L)
profile:   a measured profile (profile_file: CSV distance,elevation or OpenCRG; empty: the file
           in this FMU's resources, if qcfmu road-fmu made it): z = e(x) - e(x_0) at
           x = x_0 + speed t - distance, the samples joined linearly (interpolation 1: every
           sample a breakpoint) or by the not-a-knot cubic spline (2, scipy's definition);
           the first height before the samples, the last after them (length ignored)
hump:      round-top hump, the circular arc of chord L and rise h, R = (L^2/4 + h^2) / (2 h):
           z = sqrt(R^2 - (x - L/2)^2) - (R - h), x = speed (t - t0) in [0, L), else 0
table:     flat-topped speed table: as the trapezoid (give height, length, ramp)
cushion:   speed cushion along the wheel's track: as the trapezoid (give height, length, ramp)
At a breakpoint every output is the right-hand limit (pieces are half-open [start, end))."""


#: The libraries each Linux (x86-64) binary needs, each with the newest symbol version it
#: requires of it, one per version family; ``<id>`` is the model identifier.  The loader is
#: built to ask little (loader.c, qcfmu.fmu.native); pythonfmu's library is shipped as
#: pythonfmu built it.
LINUX_NEEDS: dict[str, dict[str, tuple[str, ...]]] = {
    "<id>.so": {"libdl.so.2": (), "libc.so.6": ("GLIBC_2.17",)},
    "libpythonfmu-export.so": {
        "libc.so.6": ("GLIBC_2.32",),
        "libstdc++.so.6": ("GLIBCXX_3.4.30", "CXXABI_1.3.9"),
        "libgcc_s.so.1": ("GCC_3.0",),
    },
}
#: The DLLs the Windows (x86-64) binary, pythonfmu's own, imports.
WINDOWS_IMPORTS = (
    "python3.dll",
    "MSVCP140.dll",
    "VCRUNTIME140.dll",
    "VCRUNTIME140_1.dll",
    "api-ms-win-crt-runtime-l1-1-0.dll",
    "api-ms-win-crt-heap-l1-1-0.dll",
    "api-ms-win-crt-string-l1-1-0.dll",
    "api-ms-win-crt-stdio-l1-1-0.dll",
    "api-ms-win-crt-filesystem-l1-1-0.dll",
    "api-ms-win-crt-locale-l1-1-0.dll",
    "KERNEL32.dll",
)


def _needs(binary: str) -> str:
    return "; ".join(
        f"{lib}: {', '.join(v)}" if v else lib for lib, v in LINUX_NEEDS[binary].items()
    )


def _platforms() -> list[str]:
    """One sentence per platform folder (markdown: `code`, **bold**)."""
    glibc = LINUX_NEEDS["libpythonfmu-export.so"]["libc.so.6"][0].removeprefix("GLIBC_")
    loader_glibc = LINUX_NEEDS["<id>.so"]["libc.so.6"][0].removeprefix("GLIBC_")
    crt = [d for d in WINDOWS_IMPORTS if d.startswith(("MSVCP", "VCRUNTIME"))]
    return [
        f"**linux64** (x86-64, tested): `binaries/linux64/<id>.so` is qcfmu's loader and needs "
        f"glibc {loader_glibc} or newer ({_needs('<id>.so')}). Beside it "
        f"`libpythonfmu-export.so` is pythonfmu 0.7.0's library as pythonfmu ships it; it needs "
        f"glibc {glibc} and the C++ runtime of GCC 12 ({_needs('libpythonfmu-export.so')}), so "
        f"it sets what the FMUs need on Linux: Debian 12 and Ubuntu 22.04 or newer load them; "
        f"Ubuntu 20.04 (glibc 2.31), RHEL 8 (glibc 2.28) and RHEL 9 (the libstdc++ of GCC 11) "
        f"do not. A non-Python host also needs a Python 3.11+ with a shared libpython and "
        f"numpy>=1.24 (the loader finds it).",
        "**win64** (not tested): `binaries/win64/<id>.dll` is pythonfmu 0.7.0's own binary, "
        "carried unchanged: it has none of the loader's Python search, messages or exit fix. It "
        "needs on the DLL search path `python3.dll` of a Python 3.11+ that has numpy>=1.24 (that "
        "Python's folder on PATH), the Visual C++ 2015-2022 runtime "
        f"({', '.join(crt)}) and the Universal C Runtime (api-ms-win-crt-*.dll, part of Windows "
        "10 and later).",
        "**darwin64**: no binary; the FMUs do not run on macOS.",
    ]


def platforms_markdown() -> str:
    """The platform list of the README (the FMU's page says the same in HTML)."""
    return "\n".join(
        textwrap.fill(
            item, 100, initial_indent="- ", subsequent_indent="  ", break_on_hyphens=False
        )
        for item in _platforms()
    )


def _platforms_html() -> str:
    def markup(text: str) -> str:
        text = re.sub(r"`([^`]+)`", r"<code>\1</code>", html.escape(text, quote=False))
        return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", text)

    return "\n".join(f"<li>{markup(item)}</li>" for item in _platforms())


_RUNNING = """<h2>Running this FMU</h2>
<ul>
<li><b>Python hosts</b> (fmpy, libcosimpy, ...): the host's interpreter runs the model; it needs
numpy. <code>python -m pythonfmu deploy -f THIS.fmu</code> pip-installs
resources/requirements.txt into that interpreter. pythonfmu itself is inside the FMU, in the
FMU's own package with the model's code (its name: the model identifier and a digest of that
code), so the host's own pythonfmu, numpy and sys.path stay as they were, and other FMUs, or
other builds of this one, in the same process run their own code.</li>
<li><b>Other hosts</b> (C, C++, Java tools) on Linux: nothing to preload.
<code>binaries/linux64/THIS.so</code> is qcfmu's loader: at the first fmi2Instantiate it finds a
Python 3.11+ with numpy (<code>$QCFMU_PYTHON</code> if set, else the one recorded at build time in
resources/qcfmu_python.txt, else <code>python3</code> on PATH; each asked in a child process that
reads /dev/null and is killed after <code>$QCFMU_PYTHON_TIMEOUT</code> seconds, default 30), loads
its libpython, starts it with that Python's sys.path and without its signal handlers, once per
process whatever threads instantiate which qcfmu FMUs, and forwards every FMI call to
pythonfmu's library
(<code>libpythonfmu-export.so</code> beside it). If anything is missing (no Python, no numpy, a
broken resources folder) fmi2Instantiate returns NULL and the logger says what. The resource
location is <code>file:///absolute/path/resources</code>.</li>
<li><b>Exit and reload</b>: the host needs to call nothing at exit, whether or not it freed its
instances; it may dlclose and dlopen the FMU again in the same process (the interpreter stays
alive until the process ends).</li>
<li>Many instances may live in one process; each has its own state. fmi2Reset returns an
instance to its start values; FMU states can be got, set and serialised (JSON inside).</li>
</ul>"""


_CONTROL = """\
v_r = v_s - v_u (suspension extending when > 0); F_act pushes M_s up and M_u down.
1 passive:                 F = 0
2 skyhook-active:          F = -c_sky v_s
3 groundhook-active:       F = +c_gnd v_u
4 hybrid-active:           F = alpha (-c_sky v_s) + (1 - alpha) (c_gnd v_u)
5 skyhook-semi:            F = -c v_r,  c = c_max if v_s v_r > 0 else c_min
6 skyhook-semi-continuous: F = -c v_r,  c = clip(c_sky v_s / v_r, c_min, c_max) if v_s v_r > 0
                                         else c_min
7 lqr-active:              F = -(g_d_p d_p + g_d_c d_c + g_d_s d_s + g_d_t d_t)
                               - sum_i g_v_i (v_i - q_i),  i = h, b, s, u
                           deflections d_p = z_h - z_b, d_c = z_b - z_s, d_s = z_s - z_u,
                           d_t = tire_deflection = z_y - z_u; washout q_i' = w (v_i - q_i),
                           w = 2 pi f_washout (a constant grade and a step leave no force).
                           g minimises the expected w_body a_s^2 + w_occupant a_occ^2
                           + w_road d_t^2 + w_travel d_s^2 + F^2 for a white road velocity
                           (a_occ = a_h or a_b: occupant; Riccati equation solved at
                           initialisation from the car parameters), or the given g_*
                           (lqr_gains = 1)
then |F| <= F_max.  damper_c = c (semi-active laws, else 0); power = F v_r.
Zero-order hold: the outputs are a function of the inputs (and of q); a master sets the car's
outputs at a communication point, reads F_act and holds it over the step; doStep advances q
exactly with the inputs held.  For the semi-active laws the controller is the whole damper:
set the car's C_s to 0 (F v_r <= 0: dissipative)."""


_CONNECTING = """<h2>Connecting the road</h2>
<p>Over a doStep the road is held to second order from the inputs at the step's start:
z_y + v_y &tau; + a_y &tau;<sup>2</sup>/2. Connect <code>z</code>, <code>v</code> and
<code>a</code> of RoadProfile to <code>z_y</code>, <code>v_y</code>, <code>a_y</code> for the
best accuracy. <b>Only z_y connected</b> (v_y and a_y never set, not even as
initial values): the FMU then estimates the slope and curvature itself, as the
derivatives at the newest point of the cubic through the z_y of the last four communication
points (lower order after a start), restarted when a height misses the prediction by far (a
step, the start or end of a bump) or time does not advance. On the paper's bump at 1 ms this
keeps z_h within 1e-5 m of the exact solution (7e-6 m; all three connected: 2e-9 m). Once
v_y or a_y is set, the inputs are used and the estimate never again.</p>"""


def render(info: FmuInfo) -> dict[str, bytes]:
    """{file name: bytes} of the FMU's documentation folder."""

    def cell(value) -> str:
        return f"<td>{html.escape('' if value is None else str(value))}</td>"

    fields = ("causality", "variability", "unit", "start", "min", "max", "description")
    rows = [
        f"<tr>{cell(v.name)}{cell(vr)}{''.join(cell(getattr(v, f)) for f in fields)}</tr>"
        for vr, v in enumerate(info.variables)
    ]
    title, body = {
        "QuarterCar": (
            "Equations of motion",
            f"{EQUATIONS}\n\nPiecewise-linear links (the options):\n{LINK_EQUATIONS}",
        ),
        "SuspensionController": ("Control laws", _CONTROL),
    }.get(info.model_identifier, ("Profiles", _ROAD))
    page = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{info.model_identifier}</title>
<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}
table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 6px}}</style></head>
<body><h1>{info.model_identifier}</h1>
<p>{html.escape(info.description)}.</p>
<p>Part of qcfmu: the 4-DOF driver-seat quarter-car model of Mitra &amp; Banerjee (iNaCoMM 2013)
as FMI 2.0 co-simulation FMUs. Built with pythonfmu; needs a Python 3 interpreter with numpy
(see resources/requirements.txt).</p>
{_RUNNING.replace("THIS", info.model_identifier)}
<h2>Platforms</h2>
<ul>
{_platforms_html().replace("&lt;id&gt;", info.model_identifier)}
</ul>
{_CONNECTING if info.model_identifier == "QuarterCar" else ""}
<h2>{title}</h2>
<pre>{html.escape(body)}</pre>
<h2>Variables</h2>
<table><tr><th>name</th><th>vr</th><th>causality</th><th>variability</th><th>unit</th>
<th>start</th><th>min</th><th>max</th><th>description</th></tr>
{chr(10).join(rows)}
</table>
<p>Default experiment: 0 to {info.stop_time:g} s, step {info.step_size:g} s.</p>
</body></html>
"""
    return {"index.html": page.encode("utf-8")}
