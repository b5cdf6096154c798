"""Scale: bind a 200k-vertex skin and scrub it, reporting bind time and memory.

    python bench/bench_scale.py [--frames 300]
"""
from __future__ import annotations

import argparse
import resource
import time

from common import bpy, fresh, limbs, make_armature, make_curve, markdown


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * resource.getpagesize() / 2 ** 20


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=300)
    a = ap.parse_args(argv)
    scene = fresh()
    arm, names = make_armature([1.0, 1.0, 1.0])
    rings, *_ = limbs.tube([1.0, 1.0, 1.0], n_rings=26, n_points=64, radius=0.15, bulge=0.3)
    curve = make_curve(rings)
    for j, (f, ang) in enumerate(((1, 0.0), (a.frames, 1.4))):
        for n, k in zip(names[1:], (1.0, 0.6)):
            pb = arm.pose.bones[n]
            pb.rotation_mode = "XYZ"
            pb.rotation_euler = (k * ang, 0.2 * ang, 0.0)
            pb.keyframe_insert("rotation_euler", frame=f)
    scene.frame_set(1)
    rss0 = rss_mb()
    t0 = time.perf_counter()
    res = bpy.ops.odeskin.bind(armature=arm.name, root_bone=names[0], curve=curve.name, subdivisions=125)
    bind_s = time.perf_counter() - t0
    assert res == {"FINISHED"}
    skin = bpy.data.objects[curve.name + ".skin"]
    nv = len(skin.data.vertices)
    for f in range(1, 21):
        scene.frame_set(f)  # warm up
    rss_start = rss_mb()
    samples = []
    t0 = time.perf_counter()
    for f in range(1, a.frames + 1):
        scene.frame_set(f)
        if f % 50 == 0:
            samples.append((f, rss_mb()))
    per_frame = (time.perf_counter() - t0) / a.frames * 1000
    rss_end = rss_mb()
    print(f"\n### Scale: {nv:,} skin vertices ({len(rings)} rings x 64 points, 3 bones)\n")
    print(markdown(["bind (s)", "frame_set (ms)", "RSS before bind (MB)", "RSS after warm-up (MB)",
                    f"RSS after {a.frames} frames (MB)", "growth over the frames (MB)", "peak RSS (MB)"],
                   [(f"{bind_s:.2f}", f"{per_frame:.2f}", f"{rss0:.0f}", f"{rss_start:.0f}",
                     f"{rss_end:.0f}", f"{rss_end - rss_start:+.1f}", f"{peak_mb():.0f}")]))
    print("\n" + markdown(["frame", "RSS (MB)"], [(f, f"{m:.1f}") for f, m in samples]))
    assert not skin.odeskin.status.startswith("Error"), skin.odeskin.status


if __name__ == "__main__":
    from common import run_main
    run_main(main)
