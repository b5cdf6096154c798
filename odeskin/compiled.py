"""Compiled playback: a skin's live solve fitted as corrective shape keys under an Armature
modifier, weighted by simple-expression drivers on the bones' rotations (core/compiled.py).

What a compile leaves in the file, all native Blender data that plays without odeskin:
  - on the mesh that shows the skin (the character mesh a skin drives, or the skin mesh itself):
    a reference key (the skin's own 'ODE Skin' key, or 'ODE Basis' made on a character), and
    one shape key per basis function, named 'ode:<skin>:<bone>:<node>', each with a driver
    whose expression is simple (no Python per frame, runs with auto-execution off);
  - a skin bound to rings: vertex groups derived from its patches and an Armature modifier
    ('ODE Skin Compiled');
  - a driven character: its own Armature modifier and weights; its Surface Deform for the skin
    is turned off while compiled.
Playback 'LIVE' mutes the keys, turns the Surface Deform (or the skin's live solve) back on and
the compiled Armature modifier off: the two switch without rebinding.
"""
from __future__ import annotations

import hashlib
import time

import bpy
import numpy as np

from . import adapter, drive, handlers, live, registry
from .core import compiled as cc
from .errors import InputError

KEY_PREFIX = "ode:"
BASIS_NAME = "ODE Basis"
ARMATURE_MOD = "ODE Skin Compiled"
DATA_KEY = "odeskin_compiled"
# driver variables: the child bone's SWING_TWIST_Y channels a swing key and a twist key read
CHANNELS = {"x": "ROT_X", "z": "ROT_Z", "t": "ROT_Y", "w": "ROT_W"}


# ----------------------------------------------------------------- what a skin drives
def driven_meshes(skin) -> list:
    """The character meshes this skin drives through Drive Mesh's Surface Deform."""
    name = drive.names(skin)
    out = []
    for ob in bpy.data.objects:
        if ob.type == "MESH" and ob is not skin:
            mod = ob.modifiers.get(name)
            if mod is not None and mod.type == "SURFACE_DEFORM" and mod.target == skin:
                out.append(ob)
    return out


def signature(skin) -> str:
    """What the live skin depends on: the stored rig, the settings that change a frame's solve.
    A compile records it; a different one now means the compiled data is stale."""
    s = skin.odeskin
    h = hashlib.sha1()
    arrays = adapter.load(skin) or {}
    for k in sorted(arrays):
        h.update(k.encode())
        h.update(np.ascontiguousarray(arrays[k], dtype=np.float64).tobytes())
    try:
        D = live.stiffness(s)
    except InputError:
        D = float("nan")
    h.update(repr((s.bind_id, s.subdivisions, bool(s.use_caps), round(D, 12), round(s.crease_room, 9),
                   s.bound_chain, s.armature.name if s.armature else "")).encode())
    return h.hexdigest()[:16]


def info(skin) -> dict | None:
    """The record a compile left on the skin (None if never compiled)."""
    group = skin.get(DATA_KEY)
    if group is None:
        return None
    return {k: group[k] for k in group.keys()}


def is_stale(skin) -> bool:
    rec = info(skin)
    return rec is not None and rec.get("signature") != signature(skin)


def _chain(skin):
    return [n for n in skin.odeskin.bound_chain.split("\n") if n]


def _joints(skin, arm, root_joint: bool):
    """(parent, child) bone pairs whose rotation moves the skin's correctives: the chain's
    joints, and with `root_joint` the root bone's own joint with its parent.  That one is not the
    skin's (its root ring rides on the root bone), but a driven character's mesh blends from its
    own deformation into the skin's across it, so an animation that turns it (a finger's
    knuckle) needs its shapes; compiled over the whole range, its large turns (a shoulder swung
    150 degrees) only spoil the fit of the chain's own joints."""
    chain = _chain(skin)
    out = [(chain[i - 1], chain[i]) for i in range(1, len(chain))]
    root = arm.data.bones.get(chain[0])
    if root_joint and root is not None and root.parent is not None:
        out.insert(0, (root.parent.name, chain[0]))
    return out


# ----------------------------------------------------------------- skin-mesh weights
def patch_weights(ev) -> np.ndarray:
    """Deform weights (V, bones) for the skin mesh's vertices, from its patches: each output row
    on its patch's parent and child bones by the blend profile (rigid rows on their bone)."""
    L, S = ev.rig.layout, ev.sampling
    nb = len(ev.rig.rest_pose)
    rows = np.zeros((ev.n_rows, nb))
    r = np.arange(ev.n_rows)
    par, chi = L.patch_parent[S.row_patch], L.patch_child[S.row_patch]
    wc = np.where(par == chi, 0.0, ev.row_w)
    np.add.at(rows, (r, par), 1.0 - wc)
    np.add.at(rows, (r, chi), wc)
    return np.repeat(rows, ev.M, axis=0)


def _mesh_weights(mesh_obj, arm) -> tuple[np.ndarray, list]:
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


def _motions(arm_eval, names, mesh_mw) -> np.ndarray:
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


def _rest_positions(mesh) -> np.ndarray:
    """Rest positions of a target mesh: its reference key's (if any), else its vertices."""
    keys = mesh.shape_keys
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    if keys is not None and keys.reference_key is not None:
        adapter._points(keys.reference_key).foreach_get("co", co)
    else:
        mesh.attributes["position"].data.foreach_get("vector", co)
    return co.reshape(-1, 3).astype(float)


def _evaluated_positions(obj, depsgraph) -> np.ndarray:
    ob = obj.evaluated_get(depsgraph)
    me = ob.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3, dtype=np.float32)
        me.vertices.foreach_get("co", co)
    finally:
        ob.to_mesh_clear()
    return co.reshape(-1, 3).astype(float)


# ----------------------------------------------------------------- pose handling
_POSE_ATTRS = ("rotation_mode", "rotation_quaternion", "rotation_euler", "rotation_axis_angle",
               "location", "scale")


def _save_pose(arm):
    return {pb.name: {a: (tuple(getattr(pb, a)) if a != "rotation_mode" else pb.rotation_mode)
                      for a in _POSE_ATTRS} for pb in arm.pose.bones}


def _restore_pose(arm, saved):
    for pb in arm.pose.bones:
        d = saved.get(pb.name)
        if d is None:
            continue
        pb.rotation_mode = d["rotation_mode"]
        for a in _POSE_ATTRS[1:]:
            setattr(pb, a, d[a])


def _set_rest(arm):
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1, 0, 0, 0)
        pb.location = (0, 0, 0)
        pb.scale = (1, 1, 1)


def _set_local(arm, child_names, R):
    """Put each child bone's local rotation (J, 3, 3) on its pose bone."""
    q = cc.quaternions(R)
    pbs = arm.pose.bones
    for n, qi in zip(child_names, q):
        pbs[n].rotation_quaternion = qi


# ----------------------------------------------------------------- ranges
ANIMATION_STEP = np.radians(20.0)  # ring spacing in a range taken from an animation
HINGE_SPREAD = np.radians(15.0)  # swing directions this close to the main one: a hinge, one direction
STILL = np.radians(2.0)  # a joint that swings less than this in the animation: no swing keys
STILL_TWIST = np.radians(5.0)  # twists smaller than this (a bend axis a little off the bone's X) are not compiled


def animation_channels(context, arm, child_names) -> np.ndarray:
    """The joints' SWING_TWIST_Y channels (F, J, 4) over the scene's frames (the frame is put back)."""
    scene = context.scene
    frame, sub = scene.frame_current, scene.frame_subframe
    chans = []
    try:
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            pbs = arm.pose.bones
            chans.append([cc.swing_twist_channels(np.array(pbs[n].matrix_basis)[:3, :3]) for n in child_names])
    finally:
        scene.frame_set(frame, subframe=sub)
    return np.array(chans).reshape(-1, len(child_names), 4)


def animation_range(ch: np.ndarray, base: cc.Basis) -> list:
    """Per joint the basis for the range its animation reaches (channels (F, J, 4)): swing and
    twist to their extremes (the last ring on the largest bend, so a held pose uses one key),
    rings at most 20 degrees apart, one swing direction for a hinge (every bent frame within
    15 degrees of the main direction), none for a joint that does not move."""
    out = []
    for j in range(ch.shape[1]):
        c = ch[:, j]
        w, t = c[:, 3], c[:, 2]
        bends, twists = w.max() > STILL, np.abs(t).max() > STILL_TWIST
        if not bends and not twists:
            out.append(None)
            continue
        swing = float(np.clip(w.max(), STILL, base.swing_limit))
        twist = float(min(np.abs(t).max(), base.twist_limit)) if twists else 0.0
        phase, dirs = 0.0, base.directions
        if bends:
            phi = np.arctan2(np.sin(0.5 * c[:, 1]), np.sin(0.5 * c[:, 0]))
            bent = w > STILL
            main = float(phi[np.argmax(w)])
            spread = np.abs(np.angle(np.exp(1j * (phi[bent] - main)))).max()
            phase = main
            if spread <= HINGE_SPREAD:
                dirs = 1
        step = min(ANIMATION_STEP, swing)
        out.append(cc.Basis(swing, step, dirs, phase, twist, max(twist, 1e-3)))
    return out


# ----------------------------------------------------------------- compile
class _Target:
    """One mesh that shows compiled skins: its rigs, joints and bases."""

    def __init__(self, mesh_obj, skins, character: bool):
        self.obj, self.skins, self.character = mesh_obj, skins, character
        self.joints = []  # (skin, parent, child)
        self.bases = []
        self.anim = None  # the joints' channels over the scene's frames (From Animation)


def _targets(skins) -> list[_Target]:
    by_mesh = {}
    for skin in skins:
        meshes = driven_meshes(skin)
        for m in meshes or [skin]:
            t = by_mesh.get(m.name)
            if t is None:
                t = by_mesh[m.name] = _Target(m, [], bool(meshes))
            t.skins.append(skin)
    return list(by_mesh.values())


def _check_reference(mesh_obj, skin):
    keys = mesh_obj.data.shape_keys
    if keys is None or keys.reference_key is None:
        return
    ref = keys.reference_key.name
    ours = adapter.LIVE_KEY if mesh_obj == skin else BASIS_NAME
    if ref != ours:
        raise InputError(f"'{mesh_obj.name}' has shape keys of its own (its Basis is '{ref}'): "
                         "compiled playback needs the mesh's reference key; remove or apply them "
                         "first, or keep this skin live")
    if mesh_obj == skin:
        baked = [kb.name for kb in keys.key_blocks if kb.name.startswith(live.BAKE_PREFIX)]
        if baked:
            raise InputError(f"'{skin.name}' is baked: Clear Bake before compiling")


def _validate(skin):
    s = skin.odeskin
    if not registry.is_skin(skin):
        raise InputError(f"'{skin.name}' is not bound: bind it before compiling")
    if s.armature is None:
        raise InputError(f"the armature of '{skin.name}' is gone: set it again and bind")
    if skin.data.is_editmode:
        raise InputError(f"'{skin.name}' is in Edit Mode")
    live.evaluator(skin)  # raises a clear message for lost or unreadable rig data
    missing = [n for n in _chain(skin) if n not in s.armature.pose.bones]
    if missing:
        raise InputError(f"armature '{s.armature.name}' has no bone {', '.join(map(repr, missing))} "
                         "(renamed or deleted?): rename it back or bind again")


DEFAULT_SWING_STEP = 50.0  # degrees between swing rings (measured in bench_compiled)
DEFAULT_DIRECTIONS = 8       # swing directions round the bone, 45 degrees apart
# poses sampled per shape key: the fit is least squares over random poses, and fewer than about
# eight a key over-fit them (bench limb, held-out RMS 9.5 mm at two a key, 4.8 mm at eight)
SAMPLES_PER_KEY = 8
SAMPLES_MIN = 200
CHECK_POSES = 12  # sampled poses kept on the skin with their fit error
AT_REST = 0.25  # share of the sampled poses in which a joint is left straight
OUTLIER = 5.0  # a pose whose live skin is this many times further from blending than the median is a failed solve


def compile_skins(context, skins, swing_limit=150.0, twist_limit=90.0, use_animation=False,
                  samples=0, progress=None, seed=0, swing_step=DEFAULT_SWING_STEP,
                  directions=DEFAULT_DIRECTIONS) -> dict:
    """Compile the skins (see the module).  Angles in degrees.  Returns a summary:
    {'keys': n, 'rms': m, 'max': m, 'seconds': s, 'samples': n} over the training poses."""
    t0 = time.perf_counter()
    say = progress or (lambda v, text: None)
    if not skins:
        raise InputError("no bound skin to compile")
    for skin in skins:
        _validate(skin)
    targets = _targets(skins)
    for t in targets:
        for skin in t.skins:
            _check_reference(t.obj, skin)
    # every skin of a target must share its armature (one pose sampling)
    sl, tl = np.radians(swing_limit), np.radians(twist_limit)
    base = cc.Basis(sl, min(np.radians(swing_step), sl), int(directions), 0.0, tl, max(tl, 1e-3))
    summary = {"keys": 0, "rms": 0.0, "max": 0.0, "samples": 0, "failed": 0, "targets": len(targets)}
    sq = sqv = sql = 0.0
    count = 0
    for ti, t in enumerate(targets):
        arms = {s.odeskin.armature.name for s in t.skins}
        if len(arms) != 1:
            raise InputError(f"the skins driving '{t.obj.name}' follow different armatures: compile them one by one")
        arm = t.skins[0].odeskin.armature
        seen = set()
        for skin in t.skins:
            for p, c in _joints(skin, arm, t.character and use_animation):
                if c not in seen:
                    seen.add(c)
                    t.joints.append((skin, p, c))
        children = [c for _, _, c in t.joints]
        if use_animation:
            t.anim = animation_channels(context, arm, children)
            t.bases = animation_range(t.anim, base)
            keep = [i for i, b in enumerate(t.bases) if b is not None]
            t.joints, t.bases = [t.joints[i] for i in keep], [t.bases[i] for i in keep]
            t.anim = t.anim[:, keep]
            if not t.joints:
                raise InputError(f"no joint of the skins on '{t.obj.name}' moves in the scene's frames "
                                 f"{context.scene.frame_start}-{context.scene.frame_end}")
        else:
            t.bases = [base] * len(children)
        res = _compile_target(context, t, arm, samples, seed,
                              lambda v, text: say((ti + v) / len(targets), text))
        summary["keys"] += res["keys"]
        summary["samples"] += res["samples"]
        summary["failed"] += res["failed"]
        summary["max"] = max(summary["max"], res["max"])
        sq += res["rms"] ** 2 * res["n"]
        sqv += res["validation_rms"] ** 2 * res["n"]
        sql += res["lbs_rms"] ** 2 * res["n"]
        count += res["n"]
    summary["rms"] = float(np.sqrt(sq / max(count, 1)))
    summary["validation_rms"] = float(np.sqrt(sqv / max(count, 1)))
    summary["lbs_rms"] = float(np.sqrt(sql / max(count, 1)))
    summary["seconds"] = time.perf_counter() - t0
    return summary


def _compile_target(context, t: _Target, arm, samples, seed, say) -> dict:
    obj, mesh = t.obj, t.obj.data
    view_layer = context.view_layer
    children = [c for _, _, c in t.joints]
    K = sum(len(b) for b in t.bases)
    n = int(samples) if samples > 0 else max(SAMPLES_MIN, SAMPLES_PER_KEY * K)
    # the poses: every joint at once, drawn uniformly; the rest pose first
    R = np.stack([cc.sample_poses(n, 1, b.swing_limit, b.twist_limit, seed + 1 + j,
                                  directions=None if b.directions > 1 else [b.direction_phase])[:, 0]
                  for j, b in enumerate(t.bases)], axis=1)
    # each joint at rest in a share of the poses: a pose bends some joints and leaves others
    # straight, and a fit that only saw every joint bent at once mixes their shapes up
    rest_share = np.random.default_rng(seed).random(R.shape[:2]) < AT_REST
    R[rest_share] = np.eye(3)
    if t.anim is not None:  # the animation's own poses among the samples
        idx = np.linspace(0, len(t.anim) - 1, min(len(t.anim), n // 3)).round().astype(int)
        R[1:1 + len(idx)] = _rotations_from_channels(t.anim[idx])
    R[0] = np.eye(3)
    # the mesh's other live skins follow the pose too (a hand's fingers move with the arm)
    others = [sk for sk in registry.all_skins() if sk not in t.skins and sk.odeskin.playback == "LIVE"
              and t.character and obj in driven_meshes(sk)]
    saved = _save_pose(arm)
    frame = context.scene.frame_current
    was_compiled = [sk for sk in t.skins if sk.odeskin.playback == "COMPILED"]
    _set_live(t, live_on=True)  # sample the live solve
    ok = False
    was_busy = handlers._busy
    handlers._busy = True  # this loop evaluates the skins itself
    try:
        if t.character:
            rest_all = _rest_positions(mesh)
            region = _driven_region(obj, t.skins)
            rest = rest_all[region]
            W, names = _mesh_weights(obj, arm)
            W = W[region]
        else:
            skin = t.skins[0]
            ev = live.evaluator(skin)
            W, names = patch_weights(ev), _chain(skin)
        _set_rest(arm)
        view_layer.update()
        deps = context.evaluated_depsgraph_get()
        if not t.character:
            rest = _skin_points(skin, deps)
        P = np.empty((n,) + rest.shape)
        Ls = np.empty_like(P)
        Ms = np.empty((n, len(rest), 3, 3))
        for i in range(n):
            _set_local(arm, children, R[i])
            view_layer.update()
            deps = context.evaluated_depsgraph_get()
            arm_eval = arm.evaluated_get(deps)
            if t.character:
                for skin in t.skins + others:
                    live.evaluate(skin, deps, compiled_too=True)
                view_layer.update()
                P[i] = _evaluated_positions(obj, deps)[region]
            else:
                P[i] = _skin_points(skin, deps)
            Ls[i], Ms[i] = cc.lbs(rest, W, _motions(arm_eval, names, obj.matrix_world))
            if i % 10 == 0:
                say(0.8 * i / n, f"'{obj.name}': pose {i + 1} of {n}")
        ok = True
    finally:
        if not ok:  # as it was: the skins compiled before stay compiled
            for sk in was_compiled:
                _switch(sk, obj, False)
        handlers._busy = was_busy
        _restore_pose(arm, saved)
        context.scene.frame_set(frame)
    # poses where the live solve failed (its skin thrown far off the limb, many times further
    # from linear blending than at a typical pose) are left out: the fit would spread such a
    # failure over every pose near it
    spread = np.sqrt(np.mean(np.sum((P - Ls) ** 2, axis=-1), axis=1))
    good = spread <= OUTLIER * max(float(np.median(spread[1:])) if n > 1 else 0.0, 1e-9)
    good[0] = True
    failed = int((~good).sum())
    P, Ls, Ms, R = P[good], Ls[good], Ms[good], R[good]
    deltas = cc.rest_delta(P, Ls, Ms)
    moved = np.flatnonzero(np.abs(deltas).max(axis=(0, 2)) > 1e-7)
    chans = np.stack([cc.swing_twist_channels(R[:, j]) for j in range(len(children))], axis=1)
    Wk = np.concatenate([b.weights(chans[:, j]) for j, b in enumerate(t.bases)], axis=1)
    say(0.85, f"'{obj.name}': fitting {Wk.shape[1]} shapes to {n} poses")
    B = np.zeros((Wk.shape[1], len(rest), 3))
    ridge, valid, plain = 0.0, 0.0, 0.0
    if len(moved):
        B[:, moved], ridge, valid, plain = cc.fit_validated(Wk, deltas[:, moved], Ms[:, moved],
                                                            (P - Ls)[:, moved], seed=seed)
    # what the fit leaves, in posed space (M times the rest-space residual)
    resid = np.einsum("nvij,nvj->nvi", Ms, deltas - np.einsum("nk,kvi->nvi", Wk, B))
    err = np.linalg.norm(resid, axis=2)
    if t.character:  # back to the whole mesh
        full = np.zeros((len(B), len(rest_all), 3))
        full[:, region] = B
        B, rest = full, rest_all
    # keys that move nothing are left out (a joint the skin does not bend, a twist it ignores)
    size = float(np.ptp(rest, axis=0).max()) if len(rest) else 1.0
    keep = np.abs(B).max(axis=(1, 2)) > 1e-6 * max(size, 1e-9)
    say(0.9, f"'{obj.name}': writing {int(keep.sum())} shape keys")
    _write(context, t, arm, rest, W, names, B, keep)
    # a few of the sampled poses, with what the fit left at each: the compiled skin is the live
    # one there to that error (a check anyone can repeat: tests/blender/test_compiled.py)
    checks = np.linspace(0, len(R) - 1, min(len(R), CHECK_POSES)).round().astype(int)
    for skin in t.skins:
        skin[DATA_KEY] = {"target": obj.name, "signature": signature(skin), "keys": int(keep.sum()),
                          "rms": float(np.sqrt((err ** 2).mean())), "max": float(err.max()),
                          "samples": n, "failed": failed, "bones": "\n".join(children),
                          "validation_rms": valid, "lbs_rms": plain,
                          "check_poses": R[checks].astype(np.float64).reshape(-1),
                          "check_errors": err[checks].max(axis=1).astype(np.float64)}
    for skin in t.skins:
        set_playback(skin, "COMPILED")
    return {"keys": int(keep.sum()), "rms": float(np.sqrt((err ** 2).mean())), "max": float(err.max()),
            "samples": n, "n": err.size, "ridge": ridge, "validation_rms": valid, "lbs_rms": plain,
            "failed": failed}


def _driven_region(obj, skins) -> np.ndarray:
    """Indices of the character's vertices the skins move (their Drive Mesh vertex groups):
    elsewhere the mesh is its Armature modifier's alone and needs no corrective."""
    groups = {obj.vertex_groups[drive.names(s)].index for s in skins if drive.names(s) in obj.vertex_groups}
    inside = np.zeros(len(obj.data.vertices), bool)
    for v in obj.data.vertices:
        for g in v.groups:
            if g.group in groups and g.weight > 0:
                inside[v.index] = True
                break
    return np.flatnonzero(inside)


def _rotations_from_channels(ch: np.ndarray) -> np.ndarray:
    """Local rotations (..., 3, 3) back from SWING_TWIST_Y channels."""
    phi = np.arctan2(np.sin(0.5 * ch[..., 1]), np.sin(0.5 * ch[..., 0]))
    return cc.from_swing_twist(phi, ch[..., 3], ch[..., 2])


def _skin_points(skin, deps) -> np.ndarray:
    """The live skin's points for the depsgraph's pose, in the skin object's space."""
    live.evaluate(skin, deps, compiled_too=True)
    return adapter.read_positions(skin.data).astype(float)


def _key_name(skin, child, tag) -> str:
    name = f"{KEY_PREFIX}{skin.name}:{child}:{tag}"
    if len(name) > 63:
        h = hashlib.sha1(name.encode()).hexdigest()[:6]
        name = name[:56] + "~" + h
    return name


def remove_keys(obj, skin=None) -> int:
    """Remove the compiled keys (of one skin, or all) from a mesh, and the Basis odeskin made
    when nothing else is left on it."""
    keys = obj.data.shape_keys if obj.data is not None else None
    if keys is None:
        return 0
    prefix = KEY_PREFIX + (f"{skin.name}:" if skin is not None else "")
    found = [kb for kb in keys.key_blocks if kb.name.startswith(prefix)]
    ad = keys.animation_data
    for kb in found:
        if ad is not None:
            fc = ad.drivers.find(f'key_blocks["{kb.name}"].value')
            if fc is not None:
                ad.drivers.remove(fc)
        obj.shape_key_remove(kb)
    keys = obj.data.shape_keys
    if keys is not None and len(keys.key_blocks) == 1 and keys.reference_key.name == BASIS_NAME:
        obj.shape_key_remove(keys.key_blocks[0])
    return len(found)


def _write(context, t: _Target, arm, rest, W, names, B, keep):
    obj = t.obj
    for skin in t.skins:
        remove_keys(obj, skin)
    if obj.data.shape_keys is None:
        kb = obj.shape_key_add(name=BASIS_NAME if t.character else adapter.LIVE_KEY, from_mix=False)
        obj.active_shape_key_index = 0
    ref = obj.data.shape_keys.reference_key
    if not t.character:
        adapter.write_block(ref, rest)  # the rest skin under the Armature modifier
        _skin_armature(obj, arm, W, names)
    k = 0
    for (skin, _p, child), b in zip(t.joints, t.bases):
        exprs = b.expressions()
        for key, expr in zip(b.keys(), exprs):
            kind = key[0]
            if keep[k]:
                kb = obj.shape_key_add(name=_key_name(skin, child, b.tag(key)), from_mix=False)
                kb.relative_key = ref
                kb.slider_min, kb.slider_max = 0.0, 1.0
                adapter.write_block(kb, rest + B[k])
                fc = kb.driver_add("value")
                drv = fc.driver
                drv.type = "SCRIPTED"
                for var in b.variables(kind):
                    chan = CHANNELS[var]
                    v = drv.variables.new()
                    v.name, v.type = var, "TRANSFORMS"
                    tg = v.targets[0]
                    tg.id = arm
                    tg.bone_target = child
                    tg.transform_type = chan
                    tg.rotation_mode = "SWING_TWIST_Y"
                    tg.transform_space = "LOCAL_SPACE"
                drv.expression = expr
                for mod in list(fc.modifiers):
                    fc.modifiers.remove(mod)
            k += 1


def _skin_armature(obj, arm, W, names):
    """A ring-bound skin's compiled deformer: vertex groups from its patches and an Armature
    modifier, first in the stack (off while live)."""
    for j, n in enumerate(names):
        vg = obj.vertex_groups.get(n) or obj.vertex_groups.new(name=n)
        idx = np.flatnonzero(W[:, j] > 0)
        vg.remove(list(range(len(W))))
        for value in np.unique(np.round(W[idx, j], 6)):
            vg.add(idx[np.round(W[idx, j], 6) == value].tolist(), float(value), "REPLACE")
    mod = obj.modifiers.get(ARMATURE_MOD)
    if mod is None:
        mod = obj.modifiers.new(ARMATURE_MOD, "ARMATURE")
    mod.object = arm
    mod.use_vertex_groups, mod.use_bone_envelopes = True, False
    mod.use_deform_preserve_volume = False


# ----------------------------------------------------------------- playback
def _set_live(t: _Target, live_on: bool):
    for skin in t.skins:
        _switch(skin, t.obj, live_on)


def _switch(skin, obj, live_on: bool):
    keys = obj.data.shape_keys
    prefix = f"{KEY_PREFIX}{skin.name}:"
    if keys is not None:
        for kb in keys.key_blocks:
            if kb.name.startswith(prefix):
                kb.mute = live_on
    if obj is skin:
        mod = obj.modifiers.get(ARMATURE_MOD)
        if mod is not None:
            mod.show_viewport = mod.show_render = not live_on
    else:
        mod = obj.modifiers.get(drive.names(skin))
        if mod is not None:
            mod.show_viewport = mod.show_render = live_on


_quiet = {"on": False}


def _set_quietly(settings, mode):
    """Set the Playback setting without its update running set_playback again."""
    if settings.playback != mode:
        _quiet["on"] = True
        try:
            settings.playback = mode
        finally:
            _quiet["on"] = False


def playback_update(settings) -> None:
    """The Playback setting's update: switch, or say why not and stay live."""
    if _quiet["on"] or not settings.is_bound:
        return
    skin = settings.id_data
    try:
        set_playback(skin, settings.playback)
        settings.status = ("Compiled playback (native shape keys and drivers)" if settings.playback == "COMPILED"
                           else "Live playback")
    except InputError as e:
        _set_quietly(settings, "LIVE")
        settings.status = f"Error: {e}"


def set_playback(skin, mode: str) -> None:
    """Switch a skin between its live solve and its compiled data (no rebinding either way)."""
    rec = info(skin)
    if mode == "COMPILED" and rec is None:
        raise InputError(f"'{skin.name}' is not compiled yet: press Compile")
    if rec is not None:
        obj = bpy.data.objects.get(rec.get("target", ""))
        if obj is None:
            raise InputError(f"the mesh '{rec.get('target')}' the compile of '{skin.name}' was written to is gone: compile again")
        _switch(skin, obj, mode == "LIVE")
        if mode == "COMPILED" and obj is skin:
            keys = obj.data.shape_keys
            if keys is not None:
                adapter.write_block(keys.reference_key, _rest_skin(skin, live.evaluator(skin)))
    s = skin.odeskin
    _set_quietly(s, mode)
    registry.forget_skins()
    if mode == "LIVE":
        try:
            live.evaluate(skin, bpy.context.evaluated_depsgraph_get())
        except InputError as e:
            s.status = f"Error: {e}"


def _rest_skin(skin, ev) -> np.ndarray:
    """The skin at its rest pose, in the skin object's space."""
    rest = ev.rig.rest_pose
    mw = np.array(skin.matrix_world)
    pose = np.linalg.inv(mw) @ rest
    return np.asarray(ev.evaluate(pose, live.stiffness(skin.odeskin)), float).reshape(-1, 3)


def uncompile(skin) -> int:
    """Drop a skin's compiled data and go back to live playback."""
    rec = info(skin)
    if rec is None:
        return 0
    obj = bpy.data.objects.get(rec.get("target", ""))
    n = 0
    if obj is not None:
        _switch(skin, obj, True)
        n = remove_keys(obj, skin)
        if obj is skin:
            mod = obj.modifiers.get(ARMATURE_MOD)
            if mod is not None:
                obj.modifiers.remove(mod)
    del skin[DATA_KEY]
    _set_quietly(skin.odeskin, "LIVE")
    registry.forget_skins()
    return n
