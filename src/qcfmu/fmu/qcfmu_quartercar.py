"""pythonfmu slave script of QuarterCar.fmu (an FMU source, not a package module).

At build time and inside the FMU this script imports ``qcfmu_fmu``: the copy
of the qcfmu modules the FMU needs (parameters, road, model, fmi.interface,
fmi.slave_support), bundled under a name of its own so the FMU runs its own
code even in a process that has another qcfmu imported.  The module file name
is unique (``qcfmu_quartercar``) because pythonfmu FMUs share the host's
module namespace.

Interface (qcfmu_fmu.fmu.interface.QUARTER_CAR): the 11 car parameters (C_s
tunable), inputs z_y v_y a_y F_act, outputs z_* v_* a_* tire_deflection
tire_force suspension_travel.  Output accelerations and tire signals depend
directly on z_y and F_act: after a doStep they use the road held to second
order at the new time until the master sets new inputs, which then take over.
Only z_y connected (v_y and a_y never set after fmi2ExitInitializationMode): the
car estimates v_y and a_y from its z_y history (qcfmu_fmu.core.road_estimate).

Faults (docs/faults.md): no callback ever raises (pythonfmu would answer
fmi2Fatal and kill the instance), and pythonfmu 0.7.0 cannot return fmi2Error
from fmi2SetReal or fmi2ExitInitializationMode.  So a bad parameter (out of
range, NaN, infinite, or a fixed one changed after initialisation), a bad value
reference or type, a non-finite start time, a state that diverges or becomes
non-finite, or an unexpected internal error is logged at fmi2Error status
(naming the variable, the value and the allowed range) and kept as the fault:
every later doStep answers fmi2Discard repeating it, until fmi2Reset.  A
doStep with a bad step size or current time, or with a non-finite input,
discards that step only (state untouched).
"""

import math

import numpy as np
from pythonfmu import DefaultExperiment, Fmi2Slave

from qcfmu_fmu.fmu.interface import QUARTER_CAR_INFO
from qcfmu_fmu.fmu.slave import (ValueTable, fast_get_real, fast_set_real, fault,
                                         harden, log_error, register_table, step_refusal,
                                         unexpected)
from qcfmu_fmu.core.car import OUTPUT_NAMES, CarModel
from qcfmu_fmu.core.parameters import CAR_PARAMETERS, ParameterError, check_combination
from qcfmu_fmu.core.road_estimate import RoadEstimate

_INFO = QUARTER_CAR_INFO
_SPECS = {p.name: p for p in CAR_PARAMETERS}
_INPUTS = ("z_y", "v_y", "a_y", "F_act")
_OUTPUTS = tuple(v.name for v in _INFO.variables if v.causality == "output")
_VR = {v.name: i for i, v in enumerate(_INFO.variables)}
_OUT0 = _VR[_OUTPUTS[0]]
_VR_Z_Y, _VR_F_ACT = _VR["z_y"], _VR["F_act"]
_INPUT_VRS = [_VR[n] for n in _INPUTS]
#: Outputs with direct feedthrough from z_y or F_act (indices into OUTPUT_NAMES).
_FEEDTHROUGH = tuple(OUTPUT_NAMES.index(n) for n in ("a_s", "a_u", "tire_deflection", "tire_force"))
assert _INPUT_VRS == list(range(_VR_Z_Y, _VR_Z_Y + 4))
assert _OUTPUTS == OUTPUT_NAMES and list(range(_OUT0, _OUT0 + len(_OUTPUTS))) == [
    _VR[n] for n in _OUTPUTS], "outputs must be contiguous and in model.OUTPUT_NAMES order"
_DIVERGED = 1.0e6  # |state| beyond this [m or m/s] is reported as divergence
_HUGE = 1.0e50     # inputs or transition entries beyond this take the careful path
_REST_SHIFT = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])  # equilibrium for z_y = 1 m
_MAX_RESIDUAL = 1.0e-6  # allowed equilibrium error of a step's transition matrix [m per m]


def _overflow_message(p):
    masses = ", ".join(f"{n} = {p[n]!r} kg" for n in ("M_h", "M_b", "M_s", "M_u"))
    return (f"the parameters make the equations of motion overflow (a stiffness or damping "
            f"divided by a mass is not finite): {masses} are too small for the stiffnesses and "
            f"dampings")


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
        self._p_stale = False  # parameters set before initialisation, not yet in the outputs
        self._good_h = set()   # cache keys of step sizes whose transition passed _check_transition ...
        self._good_for = None  # ... with the car model's discretisation cache of that time
        self._car = CarModel(self._p)
        self._road = RoadEstimate()     # used while v_y and a_y are not connected
        self._slope_connected = False  # v_y or a_y set after initialisation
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
            self._slope_connected = self._slope_connected or self._initialized
            u["z_y"], u["v_y"], u["a_y"], u["F_act"] = z, v, a, F
            vals = self._vals
            vals[_VR_Z_Y:_VR_Z_Y + 4] = values
            dz, dF = z - self._zy_eff, F - self._F_eff
            self._zy_eff, self._F_eff = z, F
            if (dz or dF) and not self._dirty:
                if abs(dz) + abs(dF) < _HUGE:   # outputs are linear in z_y and F_act
                    car = self._car
                    for i in _FEEDTHROUGH:
                        vals[_OUT0 + i] += car.feedthrough_z[i] * dz + car.feedthrough_F[i] * dF
                else:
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
                if not self._use_parameters(self._p):
                    self._fail(_overflow_message(self._p))
                self._dirty = True
            else:
                self._fail(f"parameter {name} is fixed: it cannot change after initialisation "
                           f"(value {value!r} ignored); only C_s is tunable")
            return
        self._p[name] = value
        self._vals[_VR[name]] = value
        self._p_stale = True
        self._dirty = True

    def _sync_parameters(self):
        """Before initialisation: outputs use the parameters set so far, when all are valid."""
        self._p_stale = False
        try:
            checked = {n: _SPECS[n].check(v) for n, v in self._p.items()}
            check_combination(checked)
        except ParameterError:
            return      # reported at fmi2ExitInitializationMode
        self._use_parameters(checked)

    def _use_parameters(self, checked):
        """Give the car model these (valid) parameters; False, car unchanged, if they overflow.

        In range is not enough: 1e9 N/m over 1e-305 kg is not a finite number.
        """
        previous = self._car.params
        self._car.set_parameters(checked)
        if math.isfinite(float(abs(self._car._M).max())):
            return True
        self._car.set_parameters(previous)
        return False

    def _set_z_y(self, value):
        self._u["z_y"] = self._vals[_VR_Z_Y] = self._zy_eff = value
        self._dirty = True

    def _set_F_act(self, value):
        self._u["F_act"] = self._vals[_VR_F_ACT] = self._F_eff = value
        self._dirty = True

    def _set_input(self, name, value):
        self._u[name] = value
        if name in ("v_y", "a_y") and self._initialized:
            self._slope_connected = True
        self._vals[_VR[name]] = value
        if name == "z_y":
            self._zy_eff = value
        elif name == "F_act":
            self._F_eff = value
        self._dirty = True

    def _fail(self, message):
        fault(self, message)

    # -- outputs ----------------------------------------------------------------
    def _output(self, vr):
        if self._dirty:
            self._refresh()
        return self._vals[vr]

    def _refresh(self):
        if self._p_stale:
            self._sync_parameters()
        z, F = self._zy_eff, self._F_eff
        if abs(z) + abs(F) < _HUGE:
            self._vals[_OUT0:_OUT0 + len(_OUTPUTS)] = self._car.outputs(z, F)
        else:   # absurd inputs (doStep will refuse them): no numpy warning into the host
            with np.errstate(all="ignore"):
                self._vals[_OUT0:_OUT0 + len(_OUTPUTS)] = self._car.outputs(z, F)
        self._dirty = False

    # -- FMI callbacks ----------------------------------------------------------
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        checked, problems = {}, []
        for name, value in self._p.items():
            try:
                checked[name] = _SPECS[name].check(value)
            except ParameterError as err:
                problems.append(str(err))
        if not problems:
            try:
                check_combination(checked)
            except ParameterError as err:
                problems.append(str(err))
        for message in problems:    # each bad parameter logged; the first is the fault
            self._fail(message)
        if problems:
            return
        if not self._use_parameters(checked):
            self._fail(_overflow_message(checked))
            return
        self._p = checked
        self._initialized = True
        self._p_stale = False
        self._dirty = True

    def do_step(self, current_time, step_size):
        try:    # nothing may reach pythonfmu: an exception there is fmi2Fatal
            if step_refusal(self, current_time, step_size):
                return False
            u = self._u
            z, v, a, F = u["z_y"], u["v_y"], u["a_y"], u["F_act"]
            if not self._slope_connected:
                return self._estimated_step(current_time, step_size, z, F)
            return self._step(current_time, step_size, z, v, a, F)
        except Exception as exc:  # noqa: BLE001
            unexpected(self, f"fmi2DoStep(t = {current_time!r} s, h = {step_size!r} s)", exc)
            return False

    def _estimated_step(self, current_time, step_size, z, F):
        """doStep with only z_y connected: v and a from the z_y history (kept if it fails)."""
        before = self._road.state()
        v, a = self._road.update(current_time, z)
        if self._step(current_time, step_size, z, v, a, F):
            return True
        self._road.set_state(before)
        return False

    def _step(self, current_time, step_size, z, v, a, F):
        car = self._car
        if not abs(z) + abs(v) + abs(a) + abs(F) < _HUGE or (
                step_size != car._last_h and car.cache_key(step_size) != car._last_key):
            return self._careful_step(current_time, step_size, z, v, a, F)
        before = car.x
        r = car.advance(step_size, z, v, a, F)   # new state and outputs, held road
        # |state before| <= 1e6, |inputs| < 1e50, |transition| < 1e50: no overflow here
        if not sum(map(abs, r[:8])) < _DIVERGED:   # also NaN
            return self._diverged(current_time, step_size, before, car.x)
        self._time = current_time + step_size
        h = step_size
        self._zy_eff = z + (v + 0.5 * a * h) * h
        self._F_eff = F
        if self._p_stale:
            self._dirty = True
        else:
            self._vals[_OUT0:_OUT0 + len(_OUTPUTS)] = r[8:]
            self._dirty = False
        return True

    def _careful_step(self, t, h, z, v, a, F):
        """doStep off the fast path: a new step size, or inputs huge or not finite.

        Runs with numpy's floating-point warnings off (they would reach the
        host, whose interpreter the FMU shares, or raise under ``-W error``):
        overflow is detected from the values instead.
        """
        bad = [n for n in _INPUTS if not math.isfinite(self._u[n])]
        if not bad and not (math.isfinite(v) and math.isfinite(a)):   # estimated from z_y
            log_error(self, f"the road slope and curvature estimated from the z_y history are "
                            f"not finite (v = {v!r} m/s, a = {a!r} m/s2): z_y jumps too far for "
                            f"its time step; step from t = {t!r} s discarded")
            return False
        if bad:
            log_error(self, "; ".join(
                f"input {n} = {self._u[n]!r} is outside its allowed range: a finite value"
                for n in bad) + f"; step from t = {t!r} s discarded")
            return False
        car = self._car
        before = car.x
        with np.errstate(all="ignore"):
            if self._good_for is not car._cache:   # parameters changed: check again
                self._good_for, self._good_h = car._cache, set()
            if car.cache_key(h) not in self._good_h and not self._check_transition(t, h):
                return False
            after = car.step(h, z, v, a, F)
            peak = float(abs(after).max())
        if not peak < _DIVERGED:
            return self._diverged(t, h, before, after)
        self._time = t + h
        self._zy_eff = z + (v + 0.5 * a * h) * h
        self._F_eff = F
        self._dirty = True
        return True

    def _check_transition(self, t, h):
        """Is the step's matrix exponential usable?  Else log it and discard this step.

        A road held at z_y = 1 is an equilibrium with every body displaced by 1 m:
        the exact transition maps it onto itself.  Scaling and squaring loses that
        (and everything else) when the system is far too stiff for h.
        """
        try:
            T = self._car.transition(h)
            peak = float(abs(T).max())
            residual = float(abs(T[:, :4].sum(axis=1) + T[:, 8] - _REST_SHIFT).max())
        except (ArithmeticError, ValueError):
            peak = residual = math.inf
        if peak < _HUGE and residual <= _MAX_RESIDUAL:
            if len(self._good_h) > 256:
                self._good_h.clear()
            self._good_h.add(self._car.cache_key(h))
            return True
        masses = ", ".join(f"{n} = {self._p[n]!r} kg" for n in ("M_h", "M_b", "M_s", "M_u"))
        log_error(self, f"the step from t = {t!r} s with h = {h!r} s cannot be integrated: its "
                        f"transition matrix fails the equilibrium check by {residual!r} (allowed "
                        f"<= {_MAX_RESIDUAL:g}; max entry {peak!r}): the car is too stiff for "
                        f"this step ({masses}); use a smaller step or heavier masses; step "
                        f"discarded")
        return False

    def _diverged(self, t, h, before, after):
        self._car.x = before
        with np.errstate(all="ignore"):
            peak = float(abs(after).max())
        u = self._u
        inputs = ", ".join(f"{n} = {u[n]!r}" for n in _INPUTS)
        self._fail(f"state diverged or became non-finite in the step from t = {t!r} s (h = "
                   f"{h!r} s): max |state| = {peak!r}, allowed <= {_DIVERGED:g} (m, m/s); "
                   f"inputs {inputs}; check parameters, inputs and the step size")
        return False

    # -- FMU state (internal state included) ---------------------------------------
    def _get_fmu_state(self):
        """Everything that decides this instance's future, as a JSON-able dict.

        pythonfmu keeps the dict as the fmi2FMUstate and serialises it with
        json (floats round-trip exactly; NaN and +-inf as NaN/Infinity, None as
        null).  p: the parameters as set (unchecked before initialisation);
        car_p: those the car model uses (always valid; they lag p before
        initialisation while p_stale); u: the inputs; x: the 8 car states;
        zy_eff, F_eff: the road height and force of the feedthrough outputs
        (after a doStep, the held road at the new time until inputs are set);
        time, initialized and fault.
        """
        return {"p": dict(self._p), "car_p": dict(self._car.params), "p_stale": self._p_stale,
                "u": dict(self._u), "x": self._car.x.tolist(), "time": self._time,
                "zy_eff": self._zy_eff, "F_eff": self._F_eff,
                "initialized": self._initialized, "fault": self._fault,
                "slope_connected": self._slope_connected, "road": self._road.state()}

    def _set_fmu_state(self, state):
        p, car_p, u = dict(state["p"]), dict(state["car_p"]), dict(state["u"])
        x = np.array(state["x"], dtype=float)
        if set(p) != set(_SPECS) or set(car_p) != set(_SPECS) or set(u) != set(_INPUTS) \
                or x.shape != (8,):
            raise ValueError("parameters, inputs or states do not match this FMU's")
        time, zy_eff, F_eff = float(state["time"]), float(state["zy_eff"]), float(state["F_eff"])
        initialized, fault_ = bool(state["initialized"]), state["fault"]
        self._car.set_parameters(car_p)     # checks done: the instance changes from here on
        self._car.x = x
        self._p, self._u = p, u
        for name, value in (*p.items(), *u.items()):
            self._vals[_VR[name]] = value
        self._p_stale = bool(state["p_stale"])
        self._time, self._zy_eff, self._F_eff = time, zy_eff, F_eff
        self._initialized = initialized
        self._fault = fault_
        self._slope_connected = bool(state.get("slope_connected", True))
        self._road.set_state(state.get("road", {"t": [], "z": [], "restarts": 0}))
        self._dirty = True

harden(QuarterCar)
