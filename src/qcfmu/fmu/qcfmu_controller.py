"""pythonfmu slave script of SuspensionController.fmu (an FMU source, not a package module).

Imports the FMU's own package by its placeholder name ``qcfmu_fmu`` (see
qcfmu_quartercar.py): pythonfmu FMUs share the host's namespace.

Interface (qcfmu_fmu.fmu.interface.SUSPENSION_CONTROLLER): the controller's
parameters (``law`` as an Integer code: 1=passive, 2=skyhook-active,
3=groundhook-active, 4=hybrid-active, 5=skyhook-semi, 6=skyhook-semi-continuous,
7=lqr-active; c_sky, c_gnd, alpha, c_min, c_max, F_max, the LQR weights, occupant
point, washout frequency or given gains), the car's 11 parameters (lqr-active's
design model), inputs tire_deflection z_h z_b z_s z_u v_h v_b v_s v_u (the car's
outputs of those names), outputs F_act, damper_c, power.

Timing: a sampled-data controller.  Its outputs are a function of its inputs
and of its washout state q (direct feedthrough, declared in the model
description): the master sets the car's outputs at a communication point,
reads F_act and holds it over the next step, since inputs only change at
communication points (zero-order hold).  doStep advances q exactly over the
step with the inputs held (lqr-active; the other laws have no state).  The law
and its LQR gains are fixed at fmi2ExitInitializationMode (the Riccati equation
is solved there).

The lifecycle, the value table, the fault policy and the FMU state (the inputs
and q) are the base class's (qcfmu_fmu.fmu.slave.Slave, docs/faults.md).
"""

import math

from qcfmu_fmu.core.controller import INPUT_NAMES, OUTPUT_NAMES, Controller
from qcfmu_fmu.core.parameters import CAR_PARAMETERS, CONTROLLER_PARAMETERS
from qcfmu_fmu.fmu.interface import SUSPENSION_CONTROLLER_INFO
from qcfmu_fmu.fmu.slave import Slave, State

_INFO = SUSPENSION_CONTROLLER_INFO
_VR = {v.name: i for i, v in enumerate(_INFO.variables)}
_INPUT_VRS = [_VR[n] for n in INPUT_NAMES]
_IN0, _OUT0 = _INPUT_VRS[0], _VR[OUTPUT_NAMES[0]]
assert _INPUT_VRS == list(range(_IN0, _IN0 + len(INPUT_NAMES)))
_READY = State.STEP_COMPLETE
_CAR = tuple(p.name for p in CAR_PARAMETERS)
_CTRL = tuple(p.name for p in CONTROLLER_PARAMETERS)
assert tuple(v.name for v in _INFO.variables if v.causality == "output") == OUTPUT_NAMES


class SuspensionController(Slave):
    info = _INFO
    description = _INFO.description
    time: float
    model: Controller | None  # built at fmi2ExitInitializationMode

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.q = [0.0] * Controller.n_washout  # the washout state (lqr-active)
        self._finite = False  # the per-step fmi2SetReal saw finite inputs
        self._x = [0.0] * len(INPUT_NAMES)  # the inputs, in INPUT_NAMES order

    def set_real(self, vrs, values):
        """The master's per-step call (all inputs at once) computes the outputs here."""
        if vrs != _INPUT_VRS or self.state is not _READY or self.model is None:
            return super().set_real(vrs, values)
        try:
            vals = self.vals
            vals[_IN0 : _IN0 + len(INPUT_NAMES)] = values
            self.u = dict(zip(INPUT_NAMES, values))
            self._x = list(values)
            vals[_OUT0 : _OUT0 + 3] = self.model.outputs(values, self.q)
            self.dirty = False
            self._finite = abs(sum(values)) < math.inf
        except Exception as exc:  # noqa: BLE001 - nothing may reach pythonfmu
            self.unexpected("fmi2SetReal", exc)

    def input_changed(self, name):
        self._x = [self.u[n] for n in INPUT_NAMES]
        self._finite = False  # an input set on its own: the next doStep checks them all

    def build(self):
        """The Controller of the current parameters (built at fmi2ExitInitializationMode)."""
        ctrl = {n: self.p[n] for n in _CTRL}
        car = {n: self.p[n] for n in _CAR}
        return Controller(ctrl, car)

    def compute_outputs(self):
        controller = self.built()
        if controller is None:
            return [0.0, 0.0, 0.0]
        F, c, power = controller.outputs(self._x, self.q)
        return [F, c, power]  # NaN for a non-finite input (doStep then refuses it)

    def advance(self, t, h):
        """The fast path after the per-step fmi2SetReal saw finite inputs; else checked."""
        controller = self.model if self._finite else None
        if controller is None:
            self._finite = False  # the next doStep is checked too, until that fmi2SetReal
            controller = None if self.bad_inputs(t) else self.built("doStep")
            if controller is None:
                return False
        controller.advance(self._x, self.q, h)
        self.dirty = True
        return True

    def _refuse_step(self, current_time, step_size):
        self._finite = False  # the next doStep is checked
        return super()._refuse_step(current_time, step_size)

    def save(self):
        """The inputs and the washout state (the outputs are a function of them)."""
        return {"u": dict(self.u), "q": list(self.q)}

    def restore(self, state):
        u = {n: float(v) for n, v in dict(state["u"]).items()}
        if set(u) != set(INPUT_NAMES):
            raise ValueError("inputs do not match this FMU's")
        q = [float(v) for v in state.get("q", [0.0] * Controller.n_washout)]
        if len(q) != Controller.n_washout:
            raise ValueError(f"the washout state has {len(q)} values, not {Controller.n_washout}")
        self.u = u
        self._x = [u[n] for n in INPUT_NAMES]
        self.q = q
        self._finite = False  # the next doStep takes the checked path
        for name, value in u.items():
            self.vals[self.table.vr[name]] = value
        self.model = None  # a pure function of the parameters: rebuilt when needed
