"""What the stiffness presets do to a skin: a limb bound with a sculpted final pose (a bulge
round the elbow) at the default material, shown at that pose with each preset.

    python bench/bench_stiffness.py

The skin is affine in 1 / D, so what its forces hold (the rest shape's curvature and the sculpt)
scales by D at bind / D: a softer material shows the sculpt more, a stiffer one less.
Writes bench/results/stiffness.png and prints a table.
"""
from __future__ import annotations

import numpy as np

from common import ROOT, bpy, fresh, make_armature, make_curve, markdown, run_main, world_vertices  # noqa: F401
from mathutils import Vector

from odeskin.core import flexural_rigidity
from tests.kit import limbs

SIZE = (360, 300)


def setup():
    scene = fresh()
    rings, heads, tails, _ = limbs.tube([1.0, 1.0], n_rings=17, n_points=32, radius=0.15, bulge=0.3)
    arm, names = make_armature([1.0, 1.0])
    curve = make_curve(rings)
    pb = arm.pose.bones[names[1]]
    pb.rotation_mode = "XYZ"
    for f, a in ((1, 0.0), (20, 1.4)):
        pb.rotation_euler = (a, 0.0, 0.0)
        pb.keyframe_insert("rotation_euler", frame=f)
    scene.frame_set(1)
    assert bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                                subdivisions=4) == {"FINISHED"}
    skin = bpy.data.objects[f"{curve.name}.skin"]
    scene.frame_set(20)
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.add_pose_shape(skin=skin.name) == {"FINISHED"}
    shape = skin.odeskin.pose_shape_curve
    pts = np.array([[tuple(p.co)[:3] for p in sp.points] for sp in shape.data.splines])
    c = pts.mean(axis=1, keepdims=True)
    pts[6:11] += 0.25 * (pts[6:11] - c[6:11]) * np.sin(np.linspace(0, np.pi, 5))[:, None, None]
    for sp, ring in zip(shape.data.splines, pts):
        sp.points.foreach_set("co", np.hstack([ring, np.ones((len(ring), 1))]).reshape(-1))
    assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    return scene, skin


def camera(scene):
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.resolution_x, r.resolution_y = SIZE
    r.image_settings.file_format = "PNG"
    sh = scene.display.shading
    sh.light, sh.color_type, sh.single_color = "STUDIO", "SINGLE", (0.80, 0.62, 0.52)
    world = bpy.data.worlds.new("World")
    world.color = (0.93, 0.93, 0.92)
    scene.world = world
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.data.type, cam.data.ortho_scale = "ORTHO", 2.6
    cam.location = Vector((4.0, -0.3, 1.0))
    cam.rotation_euler = (Vector((0.0, -0.3, 1.0)) - cam.location).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    r.use_stamp = True
    for k in ("date", "time", "render_time", "frame", "frame_range", "memory", "hostname", "camera",
              "lens", "scene", "marker", "filename", "sequencer_strip"):
        setattr(r, "use_stamp_" + k, False)
    r.use_stamp_note = True
    r.stamp_font_size = 14
    r.stamp_foreground = (0.1, 0.1, 0.1, 1.0)
    r.stamp_background = (1.0, 1.0, 1.0, 0.0)


def main(argv=None):
    import render_samples as rs
    from odeskin.props import STIFFNESS_PRESETS
    scene, skin = setup()
    camera(scene)
    s = skin.odeskin
    D_bind = flexural_rigidity(s.youngs_modulus, s.thickness, s.poisson_ratio)
    scene.frame_set(20)
    at_bind = world_vertices(skin)
    rows, panels = [], []
    cases = [("as bound", None)] + [(v[0], k) for k, v in STIFFNESS_PRESETS.items()]
    cases = [cases[1], cases[0], cases[2], cases[3]]  # soft to taut
    for label, key in cases:
        if key is None:
            s.youngs_modulus, s.thickness, s.poisson_ratio = 1000.0, 0.1, 0.3
            E, h, nu = 1000.0, 0.1, 0.3
        else:
            bpy.context.view_layer.objects.active = skin
            assert bpy.ops.odeskin.stiffness_preset(preset=key, skin=skin.name) == {"FINISHED"}
            _, _, E, h, nu = STIFFNESS_PRESETS[key]
        D = flexural_rigidity(E, h, nu)
        scene.frame_set(20)
        X = world_vertices(skin)
        rows.append([label, f"{E:g}", f"{h:g}", f"{nu:g}", f"{D:.4f}", f"{D_bind / D:.2f}",
                     f"{1000 * np.linalg.norm(X - at_bind, axis=1).max():.0f}"])
        scene.render.stamp_note_text = f"{label}: D at bind / D = {D_bind / D:.2f}"
        path = ROOT / "bench" / "results" / f"_stiffness_{len(panels)}.png"
        scene.render.filepath = str(path)
        bpy.ops.render.render(write_still=True)
        panels.append(rs.read_png(path))
        path.unlink()
    rs.write_png(ROOT / "bench" / "results" / "stiffness.png", rs.join_panels(panels))
    print("#### The sculpted final pose (a bulge round the elbow, bend 80 degrees) with each preset\n")
    print(markdown(["material", "E (Pa)", "h (m)", "nu", "D (N m)", "D at bind / D",
                    "largest move from the skin as bound (mm)"], rows))
    print("\nwrote bench/results/stiffness.png")


if __name__ == "__main__":
    run_main(main)
