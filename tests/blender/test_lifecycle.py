"""File and session lifecycle: undo of settings, add-on disabled on load, append and link,
several scenes, renames, farm workers with a read-only system extension, and baking."""
import os
import zipfile

import bpy
import numpy as np
import pytest

import scenes
from conftest import MODULE, run_fresh


@pytest.fixture
def rig(scene):
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=16)
    return arm, curve, names, scenes.bind(arm, curve, names)


def _frames(skin, frames=(1, 7, 14, 20)):
    out = {}
    for f in frames:
        bpy.context.scene.frame_set(f)
        out[f] = scenes.skin_vertices(skin)
    return out


READ_FRAMES = (
    "import numpy as np, scenes\n"
    "res = {}\n"
    "skin = bpy.data.objects.get(ARGS[1])\n"
    "for f in (1, 7, 14, 20):\n"
    "    bpy.context.scene.frame_set(f)\n"
    "    res[str(f)] = scenes.skin_vertices(skin).tolist()\n"
)


def test_undo_and_redo_of_a_setting_change(rig):
    arm, curve, names, skin = rig
    bpy.ops.ed.undo_push(message="bound")
    skin.odeskin.subdivisions = 2
    bpy.ops.ed.undo_push(message="resolution 2")
    n2 = len(skin.data.vertices)
    bpy.ops.ed.undo()
    skin = bpy.data.objects["LimbRings.skin"]
    assert skin.odeskin.subdivisions == 4 and len(skin.data.vertices) == (12 * 4 + 1) * 16
    bpy.context.scene.frame_set(10)
    assert not skin.odeskin.status.startswith("Error")
    bpy.ops.ed.redo()
    skin = bpy.data.objects["LimbRings.skin"]
    assert skin.odeskin.subdivisions == 2 and len(skin.data.vertices) == n2
    bpy.context.scene.frame_set(11)
    assert not skin.odeskin.status.startswith("Error")


def test_file_opened_with_addon_disabled_keeps_rig_and_resumes(rig, tmp_path):
    *_, skin = rig
    want = _frames(skin)
    path, path2 = tmp_path / "rig.blend", tmp_path / "resaved.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    out = run_fresh(
        f"addon_utils.disable({MODULE!r}, default_set=True)\n"
        "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n"
        "skin = bpy.data.objects['LimbRings.skin']\n"
        "sysprops = skin.bl_system_properties_get() if hasattr(skin, 'bl_system_properties_get') else skin\n"
        "keep = {'data': 'odeskin_rig' in skin.keys(), 'settings': 'odeskin' in sysprops.keys(),\n"
        "        'registered': hasattr(bpy.types, 'ODESKIN_OT_bind')}\n"
        "bpy.ops.wm.save_as_mainfile(filepath=ARGS[2])\n"
        f"addon_utils.enable({MODULE!r}, default_set=True)\n"
        + READ_FRAMES + "res.update(keep)\nprint(json.dumps(res))\n", path, "LimbRings.skin", path2)
    assert out["data"] and out["settings"] and not out["registered"]
    for f in want:
        assert np.abs(np.array(out[str(f)]) - want[f]).max() <= 1e-6
    assert "Traceback" not in out["_stderr"]
    # and the file saved while the add-on was off still carries the rig
    out2 = run_fresh("bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n" + READ_FRAMES + "print(json.dumps(res))\n",
                     path2, "LimbRings.skin")
    for f in want:
        assert np.abs(np.array(out2[str(f)]) - want[f]).max() <= 1e-6


@pytest.mark.parametrize("link", [False, True])
def test_appended_or_linked_from_another_file(rig, tmp_path, link, capfd):
    arm, curve, names, skin = rig
    want = _frames(skin)
    lib = tmp_path / "library.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(lib))
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(lib), link=link) as (src, dst):
        dst.objects = [n for n in src.objects if n in ("LimbArm", "LimbRings.skin")]
    for ob in dst.objects:
        bpy.context.scene.collection.objects.link(ob)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 20
    skin = bpy.data.objects["LimbRings.skin"]
    got = _frames(skin)
    if link:
        # linked data is read-only: the skin shows the library's stored mesh (the same at
        # every frame), the panel says why, nothing raises
        from bl_ext.user_default.odeskin.odeskin import ui
        assert skin.library is not None
        frozen = list(got.values())
        assert all(np.array_equal(frozen[0], g) for g in frozen[1:])
        assert ui.status_text(skin).startswith("Error: linked from"), ui.status_text(skin)
    else:
        for f in want:
            assert np.abs(got[f] - want[f]).max() <= 1e-6
        assert skin.odeskin.status.startswith("Bound")
        from bl_ext.user_default.odeskin.odeskin import ui
        assert ui.status_text(skin).startswith("Bound")
    out = capfd.readouterr()
    assert "Traceback" not in out.err


def test_a_skin_taken_out_of_the_scene_is_left_alone_and_put_back_follows(rig):
    arm, curve, names, skin = rig
    scene = bpy.context.scene
    scene.frame_set(1)
    rest = scenes.skin_local(skin).copy()
    scene.collection.objects.unlink(skin)
    bpy.context.view_layer.update()
    scene.frame_set(14)
    assert np.abs(scenes.live_key_positions(skin) - rest).max() == 0.0
    scene.collection.objects.link(skin)
    bpy.context.view_layer.update()
    scene.frame_set(15)
    assert np.abs(scenes.skin_local(skin) - rest).max() > 0.1


def test_several_scenes_and_renames(rig):
    arm, curve, names, skin = rig
    scene_a = bpy.context.scene
    scene_b = bpy.data.scenes.new("B")
    bpy.context.window.scene = scene_b
    arm_b, curve_b, names_b = scenes.make_limb(name="Other")
    scenes.key_rotation(arm_b, names_b[1], 1, 0.0)
    scenes.key_rotation(arm_b, names_b[1], 20, -0.8)
    scene_b.frame_set(1)
    assert bpy.ops.odeskin.bind(armature=arm_b.name, root_bone=names_b[0], curve=curve_b.name) == {"FINISHED"}
    skin_b = bpy.data.objects["OtherRings.skin"]
    a_before = scenes.skin_vertices(skin)
    scene_b.frame_set(20)  # only scene B's rig follows scene B's frame
    assert np.abs(scenes.skin_vertices(skin) - a_before).max() == 0.0
    b20 = scenes.skin_vertices(skin_b)
    bpy.context.window.scene = scene_a
    # renames of the skin, armature and curves do not break the rig
    skin.name, arm.name, curve.name = "RenamedSkin", "RenamedArm", "RenamedCurves"
    scene_a.frame_set(20)
    assert not skin.odeskin.status.startswith("Error")
    assert np.abs(scenes.skin_vertices(skin) - a_before).max() > 0.1
    bpy.context.window.scene = scene_b
    assert np.abs(scenes.skin_vertices(skin_b) - b20).max() == 0.0


def _system_extension(zip_path, root):
    dest = root / "system" / "odeskin"
    zipfile.ZipFile(zip_path).extractall(dest)
    for dirpath, dirs, files in os.walk(root):
        for n in files:
            os.chmod(os.path.join(dirpath, n), 0o444)
        for n in dirs:
            os.chmod(os.path.join(dirpath, n), 0o555)
    return root


RENDER = (
    "scene = bpy.context.scene\n"
    "scene.render.engine = 'CYCLES'; scene.cycles.device = 'CPU'; scene.cycles.samples = 4\n"
    "scene.cycles.use_denoising = False\n"
    "scene.render.resolution_x, scene.render.resolution_y = 80, 60\n"
    "scene.render.resolution_percentage = 100\n"
    "scene.frame_start, scene.frame_end, scene.frame_step = 1, 20, 19\n"
    "scene.render.filepath = ARGS[1]\n"
    "bpy.ops.render.render(animation=True)\n"
)


def test_farm_worker_renders_with_read_only_system_extension(rig, zip_path, tmp_path):
    scenes.add_camera_and_sun()
    path = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    # reference: this process
    exec(RENDER, {"bpy": bpy, "ARGS": [str(path), str(tmp_path / "here_")]})
    sysroot = _system_extension(zip_path, tmp_path / "farm_ext")
    worker_home = tmp_path / "worker_home"
    worker_home.mkdir()
    env = {"HOME": str(worker_home), "BLENDER_USER_RESOURCES": str(worker_home / "b"),
           "BLENDER_SYSTEM_EXTENSIONS": str(sysroot)}
    import subprocess
    import sys
    script = (
        "import sys, json, bpy, addon_utils, os\n"
        "ARGS = sys.argv[1:]\n"
        "assert not addon_utils.check('bl_ext.user_default.odeskin')[0]\n"
        "addon_utils.enable('bl_ext.system.odeskin', default_set=True)\n"
        "assert hasattr(bpy.types, 'ODESKIN_OT_bind')\n"
        "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n" + RENDER +
        "sys.stdout.flush(); os._exit(0)\n")
    p = subprocess.run([sys.executable, "-c", script, str(path), str(tmp_path / "farm_")],
                       capture_output=True, text=True, env=env, timeout=600)
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    for f in (1, 20):
        farm = scenes.read_png(tmp_path / f"farm_{f:04d}.png")
        here = scenes.read_png(tmp_path / f"here_{f:04d}.png")
        assert np.abs(farm - here).max() < 1e-6, f
    assert np.abs(scenes.read_png(tmp_path / "farm_0001.png") - scenes.read_png(tmp_path / "farm_0020.png")).max() > 0.2
    for dirpath, dirs, files in os.walk(sysroot):  # leave it removable
        os.chmod(dirpath, 0o755)


def test_bake_plays_back_without_the_addon(rig, tmp_path):
    *_, skin = rig
    want = _frames(skin)
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.bake(frame_start=1, frame_end=20) == {"FINISHED"}
    assert not skin.odeskin.live
    keys = skin.data.shape_keys.key_blocks
    assert len(keys) == 21 and keys[1].name == "odeskin 0001"
    # with the add-on still on, the bake plays back the same
    got = _frames(skin)
    for f in want:
        assert np.abs(got[f] - want[f]).max() <= 1e-6
    path = tmp_path / "baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    # a fresh process where odeskin is not installed at all
    import json
    import subprocess
    import sys
    bare = tmp_path / "bare_home"
    bare.mkdir()
    script = (
        "import sys, json, os, bpy, addon_utils\n"
        f"sys.path.insert(0, {str(os.path.dirname(__file__))!r})\n"
        "ARGS = sys.argv[1:]\n"
        "import scenes\n"
        "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n"
        "res = {'addon': hasattr(bpy.types, 'ODESKIN_OT_bind')}\n"
        "skin = bpy.data.objects[ARGS[1]]\n"
        "for f in (1, 7, 14, 20):\n"
        "    bpy.context.scene.frame_set(f)\n"
        "    res[str(f)] = scenes.skin_vertices(skin).tolist()\n"
        "print(json.dumps(res)); sys.stdout.flush(); os._exit(0)\n")
    p = subprocess.run([sys.executable, "-c", script, str(path), skin.name], capture_output=True, text=True,
                       env={"HOME": str(bare), "BLENDER_USER_RESOURCES": str(bare / "b")}, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    out = json.loads([l for l in p.stdout.splitlines() if l.startswith("{")][-1])
    assert not out["addon"]
    for f in want:
        assert np.abs(np.array(out[str(f)]) - want[f]).max() <= 1e-6, f


def test_render_without_lock_interface_is_warned_about(rig, tmp_path, capfd):
    scenes.add_camera_and_sun()
    scene = bpy.context.scene
    assert scene.render.use_lock_interface  # Bind turned it on
    scene.render.use_lock_interface = False
    scene.render.engine = "CYCLES"
    scene.cycles.samples = 1
    scene.render.resolution_x, scene.render.resolution_y = 32, 24
    scene.render.filepath = str(tmp_path / "still.png")
    bpy.ops.render.render(write_still=True)
    assert "Lock Interface is off" in capfd.readouterr().out


def test_undo_after_bake_rebuild_and_unbind(rig):
    *_, skin = rig
    bpy.context.view_layer.objects.active = skin
    for op, check in (
            (lambda: bpy.ops.odeskin.bake(frame_start=1, frame_end=5),
             lambda s: scenes.shape_key_names(s) == ["ODE Skin"] and s.odeskin.live),
            (lambda: bpy.ops.odeskin.rebuild(),
             lambda s: s.odeskin.bind_id == bind_id),
            (lambda: bpy.ops.odeskin.unbind(),
             lambda s: s is not None and s.odeskin.is_bound)):
        skin = bpy.data.objects["LimbRings.skin"]
        bind_id = skin.odeskin.bind_id
        bpy.context.view_layer.objects.active = skin
        bpy.ops.ed.undo_push(message="before")
        assert op() == {"FINISHED"}
        bpy.ops.ed.undo_push(message="after")
        bpy.ops.ed.undo()
        assert check(bpy.data.objects.get("LimbRings.skin"))
        bpy.context.scene.frame_set(9)
        assert bpy.data.objects["LimbRings.skin"].odeskin.status.startswith("Bound")


@pytest.mark.parametrize("update", [True, False], ids=["view layer updated", "frames only"])
def test_copied_and_deleted_skins_are_followed(rig, update):
    """A copy is found whether a depsgraph update reports it (update) or only the next frame's
    evaluation does (a script that links the copy and sets the frame)."""
    arm, curve, names, skin = rig
    scene = bpy.context.scene
    scene.frame_set(1)
    rest = scenes.skin_vertices(skin)
    # a copy made while an unrelated object goes (the file's object count stays the same)
    spare = bpy.data.objects.new("Spare", None)
    scene.collection.objects.link(spare)
    scene.frame_set(1)
    copy = skin.copy()
    copy.data = skin.data.copy()
    copy.name = "SkinCopy"
    bpy.data.objects.remove(spare)
    scene.collection.objects.link(copy)
    if update:
        bpy.context.view_layer.update()
    scene.frame_set(14)
    moved = scenes.skin_vertices(skin)
    assert np.abs(moved - rest).max() > 0.1
    assert np.abs(scenes.skin_vertices(copy) - moved).max() <= 1e-6
    # the original deleted: the copy goes on following the bones
    mesh = skin.data
    bpy.data.objects.remove(skin)
    bpy.data.meshes.remove(mesh)
    scene.frame_set(20)
    assert not copy.odeskin.status.startswith("Error"), copy.odeskin.status
    assert np.abs(scenes.skin_vertices(copy) - moved).max() > 1e-3
    scene.frame_set(1)
    assert np.abs(scenes.skin_vertices(copy) - rest).max() <= 1e-6


def test_a_frame_change_does_not_count_the_files_objects(rig, monkeypatch):
    """Counting the file's objects visits every one of them (some 40 us at 1,000): the frame
    handlers learn from the frame's evaluation whether a collection changed instead."""
    import importlib
    import types
    from conftest import MODULE
    registry = importlib.import_module(f"{MODULE}.odeskin.registry")
    arm, curve, names, skin = rig
    scene = bpy.context.scene
    scene.frame_set(1)
    counts = []

    class Objects:  # bpy.data.objects, its len() counted
        def __len__(self):
            counts.append(1)
            return len(bpy.data.objects)

        def __iter__(self):
            return iter(bpy.data.objects)

    monkeypatch.setattr(registry, "bpy", types.SimpleNamespace(data=types.SimpleNamespace(objects=Objects())))
    rest = scenes.skin_vertices(skin)
    counts.clear()
    scene.frame_set(14)
    assert len(counts) == 0
    assert np.abs(scenes.skin_vertices(skin) - rest).max() > 0.1  # and the skin followed
