"""The control laws of SuspensionController.fmu (qcfmu.core.controller)."""

import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from qcfmu.core.controller import Controller, lqr_gain, lqr_weights
from qcfmu.core.parameters import (
    LAWS,
    SEMI_ACTIVE_LAWS,
    ParameterError,
    car_parameters,
    controller_parameters,
    law_code,
    law_name,
    parse_assignment,
)

# z_h z_b z_s z_u v_h v_b v_s v_u
X = [0.0, 0.0, 0.01, -0.005, 0.1, 0.15, 0.2, -0.1]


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


@pytest.mark.parametrize("law, expected", [
    ("passive", 0.0),
    ("skyhook-active", -2500.0 * 0.2),
    ("groundhook-active", 1500.0 * -0.1),
    ("hybrid-active", 0.5 * (-2500.0 * 0.2) + 0.5 * (1500.0 * -0.1)),
    ("skyhook-semi", -4000.0 * 0.3),                # v_s (v_s - v_u) > 0: c_max
    ("skyhook-semi-continuous", -2500.0 * 0.2),     # 2500 * 0.2 / 0.3 in [c_min, c_max]
])
def test_each_law_as_written(law, expected):
    F, c, power = Controller({"law": law}).outputs(X)
    assert F == pytest.approx(expected, rel=1e-14)
    assert power == pytest.approx(F * (X[6] - X[7]), rel=1e-14)
    assert (c > 0) == (law in SEMI_ACTIVE_LAWS)


def test_semi_active_is_dissipative_and_within_the_damper_range():
    rng = np.random.default_rng(1)
    for law in SEMI_ACTIVE_LAWS:
        ctl = Controller({"law": law, "c_min": 300.0, "c_max": 4000.0, "F_max": 1e7})
        for x in rng.normal(size=(500, 8)):
            F, c, power = ctl.outputs(x)
            v_r = x[6] - x[7]
            assert power <= 0.0
            assert 300.0 * abs(v_r) - 1e-9 <= abs(F) <= 4000.0 * abs(v_r) + 1e-9
            assert 300.0 <= c <= 4000.0


def test_saturation():
    F, _, _ = Controller({"law": "skyhook-active", "c_sky": 1e6, "F_max": 800.0}).outputs(X)
    assert F == -800.0


def test_lqr_gain_equals_scipy_care():
    car = car_parameters()
    A, b, Q, R, N = lqr_weights(car, 1e4, 1e9, 1e7)
    P = solve_continuous_are(A, b[:, None], Q, np.array([[R]]), s=N[:, None])
    expected = (b @ P + N) / R
    g = lqr_gain(car, 1e4, 1e9, 1e7)
    assert np.max(np.abs(g - expected)) <= 1e-10 * np.max(np.abs(expected))
    assert np.all(np.linalg.eigvals(A - np.outer(b, g)).real < 0)


def test_lqr_given_gains_and_unsolvable_weights():
    gains = {f"g_{s}": float(i) for i, s in enumerate(
        ("z_h", "z_b", "z_s", "z_u", "v_h", "v_b", "v_s", "v_u"))}
    F, _, _ = Controller({"law": "lqr-active", "lqr_gains": 1, **gains}).outputs(X)
    assert F == pytest.approx(-sum(i * x for i, x in enumerate(X)))
    with pytest.raises(ParameterError, match="lqr-active"):
        Controller({"law": "lqr-active", "w_comfort": 0.0, "w_road": 0.0, "w_travel": 0.0},
                   car_parameters(C_s=0.0, C_c=0.0, C_p=0.0))
