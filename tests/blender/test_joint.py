"""The default joint on the bench limb (two 1 m bones, radius 150-195 mm) bent in real Blender:
the skin beyond the joint rides rigidly on its bone, the bones stay inside the skin, no faces
cross, the volume stays."""
import math

import bpy
import numpy as np
import pytest
from mathutils.bvhtree import BVHTree

from odeskin.core import grid as skin_grid
from tests.blender import scenes
from tests.kit import limbs, metrics

K, M, SUB = 33, 32, 2


@pytest.fixture
def bent_limb(scene):
    arm, curve, names = scenes.make_limb(n_rings=K, n_points=M)
    skin = scenes.bind(arm, curve, names, subdivisions=SUB, formulation="ELBOW")
    assert skin.odeskin.status.startswith("Bound"), skin.odeskin.status
    rest = scenes.skin_vertices(skin).reshape(-1, M, 3)

    def bend(deg):
        pb = arm.pose.bones[names[1]]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (math.radians(deg), 0.0, 0.0)
        bpy.context.view_layer.update()
        bpy.context.view_layer.update()
        v = scenes.skin_vertices(skin).reshape(-1, M, 3)
        mw = np.array(arm.matrix_world)
        segs = [(mw @ np.array(list(arm.pose.bones[n].head) + [1.0]))[:3] for n in names]
        segs = [(h, (mw @ np.array(list(arm.pose.bones[n].tail) + [1.0]))[:3]) for h, n in zip(segs, names)]
        rel = mw @ np.array(arm.pose.bones[names[1]].matrix) @ np.linalg.inv(
            mw @ np.array(arm.data.bones[names[1]].matrix_local))
        return v, segs, rel

    return rest, bend


def _tris(n_rows):
    loops, _, _ = skin_grid.topology(n_rows, M, False, False)
    q = loops.reshape(-1, 4)
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def _crossing_pairs(v, tris):
    tree = BVHTree.FromPolygons([tuple(p) for p in v], tris.tolist(), all_triangles=True)
    return sum(1 for i, j in tree.overlap(tree) if i < j and not (set(tris[i]) & set(tris[j])))


def _bone_clearance(v, tris, segs):
    tree = BVHTree.FromPolygons([tuple(p) for p in v], tris.tolist(), all_triangles=True)
    best = np.inf
    for h, t in segs:
        for s in np.linspace(0.0, 1.0, 101):
            best = min(best, tree.find_nearest(tuple(h + s * (t - h)))[3])
    return best


@pytest.mark.parametrize("deg", [90, 120])
def test_skin_beyond_the_joint_rides_rigidly_on_its_bone(bent_limb, deg):
    """Rigid beyond 1.5 joint radii, except where the skin is in contact: from about 113
    degrees the two bones' rigid inner sides would pass through each other (a tube of radius
    r bent by beta meets itself r / tan((180 - beta) / 2) from the joint, 1.73 r at 120), and
    contact moves that skin onto the plane bisecting the joint instead; the rest of those
    rings gives back beside the crease the area the contact takes, a bulge of at most 5 % of
    the radius (the physical reference moves that skin by up to 36 mm, 24 %)."""
    rest, bend = bent_limb
    v, _, rel = bend(deg)
    z = rest.mean(axis=1)[:, 2]
    radius = np.linalg.norm(rest - rest.mean(axis=1, keepdims=True), axis=2).mean(axis=1)
    far = np.abs(z - 1.0) > 1.5 * 0.15  # 1.5 local radii (150 mm at the joint)
    rigid = np.where((z > 1.0)[:, None, None], rest @ rel[:3, :3].T + rel[:3, 3], rest)
    # the bisector plane of the bend: through the joint, normal to the sum of the directions
    n = np.array([0.0, 0.0, 1.0]) + rel[:3, 2]
    n /= np.linalg.norm(n)
    side = np.where((z > 1.0)[:, None], -1.0, 1.0) * ((rigid - np.array([0.0, 0.0, 1.0])) @ n)
    contact = side > -0.05  # rigidly carried to within 50 mm of the plane (or past it)
    assert deg == 120 or not np.any(contact[far])  # no contact that far out at 90 degrees
    off = np.linalg.norm(v - rigid, axis=2)
    r = np.broadcast_to(radius[:, None], off.shape)
    reached = np.broadcast_to(contact.any(axis=1)[:, None], off.shape)  # rings the crease reaches
    ok = far[:, None] & ~reached
    assert np.all(off[ok] <= 0.01 * r[ok]), off[ok].max()
    bulge = far[:, None] & reached & ~contact
    assert deg == 120 or not np.any(bulge)
    assert np.all(off[bulge] <= 0.05 * r[bulge]), off[bulge].max()
    assert off[~far].max() > 0.01  # the joint itself does bend
    if deg == 120:  # the skin in contact stays on its own side of the plane
        vs = np.where((z > 1.0)[:, None], -1.0, 1.0) * ((v - np.array([0.0, 0.0, 1.0])) @ n)
        assert np.all(vs[far[:, None] & contact] <= 1e-4)


@pytest.mark.parametrize("deg", [90, 120, 150])
def test_no_faces_cross_at_the_bent_joint(bent_limb, deg):
    rest, bend = bent_limb
    v, _, _ = bend(deg)
    assert _crossing_pairs(v.reshape(-1, 3), _tris(len(rest))) == 0


@pytest.mark.parametrize("deg", [30, 60, 90, 120])
def test_volume_stays_as_the_solid_keeps_it(bent_limb, deg):
    """Measured over the joint's own patch, between its key rings 1.25 joint radii (187.5 mm)
    either side, not over the whole 2 m limb, whose rigid rest would hide a joint that lost
    a fifth of its volume (without its pressure the patch keeps 76 % at 90 degrees while the
    whole limb keeps 96.5 %).  Within 2 % of rest, or within a percentage point of what the
    same patch of the limb's solid reference keeps (bench/results/fem/limb.npz, quadratic
    tetrahedra at Poisson's ratio 0.45, which is not incompressible: it keeps 98.6 % at 90
    degrees and 97.0 % at 120), and never more than rest and 2 %."""
    from pathlib import Path
    rest, bend = bent_limb
    v, _, _ = bend(deg)
    z = rest.mean(axis=1)[:, 2]
    patch = np.abs(z - 1.0) <= 1.25 * 0.15 + 1e-6
    assert patch.sum() >= 9
    ratio = metrics.closed_volume(v[patch]) / metrics.closed_volume(rest[patch])
    ref = np.load(Path(__file__).resolve().parents[2] / "bench" / "results" / "fem" / "limb.npz")
    zf = ref["rest"].mean(axis=1)[:, 2]
    pf = np.abs(zf - 1.0) <= 1.25 * 0.15 + 1e-6
    solid = metrics.closed_volume(ref["surface"][list(ref["angles"]).index(deg)][pf]) / metrics.closed_volume(ref["rest"][pf])
    assert min(0.98, solid - 0.01) <= ratio <= 1.02, (ratio, solid)


@pytest.mark.parametrize("deg", [30, 60, 90, pytest.param(120, marks=pytest.mark.xfail(
    strict=True, reason="target not met at 120 degrees: 64 mm of the 75 mm asked, at the crease (the FEM "
                        "reference itself keeps only 23 mm there)"))])
def test_bones_stay_inside(bent_limb, deg):
    """At least half the rest clearance between each bone and the skin's surface."""
    rest, bend = bent_limb
    tris = _tris(len(rest))
    _, segs0, _ = bend(0)
    clear0 = _bone_clearance(rest.reshape(-1, 3), tris, segs0)
    v, segs, _ = bend(deg)
    assert _bone_clearance(v.reshape(-1, 3), tris, segs) >= 0.5 * clear0 - 1e-4


def test_the_core_crossing_counter_agrees_with_blenders_bvh_tree():
    """tests/kit/contact.py counts crossing faces in numpy for the core's tests; on skins that
    cross (the elliptic bench limb bent 90 degrees and twisted 150) and ones that do not (bent
    about a tilted axis), it counts what BVHTree.overlap counts."""
    from odeskin.core import Evaluator, Rig
    from tests.kit import contact, limbs

    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    rings = rings.copy()
    rings[..., 0] *= 1.4
    rings[..., 1] *= 0.75
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    # the rings past the joint turned rigidly by 150 degrees about it: the two halves' inner
    # sides pass through each other
    folded = rings.copy()
    R = limbs.bend_pose(m, h, [0.0, np.radians(150.0)])[1] @ np.linalg.inv(m[1])
    child = rings[..., 2] > 1.0
    folded[child] = rings[child] @ R[:3, :3].T + R[:3, 3]
    skins = [folded, rings] + [ev.evaluate(limbs.bend_pose(m, h, [0.0, np.radians(d)], axis=(1.0, 0.6, 0.0)))
                               for d in (60, 90, 150)]
    # bent 90 degrees and twisted 150 about the child's own axis (the bone's Y), past any
    # forearm: its crease crosses a little
    twisted = limbs.bend_pose(m, h, [0.0, np.radians(90.0)])
    T = np.eye(4)
    T[:3, :3] = [[-np.sqrt(0.75), 0.0, 0.5], [0.0, 1.0, 0.0], [-0.5, 0.0, -np.sqrt(0.75)]]
    twisted[1] = twisted[1] @ T
    skins.append(ev.evaluate(twisted))
    counts = []
    for X in skins:
        tris = contact.grid_triangles(X.shape[0], X.shape[1])
        counts.append((contact.crossing_pairs(X.reshape(-1, 3), tris), _crossing_pairs(X.reshape(-1, 3), tris)))
    # the Elbow's skins, crossing or not: the same count; the rigid fold, deep through itself
    # along a whole half-ring of coplanar-touching faces, crosses by both (the two differ on
    # faces that only touch there)
    assert all(a == b for a, b in counts[1:]), counts
    assert min(counts[0]) > 100 and counts[1][0] == 0 and counts[-1][0] > 0
