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

import numpy as np

from . import adapter, drive, handlers, live, registry
from .playback import (ARMATURE_MOD, BASIS_NAME, DATA_KEY, KEY_PREFIX, _switch, driven_meshes,  # noqa: F401
                       info, is_stale, playback_update, remove_keys, set_playback, signature, uncompile)
from .core import compiled as cc
from .errors import InputError

# driver variables: the child bone's SWING_TWIST_Y channels a swing key and a twist key read
CHANNELS = {"x": "ROT_X", "z": "ROT_Z", "t": "ROT_Y", "w": "ROT_W"}


# ----------------------------------------------------------------- what a skin drives
def _joints(skin, arm, root_joint: bool):
    """(parent, child) bone pairs whose rotation moves the skin's correctives: the chain's
    joints, and with `root_joint` the root bone's own joint with its parent.  That one is not the
    skin's (its root ring rides on the root bone), but a driven character's mesh blends from its
    own deformation into the skin's across it, so an animation that turns it (a finger's
    knuckle) needs its shapes; compiled over the whole range, its large turns (a shoulder swung
    150 degrees) only spoil the fit of the chain's own joints."""
    chain = adapter.bound_chain(skin.odeskin)
    out = [(chain[i - 1], chain[i]) for i in range(1, len(chain))]
    root = arm.data.bones.get(chain[0])
    if root_joint and root is not None and root.parent is not None:
        out.insert(0, (root.parent.name, chain[0]))
    return out


# ----------------------------------------------------------------- ranges
ANIMATION_STEP = np.radians(20.0)  # ring spacing in a range taken from an animation
HINGE_SPREAD = np.radians(15.0)  # swing directions this close to the main one: a hinge, one direction
STILL = np.radians(5.0)  # a joint that swings less than this in the animation: no swing keys (a
# twist bone's few degrees of swing move its skin by a fraction of a millimetre)
STILL_TWIST = np.radians(10.0)  # twists smaller than this (a bend axis a little off the bone's X,
# the MakeHuman knee's 5 degrees) are not compiled: each twist node doubles a frame's keys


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
    15 degrees of the main direction), twist keys alone for a joint that only twists (it swings
    less than STILL: a forearm's twist bone), none for a joint that does not move."""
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
        out.append(cc.Basis(swing, step, dirs if bends else 1, phase, twist, max(twist, 1e-3), swings=bends))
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
    missing = [n for n in adapter.bound_chain(skin.odeskin) if n not in s.armature.pose.bones]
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
# a hinge's ring shapes folded into one key when no point strays further than this share of the
# mesh's size (1 mm on a 1.7 m body: half the 2 mm that compiled playback may differ from live)
FOLD_TOLERANCE = 6e-4
# a key that moves no point by more than this share of the mesh's size at any sampled pose is
# left out (a quarter of a millimetre on a 1.7 m body: an eighth of the 2 mm that compiled
# playback may differ from live), since each key not zero in a frame costs a pass over the mesh
NEGLIGIBLE = 1.5e-4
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
    # each sample counts once, and the animation's own poses, the ones that play, together as
    # much as all the others: the human sample's 30 frames were 0.22 mm RMS (1.65 mm at most)
    # from the live skin fitted with every sample counted once, 0.17 (1.42 at most) so
    counts = np.ones(n)
    if t.anim is not None:  # the animation's own poses among the samples
        idx = np.linspace(0, len(t.anim) - 1, min(len(t.anim), n // 3)).round().astype(int)
        R[1:1 + len(idx)] = _rotations_from_channels(t.anim[idx])
        counts[1:1 + len(idx)] = (n - len(idx)) / len(idx)
    R[0] = np.eye(3)
    # the mesh's other live skins follow the pose too (a hand's fingers move with the arm)
    others = [sk for sk in registry.all_skins() if sk not in t.skins and sk.odeskin.playback == "LIVE"
              and t.character and obj in driven_meshes(sk)]
    saved = adapter.save_pose(arm)
    frame = context.scene.frame_current
    was_compiled = [sk for sk in t.skins if sk.odeskin.playback == "COMPILED"]
    _set_live(t, live_on=True)  # sample the live solve
    ok = False
    was_busy = handlers._busy
    handlers._busy = True  # this loop evaluates the skins itself
    try:
        if t.character:
            rest_all = adapter.reference_positions(mesh)
            region = _driven_region(obj, t.skins)
            rest = rest_all[region]
            W, names = adapter.deform_weights(obj, arm)
            W = W[region]
        else:
            skin = t.skins[0]
            ev = live.evaluator(skin)
            W, names = cc.patch_weights(ev), adapter.bound_chain(skin.odeskin)
        adapter.set_rest_pose(arm)
        view_layer.update()
        deps = context.evaluated_depsgraph_get()
        if not t.character:
            rest = _skin_points(skin, deps)
        P = np.empty((n,) + rest.shape)
        Ls = np.empty_like(P)
        Ms = np.empty((n, len(rest), 3, 3))
        for i in range(n):
            adapter.set_local_rotations(arm, children, R[i])
            view_layer.update()
            deps = context.evaluated_depsgraph_get()
            arm_eval = arm.evaluated_get(deps)
            if t.character:
                for skin in t.skins + others:
                    live.evaluate(skin, deps, compiled_too=True)
                view_layer.update()
                P[i] = adapter.evaluated_positions(obj, deps)[region]
            else:
                P[i] = _skin_points(skin, deps)
            Ls[i], Ms[i] = cc.lbs(rest, W, adapter.bone_motions(arm_eval, names, obj.matrix_world))
            if i % 10 == 0:
                say(0.8 * i / n, f"'{obj.name}': pose {i + 1} of {n}")
        ok = True
    finally:
        if not ok:  # as it was: the skins compiled before stay compiled
            for sk in was_compiled:
                _switch(sk, obj, False)
        handlers._busy = was_busy
        adapter.restore_pose(arm, saved)
        context.scene.frame_set(frame)
    # poses where the live solve failed (its skin thrown far off the limb, many times further
    # from linear blending than at a typical pose) are left out: the fit would spread such a
    # failure over every pose near it
    good = ~cc.failed_solves(P, Ls, OUTLIER)
    failed = int((~good).sum())
    P, Ls, Ms, R, counts = P[good], Ls[good], Ms[good], R[good], counts[good]
    deltas = cc.rest_delta(P, Ls, Ms)
    moved = np.flatnonzero(np.abs(deltas).max(axis=(0, 2)) > 1e-7)
    chans = np.stack([cc.swing_twist_channels(R[:, j]) for j in range(len(children))], axis=1)
    Wk = np.concatenate([b.weights(chans[:, j]) for j, b in enumerate(t.bases)], axis=1)
    say(0.85, f"'{obj.name}': fitting {Wk.shape[1]} shapes to {n} poses")
    B = np.zeros((Wk.shape[1], len(rest), 3))
    ridge, valid, plain = 0.0, 0.0, 0.0
    if len(moved):
        B[:, moved], ridge, valid, plain = cc.fit_validated(Wk, deltas[:, moved], Ms[:, moved],
                                                            (P - Ls)[:, moved], seed=seed, weights=counts)
    # a hinge whose ring shapes are one shape growing with the angle: one key for its range
    size = float(np.ptp(rest_all if t.character else rest, axis=0).max()) if len(rest) else 1.0
    specs, Wk, B = _fold(t, B, Wk, chans, FOLD_TOLERANCE * size)
    B[cc.negligible(Wk, B, NEGLIGIBLE * size)] = 0.0  # left out below, and counted in the fit error
    # what the fit leaves, in posed space (M times the rest-space residual)
    resid = np.einsum("nvij,nvj->nvi", Ms, deltas - np.einsum("nk,kvi->nvi", Wk, B))
    err = np.linalg.norm(resid, axis=2)
    if t.character:  # back to the whole mesh
        full = np.zeros((len(B), len(rest_all), 3))
        full[:, region] = B
        B, rest = full, rest_all
    # keys that move nothing are left out (a joint the skin does not bend, a twist it ignores)
    keep = np.abs(B).max(axis=(1, 2)) > 1e-6 * max(size, 1e-9)
    say(0.9, f"'{obj.name}': writing {int(keep.sum())} shape keys")
    _write(context, t, arm, rest, W, names, specs, B, keep)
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
    w = adapter.group_weights(obj, [drive.names(s) for s in skins])
    return np.zeros(0, dtype=np.int64) if w is None else np.flatnonzero(w > 0)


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


def _fold(t: _Target, B, W, chans, tolerance):
    """The keys to write: per joint its hat basis's keys (their weights W at the samples, their
    shapes B), or for a hinge whose ring shapes are one shape to `tolerance` (core HingeMode)
    that one key (two where its weight turns below 0: HingeMode.parts).  Returns (specs, W,
    B): per key (skin, child bone, tag, driver variables, expression, F-curve points or None),
    the keys' weights at the samples (N, K') and their shapes (K', V, 3)."""
    specs, cols, shapes = [], [], []
    k = 0
    for j, ((skin, _p, child), b) in enumerate(zip(t.joints, t.bases)):
        n = len(b)
        folded = cc.hinge_mode(b, B[k:k + n], tolerance)
        if folded is not None:
            mode, shape = folded
            for part, sign in mode.parts():  # weights within [0, 1], as glTF reads them
                tag = f"M{np.degrees(b.swing_limit):.0f}" + ("" if sign > 0 else "-")
                specs.append((skin, child, tag, ("w",), "w", part.points()))
                cols.append(part.weights(chans[:, j]))
                shapes.append(sign * shape[None])
        else:
            for key, expr in zip(b.keys(), b.expressions()):
                specs.append((skin, child, b.tag(key), b.variables(key[0]), expr, None))
            cols.append(W[:, k:k + n])
            shapes.append(B[k:k + n])
        k += n
    return specs, np.concatenate(cols, axis=1), np.concatenate(shapes)


def _write(context, t: _Target, arm, rest, W, names, specs, B, keep):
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
    for k, (skin, child, tag, variables, expr, points) in enumerate(specs):
        if not keep[k]:
            continue
        kb = obj.shape_key_add(name=_key_name(skin, child, tag), from_mix=False)
        kb.relative_key = ref
        kb.slider_min, kb.slider_max = 0.0, 1.0  # every weight within [0, 1] (core HingeMode.parts)
        adapter.write_block(kb, rest + B[k])
        fc = kb.driver_add("value")
        drv = fc.driver
        drv.type = "SCRIPTED"
        for var in variables:
            v = drv.variables.new()
            v.name, v.type = var, "TRANSFORMS"
            tg = v.targets[0]
            tg.id = arm
            tg.bone_target = child
            tg.transform_type = CHANNELS[var]
            tg.rotation_mode = "SWING_TWIST_Y"
            tg.transform_space = "LOCAL_SPACE"
        drv.expression = expr
        for mod in list(fc.modifiers):  # Blender 4.5 starts a driver with a Generator,
            fc.modifiers.remove(mod)
        while len(fc.keyframe_points):  # 5.x with the points (0, 0), (1, 1): the value as it is
            fc.keyframe_points.remove(fc.keyframe_points[0], fast=True)
        if points is not None:  # the driver's value (the swing) mapped by the curve: native
            fc.keyframe_points.add(len(points))
            for kp, co in zip(fc.keyframe_points, points):
                kp.co = co
                kp.interpolation = "LINEAR"
            fc.extrapolation = "CONSTANT"
            fc.update()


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


