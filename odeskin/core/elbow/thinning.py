"""The thinning: flesh stretched round the outside of a bent joint draws in, and what it gives
up goes along the limb.

Bent, a joint's flesh is stretched along the limb round the outside of the bend and squeezed
on its inside.  A solid stretched by lambda along a line contracts across it by
lambda^-nu, nu its Poisson's ratio (FLESH_POISSON: soft tissue is nearly incompressible;
0.45 is the physical reference's, bench/fem.py).  Each line of the skin along the limb (a
column) over a joint's patch gives its stretch lambda, its length over its rest length
between the rows next to the patch's key rows, measured before the joint's twist: a twist
winds the lines into helices, a shear that leaves the flesh as thick as it was.  lambda is
taken at 1 where a line is shortened: there the flesh meets the other side of the crease,
the contact holds it, and it goes along the limb rather than out.  Each vertex of the patch
then moves towards the centroid of its row, to lambda^(-nu s(u)) of its distance, with
s(u) = sin^2(pi u) along the patch: 1 at the joint and 0, with zero slope, at the key rows,
where the skin rides its bones rigidly.

Measured against the reference (the bench limb bent 90 degrees): the outer skin in the plane
bisecting the joint lies 90 mm from the joint in the solid, 126 mm without this step and 95 mm
with it at nu = 0.45 (the rest radius is 150 mm; tests/core/test_elbow_thinning.py).  What
leaves the patch goes along the limb: between two planes across the bones at the key rings the
solid keeps 91.5 / 91.2 % of its rest volume there at 90 / 120 degrees, this step 90.8 / 87.9 %
and the skin without it 99.1 / 96.1 % (bench/results/quality.md, volume in space), and the
solid makes it up further along, over the cores.  So the volume a joint's patch gave up goes to
its bands: the rows beyond each key ring, out to BAND key-ring distances from the joint (or to
the next joint's patch or the skin's end, where those come first), each scaled about its
centroid by 1 + a sin^2 (0 at the key ring and at the band's end, with zero slope), a the same
for both of a joint's bands, at most BAND_SWELL, and found so that their prisms gain what the
patch lost (a few per cent at 90 degrees) as its rows swept it (_swept_volume: the flesh of a
crease lying over itself before the contact parts it counts as flesh, where a closed volume
would count it negative and hide what the rows drawn in there gave up).  The limb as a whole
then keeps the volume the skin without the thinning keeps.
"""
from __future__ import annotations

import numpy as np

BAND = 3.0  # the bands that take the patch's lost volume reach this many key-ring distances from the joint
FLESH_POISSON = 0.45  # the physical reference's Poisson's ratio (Thinning's value to match it)
# the most a band swells, over its rows' radii: on the reference's limb the bands take what the
# patch gives up by 1-5 % (bent 30-150 degrees); bands cut short by the next joint or the
# skin's end (a finger's, between its knuckles) would otherwise take it as a lump, a fifth of
# the radius on the MakeHuman little finger closed into a fist, and what they cannot hold is
# given up
BAND_SWELL = 0.05


def column_lengths(X):
    """Each column's length (M + 1,) along the rows of X (3, rows, M + 1) but its two end
    rows (the key rows, which ride their bones: the child's with its twist, the patch's rows
    before it with its swing only)."""
    D = np.diff(X[:, 1:-1], axis=1)
    return np.sqrt((D * D).sum(axis=0)).sum(axis=0)


def _abs_mean(f0, f1):
    """The mean over a triangle of the size of a function linear from f0 at its apex to f1
    along its far edge (the area at distance s of the way out grows as s)."""
    mean = (f0 + 2.0 * f1) / 3.0
    s = f0 / np.where(f0 != f1, f0 - f1, 1.0)  # where it crosses 0, of the way out
    part = s * s * f0 / 3.0  # the integral of 2 s f from the apex to there
    crosses = (f0 > 0.0) != (f1 > 0.0)
    return np.where(crosses, np.abs(mean - 2.0 * part), np.abs(mean))


def _swept_volume(X, c):
    """The volume of flesh in the tube X (3, rows, M + 1) (wrapped) as its rows sweep it:
    each row's ring cut into wedges from its centroid c (3, rows, 1), each wedge's area times
    the tube's length there (the row's share, half at the two end rows): the mean over the
    wedge of the size of the spacing along the centroid line's direction, linear from the
    centroid's to its edge's.  On a bent patch it is the closed volume (Pappus, wedge by
    wedge); but where the patch's crease side lies over itself, before the contact steps part
    it, it counts that flesh as flesh, where the closed volume counts it negative: a row drawn
    in there would seem to gain, and the flesh the contact gives back there would be missed."""
    g = np.gradient(c[:, :, 0], axis=1)
    sc = np.sqrt((g * g).sum(axis=0))  # (rows,): the centroid line's spacing, along itself
    t = g / np.maximum(sc, 1e-300)
    sv = (np.gradient(X, axis=1) * t[:, :, None]).sum(axis=0)  # (rows, M + 1)
    se = 0.5 * (sv[:, :-1] + sv[:, 1:])
    V = X - c
    a = 0.5 * np.sqrt((np.cross(V[:, :, :-1], V[:, :, 1:], axis=0) ** 2).sum(axis=0))
    h = a * _abs_mean(np.broadcast_to(sc[:, None], se.shape), se)
    return float(h[1:-1].sum() + 0.5 * (h[0].sum() + h[-1].sum()))  # the end rows' half lengths


class Thinning:
    """The Elbow's thinning step (a mixin of Elbow)."""

    def _stretches(self, XA, swing, p, d, lscale):
        """Each joint's columns' stretch (M + 1,), at least 1, from its pressed patch in the
        active rows XA, or for a twisted joint from swing {joint: (X, X1)}, its patch by its
        swing and its response to a unit pressure, with its pressure p; lscale (joints,) the
        parent bone's scale (an armature scaled by s stretches nothing)."""
        out = []
        for i, sl in enumerate(d["segs"]):
            X = swing[i][0] + p[i] * swing[i][1] if i in swing else XA[:, sl]
            out.append(np.maximum(column_lengths(X) / (d["thin_rest"][i] * lscale[i]), 1.0))
        return out

    def _thin(self, XA, d, stretch, fade):
        """Each joint's patch drawn in by its columns' stretch, in place, at the flesh's
        Poisson's ratio self.thinning: each row towards its own centroid (the flesh's core
        there; the nearest point of the two bones would jump from one bone to the other where
        they are equally near).  Returns the volume each joint's patch gave up (joints,), as
        its rows swept it (_swept_volume)."""
        nu = self.thinning
        lost = np.zeros(len(d["segs"]))
        for i, sl in enumerate(d["segs"]):
            lam = stretch[i]
            if fade[i] <= 0.0 or not (lam > 1.0).any():
                continue
            X = XA[:, sl]
            k = np.exp(np.outer(-nu * fade[i] * d["thin_shape"][i], np.log(lam)))
            c = X[:, :, :-1].mean(axis=2, keepdims=True)
            Y = c + (X - c) * k
            lost[i] = _swept_volume(X, c) - _swept_volume(Y, c)
            XA[:, sl] = Y
        return lost

    def _bands(self, Xr, local):
        """Each joint's bands: the rows that ride a bone rigidly beyond each of its key rings,
        out to BAND times the key ring's distance from the joint and among the active rows
        (the joint's contact reaches that far), as (their active rows, the profile sin^2 over
        the band, the rows' rest ring area times their share of the length along the limb, the
        rows), each band's rows outwards from its key ring."""
        L, S = self.rig.layout, self.ev.sampling
        jp = self.joint_patches
        rigid = L.patch_parent[S.row_patch] == L.patch_child[S.row_patch]
        c = Xr.mean(axis=1)
        V = Xr - c[:, None]
        area = 0.5 * np.linalg.norm(np.cross(V, np.roll(V, -1, axis=1)).sum(axis=1), axis=1)
        out = []
        for i in range(len(jp)):
            J0 = self._joint[i]
            r0, r1 = self.seg[i]
            sides = []
            for key, d, rows in ((r0, -self._dirs[i, 0], np.arange(r0 - 1, -1, -1)),
                                 (r1, self._dirs[i, 1], np.arange(r1 + 1, len(c)))):
                S0 = float((c[key] - J0) @ d)
                if len(rows) == 0 or S0 <= 0.0:
                    continue
                s = (c[rows] - J0) @ d
                # on along the bone while the rows ride it rigidly, to BAND key-ring distances
                # or, nearer, the next joint's patch or the skin's end, which stay as they were
                n_run = np.argmax(~rigid[rows]) if (~rigid[rows]).any() else len(rows)
                stop = s[n_run] if n_run < len(rows) else s[-1]
                end = min(BAND * S0, float(stop))
                keep = (np.arange(len(rows)) < n_run) & (s < end)
                keep &= local[rows] >= 0  # rows the contact steps solve (all of them, as far out as the bands reach)
                rows, s = rows[keep], s[keep]
                if len(rows) == 0 or end <= S0:
                    continue
                t = (s - S0) / (end - S0)
                prof = np.sin(np.pi * t) ** 2
                ds = np.abs(np.gradient(np.concatenate([[S0], s]))[1:]) if len(s) > 1 else np.array([s[0] - S0])
                sides.append((local[rows], prof, area[rows] * ds, rows))
            out.append(sides)
        return out

    def _fill_bands(self, XA, d, lost, vscale):
        """The volume each joint's patch gave up, given to its bands: each band row scaled
        about its centroid by 1 + a prof, a the same for both bands of a joint, so that the
        bands' prisms (ring area times length) gain what the patch lost."""
        for i, sides in enumerate(d["thin_band"]):
            if lost[i] <= 0.0 or not sides:
                continue
            qa = sum(float((p * p * aw).sum()) for _, p, aw, _ in sides) * vscale[i]
            qb = 2.0 * sum(float((p * aw).sum()) for _, p, aw, _ in sides) * vscale[i]
            if qb <= 0.0:
                continue
            a = 2.0 * lost[i] / (qb + np.sqrt(qb * qb + 4.0 * qa * lost[i]))  # qa a^2 + qb a = lost
            a = min(a, BAND_SWELL)
            for k, p, _, _ in sides:
                Y = XA[:, k]
                c = Y[:, :, :-1].mean(axis=2, keepdims=True)
                XA[:, k] = c + (Y - c) * (1.0 + a * p)[None, :, None]
