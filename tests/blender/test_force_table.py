"""The force-model table: a model added to it alone is offered, bound and scrubbed in Blender."""
import importlib
import sys

import bpy
import numpy as np
import pytest

import scenes
from conftest import MODULE, ROOT


def _core():
    return importlib.import_module(f"{MODULE}.odeskin.core")


@pytest.fixture
def half_model(addon):
    """A toy fourth model: the interpolation model at half speed (ratio theta / (2 theta_f))."""
    forces = _core().forces
    model = forces.add(forces.ForceModel(
        "HALF_INTERPOLATION", 90, "Half Interpolation", "Half of the final pose shape's sculpt",
        pose_shape="final", ratio=lambda r, limit: np.clip(0.5 * r, 0.0, 1.0)))
    yield model
    forces.remove(model.id)


def test_a_model_added_to_the_table_binds_and_scrubs(scene, half_model):
    arm, curve, names = scenes.make_limb(n_rings=17, n_points=24)
    scenes.key_rotation(arm, names[1], 1, 0.0)
    scenes.key_rotation(arm, names[1], 20, 1.4)
    scene.frame_start, scene.frame_end = 1, 20
    # the final pose shape: the linear skin at frame 20 with a bulge, as a shape key (in the
    # formulation Automatic gives a model with a pose shape, so the two can be compared)
    assert bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                                formulation="JOINT_FRAME", skin="Linear") == {"FINISHED"}
    scene.frame_set(20)
    linear = scenes.skin_vertices(bpy.data.objects["Linear"]).reshape(-1, 24, 3)[::4]
    c = linear.mean(axis=1, keepdims=True)
    final = linear + 0.2 * (linear - c) * np.exp(-((linear[..., 2:] - 1.0) / 0.3) ** 2)
    scene.frame_set(1)
    curve.shape_key_add(name="Basis")
    curve.shape_key_add(name="Final").data.foreach_set("co", final.astype(float).reshape(-1))
    # offered by the panel's menu (an unknown item would raise TypeError)
    scene.odeskin.model = "HALF_INTERPOLATION"
    assert scene.odeskin.model == "HALF_INTERPOLATION"
    scene.odeskin.model = "LINEAR"
    res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                               model="HALF_INTERPOLATION", pose_shape_key="Final", pose_frame=20,
                               skin="Half")
    assert res == {"FINISHED"}
    skin = bpy.data.objects["Half"]
    assert skin.odeskin.model == "HALF_INTERPOLATION"
    assert not skin.odeskin.status.startswith("Error"), skin.odeskin.status
    for f in range(1, 21):
        scene.frame_set(f)
        assert not skin.odeskin.status.startswith("Error"), (f, skin.odeskin.status)
    # the curves are affine in the ratio, so half the ratio is half way to the final shape
    v = scenes.skin_vertices(skin).reshape(-1, 24, 3)[::4]
    assert np.abs(v - 0.5 * (linear + final)).max() <= 1e-5 * 2.3
    assert np.abs(v - final).max() > 1e-3  # and not the final shape itself
    scene.frame_set(1)
    rest = scenes.skin_vertices(skin).reshape(-1, 24, 3)[::4]
    assert np.abs(rest - scenes.curve_points(curve).reshape(17, 24, 4)[..., :3]).max() <= 1e-5 * 2.3


def test_settings_saved_under_their_old_names_are_carried_over(addon):
    """A file saved by 0.1.0 keeps its final pose shape and frame: Rebuild gives the same skin."""
    want = np.load(ROOT / "tests" / "fixtures" / "release-0.1.0" / "frames.npz")
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "tests" / "fixtures" / "release-0.1.0" / "horse_front_leg.blend"))
    skin = bpy.data.objects["FrontLeg.rest.skin"]
    s = skin.odeskin
    assert s.pose_shape_curve is not None and s.pose_shape_curve.name == "FrontLeg.final"
    assert s.pose_frame == 40 and s.model == "INTERPOLATION"
    with bpy.context.temp_override(active_object=skin, object=skin):
        assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    scene = bpy.context.scene
    frames = list(want["frames"])
    for f in (40, 15):
        scene.frame_set(f)
        co = scenes.skin_local(skin)
        ref = want["horse_front_leg/FrontLeg.rest.skin"][frames.index(f)]
        assert np.abs(co.reshape(-1, 3) - ref).max() <= 1e-5 * np.ptp(ref, axis=0).max(), f
