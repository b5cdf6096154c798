"""Rings from a mesh: slicing a limb along its bone chain (odeskin.core.slicing)."""
import numpy as np
import pytest

from odeskin.core import LayoutError, slicing
from tests.kit import makehuman as mh

R0, RADIUS, ARC = 1.0, 0.12, np.radians(80.0)  # a tube round a circular arc in the XZ plane


def arc_tube(n_around=48, n_along=160, keep=None):
    """A closed-ring tube of radius RADIUS round the arc x = R0 cos a, z = R0 sin a, 0 <= a <= ARC;
    its triangles (only those whose vertices all pass `keep`)."""
    a = np.linspace(0.0, ARC, n_along)
    t = np.linspace(0.0, 2 * np.pi, n_around, endpoint=False)
    A, Tt = np.meshgrid(a, t, indexing="ij")
    rho = R0 + RADIUS * np.cos(Tt)
    V = np.stack([rho * np.cos(A), RADIUS * np.sin(Tt), rho * np.sin(A)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(n_along - 1), np.arange(n_around), indexing="ij")
    v00, v01 = i * n_around + j, i * n_around + (j + 1) % n_around
    v10, v11 = v00 + n_around, v01 + n_around
    T = np.concatenate([np.stack([v00, v01, v11], -1).reshape(-1, 3), np.stack([v00, v11, v10], -1).reshape(-1, 3)])
    if keep is not None:
        T = T[keep(V)[T].all(axis=1)]
    return V, T


def arc_bones(n=2):
    a = np.linspace(0.0, ARC, n + 1)
    pts = np.stack([R0 * np.cos(a), np.zeros_like(a), R0 * np.sin(a)], axis=1)
    return pts[:-1], pts[1:]


def tube_distance(P):
    """Distance of points from the arc's centre circle (the tube's axis)."""
    rho = np.hypot(P[..., 0], P[..., 2])
    return np.hypot(rho - R0, P[..., 1])


def test_rings_lie_on_the_tube_round_its_axis_evenly_and_without_twist():
    V, T = arc_tube()
    heads, tails = arc_bones(2)  # two straight bones: chords of the arc, off its centre line
    res = slicing.rings_from_mesh(V, T, heads, tails, 20, 24)
    R = res.rings
    assert R.shape == (20, 24, 3)
    # on the tube: the 48-gon's flats are 1 - cos(pi / 48) of the radius inside the circle, and
    # its faces' chords along the arc sag towards the arc's centre by up to R (1 - cos(da / 2))
    d = tube_distance(R)
    sag = (R0 + RADIUS) * (1 - np.cos(0.5 * ARC / 159))
    assert np.all(d <= RADIUS + sag) and np.all(d >= RADIUS * np.cos(np.pi / 48) - sag)
    # square to the tube: each ring's points are all at one angle round the arc
    ang = np.arctan2(R[..., 2], R[..., 0])
    assert np.ptp(ang, axis=1).max() < np.radians(1.0)
    # evenly by arc length round the ring
    chords = np.linalg.norm(R - np.roll(R, -1, axis=1), axis=2)
    assert chords.max() / chords.min() < 1.05
    # the first points of neighbouring rings on the same side of the tube (no twist), and
    # the rings run counter-clockwise about the direction from root to tip
    start = R[:, 0] - R.mean(axis=1)
    start /= np.linalg.norm(start, axis=1, keepdims=True)
    assert np.all(np.einsum("ki,ki->k", start[:-1], start[1:]) > np.cos(np.radians(5.0)))
    c = R.mean(axis=1)
    axis = c[-1] - c[0]
    turn = np.cross(R[:, 0] - c, R[:, 1] - c) @ axis
    assert np.all(turn > 0)
    # from near the root to near the tip
    assert ang[0].mean() < np.radians(10.0) and ang[-1].mean() > ARC - np.radians(10.0)
    assert "does not cut" in res.stopped or "runs out" in res.stopped  # the tube's open end


def test_slicing_stops_where_the_limb_runs_out_of_the_sliced_part_and_says_where():
    cut = np.radians(30.0)  # the part to slice starts 30 degrees along the arc
    V, T = arc_tube(keep=lambda V: np.arctan2(V[:, 2], V[:, 0]) >= cut)
    heads, tails = arc_bones(3)
    res = slicing.rings_from_mesh(V, T, heads, tails, 12, 16)
    ang = np.arctan2(res.rings[..., 2], res.rings[..., 0])
    assert ang.min() >= cut
    assert ang[0].mean() < cut + np.radians(4.0)  # the rings start just past it
    assert "runs out" in res.stopped or "does not cut" in res.stopped
    along = float(res.stopped.split(" of ")[0])
    assert abs(along - R0 * cut) < 0.05  # said where (length along the chords, about the arc's)


def test_a_mesh_the_chain_does_not_run_through_is_refused():
    V, T = arc_tube()
    with pytest.raises(LayoutError):
        slicing.rings_from_mesh(V + np.array([5.0, 0.0, 0.0]), T, *arc_bones(2), 12, 16)
    with pytest.raises(LayoutError):
        slicing.rings_from_mesh(V, T[:0], *arc_bones(2), 12, 16)


def _on_mesh(P, V, T, tol):
    """For each point, whether it lies on one of the triangles (within tol)."""
    a, b, c = V[T[:, 0]], V[T[:, 1]], V[T[:, 2]]
    n = np.cross(b - a, c - a)
    area2 = np.einsum("ij,ij->i", n, n)
    ok = np.zeros(len(P), bool)
    for k, p in enumerate(P):
        h = np.einsum("ij,ij->i", p - a, n) / np.sqrt(area2)
        near = np.flatnonzero(np.abs(h) < tol)
        if len(near) == 0:
            continue
        q = p - a[near]
        w1 = np.einsum("ij,ij->i", np.cross(q, c[near] - a[near]), n[near]) / area2[near]
        w2 = np.einsum("ij,ij->i", np.cross(b[near] - a[near], q), n[near]) / area2[near]
        ok[k] = np.any((w1 >= -1e-6) & (w2 >= -1e-6) & (w1 + w2 <= 1 + 1e-6))
    return ok


@pytest.mark.parametrize("chain", ["arm", "leg", "index finger"])
def test_makehuman_limbs_slice_into_rings_on_the_body_up_to_where_they_join_it(chain):
    body = mh.load()
    names = {"arm": mh.ARM, "leg": mh.LEG, "index finger": mh.FINGERS[1]}[chain]
    heads, tails = body.heads_tails(names)
    T = body.triangles(body.chain_weight(names) >= 0.5)
    res = slicing.rings_from_mesh(body.verts, T, heads, tails, 16, 24)
    size = np.linalg.norm(tails[-1] - heads[0])
    # every ring point is on the body's surface
    assert _on_mesh(res.rings[::5].reshape(-1, 3), body.verts, T, 1e-7 * size).all()
    # it stops at the shoulder / hip / knuckle, where the section leaves the limb's weights,
    # a little way along the chain from its root
    assert "runs out" in res.stopped
    along = float(res.stopped.split(" of ")[0])
    assert 0.0 < along < 0.25 * size
    # the rings follow the chain: each ring's centre is near the bones
    c = res.rings.mean(axis=1)
    ab = tails - heads
    u = np.clip(np.einsum("kbi,bi->kb", c[:, None] - heads, ab) / np.einsum("bi,bi->b", ab, ab), 0, 1)
    dist = np.linalg.norm(c[:, None] - (heads + u[..., None] * ab), axis=2).min(axis=1)
    radius = np.linalg.norm(res.rings - c[:, None], axis=2).mean(axis=1)
    assert np.all(dist < 0.6 * radius)


def test_a_non_manifold_limb_stops_the_slices_and_says_why():
    V, T = arc_tube()
    # a fin at 50 degrees along the arc: one more triangle on an edge, which then has three faces
    a = np.arctan2(V[:, 2], V[:, 0])
    k = int(np.argmin(np.abs(a[T].mean(axis=1) - np.radians(50.0))))
    e = T[k][1:]  # an edge along the tube
    V2 = np.vstack([V, V[e].mean(axis=0) + np.array([0.0, 0.3, 0.0])])
    T2 = np.vstack([T, [[e[0], e[1], len(V2) - 1]]])
    # the slices stop at the fin, or (where the probes stepped over it and a ring meets it)
    # the mesh is refused; either way the message says why
    try:
        res = slicing.rings_from_mesh(V2, T2, *arc_bones(3), 12, 16)
    except LayoutError as e:
        assert "not manifold" in str(e)
    else:
        assert "not manifold" in res.stopped
        ang = np.arctan2(res.rings[..., 2], res.rings[..., 0])
        assert ang.min() > np.radians(50.0) - np.radians(2.0)  # every ring past the fin


@pytest.mark.parametrize("n_rings", [12, 13, 16, 24])
def test_a_fin_between_the_probes_is_found_whatever_the_ring_count(n_rings):
    """A fin on an edge round the tube (both its ends at one angle along the arc, the fin in
    that plane): no probe plane but the one through that angle cuts it, so it is found from
    the mesh's edges, not from the planes.  The slices stop short of it and say why."""
    V, T = arc_tube()
    a = np.arctan2(V[:, 2], V[:, 0])
    n_around = 48
    ring = int(np.argmin(np.abs(a[::n_around] - np.radians(50.0))))
    e = (ring * n_around + 5, ring * n_around + 6)  # an edge round the tube, at one angle
    apex = V[list(e)].mean(axis=0)
    out = apex - np.array([R0 * np.cos(a[e[0]]), 0.0, R0 * np.sin(a[e[0]])])
    V2 = np.vstack([V, apex + 2.0 * out])  # outward from the axis, in the ring's plane
    T2 = np.vstack([T, [[e[0], e[1], len(V2) - 1]]])
    res = slicing.rings_from_mesh(V2, T2, *arc_bones(3), n_rings, 16)
    assert "not manifold" in res.stopped
    ang = np.arctan2(res.rings[..., 2], res.rings[..., 0])
    assert ang.min() > a[e[0]]  # every ring past the fin
    # the same tube without the fin slices from end to end
    clean = slicing.rings_from_mesh(V, T, *arc_bones(3), n_rings, 16)
    assert np.arctan2(clean.rings[..., 2], clean.rings[..., 0]).min() < np.radians(10.0)


# ------------------------------------------------------------------ limb_weights
def _straight_rings(K=11, M=16, length=1.0, radius=0.1):
    """Rings of a straight tube along Z, z from 0 to `length`, of one radius."""
    z = np.linspace(0.0, length, K)
    t = 2 * np.pi * np.arange(M) / M
    return np.stack([radius * np.cos(t)[None].repeat(K, 0), radius * np.sin(t)[None].repeat(K, 0),
                     z[:, None].repeat(M, 1)], axis=-1)


def test_limb_weights_are_one_in_the_limb_and_zero_away_from_it():
    """Drive Mesh's weights, from the user's view of a straight 1 m limb of radius 0.1: a body
    point inside the limb's middle follows the skin fully; one at or past the first or the last
    ring, or further than 2.6 radii off the centre line, keeps its own deformation; a point 1.3
    radii off the line (the limb's own surface and a little beyond) is still fully on the skin."""
    rings = _straight_rings()
    P = np.array([[0.0, 0.0, 0.5], [0.05, 0.0, 0.5], [0.13, 0.0, 0.5],  # inside, on the skin's reach
                  [0.0, 0.0, -0.16], [0.0, 0.0, 1.11],  # past the root, past the tip
                  [0.27, 0.0, 0.5], [0.0, -0.5, 0.5]])  # far off the line
    w = slicing.limb_weights(P, rings)
    assert np.allclose(w[:3], 1.0, atol=1e-12)
    assert np.allclose(w[3:], 0.0, atol=1e-12)


def test_limb_weights_fade_smoothly_and_monotonically():
    """Between the limb and the body around it the weight falls without a step: off the centre
    line from 1.3 to 2.6 radii, and along it over the 1.5 radii inside the first ring and the 1
    radius inside the last; a smoothstep, so flat at both ends (no crease where the fade starts
    or ends)."""
    rings = _straight_rings()
    off = np.linspace(0.13, 0.26, 201)
    w = slicing.limb_weights(np.stack([off, 0 * off, 0.5 + 0 * off], axis=1), rings)
    assert w[0] == pytest.approx(1.0) and w[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(w) <= 1e-15) and np.abs(np.diff(w)).max() < 0.02
    assert w[100] == pytest.approx(0.5, abs=1e-9)  # half way, by symmetry of the smoothstep
    assert abs(w[1] - w[0]) < 1e-3 and abs(w[-1] - w[-2]) < 1e-3  # flat at both ends
    z = np.linspace(-0.15, 0.0, 151)  # from the first ring (0) to 1.5 radii inside it (1)...
    wr = slicing.limb_weights(np.stack([0 * z, 0 * z, z + 0.15], axis=1), rings)
    assert wr[0] == pytest.approx(0.0, abs=1e-12) and wr[-1] == pytest.approx(1.0)
    assert np.all(np.diff(wr) >= -1e-15) and wr[75] == pytest.approx(0.5, abs=1e-9)
    zt = np.linspace(0.9, 1.0, 101)  # ...and from 1 radius inside the last ring (1) to it (0)
    wt = slicing.limb_weights(np.stack([0 * zt, 0 * zt, zt], axis=1), rings)
    assert wt[0] == pytest.approx(1.0) and wt[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.all(np.diff(wt) <= 1e-15) and wt[50] == pytest.approx(0.5, abs=1e-9)


def test_limb_weights_follow_the_limb_round_a_bend_and_scale_with_it():
    """The fade is measured along the limb's centre line and in its own radii: the rings of a
    bent limb give the same weights to points placed the same way relative to it, and a limb
    scaled by s gives the same weights to points scaled by s; the region multiplies, clipped
    to [0, 1]."""
    rings = _straight_rings()
    rng = np.random.default_rng(0)
    P = rng.uniform([-0.3, -0.3, -0.3], [0.3, 0.3, 1.3], (400, 3))
    w = slicing.limb_weights(P, rings)
    for s in (0.01, 100.0):
        assert np.allclose(slicing.limb_weights(P * s, rings * s), w, atol=1e-12)
    # turned and moved: the same weights
    c, si = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, 0, si], [0, 1, 0], [-si, 0, c]])
    assert np.allclose(slicing.limb_weights(P @ R.T + 2.0, rings @ R.T + 2.0), w, atol=1e-12)
    region = rng.uniform(-0.5, 1.5, len(P))
    assert np.allclose(slicing.limb_weights(P, rings, region), w * np.clip(region, 0, 1), atol=1e-15)
    # a wider limb part reaches further: the fade is in the local radius
    wide = rings.copy()
    wide[:, :, :2] *= np.linspace(1.0, 2.0, len(rings))[:, None, None]
    q = np.array([[0.2, 0.0, 0.2], [0.2, 0.0, 0.8]])
    wq = slicing.limb_weights(q, wide)
    assert wq[1] > wq[0]


# ------------------------------------------------------------------ the chain
def _L_chain():
    """Two bones: 1 m up Z from the origin, then 2 m along X (a right angle at (0, 0, 1))."""
    return slicing.Chain.from_bones([[0, 0, 0], [0, 0, 1]], [[0, 0, 1], [2, 0, 1]])


def test_the_chain_is_its_bones_polyline_by_arc_length():
    ch = _L_chain()
    assert ch.length == pytest.approx(3.0) and np.allclose(ch.s, [0, 1, 3])
    s = np.array([-1.0, 0.0, 0.25, 1.0, 2.0, 3.0, 4.0])
    P, D = ch.at(s)
    assert np.allclose(P, [[0, 0, 0], [0, 0, 0], [0, 0, 0.25], [0, 0, 1], [1, 0, 1], [2, 0, 1], [2, 0, 1]])
    # unit directions of the bone each point lies on (beyond the ends: the end bones')
    assert np.allclose(D, [[0, 0, 1]] * 3 + [[1, 0, 0]] * 4)
    # arc lengths back from the nearest points, and the distances to them
    q = np.array([[0.3, 0.0, 0.5], [1.5, -0.4, 1.0], [-0.2, 0.0, 1.2], [3.0, 0.0, 1.0]])
    sq, dq = ch.project(q)
    assert np.allclose(sq, [0.5, 2.5, 1.0, 3.0]) and np.allclose(dq, [0.3, 0.4, np.hypot(0.2, 0.2), 1.0])


def test_the_chains_direction_turns_smoothly_over_the_blend_at_a_joint():
    """With a blend of 0.2 m the direction turns from the first bone's to the second's over
    0.8-1.2 m of arc length, linearly then renormalised: half way at the joint, unit
    everywhere, unchanged outside the blend, and no step anywhere along it."""
    ch = _L_chain()
    s = np.linspace(0.5, 1.5, 1001)
    _, D = ch.at(s, blend=0.2)
    assert np.allclose(np.linalg.norm(D, axis=1), 1.0)
    up, along = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    assert np.allclose(D[s < 0.8 - 1e-9], up) and np.allclose(D[s > 1.2 + 1e-9], along)
    mid = np.argmin(np.abs(s - 1.0))
    assert np.allclose(D[mid], (up + along) / np.sqrt(2))
    q = np.argmin(np.abs(s - 0.9))  # a quarter of the way: (3 up + 1 along) / |.|
    assert np.allclose(D[q], (0.75 * up + 0.25 * along) / np.hypot(0.75, 0.25))
    assert np.abs(np.diff(D, axis=0)).max() < 0.01
    # the points themselves do not move with the blend
    assert np.allclose(ch.at(s, blend=0.2)[0], ch.at(s)[0])


def test_a_chain_whose_bones_start_at_one_point_is_refused():
    with pytest.raises(LayoutError, match="same point"):
        slicing.Chain.from_bones([[0, 0, 0], [0, 0, 0]], [[0, 0, 0], [0, 0, 1]])
    with pytest.raises(LayoutError, match="same point"):  # at any scale
        slicing.Chain.from_bones([[0, 0, 0], [0, 0, 1e-6]], [[0, 0, 1e-6], [0, 0, 1e-6 + 1e-16]])
    for L in (1e-6, 1e-10):  # a small chain is fine: the test is relative to its bones
        slicing.Chain.from_bones([[0, 0, 0], [0, 0, L]], [[0, 0, L], [0, 0, 2 * L]])


# ------------------------------------------------------------------ cuts, winding, resampling
def _box_tube(n=8, h=1.0):
    """An open square tube (side 2, along Z from 0 to h) of n x n quads a side, as triangles."""
    t = np.linspace(0, 1, n + 1)[:-1]
    square = np.concatenate([np.stack([-1 + 2 * t, -np.ones_like(t)], 1), np.stack([np.ones_like(t), -1 + 2 * t], 1),
                             np.stack([1 - 2 * t, np.ones_like(t)], 1), np.stack([-np.ones_like(t), 1 - 2 * t], 1)])
    m = len(square)
    z = np.linspace(0.0, h, n + 1)
    V = np.array([[x, y, zz] for zz in z for x, y in square])
    T = []
    for k in range(n):
        for j in range(m):
            a, b, c, d = k * m + j, k * m + (j + 1) % m, (k + 1) * m + (j + 1) % m, (k + 1) * m + j
            T += [(a, b, c), (a, c, d)]
    return V, np.array(T)


def test_a_plane_across_a_tube_cuts_one_closed_loop_on_it():
    V, T = _box_tube()
    for z in (0.31, 0.5, 0.77):
        cuts = slicing.sections(V, T, np.array([0.0, 0.0, z]), np.array([0.0, 0.0, 1.0]))
        assert len(cuts) == 1
        pts, closed, manifold = cuts[0]
        assert closed and manifold
        assert np.allclose(pts[:, 2], z)
        assert np.allclose(np.abs(pts[:, :2]).max(axis=1), 1.0)  # on the square's sides
        q = pts[:, :2]
        assert abs(abs(slicing._winding(q)) - 1.0) < 1e-9  # once round the axis
        assert abs(slicing._winding(q + 5.0)) < 1e-9  # and not round a point outside it
        assert abs(slicing._winding(np.vstack([q, q]))) == pytest.approx(2.0)  # twice round, twice
    assert slicing.sections(V, T, np.array([0.0, 0.0, 2.0]), np.array([0.0, 0.0, 1.0])) == []  # misses it


def test_a_plane_along_a_tube_cuts_open_chains_and_a_cut_through_a_fin_is_not_manifold():
    V, T = _box_tube()
    cuts = slicing.sections(V, T, np.array([0.3, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert len(cuts) == 2 and all(not closed and manifold for _, closed, manifold in cuts)
    for pts, _, _ in cuts:  # along the tube's front and back, end to end
        assert np.allclose(pts[:, 0], 0.3) and np.allclose(np.abs(pts[:, 1]), 1.0)
        assert {round(float(pts[0, 2]), 9), round(float(pts[-1, 2]), 9)} == {0.0, 1.0}
    # a fin: a third face on an edge of the tube along its length (first ring to second)
    e0, e1 = T[1][0], T[1][2]
    Vf = np.vstack([V, [[V[e0, 0], -1.5, 0.06]]])
    Tf = np.vstack([T, [[e0, e1, len(V)]]])
    cuts = slicing.sections(Vf, Tf, np.array([0.0, 0.0, 0.05]), np.array([0.0, 0.0, 1.0]))
    assert any(not manifold for _, _, manifold in cuts)
    mid = slicing.nonmanifold_points(Vf, Tf)
    assert np.allclose(mid, [(V[e0] + V[e1]) / 2])
    assert slicing.nonmanifold_points(V, T).shape == (0, 3) and slicing.nonmanifold_points(V, T[:0]).shape == (0, 3)


def test_resampling_a_loop_spreads_its_points_evenly_counter_clockwise_from_the_start_direction():
    """A square loop of side 2 (perimeter 8), given clockwise and from anywhere: 16 points 0.5
    apart along it, counter-clockwise about +Z, the first where the loop crosses the
    half-line along (1, 0.5, 0) from the centre, i.e. at (1, 0.5)."""
    V, T = _box_tube()
    pts = slicing.sections(V, T, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]))[0][0]
    for loop in (pts, pts[::-1], np.roll(pts, 5, axis=0)):
        ring = slicing.resample(loop, np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]),
                                np.array([1.0, 0.5, 0.3]), 16)
        assert np.allclose(ring[0], [1.0, 0.5, 0.5])
        assert np.allclose(ring[1], [1.0, 1.0, 0.5]) and np.allclose(ring[2], [0.5, 1.0, 0.5])  # counter-clockwise
        step = np.linalg.norm(np.diff(np.vstack([ring, ring[:1]]), axis=0), axis=1)
        assert np.allclose(step[np.abs(np.diff(np.sign(np.vstack([ring, ring[:1]])[:, :2]), axis=0)).sum(1) == 0], 0.5)
        assert slicing._winding(ring[:, :2]) == pytest.approx(1.0)
    with pytest.raises(LayoutError, match="wind"):  # a loop that does not go round the origin
        slicing.resample(pts + [5.0, 0.0, 0.0], np.array([0.0, 0.0, 0.5]), np.array([0.0, 0.0, 1.0]),
                         np.array([-1.0, 0.0, 0.0]), 16)


def test_a_plane_through_vertices_or_near_a_corner_still_cuts_closed_loops():
    """A vertex on the plane counts as above it: the plane through the tube's open end (its
    last ring of vertices) cuts the loop of that ring; a plane near a tetrahedron's corner cuts
    a closed loop of three points (the smallest loop)."""
    V, T = _box_tube()
    cuts = slicing.sections(V, T, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]))
    assert len(cuts) == 1 and cuts[0][1] and np.allclose(cuts[0][0][:, 2], 1.0)
    tet = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [-0.5, 0.8, 0.0], [-0.5, -0.8, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    (pts, closed, manifold), = slicing.sections(tet, faces, np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, 1.0]))
    assert closed and manifold and len(pts) == 3 and np.allclose(pts[:, 2], 0.9)


def test_a_section_is_the_loop_round_its_point_or_says_why_there_is_none():
    """section(): the closed loop round the plane's point; a loop beside it within reach when
    none is round it (the bones off the limb's centre), the nearer of two; and a clear reason
    where there is no loop: an open cut within reach, a fin, or nothing cut at all."""
    V, T = _box_tube()
    z, up = np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.55])
    sec = slicing.section(V, T, up, z, reach=0.1)
    assert sec.why == "" and np.allclose(sec.loop[:, 2], 0.55) and np.allclose(np.abs(sec.loop[:, :2]).max(1), 1.0)
    # the point 1.4 off the tube's axis: outside it, 0.4 from its side
    off = np.array([1.4, 0.0, 0.55])
    assert slicing.section(V, T, off, z, reach=0.39).loop is None
    assert slicing.section(V, T, off, z, reach=0.41).loop is not None
    # two tubes: the nearer one's loop
    V2 = np.vstack([V, V + [6.0, 0.0, 0.0]])
    T2 = np.vstack([T, T + len(V)])
    near = slicing.section(V2, T2, np.array([4.2, 0.0, 0.55]), z, reach=5.0).loop
    assert near[:, 0].min() > 4.9  # the second tube, 0.8 away (the first is 3.2 away)
    far = slicing.section(V2, T2, np.array([1.8, 0.0, 0.55]), z, reach=5.0).loop
    assert far[:, 0].max() < 1.1
    # an open cut within reach: the section runs out of the sliced part
    half = T[(V[T][:, :, 0] >= -1e-9).all(axis=1)]  # the tube cut open along its length
    assert "runs out" in slicing.section(V, half, up, z, reach=1.5).why
    # a fin on the loop: not manifold
    e0, e1 = T[1][0], T[1][2]
    Vf = np.vstack([V, [[V[e0, 0], -1.5, 0.06]]])
    Tf = np.vstack([T, [[e0, e1, len(V)]]])
    assert "not manifold" in slicing.section(Vf, Tf, np.array([0.0, 0.0, 0.05]), z, reach=1.5).why
    assert "does not cut" in slicing.section(V, T, np.array([0.0, 0.0, 3.0]), z, reach=0.5).why


def test_the_reference_direction_is_carried_along_a_curve_without_twist():
    """The double-reflection step (Wang et al. 2008) along a helix: the carried direction stays
    a unit vector normal to the tangent, and its turn about the tangent from step to step is
    what the helix's torsion gives (no twist added): for a rotation-minimising frame the
    total turn over a length l of a helix of torsion tau relative to its Frenet frame is
    -tau l."""
    a, b = 1.0, 0.4  # x = a cos t, y = a sin t, z = b t: torsion b / (a^2 + b^2)
    t = np.linspace(0.0, 2 * np.pi, 2001)
    X = np.stack([a * np.cos(t), a * np.sin(t), b * t], axis=1)
    T_ = np.stack([-a * np.sin(t), a * np.cos(t), np.full_like(t, b)], axis=1) / np.hypot(a, b)
    N = np.stack([-np.cos(t), -np.sin(t), 0 * t], axis=1)  # the Frenet normal
    B = np.cross(T_, N)
    r = N[0].copy()
    angles = [0.0]
    for j in range(1, len(t)):
        r = slicing._transport(r, X[j - 1], T_[j - 1], X[j], T_[j])
        assert abs(np.linalg.norm(r) - 1.0) < 1e-12 and abs(r @ T_[j]) < 1e-12
        angles.append(np.arctan2(r @ B[j], r @ N[j]))
    turn = np.unwrap(angles)[-1]
    length = 2 * np.pi * np.hypot(a, b)
    assert turn == pytest.approx(-b / (a * a + b * b) * length, rel=1e-4)
    # a step of no length carries nothing
    assert np.array_equal(slicing._transport(N[0], X[0], T_[0], X[0], T_[0]), N[0])
    # the centre of a loop's outline
    sq = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], float)
    assert np.allclose(slicing._centre(sq), [1.0, 0.5, 0.0])
    thin = np.array([[0, 0, 0], [4, 0, 0], [4, 0.1, 0], [3.9, 0.1, 0]], float)  # by edge length, not vertex
    lengths = np.array([4.0, 0.1, 0.1, np.hypot(3.9, 0.1)])
    mids = np.array([[2.0, 0.0, 0], [4.0, 0.05, 0], [3.95, 0.1, 0], [1.95, 0.05, 0]])
    assert np.allclose(slicing._centre(thin), (lengths[:, None] * mids).sum(0) / lengths.sum(), atol=1e-12)


def test_rings_from_mesh_refuses_too_few_rings_or_points_and_an_empty_mesh():
    V, T = arc_tube(n_along=60)
    bones = arc_bones(2)
    for k, m in ((3, 16), (12, 2)):
        with pytest.raises(LayoutError, match="at least 4 rings of at least 3 points"):
            slicing.rings_from_mesh(V, T, *bones, k, m)
    assert slicing.rings_from_mesh(V, T, *bones, 4, 3).rings.shape == (4, 3, 3)  # the least it takes
    with pytest.raises(LayoutError, match="no faces"):
        slicing.rings_from_mesh(V, T[:0], *bones, 12, 16)


def test_rings_start_where_the_start_direction_points_and_spread_evenly_along_the_limb():
    """Each ring's first point is where the ring crosses the start direction carried along the
    limb without twist: on the arc's outside for start (1, 0, 0) at the root, on its upper
    side for (0, 1, 0), and the same with a start direction not normal to the limb (its part
    along the limb is dropped) or nearly along it (then any direction, with no error); the
    rings' centres are evenly spaced along the arc."""
    V, T = arc_tube()
    bones = arc_bones(2)
    for start, want in (((1.0, 0.0, 0.0), "out"), ((0.0, 1.0, 0.0), "up"), ((1.0, 0.0, 5.0), "out")):
        R = slicing.rings_from_mesh(V, T, *bones, 10, 24, start_dir=np.array(start)).rings
        c = R.mean(axis=1)
        first = R[:, 0] - c
        first /= np.linalg.norm(first, axis=1, keepdims=True)
        radial = np.stack([c[:, 0], 0 * c[:, 0], c[:, 2]], axis=1)
        radial /= np.linalg.norm(radial, axis=1, keepdims=True)
        if want == "out":
            assert np.all(np.einsum("ki,ki->k", first, radial) > np.cos(np.radians(8.0)))
        else:
            assert np.all(first[:, 1] > np.cos(np.radians(8.0)))
        gaps = np.linalg.norm(np.diff(c, axis=0), axis=1)
        assert gaps.max() / gaps.min() < 1.02
    along = slicing.rings_from_mesh(V, T, *bones, 10, 24, start_dir=np.array([0.0, 0.0, 1.0])).rings
    assert np.isfinite(along).all() and along.shape == (10, 24, 3)


def test_slicing_says_when_the_mesh_stops_short_of_the_chains_tip():
    """Bones running on past the mesh's end: the rings stop at the mesh, and the result says
    how far short of the tip (the bones reach 0.2 m further than the tube of arc 80 degrees)."""
    V, T = arc_tube()
    heads, tails = arc_bones(2)
    end = tails[-1]
    d = (end - heads[-1]) / np.linalg.norm(end - heads[-1])
    res = slicing.rings_from_mesh(V, T, heads, np.vstack([tails[:-1], [end + 0.2 * d]]), 12, 16)
    assert "short of the chain's tip" in res.stopped
    short = float(res.stopped.split("the tip end is ")[1].split(" ")[0])
    # 0.2, and the plane normal to the last bone (a chord, 20 degrees off the tube's end) meets
    # the open end up to a radius x tan(20 degrees) sooner, plus a probe step
    assert 0.2 <= short <= 0.2 + RADIUS
    ang = np.arctan2(res.rings[..., 2], res.rings[..., 0])
    assert ang.max() <= ARC + 1e-9


def test_limb_weights_finish_their_fades_where_the_skin_starts_to_bend():
    """Where the skin bends from near its first ring (its first joint's patch 0.05 m in, on a
    limb of radius 0.1), the root fade is done there, not 1.5 radii (0.15 m) in: a body point
    at or past that place follows the skin fully, one at the first ring keeps its own
    deformation, and the weight still rises without a step in between.  Likewise at the tip."""
    rings = _straight_rings()
    z = np.linspace(0.0, 1.0, 1001)
    P = np.stack([0 * z, 0 * z, z], axis=1)
    w = slicing.limb_weights(P, rings, root_end=(0.0, 0.0, 0.05), tip_start=(0.0, 0.0, 0.97))
    assert w[0] == pytest.approx(0.0, abs=1e-12) and w[-1] == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(w[(z >= 0.05) & (z <= 0.97)], 1.0, atol=1e-12)
    assert w[25] == pytest.approx(0.5, abs=1e-9) and w[985] == pytest.approx(0.5, abs=1e-9)
    assert np.all(np.diff(w[:60]) >= -1e-15) and np.all(np.diff(w[960:]) <= 1e-15)
    # a place further in than the fade changes nothing
    far = slicing.limb_weights(P, rings, root_end=(0.0, 0.0, 0.5), tip_start=(0.0, 0.0, 0.5))
    assert np.array_equal(far, slicing.limb_weights(P, rings))
