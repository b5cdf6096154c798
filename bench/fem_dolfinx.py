"""The bench FEM's bend solved again by FEniCSx (DOLFINx), an established FEM code: the same
mesh, material, bone cores and load steps, assembled and solved by DOLFINx's own forms and
PETSc's Newton (SNES), without contact.  A bench and test dependency only:

    pip install dolfinx-solver-real     (Python 3.12 or newer)

The wheel's MPI library sits in the environment's lib/; it is loaded here before DOLFINx, so
no LD_LIBRARY_PATH is needed.
"""
from __future__ import annotations

import ctypes
import sys
from pathlib import Path

import numpy as np


def available() -> bool:
    try:
        _import()
        return True
    except Exception:  # noqa: BLE001 - any failure to load means "not installed here"
        return False


def _import():
    for lib in sorted(Path(sys.prefix, "lib").glob("libmpi.so.*")):
        ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        break
    import dolfinx  # noqa: F401
    import dolfinx.fem.petsc  # noqa: F401
    import ufl  # noqa: F401
    from mpi4py import MPI  # noqa: F401
    return dolfinx


def bend(model, pose_at, angles, joint_bone: int, step_deg=5.0, order=2, log=None):
    """The equilibria of `model` (bench/fem.py's LimbModel; its linear mesh is what DOLFINx
    gets, and it makes its own mid-edge nodes when order is 2) at the bend angles `angles`,
    by load steps of at most `step_deg`.  Returns the positions of model.mesh's nodes at each
    angle, read from DOLFINx's degrees of freedom by their coordinates."""
    _import()
    import basix.ufl
    import dolfinx
    import dolfinx.fem.petsc
    import ufl
    from mpi4py import MPI
    from scipy.spatial import cKDTree

    mesh_, solid = model.mesh, model.solid
    nv = len(mesh_.X) - (0 if mesh_.edges is None else len(mesh_.edges))
    X = mesh_.X
    tets = solid.tets[:, :4]
    el = basix.ufl.element("Lagrange", "tetrahedron", 1, shape=(3,))
    domain = dolfinx.mesh.create_mesh(MPI.COMM_SELF, tets.astype(np.int64), el, X[:nv].copy())
    V = dolfinx.fem.functionspace(domain, ("Lagrange", order, (3,)))
    xd = V.tabulate_dof_coordinates()                     # (dof nodes, 3)
    dist, node = cKDTree(X).query(xd)
    if dist.max() > 1e-9 * np.ptp(X):
        raise ValueError("DOLFINx's nodes are not the bench mesh's nodes")
    if len(np.unique(node)) != len(X):
        raise ValueError(f"DOLFINx has {len(xd)} nodes of {len(X)}")
    bs = 3

    u = dolfinx.fem.Function(V)
    g = dolfinx.fem.Function(V)
    core = model.core_bone >= 0
    core_dofs = np.flatnonzero(core[node]).astype(np.int32)
    bc = dolfinx.fem.dirichletbc(g, core_dofs)  # block (node) numbers of the blocked space

    mu, lam = solid.mu, solid.lam
    d = len(u)
    I = ufl.Identity(d)
    F = ufl.variable(I + ufl.grad(u))
    J = ufl.det(F)
    psi = mu / 2 * (ufl.tr(F.T * F) - 3) - mu * ufl.ln(J) + lam / 2 * ufl.ln(J) ** 2
    dx = ufl.Measure("dx", domain=domain, metadata={"quadrature_degree": 2 * (order - 1)})
    Pi = psi * dx
    v = ufl.TestFunction(V)
    du = ufl.TrialFunction(V)
    R = ufl.derivative(Pi, u, v)
    K = ufl.derivative(R, u, du)
    problem = dolfinx.fem.petsc.NonlinearProblem(
        R, u, bcs=[bc], J=K, petsc_options_prefix="odeskin_bench_",
        petsc_options={"snes_type": "newtonls", "snes_linesearch_type": "bt",
                       "snes_rtol": 1e-12, "snes_atol": 1e-11 * mu * solid.h ** 2,
                       "snes_stol": 0.0, "snes_max_it": 60,
                       "ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"})

    def set_positions(f, pos):
        arr = f.x.array.reshape(-1, bs)
        arr[:] = (pos - X)[node]
        f.x.scatter_forward()

    import fem
    state = [X.copy()]
    done = 0.0
    out = []
    for target in angles:
        for a1, Mt, guess, xf in fem.load_steps(model, pose_at, joint_bone, state, done, target, step_deg):
            guess[core] = xf[core]
            set_positions(u, guess)
            set_positions(g, np.where(core[:, None], xf, X))
            problem.solve()
            reason = problem.solver.getConvergedReason()
            its = problem.solver.getIterationNumber()
            if reason <= 0:
                raise RuntimeError(f"DOLFINx's Newton did not converge at {a1:.1f} degrees (reason {reason})")
            if log:
                log(f"    DOLFINx {a1:6.1f} deg: {its} Newton iterations")
            arr = u.x.array.reshape(-1, bs)
            x = X.copy()
            x[node] = X[node] + arr
            state[0] = x
        done = target
        out.append(state[0].copy())
    return out

