"""Drive a character's own mesh with an ODE skin.

The mesh keeps its Armature modifier; a Surface Deform modifier after it, bound to the skin
at the rest pose, carries the mesh's vertices with the skin, through a vertex group that is
1 inside the limb and goes smoothly to 0 towards the limb's root and tip and off the limb, so
the rest of the body deforms as before with no seam.  The mesh's data (vertices, topology,
UVs, materials, shape keys) is not changed; its other modifiers stay in their order."""
from __future__ import annotations

import bpy
import numpy as np

from . import adapter, live
from .core import slicing
from .errors import InputError

PREFIX = "ODE Skin "  # of the modifier and the vertex group made for a skin


def names(skin) -> str:
    return f"{PREFIX}{skin.name}"


def drive_mesh(context, skin, mesh_obj, fade_root: float, fade_tip: float):
    """Make mesh_obj follow the bound skin (see the module), its weights fading over fade_root
    and fade_tip limb radii (the operator's Root Blend and Tip Blend).  Returns the modifier."""
    if mesh_obj is None or mesh_obj.type != "MESH":
        raise InputError("choose the character mesh the skin should drive")
    if mesh_obj == skin:
        raise InputError("a skin cannot drive itself: choose the character mesh")
    s = skin.odeskin
    if not s.is_bound:
        raise InputError(f"'{skin.name}' is not bound")
    if s.playback == "COMPILED":
        raise InputError(f"'{skin.name}' is compiled: set its Playback to Live, Drive Mesh, then compile again")
    arm = s.armature
    if arm is None:
        raise InputError(f"the armature of '{skin.name}' is gone")
    ev = live.evaluator(skin)
    chain = adapter.bound_chain(s)
    mw = np.array(mesh_obj.matrix_world)
    inv = np.linalg.inv(mw)
    rings = ev.rig.rest_rings @ inv[:3, :3].T + inv[:3, 3]  # the rest rings in the mesh's space
    co = np.empty(len(mesh_obj.data.vertices) * 3)
    mesh_obj.data.vertices.foreach_get("co", co)
    # the fades end where the skin starts to bend: a mesh that blends its own crease with the
    # skin's folds (the MakeHuman ring finger's root fade reached over its middle joint)
    ends = [None if e is None else e @ inv[:3, :3].T + inv[:3, 3] for e in ev.rigid_ends()]
    w = slicing.limb_weights(co.reshape(-1, 3), rings, adapter.group_weights(mesh_obj, chain),
                             fade_root, fade_tip, root_end=ends[0], tip_start=ends[1])
    w = np.round(w, 6)  # as the vertex group stores them: a vertex at 0 is not in it
    if not np.any(w > 0):
        raise InputError(f"no vertex of '{mesh_obj.name}' is inside the skin '{skin.name}'")
    name = names(skin)
    old = mesh_obj.vertex_groups.get(name)
    if old is not None:
        mesh_obj.vertex_groups.remove(old)
    vg = mesh_obj.vertex_groups.new(name=name)
    idx = np.flatnonzero(w > 0)
    for value in np.unique(w[idx]):
        vg.add(idx[w[idx] == value].tolist(), float(value), "REPLACE")
    mod = mesh_obj.modifiers.get(name)
    if mod is None:
        mod = mesh_obj.modifiers.new(name, "SURFACE_DEFORM")
        last_armature = max((i for i, m in enumerate(mesh_obj.modifiers) if m.type == "ARMATURE"), default=-1)
        with context.temp_override(object=mesh_obj, active_object=mesh_obj):
            bpy.ops.object.modifier_move_to_index(modifier=name, index=last_armature + 1)
    # an Elbow crease keeps room for the driven faces: its soft wall at least their edge length
    room = edge_length(mesh_obj, co.reshape(-1, 3), w > 0.5)
    if room > s.crease_room:
        s.crease_room = room
    mod.target = skin
    mod.vertex_group = name
    mod.use_sparse_bind = True  # bind data only for the vertices the skin moves
    _bind_at_rest(context, mesh_obj, mod, arm, skin)
    skin.hide_set(True)  # the mesh shows the skin now
    skin.hide_render = True
    return mod


def edge_length(mesh_obj, co, inside) -> float:
    """Median world-space length of the mesh's edges with both ends inside (0 if none)."""
    me = mesh_obj.data
    ev = np.empty(len(me.edges) * 2, dtype=np.int32)
    me.edges.foreach_get("vertices", ev)
    ev = ev.reshape(-1, 2)
    ev = ev[inside[ev[:, 0]] & inside[ev[:, 1]]]
    if not len(ev):
        return 0.0
    mw = np.array(mesh_obj.matrix_world)[:3, :3]
    return float(np.median(np.linalg.norm((co[ev[:, 0]] - co[ev[:, 1]]) @ mw.T, axis=1)))


def _bind_at_rest(context, mesh_obj, mod, arm, skin):
    """Bind the Surface Deform while the armature is at its rest position (the skin then lies
    on the rest rings and the mesh's Armature modifier leaves it as modelled)."""
    was = arm.data.pose_position
    arm.data.pose_position = "REST"
    try:
        context.view_layer.update()
        live.evaluate(skin, context.evaluated_depsgraph_get())
        context.view_layer.update()
        with context.temp_override(object=mesh_obj, active_object=mesh_obj):
            if mod.is_bound:
                bpy.ops.object.surfacedeform_bind(modifier=mod.name)  # unbind first
            bpy.ops.object.surfacedeform_bind(modifier=mod.name)
        if not mod.is_bound:
            raise InputError(f"Blender could not bind '{mesh_obj.name}' to the skin '{skin.name}'")
    finally:
        arm.data.pose_position = was
        context.view_layer.update()
        live.evaluate(skin, context.evaluated_depsgraph_get())


def release(skin) -> None:
    """Remove the modifiers and vertex groups made to drive meshes with this skin."""
    name = names(skin)
    for ob in bpy.data.objects:
        if ob.type != "MESH" or ob.library is not None:
            continue
        mod = ob.modifiers.get(name)
        if mod is not None and mod.type == "SURFACE_DEFORM":
            ob.modifiers.remove(mod)
            vg = ob.vertex_groups.get(name)
            if vg is not None:
                ob.vertex_groups.remove(vg)
