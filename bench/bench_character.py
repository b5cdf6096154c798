"""The MakeHuman body (sample_blends/human.blend): odeskin driving the character's own mesh
against the Armature modifier with the MakeHuman weights (LBS and DQS), on the same mesh in
the same process.

    python bench/bench_character.py

Poses: the left elbow bent 30-150 degrees (from straight), the left knee 30-120, every joint of
the left hand's fingers 90.  Measures, on the body mesh as each deformer leaves it:
  - limb volume change: the whole (closed) body's volume change over the limb skin's rest volume
    (only the posed limb moves);
  - intersecting triangle pairs among the limb's faces (faces sharing a vertex excluded);
  - the smallest distance from the limb's posed bones to the body surface, over its rest value;
  - how far the centre of a cross-section moves away from the bones, at most (its distance
    from them posed, less at rest): the skin's rest rings are points on the body's triangles,
    followed on the deformed body;
and the frame time of the whole character, every odeskin rig live, against the Armature
modifier alone (odeskin's rigs off and its Surface Deform modifiers disabled).
"""
from __future__ import annotations

import time

import numpy as np

from common import ROOT, bone_clearance, bpy, enable_addon, markdown, run_main, world_vertices as evaluated  # noqa: F401
from mathutils import Quaternion, Vector
from mathutils.bvhtree import BVHTree

from tests.kit import makehuman as mh

ELBOW = (30, 60, 90, 120, 150)
KNEE = (30, 60, 90, 110, 120)
LIMBS = {"arm": ("Human.Arm.rings.skin", mh.ARM), "leg": ("Human.Leg.rings.skin", mh.LEG)}


def open_human():
    bpy.ops.wm.open_mainfile(filepath=str(ROOT / "sample_blends" / "human.blend"))
    enable_addon()
    scene = bpy.context.scene
    from odeskin import compiled
    for s in skins(scene):  # the live solve alone (the sample ships compiled: bench_compiled measures that)
        compiled.uncompile(s)
    return scene, bpy.data.objects["Human"], bpy.data.objects["HumanRig"]


def skins(scene):
    return [o for o in scene.objects if o.type == "MESH" and o.odeskin.is_bound]


def mode(body, name):
    """Set the body's deformer: 'odeskin', 'LBS' or 'DQS' (the Armature modifier alone)."""
    for m in body.modifiers:
        if m.type == "SURFACE_DEFORM":
            m.show_viewport = m.show_render = name == "odeskin"
        elif m.type == "ARMATURE":
            m.use_deform_preserve_volume = name == "DQS"


def time_frames(scene, frames, repeat=3):
    best = np.inf
    for _ in range(repeat):
        scene.frame_set(frames[-1])
        t0 = time.perf_counter()
        for f in frames:
            scene.frame_set(f)
        best = min(best, (time.perf_counter() - t0) / len(frames))
    return best * 1000


def turn(arm, name, axis_world, degrees):
    bone = arm.data.bones[name]
    R = (arm.matrix_world.to_3x3() @ bone.matrix_local.to_3x3()).normalized()
    pb = arm.pose.bones[name]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = Quaternion((R.inverted() @ Vector(axis_world)).normalized(), np.radians(degrees))


def direction(arm, name):
    b = arm.data.bones[name]
    return (b.tail_local - b.head_local).normalized()


def bend(arm, parent, child, fallback):
    u, f = direction(arm, parent), direction(arm, child)
    k = u.cross(f)
    if k.length < 0.05:
        k = u.cross(Vector(fallback))
    return k.normalized(), np.degrees(u.angle(f))


def pose(arm, case, angle, side="L"):
    """Rest, then one joint bent to `angle` degrees from straight (the elbow and the knee of
    either side, the left hand's fingers)."""
    for pb in arm.pose.bones:
        pb.rotation_mode = "QUATERNION"
        pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
    if case == "elbow":
        k, rest = bend(arm, f"upperarm02.{side}", f"lowerarm01.{side}", (0, -1, 0))
        turn(arm, f"lowerarm01.{side}", k, angle - rest)
    elif case == "knee":
        # backwards about the thigh crossed with the body's front-to-back axis, by the turn
        # that leaves the shin `angle` degrees from the thigh's line (the rest knee is bent a
        # few degrees out of that plane, so the turn is not the angle less the rest bend)
        thigh, shin = direction(arm, f"upperleg02.{side}"), direction(arm, f"lowerleg01.{side}")
        k = thigh.cross(Vector((0.0, 1.0, 0.0))).normalized()
        turn(arm, f"lowerleg01.{side}", k, -mh.turn_to_angle(thigh, shin, -k, angle))
    elif case == "fingers":
        bones = arm.data.bones
        across = bones["finger2-1.L"].head_local - bones["finger5-1.L"].head_local
        for i, chain in enumerate(mh.FINGERS):
            along = (bones[chain[-1]].tail_local - bones[chain[0]].head_local).normalized()
            palm = across.cross(along).normalized()
            palm = -palm if palm.x > 0 else palm
            k = along.cross(palm).normalized() if i else bend(arm, chain[0], chain[1], tuple(palm))[0]
            for name in chain:
                turn(arm, name, k, angle if i else angle / 3)
    bpy.context.view_layer.update()


def closed_volume(V, tris):
    a, b, c = V[tris[:, 0]], V[tris[:, 1]], V[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def crossings(V, tris):
    tree = BVHTree.FromPolygons([tuple(v) for v in V], [tuple(t) for t in tris], all_triangles=True)
    return sum(1 for i, j in tree.overlap(tree) if i < j and not set(tris[i]) & set(tris[j]))


def hand_crossings(V, tris, labels):
    """The hand's crossing pairs split by whose faces cross: one finger crossing itself, two
    fingers meeting, a finger meeting the palm (labels: each face's finger 0-4, or -1 for
    the palm)."""
    tree = BVHTree.FromPolygons([tuple(v) for v in V], [tuple(t) for t in tris], all_triangles=True)
    out = {"itself": 0, "fingers": 0, "palm": 0}
    for i, j in tree.overlap(tree):
        if i < j and not set(tris[i]) & set(tris[j]):
            a, b = labels[i], labels[j]
            out["itself" if a == b and a >= 0 else "palm" if min(a, b) < 0 else "fingers"] += 1
    return out


def finger_labels(tris):
    """Each face's finger: the chain whose weights at its corners sum highest, if that is at
    least half of the corners' weight; else the palm (-1)."""
    body = mh.load()
    W = np.stack([body.chain_weight(ch) for ch in mh.FINGERS], axis=1)  # (verts, 5)
    Wf = W[tris].sum(axis=1)  # (faces, 5)
    best = Wf.argmax(axis=1)
    return np.where(Wf.max(axis=1) >= 0.5 * 3, best, -1)


def surface_points(V, tris, P):
    """Each point P on the rest body as (triangle, barycentric weights)."""
    tree = BVHTree.FromPolygons([tuple(v) for v in V], [tuple(t) for t in tris], all_triangles=True)
    idx, bary = [], []
    for p in P:
        loc, _, i, _ = tree.find_nearest(tuple(p))
        a, b, c = V[tris[i]]
        M = np.stack([b - a, c - a], axis=1)
        w = np.linalg.lstsq(M, np.array(loc) - a, rcond=None)[0]
        idx.append(i)
        bary.append((1 - w.sum(), w[0], w[1]))
    return np.array(idx), np.array(bary)


def centre_distance(arm, V, tris, idx, bary, K, M, names):
    """Per ring, the distance of its centre (followed on the body) from the nearest bone."""
    P = np.einsum("nk,nki->ni", bary, V[tris[idx]]).reshape(K, M, 3)
    c = P.mean(axis=1)
    mw = np.array(arm.matrix_world)
    best = np.full(K, np.inf)
    for n in names:
        pb = arm.pose.bones[n]
        h = (mw @ np.append(np.array(pb.head), 1.0))[:3]
        t = (mw @ np.append(np.array(pb.tail), 1.0))[:3]
        u = np.clip((c - h) @ (t - h) / ((t - h) @ (t - h)), 0, 1)
        best = np.minimum(best, np.linalg.norm(c - (h + u[:, None] * (t - h)), axis=1))
    return best


def pictures(scene, body, arm):
    """bench/results/character_bends.png: the elbow at 120 and the knee at 110 degrees, odeskin
    and LBS, with the bones drawn inside the see-through body."""
    import render_samples as rs
    r = scene.render
    r.resolution_x = r.resolution_y = 360
    r.use_stamp = True
    panels = []
    for case, angle, bone in (("elbow", 120, "lowerarm01.L"), ("knee", 110, "lowerleg01.L")):
        pose(arm, case, angle)
        scene.frame_set(1)
        target = arm.matrix_world @ arm.pose.bones[bone].head
        cam = scene.camera
        if case == "elbow":  # look along the elbow's axis, onto the plane it bends in
            back = bend(arm, "upperarm02.L", "lowerarm01.L", (0, -1, 0))[0]
            back = back if back.x > 0 else -back  # from outside the body
        else:
            back = Vector((1.0, 0.2, 0.0))
        cam.location = target + 2.0 * back.normalized()
        cam.rotation_euler = (-back).to_track_quat("-Z", "Y").to_euler()
        cam.data.ortho_scale = 0.45 if case == "elbow" else 0.9
        for m in ("odeskin", "LBS"):
            mode(body, m)
            r.stamp_note_text = f"{m}, {case} {angle}"
            path = ROOT / "bench" / "results" / f"_panel_{case}_{m}.png"
            rs.render_bones_panel(scene, 1, path)
            panels.append(rs.read_png(path))
            path.unlink()
    rs.write_png(ROOT / "bench" / "results" / "character_bends.png", rs.join_panels(panels))
    for m in scene.timeline_markers:
        m.camera = None


def main(argv=None):
    scene, body, arm = open_human()
    out = ["### The MakeHuman body: odeskin driving the character's mesh against the Armature modifier",
           ""]
    # --- frame time: the sample's animation, every rig live, against the Armature modifier alone
    frames = list(range(scene.frame_start, scene.frame_end + 1))
    rigs = skins(scene)
    from odeskin import live as odelive
    paths = sorted({odelive.single_pass_reason(s, scene) or "one evaluation" for s in rigs})
    chosen, odelive.SINGLE_PASS_MIN_OBJECTS = odelive.SINGLE_PASS_MIN_OBJECTS, 0  # both paths
    best = {}

    def take_turns(rows):  # the rows take turns, the best of 3 rounds of each
        for _ in range(3):
            for row in rows:
                for s in rigs:  # "still": the Surface Deforms follow skins that are not rebuilt
                    s.odeskin.live = row not in ("arm", "still")
                    s.odeskin.single_pass = row is not False
                mode(body, "LBS" if row == "arm" else "odeskin")
                best[row] = min(best.get(row, np.inf), time_frames(scene, frames, repeat=1))
    take_turns(("arm", "still", True, False))
    for s in rigs:
        s.odeskin.live, s.odeskin.single_pass = True, True
    odelive.SINGLE_PASS_MIN_OBJECTS = chosen
    # the same rigs bound again with the paper's plain formulation (no contact, no pressure):
    # what any ODE skin solved in the frame handler costs, rig by rig
    for s in rigs:
        st = s.odeskin
        scene.odeskin.use_caps = st.use_caps
        chain = [n for n in st.bound_chain.split("\n") if n]
        assert bpy.ops.odeskin.bind(armature=arm.name, bones=",".join(chain), curve=st.curve.name,
                                    skin=s.name, subdivisions=st.subdivisions, model=st.model,
                                    formulation="PLAIN") == {"FINISHED"}
    take_turns(("arm", "plain"))
    scene, body, arm = open_human()  # the sample as saved, for the shapes below
    t_arm = best["arm"]
    out += ["#### Frame time of the whole character, ms (frame_set, best of 3 runs of the sample's "
            f"{len(frames)} frames; both paths forced, the rigs' own: {'; '.join(paths)})", "",
            markdown(["body vertices", "odeskin rigs", "Armature modifier alone",
                      "odeskin, one evaluation (every rig live, driving the mesh)", "ratio",
                      "odeskin, written after the evaluation", "ratio",
                      "the Surface Deforms alone (skins not rebuilt)", "ratio",
                      "the rigs bound with the paper's plain formulation", "ratio"],
                     [[f"{len(body.data.vertices):,}", len(rigs), f"{t_arm:.2f}",
                       f"{best[True]:.2f}", f"{best[True] / t_arm:.2f}",
                       f"{best[False]:.2f}", f"{best[False] / t_arm:.2f}",
                       f"{best['still']:.2f}", f"{best['still'] / t_arm:.2f}",
                       f"{best['plain']:.2f}", f"{best['plain'] / t_arm:.2f}"]]), ""]
    # --- the shape of the limbs
    if arm.animation_data:
        arm.animation_data.action = None
    scene.frame_set(1)
    pose(arm, "rest", 0)
    mode(body, "odeskin")
    body.data.calc_loop_triangles()
    tris = np.array([tuple(t.vertices) for t in body.data.loop_triangles])
    rest = evaluated(body)
    rest_volume = closed_volume(rest, tris)
    limb = {}
    for key, (skin_name, names) in LIMBS.items():
        skin = bpy.data.objects[skin_name]
        from odeskin import live as odelive
        rig = odelive.evaluator(skin).rig
        R = rig.rest_rings
        K, M = R.shape[:2]
        c = R.mean(axis=1)
        caps = np.concatenate([[c[0]], [c[-1]]])
        # the skin tube's rest volume: its side and two centroid fans
        V = np.vstack([R.reshape(-1, 3), caps])
        quads = [(k * M + m, k * M + (m + 1) % M, (k + 1) * M + (m + 1) % M, (k + 1) * M + m)
                 for k in range(K - 1) for m in range(M)]
        t = [(a, b, cc) for a, b, cc, d in quads] + [(a, cc, d) for a, b, cc, d in quads]
        t += [(K * M, (m + 1) % M, m) for m in range(M)]
        t += [(K * M + 1, (K - 1) * M + m, (K - 1) * M + (m + 1) % M) for m in range(M)]
        vol = abs(closed_volume(V, np.array(t)))
        w = mh.load().chain_weight(names)
        faces = tris[(w[tris] > 0.05).any(axis=1)]
        idx, bary = surface_points(rest, tris, R.reshape(-1, 3))
        limb[key] = dict(names=names, volume=vol, faces=faces, idx=idx, bary=bary, K=K, M=M,
                         clearance=bone_clearance(arm, rest, tris, names),
                         centres=centre_distance(arm, rest, tris, idx, bary, K, M, names))
    cases = [("elbow", a, "arm") for a in ELBOW] + [("knee", a, "leg") for a in KNEE] + [("fingers", 90, None)]
    rows = {m: [] for m in ("odeskin", "LBS", "DQS")}
    for case, angle, key in cases:
        pose(arm, case, angle)
        for m in rows:
            mode(body, m)
            scene.frame_set(1)
            V = evaluated(body)
            if key is None:  # the hand: crossings among the fingers' faces only, split by whose
                w = mh.load().chain_weight([n for ch in mh.FINGERS for n in ch])
                faces = tris[(w[tris] > 0.05).any(axis=1)]
                c = hand_crossings(V, faces, finger_labels(faces))
                rows[m].append((case, angle, "", f"{sum(c.values())}: a finger itself {c['itself']}, "
                                f"between fingers {c['fingers']}, finger and palm {c['palm']}", "", ""))
                continue
            L = limb[key]
            dv = (closed_volume(V, tris) - rest_volume) / L["volume"]
            rows[m].append((case, angle, f"{100 * dv:+.1f} %", crossings(V, L["faces"]),
                            f"{bone_clearance(arm, V, tris, L['names']) / L['clearance']:.2f}",
                            f"{1000 * (centre_distance(arm, V, tris, L['idx'], L['bary'], L['K'], L['M'], L['names']) - L['centres']).max():.0f}"))
    pictures(scene, body, arm)
    mode(body, "odeskin")
    header = ["pose", "bend (deg)", "limb volume change", "intersecting pairs",
              "bone-to-skin distance / rest", "largest move of a ring centre away from the bones (mm)"]
    for m, label in (("odeskin", "odeskin (Elbow, the default), driving the body's mesh"),
                     ("LBS", "Armature modifier, MakeHuman weights (LBS)"),
                     ("DQS", "Armature modifier, MakeHuman weights, Preserve Volume (DQS)")):
        out += [f"#### {label}", "", markdown(header, rows[m]), ""]
    text = "\n".join(out)
    print(text)
    (ROOT / "bench" / "results" / "character.md").write_text(text + "\n")


if __name__ == "__main__":
    run_main(main)
