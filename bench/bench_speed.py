"""scene.frame_set per frame, end to end, with the bones animated: odeskin against Blender's
Armature modifier (linear blend and dual quaternion) on meshes of equal vertex count; where
odeskin's frame goes; and the same frame in a scene crowded with other objects.

    python bench/bench_speed.py [--frames 60] [--repeat 3]
"""
from __future__ import annotations

import argparse
import gc
import time

import numpy as np

from common import (Evaluator, Rig, add_armature_modifier, bpy, falloff_weights, fresh,
                    grid, grid_mesh, limbs, make_armature, make_curve, markdown)

SUBDIVISIONS = (8, 32, 128)  # 17 rings x 64 points -> 8,256 / 32,832 / 131,136 vertices
CROWD = (100, 1000, 10000)  # other objects in the scene for the last table
ALTERNATE = 4  # rounds of odeskin and DQS taken in turn at the largest mesh (the closest pair)


def animate(arm, names, frames):
    pb = arm.pose.bones[names[1]]
    pb.rotation_mode = "XYZ"
    for f, a in ((1, 0.0), (frames, 1.6)):
        pb.rotation_euler = (a, 0.0, 0.3 * a)
        pb.keyframe_insert("rotation_euler", frame=f)


def time_frames(scene, frames, repeat):
    best = np.inf
    for _ in range(repeat):
        scene.frame_set(frames)
        t0 = time.perf_counter()
        for f in range(1, frames + 1):
            scene.frame_set(f)
        best = min(best, (time.perf_counter() - t0) / frames)
    return best * 1000.0


def median_frame(scene, frames):
    """The median of each frame_set's own time over frames 1..frames, ms (a spike in one frame,
    a collection or the machine, does not move it)."""
    scene.frame_set(frames)
    ms = []
    for f in range(1, frames + 1):
        t0 = time.perf_counter()
        scene.frame_set(f)
        ms.append(time.perf_counter() - t0)
    return float(np.median(ms)) * 1000.0


def setup(sub, kind, frames):
    scene = fresh()
    arm, names = make_armature([1.0, 1.0])
    animate(arm, names, frames)
    rings, heads, tails, mats = limbs.tube([1.0, 1.0], n_rings=17, n_points=64, radius=0.15, bulge=0.3)
    scene.frame_set(1)
    if kind == "odeskin":
        curve = make_curve(rings)
        res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                                   subdivisions=sub)
        assert res == {"FINISHED"}
        skin = bpy.data.objects[curve.name + ".skin"]
        return scene, skin, arm, names
    rig = Rig(rings, heads, tails, mats, D_bind=1.0)
    ev = Evaluator(rig, sub)
    pts = ev.evaluate(mats)
    ob = grid_mesh("Tube", pts, ev.n_rows, 64, grid.outward_flip(rings))
    if kind in ("lbs", "dqs"):
        add_armature_modifier(ob, arm, names, falloff_weights(rig, ev), kind == "dqs")
    return scene, ob, arm, names


def breakdown(skin, frames, repeat):
    """Where odeskin's time goes, timed inside the same frames: for each scene.frame_set, the
    skin handlers' own time, the parts of the skin's evaluation in it, and the frame itself.
    Returns the mean over repeat x frames of each column (means add up: the remainders are
    exact differences of the same frames, negative if so measured), and the frames timed."""
    from odeskin import handlers, live
    scene = bpy.context.scene
    rows = []
    for _ in range(repeat):
        scene.frame_set(frames)
        for f in range(1, frames + 1):
            handlers.stats.update(ms=0.0, calls=0)
            before = live.timings.get(skin.name)
            t0 = time.perf_counter()
            scene.frame_set(f)
            frame = (time.perf_counter() - t0) * 1000
            t = live.timings[skin.name]
            assert t is not before, "the skin was not evaluated in this frame"
            rows.append((frame, handlers.stats["ms"], t.read, t.solve, t.write, handlers.stats["calls"]))
    r = np.array(rows)
    frame, handler, read, solve, write = r[:, :5].mean(axis=0)
    return dict(frame=frame, handler=handler, read=read, solve=solve, write=write,
                rest=handler - read - solve - write, outside=frame - handler,
                calls=r[:, 5].mean(), n=len(r))


CROWD_ROWS = ("none", "lbs", "dqs", ("odeskin", True), ("odeskin", False),
              ("joint_frame", True), ("joint_frame", False), "tag", "key")


def crowded(n_other, frames, repeat):
    """frame_set in one scene holding `n_other` empties and every deformer of the table at once
    (each on its own mesh, all driven by one armature), each row timed with only its deformer
    switched on; the rows take turns, `repeat` rounds, the best round's median frame of each
    (one scene's memory layout for every row, and the machine's drift shared by all)."""
    from odeskin import handlers
    scene = fresh()
    arm, names = make_armature([1.0, 1.0])
    animate(arm, names, frames)
    rings, heads, tails, mats = limbs.tube([1.0, 1.0], n_rings=17, n_points=64, radius=0.15, bulge=0.3)
    scene.frame_set(1)
    skins = {}
    for kind, formulation in (("odeskin", "ELBOW"), ("joint_frame", "JOINT_FRAME")):
        curve = make_curve(rings, name=f"Rings {kind}")
        assert bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name,
                                    subdivisions=SUBDIVISIONS[0], formulation=formulation) == {"FINISHED"}
        skins[kind] = bpy.data.objects[curve.name + ".skin"]
    rig = Rig(rings, heads, tails, mats, D_bind=1.0)
    ev = Evaluator(rig, SUBDIVISIONS[0])
    pts = ev.evaluate(mats)
    tubes = {}
    for kind in ("lbs", "dqs", "plain"):
        tubes[kind] = grid_mesh(f"Tube {kind}", pts, ev.n_rows, 64, grid.outward_flip(rings))
        if kind != "plain":
            add_armature_modifier(tubes[kind], arm, names, falloff_weights(rig, ev), kind == "dqs")
    plain = tubes["plain"]
    nv = len(plain.data.vertices)
    assert nv == len(skins["odeskin"].data.vertices)
    plain.shape_key_add(name="Basis")
    block = plain.shape_key_add(name="Written")
    block.value = 1.0
    co = np.empty(nv * 3, np.float32)
    block.points.foreach_get("co", co)

    def tag(*_args):
        plain.data.update_tag()

    def key(*_args):
        block.points.foreach_set("co", co)
    for i in range(n_other):
        scene.collection.objects.link(bpy.data.objects.new(f"Empty{i}", None))

    def switch(row):
        kind, single = row if isinstance(row, tuple) else (row, None)
        for k in ("lbs", "dqs"):
            tubes[k].modifiers[0].show_viewport = k == kind
        for k, skin in skins.items():
            skin.odeskin.live = k == kind
            if k == kind:
                skin.odeskin.single_pass = single
        for fn in (tag, key):
            if fn in bpy.app.handlers.frame_change_pre:
                bpy.app.handlers.frame_change_pre.remove(fn)
        if kind in ("tag", "key"):
            bpy.app.handlers.frame_change_pre.append(tag if kind == "tag" else key)
        bpy.context.view_layer.update()
        scene.frame_set(frames)
        scene.frame_set(1)

    from odeskin import live
    chosen, live.SINGLE_PASS_MIN_OBJECTS = live.SINGLE_PASS_MIN_OBJECTS, 0  # both paths at every size
    best, own = {}, {}
    try:
        for _ in range(repeat):
            for row in CROWD_ROWS:
                switch(row)
                gc.collect()
                handlers.stats.update(ms=0.0, calls=0)
                ms = median_frame(scene, frames)
                if ms < best.get(row, np.inf):
                    best[row] = ms
                    own[row] = handlers.stats["ms"] / (frames + 1)  # and the first frame's jump
        for kind, skin in skins.items():
            skin.odeskin.live, skin.odeskin.single_pass = True, True
            assert not live.single_pass_reason(skin, scene), live.single_pass_reason(skin, scene)
    finally:
        switch("none")
        live.SINGLE_PASS_MIN_OBJECTS = chosen
    out = dict(best, vertices=nv)
    for kind in skins:
        out[(kind, "own")] = own[(kind, True)]
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--crowd-only", action="store_true", help="only the crowded-scene tables")
    a = ap.parse_args(argv)
    rows, parts = [], []
    for sub in () if a.crowd_only else SUBDIVISIONS:
        ms = {}
        for kind in ("none", "lbs", "dqs", "odeskin"):
            scene, ob, arm, names = setup(sub, kind, a.frames)
            nv = len(ob.data.vertices)
            ms[kind] = time_frames(scene, a.frames, a.repeat)
            if kind == "odeskin":
                b = breakdown(ob, a.frames, a.repeat)
                parts.append((f"{nv:,}", *(f"{b[k]:.3f}" for k in (
                    "frame", "handler", "read", "solve", "write", "rest", "outside")), f"{b['calls']:.0f}"))
        rows.append((f"{nv:,}", f"{ms['none']:.3f}", f"{ms['lbs']:.3f}", f"{ms['dqs']:.3f}",
                     f"{ms['odeskin']:.3f}", f"{ms['odeskin'] / ms['lbs']:.2f}",
                     f"{ms['odeskin'] / ms['dqs']:.2f}"))
        print(f"  measured {nv:,} vertices", flush=True)
    alternate = {"dqs": [], "odeskin": []}
    for r in range(0 if a.crowd_only else ALTERNATE):
        for kind in ("dqs", "odeskin") if r % 2 == 0 else ("odeskin", "dqs"):
            scene, ob, arm, names = setup(SUBDIVISIONS[-1], kind, a.frames)
            nv = len(ob.data.vertices)
            alternate[kind].append(time_frames(scene, a.frames, a.repeat))
    crowd = []
    for n_other in CROWD:
        frames = a.frames if n_other <= 1000 else max(a.frames // 2, 10)
        crowd.append((n_other, crowded(n_other, frames, max(a.repeat, 5 if n_other <= 1000 else 7))))
        print(f"  measured a scene with {n_other:,} other objects", flush=True)
    if a.crowd_only:
        rows = None
    if rows is not None:
        print("\n### frame_set, ms per frame (best of %d runs of %d frames)\n" % (a.repeat, a.frames))
        print(markdown(["vertices", "no deformer", "Armature LBS", "Armature DQS", "odeskin",
                        "odeskin / LBS", "odeskin / DQS"], rows))
        print("\n### where odeskin's frame goes, ms (mean of the same %d frames in every column)\n"
              % (a.repeat * a.frames))
        print(markdown(["vertices", "frame_set", "odeskin handlers", "of which: read bones",
                        "force model + solve", "mesh write", "rest of the handlers",
                        "outside the handlers (Blender)", "handler calls per frame"], parts))
        o, d = np.array(alternate["odeskin"]), np.array(alternate["dqs"])
        print(f"\n### odeskin and Armature DQS in turn, {nv:,} vertices, ms per frame ({ALTERNATE} "
              f"rounds, each the best of {a.repeat} runs of {a.frames} frames)\n")
        print(markdown(["deformer"] + [f"round {k + 1}" for k in range(ALTERNATE)] + ["best", "median"],
                       [[name] + [f"{x:.3f}" for x in v] + [f"{v.min():.3f}", f"{np.median(v):.3f}"]
                        for name, v in (("Armature DQS", d), ("odeskin", o))]
                       + [["odeskin / DQS"] + [""] * ALTERNATE
                          + [f"{o.min() / d.min():.2f}", f"{np.median(o) / np.median(d):.2f}"]]))
    print(f"\n### frame_set in a scene crowded with other objects (empties), {crowd[0][1]['vertices']:,} skin vertices, ms\n")
    table, extra = [], []
    for n_other, r in crowd:
        base = r["none"]
        lbs = r["lbs"] - base
        table.append((f"{n_other:,}", f"{base:.3f}", f"{r['lbs']:.3f}", f"{r['dqs']:.3f}",
                      f"{r[('odeskin', True)]:.3f}", f"{r[('odeskin', False)]:.3f}",
                      f"{r[('joint_frame', True)]:.3f}", f"{r[('joint_frame', False)]:.3f}",
                      f"{r['tag']:.3f}", f"{r['key']:.3f}"))
        cells = [f"{n_other:,}", f"{lbs:.3f}"]
        for kind in ("odeskin", "joint_frame"):
            one, two, own = r[(kind, True)] - base, r[(kind, False)] - base, r[(kind, "own")]
            cells += [f"{one:.3f}", f"{two:.3f}", f"{own:.3f}", f"{one - own:.3f}",
                      f"{one / lbs:.1f}" if lbs > 0.02 else "-"]
        cells += [f"{r['tag'] - base:.3f}", f"{r['key'] - base:.3f}"]
        extra.append(cells)
    print(markdown(["other objects", "no deformer", "Armature LBS", "Armature DQS",
                    "odeskin (Elbow), one evaluation", "odeskin (Elbow), after the evaluation",
                    "odeskin (Joint Frame), one evaluation", "odeskin (Joint Frame), after the evaluation",
                    "a handler that only tags the mesh", "a handler that writes a shape key"], table))
    print("\n### the same frames: the cost over no deformer, ms (own: odeskin's handlers; "
          "Blender: the rest of the extra, the part that could grow with the scene)\n")
    print(markdown(["other objects", "LBS extra",
                    "Elbow extra, one evaluation", "Elbow extra, after", "Elbow own", "Elbow: Blender",
                    "Elbow extra / LBS extra",
                    "Joint Frame extra, one evaluation", "Joint Frame extra, after", "Joint Frame own",
                    "Joint Frame: Blender", "Joint Frame extra / LBS extra",
                    "tag-only extra", "shape-key-write extra"], extra))


if __name__ == "__main__":
    from common import run_main
    run_main(main)
