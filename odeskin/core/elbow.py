"""The elbow formulation: a joint that bends like a limb round its bones.

The layout puts key rings 1.5 local radii either side of each joint (patches.plan with
keys="JOINT"), so the skin beyond them rides rigidly on its bone (but for the contact below,
on the inside of a strong bend): every patch inside a bone is the rest patch moved by that
bone (its key rings, tangents and force all move with it, and the ODE is covariant).  The
patch across a joint is solved in world space like the paper's plain formulation (rigid key rings and tangents, forces transformed by
eq. 1) with three additions, each a force or a boundary condition of the same ODE:

* Key tangents lengthened round the bend.  A Hermite curve whose end tangents keep their
  rest length cuts the corner of a bent joint and loses volume; the skin of a bent limb
  wraps round the corner.  Both end tangents of a joint's patch are scaled by
  1 / cos(beta / 2), beta the bend (the angle the child bone's direction turns through
  relative to its parent; twist does not count), which is the ratio of the distance from the
  joint to the corner of the bent limb's outline to the limb radius.  At most 3.
* Pressure.  A uniform force p along each curve vertex's outward normal (the rest ring's
  radial direction, transformed like every other force): the ODE's answer to it is the beam's
  u^2 (1 - u)^2 / 24 bump, and p is chosen per joint each frame so that the closed volume
  between the patch's key rings stays at its rest value (two secant steps, with the contact
  below applied in each).
* Contact.  Near a joint (within 3 joint radii), skin of the parent side may not cross the
  plane that bisects the bent joint, nor skin of the child side (the crease on the inside of
  a bend), and no skin comes nearer a bone of the joint than half that bone's rest clearance.
  The plane is a soft wall: along its normal, each side is mapped by a strictly increasing
  function that is the identity up to a width short of the wall and approaches the wall past
  it, so a side that did not pass through itself still does not, the two sides keep a small
  gap, and skin nearer the plane at rest than the width keeps that room.  It acts on rigid
  rows too: from about 113 degrees the rigid inner sides of the two bones would meet.

With a model that has a pose shape, the tangent lengthening, the pressure and the contact fade
out as the joint's ratio goes from 0 to 1, so the rest, final and adjacent shapes come back exactly.
"""
from __future__ import annotations

import numpy as np

from . import beam

MAX_TANGENT_SCALE = 3.0
BONE_CLEARANCE = 0.5  # the skin keeps at least this fraction of a bone's rest clearance
CONTACT_REACH = 3.0  # contact acts on skin within this many joint radii of the joint


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _segment_distance(P, h, t):
    """Distance of points P (..., 3) from the segment h-t, and the nearest points on it."""
    ab = t - h
    u = np.clip(((P - h) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    foot = h + u[..., None] * ab
    return np.linalg.norm(P - foot, axis=-1), foot


class Elbow:
    """Per-evaluator constants of the elbow formulation and its per-frame solve."""

    def __init__(self, ev):
        rig = ev.rig
        L, S = rig.layout, ev.sampling
        self.rig, self.ev = rig, ev
        nr, P = len(S.row_u), L.n_patches
        H = beam.hermite_basis(S.row_u)
        lengths = L.patch_length()[S.row_patch]
        rows = np.arange(nr)
        Hd2 = np.zeros((nr, 2 * P))  # one tangent per patch end (lengthened in joint patches)
        Hd2[rows, 2 * S.row_patch] = H[:, 1] * lengths
        Hd2[rows, 2 * S.row_patch + 1] = H[:, 3] * lengths
        self.W = np.hstack([ev.Hm, Hd2, ev.Ag])
        self.joint_patches = jp = np.flatnonzero(L.patch_parent != L.patch_child)
        self.row_in_joint = np.isin(S.row_patch, jp)
        rest_slots = rig.rest_rings[L.slot_ring]
        self.normal = _unit(rest_slots - rest_slots.mean(axis=1, keepdims=True))
        self.slot_in_joint = np.isin(L.slot_patch, jp).astype(float)
        d = _unit(np.asarray(rig.tails, float) - np.asarray(rig.heads, float))
        self.dir_a, self.dir_b = d[L.patch_parent[jp]], d[L.patch_child[jp]]
        # rows of each joint patch's closed segment, key row to key row
        rr = S.ring_rows[L.key_rings]
        self.seg = [(int(rr[p]), int(rr[p + 1])) for p in jp]
        self.row_joint = np.full(nr, -1)
        for i, p in enumerate(jp):
            self.row_joint[S.row_patch == p] = i
        self._rest = {}  # per rigidity: rest volumes, rest plane offsets, bone clearances
        self.pressure = np.zeros(len(jp))  # the last frame's pressure per joint (p / D)

    # ------------------------------------------------------------ geometry
    def _volumes(self, X, origin):
        """Closed volume of each joint patch's segment (side surface and its two key rings)."""
        out = np.empty(len(self.seg))
        for i, (r0, r1) in enumerate(self.seg):
            Y = X[r0:r1 + 1] - origin[i]
            a, b = Y[:-1], Y[1:]
            a2, b2 = np.roll(a, -1, axis=1), np.roll(b, -1, axis=1)
            side = (np.einsum("rmi,rmi->", a, np.cross(a2, b2)) + np.einsum("rmi,rmi->", a, np.cross(b2, b)))
            caps = 0.0
            for row, sgn in ((Y[0], -1.0), (Y[-1], 1.0)):
                c = row.mean(axis=0)
                caps += sgn * np.einsum("i,mi->", c, np.cross(row, np.roll(row, -1, axis=0)))
            out[i] = (side + caps) / 6.0
        return out

    def _planes(self, Mrel):
        L = self.rig.layout
        jp = self.joint_patches
        Ra, Rb = Mrel[L.patch_parent[jp], :3, :3], Mrel[L.patch_child[jp], :3, :3]
        Jh = np.concatenate([L.joint_point[jp], np.ones((len(jp), 1))], axis=1)
        J = np.einsum("pij,pj->pi", Mrel[L.patch_parent[jp], :3, :], Jh)
        n = _unit(np.einsum("pij,pj->pi", Ra, self.dir_a) + np.einsum("pij,pj->pi", Rb, self.dir_b))
        return J, n

    def _bones(self, Mrel):
        """Posed heads and tails of each joint's two bones: (joints, 2, 2, 3)."""
        rig, L, jp = self.rig, self.rig.layout, self.joint_patches
        out = np.empty((len(jp), 2, 2, 3))
        for i, p in enumerate(jp):
            for k, b in enumerate((L.patch_parent[p], L.patch_child[p])):
                M = Mrel[b]
                out[i, k, 0] = M[:3, :3] @ rig.heads[b] + M[:3, 3]
                out[i, k, 1] = M[:3, :3] @ rig.tails[b] + M[:3, 3]
        return out

    def _contact(self, X, planes, bones, rest, scale, fade):
        """scale (joints,): the bones' length scale (a scaled armature scales the clearances);
        fade (joints,): the share of the contact (1 for the linear model)."""
        X = X.copy()
        J, n = planes
        for i, (rows, sig, wall, width) in enumerate(rest["sides"]):
            Y = X[rows]
            d = np.einsum("rmi,i->rm", Y - J[i], n[i])
            a = width * scale[i]
            w = wall * scale[i]
            t = sig[:, None] * d - w  # how far a vertex is past its wall
            # the soft wall: identity up to a before the wall, then an increasing map onto
            # (wall - a, wall); strictly monotone along n, so a side that did not pass
            # through itself does not after (it is a diffeomorphism of space onto one side)
            soft = np.where(t > -a, -a + a * (t + a) / (t + 2 * a), t)
            two = sig == 0  # a row at the joint itself is drawn towards the plane from both sides
            if np.any(two):
                tt = d[two] - w[two]
                soft[two] = a * tt / (a + np.abs(tt))
            new = np.where(sig[:, None] == 0, w + soft, sig[:, None] * (w + soft))
            X[rows] = Y + (fade[i] * (new - d))[..., None] * n[i]
        for i, (r, _, _, _) in enumerate(rest["sides"]):
            for k in range(2):
                need = BONE_CLEARANCE * rest["clearance"][i, k] * scale[i]
                dist, foot = _segment_distance(X[r], bones[i, k, 0], bones[i, k, 1])
                close = dist < need
                if np.any(close):
                    away = _unit(X[r] - foot)
                    Y = X[r]
                    Y[close] += fade[i] * (foot[close] + need * away[close] - Y[close])
                    X[r] = Y
        return X

    def _sides(self, X, J, n):
        """Per joint: the rows near it (rest centre within CONTACT_REACH radii of the joint)
        on its parent side (+1), its child side (-1) or at it (0), each vertex's wall (signed
        distance from the bisector plane it may reach) and the soft wall's width."""
        L, S = self.rig.layout, self.ev.sampling
        centre = X.mean(axis=1)
        spacing = np.diff(S.row_s).min() * float(L.s[-1])
        gap, width = 0.1 * spacing, 0.5 * spacing
        jp = self.joint_patches

        def split(p):  # rows before and after the joint of patch p
            ju = L.joint_u[p]
            return ((S.row_patch < p) | ((S.row_patch == p) & (S.row_u < ju - 1e-9)),
                    (S.row_patch > p) | ((S.row_patch == p) & (S.row_u > ju + 1e-9)))

        halves = [split(p) for p in jp]
        out = []
        for i, p in enumerate(jp):
            before, after = halves[i]
            if i > 0:  # not past the neighbouring joints
                before = before & halves[i - 1][1]
            if i + 1 < len(jp):
                after = after & halves[i + 1][0]
            at = ~before & ~after & (S.row_patch == p)
            jr = np.flatnonzero(S.row_patch == p)
            radius = np.linalg.norm(X[jr] - centre[jr][:, None], axis=2).mean()
            near = np.linalg.norm(centre - J[i], axis=1) <= CONTACT_REACH * radius
            rows = np.flatnonzero(near & (before | after | at))
            sig = np.where(before[rows], 1.0, np.where(after[rows], -1.0, 0.0))
            d = np.einsum("rmi,i->rm", X[rows] - J[i], n[i])
            # each side stays a small gap short of the plane, so the two sides of a crease
            # touch without crossing; a vertex nearer the plane at rest keeps a width's room
            wall = np.where(sig[:, None] == 0, d, np.maximum(-gap, sig[:, None] * d + width))
            out.append((rows, sig, wall, width))
        return out

    def _rest_data(self, D, solve_rest):
        if D not in self._rest:
            X = solve_rest()
            rig = self.rig
            eye = np.broadcast_to(np.eye(4), rig.rest_pose.shape).copy()
            J, n = self._planes(eye)
            bones = self._bones(eye)
            clearance = np.empty((len(self.joint_patches), 2))
            for i in range(len(self.joint_patches)):
                for k in range(2):
                    clearance[i, k] = _segment_distance(X, bones[i, k, 0], bones[i, k, 1])[0].min()
            self._rest = {D: dict(volume=self._volumes(X, J), sides=self._sides(X, J, n),
                                  clearance=clearance)}
        return self._rest[D]

    # ------------------------------------------------------------ per frame
    def tangent_scale(self, Mrel, fade):
        L, jp = self.rig.layout, self.joint_patches
        Ra, Rb = Mrel[L.patch_parent[jp], :3, :3], Mrel[L.patch_child[jp], :3, :3]
        Q = np.linalg.solve(Ra, Rb)  # the joint's rotation (a scaled armature scales both)
        cosb = np.clip(np.einsum("pi,pij,pj->p", self.dir_b, Q, self.dir_b), -1.0, 1.0)
        s = np.minimum(1.0 / np.maximum(np.cos(0.5 * np.arccos(cosb)), 1e-9), MAX_TANGENT_SCALE)
        return 1.0 + fade * (s - 1.0)

    def evaluate(self, Mrel, B, T, F, Fm, D, fade, dtype):
        """Skin rows (rows, M, 3): B, T key rings and tangents (posed), F the posed forces,
        Fm the per-slot force transforms, fade (joints,) the share of the lengthening and
        pressure (1 for the linear model)."""
        L = self.rig.layout
        P = L.n_patches
        T2 = np.empty((2 * P,) + T.shape[1:])
        T2[0::2], T2[1::2] = T[:-1], T[1:]
        jp = self.joint_patches
        sc = self.tangent_scale(Mrel, fade)
        T2[2 * jp] *= sc[:, None, None]
        T2[2 * jp + 1] *= sc[:, None, None]
        M = B.shape[1]
        W = self.W

        def solve(Fs):
            st = np.concatenate([B, T2, Fs / D], axis=0)
            return (W @ st.reshape(len(st), 3 * M)).reshape(-1, M, 3)

        X0 = solve(F)
        if len(jp) == 0:
            return X0.astype(dtype, copy=False)

        def solve_rest():
            rig = self.rig
            Br = rig.key_pos
            Tr = np.empty_like(T2)
            Tr[0::2], Tr[1::2] = rig.key_tan[:-1], rig.key_tan[1:]
            st = np.concatenate([Br, Tr, rig.rest_force / D], axis=0)
            return (W @ st.reshape(len(st), 3 * M)).reshape(-1, M, 3)

        rest = self._rest_data(D, solve_rest)
        # a pressure acts along the normal: the transformed rest normal, kept unit length
        N = _unit(np.einsum("sij,smj->smi", Fm, self.normal)) * self.slot_in_joint[:, None, None]
        X1 = (self.ev.Ag @ N.reshape(len(N), -1) / D).reshape(X0.shape)  # the ODE's answer to p = 1
        rj = np.maximum(self.row_joint, 0)
        mask = self.row_in_joint[:, None, None]
        planes, bones = self._planes(Mrel), self._bones(Mrel)
        J = planes[0]

        L_ = self.rig.layout
        vscale = np.abs(np.linalg.det(Mrel[L_.patch_parent[jp], :3, :3]))
        target = rest["volume"] * vscale
        lscale = np.cbrt(vscale)
        X1 = X1 * lscale[rj][:, None, None]  # p is then the same for a scaled armature

        def shape(p):
            X = X0 + mask * p[rj][:, None, None] * X1
            return self._contact(X, planes, bones, rest, lscale, fade)

        p0 = np.zeros(len(jp))
        V0 = self._volumes(shape(p0), J)
        dV = self._volumes(X0 + mask * X1, J) - self._volumes(X0, J)  # volume per unit p, no contact
        p1 = np.where(np.abs(dV) > 1e-300, (target - V0) / np.where(dV == 0, 1.0, dV), 0.0)
        V1 = self._volumes(shape(p1), J)
        slope = np.where(np.abs(V1 - V0) > 1e-14 * np.abs(target), (V1 - V0) / np.where(p1 == 0, 1.0, p1), dV)
        p2 = p1 + np.where(np.abs(slope) > 1e-300, (target - V1) / np.where(slope == 0, 1.0, slope), 0.0)
        p2 = p2 * fade  # none at a pose shape
        self.pressure = p2 * lscale / D
        return shape(p2).astype(dtype, copy=False)
