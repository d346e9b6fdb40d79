"""The reference with the unilateral tire: exact events, cross-checked against DOP853."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from qcfmu import reference as R
from qcfmu.core.parameters import ParameterError, car_parameters, static_tire_deflection
from qcfmu.core.road import Road, RoadSpec, breakpoints

CITY_40 = RoadSpec.from_kmh(40.0, length=1.0, distance=0.0)


def _dop853(spec, times, params=None):
    """States at ``times`` by DOP853 (rtol 1e-12) with lift-off / touchdown events.

    Written from the equations: contact x' = A x + b z_y; flight, the tire force
    is zero: the wheel row loses K_t (z_y - z_u) and gains -K_t delta / M_u.
    """
    p = car_parameters(params)
    A, b = R.state_space(p)
    delta = static_tire_deflection(p)
    road = Road(spec)

    def rhs(t, x, contact):
        z = road.at(t)[0]
        dx = A @ x
        if contact:
            dx += b * z
        else:
            dx[7] += p["K_t"] / p["M_u"] * (x[3] - delta)  # -(tire force)/M_u removed
        return dx

    def gap(t, x, contact):
        return delta + road.at(t)[0] - x[3]

    gap.terminal = True
    out = np.zeros((len(times), 8))
    events = []
    edges = [t for t in breakpoints(spec) if times[0] < t < times[-1]] + [times[-1]]
    t0, x, contact = times[0], np.zeros(8), True
    for edge in edges:
        while t0 < edge:
            gap.direction = -1 if contact else 1
            sol = solve_ivp(
                rhs,
                (t0, edge),
                x,
                method="DOP853",
                rtol=1e-12,
                atol=1e-14,
                dense_output=True,
                events=gap,
                args=(contact,),
            )
            t1 = sol.t_events[0][0] if sol.status == 1 else edge
            sel = (times >= t0) & (times <= t1)
            out[sel] = sol.sol(times[sel]).T
            if sol.status == 1:  # an event ended the integration
                x = sol.y_events[0][0]
                contact = not contact
                events.append((t1, "touchdown" if contact else "lift-off"))
                # step just past the root so the same event is not found again
                tiny = 1e-12
                x = solve_ivp(
                    rhs,
                    (t1, t1 + tiny),
                    x,
                    method="DOP853",
                    rtol=1e-12,
                    atol=1e-14,
                    args=(contact,),
                ).y[:, -1]
                t0 = t1 + tiny
            else:
                t0, x = edge, sol.y[:, -1]
    return out, events


def test_linear_option_is_the_default_and_unchanged():
    times = R.output_times(1.5, 1e-3)
    default = R.solve(CITY_40, times)
    linear = R.solve(CITY_40, times, {"tire_contact": "linear"})
    for name in default.signals:
        assert np.array_equal(default[name], linear[name]), name
    # contact = 0 exactly where the linear tire pulls
    np.testing.assert_array_equal(default["contact"], (default["tire_force"] >= 0).astype(float))
    assert default["contact"].min() == 0.0 and not default["touchdown_velocity"].any()


def test_unilateral_tire_never_pulls_and_finds_exact_events():
    times = R.output_times(CITY_40.default_stop_time, 1e-3)
    res = R.solve(CITY_40, times, {"tire_contact": "unilateral"})
    assert res["tire_force"].min() == 0.0
    kinds = [k for _, k, _ in res.meta["events"]]
    assert kinds == ["lift-off", "touchdown"]
    (t_off, _, r_off), (t_on, _, r_on) = res.meta["events"]
    assert r_off < 0 < r_on  # leaves moving up, lands moving down
    air = (times > t_off) & (times < t_on)
    assert np.all(res["contact"][air] == 0) and np.all(res["contact"][~air] == 1)
    assert np.all(res["tire_force"][air] == 0)
    assert np.all(res["touchdown_velocity"][times > t_on] == r_on)
    # at the event times the tire is exactly undeformed: |gap| / |gap rate| <= 1e-12 s
    p = car_parameters({"tire_contact": "unilateral"})
    at = R.solve(CITY_40, [0.0, t_off, t_on], p)
    gap = static_tire_deflection(p) + at["tire_deflection"]
    assert abs(gap[1]) / abs(r_off) <= 1e-12 and abs(gap[2]) / abs(r_on) <= 1e-12


@pytest.mark.slow
@pytest.mark.parametrize(
    "spec",
    [
        CITY_40,
        RoadSpec.from_kmh(35.0, length=2.0, distance=0.3),
        RoadSpec.from_kmh(40.0, profile="pothole", length=1.0, distance=0.0),
        RoadSpec.from_kmh(30.0, profile="trapezoid", length=1.0, distance=0.2),
    ],
    ids=["bump-1m-40", "bump-2m-35", "pothole-1m-40", "trapezoid-1m-30"],
)
def test_unilateral_matches_dop853_with_events(spec):
    times = R.output_times(min(spec.default_stop_time, 1.5), 1e-3)
    res = R.solve(spec, times, {"tire_contact": "unilateral"})
    X, events = _dop853(spec, times)
    for i, s in enumerate(("z_h", "z_b", "z_s", "z_u")):
        assert np.abs(res[s] - X[:, i]).max() <= 1e-9, s
    ref_events = [(t, k) for t, k, _ in res.meta["events"] if t <= times[-1]]
    assert [k for _, k in ref_events] == [k for _, k in events]
    assert ref_events, "the case should lift off"
    for (t1, _), (t2, _) in zip(ref_events, events):
        assert abs(t1 - t2) <= 1e-8


def test_no_lift_off_gives_the_linear_solution():
    spec = RoadSpec.from_kmh(10.0, length=3.7)
    times = R.output_times(spec.default_stop_time, 1e-3)
    lin = R.solve(spec, times)
    uni = R.solve(spec, times, {"tire_contact": 2})
    assert uni.meta["events"] == [] and lin["tire_force"].min() > 0
    for s in ("z_h", "z_u", "a_h", "tire_force"):
        np.testing.assert_allclose(uni[s], lin[s], rtol=1e-9, atol=1e-12)


def test_contact_events_and_bad_choices():
    ev = R.contact_events(CITY_40, stop_time=1.0)
    assert [k for _, k, _ in ev] == ["lift-off", "touchdown"]
    with pytest.raises(ParameterError, match="iso8608"):
        R.solve(RoadSpec(profile="iso8608"), [0.0, 1.0], {"tire_contact": "unilateral"})
    with pytest.raises(ParameterError, match="tire_contact"):
        car_parameters({"tire_contact": "sticky"})
    with pytest.raises(ParameterError, match="tire_contact"):
        car_parameters({"tire_contact": 3})
