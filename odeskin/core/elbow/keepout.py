"""The bones' keep-out: no skin nearer a bone of a joint than BONE_CLEARANCE of its rest clearance.

After the plane step, once the pressure is known: the least push that clears both bones of the
joint (each bone's keep-out a capsule round it, to first order), then again on the skin it
moved, while any moves (at most KEEP_OUT_PASSES times): flesh cannot pass through bone.  Skin
too near one bone goes out radially from it; skin squeezed between two bones that close on it
goes out between them.  (Pushed off one bone and then the other, it was thrown onto the other
bone's axis and from there in a direction a hair of the pose decided: the bench limb bent
134.9 degrees at Resolution 8 had a crease vertex 160 mm off where 134.85 and 134.95 put it.)
A push that carries skin past its side's wall (near the joint, where the bones meet on the
plane) is undone along the plane's normal, down to the wall; and since a row may lie in the
contact of two joints (a twist joint inside the thigh, whose contact reaches the knee's rows),
every side is brought back onto its wall once all the joints have pushed.
"""
from __future__ import annotations

import numpy as np


BONE_CLEARANCE = 0.5  # the skin keeps at least this fraction of a bone's rest clearance
# at most this many pushes off a joint's bones: each clears both to first order, and the
# capsules' curvature (and the wall the skin is held back onto) leaves a remainder the next
# takes.  After 8 / 12 / 24 passes the bench limb's skin (33 x 32 at Resolution 2, and 17 x 64
# at Resolution 8) bent 120-160 degrees is at most 0.5 / 0.3 / 0.07 mm from where 400 put it
KEEP_OUT_PASSES = 12
# the angle between a joint's bones over which its rows at the joint are let go (membrane.py)
RELEASE_FROM, RELEASE_TO = 115.0, 125.0


def bones_angle(ends) -> float:
    """The angle in degrees between a joint's posed bones (ends (2, 2, 3): each bone's head
    and tail), 0 straight."""
    da, db = ends[0, 1] - ends[0, 0], ends[1, 1] - ends[1, 0]
    return float(np.degrees(np.arccos(np.clip(da @ db / np.sqrt((da @ da) * (db @ db)), -1, 1))))


def ramp(theta, lo, hi) -> float:
    """0 up to lo, 1 from hi, linear between."""
    return min(max((theta - lo) / (hi - lo), 0.0), 1.0)


def released(ends) -> float:
    """How far a joint's rows at the crease are let go, 0 to 1, for its posed bones' ends
    (2, 2, 3): 0 up to RELEASE_FROM degrees between the bones, 1 from RELEASE_TO."""
    return ramp(bones_angle(ends), RELEASE_FROM, RELEASE_TO)


class KeepOut:
    """The Elbow's keep-out step (a mixin of Elbow)."""

    def _keep_out(self, X, Mrel, f):
        """No skin nearer a bone of a joint than BONE_CLEARANCE of its rest clearance.

        A row that one bone carries rigidly and the contact has not moved keeps its rest
        shape: for the bone that carries it, its rest clearance, and for another bone a bound
        from its centre and radius, so only rows that bound does not clear are tested."""
        bones = f["bones"]
        f["moved"] = []  # per side: the rows this joint's patch, plane step and pushes moved
        f["touched"] = []  # per side: whether its plane step or a push moved anything
        for i, s in enumerate(f["sides"]):
            Y = X[:, s.rows]
            free = f["hit"][i] | (s.carrier < 0)  # rows no longer a rigid copy of their rest
            moved = f["hit"][i] | s.own
            touched = bool(f["hit"][i].any())
            # the least push that clears both bones (_push_at), then back onto the wall; again
            # on the vertices that moved, while any move
            rows = np.union1d(self._near(s, i, 0, Mrel, bones, f, free),
                              self._near(s, i, 1, Mrel, bones, f, free))
            C = Y.shape[2]
            at = (rows[:, None] * C + np.arange(C)).ravel()  # their vertices, flat
            for _ in range(KEEP_OUT_PASSES):
                if not len(at):
                    break
                at = self._push_at(Y, at, s, i, bones, f)  # a vertex that did not move is clear
                if len(at):
                    moved[np.unique(at // C)] = True
                    touched = True
            f["moved"].append(moved)
            f["touched"].append(touched)
            if not isinstance(s.rows, slice):
                X[:, s.rows] = Y
        # a row may lie in the contact of two joints (a thigh's twist joint and the knee): a
        # push off one joint's bones is undone at its own wall only, so it may carry skin past
        # the other joint's; every side is brought back onto its wall
        for i, s in enumerate(f["sides"]):
            if not f["touched"][i]:
                continue
            Y = X[:, s.rows]
            n, Jn = f["n"][i], f["n"][i] @ f["J"][i]
            past = s.sig * (np.einsum("i,irm->rm", n, Y) - Jn) - s.wall * f["scale"][i]
            if s.two is not None:
                past[s.two] = 0.0
            if past.max() > 0.0:
                Y -= n[:, None, None] * (s.sig * np.maximum(past, 0.0))[None]
                if not isinstance(s.rows, slice):
                    X[:, s.rows] = Y

    def _near(self, s, i, k, Mrel, bones, f, free):
        """Side s's rows that may come nearer bone k of joint i than its keep-out distance:
        those that are not a rigid copy of their rest and the rigid rows of another bone
        whose centre and radius do not clear it."""
        need = BONE_CLEARANCE * s.clearance[k] * f["scale"][i]
        h, ab = bones[i, k, 0], bones[i, k, 1] - bones[i, k, 0]
        ab2 = max(float(ab @ ab), 1e-300)
        test = free.copy()
        for b, rows, c0, rho in s.groups:
            if b == self._jbones[i, k]:
                continue  # it carries these rows: they keep their rest clearance
            R = Mrel[b, :3, :3]
            stretch = f["stretch"][b]
            qc = R @ c0 + (Mrel[b, :3, 3] - h)[:, None]
            ec = qc - ab[:, None] * np.minimum(np.maximum((ab @ qc) * (1.0 / ab2), 0.0), 1.0)
            test[rows] |= np.sqrt((ec * ec).sum(axis=0)) - stretch * rho < need
        return test.nonzero()[0]

    @classmethod
    def _push(cls, Y, rows, s, i, bones, f):
        """_push_at on every vertex of Y's rows; the rows that moved."""
        C = Y.shape[2]
        at = cls._push_at(Y, (np.asarray(rows)[:, None] * C + np.arange(C)).ravel(), s, i, bones, f)
        return np.unique(at // C)

    @staticmethod
    def _push_at(Y, at, s, i, bones, f):
        """Push the vertices `at` of Y (flat indices over its rows and columns) nearer a bone of
        joint i than its keep-out distance out to it, off both bones at once, then back onto the
        wall; the vertices that moved.

        Each bone's keep-out is a capsule round it: a vertex d short of it (d = need - distance,
        negative where clear) is clear once it has moved by at least d along its direction
        from the bone (to first order).  The push is the least move that does that for both
        bones: radially off the one bone it is too near, exactly to its keep-out distance,
        unless that carries it into the other bone's; then out between them (from a vertex at
        the joint, where both bones end, the larger of the two radial pushes).  It moves
        continuously with the pose: pushed off one bone and then the other, skin squeezed
        between two closing bones was thrown onto the other's axis and from there in a
        direction a hair of the pose decided."""
        C = Y.shape[2]
        r, col = np.divmod(at, C)
        Zf = Y[:, r, col]  # (3, n): a copy, written back where it moved
        two = s.two[r] if s.two is not None else None
        short, unit = [], []
        for k in range(2):
            need = BONE_CLEARANCE * s.clearance[k] * f["scale"][i]
            h, ab = bones[i, k, 0], bones[i, k, 1] - bones[i, k, 0]
            ab2 = max(float(ab @ ab), 1e-300)
            # squared distances from the segment h + u ab, 0 <= u <= 1, as
            # |q|^2 - 2 u (ab . q) + u^2 |ab|^2 with q = x - h, by two products
            w, hz = np.array((ab, h)) @ Zf  # one pass over the points for both products
            w -= ab @ h
            u = np.minimum(np.maximum(w / ab2, 0.0), 1.0)
            dd = np.einsum("ij,ij->j", Zf, Zf) - 2.0 * hz + h @ h - u * (2.0 * w - u * ab2)
            e = Zf - h[:, None] - ab[:, None] * u  # from the nearest point
            dist = np.sqrt(np.maximum(dd, 0.0))
            d = need - dist
            # a vertex at the keep-out distance to rounding (a push put it there) is clear of
            # it: the passes stop the same way at any armature scale (pushed again for a
            # rounding error, the bench limb bent 131 degrees and twisted 179 came out 0.76 mm
            # apart at 1 m and at 10 m)
            clear = dd >= need * need * (1.0 - 1e-9)
            d[clear] = np.minimum(d[clear], 0.0)
            short.append(d)
            unit.append(e * (1.0 / np.maximum(dist, 1e-300)))
        d0, d1 = short
        if max(d0.max(), d1.max()) <= 0.0:
            return at[:0]
        c = np.einsum("ij,ij->j", unit[0], unit[1])
        # the least move m with m . unit_k >= d_k for both bones: none, off one bone, or off both
        a = np.where(d0 > 0.0, d0, 0.0)
        b = np.zeros_like(a)
        one = (d0 > 0.0) & (d0 * c >= d1)
        other = ~one & (d1 > 0.0) & (d1 * c >= d0)
        a[other], b[other] = 0.0, d1[other]
        both = ~one & ~other & ((d0 > 0.0) | (d1 > 0.0))
        if both.any():
            # the two bones on either side of it: out between them.  Where the directions from
            # them are within 6 degrees of opposite (a joint closed flat on the skin between),
            # the move is taken as if they were 6 degrees off (1 - c^2 held at 0.01: at most
            # about 20 times the deeper push), and the next pass goes on from there
            det = np.maximum(1.0 - c[both] ** 2, 1e-2)
            a[both] = np.maximum(d0[both] - c[both] * d1[both], 0.0) / det
            b[both] = np.maximum(d1[both] - c[both] * d0[both], 0.0) / det
        scale = np.full(a.shape, f["fade"][i])
        if two is not None:
            # rows at the joint, held on the bisecting plane from both sides: once the bones
            # meet near it (RELEASE_FROM to RELEASE_TO degrees between them, as the membrane
            # lets go) the crease's skin lies between the bones and is not pushed off them,
            # which would throw it across the other's side (the joint's row of an elliptic limb
            # bent 142 degrees about a slant axis: 68 mm, and the order left a fold)
            scale[two] *= 1.0 - released(f["bones"][i])
        a *= scale
        b *= scale
        close = np.flatnonzero((a > 0.0) | (b > 0.0))
        if not len(close):
            return at[:0]
        Zf[:, close] += unit[0][:, close] * a[close] + unit[1][:, close] * b[close]
        # a push near the joint, where the bones meet on the bisecting plane, may carry skin
        # past its side's wall: it is brought back onto the wall, along the plane's normal
        # (rows at the joint, drawn towards the plane from both sides, have no wall)
        n, wall = f["n"][i], s.wall[r[close], col[close]] * f["scale"][i]
        sig = s.sig[r[close], 0]
        past = sig * (n @ Zf[:, close] - n @ f["J"][i]) - wall
        if two is not None:
            past[two[close]] = 0.0
        if past.max() > 0.0:
            Zf[:, close] -= np.outer(n, sig * np.maximum(past, 0.0))
        Y[:, r[close], col[close]] = Zf[:, close]
        return at[close]
