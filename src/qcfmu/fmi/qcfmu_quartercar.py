"""pythonfmu slave script of QuarterCar.fmu (an FMU source, not a package module).

At build time and inside the FMU this script imports ``qcfmu_fmu``: the copy
of the qcfmu modules the FMU needs (parameters, road, model, fmi.interface,
fmi.slave_support), bundled under a name of its own so the FMU runs its own
code even in a process that has another qcfmu imported.  The module file name
is unique (``qcfmu_quartercar``) because pythonfmu FMUs share the host's
module namespace.

Interface (qcfmu_fmu.fmi.interface.QUARTER_CAR): the 11 car parameters (C_s
tunable), inputs z_y v_y a_y F_act, outputs z_* v_* a_* tire_deflection
tire_force suspension_travel.  Output accelerations and tire signals depend
directly on z_y and F_act: after a doStep they use the road held to second
order at the new time until the master sets new inputs, which then take over.
"""

import math

from pythonfmu import DefaultExperiment, Fmi2Slave

from qcfmu_fmu.fmi.interface import QUARTER_CAR_INFO
from qcfmu_fmu.fmi.slave_support import (ValueTable, check_step, fast_get_real, fast_set_real,
                                         log_error, register_table)
from qcfmu_fmu.model import OUTPUT_NAMES, CarModel
from qcfmu_fmu.parameters import CAR_PARAMETERS, ParameterError

_INFO = QUARTER_CAR_INFO
_SPECS = {p.name: p for p in CAR_PARAMETERS}
_INPUTS = ("z_y", "v_y", "a_y", "F_act")
_OUTPUTS = tuple(v.name for v in _INFO.variables if v.causality == "output")
_VR = {v.name: i for i, v in enumerate(_INFO.variables)}
_OUT0 = _VR[_OUTPUTS[0]]
_VR_Z_Y, _VR_F_ACT = _VR["z_y"], _VR["F_act"]
_INPUT_VRS = [_VR[n] for n in _INPUTS]
assert _INPUT_VRS == list(range(_VR_Z_Y, _VR_Z_Y + 4))
assert _OUTPUTS == OUTPUT_NAMES and list(range(_OUT0, _OUT0 + len(_OUTPUTS))) == [
    _VR[n] for n in _OUTPUTS], "outputs must be contiguous and in model.OUTPUT_NAMES order"
_DIVERGED = 1.0e6  # |state| beyond this [m or m/s] is reported as divergence


class QuarterCar(Fmi2Slave):

    author = "qcfmu"
    description = _INFO.description
    version = "0.1.0"
    license = "MIT"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.modelName = _INFO.model_identifier
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=_INFO.stop_time, step_size=_INFO.step_size)
        self._p = {name: spec.default for name, spec in _SPECS.items()}
        self._u = {name: 0.0 for name in _INPUTS}
        self._zy_eff = 0.0     # road height the outputs use (input, or held value after a step)
        self._F_eff = 0.0
        self._time = 0.0
        self._initialized = False
        self._fault = None     # message; while set, doStep discards
        self._car = CarModel(self._p)
        self._dirty = True
        self._table = table = ValueTable(_INFO.variables)
        vals = table.vals

        getters, setters = {}, {}
        for name in _SPECS:
            getters[name] = (lambda n=name: self._p[n])
            setters[name] = (lambda value, n=name: self._set_parameter(n, value))
        for name in _INPUTS:
            getters[name] = (lambda n=name: self._u[n])
        setters.update(z_y=self._set_z_y, F_act=self._set_F_act,
                       v_y=(lambda value: self._set_input("v_y", value)),
                       a_y=(lambda value: self._set_input("a_y", value)))
        for name in _OUTPUTS:
            getters[name] = (lambda i=_VR[name]: self._output(i))
        register_table(self, _INFO.variables, getters, setters)
        for name, f in setters.items():
            table.setters[_VR[name]] = f
        self._vals = vals

    get_real = fast_get_real

    def set_real(self, vrs, values):
        if vrs == _INPUT_VRS:   # the master's per-step call: all four inputs at once
            z, v, a, F = values
            u = self._u
            u["z_y"], u["v_y"], u["a_y"], u["F_act"] = z, v, a, F
            self._vals[_VR_Z_Y:_VR_Z_Y + 4] = values
            self._zy_eff, self._F_eff = z, F
            self._dirty = True
            return
        fast_set_real(self, vrs, values)

    # -- parameters and inputs ------------------------------------------------
    def _set_parameter(self, name, value):
        if self._initialized:
            if _SPECS[name].tunable:
                try:
                    checked = _SPECS[name].check(value)
                except ParameterError as err:
                    self._fail(str(err))
                    return
                self._p[name] = checked
                self._vals[_VR[name]] = checked
                self._car.set_parameters(self._p)
                self._dirty = True
            else:
                self._fail(f"parameter {name} is fixed: it cannot change after initialisation "
                           f"(value {value!r} ignored); only C_s is tunable")
            return
        self._p[name] = value
        self._vals[_VR[name]] = value
        self._dirty = True

    def _set_z_y(self, value):
        self._u["z_y"] = self._vals[_VR_Z_Y] = self._zy_eff = value
        self._dirty = True

    def _set_F_act(self, value):
        self._u["F_act"] = self._vals[_VR_F_ACT] = self._F_eff = value
        self._dirty = True

    def _set_input(self, name, value):
        self._u[name] = value
        self._vals[_VR[name]] = value
        if name == "z_y":
            self._zy_eff = value
        elif name == "F_act":
            self._F_eff = value
        self._dirty = True

    def _fail(self, message):
        self._fault = message
        log_error(self, message)

    # -- outputs ----------------------------------------------------------------
    def _output(self, vr):
        if self._dirty:
            self._refresh()
        return self._vals[vr]

    def _refresh(self):
        self._vals[_OUT0:_OUT0 + len(_OUTPUTS)] = self._car.outputs(self._zy_eff, self._F_eff)
        self._dirty = False

    # -- FMI callbacks ----------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        try:
            checked = {name: _SPECS[name].check(value) for name, value in self._p.items()}
        except ParameterError as err:
            self._fail(str(err))
            return
        self._p = checked
        self._car.set_parameters(checked)
        self._initialized = True
        self._dirty = True

    def do_step(self, current_time, step_size):
        if self._fault is not None:
            log_error(self, f"doStep refused: {self._fault}; call fmi2Reset to start again")
            return False
        if not self._initialized:
            log_error(self, "doStep called before fmi2ExitInitializationMode")
            return False
        problem = check_step(self, self._time, current_time, step_size)
        if problem is not None:
            log_error(self, problem)
            return False
        u = self._u
        z, v, a, F = u["z_y"], u["v_y"], u["a_y"], u["F_act"]
        if not math.isfinite(z + v + a + F):
            for name in _INPUTS:
                value = u[name]
                if not math.isfinite(value):
                    log_error(self, f"input {name} = {value!r} is not finite; allowed range "
                                    f"(-inf, inf); step discarded")
                    return False
        car = self._car
        before = car.x
        after = car.step(step_size, z, v, a, F)
        norm2 = float(after @ after)
        if not norm2 < _DIVERGED * _DIVERGED:   # also catches NaN
            car.x = before
            peak = float(abs(after).max())
            self._fail(f"state diverged at t = {current_time + step_size!r} s "
                       f"(max |state| = {peak!r}, allowed <= {_DIVERGED:g}); check parameters "
                       f"and inputs")
            return False
        self._time = current_time + step_size
        h = step_size
        self._zy_eff = z + (v + 0.5 * a * h) * h
        self._F_eff = F
        self._dirty = True
        return True

    # -- FMU state (internal state included) ---------------------------------------
    def _get_fmu_state(self):
        return {"p": dict(self._p), "u": dict(self._u), "x": self._car.x.tolist(),
                "time": self._time, "zy_eff": self._zy_eff, "F_eff": self._F_eff,
                "initialized": self._initialized, "fault": self._fault}

    def _set_fmu_state(self, state):
        import numpy as np

        self._p = dict(state["p"])
        self._u = dict(state["u"])
        for name, value in (*self._p.items(), *self._u.items()):
            self._vals[_VR[name]] = value
        self._car.set_parameters(self._p)
        self._car.x = np.array(state["x"], dtype=float)
        self._time = state["time"]
        self._zy_eff = state["zy_eff"]
        self._F_eff = state["F_eff"]
        self._initialized = state["initialized"]
        self._fault = state["fault"]
        self._dirty = True
