"""Bad input, damaged rigs and a fuzz of malformed curves and armatures: reports, never tracebacks,
never a change to the user's objects."""
import bpy
import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

import scenes


def _snapshot(*objs):
    snap = []
    for o in objs:
        if o is None:
            continue
        if o.type == "CURVE":
            snap.append((o.name, scenes.curve_points(o).tobytes(), tuple(o.matrix_world.col[3])))
        elif o.type == "ARMATURE":
            snap.append((o.name, tuple((b.name, tuple(b.head_local), tuple(b.tail_local)) for b in o.data.bones)))
    return snap


def _bind(**kw):
    try:
        return bpy.ops.odeskin.bind(**kw), ""
    except RuntimeError as e:
        return {"CANCELLED"}, str(e)


def _make_curve(name, rings_list, spline_type="POLY"):
    cu = bpy.data.curves.new(name, "CURVE")
    cu.dimensions = "3D"
    for ring in rings_list:
        scenes.add_spline(cu, np.asarray(ring, float), spline_type)
    ob = bpy.data.objects.new(name, cu)
    bpy.context.scene.collection.objects.link(ob)
    return ob


@pytest.fixture
def limb(scene):
    arm, curve, names = scenes.make_limb(n_rings=13, n_points=12)
    scenes.key_rotation(arm, names[1], 1, 0.0)
    scenes.key_rotation(arm, names[1], 10, 1.2)
    scene.frame_set(1)
    return arm, curve, names


BAD_CURVES = {
    "different point counts": (lambda r: [r[0], r[1][:-2]] + list(r[2:]), "same number of points"),
    "fewer than 4 rings": (lambda r: list(r[:3]), "at least 4"),
    "one spline": (lambda r: [r[0]], "one spline"),
    "empty curve": (lambda r: [], "is empty"),
    "coincident rings": (lambda r: [r[0], r[1], r[1]] + list(r[2:]), "coincide"),
    "NaN coordinates": (lambda r: [r[0], np.where(np.arange(len(r[1]))[:, None] == 2, np.nan, r[1])] + list(r[2:]),
                        "ring 1, point 2 has a NaN"),
    "infinite coordinates": (lambda r: [r[0], r[1] + np.inf] + list(r[2:]), "NaN or infinite"),
    # Blender keeps 1e30 in a curve point: the ring and point are named, not "rings 0 and 1 coincide"
    "an absurd coordinate": (lambda r: r[:3] + [np.where(np.arange(len(r[3]))[:, None] == 5, 1e30, r[3])] + r[4:],
                             "ring 3, point 5 lies absurdly far"),
}


@pytest.mark.parametrize("case", list(BAD_CURVES))
def test_bad_curves_are_reported_and_nothing_changes(limb, case):
    arm, curve, names = limb
    make, msg = BAD_CURVES[case]
    rings = scenes.curve_points(curve).reshape(13, 12, 4)[..., :3]
    bad = _make_curve("Bad", make(list(rings)))
    before = _snapshot(arm, bad)
    n_obj = len(bpy.data.objects)
    res, err = _bind(armature=arm.name, root_bone=names[0], curve=bad.name)
    assert res == {"CANCELLED"} and "odeskin:" in err and msg in err, err
    assert bpy.context.scene.odeskin.status.startswith("Error") and msg in bpy.context.scene.odeskin.status
    assert len(bpy.data.objects) == n_obj
    assert _snapshot(arm, bad) == before


@pytest.mark.parametrize("kw, msg", [
    (dict(armature="Nope"), "no object named 'Nope'"),
    (dict(root_bone="missing"), "no bone 'missing'"),
    (dict(bones="Limb_bone0,ghost"), "no bone 'ghost'"),
    (dict(curve="LimbArm"), "not a curve"),
    (dict(model="EXTRAPOLATION"), "needs the adjacent pose shape"),
    (dict(model="INTERPOLATION", pose_shape_key="Nope"), "no shape key 'Nope'"),
])
def test_bad_names_and_settings_are_reported(limb, kw, msg):
    arm, curve, names = limb
    args = dict(armature=arm.name, root_bone=names[0], curve=curve.name)
    args.update(kw)
    before = _snapshot(arm, curve)
    res, err = _bind(**args)
    assert res == {"CANCELLED"} and msg in err, err
    assert _snapshot(arm, curve) == before


def test_target_pose_that_does_not_bend(limb):
    arm, curve, names = limb
    target = _make_curve("Target", list(scenes.curve_points(curve).reshape(13, 12, 4)[..., :3]))
    res, err = _bind(armature=arm.name, root_bone=names[0], curve=curve.name, model="INTERPOLATION",
                     pose_shape_curve=target.name, pose_frame=1)
    assert res == {"CANCELLED"} and "does not bend" in err


def test_damage_after_bind_is_shown_in_status_and_recovers(limb, capfd):
    arm, curve, names = limb
    assert _bind(armature=arm.name, root_bone=names[0], curve=curve.name)[0] == {"FINISHED"}
    skin = bpy.data.objects["LimbRings.skin"]
    scene = bpy.context.scene
    # renamed bone
    arm.data.bones[names[1]].name = "renamed"
    scene.frame_set(5)
    assert "no bone 'Limb_bone1'" in skin.odeskin.status
    arm.data.bones["renamed"].name = names[1]
    scene.frame_set(6)
    assert not skin.odeskin.status.startswith("Error")
    # curve renamed and deleted: the rig does not need it per frame
    curve.name = "OtherName"
    scene.frame_set(7)
    bpy.data.objects.remove(curve)
    scene.frame_set(8)
    assert not skin.odeskin.status.startswith("Error")
    # Rebuild without curves reports
    bpy.context.view_layer.objects.active = skin
    with pytest.raises(RuntimeError, match="no curve object"):
        bpy.ops.odeskin.rebuild()
    # a bone scaled to zero (Blender itself drops NaN from poses)
    pb = arm.pose.bones[names[1]]
    arm.animation_data_clear()
    pb.scale = (0.0, 0.0, 0.0)
    scene.frame_set(9)
    assert "scaled to zero" in skin.odeskin.status
    pb.scale = (1.0, 1.0, 1.0)
    scene.frame_set(3)
    assert not skin.odeskin.status.startswith("Error")
    # the skin object itself scaled to zero
    skin.scale = (0.0, 0.0, 0.0)
    scene.frame_set(4)
    assert "scaled to zero" in skin.odeskin.status and skin.name in skin.odeskin.status
    skin.scale = (1.0, 1.0, 1.0)
    scene.frame_set(3)
    assert not skin.odeskin.status.startswith("Error")
    # the armature taken out of the scene as Delete does (unlinked, still in the file)
    for coll in list(arm.users_collection):
        coll.objects.unlink(arm)
    scene.frame_set(6)
    assert "is not in the scene" in skin.odeskin.status and arm.name in skin.odeskin.status
    scene.collection.objects.link(arm)  # linked back, it follows again
    scene.frame_set(7)
    assert not skin.odeskin.status.startswith("Error")
    # topology edited by the user
    me = skin.data
    me.vertices.add(3)
    scene.frame_set(4)
    assert "topology was edited" in skin.odeskin.status
    assert bpy.ops.odeskin.rebuild.poll()
    # armature deleted
    bpy.data.objects.remove(arm)
    scene.frame_set(5)
    assert "armature was deleted" in skin.odeskin.status
    # skin deleted: nothing left to do, nothing raised
    bpy.data.objects.remove(skin)
    scene.frame_set(6)
    out = capfd.readouterr()
    assert "Traceback" not in out.err and "Traceback" not in out.out


# ----------------------------------------------------------------------- fuzz
coord = st.one_of(st.floats(-2, 2, allow_nan=False), st.just(float("nan")), st.just(float("inf")))


def well_formed(model, spline_type, n_bones=2, m=6, radius=0.1, reverse=False):
    """A limb that binds: straight bones along z, rings around them (tip to root if `reverse`)."""
    ang = 2 * np.pi * np.arange(m) / m
    zs = np.linspace(0.0, 0.5 * n_bones, 4 * n_bones + 1)
    rings = [np.stack([radius * np.cos(ang), radius * np.sin(ang), np.full(m, z)], axis=1) for z in zs]
    if reverse:
        rings = rings[::-1]
    bones = [(np.array([0.0, 0.0, j * 0.5]), np.array([0.0, 0.0, (j + 1) * 0.5])) for j in range(n_bones)]
    return rings, bones, spline_type, model, "b0"


@st.composite
def malformed(draw):
    """A curve and an armature, often malformed; about one in three well formed (a limb that
    binds), so every force model is reached too."""
    spline_type = draw(st.sampled_from(["POLY", "BEZIER", "NURBS"]))
    model = draw(st.sampled_from(["LINEAR", "INTERPOLATION", "EXTRAPOLATION"]))
    if draw(st.integers(0, 2)) == 0:
        return well_formed(model, spline_type, n_bones=draw(st.integers(2, 3)), m=draw(st.integers(4, 9)),
                           radius=draw(st.floats(0.03, 0.15)), reverse=draw(st.booleans()))
    n_rings = draw(st.integers(0, 7))
    base = draw(st.integers(3, 8))
    rings = []
    for k in range(n_rings):
        m = base if draw(st.booleans()) or k == 0 else draw(st.integers(1, 9))
        ang = 2 * np.pi * np.arange(m) / m
        z = draw(st.sampled_from([k * 0.3, 0.0, k * 0.3]))  # sometimes coincident
        ring = np.stack([0.1 * np.cos(ang), 0.1 * np.sin(ang), np.full(m, z)], axis=1)
        if draw(st.integers(0, 9)) == 0:
            ring[draw(st.integers(0, m - 1)), draw(st.integers(0, 2))] = draw(coord)
        rings.append(ring)
    n_bones = draw(st.integers(1, 4))
    bones = []
    for j in range(n_bones):
        head = np.array([0.0, 0.0, j * 0.5])
        tail = head + np.array([draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.3, 0.3)), draw(st.floats(-0.1, 0.8))])
        bones.append((head, tail))
    root = draw(st.sampled_from(["b0", "b1", "nope"]))
    return rings, bones, spline_type, model, root


@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
@given(case=malformed())
@example(case=well_formed("LINEAR", "BEZIER", reverse=True))
@example(case=well_formed("INTERPOLATION", "NURBS", n_bones=3))
@example(case=well_formed("EXTRAPOLATION", "POLY"))
def test_fuzz_bind_reports_or_works_and_handlers_never_raise(addon, case, capfd):
    rings, bones, spline_type, model, root = case
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    arm = bpy.data.objects.new("A", bpy.data.armatures.new("A"))
    scene.collection.objects.link(arm)
    bpy.context.view_layer.objects.active = arm
    bpy.ops.object.mode_set(mode="EDIT")
    prev = None
    for j, (h, t) in enumerate(bones):
        eb = arm.data.edit_bones.new(f"b{j}")
        eb.head, eb.tail = h, t
        if prev is not None:
            eb.parent = prev
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")  # zero-length bones are dropped here, as in Blender
    curve = _make_curve("C", rings, spline_type)
    # the pose bends the chain's second joint from frame 1 to 4, so a pose shape at frame 4
    # (the rest curves themselves) reaches the interpolation and extrapolation models
    for name, a in (("b0", 0.5), ("b1", 1.0)):
        if name in arm.pose.bones:
            pb = arm.pose.bones[name]
            pb.rotation_mode = "XYZ"
            for f, v in ((1, 0.0), (4, a)):
                pb.rotation_euler = (v, 0.0, 0.0)
                pb.keyframe_insert("rotation_euler", frame=f)
    scene.frame_set(1)
    before = _snapshot(arm, curve)
    kw = dict(armature="A", root_bone=root, curve="C", model=model)
    if model != "LINEAR":
        kw.update(pose_shape_curve="C", pose_frame=4)
    res, err = _bind(**kw)
    assert res in ({"FINISHED"}, {"CANCELLED"})
    if res == {"CANCELLED"}:
        assert "odeskin:" in err, err
    assert _snapshot(arm, curve) == before
    skin = bpy.data.objects.get("C.skin")
    if res == {"FINISHED"}:
        REACHED.add(model)
        assert skin.odeskin.status.startswith("Bound to "), skin.odeskin.status
    for f in (1, 2, 3, 4, 2):
        scene.frame_set(f)
        if res == {"FINISHED"}:  # what binds also evaluates: no per-frame error is hidden
            assert not skin.odeskin.status.startswith("Error"), (f, skin.odeskin.status)
    bpy.context.view_layer.update()
    out = capfd.readouterr()
    assert "Traceback" not in out.err and "Traceback" not in out.out, out.err[-2000:]


REACHED = set()


def test_fuzz_reached_every_force_model():
    """The fuzz above bound rigs of every model (it runs first, in file order)."""
    assert REACHED == {"LINEAR", "INTERPOLATION", "EXTRAPOLATION"}, REACHED


def test_skin_in_edit_mode_is_left_alone(limb, capfd):
    arm, curve, names = limb
    assert _bind(armature=arm.name, root_bone=names[0], curve=curve.name)[0] == {"FINISHED"}
    skin = bpy.data.objects["LimbRings.skin"]
    bpy.context.view_layer.objects.active = skin
    for o in bpy.context.view_layer.objects:
        o.select_set(o == skin)
    at_entry = _mesh_positions(skin.data)
    bpy.ops.object.mode_set(mode="EDIT")
    for f in (3, 6, 9):
        bpy.context.scene.frame_set(f)
        # the mesh under the user's edit is not rewritten behind Edit Mode's back, and the
        # skin does not report the edit as an error
        assert np.array_equal(_mesh_positions(skin.data), at_entry), f
        assert skin.odeskin.status.startswith("Bound"), (f, skin.odeskin.status)
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.scene.frame_set(10)
    assert skin.odeskin.status.startswith("Bound")
    v = scenes.skin_vertices(skin)
    bpy.context.scene.frame_set(1)
    assert np.abs(scenes.skin_vertices(skin) - v).max() > 1e-2  # still live after Edit Mode
    assert "Traceback" not in capfd.readouterr().err


def _mesh_positions(mesh):
    co = np.empty(len(mesh.vertices) * 3, np.float32)
    mesh.vertices.foreach_get("co", co)  # also in Edit Mode (the mesh, not the edit cage)
    return co