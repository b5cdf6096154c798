"""Contact: the soft wall on the plane bisecting the bend, and its give.

Near a joint (within CONTACT_REACH joint radii, or, for skin that stands further from its
bone, within that many times its own distance from the bone's line; FREE_REACH where no other
joint's contact reaches that skin), skin of the parent side
may not cross the plane that bisects the bent joint, nor skin of the child side (the crease
on the inside of a bend).  The plane is a soft wall, WALL_WIDTH row spacings wide (or the
crease room, where that is wider): along its normal, each side is mapped by a strictly
increasing function that is the identity up to a width short of the wall and approaches the
wall past it, so a side that did not pass through itself still does not, the two sides keep a
small gap (CREASE_GAP), and skin nearer the plane at rest than the width keeps that room.  The
wall gives, as flesh does: each ring that it flattens gets the area it lost back, as an
offset outward from the ring's centre at its points RESTORE_CLEAR to twice that wall widths
and more clear of the wall (rings the wall moves by less than GIVE_ONSET of its width keep
what they lose), so the flesh a crease squeezes bulges beside it rather than piling up in the
joint.  In the joint's own patch the offset is the area over the whole ring's perimeter, and
the pressure holds the rest of the patch's volume; beyond its key rings, where no pressure
reaches, a ring gets all of it back through its points clear of the wall (at most
GIVE_BEYOND times that offset each): flesh is incompressible, and a forearm laid on its upper
arm lost the flesh its rows pressed on the wall (the MakeHuman elbow's contact rows, bent
150 degrees with the driven body's 14 mm crease room, kept 86 % of their volume and the body
lost 12 % of the arm's; now 95 % and 4 %).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .common import _P1, _P2, _run
from .pressure import SECANT_COLUMNS

# contact acts on skin within this many joint radii of the joint (see above): a point h from
# its bone's line and d along it from the joint reaches the bisecting plane once
# d < h tan(beta / 2), so 5 radii hold the skin that meets the other side of a joint bent up
# to 2 atan(5) = 157 degrees (further, the neighbouring joints' patches would be reached: on
# the horse rear leg a straight joint's side then reached into the hock's crease)
CONTACT_REACH = 5.0
# where no other joint's contact reaches, it goes on to this many: a joint bent to
# 2 atan(6) = 161 degrees lays the limb's far parts on each other (the bench limb's round
# section, bent 160 degrees, met itself 0.88 m from the joint, 5.9 radii, and crossed there)
FREE_REACH = 6.0
WALL_WIDTH = 0.5  # the soft wall's width, in row spacings
CREASE_GAP = 0.2  # the gap each side of a crease keeps short of the plane, in row spacings
GIVE_ONSET = 0.1  # the give acts on rings the wall moves by more than this many wall widths
RESTORE_CLEAR = 1.5  # the plane step's give acts from this many wall widths short of the wall
# a ring of the contact beyond the joint's own patch gets all the area the wall took back
# through its points clear of the wall, each moved at most this many times the offset of a
# give shared by the whole ring (see _restore)
GIVE_BEYOND = 3.0


@dataclass
class _Side:
    """One joint's contact rows (indices into the active rows) and their constants."""
    rows: object          # slice or index array into the active rows
    sig: np.ndarray       # (R, 1): +1 parent side, -1 child side, +1 at the joint (two-sided)
    two: np.ndarray       # (R,) bool: rows at the joint, drawn towards the plane from both sides
    wall: np.ndarray      # (R, M + 1): the signed distance from the plane each vertex may reach
    width: float          # the soft wall's width
    clearance: np.ndarray  # (2,): rest clearance of the skin from the parent and child bone
    carrier: np.ndarray = None  # (R,): the bone carrying each row rigidly, -1 for none
    groups: tuple = ()    # (bone, rows it carries, their rest centres (3, n), rest radii (n,))
    wall_min: np.ndarray = None  # (R,): each row's lowest wall
    order: tuple = ()     # the rows' order along the plane's normal (Elbow._order_steps)
    own: np.ndarray = None  # (R,) bool: the rows of the joint's own patch
    close_steps: int = 0  # the membrane's further steps once the joint closes (membrane.close_steps)
    twist_steps: int = 40  # and once it is twisted (membrane.twist_steps; TWIST_STEPS at least)
    parts: dict = field(default_factory=dict, repr=False)  # subset()'s, by rows

    def subset(self, lo, hi):
        """The side's constants for its rows lo:hi (for the plane step on part of it), kept
        for the next frames (the rows in contact change little from frame to frame)."""
        part = self.parts.get((lo, hi))
        if part is None:
            if len(self.parts) > 64:
                self.parts.clear()
            two = self.two[lo:hi] if self.two is not None else None
            part = self.parts[(lo, hi)] = _Side(None, self.sig[lo:hi], two if two is not None and two.any() else None,
                                                self.wall[lo:hi], self.width, self.clearance)
        return part


class Wall:
    """The Elbow's plane step and its give (a mixin of Elbow)."""

    @staticmethod
    def _soft(s, dist, scale, fade):
        """The plane step's displacement along the plane's normal for signed distances dist
        (R, M + 1) of side s's vertices from the plane."""
        a = s.width * scale
        t = s.sig * dist - s.wall * scale  # how far a vertex is past its wall
        # the soft wall: the identity up to a before the wall, then -a^2 / (t + 2a), an
        # increasing map onto (wall - a, wall); strictly monotone along n, so a side that
        # did not pass through itself does not after
        tt = np.maximum(t, -a)
        g = -a * a / (tt + 2 * a) - tt  # the soft wall minus the identity
        if s.two is not None:  # rows at the joint: a * t / (a + |t|), towards the plane
            t2 = t[s.two]
            g[s.two] = a * t2 / (a + np.abs(t2)) - t2
        g *= s.sig * fade
        return g

    @staticmethod
    def _restore(n, Y, s, dist, g, scale, gmax=None, beyond=None):
        """The plane step's give: each ring of Y (3, R, C + 1) (wrapped), pressed by the step
        g (R, C + 1) along the plane's normal n, gets back the area the step took from
        it, as an offset of that area over the ring's perimeter (as a scale about the ring's
        centre: that offset over its mean radius) at its points clear of the wall (the flesh a
        crease squeezes bulges beside it).
        dist: the signed distances from the plane after the step.  Only what is lost is given
        back, and the rows at the joint, drawn to the plane from both sides, keep theirs.
        gmax: each row's largest |g|, where known.  beyond: the rows (R,) past the joint's own
        patch, which get all the area they lost back through their points clear of the wall
        (GIVE_BEYOND)."""
        a = s.width * scale
        # a ring the step moves by less than GIVE_ONSET wall widths loses next to nothing:
        # it is given nothing, and the give grows to all it lost by twice that
        gm = (np.abs(g).max(axis=1) if gmax is None else gmax) * (1.0 / (GIVE_ONSET * a))
        take = gm > 1.0
        if s.two is not None:
            take &= ~s.two
        sel = take.nonzero()[0]
        if not len(sel):
            return
        at = _run(sel)
        C = Y.shape[2] - 1
        # the area lost, on every row it takes and SECANT_COLUMNS points of each ring (on a
        # spread of the rows, linear between them, the spread moved as a row came in or left,
        # and the give of the others jumped: 6 mm on the bench limb's crease between 140.5 and
        # 140.525 degrees at Resolution 8)
        cs = C // SECANT_COLUMNS if C > SECANT_COLUMNS and C % (C // SECANT_COLUMNS) == 0 else 1
        Zs = Y[:, at, ::cs]
        Z = np.concatenate([Zs, Zs - n[:, None, None] * g[sel, ::cs]], axis=1)  # and before
        qa, qb = Z[:, :, :-1], Z[:, :, 1:]
        S = np.matmul(qa.transpose(1, 0, 2), qb.transpose(1, 2, 0))  # (rows, 3, 3): sum qa_j qb_k
        Av = (S[:, _P1, _P2] - S[:, _P2, _P1]).T  # twice the vector areas (sum of qa x qb)
        A = np.sqrt(np.einsum("ir,ir->r", Av, Av))
        ks = len(sel)
        lost = A[ks:] - A[:ks]
        if not (lost > 0.0).any():
            return
        E = qb[:, :ks] - qa[:, :ks]
        perimeter = np.sqrt(np.einsum("irm,irm->rm", E, E)).sum(axis=1)
        # the offset delta = lost area / perimeter, taken as a scale about the ring's centre
        # by delta over the ring's mean radius (perimeter / 2 pi)
        grow = np.maximum(lost, 0.0) * (np.pi / np.maximum(perimeter * perimeter, 1e-300)) \
            * np.minimum(gm[sel] - 1.0, 1.0)
        # how far each point is short of its wall: nothing within RESTORE_CLEAR wall widths,
        # all from twice as far
        t = s.sig[at] * dist[at, :-1] - s.wall[at, :-1] * scale
        w = np.minimum(np.maximum(t * (-1.0 / (RESTORE_CLEAR * a)) - 1.0, 0.0), 1.0)
        P = Y[:, at, :-1]
        e = P - P.sum(axis=2, keepdims=True) * (1.0 / C)  # outward from the ring's centre
        if beyond is not None and beyond[sel].any():
            # beyond the patch: the offset that gives back all of the area through the points
            # clear of the wall, from the area's rate along each point's move (dA/dP = 1/2
            # (P+ - P-) x a, a the ring's unit vector area), against a give of the whole ring
            Va = np.cross(e, np.roll(e, -1, axis=2), axis=0).sum(axis=2)
            Va /= np.maximum(np.sqrt((Va * Va).sum(axis=0)), 1e-300)
            dA = 0.5 * np.cross(np.roll(P, -1, axis=2) - np.roll(P, 1, axis=2), Va[:, :, None], axis=0)
            rate = np.einsum("irm,irm->r", e * w, dA)
            whole = np.einsum("irm,irm->r", e, dA)
            gain = np.where(rate * GIVE_BEYOND > whole, whole / np.maximum(rate, 1e-300), GIVE_BEYOND)
            grow = np.where(beyond[sel], grow * gain, grow)
        e *= grow[:, None] * w
        P += e
        if isinstance(at, slice):  # P is a view
            Y[:, at, -1] = P[:, :, 0]
        else:
            Y[:, at, :-1] = P
            Y[:, at, -1] = P[:, :, 0]

    def _press(self, X, f):
        """The plane step of the contact on X (3, rows, M + 1), in place; records the rows of
        each side it moved in f["hit"].  A rigid row whose centre and radius keep it short of
        the soft wall's onset is not touched."""
        J, n, Mrel = f["J"], f["n"], f["Mrel"]
        f["hit"] = []
        f["depth"] = []  # per side: each row's largest plane step, in wall widths
        for i, s in enumerate(f["sides"]):
            Y = X[:, s.rows]
            a = s.width * f["scale"][i]
            Jn = n[i] @ J[i]
            test = s.carrier < 0
            for b, rows, c0, rho in s.groups:
                R = Mrel[b, :3, :3]
                stretch = f["stretch"][b]
                dc = (n[i] @ R) @ c0 + (n[i] @ Mrel[b, :3, 3] - Jn)
                test[rows] |= s.sig[rows, 0] * dc + stretch * rho - s.wall_min[rows] * f["scale"][i] > -a
            moved = np.zeros(len(test), bool)
            depth = np.zeros(len(test))
            idx = test.nonzero()[0]
            if len(idx):  # the rows from the first tested to the last (the plane step is the
                lo, hi = int(idx[0]), int(idx[-1]) + 1  # identity on the others among them)
                Z = Y[:, lo:hi]
                t = s if hi - lo == len(test) else s.subset(lo, hi)
                dist = (n[i] @ Z.reshape(3, -1)).reshape(Z.shape[1:]) - Jn
                g = self._soft(t, dist, f["scale"][i], f["fade"][i])
                Z += n[i][:, None, None] * g
                gmax = np.abs(g).max(axis=1)
                self._restore(n[i], Z, t, dist + g, g, f["scale"][i], gmax,
                              None if s.own is None else ~s.own[lo:hi])
                moved[lo:hi] = gmax > 1e-12 * a
                depth[lo:hi] = gmax * (1.0 / a)
            f["hit"].append(moved)
            f["depth"].append(depth)
            if not isinstance(s.rows, slice):
                X[:, s.rows] = Y
