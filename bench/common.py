"""Shared set-up for the Blender benchmarks: limbs, Armature-modifier twins, measurements."""
from __future__ import annotations

import sys
from pathlib import Path

import math

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

import bpy  # noqa: E402

from odeskin.core import Evaluator, Rig  # noqa: E402
from tests.kit import limbs  # noqa: E402
from odeskin.core import grid  # noqa: E402
from bpy_main import run_main  # noqa: E402,F401  (re-exported for the benchmarks)


def enable_addon():
    if not hasattr(bpy.types, "ODESKIN_OT_bind"):
        import odeskin
        odeskin.register()


def fresh():
    bpy.ops.wm.read_homefile(use_empty=True)
    enable_addon()
    return bpy.context.scene


def make_armature(lengths, name="Arm"):
    scene = bpy.context.scene
    heads, tails, _ = limbs.chain(lengths)
    arm = bpy.data.objects.new(name, bpy.data.armatures.new(name))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    names, prev = [], None
    for i, (h, t) in enumerate(zip(heads, tails)):
        eb = arm.data.edit_bones.new(f"bone{i}")
        eb.head, eb.tail = h, t
        if prev is not None:
            eb.parent, eb.use_connect = prev, True
        prev = eb
        names.append(eb.name)
    bpy.ops.object.mode_set(mode="OBJECT")
    return arm, names


def make_curve(rings, name="Rings"):
    """A curve object with one closed poly spline per ring (the samples' own builder)."""
    from samples import make_curve as build
    return build(name, rings)


def grid_mesh(name, points, n_rows, M, flip):
    """A mesh object with odeskin's grid topology at the given positions."""
    me = bpy.data.meshes.new(name)
    loops, starts, _ = grid.topology(n_rows, M, False, flip)
    me.vertices.add(n_rows * M)
    me.loops.add(len(loops))
    me.polygons.add(len(starts))
    me.loops.foreach_set("vertex_index", loops)
    me.polygons.foreach_set("loop_start", starts)
    me.attributes["position"].data.foreach_set("vector", np.asarray(points, np.float32).reshape(-1))
    me.update(calc_edges=True)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_armature_modifier(ob, arm, names, weights, preserve_volume):
    """Armature modifier with vertex groups from per-vertex weights (nv, nb)."""
    for j, n in enumerate(names):
        vg = ob.vertex_groups.new(name=n)
        w = weights[:, j]
        for value in np.unique(np.round(w, 4)):
            idx = np.nonzero(np.abs(np.round(w, 4) - value) < 1e-9)[0]
            if value > 0 and len(idx):
                vg.add(idx.tolist(), float(value), "REPLACE")
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    mod.use_deform_preserve_volume = preserve_volume
    return mod


def auto_weights(ob, arm):
    """Blender's Parent with Automatic Weights (bone heat)."""
    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    ob.select_set(True)
    arm.select_set(True)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.parent_set(type="ARMATURE_AUTO")
    mod = next(m for m in ob.modifiers if m.type == "ARMATURE")
    return mod


def falloff_weights(rig: Rig, ev: Evaluator) -> np.ndarray:
    """odeskin's own blend profile as per-vertex bone weights (nv, nb)."""
    L = rig.layout
    S = ev.sampling
    nb = len(rig.rest_pose)
    w = ev.row_w
    W = np.zeros((ev.n_rows, nb))
    rows = np.arange(ev.n_rows)
    W[rows, L.patch_parent[S.row_patch]] += 1 - w
    W[rows, L.patch_child[S.row_patch]] += w
    return np.repeat(W, ev.M, axis=0)


def world_vertices(ob):
    dg = bpy.context.evaluated_depsgraph_get()
    e = ob.evaluated_get(dg)
    me = e.data
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    mw = np.array(e.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def bone_clearance(arm, V, tris, names, samples=21):
    """Smallest distance from the posed bones `names` of `arm` (an object or its evaluated
    copy) to the surface of triangles `tris` over vertices V (world space), each bone sampled
    at `samples` points."""
    from mathutils.bvhtree import BVHTree
    tree = BVHTree.FromPolygons([tuple(v) for v in V], [tuple(t) for t in tris], all_triangles=True)
    mw = arm.matrix_world
    best = np.inf
    for n in names:
        pb = arm.pose.bones[n]
        h, t = mw @ pb.head, mw @ pb.tail
        for s in np.linspace(0.0, 1.0, samples):
            best = min(best, tree.find_nearest(h.lerp(t, s))[3])
    return best


def markdown(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


# ------------------------------------------------ shared by the quality and physics benches
SAMPLE_JOINTS = {  # sample: (rest curves, bone whose joint bends, flexion sign)
    "fingers": ("Middle.curves", "Middle.middle", -1.0),
    "horse_front_leg": ("FrontLeg.rest", "cannon", 1.0),
    "horse_rear_leg": ("RearLeg.rest", "cannon", -1.0),
}


HUMAN_JOINTS = {  # the MakeHuman body's ring skins: (rings, bone whose joint bends, flexion)
    "human_elbow": ("Human.Arm.rings", "lowerarm01.L", "elbow"),
    "human_knee": ("Human.Leg.rings", "lowerleg01.L", "knee"),
}


def _still_sample(curve):
    """The armature and chain of the skin bound to `curve`; every armature's animation taken
    off and every skin's live solve stopped, so the caller poses one joint alone."""
    skin = next(o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound and o.odeskin.curve == curve)
    arm = skin.odeskin.armature
    names = skin.odeskin.bound_chain.split("\n")
    for o in bpy.data.objects:
        if o.type == "ARMATURE":
            o.animation_data_clear()
        if o.type == "MESH":
            o.odeskin.live = False
            o.hide_render = True
    bpy.context.scene.frame_set(1)
    return arm, names


def human_limb(name):
    """The MakeHuman sample's arm or leg ring skin (as Rings from Mesh cut it), posed by
    flexing its elbow or knee about the anatomical axis: `pose(deg, twist)` bends the joint
    until its bones are `deg` degrees apart, from straight (and twists the child about its
    own axis), as bench_character and the tests bend the body.  The MakeHuman arm rests bent
    49 degrees and the leg 7 (`rest_deg`): a turn of `deg` from rest would take the elbow to
    169 degrees at 120, past any elbow."""
    from mathutils import Quaternion, Vector
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    enable_addon()
    from odeskin import compiled
    curve_name, bone, case = HUMAN_JOINTS[name]
    curve = bpy.data.objects[curve_name]
    for o in bpy.data.objects:
        if o.type == "MESH" and o.odeskin.is_bound:
            compiled.uncompile(o)
    arm, names = _still_sample(curve)
    bones = arm.data.bones
    parent = bones[names[names.index(bone) - 1]]
    child = bones[bone]
    up = (parent.tail_local - parent.head_local).normalized()
    fore = (child.tail_local - child.head_local).normalized()
    if case == "elbow":  # the forearm folds toward the front of the upper arm
        k = up.cross(fore)
        k = (k if k.length > 0.05 else up.cross(Vector((0.0, -1.0, 0.0)))).normalized()
    else:  # the shin folds back, about the thigh crossed with the body's front-to-back axis
        k = -up.cross(Vector((0.0, 1.0, 0.0))).normalized()
    R = (arm.matrix_world.to_3x3() @ child.matrix_local.to_3x3()).normalized()
    k_local = (R.inverted() @ (arm.matrix_world.to_3x3() @ k)).normalized()

    from tests.kit import makehuman as mh

    def turn(t=0.0, twist=0.0):  # the child turned t degrees about the axis from rest
        for n in names:
            pb = arm.pose.bones[n]
            pb.rotation_mode = "QUATERNION"
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
        q = Quaternion(k_local, math.radians(t)) @ Quaternion((0.0, 1.0, 0.0), math.radians(twist))
        arm.pose.bones[bone].rotation_quaternion = q
        bpy.context.view_layer.update()
        bpy.context.view_layer.update()

    def pose(deg=0.0, twist=0.0):
        turn(turn_for(deg), twist)

    def turn_for(deg):  # the turn that leaves the bones deg apart
        return mh.turn_to_angle(up, fore, k, deg)

    rest_deg = math.degrees(up.angle(fore))
    return dict(name=name, label=f"MakeHuman {case} ({bone} joint)", arm=arm, names=names, curve=curve,
                bone=names.index(bone), sign=1.0, pose=pose, rest_deg=rest_deg, turn=turn, turn_for=turn_for)


def sample_limb(name):
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    enable_addon()
    curve_name, bone, sign = SAMPLE_JOINTS[name]
    curve = bpy.data.objects[curve_name]
    arm, names = _still_sample(curve)
    return dict(name=name, label=f"{name} ({bone} joint)", arm=arm, names=names, curve=curve,
                bone=names.index(bone), sign=sign)


def _grid_tree(g):
    """mathutils' BVH tree of a (rows, M) ring grid's side surface, quads split in two."""
    from mathutils.bvhtree import BVHTree
    K, M = g.shape[:2]
    k, m = np.meshgrid(np.arange(K - 1), np.arange(M), indexing="ij")
    a, b = k * M + m, k * M + (m + 1) % M
    c, d = b + M, a + M
    tris = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return BVHTree.FromPolygons(g.reshape(-1, 3).tolist(), tris.tolist(), all_triangles=True)


def surface_distances(A, B):
    """Exact nearest-point distances between two (rows, M) ring grids: from each vertex of A
    to the side surface of B and from each vertex of B to that of A (quads split in two),
    by mathutils' BVH tree (a sampled surface would add its own spacing to every distance:
    6 x 6 points a quad put up to 7 mm between two samplings of one tube)."""
    ta, tb = _grid_tree(np.asarray(B, float)), _grid_tree(np.asarray(A, float))
    da = np.array([ta.find_nearest(tuple(p))[3] for p in np.asarray(A, float).reshape(-1, 3)])
    db = np.array([tb.find_nearest(tuple(p))[3] for p in np.asarray(B, float).reshape(-1, 3)])
    return da, db


def smooth_grid(S, k=4):
    """A (rows, M) ring grid refined k times each way by cubic splines (periodic round each
    ring, along the rows by their index), so that two grids of one smooth surface at
    different resolutions are not told apart by their facets: two samplings of the bench
    limb's tube, at 16 and 24 points, are 0.14 mm apart so, 2.4 mm as facets."""
    from scipy.interpolate import CubicSpline
    S = np.asarray(S, float)
    K, M = S.shape[:2]
    cs = CubicSpline(np.arange(M + 1) / M, np.concatenate([S, S[:, :1]], axis=1), axis=1, bc_type="periodic")
    S2 = cs(np.arange(M * k) / (M * k))
    return CubicSpline(np.arange(K), S2, axis=0)(np.linspace(0, K - 1, (K - 1) * k + 1))


def surface_rms(A, B):
    """RMS of nearest-point distances between two (rows, M) ring grids, both ways."""
    da, db = surface_distances(A, B)
    return float(np.sqrt(np.mean(np.concatenate([da, db]) ** 2)))


def surface_rms_halves(A, B, inner_A, inner_B):
    """The RMS both ways over the whole surface, the outer half and the inner half: inner_A
    and inner_B say which vertices of A and B lie, at rest, on the side toward the bend."""
    da, db = surface_distances(A, B)
    ia, ib = np.asarray(inner_A).ravel(), np.asarray(inner_B).ravel()
    rms = lambda *d: float(np.sqrt(np.mean(np.concatenate(d) ** 2)))  # noqa: E731
    return rms(da, db), rms(da[~ia], db[~ib]), rms(da[ia], db[ib])


def inner_side(P, heads, tails, toward):
    """Which points P (..., 3), at rest, lie on the side of their nearest bone toward which
    the joint bends (`toward`, a direction across the limb at rest)."""
    Q = np.asarray(P, float).reshape(-1, 3)
    best = np.full(len(Q), np.inf)
    off = np.zeros_like(Q)
    for h, t in zip(np.asarray(heads, float), np.asarray(tails, float)):
        ab = t - h
        s = np.clip((Q - h) @ ab / (ab @ ab), 0.0, 1.0)
        d = Q - (h + s[:, None] * ab)
        n = np.linalg.norm(d, axis=1)
        closer = n < best
        best[closer], off[closer] = n[closer], d[closer]
    return (off @ np.asarray(toward, float) > 0).reshape(np.shape(P)[:-1])
