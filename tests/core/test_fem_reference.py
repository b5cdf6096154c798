"""The physical reference (bench/fem.py) is itself tested: it referees the joint, so its
own errors must be known.  Closed forms (affine patch, uniaxial stretch), consistency of its
forces and tangents with its energy, the penalty's continuation, and a cross-check against
DOLFINx (FEniCSx) when that is installed (a bench dependency)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))
import fem  # noqa: E402
import fem_dolfinx  # noqa: E402

from tests.kit import limbs  # noqa: E402


def _tube_mesh(order, n_rings=5, n_points=16, length=0.4):
    rings, *_ = limbs.tube([length], n_rings=n_rings, n_points=n_points, radius=0.15)
    m = fem.limb_mesh(rings)
    return m.quadratic() if order == 2 else m


def _boundary(m):
    return np.isclose(m.level, 1.0) | np.isclose(m.row, 0) | np.isclose(m.row, m.row.max())


@pytest.mark.parametrize("order", [1, 2])
def test_affine_boundary_gives_the_affine_solid(order):
    """A homogeneous deformation is an equilibrium of any hyperelastic solid: with it on the
    boundary, every interior node (the mid-edge ones too) must follow it."""
    m = _tube_mesh(order)
    S = fem.Solid(m.X, m.tets)
    A = np.array([[1.1, 0.05, 0.0], [0.0, 0.95, 0.1], [0.02, 0.0, 1.05]])
    exact = m.X @ A.T + [0.01, -0.02, 0.03]
    bnd = _boundary(m)
    guess = exact + 1e-4 * np.random.default_rng(1).standard_normal(m.X.shape)
    x, rep = fem.solve(S, guess, bnd, exact[bnd])
    assert (~bnd).sum() > 10
    assert np.abs(x - exact).max() < 1e-9


@pytest.mark.parametrize("order", [1, 2])
def test_forces_and_tangent_are_the_energy_s_derivatives(order):
    m = _tube_mesh(order, n_rings=3, n_points=16)
    S = fem.Solid(m.X, m.tets)
    rng = np.random.default_rng(3)
    x0 = m.X @ np.diag([1.05, 0.97, 1.02]).T + 2e-4 * rng.standard_normal(m.X.shape)
    g, H = S.gradient_hessian(x0)
    d = rng.standard_normal(x0.shape)
    for eps in (1e-7,):
        fd = (S.energy(x0 + eps * d) - S.energy(x0 - eps * d)) / (2 * eps)
        assert fd == pytest.approx(float(g @ d.ravel()), rel=1e-6)
        gp, _ = S.gradient_hessian(x0 + eps * d, hessian=False)
        gm, _ = S.gradient_hessian(x0 - eps * d, hessian=False)
        hd = (gp - gm) / (2 * eps)
        assert np.abs(hd - H @ d.ravel()).max() < 1e-6 * np.abs(hd).max()


def test_uniaxial_stretch_matches_the_closed_form():
    """Ends slide on their planes at stretch 1.3: the free lateral stretch l solves
    mu (l - 1/l) + lam ln(1.3 l^2) / l = 0 (neo-Hookean, compressible)."""
    stretch, poisson = 1.3, 0.45
    m = _tube_mesh(2, n_rings=5, n_points=16, length=0.6)
    S = fem.Solid(m.X, m.tets, poisson)
    fixed = np.zeros((len(m.X), 3), bool)
    ends = np.isclose(m.row, 0) | np.isclose(m.row, m.row.max())
    fixed[ends, 2] = True
    fixed[ends & np.isclose(m.level, 0), :2] = True
    target = m.X.copy()
    target[:, 2] *= stretch
    x, _ = fem.solve(S, target.copy(), fixed, target)
    mu, lam = S.mu, S.lam
    lo, hi = 0.5, 1.0
    for _ in range(100):
        lat = 0.5 * (lo + hi)
        lo, hi = (lat, hi) if mu * (lat - 1 / lat) + lam * np.log(stretch * lat * lat) / lat < 0 else (lo, lat)
    r = np.linalg.norm(x[:, :2], axis=1) / np.maximum(np.linalg.norm(m.X[:, :2], axis=1), 1e-12)
    assert np.median(r[m.level > 0]) == pytest.approx(lat, abs=1e-6)


def _bench_limb(M=16, K=17):
    rings, heads, tails, mats = limbs.tube([1.0, 1.0], n_rings=K, n_points=M, radius=0.15, bulge=0.3)

    def pose_at(deg):
        return limbs.bend_pose(mats, heads, [0.0, np.radians(deg)]) @ np.linalg.inv(mats)

    return rings, heads, tails, pose_at


def test_penalty_is_continued_until_the_surface_stops():
    """At 120 degrees the crease presses on the bisecting plane.  Each tenfold penalty must
    leave a shallower crossing, and the last two penalties' surfaces must agree to 0.1 mm."""
    rings, heads, tails, pose_at = _bench_limb()
    model = fem.limb_model(rings, heads, tails, 1, order=2)
    z = np.array([0.0, 0.0, 1.0])
    xs, reps = fem.bend_series(model, pose_at, [120], 1, z, z, contact=True, step_deg=10.0)
    steps = reps[0].penalty
    assert len(steps) >= 2
    assert steps[0].penetration > 0
    pens = [p.penetration for p in steps]
    assert all(b < a for a, b in zip(pens, pens[1:]))
    assert steps[-1].change < 1e-4
    # the reported surface is the last penalty's: on its side of the plane to the last crossing
    Jp, nrm = fem.bisector(pose_at(120), model.joint, z, z, 1)
    d = model.contact_sigma * ((xs[0][model.contact_nodes] - Jp) @ nrm)
    assert d.max() == pytest.approx(steps[-1].penetration, rel=1e-9, abs=1e-12)


@pytest.mark.skipif(not fem_dolfinx.available(), reason="DOLFINx (dolfinx-solver-real) is not installed")
@pytest.mark.parametrize("order", [1, 2])
def test_dolfinx_solves_the_same_bend(order):
    """FEniCSx assembles the same energy from its own forms and solves with PETSc's Newton:
    the two equilibria of the bent limb, without contact, must be the same to 1e-8 m."""
    rings, heads, tails, pose_at = _bench_limb()
    model = fem.limb_model(rings, heads, tails, 1, order=order)
    z = np.array([0.0, 0.0, 1.0])
    ours, _ = fem.bend_series(model, pose_at, [30], 1, z, z, contact=False, step_deg=10.0)
    theirs = fem_dolfinx.bend(model, pose_at, [30], 1, step_deg=10.0, order=order)
    s = model.mesh.surface.ravel()
    moved = np.linalg.norm(ours[0][s] - model.mesh.X[s], axis=1).max()
    assert moved > 0.05
    assert np.abs(ours[0] - theirs[0]).max() < 1e-8


def test_a_load_step_newton_cannot_finish_is_taken_again_in_halves():
    """One 60 degree step is too long for a few Newton iterations.  Without halving the series
    stops there (a state out of equilibrium is not a reference); with it the step is retaken
    from its start as shorter ones, and the limb reaches the equilibrium that 5 degree steps
    reach (an elastic solid without contact has one here, whatever the path)."""
    rings, heads, tails, pose_at = _bench_limb(M=16, K=9)
    model = fem.limb_model(rings, heads, tails, 1, order=1)
    z = np.array([0.0, 0.0, 1.0])
    seen = []
    with pytest.raises(RuntimeError, match="did not converge"):
        fem.bend_series(model, pose_at, [30, 60], 1, z, z, contact=False, step_deg=60.0, max_iter=4,
                        halvings=0, on_angle=lambda xs, rs: seen.append(len(xs)))
    assert seen == [1]  # 30 degrees reached and kept; it stopped on the way to 60
    seen.clear()
    log = []
    halved, reps = fem.bend_series(model, pose_at, [30, 60], 1, z, z, contact=False, step_deg=60.0,
                                   max_iter=4, halvings=6, log=log.append,
                                   on_angle=lambda xs, rs: seen.append(len(xs)))
    assert all(r.residual <= 1e-8 for r in reps)
    assert any("not converged" in line for line in log)
    assert seen == [1, 2]  # progress after each angle
    fine, _ = fem.bend_series(model, pose_at, [60], 1, z, z, contact=False, step_deg=5.0)
    assert np.abs(halved[1] - fine[0]).max() < 1e-6
