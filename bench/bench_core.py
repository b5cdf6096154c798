"""Microseconds per evaluation (force model + solve) in odeskin.core, no Blender.

    python bench/bench_core.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from odeskin.core import Evaluator, Rig  # noqa: E402
from tests.kit import limbs  # noqa: E402

SIZES = {8: "8,256", 32: "32,832", 128: "131,136"}  # subdivisions -> vertices (64 around, 17 rings)


def limb():
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=17, n_points=64, radius=0.15, bulge=0.3)
    return rings, h, t, m


def make(model, formulation):
    rings, h, t, m = limb()
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=formulation)
    if model != "LINEAR":
        theta = 1.4 if model == "INTERPOLATION" else 0.35
        pose = limbs.bend_pose(m, h, [0, theta])
        target = Evaluator(rig, 1).evaluate(pose)
        c = target.mean(axis=1, keepdims=True)
        target = target + 0.05 * (target - c)
        rig.set_pose_shape(target, pose, model)
    return rig, h, m


def time_eval(ev, poses, repeat=3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for p in poses:
            ev.evaluate(p)
        best = min(best, (time.perf_counter() - t0) / len(poses))
    return best * 1e6


def main():
    rows = []
    for model in ("LINEAR", "INTERPOLATION", "EXTRAPOLATION"):
        for form in ("JOINT_FRAME", "PLAIN"):
            rig, h, m = make(model, form)
            poses = [limbs.bend_pose(m, h, [0.1 * np.sin(k), 1.2 * np.sin(0.3 * k)]) for k in range(40)]
            cells = []
            for sub in SIZES:
                ev = Evaluator(rig, sub, dtype=np.float32)
                n = ev.n_rows * rig.rest_rings.shape[1]
                cells.append(time_eval(ev, poses))
                assert n == int(SIZES[sub].replace(",", ""))
            rows.append((model, form, cells))
    print("| model | formulation | " + " | ".join(f"{v} verts (us)" for v in SIZES.values()) + " |")
    print("| --- | --- | " + " | ".join("---:" for _ in SIZES) + " |")
    for model, form, cells in rows:
        print(f"| {model.lower()} | {form.lower()} | " + " | ".join(f"{c:,.0f}" for c in cells) + " |")


if __name__ == "__main__":
    main()
