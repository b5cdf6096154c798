"""The force field on screen: the viewport's arrows and the colour attribute, against the
evaluator's own forces, and the attribute rendered headless."""
import importlib

import bpy
import numpy as np

import scenes
from conftest import MODULE


def _mod(name):
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


def _bent_skin(scene):
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=12, end_frame=10, angle=1.2)
    skin = scenes.bind(arm, curve, names)
    scene.frame_set(7)
    return arm, names, skin


def _skin_space_pose(arm, names, skin):
    dg = bpy.context.evaluated_depsgraph_get()
    ob = arm.evaluated_get(dg)
    inv = np.linalg.inv(np.array(skin.evaluated_get(dg).matrix_world))
    return np.stack([inv @ np.array(ob.matrix_world) @ np.array(ob.pose.bones[n].matrix) for n in names])


def test_arrows_and_colours_are_the_evaluators_forces(scene):
    display, live = _mod("display"), _mod("live")
    arm, names, skin = _bent_skin(scene)
    skin.location = (0.4, 0.0, -0.2)  # arrows and colours follow the skin object
    bpy.context.view_layer.update()
    assert display.ATTRIBUTE not in skin.data.color_attributes
    skin.odeskin.show_forces = True
    ev = live.evaluator(skin)
    F = ev.row_forces(_skin_space_pose(arm, names, skin))
    # the colour attribute: |F| per vertex, blue (none) to red (largest)
    attr = skin.data.color_attributes[display.ATTRIBUTE]
    col = np.empty(len(skin.data.vertices) * 4, np.float32)
    attr.data.foreach_get("color", col)
    mag = np.linalg.norm(F, axis=2).reshape(-1)
    assert np.abs(col.reshape(-1, 4)[:, 0] - mag / mag.max()).max() < 1e-5
    assert skin.data.color_attributes.active_color.name == display.ATTRIBUTE
    # the arrows: from each curve vertex (the skin at its rings), along its force
    starts, ends = display._arrows[skin.name]
    n = ev.M * len(ev.sampling.ring_rows)
    ring_points = scenes.skin_vertices(skin).reshape(ev.n_rows, ev.M, 3)[ev.sampling.ring_rows].reshape(-1, 3)
    assert np.abs(starts[:n] - ring_points).max() < 1e-5
    mw = np.array(skin.matrix_world)
    Fw = F[ev.sampling.ring_rows].reshape(-1, 3) @ mw[:3, :3].T
    shafts = ends[:n] - starts[:n]
    scale = np.linalg.norm(shafts, axis=1).max() / np.linalg.norm(Fw, axis=1).max()
    assert np.abs(shafts - scale * Fw).max() < 1e-6 * np.abs(shafts).max() + 1e-9
    size = np.ptp(ring_points, axis=0).max()
    assert abs(np.linalg.norm(shafts, axis=1).max() - display.ARROW_SHARE * size) < 1e-6 * size
    # they follow the frame
    scene.frame_set(2)
    assert np.abs(display._arrows[skin.name][0][:n] - starts[:n]).max() > 1e-3
    # off: the attribute and the arrows go
    skin.odeskin.show_forces = False
    assert display.ATTRIBUTE not in skin.data.color_attributes and skin.name not in display._arrows


def test_the_force_colours_render_headless(scene, tmp_path):
    arm, names, skin = _bent_skin(scene)
    skin.odeskin.show_forces = True
    scenes.add_camera_and_sun()
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "FLAT"
    scene.display.shading.color_type = "VERTEX"
    r.resolution_x, r.resolution_y, r.resolution_percentage = 96, 72, 100
    r.image_settings.file_format = "PNG"
    r.filepath = str(tmp_path / "forces.png")
    bpy.ops.render.render(write_still=True)
    px = scenes.read_png(tmp_path / "forces.png")[..., :3]
    fg = px[np.abs(px - px[0, 0]).sum(axis=-1) > 0.05]  # the skin, not the background
    assert len(fg) > 50
    # both ends of the ramp are on screen: strong forces red, weak ones blue
    assert (fg[:, 0] > fg[:, 2] + 0.2).sum() > 5 and (fg[:, 2] > fg[:, 0] + 0.2).sum() > 5
