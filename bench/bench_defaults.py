"""The defaults on limbs no sample was tuned on: the MakeHuman body's right arm and right leg,
skinned from a script exactly as the README's "Skin a character's arm" does (Rings from Mesh
with its own ring count, Bind, Drive Mesh), at Resolution 2 and 4.

    python bench/bench_defaults.py      (./run bench defaults)

The elbow and the knee bent to 90 and 120 degrees between their bones (the left limbs' poses of
bench_character.py, mirrored); crossing pairs of triangles that share no vertex (mathutils BVH
overlap), on the hidden skin mesh and on the body's faces the chain weights (what is rendered).
"""
from __future__ import annotations

import numpy as np

from common import bpy, markdown, run_main, world_vertices
from bench_character import crossings, pose
from bench_compiled import open_sample, triangles

from tests.kit import makehuman as mh

LIMBS = (("right arm", "upperarm01.R", "lowerarm02.R", "elbow"),
         ("right leg", "upperleg01.R", "lowerleg02.R", "knee"))
ANGLES = (90, 120)
RESOLUTIONS = (2, 4)


def main():
    rows = []
    for label, root, tip, case in LIMBS:
        for res in RESOLUTIONS:
            scene, body, _ = open_sample()
            arm = bpy.data.objects["HumanRig"]
            if arm.animation_data:
                arm.animation_data.action = None
            # the README's script
            assert bpy.ops.odeskin.rings_from_mesh(mesh="Human", armature="HumanRig", root_bone=root,
                                                   tip_bone=tip) == {"FINISHED"}
            assert bpy.ops.odeskin.bind(subdivisions=res) == {"FINISHED"}
            skin = bpy.data.objects[scene.odeskin.curve.name + ".skin"]
            assert bpy.ops.odeskin.drive_mesh(skin=skin.name, mesh="Human") == {"FINISHED"}
            from odeskin import live
            K, M = live.evaluator(skin).rig.rest_rings.shape[:2]
            chain = [root, root.replace("01", "02"), tip.replace("02", "01"), tip]
            near = mh.load().chain_weight(chain) > 0.05
            faces = triangles(body)
            faces = faces[near[faces].any(axis=1)]
            stris = triangles(skin)
            got = []
            for a in ANGLES:
                pose(arm, case, a, side="R")
                got.append((crossings(world_vertices(skin), stris), crossings(world_vertices(body), faces)))
            rows.append([label, f"{K} x {M}", res, " / ".join(str(g[0]) for g in got),
                         " / ".join(str(g[1]) for g in got)])
            print(f"  measured {label} at Resolution {res}", flush=True)
    print("### The defaults on limbs no sample was tuned on (the README's script)\n")
    print(markdown(["limb", "rings x points (Rings from Mesh's own)", "resolution",
                    "crossing pairs of the skin at 90 / 120 degrees",
                    "crossing pairs of the body's limb faces at 90 / 120 degrees"], rows))


if __name__ == "__main__":
    run_main(main)
