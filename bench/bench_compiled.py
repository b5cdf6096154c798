"""Compiled playback (odeskin.compile): the live skin fitted as corrective shape keys with
simple-expression drivers under an Armature modifier, measured in one process against the live
solve and Blender's own deformers.

    python bench/bench_compiled.py

1. The human sample's frame (sample_blends/human.blend, its 30 frames, as shipped: compiled over
   its animation's range): odeskin live (7 rigs solved per frame), odeskin compiled, the
   Armature modifier alone (a copy of the body without shape keys or Surface Deforms) and the
   Armature modifier with Corrective Smooth; the rows take turns, best and median of 5 rounds.
2. The 8,256-vertex bench limb (17 rings x 64 points, Resolution 8), compiled with the defaults
   (every swing direction to 150 degrees, twist +-90), against the same mesh under its
   Armature modifier alone (linear blending with the weights compile derives from the patches),
   animated through a tilted bend with twist; in turn.
3. Compiled against live at held-out poses: seeded draws never sampled, every joint of a rig at
   once, swing direction uniform, swing 0-140 degrees, twist uniform in +-90.  Each rig of the
   human (arm, leg, middle finger) compiled alone with the defaults, and the bench limb: RMS and
   largest vertex distance over the driven region (millimetres), the Armature modifier alone in
   the same poses for scale, crossing face pairs of the region (compiled / live), and the
   body's volume change from rest (compiled / live, % of the limb region's swept volume).
   Also the shipped compile at the animation's own frames.
4. What compiling costs: time, shape keys, and how much larger the (compressed) .blend gets.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from common import (ROOT, bpy, enable_addon, fresh, limbs, make_armature, make_curve, markdown,
                    run_main)
from bench_character import closed_volume, crossings, time_frames

from odeskin import adapter, compiled, live
from odeskin.core import compiled as cc

ROUNDS = 5
HELD_OUT = 20
RIGS = {"arm": "Human.Arm.rings.skin", "leg": "Human.Leg.rings.skin", "finger 3": "Human.Finger3.rings.skin"}


def take_turns(scene, frames, rows):
    """rows: name -> set-up function; each round runs every row once, in turn."""
    got = {n: [] for n in rows}
    for _ in range(ROUNDS):
        for name, setup in rows.items():
            setup()
            got[name].append(time_frames(scene, frames, repeat=2))
    return {n: (min(v), float(np.median(v))) for n, v in got.items()}


def body_co(ob, idx=None):
    """The evaluated mesh's vertices (all, or those of `idx`), in its own space."""
    co = adapter.evaluated_positions(ob, bpy.context.evaluated_depsgraph_get())
    return co if idx is None else co[idx]


def open_sample():
    """sample_blends/human.blend as shipped: its scene, the body and its seven skins."""
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    enable_addon()
    return (bpy.context.scene, bpy.data.objects["Human"],
            [o for o in bpy.data.objects if o.type == "MESH" and o.odeskin.is_bound])


def triangles(ob):
    me = ob.data
    me.calc_loop_triangles()
    t = np.empty(len(me.loop_triangles) * 3, dtype=np.int64)
    me.loop_triangles.foreach_get("vertices", t)
    return t.reshape(-1, 3)


def blend_size(path):
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True, copy=True)
    return path.stat().st_size / 1e6


# ---------------------------------------------------------------- 1. the human's frame
def human_frame():
    scene, body, rigs = open_sample()
    plain = body.copy()
    plain.data = body.data.copy()
    plain.name = "Human.plain"
    scene.collection.objects.link(plain)
    plain.shape_key_clear()
    for m in list(plain.modifiers):
        if m.type == "SURFACE_DEFORM":
            plain.modifiers.remove(m)
    smooth = plain.copy()
    smooth.name = "Human.smooth"
    scene.collection.objects.link(smooth)
    cs = smooth.modifiers.new("CorrectiveSmooth", "CORRECTIVE_SMOOTH")
    cs.rest_source = "ORCO"
    frames = list(range(scene.frame_start, scene.frame_end + 1))

    ours = [kb for kb in body.data.shape_keys.key_blocks[1:]]

    def show(which, playback=None, muted=False):
        def setup():
            for ob in (body, plain, smooth):
                ob.hide_viewport = ob is not which
            if playback is not None:
                for s in rigs:
                    s.odeskin.playback = playback
            for kb in ours:
                kb.mute = muted
            bpy.context.view_layer.update()
        return setup
    rows = {"odeskin live (7 rigs solved a frame)": show(body, "LIVE"),
            "odeskin compiled (as shipped)": show(body, "COMPILED"),
            MUTED: show(body, "COMPILED", muted=True),
            "Armature modifier alone": show(plain),
            "Armature + Corrective Smooth": show(smooth)}
    res = take_turns(scene, frames, rows)
    show(body, "COMPILED")()
    base = res["Armature modifier alone"]
    keys = len(body.data.shape_keys.key_blocks) - 1
    nz = []
    for f in frames:
        scene.frame_set(f)
        nz.append(sum(1 for kb in body.data.shape_keys.key_blocks[1:] if kb.value != 0 and not kb.mute))
    table = [[n, f"{b:.3f}", f"{m:.3f}", f"{b / base[0]:.2f}x", f"{m / base[1]:.2f}x"] for n, (b, m) in res.items()]
    out = [f"### The human sample's frame ({len(body.data.vertices):,} vertices, {len(frames)} frames, "
           f"{ROUNDS} rounds in turn)", "",
           markdown(["deformer", "best ms", "median ms", "best / Armature alone", "median / Armature alone"], table),
           "", markdown(["compiled body's shape keys", "not zero in a frame: fewest", "most", "mean"],
                        [[keys, min(nz), max(nz), f"{np.mean(nz):.1f}"]]), "",
           *where_time_goes(res, "odeskin compiled (as shipped)", "Armature modifier alone", keys,
                            float(np.mean(nz)), len(body.data.vertices))]
    return out


# ---------------------------------------------------------------- 2. the bench limb's frame
def bench_limb():
    scene = fresh()
    arm, names = make_armature([1.0, 1.0])
    rings, *_ = limbs.tube([1.0, 1.0], n_rings=17, n_points=64, radius=0.15, bulge=0.3)
    curve = make_curve(rings)
    assert bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name, subdivisions=8) == {"FINISHED"}
    skin = bpy.data.objects[curve.name + ".skin"]
    return scene, arm, names, skin


def limb_frame():
    scene, arm, names, skin = bench_limb()
    pb = arm.pose.bones[names[1]]
    pb.rotation_mode = "QUATERNION"
    for f, (d, s, t) in ((1, (0, 0, 0)), (15, (0.5, 1.2, 0.4)), (30, (0.5, 2.1, 0.8))):
        pb.rotation_quaternion = cc.quaternions(cc.from_swing_twist(d, s, t))
        pb.keyframe_insert("rotation_quaternion", frame=f)
    scene.frame_start, scene.frame_end = 1, 30
    scene.frame_set(1)
    t0 = time.perf_counter()
    assert bpy.ops.odeskin.compile(skin=skin.name) == {"FINISHED"}
    t_compile = time.perf_counter() - t0
    lbs = skin.copy()
    lbs.data = skin.data.copy()
    lbs.name = "Limb.LBS"
    scene.collection.objects.link(lbs)
    lbs.shape_key_clear()
    lbs.odeskin.is_bound = False
    frames = list(range(1, 31))
    ours = [kb for kb in skin.data.shape_keys.key_blocks[1:]]

    def show(which, muted=False):
        def setup():
            for ob in (skin, lbs):
                ob.hide_viewport = ob is not which
            for kb in ours:
                kb.mute = muted
            bpy.context.view_layer.update()
        return setup
    res = take_turns(scene, frames, {"odeskin compiled": show(skin), MUTED: show(skin, muted=True),
                                     "LBS (Armature modifier alone)": show(lbs)})
    show(skin)()
    nz = []
    for f in frames:
        scene.frame_set(f)
        nz.append(sum(1 for kb in ours if kb.value != 0))
    base = res["LBS (Armature modifier alone)"]
    keys = len(skin.data.shape_keys.key_blocks) - 1
    table = [[n, f"{b:.3f}", f"{m:.3f}", f"{b / base[0]:.2f}x", f"{m / base[1]:.2f}x"] for n, (b, m) in res.items()]
    return [f"### The bench limb's frame ({len(skin.data.vertices):,} vertices, compiled with the defaults: "
            f"{keys} shape keys, compiled in {t_compile:.1f} s)", "",
            markdown(["deformer", "best ms", "median ms", "best / LBS", "median / LBS"], table), "",
            *where_time_goes(res, "odeskin compiled", "LBS (Armature modifier alone)", keys, float(np.mean(nz)),
                             len(skin.data.vertices))]


MUTED = "odeskin compiled, every key muted (drivers and the Basis only)"


def where_time_goes(res, compiled_row, base_row, n_keys, nonzero, n_verts):
    """From the best times: what the drivers cost (every key muted, its driver still run) and
    what the keys not zero cost (compiled less that), each per driver and per key; and how many
    keys a frame could have not zero within 1.5x of the Armature modifier at that price."""
    base, comp, muted = res[base_row][0], res[compiled_row][0], res[MUTED][0]
    per_driver = 1000 * (muted - base) / max(n_keys, 1)
    per_key = 1000 * (comp - muted) / max(nonzero, 1e-9)
    room = (1.5 * base - muted) * 1000 / max(per_key, 1e-9)
    return ["#### Where the compiled frame's time goes (best times)", "",
            markdown(["drivers and Basis, over the Armature modifier", "per driver",
                      "keys not zero (mean a frame)", "per key not zero", "per key per 10k vertices",
                      "keys not zero that 1.5x would allow, at these drivers"],
                     [[f"{1000 * (muted - base):.0f} us", f"{per_driver:.2f} us", f"{nonzero:.1f}",
                       f"{per_key:.1f} us", f"{per_key * 1e4 / n_verts:.1f} us", f"{room:.1f}"]]), ""]


# ---------------------------------------------------------------- 3. held-out poses
def live_compiled_blended(skin, shown, keys, solve=False):
    """The mesh `shown` (the character, or the skin itself) at the armature's pose three ways:
    the live skin, the compiled one, and the compiled one's Armature modifier without its
    correctives (`keys` muted)."""
    skin.odeskin.playback = "LIVE"
    bpy.context.view_layer.update()
    if solve:  # the character's Surface Deform reads the skin: solve it, then evaluate again
        live.evaluate(skin, bpy.context.evaluated_depsgraph_get())
        bpy.context.view_layer.update()
    P = body_co(shown)
    skin.odeskin.playback = "COMPILED"
    bpy.context.view_layer.update()
    C = body_co(shown)
    for kb in keys:
        kb.mute = True
    bpy.context.view_layer.update()
    L = body_co(shown)
    for kb in keys:
        kb.mute = False
    return P, C, L


def held_out_rows(scene, arm, skin, body, bones, region, tris, seed):
    """RMS / largest distance compiled-live and LBS-live (m), crossings and volume changes."""
    keys = [kb for kb in body.data.shape_keys.key_blocks if kb.name.startswith(f"{compiled.KEY_PREFIX}{skin.name}:")]
    R = cc.sample_poses(HELD_OUT, len(bones), np.radians(140), np.radians(90), seed=seed)
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1, 0, 0, 0)
    skin.odeskin.playback = "COMPILED"
    bpy.context.view_layer.update()
    vol_rest = closed_volume(body_co(body), tris)
    e_c, e_l, x_c, x_l, v_c, v_l = [], [], [], [], [], []
    rtris = tris[np.all(np.isin(tris, region), axis=1)]
    for Ri in R:
        for n, r in zip(bones, Ri):
            arm.pose.bones[n].rotation_quaternion = cc.quaternions(r)
        P, C, L = live_compiled_blended(skin, body, keys, solve=True)
        e_c.append(np.linalg.norm(C[region] - P[region], axis=1))
        e_l.append(np.linalg.norm(L[region] - P[region], axis=1))
        x_c.append(crossings(C, rtris))
        x_l.append(crossings(P, rtris))
        v_c.append(closed_volume(C, tris) - vol_rest)
        v_l.append(closed_volume(P, tris) - vol_rest)
    e_c, e_l = np.array(e_c), np.array(e_l)
    return (np.sqrt((e_c ** 2).mean()), e_c.max(), np.sqrt((e_l ** 2).mean()), e_l.max(),
            int(np.sum(np.array(x_c) > 0)), int(np.sum(np.array(x_l) > 0)), int(np.sum((np.array(x_c) > 0) & (np.array(x_l) == 0))),
            np.abs(np.array(v_c) - np.array(v_l)).max(), np.abs(v_l).max())


def held_out():
    rows = []
    costs = []
    for label, name in RIGS.items():
        scene, body, rigs = open_sample()
        for s in rigs:
            compiled.uncompile(s)
        skin = bpy.data.objects[name]
        arm = skin.odeskin.armature
        with tempfile.TemporaryDirectory() as d:
            before = blend_size(Path(d) / "a.blend")
            t0 = time.perf_counter()
            res = compiled.compile_skins(bpy.context, [skin])
            t = time.perf_counter() - t0
            after = blend_size(Path(d) / "b.blend")
        costs.append([f"{label} alone, default range", f"{t:.1f}", res["keys"], res["samples"], f"{after - before:+.1f}"])
        chain = adapter.bound_chain(skin.odeskin)
        region = compiled._driven_region(body, [skin])
        tris = triangles(body)
        r = held_out_rows(scene, arm, skin, body, chain[1:], region, tris, seed=4242)
        rows.append([f"human {label}", f"{1000 * r[0]:.2f}", f"{1000 * r[1]:.1f}", f"{1000 * r[2]:.2f}", f"{1000 * r[3]:.1f}",
                     f"{r[4]} / {r[5]} ({r[6]})", f"{1e6 * r[7]:.1f} ({1e6 * r[8]:.1f})"])
    # the bench limb: the skin itself is the driven mesh
    scene, arm, names, skin = bench_limb()
    t0 = time.perf_counter()
    res = compiled.compile_skins(bpy.context, [skin])
    costs.append(["bench limb, default range", f"{time.perf_counter() - t0:.1f}", res["keys"], res["samples"], ""])
    keys = [kb for kb in skin.data.shape_keys.key_blocks if kb.name.startswith(compiled.KEY_PREFIX)]
    tris = triangles(skin)
    e_c, e_l, x_c, x_l = [], [], [], []
    for Ri in cc.sample_poses(HELD_OUT, 1, np.radians(140), np.radians(90), seed=4242):
        arm.pose.bones[names[1]].rotation_mode = "QUATERNION"
        arm.pose.bones[names[1]].rotation_quaternion = cc.quaternions(Ri[0])
        P, C, L = live_compiled_blended(skin, skin, keys)
        e_c.append(np.linalg.norm(C - P, axis=1))
        e_l.append(np.linalg.norm(L - P, axis=1))
        x_c.append(crossings(C, tris))
        x_l.append(crossings(P, tris))
    e_c, e_l = np.array(e_c), np.array(e_l)
    xc, xl = np.array(x_c) > 0, np.array(x_l) > 0
    rows.append(["bench limb (radius 150 mm)", f"{1000 * np.sqrt((e_c ** 2).mean()):.2f}", f"{1000 * e_c.max():.1f}",
                 f"{1000 * np.sqrt((e_l ** 2).mean()):.2f}", f"{1000 * e_l.max():.1f}",
                 f"{xc.sum()} / {xl.sum()} ({(xc & ~xl).sum()})", "-"])
    return rows, costs


def shipped():
    """The sample as shipped, at its own frames, against its live skins; and what compiling it cost."""
    scene, body, rigs = open_sample()
    region = compiled._driven_region(body, rigs)
    errs, plain = [], []
    sds = [m for m in body.modifiers if m.type == "SURFACE_DEFORM"]
    for f in range(scene.frame_start, scene.frame_end + 1):
        for s in rigs:
            s.odeskin.playback = "LIVE"
        scene.frame_set(f)
        P = body_co(body, region)
        for m in sds:  # the Armature modifier alone
            m.show_viewport = False
        bpy.context.view_layer.update()
        plain.append(np.linalg.norm(body_co(body, region) - P, axis=1))
        for s in rigs:
            s.odeskin.playback = "COMPILED"
        scene.frame_set(f)
        errs.append(np.linalg.norm(body_co(body, region) - P, axis=1))
    e, lb = np.array(errs), np.array(plain)
    for s in rigs:
        compiled.uncompile(s)
    with tempfile.TemporaryDirectory() as d:
        before = blend_size(Path(d) / "a.blend")
        t0 = time.perf_counter()
        res = compiled.compile_skins(bpy.context, rigs, use_animation=True)
        t = time.perf_counter() - t0
        after = blend_size(Path(d) / "b.blend")
    row = ["human sample at its 30 frames (compiled From Animation, as shipped)",
           f"{1000 * np.sqrt((e ** 2).mean()):.2f}", f"{1000 * e.max():.1f}",
           f"{1000 * np.sqrt((lb ** 2).mean()):.2f}", f"{1000 * lb.max():.1f}", "", ""]
    cost = ["human, 7 rigs From Animation (as shipped)", f"{t:.1f}", res["keys"], res["samples"], f"{after - before:+.1f}"]
    return row, cost


def pictures():
    """docs/compiled_human.png: the sample at its frame 24 (elbow 140, knee 120, a fist), the
    elbow and the knee each as compiled (as shipped), live and with the Armature modifier alone,
    the bones drawn inside the see-through body."""
    import render_samples as rs
    from mathutils import Vector
    scene, body, rigs = open_sample()
    arm = bpy.data.objects["HumanRig"]
    for m in scene.timeline_markers:
        m.camera = None
    r = scene.render
    r.resolution_x = r.resolution_y = 360
    r.use_stamp = True
    frame = 24
    panels = []

    def deformer(name):
        for s in rigs:
            s.odeskin.playback = "LIVE" if name == "live" else "COMPILED"
        if name == "Armature alone":
            for s in rigs:
                s.odeskin.playback = "LIVE"
            for m in body.modifiers:
                if m.type == "SURFACE_DEFORM":
                    m.show_viewport = m.show_render = False
        scene.frame_set(frame)
    from bench_character import bend
    flex = bend(arm, "upperarm02.L", "lowerarm01.L", (0, -1, 0))[0]
    flex = flex if flex.x > 0 else -flex  # from outside the body, along the elbow's axis
    rows = []
    for case, bone, back, scale in (("elbow 140", "lowerarm01.L", flex, 0.55),
                                    ("knee 120", "lowerleg01.L", Vector((1.0, 0.2, 0.0)), 0.9)):
        scene.frame_set(frame)
        target = arm.matrix_world @ arm.pose.bones[bone].head
        if case.startswith("elbow"):  # the elbow with the forearm and hand folded onto the arm
            target = (target + arm.matrix_world @ arm.pose.bones["wrist.L"].head) / 2
        cam = scene.camera
        cam.data.type = "ORTHO"
        cam.location = target + 2.0 * back.normalized()
        cam.rotation_euler = (-back).to_track_quat("-Z", "Y").to_euler()
        cam.data.ortho_scale = scale
        for name in ("compiled", "live", "Armature alone"):
            deformer(name)
            r.stamp_note_text = f"{name}, {case}"
            path = ROOT / "docs" / f"_panel_{case[:4]}_{name[:4]}.png"
            rs.render_bones_panel(scene, frame, path)
            panels.append(rs.read_png(path))
            path.unlink()
        rows.append(rs.join_panels(panels))
        panels = []
    gap = np.ones((6, rows[0].shape[1], 4), dtype=np.float32)
    # write_png takes rows bottom first (Blender's pixel order): the elbow on top
    rs.write_png(ROOT / "docs" / "compiled_human.png", np.concatenate([rows[1], gap, rows[0]], axis=0))
    return ["wrote docs/compiled_human.png", ""]


def main(argv=None):
    out = ["## Compiled playback", ""]
    if argv and "--pictures" in argv:
        print("\n".join(pictures()))
        return
    out += human_frame()
    out += limb_frame()
    rows, costs = held_out()
    row, cost = shipped()
    out += [f"### Compiled against live at {HELD_OUT} held-out poses (seed 4242; swing 0-140 degrees in any "
            "direction, twist +-90, every joint of the rig at once)", "",
            markdown(["rig", "compiled RMS mm", "compiled largest mm", "Armature alone RMS mm",
                      "Armature alone largest mm", "poses with crossings: compiled / live (compiled only)",
                      "body volume: compiled - live, largest cm3 (live change from rest)"], rows + [row]), "",
            "### What compiling costs", "",
            markdown(["compile", "seconds", "shape keys", "poses sampled", ".blend MB larger (compressed)"],
                     [cost] + costs), ""]
    if os.environ.get("ODESKIN_BLENDER", "5.3") == "5.3":  # the README's picture is Blender 5.3's
        out += pictures()
    print("\n".join(out))


if __name__ == "__main__":
    run_main(lambda: main(sys.argv[1:]))
