"""The single source of truth for every parameter of qcfmu.

Each parameter is declared once here with its unit, description, default and
allowed range.  The FMU model descriptions, the CLI help and the docs read
these tables; nothing else states a default.

Car parameters (docs/model.md): four masses, three spring/damper links and the
tire spring; the options that make a link piecewise linear and those links' parameters
(docs/hardware.md).  Road parameters (docs/model.md, road inputs): the profile shape and how
the wheel meets it.

Units are SI throughout (kg, m, s, N).  Speed is stored in m/s; km/h is only a
display unit.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

#: Standard gravity [m/s2], used only for the static tire load.
GRAVITY = 9.80665


class ParameterError(ValueError):
    """A parameter value is outside its allowed range, not finite, or unknown."""


@dataclass(frozen=True)
class ParameterSpec:
    """One physical parameter: name, unit, meaning, default and allowed range.

    The allowed range is ``min < value`` (``min <= value`` if
    ``min_inclusive``) and ``value <= max``; the value must be finite.
    """

    name: str
    unit: str
    description: str
    default: float
    min: float
    min_inclusive: bool
    max: float
    tunable: bool = False
    display_unit: str | None = None
    integer: bool = False  # an FMU Integer: check() returns an int
    #: Names of the integer codes min..max (a choice: check() also accepts a name).
    choices: tuple[str, ...] = ()

    def range_text(self) -> str:
        if self.choices:
            return " | ".join(f"{i}={n}" for i, n in enumerate(self.choices, int(self.min)))
        lo = "[" if self.min_inclusive else "("
        if self.integer:
            return f"{lo}{int(self.min)}, {int(self.max)}]" + (f" {self.unit}" if self.unit else "")
        return f"{lo}{self.min:g}, {self.max:g}] {self.unit}"

    def check(self, value: object) -> float:
        """Return ``value`` as float, or raise ParameterError naming the parameter.

        A choice (``choices``) returns its integer code; it accepts the code or the name.
        """
        if self.choices and isinstance(value, str) and value.strip() in self.choices:
            return int(self.min) + self.choices.index(value.strip())
        try:
            x = float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            what = "one of the choices" if self.choices else "a number"
            raise ParameterError(
                f"parameter {self.name} = {value!r} is not {what}; "
                f"allowed range {self.range_text()}"
            ) from None
        ok_lo = x >= self.min if self.min_inclusive else x > self.min
        if not math.isfinite(x) or not ok_lo or x > self.max:
            raise ParameterError(
                f"parameter {self.name} = {value if self.integer else x!r} is outside its "
                f"allowed range {self.range_text()} ({self.description})"
            )
        if self.integer:
            if isinstance(value, bool) or x != int(x):
                raise ParameterError(
                    f"parameter {self.name} = {value!r} is not an integer; allowed range "
                    f"{self.range_text()} ({self.description})"
                )
            return int(x)
        return x


def _mass(name, default, what):
    return ParameterSpec(name, "kg", what, default, 0.0, False, 1.0e5)


def _spring(name, default, what, strictly_positive=False, tunable=False):
    return ParameterSpec(name, "N/m", what, default, 0.0, not strictly_positive, 1.0e9, tunable)


def _damper(name, default, what, tunable=False):
    return ParameterSpec(name, "N.s/m", what, default, 0.0, True, 1.0e7, tunable)


#: The 11 car parameters, top of the chain first (docs/model.md).
CAR_PARAMETERS: tuple[ParameterSpec, ...] = (
    _mass("M_h", 20.0, "head and upper-body mass"),
    _mass("M_b", 45.0, "lower-body and seat mass"),
    _mass("M_s", 240.0, "sprung mass (quarter car body)"),
    _mass("M_u", 36.0, "unsprung mass (wheel)"),
    _spring("K_p", 45005.3, "thorax-pelvis stiffness (head to lower body)"),
    _damper("C_p", 1360.0, "thorax-pelvis damping (head to lower body)"),
    _spring("K_c", 20000.0, "seat cushion stiffness (lower body to sprung mass)"),
    _damper("C_c", 1649.03, "seat cushion damping (lower body to sprung mass)"),
    _spring("K_s", 20000.0, "suspension stiffness (sprung to unsprung mass)"),
    _damper("C_s", 1649.03, "suspension damping (sprung to unsprung mass)", tunable=True),
    _spring(
        "K_t", 160000.0, "tire stiffness (wheel to road), a pure spring", strictly_positive=True
    ),
)

#: Model options of the car (integer codes; see ParameterSpec.choices).  In
#: QuarterCar.fmu they follow the outputs, so the value references of the parameters
#: and inputs stay.  Each chooses the paper's linear link (the default) or a
#: piecewise-linear one (docs/hardware.md):
#: ``tire_contact``: 1 = linear (the paper's tire, a spring that may pull the wheel
#: down), 2 = unilateral (the tire pushes, never pulls: the wheel may leave the road);
#: ``seat_contact``: 1 = linear (the paper's cushion, may pull the occupant down),
#: 2 = unilateral (the cushion pushes, never pulls: the occupant may lift off);
#: ``damper``: 1 = linear (C_s w), 2 = bilinear (rebound and compression slopes, digressive
#: beyond v_knee); ``bump_stops``: 0 = off, 1 = on (compression and rebound stops).
CAR_OPTIONS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "tire_contact",
        "",
        "tire contact model: the tire force K_t (delta_static + "
        "z_y - z_u) always (linear, may pull) or only while positive (unilateral, "
        "the wheel lifts off)",
        1,
        1,
        True,
        2,
        integer=True,
        choices=("linear", "unilateral"),
    ),
    ParameterSpec(
        "seat_contact",
        "",
        "seat cushion contact model: the cushion force F_c = K_c d_c + C_c (v_s - v_b), "
        "d_c = (M_h + M_b) g / K_c + z_s - z_b, always (linear, may pull) or max(0, F_c) "
        "while d_c > 0 and 0 while d_c <= 0 (unilateral, the occupant lifts off)",
        1,
        1,
        True,
        2,
        integer=True,
        choices=("linear", "unilateral"),
    ),
    ParameterSpec(
        "damper",
        "",
        "suspension damper: C_s w (linear) or the bilinear curve of C_s_rebound, "
        "C_s_compression within |w| <= v_knee and C_s_rebound_high, C_s_compression_high "
        "beyond (w = v_s - v_u, extension positive)",
        1,
        1,
        True,
        2,
        integer=True,
        choices=("linear", "bilinear"),
    ),
    ParameterSpec(
        "bump_stops",
        "",
        "suspension stops: none (off) or a compression stop beyond "
        "stop_clearance_compression and a rebound stop beyond stop_clearance_rebound, "
        "each of rate K_stop (on)",
        0,
        0,
        True,
        1,
        integer=True,
        choices=("off", "on"),
    ),
)
#: tire_contact and seat_contact codes.
LINEAR, UNILATERAL = 1, 2
#: damper code of the bilinear damper (1 = LINEAR).
BILINEAR = 2
#: bump_stops codes.
OFF, ON = 0, 1

#: The piecewise-linear links' parameters (docs/hardware.md: values and sources).  Used
#: only with their option on; in QuarterCar.fmu they follow the options.
LINK_PARAMETERS: tuple[ParameterSpec, ...] = (
    _damper(
        "C_s_rebound",
        2400.0,
        "bilinear damper: slope in rebound (extension), 0 < w <= v_knee",
    ),
    _damper(
        "C_s_compression",
        900.0,
        "bilinear damper: slope in compression, -v_knee <= w < 0",
    ),
    _damper(
        "C_s_rebound_high",
        1200.0,
        "bilinear damper: slope in rebound beyond the knee, w > v_knee (digressive: "
        "below C_s_rebound)",
    ),
    _damper(
        "C_s_compression_high",
        450.0,
        "bilinear damper: slope in compression beyond the knee, w < -v_knee",
    ),
    ParameterSpec(
        "v_knee",
        "m/s",
        "bilinear damper: the knee speed |w| where the slopes change (the force is "
        "continuous there)",
        0.15,
        0.0,
        False,
        100.0,
    ),
    _spring("K_stop", 200000.0, "rate of each suspension stop (linearised)"),
    ParameterSpec(
        "stop_clearance_compression",
        "m",
        "compression travel -(z_s - z_u) from rest at which the compression (bump) stop "
        "starts to push",
        0.07,
        0.0,
        True,
        1.0,
    ),
    ParameterSpec(
        "stop_clearance_rebound",
        "m",
        "extension travel z_s - z_u from rest at which the rebound stop starts to pull",
        0.08,
        0.0,
        True,
        1.0,
    ),
)

#: The option value under which a parameter acts (the others: always): {name: (option,
#: value)}.  The bilinear damper replaces C_s by its slopes.
ACTS_WITH: dict[str, tuple[str, int]] = {
    **{
        p.name: ("damper", BILINEAR)
        for p in LINK_PARAMETERS
        if p.name.startswith("C_s_") or p.name == "v_knee"
    },
    **{
        p.name: ("bump_stops", ON)
        for p in LINK_PARAMETERS
        if p.name.startswith("stop_") or p.name == "K_stop"
    },
    "C_s": ("damper", LINEAR),
}

#: Every car parameter: the 11 of the paper, the options, the links' parameters.
CAR_SPECS: tuple[ParameterSpec, ...] = (*CAR_PARAMETERS, *CAR_OPTIONS, *LINK_PARAMETERS)

CAR_PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in CAR_PARAMETERS)
_CAR_BY_NAME = {p.name: p for p in CAR_SPECS}

#: Road profile kinds, in the order of their FMU integer codes (1-based): the shapes, the
#: measured profile (``profile``: samples from a file) and the standard obstacles (hump,
#: table, cushion; docs/roads.md).
PROFILES: tuple[str, ...] = (
    "bump",
    "step",
    "pothole",
    "trapezoid",
    "iso8608",
    "sine",
    "profile",
    "hump",
    "table",
    "cushion",
)

#: The standard obstacles' defining dimensions, used when a road gives none (docs/roads.md
#: cites where each comes from): the round-top hump (a circular arc of chord ``length``
#: [m] and rise ``height`` [m]), the flat-topped speed table (ramps of ``gradient``
#: rise/run, so ramp = height / gradient, either side of a ``plateau`` [m]) and the speed
#: cushion (ramps of ``gradient``, overall ``length`` [m]).
PROFILE_DIMENSIONS: dict[str, dict[str, float]] = {
    "hump": {"height": 0.075, "length": 3.7},
    "table": {"height": 0.075, "gradient": 1.0 / 13.0, "plateau": 7.0},
    "cushion": {"height": 0.075, "gradient": 1.0 / 8.0, "length": 3.0},
}

#: How the ``profile`` road joins its samples (integer codes 1, 2 in the road FMU).
INTERPOLATIONS: tuple[str, ...] = ("linear", "cubic")


def profile_code(profile: str) -> int:
    """FMU integer code of a profile name (bump=1, step=2, ...)."""
    try:
        return PROFILES.index(profile) + 1
    except ValueError:
        raise ParameterError(
            f"road profile {profile!r} is unknown; allowed: {', '.join(PROFILES)}"
        ) from None


def profile_name(code: int) -> str:
    """Profile name of an FMU integer code; ParameterError if out of range."""
    if isinstance(code, bool) or not isinstance(code, int) or not 1 <= code <= len(PROFILES):
        raise ParameterError(
            f"profile = {code!r} is outside its allowed range [1, {len(PROFILES)}] "
            f"({', '.join(f'{i + 1}={n}' for i, n in enumerate(PROFILES))})"
        )
    return PROFILES[code - 1]


#: Road parameters (docs/model.md, road inputs).  ``ramp`` applies to the trapezoid only;
#: its default is a quarter of the default length (the CLI and Python API use
#: length/4 when no ramp is given).
ROAD_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "height",
        "m",
        "bump height, step height, pothole depth, sine amplitude or an obstacle's height (>= 0)",
        0.1,
        0.0,
        True,
        1.0,
    ),
    ParameterSpec(
        "length",
        "m",
        "profile length along the road (ignored by the step and the measured profile; the "
        "sine's wavelength)",
        1.0,
        0.0,
        False,
        1.0e5,
    ),
    ParameterSpec(
        "speed",
        "m/s",
        "vehicle forward speed in m/s (the qcfmu commands take km/h: --speed-kmh 36 is 10 m/s)",
        10.0 / 3.6,
        0.0,
        False,
        100.0,
        display_unit="km/h",
    ),
    ParameterSpec(
        "distance",
        "m",
        "distance from the wheel to the profile's start at t = 0",
        1.0,
        0.0,
        True,
        1.0e4,
    ),
    ParameterSpec(
        "ramp",
        "m",
        "trapezoid, table or cushion ramp length on each side (<= length/2)",
        0.25,
        0.0,
        False,
        5.0e4,
    ),
)

#: Parameters of the ``iso8608`` random road (ISO 8608 class, seed, waves, band;
#: see qcfmu.core.iso8608).  The other profiles ignore them.  In RoadProfile.fmu they
#: follow the outputs, so the value references of the older variables are unchanged.
ISO8608_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "roughness",
        "",
        "ISO 8608 road class: 1=A, 2=B, ..., 8=H (Gd(0.1 cycles/m) = 16e-6 * 4**(roughness-1) m^3)",
        3,
        1,
        True,
        8,
        integer=True,
    ),
    ParameterSpec(
        "seed",
        "",
        "seed of the random phases (numpy PCG64; same seed, same road)",
        0,
        0,
        True,
        2**31 - 1,
        integer=True,
    ),
    ParameterSpec(
        "waves",
        "",
        "number of cosine waves of the random road",
        1000,
        1,
        True,
        100000,
        integer=True,
    ),
    ParameterSpec(
        "n_min",
        "1/m",
        "lowest spatial frequency of the random road [cycles/m]",
        0.011,
        0.0,
        False,
        100.0,
    ),
    ParameterSpec(
        "n_max",
        "1/m",
        "highest spatial frequency of the random road [cycles/m] (> n_min)",
        2.83,
        0.0,
        False,
        100.0,
    ),
)
#: Parameters of the measured ``profile`` road (after the iso8608 ones in RoadProfile.fmu;
#: the file's path is the FMU's String parameter ``profile_file``, see qcfmu.fmu.interface).
PROFILE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "interpolation",
        "",
        "how the profile road joins its samples: linear (slopes jump at each sample) or "
        "cubic (scipy's not-a-knot cubic spline)",
        1,
        1,
        True,
        len(INTERPOLATIONS),
        integer=True,
        choices=INTERPOLATIONS,
    ),
)
_ROAD_BY_NAME = {p.name: p for p in (*ROAD_PARAMETERS, *ISO8608_PARAMETERS, *PROFILE_PARAMETERS)}

#: Suspension control laws, in the order of their FMU integer codes (1-based); see
#: qcfmu.core.controller and docs/control.md.
LAWS: tuple[str, ...] = (
    "passive",
    "skyhook-active",
    "groundhook-active",
    "hybrid-active",
    "skyhook-semi",
    "skyhook-semi-continuous",
    "lqr-active",
)
#: The laws whose force is a controlled damper's (dissipative by construction).
SEMI_ACTIVE_LAWS: tuple[str, ...] = ("skyhook-semi", "skyhook-semi-continuous")
#: The gains each law's force reads (qcfmu.core.controller; the saturation F_max is
#: every law's limit, not a gain).  ``qcfmu optimize --controller LAW`` designs them.
LAW_GAINS: dict[str, tuple[str, ...]] = {
    "passive": (),
    "skyhook-active": ("c_sky",),
    "groundhook-active": ("c_gnd",),
    "hybrid-active": ("c_sky", "c_gnd", "alpha"),
    "skyhook-semi": ("c_min", "c_max"),
    "skyhook-semi-continuous": ("c_sky", "c_min", "c_max"),
    "lqr-active": ("w_body", "w_occupant", "w_road", "w_travel"),
}


def law_code(law: str) -> int:
    """FMU integer code of a control law name (passive=1, skyhook-active=2, ...)."""
    try:
        return LAWS.index(law) + 1
    except ValueError:
        raise ParameterError(unknown_name_message("control law", law, LAWS)) from None


def law_name(code: int) -> str:
    """Control law name of an FMU integer code; ParameterError if out of range."""
    if isinstance(code, bool) or not isinstance(code, int) or not 1 <= code <= len(LAWS):
        raise ParameterError(
            f"law = {code!r} is outside its allowed range [1, {len(LAWS)}] "
            f"({', '.join(f'{i + 1}={n}' for i, n in enumerate(LAWS))})"
        )
    return LAWS[code - 1]


_LAW_DOC = ", ".join(f"{i + 1}={n}" for i, n in enumerate(LAWS))
#: What lqr-active feeds back (docs/control.md): four deflections a car measures or
#: estimates, (name, definition, meaning), then the four bodies' velocities, each
#: through a washout filter.  F_act = -sum(g_x x) over LQR_STATES.
LQR_DEFLECTIONS: tuple[tuple[str, str, str], ...] = (
    ("d_p", "z_h - z_b", "thorax-pelvis deflection (positive = extended)"),
    ("d_c", "z_b - z_s", "seat cushion deflection (positive = extended)"),
    (
        "d_s",
        "z_s - z_u",
        "suspension deflection, the car's suspension_travel (positive = extended)",
    ),
    ("d_t", "z_y - z_u", "tire deflection, the car's tire_deflection (positive = compressed)"),
)
LQR_STATES: tuple[str, ...] = (*(d[0] for d in LQR_DEFLECTIONS), "v_h", "v_b", "v_s", "v_u")
#: The occupant's comfort point of the LQR cost (parameter ``occupant``): its acceleration.
OCCUPANT_POINTS: tuple[str, ...] = ("head", "seat")


def _lqr_weight(name, unit, what, default):
    return ParameterSpec(name, unit, f"LQR weight on {what}", default, 0.0, True, 1.0e20)


#: The suspension controller's parameters (SuspensionController.fmu).  The names
#: differ from every car and road parameter, so one ``--param NAME=VALUE`` reaches
#: either.  lqr-active also reads the car parameters (its design model), under the
#: car's own names.
CONTROLLER_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("law", "", f"control law: {_LAW_DOC}", 1, 1, True, len(LAWS), integer=True),
    ParameterSpec("c_sky", "N.s/m", "skyhook damping (force -c_sky v_s)", 2500.0, 0.0, True, 1.0e7),
    ParameterSpec(
        "c_gnd",
        "N.s/m",
        "groundhook damping (force +c_gnd v_u on M_s, -c_gnd v_u on M_u)",
        1500.0,
        0.0,
        True,
        1.0e7,
    ),
    ParameterSpec(
        "alpha",
        "1",
        "hybrid blend: alpha * skyhook + (1 - alpha) * groundhook",
        0.5,
        0.0,
        True,
        1.0,
    ),
    ParameterSpec(
        "c_min",
        "N.s/m",
        "controlled damper's lowest damping (semi-active)",
        300.0,
        0.0,
        True,
        1.0e7,
    ),
    ParameterSpec(
        "c_max",
        "N.s/m",
        "controlled damper's highest damping (semi-active; >= c_min)",
        4000.0,
        0.0,
        True,
        1.0e7,
    ),
    ParameterSpec("F_max", "N", "actuator saturation: |F_act| <= F_max", 5000.0, 0.0, False, 1.0e7),
    _lqr_weight(
        "w_body",
        "kg2",
        "the sprung mass's acceleration a_s^2 (cost w_body a_s^2 + w_occupant a_occ^2 + "
        "w_road d_t^2 + w_travel d_s^2 + F_act^2)",
        1.0e5,
    ),
    _lqr_weight(
        "w_occupant",
        "kg2",
        "the occupant's acceleration a_occ^2 (a_h or a_b: parameter occupant)",
        1.2e7,
    ),
    _lqr_weight("w_road", "N2/m2", "the tire deflection d_t^2 = (z_y - z_u)^2", 1.0e11),
    _lqr_weight("w_travel", "N2/m2", "the suspension deflection d_s^2 = (z_s - z_u)^2", 1.5e10),
    ParameterSpec(
        "lqr_gains",
        "",
        "lqr-active gains: 0 = computed from the weights at "
        "initialisation, 1 = the given g_* gains",
        0,
        0,
        True,
        1,
        integer=True,
    ),
    *(
        ParameterSpec(
            f"g_{s}",
            "N/m" if s.startswith("d") else "N.s/m",
            f"given lqr-active gain on {s} (F_act = -sum g_x x; lqr_gains = 1)",
            0.0,
            -1.0e9,
            True,
            1.0e9,
        )
        for s in LQR_STATES
    ),
    ParameterSpec(
        "occupant",
        "",
        "the occupant's point in the LQR cost: the head's acceleration a_h or the "
        "seat surface's (the lower body's) a_b",
        1,
        1,
        True,
        len(OCCUPANT_POINTS),
        integer=True,
        choices=OCCUPANT_POINTS,
    ),
    ParameterSpec(
        "f_washout",
        "Hz",
        "lqr-active: corner frequency of the washout (high-pass) filter on the velocities "
        "fed back, s / (s + 2 pi f_washout); 0 = none (absolute velocities: a constant "
        "grade then leaves a steady force)",
        0.1,
        0.0,
        True,
        5.0,
    ),
)
CONTROLLER_PARAMETER_NAMES: tuple[str, ...] = tuple(p.name for p in CONTROLLER_PARAMETERS)
_CONTROLLER_BY_NAME = {p.name: p for p in CONTROLLER_PARAMETERS}


def parameters_markdown(specs: Iterable[ParameterSpec]) -> str:
    """A Markdown table of parameters: name, default, unit, allowed values, meaning
    (the README's and docs/hardware.md's tables are generated by this)."""
    rows = ["| name | default | unit | allowed | meaning |", "|---|---|---|---|---|"]
    for p in specs:
        default = p.choices[int(p.default - p.min)] if p.choices else f"{p.default:g}"
        cells = (f"`{p.name}`", default, p.unit or "—", p.range_text(), p.description)
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows)


def controller_spec(name: str) -> ParameterSpec:
    """The spec of controller parameter ``name``; the error suggests the nearest name."""
    try:
        return _CONTROLLER_BY_NAME[name]
    except KeyError:
        raise ParameterError(
            unknown_name_message("controller parameter", name, CONTROLLER_PARAMETER_NAMES)
        ) from None


def controller_parameters(
    overrides: Mapping[str, object] | None = None, **kw: object
) -> dict[str, float]:
    """Every controller parameter: defaults updated by ``overrides`` and ``kw``, checked.

    ``law`` may be given by name or code; the result holds its code.  Raises
    ParameterError naming the parameter and its allowed range, also for
    c_min > c_max.
    """
    values: dict[str, float] = {p.name: p.default for p in CONTROLLER_PARAMETERS}
    merged = dict(overrides or {})
    merged.update(kw)
    for name, value in merged.items():
        if name == "law" and isinstance(value, str) and not value.strip().lstrip("-").isdigit():
            value = law_code(value)
        values[name] = controller_spec(name).check(value)
    check_controller_combination(values)
    return values


def check_controller_combination(values: Mapping[str, float]) -> None:
    """ParameterError if in-range controller parameters contradict each other."""
    if values["c_min"] > values["c_max"]:
        raise ParameterError(
            f"c_min = {values['c_min']!r} N.s/m is above c_max = {values['c_max']!r} N.s/m: the "
            f"controlled damper's range [c_min, c_max] must not be empty"
        )
    weights = ("w_body", "w_occupant", "w_road", "w_travel")
    design = values["law"] == LAWS.index("lqr-active") + 1 and values["lqr_gains"] == 0
    if design and all(values[w] == 0 for w in weights):
        raise ParameterError(
            f"lqr-active: the weights {', '.join(weights)} are all 0, so the LQR would be "
            f"the passive car (F_act = 0); set at least one > 0 (each allowed [0, 1e+20])"
        )


#: Time after the wheel leaves the profile (or meets the step) at which a run stops [s].
SETTLE_TIME = 3.0
#: Default communication step / output interval [s].
DEFAULT_STEP = 1.0e-3
#: Largest communication step of a run [s] (the car's fastest mode has a period of ~0.1 s).
MAX_COMM_STEP = 0.1


def check_comm_step(value: object) -> float:
    """A communication step [s] in (0, MAX_COMM_STEP]; ParameterError names the range."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    x = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(x) and 0 < x <= MAX_COMM_STEP):
        raise ParameterError(
            f"communication step = {value!r} s is outside its allowed range "
            f"(0, {MAX_COMM_STEP:g}] s"
        )
    return x


#: ``comm_step = AUTO_STEP``: each study case takes :func:`study_step` of its road and car.
AUTO_STEP = "auto"
#: The studies' coarse communication step [s] and the fastest road change it is accurate for:
#: the paper's linear car on a half-sine bump or pothole crossed at v / L <= COARSE_STEP_RATE
#: [km/h per m of bump] stays within 1e-7 m of the exact solution at COARSE_STEP (the error
#: grows as (v / L)^3 h^3; docs/numerics.md, "Choosing the communication step"), and ISO
#: 2631-1's Wk weighting still has its 500 Hz.
COARSE_STEP = 2.0e-3
COARSE_STEP_RATE = 15.0
COARSE_STEP_PROFILES = ("bump", "pothole")


def study_step(profile: str, speed_kmh: float, length: float, params: Mapping) -> float:
    """The communication step [s] of a study case: COARSE_STEP for the linear car (no
    piecewise-linear link, :func:`nonlinear_links`) on a COARSE_STEP_PROFILES road with
    ``speed_kmh`` / ``length`` [m] <= COARSE_STEP_RATE, DEFAULT_STEP otherwise."""
    gentle = speed_kmh <= COARSE_STEP_RATE * length * (1 + 1e-12)
    if profile in COARSE_STEP_PROFILES and gentle and not nonlinear_links(params):
        return COARSE_STEP
    return DEFAULT_STEP


def car_spec(name: str) -> ParameterSpec:
    """The spec of car parameter ``name``; the error suggests the nearest name."""
    try:
        return _CAR_BY_NAME[name]
    except KeyError:
        raise ParameterError(unknown_name_message("car parameter", name, _CAR_BY_NAME)) from None


def road_spec(name: str) -> ParameterSpec:
    try:
        return _ROAD_BY_NAME[name]
    except KeyError:
        raise ParameterError(unknown_name_message("road parameter", name, _ROAD_BY_NAME)) from None


def check_speed_kmh(value: object) -> float:
    """A vehicle speed in km/h inside the road speed's range, (0, 360] km/h.

    The one speed-range check of the command line, the studies and
    ``RoadSpec.from_kmh``; ParameterError names the range.
    """
    sp = road_spec("speed")
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ParameterError(
            f"speed = {value!r} km/h is not a number; allowed range (0, {sp.max * 3.6:g}] km/h"
        ) from None
    if not (math.isfinite(x) and sp.min * 3.6 < x <= sp.max * 3.6):  # in the unit typed
        raise ParameterError(
            f"speed = {x!r} km/h is outside its allowed range (0, {sp.max * 3.6:g}] km/h"
        )
    return x


def unknown_name_message(kind: str, name: str, valid: Iterable[str]) -> str:
    """'unknown <kind> NAME; did you mean X? valid: ...'."""

    valid = list(valid)

    def fold(s: str) -> str:  # 'K_S', 'ks', 'KS' all fold to 'ks'
        return s.lower().replace("_", "")

    # A match ignoring case and underscores wins (difflib is case-sensitive
    # and, for 'K_S', ties K_s with K_p/K_c/K_t and picks K_t); else the
    # nearest name compared case-insensitively.
    close = [v for v in valid if fold(v) == fold(name)][:1]
    if not close:
        lowered = {v.lower(): v for v in valid}
        close = [
            lowered[c]
            for c in difflib.get_close_matches(name.lower(), list(lowered), n=1, cutoff=0.5)
        ]
    hint = f"; did you mean {close[0]}?" if close else ""
    return f"unknown {kind} {name!r}{hint} (valid: {', '.join(valid)})"


def car_parameters(overrides: Mapping[str, object] | None = None, **kw: object) -> dict[str, float]:
    """Every car parameter (CAR_SPECS: the 11 of the paper, the options, the links'
    parameters): the defaults, updated by ``overrides`` and ``kw``.

    Every value is checked against its allowed range; an unknown name or a bad
    value raises ParameterError naming the parameter, the value and the range.
    Then the values are checked together (check_combination).
    """
    values = {p.name: p.default for p in CAR_SPECS}
    merged = dict(overrides or {})
    merged.update(kw)
    for name, value in merged.items():
        values[name] = car_spec(name).check(value)
    check_combination(values)
    return values


#: The links acting on each body (a stiffness and damping sum divides by its mass).
_BODY_LINKS = {
    "M_h": ("K_p", "C_p"),
    "M_b": ("K_p", "C_p", "K_c", "C_c"),
    "M_s": ("K_c", "C_c", "K_s", "C_s"),
    "M_u": ("K_s", "C_s", "K_t"),
}
#: The piecewise-linear links' rates between the sprung mass and the wheel, by option.
_SUSPENSION_LINKS = {
    "damper": ("C_s_rebound", "C_s_compression", "C_s_rebound_high", "C_s_compression_high"),
    "bump_stops": ("K_stop",),
}
#: The names nonlinear_links() returns, in the order of the car's links.
LINK_NAMES = ("tire", "seat_cushion", "damper", "bump_stops")


#: How much more a run with switching links costs than the linear car's (its exact
#: reference locates every switch): measured on the city bump at 20 and 40 km/h with the
#: bilinear damper and the stops, 2.7 s against 0.18 s of CPU per case.
SWITCHING_COST = 15.0


def nonlinear_links(values: Mapping[str, float]) -> tuple[str, ...]:
    """The links that are piecewise linear with these options (a subset of LINK_NAMES).

    () is the paper's linear car.  Options missing from ``values`` count as their
    defaults (the paper's links).
    """
    chosen = {
        "tire": values.get("tire_contact", LINEAR) == UNILATERAL,
        "seat_cushion": values.get("seat_contact", LINEAR) == UNILATERAL,
        "damper": values.get("damper", LINEAR) == BILINEAR,
        "bump_stops": values.get("bump_stops", OFF) == ON,
    }
    return tuple(name for name in LINK_NAMES if chosen[name])


def _suspension_rates(values: Mapping[str, float]) -> tuple[str, ...]:
    """The rates acting between the sprung mass and the wheel beyond K_s, C_s."""
    on = nonlinear_links(values)
    return tuple(r for link, rates in _SUSPENSION_LINKS.items() if link in on for r in rates)


def check_combination(values: Mapping[str, float]) -> None:
    """ParameterError if in-range car parameters cannot be computed together.

    Each range is wide (a mass may be 1e-300 kg, a spring 1e9 N/m), so a
    stiffness over a mass, or the weight over K_t (the static tire
    deflection), can overflow to infinity.  The unilateral cushion needs K_c > 0
    (its static compression (M_h + M_b) g / K_c must be finite).  Used by
    car_parameters and by QuarterCar.fmu at fmi2ExitInitializationMode.
    """
    extra = _suspension_rates(values)
    for mass, links in _BODY_LINKS.items():
        if mass in ("M_s", "M_u"):
            links = (*links, *extra)
        m = values[mass]
        load = max(sum(values[k] for k in links), 1.0)  # 1.0: the actuator's 1 N / mass
        if not math.isfinite(load / m):
            raise ParameterError(
                f"{mass} = {m!r} kg is too small: the equations of motion overflow "
                f"(({' + '.join(links)}) / {mass} = {load:g} / {m!r} is not a finite number)"
            )
    delta = static_tire_deflection(values)
    if not math.isfinite(delta):
        total = sum(values[m] for m in _BODY_LINKS)
        raise ParameterError(
            f"K_t = {values['K_t']!r} N/m is too soft: the static tire deflection "
            f"(M_h + M_b + M_s + M_u) g / K_t = {total:g} kg * g / {values['K_t']!r} N/m "
            f"overflows"
        )
    if "seat_cushion" in nonlinear_links(values):
        with_zero = values["K_c"] == 0.0
        if with_zero or not math.isfinite(static_seat_deflection(values)):
            raise ParameterError(
                f"K_c = {values['K_c']!r} N/m is outside its allowed range with seat_contact = "
                f"unilateral: (0, {car_spec('K_c').max:g}] N/m, large enough that the cushion's "
                f"static compression (M_h + M_b) g / K_c is finite"
            )


def static_tire_deflection(params: Mapping[str, float]) -> float:
    """Static tire compression under the whole quarter-car weight [m] (positive)."""
    total = params["M_h"] + params["M_b"] + params["M_s"] + params["M_u"]
    return total * GRAVITY / params["K_t"]


def static_seat_load(params: Mapping[str, float]) -> float:
    """The occupant's weight on the seat cushion, (M_h + M_b) g [N] (positive)."""
    return (params["M_h"] + params["M_b"]) * GRAVITY


def static_seat_deflection(params: Mapping[str, float]) -> float:
    """Static cushion compression d_c0 = (M_h + M_b) g / K_c [m] (inf when K_c = 0)."""
    K_c = params["K_c"]
    return static_seat_load(params) / K_c if K_c > 0 else math.inf


def parse_assignment(text: str) -> tuple[str, float]:
    """Parse 'NAME=VALUE' (the CLI's --param) into a checked (name, value)."""
    if "=" not in text:
        raise ParameterError(f"--param {text!r} must have the form NAME=VALUE, e.g. K_s=15000")
    name, _, value = text.partition("=")
    name = name.strip()
    if name in _CONTROLLER_BY_NAME:
        if name == "law" and not value.strip().lstrip("-").isdigit():
            return name, law_code(value.strip())
        return name, _CONTROLLER_BY_NAME[name].check(value.strip())
    if name not in _CAR_BY_NAME:
        raise ParameterError(
            unknown_name_message(  # the car's first: most --param are
                "car parameter", name, (*_CAR_BY_NAME, *CONTROLLER_PARAMETER_NAMES)
            )
        )
    return name, car_spec(name).check(value.strip())
