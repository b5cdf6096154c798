"""A skin's life cycle: bind (from the armature, the rest curves and a pose shape), unbind."""
from __future__ import annotations

import random
from types import SimpleNamespace
import time

import bpy
import numpy as np

from . import adapter, live, registry
from .core import Rig, RigError, LayoutError, forces, patches
from .errors import InputError
from .props import SETTINGS


def _log(progress, value, text):
    if progress is not None:
        progress(value, text)


def resolve_formulation(params, model) -> str:
    """The formulation a bind uses: Automatic means Elbow for the linear model and Joint
    Frame for a model with a pose shape."""
    if params.formulation == "AUTO":
        return "JOINT_FRAME" if model.pose_shape else "ELBOW"
    return params.formulation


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
    try:
        model = forces.get(params.model)
    except RigError as e:
        raise InputError(str(e)) from None
    chain = adapter.bone_chain(arm, params.root_bone, params.bones, getattr(params, "tip_bone", ""))
    _log(progress, 0.1, f"reading {len(chain)} bones and the rings of '{curve.name}'")
    dg = context.evaluated_depsgraph_get()
    heads, tails, mats = adapter.rest_bones(arm, chain, arm.evaluated_get(dg).matrix_world)
    rings, reverse = patches.root_first(
        adapter.read_rings(curve, curve.evaluated_get(dg).matrix_world), heads[0])
    D = live.stiffness(params)
    try:
        _log(progress, 0.3, "computing the rest force")
        rig = Rig(rings, heads, tails, mats, D_bind=D, formulation=resolve_formulation(params, model),
                  blend_width=params.blend_width, joint_reach=getattr(params, "joint_reach", patches.JOINT_REACH))
        if model.pose_shape:
            _log(progress, 0.5, f"computing the {model.pose_shape} pose shape's force")
            shapes = [_read_pose_shape(context, params, model, curve, arm, chain)]
            for k, (more, frame) in enumerate(more_pose_shapes(params) if model.several else ()):
                if more is None:
                    raise InputError(f"pose shape {k + 2} has no curve object: set it or remove it")
                shapes.append(_read_pose_shape(context, SimpleNamespace(
                    pose_frame=frame, pose_shape_curve=more, pose_shape_key=""), model, curve, arm, chain))
            if reverse:
                shapes = [(shape[::-1].copy(), pose) for shape, pose in shapes]
            rig.set_pose_shapes(shapes, model.id, params.extrapolation_limit)
    except (LayoutError, RigError) as e:
        raise InputError(f"{e} (bone chain: {adapter.chain_text(chain)})") from None
    _log(progress, 0.8, "building the skin mesh")
    skin = _skin_object(context, curve, skin_name)
    if skin.odeskin.is_bound and skin.odeskin.playback == "COMPILED":
        from . import compiled  # a rebind plays live: its compiled data is stale now
        compiled.set_playback(skin, "LIVE")
    s = skin.odeskin
    for name in SETTINGS:
        setattr(s, name, getattr(params, name))
    shapes = more_pose_shapes(params)
    s.more_pose_shapes.clear()
    for more, frame in shapes:
        item = s.more_pose_shapes.add()
        item.curve, item.frame = more, frame
    adapter.store(skin, rig.to_arrays())
    s.bound_chain = "\n".join(chain)
    s.bind_id = random.randrange(1, 2 ** 31 - 1)
    s.topology = ""
    s.is_bound = True
    live.forget(skin.name)
    registry.forget_skins()
    live.evaluate(skin, context.evaluated_depsgraph_get())
    if not scene.render.use_lock_interface:
        scene.render.use_lock_interface = True
    ms = (time.perf_counter() - t0) * 1000
    s.status = (f"Bound to {len(chain)} bones, {rings.shape[0]} rings x {rings.shape[1]} points, "
                f"{rig.layout.n_patches} patches ({ms:.0f} ms)")
    _log(progress, 1.0, s.status)
    return skin


def more_pose_shapes(params) -> list:
    """The Several Poses model's pose shapes after the first, [(curve object, frame), ...],
    from a settings group's collection or a list already made."""
    items = getattr(params, "more_pose_shapes", ())
    return [(it.curve, it.frame) if hasattr(it, "frame") else tuple(it) for it in items]


def _read_pose_shape(context, params, model, curve, arm, chain):
    """The model's pose shape (final or adjacent) and the armature's pose at its frame."""
    scene = context.scene
    frame = scene.frame_current
    subframe = scene.frame_subframe
    try:
        scene.frame_set(params.pose_frame)
        dg = context.evaluated_depsgraph_get()
        pose = adapter.pose_matrices(arm.evaluated_get(dg), chain)
        if params.pose_shape_curve is not None:
            shape = params.pose_shape_curve
            rings = adapter.read_rings(shape, shape.evaluated_get(dg).matrix_world)
        elif params.pose_shape_key:
            rings = adapter.read_rings(curve, curve.evaluated_get(dg).matrix_world,
                                       shape_key=params.pose_shape_key)
        else:
            raise InputError(f"the {model.name.lower()} model needs the {model.pose_shape} pose "
                             "shape: set Pose Shape Curves or a Pose Shape Key")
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


def add_pose_shape(context, skin, model_id: str):
    """Make the skin's rings at the current frame into a pose shape to sculpt: a curve object
    (same rings and points as the rest curves, in world space) set on the skin with the frame
    and `model_id`. Rebuild binds it. Returns the curve object."""
    try:
        model = forces.get(model_id)
    except RigError as e:
        raise InputError(str(e)) from None
    if not model.pose_shape:
        raise InputError(f"the {model.name.lower()} model uses no pose shape: choose one that does")
    s = skin.odeskin
    curve = s.curve
    if curve is None:
        raise InputError("the skin's rest curves are gone: set Rest Curves again first")
    dg = context.evaluated_depsgraph_get()
    live.evaluate(skin, dg)  # the skin of this frame, whatever came before
    ev = live.evaluator(skin)
    co = adapter.read_positions(skin.data).reshape(ev.n_rows, ev.M, 3)
    mw = np.array(skin.evaluated_get(dg).matrix_world)
    rings = co[ev.sampling.ring_rows].astype(float) @ mw[:3, :3].T + mw[:3, 3]
    chain = adapter.bound_chain(s)
    head = adapter.rest_bones(s.armature, chain[:1])[0][0]
    if patches.root_first(adapter.read_rings(curve), head)[1]:
        rings = rings[::-1]  # the rest curves run tip to root: so does their pose shape
    cols = [c for c in curve.users_collection if c.library is None and c.override_library is None]
    shape = adapter.new_ring_curve(f"{curve.name}.{model.pose_shape}", rings,
                                   cols[0] if cols else context.scene.collection)
    shape.hide_render = True
    if model.several and s.model == model.id and (s.pose_shape_curve is not None or s.pose_shape_key):
        item = s.more_pose_shapes.add()  # one more pose for the model that takes several
        item.curve, item.frame = shape, context.scene.frame_current
        return shape
    s.model = model.id
    s.pose_shape_curve = shape
    s.pose_shape_key = ""
    s.pose_frame = context.scene.frame_current
    return shape


def unbind(skin, keep_mesh: bool = False) -> None:
    """Remove the rig from a skin, and what it added to drive meshes; delete the generated
    object unless `keep_mesh`."""
    from . import drive
    drive.release(skin)
    live.forget(skin.name)
    registry.forget_skins()
    if keep_mesh:
        if adapter.DATA_KEY in skin:
            del skin[adapter.DATA_KEY]
        adapter.fold_live_block(skin)  # a plain mesh in the shape it has now
        skin.odeskin.is_bound = False
        skin.odeskin.status = "Unbound"
        return
    mesh = skin.data
    bpy.data.objects.remove(skin)
    if mesh is not None and mesh.users == 0:
        bpy.data.meshes.remove(mesh)
