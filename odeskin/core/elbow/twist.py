"""Twist: each cross-section of a twisted joint turns in its own plane.

The child bone's twist about its own axis is split off; the joint's patch is solved with the
swing alone, then each of its rows is turned through its share of the twist about the line
through its own centre along the limb (a forearm's skin twists along the limb).
"""
from __future__ import annotations

import numpy as np

from .. import transforms as tf
from ..joints import orthonormal

TWIST_ONSET = np.radians(0.5)  # a joint's twist beyond this turns its patch's rows (see _twists)


class Twist:
    """The Elbow's twist step (a mixin of Elbow)."""

    def _twists(self, Mrel, fade):
        """Per joint: the child bone's twist about its own axis relative to the parent, in
        (-pi, pi], times the joint's fade and less TWIST_ONSET (joints,), and the child's
        motion with that twist taken off (joints, 4, 4)."""
        b = self._jbones
        Q = np.linalg.solve(Mrel[b[:, 0], :3, :3], Mrel[b[:, 1], :3, :3])
        if np.abs(Q @ np.swapaxes(Q, -1, -2) - np.eye(3)).max() > 1e-6:  # scale on one bone
            Q = orthonormal(Q)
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
        return tau, np.matmul(Mrel[b[:, 1]], T)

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
