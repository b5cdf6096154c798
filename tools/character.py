"""The MakeHuman body (sample_blends/makehuman, CC0) as Blender objects: the body mesh with
its UVs and skin weights as vertex groups, its default skeleton as an armature, and an
Armature modifier, as an animator starts from (run with bpy)."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402

from tests.kit import makehuman  # noqa: E402


def build(scene=None, name: str = "Human"):
    """Add the body and its armature to the scene; returns (mesh object, armature object)."""
    scene = scene or bpy.context.scene
    body = makehuman.load()
    arm_data = bpy.data.armatures.new(name + "Rig")
    arm = bpy.data.objects.new(name + "Rig", arm_data)
    scene.collection.objects.link(arm)
    view = bpy.context.view_layer
    for o in view.objects:
        o.select_set(False)
    view.objects.active = arm
    arm.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    edit = {}
    for bone_name, b in body.bones.items():
        eb = arm_data.edit_bones.new(bone_name)
        eb.head, eb.tail = b["head"], b["tail"]
        eb.roll = b["roll"]
        edit[bone_name] = eb
    for bone_name, b in body.bones.items():
        if b["parent"] in edit:
            edit[bone_name].parent = edit[b["parent"]]
    bpy.ops.object.mode_set(mode="OBJECT")

    me = bpy.data.meshes.new(name)
    me.from_pydata(body.verts.tolist(), [], body.quads.tolist())
    uv = me.uv_layers.new(name="UVMap")
    uv.data.foreach_set("uv", body.uvs.reshape(-1))
    me.update()
    ob = bpy.data.objects.new(name, me)
    scene.collection.objects.link(ob)
    for bone_name, (idx, w) in body.weights.items():
        if bone_name not in body.bones or len(idx) == 0:
            continue
        vg = ob.vertex_groups.new(name=bone_name)
        for value in np.unique(w):
            vg.add(idx[w == value].tolist(), float(value), "REPLACE")
    ob.parent = arm
    mod = ob.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    for o in view.objects:
        o.select_set(False)
    view.objects.active = ob
    ob.select_set(True)
    view.update()
    return ob, arm
