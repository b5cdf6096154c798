"""Rings from a character mesh: the bpy side of odeskin.core.slicing."""
from __future__ import annotations

import numpy as np

from . import adapter
from .core import LayoutError, slicing
from .errors import InputError


def _mesh_arrays(mesh_obj):
    """World-space rest vertices (the mesh's own data, before modifiers and shape keys) and
    its triangles."""
    me = mesh_obj.data
    n = len(me.vertices)
    co = np.empty(n * 3)
    me.vertices.foreach_get("co", co)
    mw = np.array(mesh_obj.matrix_world)
    V = co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    me.calc_loop_triangles()
    tri = np.empty(len(me.loop_triangles) * 3, dtype=np.int32)
    me.loop_triangles.foreach_get("vertices", tri)
    return V, tri.reshape(-1, 3)


def rings_from_mesh(context, mesh_obj, arm, root: str, tip: str, vertex_group: str = "",
                    threshold: float = 0.5, n_rings: int = 24, n_points: int = 32,
                    name: str = "", progress=None):
    """Slice mesh_obj along the armature's chain root..tip into a new curve object of
    n_rings closed poly rings of n_points each (the layout Bind takes).  The part sliced is
    the faces whose vertices all weigh at least `threshold` in the vertex group, or (without
    one) in the chain's bones' groups together.  Returns (curve object, chain, result); the
    mesh is not changed."""
    if mesh_obj is None or mesh_obj.type != "MESH":
        raise InputError("choose the character mesh to make rings from")
    chain = adapter.bone_chain(arm, root, "", tip)
    if len(chain) < 1:
        raise InputError("the bone chain is empty")
    if progress:
        progress(0.1, f"reading '{mesh_obj.name}' and {adapter.chain_text(chain)}")
    V, T = _mesh_arrays(mesh_obj)
    if len(T) == 0:
        raise InputError(f"'{mesh_obj.name}' has no faces")
    if vertex_group:
        if vertex_group not in mesh_obj.vertex_groups:
            raise InputError(f"'{mesh_obj.name}' has no vertex group '{vertex_group}'")
        w = adapter.group_weights(mesh_obj, [vertex_group])
    else:
        w = adapter.group_weights(mesh_obj, chain)
        if w is None or not w.any():
            raise InputError(f"'{mesh_obj.name}' has no vertex groups named after the bones "
                             f"{adapter.chain_text(chain)}: paint weights or choose a vertex group")
    T = T[(w[T] >= threshold).all(axis=1)]
    if len(T) == 0:
        raise InputError(f"no face of '{mesh_obj.name}' weighs {threshold:g} or more in "
                         + (f"'{vertex_group}'" if vertex_group else adapter.chain_text(chain)))
    heads, tails, mats = adapter.rest_bones(arm, chain, np.array(arm.matrix_world))
    if progress:
        progress(0.4, f"slicing {len(T)} triangles")
    try:
        # each ring starts where the root bone's own X axis points (carried along the chain),
        # so a rig turned or moved gets the same rings, turned or moved with it
        res = slicing.rings_from_mesh(V, T, heads, tails, n_rings, n_points, start_dir=mats[0][:3, 0])
    except LayoutError as e:
        raise InputError(f"{e} (bone chain: {adapter.chain_text(chain)})") from None
    if progress:
        progress(0.9, "making the curve object")
    curve = adapter.new_ring_curve(name or f"{mesh_obj.name}.rings", res.rings, context.scene.collection)
    return curve, chain, res
