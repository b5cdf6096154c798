"""Skin rigs in real Blender: bind, scrub, pose, save/reopen, undo, unbind, render."""
import bpy
import numpy as np
import pytest

import scenes
from scenes import AUTO_LINEAR
from conftest import run_fresh
from odeskin.core import Evaluator, Rig, flexural_rigidity


def _bind(arm, curve, names, **kw):
    res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name, **kw)
    assert res == {"FINISHED"}
    return bpy.data.objects[kw.get("skin") or curve.name + ".skin"]


def _rings(curve, K, M):
    mw = np.array(curve.matrix_world)
    return (scenes.curve_points(curve).reshape(K, M, -1)[..., :3]) @ mw[:3, :3].T + mw[:3, 3]


def _core_reference(arm, curve, names, K, M, subdivisions=4):
    """An evaluator built here from Blender's own bone and curve data."""
    mw = np.array(arm.matrix_world)
    bones = arm.data.bones
    mats = np.stack([mw @ np.array(bones[n].matrix_local) for n in names])
    heads = np.stack([mw @ np.array(list(bones[n].head_local) + [1]) for n in names])[:, :3]
    tails = np.stack([mw @ np.array(list(bones[n].tail_local) + [1]) for n in names])[:, :3]
    D = flexural_rigidity(1000.0, 0.1, 0.3)
    return Evaluator(Rig(_rings(curve, K, M), heads, tails, mats, D_bind=D, formulation=AUTO_LINEAR),
                     subdivisions)


def _pose(arm, names):
    ob = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mw = np.array(ob.matrix_world)
    return np.stack([mw @ np.array(ob.pose.bones[n].matrix) for n in names])


@pytest.fixture
def limb(scene):
    arm, curve, names = scenes.make_limb(n_rings=17, n_points=24)
    scenes.key_rotation(arm, names[1], 1, 0.0)
    scenes.key_rotation(arm, names[1], 20, 1.6)
    scenes.key_rotation(arm, names[0], 1, 0.0)
    scenes.key_rotation(arm, names[0], 20, -0.4, axis=2)
    scene.frame_start, scene.frame_end = 1, 20
    scene.frame_set(1)
    return arm, curve, names


def test_bind_rest_passes_through_curve_vertices_and_matches_core(limb):
    arm, curve, names = limb
    skin = _bind(arm, curve, names)
    v = scenes.skin_vertices(skin).reshape(-1, 24, 3)
    rings = _rings(curve, 17, 24)
    size = np.ptp(rings.reshape(-1, 3), axis=0).max()
    assert np.abs(v[::4] - rings).max() <= 1e-6 * size
    ref = _core_reference(arm, curve, names, 17, 24).evaluate(_pose(arm, names))
    assert np.abs(v - ref).max() <= 1e-6 * size
    assert skin.data.uv_layers.get("UVMap") is not None
    assert all(p.use_smooth for p in skin.data.polygons)
    assert skin.odeskin.status.startswith("Bound")


def test_scrubbing_matches_core_at_posed_frames(limb):
    arm, curve, names = limb
    skin = _bind(arm, curve, names)
    ev = _core_reference(arm, curve, names, 17, 24)
    size = 2.3
    prev = None
    for f in (5, 12, 20, 3):
        bpy.context.scene.frame_set(f)
        v = scenes.skin_vertices(skin)
        ref = ev.evaluate(_pose(arm, names)).reshape(-1, 3)
        assert np.abs(v - ref).max() <= 1e-5 * size, f
        if prev is not None:
            assert np.abs(v - prev).max() > 1e-3  # it moved
        prev = v


def test_posing_in_pose_mode_updates_live(limb):
    arm, curve, names = limb
    skin = _bind(arm, curve, names)
    arm.animation_data_clear()
    before = scenes.skin_vertices(skin)
    arm.pose.bones[names[1]].rotation_euler = (0.9, 0, 0)
    bpy.context.view_layer.update()  # fires depsgraph_update_post
    after = scenes.skin_vertices(skin)
    ref = _core_reference(arm, curve, names, 17, 24).evaluate(_pose(arm, names)).reshape(-1, 3)
    assert np.abs(after - before).max() > 1e-2
    assert np.abs(after - ref).max() <= 1e-5 * 2.3


def test_several_rigs_are_independent(scene):
    rigs = []
    for i in range(3):
        arm, curve, names = scenes.make_limb(name=f"F{i}", location=(i * 1.0, 0, 0))
        scenes.key_rotation(arm, names[1], 1, 0.0)
        scenes.key_rotation(arm, names[1], 10, 0.5 * (i + 1))
        rigs.append((arm, curve, names))
    scene.frame_set(1)
    skins = [_bind(*r) for r in rigs]
    scene.frame_set(10)
    for (arm, curve, names), skin in zip(rigs, skins):
        ref = _core_reference(arm, curve, names, 17, 24).evaluate(_pose(arm, names)).reshape(-1, 3)
        assert np.abs(scenes.skin_vertices(skin) - ref).max() <= 1e-5 * 2.3


def test_user_additions_survive_rebuild_and_resolution_change(limb):
    arm, curve, names = limb
    skin = _bind(arm, curve, names)
    mat = bpy.data.materials.new("SkinMat")
    skin.data.materials.append(mat)
    skin.modifiers.new("Subdiv", "SUBSURF")
    skin.location = (0.5, 0.0, 0.0)
    skin.odeskin.subdivisions = 2  # topology rebuild
    bpy.context.scene.frame_set(12)
    assert len(skin.data.vertices) == (16 * 2 + 1) * 24
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.rebuild() == {"FINISHED"}
    assert skin.data.materials[0] == mat and "Subdiv" in skin.modifiers
    assert tuple(skin.location) == (0.5, 0.0, 0.0)
    # world-locked to the skeleton whatever the skin object's transform
    ev = _core_reference(arm, curve, names, 17, 24, subdivisions=2)
    ob = skin.evaluated_get(bpy.context.evaluated_depsgraph_get())
    world = scenes.live_key_positions(skin) + np.array([0.5, 0, 0])
    assert np.abs(world - ev.evaluate(_pose(arm, names)).reshape(-1, 3)).max() <= 1e-5 * 2.3
    assert ob.data.uv_layers.get("UVMap") is not None


def test_interpolation_from_shape_key_hits_final_shape(limb):
    arm, curve, names = limb
    scene = bpy.context.scene
    # final skin: the rest rings moved by the frame-20 pose plus a flexor bulge, as a shape key
    ev = _core_reference(arm, curve, names, 17, 24, subdivisions=1)
    scene.frame_set(20)
    final = ev.evaluate(_pose(arm, names))
    z = _rings(curve, 17, 24)[..., 2]
    bump = 0.03 * np.exp(-((z - 1.0) / 0.25) ** 2)
    c = final.mean(axis=1, keepdims=True)
    final = final + (final - c) * (bump / 0.15)[..., None]
    scene.frame_set(1)
    curve.shape_key_add(name="Basis")
    key = curve.shape_key_add(name="Final")
    key.data.foreach_set("co", final.reshape(-1))  # curve at the origin: world == local
    rest_before = scenes.curve_points(curve)
    skin = _bind(arm, curve, names, model="INTERPOLATION", pose_shape_key="Final", pose_frame=20)
    assert np.array_equal(scenes.curve_points(curve), rest_before)
    scene.frame_set(20)
    v = scenes.skin_vertices(skin).reshape(-1, 24, 3)
    assert np.abs(v[::4] - final).max() <= 1e-5 * 2.3
    scene.frame_set(1)
    v = scenes.skin_vertices(skin).reshape(-1, 24, 3)
    assert np.abs(v[::4] - _rings(curve, 17, 24)).max() <= 1e-5 * 2.3


def test_undo_after_bind_and_unbind_leaves_sources(limb):
    arm, curve, names = limb
    pts = scenes.curve_points(curve).copy()
    n_obj = len(bpy.data.objects)
    bpy.ops.ed.undo_push(message="before bind")
    _bind(arm, curve, names)
    # operators called from Python do not push undo steps themselves; the UI does it after
    # every operator with the UNDO option, as this does
    assert "UNDO" in bpy.types.ODESKIN_OT_bind.bl_options
    bpy.ops.ed.undo_push(message="Bind ODE Skin")
    assert len(bpy.data.objects) == n_obj + 1
    bpy.ops.ed.undo()
    assert len(bpy.data.objects) == n_obj
    assert "LimbRings.skin" not in bpy.data.objects
    curve = bpy.data.objects["LimbRings"]
    arm = bpy.data.objects["LimbArm"]
    assert np.array_equal(scenes.curve_points(curve), pts)
    bpy.ops.ed.redo()
    assert "LimbRings.skin" in bpy.data.objects
    skin = bpy.data.objects["LimbRings.skin"]
    bpy.context.scene.frame_set(7)  # the redone rig still evaluates
    assert skin.odeskin.status.startswith("Bound")
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.unbind() == {"FINISHED"}
    assert "LimbRings.skin" not in bpy.data.objects
    assert np.array_equal(scenes.curve_points(bpy.data.objects["LimbRings"]), pts)
    assert [b.name for b in bpy.data.objects["LimbArm"].data.bones] == names


def test_save_and_reopen_in_fresh_process_scrubs_identically(limb, tmp_path):
    arm, curve, names = limb
    skin = _bind(arm, curve, names)
    frames = [1, 6, 13, 20]
    here = {}
    for f in frames:
        bpy.context.scene.frame_set(f)
        here[f] = scenes.skin_vertices(skin)
    bind_id = skin.odeskin.bind_id
    path = tmp_path / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    out = run_fresh(
        "import numpy as np, scenes\n"
        "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n"
        "skin = bpy.data.objects['LimbRings.skin']\n"
        "res = {'bind_id': skin.odeskin.bind_id, 'status': skin.odeskin.status}\n"
        "for f in (1, 6, 13, 20):\n"
        "    bpy.context.scene.frame_set(f)\n"
        "    res[str(f)] = scenes.skin_vertices(skin).tolist()\n"
        "print(json.dumps(res))\n", path)
    assert out["bind_id"] == bind_id and out["status"].startswith("Bound")
    # the reopened skin moves with the armature from frame to frame
    assert np.abs(np.array(out["1"]) - np.array(out["20"])).max() > 0.1
    for f in frames:
        assert np.abs(np.array(out[str(f)]) - here[f]).max() <= 1e-6, f
    assert "Traceback" not in out["_stderr"]


def test_headless_animation_render_matches_single_frames(limb, tmp_path):
    arm, curve, names = limb
    scene = bpy.context.scene
    _bind(arm, curve, names)
    scenes.add_camera_and_sun()
    r = scene.render
    r.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = 4
    scene.cycles.use_denoising = False
    r.resolution_x, r.resolution_y, r.resolution_percentage = 96, 72, 100
    r.image_settings.file_format = "PNG"
    scene.frame_start, scene.frame_end = 1, 20
    scene.frame_step = 19
    r.filepath = str(tmp_path / "anim_")
    scene.frame_set(10)  # the render must not depend on the frame it started from
    bpy.ops.render.render(animation=True)
    a1, a20 = scenes.read_png(tmp_path / "anim_0001.png"), scenes.read_png(tmp_path / "anim_0020.png")
    assert np.abs(a1 - a20).max() > 0.2  # the limb moved
    for f, anim in ((1, a1), (20, a20)):
        scene.frame_set(f)
        r.filepath = str(tmp_path / f"still_{f}.png")
        bpy.ops.render.render(write_still=True)
        still = scenes.read_png(tmp_path / f"still_{f}.png")
        assert np.abs(still - anim).max() < 1e-6, f
    assert scene.render.use_lock_interface


def test_bind_reports_bad_input(limb):
    arm, curve, names = limb
    with pytest.raises(RuntimeError, match="no bone 'nope'"):
        bpy.ops.odeskin.bind(armature=arm.name, root_bone="nope", curve=curve.name)
    with pytest.raises(RuntimeError, match="needs the final pose shape"):
        bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                             model="INTERPOLATION")
    cu = curve.data
    scenes.add_spline(cu, np.random.default_rng(0).normal(size=(7, 3)))
    with pytest.raises(RuntimeError, match="same number of points"):
        bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name)
    assert "LimbRings.skin" not in bpy.data.objects
    assert bpy.context.scene.odeskin.status.startswith("Error")


def test_skin_operators_by_name_without_the_skin_active(limb):
    arm, curve, names = limb
    assert not bpy.ops.odeskin.rebuild.poll()  # no skin in the scene yet
    skin = _bind(arm, curve, names)
    bpy.context.view_layer.objects.active = arm
    assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    with pytest.raises(RuntimeError, match="'Nope' is not an ODE skin"):
        bpy.ops.odeskin.unbind(skin="Nope")
    bpy.context.scene.frame_set(14)
    posed = scenes.skin_local(skin).copy()
    assert bpy.ops.odeskin.unbind(skin=skin.name, keep_mesh=True) == {"FINISHED"}
    kept = bpy.data.objects["LimbRings.skin"]
    assert not kept.odeskin.is_bound and len(kept.data.vertices) > 0
    # a plain mesh in the shape it had: its own vertices, no shape key of odeskin's left
    assert kept.data.shape_keys is None
    co = np.empty(len(kept.data.vertices) * 3, np.float32)
    kept.data.vertices.foreach_get("co", co)
    assert np.abs(co.reshape(-1, 3) - posed).max() <= 1e-6
    bpy.context.scene.frame_set(1)
    assert np.abs(scenes.skin_local(kept) - posed).max() <= 1e-6


def _drawn_rings(curve, K):
    """The curve as Blender evaluates and draws it, per ring, in world space."""
    dg = bpy.context.evaluated_depsgraph_get()
    ev = curve.evaluated_get(dg)
    me = ev.to_mesh()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    ev.to_mesh_clear()
    mw = np.array(curve.matrix_world)
    return (co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]).reshape(K, -1, 3)


@pytest.mark.parametrize("spline_type", ["BEZIER", "NURBS"])
def test_bezier_and_nurbs_rings_bind_as_blender_draws_them(scene, spline_type):
    """The rest skin lies on the curves as displayed (at their resolution), not on the control
    polygon: within 1 % of the ring radius of Blender's own evaluation of the curve."""
    arm, curve, names = scenes.make_limb(spline_type=spline_type, n_rings=9, n_points=6)
    for sp in curve.data.splines:
        sp.resolution_u = 5
    drawn = _drawn_rings(curve, 9)
    skin = _bind(arm, curve, names, subdivisions=2)
    M = drawn.shape[1]
    assert M > 6 and len(skin.data.vertices) == (8 * 2 + 1) * M
    v = scenes.skin_vertices(skin).reshape(-1, M, 3)[::2]
    radius = np.linalg.norm(drawn - drawn.mean(axis=1, keepdims=True), axis=2).min()
    assert np.abs(v - drawn).max() <= 0.01 * radius
    # and the control points alone would not do: the control polygon lies off the curve
    control = scenes.curve_points(curve).reshape(9, 6, -1)[..., :3]
    dist = np.linalg.norm(control[:, :, None] - drawn[:, None], axis=-1).min(axis=2)
    assert dist.max() > 0.01 * radius or spline_type == "BEZIER"


def test_bezier_circles_as_blender_adds_them(scene):
    """Bezier circles (4 points, round handles): the skin's cross-section is the circle's."""
    arm, curve, names = scenes.make_limb(n_rings=9, n_points=4)
    curve.data.splines.clear()
    for z in np.linspace(0.0, 2.0, 9):
        sp = curve.data.splines.new("BEZIER")
        sp.bezier_points.add(3)
        k = 0.5522847498 * 0.15  # the handle length of Blender's Bezier circle
        for p, a in zip(sp.bezier_points, np.arange(4) * np.pi / 2):
            c, s_ = np.cos(a), np.sin(a)
            p.co = (0.15 * c, 0.15 * s_, z)
            p.handle_left = (0.15 * c + k * s_, 0.15 * s_ - k * c, z)
            p.handle_right = (0.15 * c - k * s_, 0.15 * s_ + k * c, z)
        sp.use_cyclic_u = True
        sp.resolution_u = 12
    skin = _bind(arm, curve, names, subdivisions=1)
    v = scenes.skin_vertices(skin).reshape(9, -1, 3)
    r = np.linalg.norm(v[..., :2], axis=2)
    assert v.shape[1] == 48 and np.abs(r - 0.15).max() <= 0.01 * 0.15
    assert np.abs(v - _drawn_rings(curve, 9)).max() <= 1e-5


def test_rings_given_tip_to_root_are_turned_around(scene):
    arm, curve, names = scenes.make_limb(n_rings=9, n_points=12)
    cu = curve.data
    pts = scenes.curve_points(curve).reshape(9, 12, 4)[..., :3]
    cu.splines.clear()
    for ring in pts[::-1]:
        scenes.add_spline(cu, ring)
    skin = _bind(arm, curve, names, subdivisions=1)
    v = scenes.skin_vertices(skin).reshape(-1, 12, 3)
    assert np.abs(v - pts).max() <= 1e-6 * 2.3  # root first, as the bones run


@pytest.mark.parametrize("spline_type", ["POLY", "BEZIER", "NURBS"])
def test_a_shape_key_of_the_rings_is_read_as_drawn_too(scene, spline_type):
    """A pose shape given as a shape key goes through the same evaluation as the rings: a key
    equal to the basis reads the same, a key moved by an offset reads moved by it."""
    import importlib
    from mathutils import Vector
    from conftest import MODULE
    adapter = importlib.import_module(f"{MODULE}.odeskin.adapter")
    arm, curve, names = scenes.make_limb(spline_type=spline_type, n_rings=9, n_points=6)
    curve.shape_key_add(name="Basis")
    curve.shape_key_add(name="Same")
    moved = curve.shape_key_add(name="Moved")
    for p in moved.data:
        p.co = p.co + Vector((0.0, 0.05, 0.0))
        if spline_type == "BEZIER":
            p.handle_left = p.handle_left + Vector((0.0, 0.05, 0.0))
            p.handle_right = p.handle_right + Vector((0.0, 0.05, 0.0))
    rings = adapter.read_rings(curve)
    assert rings.shape[1] > 6 or spline_type == "POLY"
    assert np.array_equal(adapter.read_rings(curve, shape_key="Same"), rings)
    assert np.abs(adapter.read_rings(curve, shape_key="Moved") - (rings + [0.0, 0.05, 0.0])).max() < 1e-6
