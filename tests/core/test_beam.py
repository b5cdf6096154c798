"""The beam solver against closed forms and an independent solver (scipy solve_bvp)."""
import numpy as np
import pytest
from scipy.integrate import solve_bvp

from odeskin.core import beam


U = np.linspace(0.0, 1.0, 101)


def test_uniform_load_matches_closed_form():
    D, F = 2.5, -7.0
    nodes = np.linspace(0, 1, 9)
    C = beam.solve(U, nodes, np.full(9, F), 0.0, 0.0, 0.0, 0.0, D)
    exact = F * U ** 2 * (1 - U) ** 2 / (24 * D)
    rel = np.abs(C - exact).max() / np.abs(exact).max()
    assert rel <= 1e-6, rel
    assert C[50] == pytest.approx(F / (384 * D), rel=1e-12)


@pytest.mark.parametrize("a", [0.2, 0.5, 0.7])
def test_point_load_deflection_under_load(a):
    P, D = 3.0, 1.7
    b = 1 - a
    under = beam.point_load_deflection(np.array([a]), a, P, D)[0]
    assert under == pytest.approx(P * a ** 3 * b ** 3 / (3 * D), rel=1e-12)
    # whole profile for u <= a
    u = np.linspace(0, a, 50)
    prof = beam.point_load_deflection(u, a, P, D)
    exact = P * b ** 2 * u ** 2 * (3 * a - 3 * a * u - b * u) / (6 * D)
    assert np.abs(prof - exact).max() <= 1e-12 * abs(P / D)
    # maximum deflection (exact value, for a > b it lies on the short side)
    uu = np.linspace(0, 1, 200001)
    dmax = beam.point_load_deflection(uu, a, P, D).max()
    big, small = max(a, b), min(a, b)
    assert dmax == pytest.approx(2 * P * big ** 3 * small ** 2 / (3 * D * (3 * big + small) ** 2), rel=1e-6)


def test_narrow_hat_load_converges_to_point_load():
    """Through the solver: a hat load of area P narrowing onto u = a converges, at second
    order, to the closed-form point-load deflection over the whole beam."""
    a, P, D = 0.375, 1.0, 1.0
    b = 1 - a
    u = np.linspace(0, 1, 81)
    left = u <= a
    exact = np.where(left, P * b ** 2 * u ** 2 * (3 * a - 3 * a * u - b * u) / (6 * D),
                     P * a ** 2 * (1 - u) ** 2 * (3 * b - 3 * b * (1 - u) - a * (1 - u)) / (6 * D))
    assert exact[np.argmin(abs(u - a))] == pytest.approx(P * a ** 3 * b ** 3 / (3 * D), rel=1e-12)
    errs = []
    for n in (9, 17, 33, 65):
        nodes = np.linspace(0, 1, n)
        h = nodes[1]
        F = np.zeros(n)
        F[int(round(a * (n - 1)))] = P / h  # hat of area P
        C = beam.solve(u, nodes, F, 0, 0, 0, 0, D, basis="hat")
        errs.append(np.abs(C - exact).max())
    errs = np.array(errs)
    assert np.all(errs[1:] < errs[:-1] / 3.0), errs  # second-order convergence
    assert errs[-1] < 1e-3 * exact.max(), errs  # 4.9e-4 of the deflection at 65 nodes


def _bvp_reference(load, B0, D0, B1, D1, D):
    def f(x, y):
        return np.vstack([y[1], y[2], y[3], load(x) / D])

    def bc(ya, yb):
        return np.array([ya[0] - B0, ya[1] - D0, yb[0] - B1, yb[1] - D1])

    x = np.linspace(0, 1, 50)
    y0 = np.zeros((4, x.size))
    sol = solve_bvp(f, bc, x, y0, tol=1e-10, max_nodes=100000)
    assert sol.success
    return sol.sol


@pytest.mark.parametrize("load, tol", [  # 4.5e-5 and 2.6e-8 reached with 33 nodes
    (lambda x: 40 * np.sin(3 * np.pi * x) + 5, 6e-5),
    (lambda x: 12 * np.exp(2 * x) - 30 * np.cos(np.pi * x), 5e-8),
])
def test_non_polynomial_load_matches_solve_bvp(load, tol):
    B0, D0, B1, D1, D = 0.3, -1.0, 1.2, 2.0, 0.8
    nodes = np.linspace(0, 1, 33)
    C = beam.solve(U, nodes, load(nodes), B0, D0, B1, D1, D)
    ref = _bvp_reference(load, B0, D0, B1, D1, D)(U)[0]
    hermite = beam.hermite_basis(U) @ np.array([B0, D0, B1, D1])
    # relative to the size of the load's deflection
    rel = np.abs(C - ref).max() / np.abs(ref - hermite).max()
    assert rel <= tol, rel


@pytest.mark.parametrize("nodes, degree", [
    (np.linspace(0, 1, 5), 3), (np.array([0, 0.1, 0.35, 0.4, 0.8, 1.0]), 3),
    (np.array([0.0, 0.3, 1.0]), 2),  # three nodes: the spline is their parabola
])
def test_polynomial_load_is_solved_exactly(nodes, degree):
    """A cubic load is reproduced exactly by the not-a-knot spline, and its integral against
    the Green's function (degree 6 on each element) exactly by the quadrature: the solver
    must give the closed form (a degree-7 polynomial) to rounding."""
    from numpy.polynomial import Polynomial as Poly
    load = Poly([3.0, -20.0, 45.0, -28.0][:degree + 1])
    B0, D0, B1, D1, D = 0.2, 0.7, -0.4, 1.5, 0.6
    q = (load / D).integ(4)  # a particular solution, then the cubic that meets the ends
    r = np.array([B0 - q(0), D0 - q.deriv()(0), B1 - q(1), D1 - q.deriv()(1)])
    exact = q(U) + beam.hermite_basis(U) @ r
    C = beam.solve(U, nodes, load(nodes), B0, D0, B1, D1, D)
    assert np.abs(C - exact).max() <= 1e-13 * np.abs(exact).max()


def test_zero_force_is_cubic_hermite():
    rng = np.random.default_rng(1)
    bc = rng.normal(size=(4, 5, 3))
    C = beam.solve(U, np.linspace(0, 1, 6), np.zeros((6, 5, 3)), *bc, D=3.0)
    H = beam.hermite_basis(U)
    ref = np.einsum("ua,a...->u...", H, bc)
    assert np.abs(C - ref).max() < 1e-14
    # and it really is a cubic with those end conditions
    assert np.allclose(C[0], bc[0]) and np.allclose(C[-1], bc[2])
    du = 1e-6
    Cd = (beam.solve([du], np.linspace(0, 1, 6), np.zeros((6, 5, 3)), *bc, D=3.0)[0] - bc[0]) / du
    assert np.allclose(Cd, bc[1], atol=1e-4)


def test_superposition_and_inverse_D_scaling():
    rng = np.random.default_rng(2)
    nodes = np.sort(np.concatenate([[0, 1], rng.uniform(0.05, 0.95, 7)]))
    F1, F2 = rng.normal(size=(2, 9, 4))
    zero = np.zeros(4)
    s = lambda F, D: beam.solve(U, nodes, F, zero, zero, zero, zero, D)
    assert np.allclose(s(F1 + 2 * F2, 1.0), s(F1, 1.0) + 2 * s(F2, 1.0), atol=1e-14)
    assert np.allclose(s(F1, 4.0), s(F1, 1.0) / 4.0, atol=1e-15)


def test_flexural_rigidity_and_checks():
    assert beam.flexural_rigidity(2e5, 0.1, 0.3) == pytest.approx(2e5 * 1e-3 / (12 * 0.91))
    # E, h, nu enter only through D: same D, same curve
    D1 = beam.flexural_rigidity(1000.0, 0.2, 0.0)
    D2 = beam.flexural_rigidity(8000.0, 0.1, 0.0)
    assert D1 == pytest.approx(D2)
    for bad in [(0, 1, 0.3), (-1, 1, 0.3), (1, 0, 0.3), (1, 1, 0.5), (1, 1, -0.1), (np.nan, 1, 0)]:
        with pytest.raises(ValueError):
            beam.flexural_rigidity(*bad)
    with pytest.raises(ValueError):
        beam.load_matrix(U, [0.0, 0.5, 0.4, 1.0])


def test_rest_force_inversion_reproduces_nodes():
    rng = np.random.default_rng(3)
    for n in (3, 4, 7, 12):
        nodes = np.concatenate([[0], np.sort(rng.uniform(0.02, 0.98, n - 2)), [1]])
        P = rng.normal(size=(n, 6, 3))
        D0, D1 = rng.normal(size=(2, 6, 3))
        F = beam.rest_force(nodes, P, P[0], D0, P[-1], D1, D=2.0)
        C = beam.solve(nodes, nodes, F, P[0], D0, P[-1], D1, D=2.0)
        assert np.abs(C - P).max() < 1e-9
        # the spare end forces follow the documented rule
        if n >= 4:
            t = (nodes[0] - nodes[1]) / (nodes[2] - nodes[1])
            assert np.allclose(F[0], F[1] + t * (F[2] - F[1]))
            t = (nodes[-1] - nodes[-2]) / (nodes[-3] - nodes[-2])
            assert np.allclose(F[-1], F[-2] + t * (F[-3] - F[-2]))
        else:  # one interior node: both ends copy it
            assert np.allclose(F[0], F[1]) and np.allclose(F[-1], F[1])


def test_straight_or_cubic_rest_curve_needs_no_force():
    nodes = np.linspace(0, 1, 8)
    c = np.array([0.2, -1.0, 0.5, 0.7])  # a cubic
    P = np.polyval(c, nodes)
    dP = np.polyval(np.polyder(c), [0.0, 1.0])
    F = beam.rest_force(nodes, P, P[0], dP[0], P[-1], dP[1], D=1.0)
    assert np.abs(F).max() < 1e-9
