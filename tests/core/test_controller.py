"""The control laws of SuspensionController.fmu (qcfmu.core.controller)."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from qcfmu.core.controller import INPUT_NAMES, Controller, lqr_gain, lqr_plant, lqr_weights
from qcfmu.core.parameters import (
    LAW_GAINS,
    LAWS,
    LQR_STATES,
    SEMI_ACTIVE_LAWS,
    ParameterError,
    car_parameters,
    controller_parameters,
    law_code,
    law_name,
    parse_assignment,
)

# tire_deflection z_h z_b z_s z_u v_h v_b v_s v_u
X = [0.004, 0.0, 0.0, 0.01, -0.005, 0.1, 0.15, 0.2, -0.1]
assert INPUT_NAMES == ("tire_deflection", "z_h", "z_b", "z_s", "z_u", "v_h", "v_b", "v_s", "v_u")


def test_law_codes_round_trip_and_errors():
    assert [law_code(n) for n in LAWS] == list(range(1, len(LAWS) + 1))
    assert law_name(2) == "skyhook-active"
    with pytest.raises(ParameterError, match="did you mean skyhook-active"):
        law_code("skyhook_active")
    with pytest.raises(ParameterError, match=r"allowed range \[1, 7\]"):
        law_name(8)


def test_controller_parameters_checked_and_addressable_by_param():
    assert parse_assignment("c_sky=3000") == ("c_sky", 3000.0)
    assert parse_assignment("law=lqr-active") == ("law", 7)
    with pytest.raises(ParameterError, match="c_min .* above c_max"):
        controller_parameters(c_min=5000.0, c_max=100.0)
    with pytest.raises(ParameterError, match="alpha"):
        controller_parameters(alpha=1.5)


@pytest.mark.parametrize(
    "law, expected",
    [
        ("passive", 0.0),
        ("skyhook-active", -2500.0 * 0.2),
        ("groundhook-active", 1500.0 * -0.1),
        ("hybrid-active", 0.5 * (-2500.0 * 0.2) + 0.5 * (1500.0 * -0.1)),
        ("skyhook-semi", -4000.0 * 0.3),  # v_s (v_s - v_u) > 0: c_max
        ("skyhook-semi-continuous", -2500.0 * 0.2),  # 2500 * 0.2 / 0.3 in [c_min, c_max]
    ],
)
def test_each_law_as_written(law, expected):
    F, c, power = Controller({"law": law}).outputs(X)
    assert F == pytest.approx(expected, rel=1e-14)
    assert power == pytest.approx(F * (X[7] - X[8]), rel=1e-14)
    assert (c > 0) == (law in SEMI_ACTIVE_LAWS)


def test_law_gains_are_what_each_law_reads():
    """LAW_GAINS (the optimiser's design variables of --controller LAW) lists exactly the
    gains that move each law's force at some state."""
    gains = sorted({g for names in LAW_GAINS.values() for g in names})
    assert set(LAW_GAINS) == set(LAWS)
    rng = np.random.default_rng(3)
    states = rng.normal(scale=0.1, size=(40, 9))
    base = {"F_max": 1e7, "c_min": 300.0, "c_max": 4000.0}
    for law in LAWS:
        moved = set()
        for g in gains:
            new = {**base, g: base.get(g, controller_parameters()[g]) * 0.6 + 0.1}
            a, b = Controller({"law": law, **base}), Controller({"law": law, **new})
            if any(a.outputs(x)[0] != b.outputs(x)[0] for x in states):
                moved.add(g)
        assert moved == set(LAW_GAINS[law]), law


def test_semi_active_is_dissipative_and_within_the_damper_range():
    rng = np.random.default_rng(1)
    for law in SEMI_ACTIVE_LAWS:
        ctl = Controller({"law": law, "c_min": 300.0, "c_max": 4000.0, "F_max": 1e7})
        for x in rng.normal(size=(500, 9)):
            F, c, power = ctl.outputs(x)
            v_r = x[7] - x[8]
            assert power <= 0.0
            assert 300.0 * abs(v_r) - 1e-9 <= abs(F) <= 4000.0 * abs(v_r) + 1e-9
            assert 300.0 <= c <= 4000.0


def test_saturation():
    F, _, _ = Controller({"law": "skyhook-active", "c_sky": 1e6, "F_max": 800.0}).outputs(X)
    assert F == -800.0


@pytest.mark.parametrize("occupant", ["head", "seat"])
def test_lqr_gain_equals_scipy_care(occupant):
    car = car_parameters()
    w = {"w_body": 1e5, "w_occupant": 1e7, "w_road": 1e11, "w_travel": 1e10, "occupant": occupant}
    A, b, Q, R, N = lqr_weights(car, w)
    P = solve_continuous_are(A, b[:, None], Q, np.array([[R]]), s=N[:, None])
    expected = (b @ P + N) / R
    g = lqr_gain(car, w)
    assert np.max(np.abs(g - expected)) <= 1e-9 * np.max(np.abs(expected))
    assert np.all(np.linalg.eigvals(A - np.outer(b, g)).real < 0)


def test_the_design_model_is_the_car_in_deflections():
    # d_t' = v_y - v_u: the road enters through its velocity only; the accelerations
    # equal the car's for the same deflections and velocities.
    from qcfmu.core.car import system_matrices

    car = car_parameters()
    A, b, e = lqr_plant(car)
    assert LQR_STATES == ("d_p", "d_c", "d_s", "d_t", "v_h", "v_b", "v_s", "v_u")
    assert e.tolist() == [0, 0, 0, 1, 0, 0, 0, 0]
    A_car, B_car = system_matrices(car)
    rng = np.random.default_rng(3)
    z, v, z_y = rng.normal(size=4), rng.normal(size=4), rng.normal()
    d = [z[0] - z[1], z[1] - z[2], z[2] - z[3], z_y - z[3]]
    x = np.concatenate([z, v])
    assert np.allclose(A[4:] @ np.concatenate([d, v]), A_car[4:] @ x + B_car[4:, 0] * z_y)
    assert np.allclose(
        A[:4] @ np.concatenate([d, v]), [v[0] - v[1], v[1] - v[2], v[2] - v[3], -v[3]]
    )
    assert np.array_equal(b[4:], B_car[4:, 1])


def test_lqr_feeds_back_what_a_car_measures():
    """F depends on the deflections and the washed-out velocities: moving the car and its
    road up together, or adding a velocity the washout has learnt, changes nothing."""
    ctl = Controller({"law": "lqr-active", "F_max": 1e7})
    q = [0.01, -0.02, 0.03, 0.04]
    F0 = ctl.outputs(X, q)[0]
    up = [X[0], *(x + 0.7 for x in X[1:5]), *X[5:]]  # tire deflection unchanged
    assert ctl.outputs(up, q)[0] == pytest.approx(F0, rel=1e-12, abs=1e-9)
    climbing = [*X[:5], *(v + 0.3 for v in X[5:])]
    assert ctl.outputs(climbing, [qi + 0.3 for qi in q])[0] == pytest.approx(F0, rel=1e-12)
    g = dict(zip(LQR_STATES, ctl.gain))
    d = {"d_p": X[1] - X[2], "d_c": X[2] - X[3], "d_s": X[3] - X[4], "d_t": X[0]}
    v = {"v_h": X[5] - q[0], "v_b": X[6] - q[1], "v_s": X[7] - q[2], "v_u": X[8] - q[3]}
    assert F0 == pytest.approx(-sum(g[n] * x for n, x in {**d, **v}.items()), rel=1e-12)


def test_washout_is_exact_for_held_velocities():
    ctl = Controller({"law": "lqr-active", "f_washout": 0.5})
    q = [0.0] * 4
    u = [0.0] * 5 + [1.0, 2.0, -1.0, 0.5]
    for h in (1e-3, 0.25, 0.1, 0.65):  # variable steps, 1.001 s in all
        ctl.advance(u, q, h)
    assert q == pytest.approx([x * (1 - np.exp(-np.pi * 1.001)) for x in u[5:]], rel=1e-12)
    off = Controller({"law": "lqr-active", "f_washout": 0.0})
    q0 = [0.0] * 4
    off.advance(u, q0, 1.0)
    assert q0 == [0.0] * 4  # no washout: the absolute velocities are fed back
    sky = Controller({"law": "skyhook-active"})
    sky.advance(u, q0, 1.0)
    assert q0 == [0.0] * 4


def test_lqr_given_gains():
    gains = {f"g_{s}": float(i + 1) for i, s in enumerate(LQR_STATES)}
    F, _, _ = Controller({"law": "lqr-active", "lqr_gains": 1, **gains}).outputs(X)
    d = [X[1] - X[2], X[2] - X[3], X[3] - X[4], X[0]]
    assert F == pytest.approx(-sum((i + 1) * x for i, x in enumerate([*d, *X[5:]])))


@pytest.mark.parametrize(
    "params, car, needle",
    [
        ({"w_road": -1.0}, None, r"w_road = -1.0 is outside its allowed range \[0, 1e\+20\]"),
        ({"w_body": float("nan")}, None, r"w_body = nan is outside its allowed range"),
        ({"f_washout": 7.0}, None, r"f_washout = 7.0 is outside its allowed range \[0, 5\] Hz"),
        (
            {"w_body": 0.0, "w_occupant": 0.0, "w_road": 0.0, "w_travel": 0.0},
            None,
            r"w_body, w_occupant, w_road, w_travel are all 0.*allowed \[0, 1e\+20\]",
        ),
        (
            {"w_body": 0.0, "w_occupant": 0.0, "w_road": 1.0, "w_travel": 0.0},
            {"C_s": 0.0, "C_c": 0.0, "C_p": 0.0},
            r"w_body, w_occupant, w_road, w_travel leave a mode of the car undamped",
        ),
    ],
)
def test_bad_lqr_weights_are_refused_naming_the_parameter(params, car, needle):
    with pytest.raises(ParameterError, match=needle):
        Controller({"law": "lqr-active", **params}, car_parameters(car))


def test_the_default_lqr_stays_stable_for_other_occupants():
    """Gains designed on the default car, loop closed on 729 occupants (M_h, M_b, K_p, C_p,
    K_c, C_c each at 0.5, 1, 1.5 times the default): the slowest pole is the washout's."""
    import itertools

    from qcfmu.core.controller import washout_loop

    nominal = car_parameters()
    ctl = Controller({"law": "lqr-active"}, nominal)
    names = ("M_h", "M_b", "K_p", "C_p", "K_c", "C_c")
    worst = max(
        float(np.linalg.eigvals(washout_loop(car, ctl.gain, 0.1)).real.max())
        for car in (
            car_parameters({n: nominal[n] * f for n, f in zip(names, factors)})
            for factors in itertools.product((0.5, 1.0, 1.5), repeat=len(names))
        )
    )
    assert worst == pytest.approx(-2 * np.pi * 0.1, rel=1e-9)
