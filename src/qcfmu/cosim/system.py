"""The coupled systems, described once: their components, their FMUs, the connections.

Plain data, read by the masters and the exporter (``cosim.master``, ``cosim.libcosim``,
``cosim.ssp``) and by the CLI's defaults:

- :data:`ROAD`, :data:`CAR` and :data:`CONTROLLER`: the components, each an instance
  name, the file name of its FMU and its interface (:mod:`qcfmu.fmu.interface`:
  parameters, inputs, outputs and their direct dependencies); a :class:`Component`
  read from an SSP archive has no interface (the master reads its FMU's);
- :data:`QUARTER_CAR_ON_ROAD`: the system, the two components and the road-to-car
  connections (the road's value, slope and curvature drive the car's hold);
  :data:`QUARTER_CAR_CONTROLLED`: the same and the controller, connected through the
  controller's declared inputs and the car's F_act; :func:`controller_values`: the
  controller's parameter values (its own and the car's that it declares);
- derived names: :data:`CONNECTIONS`, :data:`CAR_OUTPUTS`, :data:`ROAD_OUTPUTS`;
- the FMU files: :func:`fmu_path` finds a component's FMU in the package data
  (``qcfmu/fmus``, through :mod:`importlib.resources`; in a source checkout that
  folder is a link to the top-level ``fmus/``, see docs/packaging.md); the
  environment variables ``QCFMU_CAR_FMU``, ``QCFMU_ROAD_FMU`` and
  ``QCFMU_CONTROLLER_FMU`` override them; :func:`fmu_files`: a system's files, some
  given per run.
"""

from __future__ import annotations

import importlib.resources
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from qcfmu.core.parameters import unknown_name_message
from qcfmu.fmu.interface import (
    QUARTER_CAR_INFO,
    ROAD_PROFILE_INFO,
    SUSPENSION_CONTROLLER_INFO,
    FmuInfo,
)

#: The package-data folder (inside the ``qcfmu`` package) holding the built FMUs and SSP.
DATA_FOLDER = "fmus"
#: The Python type of a value of each kind of FMI variable (parameter sets, start values).
VALUE_TYPES = {"Real": float, "Integer": int, "String": str}


@dataclass(frozen=True)
class Component:
    """One FMU instance of a system: its name there, its FMU file name, its interface.

    ``info`` is None for a component known only by its FMU (one read from an SSP
    archive): the master then takes its variables from the FMU's model description.
    """

    name: str
    fmu: str
    info: FmuInfo | None = None

    def names(self, causality: str, attribute: str = "name") -> tuple[str, ...]:
        """The ``attribute`` of the component's declared variables of this causality
        (parameter, input, output)."""
        variables = () if self.info is None else self.info.variables
        return tuple(getattr(v, attribute) for v in variables if v.causality == causality)

    parameters = property(lambda self: self.names("parameter"))
    inputs = property(lambda self: self.names("input"))
    outputs = property(lambda self: self.names("output"))

    @property
    def columns(self) -> tuple[str, ...]:
        """The results column each output fills (aligned with ``outputs``): its name, or
        the interface's ``column`` (the car's seat_in_contact fills seat_contact)."""
        return tuple(c or n for c, n in zip(self.names("output", "column"), self.outputs))

    @property
    def feedthrough(self) -> tuple[str, ...]:
        """Outputs that depend directly on an input (at the same time instant)."""
        return tuple(n for d, n in zip(self.names("output", "depends"), self.outputs) if d)


@dataclass(frozen=True)
class Connection:
    """``source_component.source`` drives ``target_component.target``."""

    source_component: str
    source: str
    target_component: str
    target: str


@dataclass(frozen=True)
class System:
    """Components and the connections between them."""

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...]

    def component(self, name: str) -> Component:
        for c in self.components:
            if c.name == name:
                return c
        raise KeyError(
            f"no component {name!r} in system {self.name} (components: "
            f"{', '.join(c.name for c in self.components)})"
        )

    def __post_init__(self):
        sources: dict[tuple[str, str], str] = {}
        for c in self.connections:
            src, dst = self.component(c.source_component), self.component(c.target_component)
            known = src.info is not None and dst.info is not None
            if known and (c.source not in src.outputs or c.target not in dst.inputs):
                raise ValueError(
                    f"connection {c} does not join an output of "
                    f"{src.name} to an input of {dst.name}"
                )
            source, target = f"{src.name}.{c.source}", (dst.name, c.target)
            if target in sources:
                raise ValueError(
                    f"input {dst.name}.{c.target} is connected twice (from "
                    f"{sources[target]} and {source})"
                )
            sources[target] = source


ROAD = Component("road", "RoadProfile.fmu", ROAD_PROFILE_INFO)
CAR = Component("car", "QuarterCar.fmu", QUARTER_CAR_INFO)

#: The road FMU drives the car FMU: height, slope and curvature under the tire.
QUARTER_CAR_ON_ROAD = System(
    "QuarterCarOnRoad",
    (ROAD, CAR),
    (
        Connection("road", "z", "car", "z_y"),
        Connection("road", "v", "car", "v_y"),
        Connection("road", "a", "car", "a_y"),
    ),
)

CONTROLLER = Component("controller", "SuspensionController.fmu", SUSPENSION_CONTROLLER_INFO)

#: The road drives the car; the controller reads the car's state and closes the loop
#: through the car's F_act (a sampled-data controller: see docs/control.md).
QUARTER_CAR_CONTROLLED = System(
    "QuarterCarControlled",
    (ROAD, CAR, CONTROLLER),
    (
        *QUARTER_CAR_ON_ROAD.connections,
        *(Connection("car", s, "controller", s) for s in CONTROLLER.inputs),
        Connection("controller", "F_act", "car", "F_act"),
    ),
)


def controller_values(controller: Mapping[str, float], car: Mapping[str, float]) -> dict:
    """The controller component's parameter values: its own (``controller``) and the car's
    that it declares (lqr-active's design model, under the car's names; the car's options
    such as tire_contact are not among them)."""
    return {**controller, **{n: car[n] for n in CONTROLLER.parameters if n in car}}


#: (road output, car input) pairs of the system's connections.
CONNECTIONS: tuple[tuple[str, str], ...] = tuple(
    (c.source, c.target) for c in QUARTER_CAR_ON_ROAD.connections
)
CAR_OUTPUTS = CAR.outputs  #: the states, accelerations and tire/suspension signals
#: The results column of each car output (aligned with CAR_OUTPUTS): the one place where an
#: FMU variable's name and its column differ (seat_in_contact -> seat_contact).
CAR_COLUMNS = CAR.columns
#: {results column: the car output that fills it}.
CAR_OUTPUT_OF = dict(zip(CAR_COLUMNS, CAR_OUTPUTS))
ROAD_OUTPUTS = ROAD.outputs  #: z, v, a, next_break


def output_column(model_identifier: str, variable: str) -> str:
    """The column an FMU's output fills in a run's results: the interface's column for
    qcfmu's own FMUs (the car's seat_in_contact fills seat_contact), else its name."""
    for comp in (ROAD, CAR, CONTROLLER):
        if comp.info.model_identifier == model_identifier:
            return dict(zip(comp.outputs, comp.columns)).get(variable, variable)
    return variable


def plain_names(columns, system: System = QUARTER_CAR_CONTROLLED) -> dict[str, str]:
    """{column: the name ``qcfmu simulate`` gives it} for a run's ``component.variable``
    columns (``qcfmu run`` records those): ``car.z_h`` is ``z_h``, ``controller.F_act`` is
    ``F_act``, and an output that drives a car input is that input (``road.z`` is ``z_y``).
    Columns of other components, and names already plain, are left as they are."""
    drives = {
        f"{c.source_component}.{c.source}": c.target
        for c in system.connections
        if c.target_component == CAR.name
    }

    def plain(column: str) -> str:
        comp, _, var = column.partition(".")
        return drives.get(column, var if var and comp in (CAR.name, CONTROLLER.name) else column)

    return {c: plain(c) for c in columns}


def data_file(name: str) -> Path:
    """A file of the package data folder ``qcfmu/fmus`` (it may not exist yet)."""
    folder = importlib.resources.files("qcfmu") / DATA_FOLDER
    if not isinstance(folder, Path):  # a zipped install: FMUs must be real files to load
        raise FileNotFoundError(
            f"qcfmu's package data {folder} is not a folder on disk; "
            f"install qcfmu unzipped (pip install qcfmu)"
        )
    return folder / name


def fmu_path(component: Component) -> Path:
    """The FMU file of ``component``: $QCFMU_<NAME>_FMU, else the package data's."""
    override = os.environ.get(f"QCFMU_{component.name.upper()}_FMU")
    return Path(override) if override else data_file(component.fmu)


CAR_FMU = fmu_path(CAR)
ROAD_FMU = fmu_path(ROAD)
CONTROLLER_FMU = fmu_path(CONTROLLER)


def existing_fmu(path: str | os.PathLike) -> Path:
    """``path`` as a Path; FileNotFoundError (saying how to build the FMUs) if it is no file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"FMU file {str(path)!r} does not exist (run `qcfmu build` or python build_fmu.py)"
        )
    return path


def fmu_files(system: System, fmus: Mapping[str, str | Path | None] | None = None) -> dict:
    """{component: FMU file} of ``system``: ``fmus``' entry if given (not None), else
    the package data's (:func:`fmu_path`)."""
    given = {k: v for k, v in (fmus or {}).items() if v is not None}
    names = [c.name for c in system.components]
    for name in given:
        if name not in names:
            raise KeyError(unknown_name_message(f"component of {system.name}", name, names))
    return {
        c.name: Path(given[c.name]) if c.name in given else fmu_path(c) for c in system.components
    }
