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
