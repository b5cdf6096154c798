"""Binding and evaluating skins: a thin shell between Blender data and odeskin.core."""
from __future__ import annotations

import random
import time

import bpy
import numpy as np

from . import adapter
from .adapter import InputError
from .core import Evaluator, Rig, RigError, LayoutError, flexural_rigidity
from .core import layout as lay
from .props import SETTINGS

# skin name -> (bind_id, subdivisions, Evaluator); rebuilt from the stored arrays when stale
_evaluators: dict = {}
# skin name -> last evaluation time in milliseconds
timings: dict = {}


# names of the file's local skins, and len(bpy.data.objects) when they were listed
_index = {"count": -1, "names": ()}


def clear_cache() -> None:
    _evaluators.clear()
    timings.clear()
    forget_skins()


def forget_skins() -> None:
    """Make the next skins_in() list the file's skins again (after bind, unbind, undo, load)."""
    _index["count"] = -1


def stiffness(settings) -> float:
    if settings.stiffness_mode == "DIRECT":
        if not settings.rigidity > 0:
            raise InputError("rigidity D must be positive")
        return float(settings.rigidity)
    try:
        return flexural_rigidity(settings.youngs_modulus, settings.thickness, settings.poisson_ratio)
    except ValueError as e:
        raise InputError(str(e)) from None


def is_skin(obj) -> bool:
    return obj is not None and obj.type == "MESH" and obj.odeskin.is_bound


def notice_skins(objects) -> None:
    """Objects the depsgraph reports as updated: a skin not listed yet (a copy, an append)
    makes the next skins_in() list the skins again."""
    listed = _index["names"]
    if any(is_skin(o) and o.name not in listed for o in objects):
        forget_skins()


def skins_in(scene):
    """The bound skins of a scene, without visiting every object of the file each frame:
    the list of skin names is redone only when objects were added or removed, a listed
    skin is gone or renamed, or after a bind, unbind, undo or load."""
    objects = bpy.data.objects
    for attempt in (0, 1):
        if attempt or _index["count"] != len(objects):
            _index["names"] = tuple(o.name for o in objects if o.library is None and is_skin(o))
            _index["count"] = len(objects)
        found, stale = [], False
        for name in _index["names"]:
            ob = objects.get(name)
            if ob is None or not is_skin(ob):
                stale = True
                break
            if scene.objects.get(name) == ob:
                found.append(ob)
        if not stale:
            return found
    return found


def _log(progress, value, text):
    if progress is not None:
        progress(value, text)


# ------------------------------------------------------------------ bind
def bind(context, params, skin_name: str = "", progress=None):
    """Bind a skin from `params` (anything with the SETTINGS attributes). Returns the skin object."""
    t0 = time.perf_counter()
    scene = context.scene
    arm, curve = params.armature, params.curve
    if arm is None:
        raise InputError("choose the armature whose bones drive the skin")
    if curve is None:
        raise InputError("no curve object is set (or it was deleted): choose the rest curves "
                         "with the cross-section rings")
    chain = adapter.bone_chain(arm, params.root_bone, params.bones)
    _log(progress, 0.1, f"reading {len(chain)} bones and the rings of '{curve.name}'")
    dg = context.evaluated_depsgraph_get()
    heads, tails, mats = adapter.rest_bones(arm, chain, arm.evaluated_get(dg).matrix_world)
    rings = adapter.read_rings(curve, curve.evaluated_get(dg).matrix_world)
    reverse = (np.linalg.norm(rings[0].mean(0) - heads[0])
               > np.linalg.norm(rings[-1].mean(0) - heads[0]))
    if reverse:
        rings = rings[::-1].copy()
    D = stiffness(params)
    try:
        _log(progress, 0.3, "computing the rest force field")
        rig = Rig(rings, heads, tails, mats, D_bind=D, formulation=params.formulation,
                  blend_width=params.blend_width)
        if params.model != "LINEAR":
            _log(progress, 0.5, "computing the target force field")
            target, pose = _read_target(context, params, curve, arm, chain)
            if reverse:
                target = target[::-1].copy()
            rig.set_target(target, pose, params.model, params.extrapolation_limit)
    except (LayoutError, RigError) as e:
        raise InputError(str(e)) from None
    _log(progress, 0.8, "building the skin mesh")
    skin = _skin_object(context, curve, skin_name)
    s = skin.odeskin
    for name in SETTINGS:
        setattr(s, name, getattr(params, name))
    adapter.store(skin, rig.to_arrays())
    s.bound_chain = "\n".join(chain)
    s.bind_id = random.randrange(1, 2 ** 31 - 1)
    s.topology = ""
    s.is_bound = True
    _evaluators.pop(skin.name, None)
    forget_skins()
    evaluate(skin, context.evaluated_depsgraph_get())
    if not scene.render.use_lock_interface:
        scene.render.use_lock_interface = True
    ms = (time.perf_counter() - t0) * 1000
    s.status = (f"Bound to {len(chain)} bones, {rings.shape[0]} rings x {rings.shape[1]} points, "
                f"{rig.layout.n_patches} patches ({ms:.0f} ms)")
    _log(progress, 1.0, s.status)
    return skin


def _read_target(context, params, curve, arm, chain):
    """The final/adjacent skin and the armature's pose at the target frame."""
    what = "final" if params.model == "INTERPOLATION" else "adjacent"
    scene = context.scene
    frame = scene.frame_current
    subframe = scene.frame_subframe
    try:
        scene.frame_set(params.target_frame)
        dg = context.evaluated_depsgraph_get()
        pose = adapter.pose_matrices(arm.evaluated_get(dg), chain)
        if params.target_curve is not None:
            tgt = params.target_curve
            rings = adapter.read_rings(tgt, tgt.evaluated_get(dg).matrix_world)
        elif params.target_shape_key:
            rings = adapter.read_rings(curve, curve.evaluated_get(dg).matrix_world,
                                       shape_key=params.target_shape_key)
        else:
            raise InputError(f"the {params.model.lower()} model needs the {what}-pose skin: "
                             "set Target Curves or a Target Shape Key")
    finally:
        scene.frame_set(frame, subframe=subframe)
    return rings, pose


def _skin_object(context, curve, skin_name):
    """Reuse this curve's skin (or the named mesh object), else make one beside the curves."""
    name = skin_name or f"{curve.name}.skin"
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type == "MESH" and obj.library is None and (
            skin_name or obj.odeskin.curve == curve or obj.odeskin.is_bound):
        if obj.name not in context.scene.objects:
            context.scene.collection.objects.link(obj)
        return obj
    mesh = bpy.data.meshes.new(name)
    obj = bpy.data.objects.new(name, mesh)
    cols = [c for c in curve.users_collection if c.library is None and c.override_library is None]
    (cols[0] if cols else context.scene.collection).objects.link(obj)
    return obj


def unbind(skin, keep_mesh: bool = False) -> None:
    """Remove the rig from a skin; delete the generated object unless `keep_mesh`."""
    _evaluators.pop(skin.name, None)
    timings.pop(skin.name, None)
    forget_skins()
    if keep_mesh:
        if adapter.DATA_KEY in skin:
            del skin[adapter.DATA_KEY]
        skin.odeskin.is_bound = False
        skin.odeskin.status = "Unbound"
        return
    mesh = skin.data
    bpy.data.objects.remove(skin)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)


# -------------------------------------------------------------- evaluate
class _Live:
    """What a skin's frames need that only changes with a bind or a resolution change."""
    __slots__ = ("key", "ev", "chain")

    def __init__(self, key, ev, chain):
        self.key, self.ev, self.chain = key, ev, chain


def _live(skin) -> _Live:
    s = skin.odeskin
    key = (s.bind_id, s.subdivisions)
    hit = _evaluators.get(skin.name)
    if hit is not None and hit.key == key:
        return hit
    arrays = adapter.load(skin)
    if arrays is None:
        raise InputError("the skin has lost its rig data: bind again")
    try:
        ev = Evaluator(Rig.from_arrays(arrays), s.subdivisions, dtype=np.float32)
    except (KeyError, ValueError) as e:
        raise InputError(f"the stored rig data is unreadable ({e}): bind again") from None
    chain = [n for n in s.bound_chain.split("\n") if n]
    if len(chain) != len(ev.rig.rest_pose):
        raise InputError("the stored bone chain does not match the rig data: bind again")
    live = _evaluators[skin.name] = _Live(key, ev, chain)
    return live


def _evaluator(skin) -> Evaluator:
    return _live(skin).ev


def evaluate(skin, depsgraph, rebuild_topology: bool = False) -> None:
    """Solve the skin for the armature's evaluated pose and write the mesh positions."""
    t0 = time.perf_counter()
    s = skin.odeskin
    mesh = skin.data
    if skin.library is not None or mesh is None or mesh.library is not None:
        raise InputError(f"'{skin.name}' or its mesh is linked from a library and read-only: "
                         "make it local (or bake the skin in its own file)")
    if mesh.is_editmode:
        return  # the user is editing the skin mesh: leave it alone until Edit Mode ends
    arm = s.armature
    if arm is None:
        raise InputError("the armature was deleted: set it again and bind")
    live = _live(skin)
    ev = live.ev
    # the skin is world-locked to the skeleton: evaluating for the bones as seen from the skin
    # object gives its local coordinates directly (the evaluation commutes with affine maps)
    mw = skin.evaluated_get(depsgraph).matrix_world
    if not abs(mw.determinant()) > 1e-18:
        raise InputError(f"'{skin.name}' is scaled to zero: give the skin object a scale")
    pose = adapter.pose_matrices(arm.evaluated_get(depsgraph), live.chain, mw.inverted())
    pts = ev.evaluate(pose, stiffness(s))
    topology = f"{s.subdivisions}:{int(s.use_caps)}:{ev.n_rows}x{ev.M}"
    if rebuild_topology or s.topology != topology:
        clear_bake(skin)  # shape keys cannot follow a new topology
        flip = lay.outward_flip(ev.rig.rest_rings)
        loops, starts, _ = lay.grid_topology(ev.n_rows, ev.M, s.use_caps, flip)
        uvs = lay.grid_uvs(ev.sampling.row_s, ev.M, s.use_caps, flip)
        adapter.build_topology(mesh, ev.n_rows, ev.M, loops, starts, uvs)
        s.topology = topology
    elif len(mesh.vertices) != ev.n_rows * ev.M:
        raise InputError("the skin mesh's topology was edited: press Rebuild to restore it")
    adapter.write_positions(mesh, pts)
    timings[skin.name] = (time.perf_counter() - t0) * 1000


def evaluate_safely(skin, depsgraph, rebuild_topology: bool = False) -> bool:
    """evaluate(), with any error shown in the skin's status instead of raised."""
    try:
        evaluate(skin, depsgraph, rebuild_topology)
    except Exception as e:  # a handler must never raise
        msg = f"Error: {e}"
        try:
            if skin.odeskin.status != msg:
                skin.odeskin.status = msg
        except Exception:
            pass
        return False
    else:
        s = skin.odeskin
        if s.status.startswith("Error"):
            s.status = "Bound"
        return True


# ------------------------------------------------------------------ bake
BAKE_PREFIX = "odeskin "


def clear_bake(skin) -> int:
    """Remove baked shape keys; returns how many were removed."""
    keys = skin.data.shape_keys if skin.data is not None else None
    if keys is None:
        return 0
    baked = [kb for kb in keys.key_blocks if kb.name.startswith(BAKE_PREFIX)]
    for kb in baked:
        skin.shape_key_remove(kb)
    keys = skin.data.shape_keys
    if keys is not None and len(keys.key_blocks) == 1:
        skin.shape_key_remove(keys.key_blocks[0])  # the Basis the bake added
    return len(baked)


def bake(context, skin, frame_start: int, frame_end: int, progress=None) -> int:
    """Bake the skin over a frame range into shape keys (one per frame, keyed on and off),
    so the file plays and renders without odeskin. Live update is turned off."""
    if frame_end < frame_start:
        raise InputError("the bake's end frame is before its start frame")
    scene = context.scene
    frame, subframe = scene.frame_current, scene.frame_subframe
    s = skin.odeskin
    clear_bake(skin)
    mesh = skin.data
    frames = list(range(frame_start, frame_end + 1))
    shots = []
    try:
        for i, f in enumerate(frames):
            scene.frame_set(f)
            evaluate(skin, context.evaluated_depsgraph_get())
            co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
            mesh.attributes["position"].data.foreach_get("vector", co)
            shots.append(co)
            _log(progress, 0.8 * (i + 1) / len(frames), f"baking frame {f} ({i + 1}/{len(frames)})")
    finally:
        scene.frame_set(frame, subframe=subframe)
    skin.shape_key_add(name="Basis", from_mix=False)
    keys = mesh.shape_keys
    for i, (f, co) in enumerate(zip(frames, shots)):
        kb = skin.shape_key_add(name=f"{BAKE_PREFIX}{f:04d}", from_mix=False)
        kb.data.foreach_set("co", co)
        path = f'key_blocks["{kb.name}"].value'
        for at, value in ((f - 1, 0.0), (f, 1.0), (f + 1, 0.0)):
            kb.value = value
            keys.keyframe_insert(path, frame=at)
        _log(progress, 0.8 + 0.2 * (i + 1) / len(frames), f"keying frame {f}")
    s.live = False
    s.status = f"Baked frames {frame_start}-{frame_end} to shape keys (live update off)"
    return len(frames)
