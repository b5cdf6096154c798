"""The paper's three examples: open, scrub, hit the sculpted poses, regenerate, render."""
import subprocess
import sys

import bpy
import numpy as np
import pytest

import scenes
from conftest import ENV, ROOT

SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg", "human")


def _open(name):
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    return bpy.context.scene


def _skins(scene):
    return sorted((o for o in scene.objects if o.type == "MESH" and o.odeskin.is_bound), key=lambda o: o.name)


def _curve_rings(curve, M):
    mw = np.array(curve.matrix_world)
    pts = scenes.curve_points(curve).reshape(-1, M, 4)[..., :3]
    return pts @ mw[:3, :3].T + mw[:3, 3]


@pytest.mark.parametrize("name", SAMPLES)
def test_sample_opens_bound_and_scrubs_every_frame(addon, name, capfd):
    scene = _open(name)
    skins = _skins(scene)
    assert skins, "no bound skin"
    expected_model = {"fingers": "LINEAR", "horse_front_leg": "INTERPOLATION",
                      "horse_rear_leg": "EXTRAPOLATION", "human": "LINEAR"}[name]
    assert all(s.odeskin.model == expected_model for s in skins)
    if name == "fingers":
        assert len(skins) >= 2 and all(len(s.odeskin.bound_chain.split("\n")) == 4 for s in skins)
    for f in range(scene.frame_start, scene.frame_end + 1):
        scene.frame_set(f)
        for s in skins:
            assert not s.odeskin.status.startswith("Error"), (f, s.odeskin.status)
        v = np.concatenate([scenes.skin_vertices(s) for s in skins])
        assert np.all(np.isfinite(v))
    out = capfd.readouterr()
    assert "odeskin: skipped" not in out.out and "Traceback" not in out.err
    assert "Warning" not in out.err


@pytest.mark.parametrize("name, frame, target", [
    ("horse_front_leg", 40, "FrontLeg.final"),
    ("horse_front_leg", 1, "FrontLeg.rest"),
    ("horse_rear_leg", 10, "RearLeg.adjacent"),
    ("horse_rear_leg", 1, "RearLeg.rest"),
])
def test_leg_hits_its_sculpted_shape(addon, name, frame, target):
    scene = _open(name)
    skin = _skins(scene)[0]
    scene.frame_set(frame)
    M = len(skin.odeskin.curve.data.splines[0].points)
    want = _curve_rings(bpy.data.objects[target], M)
    got = scenes.skin_vertices(skin).reshape(-1, M, 3)[::skin.odeskin.subdivisions]
    arm = skin.odeskin.armature
    length = sum(b.length for b in arm.data.bones)
    assert np.abs(got - want).max() <= 1e-4 * length


def test_generator_reproduces_committed_samples(addon, tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "tools" / "samples.py"), "--out", str(tmp_path)], stdin=subprocess.DEVNULL,
                       capture_output=True, text=True, env=dict(ENV, PATH="/usr/bin:/bin"), timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    for name in SAMPLES:
        frames = []
        for path in (ROOT / "sample_blends" / f"{name}.blend", tmp_path / f"{name}.blend"):
            bpy.ops.wm.open_mainfile(filepath=str(path))
            scene = bpy.context.scene
            got = []
            for f in (scene.frame_start, (scene.frame_start + scene.frame_end) // 2, scene.frame_end):
                scene.frame_set(f)
                got.append(np.concatenate([scenes.skin_vertices(s) for s in _skins(scene)]))
            frames.append(got)
        for a, b in zip(*frames):
            assert a.shape == b.shape and np.abs(a - b).max() <= 1e-6, name


def test_main_job_writes_contact_sheets_with_distinct_panels(addon, tmp_path):
    p = subprocess.run([sys.executable, str(ROOT / "tools" / "render_samples.py"), str(tmp_path),
                        "--step", "20"], capture_output=True, text=True,
                       env=dict(ENV, PATH="/usr/bin:/bin"), timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    assert "blender -b sample_blends/fingers.blend" in p.stdout
    # a quiet job: a line per sample, frame range and sheet; Blender's own lines in the log
    lines = (p.stdout + p.stderr).strip().splitlines()
    assert len(lines) <= 3 * len(SAMPLES) + 1, lines
    assert not any("Saved:" in l or "EGL" in l or "Vulkan" in l for l in lines[:-1]), lines
    assert "Saved:" in (tmp_path / "render.log").read_text()
    for name in SAMPLES:
        sheet = tmp_path / f"{name}_sheet.png"
        assert sheet.exists()
        img = bpy.data.images.load(str(sheet))
        w, h = img.size
        px = np.array(img.pixels[:]).reshape(h, w, 4)
        bpy.data.images.remove(img)
        panels = sorted((tmp_path / name).glob("panel_*.png"))
        assert len(panels) >= 4
        pw = (w - 6 * (len(panels) - 1)) // len(panels)
        tiles = [px[:, i * (pw + 6): i * (pw + 6) + pw, :3] for i in range(len(panels))]
        for i in range(len(tiles)):
            for j in range(i + 1, len(tiles)):
                assert np.abs(tiles[i] - tiles[j]).mean() > 1e-3, (name, i, j)
        # something was drawn: not a blank background
        assert tiles[0].std() > 0.02
        assert list((tmp_path / name).glob("frame_*.png"))


def _self_intersections(skin):
    """Pairs of skin faces that cross each other (faces sharing a vertex excluded)."""
    from mathutils.bvhtree import BVHTree
    verts = scenes.skin_vertices(skin)
    polys = [tuple(p.vertices) for p in skin.data.polygons]
    tree = BVHTree.FromPolygons([tuple(v) for v in verts], polys)
    return sum(1 for i, j in tree.overlap(tree) if i < j and not set(polys[i]) & set(polys[j]))


SAMPLE_JOINTS = [  # sample, its rest curves, the bone whose joint bends, the flexion's sign
    ("fingers", "Middle.curves", "Middle.middle", -1.0),
    ("horse_front_leg", "FrontLeg.rest", "cannon", 1.0),
    ("horse_rear_leg", "RearLeg.rest", "cannon", -1.0),
]


def _at_rest(name, curve):
    """The sample opened with its armature at rest and unanimated: the armature and the
    sample's skin on `curve`."""
    scene = _open(name)
    skin = next(s for s in _skins(scene) if s.odeskin.curve.name == curve)
    arm = skin.odeskin.armature
    arm.animation_data_clear()
    for pb in arm.pose.bones:
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    return arm, skin


def _default_probe(name, curve):
    """_at_rest, and a skin bound on the sample's curve with the defaults (Elbow, linear
    model), as the quality bench binds it."""
    arm, src = _at_rest(name, curve)
    names = src.odeskin.bound_chain.split("\n")
    res = bpy.ops.odeskin.bind(armature=arm.name, bones=",".join(names), curve=curve, skin="Probe",
                               subdivisions=2, model="LINEAR")
    assert res == {"FINISHED"}, res
    bpy.context.view_layer.update()
    return arm, bpy.data.objects["Probe"], names


@pytest.mark.parametrize("name, curve, bone, sign", SAMPLE_JOINTS)
def test_sample_joint_bends_to_120_degrees_without_folding(addon, name, curve, bone, sign):
    import math
    arm, skin = _at_rest(name, curve)
    assert _self_intersections(skin) == 0
    rest = scenes.skin_vertices(skin)
    pb = arm.pose.bones[bone]
    for deg in (90, 120):
        pb.rotation_euler = (sign * math.radians(deg), 0.0, 0.0)
        bpy.context.view_layer.update()  # the handler rebuilds the skin for the new pose
        assert not skin.odeskin.status.startswith("Error"), skin.odeskin.status
        # the skin bent with the bone: bending it by 90 degrees or more about its head moves
        # its tail, and the skin there, by more than its length
        moved = np.linalg.norm(scenes.skin_vertices(skin) - rest, axis=1).max()
        assert moved > 0.9 * pb.length * (arm.matrix_world.to_scale()[0]), (name, deg, moved)
        assert _self_intersections(skin) == 0, (name, deg)


@pytest.mark.parametrize("name, curve, bone, sign", SAMPLE_JOINTS)
def test_a_bend_past_the_targets_never_blows_the_skin_up(addon, name, curve, bone, sign):
    """Past 120 degrees the contact flattens the joint's volume against its pressure; the
    pressure must stay bounded there: at every bend up to 150 degrees a skin bound on the
    sample's curve with the defaults keeps its volume within 25 % and no vertex goes further
    from the bones than twice its rest reach.  (A guard against a runaway pressure, which
    took the rear leg to x0.25 and then x73 of its volume at 145-150; the volume target,
    +-2 % up to 120 degrees, is test_joint's.)"""
    import math
    from tests.kit import metrics
    arm, skin, names = _default_probe(name, curve)
    M = len(skin.odeskin.curve.data.splines[0].points)

    def reach(v):  # each vertex's distance from the nearest posed bone segment
        mw = np.array(arm.matrix_world)
        best = np.full(len(v), np.inf)
        for n in names:
            pb = arm.pose.bones[n]
            h = mw[:3, :3] @ np.array(pb.head) + mw[:3, 3]
            t = mw[:3, :3] @ np.array(pb.tail) + mw[:3, 3]
            u = np.clip((v - h) @ (t - h) / ((t - h) @ (t - h)), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(v - h - u[:, None] * (t - h), axis=1))
        return best

    rest = scenes.skin_vertices(skin)
    v0, r0 = metrics.closed_volume(rest.reshape(-1, M, 3)), reach(rest).max()
    pb = arm.pose.bones[bone]
    for deg in range(100, 151, 5):
        pb.rotation_euler = (sign * math.radians(deg), 0.0, 0.0)
        bpy.context.view_layer.update()
        v = scenes.skin_vertices(skin)
        assert np.all(np.isfinite(v))
        ratio = metrics.closed_volume(v.reshape(-1, M, 3)) / v0
        assert 0.75 <= ratio <= 1.25, (name, deg, ratio)
        assert reach(v).max() <= 2.0 * r0, (name, deg, reach(v).max(), r0)


def _default_crossings(name, curve, bone, sign, angles):
    """Crossing pairs of the default (Elbow, linear model) bound on a sample's joint, as the
    quality bench binds it, at each of the angles (degrees from rest)."""
    import math
    from mathutils.bvhtree import BVHTree
    arm, skin, _ = _default_probe(name, curve)
    # the side's quads, each as the two triangles the quality bench counts with
    from odeskin import live
    from odeskin.core import grid as skin_grid
    ev = live.evaluator(skin)
    loops, _, _ = skin_grid.topology(ev.n_rows, ev.rig.rest_rings.shape[1], False, False)
    q = loops.reshape(-1, 4)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).tolist()
    out = {}
    for deg in angles:
        arm.pose.bones[bone].rotation_euler = (sign * math.radians(deg), 0.0, 0.0)
        bpy.context.view_layer.update()
        v = scenes.skin_vertices(skin)
        tree = BVHTree.FromPolygons([tuple(p) for p in v], tris, all_triangles=True)
        out[deg] = sum(1 for i, j in tree.overlap(tree) if i < j and not set(tris[i]) & set(tris[j]))
    return out


@pytest.mark.parametrize("name, curve, bone, sign", SAMPLE_JOINTS)
def test_the_default_joint_on_a_sample_does_not_cross_itself(addon, name, curve, bone, sign):
    """The default (Elbow, linear model) bound on each sample's joint: no two faces of the
    skin cross at rest, 90 and 120 degrees."""
    assert _default_crossings(name, curve, bone, sign, (0, 90, 120)) == {0: 0, 90: 0, 120: 0}


def test_the_rear_legs_hock_does_not_cross_itself_from_110_to_124_degrees(addon):
    """The rear leg's hock is bent 35 degrees at rest, so its 120 is 155 degrees between the
    bones, where the crease presses the inner skin flat against the plane: every degree.  Its
    rings are slanted across the plane at rest, so one row's wall lies past the plane while the
    rows either side of it are pressed (it folded at 115, 116 and 123 while that row held
    still and its neighbours slid past it)."""
    got = _default_crossings("horse_rear_leg", "RearLeg.rest", "cannon", -1.0, range(110, 125))
    assert not any(got.values()), got


RELEASE = ROOT / "tests" / "fixtures" / "release-0.1.0"


@pytest.mark.parametrize("name", ["horse_front_leg", "horse_rear_leg"])
def test_files_saved_by_release_0_1_0_scrub_to_the_same_vertices(addon, name):
    """Files saved by odeskin 0.1.0 open without binding again and scrub to the vertices that
    release gave them (recorded by the fixture's record.py with that release's code)."""
    want = np.load(RELEASE / "frames.npz")
    bpy.ops.wm.open_mainfile(filepath=str(RELEASE / f"{name}.blend"))
    scene = bpy.context.scene
    skins = _skins(scene)
    keys = sorted(k for k in want.files if k.startswith(name + "/"))
    assert [f"{name}/{s.name}" for s in skins] == keys
    for i, f in enumerate(want["frames"]):
        scene.frame_set(int(f))
        for s, k in zip(skins, keys):
            co = scenes.skin_local(s)
            size = np.ptp(want[k][0], axis=0).max()
            assert np.abs(co.reshape(-1, 3) - want[k][i]).max() <= 1e-6 * size, (name, f)
