"""Compiled playback in real Blender: corrective shape keys with simple-expression drivers under
an Armature modifier, fitted to the live skin; switching, staleness, bad input, files without
odeskin, and glTF export."""
import importlib
import json
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest

import scenes
from conftest import MODULE, ROOT
from odeskin.core import compiled as cc


def _mod(name):
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


def _compile(skin=None, **kw):
    kw.setdefault("swing_step", 75.0)
    kw.setdefault("directions", 4)
    res = bpy.ops.odeskin.compile(skin=skin.name if skin is not None else "", **kw)
    assert res == {"FINISHED"}, res
    return res


def _pose_local(arm, bone, R):
    pb = arm.pose.bones[bone]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = cc.quaternions(R)
    bpy.context.view_layer.update()


def _compiled_and_live(skin, arm, bone, R):
    """The skin's world vertices at local rotation R of `bone`: compiled, then live."""
    _pose_local(arm, bone, R)
    skin.odeskin.playback = "COMPILED"
    bpy.context.view_layer.update()
    c = scenes.skin_vertices(skin)
    skin.odeskin.playback = "LIVE"
    bpy.context.view_layer.update()
    return c, scenes.skin_vertices(skin)


@pytest.fixture
def limb(scene):
    arm, curve, names = scenes.make_limb(n_rings=13, n_points=16)
    skin = scenes.bind(arm, curve, names, subdivisions=2)
    return arm, curve, names, skin


def test_drivers_are_simple_and_give_the_cores_weights(limb):
    arm, _, names, skin = limb
    _compile(skin)
    keys = skin.data.shape_keys
    drivers = {fc.data_path: fc for fc in keys.animation_data.drivers}
    compiled_keys = [kb for kb in keys.key_blocks if kb.name.startswith("ode:")]
    assert len(compiled_keys) >= 10 and len(drivers) == len(compiled_keys)
    assert all(fc.driver.is_simple_expression for fc in drivers.values())
    rec = _mod("compiled").info(skin)
    assert rec["bones"] == names[1]
    basis = cc.Basis(np.radians(150), np.radians(75), 4, 0.0, np.radians(90), np.radians(90))
    tags = {f"ode:{skin.name}:{names[1]}:{basis.tag(k)}": i for i, k in enumerate(basis.keys())}
    assert {kb.name for kb in compiled_keys} <= set(tags)
    rng = np.random.default_rng(5)
    for R in cc.sample_poses(8, 1, np.radians(160), np.radians(120), seed=int(rng.integers(1000)))[:, 0]:
        _pose_local(arm, names[1], R)
        bpy.context.scene.frame_set(1)  # drivers run on the frame's evaluation
        # Blender's own driver values against the core's weights for the same rotation
        want = basis.weights(cc.swing_twist_channels(np.array(arm.pose.bones[names[1]].matrix_basis)[:3, :3]))[0]
        for kb in compiled_keys:
            assert abs(kb.value - want[tags[kb.name]]) <= 2e-4, kb.name  # float32 channels


def test_compiled_is_the_live_skin_at_rest_and_at_its_sampled_poses(limb):
    arm, _, names, skin = limb
    _compile(skin)
    size = 2.0  # the limb's length
    c, l = _compiled_and_live(skin, arm, names[1], np.eye(3))
    assert np.abs(c - l).max() <= 1e-5 * size
    rec = _mod("compiled").info(skin)
    poses = np.array(rec["check_poses"]).reshape(-1, 1, 3, 3)
    errors = np.array(rec["check_errors"])
    assert len(poses) >= 8 and np.all(errors < 0.2)
    for R, e in zip(poses, errors):
        c, l = _compiled_and_live(skin, arm, names[1], R[0])
        # the fit's own residual there, plus float32 rounding in Blender's modifier
        assert np.linalg.norm(c - l, axis=1).max() <= e + 1e-5 * size


def test_held_out_poses_are_much_nearer_the_live_skin_than_plain_blend_skinning(limb):
    """Seeded draws that were never sampled: swing direction uniform, swing 0-140 degrees, twist
    uniform in +-90.  The correctives must remove most of what linear blending misses."""
    arm, _, names, skin = limb
    _compile(skin, swing_step=50.0, directions=8)
    keys = [kb for kb in skin.data.shape_keys.key_blocks if kb.name.startswith("ode:")]
    err_c, err_lbs = [], []
    for R in cc.sample_poses(24, 1, np.radians(140), np.radians(90), seed=2024)[:, 0]:
        c, l = _compiled_and_live(skin, arm, names[1], R)
        skin.odeskin.playback = "COMPILED"
        for kb in keys:
            kb.mute = True  # the same Armature modifier without its correctives
        bpy.context.view_layer.update()
        plain = scenes.skin_vertices(skin)
        for kb in keys:
            kb.mute = False
        skin.odeskin.playback = "LIVE"
        err_c.append(np.linalg.norm(c - l, axis=1))
        err_lbs.append(np.linalg.norm(plain - l, axis=1))
    rms_c, rms_lbs = np.sqrt(np.mean(np.square(err_c))), np.sqrt(np.mean(np.square(err_lbs)))
    assert rms_c <= 0.5 * rms_lbs, (rms_c, rms_lbs)


def test_playback_switches_both_ways_and_compiled_costs_the_handlers_nothing(scene):
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=16, angle=1.2)
    skin = scenes.bind(arm, curve, names, subdivisions=2)
    live_mod = _mod("live")
    frames = (1, 7, 14, 20)
    want = {}
    for f in frames:
        scene.frame_set(f)
        want[f] = scenes.skin_vertices(skin)
    _compile(skin, use_animation=True)
    assert skin.odeskin.playback == "COMPILED"
    assert skin.modifiers["ODE Skin Compiled"].show_viewport
    live_mod.timings.clear()
    got = {}
    for f in frames:
        scene.frame_set(f)
        got[f] = scenes.skin_vertices(skin)
    assert skin.name not in live_mod.timings  # no solve ran for it
    assert skin not in _mod("registry").skins_in(scene)
    assert np.abs(got[1] - want[1]).max() <= 2e-5  # rest
    assert max(np.abs(got[f] - want[f]).max() for f in frames) > 1e-6  # it is the compiled skin
    assert max(np.abs(got[f] - want[f]).max() for f in frames) < 0.05  # and near the live one
    skin.odeskin.playback = "LIVE"
    assert not skin.modifiers["ODE Skin Compiled"].show_viewport
    for f in frames:
        scene.frame_set(f)
        assert np.array_equal(scenes.skin_vertices(skin), want[f]), f
    skin.odeskin.playback = "COMPILED"  # and back, without compiling again
    for f in frames:
        scene.frame_set(f)
        assert np.abs(scenes.skin_vertices(skin) - got[f]).max() <= 1e-6


def test_a_hinge_compiled_from_its_animation_is_one_key_whose_curve_maps_the_swing(scene, monkeypatch):
    """The animated limb bends about one axis; with the tolerance opened (this tube's crease
    changes its form by more than the default allows) its ring shapes fold into one key.  At every
    frame Blender's value of that key is its F-curve's piecewise-linear function of the child
    bone's swing angle (the angle its Y axis turned through, read from the pose here), the
    only key of the joint not zero, and the compiled skin is the live one to the fit error."""
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=16, angle=1.2)
    skin = scenes.bind(arm, curve, names, subdivisions=2)
    monkeypatch.setattr(_mod("compiled"), "FOLD_TOLERANCE", 0.05)
    live = {}
    for f in range(1, 21):
        scene.frame_set(f)
        live[f] = scenes.skin_vertices(skin)
    _compile(skin, use_animation=True)
    keys = [kb for kb in skin.data.shape_keys.key_blocks if kb.name.startswith("ode:")]
    assert [kb.name.rsplit(":", 1)[1] for kb in keys] == ["M69"]  # the swing's range, 1.2 rad
    fc = skin.data.shape_keys.animation_data.drivers.find(f'key_blocks["{keys[0].name}"].value')
    assert fc.driver.is_simple_expression and fc.extrapolation == "CONSTANT"
    pts = np.array([kp.co[:] for kp in fc.keyframe_points])
    assert pts[0].tolist() == [0.0, 0.0] and np.all(np.diff(pts[:, 0]) > 0)
    assert all(kp.interpolation == "LINEAR" for kp in fc.keyframe_points)
    for f in range(1, 21):
        scene.frame_set(f)
        y = np.array(arm.pose.bones[names[1]].matrix_basis)[:3, 1]
        swing = np.arccos(np.clip(y[1], -1, 1))
        assert keys[0].value == pytest.approx(np.interp(swing, pts[:, 0], pts[:, 1]), abs=1e-4), f
        assert np.abs(scenes.skin_vertices(skin) - live[f]).max() <= 0.1, f  # the tolerance, posed


def test_playback_compiled_before_a_compile_is_refused_with_a_message(limb):
    *_, skin = limb
    skin.odeskin.playback = "COMPILED"
    assert skin.odeskin.playback == "LIVE"
    assert "not compiled yet" in skin.odeskin.status


@pytest.mark.parametrize("change", ["crease_room", "thinning", "subdivisions", "rebuild"])
def test_a_changed_setting_or_rebind_marks_the_compile_stale(limb, change):
    *_, skin = limb
    comp = _mod("compiled")
    _compile(skin)
    assert not comp.is_stale(skin)
    arm = skin.odeskin.armature
    _pose_local(arm, arm.pose.bones[1].name, cc.from_swing_twist(0.3, 1.2, 0.2))
    before = scenes.skin_vertices(skin)
    if change in ("crease_room", "thinning"):
        setattr(skin.odeskin, change, 0.02 if change == "crease_room" else 0.45)
        bpy.context.view_layer.update()  # a live setting leaves the compiled skin as it plays
        assert np.array_equal(scenes.skin_vertices(skin), before)
    elif change == "subdivisions":
        skin.odeskin.subdivisions = 3
    else:
        bpy.context.view_layer.objects.active = skin
        assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    assert comp.is_stale(skin)
    _compile(skin)  # the one-click recompile
    assert not comp.is_stale(skin)


def test_compile_of_an_unbound_mesh_or_a_mesh_with_foreign_shape_keys_is_refused(limb):
    arm, _, names, skin = limb
    plain = bpy.data.objects.new("Plain", bpy.data.meshes.new("Plain"))
    bpy.context.scene.collection.objects.link(plain)
    with pytest.raises(RuntimeError, match="'Plain' is not an ODE skin"):
        bpy.ops.odeskin.compile(skin="Plain")
    # a character mesh with shape keys of its own, driven by the skin
    import bmesh
    body = bpy.data.objects.new("Body", bpy.data.meshes.new("Body"))
    bpy.context.scene.collection.objects.link(body)
    bm = bmesh.new()
    bmesh.ops.create_cone(bm, cap_ends=True, segments=16, radius1=0.14, radius2=0.14, depth=1.8)
    bmesh.ops.translate(bm, vec=(0, 0, 1.0), verts=bm.verts)
    bm.to_mesh(body.data)
    bm.free()
    for n in names:
        body.vertex_groups.new(name=n).add(list(range(len(body.data.vertices))), 0.5, "REPLACE")
    mod = body.modifiers.new("Armature", "ARMATURE")
    mod.object = arm
    assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=body.name) == {"FINISHED"}
    body.shape_key_add(name="Sculpt Basis")
    body.shape_key_add(name="Smile")
    before = ([kb.name for kb in body.data.shape_keys.key_blocks], [m.name for m in body.modifiers],
              [m.show_viewport for m in body.modifiers])
    with pytest.raises(RuntimeError, match="shape keys of its own"):
        bpy.ops.odeskin.compile(skin=skin.name)
    assert "Sculpt Basis" in skin.odeskin.status and "shape keys of its own" in skin.odeskin.status
    after = ([kb.name for kb in body.data.shape_keys.key_blocks], [m.name for m in body.modifiers],
             [m.show_viewport for m in body.modifiers])
    assert after == before
    assert skin.odeskin.playback == "LIVE" and _mod("compiled").info(skin) is None


def _bare_process(script, *args):
    """Run a script in a fresh bpy process with odeskin not installed at all; it prints JSON."""
    bare = ROOT / "out" / "bare_home"
    bare.mkdir(parents=True, exist_ok=True)
    prelude = ("import sys, json, os, bpy, addon_utils\n"
               f"sys.path.insert(0, {str(os.path.dirname(__file__))!r})\n"
               "ARGS = sys.argv[1:]\n")
    p = subprocess.run([sys.executable, "-c", prelude + script + "\nsys.stdout.flush(); os._exit(0)\n",
                        *map(str, args)], capture_output=True, text=True,
                       env={"HOME": str(bare), "BLENDER_USER_RESOURCES": str(bare / "b"),
                            "PATH": "/usr/bin:/bin"}, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "Traceback" not in p.stderr and "Error in Driver" not in p.stderr, p.stderr[-3000:]
    return json.loads([line for line in p.stdout.splitlines() if line.startswith("{")][-1])


READ_BODY = (
    "import numpy as np\n"
    "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n"
    "sc = bpy.context.scene\n"
    "ob = bpy.data.objects[ARGS[1]]\n"
    "res = {'addon': hasattr(bpy.types, 'ODESKIN_OT_bind'), 'frames': {}}\n"
    "for f in range(sc.frame_start, sc.frame_end + 1):\n"
    "    sc.frame_set(f)\n"
    "    dg = bpy.context.evaluated_depsgraph_get()\n"
    "    me = ob.evaluated_get(dg).to_mesh()\n"
    "    co = np.empty(len(me.vertices) * 3); me.vertices.foreach_get('co', co)\n"
    "    ob.evaluated_get(dg).to_mesh_clear()\n"
    "    res['frames'][str(f)] = co.tolist()\n"
    "print(json.dumps(res))\n")


def _frames_of(ob):
    """The evaluated mesh's vertices in its own space at every frame of the scene."""
    sc = bpy.context.scene
    out = {}
    for f in range(sc.frame_start, sc.frame_end + 1):
        sc.frame_set(f)
        out[f] = _world_eval(ob, bpy.context.evaluated_depsgraph_get(), local=True).reshape(-1)
    return out


def _height(ob):
    co = np.empty(len(ob.data.vertices) * 3)
    ob.data.vertices.foreach_get("co", co)
    return float(np.ptp(co.reshape(-1, 3), axis=0).max())


def test_human_sample_ships_compiled_and_plays_the_same_without_odeskin(addon):
    path = ROOT / "sample_blends" / "human.blend"
    bpy.ops.wm.open_mainfile(filepath=str(path))
    skins = [o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound]
    assert len(skins) == 7 and all(s.odeskin.playback == "COMPILED" for s in skins)
    comp = _mod("compiled")
    assert not any(comp.is_stale(s) for s in skins)
    body = bpy.data.objects["Human"]
    assert not any(m.show_viewport for m in body.modifiers if m.type == "SURFACE_DEFORM")
    keys = body.data.shape_keys
    assert all(fc.driver.is_simple_expression for fc in keys.animation_data.drivers)
    want = _frames_of(body)
    out = _bare_process(READ_BODY, path, body.name)
    assert not out["addon"]
    tol = 1e-5 * _height(body)
    for f, co in want.items():
        assert np.abs(np.array(out["frames"][str(f)]) - co).max() <= tol, f


def test_the_human_samples_finger_joints_are_one_key_each_where_they_hinge(addon):
    """The sample's fingers bend in one plane each (From Animation: hinges), most creases one
    shape growing as they close: such a finger joint is one shape key, so a frame pays for one
    dense key per bent finger joint, not two.  A joint whose crease changes form by more than
    the compile's 1 mm as it closes keeps its hat keys, of which a frame uses at most two (the
    index finger's middle joint, whose whole crease follows its skin, is one such); one whose
    corrective is negligible has no key."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    keys = bpy.data.objects["Human"].data.shape_keys
    per_joint = {}
    for kb in keys.key_blocks:
        if kb.name.startswith("ode:Human.Finger"):
            per_joint.setdefault(kb.name.split(":")[2], []).append(kb)
    # a joint whose corrective moves no vertex by more than a quarter of a millimetre has none
    # (the thumb's and the index finger's first joints, 0.19 mm each)
    assert 13 <= len(per_joint) <= 15, sorted(per_joint)
    assert sum(len(v) == 1 for v in per_joint.values()) >= 12, \
        {b: [k.name for k in v] for b, v in per_joint.items()}
    sc = bpy.context.scene
    bent = 0
    for f in range(sc.frame_start, sc.frame_end + 1):
        sc.frame_set(f)
        bent += sum(v[0].value != 0 for v in per_joint.values() if len(v) == 1)
        assert all(sum(k.value != 0 for k in v) <= 2 for v in per_joint.values()), f
    assert bent > 0  # the animation closes the hand: the keys are used


def test_compiled_ring_skin_saved_plays_the_same_without_odeskin(scene, tmp_path):
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=16, angle=1.2)
    skin = scenes.bind(arm, curve, names, subdivisions=2)
    _compile(skin, use_animation=True)
    want = _frames_of(skin)
    path = tmp_path / "compiled.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    out = _bare_process(READ_BODY, path, skin.name)
    assert not out["addon"]
    for f, co in want.items():
        assert np.abs(np.array(out["frames"][str(f)]) - co).max() <= 1e-5 * 2.0, f


def test_gltf_round_trip_of_the_compiled_human_keeps_its_correctives(addon, tmp_path):
    """Blender's glTF exporter writes the correctives as morph targets with their weights baked
    per frame; Blender's importer reads them back: the body at a posed frame matches."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    sc = bpy.context.scene
    body = bpy.data.objects["Human"]
    arm = body.modifiers["Armature"].object
    frame = 24
    sc.frame_set(frame)
    want = _world_eval(body, bpy.context.evaluated_depsgraph_get())
    mw = np.array(body.matrix_world)
    rest = np.empty(len(body.data.vertices) * 3)
    body.data.vertices.foreach_get("co", rest)
    rest = rest.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]
    sc.frame_set(1)
    for o in bpy.context.view_layer.objects:
        o.select_set(o in (body, arm))
    path = tmp_path / "human.glb"
    res = bpy.ops.export_scene.gltf(filepath=str(path), export_format="GLB", use_selection=True,
                                    export_morph=True, export_skins=True, export_animations=True,
                                    export_force_sampling=True, export_frame_range=False,
                                    export_all_influences=True)  # MakeHuman has up to 9 bones a vertex
    assert res == {"FINISHED"}
    bpy.ops.wm.read_homefile(use_empty=True)
    assert bpy.ops.import_scene.gltf(filepath=str(path)) == {"FINISHED"}
    meshes = [o for o in bpy.context.scene.objects if o.type == "MESH" and o.data.shape_keys is not None]
    assert len(meshes) == 1  # the body (a bone's display shape comes in too, without keys)
    imp = meshes[0]
    assert imp.data.shape_keys is not None and len(imp.data.shape_keys.key_blocks) > 10
    sc = bpy.context.scene
    # the importer starts the animation at the exporter's first frame; find the posed frame
    sc.frame_set(1)
    dg = bpy.context.evaluated_depsgraph_get()
    got_rest = _world_eval(imp, dg)
    # imported vertices may be split at seams: match each to the nearest original at rest
    from mathutils.kdtree import KDTree
    kd = KDTree(len(rest))
    for i, p in enumerate(rest):
        kd.insert(p, i)
    kd.balance()
    match = np.array([kd.find(p)[1] for p in got_rest])
    assert np.abs(got_rest - rest[match]).max() <= 1e-4 * _span(rest)
    assert _frame_error(sc, imp, want[match], frame) <= 1e-4 * _span(rest)
    # and the correctives are in it: the same body without its morph targets is far off
    for kb in imp.data.shape_keys.key_blocks:
        kb.mute = True
    assert _frame_error(sc, imp, want[match], frame) > 1e-2 * _span(rest)


def _world_eval(ob, dg, local=False):
    """The evaluated mesh's vertices (n, 3): in world space, or in the object's with `local`."""
    me = ob.evaluated_get(dg).to_mesh()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    ob.evaluated_get(dg).to_mesh_clear()
    if local:
        return co.reshape(-1, 3)
    mw = np.array(ob.evaluated_get(dg).matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def _frame_error(sc, ob, want, f):
    sc.frame_set(f)
    return float(np.abs(_world_eval(ob, bpy.context.evaluated_depsgraph_get()) - want).max())


def _span(co):
    return float(np.ptp(co, axis=0).max())


def test_undo_of_a_compile_gives_the_live_skin_back_and_redo_the_compiled_one(scene):
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=16, angle=1.2)
    skin = scenes.bind(arm, curve, names, subdivisions=2)
    scene.frame_set(14)
    live_at_14 = scenes.skin_vertices(skin)
    bpy.ops.ed.undo_push(message="bound")
    _compile(skin, use_animation=True)
    bpy.ops.ed.undo_push(message="compiled")
    scene.frame_set(14)
    compiled_at_14 = scenes.skin_vertices(skin)
    bpy.ops.ed.undo()
    scene = bpy.context.scene  # undo loads the file's state again: new Python objects
    skin = bpy.data.objects["LimbRings.skin"]
    assert skin.odeskin.playback == "LIVE" and _mod("compiled").info(skin) is None
    assert "ODE Skin Compiled" not in skin.modifiers
    assert [kb.name for kb in skin.data.shape_keys.key_blocks] == ["ODE Skin"]
    scene.frame_set(13)
    scene.frame_set(14)
    assert np.abs(scenes.skin_vertices(skin) - live_at_14).max() <= 1e-6
    bpy.ops.ed.redo()
    scene = bpy.context.scene
    skin = bpy.data.objects["LimbRings.skin"]
    assert skin.odeskin.playback == "COMPILED"
    scene.frame_set(13)
    scene.frame_set(14)
    assert np.abs(scenes.skin_vertices(skin) - compiled_at_14).max() <= 1e-6
    assert skin not in _mod("registry").skins_in(scene)  # the handlers' list knows it again


def test_the_panels_playback_box_offers_compile_then_says_stale_with_a_recompile(limb):
    from test_settings import _Layout
    ui = _mod("ui")
    *_, skin = limb

    labels = []

    class Layout(_Layout):  # the stand-in, keeping what the labels say
        def _sub(self, *a, **k):
            return Layout(self.log)
        column = row = box = _sub

        def label(self, text="", **k):
            labels.append(text)

    def drawn():
        log = []
        labels.clear()
        ui._playback_ui(Layout(log), skin)
        return log, " | ".join(labels)
    log, text = drawn()
    assert "playback" in log and "odeskin.compile" in log and "Not compiled" in text
    _compile(skin)
    log, text = drawn()
    assert "Compiled on" in text and "stale" not in text
    skin.odeskin.crease_room = 0.03
    log, text = drawn()
    assert "stale" in text and "odeskin.compile" in log  # the one-click Recompile
