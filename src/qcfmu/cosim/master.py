"""The co-simulation master: any :class:`qcfmu.cosim.system.System` of FMI 2.0
co-simulation FMUs, through fmpy.

:func:`simulate` runs the quarter car on its road (two FMUs, the system
``QUARTER_CAR_ON_ROAD``) or, with a ``controller``, road -> car <-> controller
(three FMUs, ``QUARTER_CAR_CONTROLLED``); :func:`run_ssp` runs the system of an
SSP archive.  All of them go through one :class:`Master`, loaded once per process
per system and FMU files (:func:`master`); each later run ``fmi2Reset``\\ s it.

Algorithm (per run):

1. **Order.**  From each FMU's ModelStructure (an output's declared direct
   dependencies on inputs) and the connections, the master builds the graph of
   variables: ``output -> connected input`` and ``input -> output that depends
   on it directly``.  A cycle is an *algebraic loop*: refused when the master is
   made, before any step, with a message naming the variables around it.
   Otherwise each connection gets the length of the longest path to its source;
   at every communication point the master transfers values in that order
   (Gauss-Seidel over the dependency graph: an output is read only after every
   input it depends on has its new value).  For a sampled-data controller
   (outputs a function of its inputs) this is exactly the zero-order hold: its
   force is computed from the state at t_k and held over [t_k, t_k+1].
2. **Start.**  Parameter values by name, ``fmi2SetupExperiment``, enter and
   exit initialisation; then the constant inputs (unconnected inputs: given,
   else their start values) and the first transfer.
3. **Steps.**  Every FMU steps over each interval of the fixed grid
   ``t_k = t_start + k h``.  Any FMU with a Real output named ``next_break``
   offers the time of its next discontinuity (the road); when the earliest
   falls inside a step (further than :data:`~qcfmu.core.road.SNAP` from either
   end) the step is split so that a communication point lands exactly on it,
   and the values there start the next sub-step.  After each (sub-)step the
   values are transferred again, so a target's direct feedthrough (the car's
   accelerations and tire signals) sees its sources at that time.
4. **Recording.**  Any variable (``component.variable``) may be recorded, at
   every ``output_every``-th grid point, after the transfers of that point.
   Every value the master holds lives in one block of doubles; a recorded row
   is one numpy copy of the part of it that holds the recorded values (after one
   fmi2GetReal per component whose recorded outputs no transfer reads), and the
   columns are picked from the rows after the run.
5. **Progress and Ctrl-C.**  ``progress(done, total)`` is called every 1024
   steps and at the end; Ctrl-C (or SIGTERM) while the FMUs load or run is
   raised as KeyboardInterrupt once they are loaded or between two steps
   (:func:`qcfmu.cosim.instance.deferred_interrupts`), never inside an FMU
   (pythonfmu would turn it into fmi2Fatal).

FMU errors (a status of fmi2Error or worse, or fmi2Discard from doStep) raise
:class:`FmuError` carrying the FMU's own log messages.  The hot loop calls the
FMUs' C functions through ctypes with preallocated arrays: per communication
point one fmi2GetReal per transfer stage (the connections of one rank from one
component to another), one fmi2SetReal per target, one fmi2DoStep per FMU.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tempfile
import threading
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
from fmpy.fmi2 import fmi2Real, fmi2True

from qcfmu.core.parameters import (
    DEFAULT_STEP,
    SEMI_ACTIVE_LAWS,
    car_parameters,
    controller_parameters,
    law_name,
    unknown_name_message,
)
from qcfmu.core.road import SNAP, RoadSpec
from qcfmu.cosim import scratch, ssp
from qcfmu.cosim.instance import FmuError, FmuInstance, deferred_interrupts
from qcfmu.cosim.system import (
    CAR,
    CAR_OUTPUT_OF,
    CONTROLLER,
    QUARTER_CAR_CONTROLLED,
    QUARTER_CAR_ON_ROAD,
    Connection,
    System,
    controller_values,
    fmu_files,
    output_column,
)
from qcfmu.results import COLUMNS, Result, check_force, check_time_grid

#: Name of the output by which an FMU offers its next breakpoint [s].
NEXT_BREAK = "next_break"
#: Columns a controlled run adds to results.COLUMNS: the controller's outputs.
CONTROL_COLUMNS = CONTROLLER.outputs
#: How often (in steps, a power of 2) the loop reports progress and raises a noted Ctrl-C.
CHECK_EVERY = 1024

assert set(COLUMNS) == {*CAR.columns, *(c.target for c in QUARTER_CAR_ON_ROAD.connections)}, (
    "results.COLUMNS are the car's outputs and its connected inputs"
)

Progress = Callable[[int, int], object]


class AlgebraicLoopError(ValueError):
    """The connections close a loop of direct dependencies (``loop``: its variables)."""

    def __init__(self, loop: Sequence[str]):
        self.loop = list(loop)
        super().__init__(
            "algebraic loop: " + " -> ".join(self.loop) + " (each output depends directly on "
            "the input before it, through the connections); this master does not iterate: "
            "break the loop (e.g. connect a state instead of a direct-feedthrough output)"
        )


class Master:
    """The FMUs of ``system`` loaded and instantiated once; :meth:`run` resets and runs them
    (many times).  ``fmus``: {component: FMU file} overriding the package data's."""

    def __init__(self, system: System, fmus: Mapping[str, str | Path | None] | None = None):
        self.system = system
        self.instances: dict[str, FmuInstance] = {}
        try:
            with deferred_interrupts():  # instantiation runs the FMUs' Python too
                for comp, path in fmu_files(system, fmus).items():
                    self.instances[comp] = FmuInstance(path, comp)
            self._check_interfaces()
            self._check_connections()
            self.order = self._plan()
        except BaseException:
            self.close()
            raise
        self._used = False
        self._lock = threading.Lock()

    def close(self):
        """Free the FMU instances (and leave the process-wide cache, if this master is in it)."""
        for key in [k for k, m in _MASTERS.items() if m is self]:
            del _MASTERS[key]
        for inst in self.instances.values():
            inst.close()
        self.instances = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- structure -------------------------------------------------------------------------
    def _check_interfaces(self):
        """Each FMU has the inputs and outputs its component declares (if it declares any)."""
        for comp in self.system.components:
            if comp.info is None:
                continue
            inst = self.instances[comp.name]
            missing = [n for n in (*comp.inputs, *comp.outputs) if n not in inst.vr]
            if missing:
                raise ValueError(
                    f"FMU file {str(inst.path)!r} (model "
                    f"{inst.md.coSimulation.modelIdentifier}) is not a "
                    f"{comp.info.model_identifier} FMU: it has no variable {missing[0]!r}"
                )

    def _causality(self, comp: str, var: str) -> str:
        return self.instances[comp].variable(var).causality

    def _check_connections(self):
        for c in self.system.connections:
            where = f"connection {c.source_component}.{c.source} -> {c.target_component}.{c.target}"
            if self._causality(c.source_component, c.source) != "output":
                raise ValueError(f"{where}: {c.source_component}.{c.source} is not an output")
            if self._causality(c.target_component, c.target) != "input":
                raise ValueError(f"{where}: {c.target_component}.{c.target} is not an input")

    def dependencies(self, comp: str) -> dict[str, list[str]]:
        """output -> the inputs it depends on directly (the FMU's ModelStructure)."""
        md = self.instances[comp].md
        inputs = [v.name for v in md.modelVariables if v.causality == "input"]
        out = {}
        for u in md.outputs:
            deps = u.dependencies
            # FMI 2.0: no dependencies attribute = depends on every input.
            out[u.variable.name] = (
                inputs if deps is None else [d.name for d in deps if d.causality == "input"]
            )
        return out

    def _plan(self) -> list[Connection]:
        """The connections in transfer order; AlgebraicLoopError on a cycle."""
        preds: dict[str, list[str]] = {}  # variable -> the variables it takes its value from
        for c in self.system.connections:
            preds.setdefault(f"{c.target_component}.{c.target}", []).append(
                f"{c.source_component}.{c.source}"
            )
        for comp in self.instances:
            for out, ins in self.dependencies(comp).items():
                preds.setdefault(f"{comp}.{out}", []).extend(f"{comp}.{i}" for i in ins)
        depth: dict[str, int] = {}  # longest path from any source
        on_path: list[str] = []

        def visit(node: str):
            on_path.append(node)
            d = 0
            for p in preds.get(node, ()):
                if p in on_path:
                    loop = on_path[on_path.index(p) :][::-1]
                    raise AlgebraicLoopError([*loop, loop[0]])
                if p not in depth:
                    visit(p)
                d = max(d, depth[p] + 1)
            depth[node] = d
            on_path.pop()

        for node in sorted(preds):
            if node not in depth:
                visit(node)

        def key(c: Connection):
            source = f"{c.source_component}.{c.source}"
            rank = depth.get(source, 0)
            return (rank, c.source_component, c.source, c.target_component, c.target)

        return sorted(self.system.connections, key=key)

    # -- running ---------------------------------------------------------------------------
    def run(
        self,
        stop_time: float,
        comm_step: float = DEFAULT_STEP,
        *,
        start_time: float = 0.0,
        parameters: Mapping[str, Mapping[str, float | int]] | None = None,
        inputs: Mapping[str, Mapping[str, float]] | None = None,
        record: Mapping[str, str] | Sequence[str] | None = None,
        output_every: int = 1,
        progress: Progress | None = None,
        meta: Mapping | None = None,
    ) -> Result:
        """Run from ``start_time`` to ``stop_time`` [s] on the grid start + k comm_step.

        ``parameters``: {component: {name: value}} set before initialisation;
        ``inputs``: {component: {input: value}} held constant (unconnected inputs);
        ``record``: variables ``component.variable`` (a sequence: the column names
        are those strings) or {column: 'component.variable'}; default: every output
        of every component.  Returns a Result on the grid start + k comm_step
        output_every.  ``progress(done, total)``: every 1024 steps and at the end.
        """
        if not self.instances:
            raise RuntimeError(f"the master of {self.system.name} is closed")
        n_steps = check_time_grid(start_time, stop_time, comm_step, output_every)
        targets = self._record_targets(record)
        parameters, inputs = dict(parameters or {}), dict(inputs or {})
        for given in (parameters, inputs):
            for comp in given:
                if comp not in self.instances:
                    raise KeyError(
                        unknown_name_message(
                            f"component of {self.system.name}", comp, self.instances
                        )
                    )
        connected = {(c.target_component, c.target) for c in self.system.connections}
        for comp, values in inputs.items():
            for name in values:
                if self._causality(comp, name) != "input" or (comp, name) in connected:
                    raise ValueError(f"{comp}.{name} is not an unconnected input")
        with self._lock, deferred_interrupts() as pending:
            self._initialise(start_time, parameters)
            loop = _Loop(self, targets, inputs)
            rows = loop.run(start_time, float(comm_step), n_steps, output_every, pending, progress)
        time = start_time + comm_step * output_every * np.arange(len(rows))
        return Result(
            time=time,
            signals={col: rows[:, i].copy() for col, i in zip(targets, loop.columns)},
            meta={
                "source": "cosim",
                "system": self.system.name,
                "comm_step": comm_step,
                **(meta or {}),
            },
        )

    def _record_targets(self, record) -> dict[str, tuple[str, str]]:
        """{column: (component, variable)}; KeyError naming an unknown one."""
        if record is None:  # every output, in the column of the results it fills
            record = {
                f"{c}.{output_column(inst.md.coSimulation.modelIdentifier, u.variable.name)}": (
                    f"{c}.{u.variable.name}"
                )
                for c, inst in self.instances.items()
                for u in inst.md.outputs
            }
        rec = dict(record) if isinstance(record, Mapping) else {r: r for r in record}
        targets = {}
        for column, full in rec.items():
            comp, _, var = full.partition(".")
            if comp not in self.instances:
                raise KeyError(
                    f"recorded variable {full!r}: no component {comp!r} (components: "
                    f"{', '.join(self.instances)})"
                )
            self.instances[comp].variable(var)  # KeyError naming it if it does not exist
            targets[column] = (comp, var)
        return targets

    def _initialise(self, start_time: float, parameters: Mapping[str, Mapping]):
        if self._used:
            for inst in self.instances.values():
                inst.call("reset")
        self._used = True
        for name, inst in self.instances.items():
            inst.set_values(parameters.get(name, {}))
            inst.call("setupExperiment", None, start_time)
            inst.call("enterInitializationMode")
            inst.call("exitInitializationMode")


class _Get:
    """One fmi2GetReal of the schedule: ``names`` of ``component``, then ``copies``
    (target component, slot among its set inputs, index in ``names``); ``offset``: where
    the values land in the block."""

    def __init__(self, component: str):
        self.component = component
        self.names: list[str] = []
        self.copies: list[tuple[str, int, int]] = []
        self.offset = 0


def _inputs_to_set(master: Master, inputs: Mapping) -> dict[str, list[str]]:
    """{component: its Real inputs in value-reference order} of each component the master
    sets: the connections' targets and the components given constant inputs."""
    out = {}
    for comp in [*(c.target_component for c in master.order), *inputs]:
        reals = [
            v
            for v in master.instances[comp].md.modelVariables
            if v.causality == "input" and v.type == "Real"
        ]
        out[comp] = [v.name for v in sorted(reals, key=lambda v: v.valueReference)]
    return out


def _schedule(master: Master, set_inputs: dict[str, list[str]]) -> list[_Get | str]:
    """The calls of one communication point: a get per stage (the consecutive connections,
    in transfer order, of one source/target pair), with ``next_break`` of a component that
    offers it, and each target's set (a component name) as late as possible -- just before
    the first get from it, or at the end -- so a component gets one set per point unless a
    later stage reads it."""
    ops: list[_Get | str] = []
    unset: list[str] = []  # targets whose inputs changed since their last set
    pair = None
    for c in master.order:
        if pair != (c.source_component, c.target_component):
            pair = (c.source_component, c.target_component)
            if c.source_component in unset:
                unset.remove(c.source_component)
                ops.append(c.source_component)
            ops.append(_Get(c.source_component))
            if c.target_component not in unset:
                unset.append(c.target_component)
        get = ops[-1]
        assert isinstance(get, _Get)
        get.copies.append((c.target_component, set_inputs[c.target_component].index(c.target), 0))
        get.names.append(c.source)
    for op in ops:  # each get reads its outputs in the order of the target's slots
        if isinstance(op, str):
            continue
        order = sorted(range(len(op.names)), key=lambda i: op.copies[i][1])
        op.names = [op.names[i] for i in order]
        op.copies = [(dst, slot, k) for k, (dst, slot, _) in enumerate(op.copies[i] for i in order)]
    for comp, inst in master.instances.items():
        if inst.types.get(NEXT_BREAK) != "Real" or master._causality(comp, NEXT_BREAK) != "output":
            continue
        if not any(isinstance(op, _Get) and op.component == comp for op in ops):
            ops.append(_Get(comp))
        for op in ops:
            if isinstance(op, _Get) and op.component == comp:
                op.names.append(NEXT_BREAK)
    return ops + unset


def _runs(copies: list[tuple[str, int, int]]) -> list[tuple[str, int, int, int]]:
    """(target, slot, index, count): the copies merged into runs of consecutive slots
    and indices, each one slice assignment."""
    runs: list[tuple[str, int, int, int]] = []
    for dst, slot, k in copies:
        if runs and runs[-1][0] == dst and runs[-1][1:3] == (slot - runs[-1][3], k - runs[-1][3]):
            runs[-1] = (*runs[-1][:3], runs[-1][3] + 1)
        else:
            runs.append((dst, slot, k, 1))
    return runs


class _Block:
    """One array of doubles cut into regions: :meth:`add` reserves them, :meth:`make`
    allocates; ``values`` is a numpy view of the whole, :meth:`view` a ctypes one of a region."""

    def __init__(self):
        self.size = 0

    def add(self, n: int) -> int:
        self.size += n
        return self.size - n

    def make(self):
        self.array = (fmi2Real * max(1, self.size))()
        self.values = np.frombuffer(self.array, dtype=np.float64)

    def view(self, offset: int, n: int):
        return (fmi2Real * n).from_buffer(self.array, offset * ctypes.sizeof(fmi2Real))


class _Loop:
    """One run's schedule of FMI calls over one block of doubles, and the stepping loop.

    The block holds, per component the master sets, its Real inputs in value-reference
    order (one fmi2SetReal covers them all); per get of the schedule the outputs it reads
    (and recorded outputs that ride on it: those of a component not set after its last
    get); per other recorded component, its recorded variables (one fmi2GetReal at each
    recorded point).  A recorded row is one copy of the block's span that holds the
    recorded values; the columns are picked from the rows after the run.
    """

    def __init__(self, master: Master, targets: dict[str, tuple[str, str]], inputs: Mapping):
        inst = master.instances
        set_inputs = _inputs_to_set(master, inputs)
        ops = _schedule(master, set_inputs)
        gets = [op for op in ops if isinstance(op, _Get)]
        last_get = {op.component: i for i, op in enumerate(ops) if isinstance(op, _Get)}
        fresh = {comp: ops[i] for comp, i in last_get.items() if comp not in ops[i + 1 :]}
        own: dict[str, list[str]] = {}  # component -> variables its own record get reads
        for comp, var in targets.values():
            if var in set_inputs.get(comp, ()):
                continue
            if comp in fresh and master._causality(comp, var) == "output":
                names = fresh[comp].names
            else:
                names = own.setdefault(comp, [])
            if var not in names:
                names.append(var)
        block = _Block()
        set_at = {comp: block.add(len(names)) for comp, names in set_inputs.items()}
        for get in gets:
            get.offset = block.add(len(get.names))
        own_at = {comp: block.add(len(names)) for comp, names in own.items()}
        block.make()
        self.block = block

        def locate(comp: str, var: str) -> int:
            if var in set_inputs.get(comp, ()):
                return set_at[comp] + set_inputs[comp].index(var)
            if comp in fresh and var in fresh[comp].names:
                return fresh[comp].offset + fresh[comp].names.index(var)
            return own_at[comp] + own[comp].index(var)

        at = [locate(*t) for t in targets.values()]
        first = min(at, default=0)
        self.span = block.values[first : max(at, default=0) + 1]  # a view: what a row copies
        self.columns = [i - first for i in at]

        def call(comp: str, fn: str, names: Sequence[str], offset: int, what: str):
            i = inst[comp]
            return (
                getattr(i, fn),
                i.c,
                i.refs(names),
                ctypes.c_size_t(len(names)),  # the calls take ctypes arguments only
                block.view(offset, len(names)),
                i,
                what,
            )

        set_buf = {comp: block.view(set_at[comp], len(names)) for comp, names in set_inputs.items()}
        for comp, names in set_inputs.items():
            given = inputs.get(comp) or {}
            set_buf[comp][:] = [
                float(given.get(n, inst[comp].variable(n).start or 0.0)) for n in names
            ]
        self.schedule = []
        self.breaks = []
        for op in ops:
            if isinstance(op, str):
                entry = call(op, "set_real", set_inputs[op], set_at[op], "fmi2SetReal")
                self.schedule.append((*entry, ()))
                continue
            entry = call(op.component, "get_real", op.names, op.offset, "fmi2GetReal")
            copies = tuple(
                (set_buf[dst], slot, slot + n, k, k + n) for dst, slot, k, n in _runs(op.copies)
            )
            self.schedule.append((*entry, copies))
            if NEXT_BREAK in op.names:
                self.breaks.append((entry[4], op.names.index(NEXT_BREAK)))
        self.records = [
            call(comp, "get_real", names, own_at[comp], "fmi2GetReal")
            for comp, names in own.items()
        ]
        # Components the master sets but no stage feeds: their constant inputs, set once.
        fed = {c.target_component for c in master.order}
        self.once = [
            call(comp, "set_real", names, set_at[comp], "fmi2SetReal")
            for comp, names in set_inputs.items()
            if comp not in fed
        ]
        self.steppers = [(i.do_step, i.c, i) for i in inst.values()]

    def run(self, t_start, h, n_steps, every, pending, progress) -> np.ndarray:
        """The recorded span of the block at each recorded point (one row per ``every``
        steps, from t_start): recorded column j is ``rows[:, self.columns[j]]``."""
        schedule, records, steppers = self.schedule, self.records, self.steppers
        span = self.span
        breaks = self.breaks
        single = breaks[0] if len(breaks) == 1 else None
        for fn, c, vr, n, buf, inst, what in self.once:
            s = fn(c, vr, n, buf)
            if s > 1:
                inst.fail(what, s)

        def communicate() -> float:
            """Transfer every stage in order; the earliest next_break offered [s]."""
            for fn, c, vr, n, buf, inst, what, copies in schedule:
                s = fn(c, vr, n, buf)
                if s > 1:
                    inst.fail(what, s)
                for dst, a, b, c, d in copies:
                    dst[a:b] = buf[c:d]
            if single is not None:
                return single[0][single[1]]
            return min((buf[k] for buf, k in breaks), default=math.inf)

        def record(row):
            for fn, c, vr, n, buf, inst, what in records:
                s = fn(c, vr, n, buf)
                if s > 1:
                    inst.fail(what, s)
            rows[row] = span

        rows = np.empty((n_steps // every + 1, len(span)))
        nb = communicate()
        record(0)
        t = t_start
        row = 1
        mask = CHECK_EVERY - 1
        for k in range(1, n_steps + 1):
            if not k & mask:
                if pending:
                    raise KeyboardInterrupt
                if progress is not None:
                    progress(k, n_steps)
            t_target = t_start + k * h
            while t < t_target - SNAP:
                t_end = nb if (t + SNAP < nb < t_target - SNAP) else t_target
                dt = t_end - t
                for do_step, c, inst in steppers:
                    s = do_step(c, t, dt, fmi2True)
                    if s != 0:
                        inst.fail(f"fmi2DoStep(t={t!r}, h={dt!r})", s)
                t = t_end
                nb = communicate()
            if k % every == 0:
                record(row)
                row += 1
        if progress is not None:
            progress(n_steps, n_steps)
        return rows


# -- the process-wide masters ----------------------------------------------------------------

_MASTERS: dict[tuple, Master] = {}


def master(system: System, fmus: Mapping[str, str | Path | None] | None = None) -> Master:
    """The process-wide Master of ``system`` with these FMU files (loaded on first use)."""
    files = fmu_files(system, fmus)
    key = (system.name, system.connections, *(str(p.resolve()) for p in files.values()))
    m = _MASTERS.get(key)
    if m is None:
        m = _MASTERS[key] = Master(system, files)
    return m


def simulate(
    road: RoadSpec,
    params: Mapping[str, float] | None = None,
    stop_time: float | None = None,
    comm_step: float = DEFAULT_STEP,
    *,
    controller: Mapping[str, object] | None = None,
    start_time: float = 0.0,
    output_every: int = 1,
    F_act: float = 0.0,
    progress: Progress | None = None,
    fmus: Mapping[str, str | Path | None] | None = None,
) -> Result:
    """Co-simulate the quarter car over ``road`` from ``start_time`` to ``stop_time`` [s]
    (default: the road's default stop time) and return a Result with results.COLUMNS on
    the grid start + k comm_step output_every.

    ``params``: car parameter overrides.  ``controller``: controller parameters (``law``
    by name or code): the three FMUs road -> car <-> controller, and the Result has the
    controller's outputs too (:data:`CONTROL_COLUMNS`); for a semi-active law the car's
    passive C_s is 0 unless ``params`` sets it (the controlled damper is then the whole
    damper, docs/control.md).  Without a controller, ``F_act`` [N] is a constant force
    on the car's actuator input.  ``fmus``: {component: FMU file} overriding the package
    data's.  ``progress(done, total)`` is called every 1024 steps and at the end.
    """
    if not isinstance(road, RoadSpec):
        raise TypeError(f"road must be a qcfmu.core.road.RoadSpec, not {type(road).__name__}")
    overrides = dict(params or {})
    if controller is not None:
        ctl = controller_parameters(controller)
        if law_name(int(ctl["law"])) in SEMI_ACTIVE_LAWS:
            overrides.setdefault("C_s", 0.0)
    car = car_parameters(overrides)
    force = check_force(F_act)
    stop = road.default_stop_time if stop_time is None else stop_time
    parameters = {CAR.name: car, "road": road.fmu_parameters()}
    meta = {"road": road, "params": dict(car)}
    record = {c: f"{CAR.name}.{CAR_OUTPUT_OF.get(c, c)}" for c in COLUMNS}
    if controller is None:
        system, inputs = QUARTER_CAR_ON_ROAD, {CAR.name: {"F_act": force}}
    else:
        if force != 0.0:
            raise ValueError("F_act: with a controller the car's F_act is the controller's output")
        system, inputs = QUARTER_CAR_CONTROLLED, {}
        parameters[CONTROLLER.name] = controller_values(ctl, car)
        record.update({c: f"{CONTROLLER.name}.{c}" for c in CONTROL_COLUMNS})
        meta["controller"] = ctl
    return master(system, fmus).run(
        stop,
        comm_step,
        start_time=start_time,
        parameters=parameters,
        inputs=inputs,
        record=record,
        output_every=output_every,
        progress=progress,
        meta=meta,
    )


def run_ssp(
    path: str | Path,
    record: Sequence[str] | None = None,
    stop_time: float | None = None,
    comm_step: float | None = None,
) -> Result:
    """Run an SSP archive's system (:func:`qcfmu.cosim.ssp.read_ssp`) over its
    DefaultExperiment, with its parameter bindings.

    ``record``: ``component.variable`` names; default every output of every
    component.  The FMUs are extracted into a temporary folder, removed after.
    """
    archive = ssp.read_ssp(path)
    folder = Path(tempfile.mkdtemp(prefix="ssp-", dir=scratch.root()))
    try:
        with Master(archive.system, archive.extract_fmus(folder)) as m:
            return m.run(
                archive.stop_time if stop_time is None else stop_time,
                archive.step if comm_step is None else comm_step,
                start_time=archive.start_time,
                parameters=archive.parameters,
                record=record,
                meta={"ssp": str(path)},
            )
    finally:
        shutil.rmtree(folder, ignore_errors=True)


__all__ = [
    "AlgebraicLoopError",
    "CONTROL_COLUMNS",
    "FmuError",
    "Master",
    "master",
    "run_ssp",
    "simulate",
]
