"""Exact solver of the clamped beam equation D C''''(u) = F(u) on u in [0, 1].

The paper's curve model (eq. 3-5): position and tangent given at both ends.
The solution is the cubic Hermite curve of the boundary data plus the load
term (1/D) * integral G(u, s) F(s) ds, with G the Green's function of the
clamped-clamped beam.  Loads are nodal values interpolated between the nodes
by a cubic spline (or hat functions), so the integral is an exact, fixed matrix:
a whole bundle of curves evaluates as one matrix product.
"""
from __future__ import annotations

import numpy as np

# 4-point Gauss-Legendre on [0, 1]: exact for polynomials up to degree 7.
# G is cubic in s on each side of u and the load is at most cubic on each
# element, so the integrand is of degree <= 6 on every sub-interval.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(4)
_GL_X = (_GL_X + 1.0) / 2.0
_GL_W = _GL_W / 2.0


def flexural_rigidity(E: float, h: float, nu: float) -> float:
    """D = E h^3 / (12 (1 - nu^2))  (paper eq. 4)."""
    E, h, nu = float(E), float(h), float(nu)
    if not np.isfinite(E) or E <= 0.0:
        raise ValueError(f"Young's modulus E must be positive, got {E}")
    if not np.isfinite(h) or h <= 0.0:
        raise ValueError(f"thickness h must be positive, got {h}")
    if not np.isfinite(nu) or not (0.0 <= nu < 0.5):
        raise ValueError(f"Poisson's ratio nu must be in [0, 0.5), got {nu}")
    return E * h ** 3 / (12.0 * (1.0 - nu ** 2))


def hermite_basis(u) -> np.ndarray:
    """Cubic Hermite basis at u: columns H00, H10, H01, H11 (shape (n, 4))."""
    u = np.asarray(u, dtype=np.float64)
    u2 = u * u
    u3 = u2 * u
    return np.stack(
        [2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u, -2 * u3 + 3 * u2, u3 - u2], axis=-1
    )


def green(u, s) -> np.ndarray:
    """Green's function G(u, s) of D C'''' = F with C = C' = 0 at both ends."""
    u, s = np.broadcast_arrays(np.asarray(u, float), np.asarray(s, float))
    lo = np.minimum(u, s)
    hi = np.maximum(u, s)
    return lo ** 2 * (1 - hi) ** 2 * (3 * hi - lo - 2 * lo * hi) / 6.0


def spline_second_derivatives(nodes) -> np.ndarray:
    """Matrix S with M = S @ y: second derivatives of the not-a-knot cubic spline
    through values y at `nodes` (a parabola for three nodes, a line for two)."""
    x = np.asarray(nodes, float)
    n = x.size
    S = np.zeros((n, n))
    if n <= 2:
        return S
    h = np.diff(x)
    A = np.zeros((n, n))
    Y = np.zeros((n, n))
    for i in range(1, n - 1):
        A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
        Y[i, i - 1], Y[i, i], Y[i, i + 1] = 6 / h[i - 1], -6 / h[i - 1] - 6 / h[i], 6 / h[i]
    if n == 3:
        A[0, :2] = 1, -1
        A[2, 1:] = 1, -1
    else:
        A[0, :3] = h[1], -(h[0] + h[1]), h[0]
        A[-1, -3:] = h[-1], -(h[-2] + h[-1]), h[-2]
    return np.linalg.solve(A, Y)


def load_matrix(u_eval, nodes, basis: str = "spline") -> np.ndarray:
    """A[e, k] = integral_0^1 G(u_e, s) psi_k(s) ds for the load basis psi_k on `nodes`.

    The load between nodes is the not-a-knot cubic spline through the nodal values
    (basis="spline", fourth-order accurate) or the piecewise-linear hat interpolant
    (basis="hat").  `nodes` must increase strictly from 0 to 1.  The deflection of
    a load with nodal values F_k is (1/D) * A @ F, exactly.
    """
    u = np.asarray(u_eval, dtype=np.float64).reshape(-1)
    x = np.asarray(nodes, dtype=np.float64).reshape(-1)
    if x.size < 2 or abs(x[0]) > 1e-12 or abs(x[-1] - 1.0) > 1e-12 or np.any(np.diff(x) <= 0):
        raise ValueError("nodes must increase strictly from 0 to 1")
    if basis not in ("spline", "hat"):
        raise ValueError(f"unknown load basis {basis!r}")
    a = x[:-1][None, :]  # (1, n_elem)
    b = x[1:][None, :]
    h = b - a
    ue = u[:, None]
    split = np.clip(ue, a, b)  # G is smooth on [a, split] and [split, b]
    A = np.zeros((u.size, x.size))
    C = np.zeros((u.size, x.size))  # moments of the spline's cubic correction terms
    for lo, hi in ((a, split), (split, b)):
        lo = np.broadcast_to(lo, split.shape)
        length = np.broadcast_to(hi, split.shape) - lo
        for xq, wq in zip(_GL_X, _GL_W):
            s = lo + xq * length
            g = green(ue, s) * (wq * length)
            t = (s - a) / h
            A[:, :-1] += g * (1.0 - t)
            A[:, 1:] += g * t
            if basis == "spline":
                C[:, :-1] += g * (h * h / 6.0) * ((1 - t) ** 3 - (1 - t))
                C[:, 1:] += g * (h * h / 6.0) * (t ** 3 - t)
    if basis == "spline":
        A = A + C @ spline_second_derivatives(x)
    return A


def solve(u_eval, nodes, forces, B0, D0, B1, D1, D: float, basis: str = "spline") -> np.ndarray:
    """Evaluate the solution curves at `u_eval`.

    forces: (n_nodes, ...) nodal loads; B0, D0, B1, D1: (...) boundary data.
    Trailing dimensions are any bundle of curves and coordinates.
    Returns (n_eval, ...).
    """
    if not np.isfinite(D) or D <= 0:
        raise ValueError(f"flexural rigidity D must be positive, got {D}")
    H = hermite_basis(u_eval)
    forces = np.asarray(forces, float)
    tail = forces.shape[1:]
    bc = np.stack([np.broadcast_to(np.asarray(v, float), tail) for v in (B0, D0, B1, D1)])
    A = load_matrix(u_eval, nodes, basis)
    out = H @ bc.reshape(4, -1) + (A @ forces.reshape(forces.shape[0], -1)) / D
    return out.reshape((H.shape[0],) + tail)


def point_load_deflection(u_eval, a: float, P, D: float) -> np.ndarray:
    """Deflection of a clamped beam under a point load P at u = a: P G(u, a) / D."""
    return np.multiply.outer(green(u_eval, a), np.asarray(P, float)) / D


def spare_end_rule(nodes) -> np.ndarray:
    """Matrix E with F = E @ F_interior for the two spare end forces.

    The interior equations fix the forces at the interior nodes only; the end
    forces are extrapolated linearly (in u) from the two nearest interior
    nodes, or copied from the single interior node of a three-node curve.
    Shape (n_nodes, n_nodes - 2).
    """
    x = np.asarray(nodes, float)
    n = x.size
    m = n - 2
    E = np.zeros((n, m))
    if m <= 0:
        return E
    E[1:-1] = np.eye(m)
    if m == 1:
        E[0, 0] = E[-1, 0] = 1.0
        return E
    t0 = (x[0] - x[1]) / (x[2] - x[1])
    E[0, 0], E[0, 1] = 1.0 - t0, t0
    t1 = (x[-1] - x[-2]) / (x[-3] - x[-2])
    E[-1, -1], E[-1, -2] = 1.0 - t1, t1
    return E


def inverse_matrix(nodes) -> np.ndarray:
    """Rest-force inversion: matrix K (n_nodes, n_nodes - 2) with

        F = D * K @ (P_interior - Hermite_interior)

    so that the solution passes through the given interior node positions.
    """
    x = np.asarray(nodes, float)
    if x.size <= 2:
        return np.zeros((x.size, 0))
    E = spare_end_rule(x)
    A_int = load_matrix(x[1:-1], x)
    return E @ np.linalg.inv(A_int @ E)


def rest_force(nodes, P, B0, D0, B1, D1, D: float) -> np.ndarray:
    """Nodal forces for which the solution passes through P at the nodes.

    P: (n_nodes, ...) positions at the nodes (ends must equal B0, B1).
    """
    x = np.asarray(nodes, float)
    P = np.asarray(P, float)
    tail = P.shape[1:]
    if x.size <= 2:
        return np.zeros_like(P)
    H = hermite_basis(x[1:-1])
    bc = np.stack([np.broadcast_to(np.asarray(v, float), tail) for v in (B0, D0, B1, D1)])
    resid = P[1:-1].reshape(x.size - 2, -1) - H @ bc.reshape(4, -1)
    return (D * inverse_matrix(x) @ resid).reshape(P.shape)
