"""The coupled system as an SSP 1.0 archive (System Structure and Parameterization).

``qcfmu export-ssp PATH.ssp`` writes one archive holding:

- ``SystemStructure.ssd``: the system ``QuarterCarOn<Profile>`` with two
  components, ``road`` (resources/RoadProfile.fmu) and ``car``
  (resources/QuarterCar.fmu), their connectors (with units), the connections
  ``road.z -> car.z_y``, ``road.v -> car.v_y``, ``road.a -> car.a_y``, the
  unit definitions, and a DefaultExperiment (start 0, stop = 3 s after the
  wheel leaves the profile) carrying the OSP annotation
  ``<osp:FixedStepAlgorithm baseStepSize="0.001"/>`` that libcosim reads; the system
  carries OpenModelica's annotation ``<oms:FixedStepMaster description="oms-ma"
  stepSize="0.001" relativeTolerance="1e-4"/>`` (the same step), without which
  OMSimulator's command line cannot tell the system's type and refuses the archive.
- ``resources/road.ssv``, ``resources/car.ssv``: the parameter values (SSP
  parameter sets, bound to each component by a ParameterBinding).
- ``resources/QuarterCar.fmu``, ``resources/RoadProfile.fmu``: the FMUs.

The archive is reproducible: entries sorted, fixed timestamps and
permissions, the same FMU bytes in, the same archive out.  ``fmus/QuarterCarOnBump.ssp``
(the paper's default case: bump L = 1 m, h = 0.1 m, 10 km/h) is written by
``python build_fmu.py`` next to the FMUs (:func:`build_all`); tests/cosim/test_ssp.py fails
when it is stale.

The XML follows the SSP 1.0 schemas (validated with lxml against the XSDs that
fmpy ships in ``fmpy/ssp/schema``) and uses the literal prefixes ``ssd:``,
``ssc:``, ``ssv:``, ``osp:`` and ``oms:``, because libcosim's SSP parser (boost
property_tree) matches element names with their prefixes.

Running it:

- libcosim: ``CosimExecution.from_ssp_file(path)`` -- :func:`simulate_libcosim`.
- fmpy: ``fmpy.ssp.simulate.simulate_ssp`` -- :func:`simulate_fmpy`.  fmpy
  applies no ParameterBinding by itself (it takes a ``parameter_set``
  argument with names ``<component>.<variable>``; :func:`fmpy_parameter_set`
  builds it from the archive), ignores the DefaultExperiment (we pass
  start/stop/step from it), starts every connector at 0, steps Jacobi-style
  and stamps each row with the time at the *start* of the step although the
  values are those at its end.  :func:`simulate_fmpy` reports the rows as fmpy
  stamps them (``restamp=False``) or moved to the time their values belong to.
  fmpy also mis-wires an input connector that has no connection (it reuses the
  previous connection's source), so only connected inputs are declared.
- Ecos (``ecos simulate --path X.ssp --stepSize 0.001 --parameterSet case``):
  Ecos applies no ParameterBinding unless a parameter set is named, and then only
  the ssv:ParameterSets of that name; both components' sets are named
  :data:`PARAMETER_SET` so that one name applies the whole case.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from dataclasses import astuple, dataclass
from pathlib import Path

import numpy as np

from qcfmu.core.parameters import DEFAULT_STEP, car_parameters, controller_parameters, law_name
from qcfmu.core.road import RoadSpec
from qcfmu.cosim import libcosim, scratch
from qcfmu.cosim.system import (
    CAR,
    CAR_FMU,
    CAR_OUTPUT_OF,
    CAR_OUTPUTS,
    CONNECTIONS,
    CONTROLLER,
    CONTROLLER_FMU,
    QUARTER_CAR_CONTROLLED,
    QUARTER_CAR_ON_ROAD,
    ROAD,
    ROAD_FMU,
    ROAD_OUTPUTS,
    VALUE_TYPES,
    Component,
    Connection,
    System,
    controller_values,
    existing_fmu,
)
from qcfmu.fmu.build import _write_zip, build_fmus, default_dest
from qcfmu.fmu.interface import UNIT_DEFINITIONS
from qcfmu.fmu.model_description import _num
from qcfmu.results import COLUMNS, Result

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
OSP_ANNOTATION = "com.opensimulationplatform"
#: OMSimulator's command line takes a system's type only from its own annotation.
OMS_ANNOTATION = "org.openmodelica"
SSD_NAME = "SystemStructure.ssd"
CAR_SOURCE = f"resources/{CAR.fmu}"
ROAD_SOURCE = f"resources/{ROAD.fmu}"
CAR_SSV = f"resources/{CAR.name}.ssv"
ROAD_SSV = f"resources/{ROAD.name}.ssv"
#: The name of both components' ssv:ParameterSet: one name, so that a tool applying one
#: parameter set per run by name (Ecos: ``--parameterSet case``) gets the whole case.
PARAMETER_SET = "case"
DEFAULT_SSP_NAME = "QuarterCarOnBump.ssp"
CONTROLLER_SOURCE = f"resources/{CONTROLLER.fmu}"
CONTROLLER_SSV = f"resources/{CONTROLLER.name}.ssv"
#: The committed three-FMU system: the default case with skyhook-active control.
SKYHOOK_SSP_NAME = "QuarterCarSkyhook.ssp"
#: An ssd:Component's type: an FMU.
FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
#: An ssd:Connection's attributes, in the order of a Connection's fields.
CONNECTION_ENDS = ("startElement", "startConnector", "endElement", "endConnector")


def _root(tag: str, prefixes: tuple[str, ...], **attrs) -> ET.Element:
    return ET.Element(tag, {**{f"xmlns:{p}": NS[p] for p in prefixes}, **attrs})


def _sub(parent, tag, **attrs) -> ET.Element:
    return ET.SubElement(parent, tag, {k: v for k, v in attrs.items() if v is not None})


def _to_bytes(root: ET.Element) -> bytes:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True) + b"\n"


def _units(parent, prefix: str, used: set[str]) -> None:
    if not used:
        return
    units = _sub(parent, f"{prefix}:Units")
    for name in sorted(used):
        exps, _ = UNIT_DEFINITIONS[name]
        u = _sub(units, "ssc:Unit", name=name)
        _sub(u, "ssc:BaseUnit", **{k: str(e) for k, e in exps.items()})


def system_name(road: RoadSpec, controller: Mapping[str, float] | None = None) -> str:
    words = [] if controller is None else law_name(int(controller["law"])).split("-")
    return f"QuarterCar{''.join(w.capitalize() for w in words)}On{road.profile.capitalize()}"


def ssv_xml(info, values: Mapping[str, float | int]) -> bytes:
    """The ssv:ParameterSet :data:`PARAMETER_SET` of an FMU's parameter values (``info``: its
    interface, which gives each value's kind and unit)."""
    var = {v.name: v for v in info.variables}
    root = _root("ssv:ParameterSet", ("ssv", "ssc"), version="1.0", name=PARAMETER_SET)
    params = _sub(root, "ssv:Parameters")
    for name, value in values.items():
        kind, unit = var[name].kind, var[name].unit
        value = VALUE_TYPES[kind](value)
        _sub(
            _sub(params, "ssv:Parameter", name=name),
            f"ssv:{kind}",
            value=value if kind == "String" else _num(value),
            unit=unit,
        )
    _units(root, "ssv", {var[n].unit for n in values} - {None, ""})
    return _to_bytes(root)


def ssd_xml(
    road: RoadSpec, stop_time: float, step: float, controller: Mapping[str, float] | None = None
) -> bytes:
    """The SystemStructure.ssd of the coupled system (with a controller: three FMUs)."""
    car, rd = ({v.name: v for v in c.info.variables} for c in (CAR, ROAD))
    name = system_name(road, controller)
    system_desc = QUARTER_CAR_ON_ROAD if controller is None else QUARTER_CAR_CONTROLLED
    root = _root(
        "ssd:SystemStructureDescription",
        ("ssd", "ssc", "ssv", "osp", "oms"),
        name=name,
        version="1.0",
        generationTool="qcfmu",
        description="RoadProfile.fmu drives QuarterCar.fmu (Mitra & Banerjee 2013 "
        "4-DOF driver-seat quarter car)",
    )
    system = _sub(
        root,
        "ssd:System",
        name=name,
        description=f"{road.profile}: height {_num(road.height)} m, length "
        f"{_num(road.length)} m, speed {road.speed_kmh:g} km/h, distance "
        f"{_num(road.distance)} m",
    )
    elements = _sub(system, "ssd:Elements")
    used = set()

    def component(cname, source, connectors, ssv):
        c = _sub(elements, "ssd:Component", name=cname, source=source, type=FMU_MIME_TYPE)
        cons = _sub(c, "ssd:Connectors")
        for var in connectors:
            k = _sub(cons, "ssd:Connector", name=var.name, kind=var.causality)
            _sub(k, "ssc:Real", unit=var.unit)
            if var.unit:
                used.add(var.unit)
        _sub(_sub(c, "ssd:ParameterBindings"), "ssd:ParameterBinding", source=ssv)

    road_outs = [rd[n] for n in ROAD_OUTPUTS]
    car_conns = [car[i] for _, i in CONNECTIONS]
    if controller is not None:
        car_conns.append(car["F_act"])
    car_conns += [car[n] for n in CAR_OUTPUTS]
    component(ROAD.name, ROAD_SOURCE, road_outs, ROAD_SSV)
    component(CAR.name, CAR_SOURCE, car_conns, CAR_SSV)
    if controller is not None:
        ctl = [v for v in CONTROLLER.info.variables if v.causality in ("input", "output")]
        component(CONTROLLER.name, CONTROLLER_SOURCE, ctl, CONTROLLER_SSV)
    conns = _sub(system, "ssd:Connections")
    for c in system_desc.connections:
        _sub(conns, "ssd:Connection", **dict(zip(CONNECTION_ENDS, astuple(c))))
    oms = _sub(_sub(system, "ssd:Annotations"), "ssc:Annotation", type=OMS_ANNOTATION)
    _sub(
        _sub(_sub(oms, "oms:Annotations"), "oms:SimulationInformation"),
        "oms:FixedStepMaster",
        description="oms-ma",
        stepSize=_num(step),
        relativeTolerance="1e-4",
    )
    _units(root, "ssd", used)
    de = _sub(root, "ssd:DefaultExperiment", startTime="0", stopTime=_num(stop_time))
    ann = _sub(_sub(de, "ssd:Annotations"), "ssc:Annotation", type=OSP_ANNOTATION)
    _sub(_sub(ann, "osp:Algorithm"), "osp:FixedStepAlgorithm", baseStepSize=_num(step))
    return _to_bytes(root)


def entries(
    road: RoadSpec | None = None,
    params: Mapping[str, float] | None = None,
    stop_time: float | None = None,
    step: float = DEFAULT_STEP,
    car_fmu: str | Path | None = None,
    road_fmu: str | Path | None = None,
    controller: Mapping[str, object] | None = None,
    controller_fmu: str | Path | None = None,
) -> dict:
    """{archive name: bytes} of the SSP (``controller``: its parameters, for three FMUs)."""
    road = RoadSpec() if road is None else road
    p = car_parameters(params)
    ctl = None if controller is None else controller_parameters(controller)
    stop = road.default_stop_time if stop_time is None else float(stop_time)
    if not (math.isfinite(stop) and stop > 0):
        raise ValueError(f"stop time = {stop_time!r} s must be finite and > 0 s")
    if not (isinstance(step, (int, float)) and math.isfinite(step) and 0 < step <= stop):
        raise ValueError(
            f"step = {step!r} s is outside its allowed range (0, stop time {stop:g}] s"
        )
    libcosim.to_nanoseconds(step, "step")  # libcosim counts in ns; refuse a step it would round
    files = {}
    sources = [(CAR_SOURCE, car_fmu or CAR_FMU), (ROAD_SOURCE, road_fmu or ROAD_FMU)]
    if ctl is not None:
        sources.append((CONTROLLER_SOURCE, controller_fmu or CONTROLLER_FMU))
    for name, path in sources:
        files[name] = existing_fmu(path).read_bytes()
    files[SSD_NAME] = ssd_xml(road, stop, step, ctl)
    files[CAR_SSV] = ssv_xml(CAR.info, p)
    files[ROAD_SSV] = ssv_xml(ROAD.info, road.fmu_parameters())
    if ctl is not None:
        files[CONTROLLER_SSV] = ssv_xml(CONTROLLER.info, controller_values(ctl, p))
    return files


def export_ssp(path: str | Path, *args, **kwargs) -> Path:
    """Write the SSP archive of :func:`entries` (its arguments) to ``path`` (atomically,
    reproducibly); return the path.

    ``controller``: the controller's parameters (``law`` by name or code): the archive
    then holds the three-FMU system road -> car <-> controller."""
    path = Path(path)
    if path.suffix.lower() != ".ssp":
        raise ValueError(f"SSP file {str(path)!r} must end in .ssp")
    if not path.parent.is_dir():  # (a bare file name's parent is ".")
        raise FileNotFoundError(f"output directory {str(path.parent)!r} does not exist")
    _write_zip(path, entries(*args, **kwargs))
    return path


def build_all(dest: str | Path | None = None) -> list[Path]:
    """Everything ``build_fmu.py`` and ``qcfmu build`` write: the FMUs into ``dest``
    (default: the checkout's fmus/), then the SSP files made from them: QuarterCarOnBump.ssp
    (the paper's default case) and QuarterCarSkyhook.ssp (the same with skyhook-active
    control, three FMUs); the paths written."""
    dest = default_dest() if dest is None else Path(dest)
    built = build_fmus(dest)
    fmus = {"car_fmu": dest / CAR.fmu, "road_fmu": dest / ROAD.fmu}
    skyhook = {"controller": {"law": "skyhook-active"}, "controller_fmu": dest / CONTROLLER.fmu}
    return built + [
        export_ssp(dest / DEFAULT_SSP_NAME, **fmus),
        export_ssp(dest / SKYHOOK_SSP_NAME, **fmus, **skyhook),
    ]


# -- reading and checking ----------------------------------------------------------


def _existing_ssp(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SSP file {str(path)!r} does not exist")
    return path


def schema_dir() -> Path:
    import fmpy.ssp  # heavy: fmpy

    return Path(fmpy.ssp.__file__).resolve().parent / "schema"


def validate_ssp(path: str | Path) -> list[str]:
    """Problems found by the SSP 1.0 XSDs (SSD and every .ssv in the archive); [] if none."""
    from lxml import etree  # heavy: lxml

    path = _existing_ssp(path)
    schemas = {
        ".ssd": "SystemStructureDescription.xsd",
        ".ssv": "SystemStructureParameterValues.xsd",
    }
    problems = []
    with zipfile.ZipFile(path) as zf:
        names = zf.namelist()
        if SSD_NAME not in names:
            return [f"{path.name}: no {SSD_NAME} in the archive"]
        for name in names:
            suffix = Path(name).suffix
            if suffix not in schemas:
                continue
            schema = etree.XMLSchema(file=str(schema_dir() / schemas[suffix]))
            doc = etree.fromstring(zf.read(name))
            if not schema.validate(doc):
                problems += [f"{name}:{e.line}: {e.message}" for e in schema.error_log]
    problems += [
        f"{SSD_NAME}: {m} is referenced but not in the archive"
        for m in read_ssp(path, complete=False).missing
    ]
    return problems


@dataclass(frozen=True)
class Archive:
    """An SSP archive as read by :func:`read_ssp`: its system (components known by their
    FMUs: ``Component.fmu`` is the archive entry), the ParameterBindings' values per
    component, the DefaultExperiment (start, stop [s]) and the OSP base step [s]."""

    path: Path
    system: System
    parameters: dict[str, dict[str, float | int]]
    start_time: float
    stop_time: float
    step: float
    #: Files the SSD references that are not in the archive ("component: entry").
    missing: tuple[str, ...] = ()

    def extract_fmus(self, folder: str | Path) -> dict[str, Path]:
        """Write each component's FMU into ``folder`` (``<component>.fmu``); {component: path}."""
        out = {}
        with zipfile.ZipFile(self.path) as zf:
            for comp in self.system.components:
                out[comp.name] = Path(folder) / f"{comp.name}.fmu"
                out[comp.name].write_bytes(zf.read(comp.fmu))
        return out


def _xml(zf: zipfile.ZipFile, entry: str, path: Path) -> ET.Element:
    try:
        return ET.fromstring(zf.read(entry))
    except ET.ParseError as exc:
        raise ValueError(f"{path}: {entry} is not well-formed XML ({exc})") from None


def read_ssp(path: str | Path, complete: bool = True) -> Archive:
    """Read an SSP archive's SystemStructure.ssd once: its components (FMU sources inside
    the archive), connections, ParameterBindings (.ssv files inside the archive) and
    DefaultExperiment with the OSP annotation ``osp:FixedStepAlgorithm baseStepSize``.

    ``complete``: a file the SSD references but the archive lacks is a ValueError
    (False: it is listed in ``Archive.missing`` and its parameters are skipped).
    """
    path = _existing_ssp(path)
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile:
        raise ValueError(f"SSP file {str(path)!r} is not a zip archive") from None
    with zf:
        names = set(zf.namelist())
        if SSD_NAME not in names:
            raise ValueError(f"{path}: no {SSD_NAME} in the archive")
        root = _xml(zf, SSD_NAME, path)
        system = root.find("ssd:System", NS)
        if system is None:
            raise ValueError(f"{path}: {SSD_NAME} has no ssd:System")
        components, params, missing = [], {}, []
        for comp in system.iterfind("ssd:Elements/ssd:Component", NS):
            name, source = comp.get("name"), comp.get("source")
            if source not in names:
                missing.append(f"component {name!r}: {source}")
            components.append(Component(name, source))
            values: dict[str, float | int] = {}
            for binding in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
                src = binding.get("source")
                if src is None:
                    continue
                if src not in names:
                    missing.append(f"component {name!r}: parameter set {src}")
                    continue
                pset = _xml(zf, src, path)
                for par in pset.iterfind("ssv:Parameters/ssv:Parameter", NS):
                    for kind, cast in VALUE_TYPES.items():
                        el = par.find(f"ssv:{kind}", NS)
                        if el is not None:
                            values[par.get("name")] = cast(el.get("value"))
            params[name] = values
        if complete and missing:
            raise ValueError(f"{path}: {missing[0]} is not in the archive")
        connections = tuple(
            Connection(*(c.get(end) for end in CONNECTION_ENDS))
            for c in system.iterfind("ssd:Connections/ssd:Connection", NS)
        )
    de = root.find("ssd:DefaultExperiment", NS)
    alg = root.find(
        "ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm",
        NS,
    )
    if alg is None or de.get("stopTime") is None or alg.get("baseStepSize") is None:
        raise ValueError(
            f"{path}: {SSD_NAME} needs a DefaultExperiment with a stopTime and an "
            f"osp:FixedStepAlgorithm baseStepSize"
        )
    return Archive(
        path,
        System(system.get("name") or path.stem, tuple(components), connections),
        params,
        float(de.get("startTime", "0")),
        float(de.get("stopTime")),
        float(alg.get("baseStepSize")),
        tuple(missing),
    )


def simulate_libcosim(path: str | Path) -> Result:
    """Run the archive in libcosim (``CosimExecution.from_ssp_file``) over its DefaultExperiment."""
    from libcosimpy.CosimExecution import CosimExecution  # heavy: libcosimpy

    path = Path(path)
    archive = read_ssp(path)
    if archive.start_time != 0.0:
        raise ValueError(f"{path}: startTime = {archive.start_time!r} s; only 0 is supported")
    h_ns = libcosim.to_nanoseconds(archive.step, "baseStepSize")
    libcosim.quiet_logging()
    try:
        with scratch.redirect():  # libcosim unpacks the archive and FMUs into $TMPDIR
            execution = CosimExecution.from_ssp_file(str(path.resolve()))
    except AssertionError:
        raise libcosim.LibcosimError(
            f"libcosim could not load {path}: {libcosim.last_error()}"
        ) from None
    car = execution.slave_index_from_instance_name(CAR.name)
    road = execution.slave_index_from_instance_name(ROAD.name)
    if car is None or road is None:
        raise libcosim.LibcosimError(f"{path}: components {CAR.name!r} and {ROAD.name!r} expected")
    meta = {"source": "libcosim-ssp", "ssp": str(path)}
    return libcosim.observe_and_run(execution, car, road, archive.stop_time, h_ns, meta=meta)


def fmpy_parameter_set(archive: Archive):
    """The archive's ParameterBindings as one fmpy ParameterSet named <component>.<variable>."""
    from fmpy.ssp.ssd import Parameter, ParameterSet  # heavy: fmpy

    out = ParameterSet(name="bindings")
    for comp, values in archive.parameters.items():
        for name, value in values.items():
            kind = {int: "Integer", str: "String"}.get(type(value), "Real")
            out.parameters.append(Parameter(name=f"{comp}.{name}", type=kind, value=value))
    return out


def simulate_fmpy(path: str | Path, restamp: bool = False) -> Result:
    """Run the archive with fmpy's ``simulate_ssp`` over its DefaultExperiment.

    fmpy stamps each row with the time at the start of the step whose end
    values it holds, and has no row for t = 0.  ``restamp=False`` returns the
    rows as fmpy stamps them; ``restamp=True`` moves each row to the time its
    values belong to (start + (k + 1) h).
    """
    from fmpy.ssp.simulation import simulate_ssp  # heavy: fmpy

    archive = read_ssp(path)
    start, step = archive.start_time, archive.step
    with scratch.redirect() as tmp:  # fmpy unpacks the archive and FMUs into tempfile's folder
        rows = simulate_ssp(
            str(path),
            start_time=start,
            stop_time=archive.stop_time,
            step_size=step,
            parameter_set=fmpy_parameter_set(archive),
        )
        scratch.remove(tmp)
    time = np.asarray(rows["time"], dtype=float)
    if restamp:
        time = start + step * np.arange(1, len(time) + 1)
    sig = {c: np.asarray(rows[f"car.{CAR_OUTPUT_OF.get(c, c)}"], dtype=float) for c in COLUMNS}
    return Result(
        time=time,
        signals=sig,
        meta={"source": "fmpy-ssp", "ssp": str(path), "comm_step": step, "restamped": restamp},
    )
