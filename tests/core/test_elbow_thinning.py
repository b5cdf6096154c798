"""The Elbow's thinning (odeskin.core.elbow.thinning): skin stretched round the outside of a
bent joint draws in by its stretch to the minus the flesh's Poisson's ratio."""
from pathlib import Path

import numpy as np
import pytest

from odeskin.core import Evaluator, Rig, transforms as tf
from odeskin.core.elbow.thinning import FLESH_POISSON as NU  # the physical reference's Poisson's ratio
from tests.kit import contact, limbs, metrics
FEM = Path(__file__).resolve().parents[2] / "bench" / "results" / "fem" / "limb_all.npz"


def bench_limb(thinning=NU, D=1.0, sub=2, scale=1.0):
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    S = np.diag([scale, scale, scale, 1.0])
    rings, h, t = rings * scale, h * scale, t * scale
    m = np.einsum("ij,njk->nik", S, m)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=D, formulation="ELBOW"), sub)
    ev.thinning = thinning
    return ev, h, m


def bent(m, h, deg, axis=(1.0, 0.0, 0.0), twist=0.0):
    P = limbs.bend_pose(m, h, [0.0, np.radians(deg)], axis=axis)
    if twist:
        T = np.eye(4)
        T[:3, :3] = tf.exp_rotation(np.array([0.0, np.radians(twist), 0.0]))  # about the bone (its Y)
        P[1] = P[1] @ T
    return P


def outer_corner(X, P, m):
    """The outer skin's distance from the joint (0, 0, 1) in the plane bisecting the bend:
    each line of the skin crossed with the plane nearest the joint, the crossings within 15
    degrees of the direction away from the bend averaged."""
    J = np.array([0.0, 0.0, 1.0])
    up = np.array([0.0, 0.0, 1.0])
    down = (P[1] @ np.linalg.inv(m[1]))[:3, :3] @ up  # the child bone's direction
    n = (up + down) / np.linalg.norm(up + down)
    out = (up - down) / np.linalg.norm(up - down)
    r = []
    for k in range(X.shape[1]):
        c = X[:, k]
        s = (c - J) @ n
        i = np.flatnonzero(np.sign(s[:-1]) != np.sign(s[1:]))
        pts = [c[j] + s[j] / (s[j] - s[j + 1]) * (c[j + 1] - c[j]) for j in i]
        p = min(pts, key=lambda q: np.linalg.norm(q - J)) - J
        if p @ out >= np.cos(np.radians(15.0)) * np.linalg.norm(p):
            r.append(np.linalg.norm(p))
    return float(np.mean(r))


def test_thinning_leaves_the_rest_and_a_pure_twist_alone():
    """At rest nothing is stretched, and a twist winds the lines along the limb into helices
    without stretching the flesh: the skin is the one without the thinning, at rest and
    twisted 90 and 180 degrees about the child bone's own axis."""
    ev, h, m = bench_limb()
    off, _, _ = bench_limb(thinning=0.0)
    assert np.abs(ev.evaluate(m) - off.evaluate(m)).max() <= 1e-12
    for tw in (90.0, 180.0):
        P = bent(m, h, 0.0, twist=tw)
        assert np.abs(ev.evaluate(P) - off.evaluate(P)).max() <= 1e-12 * 2.0, tw


@pytest.mark.parametrize("deg, axis", [(45.0, (1.0, 0.0, 0.0)), (60.0, (1.0, 0.6, 0.0)), (75.0, (0.0, 0.0, 1.0))])
def test_the_outer_lines_draw_in_by_their_stretch_to_the_minus_poissons_ratio(deg, axis):
    """On the outside of the bend, away from the crease's contact: each vertex of a line
    stretched by lambda over the joint's patch (its posed length over its rest length between
    the rows next to the key rows, measured on the skin without the thinning) lies at
    lambda^(-nu sin^2(pi u)) of its distance from its row's centroid, u along the patch, to
    within the membrane's slide afterwards (under a millimetre, where the law moves the skin
    up to 20 mm: a sin profile, or the stretch measured on the rest of the patch, misses by
    several)."""
    axis = np.asarray(axis) / np.linalg.norm(axis)
    if abs(axis[2]) > 0.9:  # a bend about Z: the bone's own axis is Y at rest, the limb's is Z
        axis = np.array([0.0, 1.0, 0.0])
    ev, h, m = bench_limb()
    off, _, _ = bench_limb(thinning=0.0)
    P = bent(m, h, deg, axis=tuple(axis))
    X, X0, R = ev.evaluate(P), off.evaluate(P), off.evaluate(m)
    r0, r1 = off._elbow.seg[0]
    u = np.append(off.sampling.row_u[r0:r1], 1.0)
    seg, rest = X0[r0:r1 + 1], R[r0:r1 + 1]

    def length(Y):
        return np.linalg.norm(np.diff(Y[1:-1], axis=0), axis=2).sum(axis=0)

    lam = length(seg) / length(rest)
    outer = lam > 1.0 + 0.5 * (lam.max() - 1.0)  # the lines well round the outside
    assert outer.sum() >= 4
    c = seg.mean(axis=1, keepdims=True)
    want = c + (seg - c) * (lam[None, :, None] ** (-NU * np.sin(np.pi * u)[:, None, None] ** 2))
    got = X[r0:r1 + 1]
    assert np.abs(got[:, outer] - want[:, outer]).max() <= 1e-3
    assert np.abs(got[:, outer] - seg[:, outer]).max() > 5e-3  # and it does draw them in


def test_thinning_brings_the_outer_corner_to_the_solids():
    """Against the physical reference (bench/fem.py, Poisson's ratio 0.45, the bench limb):
    in the plane bisecting the joint the solid's outer skin lies 92 / 90 / 94 mm from the
    joint at 60 / 90 / 120 degrees.  Without the thinning the skin bulges there by a further
    30-37 mm, the hose the outer elbow must not be; with it, within 10 mm."""
    d = np.load(FEM)
    fem = {int(a): s for a, s in zip(d["angles"], d["surface"])}
    ev, h, m = bench_limb()
    off, _, _ = bench_limb(thinning=0.0)
    for deg in (60, 90, 120):
        P = bent(m, h, deg)
        want = outer_corner(np.asarray(fem[deg]), P, m)
        assert abs(outer_corner(off.evaluate(P), P, m) - want) > 0.025, deg
        assert abs(outer_corner(ev.evaluate(P), P, m) - want) < 0.010, deg


@pytest.mark.parametrize("scale", [0.01, 100.0])
def test_a_thinned_limb_scaled_poses_to_the_same_skin_scaled(scale):
    """The stretch is a ratio of lengths: a limb modelled at any size thins alike, and so
    does a limb whose armature is scaled (a uniform scale stretches no line)."""
    one, h, m = bench_limb()
    big, hs, ms = bench_limb(scale=scale)
    S = np.diag([scale, scale, scale, 1.0])
    for deg, tw in ((90.0, 0.0), (120.0, 40.0)):
        P = bent(m, h, deg, axis=(1.0, 0.6, 0.0), twist=tw)
        X = one.evaluate(P)
        Y = big.evaluate(bent(ms, hs, deg, axis=(1.0, 0.6, 0.0), twist=tw)) / scale
        assert np.abs(X - Y).max() <= 1e-6 * 2.0, (deg, tw)
        Z = one.evaluate(np.einsum("ij,njk->nik", S, P)) / scale
        assert np.abs(X - Z).max() <= 1e-6 * 2.0, (deg, tw)


def test_a_thinned_skin_is_the_same_by_the_per_joint_basis_and_the_full_solve():
    """The linear model's per-joint basis and the full solve (every pose-shape model's path)
    thin alike: bent, twisted, and on a scaled armature, and a rig bound with another
    rigidity gives the same skin to 150 degrees."""
    fast, h, m = bench_limb()
    full, _, _ = bench_limb()
    full._elbow.general = True
    other, _, _ = bench_limb(D=0.0916)
    S = np.diag([1.3, 1.3, 1.3, 1.0])
    for deg, tw, sc in ((60.0, 0.0, 1.0), (90.0, 70.0, 1.0), (120.0, -90.0, 1.0), (90.0, 30.0, 1.3)):
        P = bent(m, h, deg, axis=(1.0, 0.3, 0.0), twist=tw)
        P = np.einsum("ij,njk->nik", S, P) if sc != 1.0 else P
        a, b = fast.evaluate(P), full.evaluate(P)
        assert np.abs(a - b).max() <= 1e-9 * 2.0 * sc, (deg, tw, sc)
    for deg in (30, 90, 120, 150):
        P = bent(m, h, deg)
        assert np.abs(fast.evaluate(P) - other.evaluate(P)).max() <= 1e-9 * 2.0, deg


@pytest.mark.parametrize("deg", [30, 60, 90, 120])
def test_a_thinned_joint_does_not_cross_itself(deg):
    for axis in ((1.0, 0.0, 0.0), (1.0, 0.6, 0.0)):
        for tw in (0.0, 90.0):
            ev, h, m = bench_limb()
            assert contact.grid_crossings(ev.evaluate(bent(m, h, deg, axis=axis, twist=tw))) == 0, (axis, tw)


def test_what_the_patch_gives_up_goes_along_the_limb_and_the_limb_keeps_its_volume():
    """The solid keeps less volume round a bent joint than at rest, in space (its flesh slides
    along the limb through any plane across a bone) and makes it up further along: between
    planes across the bones at the key rings (187.5 mm from the joint) it keeps 93.6 / 91.5 /
    91.2 % at 60 / 90 / 120 degrees, while the whole limb keeps 99.7 / 99.5 / 99.2 %.  Thinned,
    the skin keeps within 1.5 points of the solid's between the planes at 60 and 90 degrees
    (3.3 under it at 120), the skin without the thinning 5-8 points over it, and the whole limb
    keeps what the unthinned skin keeps (to 0.2 % of it): the volume the patch gave up is in the bands beyond its key rings, which swell by a
    few per cent and end, rigid again, three key-ring distances from the joint."""
    d = np.load(FEM)
    fem = {int(a): s for a, s in zip(d["angles"], d["surface"])}
    ev, h, m = bench_limb()
    off, _, _ = bench_limb(thinning=0.0)
    R = off.evaluate(m)
    z = R.mean(axis=1)[:, 2]
    zf = d["rest"].mean(axis=1)[:, 2]
    S = 0.1875
    slab, slab_f = metrics.closed_volume(R[np.abs(z - 1.0) <= S + 1e-9]), \
        metrics.closed_volume(d["rest"][np.abs(zf - 1.0) <= S + 1e-9])
    up = np.array([0.0, 0.0, 1.0])
    far = np.abs(z - 1.0) > 3 * S + 1e-9
    for deg in (60, 90, 120):
        P = bent(m, h, deg)
        down = (P[1] @ np.linalg.inv(m[1]))[:3, :3] @ up
        planes = [(-up, S - 1.0), (down, S + down @ up)]
        X, X0 = ev.evaluate(P), off.evaluate(P)
        solid = metrics.volume_between_planes(np.asarray(fem[deg]), planes) / slab_f
        thin = metrics.volume_between_planes(X, planes) / slab - solid
        unthinned = metrics.volume_between_planes(X0, planes) / slab - solid
        assert abs(thin) < (0.015 if deg < 120 else 0.035) and unthinned > 0.045 and abs(thin) < unthinned, deg
        assert abs(metrics.closed_volume(X) - metrics.closed_volume(X0)) < 2e-3 * metrics.closed_volume(R), deg
        assert np.abs(X[far] - X0[far]).max() <= 1e-12, deg  # rigid again past the bands
        grow = np.linalg.norm(X - X.mean(axis=1, keepdims=True), axis=2) / \
            np.linalg.norm(X0 - X0.mean(axis=1, keepdims=True), axis=2)
        band = (np.abs(z - 1.0) > S + 1e-9) & ~far
        assert 1.0 < grow[band].max() < 1.05, deg


def test_with_thinning_the_skin_rides_rigidly_past_its_bands():
    """Evaluator.rigid_ends, where a mesh the skin drives must fade into its own deformation:
    with Thinning, past the bands beyond the key rings (out to three key-ring distances, the
    rows at z = 0.4375 and 1.5625 m on the bench limb, whose key rings are at 0.8125 and
    1.1875), the skin before the first moves not at all and past the second it moves with the
    child bone; inside them the bands swell."""
    ev, h, m = bench_limb()
    root, tip = ev.rigid_ends()
    assert root[2] == pytest.approx(1.0 - 3 * 0.1875, abs=0.04) and tip[2] == pytest.approx(1.0 + 3 * 0.1875, abs=0.04)
    rest = ev.evaluate(m)
    z = rest.mean(axis=1)[:, 2]
    for deg, axis, tw in ((90.0, (1.0, 0.6, 0.0), 0.0), (120.0, (1.0, 0.0, 0.0), 40.0)):
        P = bent(m, h, deg, axis=axis, twist=tw)
        X = ev.evaluate(P)
        assert np.abs(X[z <= root[2] + 1e-9] - rest[z <= root[2] + 1e-9]).max() <= 1e-12
        T = P[1] @ np.linalg.inv(m[1])
        moved = rest @ T[:3, :3].T + T[:3, 3]
        assert np.abs(X[z >= tip[2] - 1e-9] - moved[z >= tip[2] - 1e-9]).max() <= 1e-9
        inside = (z > root[2] + 1e-9) & (z < 1.0 - 0.1875 - 1e-9)
        assert np.abs(X[inside] - rest[inside]).max() > 1e-3  # the parent's band swelled


def _bent_tube(r, R, phi, rows=181, M=96):
    """Rings (3, rows, M + 1) (wrapped) of radius r round an arc of radius R through phi
    radians in the x-z plane, and the rings' centres (3, rows, 1)."""
    a = np.linspace(0.0, phi, rows)[:, None]
    t = np.linspace(0.0, 2 * np.pi, M + 1)[None]
    rho = R + r * np.cos(t)  # distance from the arc's axis (the y axis)
    X = np.stack([rho * np.cos(a) - R, r * np.sin(t) * np.ones_like(a), rho * np.sin(a)])
    c = np.stack([R * np.cos(a) - R, 0.0 * a, R * np.sin(a)])
    return X, c


def test_the_volume_a_patch_gives_up_is_swept_by_its_rows_and_counts_a_fold_as_flesh():
    """What the thinning takes from a joint's patch is measured as its rows sweep it: a
    straight prism of regular M-gons is the polygon's area times its length; a tube bent round
    an arc (radius R, the section's r < R) is Pappus's pi r^2 R phi; and a tube bent tighter
    than its own radius (r > R: its inner side lies over itself, as a crease does before the
    contact parts it) counts that flesh as flesh, the integral of |R + rho cos t| rho over the
    section, where the closed volume (Pappus again) counts the fold negative."""
    from odeskin.core.elbow.common import _volume
    from odeskin.core.elbow.thinning import _swept_volume
    M, r, L = 12, 0.3, 2.0
    t = np.linspace(0.0, 2 * np.pi, M + 1)[None]
    z = np.linspace(0.0, L, 9)[:, None]
    X = np.stack([r * np.cos(t) * np.ones_like(z), r * np.sin(t) * np.ones_like(z), z * np.ones_like(t)])
    assert _swept_volume(X, X[:, :, :-1].mean(axis=2, keepdims=True)) == pytest.approx(0.5 * M * r * r * np.sin(2 * np.pi / M) * L, rel=1e-12)
    X, c = _bent_tube(0.15, 0.4, np.pi / 2)
    assert _swept_volume(X, c) == pytest.approx(np.pi * 0.15 ** 2 * 0.4 * np.pi / 2, rel=2e-3)
    r, R, phi = 0.15, 0.03, np.pi / 2
    X, c = _bent_tube(r, R, phi)
    rho, tt = np.meshgrid(np.linspace(0.0, r, 2001), np.linspace(0.0, 2 * np.pi, 2001), indexing="ij")
    f = np.abs(R + rho * np.cos(tt)) * rho
    def trap(y, x, axis=-1):  # the trapezoid rule (numpy 1.x has no np.trapezoid, 2.x no np.trapz)
        y = np.moveaxis(y, axis, -1)
        return (0.5 * (y[..., 1:] + y[..., :-1]) * np.diff(x)).sum(axis=-1)
    swept = phi * trap(trap(f, tt[0], axis=1), rho[:, 0])
    assert _swept_volume(X, c) == pytest.approx(swept, rel=5e-3)
    closed = abs(_volume(X, np.zeros(3)))
    assert closed == pytest.approx(np.pi * r * r * R * phi, rel=5e-3) and closed < 0.8 * swept


@pytest.mark.parametrize("room", [0.0, 0.014])
def test_a_thinned_forearm_laid_on_its_upper_arm_keeps_the_arms_volume(room):
    """The MakeHuman arm bent 135 and 150 degrees between its bones, with no crease room or
    the 14 mm the driven body needs: thinned, the whole arm keeps its volume to within 5 %, and
    the volume it keeps unthinned to within 1 % of it.  Its patch's crease side lies over itself
    before the contact parts it.  Measured by the closed volume, what the rows drawn in there
    gave up seemed a gain, the bands were given a third of what the patch lost, and the arm kept
    94.2 % at 150 with the room (96.4 % unthinned)."""
    from tests.kit import makehuman as mh
    ev, elbow = mh.sliced_arm()
    ev._elbow.room = room
    rest = metrics.closed_volume(ev.evaluate(ev.rig.rest_pose))
    for deg in (135, 150):
        ev.thinning = 0.0
        unthinned = metrics.closed_volume(ev.evaluate(elbow(deg)))
        ev.thinning = NU
        thinned = metrics.closed_volume(ev.evaluate(elbow(deg)))
        assert abs(thinned - unthinned) <= 0.01 * rest and thinned >= 0.95 * rest, (deg, thinned / rest, unthinned / rest)


def test_a_band_cut_short_by_the_skins_end_swells_no_more_than_a_band_may():
    """A child bone shorter than the bands reach (0.25 m, the key ring 0.1875 m from the joint
    and the bands three times that): its band ends at the skin's end, whose row rides the bone
    as it was, and between them it swells by at most BAND_SWELL of its radius, where the
    patch's loss spread over so few rows would have been a lump (the MakeHuman little finger
    closed into a fist: a fifth of its radius, and the fingertip pressed on its own knuckle)."""
    from odeskin.core.elbow.thinning import BAND_SWELL
    rings, h, t, m = limbs.tube([1.0, 0.25], n_rings=27, n_points=32, radius=0.15)
    for nu in (0.0, NU):
        ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
        ev.thinning = nu
        rest = ev.evaluate(m)
        P = bent(m, h, 90.0)
        X = ev.evaluate(P)
        if nu == 0.0:
            X0 = X
            continue
        z = rest.mean(axis=1)[:, 2]
        T = P[1] @ np.linalg.inv(m[1])
        moved = rest @ T[:3, :3].T + T[:3, 3]
        assert np.abs(X[-1] - moved[-1]).max() <= 1e-9  # the skin's end, as it was
        band = z > 1.0 + 0.1875 + 1e-9
        grow = np.linalg.norm(X - X.mean(axis=1, keepdims=True), axis=2) / \
            np.linalg.norm(X0 - X0.mean(axis=1, keepdims=True), axis=2)
        assert 1.01 < grow[band].max() <= 1.0 + BAND_SWELL + 1e-9, grow[band].max()
