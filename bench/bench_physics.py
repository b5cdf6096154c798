"""A physical reference for the joint: the limb as a solid FEM around rigid bones.

    python bench/bench_physics.py [--out bench/results] [--fresh | --no-solve]
    python bench/bench_physics.py --level 16|24|32 | --hock-level 16|24 | --case NAME | --crosscheck

A quasi-static, compressible neo-Hookean solid (Poisson 0.45; bench/fem.py) of quadratic
tetrahedra, of the two-bone bench limb, the three sample joints and the MakeHuman elbow and
knee, meshed inside their skin rings (each ring vertex a surface node), with rigid bone cores
(a quarter of the ring, from one local radius off each joint) moved by the bones, and
frictionless contact across the plane that bisects the bent joint, its penalty continued to
its limit.  Bent to 30, 60, 90 and 120 degrees by load steps of 5 degrees, Newton to a force
residual below 1e-8 mu h^2 per degree of freedom.

Printed: the checks (patch tests, uniaxial stretch against the closed form, a rigid motion
costs no energy), the refinement of the bench limb and the hock, the penalty's continuation,
the cross-check against DOLFINx, and the solves.  Each solve is cached in
bench/results/fem/ (the quality tables read the *.npz there); the single-solve options
solve one and stop, --no-solve makes the tables from what is cached.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fem  # noqa: E402
from common import (HUMAN_JOINTS, ROOT, human_limb, limbs, markdown, sample_limb, smooth_grid,  # noqa: E402
                    surface_rms)

ANGLES = (30, 60, 90, 120)
SCULPT_ANGLES = tuple(range(30, 121, 10))  # the bench limb's finest level: every 10 degrees
LIMB = dict(lengths=(1.0, 1.0), radius=0.15, bulge=0.3)


def log(msg):
    print(msg, flush=True)


# ------------------------------------------------------------------ checks
def patch_test(order=2):
    rings, *_ = limbs.tube([0.4], n_rings=5, n_points=16, radius=0.15)
    m = fem.limb_mesh(rings)
    m = m.quadratic() if order == 2 else m
    S = fem.Solid(m.X, m.tets)
    F = np.array([[1.1, 0.05, 0.0], [0.0, 0.95, 0.1], [0.02, 0.0, 1.05]])
    exact = m.X @ F.T + [0.01, -0.02, 0.03]
    boundary = np.isclose(m.level, 1.0) | np.isclose(m.row, 0) | np.isclose(m.row, m.row.max())
    guess = exact + 1e-4 * np.random.default_rng(1).standard_normal(m.X.shape)
    x, rep = fem.solve(S, guess, boundary, exact[boundary])
    return float(np.abs(x - exact).max()), rep


def uniaxial_test(stretch=1.3, poisson=0.45, order=2):
    """Ends slide on their planes (z held), one node pinned: the lateral stretch against the
    closed form mu (l - 1/l) + lam ln(J) / l = 0, J = stretch l^2."""
    rings, *_ = limbs.tube([0.6], n_rings=7, n_points=16, radius=0.15)
    m = fem.limb_mesh(rings)
    m = m.quadratic() if order == 2 else m
    S = fem.Solid(m.X, m.tets, poisson)
    fixed = np.zeros((len(m.X), 3), bool)
    ends = np.isclose(m.row, 0) | np.isclose(m.row, m.row.max())
    fixed[ends, 2] = True
    fixed[ends & np.isclose(m.level, 0), :2] = True
    target = m.X.copy()
    target[:, 2] *= stretch
    x, rep = fem.solve(S, target.copy(), fixed, target)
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
    """The bench limb's rings (limbs.tube's), with a ring added where each side's core starts,
    one joint radius from the joint (so every refinement level has the same cores), and the
    rows that hold a core; `uniform` marks the tube's own rows."""
    rings, heads, tails, mats = limbs.tube(list(LIMB["lengths"]), n_rings=n_rings, n_points=n_points,
                                           radius=LIMB["radius"], bulge=LIMB["bulge"])
    sj, gap = LIMB["lengths"][0], LIMB["radius"]  # the joint's radius: the bulges vanish there
    z0 = rings[:, 0, 2]
    z = np.unique(np.concatenate([z0, [sj - gap, sj + gap]]))
    total = float(sum(LIMB["lengths"]))
    # limbs.tube's rings at every z: a radius for each, the bulge of each bone added
    ang = 2 * np.pi * np.arange(n_points) / n_points
    r = np.full(len(z), LIMB["radius"])
    ends = np.concatenate([[0.0], np.cumsum(LIMB["lengths"])])
    for a, b in zip(ends[:-1], ends[1:]):
        r = r + LIMB["bulge"] * LIMB["radius"] * np.sin(np.pi * np.clip((z - a) / (b - a), 0, 1)) ** 2
    rings = np.stack([r[:, None] * np.cos(ang), r[:, None] * np.sin(ang),
                      np.broadcast_to(z[:, None], (len(z), n_points))], axis=-1)
    assert abs(z[-1] - total) < 1e-12

    def pose_at(deg):
        return limbs.bend_pose(mats, heads, [0.0, np.radians(deg)]) @ np.linalg.inv(mats)

    uniform = np.isin(np.round(z, 12), np.round(z0, 12))
    return dict(name="limb", label="two-bone limb", rings=rings, heads=heads, tails=tails,
                bone=1, pose_at=pose_at, poisson=poisson, core_rows=np.abs(z - sj) >= gap * (1 - 1e-9),
                uniform=uniform, rows=z)


def sample_case(name):
    """A sample's rest rings and bones, read from its blend; the joint bent in Blender."""
    import bpy
    from odeskin import live
    limb = human_limb(name) if name in HUMAN_JOINTS else sample_limb(name)
    arm, names, bone, sign = limb["arm"], limb["names"], limb["bone"], limb["sign"]
    skin = next(o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound
                and o.odeskin.curve == limb["curve"])
    rig = live.evaluator(skin).rig
    rest = np.array(rig.rest_pose)

    if "turn" in limb:
        # the load path in turns from rest, linear between the rest (turn 0 at the bones' rest
        # angle) and each measured angle's turn: a joint bent at rest out of the plane it bends
        # in passes its least angle on the way, where an angle does not name one pose
        knots = sorted([(limb["rest_deg"], 0.0)] + [(a, limb["turn_for"](a)) for a in SCULPT_ANGLES + ANGLES])
        ka, kt = np.array(knots).T

    def pose_at(deg):
        import math
        if "turn" in limb:
            limb["turn"](float(np.interp(deg, ka, kt)))
        elif "pose" in limb:
            limb["pose"](deg)
        else:
            for n in names:
                arm.pose.bones[n].rotation_mode = "XYZ"
                arm.pose.bones[n].rotation_euler = (0.0, 0.0, 0.0)
            arm.pose.bones[names[bone]].rotation_euler = (sign * math.radians(deg), 0.0, 0.0)
            bpy.context.view_layer.update()
        mw = np.array(arm.matrix_world)
        P = np.stack([mw @ np.array(arm.pose.bones[n].matrix) for n in names])
        return P @ np.linalg.inv(rest)

    return dict(name=name, label=limb["label"], rings=np.array(rig.rest_rings), heads=np.array(rig.heads),
                tails=np.array(rig.tails), bone=bone, pose_at=pose_at, poisson=0.45,
                rest_deg=limb.get("rest_deg", 0.0))


def run_case(case, angles=ANGLES, contact=True, order=2, step_deg=5.0, log=None, on_angle=None):
    model = fem.limb_model(case["rings"], case["heads"], case["tails"], case["bone"], case["poisson"],
                           order=order, core_rows=case.get("core_rows"))
    h, t = case["heads"], case["tails"]
    da = (t[case["bone"] - 1] - h[case["bone"] - 1])
    db = (t[case["bone"]] - h[case["bone"]])
    t0 = time.perf_counter()
    xs, reps = fem.bend_series(model, case["pose_at"], angles, case["bone"], da / np.linalg.norm(da),
                               db / np.linalg.norm(db), contact=contact, step_deg=step_deg, log=log,
                               start=case.get("rest_deg", 0.0),
                               on_angle=None if on_angle is None else
                               (lambda xs, reps: on_angle(model, np.stack([x[model.mesh.surface] for x in xs]),
                                                          reps, time.perf_counter() - t0)))
    dt = time.perf_counter() - t0
    surf = np.stack([x[model.mesh.surface] for x in xs])
    return model, surf, reps, dt


SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg", "human_elbow", "human_knee")
LEVELS = ((16, 33), (24, 49), (32, 65))  # the bench limb's refinement: points per ring, rings


def common_difference(a, b):
    """RMS and largest distance, m, between two levels' posed surfaces at the vertices they
    share: each level is (surface (K, M, 3), row parameters (K,), point parameters (M,)), a
    vertex shared when both parameters agree (no interpolation, which would add its own error)."""
    (sa, ra, pa), (sb, rb, pb) = a, b
    rows = [(i, j) for i, r in enumerate(ra) for j, s in enumerate(rb) if abs(r - s) < 1e-9]
    pts = [(i, j) for i, p in enumerate(pa) for j, q in enumerate(pb) if abs(p - q) < 1e-9]
    ia, ib = np.array(rows).T
    ja, jb = np.array(pts).T
    d = np.linalg.norm(sa[ia][:, ja] - sb[ib][:, jb], axis=-1)
    return float(np.sqrt(np.mean(d ** 2))), float(d.max()), d.size


HOCK_JOINT_ROWS = 6  # the finer hock level halves the ring spacing this many rows each side of the joint


def hock_level(case, M, joint_rows=False):
    """The hock's rings at a coarser level: 16 points (every other point, every other ring
    and the last), or 24 points (periodic cubic through each ring, every ring); or, with
    `joint_rows`, the sample's 32 points with a ring inserted halfway between each two within
    HOCK_JOINT_ROWS rows of the bent joint (a cubic along each line of the skin): there the
    flesh folds, over the five rows that have no core.  Returns the rings and their row and
    point parameters (row index and fraction round the original), and the rows' cores."""
    from scipy.interpolate import CubicSpline
    rings = np.asarray(case["rings"], float)
    K, M0 = rings.shape[:2]
    core = fem.default_core_rows(rings, case["heads"])  # the sample's own cores, kept at every level
    if joint_rows:
        j = fem._limb_line(rings, case["heads"])[3][case["bone"] - 1]  # the bent joint's row
        half = np.arange(max(j - HOCK_JOINT_ROWS, 0), min(j + HOCK_JOINT_ROWS, K - 1)) + 0.5
        rows = np.sort(np.concatenate([np.arange(K, dtype=float), half]))
        out = CubicSpline(np.arange(K, dtype=float), rings, axis=0)(rows)
        out[rows == np.round(rows)] = rings  # the sample's own rings, exactly
        lo, hi = np.floor(rows).astype(int), np.ceil(rows).astype(int)
        return out, rows, np.arange(M0) / M0, core[lo] & core[hi]
    if M == M0:
        return rings, np.arange(K, dtype=float), np.arange(M0) / M0, core
    if M == M0 // 2:  # every other ring, and the last, the joints' rings and where the cores start
        edge = np.flatnonzero(np.diff(core.astype(int)) != 0)
        joint = fem._limb_line(rings, case["heads"])[3]
        rows = np.unique(np.concatenate([np.arange(0, K, 2), [K - 1], edge, edge + 1, joint]))
        return rings[rows][:, ::2], rows.astype(float), np.arange(0, M0, 2) / M0, core[rows]
    q = np.arange(M0 + 1) / M0
    cs = CubicSpline(q, np.concatenate([rings, rings[:, :1]], axis=1), axis=1, bc_type="periodic")
    p = np.arange(M) / M
    return cs(p), np.arange(K, dtype=float), p, core


def penalty_log(reports, width=6):
    """(angles, width, 3): kappa / (mu h), surface change (m), deepest crossing (m) of each
    penalty the continuation tried, NaN past the last."""
    pen = np.full((len(reports), width, 3), np.nan)
    for i, r in enumerate(reports):
        for j, p in enumerate(r.penalty[:width]):
            pen[i, j] = (p.kappa, p.change, p.penetration)
    return pen


def level_path(out, M):
    return out / "fem" / "levels" / f"limb_{M}.npz"


def solve_level(out, M, K, order=2):
    """The bench limb at one refinement level, quadratic tetrahedra, with the penalty's
    continuation; cached (the finest level is also the quality tables' reference)."""
    c = bench_limb(n_points=M, n_rings=K)
    log(f"bench limb, {M} points x {K} rings, order {order}")
    angles = SCULPT_ANGLES if (M, K) == LEVELS[-1] and order == 2 else ANGLES
    m_, surf, reps, dt = run_case(c, angles=angles, order=order, log=log)
    pen = penalty_log(reps)
    path = level_path(out, M) if order == 2 else out / "fem" / "levels" / f"limb_{M}_p1.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, angles=np.array(angles), surface=surf, rest=c["rings"], rows=c["rows"],
                        uniform=c["uniform"],
                        residual=np.array([r.residual for r in reps]), time=dt, nodes=len(m_.mesh.X),
                        penalty=pen, order=order)
    log(f"  {len(m_.mesh.X)} nodes, {dt:.0f} s; wrote {path}")
    return path


def solve_and_cache(case, out):
    """Solve a case at ANGLES and cache its surfaces in out/fem/<name>.npz."""
    log(f"{case['label']}")

    def write(m_, surf, reps, dt):  # after each angle: a long solve keeps the angles it reached
        np.savez_compressed(out / "fem" / f"{case['name']}.npz", angles=np.array(ANGLES[:len(reps)]),
                            surface=surf, rest=case["rings"], residual=np.array([r.residual for r in reps]),
                            poisson=case["poisson"], penalty=penalty_log(reps), time=dt,
                            nodes=len(m_.mesh.X), order=2, rest_deg=case.get("rest_deg", 0.0))

    m_, surf, reps, dt = run_case(case, log=log, on_angle=write)  # written at its last angle
    res = [r.residual for r in reps]
    pen = [r.penetration for r in reps]
    log(f"  {len(m_.mesh.X)} nodes, {len(m_.mesh.tets)} tetrahedra, {dt:.0f} s; residual "
        + " ".join(f"{r:.1e}" for r in res) + f"; deepest contact crossing {1000 * max(pen):.2f} mm")
    case["time"] = dt
    return m_, surf, res, pen


def crosscheck(M=24, K=49, angles=(30, 60)):
    """The bench limb without contact, solved by this module and by DOLFINx (FEniCSx) on the
    same quadratic mesh: the surfaces' RMS and largest distance at each angle, and times."""
    import fem_dolfinx
    c = bench_limb(n_points=M, n_rings=K)
    model = fem.limb_model(c["rings"], c["heads"], c["tails"], 1, c["poisson"], order=2, core_rows=c["core_rows"])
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


def hock_level_path(out, M, joint_rows=False):
    return out / "fem" / "levels" / f"horse_rear_leg_{M}{'_joint_rows' if joint_rows else ''}.npz"


def solve_hock_level(out, M, joint_rows=False):
    case = sample_case("horse_rear_leg")
    rings, rp, pp, core = hock_level(case, M, joint_rows)
    c = dict(case, rings=rings, core_rows=core)
    log(f"hock, {rings.shape[1]} points x {rings.shape[0]} rings")
    m_, surf, reps, dt = run_case(c, log=log)
    path = hock_level_path(out, M, joint_rows)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, angles=np.array(ANGLES), surface=surf, rest=rings, rows=rp, points=pp,
                        residual=np.array([r.residual for r in reps]), time=dt, nodes=len(m_.mesh.X),
                        penalty=penalty_log(reps), order=2)
    log(f"  {len(m_.mesh.X)} nodes, {dt:.0f} s; wrote {path}")


def crosscheck_path(out):
    return out / "fem" / "levels" / "crosscheck.npz"


def _current(path):
    """A cached solve of this reference (quadratic, with the penalty's continuation)."""
    return path.exists() and "penalty" in np.load(path).files


def _load(path):
    return dict(np.load(path)) if path.exists() else None


def _at(d, angle):
    return d["surface"][list(d["angles"]).index(angle)]


def _mm(v):
    return f"{1000 * v:.2f}"


def refinement_rows(levels, angles):
    """Each level against the next finer one, per angle: the shape (the RMS of exact
    nearest-point distances between the two surfaces, each refined by cubic splines, both
    ways; at rest, what tells two samplings of one surface apart), and the material points
    (the RMS and largest distance at the surface vertices both levels have)."""
    shape, points = [], []
    for (na, a), (nb, b) in zip(levels, levels[1:]):
        head = [f"{na} -> {nb}", f"{int(a['nodes'])} -> {int(b['nodes'])}"]
        floor = surface_rms(smooth_grid(a["rest"]), smooth_grid(b["rest"]))
        shape.append(head + [_mm(floor)] + [_mm(surface_rms(smooth_grid(_at(a, ang)), smooth_grid(_at(b, ang))))
                                            for ang in angles])
        cells = []
        for ang in angles:
            rms, mx, n = common_difference((_at(a, ang), a["rows"], a["points"]),
                                           (_at(b, ang), b["rows"], b["points"]))
            cells.append(f"{_mm(rms)} ({_mm(mx)})")
        points.append(head + [str(n)] + cells)
    return shape, points


def limb_params(d):
    M = d["surface"].shape[2]
    return dict(d, points=np.arange(M) / M)


def contact_rows(name, d):
    rows = []
    for ang, steps in zip(d["angles"], d["penalty"]):
        if int(ang) not in ANGLES:
            continue
        s = steps[~np.isnan(steps[:, 0])]
        last = s[-1]
        change = "-" if len(s) < 2 else _mm(last[1])
        rows.append([name, f"{int(ang)}", f"{len(s)}", f"{s[0, 0]:.0e} - {last[0]:.0e}", change,
                     f"{1000 * s[0, 2]:.3f} -> {1000 * last[2]:.4f}"])
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"))
    ap.add_argument("--fresh", action="store_true", help="solve again what is cached")
    ap.add_argument("--case", choices=SAMPLES, help="solve and cache one sample joint, and stop")
    ap.add_argument("--level", type=int, default=0,
                    help="solve and cache one refinement level of the bench limb (16, 24 or 32 points), and stop")
    ap.add_argument("--hock-level", type=int, default=0, help="solve and cache the hock at 16 or 24 points, and stop")
    ap.add_argument("--hock-joint-rows", action="store_true",
                    help="solve and cache the hock at 32 points with the joint's rings halved, and stop")
    ap.add_argument("--crosscheck", action="store_true", help="run the DOLFINx cross-check and cache it, and stop")
    ap.add_argument("--order", type=int, default=2, help="with --level: 1 for linear tetrahedra")
    ap.add_argument("--no-solve", action="store_true", help="the tables from what is cached, solving nothing")
    args = ap.parse_args(argv)
    out = Path(args.out)
    (out / "fem" / "levels").mkdir(parents=True, exist_ok=True)
    if args.case:
        solve_and_cache(sample_case(args.case), out)
        return
    if args.level:
        solve_level(out, args.level, dict(LEVELS)[args.level], args.order)
        return
    if args.hock_level or args.hock_joint_rows:
        solve_hock_level(out, args.hock_level or 32, args.hock_joint_rows)
        return
    if args.crosscheck:
        r = crosscheck()
        np.savez(crosscheck_path(out), rows=np.array(r["rows"]), nodes=r["nodes"], ours=r["ours"], theirs=r["theirs"])
        return

    log("checks")
    rows = []
    for order in (1, 2):
        err, rep = patch_test(order)
        rows.append([f"patch test, {('linear', 'quadratic')[order - 1]} tetrahedra: interior error, m", f"{err:.1e}"])
    got, want, rep = uniaxial_test()
    rows.append(["uniaxial stretch 1.3, quadratic: lateral stretch (closed form)", f"{got:.6f} ({want:.6f})"])
    limb = bench_limb()
    model = fem.limb_model(limb["rings"], limb["heads"], limb["tails"], 1)
    E, g = rigid_test(model)
    rows.append(["rigid motion: energy, largest nodal force", f"{E:.1e}, {g:.1e}"])
    for r in rows:
        log("  " + ": ".join(r))

    # the bench limb's levels (solved by --level runs if not cached)
    for M, K in LEVELS:
        if args.fresh or not level_path(out, M).exists():
            solve_level(out, M, K)
    if args.fresh or not (out / "fem" / "levels" / "limb_32_p1.npz").exists():
        solve_level(out, 32, 65, order=1)
    levels = [(f"{M} x {K}", limb_params(_load(level_path(out, M)))) for M, K in LEVELS]
    p1 = limb_params(_load(out / "fem" / "levels" / "limb_32_p1.npz"))
    finest = levels[-1][1]
    keep = [list(finest["angles"]).index(a) for a in ANGLES]
    u = finest["uniform"]  # the tube's own rings (the rows at the cores' ends left out)
    np.savez_compressed(out / "fem" / "limb.npz", angles=np.array(ANGLES), surface=finest["surface"][keep][:, u],
                        rest=finest["rest"][u], residual=finest["residual"][keep], poisson=0.45,
                        penalty=finest["penalty"][keep], time=finest["time"], nodes=finest["nodes"], order=2)
    np.savez_compressed(out / "fem" / "limb_all.npz", angles=finest["angles"], surface=finest["surface"][:, u],
                        rest=finest["rest"][u])
    lock = [common_difference((_at(p1, a), p1["rows"], p1["points"]),
                              (_at(finest, a), finest["rows"], finest["points"])) for a in ANGLES]

    # the samples (solved by --case runs if not cached)
    for n in SAMPLES:
        if args.fresh or not (args.no_solve or _current(out / "fem" / f"{n}.npz")):
            solve_and_cache(sample_case(n), out)
    for M in (16, 24):
        if args.fresh or not (args.no_solve or hock_level_path(out, M).exists()):
            solve_hock_level(out, M)
    samples = [n for n in SAMPLES if _current(out / "fem" / f"{n}.npz")]
    hocks = []
    if "horse_rear_leg" in samples and all(hock_level_path(out, M).exists() for M in (16, 24)):
        hock = _load(out / "fem" / "horse_rear_leg.npz")
        K, M0 = hock["rest"].shape[:2]
        hock.update(rows=np.arange(K, dtype=float), points=np.arange(M0) / M0)
        hocks = [(f"{M} points", _load(hock_level_path(out, M))) for M in (16, 24)] + [(f"{M0} points", hock)]

    lines = ["# Physical reference (FEM)", "",
             "Made by `python bench/bench_physics.py` (cached solves in `bench/results/fem/`; "
             "`--fresh` solves them again): a compressible neo-Hookean solid (Poisson 0.45) of "
             "quadratic tetrahedra around rigid bone cores, with frictionless contact across the "
             "plane bisecting the joint, its penalty continued to its limit.", "",
             "## Checks", "", markdown(["check", "result"], rows), ""]
    cols = [f"{a} deg: RMS (largest), mm" for a in ANGLES]
    scols = [f"{a} deg, mm" for a in ANGLES]
    limb_shape, limb_points = refinement_rows(levels, ANGLES)
    hock_shape, hock_points = refinement_rows(hocks, ANGLES) if hocks else ([], [])
    lines += ["## Refinement", "",
              "Each level against the next finer one. Quadratic tetrahedra throughout; the cores are "
              "the same at every level (a scaled octagon of each ring, from one joint radius off the "
              "joint). **Shape**: the RMS of exact nearest-point distances between the two surfaces "
              "(each refined by cubic splines, so their facets do not count; the rest column is what "
              "is left of them), both ways: what the quality tables measure. **Material points**: the "
              "distance between the two levels' positions of the surface vertices both have: stricter, "
              "since skin that slides along the crease's fold counts.", "",
              "### Bench limb (two 1 m bones, radius 150 mm; points per ring x rings)", "",
              "Shape, RMS:", "",
              markdown(["levels", "nodes", "at rest, mm"] + scols, limb_shape), "",
              "Material points:", "",
              markdown(["levels", "nodes", "shared vertices"] + cols, limb_points), "",
              "Linear tetrahedra on the finest mesh against quadratic on it (volumetric locking), material "
              "points: " + ", ".join(f"{a} deg {_mm(r)} ({_mm(m)})" for a, (r, m, _) in zip(ANGLES, lock))
              + " mm RMS (largest); shape: " + ", ".join(
                  f"{a} deg {_mm(surface_rms(smooth_grid(_at(p1, a)), smooth_grid(_at(finest, a))))}" for a in ANGLES)
              + " mm.", "",
              "### Hock (horse rear leg's cannon joint)", "",
              "16 points: every other point of every other ring (and the last, the joint's and where the "
              "cores end); 24 points: a periodic cubic through each ring; 32: the sample's rings.", "",
              "Shape, RMS:", "",
              markdown(["levels", "nodes", "at rest, mm"] + scols, hock_shape), "",
              "Material points:", "",
              markdown(["levels", "nodes", "shared vertices"] + cols, hock_points), ""]
    crows = contact_rows("bench limb", finest) + sum(
        (contact_rows(n, _load(out / "fem" / f"{n}.npz")) for n in samples), [])
    lines += ["## Contact: the penalty continued", "",
              "At each angle the penalty is raised tenfold (and its smoothing width cut tenfold) "
              "from the last solution until no surface node moves 0.1 mm.", "",
              markdown(["case", "angle", "penalties", "kappa / (mu h)", "last move, mm",
                        "deepest crossing, mm: first -> last"], crows), ""]
    xc = _load(crosscheck_path(out))
    if xc is not None:
        xrows = [[f"{int(a)}", f"{r * 1e3:.2e}", f"{m * 1e3:.2e}", f"{mv * 1e3:.0f}"] for a, r, m, mv in xc["rows"]]
        lines += ["## Cross-check against FEniCSx (DOLFINx 0.11)", "",
                  f"The bench limb at its 24 x 49 level ({int(xc['nodes'])} nodes, quadratic), without contact, in 5 "
                  "degree load steps: "
                  "the same energy written in UFL, assembled by DOLFINx and solved by PETSc's Newton "
                  f"(SNES, MUMPS), in {float(xc['theirs']):.0f} s against {float(xc['ours']):.0f} s here. "
                  "`python bench/bench_physics.py --crosscheck`; "
                  "`tests/core/test_fem_reference.py` runs it on a coarse mesh when DOLFINx is installed.", "",
                  markdown(["bend, deg", "surface RMS, mm", "largest, mm", "largest move from rest, mm"], xrows), ""]
    srows = []
    for n, d in [("bench limb (finest)", finest)] + [(n, _load(out / "fem" / f"{n}.npz")) for n in samples]:
        pen = d["penalty"]
        last = [s[~np.isnan(s[:, 0])][-1, 2] for s in pen]
        srows.append([n, ", ".join(f"{int(a)}" for a in d["angles"]), f"{int(d['nodes'])}",
                      f"{float(d['time']):.0f}", f"{np.max(d['residual']):.1e}", f"{1000 * max(last):.4f}"])
    lines += ["## Solves (30, 60, 90, 120 degrees; 5 degree load steps)", "",
              "The MakeHuman joints' angles are between their bones, from straight (the arm rests bent 49 "
              "degrees, the leg 7, out of the plane it bends in: its load path runs in turns from rest); the "
              "other samples' are turns from rest.  A load step whose Newton solve does not converge in 30 "
              "iterations is taken again as two of half the angle, up to four times; a case is cached at "
              "each angle it reaches (the time is to its last).", "",
              markdown(["case", "angles reached, deg", "nodes", "time, s", "largest residual (force / mu h^2)",
                        "deepest contact crossing left, mm"], srows), ""]
    (out / "physics.md").write_text("\n".join(lines))
    print("\n".join(lines))
    log(f"wrote {out / 'physics.md'} and {out / 'fem'}/")


if __name__ == "__main__":
    main()
