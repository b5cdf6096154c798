"""A physical reference for the joint: the limb as a solid FEM around rigid bones.

    python bench/bench_physics.py [--out bench/results] [--quick]

A quasi-static, compressible neo-Hookean solid (Poisson 0.45; bench/fem.py) of the two-bone
bench limb and of the three sample joints, meshed inside their skin rings (each ring vertex a
surface node), with rigid bone cores (the inner quarter of the radius, stopping one local
radius short of each joint) moved by the bones, and frictionless contact across the plane
that bisects the bent joint (a penalty on each node near the joint; say which side it is on
at rest).  Bent to 30, 60, 90 and 120 degrees by load steps of 5 degrees, Newton to a force
residual below 1e-8 mu h^2 per degree of freedom.

Checks printed before the results: a patch test (affine boundary -> affine interior), uniaxial
stretch against the closed form, a rigid motion of every core costs no energy, convergence of
the 90 degree bend under mesh refinement, and the spread between Poisson 0.45 and 0.3.
The bent surfaces are cached in bench/results/fem/*.npz for bench_quality.py.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fem  # noqa: E402
from common import ROOT, limbs, markdown, sample_limb, surface_rms  # noqa: E402

ANGLES = (30, 60, 90, 120)
LIMB = dict(lengths=(1.0, 1.0), radius=0.15, bulge=0.3)


def log(msg):
    print(msg, flush=True)


# ------------------------------------------------------------------ checks
def patch_test():
    rings, *_ = limbs.tube([0.4], n_rings=5, n_points=16, radius=0.15)
    m = fem.limb_mesh(rings)
    S = fem.Solid(m.X, m.tets)
    F = np.array([[1.1, 0.05, 0.0], [0.0, 0.95, 0.1], [0.02, 0.0, 1.05]])
    exact = m.X @ F.T + [0.01, -0.02, 0.03]
    boundary = np.zeros(len(m.X), bool)
    boundary[m.surface.ravel()] = True
    boundary[m.row == 0] = boundary[m.row == m.row.max()] = True
    x, rep = fem.solve(S, m.X.copy(), boundary, exact[boundary])
    return float(np.abs(x - exact).max()), rep


def uniaxial_test(stretch=1.3, poisson=0.45):
    """Ends slide on their planes (z held), one node pinned: the lateral stretch against the
    closed form mu (l - 1/l) + lam ln(J) / l = 0, J = stretch l^2."""
    rings, *_ = limbs.tube([0.6], n_rings=7, n_points=16, radius=0.15)
    m = fem.limb_mesh(rings)
    S = fem.Solid(m.X, m.tets, poisson)
    fixed = np.zeros((len(m.X), 3), bool)
    ends = (m.row == 0) | (m.row == m.row.max())
    fixed[ends, 2] = True
    centre = np.flatnonzero(ends & (m.level == 0))
    fixed[centre, :2] = True
    target = m.X.copy()
    target[:, 2] *= stretch
    x = m.X.copy()
    x[:, 2] *= stretch
    x, rep = fem.solve(S, x, fixed, target)
    mu, lam = S.mu, S.lam
    lo, hi = 0.5, 1.0
    for _ in range(200):
        l = 0.5 * (lo + hi)
        g = mu * (l - 1 / l) + lam * np.log(stretch * l * l) / l
        lo, hi = (l, hi) if g < 0 else (lo, l)
    r = np.linalg.norm(x[:, :2], axis=1) / np.maximum(np.linalg.norm(m.X[:, :2], axis=1), 1e-12)
    got = float(np.median(r[m.level > 0]))
    return got, l, rep


def rigid_test(model):
    from odeskin.core import transforms as tf
    R = tf.exp_rotation(np.array([0.3, -0.5, 0.2]))
    x = model.mesh.X @ R.T + [0.1, 0.2, -0.3]
    g, _ = model.solid.gradient_hessian(x, hessian=False)
    return model.solid.energy(x), float(np.abs(g).max())


# ------------------------------------------------------------------ cases
def bench_limb(n_points=32, n_rings=65, poisson=0.45):
    rings, heads, tails, mats = limbs.tube(list(LIMB["lengths"]), n_rings=n_rings, n_points=n_points,
                                           radius=LIMB["radius"], bulge=LIMB["bulge"])

    def pose_at(deg):
        return limbs.bend_pose(mats, heads, [0.0, np.radians(deg)]) @ np.linalg.inv(mats)

    return dict(name="limb", label="two-bone limb", rings=rings, heads=heads, tails=tails,
                bone=1, pose_at=pose_at, poisson=poisson)


def sample_case(name):
    """A sample's rest rings and bones, read from its blend; the joint bent in Blender."""
    import bpy
    from odeskin import live
    limb = sample_limb(name)
    arm, names, bone, sign = limb["arm"], limb["names"], limb["bone"], limb["sign"]
    skin = next(o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound
                and o.odeskin.curve == limb["curve"])
    rig = live.evaluator(skin).rig
    rest = np.array(rig.rest_pose)

    def pose_at(deg):
        import math
        for n in names:
            arm.pose.bones[n].rotation_mode = "XYZ"
            arm.pose.bones[n].rotation_euler = (0.0, 0.0, 0.0)
        arm.pose.bones[names[bone]].rotation_euler = (sign * math.radians(deg), 0.0, 0.0)
        bpy.context.view_layer.update()
        mw = np.array(arm.matrix_world)
        P = np.stack([mw @ np.array(arm.pose.bones[n].matrix) for n in names])
        return P @ np.linalg.inv(rest)

    return dict(name=name, label=limb["label"], rings=np.array(rig.rest_rings), heads=np.array(rig.heads),
                tails=np.array(rig.tails), bone=bone, pose_at=pose_at, poisson=0.45)


def run_case(case, angles=ANGLES, contact=True, order=2, step_deg=5.0, log=None):
    model = fem.limb_model(case["rings"], case["heads"], case["tails"], case["bone"], case["poisson"],
                           order=order)
    h, t = case["heads"], case["tails"]
    da = (t[case["bone"] - 1] - h[case["bone"] - 1])
    db = (t[case["bone"]] - h[case["bone"]])
    t0 = time.perf_counter()
    xs, reps = fem.bend_series(model, case["pose_at"], angles, case["bone"], da / np.linalg.norm(da),
                               db / np.linalg.norm(db), contact=contact, step_deg=step_deg, log=log)
    dt = time.perf_counter() - t0
    surf = np.stack([x[model.mesh.surface] for x in xs])
    return model, surf, reps, dt


SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg")
LEVELS = ((16, 33), (24, 49), (32, 65))  # the bench limb's refinement: points per ring, rings


def level_path(out, M):
    return out / "fem" / "levels" / f"limb_{M}.npz"


def solve_level(out, M, K, order=2):
    """The bench limb at one refinement level, quadratic tetrahedra, with the penalty's
    continuation; cached (the finest level is also the quality tables' reference)."""
    c = bench_limb(n_points=M, n_rings=K)
    log(f"bench limb, {M} points x {K} rings, order {order}")
    m_, surf, reps, dt = run_case(c, order=order, log=log)
    pen = [[(p.kappa, p.change, p.penetration) for p in r.penalty] for r in reps]
    path = level_path(out, M) if order == 2 else out / "fem" / "levels" / f"limb_{M}_p1.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, angles=np.array(ANGLES), surface=surf, rest=c["rings"],
                        residual=np.array([r.residual for r in reps]), time=dt, nodes=len(m_.mesh.X),
                        penalty=np.array(pen, float), order=order)
    log(f"  {len(m_.mesh.X)} nodes, {dt:.0f} s; wrote {path}")
    return path


def solve_and_cache(case, out):
    """Solve a case at ANGLES and cache its surfaces in out/fem/<name>.npz."""
    log(f"{case['label']}")
    m_, surf, reps, dt = run_case(case)
    res = [r.residual for r in reps]
    pen = [r.penetration for r in reps]
    np.savez_compressed(out / "fem" / f"{case['name']}.npz", angles=np.array(ANGLES), surface=surf,
                        rest=case["rings"], residual=np.array(res), poisson=case["poisson"])
    log(f"  {len(m_.mesh.X)} nodes, {len(m_.mesh.tets)} tetrahedra, {dt:.0f} s; residual "
        + " ".join(f"{r:.1e}" for r in res) + f"; deepest contact crossing {1000 * max(pen):.2f} mm")
    case["time"] = dt
    return m_, surf, res, pen


def crosscheck(M=32, K=65, angles=(30, 60)):
    """The bench limb without contact, solved by this module and by DOLFINx (FEniCSx) on the
    same quadratic mesh: the surfaces' RMS and largest distance at each angle, and times."""
    import fem_dolfinx
    c = bench_limb(n_points=M, n_rings=K)
    model = fem.limb_model(c["rings"], c["heads"], c["tails"], 1, c["poisson"], order=2)
    h, t = c["heads"], c["tails"]
    dirs = [(t[b] - h[b]) / np.linalg.norm(t[b] - h[b]) for b in (0, 1)]
    t0 = time.perf_counter()
    ours, _ = fem.bend_series(model, c["pose_at"], angles, 1, *dirs, contact=False, log=log)
    t1 = time.perf_counter()
    theirs = fem_dolfinx.bend(model, c["pose_at"], angles, 1, log=log)
    t2 = time.perf_counter()
    s = model.mesh.surface.ravel()
    rows = []
    for a, x, y in zip(angles, ours, theirs):
        d = np.linalg.norm(x[s] - y[s], axis=1)
        moved = np.linalg.norm(x[s] - model.mesh.X[s], axis=1).max()
        rows.append((a, float(np.sqrt(np.mean(d ** 2))), float(d.max()), float(moved)))
    return dict(rows=rows, nodes=len(model.mesh.X), ours=t1 - t0, theirs=t2 - t1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--quick", action="store_true", help="the checks and the bench limb only")
    ap.add_argument("--samples-only", action="store_true", help="only the sample joints")
    ap.add_argument("--level", type=int, default=0,
                    help="solve and cache one refinement level of the bench limb (16, 24 or 32 points)")
    ap.add_argument("--order", type=int, default=2, help="with --level: 1 for linear tetrahedra")
    args = ap.parse_args(argv)
    out = Path(args.out)
    (out / "fem").mkdir(parents=True, exist_ok=True)
    if args.level:
        solve_level(out, args.level, dict(LEVELS)[args.level], args.order)
        return
    lines = ["# Physical reference (FEM)", "",
             "Made by `python bench/bench_physics.py`: compressible neo-Hookean solid (Poisson 0.45) "
             "around rigid bone cores, frictionless contact across the plane bisecting the joint.", ""]

    if args.samples_only:  # the sample joints' caches only; physics.md is left as it is
        for n in SAMPLES:
            solve_and_cache(sample_case(n), out)
        return
    log("checks")
    err, rep = patch_test()
    log(f"  patch test: interior off the affine field by {err:.1e} m (residual {rep.residual:.1e})")
    got, want, rep = uniaxial_test()
    log(f"  uniaxial stretch 1.3: lateral stretch {got:.6f}, closed form {want:.6f} (residual {rep.residual:.1e})")
    limb = bench_limb()
    model = fem.limb_model(limb["rings"], limb["heads"], limb["tails"], 1)
    E, g = rigid_test(model)
    log(f"  rigid motion of every core: energy {E:.1e}, largest nodal force {g:.1e}")
    rows = [["patch test: interior error, m", f"{err:.1e}"],
            ["uniaxial stretch 1.3: lateral stretch (closed form)", f"{got:.6f} ({want:.6f})"],
            ["rigid motion: energy, largest nodal force", f"{E:.1e}, {g:.1e}"]]

    log("convergence under refinement (bench limb at 90 degrees)")
    levels = {}
    for M, K in ((16, 33), (24, 49), (32, 65)):
        c = bench_limb(n_points=M, n_rings=K)
        m_, surf, reps, dt = run_case(c, angles=(90,))
        levels[M] = surf[0]
        log(f"  {M} points x {K} rings: {len(m_.mesh.X)} nodes, {dt:.0f} s, residual {reps[-1].residual:.1e}")
    d1 = surface_rms(levels[16], levels[32])
    d2 = surface_rms(levels[24], levels[32])
    log(f"  surface distance to the finest: 16 points {1000 * d1:.2f} mm, 24 points {1000 * d2:.2f} mm")
    rows.append(["refinement at 90 deg: distance to the 32-point mesh, 16 / 24 points, mm",
                 f"{1000 * d1:.2f} / {1000 * d2:.2f}"])

    cases = [] if args.samples_only else [lambda: limb]
    if not args.quick:  # each sample read just before its solve (a blend replaces the last)
        cases += [lambda n=n: sample_case(n) for n in SAMPLES]
    table = []
    for make in cases:
        case = make()
        m_, surf, res, pen = solve_and_cache(case, out)
        row = [case["label"], f"{len(m_.mesh.X)}", f"{case['time']:.0f}", f"{max(res):.1e}", f"{1000 * max(pen):.2f}"]
        if case is limb:
            c3 = dict(case, poisson=0.3)
            _, surf3, _, _ = run_case(c3)
            spread = [1000 * surface_rms(a, b) for a, b in zip(surf, surf3)]
            log("  Poisson 0.45 vs 0.3, mm: " + " / ".join(f"{v:.1f}" for v in spread))
            rows.append(["bench limb, Poisson 0.45 vs 0.3 at 30/60/90/120, mm",
                         " / ".join(f"{v:.1f}" for v in spread)])
        table.append(row)
    lines += ["## Checks", "", markdown(["check", "result"], rows), "",
              "## Solves (30, 60, 90, 120 degrees; 5 degree load steps)", "",
              markdown(["case", "nodes", "time, s", "largest residual (force / mu h^2)",
                        "deepest contact crossing, mm"], table), ""]
    (out / "physics.md").write_text("\n".join(lines))
    print("\n".join(lines))
    log(f"wrote {out / 'physics.md'} and {out / 'fem'}/")


if __name__ == "__main__":
    main()
