"""Blender data <-> numpy: curves to rings, bones to matrices, rig storage, mesh writes."""
from __future__ import annotations

from itertools import chain as _chain

import mathutils
import numpy as np

from .core.transforms import quaternions
from .errors import InputError

DATA_KEY = "odeskin_rig"

try:  # Blender 5 matrices hand numpy their memory; older ones are sequences of rows
    memoryview(mathutils.Matrix.Identity(4))
    _MATRIX_BUFFER = True
except TypeError:
    _MATRIX_BUFFER = False


# ---------------------------------------------------------------- curves
def _bezier_ring(co, left, right, resolution: int, cyclic: bool) -> np.ndarray:
    """A Bezier spline as Blender draws it: `resolution` points per span, evenly in t."""
    n = len(co)
    spans = n if cyclic else n - 1
    t = np.arange(resolution) / resolution
    b = np.stack([(1 - t) ** 3, 3 * (1 - t) ** 2 * t, 3 * (1 - t) * t * t, t ** 3])[:, None, :, None]
    i = np.arange(spans)
    j = (i + 1) % n
    pts = (b[0] * co[i][:, None] + b[1] * right[i][:, None] + b[2] * left[j][:, None]
           + b[3] * co[j][:, None]).reshape(-1, 3)
    return pts if cyclic else np.vstack([pts, co[-1:]])


def _get(collection, attr, width=3) -> np.ndarray:
    out = np.empty(len(collection) * width)
    collection.foreach_get(attr, out)
    return out.reshape(-1, width)


def _blender_evaluated(curve_obj, points=None) -> list:
    """Each spline's points as Blender evaluates it (NURBS), in the object's space: the curve
    data is copied without bevel or extrusion (and with `points` as its control points, for a
    shape key), evaluated on a temporary object, and removed."""
    import bpy
    data = curve_obj.data.copy()
    ob = None
    try:
        data.bevel_depth = 0.0
        data.extrude = 0.0
        data.bevel_mode = "ROUND"
        data.taper_object = None
        if points is not None:
            for sp, pts in zip(data.splines, points):
                co = _get(sp.points, "co", 4)
                co[:, :3] = pts
                sp.points.foreach_set("co", co.reshape(-1))
        ob = bpy.data.objects.new("odeskin evaluation", data)
        bpy.context.scene.collection.objects.link(ob)
        if data.shape_keys is not None:
            ob.shape_key_clear()
        dg = bpy.context.evaluated_depsgraph_get()
        dg.update()
        ev = ob.evaluated_get(dg)
        me = ev.to_mesh()
        try:
            co = _get(me.vertices, "co")
        finally:
            ev.to_mesh_clear()
    finally:
        if ob is not None:
            bpy.data.objects.remove(ob)
        bpy.data.curves.remove(data)
    K = len(curve_obj.data.splines)
    if len(co) % K:
        raise InputError(f"curve '{curve_obj.name}': its rings do not evaluate to the same number of "
                         "points (give every spline the same type, points, order and resolution)")
    return list(co.reshape(K, -1, 3))


def _vectors(items, attr) -> np.ndarray:
    """xyz of `attr` of spline points or shape-key points (n, 3)."""
    if hasattr(items, "foreach_get"):
        width = len(getattr(items[0], attr)) if len(items) else 3
        return _get(items, attr, width)[:, :3]
    return np.array([tuple(getattr(p, attr))[:3] for p in items], float).reshape(-1, 3)


def _evaluated_rings(curve_obj, shape_key: str = "") -> list:
    """Each spline as Blender evaluates it (its own resolution): poly splines by their points,
    Bezier splines sampled as Blender draws them, NURBS by Blender's own evaluation."""
    block = None
    if shape_key:
        keys = curve_obj.data.shape_keys
        if keys is None or shape_key not in keys.key_blocks:
            raise InputError(f"curve '{curve_obj.name}' has no shape key '{shape_key}'")
        block = keys.key_blocks[shape_key].data
    rings, nurbs, start = [], False, 0
    for sp in curve_obj.data.splines:
        points = sp.bezier_points if sp.type == "BEZIER" else sp.points
        n = len(points)
        if block is not None:  # the shape key's points of this spline
            points = [block[k] for k in range(start, start + n)]
        co = _vectors(points, "co")
        if sp.type == "BEZIER":
            co = _bezier_ring(co, _vectors(points, "handle_left"), _vectors(points, "handle_right"),
                              max(int(sp.resolution_u), 1), sp.use_cyclic_u)
        nurbs = nurbs or sp.type == "NURBS"
        rings.append(co)
        start += n
    if nurbs:
        return _blender_evaluated(curve_obj, rings if block is not None else None)
    return rings


def read_rings(curve_obj, matrix_world=None, shape_key: str = "") -> np.ndarray:
    """Cross-section rings (K, M, 3) in world space from a curve object's splines.

    Each spline is one ring, root to tip; poly, Bezier or NURBS, taken as Blender draws it
    (Bezier and NURBS at their resolution, so the skin lies on the displayed curve).
    With `shape_key`, the points of that shape key are read instead.
    """
    if curve_obj is None:
        raise InputError("no curve object is set")
    if curve_obj.type != "CURVE":
        raise InputError(f"'{curve_obj.name}' is a {curve_obj.type.lower()}, not a curve object")
    splines = curve_obj.data.splines
    if len(splines) == 0:
        raise InputError(f"curve '{curve_obj.name}' is empty: add one closed spline per cross-section ring")
    if len(splines) == 1:
        raise InputError(f"curve '{curve_obj.name}' has one spline; it needs one spline per "
                         "cross-section ring (at least 4), ordered root to tip")
    counts = [len(s.bezier_points) if s.type == "BEZIER" else len(s.points) for s in splines]
    if len(set(counts)) != 1:
        raise InputError(f"curve '{curve_obj.name}': every ring needs the same number of points, "
                         f"found {sorted(set(counts))} (ring sizes {counts[:12]}{'...' if len(counts) > 12 else ''})")
    rings = _evaluated_rings(curve_obj, shape_key)
    if len({len(r) for r in rings}) != 1:
        raise InputError(f"curve '{curve_obj.name}': its rings are drawn with different numbers of "
                         "points (give every spline the same type and resolution)")
    pts = np.stack(rings)
    mw = np.array(curve_obj.matrix_world if matrix_world is None else matrix_world, dtype=float)
    if not np.all(np.isfinite(mw)):
        raise InputError(f"curve '{curve_obj.name}' has NaN or infinite values in its transform")
    for where in ("local", "world"):
        if where == "world":
            pts = pts @ mw[:3, :3].T + mw[:3, 3]  # finite points can overflow to infinity here
        bad = ~np.all(np.isfinite(pts), axis=2)
        if bad.any():
            k, m = (int(i) for i in np.argwhere(bad)[0])
            raise InputError(f"curve '{curve_obj.name}': ring {k}, point {m} has a NaN or infinite coordinate")
    return pts


# ----------------------------------------------------------------- bones
def bone_chain(arm_obj, root: str = "", names: str = "", tip: str = "") -> list[str]:
    """Bone names from root to tip: an explicit comma-separated list; or a root and a tip
    bone, the tip's parents up to the root; or a root alone and its children followed (at a
    fork, the connected child nearest the bone's tail)."""
    if arm_obj is None:
        raise InputError("no armature is set")
    if arm_obj.type != "ARMATURE":
        raise InputError(f"'{arm_obj.name}' is not an armature")
    bones = arm_obj.data.bones
    if names.strip():
        chain = [n.strip() for n in names.split(",") if n.strip()]
        missing = [n for n in chain if n not in bones]
        if missing:
            raise InputError(f"armature '{arm_obj.name}' has no bone {', '.join(map(repr, missing))}")
        return chain
    if not root:
        roots = [b for b in bones if b.parent is None]
        if len(roots) != 1:
            raise InputError("set the root bone of the limb's chain")
        root = roots[0].name
    if root not in bones:
        raise InputError(f"armature '{arm_obj.name}' has no bone '{root}'")
    if tip:
        if tip not in bones:
            raise InputError(f"armature '{arm_obj.name}' has no bone '{tip}'")
        chain, b = [], bones[tip]
        while b is not None and b.name != root:
            chain.append(b.name)
            b = b.parent
        if b is None:
            raise InputError(f"tip bone '{tip}' is not below root bone '{root}' in the armature's hierarchy")
        return [root] + chain[::-1]
    chain = [root]
    b = bones[root]
    while b.children:
        tail = np.array(b.tail_local)
        b = min(b.children, key=lambda c: (not c.use_connect, np.linalg.norm(np.array(c.head_local) - tail)))
        chain.append(b.name)
    return chain


def group_weights(mesh_obj, groups) -> np.ndarray | None:
    """Per vertex of mesh_obj, the sum of its weights in the vertex groups named `groups`;
    None if it has none of them."""
    index = {vg.index for vg in mesh_obj.vertex_groups if vg.name in set(groups)}
    if not index:
        return None
    w = np.zeros(len(mesh_obj.data.vertices))
    for v in mesh_obj.data.vertices:
        for g in v.groups:
            if g.group in index:
                w[v.index] += g.weight
    return w


def bound_chain(settings) -> list[str]:
    """The bone chain a skin was bound to (its settings' bound_chain, one name per line)."""
    return [n for n in settings.bound_chain.split("\n") if n]


def chain_text(chain, limit: int = 6) -> str:
    """A bone chain for the panel and messages: 'a > b > c' (the middle elided if long)."""
    if len(chain) > limit:
        chain = list(chain[:limit // 2]) + ["..."] + list(chain[-(limit - limit // 2):])
    return " > ".join(chain)


def rest_bones(arm_obj, chain, matrix_world=None):
    """Rest heads, tails (nb, 3) and matrices (nb, 4, 4) in world space."""
    mw = np.array(arm_obj.matrix_world if matrix_world is None else matrix_world)
    bones = arm_obj.data.bones
    mats = np.stack([mw @ np.array(bones[n].matrix_local) for n in chain])
    heads = np.stack([np.array(bones[n].head_local) for n in chain]) @ mw[:3, :3].T + mw[:3, 3]
    tails = np.stack([np.array(bones[n].tail_local) for n in chain]) @ mw[:3, :3].T + mw[:3, 3]
    return heads, tails, mats


def pose_matrices(arm_eval, chain, space=None) -> np.ndarray:
    """Posed bone matrices M_g (nb, 4, 4) from an (evaluated) armature object: in world
    space, or in the space whose inverse world matrix is `space` (a mathutils Matrix)."""
    mw = arm_eval.matrix_world if space is None else space @ arm_eval.matrix_world
    pbs = arm_eval.pose.bones
    try:
        mats = [mw @ pbs[n].matrix for n in chain]
    except KeyError:
        missing = [n for n in chain if n not in pbs]
        raise InputError(f"armature '{arm_eval.name}' has no bone {', '.join(map(repr, missing))} "
                         "(renamed or deleted?): rename it back or bind again") from None
    return matrices_to_array(mats)


def matrices_to_array(mats) -> np.ndarray:
    """mathutils 4x4 matrices as one numpy array (n, 4, 4)."""
    if _MATRIX_BUFFER:
        return np.array(mats)
    flat = _chain.from_iterable(_chain.from_iterable(mats))  # rows of each matrix, in order
    return np.fromiter(flat, float, 16 * len(mats)).reshape(-1, 4, 4)


# --------------------------------------------------------------- storage
def store(obj, arrays: dict) -> None:
    obj[DATA_KEY] = {k: np.ascontiguousarray(v).reshape(-1) for k, v in arrays.items()}


def load(obj) -> dict | None:
    group = obj.get(DATA_KEY)
    if group is None:
        return None
    out = {}
    for k in group.keys():
        v = group[k]
        out[k] = np.array(v) if not isinstance(v, (int, float)) else np.array([v])
    return out


def new_ring_curve(name, rings, collection):
    """A curve object with one closed poly spline per ring (K, M, 3), in world space."""
    import bpy
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    for ring in np.asarray(rings, float):
        sp = cu.splines.new("POLY")
        sp.points.add(len(ring) - 1)
        sp.points.foreach_set("co", np.hstack([ring, np.ones((len(ring), 1))]).reshape(-1))
        sp.use_cyclic_u = True
    ob = bpy.data.objects.new(name, cu)
    collection.objects.link(ob)
    return ob


# ------------------------------------------------------------------ mesh
def build_topology(mesh, n_rows, M, loops, starts, uvs) -> None:
    """Replace the mesh geometry with a fixed grid; materials are kept."""
    mesh.clear_geometry()
    mesh.vertices.add(n_rows * M)
    mesh.loops.add(len(loops))
    mesh.polygons.add(len(starts))
    mesh.loops.foreach_set("vertex_index", loops)
    mesh.polygons.foreach_set("loop_start", starts)
    mesh.update(calc_edges=True)
    uv = mesh.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", uvs.reshape(-1))
    mesh.polygons.foreach_set("use_smooth", np.ones(len(starts), dtype=bool))


# The skin's positions live in a shape key of its own, the mesh's reference key: Blender picks a
# shape key's new data up in the frame's own evaluation, where a write to the mesh's vertex array
# costs a pass over the whole scene's dependency graph (see docs/architecture.md).
LIVE_KEY = "ODE Skin"


def live_block(mesh):
    """The shape key block that carries the skin (None if the mesh has none, or its reference
    key is not odeskin's)."""
    keys = mesh.shape_keys
    if keys is None or keys.reference_key is None or keys.reference_key.name != LIVE_KEY:
        return None
    return keys.reference_key


def ensure_live_block(obj):
    """The skin object's live shape key block, made (from the mesh's positions) when missing.
    Raises InputError when the mesh has shape keys of someone else's as its reference."""
    mesh = obj.data
    keys = mesh.shape_keys
    if keys is None:
        kb = obj.shape_key_add(name=LIVE_KEY, from_mix=False)
        obj.active_shape_key_index = 0
        return kb
    block = live_block(mesh)
    if block is None:
        raise InputError(f"the skin mesh has shape keys not made by odeskin (its Basis is "
                         f"'{keys.reference_key.name}'): remove them, or Clear Bake")
    return block


def _points(block):
    """A shape key block's points for foreach_get/set: `points` is the array-speed accessor
    (`data` goes point by point, some 40 times slower)."""
    points = getattr(block, "points", None)
    return block.data if points is None else points


def write_block(block, co) -> None:
    """A shape key block's points, at array speed."""
    _points(block).foreach_set("co", np.ascontiguousarray(co, dtype=np.float32).reshape(-1))


def read_positions(mesh) -> np.ndarray:
    """The skin's vertex positions (n, 3), float32: its live shape key's when it has one."""
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    block = live_block(mesh)
    if block is not None:
        _points(block).foreach_get("co", co)
    else:
        mesh.attributes["position"].data.foreach_get("vector", co)
    return co.reshape(-1, 3)


def write_positions(obj, points: np.ndarray) -> None:
    """One position write for the whole skin (float32, no copy when already so), into its live
    shape key; Blender's next evaluation picks it up (the frame's own, when written ahead)."""
    write_block(ensure_live_block(obj), points)


def write_mesh_positions(mesh, points: np.ndarray) -> None:
    """The mesh's own vertex positions (a new topology's first shape, before the live key)."""
    mesh.attributes["position"].data.foreach_set(
        "vector", np.ascontiguousarray(points, dtype=np.float32).reshape(-1))
    mesh.update()


def fold_live_block(obj) -> None:
    """The live shape key's points into the mesh's own vertex array, and the key removed, when
    it is the mesh's only shape key (a skin kept as a plain mesh; a bake keeps it as Basis)."""
    keys = obj.data.shape_keys
    if live_block(obj.data) is None or len(keys.key_blocks) != 1:
        return
    co = read_positions(obj.data)
    obj.shape_key_clear()
    write_mesh_positions(obj.data, co)


def remove_live_block(obj) -> None:
    """Drop the live shape key (before the mesh's topology changes); the next write makes it."""
    if live_block(obj.data) is not None:
        obj.shape_key_clear()


def remove_shape_keys(obj, prefix: str) -> int:
    """Remove the shape keys named with `prefix` (and a Basis left alone, but not the live key);
    returns how many."""
    keys = obj.data.shape_keys if obj.data is not None else None
    if keys is None:
        return 0
    found = [kb for kb in keys.key_blocks if kb.name.startswith(prefix)]
    for kb in found:
        obj.shape_key_remove(kb)
    keys = obj.data.shape_keys
    if keys is not None and len(keys.key_blocks) == 1 and live_block(obj.data) is None:
        obj.shape_key_remove(keys.key_blocks[0])  # the Basis a bake added
    return len(found)


# --------------------------------------------------------------- compile: meshes and poses
def deform_weights(mesh_obj, arm) -> tuple[np.ndarray, list]:
    """The mesh's deform weights (V, B) over the armature's deform bones, as the Armature
    modifier reads them (vertex groups named after bones)."""
    bones = [b.name for b in arm.data.bones if b.use_deform]
    col = {g.index: bones.index(g.name) for g in mesh_obj.vertex_groups if g.name in bones}
    me = mesh_obj.data
    V = len(me.vertices)
    W = np.zeros((V, len(bones)))
    for v in me.vertices:
        for g in v.groups:
            c = col.get(g.group)
            if c is not None:
                W[v.index, c] += g.weight
    used = np.flatnonzero(W.any(axis=0))
    return W[:, used], [bones[i] for i in used]


def bone_motions(arm_eval, names, mesh_mw) -> np.ndarray:
    """Bone motions pose @ rest^-1 (B, 4, 4) in the mesh object's space."""
    amw = np.array(arm_eval.matrix_world)
    to_mesh = np.linalg.inv(np.array(mesh_mw)) @ amw
    pbs = arm_eval.pose.bones
    bones = arm_eval.data.bones
    out = np.empty((len(names), 4, 4))
    for i, n in enumerate(names):
        out[i] = to_mesh @ np.array(pbs[n].matrix) @ np.linalg.inv(np.array(bones[n].matrix_local)) \
            @ np.linalg.inv(to_mesh)
    return out


def reference_positions(mesh) -> np.ndarray:
    """Rest positions of a target mesh: its reference key's (if any), else its vertices."""
    keys = mesh.shape_keys
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    if keys is not None and keys.reference_key is not None:
        _points(keys.reference_key).foreach_get("co", co)
    else:
        mesh.attributes["position"].data.foreach_get("vector", co)
    return co.reshape(-1, 3).astype(float)


def evaluated_positions(obj, depsgraph) -> np.ndarray:
    ob = obj.evaluated_get(depsgraph)
    me = ob.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
    finally:
        ob.to_mesh_clear()
    return co.reshape(-1, 3).astype(float)


_POSE_ATTRS = ("rotation_mode", "rotation_quaternion", "rotation_euler", "rotation_axis_angle",
               "location", "scale")


def save_pose(arm):
    return {pb.name: {a: (tuple(getattr(pb, a)) if a != "rotation_mode" else pb.rotation_mode)
                      for a in _POSE_ATTRS} for pb in arm.pose.bones}


def restore_pose(arm, saved):
    for pb in arm.pose.bones:
        d = saved.get(pb.name)
        if d is None:
            continue
        pb.rotation_mode = d["rotation_mode"]
        for a in _POSE_ATTRS[1:]:
            setattr(pb, a, d[a])


def set_rest_pose(arm):
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1, 0, 0, 0)
        pb.location = (0, 0, 0)
        pb.scale = (1, 1, 1)


def set_local_rotations(arm, child_names, R):
    """Put each child bone's local rotation (J, 3, 3) on its pose bone."""
    q = quaternions(R)
    pbs = arm.pose.bones
    for n, qi in zip(child_names, q):
        pbs[n].rotation_quaternion = qi
