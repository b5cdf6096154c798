"""The bones' keep-out: no skin nearer a bone of a joint than BONE_CLEARANCE of its rest clearance.

After the plane step, once the pressure is known: a push off each bone of the joint, radially
from it, then the skin a push moved is pushed off the other bone again, while any moves (at
most KEEP_OUT_PASSES times): flesh cannot pass through bone.  A push that carries skin past its
side's wall (near the joint, where the bones meet on the plane) is undone along the plane's
normal, down to the wall; and since a row may lie in the contact of two joints (a twist joint
inside the thigh, whose contact reaches the knee's rows), every side is brought back onto its
wall once all the joints have pushed.
"""
from __future__ import annotations

import numpy as np

from .common import _run

BONE_CLEARANCE = 0.5  # the skin keeps at least this fraction of a bone's rest clearance
KEEP_OUT_PASSES = 12  # at most this many pushes again off each bone of a joint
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
            last = [None, None]  # the rows each bone's push moved
            for k in range(2):
                rows = self._near(s, i, k, Mrel, bones, f, free)
                last[k] = self._push(Y, rows, s, i, k, bones, f) if len(rows) else rows
                if len(last[k]):
                    free = free.copy()
                    free[last[k]] = True  # moved: tested in full for the other bone
                    moved[last[k]] = True
                    touched = True
            # a push off one bone may bring skin nearer the other: the rows it moved are
            # pushed off the other again, while any move
            for _ in range(KEEP_OUT_PASSES):
                if not len(last[1]):
                    break
                for k in range(2):
                    last[k] = self._push(Y, last[1 - k], s, i, k, bones, f) if len(last[1 - k]) else last[1 - k]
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

    @staticmethod
    def _push(Y, rows, s, i, k, bones, f):
        """Push the vertices of Y's rows nearer bone k of joint i than its keep-out distance
        out to it, radially from the bone; the rows that moved."""
        need = BONE_CLEARANCE * s.clearance[k] * f["scale"][i]
        h, ab = bones[i, k, 0], bones[i, k, 1] - bones[i, k, 0]
        ab2 = max(float(ab @ ab), 1e-300)
        # squared distances from the segment h + u ab, 0 <= u <= 1, as
        # |q|^2 - 2 u (ab . q) + u^2 |ab|^2 with q = x - h, by two products
        Z = Y[:, _run(rows)]  # a view where the rows are one run: pushed in place
        Zf = Z.reshape(3, -1)  # (a copy where Z is not contiguous)
        w, hz = np.array((ab, h)) @ Zf  # one pass over the points for both products
        w -= ab @ h
        u = np.minimum(np.maximum(w / ab2, 0.0), 1.0)
        dd = np.einsum("ij,ij->j", Zf, Zf) - 2.0 * hz + h @ h - u * (2.0 * w - u * ab2)
        # a vertex at the keep-out distance to rounding (a push put it there) is clear of it:
        # the passes off one bone and then the other stop the same way at any armature scale
        # (pushed again for a rounding error, the bench limb bent 131 degrees and twisted 179
        # came out 0.76 mm apart at 1 m and at 10 m)
        lim = need * need * (1.0 - 1e-9)
        if dd.min() >= lim:
            return rows[:0]
        close = (dd < lim).nonzero()[0]
        e = Zf[:, close] - h[:, None] - ab[:, None] * u[close]  # from the nearest point
        dist = np.sqrt((e * e).sum(axis=0))
        push = f["fade"][i] * np.maximum(need / np.maximum(dist, 1e-300) - 1.0, 0.0)
        if s.two is not None:
            # rows at the joint, held on the bisecting plane from both sides: once the bones
            # meet near it (RELEASE_FROM to RELEASE_TO degrees between them, as the membrane
            # lets go) the crease's skin lies between the bones and is not pushed off one of
            # them, which would throw it across the other's side (the joint's row of an
            # elliptic limb bent 142 degrees about a slant axis: 68 mm, and the order left a
            # fold)
            at = np.broadcast_to(s.two[rows][:, None], (len(rows), Z.shape[2])).reshape(-1)[close]
            if at.any():
                push = np.where(at, push * (1.0 - released(f["bones"][i])), push)
        Zf[:, close] += e * push
        # a push near the joint, where the bones meet on the bisecting plane, may carry skin
        # past its side's wall: it is brought back onto the wall, along the plane's normal
        # (rows at the joint, drawn towards the plane from both sides, have no wall)
        n, wall = f["n"][i], s.wall[rows].reshape(-1)[close] * f["scale"][i]
        sig = np.broadcast_to(s.sig[rows], (len(rows), Z.shape[2])).reshape(-1)[close]
        past = sig * (n @ Zf[:, close] - n @ f["J"][i]) - wall
        if s.two is not None:
            past[np.broadcast_to(s.two[rows][:, None], (len(rows), Z.shape[2])).reshape(-1)[close]] = 0.0
        if past.max() > 0.0:
            Zf[:, close] -= np.outer(n, sig * np.maximum(past, 0.0))
        if not np.may_share_memory(Zf, Y):
            Y[:, rows] = Zf.reshape(Z.shape)
        return rows[np.unique(close // Z.shape[2])]
