"""Settings a user changes after binding: End Caps, Live Update, stiffness, parenting, bakes."""
import bpy
import numpy as np
import pytest

import scenes
from scenes import AUTO_LINEAR
from conftest import MODULE
from odeskin.core import Evaluator, Rig, flexural_rigidity


def _addon_module(name):
    import importlib
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


@pytest.fixture
def limb(scene):
    return scenes.animated_limb(scene, n_rings=13, n_points=12, end_frame=10, angle=1.2)


def _core(arm, curve, names, D, subdivisions=4):
    mw = np.array(arm.matrix_world)
    bones = arm.data.bones
    mats = np.stack([mw @ np.array(bones[n].matrix_local) for n in names])
    heads = np.stack([np.array(bones[n].head_local) for n in names])
    tails = np.stack([np.array(bones[n].tail_local) for n in names])
    rings = scenes.curve_points(curve).reshape(13, 12, 4)[..., :3]
    return Evaluator(Rig(rings, heads, tails, mats, D_bind=D, formulation=AUTO_LINEAR), subdivisions)


def _pose(arm, names):
    ob = arm.evaluated_get(bpy.context.evaluated_depsgraph_get())
    return np.stack([np.array(ob.matrix_world) @ np.array(ob.pose.bones[n].matrix) for n in names])


def test_end_caps_close_the_skin_without_moving_it_or_rebuilding_the_evaluator(limb):
    skin = scenes.bind(*limb)
    live = _addon_module("live")
    n_faces, v = len(skin.data.polygons), scenes.skin_vertices(skin)
    ev = live.evaluator(skin)
    skin.odeskin.use_caps = True
    assert len(skin.data.polygons) == n_faces + 2
    caps = [p for p in skin.data.polygons if p.loop_total == 12]
    assert len(caps) == 2
    assert np.array_equal(scenes.skin_vertices(skin), v)
    assert live.evaluator(skin) is ev  # toggling caps keeps the evaluator
    # the caps face outwards: away from the limb's middle along its axis
    co = scenes.skin_vertices(skin)
    mid = co.mean(axis=0)
    for p in caps:
        c = co[list(p.vertices)].mean(axis=0)
        assert np.dot(np.array(p.normal), c - mid) > 0
    skin.odeskin.use_caps = False
    assert len(skin.data.polygons) == n_faces
    bpy.context.scene.frame_set(7)
    skin.odeskin.use_caps = True
    assert len(skin.data.polygons) == n_faces + 2 and skin.odeskin.status.startswith("Bound")


def test_live_update_off_freezes_the_skin_and_on_resumes_it(limb):
    arm, curve, names = limb
    skin = scenes.bind(*limb)
    scene = bpy.context.scene
    at_1 = scenes.skin_vertices(skin)
    skin.odeskin.live = False
    scene.frame_set(10)
    assert np.array_equal(scenes.skin_vertices(skin), at_1)
    skin.odeskin.live = True  # picks up the current frame at once
    ref = _core(arm, curve, names, flexural_rigidity(1000.0, 0.1, 0.3)).evaluate(_pose(arm, names))
    assert np.abs(scenes.skin_vertices(skin) - ref.reshape(-1, 3)).max() <= 1e-5 * 2.3
    assert np.abs(scenes.skin_vertices(skin) - at_1).max() > 1e-2


@pytest.mark.parametrize("change", [
    dict(youngs_modulus=4000.0),
    dict(thickness=0.2),
    dict(stiffness_mode="DIRECT", rigidity=0.5),
])
def test_stiffness_changed_after_bind_takes_effect(limb, change):
    arm, curve, names = limb
    skin = scenes.bind(*limb)
    s = skin.odeskin
    D_bind = flexural_rigidity(s.youngs_modulus, s.thickness, s.poisson_ratio)
    bpy.context.scene.frame_set(6)
    before = scenes.skin_vertices(skin)
    for k, v in change.items():
        setattr(s, k, v)
    D = s.rigidity if s.stiffness_mode == "DIRECT" else flexural_rigidity(
        s.youngs_modulus, s.thickness, s.poisson_ratio)
    assert D != pytest.approx(D_bind)
    ev = _core(arm, curve, names, D_bind)
    want = ev.evaluate(_pose(arm, names), D=D).reshape(-1, 3)
    got = scenes.skin_vertices(skin)
    assert np.abs(got - want).max() <= 1e-5 * 2.3
    assert np.abs(got - before).max() > 1e-4  # the sculpt changed with D


@pytest.mark.parametrize("name, value", [("crease_room", 0.08), ("thinning", 0.45)])
def test_a_live_elbow_setting_from_bind_or_set_later_changes_the_skin_at_once(limb, name, value):
    """Crease Room (the wider wall moves the crease) and Thinning (the stretched skin draws
    in), bind arguments and live settings: the skin follows the core's skin with that value at
    once, without binding again, and 0 gives the skin it had back."""
    arm, curve, names = limb
    skin = scenes.bind(*limb, **{name: value})
    s = skin.odeskin
    assert getattr(s, name) == pytest.approx(value)
    D_bind = flexural_rigidity(s.youngs_modulus, s.thickness, s.poisson_ratio)
    bpy.context.scene.frame_set(10)
    changed = scenes.skin_vertices(skin)
    ev = _core(arm, curve, names, D_bind)
    pose = _pose(arm, names)
    plain = ev.evaluate(pose).reshape(-1, 3)
    setattr(ev, name, value)
    assert np.abs(changed - ev.evaluate(pose).reshape(-1, 3)).max() <= 1e-5 * 2.3
    assert np.abs(changed - plain).max() > 1e-3
    setattr(s, name, 0.0)
    assert np.abs(scenes.skin_vertices(skin) - plain).max() <= 1e-5 * 2.3


def test_parenting_survives_rebuild(limb):
    arm, curve, names = limb
    skin = scenes.bind(*limb)
    empty = bpy.data.objects.new("Holder", None)
    bpy.context.scene.collection.objects.link(empty)
    empty.location = (0.3, -0.2, 0.1)
    skin.parent = empty
    bpy.context.view_layer.update()
    assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    assert skin.parent == empty
    bpy.context.scene.frame_set(8)
    ref = _core(arm, curve, names, flexural_rigidity(1000.0, 0.1, 0.3)).evaluate(_pose(arm, names))
    assert np.abs(scenes.skin_vertices(skin) - ref.reshape(-1, 3)).max() <= 1e-5 * 2.3


@pytest.mark.parametrize("how", ["rebuild", "resolution"])
def test_rebuild_or_resolution_change_removes_a_bake(limb, how):
    skin = scenes.bind(*limb)
    assert bpy.ops.odeskin.bake(skin=skin.name, frame_start=1, frame_end=4) == {"FINISHED"}
    assert skin.data.shape_keys is not None and len(skin.data.shape_keys.key_blocks) == 5
    skin.odeskin.live = True
    if how == "rebuild":
        assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    else:
        skin.odeskin.subdivisions = 2
    assert scenes.shape_key_names(skin) == ["ODE Skin"]  # the bake's are gone, the live key is new
    assert len(skin.data.vertices) == (12 * (4 if how == "rebuild" else 2) + 1) * 12


def test_scenes_without_rigs_are_untouched(scene, capfd):
    handlers = _addon_module("handlers")
    registry = _addon_module("registry")
    bpy.ops.mesh.primitive_cube_add()
    cube = bpy.context.active_object
    co = np.empty(len(cube.data.vertices) * 3)
    cube.data.vertices.foreach_get("co", co)
    names = sorted(o.name for o in bpy.data.objects)
    meshes = sorted(m.name for m in bpy.data.meshes)
    handlers.stats.update(ms=0.0, calls=0)
    for f in range(1, 5):
        scene.frame_set(f)
    dg = bpy.context.evaluated_depsgraph_get()
    handlers.on_frame_change_post(scene, dg)
    handlers.on_depsgraph_update_post(scene, dg)
    handlers.on_frame_change_post(None, None)
    handlers.on_depsgraph_update_post(scene, None)
    assert handlers.stats["calls"] >= 6  # the handlers ran ...
    assert registry.skins_in(scene) == []  # ... found no skin ...
    after = np.empty_like(co)
    cube.data.vertices.foreach_get("co", after)
    assert np.array_equal(co, after)  # ... and changed nothing
    assert sorted(o.name for o in bpy.data.objects) == names
    assert sorted(m.name for m in bpy.data.meshes) == meshes
    assert not cube.odeskin.is_bound and cube.odeskin.status == ""
    out = capfd.readouterr()
    assert "odeskin" not in out.out and "Traceback" not in out.err


def test_the_skin_stays_on_the_skeleton_the_moment_its_object_or_parent_moves(limb):
    arm, curve, names = limb
    skin = scenes.bind(*limb)
    bpy.context.scene.frame_set(6)
    D = flexural_rigidity(1000.0, 0.1, 0.3)
    want = _core(arm, curve, names, D).evaluate(_pose(arm, names)).reshape(-1, 3)
    assert np.abs(scenes.skin_vertices(skin) - want).max() <= 1e-5 * 2.3
    skin.location = (0.7, -0.3, 0.2)
    skin.rotation_euler = (0.3, 0.0, 0.5)
    bpy.context.view_layer.update()  # no frame change, no pose edit
    assert np.abs(scenes.skin_vertices(skin) - want).max() <= 1e-5 * 2.3
    holder = bpy.data.objects.new("Holder", None)
    bpy.context.scene.collection.objects.link(holder)
    skin.parent = holder
    bpy.context.view_layer.update()
    holder.location = (-1.0, 0.5, 0.0)
    holder.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()
    assert np.abs(scenes.skin_vertices(skin) - want).max() <= 1e-5 * 2.3 * 1.5


@pytest.mark.parametrize("reverse", [False, True])
def test_add_pose_shape_then_rebuild_reproduces_the_sculpt_at_that_pose(scene, reverse):
    """Add Pose Shape at a bent frame, sculpt the curve it makes, Rebuild: the skin passes
    through the sculpted rings at that frame and through the rest rings at rest."""
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=12, end_frame=10, angle=1.2)
    if reverse:  # rings drawn tip to root
        pts = scenes.curve_points(curve).reshape(13, 12, 4)[::-1]
        curve.data.splines.clear()
        for ring in pts:
            scenes.add_spline(curve.data, ring[:, :3])
    rest = scenes.curve_points(curve).reshape(13, 12, 4)[..., :3].copy()
    skin = scenes.bind(arm, curve, names)
    scene.frame_set(10)
    before = scenes.skin_vertices(skin).reshape(-1, 12, 3)[::4]
    res = bpy.ops.odeskin.add_pose_shape(skin=skin.name)
    assert res == {"FINISHED"}
    s = skin.odeskin
    shape = s.pose_shape_curve
    assert shape is not None and s.model == "INTERPOLATION" and s.pose_frame == 10
    got = scenes.curve_points(shape).reshape(13, 12, 4)[..., :3]
    assert np.abs((got[::-1] if reverse else got) - before).max() <= 1e-5 * 2.3
    assert np.array_equal(scenes.curve_points(curve).reshape(13, 12, 4)[..., :3], rest)
    # sculpt: swell the rings around the elbow
    sculpted = got.copy()
    c = sculpted.mean(axis=1, keepdims=True)
    sculpted[5:8] += 0.15 * (sculpted[5:8] - c[5:8])
    shape.data.splines.clear()
    for ring in sculpted:
        scenes.add_spline(shape.data, ring)
    assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}
    scene.frame_set(10)
    v = scenes.skin_vertices(skin).reshape(-1, 12, 3)[::4]
    want = sculpted[::-1] if reverse else sculpted
    assert np.abs(v - want).max() <= 1e-5 * 2.3
    scene.frame_set(1)
    v = scenes.skin_vertices(skin).reshape(-1, 12, 3)[::4]
    assert np.abs(v - (rest[::-1] if reverse else rest)).max() <= 1e-5 * 2.3
    # and it can be undone like every operator (the UI pushes the undo step after it)
    assert "UNDO" in bpy.types.ODESKIN_OT_add_pose_shape.bl_options
    skin_name, shape_name = skin.name, shape.name
    bpy.ops.ed.undo_push(message="before another pose shape")
    n = len(bpy.data.objects)
    assert bpy.ops.odeskin.add_pose_shape(skin=skin.name) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="Add Pose Shape")
    assert len(bpy.data.objects) == n + 1
    bpy.ops.ed.undo()
    assert len(bpy.data.objects) == n
    assert bpy.data.objects[skin_name].odeskin.pose_shape_curve.name == shape_name


def test_add_pose_shape_refuses_a_model_without_one(limb):
    skin = scenes.bind(*limb)
    with pytest.raises(RuntimeError, match="uses no pose shape"):
        bpy.ops.odeskin.add_pose_shape(skin=skin.name, model="LINEAR")


def test_several_poses_from_the_panel_and_from_a_script_are_exact_at_each_pose(scene):
    """Several Poses: Add Pose Shape at two frames (the second is added to the list), sculpt
    both, Rebuild: the skin passes through each sculpt at its frame and moves continuously
    between; a script binding the same curves with more_pose_shapes gives the same skin."""
    arm, curve, names = scenes.make_limb(n_rings=13, n_points=12)
    for f, a in ((1, 0.0), (10, 0.6), (20, 1.2), (30, 1.5)):
        scenes.key_rotation(arm, names[1], f, a)
    scene.frame_start, scene.frame_end = 1, 30
    skin = scenes.bind(arm, curve, names)
    sculpts = {}
    for frame, amount in ((10, 0.10), (20, 0.18)):
        scene.frame_set(frame)
        assert bpy.ops.odeskin.add_pose_shape(skin=skin.name, model="SEVERAL_POSES") == {"FINISHED"}
        s = skin.odeskin
        shape = s.pose_shape_curve if frame == 10 else s.more_pose_shapes[-1].curve
        got = scenes.curve_points(shape).reshape(13, 12, 4)[..., :3]
        c = got.mean(axis=1, keepdims=True)
        got[5:8] += amount * (got[5:8] - c[5:8])
        shape.data.splines.clear()
        for ring in got:
            scenes.add_spline(shape.data, ring)
        sculpts[frame] = got
    s = skin.odeskin
    assert s.model == "SEVERAL_POSES" and s.pose_frame == 10
    assert [(i.curve.name, i.frame) for i in s.more_pose_shapes] == [(shape.name, 20)]
    assert bpy.ops.odeskin.rebuild(skin=skin.name) == {"FINISHED"}, s.status
    for frame, want in sculpts.items():
        scene.frame_set(frame)
        assert np.abs(scenes.skin_vertices(skin).reshape(-1, 12, 3)[::4] - want).max() <= 1e-5 * 2.3
    frames = []
    for f in range(1, 31):
        scene.frame_set(f)
        frames.append(scenes.skin_vertices(skin))
    steps = np.abs(np.diff(np.stack(frames), axis=0)).max(axis=(1, 2))
    assert steps.max() <= 4 * np.median(steps)
    # the same from a script
    first = s.pose_shape_curve.name
    other = scenes.bind(arm, curve, names, model="SEVERAL_POSES", pose_shape_curve=first, pose_frame=10,
                        more_pose_shapes=f"{shape.name}:20", skin="Script")
    for f in (5, 15, 25, 30):
        scene.frame_set(f)
        assert np.abs(scenes.skin_vertices(other) - scenes.skin_vertices(skin)).max() <= 1e-6
    # a later pose can be taken off the list again
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.remove_pose_shape(index=0) == {"FINISHED"} and len(s.more_pose_shapes) == 0


class _Layout:
    """A stand-in for bpy's UILayout that checks every property the panel draws exists."""

    def __init__(self, log):
        self.log = log

    def _sub(self, *a, **k):
        return _Layout(self.log)

    column = row = box = _sub

    def prop(self, data, name, **k):
        getattr(data, name)  # raises for a setting that does not exist
        self.log.append(name)

    def prop_search(self, data, name, search_data, search_name, **k):
        getattr(data, name)
        getattr(search_data, search_name)
        self.log.append(name)

    def operator(self, idname, **k):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.log.append(idname)
        return type("Props", (), {})()

    def label(self, **k):
        self.log.append("label")

    def separator(self, **k):
        pass


@pytest.mark.parametrize("model", ["LINEAR", "INTERPOLATION", "EXTRAPOLATION", "SEVERAL_POSES"])
def test_the_panel_draws_every_setting_it_names(scene, model):
    ui = _addon_module("ui")
    arm, curve, names = scenes.make_limb(n_rings=13, n_points=12)
    tpl = scene.odeskin
    tpl.armature, tpl.curve, tpl.root_bone, tpl.model = arm, curve, names[0], model
    tpl.more_pose_shapes.add().frame = 5
    for s, bound in ((tpl, False),):
        log = []
        ui._settings_ui(_Layout(log), s, bound)
        assert "curve" in log and "odeskin.rings_from_mesh" in log and "tip_bone" in log
        if model == "SEVERAL_POSES":
            assert "odeskin.remove_pose_shape" in log and "frame" in log
    tpl.model = "LINEAR"
    skin = scenes.bind(arm, curve, names)
    skin.odeskin.model = model  # as a bound skin about to be rebuilt with another model
    log = []
    ui._settings_ui(_Layout(log), skin.odeskin, True)
    assert "curve" in log and "odeskin.rings_from_mesh" not in log


def test_stiffness_presets_set_the_material_and_scale_what_the_forces_hold_by_one_over_D(scene):
    """A preset sets E, h and nu (D = E h^3 / (12 (1 - nu^2))); the skin is affine in 1 / D, so
    what the forces hold (bulges, creases) grows by D at bind / D: skins at three stiffnesses lie
    on one line in 1 / D."""
    props = _addon_module("props")
    arm, curve, names = scenes.animated_limb(scene, n_rings=13, n_points=12, end_frame=10, angle=1.2)
    skin = scenes.bind(arm, curve, names)
    scene.frame_set(6)
    D_bind = flexural_rigidity(skin.odeskin.youngs_modulus, skin.odeskin.thickness, skin.odeskin.poisson_ratio)
    skins, Ds = [scenes.skin_vertices(skin)], [D_bind]
    bpy.context.view_layer.objects.active = skin
    for key in ("SOFT_FLESH", "SKIN_OVER_BONE", "RUBBER"):
        assert bpy.ops.odeskin.stiffness_preset(preset=key) == {"FINISHED"}
        _, _, E, h, nu = props.STIFFNESS_PRESETS[key]
        s = skin.odeskin
        assert (s.stiffness_mode, s.youngs_modulus, s.thickness) == ("MATERIAL", pytest.approx(E), pytest.approx(h))
        assert s.poisson_ratio == pytest.approx(nu)
        scene.frame_set(6)
        skins.append(scenes.skin_vertices(skin))
        Ds.append(flexural_rigidity(E, h, nu))
    inv = 1.0 / np.array(Ds)
    base, step = skins[0], skins[1] - skins[0]
    assert np.abs(step).max() > 1e-3  # a softer skin shows its forces more
    for X, k in zip(skins[2:], inv[2:]):
        t = (k - inv[0]) / (inv[1] - inv[0])
        assert np.abs(X - (base + t * step)).max() <= 1e-4 * np.abs(step).max() + 1e-6
    # the presets span soft to taut: D from the least to the most
    order = sorted(props.STIFFNESS_PRESETS, key=lambda k: flexural_rigidity(*props.STIFFNESS_PRESETS[k][2:]))
    assert order == ["SOFT_FLESH", "RUBBER", "SKIN_OVER_BONE"]
