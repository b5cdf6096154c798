"""Twist: each cross-section of a twisted joint turns in its own plane.

The child bone's twist about its own axis is split off; the joint's patch is solved with the
swing alone, then each of its rows is turned through its share of the twist about the line
through its own centre along the limb (a forearm's skin twists along the limb).

Where the shares grow along the patch depends on the bend (crease_shares).  Straight, they
follow the patch's blend, steepest at the joint and flat at both key rows.  Bent, the rows at
the joint lie pressed on each other in the crease, a few millimetres apart on the inside of the
bend. Two neighbouring rows turned by different shares there are sheared against each other by
the radius times the difference, far more than the room between them.  Skin held in a crease
does not shear, so the twist is taken up by the free skin near the key rows instead.  From
CREASE_FROM to CREASE_TO degrees of bend the shares go over to u + sin(2 pi u) / (2 pi), which
is flat at the joint and steepest at the key rows.  The bench limb was bent 60-150 degrees about
six axes and twisted by up to +-90 degrees, 144 poses each for the round and the elliptic limb.
With the blend's shares it crossed itself in 112 / 506 pairs (round / elliptic, summed); with
these shares, 36 / 160; with the membrane's steps for a twist as well (membrane.py), 0 / 19.
"""
from __future__ import annotations

import numpy as np

from .. import transforms as tf
from ..joints import orthonormal

TWIST_ONSET = np.radians(0.5)  # a joint's twist beyond this turns its patch's rows (see _twists)
# the bends over which a twist's shares go from the patch's blend to a crease's (crease_shares):
# from 30 degrees, about where the two sides of the bench limb's crease begin to press on each
# other (its contact begins at 20-35 degrees, round or elliptic), to 60, where the rows at its
# joint lie pressed on the wall.  Over 45 to 90 degrees the half-blended shares left the
# elliptic limb bent 66-77 degrees and twisted 40-57 crossing itself (4 of 200 random poses).
CREASE_FROM = np.radians(30.0)
CREASE_TO = np.radians(60.0)


def creased(bend):
    """How far joints bent by `bend` radians (a number or an array) have closed their creases
    on themselves, 0 to 1: a smooth step from CREASE_FROM to CREASE_TO (a twist's shares, and
    the membrane's steps for a twist, go over as it does)."""
    x = np.clip((np.asarray(bend, float) - CREASE_FROM) / (CREASE_TO - CREASE_FROM), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def crease_shares(w, u, bend):
    """The twist's share of each row of a joint's patch (rows,): w is the patch's blend at the
    rows, u their patch parameter (0 at the parent's key row, 1 at the child's) and bend the
    joint's bend in radians.  Both end at 0 and 1 and grow monotonically along the patch. The
    blend has zero slope at both key rows.  u + sin(2 pi u) / (2 pi) has zero slope at the joint
    (u = 1/2, where the crease is), twice the mean slope at the key rows, and is symmetric about
    the joint."""
    k = float(creased(bend))
    if k == 0.0:
        return w
    return (1.0 - k) * w + k * (u + np.sin(2.0 * np.pi * u) * (0.5 / np.pi))


class Twist:
    """The Elbow's twist step (a mixin of Elbow)."""

    def _twists(self, Mrel, fade):
        """Per joint: the child bone's twist about its own axis relative to the parent, in
        (-pi, pi], times the joint's fade and less TWIST_ONSET (joints,), the child's motion
        with that twist taken off (joints, 4, 4), and the joint's bend (joints,): the angle the
        child's direction turns through relative to its parent."""
        b = self._jbones
        Q = np.linalg.solve(Mrel[b[:, 0], :3, :3], Mrel[b[:, 1], :3, :3])
        if np.abs(Q @ np.swapaxes(Q, -1, -2) - np.eye(3)).max() > 1e-6:  # scale on one bone
            Q = orthonormal(Q)
        bend = np.arccos(np.clip(np.einsum("ji,jik,jk->j", self.dir_b, Q, self.dir_b), -1.0, 1.0))
        tau = tf.twist_angles(Q, self.dir_b) * fade
        # the first TWIST_ONSET of a twist is left to the patch's blend, as before there was
        # any twist (a blend between rings turned by that much keeps all but 3e-6 of their
        # area), so the rounding of a bone's matrices (float32, a rest pose bent about a
        # tilted axis: 1e-4 radians) does not stir the crease
        tau = np.sign(tau) * np.maximum(np.abs(tau) - TWIST_ONSET, 0.0)
        T = np.broadcast_to(np.eye(4), (len(b), 4, 4)).copy()
        T[:, :3, :3] = tf.exp_rotation(-tau[:, None] * self.dir_b)
        h = np.asarray(self.rig.heads, float)[b[:, 1]]
        T[:, :3, 3] = h - np.matmul(T[:, :3, :3], h[..., None])[..., 0]
        return tau, np.matmul(Mrel[b[:, 1]], T), bend

    def _twist_rows(self, X, X1, i, tau, Mb, w):
        """Joint i's segment rows X (3, rows, M + 1), solved with the child's swing only, turned
        through their share w (rows,) of the twist tau, in place, and the pressure's response
        X1 with them (the contact then acts on the twisted skin): each row about the line
        through its own centre along the limb, which
        turns to the child bone's own axis as w goes to 1 (the child's key row takes all of
        the twist about its bone, so it meets the rigid rows beyond it; w has zero slope at
        both key rows, so the skin stays smooth there).  A forearm's skin twists along the
        limb, each cross-section turning in its own plane: turned about the joint instead,
        the patch's rings would be blended between two rings turned against each other, and
        collapse like a wrapped sweet (to 25 % of their area at 170 degrees)."""
        c = X[:, :, :-1].mean(axis=2)  # (3, rows) the rows' centres
        t = np.gradient(c, axis=1)
        t /= np.maximum(np.sqrt((t * t).sum(axis=0)), 1e-300)
        db = Mb[:3, :3] @ self.dir_b[i]
        db /= max(float(np.sqrt(db @ db)), 1e-300)
        hb = Mb[:3, :3] @ np.asarray(self.rig.heads, float)[self._jbones[i, 1]] + Mb[:3, 3]
        foot = hb[:, None] + db[:, None] * (db @ (c - hb[:, None]))
        k = w ** 4  # the axis stays each section's own until near the child's key row
        a = (1.0 - k) * t + k * db[:, None]
        a /= np.maximum(np.sqrt((a * a).sum(axis=0)), 1e-300)
        P = (1.0 - k) * c + k * foot
        R = tf.exp_rotation((a * (w * tau))[:, :-1].T)  # (rows, 3, 3), the child's key row as it is
        P = P[:, :-1, None]
        X[:, :-1] = np.einsum("rij,jrm->irm", R, X[:, :-1] - P) + P
        X1[:, :-1] = np.einsum("rij,jrm->irm", R, X1[:, :-1])
