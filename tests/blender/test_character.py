"""A character mesh with an armature and weights (the MakeHuman body): rings from the mesh,
chains from a root and a tip bone, and binding them."""
import bpy
import numpy as np
import pytest
from mathutils.bvhtree import BVHTree

import character
from conftest import MODULE
from tests.kit import makehuman as mh


def _addon_module(name):
    import importlib
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


@pytest.fixture
def human(scene):
    ob, arm = character.build(scene)
    return ob, arm


def _rest_coords(ob):
    co = np.empty(len(ob.data.vertices) * 3)
    ob.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _curve_rings(curve):
    return np.array([[tuple(p.co)[:3] for p in sp.points] for sp in curve.data.splines])


def test_chain_from_a_root_and_a_tip_bone(human):
    adapter, InputError = _addon_module("adapter"), _addon_module("errors").InputError

    _, arm = human
    assert adapter.bone_chain(arm, "upperarm01.L", tip="lowerarm02.L") == mh.ARM
    assert adapter.bone_chain(arm, "upperleg01.L", tip="lowerleg02.L") == mh.LEG
    with pytest.raises(InputError, match="not below"):
        adapter.bone_chain(arm, "upperleg01.L", tip="lowerarm02.L")
    with pytest.raises(InputError, match="no bone 'elbow'"):
        adapter.bone_chain(arm, "upperarm01.L", tip="elbow")


def test_rings_from_the_arm_lie_on_the_body_and_bind(human):
    ob, arm = human
    scene = bpy.context.scene
    before = _rest_coords(ob)
    groups = len(ob.vertex_groups)
    kw = dict(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L", tip_bone="lowerarm02.L",
              rings=20, points=24)
    # undo takes the rings away and leaves the body
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.odeskin.rings_from_mesh(**kw) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="after")
    bpy.ops.ed.undo()
    assert "Human.rings" not in bpy.data.objects and "Human" in bpy.data.objects
    ob, arm, scene = bpy.data.objects["Human"], bpy.data.objects["HumanRig"], bpy.context.scene
    res = bpy.ops.odeskin.rings_from_mesh(**kw)
    assert res == {"FINISHED"}
    curve = scene.odeskin.curve
    assert curve is not None and curve.type == "CURVE"
    assert [len(sp.points) for sp in curve.data.splines] == [24] * 20
    assert all(sp.use_cyclic_u and sp.type == "POLY" for sp in curve.data.splines)
    assert "stopped at" in scene.odeskin.status and "runs out" in scene.odeskin.status
    # every ring point on the body's surface (a BVH of the mesh as Blender triangulates it)
    ob.data.calc_loop_triangles()
    tree = BVHTree.FromPolygons([tuple(v) for v in before], [tuple(t.vertices) for t in ob.data.loop_triangles])
    rings = _curve_rings(curve)
    gap = max(tree.find_nearest(tuple(p))[3] for p in rings.reshape(-1, 3))
    assert gap < 1e-5
    # the mesh is untouched
    assert np.array_equal(_rest_coords(ob), before) and len(ob.vertex_groups) == groups
    # the panel is set for Bind: bind and bend the elbow
    assert (scene.odeskin.root_bone, scene.odeskin.tip_bone) == ("upperarm01.L", "lowerarm02.L")
    assert bpy.ops.odeskin.bind() == {"FINISHED"}
    skin = bpy.data.objects[curve.name + ".skin"]
    assert skin.odeskin.status.startswith("Bound to 4 bones")
    pb = arm.pose.bones["lowerarm01.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (np.radians(60.0), 0.0, 0.0)
    bpy.context.view_layer.update()
    scene.frame_set(scene.frame_current)
    n = len(skin.data.vertices)
    X = np.empty(n * 3)
    skin.data.vertices.foreach_get("co", X)
    X = X.reshape(-1, 3) @ np.array(skin.matrix_world)[:3, :3].T + np.array(skin.matrix_world)[:3, 3]
    assert np.all(np.isfinite(X))
    # the forearm's skin went with the forearm bone: its far end is within the arm's radius of
    # the posed wrist
    wrist = np.array(arm.matrix_world @ arm.pose.bones["lowerarm02.L"].tail)
    ring = X.reshape(-1, 24, 3)[-1]
    radius = np.linalg.norm(rings[-1] - rings[-1].mean(axis=0), axis=1).mean()
    assert np.linalg.norm(ring.mean(axis=0) - wrist) < 3 * radius


def test_rings_from_a_mesh_without_weights_or_a_bad_chain_are_refused(human):
    ob, arm = human
    scene = bpy.context.scene
    body = mh.load()
    me = bpy.data.meshes.new("Plain")
    me.from_pydata(body.verts.tolist(), [], body.quads.tolist())
    plain = bpy.data.objects.new("Plain", me)  # the same body without weights
    scene.collection.objects.link(plain)
    n = len(bpy.data.objects)
    kw = dict(armature=arm.name, root_bone="upperarm01.L")
    for args, msg in ((dict(mesh="Plain", tip_bone="lowerarm02.L"), "no vertex groups named after the bones"),
                      (dict(mesh=ob.name, tip_bone="upperleg01.L"), "not below"),
                      (dict(mesh=ob.name, tip_bone="lowerarm02.L", vertex_group="nothing"),
                       "no vertex group 'nothing'"),
                      (dict(mesh="Gone", tip_bone="lowerarm02.L"), "no object named 'Gone'")):
        with pytest.raises(RuntimeError, match=msg):
            bpy.ops.odeskin.rings_from_mesh(**kw, **args)
        assert msg in scene.odeskin.status  # the panel says it too
    assert len(bpy.data.objects) == n  # nothing made


def _evaluated(ob):
    dg = bpy.context.evaluated_depsgraph_get()
    me = ob.evaluated_get(dg).to_mesh()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    ob.evaluated_get(dg).to_mesh_clear()
    return co.reshape(-1, 3)


@pytest.fixture
def driven_arm(human):
    ob, arm = human
    scene = bpy.context.scene
    assert bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L",
                                           tip_bone="lowerarm02.L", rings=24, points=32) == {"FINISHED"}
    assert bpy.ops.odeskin.bind(subdivisions=3) == {"FINISHED"}
    skin = bpy.data.objects["Human.rings.skin"]
    assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name) == {"FINISHED"}
    return ob, arm, skin, scene


def test_the_character_mesh_follows_the_skin_inside_the_limb_and_its_armature_elsewhere(driven_arm):
    ob, arm, skin, scene = driven_arm
    rest = _rest_coords(ob)
    mod = ob.modifiers[f"ODE Skin {skin.name}"]
    assert mod.type == "SURFACE_DEFORM" and mod.is_bound
    assert [m.type for m in ob.modifiers] == ["ARMATURE", "SURFACE_DEFORM"]
    assert skin.hide_get() and skin.hide_render
    w = np.zeros(len(rest))
    vg = ob.vertex_groups[mod.vertex_group]
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group == vg.index:
                w[v.index] = g.weight
    inside, outside = w > 0.999, w == 0.0
    assert inside.sum() > 200 and outside.sum() > 10000
    # at rest the mesh is as modelled
    scene.frame_set(scene.frame_current)
    assert np.abs(_evaluated(ob) - rest).max() < 1e-4
    # bend the elbow: inside the limb the mesh lies on the skin, elsewhere it is its armature's
    pb = arm.pose.bones["lowerarm01.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (np.radians(90.0), 0.0, 0.0)
    bpy.context.view_layer.update()
    scene.frame_set(scene.frame_current)
    driven = _evaluated(ob)
    mod.show_viewport = False
    lbs = _evaluated(ob)
    mod.show_viewport = True
    assert np.abs(driven[outside] - lbs[outside]).max() < 1e-6
    assert np.abs(driven[inside] - lbs[inside]).max() > 0.005  # the skin differs from linear blending
    dg = bpy.context.evaluated_depsgraph_get()
    tree = BVHTree.FromObject(skin, dg)
    mwi = np.linalg.inv(np.array(ob.matrix_world)) @ np.array(skin.matrix_world)
    inv = np.linalg.inv(mwi)
    gap = [tree.find_nearest(tuple(inv[:3, :3] @ p + inv[:3, 3]))[3] for p in driven[inside][::5]]
    assert np.percentile(gap, 95) < 0.004  # the limb's vertices ride on the skin (rings 4 cm round)
    # no seam: where the mesh blends from the skin to its armature no edge stretches or
    # shrinks much
    e = np.array([tuple(ed.vertices) for ed in ob.data.edges])
    L0 = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
    ratio = np.linalg.norm(driven[e[:, 0]] - driven[e[:, 1]], axis=1) / L0
    ratio_lbs = np.linalg.norm(lbs[e[:, 0]] - lbs[e[:, 1]], axis=1) / L0
    fade = (w > 0) & (w < 1)
    fe = fade[e[:, 0]] | fade[e[:, 1]]
    # (measured: the blend zone's edges 0.90-1.03 of their rest length, the Armature
    # modifier's there 0.88-1.15; the crease inside the elbow 0.09 at the least, LBS 0.16)
    assert 0.8 < ratio[fe].min() and ratio[fe].max() < 1.25
    assert ratio.min() > 0.05 and ratio.max() <= ratio_lbs.max()
    # the mesh data itself is untouched, and Unbind removes what drives it
    assert np.array_equal(_rest_coords(ob), rest) and len(ob.data.uv_layers) == 1
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.unbind() == {"FINISHED"}
    assert [m.type for m in ob.modifiers] == ["ARMATURE"] and mod_name_gone(ob)


def mod_name_gone(ob):
    return not any(g.name.startswith("ODE Skin ") for g in ob.vertex_groups)
