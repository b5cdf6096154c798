"""One evaluation per frame: skins written before the frame's evaluation where the action alone
decides the pose, after it otherwise, with the same skin either way."""
import importlib

import bpy
import numpy as np
import pytest

import scenes
from conftest import MODULE, ROOT

SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg", "human")


def _mod(name):
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


def _skins(scene):
    return sorted((o for o in scene.objects if o.type == "MESH" and o.odeskin.is_bound), key=lambda o: o.name)


def _positions(skin):
    return scenes.skin_local(skin)


def _scrub(scene, skins, frames):
    out = {}
    for f in frames:
        scene.frame_set(f)
        out[f] = [_positions(s).copy() for s in skins]
    return out


@pytest.fixture
def any_file_size(addon, monkeypatch):
    """Write ahead whatever the number of objects in the file."""
    monkeypatch.setattr(_mod("live"), "SINGLE_PASS_MIN_OBJECTS", 0)


@pytest.mark.parametrize("name", SAMPLES)
def test_samples_scrub_the_same_with_one_evaluation_per_frame(any_file_size, name):
    ui, live = _mod("ui"), _mod("live")
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / f"{name}.blend"))
    scene = bpy.context.scene
    skins = _skins(scene)
    for s in skins:  # the live path (human.blend ships compiled)
        s.odeskin.playback = "LIVE"
    frames = list(range(scene.frame_start, scene.frame_end + 1)) + [scene.frame_start + 3, scene.frame_end]
    written = []
    write_ahead = live.write_ahead

    def counting(skin, sc):
        ok = write_ahead(skin, sc)
        written.append(ok)
        return ok
    live.write_ahead = counting
    try:
        fast = _scrub(scene, skins, frames)
    finally:
        live.write_ahead = write_ahead
    assert written and all(written[len(skins):])  # every frame after the first went ahead
    for s in skins:
        assert ui.frame_path_text(s, scene).startswith("Per frame: one evaluation"), ui.frame_path_text(s, scene)
        s.odeskin.single_pass = False
    slow = _scrub(scene, skins, frames)
    for f in frames:
        for a, b, s in zip(fast[f], slow[f], skins):
            size = np.ptp(b, axis=0).max()
            assert np.abs(a - b).max() <= 1e-6 * size, (name, f, s.name)
    for s in skins:
        assert "One Evaluation per Frame is off" in ui.frame_path_text(s, scene)


def _limb(scene):
    arm, curve, names = scenes.animated_limb(scene, n_rings=17, n_points=16)
    return arm, curve, names, scenes.bind(arm, curve, names)


def _animated_empty(name, attr, start, end):
    """An empty whose `attr` is keyed from `start` (frame 1) to `end` (frame 20)."""
    ob = bpy.data.objects.new(name, None)
    bpy.context.scene.collection.objects.link(ob)
    for frame, value in ((1, start), (20, end)):
        setattr(ob, attr, value)
        ob.keyframe_insert(attr, frame=frame)
    return ob


def _add_constraint(arm, names):
    c = arm.pose.bones[names[0]].constraints.new("COPY_ROTATION")
    c.target = _animated_empty("Spinner", "rotation_euler", (0.0, 0.0, 0.0), (0.0, 0.8, 0.0))
    return "has constraints"


def _add_driver(arm, names):
    pb = arm.pose.bones[names[0]]
    pb.rotation_mode = "XYZ"
    fc = pb.driver_add("rotation_euler", 2)
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = "frame * 0.03"
    return "has drivers"


def _add_ik(arm, names):
    c = arm.pose.bones[names[1]].constraints.new("IK")
    c.target = _animated_empty("IKTarget", "location", (0.6, 0.0, 1.6), (0.9, 0.3, 1.0))
    c.chain_count = 2
    return "has constraints"


@pytest.mark.parametrize("add", [_add_constraint, _add_driver, _add_ik])
def test_rigs_with_constraints_drivers_or_ik_fall_back_and_stay_exact(scene, any_file_size, add):
    from test_skin import _core_reference, _pose
    ui = _mod("ui")
    arm, curve, names, skin = _limb(scene)
    why = add(arm, names)
    bpy.context.view_layer.update()
    ev = _core_reference(arm, curve, names, 17, 16)
    moved = []
    for f in (4, 9, 15, 20, 2):
        scene.frame_set(f)
        assert why in ui.frame_path_text(skin, scene), ui.frame_path_text(skin, scene)
        ref = ev.evaluate(_pose(arm, names)).reshape(-1, 3)
        v = scenes.skin_vertices(skin)
        assert np.abs(v - ref).max() <= 1e-5 * 2.3, f
        moved.append(v)
    assert np.abs(moved[0] - moved[3]).max() > 1e-2


def test_a_missed_prediction_is_caught_in_the_same_frame(scene, any_file_size, monkeypatch):
    """Every prediction is checked against the evaluated pose: one that misses is replaced in
    the same frame by the skin of the evaluated pose, and the rig leaves the fast path."""
    from test_skin import _core_reference, _pose
    live, ui = _mod("live"), _mod("ui")
    arm, curve, names, skin = _limb(scene)
    ev = _core_reference(arm, curve, names, 17, 16)
    monkeypatch.setattr(live.Predictor, "pose", lambda self, sc, a, space: live.adapter.pose_matrices(
        a, self_chain(self, a), space))  # the pose of the frame before: always one frame late
    for f in (5, 12):
        scene.frame_set(f)
        ref = ev.evaluate(_pose(arm, names)).reshape(-1, 3)
        assert np.abs(scenes.skin_vertices(skin) - ref).max() <= 1e-5 * 2.3, f
    assert "differed from Blender's evaluation" in ui.frame_path_text(skin, scene)


def self_chain(pred, arm):
    return [pred.names[i] for i in pred.chain]


def test_a_written_ahead_frame_is_evaluated_once(scene, any_file_size):
    """Blender's evaluations of each frame, counted by a driver that reads the skin's shape key:
    one with the skin written ahead, two (the second pass) when it is written after."""
    arm, curve, names, skin = _limb(scene)
    calls = []
    bpy.app.driver_namespace["odeskin_test_count"] = lambda value: calls.append(value) or 0.0
    counter = bpy.data.objects.new("Counter", None)
    scene.collection.objects.link(counter)
    fc = counter.driver_add("location", 0)
    fc.driver.expression = "odeskin_test_count(v)"
    var = fc.driver.variables.new()
    var.name = "v"
    var.targets[0].id_type = "KEY"
    var.targets[0].id = skin.data.shape_keys
    var.targets[0].data_path = "key_blocks[0].slider_max"
    per_frame = {}
    try:
        for single_pass in (True, False):
            skin.odeskin.single_pass = single_pass
            scene.frame_set(1)
            calls.clear()
            for f in range(2, 12):
                scene.frame_set(f)
            per_frame[single_pass] = len(calls) / 10
    finally:
        del bpy.app.driver_namespace["odeskin_test_count"]
    assert per_frame == {True: 1.0, False: 2.0}, per_frame


def test_the_path_is_chosen_by_the_files_size(scene):
    ui, live = _mod("ui"), _mod("live")
    arm, curve, names, skin = _limb(scene)
    scene.frame_set(3)
    assert "writing ahead pays from" in ui.frame_path_text(skin, scene)
    for i in range(live.SINGLE_PASS_MIN_OBJECTS):
        scene.collection.objects.link(bpy.data.objects.new(f"Crowd{i}", None))
    scene.frame_set(4)
    scene.frame_set(5)
    assert ui.frame_path_text(skin, scene).startswith("Per frame: one evaluation")


def test_the_predicted_pose_is_blenders_to_the_bit(scene):
    """The action's pose worked out before the evaluation equals the evaluated pose exactly,
    for quaternions and Euler angles, a scaled and a translated bone, a connected bone with a location
    key (which Blender ignores), and a moved, rotated, scaled armature object."""
    predict = _mod("predict")
    arm, curve, names = scenes.make_limb(lengths=(0.7, 0.9, 0.5, 0.4))
    arm.location, arm.rotation_euler, arm.scale = (0.3, -1.2, 0.5), (0.2, -0.4, 1.1), (1.3, 1.3, 1.3)
    modes = ["QUATERNION", "ZXY", "QUATERNION", "XYZ"]
    rng = np.random.default_rng(7)
    for name, mode in zip(names, modes):
        pb = arm.pose.bones[name]
        pb.rotation_mode = mode
        for frame in (1, 9, 20):
            if mode == "QUATERNION":
                pb.rotation_quaternion = rng.normal(size=4)
                pb.keyframe_insert("rotation_quaternion", frame=frame)
            elif mode == "AXIS_ANGLE":
                pb.rotation_axis_angle = (rng.uniform(-2, 2), *rng.normal(size=3))
                pb.keyframe_insert("rotation_axis_angle", frame=frame)
            else:
                pb.rotation_euler = rng.uniform(-1.5, 1.5, size=3)
                pb.keyframe_insert("rotation_euler", frame=frame)
            pb.location = rng.normal(scale=0.1, size=3)
            pb.keyframe_insert("location", frame=frame)
            if name == names[1]:
                pb.scale = rng.uniform(0.6, 1.5, size=3)
                pb.keyframe_insert("scale", frame=frame)
    assert arm.data.bones[names[2]].use_connect  # its location key is ignored by Blender
    pred = predict.Predictor(arm, names)
    assert pred.check(scene, arm, curve) == ""
    identity = arm.matrix_world.copy()
    identity.identity()
    for f in (1, 4, 9, 13, 20):
        scene.frame_set(f)
        want = _mod("adapter").pose_matrices(arm.evaluated_get(bpy.context.evaluated_depsgraph_get()),
                                             names, identity)
        predict.clear_frame()
        got = pred.pose(scene, arm, identity)
        assert np.array_equal(got, want), (f, np.abs(got - want).max())
    # axis-angle rotations are not predicted (to the bit), the rig writes after the evaluation
    arm.pose.bones[names[2]].rotation_mode = "AXIS_ANGLE"
    assert "rotates by axis and angle" in pred.check(scene, arm, curve)
