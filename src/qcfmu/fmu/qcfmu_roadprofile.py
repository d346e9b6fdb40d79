"""pythonfmu slave script of RoadProfile.fmu (an FMU source, not a package module).

Imports the bundled ``qcfmu_fmu`` copy of qcfmu (see qcfmu_quartercar.py).
Interface (qcfmu_fmu.fmu.interface.ROAD_PROFILE): parameters profile (1=bump,
2=step, 3=pothole, 4=trapezoid, 5=iso8608, 6=sine), height, length, speed, distance, ramp;
outputs z, v, a (right-hand limits at breakpoints) and next_break; then the
iso8608 parameters roughness, seed, waves, n_min, n_max.

Faults (docs/faults.md): no callback ever raises, and pythonfmu 0.7.0 cannot
return fmi2Error from fmi2SetReal/fmi2SetInteger or
fmi2ExitInitializationMode.  A bad parameter (checked at
fmi2ExitInitializationMode, or any change after it), a bad value reference or
type, a non-finite start time or an unexpected internal error is logged at
fmi2Error status (naming the variable, the value and the allowed range) and
kept as the fault: every later doStep answers fmi2Discard repeating it, until
fmi2Reset.  A doStep with a bad step size or current time discards that step
only.
"""

from pythonfmu import DefaultExperiment, Fmi2Slave

from qcfmu_fmu.fmu.interface import ROAD_PROFILE_INFO
from qcfmu_fmu.fmu.slave import (ValueTable, fast_get_real, fast_set_real, fault,
                                         harden, register_table, step_refusal, unexpected)
from qcfmu_fmu.core.parameters import ParameterError, profile_name
from qcfmu_fmu.core.road import NO_BREAK, Road, RoadSpec

_INFO = ROAD_PROFILE_INFO
_PARAMS = tuple(v.name for v in _INFO.variables if v.causality == "parameter")
_OUTPUTS = ("z", "v", "a", "next_break")
_VR = {v.name: i for i, v in enumerate(_INFO.variables)}
_OUT0 = _VR["z"]
assert [_VR[n] for n in _OUTPUTS] == list(range(_OUT0, _OUT0 + 4))


class RoadProfile(Fmi2Slave):

    author = "qcfmu"
    description = _INFO.description
    version = "0.1.0"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = _INFO.model_identifier
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=_INFO.stop_time, step_size=_INFO.step_size)
        self._p = {v.name: v.start for v in _INFO.variables if v.causality == "parameter"}
        self._time = 0.0
        self._road = None
        self._initialized = False
        self._fault = None
        self._dirty = True
        self._table = table = ValueTable(_INFO.variables)
        self._vals = table.vals
        getters, setters = {}, {}
        for name in _PARAMS:
            getters[name] = (lambda n=name: self._p[n])
            setters[name] = (lambda value, n=name: self._set_parameter(n, value))
        for name in _OUTPUTS:
            getters[name] = (lambda i=_VR[name]: self._output(i))
        register_table(self, _INFO.variables, getters, setters)
        for name, f in setters.items():
            table.setters[_VR[name]] = f

    get_real = fast_get_real
    set_real = fast_set_real

    def _set_parameter(self, name, value):
        if self._initialized:
            self._fail(f"parameter {name} is fixed: it cannot change after initialisation "
                       f"(value {value!r} ignored)")
            return
        self._p[name] = value
        self._vals[_VR[name]] = value
        self._road = None
        self._dirty = True

    def _fail(self, message):
        fault(self, message)

    def _build(self):
        """The Road for the current parameters, or an error message."""
        p = self._p
        try:
            spec = RoadSpec(profile=profile_name(p["profile"]), height=p["height"],
                            length=p["length"], speed=p["speed"], distance=p["distance"],
                            ramp=p["ramp"], roughness=p["roughness"], seed=p["seed"],
                            waves=p["waves"], n_min=p["n_min"], n_max=p["n_max"])
        except ParameterError as err:
            return None, str(err)
        return Road(spec), None

    def _output(self, vr):
        if self._dirty:
            self._refresh()
        return self._vals[vr]

    def _refresh(self):
        road = self._road
        if road is None:
            road, _ = self._build()
            self._road = road
        if road is None:
            out = [0.0, 0.0, 0.0, NO_BREAK]
        else:
            z, v, a = road.at(self._time)
            out = [z, v, a, road.next_break(self._time)]
        self._vals[_OUT0:_OUT0 + 4] = out
        self._dirty = False

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)
        self._dirty = True

    def exit_initialization_mode(self):
        road, problem = self._build()
        if problem is not None:
            self._fail(problem)
            return
        self._road = road
        self._initialized = True
        self._dirty = True

    def do_step(self, current_time, step_size):
        try:    # nothing may reach pythonfmu: an exception there is fmi2Fatal
            if step_refusal(self, current_time, step_size):
                return False
            self._time = current_time + step_size
            self._dirty = True
            return True
        except Exception as exc:  # noqa: BLE001
            unexpected(self, f"fmi2DoStep(t = {current_time!r} s, h = {step_size!r} s)", exc)
            return False

    def _get_fmu_state(self):
        """The whole state as a JSON-able dict (pythonfmu serialises it with json).

        The Road object is not stored: it is a pure function of the
        parameters and is rebuilt from them when the outputs are next needed.
        """
        return {"p": dict(self._p), "time": self._time, "initialized": self._initialized,
                "fault": self._fault}

    def _set_fmu_state(self, state):
        p = dict(state["p"])
        if set(p) != set(_PARAMS):
            raise ValueError("parameters do not match this FMU's")
        time, initialized = float(state["time"]), bool(state["initialized"])
        fault_ = state["fault"]
        self._p = p
        for name, value in p.items():
            self._vals[_VR[name]] = value
        self._time = time
        self._initialized = initialized
        self._fault = fault_
        self._road = None
        self._dirty = True

harden(RoadProfile)
