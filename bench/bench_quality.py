"""Joint quality and held-out poses: odeskin against Blender's Armature modifier.

    python bench/bench_quality.py [--out bench/results]

1. Joint quality on a two-bone limb at 30-150 degree bends and a 90 degree twist: volume ratio,
   smallest cross-section area ratio near the joint, intersecting triangle pairs (mathutils
   BVH overlap, neighbouring faces excluded), deviation from the rest rings at rest.
   The horse samples as shipped: deviation from their sculpted final/adjacent rings at that pose.
2. Held-out poses on a limb whose true skin is analytic at every angle (a flexor bulge that
   grows and a crease that deepens with the bend): odeskin sees only rest + final (interpolation)
   or rest + a 20 degree adjacent skin (extrapolation); RMS and max error at other angles.
"""
from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from common import (HUMAN_JOINTS, ROOT, SAMPLE_JOINTS, human_limb, Evaluator, Rig, add_armature_modifier, auto_weights, bone_clearance, bpy, limbs,
                    inner_side, sample_limb, surface_rms, surface_rms_halves,
                    falloff_weights, fresh, grid_mesh, make_armature, make_curve, markdown,
                    world_vertices)
from odeskin.core import grid as skin_grid, transforms as tf
from odeskin.core.elbow.thinning import FLESH_POISSON as THINNING  # the reference's, for the Thinning row
from tests.kit import metrics
from mathutils.bvhtree import BVHTree  # noqa: E402  (mathutils comes with bpy)

K, M, SUB = 33, 32, 2
LENGTHS = (1.0, 1.0)
RADIUS, BULGE = 0.15, 0.3
BENDS = (30, 60, 90, 120, 150)


# ------------------------------------------------------------------ scene
def rest_rings():
    rings, heads, tails, mats = limbs.tube(list(LENGTHS), n_rings=K, n_points=M, radius=RADIUS, bulge=BULGE)
    return rings, heads, tails, mats


def bind(arm, names, curve, skin, **kw):
    res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name, skin=skin,
                               subdivisions=SUB, **kw)
    assert res == {"FINISHED"}, res
    return bpy.data.objects[skin]


def set_pose(arm, names, bend_deg=0.0, twist_deg=0.0, bone=1, sign=1.0):
    for n in names:
        arm.pose.bones[n].rotation_mode = "XYZ"
        arm.pose.bones[n].rotation_euler = (0.0, 0.0, 0.0)
    arm.pose.bones[names[bone]].rotation_euler = (sign * math.radians(bend_deg), math.radians(twist_deg), 0.0)
    bpy.context.view_layer.update()  # odeskin rebuilds in depsgraph_update_post
    bpy.context.view_layer.update()  # and the written mesh is evaluated


def grid(ob, M=M):
    return world_vertices(ob).reshape(-1, M, 3)


def triangles(n_rows, M=M):
    loops, starts, _ = skin_grid.topology(n_rows, M, False, False)
    q = loops.reshape(-1, 4)
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def intersecting_pairs(verts, tris) -> int:
    tree = BVHTree.FromPolygons([tuple(v) for v in verts], tris.tolist(), all_triangles=True)
    n = 0
    for i, j in tree.overlap(tree):
        if i < j and not (set(tris[i]) & set(tris[j])):
            n += 1
    return n


def axis_deviation(g, arm, names):
    """Largest distance of a ring centre from the posed bones (how far the skin strays)."""
    dg = bpy.context.evaluated_depsgraph_get()
    a = arm.evaluated_get(dg)
    mw = np.array(a.matrix_world)
    heads = np.stack([mw[:3, :3] @ np.array(a.pose.bones[n].head) + mw[:3, 3] for n in names])
    tails = np.stack([mw[:3, :3] @ np.array(a.pose.bones[n].tail) + mw[:3, 3] for n in names])
    c = g.mean(axis=1)
    best = np.full(len(c), np.inf)
    for h, t in zip(heads, tails):
        ab = t - h
        tt = np.clip((c - h) @ ab / (ab @ ab), 0, 1)
        best = np.minimum(best, np.linalg.norm(h + tt[:, None] * ab - c, axis=1))
    return float(best.max())


def joint_clearance(g, arm, names, bone):
    """Smallest distance from the joint's two posed bones (bone - 1 and bone) to the surface of
    the ring grid g (rows, M, 3), the bones sampled at 101 points each."""
    a = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return float(bone_clearance(a, g.reshape(-1, 3), triangles(len(g), g.shape[1]),
                                names[bone - 1:bone + 1], samples=101))


def two_bone_limb():
    fresh()
    arm, names = make_armature(list(LENGTHS))
    rings, heads, tails, mats = rest_rings()
    curve = make_curve(rings)
    return dict(name="limb", label="two-bone limb", arm=arm, names=names, curve=curve, bone=1, sign=1.0)


def armature_twins(rest, ev, Mp, flip, arm, names, W):
    """The Armature modifier rows on the rest skin: LBS and DQS, automatic and falloff weights."""
    objs = {}
    for label, preserve, auto in (("Armature LBS, automatic weights", False, True),
                                  ("Armature DQS, automatic weights", True, True),
                                  ("Armature LBS, odeskin's falloff weights", False, False),
                                  ("Armature DQS, odeskin's falloff weights", True, False)):
        ob = grid_mesh(label, rest, ev.n_rows, Mp, flip)
        if auto:
            auto_weights(ob, arm).use_deform_preserve_volume = preserve
        else:
            add_armature_modifier(ob, arm, names, W, preserve)
        objs[label] = ob
    return objs


DEFAULT = "odeskin elbow (default)"
THIN = f"odeskin elbow, Thinning {THINNING}"
FEM_LABEL = "FEM reference (neo-Hookean solid)"


def bone_motion(arm, names):
    """World-space rest -> pose matrices of the chain's bones (nb, 4, 4)."""
    dg = bpy.context.evaluated_depsgraph_get()
    a = arm.evaluated_get(dg)
    mw = np.array(a.matrix_world)
    return np.stack([mw @ np.array(a.pose.bones[n].matrix) @ np.linalg.inv(mw @ np.array(a.data.bones[n].matrix_local))
                     for n in names])


def vertex_weights(ob, names):
    W = np.zeros((len(ob.data.vertices), len(names)))
    idx = {vg.index: names.index(vg.name) for vg in ob.vertex_groups if vg.name in names}
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group in idx:
                W[v.index, idx[g.group]] = g.weight
    s = W.sum(axis=1, keepdims=True)
    return W / np.where(s > 0, s, 1.0)


class CentersOfRotation:
    """Le and Hodgins 2016: each vertex turns by its blended quaternion about a centre p*
    (the area-weighted mean of the triangles whose weights are similar to its own, kernel
    sigma 0.1), and p* moves by linear blending: v' = R_q (v - p*) + LBS(p*)."""

    def __init__(self, rest, tris, W, sigma=0.1):
        self.rest, self.W = rest, W
        tw = W[tris].mean(axis=1)
        a, b, c = rest[tris[:, 0]], rest[tris[:, 1]], rest[tris[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        cen = (a + b + c) / 3
        nb = W.shape[1]
        num = np.zeros_like(rest)
        den = np.zeros(len(rest))
        for i0 in range(0, len(rest), 512):
            w = W[i0:i0 + 512]
            sim = np.zeros((len(w), len(tris)))
            for j in range(nb):
                for k in range(nb):
                    if j != k:
                        sim += (w[:, j, None] * w[:, k, None] * tw[None, :, j] * tw[None, :, k]
                                * np.exp(-((w[:, j, None] * tw[None, :, k] - w[:, k, None] * tw[None, :, j]) ** 2)
                                         / sigma ** 2))
            sw = sim * area[None, :]
            num[i0:i0 + 512] = sw @ cen
            den[i0:i0 + 512] = sw.sum(axis=1)
        ok = den > 1e-12
        self.centre = np.where(ok[:, None], num / np.where(ok, den, 1.0)[:, None], rest)

    def deform(self, Mrel):
        W = self.W
        q = np.stack([_quat(m[:3, :3]) for m in Mrel])
        q = q * np.where(q @ q[0] < 0, -1.0, 1.0)[:, None]
        qb = W @ q
        qb /= np.linalg.norm(qb, axis=1, keepdims=True)
        R = np.stack([_quat_matrix(x) for x in qb])
        ph = np.concatenate([self.centre, np.ones((len(self.centre), 1))], axis=1)
        lbs = np.einsum("vj,jik,vk->vi", W, Mrel[:, :3, :], ph)
        return np.einsum("vij,vj->vi", R, self.rest - self.centre) + lbs


def _quat(R):
    w = np.sqrt(max(0.0, 1 + np.trace(R))) / 2
    if w > 1e-6:
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    i = int(np.argmax(np.diag(R)))
    j, k = (i + 1) % 3, (i + 2) % 3
    x = np.sqrt(max(0.0, 1 + R[i, i] - R[j, j] - R[k, k])) / 2
    q = np.zeros(4)
    q[0] = (R[k, j] - R[j, k]) / (4 * x)
    q[1 + i], q[1 + j], q[1 + k] = x, (R[j, i] + R[i, j]) / (4 * x), (R[k, i] + R[i, k]) / (4 * x)
    return q


def _quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


COR = "Centers of Rotation, automatic weights"
FEM_ANGLES = (30, 60, 90, 120)


def fem_reference(name):
    """The cached FEM surfaces by angle, and their rest (the FEM's skin rings)."""
    path = ROOT / "bench" / "results" / "fem" / f"{name}.npz"
    d = np.load(path) if path.exists() else None
    if d is None or "penalty" not in d.files:  # none, or not this reference's
        return None, None
    return {int(a): s for a, s in zip(d["angles"], d["surface"])}, d["rest"]


def bend_toward(arm, names, bone, pose):
    """The direction, at rest and across the limb, toward which the joint bends: the child's
    tail moved by a 90 degree bend, less its part along the parent bone."""
    mw = np.array(arm.matrix_world)

    def tail():
        p = np.array(list(arm.pose.bones[names[bone]].tail) + [1.0])
        return (mw @ p)[:3]

    pose(0.0)
    t0 = tail()
    pose(90.0)
    t1 = tail()
    pose(0.0)
    b = arm.data.bones[names[bone - 1]]
    d = mw[:3, :3] @ np.array(b.tail_local - b.head_local)
    d /= np.linalg.norm(d)
    v = (t1 - t0) - ((t1 - t0) @ d) * d
    return v / np.linalg.norm(v)


def quality(limb, reach=None):
    """Every deformer on `limb` at BENDS and a twist; `reach`: the default's Joint Reach (its
    own default when None)."""
    from odeskin import live
    arm, names, curve = limb["arm"], limb["names"], limb["curve"]
    bone, sign = limb["bone"], limb["sign"]
    Mp = len(curve.data.splines[0].points)
    objs = {}
    for label, form in ((DEFAULT, "ELBOW"), ("odeskin joint frame", "JOINT_FRAME"),
                        ("odeskin plain (paper)", "PLAIN")):
        kw = {"joint_reach": reach} if reach is not None and form == "ELBOW" else {}
        res = bpy.ops.odeskin.bind(armature=arm.name, bones=",".join(names), curve=curve.name,
                                   skin=f"q_{form}", subdivisions=SUB, model="LINEAR", formulation=form, **kw)
        assert res == {"FINISHED"}, res
        objs[label] = bpy.data.objects[f"q_{form}"]
        objs[label].hide_render = False
        if form == "ELBOW":  # and the Elbow with its flesh thinning at the reference's Poisson's ratio
            kw = dict(kw, thinning=THINNING)
            res = bpy.ops.odeskin.bind(armature=arm.name, bones=",".join(names), curve=curve.name,
                                       skin="q_ELBOW_thin", subdivisions=SUB, model="LINEAR", formulation=form, **kw)
            assert res == {"FINISHED"}, res
            objs[THIN] = bpy.data.objects["q_ELBOW_thin"]
    ev = live.evaluator(objs[DEFAULT])
    rig = ev.rig
    set_pose(arm, names, bone=bone)
    rest = grid(objs[DEFAULT], Mp)
    flip = skin_grid.outward_flip(rig.rest_rings)
    W = falloff_weights(rig, ev)
    objs.update(armature_twins(rest, ev, Mp, flip, arm, names, W))
    set_pose(arm, names, bone=bone)
    ref = {k: grid(o, Mp) for k, o in objs.items()}
    tris = triangles(ev.n_rows, Mp)
    cor = CentersOfRotation(rest.reshape(-1, 3), tris,
                            vertex_weights(objs["Armature LBS, automatic weights"], names))
    ref[COR] = rest
    fem_ref, fem_rest = fem_reference(limb.get("name", ""))
    posing = limb.get("pose") or (lambda deg, tw=0.0: set_pose(arm, names, deg, tw, bone=bone, sign=sign))
    toward = bend_toward(arm, names, bone, posing)
    # back to the rest pose for the rest clearances: bend_toward leaves the joint at a bend of
    # 0, which a joint counted from straight that rests bent (the MakeHuman elbow, 49 degrees)
    # does not rest at; measured there, its straightened bones poked out of the rest skin
    set_pose(arm, names, bone=bone)
    inner_skin = inner_side(rest, rig.heads, rig.tails, toward)
    inner_fem = inner_side(fem_rest, rig.heads, rig.tails, toward) if fem_rest is not None else None
    labels = list(objs) + [COR]
    joint = np.array(arm.matrix_world) @ np.array(list(arm.data.bones[names[bone]].head_local) + [1.0])
    blen = arm.data.bones[names[bone]].length
    jr = np.nonzero(np.linalg.norm(rest.mean(axis=1) - joint[:3], axis=1) <= 0.25 * blen)[0]
    vol0 = metrics.closed_volume(rest)
    clear0 = joint_clearance(rest, arm, names, bone)
    fem_clear0 = joint_clearance(rig.rest_rings, arm, names, bone)  # the FEM's rest: the rings
    fem_clear = {}
    area0 = metrics.ring_areas(rest)
    radius = np.linalg.norm(rest - rest.mean(axis=1, keepdims=True), axis=2).mean(axis=1)
    rest_b = limb.get("rest_deg", 0.0)  # a MakeHuman joint's bend is its bones' angle, and it rests bent
    poses = [(f"{b} deg bend", b, 0) for b in BENDS] + [("90 deg twist", rest_b, 90)]
    table = {k: {} for k in labels}
    physics = {k: {} for k in labels}
    for name, b, tw in poses:
        posing(b, tw)
        grids = {k: grid(o, Mp) for k, o in objs.items()}
        grids[COR] = cor.deform(bone_motion(arm, names)).reshape(rest.shape)
        for k, g in grids.items():
            table[k][name] = (metrics.closed_volume(g) / vol0,
                              float(np.min(metrics.ring_areas(g)[jr] / area0[jr])),
                              intersecting_pairs(g.reshape(-1, 3), tris),
                              axis_deviation(g, arm, names),
                              joint_clearance(g, arm, names, bone) / clear0)
            if fem_ref is not None and tw == 0 and b in fem_ref:
                physics[k][b] = surface_rms_halves(g, fem_ref[b], inner_skin, inner_fem)
        if fem_ref is not None and tw == 0 and b in fem_ref:
            fem_clear[name] = joint_clearance(fem_ref[b], arm, names, bone) / fem_clear0
        print(f"  measured {limb['label']}: {name}", flush=True)
    rest_dev = {k: float(np.abs(ref[k][::SUB] - rig.rest_rings).max()) for k in objs}
    still = cor.deform(np.stack([np.eye(4)] * len(names))).reshape(rest.shape)
    rest_dev[COR] = float(np.abs(still[::SUB] - rig.rest_rings).max())
    set_pose(arm, names, bone=bone)
    info = (f"{rig.rest_rings.shape[0]} rings x {Mp} points, {ev.n_rows} x {Mp} skin vertices, "
            f"skin radius {radius.min() * 1000:.0f}-{radius.max() * 1000:.0f} mm, "
            f"limb length {sum(arm.data.bones[n].length for n in names):.2f} m")
    limb["physics"] = physics
    limb["fem_clear"] = fem_clear
    limb.update(cor=cor, flip=flip, n_rows=ev.n_rows, fem=fem_ref, fem_rest=fem_rest)
    return objs, table, poses, rest_dev, arm, names, info


SPACE_REACH = (1.25, 2.5)  # the planes across the bones, in joint radii from the joint (the key rings, and twice)


def volume_in_space(objs, arm, names, limb):
    """The bench limb's volume in space between two planes across the bones, each the same
    distance from the joint (the default's key rings, 1.25 joint radii, and twice that), over
    its rest volume there, for every deformer and the physical reference: what the flesh
    keeps round the joint, whichever material lies in it (the solid's flesh slides along the
    limb, through the planes)."""
    fem = limb.get("fem")
    if not fem:
        return None
    rest = {k: grid(o) for k, o in objs.items()}
    rest[COR] = rest[DEFAULT]
    fem_rest = limb["fem_rest"]
    J, up = np.array([0.0, 0.0, LENGTHS[0]]), np.array([0.0, 0.0, 1.0])
    res = {k: {} for k in list(objs) + [COR, FEM_LABEL]}
    z = rest[DEFAULT].mean(axis=1)[:, 2]
    zf = fem_rest.mean(axis=1)[:, 2]
    for reach in SPACE_REACH:
        S = reach * RADIUS
        assert np.isclose(np.abs(z - J[2]), S).sum() == 2  # rows on both planes: the rest slab is exact
        v0 = {k: metrics.closed_volume(g[np.abs(z - J[2]) <= S + 1e-9]) for k, g in rest.items()}
        v0[FEM_LABEL] = metrics.closed_volume(fem_rest[np.abs(zf - J[2]) <= S + 1e-9])
        for b in FEM_ANGLES:
            if b not in fem:
                continue
            set_pose(arm, names, b)
            mw = np.array(arm.matrix_world)
            pb = arm.pose.bones[names[1]]
            down = mw[:3, :3] @ np.array(pb.tail - pb.head)  # the child bone's posed direction
            down /= np.linalg.norm(down)
            planes = [(-up, S - up @ J), (down, S + down @ J)]
            grids = {k: grid(o) for k, o in objs.items()}
            grids[COR] = limb["cor"].deform(bone_motion(arm, names)).reshape(rest[DEFAULT].shape)
            grids[FEM_LABEL] = np.asarray(fem[b])
            for k, g in grids.items():
                res[k][(reach, b)] = metrics.volume_between_planes(g, planes) / v0[k]
    set_pose(arm, names)
    return res


def volume_in_space_table(res):
    if res is None:
        return "(no FEM reference cached: run bench/bench_physics.py)"
    cols = sorted(next(iter(res.values())))
    return ("#### Volume in space round the joint, between two planes across the bones the same distance from it, "
            "over rest (the solid's flesh slides through them along the limb)\n\n"
            + markdown(["deformer"] + [f"{b} deg, planes {r:g} radii out" for r, b in cols],
                       [[k] + [f"{v[c] * 100:.1f} %" for c in cols] for k, v in res.items()]))


def physics_table(physics):
    """RMS surface distance to the FEM reference, mm, per deformer and bend: the whole
    surface, and its outer and inner halves (away from and toward the bend, by rest position)."""
    cols = [a for a in FEM_ANGLES if any(a in v for v in physics.values())]
    if not cols:
        return "(no FEM reference cached: run bench/bench_physics.py)"
    out = []
    for part, title in ((0, "whole surface"), (1, "outer half (away from the bend)"),
                        (2, "inner half (toward the bend)")):
        best = {a: min(v[a][part] for k, v in physics.items() if not k.startswith("odeskin") and a in v)
                for a in cols}
        rows = [[k] + [f"{v[a][part] * 1000:.2f}" for a in cols] for k, v in physics.items()]
        if part == 0:
            rows.append(["best of the others / 2 (the goal)"] + [f"{best[a] * 500:.2f}" for a in cols])
        default = physics.get(DEFAULT)
        if default is not None:
            rows.append(["odeskin's default / the best of the others"]
                        + [f"{default[a][part] / best[a]:.2f}" for a in cols])
        thin = physics.get(THIN)
        if thin is not None:
            rows.append([f"{THIN} / the best of the others"]
                        + [f"{thin[a][part] / best[a]:.2f}" for a in cols])
        out.append(f"#### RMS surface distance to the physical (FEM) reference, {title}, mm\n\n"
                   + markdown(["deformer"] + [f"{a} deg bend" for a in cols], rows))
    return "\n\n".join(out)


SCULPTED = {  # sample: (rest curves, sculpted curves, model, frame of the sculpted pose)
    "horse_front_leg": ("FrontLeg.rest", "FrontLeg.final", "final", 40),
    "horse_rear_leg": ("RearLeg.rest", "RearLeg.adjacent", "adjacent", 10),
}


def sculpted_deviation(name):
    """Largest deviation from the rest rings at rest and from the sculpted final/adjacent rings
    at their pose, on a sample as shipped (its own model and animation), with the Armature
    modifier's rows built on the same rest skin."""
    from common import enable_addon
    from odeskin import adapter, live
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    enable_addon()
    rest_name, target_name, what, frame = SCULPTED[name]
    scene = bpy.context.scene
    scene.frame_set(1)
    curve = bpy.data.objects[rest_name]
    skin = next(o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound and o.odeskin.curve == curve)
    for o in bpy.data.objects:
        if o.type == "MESH" and o != skin:
            o.odeskin.live = False
    arm = skin.odeskin.armature
    names = skin.odeskin.bound_chain.split("\n")
    Mp = len(curve.data.splines[0].points)
    sub = skin.odeskin.subdivisions
    ev = live.evaluator(skin)
    rest = grid(skin, Mp)
    flip = skin_grid.outward_flip(ev.rig.rest_rings)
    W = falloff_weights(ev.rig, ev)
    objs = {f"odeskin ({skin.odeskin.model.lower()} model, default)": skin}
    objs.update(armature_twins(rest, ev, Mp, flip, arm, names, W))
    scene.frame_set(1)
    rest_rings = adapter.read_rings(curve)
    at_rest = {k: float(np.abs(grid(o, Mp)[::sub] - rest_rings).max()) for k, o in objs.items()}
    scene.frame_set(frame)
    target = adapter.read_rings(bpy.data.objects[target_name])
    at_target = {k: float(np.abs(grid(o, Mp)[::sub] - target).max()) for k, o in objs.items()}
    length = sum(arm.data.bones[n].length for n in names)
    return what, frame, length, at_rest, at_target


def sculpted_table(results):
    header, cols = ["deformer"], []
    for name, (what, frame, length, at_rest, at_target) in results.items():
        header += [f"{name}: rest", f"{name}: {what} (frame {frame})"]
        cols.append((at_rest, at_target))
    labels = list(next(iter(results.values()))[3])
    # the odeskin row's label names the model, which differs per sample
    rows = []
    for i in range(len(labels)):
        row = []
        for at_rest, at_target in cols:
            k = list(at_rest)[i]
            row += [f"{at_rest[k] * 1000:.2f}", f"{at_target[k] * 1000:.2f}"]
        rows.append(["odeskin (the sample's model, default)" if i == 0 else labels[i]] + row)
    return ("#### Largest deviation from the rest rings at rest and from the sculpted rings at their "
            "pose (mm)\n\n" + markdown(header, rows))


FEM_ROW = "physical reference (FEM)"


def quality_tables(table, poses, rest_dev, fem_clear=None):
    cols = [p[0] for p in poses]
    clear = [[k] + [f"{table[k][c][4] * 100:.0f} %" for c in cols] for k in table]
    if fem_clear:
        clear.append([FEM_ROW] + [f"{fem_clear[c] * 100:.0f} %" if c in fem_clear else "-" for c in cols])
    vol = [[k] + [f"{(table[k][c][0] - 1) * 100:+.1f} %" for c in cols] for k in table]
    area = [[k] + [f"{table[k][c][1] * 100:.1f} %" for c in cols] for k in table]
    inter = [[k] + [str(table[k][c][2]) for c in cols] for k in table]
    dev = [[k, f"{rest_dev[k]:.2e}"] for k in table]
    axis = [[k] + [f"{table[k][c][3] * 1000:.0f}" for c in cols] for k in table]
    return ("#### Volume change from rest\n\n" + markdown(["deformer"] + cols, vol)
            + "\n\n#### Smallest cross-section area near the joint (share of rest)\n\n"
            + markdown(["deformer"] + cols, area)
            + "\n\n#### Intersecting triangle pairs\n\n" + markdown(["deformer"] + cols, inter)
            + "\n\n#### Largest distance of a ring centre from the bones (mm; 0 at rest)\n\n"
            + markdown(["deformer"] + cols, axis)
            + "\n\n#### Smallest distance from the joint's bones to the skin (share of rest; "
              "the target: at least 50 %)\n\n"
            + markdown(["deformer"] + cols, clear)
            + "\n\n#### Largest deviation from the rest rings at the rest pose (m)\n\n"
            + markdown(["deformer", "max deviation"], dev))


# ------------------------------------------------------------ 2. held-out poses
THETA_F, THETA_A = 120.0, 20.0
TWO_INTERP, TWO_EXTRAP = (THETA_A, THETA_F), (THETA_A, 60.0)  # Several Poses: two sculpts
HELD_INTERP = (30.0, 60.0, 90.0)
HELD_EXTRAP = (40.0, 60.0, 90.0, 120.0)


def truth(s, theta_deg, joint_rv_unit):
    """The analytic skin at bend theta: rings turn about the joint over +-0.45 of a bone, a
    flexor bulge on the inner side of the upper bone grows linearly, a crease at the inner
    joint deepens with the square of the bend."""
    theta = math.radians(theta_deg)
    frac = theta / math.radians(THETA_F)
    ang = 2 * np.pi * np.arange(M) / M
    r = np.full(len(s), RADIUS)
    ends = np.concatenate([[0.0], np.cumsum(LENGTHS)])
    for a, b in zip(ends[:-1], ends[1:]):
        tt = np.clip((s - a) / (b - a), 0, 1)
        r = r + BULGE * RADIUS * np.sin(np.pi * tt) ** 2
    d = np.stack([np.cos(ang), np.sin(ang)], -1)  # ring directions in the XY plane
    # inner side of the bend: the side the distal bone turns toward
    inner_dir = np.cross(joint_rv_unit, [0.0, 0.0, 1.0])[:2]
    inner = np.maximum(d @ inner_dir, 0.0) ** 2
    bulge = 0.035 * frac * np.exp(-((s - 0.6) / 0.18) ** 2)
    crease = 0.025 * frac ** 2 * np.exp(-((s - 1.0) / 0.07) ** 2)
    rr = r[:, None] + (bulge - crease)[:, None] * inner[None, :]
    P = np.stack([rr * d[None, :, 0], rr * d[None, :, 1], np.broadcast_to(s[:, None], rr.shape)], -1)
    g = np.clip((s - (LENGTHS[0] - 0.45)) / 0.9, 0, 1)
    g = g * g * (3 - 2 * g)
    J = np.array([0.0, 0.0, LENGTHS[0]])
    R = tf.exp_rotation(np.asarray(joint_rv_unit)[None, :] * (theta * g)[:, None])
    return np.einsum("kij,kmj->kmi", R, P - J) + J


def corrective_key(ob, target_grid, name, probe=1e-3):
    """A pose-space corrective shape key for the current pose: target minus the deformed skin,
    taken back to rest space through the modifier's own per-vertex linear map (LBS and DQS both
    move a vertex by an affine map of its rest position), measured with three probe keys."""
    if ob.data.shape_keys is None:
        ob.shape_key_add(name="Basis")
    co = np.empty(len(ob.data.vertices) * 3)
    ob.data.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    base = grid(ob).reshape(-1, 3)
    key = ob.shape_key_add(name="probe")
    key.value = 1.0
    A = np.empty((len(co), 3, 3))
    for i in range(3):
        step = np.zeros(3)
        step[i] = probe
        key.data.foreach_set("co", (co + step).reshape(-1))
        bpy.context.view_layer.update()
        A[:, :, i] = (grid(ob).reshape(-1, 3) - base) / probe
    delta = np.linalg.solve(A, (target_grid.reshape(-1, 3) - base)[..., None])[..., 0]
    key.name = name
    key.data.foreach_set("co", (co + delta).reshape(-1))
    key.slider_max = 10.0
    key.value = 0.0
    bpy.context.view_layer.update()
    return key


def drive_by_joint_angle(key, arm, bone, sculpt_deg, clamp):
    """Drive a corrective key by the joint's bend, as a rigger would: angle / sculpt angle."""
    fc = key.driver_add("value")
    drv = fc.driver
    drv.type = "SCRIPTED"
    var = drv.variables.new()
    var.name, var.type = "bend", "TRANSFORMS"
    t = var.targets[0]
    t.id, t.bone_target = arm, bone
    t.transform_type, t.transform_space = "ROT_X", "LOCAL_SPACE"
    ratio = f"bend / {math.radians(sculpt_deg)!r}"
    drv.expression = f"min(max({ratio}, 0.0), 1.0)" if clamp else f"max({ratio}, 0.0)"
    return fc


def held_out():
    fresh()
    arm, names = make_armature(list(LENGTHS))
    set_pose(arm, names, 10.0)
    dg = bpy.context.evaluated_depsgraph_get()
    pb = arm.evaluated_get(dg).pose.bones[names[1]]
    Mrel = np.array(pb.matrix) @ np.linalg.inv(np.array(arm.data.bones[names[1]].matrix_local))
    axis = tf.log_rotation(Mrel[None, :3, :3])[0]
    axis /= np.linalg.norm(axis)
    s_in = np.linspace(0.0, sum(LENGTHS), K)
    rings0 = truth(s_in, 0.0, axis)
    rings, heads, tails, mats = rest_rings()
    assert np.abs(rings0 - rings).max() < 1e-9  # the truth at rest is the rest skin
    set_pose(arm, names)
    curve = make_curve(rings0, "Rest")
    make_curve(truth(s_in, THETA_F, axis), "Final")
    make_curve(truth(s_in, THETA_A, axis), "Adjacent")
    scene = bpy.context.scene
    objs = {}
    for form in ("JOINT_FRAME", "PLAIN"):
        tag = "joint frame" if form == "JOINT_FRAME" else "plain"
        set_pose(arm, names, THETA_F)
        objs[f"odeskin interpolation, {tag}"] = bind(
            arm, names, curve, f"interp_{form}", formulation=form, model="INTERPOLATION",
            pose_shape_curve="Final", pose_frame=scene.frame_current)
        set_pose(arm, names, THETA_A)
        objs[f"odeskin extrapolation, {tag}"] = bind(
            arm, names, curve, f"extrap_{form}", formulation=form, model="EXTRAPOLATION",
            pose_shape_curve="Adjacent", pose_frame=scene.frame_current)
    # Several Poses: two sculpts each (the interpolation study: 20 and 120 degrees; the
    # extrapolation study: 20 and 60), read at keyed frames, then the keys are taken away
    make_curve(truth(s_in, TWO_EXTRAP[1], axis), "Second")
    for f, th in ((101, THETA_A), (102, THETA_F), (103, TWO_EXTRAP[1])):
        pb = arm.pose.bones[names[1]]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (math.radians(th), 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=f)
    objs["odeskin several poses (20 + 120 deg), joint frame"] = bind(
        arm, names, curve, "two_interp", formulation="JOINT_FRAME", model="SEVERAL_POSES",
        pose_shape_curve="Adjacent", pose_frame=101, more_pose_shapes="Final:102", extrapolation_limit=1.0)
    objs["odeskin several poses (20 + 60 deg), joint frame"] = bind(
        arm, names, curve, "two_extrap", formulation="JOINT_FRAME", model="SEVERAL_POSES",
        pose_shape_curve="Adjacent", pose_frame=101, more_pose_shapes="Second:103")
    arm.animation_data_clear()
    scene.frame_set(1)
    rig = Rig(rings, heads, tails, mats, D_bind=1.0)
    ev = Evaluator(rig, SUB)
    rest = ev.evaluate(mats)
    flip = skin_grid.outward_flip(rings)
    W = falloff_weights(rig, ev)
    set_pose(arm, names)
    twins = {}
    for label, preserve in (("Armature LBS (rest only)", False), ("Armature DQS (rest only)", True),
                            ("Armature LBS + corrective key (final)", False),
                            ("Armature LBS + corrective key (adjacent)", False),
                            ("Armature DQS + corrective key (final)", True),
                            ("Armature DQS + corrective key (adjacent)", True),
                            ("Armature LBS + two corrective keys (interpolation)", False),
                            ("Armature LBS + two corrective keys (extrapolation)", False)):
        ob = grid_mesh(label, rest, ev.n_rows, M, flip)
        add_armature_modifier(ob, arm, names, W, preserve)
        twins[label] = ob
    s_out = np.linspace(0.0, sum(LENGTHS), ev.n_rows)
    keys = {}
    for mode in ("LBS", "DQS"):
        for which, theta, clamp in (("final", THETA_F, True), ("adjacent", THETA_A, False)):
            set_pose(arm, names, theta)
            ob = twins[f"Armature {mode} + corrective key ({which})"]
            keys[mode, which] = corrective_key(ob, truth(s_out, theta, axis), which.capitalize())
            drive_by_joint_angle(keys[mode, which], arm, names[1], theta, clamp)
    # two corrective keys per study, driven the usual way: the first rises to its pose and falls
    # to the second's, the second rises from the first's pose (clamped at 1 when interpolating)
    for which, (a, b), clamp in (("interpolation", TWO_INTERP, True), ("extrapolation", TWO_EXTRAP, False)):
        ob = twins[f"Armature LBS + two corrective keys ({which})"]
        ra, rb = math.radians(a), math.radians(b)
        for th, name in ((a, "First"), (b, "Second")):
            set_pose(arm, names, th)
            key = corrective_key(ob, truth(s_out, th, axis), name)
            fc = drive_by_joint_angle(key, arm, names[1], th, clamp)
            up, down = f"bend / {ra!r}", f"({rb!r} - bend) / {rb - ra!r}"
            second = f"(bend - {ra!r}) / {rb - ra!r}"
            fc.driver.expression = (f"max(0.0, min({up}, {down}))" if name == "First"
                                    else f"min(max({second}, 0.0), 1.0)" if clamp else f"max({second}, 0.0)")
    results = {}
    for which, angles, sculpt in (("interpolation", (0.0,) + HELD_INTERP + (THETA_F,), THETA_F),
                                  ("extrapolation", (0.0, THETA_A) + HELD_EXTRAP, THETA_A)):
        two = "20 + 120" if which == "interpolation" else "20 + 60"
        rows = {k: v for k, v in objs.items() if which in k or two in k}
        rows.update({k: v for k, v in twins.items() if "rest only" in k})
        sculpted = "final" if which == "interpolation" else "adjacent"
        for mode in ("LBS", "DQS"):
            rows[f"Armature {mode} + corrective key"] = twins[f"Armature {mode} + corrective key ({sculpted})"]
        rows["Armature LBS + two corrective keys"] = twins[f"Armature LBS + two corrective keys ({which})"]
        key = keys["LBS", sculpted]
        res = {k: {} for k in rows}
        for th in angles:
            set_pose(arm, names, th)  # the key follows through its driver
            want_value = min(th / sculpt, 1.0) if which == "interpolation" else th / sculpt
            assert abs(key.value - want_value) < 1e-5, (key.value, want_value)
            want = truth(s_out, th, axis)
            for k, o in rows.items():
                err = np.linalg.norm(grid(o) - want, axis=-1)
                res[k][th] = (float(np.sqrt(np.mean(err ** 2))), float(err.max()))
        results[which] = (angles, res)
    set_pose(arm, names)
    return results


SCULPT_TRAIN = (40, 110)  # the FEM poses Several Poses is given


def physics_sculptor():
    """Physics as the sculptor: the converged FEM surface at 40 and 110 degrees given to
    Several Poses as its two pose shapes, on the bench limb; every deformer measured against
    the FEM at the held-out angles (30-120 every 10 degrees, the two given ones left out)."""
    path = ROOT / "bench" / "results" / "fem" / "limb_all.npz"
    if not path.exists():
        return None
    d = np.load(path)
    fem_at = {int(a): s for a, s in zip(d["angles"], d["surface"])}
    if not all(a in fem_at for a in SCULPT_TRAIN):
        return None
    limb = two_bone_limb()
    arm, names, curve = limb["arm"], limb["names"], limb["curve"]
    rings = rest_rings()[0]
    assert np.abs(d["rest"][::2] - rings).max() < 1e-9  # the FEM's rest rings, every other, are the skin's
    for a in SCULPT_TRAIN:  # the FEM's surface at the skin's own rings (every other FEM ring)
        make_curve(fem_at[a][::2], f"FEM{a}")
    for f, a in zip((101, 102), SCULPT_TRAIN):
        pb = arm.pose.bones[names[1]]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (math.radians(a), 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=f)
    sculpt = f"odeskin several poses, the FEM at {SCULPT_TRAIN[0]} + {SCULPT_TRAIN[1]} deg"
    objs = {sculpt: bind(arm, names, curve, "fem_sculpt", model="SEVERAL_POSES",
                         pose_shape_curve=f"FEM{SCULPT_TRAIN[0]}", pose_frame=101,
                         more_pose_shapes=f"FEM{SCULPT_TRAIN[1]}:102", extrapolation_limit=1.0)}
    arm.animation_data_clear()
    bpy.context.scene.frame_set(1)
    objs[DEFAULT] = bind(arm, names, curve, "fem_default", model="LINEAR")
    from odeskin import live
    ev = live.evaluator(objs[DEFAULT])
    set_pose(arm, names)
    rest = grid(objs[DEFAULT])
    flip = skin_grid.outward_flip(ev.rig.rest_rings)
    twins = armature_twins(rest, ev, M, flip, arm, names, falloff_weights(ev.rig, ev))
    objs.update({k: v for k, v in twins.items() if "automatic" in k})
    set_pose(arm, names)
    cor = CentersOfRotation(rest.reshape(-1, 3), triangles(ev.n_rows),
                            vertex_weights(objs["Armature LBS, automatic weights"], names))
    held = [a for a in sorted(fem_at) if a not in SCULPT_TRAIN]
    res = {k: {} for k in list(objs) + [COR]}
    for a in sorted(fem_at):
        set_pose(arm, names, a)
        grids = {k: grid(o) for k, o in objs.items()}
        grids[COR] = cor.deform(bone_motion(arm, names)).reshape(rest.shape)
        for k, g in grids.items():
            res[k][a] = surface_rms(g, fem_at[a])
    set_pose(arm, names)
    return held, res


def physics_sculptor_table(result):
    if result is None:
        return "(no FEM reference at every 10 degrees cached: run bench/bench_physics.py)"
    held, res = result
    cols = sorted(next(iter(res.values())))
    others = [k for k in res if not k.startswith("odeskin")]
    best = {a: min(res[k][a] for k in others) for a in cols}
    rows = [[k] + [f"{v[a] * 1000:.2f}" + ("*" if a in SCULPT_TRAIN else "") for a in cols]
            + [f"{np.sqrt(np.mean([v[a] ** 2 for a in held])) * 1000:.2f}"] for k, v in res.items()]
    sc = next(k for k in res if "several poses" in k)
    ratio = [res[sc][a] / best[a] for a in cols]
    rows.append(["several poses / the best Armature row"] + [f"{r:.2f}" for r in ratio]
                + [f"{max(r for a, r in zip(cols, ratio) if a in held):.2f} (largest held out)"])
    return ("#### RMS surface distance to the FEM, mm (* the angles Several Poses is given)\n\n"
            + markdown(["deformer"] + [f"{a} deg" for a in cols] + ["held out, RMS over angles"], rows))


def held_out_tables(results):
    out = []
    for which, (angles, res) in results.items():
        cols = [f"{a:g} deg" + (" (rest)" if a == 0 else " (final)" if a == THETA_F and which == "interpolation"
                                else " (adjacent)" if a == THETA_A and which == "extrapolation" else "")
                for a in angles]
        rows = [[k] + [f"{res[k][a][0] * 1000:.2f} / {res[k][a][1] * 1000:.2f}" for a in angles] for k in res]
        out.append(f"#### {which.capitalize()}: RMS / max error against the true skin (mm, limb 2 m)\n\n"
                   + markdown(["deformer"] + cols, rows))
    return "\n\n".join(out)


# ------------------------------------------------------------------ pictures
def plots(table, poses, results, out):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("  (matplotlib not installed: no plots)")
        return []
    files = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2))
    bends = [p for p in poses if "bend" in p[0]]
    default = next(k for k in table if "(default)" in k)
    others = [k for k in table if k != default]
    styles = {k: dict(lw=1.3, ls=("-", "--", ":", "-.")[i % 4], marker="o^vsDP"[i % 6], ms=5, zorder=2)
              for i, k in enumerate(others)}
    # odeskin's default drawn last, thick and black, so rows that match it do not hide it
    styles[default] = dict(lw=3.0, color="black", marker="s", ms=7, zorder=10)
    for k in others + [default]:
        xs = [p[1] for p in bends]
        st = styles[k]
        axes[0].plot(xs, [(table[k][p[0]][0] - 1) * 100 for p in bends], label=k, **st)
        axes[1].plot(xs, [table[k][p[0]][1] * 100 for p in bends], label=k, **st)
        axes[2].plot(xs, [table[k][p[0]][2] for p in bends], label=k, **st)
    axes[0].set_ylabel("volume change from rest (%)")
    axes[1].set_ylabel("smallest joint cross-section (% of rest)")
    axes[2].set_ylabel("intersecting triangle pairs")
    for ax in axes:
        ax.set_xlabel("bend (degrees)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "joint_quality.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, (which, (angles, res)) in zip(axes, results.items()):
        for k in res:
            ax.plot(angles, [res[k][a][0] * 1000 for a in angles], marker="o", label=k)
        ax.set_title(which)
        ax.set_xlabel("bend (degrees)")
        ax.set_ylabel("RMS error (mm, log scale above 1)")
        ax.set_yscale("symlog", linthresh=1.0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    files.append(out / "held_out.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)
    return files


def _stick(name, points, radius, color):
    """A poly curve with a round bevel through points (n, 3): bones and outlines in renders."""
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    cu.bevel_depth = radius
    cu.bevel_resolution = 2
    sp = cu.splines.new("POLY")
    sp.points.add(len(points) - 1)
    sp.points.foreach_set("co", np.hstack([points, np.ones((len(points), 1))]).reshape(-1))
    ob = bpy.data.objects.new(name, cu)
    ob.color = color
    bpy.context.scene.collection.objects.link(ob)
    return ob


def bend_section(g):
    """Where the skin grid (rows, M, 3) crosses the bend plane x = 0: the outline of the bent
    limb seen from the side, one polyline per side (front and back of the bend)."""
    sides = ([], [])
    for ring in g:
        x = ring[:, 0]
        nxt = np.roll(np.arange(len(ring)), -1)
        cut = np.flatnonzero((x > 0) != (x[nxt] > 0))
        pts = [ring[i] + (x[i] / (x[i] - x[nxt[i]])) * (ring[nxt[i]] - ring[i]) for i in cut]
        if len(pts) == 2:
            a, b = sorted(pts, key=lambda p: p[1])
            sides[0].append(a)
            sides[1].append(b)
    return [np.array(s_) for s_ in sides if len(s_) > 1]


def side_by_side(objs, arm, names, out, limb, bends=(90, 120)):
    """Pictures of the bent limb, one deformer per panel, seen from the side through the skin
    (x-ray) with the bones drawn as sticks and the FEM reference's outline in black."""
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = 2.5
    cam.location = (5.0, -0.55, 0.85)
    cam.rotation_euler = (math.pi / 2, 0, math.pi / 2)
    scene.camera = cam
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.resolution_x, r.resolution_y = 300, 340
    sh = scene.display.shading
    sh.light = "STUDIO"
    sh.color_type = "OBJECT"
    sh.show_xray = True
    sh.xray_alpha = 0.55
    world = bpy.data.worlds.new("W")
    world.color = (0.93, 0.93, 0.92)
    scene.world = world
    r.use_stamp = True
    r.use_stamp_note = True
    for k in ("date", "time", "render_time", "frame", "frame_range", "memory", "hostname", "camera",
              "lens", "scene", "marker", "filename", "sequencer_strip"):
        setattr(r, "use_stamp_" + k, False)
    r.stamp_font_size = 13
    r.stamp_foreground = (0.1, 0.1, 0.1, 1)
    r.stamp_background = (1, 1, 1, 0)
    skin_color = (0.8, 0.62, 0.52, 1.0)
    Mp = M
    extra = {COR: grid_mesh("cor_panel", grid(objs[DEFAULT], Mp), limb["n_rows"], Mp, limb["flip"])}
    fem_ob = None
    if limb.get("fem"):
        fem_ob = grid_mesh("fem_panel", limb["fem"][bends[0]], limb["n_rows"], Mp, limb["flip"])
        extra[FEM_LABEL] = fem_ob
    panels_all = dict(objs, **extra)
    keep = [DEFAULT] + ([THIN] if THIN in panels_all else []) + ["odeskin joint frame", "Armature LBS, automatic weights",
            "Armature DQS, automatic weights", COR] + ([FEM_LABEL] if fem_ob else [])
    for o in panels_all.values():
        o.color = skin_color
    files = []
    for bend in bends:
        set_pose(arm, names, bend)
        cor = limb["cor"].deform(bone_motion(arm, names))
        extra[COR].data.attributes["position"].data.foreach_set("vector", cor.astype(np.float32).reshape(-1))
        extra[COR].data.update()
        if fem_ob is not None:
            fem_ob.data.attributes["position"].data.foreach_set(
                "vector", limb["fem"][bend].astype(np.float32).reshape(-1))
            fem_ob.data.update()
        dg = bpy.context.evaluated_depsgraph_get()
        a = arm.evaluated_get(dg)
        mw = np.array(a.matrix_world)
        sticks = [_stick(f"bone_{n}", np.array([mw[:3, :3] @ np.array(a.pose.bones[n].head) + mw[:3, 3],
                                               mw[:3, :3] @ np.array(a.pose.bones[n].tail) + mw[:3, 3]]),
                         0.025, (0.12, 0.2, 0.55, 1.0)) for n in names]
        outline = [_stick(f"fem_outline_{i}", pts, 0.006, (0.0, 0.0, 0.0, 1.0))
                   for i, pts in enumerate(bend_section(limb["fem"][bend]))] if limb.get("fem") else []
        panels = []
        for k in keep:
            for kk, o in panels_all.items():
                o.hide_render = kk != k
            r.stamp_note_text = (k.replace("Armature ", "").replace(", automatic weights", " (auto weights)")
                                 .replace("odeskin elbow, Thinning", "elbow, Thinning")
                                 .replace("Centers of Rotation", "CoR").replace(" (neo-Hookean solid)", ""))
            path = out / f"panel_{len(panels)}.png"
            r.filepath = str(path)
            bpy.ops.render.render(write_still=True)
            img = bpy.data.images.load(str(path))
            px = np.array(img.pixels[:], dtype=np.float32).reshape(img.size[1], img.size[0], 4)
            bpy.data.images.remove(img)
            path.unlink()
            panels.append(px)
        for o in sticks + outline:
            bpy.data.objects.remove(o)
        sheet = np.concatenate(panels, axis=1)
        img = bpy.data.images.new(f"bends{bend}", sheet.shape[1], sheet.shape[0], alpha=True)
        img.pixels.foreach_set(sheet.reshape(-1))
        img.filepath_raw = str(out / f"bend_{bend}.png")
        img.file_format = "PNG"
        img.save()
        files.append(out / f"bend_{bend}.png")
    for o in extra.values():
        bpy.data.objects.remove(o)
    set_pose(arm, names)
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "bench" / "results"), help="folder for PNG plots")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    limb = two_bone_limb()
    objs, table, poses, rest_dev, arm, names, info = quality(limb)
    pics = side_by_side(objs, arm, names, out, limb)
    print("\n### Joint quality, two-bone limb (" + info + ")\n")
    print(physics_table(limb["physics"]) + "\n")
    print(volume_in_space_table(volume_in_space(objs, arm, names, limb)) + "\n")
    print(quality_tables(table, poses, rest_dev, limb["fem_clear"]))
    sample_tables = {}
    for sample in SAMPLE_JOINTS:
        s_limb = sample_limb(sample)
        _, s_table, s_poses, s_dev, _, _, s_info = quality(s_limb)
        print(f"\n### Joint quality, {sample} sample, {SAMPLE_JOINTS[sample][1]} joint ({s_info})\n")
        print(physics_table(s_limb["physics"]) + "\n")
        print(quality_tables(s_table, s_poses, s_dev, s_limb["fem_clear"]))
        sample_tables[sample] = s_table
    for joint in HUMAN_JOINTS:  # the MakeHuman body's ring skins, beside the tubes
        h_limb = human_limb(joint)
        _, h_table, h_poses, h_dev, _, _, h_info = quality(h_limb)
        print(f"\n### Joint quality, {h_limb['label']} ({h_info}; each bend is the angle between the "
              f"bones, from straight: it rests at {h_limb['rest_deg']:.0f} degrees)\n")
        print(physics_table(h_limb["physics"]) + "\n")
        print(quality_tables(h_table, h_poses, h_dev, h_limb["fem_clear"]))
    sculpted = {name: sculpted_deviation(name) for name in SCULPTED}
    print("\n### Sculpted poses of the horse samples (each with its own model and animation)\n")
    print(sculpted_table(sculpted))
    print("\n### Physics as the sculptor (bench limb)\n")
    print(physics_sculptor_table(physics_sculptor()))
    results = held_out()
    print("\n### Held-out poses\n")
    print(held_out_tables(results))
    files = plots(table, poses, results, out) + pics
    print("\nwrote " + ", ".join(str(f) for f in files))


if __name__ == "__main__":
    from common import run_main
    run_main(main)
