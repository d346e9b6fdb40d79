"""Every fact of the FMU interfaces (car, road, controller), in one place.

Value references are the position in these tables (pythonfmu numbers variables
in registration order), so the slaves register them in exactly this order.
Names, units and defaults of parameters come from :mod:`qcfmu.core.parameters`.

These names are a contract with users; keep them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..core.parameters import (
    CAR_OPTIONS,
    CAR_PARAMETERS,
    CONTROLLER_PARAMETERS,
    DEFAULT_STEP,
    INTERPOLATIONS,
    ISO8608_PARAMETERS,
    LAWS,
    LINK_PARAMETERS,
    PROFILE_PARAMETERS,
    PROFILES,
    ROAD_PARAMETERS,
    SETTLE_TIME,
    unknown_name_message,
)
from ..core.road import RoadSpec


@dataclass(frozen=True)
class Var:
    """One FMU scalar variable.

    ``kind``: 'Real', 'Integer' or 'String'.  ``depends`` (outputs): names of inputs it
    depends on directly (feedthrough); ``init_depends``: names it depends on at
    initialisation (None = not an InitialUnknown, i.e. initial="exact" or not an output).
    """

    name: str
    kind: str
    causality: str
    variability: str
    description: str
    unit: str | None = None
    start: float | int | str | None = None
    initial: str | None = None
    min: float | None = None
    max: float | None = None
    display_unit: str | None = None
    depends: tuple[str, ...] = ()
    init_depends: tuple[str, ...] | None = None
    #: outputs: the results column (qcfmu.results.COLUMNS) it fills, where that is not its name
    column: str | None = None


def _param_var(p) -> Var:
    """The FMU parameter of a row of the parameter table (an Integer one is never tunable)."""
    allowed = f"one of {p.range_text()}" if p.choices else f"allowed {p.range_text()}"
    if p.integer:
        start, lo, hi, unit = int(p.default), int(p.min), int(p.max), p.unit or None
    else:
        start, lo, hi, unit = p.default, p.min, p.max, p.unit
    return Var(
        p.name,
        "Integer" if p.integer else "Real",
        "parameter",
        "tunable" if p.tunable and not p.integer else "fixed",
        f"{p.description}; {allowed}",
        unit,
        start,
        min=lo,
        max=hi,
        display_unit=None if p.integer else p.display_unit,
    )


_CAR_PARAMS = tuple(_param_var(p) for p in CAR_PARAMETERS)
_MASSES_KT = ("M_h", "M_b", "M_s", "M_u", "K_t")


def _in(name, unit, desc) -> Var:
    """A Real continuous input starting at 0."""
    return Var(name, "Real", "input", "continuous", desc, unit, 0.0)


def _out(name, unit, desc, depends=(), init_depends=None, variability="continuous", **kw) -> Var:
    """A Real output: initial="exact" from 0 without ``init_depends``, else "calculated"."""
    exact = init_depends is None
    return Var(
        name,
        "Real",
        "output",
        variability,
        desc,
        unit,
        0.0 if exact else None,
        "exact" if exact else "calculated",
        depends=depends,
        init_depends=init_depends,
        **kw,
    )


QUARTER_CAR: tuple[Var, ...] = (
    *_CAR_PARAMS,
    _in("z_y", "m", "road height under the tire at the step's start, positive up"),
    _in("v_y", "m/s", "road height rate dz_y/dt at the step's start"),
    _in("a_y", "m/s2", "road height curvature d2z_y/dt2 at the step's start"),
    _in(
        "F_act",
        "N",
        "actuator force between sprung and unsprung mass: +F_act on M_s (up), -F_act on M_u",
    ),
    _out("z_h", "m", "head displacement from static equilibrium, positive up"),
    _out("z_b", "m", "lower body and seat displacement, positive up"),
    _out("z_s", "m", "sprung mass displacement, positive up"),
    _out("z_u", "m", "wheel (unsprung mass) displacement, positive up"),
    _out("v_h", "m/s", "head velocity"),
    _out("v_b", "m/s", "lower body velocity"),
    _out("v_s", "m/s", "sprung mass velocity"),
    _out("v_u", "m/s", "wheel velocity"),
    _out("a_h", "m/s2", "head acceleration", (), ()),
    _out("a_b", "m/s2", "lower body acceleration", (), ()),
    _out("a_s", "m/s2", "sprung mass acceleration", ("F_act",), ("F_act", "M_s")),
    _out("a_u", "m/s2", "wheel acceleration", ("z_y", "F_act"), ("z_y", "F_act", "M_u", "K_t")),
    _out(
        "tire_deflection",
        "m",
        "dynamic tire compression z_y - z_u (positive = compressed)",
        ("z_y",),
        ("z_y",),
    ),
    _out(
        "tire_force",
        "N",
        "road force on the wheel K_t (delta_static + z_y - z_u), static load "
        "included; negative = wheel has left the road",
        ("z_y",),
        ("z_y", *_MASSES_KT),
    ),
    _out("suspension_travel", "m", "z_s - z_u (positive = suspension extended)"),
    # Added with the unilateral tire, after the outputs above: earlier value references stay.
    _out(
        "contact",
        "1",
        "1 while the tire pushes on the road, else 0 (linear tire: 0 where it pulls, "
        "tire_force < 0; unilateral tire: 0 while the wheel is in the air)",
        ("z_y",),
        ("z_y", *_MASSES_KT),
        "discrete",
    ),
    _out(
        "touchdown_velocity",
        "m/s",
        "unilateral tire: closing speed v_y - v_u at the last touchdown (positive = landing; "
        "0 before the first and always 0 for the linear tire)",
        variability="discrete",
    ),
    # Added with the piecewise-linear links (docs/hardware.md), after the outputs above.
    _out(
        "seat_force",
        "N",
        "the seat cushion's total push on the occupant (lower body), static load included: "
        "(M_h+M_b) g + K_c (z_s - z_b) + C_c (v_s - v_b) for the linear cushion (negative = "
        "it pulls the occupant down); the unilateral cushion's, never below 0",
        (),
        ("M_h", "M_b"),
    ),
    _out(
        "seat_in_contact",
        "1",
        "1 while the seat cushion pushes on the occupant, else 0 (linear cushion: 0 where it "
        "pulls, seat_force < 0; unilateral cushion: 0 while the occupant is off it); the "
        "column seat_contact of qcfmu's results and CSVs (in this FMU seat_contact is the "
        "cushion's option)",
        (),
        (),
        "discrete",
        column="seat_contact",
    ),
    _out(
        "stop_force",
        "N",
        "suspension stops' force on the sprung mass, positive up: > 0 while the compression "
        "stop pushes the bodies apart, < 0 while the rebound stop pulls them together, "
        "0 off the stops and with bump_stops = off",
    ),
    *(_param_var(p) for p in CAR_OPTIONS),
    *(_param_var(p) for p in LINK_PARAMETERS),
)

_ROAD_DEFAULT = RoadSpec()
_PROFILE_DOC = ", ".join(f"{i + 1}={n}" for i, n in enumerate(PROFILES))
_ROAD_PARAM_NAMES = (
    "profile",
    *(p.name for p in (*ROAD_PARAMETERS, *ISO8608_PARAMETERS, *PROFILE_PARAMETERS)),
    "profile_file",
)
#: The road FMU's String parameter: the measured profile's file (RoadSpec.profile_file).
PROFILE_FILE = Var(
    "profile_file",
    "String",
    "parameter",
    "fixed",
    "measured profile (profile = 7): path of its CSV (distance,elevation) or OpenCRG file, "
    "absolute or relative to the host's working directory; empty: the profile this FMU "
    "carries in its resources (an FMU made by qcfmu road-fmu)",
    None,
    "",
)

ROAD_PROFILE: tuple[Var, ...] = (
    Var(
        "profile",
        "Integer",
        "parameter",
        "fixed",
        f"road profile: {_PROFILE_DOC}",
        None,
        PROFILES.index(_ROAD_DEFAULT.profile) + 1,
        None,
        1,
        len(PROFILES),
    ),
    *(_param_var(p) for p in ROAD_PARAMETERS),
    _out(
        "z",
        "m",
        "road height under the wheel, positive up (right-hand limit at breakpoints)",
        init_depends=_ROAD_PARAM_NAMES,
    ),
    _out("v", "m/s", "road height rate dz/dt (right-hand limit)", init_depends=_ROAD_PARAM_NAMES),
    _out(
        "a",
        "m/s2",
        "road height curvature d2z/dt2 (right-hand limit)",
        init_depends=_ROAD_PARAM_NAMES,
    ),
    _out(
        "next_break",
        "s",
        "time of the profile's next breakpoint after the current time (1e30 when none is left); "
        "a master should end a communication step there",
        init_depends=_ROAD_PARAM_NAMES,
        variability="discrete",
    ),
    # Added with the iso8608 profile, after the outputs: earlier value references stay.
    *(_param_var(p) for p in ISO8608_PARAMETERS),
    # Added with the measured profile, after those.
    *(_param_var(p) for p in PROFILE_PARAMETERS),
    PROFILE_FILE,
)

_STATE_DOC = {"z": "displacement from static equilibrium, positive up", "v": "velocity"}
_BODY_DOC = {"h": "head", "b": "lower body", "s": "sprung mass", "u": "wheel"}
_CONTROLLER_INPUTS = (
    _in(
        "tire_deflection",
        "m",
        "tire deflection z_y - z_u, positive = compressed (the car's output tire_deflection), "
        "sampled at each communication point",
    ),
    *(
        _in(
            f"{q}_{b}",
            "m" if q == "z" else "m/s",
            f"{_BODY_DOC[b]} {_STATE_DOC[q]} (the car's "
            f"output {q}_{b}), sampled at each communication point",
        )
        for q in ("z", "v")
        for b in ("h", "b", "s", "u")
    ),
)
_ALL_INPUTS = tuple(v.name for v in _CONTROLLER_INPUTS)
_LAW_CODES = ", ".join(f"{i + 1}={n}" for i, n in enumerate(LAWS))

#: SuspensionController.fmu: the control law's parameters, then the car's (the design
#: model of lqr-active, under the car's names), the car's tire deflection and state as
#: inputs, the force.
SUSPENSION_CONTROLLER: tuple[Var, ...] = (
    *(_param_var(p) for p in CONTROLLER_PARAMETERS),
    *_CAR_PARAMS,
    *_CONTROLLER_INPUTS,
    _out(
        "F_act",
        "N",
        f"actuator force for the car's F_act input (+ on M_s, - on M_u), from "
        f"the inputs at the step's start and held over the step (zero-order hold); law "
        f"{_LAW_CODES}; |F_act| <= F_max",
        _ALL_INPUTS,
        _ALL_INPUTS,
    ),
    _out(
        "damper_c",
        "N.s/m",
        "controlled damping of the semi-active laws (F_act = -damper_c "
        "(v_s - v_u) before saturation); 0 for the other laws",
        ("v_s", "v_u"),
        ("v_s", "v_u"),
    ),
    _out(
        "power",
        "W",
        "F_act (v_s - v_u): power into the suspension (<= 0 for the semi-active laws: dissipated)",
        _ALL_INPUTS,
        _ALL_INPUTS,
    ),
)

#: Units used by either FMU, for UnitDefinitions: name -> (SI exponents, displayUnits).
UNIT_DEFINITIONS: dict[str, tuple[dict[str, int], dict[str, tuple[float, float]]]] = {
    "1": ({}, {}),
    "kg": ({"kg": 1}, {}),
    "m": ({"m": 1}, {}),
    "s": ({"s": 1}, {}),
    "m/s": ({"m": 1, "s": -1}, {"km/h": (1 / 3.6, 0.0)}),
    "m/s2": ({"m": 1, "s": -2}, {}),
    "1/m": ({"m": -1}, {}),
    "N": ({"kg": 1, "m": 1, "s": -2}, {}),
    "N/m": ({"kg": 1, "s": -2}, {}),
    "N.s/m": ({"kg": 1, "s": -1}, {}),
    "W": ({"kg": 1, "m": 2, "s": -3}, {}),
    "kg2": ({"kg": 2}, {}),
    "N2/m2": ({"kg": 2, "s": -4}, {}),
    "Hz": ({"s": -1}, {}),
}


@dataclass(frozen=True)
class FmuInfo:
    model_identifier: str
    description: str
    variables: tuple[Var, ...]
    stop_time: float
    step_size: float = DEFAULT_STEP


QUARTER_CAR_INFO = FmuInfo(
    "QuarterCar",
    "4-DOF driver-seat quarter-car (head, lower body + seat, sprung mass, wheel), vertical motion "
    "from static equilibrium; exact integration over each communication step for a road input "
    "held to second order (value, slope, curvature at the step's start); optional "
    "piecewise-linear links (unilateral tire and seat cushion, bilinear damper, bump stops) "
    "switch at events located inside the step",
    QUARTER_CAR,
    _ROAD_DEFAULT.default_stop_time,
)

ROAD_PROFILE_INFO = FmuInfo(
    "RoadProfile",
    "Road height under a wheel moving at constant speed over a bump, step, pothole, trapezoid, "
    "ISO 8608 random road, sine, measured profile (CSV or OpenCRG), round-top hump, speed table "
    "or speed cushion, with its first two time derivatives and the time of the next breakpoint",
    ROAD_PROFILE,
    _ROAD_DEFAULT.default_stop_time,
)


SUSPENSION_CONTROLLER_INFO = FmuInfo(
    "SuspensionController",
    "Sampled-data suspension controller for QuarterCar.fmu: reads the car's tire deflection "
    "and state at each communication point and holds the actuator force F_act over the step "
    "(zero-order hold); "
    f"laws {_LAW_CODES}",
    SUSPENSION_CONTROLLER,
    _ROAD_DEFAULT.default_stop_time,
)


def value_reference(variables: tuple[Var, ...], name: str) -> int:
    """Value reference of a variable by name (its index in the table)."""
    for i, v in enumerate(variables):
        if v.name == name:
            return i
    raise KeyError(unknown_name_message("FMU variable", name, (v.name for v in variables)))


#: A road FMU made by ``qcfmu road-fmu`` (qcfmu.fmu.build.build_road_fmu) carries its
#: profile as resources/<MEASURED_FILE>.<csv|crg> and what it was made from as
#: resources/<MEASURED_META> (JSON: identifier, source, sha256, interpolation, extent).
MEASURED_FILE = "profile"
MEASURED_META = "measured_road.json"


def measured_road_info(meta: dict) -> FmuInfo:
    """The interface of a road FMU that carries a measured profile: RoadProfile.fmu's
    variables (same names, value references, types), with the measured profile as the
    default (``profile`` = 7, the file's ``interpolation``), the model description naming
    the source file and its sha256."""
    source = f"{meta['source']} (sha256 {meta['sha256']})"
    starts = {
        "profile": PROFILES.index("profile") + 1,
        "interpolation": 1 + INTERPOLATIONS.index(meta["interpolation"]),
    }
    variables = []
    for v in ROAD_PROFILE:
        if v.name in starts:
            v = replace(v, start=starts[v.name])
        elif v.name == "profile_file":
            v = replace(v, description=f"{v.description}: here {source}")
        variables.append(v)
    spec = RoadSpec()
    stop = spec.t_enter + float(meta["extent"]) / spec.speed + SETTLE_TIME
    return FmuInfo(
        str(meta["identifier"]),
        f"Road height under a wheel moving at constant speed over the measured profile "
        f"{source}, {meta['interpolation']} between its samples (docs/roads.md), or over any "
        f"profile of RoadProfile.fmu (the same interface), with its first two time derivatives "
        f"and the time of the next breakpoint",
        tuple(variables),
        stop,
    )
