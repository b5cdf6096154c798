"""The default joint (Elbow, linear model) over the space of inputs: bend axis, ring count and
points per ring, round and elliptic sections, twist, scale.  Core only (numpy), no Blender.

    python bench/bench_inputs.py      (./run bench inputs)

Crossing pairs are pairs of skin triangles that share no vertex and pass through each other
(tests/kit/contact.py, checked against Blender's BVHTree in tests/blender/test_joint.py).
"""
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT)]

from tests.core.test_elbow_inputs import elbow, make_limb, pose_of  # noqa: E402
from tests.kit import contact, metrics  # noqa: E402

AXES = range(0, 180, 15)  # the bend axis, degrees from the bone's X in the plane normal to it
LIMBS = [(1.0, 33, 32, 2), (1.8, 33, 32, 2), (1.0, 17, 24, 4), (1.8, 17, 24, 4), (1.0, 24, 20, 2), (1.8, 24, 20, 2)]


def crossings(ev, bend, axis, twist=0.0):
    return contact.grid_crossings(ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, bend, axis, twist)))


HALVINGS = 6  # a half-degree step halved this many times: 0.0078 degrees, the forearm's tip 0.14 mm


def jump(skin, a, b):
    """What is left of the move between parameters a and b (skin(x): the skin at x) after
    halving the step HALVINGS times, keeping the half that moves more (m): a jump stays whole
    however small the step, a motion (however fast) shrinks with it."""
    Xa, Xb = skin(a), skin(b)
    for _ in range(HALVINGS):
        c = 0.5 * (a + b)
        Xc = skin(c)
        if np.abs(Xc - Xa).max() >= np.abs(Xb - Xc).max():
            b, Xb = c, Xc
        else:
            a, Xa = c, Xc
    return float(np.linalg.norm(Xb - Xa, axis=-1).max())


def jumps_table():
    """The largest jump over half-degree steps of the bend and of the twist, on a grid of poses."""
    print("\n### Jumps: a half-degree step of the bend or of the twist halved six times (to 0.008 degrees, "
          "where the forearm's tip moves 0.14 mm); the largest move of any vertex left, in mm, over the "
          "steps from each pose (bent about X and about an axis 31 degrees off it); a motion leaves a "
          "fraction of a millimetre, a jump its own size\n")
    bends, twists = (30, 60, 90, 120, 135, 150), (-90, -60, -30, 0, 30, 60, 90)
    print("| limb | bend | " + " | ".join(f"twist {t}" for t in twists) + " |")
    print("|---|---|" + "---|" * len(twists))
    from tests.core.test_elbow_inputs import fine_limb
    for name, ev in (("round 33 x 32, Resolution 2", elbow(*make_limb())),
                     ("elliptic 33 x 32, Resolution 2", elbow(*make_limb(ellipse=1.8))),
                     ("round 17 x 64, Resolution 8", fine_limb())):
        m, h = ev.rig.rest_pose, ev.rig.heads
        for b in bends:
            cells = []
            for t in twists:
                worst = 0.0
                for axis in (0.0, 31.0):
                    worst = max(worst,
                                jump(lambda x: ev.evaluate(pose_of(m, h, x, axis, t)), b, b + 0.5),
                                jump(lambda x: ev.evaluate(pose_of(m, h, b, axis, x)), t, t + 0.5))
                cells.append(f"{1000 * worst:.1f}")
            print(f"| {name} | {b} | " + " | ".join(cells) + " |", flush=True)


# limbs sliced into few rings and many points, and finer meshes, bent and turned as a forearm turns
TURN_LIMBS = [(17, 24, 2), (17, 32, 2), (17, 32, 4), (17, 64, 2), (17, 64, 4), (17, 64, 8), (25, 32, 2),
              (33, 32, 2), (33, 64, 4)]
TURN_BENDS = (30, 60, 90, 120, 150)


def forearm_table():
    print("\n### A forearm's turn on limbs of any ring count: the bench limb sliced into 17-33 rings of "
          "24-64 points at Resolution 2-8, bent about 4 axes 45 degrees apart and twisted -90 / -45 / 45 / "
          "90 degrees; crossing pairs summed over those 16 poses (how many of them cross)\n")
    print("| rings x points | resolution | section | " + " | ".join(f"{b} deg" for b in TURN_BENDS)
          + " | all |")
    print("|---|---|---|" + "---|" * (len(TURN_BENDS) + 1))
    for nr, npt, sub in TURN_LIMBS:
        for ell in (1.0, 1.8):
            ev = elbow(*make_limb(n_rings=nr, n_points=npt, ellipse=ell), sub)
            cells, total = [], 0
            for b in TURN_BENDS:
                c = [crossings(ev, b, a, t) for a in (0, 45, 90, 135) for t in (-90, -45, 45, 90)]
                cells.append(f"{sum(c)} ({sum(1 for x in c if x)})")
                total += sum(c)
            print(f"| {nr} x {npt} | {sub} | {'round' if ell == 1.0 else 'elliptic'} | " + " | ".join(cells)
                  + f" | {total} |", flush=True)


def main():
    print("## The default joint over the space of inputs\n")
    print("### Bend axis: the bench limb (two 1 m bones, radius 150 mm), round or elliptic (1.8), bent about "
          "12 axes 15 degrees apart in the plane normal to the bone; the most crossing pairs over them "
          "(how many axes cross)\n")
    bends = (60, 90, 120, 150, 160)
    print("| section | rings x points | resolution | " + " | ".join(f"{b} deg" for b in bends) + " |")
    print("|---|---|---|" + "---|" * len(bends))
    for ell, nr, npt, sub in LIMBS:
        ev = elbow(*make_limb(n_rings=nr, n_points=npt, ellipse=ell), sub)
        cells = []
        for b in bends:
            c = [crossings(ev, b, a) for a in AXES]
            cells.append(f"{max(c)} ({sum(x > 0 for x in c)})")
        print(f"| {'round' if ell == 1.0 else 'elliptic'} | {nr} x {npt} | {sub} | " + " | ".join(cells) + " |",
              flush=True)

    print("\n### Bent half a degree at a time from 0 to 160 degrees: the largest step of any vertex over the "
          "median step, in each 10-degree window (the worst window named), and the smallest ring area over "
          "rest at 150 degrees\n")
    print("| section | bend axis | worst window | its largest / median step | every window's ratio, 0-160 | "
          "smallest ring area at 150 deg |")
    print("|---|---|---|---|---|---|")
    for ell in (1.0, 1.8):
        ev = elbow(*make_limb(ellipse=ell))
        m, h = ev.rig.rest_pose, ev.rig.heads
        A0 = metrics.ring_areas(ev.evaluate(m))
        for axis in (0.0, 31.0, 60.0, 90.0):
            X = np.stack([ev.evaluate(pose_of(m, h, b, axis)) for b in np.arange(0.0, 160.25, 0.5)])
            steps = np.abs(np.diff(X, axis=0)).max(axis=(1, 2, 3))
            ratio = [float(steps[20 * w:20 * w + 20].max() / np.median(steps[20 * w:20 * w + 20])) for w in range(16)]
            w = int(np.argmax(ratio))
            area = (metrics.ring_areas(ev.evaluate(pose_of(m, h, 150.0, axis))) / A0).min()
            print(f"| {'round' if ell == 1.0 else 'elliptic'} | {axis:g} deg | {10 * w}-{10 * w + 10} deg | "
                  f"{ratio[w]:.1f} | " + " ".join(f"{r:.1f}" for r in ratio) + f" | {area:.2f} |", flush=True)

    print("\n### Twist of the child about its own axis: smallest ring area over rest / crossing pairs, on the "
          "bench limb of 33 rings of 32 points at Resolution 2 and of 17 rings of 64 points at Resolution 8\n")
    twists = (45, 90, 135, 170, 180, 190, 270, 359)
    from tests.core.test_elbow_inputs import fine_limb
    print("| limb | bend | " + " | ".join(f"{t} deg" for t in twists) + " |")
    print("|---|---|" + "---|" * len(twists))
    for name, ev, bends in (("33 x 32, Resolution 2", elbow(*make_limb()), (0, 30, 60, 120)),
                            ("17 x 64, Resolution 8", fine_limb(), (0, 30, 60, 90, 120))):
        A0 = metrics.ring_areas(ev.evaluate(ev.rig.rest_pose))
        for b in bends:
            cells = []
            for t in twists:
                X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, b, 0.0, t))
                cells.append(f"{(metrics.ring_areas(X) / A0).min():.2f} / {contact.grid_crossings(X)}")
            print(f"| {name} | {b} | " + " | ".join(cells) + " |", flush=True)

    print("\n### Scale: the limb modelled at scale s, posed (90 / 120 / 150 degrees about an axis 31 degrees "
          "off X, twisted 40), divided by s, against the 1 m limb\n")
    print("| s | largest difference / size |")
    print("|---|---|")
    one = elbow(*make_limb())
    for s in (0.01, 0.1, 10.0, 100.0):
        big = elbow(*make_limb(scale=s))
        worst = 0.0
        for b in (90, 120, 150):
            a = one.evaluate(pose_of(one.rig.rest_pose, one.rig.heads, b, 31.0, 40.0))
            c = big.evaluate(pose_of(big.rig.rest_pose, big.rig.heads, b, 31.0, 40.0))
            worst = max(worst, float(np.abs(c / s - a).max() / one.rig.size))
        print(f"| {s:g} | {worst:.1e} |", flush=True)
    forearm_table()
    jumps_table()


if __name__ == "__main__":
    main()
