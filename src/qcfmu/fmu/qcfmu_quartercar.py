"""pythonfmu slave script of QuarterCar.fmu (an FMU source, not a package module).

This script imports ``qcfmu_fmu``: a placeholder that the build replaces by the
FMU's own package (qcfmu.fmu.build.package_name), which holds this script and the
copy of the qcfmu modules the FMU needs (core/, fmu/interface.py, fmu/slave.py),
so the FMU runs its own code in a process that has another qcfmu, or another
build of this FMU, imported: pythonfmu FMUs share the host's module namespace.

Interface (qcfmu_fmu.fmu.interface.QUARTER_CAR): the 11 car parameters (C_s
tunable), inputs z_y v_y a_y F_act, outputs z_* v_* a_* tire_deflection
tire_force suspension_travel contact touchdown_velocity seat_force
seat_in_contact stop_force, then the options tire_contact, seat_contact, damper,
bump_stops and the links' parameters.  With every option at the paper's value
the car is linear (qcfmu_fmu.core.car.CarModel); otherwise the links switch
inside each step, located exactly (qcfmu_fmu.core.hardware.HardwareCar on
qcfmu_fmu.core.links).  Output accelerations and tire signals depend directly
on z_y and F_act: after a doStep they use the road held to second order at the
new time until the master sets new inputs, which then take over.
Only z_y connected (v_y and a_y never set since fmi2Instantiate or fmi2Reset): the
car estimates v_y and a_y from its z_y history (qcfmu_fmu.core.road_estimate).

The lifecycle, the value table, the fault policy and the FMU state are the
base class's (qcfmu_fmu.fmu.slave.Slave, docs/faults.md); this class binds the
interface to qcfmu_fmu.core.car.CarModel.
"""

import math
from typing import TYPE_CHECKING

import numpy as np
from qcfmu_fmu.core.car import HUGE, MAX_RESIDUAL, OUTPUT_NAMES, CarModel, state_norm
from qcfmu_fmu.core.hardware import LINK_OUTPUTS, OUTPUTS, HardwareCar, LinearLinks
from qcfmu_fmu.core.links import LinkError
from qcfmu_fmu.core.parameters import (
    CAR_SPECS,
    ParameterError,
    check_combination,
    nonlinear_links,
)
from qcfmu_fmu.core.road_estimate import RoadEstimate
from qcfmu_fmu.fmu.interface import QUARTER_CAR_INFO

if TYPE_CHECKING:  # the type checker reads the base class where the FMU's copy comes from
    from qcfmu.fmu.slave import Slave, State
else:
    from qcfmu_fmu.fmu.slave import Slave, State

_INFO = QUARTER_CAR_INFO
_SPECS = {p.name: p for p in CAR_SPECS}
_INPUTS = tuple(v.name for v in _INFO.variables if v.causality == "input")  # z_y v_y a_y F_act
_VR = {v.name: i for i, v in enumerate(_INFO.variables)}
_OUT0 = _VR[OUTPUT_NAMES[0]]
_VR_Z_Y = _VR["z_y"]
_INPUT_VRS = [_VR[n] for n in _INPUTS]
#: Outputs with direct feedthrough from z_y or F_act (indices into OUTPUT_NAMES).
_FEEDTHROUGH = tuple(
    OUTPUT_NAMES.index(v.name)
    for v in _INFO.variables
    if v.causality == "output" and v.depends and v.name in OUTPUT_NAMES
)
assert _INPUT_VRS == list(range(_VR_Z_Y, _VR_Z_Y + 4))
assert tuple(v.name for v in _INFO.variables if v.causality == "output") == OUTPUTS
_I_FORCE = OUTPUT_NAMES.index("tire_force")
_R_FORCE = 8 + _I_FORCE  # tire_force in CarModel.advance's list
_OUT_END = _OUT0 + len(OUTPUT_NAMES)
_VR_CONTACT, _VR_FORCE = _VR["contact"], _VR["tire_force"]
_VR_SEAT, _VR_SEATED = _VR["seat_force"], _VR["seat_in_contact"]  # stop_force stays 0
assert LINK_OUTPUTS == ("seat_force", "seat_in_contact", "stop_force")
_READY = State.STEP_COMPLETE
_DIVERGED = 1.0e6  # |state| (car.state_norm) beyond this [m, m/s] is divergence


def _masses(p):
    return ", ".join(f"{n} = {p[n]!r} kg" for n in ("M_h", "M_b", "M_s", "M_u"))


def _overflow_message(p):
    return (
        f"the parameters make the equations of motion overflow (a stiffness or damping "
        f"divided by a mass is not finite): {_masses(p)} are too small for the stiffnesses "
        f"and dampings"
    )


class _LinearCar(CarModel):
    """CarModel with what the FMU's step needs of the parameters made once per parameter
    set: ``link_outputs(x)`` (LINK_OUTPUTS, a LinearLinks) and its ``seat`` constants,
    ``shifts``, per output with direct feedthrough its value reference and d/dz_y,
    d/dF_act, and ``z_shifts``, those that move with z_y, with d/dz_y."""

    def set_parameters(self, params):
        super().set_parameters(params)
        links = LinearLinks(self.params)
        self.link_outputs, self.seat = links.outputs, links.seat
        fz, fF = self.feedthrough_z, self.feedthrough_F
        self.shifts = [(_OUT0 + i, fz[i], fF[i]) for i in _FEEDTHROUGH]
        self.z_shifts = [(vr, kz) for vr, kz, _ in self.shifts if kz]


class QuarterCar(Slave):
    info = _INFO
    description = _INFO.description

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.car = _LinearCar(self.p)
        #: the HardwareCar once initialised with a piecewise-linear link (None: linear car)
        self.links: HardwareCar | None = None
        self.zy_eff = 0.0  # road height the outputs use (input, or held value after a step)
        self.F_eff = 0.0
        self.p_stale = False  # parameters set before initialisation, not yet in the outputs
        self.road = RoadEstimate()  # v_y, a_y from the z_y history while they are not set
        self.slope_connected = False  # v_y or a_y set (at any time, initial values too)

    # -- the per-step input call ---------------------------------------------------------------
    def set_real(self, vrs, values):
        if vrs != _INPUT_VRS or self.state is not _READY:
            return super().set_real(vrs, values)
        # the master's per-step call: all four inputs at once
        z, v, a, F = values
        u = self.u
        self.slope_connected = True
        u["z_y"], u["v_y"], u["a_y"], u["F_act"] = z, v, a, F
        vals = self.vals
        vals[_VR_Z_Y : _VR_Z_Y + 4] = values
        dz, dF = z - self.zy_eff, F - self.F_eff
        self.zy_eff, self.F_eff = z, F
        if (dz or dF) and not self.dirty:
            if not abs(dz) + abs(dF) < HUGE:
                self.dirty = True
            elif self.links is None:  # linear in z_y and F_act
                if dF:
                    for vr, kz, kF in self.car.shifts:
                        vals[vr] += kz * dz + kF * dF
                else:  # F_act as before (no controller): the outputs that move with z_y
                    for vr, kz in self.car.z_shifts:
                        vals[vr] += kz * dz
                vals[_VR_CONTACT] = 1.0 if vals[_VR_FORCE] >= 0 else 0.0
            else:  # affine too while no guard of the links' regimes fails
                shifted = self.links.shift(dz, dF)
                if shifted is None:
                    self.dirty = True
                else:
                    vals[_OUT0 : _OUT0 + len(OUTPUTS)] = shifted

    # -- parameters and inputs --------------------------------------------------------------
    def parameter_changed(self, name):
        self.p_stale = True

    def tune(self, name, value):
        try:
            checked = _SPECS[name].check(value)
        except ParameterError as err:
            self.fail(str(err))
            return
        self.p[name] = checked
        self.vals[_VR[name]] = checked
        if not self.car.try_parameters(self.p):
            self.fail(_overflow_message(self.p))
        elif self.links is not None:  # same regimes, new suspension
            old, self.links = self.links, HardwareCar(self.p)
            self.links.regimes, self.links.touchdown_velocity = old.regimes, old.touchdown_velocity
        self.dirty = True

    def input_changed(self, name):
        if name in ("v_y", "a_y"):
            self.slope_connected = True
        elif name == "z_y":
            self.zy_eff = self.u["z_y"]
        elif name == "F_act":
            self.F_eff = self.u["F_act"]

    def _checked(self):
        """The parameters checked each and together, and the problems found."""
        checked, problems = {}, []
        for name, value in self.p.items():
            try:
                checked[name] = _SPECS[name].check(value)
            except ParameterError as err:
                problems.append(str(err))
        if not problems:
            try:
                check_combination(checked)
            except ParameterError as err:
                problems.append(str(err))
        return checked, problems

    def check_parameters(self):
        checked, problems = self._checked()
        if problems:
            return problems
        if not self.car.try_parameters(checked):
            return [_overflow_message(checked)]
        self.p = checked
        self.p_stale = False
        self.links = HardwareCar(checked) if nonlinear_links(checked) else None
        return []

    # -- outputs ---------------------------------------------------------------------------
    def compute_outputs(self):
        if self.p_stale:  # before initialisation: the parameters set so far, when all valid
            self.p_stale = False
            checked, problems = self._checked()
            if not problems:
                self.car.try_parameters(checked)
        z, F = self.zy_eff, self.F_eff
        if self.links is not None and abs(z) + abs(F) < HUGE:  # |state| <= 1e6: no overflow
            return self.links.outputs(self.car.x, z, F)
        with np.errstate(all="ignore"):  # absurd inputs (doStep refuses them): no warning
            if self.links is not None:
                return self.links.outputs(self.car.x, z, F)
            out = self.car.outputs(z, F)
            links = self.car.link_outputs(self.car.x)
        return [*out, 1.0 if out[_I_FORCE] >= 0 else 0.0, 0.0, *links]

    # -- doStep ------------------------------------------------------------------------------
    def advance(self, t, h):
        z, v, a, F = self.vals[_VR_Z_Y : _VR_Z_Y + 4]  # the inputs as set
        if not self.slope_connected:
            return self._estimated_step(t, h, z, F)
        return self._step(t, h, z, v, a, F)

    def _estimated_step(self, t, h, z, F):
        """doStep with only z_y connected: v and a from the z_y history (kept if it fails)."""
        before = self.road.state()
        v, a = self.road.update(t, z)
        if self._step(t, h, z, v, a, F):
            return True
        self.road.set_state(before)
        return False

    def _step(self, t, h, z, v, a, F):
        car = self.car
        if self.links is not None:
            return self._link_step(t, h, z, v, a, F)
        S = car.fast_maps.get(h)
        if S is None:
            S = car.fast_map(h)
        # new state and outputs, held road; None (not committed) if |x(t+h)| > 1e6 or not
        # finite: inputs huge or not finite, or a diverging car, told apart off this path
        r = None if S is None else car.advance_by(S, z, v, a, F, _DIVERGED)
        if r is None:  # a new step size, or the step refused
            return self._careful_step(t, h, z, v, a, F)
        self.zy_eff = z + (v + 0.5 * a * h) * h
        self.F_eff = F
        if self.p_stale:
            self.dirty = True
        else:
            vals = self.vals
            vals[_OUT0:_OUT_END] = r[8:]
            vals[_VR_CONTACT] = 1.0 if r[_R_FORCE] >= 0 else 0.0
            # car.link_outputs(r) written out (its call would cost a tenth of this step)
            static, K_c, C_c = car.seat
            vals[_VR_SEAT] = seat = static + K_c * (r[2] - r[1]) + C_c * (r[6] - r[5])
            vals[_VR_SEATED] = 1.0 if seat >= 0 else 0.0
            self.dirty = False
        return True

    def _finite_estimate(self, t, v, a):
        if math.isfinite(v) and math.isfinite(a):
            return True
        self.log_error(
            f"the road slope and curvature estimated from the z_y history are "
            f"not finite (v = {v!r} m/s, a = {a!r} m/s2): z_y jumps too far for "
            f"its time step; step from t = {t!r} s discarded"
        )
        return False

    def _link_step(self, t, h, z, v, a, F):
        """doStep with piecewise-linear links: every switch resolved inside the step."""
        if not abs(z) + abs(v) + abs(a) + abs(F) < HUGE and (
            self.bad_inputs(t) or not self._finite_estimate(t, v, a)
        ):
            return False
        car, links = self.car, self.links
        assert links is not None
        before = car.x
        regimes, landing = links.regimes, links.touchdown_velocity
        with np.errstate(all="ignore"):
            try:
                after = links.step(before, h, z, v, a, F)
            except LinkError as err:
                links.regimes, links.touchdown_velocity = regimes, landing
                self.fail(f"step from t = {t!r} s (h = {h!r} s): {err}")
                return False
        if not state_norm(links.last) <= _DIVERGED:  # also NaN
            links.regimes, links.touchdown_velocity = regimes, landing
            return self._diverged(t, h, before, after)
        car.x = after
        self.zy_eff = z + (v + 0.5 * a * h) * h
        self.F_eff = F
        if self.p_stale:
            self.dirty = True
        else:  # the outputs at the new time with the held road, from the step's product
            self.vals[_OUT0 : _OUT0 + len(OUTPUTS)] = links.last
            self.dirty = False
        return True

    def _careful_step(self, t, h, z, v, a, F):
        """doStep off the fast path: a new step size, or inputs huge or not finite.

        Runs with numpy's floating-point warnings off (they would reach the
        host, whose interpreter the FMU shares, or raise under ``-W error``):
        overflow is detected from the values instead.
        """
        if self.bad_inputs(t) or not self._finite_estimate(t, v, a):
            return False
        car = self.car
        before = car.x
        with np.errstate(all="ignore"):
            ok, residual, peak = car.integrable(h)
            if not ok:
                self.log_error(
                    f"the step from t = {t!r} s with h = {h!r} s cannot be integrated: its "
                    f"transition matrix fails the equilibrium check by {residual!r} (allowed "
                    f"<= {MAX_RESIDUAL:g}; max entry {peak!r}): the car is too stiff for this step "
                    f"({_masses(self.p)}); use a smaller step or heavier masses; step discarded"
                )
                return False
            after = car.step(h, z, v, a, F)
        if not state_norm(after) <= _DIVERGED:
            return self._diverged(t, h, before, after)
        self.zy_eff = z + (v + 0.5 * a * h) * h
        self.F_eff = F
        self.dirty = True
        return True

    def _diverged(self, t, h, before, after):
        self.car.x = before
        norm = state_norm(after)
        inputs = ", ".join(f"{n} = {self.u[n]!r}" for n in _INPUTS)
        self.fail(
            f"state diverged or became non-finite in the step from t = {t!r} s (h = "
            f"{h!r} s): |state| = {norm!r} (the norm of the 8 states), allowed <= "
            f"{_DIVERGED:g} (m, m/s); "
            f"inputs {inputs}; check parameters, inputs and the step size"
        )
        return False

    # -- FMU state (internal state included) -------------------------------------------------
    def save(self):
        """car_p: the parameters the car model uses (always valid; they lag p before
        initialisation while p_stale); u: the inputs; x: the 8 car states; zy_eff,
        F_eff: the road height and force of the feedthrough outputs (after a doStep,
        the held road at the new time until inputs are set); slope_connected, road:
        whether v_y, a_y are used, else the z_y history they are estimated from;
        regimes, touchdown_velocity: the links' regime codes (None: the linear car, or
        not yet classified) and the tire's last touchdown speed."""
        links = self.links
        return {
            "car_p": dict(self.car.params),
            "p_stale": self.p_stale,
            "u": dict(self.u),
            "x": self.car.x.tolist(),
            "zy_eff": self.zy_eff,
            "F_eff": self.F_eff,
            "slope_connected": self.slope_connected,
            "road": self.road.state(),
            "linked": links is not None,
            "regimes": None if links is None or links.regimes is None else list(links.regimes),
            "touchdown_velocity": 0.0 if links is None else links.touchdown_velocity,
        }

    def restore(self, state):
        car_p, u = dict(state["car_p"]), dict(state["u"])
        x = np.array(state["x"], dtype=float)
        if set(car_p) != set(_SPECS) or set(u) != set(_INPUTS) or x.shape != (8,):
            raise ValueError("parameters, inputs or states do not match this FMU's")
        zy_eff, F_eff, p_stale = float(state["zy_eff"]), float(state["F_eff"]), state["p_stale"]
        landing = float(state.get("touchdown_velocity", 0.0))
        links = None
        if state.get("linked"):  # initialised with piecewise-linear links
            links = HardwareCar(car_p)
            links.regimes = state.get("regimes")  # ValueError if not this car's
            links.touchdown_velocity = landing
        self.car.set_parameters(car_p)  # checks done: the instance changes from here on
        self.car.x = x
        self.links = links
        self.u = u
        for name, value in u.items():
            self.vals[_VR[name]] = value
        self.p_stale = bool(p_stale)
        self.zy_eff, self.F_eff = zy_eff, F_eff
        self.slope_connected = bool(state.get("slope_connected", True))
        self.road.set_state(state.get("road", {"t": [], "z": [], "restarts": 0}))
