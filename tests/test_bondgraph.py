r"""The 4-DOF quarter car rebuilt as a bond graph: it must be the reference's system.

The paper validates a bond-graph model against a SIMULINK one; this test does the
same for :func:`qcfmu.reference.state_space`.  The bond graph of docs/model.md is
built with the ``bondgraph`` package, which assigns causality and derives the
state equations symbolically (sympy).  It shares no code with the reference
(which assembles ``M q'' + C q' + K q = f z_y`` from a table of links).

Bond graph (force = effort, velocity = flow; every bond's half-arrow points
away from the body above, towards the storage and dissipation elements)::

    1_h --> 0_p --> 1_b --> 0_c --> 1_s --> 0_s --> 1_u --> 0_t --> Sf: v_y
     |       |       |       |       |       |       |       |
     v       v       v       v       v       v       v       v
    I:M_h  1_p      I:M_b   1_c     I:M_s   1_s'    I:M_u   C:1/K_t
           / \             / \             / \
    C:1/K_p   R:C_p  C:1/K_c  R:C_c  C:1/K_s  R:C_s

Each 1-junction on top carries one body's velocity; each 0-junction splits off
the relative velocity of a link, whose 1-junction holds the spring (C) and the
damper (R) in parallel.  The tire is a pure spring between the wheel and the
road, which is a flow source (the road's vertical velocity v_y).

States (chosen order): momenta p_h, p_b, p_s, p_u, then spring deflections
q_p = z_h - z_b, q_c = z_b - z_s, q_s = z_s - z_u, q_t = z_u - z_y.  The input is
v_y = z_y'.  What is checked, for the defaults and several other parameter sets:

* the derived equations are linear, in exactly these states and this input,
  with no junction variable left over (the package does not detect a
  derivative-causality or mis-oriented graph; it leaves e_i / f_i symbols);
* the eigenvalues of the 8x8 state matrix equal those of the reference's A
  to 1e-9 relative (pairwise, relative to |lambda|);
* the state matrix is the reference's in these coordinates (ξ = T x - e_qt z_y);
* the input gain: at DC every body's velocity equals the road's (every body
  follows the road height in steady state), and the frequency response from
  road velocity to each body's velocity equals the reference's from road
  height to the body's height;
* the eigenvalue comparison has teeth: a 1e-6 change of one parameter fails it.
"""

from __future__ import annotations

# Test dependencies (pyproject's `test` extra): a missing one fails, never skips.
import bondgraph.core as bg_core  # noqa: E402
import numpy as np
import pytest
import sympy as sp  # noqa: E402
from bondgraph.elements import Element_C, Element_I, Element_R, Source_flow  # noqa: E402
from bondgraph.junctions import JunctionEqualEffort, JunctionEqualFlow  # noqa: E402
from scipy.optimize import linear_sum_assignment  # noqa: E402

from qcfmu import reference  # noqa: E402
from qcfmu.core.parameters import CAR_PARAMETER_NAMES, car_parameters  # noqa: E402

EIG_RTOL = 1.0e-9

#: Parameter sets: the defaults and the study's corners, heavier bodies, no damping.
PARAMETER_SETS = {
    "default": {},
    "soft K_s=2500 C_s=500": {"K_s": 2500.0, "C_s": 500.0},
    "K_s=10000 C_s=3000": {"K_s": 10000.0, "C_s": 3000.0},
    "heavier masses": {"M_h": 35.0, "M_b": 80.0, "M_s": 450.0, "M_u": 60.0},
    "undamped": {"C_p": 0.0, "C_c": 0.0, "C_s": 0.0},
    "stiff, heavily damped": {"K_s": 60000.0, "C_s": 8000.0, "K_t": 400000.0},
}
_IDS = list(PARAMETER_SETS)
_SETS = [PARAMETER_SETS[k] for k in _IDS]


class QuarterCarBondGraph:
    """The bond graph, its derived state equations and the numeric (A, B) maker."""

    BODIES = ("h", "b", "s", "u")
    MASSES = ("M_h", "M_b", "M_s", "M_u")
    LINKS = (("p", "K_p", "C_p"), ("c", "K_c", "C_c"), ("s", "K_s", "C_s"))

    def __init__(self):
        par = {name: sp.Symbol(name, positive=True) for name in CAR_PARAMETER_NAMES}
        self.param_symbols = [par[name] for name in CAR_PARAMETER_NAMES]
        self.momenta = [sp.Symbol(f"p_{b}") for b in self.BODIES]
        self.deflections = [sp.Symbol(f"q_{n}") for n, _, _ in self.LINKS] + [sp.Symbol("q_t")]
        self.states = self.momenta + self.deflections
        self.road_velocity = sp.Symbol("v_y")

        graph = bg_core.BondGraph()
        body = [JunctionEqualFlow(f"1_{b}") for b in self.BODIES]
        for junction, b, m, p in zip(body, self.BODIES, self.MASSES, self.momenta):
            graph.add(bg_core.Bond(junction, Element_I(f"I_{b}", par[m], p)))
        for i, (n, k, c) in enumerate(self.LINKS):
            split = JunctionEqualEffort(f"0_{n}")  # equal force on both bodies
            link = JunctionEqualFlow(f"1_{n}_rel")  # relative velocity of the link
            graph.add(bg_core.Bond(body[i], split))
            graph.add(bg_core.Bond(split, body[i + 1]))
            graph.add(bg_core.Bond(split, link))
            graph.add(bg_core.Bond(link, Element_C(f"C_{n}", 1 / par[k], self.deflections[i])))
            graph.add(bg_core.Bond(link, Element_R(f"R_{n}", par[c])))
        tire = JunctionEqualEffort("0_t")
        graph.add(bg_core.Bond(body[3], tire))
        graph.add(bg_core.Bond(tire, Element_C("C_t", 1 / par["K_t"], self.deflections[3])))
        graph.add(bg_core.Bond(tire, Source_flow("road", self.road_velocity)))
        self.graph = graph

        self.equations = graph.get_state_equations()
        rhs = sp.Matrix([self.equations[x] for x in self.states])
        self.rhs = rhs
        self.A_sym = rhs.jacobian(self.states)
        self.B_sym = rhs.jacobian([self.road_velocity])
        self._A = sp.lambdify(self.param_symbols, self.A_sym, "numpy")
        self._B = sp.lambdify(self.param_symbols, self.B_sym, "numpy")

    def _values(self, p):
        return [float(p[name]) for name in CAR_PARAMETER_NAMES]

    def state_space(self, p):
        """Numeric (A [8x8], B [8]) of ξ' = A ξ + B v_y at parameter values ``p``."""
        v = self._values(p)
        return (np.array(self._A(*v), dtype=float), np.array(self._B(*v), dtype=float).reshape(-1))

    def velocity_output(self, p):
        """C [4x8] with body velocities v = C ξ (v_i = p_i / M_i)."""
        Cout = np.zeros((4, 8))
        for i, m in enumerate(self.MASSES):
            Cout[i, i] = 1.0 / p[m]
        return Cout


@pytest.fixture(scope="module")
def model():
    return QuarterCarBondGraph()


def _matched_eigenvalues(A_ref, A_bg):
    """Eigenvalues of both, reference sorted, bond graph paired to it optimally.

    A plain lexicographic sort is not a safe pairing: in the undamped case every
    real part is rounding noise (±1e-13), which scrambles a sort on the real part.
    The optimal one-to-one assignment on relative distance is robust and still
    pairs each reference eigenvalue with exactly one bond-graph eigenvalue.
    """
    lam = np.sort_complex(np.linalg.eigvals(A_ref))
    mu = np.linalg.eigvals(A_bg)
    scale = np.abs(lam)
    assert np.all(scale > 0.0), "the reference's A is singular"
    cost = np.abs(lam[:, None] - mu[None, :]) / scale[:, None]
    rows, cols = linear_sum_assignment(cost)
    mu = mu[cols[np.argsort(rows)]]
    return lam, mu, np.abs(lam - mu) / scale


def test_derived_equations_are_linear_in_the_expected_states(model):
    eqs = model.equations
    assert set(eqs) == set(model.states), f"state variables {sorted(map(str, eqs))}"
    allowed = set(model.param_symbols) | set(model.states) | {model.road_velocity}
    for state, rhs in eqs.items():
        stray = rhs.free_symbols - allowed
        # a leftover e_i / f_i means the package could not resolve a junction variable
        assert not stray, f"d{state}/dt has unresolved symbols {stray}: {rhs}"
    x = sp.Matrix(model.states)
    residual = model.rhs - model.A_sym * x - model.B_sym * model.road_velocity
    assert sp.simplify(residual) == sp.zeros(8, 1), "state equations are not linear"
    inputs_and_states = set(model.states) | {model.road_velocity}
    assert not (model.A_sym.free_symbols | model.B_sym.free_symbols) & inputs_and_states
    # the road enters only through the tire deflection: q_t' = v_u - v_y
    assert model.B_sym == sp.Matrix([0, 0, 0, 0, 0, 0, 0, -1])


@pytest.mark.parametrize("overrides", _SETS, ids=_IDS)
def test_eigenvalues_match_reference(model, overrides):
    p = car_parameters(overrides)
    A_ref, _ = reference.state_space(p)
    A_bg, _ = model.state_space(p)
    assert A_bg.shape == (8, 8)
    lam, mu, rel = _matched_eigenvalues(A_ref, A_bg)
    worst = int(np.argmax(rel))
    assert rel.max() <= EIG_RTOL, (
        f"eigenvalue {lam[worst]} (reference) vs {mu[worst]} (bond graph): "
        f"relative discrepancy {rel.max():.3e} > {EIG_RTOL:g}"
    )
    # all modes stable when damped, on the imaginary axis when not
    if any(p[c] > 0 for c in ("C_p", "C_c", "C_s")):
        assert np.all(mu.real < 0.0)


def test_eigenvalue_comparison_detects_a_small_parameter_change(model):
    """A 1e-6 relative change of K_s (or of a mass) must fail the 1e-9 check."""
    p = car_parameters()
    A_bg, _ = model.state_space(p)
    for name in ("K_s", "M_h", "C_p", "K_t"):
        q = dict(p)
        q[name] *= 1.0 + 1.0e-6
        A_ref, _ = reference.state_space(q)
        _, _, rel = _matched_eigenvalues(A_ref, A_bg)
        assert rel.max() > 10 * EIG_RTOL, f"{name} changed by 1e-6 went unnoticed ({rel.max():.2e})"


def _coordinate_change(p):
    """T with ξ = T x - e_qt z_y, x = [z_h, z_b, z_s, z_u, v_h, v_b, v_s, v_u]."""
    D = np.array(
        [[1.0, -1.0, 0.0, 0.0], [0.0, 1.0, -1.0, 0.0], [0.0, 0.0, 1.0, -1.0], [0.0, 0.0, 0.0, 1.0]]
    )
    Mmat = np.diag([p[m] for m in QuarterCarBondGraph.MASSES])
    T = np.zeros((8, 8))
    T[:4, 4:] = Mmat  # momenta = M v
    T[4:, :4] = D  # deflections (q_t also has -z_y)
    return T


@pytest.mark.parametrize("overrides", _SETS, ids=_IDS)
def test_state_matrix_is_the_reference_in_bond_graph_coordinates(model, overrides):
    p = car_parameters(overrides)
    A_ref, b_ref = reference.state_space(p)
    A_bg, B_bg = model.state_space(p)
    T = _coordinate_change(p)
    A_expected = T @ A_ref @ np.linalg.inv(T)
    np.testing.assert_allclose(A_bg, A_expected, rtol=1e-12, atol=1e-12 * np.abs(A_expected).max())
    e_qt = np.eye(8)[7]
    np.testing.assert_array_equal(B_bg, -e_qt)
    # ξ' = T A T^-1 ξ + (T A T^-1 e_qt + T b) z_y - e_qt v_y: the z_y term must vanish
    zy_term = A_expected @ e_qt + T @ b_ref
    assert np.abs(zy_term).max() <= 1e-12 * np.abs(T @ b_ref).max()


@pytest.mark.parametrize("overrides", _SETS, ids=_IDS)
def test_every_body_follows_the_road_in_steady_state(model, overrides):
    """DC gain road velocity -> each body's velocity is 1 (so z_i -> z_y).

    For a constant road velocity (a ramp in z_y) the state settles where
    A ξ + B v_y = 0, and every body then moves with the road.  This is a
    property of the bond graph alone (no reference involved); a wrong sign of
    the source bond gives -1, a missing link leaves a body behind.
    """
    p = car_parameters(overrides)
    A_bg, B_bg = model.state_space(p)
    dc = -model.velocity_output(p) @ np.linalg.solve(A_bg, B_bg)
    np.testing.assert_allclose(dc, np.ones(4), rtol=1e-12)
    # and the link springs carry no load then; the tire no load beyond its lag
    xi = -np.linalg.solve(A_bg, B_bg)
    np.testing.assert_allclose(xi[4:7], 0.0, atol=1e-12 * np.abs(xi).max())


@pytest.mark.parametrize("overrides", _SETS, ids=_IDS)
def test_frequency_response_matches_reference(model, overrides):
    """V_i(s)/V_y(s) from the bond graph equals Z_i(s)/Z_y(s) from the reference.

    Each body's response to 1e-9 of itself up to 10 Hz (the band of the body
    modes); at 50 Hz the head's response is ~1e-8 of the wheel's, and solving
    (sI - A) loses its digits to rounding there (~1e-7 of itself, undamped),
    so that point is compared relative to the largest response.
    """
    p = car_parameters(overrides)
    A_ref, b_ref = reference.state_space(p)
    A_bg, B_bg = model.state_space(p)
    Cv = model.velocity_output(p)
    I8 = np.eye(8)
    for f_hz in (0.05, 0.5, 1.2, 2.0, 5.0, 10.0, 50.0):
        s = 2j * np.pi * f_hz
        h_bg = Cv @ np.linalg.solve(s * I8 - A_bg, B_bg)
        h_ref = np.linalg.solve(s * I8 - A_ref, b_ref)[:4]
        err = np.abs(h_bg - h_ref)
        scale = np.abs(h_ref) if f_hz <= 10.0 else np.abs(h_ref).max()
        rel = err / scale
        assert rel.max() <= 1e-9, f"at {f_hz} Hz: {h_bg} vs {h_ref} (rel {rel.max():.2e})"
