"""Accuracy of odeskin.core against closed forms and scipy's solve_bvp (no Blender).

    python bench/bench_accuracy.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.integrate import solve_bvp

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from odeskin.core import Evaluator, Rig, beam, transforms as tf  # noqa: E402
from tests.kit import limbs  # noqa: E402

U = np.linspace(0, 1, 201)


def bvp(load, bc, D):
    B0, D0, B1, D1 = bc
    sol = solve_bvp(lambda x, y: np.vstack([y[1], y[2], y[3], load(x) / D]),
                    lambda a, b: np.array([a[0] - B0, a[1] - D0, b[0] - B1, b[1] - D1]),
                    np.linspace(0, 1, 50), np.zeros((4, 50)), tol=1e-10, max_nodes=100000)
    return sol.sol(U)[0]


def main():
    rows = []
    D, F = 2.5, -7.0
    C = beam.solve(U, np.linspace(0, 1, 9), np.full(9, F), 0, 0, 0, 0, D)
    exact = F * U ** 2 * (1 - U) ** 2 / (24 * D)
    rows.append(("uniform load vs u^2 (1-u)^2 F / (24 D)", f"{np.abs(C - exact).max() / np.abs(exact).max():.1e}"))
    from numpy.polynomial import Polynomial as Poly
    load = Poly([3.0, -20.0, 45.0, -28.0])
    q = (load / D).integ(4)
    exact = q(U) - beam.hermite_basis(U) @ np.array([q(0), q.deriv()(0), q(1), q.deriv()(1)])
    C = beam.solve(U, np.linspace(0, 1, 5), load(np.linspace(0, 1, 5)), 0, 0, 0, 0, D)
    rows.append(("cubic load, 5 nodes vs its closed form (degree 7)",
                 f"{np.abs(C - exact).max() / np.abs(exact).max():.1e}"))
    a, P = 0.3, 2.0
    want = P * a ** 3 * (1 - a) ** 3 / (3 * D)
    for n in (11, 41, 161):  # a hat of area P narrowing onto u = a, through the solver
        nodes = np.linspace(0, 1, n)
        F = np.zeros(n)
        F[int(round(a * (n - 1)))] = P / nodes[1]
        under = beam.solve(np.array([a]), nodes, F, 0, 0, 0, 0, D, basis="hat")[0]
        rows.append((f"point load as a hat on {n} nodes, deflection under it vs P a^3 b^3 / (3 D)",
                     f"{abs(under - want) / want:.1e}"))
    bc = (0.3, -1.0, 1.2, 2.0)
    H = beam.hermite_basis(U) @ np.array(bc)
    for name, load in (("40 sin(3 pi u) + 5", lambda x: 40 * np.sin(3 * np.pi * x) + 5),
                       ("12 exp(2u) - 30 cos(pi u)", lambda x: 12 * np.exp(2 * x) - 30 * np.cos(np.pi * x))):
        ref = bvp(load, bc, 0.8)
        for n in (17, 33, 65):
            nodes = np.linspace(0, 1, n)
            Cn = beam.solve(U, nodes, load(nodes), *bc, D=0.8)
            rows.append((f"load {name}, {n} nodes vs solve_bvp", f"{np.abs(Cn - ref).max() / np.abs(ref - H).max():.1e}"))
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=17, n_points=24, radius=0.15, bulge=0.35)
    for form in ("JOINT_FRAME", "PLAIN"):
        rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
        ev = Evaluator(rig, 4)
        rr = ev.sampling.ring_rows
        rows.append((f"{form.lower()}: rest pose vs rest rings (share of size)",
                     f"{np.abs(ev.evaluate(m)[rr] - rings).max() / rig.size:.1e}"))
        rng = np.random.default_rng(0)
        worst = 0.0
        for _ in range(50):
            G = np.eye(4)
            G[:3, :3] = tf.exp_rotation(rng.uniform(-3, 3, 3))
            G[:3, 3] = rng.uniform(-3, 3, 3)
            p = limbs.bend_pose(m, h, [0, rng.uniform(-2, 2)])
            worst = max(worst, np.abs(tf.apply(G, ev.evaluate(p)) - ev.evaluate(G @ p)).max() / rig.size)
        rows.append((f"{form.lower()}: rigid motion of all bones, worst of 50 (share of size)", f"{worst:.1e}"))
        for model, theta in (("INTERPOLATION", 1.4), ("EXTRAPOLATION", 0.35)):
            r2 = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
            pose = limbs.bend_pose(m, h, [0, theta])
            target = Evaluator(r2, 1).evaluate(pose)
            z = target[..., 2]
            target = target + (target - target.mean(1, keepdims=True)) * (0.2 * np.exp(-((z - 1) / 0.2) ** 2))[..., None]
            r2.set_pose_shape(target, pose, model)
            e2 = Evaluator(r2, 4)
            what = "final" if model == "INTERPOLATION" else "adjacent"
            rows.append((f"{form.lower()}: {model.lower()} at theta_{what[0]} vs the {what} shape (share of size)",
                         f"{np.abs(e2.evaluate(pose)[rr] - target).max() / r2.size:.1e}"))
    print("| check | relative error |\n| --- | --- |")
    for r in rows:
        print(f"| {r[0]} | {r[1]} |")


if __name__ == "__main__":
    main()
