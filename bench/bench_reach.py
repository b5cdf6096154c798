"""Joint Reach against the physical reference: how far from a joint its patch reaches.

    python bench/bench_reach.py

The Elbow puts a joint's key rings Joint Reach local radii either side of it; beyond them the
skin rides rigidly on its bone.  A solid limb's flesh moves over a longer stretch (Saint-Venant:
a disturbance at a joint dies out over about a diameter), so a longer reach lets the patch
follow the FEM's gentle bends; but a longer patch cuts a strong bend's corner more and needs
more of the pressure, and it leaves less of a short bone rigid.  For each joint with a cached
FEM reference (bench/bench_physics.py) and each reach: the default's RMS surface distance to the
FEM over the best of the Armature rows (LBS, DQS, Centers of Rotation) at 30-120 degrees, the
whole surface and its two halves, and the crossing pairs and narrowest ring at 120 and 150.
The key rings are rings of the curve, so two reaches that pick the same rings give the same
skin (the column of key rings says which).
"""
from __future__ import annotations

import numpy as np

from common import HUMAN_JOINTS, SAMPLE_JOINTS, human_limb, markdown, sample_limb
import bench_quality as bq

REACHES = (1.0, 1.25, 1.5, 2.0, 2.5)


def limbs():
    yield "bench limb", bq.two_bone_limb
    for s in SAMPLE_JOINTS:
        yield f"{s} ({SAMPLE_JOINTS[s][1]})", lambda s=s: sample_limb(s)
    for j in HUMAN_JOINTS:
        if (bq.ROOT / "bench" / "results" / "fem" / f"{j}.npz").exists():
            yield j.replace("_", " "), lambda j=j: human_limb(j)


def main(argv=None):
    for label, make in limbs():
        rows = []
        for reach in REACHES:
            limb = make()
            objs, table, poses, _, _, _, _ = bq.quality(limb, reach=reach)
            from odeskin import live
            L = live.evaluator(objs[bq.DEFAULT]).rig.layout
            p = int(np.flatnonzero((L.patch_parent != L.patch_child) & (L.patch_child == limb["bone"]))[0])
            ph = limb["physics"]
            cols = [a for a in bq.FEM_ANGLES if a in ph[bq.DEFAULT]]
            if not cols:
                break
            ratio = []
            for part in range(3):
                best = {a: min(v[a][part] for k, v in ph.items() if not k.startswith("odeskin") and a in v) for a in cols}
                ratio.append(" / ".join(f"{ph[bq.DEFAULT][a][part] / best[a]:.2f}" for a in cols))
            t = table[bq.DEFAULT]
            whole = " / ".join(f"{ph[bq.DEFAULT][a][0] * 1000:.2f}" for a in cols)
            rows.append([f"{reach:g}", f"{L.key_rings[p]}, {L.key_rings[p + 1]}", whole] + ratio
                        + [f"{t['120 deg bend'][2]} / {t['150 deg bend'][2]}",
                           f"{100 * t['120 deg bend'][1]:.0f} / {100 * t['150 deg bend'][1]:.0f} %"])
            print(f"  measured {label} at reach {reach:g}", flush=True)
        if not rows:
            continue
        angles = " / ".join(str(a) for a in cols)
        print(f"\n### {label}: the default at each Joint Reach (bends {angles} degrees)\n")
        print(markdown(["Joint Reach (local radii)", "its key rings", "whole surface, mm", "whole / best Armature row",
                        "outer half / best", "inner half / best", "crossing pairs at 120 / 150",
                        "narrowest ring at 120 / 150"], rows))


if __name__ == "__main__":
    from common import run_main
    run_main(main)
