"""Key tangents lengthened round the bend, and the joint's plane.

A Hermite curve whose end tangents keep their rest length cuts the corner of a bent joint and
loses volume; the skin of a bent limb wraps round the corner.  Both end tangents of a joint's
patch are scaled by 1 / cos(beta / 2), beta the bend (the angle the child bone's direction
turns through relative to its parent; twist does not count), which is the ratio of the
distance from the joint to the corner of the bent limb's outline to the limb radius.  At most
MAX_TANGENT_SCALE, its value at a bend of 127 degrees: once the two sides of a closing joint
press on each other (their rigid inner sides meet from about 113 degrees), the joint closes
about its crease like a hinge, and the flesh does not wrap out towards the outline's corner,
which runs off to infinity as the joint folds flat.  Lengthened further, the curves' middles
overshoot the crease and the narrowest section folds in: bent 150 degrees, the bench limb's
narrowest section kept 35 % of its area with the cap at 3, and keeps 66 % (at least 53 % about
any axis, round or elliptic); on every joint measured (bench/results/quality.md) the cap at 2
crossed the horse's knee in 9 pairs at 150 degrees, and at 2.5 the MakeHuman knee's narrowest
section kept 35 %.  Bends up to 127 degrees are not changed by it.
The same state gives the plane bisecting the bend (the contact's wall) and the direction
across the bend (the pressure's weight).
"""
from __future__ import annotations

import numpy as np

from .pressure import ACROSS_ONSET, PRESSURE_ACROSS

MAX_TANGENT_SCALE = 2.25  # 1 / cos(63.6 degrees): the lengthening at a bend of 127 degrees


class Tangents:
    """The Elbow's per-frame joint state (a mixin of Elbow)."""

    def _state(self, Mrel, fade):
        """Per joint, for bone motions Mrel: the tangent scale, the bisector plane (a point J
        and the unit normal n), the posed bones (joints, 2, 2, 3), and the volume scale of the
        parent bone (1 unless the armature is scaled)."""
        Mb = Mrel[self._jbones]  # (joints, 2, 4, 4)
        R, t = Mb[..., :3, :3], Mb[..., :3, 3]
        bones = np.matmul(self._ends, np.swapaxes(R, -1, -2)) + t[:, :, None, :]
        dirs = np.matmul(R, self._dirs[..., None])[..., 0]  # the posed bone directions
        n = dirs[:, 0] + dirs[:, 1]
        n /= np.maximum(np.sqrt((n * n).sum(axis=1, keepdims=True)), 1e-300)
        J = np.matmul(R[:, 0], self._joint[..., None])[..., 0] + t[:, 0]
        # the joint's bend beta: the child's direction against the parent's, in the parent's frame
        cosb = (self.dir_b * np.linalg.solve(R[:, 0], dirs[:, 1:2].transpose(0, 2, 1))[..., 0]).sum(axis=1)
        half = np.sqrt(np.minimum(np.maximum(0.5 * (1.0 + cosb), 1e-18), 1.0))  # cos(beta / 2)
        sc = 1.0 + fade * (np.minimum(1.0 / half, MAX_TANGENT_SCALE) - 1.0)
        vscale = np.abs(np.linalg.det(R[:, 0]))
        # across the bend: the unit direction in the bend plane normal to n (the inside and
        # outside of the bend), with the share of the pressure's weight it carries, all in by
        # ACROSS_ONSET degrees between the bones (the direction is not defined when straight)
        du = dirs / np.maximum(np.sqrt((dirs * dirs).sum(axis=2, keepdims=True)), 1e-300)
        o = du[:, 0] - du[:, 1]
        o2 = (o * o).sum(axis=1)
        o *= (PRESSURE_ACROSS * np.minimum(o2 / (2.0 - 2.0 * np.cos(np.radians(ACROSS_ONSET))), 1.0)
              / np.maximum(np.sqrt(o2), 1e-300))[:, None]
        return sc, J, n, bones, vscale, o
