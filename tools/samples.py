"""Build the paper's three examples as .blend files, from code (run with Blender's Python / bpy).

    python tools/samples.py [--out sample_blends]

  fingers.blend          four fingers (metacarpal + three phalanges), linear model (Fig. 1)
  horse_front_leg.blend  forearm, cannon, pastern, hoof; rest and final skins, interpolation (Fig. 2)
  horse_rear_leg.blend   thigh, gaskin, cannon, pastern; rest and adjacent skins, extrapolation (Fig. 3)
  human.blend            the MakeHuman body (CC0) with its armature and weights: odeskin on the left
                         arm, leg and the five fingers, driving the body's own mesh
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import bpy  # noqa: E402
from mathutils import Vector  # noqa: E402

SAMPLES = ("fingers", "horse_front_leg", "horse_rear_leg", "human")
SKIN_COLOR = (0.80, 0.62, 0.52)
COAT_COLOR = (0.45, 0.30, 0.20)


def enable_addon():
    """Register odeskin from this source tree (the rig data in the files does not depend on it)."""
    if not hasattr(bpy.types, "ODESKIN_OT_bind"):
        import odeskin
        odeskin.register()


# ------------------------------------------------------------- geometry
def centerline(joints, n, smooth=0.0):
    """n points along the polyline through `joints`, evenly by length, corners rounded."""
    joints = np.asarray(joints, float)
    seg = np.linalg.norm(np.diff(joints, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    c = np.stack([np.interp(t, s, joints[:, k]) for k in range(3)], axis=1)
    if smooth > 0:
        # Gaussian smoothing of the interior, ends kept
        w = np.exp(-0.5 * ((t[:, None] - t[None, :]) / smooth) ** 2)
        pad = (np.linspace(0, 1, n) * (1 - np.linspace(0, 1, n)) * 4) ** 0.5
        cs = (w @ c) / w.sum(axis=1, keepdims=True)
        c = c + pad[:, None] * (cs - c)
    return c, t


def ring_frames(c, front):
    T = np.gradient(c, axis=0)
    T /= np.linalg.norm(T, axis=1, keepdims=True)
    f = np.asarray(front, float)
    N = f - np.sum(T * f, axis=1, keepdims=True) * T
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    B = np.cross(T, N)
    return T, N, B


def bump(s, at, width):
    return np.exp(-((np.asarray(s) - at) / width) ** 2)


def knots(s, pts):
    pts = np.asarray(pts, float)
    return np.interp(s, pts[:, 0], pts[:, 1])


def rings_from(c, N, B, a, b, n_points, radial=None, shift=None):
    """Rings c + a cos(phi) N + b sin(phi) B (+ radial(phi) outward), phi = 0 at the front."""
    phi = 2 * np.pi * np.arange(n_points) / n_points
    cos, sin = np.cos(phi)[None, :], np.sin(phi)[None, :]
    x = a[:, None] * cos
    y = b[:, None] * sin
    if radial is not None:
        r = radial(phi)  # (K, M)
        x = x + r * cos
        y = y + r * sin
    if shift is not None:
        x = x + shift[:, None]
    return c[:, None, :] + x[..., None] * N[:, None, :] + y[..., None] * B[:, None, :]


# ---------------------------------------------------------------- blender
def new_scene(name):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.name = name
    return scene


def make_armature(name, joints, parent_chain=True):
    scene = bpy.context.scene
    arm = bpy.data.objects.new(name, bpy.data.armatures.new(name))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    arm.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    names, prev = [], None
    for i, (h, t) in enumerate(zip(joints[:-1], joints[1:])):
        eb = arm.data.edit_bones.new(f"{name}.{i}")
        eb.head, eb.tail = Vector(h), Vector(t)
        eb.roll = 0.0
        if prev is not None and parent_chain:
            eb.parent, eb.use_connect = prev, True
        prev = eb
        names.append(eb.name)
    bpy.ops.object.mode_set(mode="OBJECT")
    arm.show_in_front = True
    return arm, names


def rename_bones(arm, new_names):
    for b, n in zip(list(arm.data.bones), new_names):
        b.name = n
    return list(new_names)


def make_curve(name, rings, hide=False):
    from odeskin import adapter
    ob = adapter.new_ring_curve(name, rings, bpy.context.scene.collection)
    ob.hide_render = True
    ob.hide_set(hide)
    return ob


def key_pose(arm, frame, angles):
    """angles: {bone: (x, y, z) Euler radians}; every listed bone keyed at `frame`."""
    for name, e in angles.items():
        pb = arm.pose.bones[name]
        pb.rotation_mode = "XYZ"
        pb.rotation_euler = e
        pb.keyframe_insert("rotation_euler", frame=frame)


def pose_at(scene, arm, names, frame):
    scene.frame_set(frame)
    ob = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mw = np.array(ob.matrix_world)
    return np.stack([mw @ np.array(ob.pose.bones[n].matrix) for n in names])


def rest_rig(arm, names, rings):
    from odeskin.core import Rig
    mw = np.array(arm.matrix_world)
    bones = arm.data.bones
    mats = np.stack([mw @ np.array(bones[n].matrix_local) for n in names])
    heads = np.stack([np.array(bones[n].head_local) for n in names])
    tails = np.stack([np.array(bones[n].tail_local) for n in names])
    return Rig(rings, heads, tails, mats, D_bind=1.0)


def posed_rings(arm, names, rings, pose):
    from odeskin.core import Evaluator
    return Evaluator(rest_rig(arm, names, rings), 1).evaluate(pose)


def sculpted_target(scene, arm, names, rings, frame, name, amount):
    """A final/adjacent skin: the rest rings carried to the pose at `frame` by the linear model,
    then moved outward from each ring's centre by `amount` (K, M); stored as a hidden curve."""
    posed = posed_rings(arm, names, rings, pose_at(scene, arm, names, frame))
    return make_curve(name, posed + outward(posed) * amount[..., None], hide=True)


def outward(rings):
    d = rings - rings.mean(axis=1, keepdims=True)
    return d / np.linalg.norm(d, axis=2, keepdims=True)


def setup_render(scene, size, cam_loc, target, ortho_scale, color=SKIN_COLOR):
    r = scene.render
    r.engine = "BLENDER_WORKBENCH"
    r.resolution_x, r.resolution_y = size
    r.resolution_percentage = 100
    r.image_settings.file_format = "PNG"
    r.use_lock_interface = True
    sh = scene.display.shading
    sh.light = "STUDIO"
    sh.color_type = "SINGLE"
    sh.single_color = color
    sh.show_cavity = False
    sh.show_shadows = False
    scene.display.render_aa = "8"
    world = bpy.data.worlds.new("World")
    world.color = (0.93, 0.93, 0.92)
    scene.world = world
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.data.type = "ORTHO"
    cam.data.ortho_scale = ortho_scale
    cam.location = Vector(cam_loc)
    cam.rotation_euler = (Vector(target) - Vector(cam_loc)).to_track_quat("-Z", "Y").to_euler()
    scene.camera = cam
    light = bpy.data.objects.new("Key Light", bpy.data.lights.new("Key Light", "SUN"))
    scene.collection.objects.link(light)
    light.rotation_euler = (0.7, 0.2, 0.8)
    # stamp: the contact sheet labels each panel with the note text
    r.use_stamp = False
    r.stamp_font_size = max(12, size[1] // 24)
    r.stamp_foreground = (0.1, 0.1, 0.1, 1.0)
    r.stamp_background = (1.0, 1.0, 1.0, 0.0)
    for k in ("date", "time", "render_time", "frame", "frame_range", "memory", "hostname", "camera",
              "lens", "scene", "marker", "filename", "sequencer_strip"):
        setattr(r, "use_stamp_" + k, False)
    r.use_stamp_note = True


def bind(scene, arm, names, curve, **kw):
    tpl = scene.odeskin
    tpl.armature, tpl.curve, tpl.root_bone = arm, curve, names[0]
    for k, v in kw.items():
        setattr(tpl, k, v)
    bpy.context.view_layer.objects.active = arm
    res = bpy.ops.odeskin.bind()
    assert res == {"FINISHED"}, res
    return bpy.data.objects[curve.name + ".skin"]


def label_frames(scene, labels):
    """Store the contact-sheet panels (frame -> label) on the scene."""
    scene["odeskin_sheet"] = ";".join(f"{f}={t}" for f, t in labels)


# ------------------------------------------------------------- samples
def fingers():
    scene = new_scene("Fingers")
    spacing = 0.022
    specs = [  # name, x, lengths (metacarpal, proximal, middle, distal), radius, curl delay
        ("Index", -1.5 * spacing, (0.068, 0.040, 0.024, 0.020), 0.0090, 0),
        ("Middle", -0.5 * spacing, (0.066, 0.045, 0.028, 0.021), 0.0093, 3),
        ("Ring", 0.5 * spacing, (0.062, 0.042, 0.026, 0.020), 0.0088, 6),
        ("Little", 1.5 * spacing, (0.056, 0.033, 0.019, 0.018), 0.0076, 9),
    ]
    skins = []
    for name, x, L, r0, delay in specs:
        ends = np.concatenate([[0.0], np.cumsum(L)])
        y0 = -0.004 * abs(x) / spacing  # knuckle line arcs slightly
        joints = np.stack([np.full(5, x), ends + y0, np.zeros(5)], axis=1)
        arm, names = make_armature(name, joints)
        names = rename_bones(arm, [f"{name}.metacarpal", f"{name}.proximal", f"{name}.middle",
                                   f"{name}.distal"])
        K, M = 41, 24
        c, s = centerline(joints, K)
        c[:, 1] += 0.0
        total = s[-1]
        c[-1, 1] -= 0.0015  # last ring just short of the tip
        _, N, B = ring_frames(c, (0.0, 0.0, 1.0))  # N: the back of the hand (+Z)
        mcp, pip, dip = ends[1], ends[2], ends[3]
        # half-width across the hand, half-height back-to-palm
        w = knots(s, [(0, 0.55 * spacing), (0.6 * mcp, 0.56 * spacing), (mcp, 0.5 * spacing),
                      (mcp + 0.012, 1.05 * r0), (pip, 0.95 * r0), (dip, 0.85 * r0),
                      (total - 0.008, 0.80 * r0), (total, 0.30 * r0)])
        h = knots(s, [(0, 0.42 * spacing), (0.7 * mcp, 0.40 * spacing), (mcp, 1.05 * r0),
                      (pip, 0.90 * r0), (dip, 0.80 * r0), (total - 0.008, 0.72 * r0),
                      (total, 0.25 * r0)])
        pads = sum(0.0022 * bump(s, (a + b) / 2, 0.22 * (b - a)) for a, b in ((mcp, pip), (pip, dip), (dip, total)))
        knuckle = sum(0.0022 * bump(s, j, 0.0045) for j in (mcp, pip, dip))
        crease = sum(0.0012 * bump(s, j, 0.0022) for j in (pip, dip))

        def radial(phi):
            back = np.maximum(np.cos(phi), 0.0)[None, :] ** 2
            palm = np.maximum(-np.cos(phi), 0.0)[None, :] ** 2
            return knuckle[:, None] * back + (pads - crease)[:, None] * palm

        rings = rings_from(c, N, B, h, w, M, radial=radial)
        curve = make_curve(f"{name}.curves", rings)
        # curl: flex toward the palm (-Z) about each bone's X axis
        rest = {n: (0.0, 0.0, 0.0) for n in names}
        key_pose(arm, 1, rest)
        key_pose(arm, 1 + delay // 3, rest)
        curl = {names[1]: (-1.25, 0, 0), names[2]: (-1.6, 0, 0), names[3]: (-1.0, 0, 0),
                names[0]: (0.0, 0, 0)}
        key_pose(arm, 31 + delay // 3, curl)
        scene.frame_set(1)
        skins.append(bind(scene, arm, names, curve, model="LINEAR", subdivisions=3, use_caps=True))
    scene.frame_start, scene.frame_end = 1, 34
    # from the side and a little above, so the curl toward the palm shows
    setup_render(scene, (480, 360), (-0.26, -0.08, 0.10), (0.0, 0.06, -0.025), 0.20)
    label_frames(scene, [(1, "(a) rest"), (12, "(b) frame 12"), (22, "(c) frame 22"), (34, "(d) frame 34")])
    return scene


def front_back(phi):
    """Weights (1, M) of a ring's points on its front (phi = 0) and back halves."""
    c = np.cos(np.asarray(phi))[None, :]
    return np.maximum(c, 0.0) ** 2, np.maximum(-c, 0.0) ** 2


def _leg_profile(s, pts_a, pts_b, bumps_front=(), bumps_back=(), bumps_side=()):
    a = knots(s, pts_a)
    b = knots(s, pts_b)

    def radial(phi):
        front, back = front_back(phi)
        side = np.sin(phi)[None, :] ** 2
        r = np.zeros((len(s), len(phi)))
        for at, width, amp in bumps_front:
            r += amp * bump(s, at, width)[:, None] * front
        for at, width, amp in bumps_back:
            r += amp * bump(s, at, width)[:, None] * back
        for at, width, amp in bumps_side:
            r += amp * bump(s, at, width)[:, None] * side
        return r
    return a, b, radial


def horse_front_leg():
    scene = new_scene("Horse Front Leg")
    # elbow -> knee -> fetlock -> coronet -> toe; the front of the horse is -Y
    joints = np.array([[0, 0.0, 1.00], [0, 0.0, 0.58], [0, 0.01, 0.30], [0, -0.05, 0.17],
                       [0, -0.09, 0.05]])
    arm, names = make_armature("FrontLeg", joints)
    names = rename_bones(arm, ["forearm", "cannon", "pastern", "hoof"])
    K, M = 46, 32
    c, s = centerline(joints, K, smooth=0.02)
    _, N, B = ring_frames(c, (0.0, -1.0, 0.0))
    knee, fetlock, coronet, total = 0.42, 0.42 + 0.2802, 0.42 + 0.2802 + 0.1442, s[-1]
    a, b, radial = _leg_profile(
        s,
        [(0, 0.085), (0.15, 0.075), (0.33, 0.052), (knee, 0.050), (knee + 0.06, 0.040),
         (fetlock - 0.06, 0.036), (fetlock, 0.046), (coronet - 0.04, 0.033), (coronet, 0.040),
         (total - 0.02, 0.052), (total, 0.050)],
        [(0, 0.070), (0.15, 0.064), (0.33, 0.044), (knee, 0.048), (knee + 0.06, 0.030),
         (fetlock - 0.06, 0.028), (fetlock, 0.040), (coronet - 0.04, 0.030), (coronet, 0.040),
         (total - 0.02, 0.050), (total, 0.048)],
        bumps_front=[(0.10, 0.06, 0.012), (knee, 0.03, 0.006)],
        bumps_back=[(0.08, 0.07, 0.010), (knee - 0.01, 0.025, 0.006), (fetlock + 0.01, 0.025, 0.010)],
        bumps_side=[(knee, 0.03, 0.004)])
    rings = rings_from(c, N, B, a, b, M, radial=radial)
    curve = make_curve("FrontLeg.rest", rings)
    rest = {n: (0.0, 0.0, 0.0) for n in names}
    key_pose(arm, 1, rest)
    final = {"forearm": (-0.35, 0, 0), "cannon": (1.55, 0, 0), "pastern": (0.55, 0, 0), "hoof": (0.35, 0, 0)}
    key_pose(arm, 40, final)
    # the final-pose skin: the rest skin carried to the final pose, then sculpted:
    # a bony prominence at the front of the flexed knee, a crease behind it, flexor bulge
    front, back = front_back(2 * np.pi * np.arange(M) / M)
    sculpted_target(scene, arm, names, rings, 40, "FrontLeg.final",
                    0.016 * bump(s, knee + 0.01, 0.035)[:, None] * front
                    - 0.014 * bump(s, knee, 0.022)[:, None] * back
                    + 0.012 * bump(s, 0.20, 0.07)[:, None] * back
                    + 0.008 * bump(s, fetlock, 0.025)[:, None] * front)
    scene.frame_set(1)
    bind(scene, arm, names, curve, model="INTERPOLATION", pose_shape_curve=bpy.data.objects["FrontLeg.final"],
         pose_frame=40, subdivisions=3, use_caps=True)
    scene.frame_start, scene.frame_end = 1, 40
    setup_render(scene, (360, 450), (2.0, -0.05, 0.55), (0.0, 0.05, 0.55), 1.15, COAT_COLOR)
    label_frames(scene, [(1, "(a) rest"), (10, "(b) frame 10"), (20, "(c) frame 20"),
                         (30, "(d) frame 30"), (40, "(e) final")])
    return scene


def horse_rear_leg():
    scene = new_scene("Horse Rear Leg")
    # hip -> stifle -> hock -> fetlock -> coronet; the front of the horse is -Y
    joints = np.array([[0, 0.04, 1.40], [0, -0.10, 0.98], [0, 0.14, 0.56], [0, 0.11, 0.24],
                       [0, 0.05, 0.13]])
    arm, names = make_armature("RearLeg", joints)
    names = rename_bones(arm, ["thigh", "gaskin", "cannon", "pastern"])
    K, M = 50, 32
    c, s = centerline(joints, K, smooth=0.03)
    _, N, B = ring_frames(c, (0.0, -1.0, 0.0))
    seg = np.linalg.norm(np.diff(joints, axis=0), axis=1)
    stifle, hock, fetlock, total = seg[0], seg[0] + seg[1], seg[0] + seg[1] + seg[2], s[-1]
    a, b, radial = _leg_profile(
        s,
        [(0, 0.16), (0.2, 0.14), (stifle - 0.05, 0.10), (stifle, 0.085), (stifle + 0.15, 0.075),
         (hock - 0.08, 0.048), (hock, 0.055), (hock + 0.07, 0.040), (fetlock - 0.05, 0.036),
         (fetlock, 0.046), (total - 0.03, 0.034), (total, 0.036)],
        [(0, 0.12), (0.2, 0.11), (stifle - 0.05, 0.085), (stifle, 0.075), (stifle + 0.15, 0.060),
         (hock - 0.08, 0.036), (hock, 0.045), (hock + 0.07, 0.030), (fetlock - 0.05, 0.028),
         (fetlock, 0.040), (total - 0.03, 0.030), (total, 0.032)],
        bumps_front=[(stifle, 0.04, 0.012), (hock + 0.02, 0.03, 0.004)],
        bumps_back=[(0.25, 0.12, 0.025), (stifle + 0.14, 0.07, 0.014), (hock - 0.01, 0.03, 0.022),
                    (fetlock + 0.01, 0.025, 0.010)])
    rings = rings_from(c, N, B, a, b, M, radial=radial)
    curve = make_curve("RearLeg.rest", rings)
    rest = {n: (0.0, 0.0, 0.0) for n in names}
    key_pose(arm, 1, rest)
    adjacent = {"thigh": (-0.05, 0, 0), "gaskin": (0.07, 0, 0), "cannon": (-0.26, 0, 0), "pastern": (0.08, 0, 0)}
    key_pose(arm, 10, adjacent)
    key_pose(arm, 40, {k: (4 * v[0], 0, 0) for k, v in adjacent.items()})
    _linear_keys(arm)
    # the adjacent-pose skin: gaskin muscle firming at the back, a crease at the front of the hock
    front, back = front_back(2 * np.pi * np.arange(M) / M)
    sculpted_target(scene, arm, names, rings, 10, "RearLeg.adjacent",
                    0.005 * bump(s, stifle + 0.16, 0.07)[:, None] * back
                    - 0.004 * bump(s, hock + 0.005, 0.02)[:, None] * front
                    + 0.003 * bump(s, hock - 0.01, 0.03)[:, None] * back)
    scene.frame_set(1)
    bind(scene, arm, names, curve, model="EXTRAPOLATION", pose_shape_curve=bpy.data.objects["RearLeg.adjacent"],
         pose_frame=10, subdivisions=3, use_caps=True)
    scene.frame_start, scene.frame_end = 1, 40
    setup_render(scene, (360, 450), (2.2, 0.02, 0.75), (0.0, 0.02, 0.75), 1.55, COAT_COLOR)
    label_frames(scene, [(1, "(a) rest"), (10, "(b) adjacent"), (20, "(c) frame 20"),
                         (30, "(d) frame 30"), (40, "(e) frame 40")])
    return scene


def _linear_keys(arm):
    """Linear interpolation so the extrapolated poses grow evenly with the frame."""
    ad = arm.animation_data
    if ad is None or ad.action is None:
        return
    try:
        bpy.context.view_layer.objects.active = arm
        for layer in getattr(ad.action, "layers", []):
            for strip in layer.strips:
                for bag in strip.channelbags:
                    for fc in bag.fcurves:
                        for kp in fc.keyframe_points:
                            kp.interpolation = "LINEAR"
    except Exception:
        pass


# ------------------------------------------------------------- the human
def _key_rotation(arm, frame, name, axis_world, degrees):
    """Key pose bone `name` at `frame` turned by `degrees` about a world-space axis (through
    its head), as a quaternion in the bone's own space."""
    from mathutils import Quaternion
    bone = arm.data.bones[name]
    R = (arm.matrix_world.to_3x3() @ bone.matrix_local.to_3x3()).normalized()
    axis = (R.inverted() @ Vector(axis_world)).normalized()
    pb = arm.pose.bones[name]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = Quaternion(axis, np.radians(degrees))
    pb.keyframe_insert("rotation_quaternion", frame=frame)


def _flex_axis(arm, parent, child, fallback):
    """The world axis that bends `child` further from `parent`'s direction (their plane's
    normal), or `fallback` crossed with the parent's direction where they are in line."""
    bones = arm.data.bones
    u = (bones[parent].tail_local - bones[parent].head_local).normalized()
    f = (bones[child].tail_local - bones[child].head_local).normalized()
    k = u.cross(f)
    if k.length < 0.05:
        k = u.cross(Vector(fallback))
    return tuple(k.normalized())


def human():
    sys.path.insert(0, str(ROOT / "tools"))
    import character
    from tests.kit import makehuman as mh
    scene = new_scene("Human")
    body, arm = character.build(scene)
    arm.show_in_front = True
    chains = [("Arm", mh.ARM, 24, 32), ("Leg", mh.LEG, 28, 32)] + \
        [(f"Finger{i + 1}", ch, 12, 16) for i, ch in enumerate(mh.FINGERS)]
    skins = []
    for label, chain, K, M in chains:
        bpy.context.view_layer.objects.active = body
        res = bpy.ops.odeskin.rings_from_mesh(mesh=body.name, armature=arm.name, root_bone=chain[0],
                                              tip_bone=chain[-1], rings=K, points=M,
                                              name=f"Human.{label}.rings")
        assert res == {"FINISHED"}, res
        curve = scene.odeskin.curve
        curve.hide_set(True)
        skin = bind(scene, arm, chain, curve, model="LINEAR", subdivisions=2, use_caps=False)
        skins.append(skin)
        assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=body.name) == {"FINISHED"}
    # the motion: elbow to 140 degrees, forearm twist, wrist, knee to 120 degrees, a fist
    bones = arm.data.bones
    for name in [n for ch in [mh.ARM, mh.LEG, ["wrist.L"]] + mh.FINGERS for n in ch]:
        pb = arm.pose.bones[name]
        pb.rotation_mode = "QUATERNION"
        pb.keyframe_insert("rotation_quaternion", frame=1)
    u = (bones["upperarm02.L"].tail_local - bones["upperarm02.L"].head_local).normalized()
    f = (bones["lowerarm02.L"].tail_local - bones["lowerarm01.L"].head_local).normalized()
    rest_elbow = np.degrees(u.angle(f))
    _key_rotation(arm, 24, "lowerarm01.L", _flex_axis(arm, "upperarm02.L", "lowerarm01.L", (0, -1, 0)),
                  140.0 - rest_elbow)
    _key_rotation(arm, 24, "lowerarm02.L", tuple(f), 50.0)  # forearm twist
    _key_rotation(arm, 24, "wrist.L", _flex_axis(arm, "upperarm02.L", "lowerarm01.L", (0, -1, 0)), 25.0)
    thigh = (bones["upperleg02.L"].tail_local - bones["upperleg02.L"].head_local).normalized()
    knee = tuple(thigh.cross(Vector((0.0, 1.0, 0.0))).normalized())  # the shin swings back (+Y)
    _key_rotation(arm, 24, "lowerleg01.L", knee, -120.0)
    across = bones["finger2-1.L"].head_local - bones["finger5-1.L"].head_local
    for i, chain in enumerate(mh.FINGERS):
        along = (bones[chain[-1]].tail_local - bones[chain[0]].head_local).normalized()
        palm = across.cross(along).normalized()
        if palm.x > 0:  # the left palm faces the body (-X)
            palm = -palm
        axis = tuple(along.cross(palm).normalized())
        if i == 0:  # the thumb bends on in the plane its joints already bend in
            axis = _flex_axis(arm, chain[0], chain[1], tuple(palm))
        for name, deg in zip(chain, (60.0, 85.0, 55.0) if i else (10.0, 30.0, 25.0)):
            _key_rotation(arm, 24, name, axis, deg)
    scene.frame_start, scene.frame_end = 1, 30
    # the views: the whole body, then the arm, the leg and the hand (camera markers)
    setup_render(scene, (420, 420), (0.9, -2.6, 0.25), (0.1, 0.0, 0.0), 2.0)
    whole = scene.camera
    scene.frame_set(24)
    posed = {n: arm.matrix_world @ arm.pose.bones[n].head
             for n in ("upperarm01.L", "lowerarm01.L", "wrist.L", "lowerleg01.L")}
    hand = arm.matrix_world @ arm.pose.bones["finger3-1.L"].head
    arm_centre = (posed["upperarm01.L"] + posed["lowerarm01.L"] + posed["wrist.L"]) / 3
    views = {"arm": (arm_centre, Vector((0.25, -1.0, 0.15)), 0.6),
             "leg": (posed["lowerleg01.L"], Vector((1.0, 0.35, 0.0)), 1.0),
             "hand": ((posed["wrist.L"] + hand) / 2, Vector((0.8, -1.0, 0.1)), 0.22)}
    cams = {}
    for name, (target, back, scale) in views.items():
        cam = bpy.data.objects.new(f"Camera.{name}", bpy.data.cameras.new(f"Camera.{name}"))
        scene.collection.objects.link(cam)
        cam.data.type, cam.data.ortho_scale = "ORTHO", scale
        cam.location = target + 2.0 * back.normalized()
        cam.rotation_euler = (-back).to_track_quat("-Z", "Y").to_euler()
        cams[name] = cam
    for frame, cam in ((1, whole), (27, cams["leg"]), (28, cams["hand"]), (29, whole), (30, cams["arm"])):
        scene.timeline_markers.new(f"view {frame}", frame=frame).camera = cam
    label_frames(scene, [(1, "(a) rest"), (26, "(b) elbow 140, knee 120, fist"),
                         (27, "(c) leg"), (28, "(d) hand"), (30, "(e) arm")])
    scene.frame_set(1)
    # shipped compiled: the live skins fitted as the body's corrective shape keys over the
    # range the animation reaches, so the file plays at native speed and without odeskin
    res = bpy.ops.odeskin.compile(use_animation=True)
    assert res == {"FINISHED"}, res
    scene.frame_set(1)
    return scene


BUILDERS = {"fingers": fingers, "horse_front_leg": horse_front_leg, "horse_rear_leg": horse_rear_leg,
            "human": human}


def build(name, out_dir):
    enable_addon()
    scene = BUILDERS[name]()
    scene.frame_set(scene.frame_start)
    path = Path(out_dir) / f"{name}.blend"
    path.parent.mkdir(parents=True, exist_ok=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
    print(f"wrote {path}", flush=True)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description="Build odeskin's sample blends from code")
    ap.add_argument("--out", default=str(ROOT / "sample_blends"), help="output folder")
    ap.add_argument("names", nargs="*", default=list(SAMPLES), help="samples to build")
    a = ap.parse_args(argv)
    for n in a.names:
        build(n, a.out)


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT / "tools"))
    from bpy_main import run_main
    run_main(main)
