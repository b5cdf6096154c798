"""Test rigs built from scratch in real Blender."""
import bpy
import numpy as np

from tests.kit import limbs

AUTO_LINEAR = "ELBOW"  # the formulation the default (Automatic) binds the linear model with


def make_limb(name="Limb", lengths=(1.0, 1.0), n_rings=17, n_points=24, radius=0.15, bulge=0.3,
              location=(0.0, 0.0, 0.0), spline_type="POLY"):
    """An armature (a chain along +Z) and a curve object of rings around it."""
    scene = bpy.context.scene
    rings, heads, tails, _ = limbs.tube(list(lengths), n_rings=n_rings, n_points=n_points,
                                       radius=radius, bulge=bulge)
    loc = np.asarray(location, float)
    arm_data = bpy.data.armatures.new(name + "Arm")
    arm = bpy.data.objects.new(name + "Arm", arm_data)
    scene.collection.objects.link(arm)
    arm.location = loc
    bpy.context.view_layer.objects.active = arm
    for o in bpy.context.view_layer.objects:
        o.select_set(o == arm)
    bpy.ops.object.mode_set(mode="EDIT")
    names, prev = [], None
    for i, (h, t) in enumerate(zip(heads, tails)):
        eb = arm_data.edit_bones.new(f"{name}_bone{i}")
        eb.head, eb.tail = h, t
        if prev is not None:
            eb.parent = prev
            eb.use_connect = True
        prev = eb
        names.append(eb.name)
    bpy.ops.object.mode_set(mode="OBJECT")
    cu = bpy.data.curves.new(name + "Rings", "CURVE")
    cu.dimensions = "3D"
    for ring in rings:
        add_spline(cu, ring, spline_type)
    curve = bpy.data.objects.new(name + "Rings", cu)
    curve.location = loc
    scene.collection.objects.link(curve)
    bpy.context.view_layer.update()
    return arm, curve, names


def add_spline(cu, ring, spline_type="POLY"):
    M = len(ring)
    if spline_type == "BEZIER":
        sp = cu.splines.new("BEZIER")
        sp.bezier_points.add(M - 1)
        sp.bezier_points.foreach_set("co", np.asarray(ring, float).reshape(-1))
        for bp in sp.bezier_points:
            bp.handle_left_type = bp.handle_right_type = "AUTO"
    else:
        sp = cu.splines.new(spline_type)
        sp.points.add(M - 1)
        xyzw = np.hstack([ring, np.ones((M, 1))])
        sp.points.foreach_set("co", xyzw.reshape(-1))
    sp.use_cyclic_u = True
    return sp


def key_rotation(arm, bone, frame, angle, axis=0):
    pb = arm.pose.bones[bone]
    pb.rotation_mode = "XYZ"
    e = [0.0, 0.0, 0.0]
    e[axis] = angle
    pb.rotation_euler = e
    pb.keyframe_insert("rotation_euler", frame=frame)


def shape_key_names(skin):
    """The skin mesh's shape key names (odeskin's live key "ODE Skin" first, then any baked)."""
    keys = skin.data.shape_keys
    return [] if keys is None else [kb.name for kb in keys.key_blocks]


def live_key_positions(skin):
    """The skin's live shape key (its positions before any modifier of the user's), float32."""
    kb = skin.data.shape_keys.reference_key
    assert kb.name == "ODE Skin"
    co = np.empty(len(kb.data) * 3, np.float32)
    kb.data.foreach_get("co", co)
    return co.reshape(-1, 3)


def skin_local(skin, depsgraph=None):
    """The evaluated skin mesh's vertices in the skin object's space, float32 (what Blender
    draws and renders; the skin's live shape key, not the mesh's own vertex array)."""
    dg = depsgraph or bpy.context.evaluated_depsgraph_get()
    me = skin.evaluated_get(dg).data
    co = np.empty(len(me.vertices) * 3, np.float32)
    me.attributes["position"].data.foreach_get("vector", co)
    return co.reshape(-1, 3)


def skin_vertices(skin, depsgraph=None):
    """World-space vertices of the evaluated skin mesh."""
    dg = depsgraph or bpy.context.evaluated_depsgraph_get()
    ob = skin.evaluated_get(dg)
    me = ob.data
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    mw = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def curve_points(curve):
    out = []
    for sp in curve.data.splines:
        if sp.type == "BEZIER":
            co = np.empty(len(sp.bezier_points) * 3)
            sp.bezier_points.foreach_get("co", co)
        else:
            co = np.empty(len(sp.points) * 4)
            sp.points.foreach_get("co", co)
        out.append(co)
    return np.concatenate(out) if out else np.zeros(0)


def add_camera_and_sun():
    """A camera looking at the test limbs and a sun light."""
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.location = (4.0, -4.0, 1.5)
    cam.rotation_euler = (1.45, 0.0, 0.78)
    scene.camera = cam
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    scene.collection.objects.link(sun)


def read_png(path):
    img = bpy.data.images.load(str(path), check_existing=False)
    px = np.array(img.pixels[:]).reshape(img.size[1], img.size[0], img.channels)
    bpy.data.images.remove(img)
    return px


def animated_limb(scene, n_rings=13, n_points=16, end_frame=20, angle=1.4):
    """make_limb() with its second bone keyed from straight (frame 1) to `angle` (end_frame)."""
    arm, curve, names = make_limb(n_rings=n_rings, n_points=n_points)
    key_rotation(arm, names[1], 1, 0.0)
    key_rotation(arm, names[1], end_frame, angle)
    scene.frame_start, scene.frame_end = 1, end_frame
    scene.frame_set(1)
    return arm, curve, names


def bind(arm, curve, names, **kw):
    """Bind the limb's skin by operator (it must succeed); returns the skin object."""
    res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name, **kw)
    assert res == {"FINISHED"}, res
    return bpy.data.objects[kw.get("skin") or curve.name + ".skin"]
