"""The thinning: flesh stretched round the outside of a bent joint draws in towards its bones.

Bent, a joint's flesh is stretched along the limb round the outside of the bend and squeezed
on its inside.  A solid stretched by lambda along a line contracts across it by
lambda^-nu, nu its Poisson's ratio (FLESH_POISSON: soft tissue is nearly incompressible;
0.45 is the physical reference's, bench/fem.py).  Each line of the skin along the limb (a
column) over a joint's patch gives its stretch lambda, its length over its rest length
between the rows next to the patch's key rows, measured before the joint's twist: a twist winds the lines into
helices, a shear that leaves the flesh as thick as it was.  lambda is taken at 1 where a line
is shortened: there the flesh meets the other side of the crease, the contact holds it, and
it goes along the limb rather than out.  Each vertex of the patch then moves towards the
centroid of its row, to lambda^(-nu s(u)) of its distance, with
s(u) = sin^2(pi u) along the patch: 1 at the joint and 0, with zero slope, at the key rows,
where the skin rides its bones rigidly.

Measured against the reference (the bench limb bent 90 degrees): the outer skin in the plane
bisecting the joint lies 91 mm from the joint in the solid, 127 mm without this step and 97 mm
with it at nu = 0.45 (the rest radius is 150 mm; tests/core/test_elbow_thinning.py).  What leaves the
patch goes along the limb: between two planes across the bones at the key rings the solid
keeps 91.5 / 91.2 % of its rest volume there at 90 / 120 degrees, this step 90.8 / 87.9 % and
the skin without it 99.1 / 96.1 % (bench/results/quality.md, volume in space); the solid makes
the rest up beyond the key rings, where this skin rides its bones, so the limb as a whole
keeps a little less than the solid's.
"""
from __future__ import annotations

import numpy as np

FLESH_POISSON = 0.45  # the physical reference's Poisson's ratio (Thinning's value to match it)


def column_lengths(X):
    """Each column's length (M + 1,) along the rows of X (3, rows, M + 1) but its two end
    rows (the key rows, which ride their bones: the child's with its twist, the patch's rows
    before it with its swing only)."""
    D = np.diff(X[:, 1:-1], axis=1)
    return np.sqrt((D * D).sum(axis=0)).sum(axis=0)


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
        they are equally near)."""
        nu = self.thinning
        for i, sl in enumerate(d["segs"]):
            lam = stretch[i]
            if nu <= 0.0 or fade[i] <= 0.0 or not (lam > 1.0).any():
                continue
            X = XA[:, sl]
            k = np.exp(np.outer(-nu * fade[i] * d["thin_shape"][i], np.log(lam)))
            c = X[:, :, :-1].mean(axis=2, keepdims=True)
            XA[:, sl] = c + (X - c) * k
