"""A character mesh with an armature and weights (the MakeHuman body): rings from the mesh,
chains from a root and a tip bone, and binding them."""
import bpy
import numpy as np
import pytest
from mathutils.bvhtree import BVHTree

import character
import scenes
from conftest import MODULE, ROOT
from tests.kit import makehuman as mh, metrics


def _addon_module(name):
    import importlib
    return importlib.import_module(f"{MODULE}.odeskin.{name}")


@pytest.fixture
def human(scene):
    ob, arm = character.build(scene)
    return ob, arm


def _rest_coords(ob):
    co = np.empty(len(ob.data.vertices) * 3)
    ob.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def _weighted_copy(name, verts, faces):
    """A mesh object of these faces with the MakeHuman arm's weights as vertex groups."""
    body = mh.load()
    me = bpy.data.meshes.new(name)
    me.from_pydata(np.asarray(verts).tolist(), [], faces)
    ob = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(ob)
    for bone in mh.ARM:
        vg = ob.vertex_groups.new(name=bone)
        idx, val = body.weights[bone]
        for v in np.unique(val):
            vg.add(idx[val == v].tolist(), float(v), "REPLACE")
    return ob


def _curve_rings(curve):
    return np.array([[tuple(p.co)[:3] for p in sp.points] for sp in curve.data.splines])


def test_chain_from_a_root_and_a_tip_bone(human):
    adapter, InputError = _addon_module("adapter"), _addon_module("errors").InputError

    _, arm = human
    assert adapter.bone_chain(arm, "upperarm01.L", tip="lowerarm02.L") == mh.ARM
    assert adapter.bone_chain(arm, "upperleg01.L", tip="lowerleg02.L") == mh.LEG
    with pytest.raises(InputError, match="not below"):
        adapter.bone_chain(arm, "upperleg01.L", tip="lowerarm02.L")
    with pytest.raises(InputError, match="no bone 'elbow'"):
        adapter.bone_chain(arm, "upperarm01.L", tip="elbow")


def test_rings_from_the_arm_lie_on_the_body_and_bind(human):
    ob, arm = human
    scene = bpy.context.scene
    before = _rest_coords(ob)
    groups = len(ob.vertex_groups)
    kw = dict(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L", tip_bone="lowerarm02.L",
              rings=20, points=24)
    # undo takes the rings away and leaves the body
    bpy.ops.ed.undo_push(message="before")
    assert bpy.ops.odeskin.rings_from_mesh(**kw) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="after")
    bpy.ops.ed.undo()
    assert "Human.rings" not in bpy.data.objects and "Human" in bpy.data.objects
    ob, arm, scene = bpy.data.objects["Human"], bpy.data.objects["HumanRig"], bpy.context.scene
    res = bpy.ops.odeskin.rings_from_mesh(**kw)
    assert res == {"FINISHED"}
    curve = scene.odeskin.curve
    assert curve is not None and curve.type == "CURVE"
    assert [len(sp.points) for sp in curve.data.splines] == [24] * 20
    assert all(sp.use_cyclic_u and sp.type == "POLY" for sp in curve.data.splines)
    assert "stopped at" in scene.odeskin.status and "runs out" in scene.odeskin.status
    # every ring point on the body's surface (a BVH of the mesh as Blender triangulates it)
    ob.data.calc_loop_triangles()
    tree = BVHTree.FromPolygons([tuple(v) for v in before], [tuple(t.vertices) for t in ob.data.loop_triangles])
    rings = _curve_rings(curve)
    gap = max(tree.find_nearest(tuple(p))[3] for p in rings.reshape(-1, 3))
    assert gap < 1e-5
    # the mesh is untouched
    assert np.array_equal(_rest_coords(ob), before) and len(ob.vertex_groups) == groups
    # the panel is set for Bind: bind and bend the elbow
    assert (scene.odeskin.root_bone, scene.odeskin.tip_bone) == ("upperarm01.L", "lowerarm02.L")
    assert bpy.ops.odeskin.bind() == {"FINISHED"}
    skin = bpy.data.objects[curve.name + ".skin"]
    assert skin.odeskin.status.startswith("Bound to 4 bones")
    pb = arm.pose.bones["lowerarm01.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (np.radians(60.0), 0.0, 0.0)
    bpy.context.view_layer.update()
    scene.frame_set(scene.frame_current)
    X = scenes.skin_vertices(skin)
    assert np.all(np.isfinite(X))
    # the forearm's skin went with the forearm bone: its far end is within the arm's radius of
    # the posed wrist
    wrist = np.array(arm.matrix_world @ arm.pose.bones["lowerarm02.L"].tail)
    ring = X.reshape(-1, 24, 3)[-1]
    radius = np.linalg.norm(rings[-1] - rings[-1].mean(axis=0), axis=1).mean()
    assert np.linalg.norm(ring.mean(axis=0) - wrist) < 3 * radius


def test_rings_from_a_mesh_without_weights_or_a_bad_chain_are_refused(human):
    ob, arm = human
    scene = bpy.context.scene
    body = mh.load()
    me = bpy.data.meshes.new("Plain")
    me.from_pydata(body.verts.tolist(), [], body.quads.tolist())
    plain = bpy.data.objects.new("Plain", me)  # the same body without weights
    scene.collection.objects.link(plain)
    n = len(bpy.data.objects)
    kw = dict(armature=arm.name, root_bone="upperarm01.L")
    for args, msg in ((dict(mesh="Plain", tip_bone="lowerarm02.L"), "no vertex groups named after the bones"),
                      (dict(mesh=ob.name, tip_bone="upperleg01.L"), "not below"),
                      (dict(mesh=ob.name, tip_bone="lowerarm02.L", vertex_group="nothing"),
                       "no vertex group 'nothing'"),
                      (dict(mesh="Gone", tip_bone="lowerarm02.L"), "no object named 'Gone'")):
        with pytest.raises(RuntimeError, match=msg):
            bpy.ops.odeskin.rings_from_mesh(**kw, **args)
        assert msg in scene.odeskin.status  # the panel says it too
    assert len(bpy.data.objects) == n  # nothing made


def _evaluated(ob):
    dg = bpy.context.evaluated_depsgraph_get()
    me = ob.evaluated_get(dg).to_mesh()
    co = np.empty(len(me.vertices) * 3)
    me.vertices.foreach_get("co", co)
    ob.evaluated_get(dg).to_mesh_clear()
    return co.reshape(-1, 3)


@pytest.fixture
def driven_arm(human):
    ob, arm = human
    scene = bpy.context.scene
    assert bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L",
                                           tip_bone="lowerarm02.L", rings=24, points=32) == {"FINISHED"}
    assert bpy.ops.odeskin.bind(subdivisions=3) == {"FINISHED"}
    skin = bpy.data.objects["Human.rings.skin"]
    assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name) == {"FINISHED"}
    return ob, arm, skin, scene


def test_the_character_mesh_follows_the_skin_inside_the_limb_and_its_armature_elsewhere(driven_arm):
    ob, arm, skin, scene = driven_arm
    rest = _rest_coords(ob)
    mod = ob.modifiers[f"ODE Skin {skin.name}"]
    assert mod.type == "SURFACE_DEFORM" and mod.is_bound
    assert [m.type for m in ob.modifiers] == ["ARMATURE", "SURFACE_DEFORM"]
    assert skin.hide_get() and skin.hide_render
    w = np.zeros(len(rest))
    vg = ob.vertex_groups[mod.vertex_group]
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group == vg.index:
                w[v.index] = g.weight
    inside, outside = w > 0.999, w == 0.0
    assert inside.sum() > 200 and outside.sum() > 10000
    # the crease keeps room for the mesh's faces: the median length of its edges on the limb
    mwo = np.array(ob.matrix_world)[:3, :3]
    e = np.array([tuple(ed.vertices) for ed in ob.data.edges])
    on = e[(w[e[:, 0]] > 0.5) & (w[e[:, 1]] > 0.5)]
    room = np.median(np.linalg.norm((rest[on[:, 0]] - rest[on[:, 1]]) @ mwo.T, axis=1))
    assert 0.005 < room and skin.odeskin.crease_room == pytest.approx(room, rel=1e-5)
    # at rest the mesh is as modelled
    scene.frame_set(scene.frame_current)
    height = np.ptp(rest[:, 2])
    assert np.abs(_evaluated(ob) - rest).max() <= 1e-5 * height
    # bend the elbow: inside the limb the mesh lies on the skin, elsewhere it is its armature's
    pb = arm.pose.bones["lowerarm01.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (np.radians(90.0), 0.0, 0.0)
    bpy.context.view_layer.update()
    scene.frame_set(scene.frame_current)
    driven = _evaluated(ob)
    mod.show_viewport = False
    lbs = _evaluated(ob)
    mod.show_viewport = True
    assert np.abs(driven[outside] - lbs[outside]).max() < 1e-6
    assert np.abs(driven[inside] - lbs[inside]).max() > 0.005  # the skin differs from linear blending
    dg = bpy.context.evaluated_depsgraph_get()
    tree = BVHTree.FromObject(skin, dg)
    mwi = np.linalg.inv(np.array(ob.matrix_world)) @ np.array(skin.matrix_world)
    inv = np.linalg.inv(mwi)
    gap = [tree.find_nearest(tuple(inv[:3, :3] @ p + inv[:3, 3]))[3] for p in driven[inside][::5]]
    assert np.percentile(gap, 95) < 0.004  # the limb's vertices ride on the skin (rings 4 cm round)
    # no seam: where the mesh blends from the skin to its armature no edge stretches or
    # shrinks much
    e = np.array([tuple(ed.vertices) for ed in ob.data.edges])
    L0 = np.linalg.norm(rest[e[:, 0]] - rest[e[:, 1]], axis=1)
    ratio = np.linalg.norm(driven[e[:, 0]] - driven[e[:, 1]], axis=1) / L0
    ratio_lbs = np.linalg.norm(lbs[e[:, 0]] - lbs[e[:, 1]], axis=1) / L0
    fade = (w > 0) & (w < 1)
    fe = fade[e[:, 0]] | fade[e[:, 1]]
    # (measured: the blend zone's edges 0.90-1.03 of their rest length, the Armature
    # modifier's there 0.88-1.15; the crease inside the elbow 0.09 at the least, LBS 0.16)
    assert np.abs(ratio[fe] - 1).max() <= np.abs(ratio_lbs[fe] - 1).max() + 0.05
    assert ratio.min() > 0.05 and ratio.max() <= ratio_lbs.max()
    # the mesh data itself is untouched, and Unbind removes what drives it
    assert np.array_equal(_rest_coords(ob), rest) and len(ob.data.uv_layers) == 1
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.unbind() == {"FINISHED"}
    assert [m.type for m in ob.modifiers] == ["ARMATURE"] and mod_name_gone(ob)


def mod_name_gone(ob):
    return not any(g.name.startswith("ODE Skin ") for g in ob.vertex_groups)


@pytest.mark.parametrize("chain", ["arm", "index finger"])
def test_rings_from_the_mesh_are_closed_untwisted_and_keep_the_sections_area(human, chain):
    from odeskin.core import slicing

    ob, arm = human
    names = {"arm": mh.ARM, "index finger": mh.FINGERS[1]}[chain]
    M = 32
    assert bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone=names[0],
                                           tip_bone=names[-1], rings=16, points=M) == {"FINISHED"}
    curve = bpy.context.scene.odeskin.curve
    assert all(sp.use_cyclic_u and len(sp.points) == M for sp in curve.data.splines)
    R = _curve_rings(curve)
    c = R.mean(axis=1)
    t = np.gradient(c, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    start = R[:, 0] - c
    start -= np.einsum("ki,ki->k", start, t)[:, None] * t
    start /= np.linalg.norm(start, axis=1, keepdims=True)
    twist = np.degrees(np.arccos(np.clip(np.einsum("ki,ki->k", start[:-1], start[1:]), -1, 1)))
    assert twist.max() <= 10.0, twist
    # each ring's area against the mesh's own cross-section in the ring's plane
    body = mh.load()
    T = body.triangles(body.chain_weight(names) >= 0.5)
    for ring in R:
        centre = ring.mean(axis=0)
        n = np.cross(ring[M // 4] - ring[0], ring[M // 2] - ring[0])
        n /= np.linalg.norm(n)
        sec = slicing.section(body.verts, T, centre, n, reach=np.ptp(ring, axis=0).max())
        assert sec.loop is not None

        def area(P):
            q = P - P.mean(axis=0)
            return 0.5 * np.linalg.norm(np.cross(q, np.roll(q, -1, axis=0)).sum(axis=0))
        assert abs(area(ring) / area(sec.loop) - 1) <= 0.03


def test_human_sample_reopens_in_a_fresh_process_scrubs_identically_renders_and_bakes(addon, tmp_path):
    from conftest import ROOT, run_fresh

    path = ROOT / "sample_blends" / "human.blend"
    script = (
        "import numpy as np\n"
        "bpy.ops.wm.open_mainfile(filepath=ARGS[0])\n"
        "sc = bpy.context.scene\n"
        "res = {}\n"
        "for f in (1, 12, 24):\n"
        "    sc.frame_set(f)\n"
        "    dg = bpy.context.evaluated_depsgraph_get()\n"
        "    me = bpy.data.objects['Human'].evaluated_get(dg).to_mesh()\n"
        "    co = np.empty(len(me.vertices) * 3); me.vertices.foreach_get('co', co)\n"
        "    res[str(f)] = co.tolist()\n"
        "print(json.dumps(res))\n")
    a = run_fresh(script, path)
    b = run_fresh(script, path)
    for f in ("1", "12", "24"):
        assert np.abs(np.array(a[f]) - np.array(b[f])).max() <= 1e-6
    assert np.abs(np.array(a["24"]) - np.array(a["1"])).max() > 0.1  # it moves
    bpy.ops.wm.open_mainfile(filepath=str(path))
    scene = bpy.context.scene
    scene.render.resolution_x = scene.render.resolution_y = 64
    for f in (1, 24):
        scene.frame_set(f)
        scene.render.filepath = str(tmp_path / f"human_{f}.png")
        bpy.ops.render.render(write_still=True)
        assert (tmp_path / f"human_{f}.png").exists()
    skin = bpy.data.objects["Human.Arm.rings.skin"]
    bpy.context.view_layer.objects.active = skin
    with pytest.raises(RuntimeError, match="is compiled"):  # the sample ships compiled
        bpy.ops.odeskin.bake(frame_start=1, frame_end=3)
    skin.odeskin.playback = "LIVE"
    assert bpy.ops.odeskin.bake(frame_start=1, frame_end=3) == {"FINISHED"}
    assert len(skin.data.shape_keys.key_blocks) >= 3


def test_rings_from_a_chain_that_leaves_the_mesh_or_a_torn_limb_are_refused(human):
    ob, arm = human
    scene = bpy.context.scene
    before = _rest_coords(ob)
    # a chain whose bones are not in the mesh: the body moved away from its armature
    ob.parent = None
    ob.location = (3.0, 0.0, 0.0)
    bpy.context.view_layer.update()
    with pytest.raises(RuntimeError, match="no plane across the chain"):
        bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L",
                                        tip_bone="lowerarm02.L")
    ob.location = (0.0, 0.0, 0.0)
    # a torn limb: the forearm's faces cut away along its middle (a hole the sections run into)
    body = mh.load()
    w = body.chain_weight(mh.ARM)
    keep = np.ones(len(body.quads), bool)
    P = body.verts[body.quads].mean(axis=1)
    h, t = body.heads_tails(["lowerarm01.L"])
    d = (t[0] - h[0]) / np.linalg.norm(t[0] - h[0])
    mid = (h[0] + t[0]) / 2
    keep &= ~((np.abs((P - mid) @ d) < 0.02) & (w[body.quads].min(axis=1) > 0.5) & ((P - mid) @ np.array([0, 0, 1.0]) > 0))
    _weighted_copy("Torn", body.verts, body.quads[keep].tolist())
    assert bpy.ops.odeskin.rings_from_mesh(mesh="Torn", armature=arm.name, root_bone="upperarm01.L",
                                           tip_bone="lowerarm02.L") == {"FINISHED"}
    status = scene.odeskin.status
    assert "runs out" in status  # it stops at the hole and says so
    rings = _curve_rings(scene.odeskin.curve)
    assert np.all(((rings - mid) @ d) > 0.0)  # every ring is beyond the hole, towards the tip
    assert np.array_equal(_rest_coords(ob), before)


def test_rings_from_a_non_manifold_limb_say_so(human):
    ob, arm = human
    scene = bpy.context.scene
    body = mh.load()
    # a fin on the forearm: one more face on an edge along the arm, which then has three faces
    h, t = body.heads_tails(["lowerarm01.L"])
    d = (t[0] - h[0]) / np.linalg.norm(t[0] - h[0])
    mid = (h[0] + t[0]) / 2
    q = body.quads
    P = body.verts[q].mean(axis=1)
    k = int(np.argmin(np.linalg.norm(P - mid, axis=1)))
    pairs = [(q[k][i], q[k][(i + 1) % 4]) for i in range(4)]
    a, b = max(pairs, key=lambda e: abs((body.verts[e[1]] - body.verts[e[0]]) @ d))
    V = np.vstack([body.verts, (body.verts[a] + body.verts[b]) / 2 + 0.04 * np.array([0.0, 0.0, 1.0])])
    fin = _weighted_copy("Fin", V, body.quads.tolist() + [[int(a), int(b), len(V) - 1]])
    fin.vertex_groups["lowerarm01.L"].add([len(V) - 1], 1.0, "REPLACE")
    before = _rest_coords(fin)
    try:
        res = bpy.ops.odeskin.rings_from_mesh(mesh="Fin", armature=arm.name, root_bone="upperarm01.L",
                                              tip_bone="lowerarm02.L")
    except RuntimeError as e:
        res = {"CANCELLED"}
        assert "not manifold" in str(e)
    assert "not manifold" in scene.odeskin.status
    if res == {"FINISHED"}:  # it stopped at the fin: every ring is beyond it, towards the tip
        assert np.all(((_curve_rings(scene.odeskin.curve) - mid) @ d) > 0.0)
    assert np.array_equal(_rest_coords(fin), before)


def _human_at_rest():
    """The human sample opened, its animation off and every bone at rest: (scene, body, rig)."""
    from conftest import ROOT
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    arm = bpy.data.objects["HumanRig"]
    if arm.animation_data:
        arm.animation_data.action = None
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
    return bpy.context.scene, bpy.data.objects["Human"], arm


def _limb_faces(chain):
    """The body's triangles that the chain's weights move (any corner above 0.05)."""
    tris = mh.load().triangles()
    w = mh.load().chain_weight(chain)
    return [tuple(t) for t in tris[(w[tris] > 0.05).any(axis=1)]]


def _flex(arm, parent, child, joint, degrees):
    """Bend an elbow or a knee of the MakeHuman rig to `degrees` between its bones.  The elbow
    bends forward about the cross product of its bones; the knee, nearly straight at rest (and
    bent a few degrees out of the plane it bends in), backwards about the thigh crossed with
    the body's front-to-back axis, by the turn that leaves it at the angle."""
    from mathutils import Quaternion, Vector
    bones = arm.data.bones
    up = (bones[parent].tail_local - bones[parent].head_local).normalized()
    fore = (bones[child].tail_local - bones[child].head_local).normalized()
    axis = up.cross(fore).normalized() if joint == "elbow" else -up.cross(Vector((0.0, 1.0, 0.0))).normalized()
    R = (arm.matrix_world.to_3x3() @ bones[child].matrix_local.to_3x3()).normalized()
    pb = arm.pose.bones[child]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = Quaternion(
        (R.inverted() @ axis).normalized(), np.radians(mh.turn_to_angle(up, fore, axis, degrees)))
    bpy.context.view_layer.update()


@pytest.mark.parametrize("joint, degrees, playback", [
    ("elbow", 120.0, "COMPILED"), ("knee", 110.0, "COMPILED"), ("elbow", 150.0, "LIVE")])
def test_the_human_samples_bent_elbow_and_knee_keep_their_creases_clear(addon, joint, degrees, playback):
    """The MakeHuman body as the human sample drives it, the left elbow bent to 120 degrees
    from straight or the left knee to 110 (as shipped, compiled), or the elbow to 150 (live:
    past the range the sample was compiled for): no two faces of the limb cross (the Armature
    modifier alone, with the MakeHuman weights, crosses 44, 28 and 72 pairs there; at 150 the
    elbow's pressure once fell short of its volume and crossed 2), and the limb's bones keep
    at least half their rest distance from the surface.  Bent so far, the arm keeps its
    volume: the whole body changes by less than 5 % of the arm skin's rest volume (it lost
    16 %, then 12 % while the flesh pressed on the wall beyond the elbow's patch was not all
    given back)."""
    chain, parent, child = {"elbow": (mh.ARM, "upperarm02.L", "lowerarm01.L"),
                            "knee": (mh.LEG, "upperleg02.L", "lowerleg01.L")}[joint]
    scene, body, arm = _human_at_rest()
    if playback == "LIVE":
        compiled = _addon_module("compiled")
        for o in bpy.data.objects:
            if o.type == "MESH" and o.odeskin.is_bound:
                compiled.uncompile(o)
    faces = _limb_faces(chain)

    def surface():
        bpy.context.view_layer.update()
        scene.frame_set(1)
        V = _world(body, _evaluated(body))
        return BVHTree.FromPolygons([tuple(v) for v in V], faces, all_triangles=True)

    def clearance(tree):
        mw = arm.matrix_world
        return min(tree.find_nearest(mw @ arm.pose.bones[n].head.lerp(arm.pose.bones[n].tail, s))[3]
                   for n in chain for s in np.linspace(0.0, 1.0, 21))

    tris = mh.load().triangles()

    def volume():
        P = _world(body, _evaluated(body))[tris]
        return abs(np.einsum("ij,ij->i", P[:, 0], np.cross(P[:, 1], P[:, 2])).sum()) / 6.0

    rest, v0 = clearance(surface()), volume()
    _flex(arm, parent, child, joint, degrees)
    tree = surface()
    pu, pf = arm.pose.bones[parent], arm.pose.bones[child]
    assert abs(np.degrees((pu.tail - pu.head).angle(pf.tail - pf.head)) - degrees) < 0.5
    crossing = sum(1 for i, j in tree.overlap(tree) if i < j and not set(faces[i]) & set(faces[j]))
    assert crossing == 0
    assert clearance(tree) >= 0.5 * rest
    if degrees >= 150.0:
        skin = bpy.data.objects["Human.Arm.rings.skin"]
        limb = metrics.closed_volume(_addon_module("live").evaluator(skin).rig.rest_rings)
        assert abs(volume() - v0) <= 0.05 * limb, (volume() - v0) / limb


@pytest.mark.parametrize("joint, degrees", [("knee", 120.0), ("elbow", 150.0)])
def test_the_human_samples_ring_skins_bent_far_do_not_cross(addon, joint, degrees):
    """The default Elbow bound on the human sample's own rings (Resolution 2), the left knee
    bent to 120 degrees between its bones or the left elbow to 150: no two faces of the skin
    cross.  The leg's chain has a twist joint inside the thigh whose contact reaches the
    knee's rows; its keep-out once pushed them across the knee's wall (6 pairs at the knee,
    2 at the elbow)."""
    curve, parent, child = {"knee": ("Human.Leg.rings", "upperleg02.L", "lowerleg01.L"),
                            "elbow": ("Human.Arm.rings", "upperarm02.L", "lowerarm01.L")}[joint]
    scene, body, arm = _human_at_rest()
    names = bpy.data.objects[curve + ".skin"].odeskin.bound_chain.split("\n")
    assert bpy.ops.odeskin.bind(armature=arm.name, bones=",".join(names), curve=curve, skin="Probe",
                                subdivisions=2, model="LINEAR", formulation="ELBOW") == {"FINISHED"}
    skin = bpy.data.objects["Probe"]
    tri = [f for q in (tuple(p.vertices) for p in skin.data.polygons) for f in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]
    _flex(arm, parent, child, joint, degrees)
    tree = BVHTree.FromPolygons([tuple(v) for v in _evaluated(skin)], tri, all_triangles=True)
    assert sum(1 for i, j in tree.overlap(tree) if i < j and not set(tri[i]) & set(tri[j])) == 0


def test_the_sliced_arm_bent_90_to_142_degrees_keeps_its_crease_clear():
    """The default Elbow on the MakeHuman arm as Rings from Mesh slices it (24 rings of 32
    points, resolution 3), the elbow bent from 90 to 142 degrees between its bones: the skin
    squeezed against the crease's wall is kept in order along the wall and slides on it as a
    membrane, so its lines do not loop back over each other there: no two faces cross at any
    of these angles (without the membrane, 3 pairs at 94-98 degrees, beside the crease)."""
    from odeskin.core import grid as skin_grid
    ev, elbow = mh.sliced_arm()
    loops, _, _ = skin_grid.topology(ev.n_rows, 32, False, False)
    q = loops.reshape(-1, 4)
    tris = np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]]).tolist()
    worst = 0
    for deg in range(90, 143, 4):
        X = ev.evaluate(elbow(deg)).reshape(-1, 3)
        tree = BVHTree.FromPolygons([tuple(p) for p in X], tris, all_triangles=True)
        worst = max(worst, sum(1 for i, j in tree.overlap(tree) if i < j and not set(tris[i]) & set(tris[j])))
    assert worst == 0


@pytest.mark.parametrize("subdivisions", [2, 4])
@pytest.mark.parametrize("joint", ["elbow", "knee"])
def test_the_readmes_script_on_the_right_arm_and_leg_gives_skins_that_do_not_cross(addon, joint, subdivisions):
    """The README's "Skin a character's arm" as a script, on limbs no sample was tuned on (the
    MakeHuman body's right arm and right leg, with Rings from Mesh's own ring count), at
    Resolution 2 and 4: bent to 90 and 120 degrees between the bones, no two faces of the
    hidden skin cross, nor two of the body's faces that the chain moves."""
    chain = [n.replace(".L", ".R") for n in (mh.ARM if joint == "elbow" else mh.LEG)]
    scene, body, arm = _human_at_rest()
    assert bpy.ops.odeskin.rings_from_mesh(mesh="Human", armature="HumanRig", root_bone=chain[0],
                                           tip_bone=chain[-1]) == {"FINISHED"}
    assert bpy.ops.odeskin.bind(subdivisions=subdivisions) == {"FINISHED"}
    skin = bpy.data.objects[scene.odeskin.curve.name + ".skin"]
    assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh="Human") == {"FINISHED"}
    faces = _limb_faces(chain)
    skin_faces = [tuple(p.vertices) for p in skin.data.polygons]
    skin_faces = [f for q in skin_faces for f in ((q[0], q[1], q[2]), (q[0], q[2], q[3]))]

    def crossing(ob, tri):
        scene.frame_set(1)
        tree = BVHTree.FromPolygons([tuple(v) for v in _evaluated(ob)], tri, all_triangles=True)
        return sum(1 for i, j in tree.overlap(tree) if i < j and not set(tri[i]) & set(tri[j]))

    for degrees in (90.0, 120.0):
        _flex(arm, chain[1], chain[2], joint, degrees)
        assert (crossing(skin, skin_faces), crossing(body, faces)) == (0, 0), degrees


def _drive_arm(ob, arm, scene, bend=None, crease_room=None):
    """Rings from the arm, bound and driving the body; the elbow bent `bend` degrees before
    Drive Mesh when given.  Returns the skin."""
    assert bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L",
                                           tip_bone="lowerarm02.L", rings=24, points=32) == {"FINISHED"}
    assert bpy.ops.odeskin.bind(subdivisions=3) == {"FINISHED"}
    skin = bpy.data.objects["Human.rings.skin"]
    if crease_room is not None:
        skin.odeskin.crease_room = crease_room
    if bend is not None:
        _bend_elbow(arm, bend)
    assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name) == {"FINISHED"}
    return skin


def _bend_elbow(arm, deg):
    pb = arm.pose.bones["lowerarm01.L"]
    pb.rotation_mode = "XYZ"
    pb.rotation_euler = (np.radians(deg), 0.0, 0.0)
    bpy.context.view_layer.update()
    bpy.context.scene.frame_set(bpy.context.scene.frame_current)


def _world(ob, co):
    mw = np.array(ob.matrix_world)
    return co @ mw[:3, :3].T + mw[:3, 3]


def test_a_turned_and_scaled_character_is_driven_as_the_same_character_moved(addon):
    """A rig turned 30 degrees, scaled 1.5 and moved (the body is its child) gives the same
    driven body, moved likewise, as the rig left where it was: Rings from Mesh, the skin, its
    crease room and the Surface Deform all work in the world, whatever the objects' transforms."""
    from mathutils import Matrix
    bodies = []
    for T in (Matrix.Identity(4),
              Matrix.Translation((0.3, -0.2, 0.1)) @ Matrix.Rotation(np.radians(30.0), 4, "Z")
              @ Matrix.Scale(1.5, 4)):
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        ob, arm = character.build(scene)
        arm.matrix_world = T
        bpy.context.view_layer.update()
        skin = _drive_arm(ob, arm, scene)
        rest = _world(ob, _rest_coords(ob))
        height = np.ptp(rest[:, 2])
        scene.frame_set(scene.frame_current)
        assert np.abs(_world(ob, _evaluated(ob)) - rest).max() <= 1e-5 * height  # at rest, as modelled
        _bend_elbow(arm, 90.0)
        Tn = np.array(T)
        back = (_world(ob, _evaluated(ob)) - Tn[:3, 3]) @ np.linalg.inv(Tn[:3, :3]).T
        rest_back = (rest - Tn[:3, 3]) @ np.linalg.inv(Tn[:3, :3]).T
        bodies.append((back, skin.odeskin.crease_room / np.cbrt(np.linalg.det(Tn[:3, :3])), height, rest_back))
    (a, room_a, h, rest_a), (b, room_b, _, rest_b) = bodies
    assert np.abs(rest_a - rest_b).max() <= 1e-6 * h
    assert room_b == pytest.approx(room_a, rel=1e-5)  # the room is a world length: scaled with the rig
    assert np.abs(a - rest_a).max() > 0.05  # the forearm moved
    assert np.abs(a - b).max() <= 1e-4 * h


def test_drive_mesh_at_a_posed_frame_binds_at_rest(human):
    """Drive Mesh pressed while the elbow is bent binds the Surface Deform at the rest pose
    all the same: the body is the one driven from rest, then bent, and the pose is kept."""
    ob, arm = human
    scene = bpy.context.scene
    _drive_arm(ob, arm, scene)
    _bend_elbow(arm, 90.0)
    from_rest = _evaluated(ob)
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    ob, arm = character.build(scene)
    _drive_arm(ob, arm, scene, bend=90.0)
    assert np.degrees(arm.pose.bones["lowerarm01.L"].rotation_euler[0]) == pytest.approx(90.0)
    scene.frame_set(scene.frame_current)
    posed = _evaluated(ob)
    assert np.abs(posed - from_rest).max() <= 1e-6 * np.ptp(from_rest[:, 2])
    _bend_elbow(arm, 0.0)
    assert np.abs(_evaluated(ob) - _rest_coords(ob)).max() <= 1e-5 * np.ptp(from_rest[:, 2])


@pytest.mark.parametrize("room", [0.05, 0.001])
def test_drive_mesh_keeps_a_larger_crease_room_the_user_set(human, room):
    """Drive Mesh raises the skin's Crease Room to the driven faces' edge length (about 2 cm on
    this body), never lowers one the user set larger."""
    ob, arm = human
    skin = _drive_arm(ob, arm, bpy.context.scene, crease_room=room)
    w = np.zeros(len(ob.data.vertices))
    vg = ob.vertex_groups[f"ODE Skin {skin.name}"]
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group == vg.index:
                w[v.index] = g.weight
    rest = _world(ob, _rest_coords(ob))
    e = np.array([tuple(ed.vertices) for ed in ob.data.edges])
    on = e[(w[e[:, 0]] > 0.5) & (w[e[:, 1]] > 0.5)]
    edge = float(np.median(np.linalg.norm(rest[on[:, 0]] - rest[on[:, 1]], axis=1)))
    assert 0.005 < edge < 0.05
    want = max(room, edge)
    assert skin.odeskin.crease_room == pytest.approx(want, rel=1e-5)
    ev = _addon_module("live").evaluator(skin)
    assert ev.crease_room == pytest.approx(want, rel=1e-5)  # and the joint's wall has that room


@pytest.mark.parametrize("playback", ["LIVE", "COMPILED"])
def test_the_human_samples_fist_does_not_fold_a_finger_through_itself(addon, playback):
    """The human sample's left hand closed into a fist: live, each joint of the four fingers
    turned 90 degrees towards the palm; compiled, the fist of the sample's own animation
    (frame 24, 85 degrees a joint, within the range it was compiled from).  No finger's
    faces cross each other (with the Armature modifier alone, the MakeHuman weights fold
    157 pairs at 90).  Fingers meeting each other or the palm are contact between two
    skins, which no one skin keeps clear: the test counts only a finger crossing itself.
    (Each skin's drive fades into the body's own deformation before the skin's first joint:
    the ring finger's reached over its middle joint, and the two creases blended there
    crossed in 5 pairs.)"""
    from mathutils import Quaternion, Vector
    scene, body, arm = _human_at_rest()
    tris = mh.load().triangles()
    W = np.stack([mh.load().chain_weight(ch) for ch in mh.FINGERS[1:]], axis=1)  # (verts, 4)
    Wf = W[tris].sum(axis=1)
    finger = np.where(Wf.max(axis=1) >= 1.5, Wf.argmax(axis=1), -1)  # most of its corners' weight
    faces = tris[finger >= 0]
    finger = finger[finger >= 0]
    if playback == "COMPILED":
        bpy.ops.wm.open_mainfile(filepath=bpy.data.filepath)  # with its animation
        body = bpy.data.objects["Human"]
        bpy.context.scene.frame_set(24)
    else:
        compiled = _addon_module("compiled")
        for o in bpy.data.objects:
            if o.type == "MESH" and o.odeskin.is_bound:
                compiled.uncompile(o)
        bones = arm.data.bones
        across = bones["finger2-1.L"].head_local - bones["finger5-1.L"].head_local
        for chain in mh.FINGERS[1:]:
            along = (bones[chain[-1]].tail_local - bones[chain[0]].head_local).normalized()
            palm = across.cross(along).normalized()
            palm = -palm if palm.x > 0 else palm
            k = along.cross(palm).normalized()
            for name in chain:
                R = (arm.matrix_world.to_3x3() @ bones[name].matrix_local.to_3x3()).normalized()
                pb = arm.pose.bones[name]
                pb.rotation_mode = "QUATERNION"
                pb.rotation_quaternion = Quaternion((R.inverted() @ Vector(k)).normalized(), np.radians(90.0))
        bpy.context.view_layer.update()
        scene.frame_set(1)
    V = _world(body, _evaluated(body))
    tree = BVHTree.FromPolygons([tuple(v) for v in V], faces.tolist(), all_triangles=True)
    itself = [(i, j) for i, j in tree.overlap(tree)
              if i < j and finger[i] == finger[j] and not set(faces[i]) & set(faces[j])]
    assert itself == [], len(itself)


def _group_weights(ob, name):
    w = np.zeros(len(ob.data.vertices))
    vg = ob.vertex_groups[name]
    for v in ob.data.vertices:
        for g in v.groups:
            if g.group == vg.index:
                w[v.index] = g.weight
    return w


def test_drive_mesh_refuses_what_it_cannot_drive_and_changes_nothing(human):
    """Drive Mesh given something it cannot drive says what is wrong, in the report and in the
    skin's status, and leaves every object as it was: the armature or the skin itself as the
    mesh, a mesh with no vertex inside the skin, a skin whose armature is gone, a mesh that is
    not a bound skin, and (the human sample) a compiled skin."""
    ob, arm = human
    assert bpy.ops.odeskin.rings_from_mesh(mesh=ob.name, armature=arm.name, root_bone="upperarm01.L",
                                           tip_bone="lowerarm02.L", rings=24, points=32) == {"FINISHED"}
    assert bpy.ops.odeskin.bind(subdivisions=2) == {"FINISHED"}
    skin = bpy.data.objects["Human.rings.skin"]
    bpy.ops.mesh.primitive_cube_add(size=0.1, location=(5.0, 0.0, 0.0))
    far = bpy.context.active_object

    def state():
        return [(o.name, [m.name for m in o.modifiers], [g.name for g in o.vertex_groups])
                for o in (ob, far, skin, arm)]

    before, room = state(), skin.odeskin.crease_room
    for mesh, msg in ((arm.name, "choose the character mesh the skin should drive"),
                      (skin.name, "a skin cannot drive itself"),
                      (far.name, f"no vertex of '{far.name}' is inside the skin '{skin.name}'")):
        with pytest.raises(RuntimeError, match=msg):
            bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=mesh)
        assert skin.odeskin.status.startswith(f"Error: {msg}")
        assert state() == before and skin.odeskin.crease_room == room
    skin.odeskin.armature = None
    with pytest.raises(RuntimeError, match=f"the armature of '{skin.name}' is gone"):
        bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name)
    assert state() == before
    drive, errors = _addon_module("drive"), _addon_module("errors")
    with pytest.raises(errors.InputError, match=f"'{far.name}' is not bound"):
        drive.drive_mesh(bpy.context, far, ob, 1.5, 1.0)
    assert state() == before
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    body = bpy.data.objects["Human"]
    mods = [m.name for m in body.modifiers]
    bpy.context.view_layer.objects.active = bpy.data.objects["Human.Arm.rings.skin"]
    with pytest.raises(RuntimeError, match="is compiled: set its Playback to Live, Drive Mesh, then compile again"):
        bpy.ops.odeskin.drive_mesh(skin="Human.Arm.rings.skin", mesh="Human")
    assert [m.name for m in body.modifiers] == mods


def test_drive_mesh_again_rebinds_in_place_right_after_the_armature(human):
    """The Surface Deform goes right after the mesh's Armature modifier, before the modifiers
    the mesh has after it (here a Weighted Normal, which moves no vertex), binding only the
    vertices the skin moves; Drive Mesh pressed again binds the same modifier and vertex group
    again: one of each, bound, the same weights, and the mesh at rest as modelled."""
    ob, arm = human
    ob.modifiers.new("Normals", "WEIGHTED_NORMAL")
    skin = _drive_arm(ob, arm, bpy.context.scene)
    name = f"ODE Skin {skin.name}"
    assert [m.type for m in ob.modifiers] == ["ARMATURE", "SURFACE_DEFORM", "WEIGHTED_NORMAL"]
    w = _group_weights(ob, name)
    for _ in range(2):
        assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name) == {"FINISHED"}
        assert [m.name for m in ob.modifiers][1:] == [name, "Normals"]
        assert [g.name for g in ob.vertex_groups].count(name) == 1
        mod = ob.modifiers[name]
        assert mod.is_bound and mod.use_sparse_bind and mod.target == skin and mod.vertex_group == name
        assert np.array_equal(_group_weights(ob, name), w)
        members = sum(1 for v in ob.data.vertices for g in v.groups if g.group == ob.vertex_groups[name].index)
        assert members == (w > 0).sum()  # the group holds only the vertices the skin moves
        bpy.context.scene.frame_set(bpy.context.scene.frame_current)
        rest = _rest_coords(ob)
        assert np.abs(_evaluated(ob) - rest).max() <= 1e-5 * np.ptp(rest[:, 2])


def test_root_and_tip_blend_set_how_far_the_mesh_fades_to_the_skin(human):
    """Root Blend and Tip Blend are the lengths, in limb radii, over which the mesh goes from
    its own deformation to the skin's at the limb's root and back at its tip: a shorter Root
    Blend fades fewer vertices by the shoulder and a longer one more, leaving the wrist's as
    they were, and a longer Tip Blend fades more by the wrist and leaves the shoulder's."""
    ob, arm = human
    skin = _drive_arm(ob, arm, bpy.context.scene)
    name = f"ODE Skin {skin.name}"
    rings = _addon_module("live").evaluator(skin).rig.rest_rings
    rest = _world(ob, _rest_coords(ob))
    root, tip = rings[0].mean(axis=0), rings[-1].mean(axis=0)
    by_root = np.linalg.norm(rest - root, axis=1) < np.linalg.norm(rest - tip, axis=1)

    def fading(**blend):
        assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name, **blend) == {"FINISHED"}
        w = _group_weights(ob, name)
        part = (w > 0.0) & (w < 0.999)
        return int((part & by_root).sum()), int((part & ~by_root).sum())

    at_root, at_tip = fading()
    assert at_root > 20 and at_tip > 20
    # (measured: 72 fading vertices by the shoulder at the default 1.5 radii, 40 at 0.3 and
    # 147 at 3; 28 by the wrist at the default 1.0 and 51 at 3)
    short_root, long_root = fading(fade_root=0.3), fading(fade_root=3.0)
    assert short_root[0] < 0.7 * at_root < 0.7 * long_root[0] and short_root[1] == long_root[1] == at_tip
    long_tip = fading(fade_tip=3.0)
    assert long_tip[1] > 1.4 * at_tip and long_tip[0] == at_root
    # however long, each blend is done where the skin starts to bend at the elbow: the mesh
    # does not blend its own crease with the skin's (Evaluator.rigid_ends, the elbow's key rings)
    root_end, tip_start = _addon_module("live").evaluator(skin).rigid_ends()
    assert tip_start is not None  # (the arm's first joint, at the shoulder, starts at its first ring)

    def weights(**blend):
        assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh=ob.name, **blend) == {"FINISHED"}
        return _group_weights(ob, name)

    for key, start, end in (("fade_root", root, root_end), ("fade_tip", tip, tip_start)):
        if end is None:
            continue
        none, far, farther = weights(**{key: 0.0}), weights(**{key: 10.0}), weights(**{key: 30.0})
        assert np.array_equal(far, farther)
        faded = far != none
        axis = (end - start) / np.linalg.norm(end - start)
        assert faded.sum() > 50
        assert ((rest[faded] - start) @ axis).max() <= np.linalg.norm(end - start) + 0.01
    # and only the arm's own vertices follow the skin: none outside its bones' vertex groups
    chain = skin.odeskin.bound_chain.split("\n")
    own = _addon_module("adapter").group_weights(ob, chain)
    assert own is not None and (own == 0).sum() > 10000
    assert not (weights()[own == 0] > 0).any()


def test_drive_mesh_on_a_mesh_without_an_armature_modifier_and_unbind_after_other_objects(human):
    """A mesh with no Armature modifier of its own gets the Surface Deform first, before its
    other modifiers; Unbind removes it and its vertex group whatever objects come before the
    mesh in the file (here an empty named to sort first); and a mesh with no edge inside the
    skin asks for no crease room."""
    ob, arm = human
    for m in [m for m in ob.modifiers if m.type == "ARMATURE"]:
        ob.modifiers.remove(m)
    ob.modifiers.new("Normals", "WEIGHTED_NORMAL")
    skin = _drive_arm(ob, arm, bpy.context.scene)
    name = f"ODE Skin {skin.name}"
    assert [m.name for m in ob.modifiers] == [name, "Normals"]
    empty = bpy.data.objects.new("AAA first", None)
    bpy.context.scene.collection.objects.link(empty)
    assert next(iter(bpy.data.objects)) == empty
    bpy.context.view_layer.objects.active = skin
    assert bpy.ops.odeskin.unbind() == {"FINISHED"}
    assert [m.name for m in ob.modifiers] == ["Normals"] and name not in ob.vertex_groups
    drive = _addon_module("drive")
    co = _rest_coords(ob)
    assert drive.edge_length(ob, co, np.zeros(len(co), bool)) == 0.0
