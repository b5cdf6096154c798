"""The elbow formulation: a joint that bends like a limb round its bones.

The layout puts key rings 1.25 local radii (patches.JOINT_REACH) either side of each joint
(patches.plan with keys="JOINT"), so the skin beyond them rides rigidly on its bone (but for the contact below,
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
* Pressure.  A force p w along each curve vertex's outward normal (the rest ring's radial
  direction, transformed like every other force): the ODE's answer to it is the beam's
  u^2 (1 - u)^2 / 24 bump, and p is chosen per joint each frame so that the closed volume
  between the patch's key rings stays at its rest value (two secant steps, with the joint's
  plane step below applied in each, on at most SECANT_ROWS rows and SECANT_COLUMNS lines of
  the patch; where the target lies between the volumes the two steps are taken at, p stays
  between their pressures).  The weight w = 1 + k (2 cos^2 a - 1), a the angle of the normal
  from the direction across the bend (in the bend plane, normal to the bisecting plane),
  k = PRESSURE_ACROSS: a bent limb's flesh is squeezed on the inside of the bend and stretched
  round its outside, and the physical reference's joint widens far less on its sides than a
  uniform pressure makes it (the horse rear leg's hock at 90 degrees: 16 % wider than at rest,
  where a uniform pressure made it 54 % and this weight makes it 33 %).
* Contact.  Near a joint (within 5 joint radii, or, for skin that stands further from its
  bone, within 5 times its own distance from the bone's line), skin of the parent side may
  not cross the plane that bisects the bent joint, nor skin of the child side (the crease on
  the inside of a bend), and no skin comes nearer a bone of the joint than half that bone's
  rest clearance.  The plane is a soft wall, half a row spacing wide (or the crease room, the
  edge length of a coarser mesh the skin drives, where that is wider): along its normal, each
  side is mapped by a strictly increasing
  function that is the identity up to a width short of the wall and approaches the wall past
  it, so a side that did not pass through itself still does not, the two sides keep a small
  gap, and skin nearer the plane at rest than the width keeps that room.  It acts on rigid
  rows too: from about 113 degrees the rigid inner sides of the two bones would meet.  The
  wall gives, as flesh does: each ring that it flattens gets the area it lost back, as an
  offset (the lost area over the ring's perimeter) outward from the ring's centre at its
  points 1.5 to 3 wall widths and more clear of the wall (rings the wall moves by less than a
  tenth of its width keep what they lose), so the flesh a crease squeezes bulges beside it
  rather than piling up in the joint (on the bench limb at 120 degrees the cross-section at
  the joint goes from 124 % of rest without it to 104 %, the physical reference's 77 %; the
  narrowest beside it from 83 % to 90 %; the rigid rows the crease reaches, past the key
  rings, bulge by up to 6 mm, 4 % of the radius, where the physical reference moves by up to
  36 mm).  The pressure is found with this give.  The bones' keep-out follows the plane
  step, once the pressure is known: a push off each bone of the joint, then the skin a push
  moved is pushed off the other bone again, while any moves (at most KEEP_OUT_PASSES times).
  A push that carries skin past its side's wall (near the joint, where the bones meet on the
  plane) is undone along the plane's normal, down to the wall, so from about 115 degrees the
  crease may come nearer the bones than the keep-out.  Last, along every line of the skin,
  each side's rows are put in order along the plane's normal (a row nearer the joint no
  further from the plane than the rows beyond it, the rows at the joint between the two
  sides), and the skin at the wall in order along the plane too (nearer the joint across the
  bend as it comes nearer the joint along the limb): the inner side squeezed against the wall
  otherwise folds over itself in the crease.

With a model that has a pose shape, the tangent lengthening, the pressure and the contact fade
out as the joint's ratio goes from 0 to 1, so the rest, final and adjacent shapes come back exactly.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import beam, forces, transforms as tf
from .joints import orthonormal

MAX_TANGENT_SCALE = 3.0
BONE_CLEARANCE = 0.5  # the skin keeps at least this fraction of a bone's rest clearance
CONTACT_REACH = 5.0  # contact acts on skin within this many joint radii of the joint (see above)
SECANT_ROWS = 24  # a joint's pressure is found on at most this many rows of its patch
SECANT_COLUMNS = 32  # and on at most this many lines of the skin
ORDER_STEP = 1e-3  # the least step along the plane's normal between rows put in order, in wall widths
SLOPE_RANGE = (0.5, 2.0)  # the secant's slope against the free response's (see evaluate)
KEEP_OUT_PASSES = 12  # at most this many pushes again off each bone of a joint
GIVE_ONSET = 0.1  # the give acts on rings the wall moves by more than this many wall widths
RESTORE_CLEAR = 1.5  # the plane step's give acts from this many wall widths short of the wall
WALL_WIDTH = 0.5  # the soft wall's width, in row spacings
CREASE_GAP = 0.2  # the gap each side of a crease keeps short of the plane, in row spacings
PRESSURE_ACROSS = 0.4  # the pressure's weight is 1 + this (2 cos^2 - 1) (see evaluate)
ACROSS_ONSET = 30.0  # degrees of bend between the bones by which that weight is all in
TWIST_ONSET = np.radians(0.5)  # a joint's twist beyond this turns its patch's rows (see _twists)

_P1, _P2 = [1, 2, 0], [2, 0, 1]  # cyclic coordinate shifts (cross and triple products)


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _run(idx):
    """Sorted unique indices as a slice where they are one contiguous run (a view, not a copy,
    when indexing), else as they are."""
    if len(idx) and idx[-1] - idx[0] + 1 == len(idx):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


_SPREAD = {}


def _spread(k):
    """SECANT_ROWS indices spread evenly over range(k), both ends kept (made once per k)."""
    key = (k, SECANT_ROWS)
    idx = _SPREAD.get(key)
    if idx is None:
        if len(_SPREAD) > 256:
            _SPREAD.clear()
        idx = _SPREAD[key] = np.unique(np.linspace(0, k - 1, SECANT_ROWS).astype(int))
    return idx


def _segment_distance(P, h, t):
    """Distance of points P (..., 3) from the segment h-t, and the nearest points on it."""
    ab = t - h
    u = np.clip(((P - h) @ ab) / max(float(ab @ ab), 1e-300), 0.0, 1.0)
    foot = h + u[..., None] * ab
    return np.linalg.norm(P - foot, axis=-1), foot


def _cm(X):
    """(rows, M, 3) -> coordinate-major (3, rows, M + 1), the first point repeated at the end
    so that every ring's edges are slices."""
    out = np.empty((3, X.shape[0], X.shape[1] + 1))
    out[:, :, :-1] = X.transpose(2, 0, 1)
    out[:, :, -1] = out[:, :, 0]
    return out


def _volume(Y, origin):
    """Closed volume of tube segments Y (..., 3, rows, M + 1) (wrapped rings) with their two
    end rings capped by fans from their centroids: the caps are rows of the tube too (each
    end ring joined to a row that is its centroid throughout), so the whole is one sum of
    a . ((a2 - b) x b2) over the quads (a, a2, b2, b), each as two triangles."""
    shape = Y.shape[:-2] + (Y.shape[-2] + 2, Y.shape[-1])
    E = np.empty(shape)
    np.subtract(Y, origin[:, None, None], out=E[..., 1:-1, :])
    m = 1.0 / (Y.shape[-1] - 1)
    E[..., 0, :] = E[..., 1, :-1].sum(axis=-1, keepdims=True) * m
    E[..., -1, :] = E[..., -2, :-1].sum(axis=-1, keepdims=True) * m
    a, a2, b, b2 = E[..., :-1, :-1], E[..., :-1, 1:], E[..., 1:, :-1], E[..., 1:, 1:]
    U = a2 - b
    C = U[..., _P1, :, :] * b2[..., _P2, :, :]
    C -= U[..., _P2, :, :] * b2[..., _P1, :, :]
    return np.einsum("...ijk,...ijk->...", a, C) / 6.0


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


class Elbow:
    """Per-evaluator constants of the elbow formulation and its per-frame solve.

    Only the active rows (the joints' patches and the contact rows) are solved, pressed and
    pushed each frame, in a coordinate-major work array; every other row is its rest row
    moved by its bone.  For a model without a pose shape the joints' patches are affine in
    their two bones' motions and the tangent scale, so their solve is one small product
    with a basis built once; with a pose shape the patches are solved as in PLAIN.
    """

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
        self.Hd2 = Hd2
        self.W = np.hstack([ev.Hm, Hd2, ev.Ag])
        self.joint_patches = jp = np.flatnonzero(L.patch_parent != L.patch_child)
        rest_slots = rig.rest_rings[L.slot_ring]
        self.normal = _unit(rest_slots - rest_slots.mean(axis=1, keepdims=True))
        d = _unit(np.asarray(rig.tails, float) - np.asarray(rig.heads, float))
        self.dir_a, self.dir_b = d[L.patch_parent[jp]], d[L.patch_child[jp]]
        rr = S.ring_rows[L.key_rings]
        self.seg = [(int(rr[p]), int(rr[p + 1])) for p in jp]  # key row to key row
        self.jslots = np.concatenate([np.arange(len(L.slot_u))[L.patch_slots[p]] for p in jp]) \
            if len(jp) else np.zeros(0, int)
        self.jrows = np.flatnonzero(np.isin(S.row_patch, jp))
        self.Ag_j = ev.Ag[np.ix_(self.jrows, self.jslots)]
        self.w_slot = rig.joints.weights(L.slot_patch, L.slot_u)
        self._data = None  # (key, per-rigidity constants)
        self.pressure = np.zeros(len(jp))  # the last frame's pressure per joint (p / D)
        self.weight = np.ones((len(self.jslots), rig.rest_rings.shape[1]))  # and its weight per joint slot
        self.room = 0.0  # the soft wall's least width (m): room for a coarser mesh the skin drives
        self.general = False  # force the general (pose-shape) path, for checking the fast one
        b = np.stack([L.patch_parent[jp], L.patch_child[jp]], axis=1)  # each joint's two bones
        self._jbones = b
        self._ends = np.stack([np.asarray(rig.heads, float)[b], np.asarray(rig.tails, float)[b]], axis=2)
        self._dirs = np.stack([self.dir_a, self.dir_b], axis=1)
        self._joint = L.joint_point[jp]
        self._normal_j = self.normal[self.jslots]
        sp = L.slot_patch[self.jslots]
        self._slot_bones = (L.patch_parent[sp], L.patch_child[sp])
        self._slot_w = self.w_slot[self.jslots][:, None, None]
        self._slot_joint = np.searchsorted(jp, sp)  # each joint slot's joint

    # ------------------------------------------------------------ geometry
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
    def _restore(n, Y, s, dist, g, scale, gmax=None):
        """The plane step's give: each ring of Y (3, R, C + 1) (wrapped), pressed by the step
        g (R, C + 1) along the plane's normal n, gets back the area the step took from
        it, as an offset of that area over the ring's perimeter (as a scale about the ring's
        centre: that offset over its mean radius) at its points clear of the wall (the flesh a
        crease squeezes bulges beside it).
        dist: the signed distances from the plane after the step.  Only what is lost is given
        back, and the rows at the joint, drawn to the plane from both sides, keep theirs.
        gmax: each row's largest |g|, where known."""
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
        k, C = len(sel), Y.shape[2] - 1
        # the area lost, on at most SECANT_ROWS of the rows (linear between them: it varies
        # smoothly along the skin) and SECANT_COLUMNS points of each ring
        sub = sel if k <= SECANT_ROWS else sel[_spread(k)]
        cs = C // SECANT_COLUMNS if C > SECANT_COLUMNS and C % (C // SECANT_COLUMNS) == 0 else 1
        Zs = Y[:, at if k <= SECANT_ROWS else sub, ::cs]
        Z = np.concatenate([Zs, Zs - n[:, None, None] * g[sub, ::cs]], axis=1)  # and before
        qa, qb = Z[:, :, :-1], Z[:, :, 1:]
        S = np.matmul(qa.transpose(1, 0, 2), qb.transpose(1, 2, 0))  # (rows, 3, 3): sum qa_j qb_k
        Av = (S[:, _P1, _P2] - S[:, _P2, _P1]).T  # twice the vector areas (sum of qa x qb)
        A = np.sqrt(np.einsum("ir,ir->r", Av, Av))
        ks = len(sub)
        lost = A[ks:] - A[:ks]
        if not (lost > 0.0).any():
            return
        E = qb[:, :ks] - qa[:, :ks]
        perimeter = np.sqrt(np.einsum("irm,irm->rm", E, E)).sum(axis=1)
        # the offset delta = lost area / perimeter, taken as a scale about the ring's centre
        # by delta over the ring's mean radius (perimeter / 2 pi)
        grow = np.maximum(lost, 0.0) * (np.pi / np.maximum(perimeter * perimeter, 1e-300)) \
            * np.minimum(gm[sub] - 1.0, 1.0)
        if ks < k:
            grow = np.interp(sel, sub, grow)
        # how far each point is short of its wall: nothing within RESTORE_CLEAR wall widths,
        # all from twice as far
        t = s.sig[at] * dist[at, :-1] - s.wall[at, :-1] * scale
        w = np.minimum(np.maximum(t * (-1.0 / (RESTORE_CLEAR * a)) - 1.0, 0.0), 1.0)
        P = Y[:, at, :-1]
        e = P - P.sum(axis=2, keepdims=True) * (1.0 / C)  # outward from the ring's centre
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
            idx = test.nonzero()[0]
            if len(idx):  # the rows from the first tested to the last (the plane step is the
                lo, hi = int(idx[0]), int(idx[-1]) + 1  # identity on the others among them)
                Z = Y[:, lo:hi]
                t = s if hi - lo == len(test) else s.subset(lo, hi)
                dist = (n[i] @ Z.reshape(3, -1)).reshape(Z.shape[1:]) - Jn
                g = self._soft(t, dist, f["scale"][i], f["fade"][i])
                Z += n[i][:, None, None] * g
                gmax = np.abs(g).max(axis=1)
                self._restore(n[i], Z, t, dist + g, g, f["scale"][i], gmax)
                moved[lo:hi] = gmax > 1e-12 * a
            f["hit"].append(moved)
            if not isinstance(s.rows, slice):
                X[:, s.rows] = Y

    @staticmethod
    def _order_steps(sig, rest, step):
        """The order each side keeps along the plane's normal, from its rest distances rest
        (R, M + 1) from the rest plane: the least step from row to row is `step`, or the rest
        step where that is smaller (or the rows stood out of order at rest, as they may by a
        joint bent at rest), so the rest pose is already in order.  The side's rows are its
        parent side, its rows at the joint, then its child side; returns the end of the
        parent sequence (the rows at the joint close it) with its cumulative steps, the start
        of the child sequence (from the rows at the joint) with its steps summed to its far
        end, and the cumulative steps of the whole side, all for an unscaled armature."""
        pe = int(np.count_nonzero(sig >= 0))
        cs = len(sig) - int(np.count_nonzero(sig <= 0))

        def ramp(d):
            return np.concatenate([np.zeros((1, d.shape[1])),
                                   np.cumsum(np.minimum(step, np.diff(d, axis=0)), axis=0)])
        kc = ramp(rest[cs:])
        return (pe, ramp(rest[:pe])), (cs, kc[-1] - kc), ramp(rest)

    def _order(self, X, f):
        """Each side's rows in order along the plane's normal, in place: along every line of
        the skin, a row nearer the joint is nearer the plane than the rows beyond it, by a
        small step (a fold of the inner side, squeezed against the wall, would otherwise
        cross itself); on the parent side and the child side the rows nearer the joint move,
        towards the plane, then across the joint the child side gives way.  The order is the
        rest's (see _order_steps), so the rest pose does not move."""
        for i, s in enumerate(f["sides"]):
            if not f["touched"][i]:
                continue  # out of contact: the joint's own rows as solved, which do not fold
            self._order_across(X, f, i)
            idx = f["moved"][i].nonzero()[0]
            if len(idx) and not self._order_rows(X, f, i, max(int(idx[0]) - 1, 0), int(idx[-1]) + 2):
                self._order_rows(X, f, i, 0, len(f["moved"][i]))

    @staticmethod
    def _order_across(X, f, i):
        """The rows the plane step moved, in order along the plane itself: along every line,
        each side's rows come nearer the joint across the bend (along e, the direction in the
        plane that points into the crease) as they come nearer the joint along the limb, so a
        line squeezed against the wall does not loop back over itself in the crease.  Only
        skin within a wall width of its wall moves, along e (so its distance from the plane,
        and the order along the plane's normal, stay as they are)."""
        k = float(np.sqrt(f["across"][i] @ f["across"][i]))
        if k < 1e-9:
            return  # straight: no direction across the bend
        e = f["across"][i] * (-1.0 / k)
        s = f["sides"][i]
        hit = f["hit"][i].nonzero()[0]
        if not len(hit):
            return
        (pe, _), (cs, _), _ = s.order
        whole = X[:, s.rows]
        sc = f["scale"][i]
        step = ORDER_STEP * s.width * sc
        En = np.array((e, f["n"][i]))
        changed = False
        for a, b, flip in ((max(int(hit[0]) - 1, 0), min(int(hit[-1]) + 1, pe), False),
                           (max(int(hit[0]), cs), min(int(hit[-1]) + 2, len(s.sig)), True)):
            if b - a < 2:
                continue
            Y = whole[:, a:b]
            qd = (En @ Y.reshape(3, -1)).reshape((2,) + Y.shape[1:])  # along e and along n
            q = qd[0, ::-1] if flip else qd[0]
            qk = q + step * np.arange(len(q))[:, None]
            move = np.minimum.accumulate(qk, axis=0) - qk  # non-increasing towards the joint (0 where it is)
            if not move.any():
                continue
            if flip:
                move = move[::-1]
            t = s.sig[a:b] * (qd[1] - En[1] @ f["J"][i]) - s.wall[a:b] * sc  # how far past its wall
            move[t < -s.width * sc] = 0.0
            Y += e[:, None, None] * (f["fade"][i] * move)
            changed = True
        if changed and not isinstance(s.rows, slice):
            X[:, s.rows] = whole

    @staticmethod
    def _order_rows(X, f, i, lo, hi):
        """_order on side i's rows lo:hi.  Rows that are still a rigid copy of their rest keep
        their order among themselves, so the rows from one before the first moved row to one
        after the last are enough, unless the child side has to give way beyond them: then
        nothing is moved and False returned."""
        s = f["sides"][i]
        R = len(f["moved"][i])
        hi = min(hi, R)
        whole = X[:, s.rows]
        Y = whole[:, lo:hi]
        n, sc = f["n"][i], f["scale"][i]
        dist = (n @ Y.reshape(3, -1)).reshape(Y.shape[1:])
        (pe, kp), (cs, kc), kg = s.order
        want = dist.copy()
        a, b = lo, min(hi, pe)
        if b - a > 1:
            k = sc * kp[a:b]
            want[:b - lo] = np.maximum.accumulate(want[:b - lo] - k, axis=0) + k
        a, b = max(lo, cs), hi
        if b - a > 1:
            k = sc * kc[a - cs:b - cs]
            want[a - lo:] = np.minimum.accumulate((want[a - lo:] + k)[::-1], axis=0)[::-1] - k
        k = sc * kg[lo:hi]
        want = np.maximum.accumulate(want - k, axis=0) + k
        if hi < R and (n @ whole[:, hi] - sc * kg[hi] < want[-1] - k[-1]).any():
            return False
        move = want - dist
        move[np.abs(move) <= 1e-9 * s.width * sc] = 0.0  # rounding, not a fold
        if move.any():
            Y += n[:, None, None] * (f["fade"][i] * move)
            if not isinstance(s.rows, slice):
                X[:, s.rows] = whole
        return True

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
        if dd.min() >= need * need:
            return rows[:0]
        close = (dd < need * need).nonzero()[0]
        e = Zf[:, close] - h[:, None] - ab[:, None] * u[close]  # from the nearest point
        dist = np.sqrt((e * e).sum(axis=0))
        Zf[:, close] += e * (f["fade"][i] * np.maximum(need / np.maximum(dist, 1e-300) - 1.0, 0.0))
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

    # ------------------------------------------------------------ constants
    def _constants(self, D, fast):
        key = (D, fast, self.rig.model, self.rig.revision, self.room)
        if self._data is not None and self._data[0] == key:
            return self._data[1]
        rig, L, S, ev = self.rig, self.rig.layout, self.ev.sampling, self.ev
        nr, M = len(S.row_u), rig.rest_rings.shape[1]
        jp = self.joint_patches
        Tr = np.empty((2 * L.n_patches,) + rig.key_tan.shape[1:])
        Tr[0::2], Tr[1::2] = rig.key_tan[:-1], rig.key_tan[1:]
        st = np.concatenate([rig.key_pos, Tr, rig.rest_force / D], axis=0)
        Xr = (self.W @ st.reshape(len(st), 3 * M)).reshape(nr, M, 3)  # the rest skin at D
        eye = np.broadcast_to(np.eye(4), rig.rest_pose.shape).copy()
        _, J, n, bones, _, _ = self._state(eye, np.ones(len(jp)))
        centre = Xr.mean(axis=1)
        spacing = np.diff(S.row_s).min() * float(L.s[-1])
        # the soft wall's width: room for the rows squeezed against it to stay apart, and at
        # least the crease room (room for the faces of a coarser mesh the skin drives);
        # the gap left between the two sides: at a tenth of a row spacing the MakeHuman body's
        # 17-23 mm triangles still crossed beside the knee's crease at 110 degrees (3 pairs)
        gap, width = CREASE_GAP * spacing, max(WALL_WIDTH * spacing, self.room)

        def split(p):  # rows before and after the joint of patch p
            ju = L.joint_u[p]
            return ((S.row_patch < p) | ((S.row_patch == p) & (S.row_u < ju - 1e-9)),
                    (S.row_patch > p) | ((S.row_patch == p) & (S.row_u > ju + 1e-9)))

        halves = [split(p) for p in jp]
        sides = []  # (global rows, sig, wall) per joint
        radii = []  # the joint patch's mean rest radius
        for i, p in enumerate(jp):
            before, after = halves[i]
            if i > 0:  # not past the neighbouring joints
                before = before & halves[i - 1][1]
            if i + 1 < len(jp):
                after = after & halves[i + 1][0]
            at = ~before & ~after & (S.row_patch == p)
            jr = np.flatnonzero(S.row_patch == p)
            radius = np.linalg.norm(Xr[jr] - centre[jr][:, None], axis=2).mean()
            # skin that reaches further from its bone than the joint's radius meets the other
            # side further from the joint: at a bend beta, a point h from the bone's line and
            # d along it from the joint reaches the bisecting plane once d < h tan(beta / 2),
            # so a row is also near if any of its points is within CONTACT_REACH of its own
            # distance from the bone's line (a thick limb on a thin joint, a slanted ring)
            axis = np.where((before | at)[:, None], self.dir_a[i], self.dir_b[i])  # (rows, 3)
            rel = Xr - J[i]
            along = np.einsum("rmi,ri->rm", rel, axis)
            lateral = np.linalg.norm(rel - along[..., None] * axis[:, None], axis=2)
            near = ((np.linalg.norm(centre - J[i], axis=1) <= CONTACT_REACH * radius)
                    | np.any(np.abs(along) <= CONTACT_REACH * lateral, axis=1))
            rows = np.flatnonzero(near & (before | after | at))
            sig = np.where(before[rows], 1.0, np.where(after[rows], -1.0, 0.0))
            dd = np.einsum("rmi,i->rm", Xr[rows] - J[i], n[i])
            # each side stays a small gap short of the plane, so the two sides of a crease
            # touch without crossing; a vertex nearer the plane at rest keeps a width's room
            wall = np.where(sig[:, None] == 0, dd, np.maximum(-gap, sig[:, None] * dd + width))
            sides.append((rows, sig, wall, dd))
            radii.append(radius)
        active = np.zeros(nr, bool)
        active[self.jrows] = True
        for (r0, r1) in self.seg:
            active[r0:r1 + 1] = True
        for rows, _, _, _ in sides:
            active[rows] = True
        A = np.flatnonzero(active)
        local = np.full(nr, -1)
        local[A] = np.arange(len(A))

        def as_index(g):  # global rows -> a slice of the active rows where contiguous
            return _run(local[g])

        XrA = _cm(Xr[A])
        out_sides = []
        for i, (rows, sig, wall, dd) in enumerate(sides):
            clearance = np.array([_segment_distance(Xr, bones[i, k, 0], bones[i, k, 1])[0].min()
                                  for k in range(2)])
            two = sig == 0
            wall_w = np.concatenate([wall, wall[:, :1]], axis=1)
            out_sides.append(_Side(as_index(rows), np.where(two, 1.0, sig)[:, None],
                                   two if np.any(two) else None, wall_w, width, clearance))
            out_sides[-1].order = self._order_steps(sig, np.concatenate([dd, dd[:, :1]], axis=1),
                                                    ORDER_STEP * width)
        segs = [as_index(np.arange(r0, r1 + 1)) for (r0, r1) in self.seg]
        twist_w = [np.append(self.ev.row_w[r0:r1], 1.0) for (r0, r1) in self.seg]
        # each joint's pressure is found on at most SECANT_ROWS rows of its segment (both key
        # rows kept), with its own plane step on them
        subs, seg_sides = [], []
        # and on at most SECANT_COLUMNS lines of the skin (every other one of 64, say): the
        # pressure is one number per joint, its volume a smooth integral round the rings
        cols = np.unique(np.round(np.linspace(0, M, min(M, SECANT_COLUMNS) + 1)).astype(int))
        for i, (r0, r1) in enumerate(self.seg):
            n_rows = r1 - r0 + 1
            sub = np.unique(np.round(np.linspace(0, n_rows - 1, min(n_rows, SECANT_ROWS))).astype(int))
            subs.append(slice(0, n_rows) if len(sub) == n_rows else sub)
            rows = sides[i][0]
            pos = np.searchsorted(rows, r0 + sub)
            inside = (pos < len(rows)) & (rows[np.minimum(pos, len(rows) - 1)] == r0 + sub)
            k, li = pos[inside], np.flatnonzero(inside)
            s = out_sides[i]
            two = s.two[k] if s.two is not None else None
            sl = slice(int(li[0]), int(li[-1]) + 1) if len(li) and np.all(np.diff(li) == 1) else li
            seg_sides.append(_Side(sl, s.sig[k], two if two is not None and np.any(two) else None,
                                   s.wall[k][:, cols], s.width, s.clearance))
        cols = slice(None) if len(cols) == M + 1 else cols
        volume = np.array([_volume(XrA[:, sl][:, subs[i]][..., cols], J[i]) for i, sl in enumerate(segs)])
        rowj = np.full(nr, -1)
        for i, p in enumerate(jp):
            rowj[S.row_patch == p] = i
        jpos = np.cumsum([0] + [r1 - r0 for (r0, r1) in self.seg])  # joint rows per joint
        d = dict(A=slice(int(A[0]), int(A[-1]) + 1) if np.all(np.diff(A) == 1) else A,
                 sides=out_sides, segs=segs, twist_w=twist_w, subs=subs, seg_sides=seg_sides, volume=volume, cols=cols, radius=np.array(radii),
                 n_act=len(A), jspan=list(zip(jpos[:-1], jpos[1:])))
        # the rigid rows: each run of rows that one transform carries, into the output or the
        # active rows; and for a model without a pose shape the joint patches' bases
        kind = np.where(rowj >= 0, -1 - rowj, L.patch_parent[S.row_patch])  # bone, or -1 - joint
        for i, (rows, _, _, _) in enumerate(sides):
            s = out_sides[i]
            s.carrier = np.where(kind[rows] >= 0, kind[rows], -1)
            s.own = kind[rows] == -1 - i  # the rows of this joint's own patch
            groups = []
            for b in np.unique(s.carrier[s.carrier >= 0]):
                mine = np.flatnonzero(s.carrier == b)
                c0 = Xr[rows[mine]].mean(axis=1)
                rho = np.linalg.norm(Xr[rows[mine]] - c0[:, None], axis=2).max(axis=1)
                groups.append((int(b), mine, c0.T.copy(), rho))
            s.groups = tuple(groups)
            s.wall_min = s.wall.min(axis=1)
        runs = []
        r = 0
        while r < nr:
            e = r
            while e + 1 < nr and kind[e + 1] == kind[r] and active[e + 1] == active[r]:
                e += 1
            runs.append((r, e + 1, int(kind[r]), bool(active[r])))
            r = e + 1
        d["rigid"] = []
        d["joint"] = []
        for r0, r1, k, act in runs:
            if k >= 0:
                if act:
                    l0 = int(local[r0])
                    H = np.concatenate([XrA[:, l0:l0 + r1 - r0], np.ones((1, r1 - r0, M + 1))])
                    d["rigid"].append((k, True, slice(l0, l0 + r1 - r0), H.reshape(4, -1)))
                else:
                    H = np.concatenate([Xr[r0:r1], np.ones((r1 - r0, M, 1))], axis=2)
                    d["rigid"].append((k, False, slice(r0, r1), H.reshape(-1, 4).astype(ev.dtype)))
            elif fast:
                d["joint"].append(self._joint_basis(-1 - k, r0, r1, D, int(local[r0]), M))
        self._data = (key, d)
        return d

    def _joint_basis(self, i, r0, r1, D, l0, M):
        """Rows r0:r1 of joint i's patch as sum over its bones b of
        R_b (G_b + s G'_b) + t_b h_b (s the tangent scale): the bones and a basis
        (7 per bone, (rows) * (M + 1)) coordinate-major with wrapped rings."""
        rig, L = self.rig, self.rig.layout
        p = self.joint_patches[i]
        a, b = L.patch_parent[p], L.patch_child[p]
        kb = L.key_bone
        Hm, Ag, Hd2 = self.ev.Hm[r0:r1], self.ev.Ag[r0:r1], self.Hd2[r0:r1]
        sa, sb = L.patch_parent[L.slot_patch], L.patch_child[L.slot_patch]
        bones = sorted({int(kb[p]), int(kb[p + 1]), int(a), int(b)})
        blocks = []
        for bone in bones:
            keys = (kb == bone).astype(float)
            ends = np.zeros(2 * L.n_patches)
            ends[0::2], ends[1::2] = keys[:-1], keys[1:]
            c = (1.0 - self.w_slot) * (sa == bone) + self.w_slot * (sb == bone)
            G = (Hm @ (keys[:, None, None] * rig.key_pos).reshape(len(keys), -1)
                 + Ag @ (c[:, None, None] * rig.rest_force).reshape(len(c), -1) / D)
            Gt = Hd2[:, 0::2] @ (ends[0::2, None, None] * rig.key_tan[:-1]).reshape(L.n_patches, -1) \
                + Hd2[:, 1::2] @ (ends[1::2, None, None] * rig.key_tan[1:]).reshape(L.n_patches, -1)
            h = Hm @ keys
            n = r1 - r0
            blk = np.empty((7, n, M + 1))
            blk[0:3] = _cm(G.reshape(n, M, 3))
            blk[3:6] = _cm(Gt.reshape(n, M, 3))
            blk[6] = h[:, None]
            blocks.append(blk.reshape(7, -1))
        return (i, np.array(bones), slice(l0, l0 + r1 - r0), np.concatenate(blocks))

    def _response(self, Fm, d, lscale, across):
        """The ODE's answer to a pressure of D times the joint's rest radius (whatever the
        rigidity D: the curves' answer is the force over D, and a force of the curves is a
        length, so the secant's first step is the same on a limb of any size) along the posed
        normals, per joint on its segment rows (3, rows, M + 1), times lscale; Fm (joint slots, 3, 3) the slots' force transforms;
        across (joints, 3): the direction across each joint's bend times the share k of the
        weight it carries: a normal at angle a from it is pressed by 1 + k (2 cos^2 a - 1)
        (self.weight, kept for the force display)."""
        N = np.matmul(self._normal_j, np.swapaxes(Fm, -1, -2))
        N /= np.maximum(np.sqrt((N * N).sum(axis=2, keepdims=True)), 1e-300)
        o = across[self._slot_joint]  # (slots, 3)
        k = np.sqrt((o * o).sum(axis=1))
        c = np.matmul(N, o[:, :, None])  # (slots, M, 1): k cos a
        w = 1.0 + 2.0 * c * c / np.maximum(k, 1e-300)[:, None, None] - k[:, None, None]
        N *= w
        self.weight = w[..., 0]
        Y = (self.Ag_j @ N.reshape(len(N), -1)).reshape(len(self.jrows), -1, 3)
        out = []
        for i, (j0, j1) in enumerate(d["jspan"]):
            X1 = np.zeros((3, j1 - j0 + 1, Y.shape[1] + 1))
            X1[:, :-1, :-1] = Y[j0:j1].transpose(2, 0, 1)
            X1[:, :-1, -1] = X1[:, :-1, 0]
            X1 *= lscale[i] * d["radius"][i]
            out.append(X1)
        return out

    # ------------------------------------------------------------ per frame
    def fast(self) -> bool:
        """Whether the next frame takes the per-joint basis (a model without a pose shape)."""
        return (not self.general and len(self.joint_patches) > 0
                and not self.rig.force_model.pose_shape)

    def evaluate(self, Mrel, D, dtype, posed=None, fade=None):
        """Skin rows (rows, M, 3) for bone motions Mrel.  posed: for the general path, the
        posed key rings, tangents, forces, per-slot force transforms and the unposed forces
        (B, T, F, Fm, force); fade
        (joints,) the share of the lengthening, pressure, contact and twist (1 for the linear
        model)."""
        L = self.rig.layout
        jp = self.joint_patches
        M = self.rig.rest_rings.shape[1]
        nr = len(self.ev.sampling.row_u)
        fade = np.ones(len(jp)) if fade is None else fade
        twisted = np.zeros(len(jp), bool)
        if len(jp):
            sc, J, n, bones, vscale, across = self._state(Mrel, fade)
            tau, Mbu = self._twists(Mrel, fade)
            twisted = np.abs(tau) > 1e-12
        fast = posed is None
        if len(jp):
            # eq. 1 at the joints' slots, with a twisted joint's child by its swing only
            Ra, Rb = Mrel[self._slot_bones[0], :3, :3], Mrel[self._slot_bones[1], :3, :3]
            if twisted.any():
                tj = twisted[self._slot_joint]
                Rb = Rb.copy()
                Rb[tj] = Mbu[self._slot_joint[tj], :3, :3]
            Fj = Ra + self._slot_w * (Rb - Ra)
        if fast:
            Fm = Fj
        else:
            B, T, F, Fm, force = posed
            P = L.n_patches
            T2 = np.empty((2 * P,) + T.shape[1:])
            T2[0::2], T2[1::2] = T[:-1], T[1:]
            if len(jp):
                T2[2 * jp] *= sc[:, None, None]
                T2[2 * jp + 1] *= sc[:, None, None]
            st = np.concatenate([B, T2, F / D], axis=0)
            X0 = (self.W @ st.reshape(len(st), 3 * M)).reshape(nr, M, 3)
            if len(jp) == 0:
                return X0.astype(dtype, copy=False)
            for i in twisted.nonzero()[0]:  # its patch again, with its child's swing only
                p, (r0, r1) = jp[i], self.seg[i]
                U = Mbu[i] @ np.linalg.inv(Mrel[self._jbones[i, 1]])
                sp = self.jslots[self._slot_joint == i]
                s2 = st.copy()
                s2[p + 1] = B[p + 1] @ U[:3, :3].T + U[:3, 3]
                s2[len(B) + 2 * p + 1] = T2[2 * p + 1] @ U[:3, :3].T
                s2[len(B) + 2 * P + sp] = tf.rotate(Fj[self._slot_joint == i], force[sp]) / D
                X0[r0:r1] = (self.W[r0:r1] @ s2.reshape(len(s2), 3 * M)).reshape(r1 - r0, M, 3)
            Fm = Fm[self.jslots]
            if twisted.any():
                Fm[tj] = Fj[tj]
        d = self._constants(D, fast)
        A = d["A"]
        out = np.empty((nr, M, 3), dtype=dtype)
        if fast:
            XA = np.empty((3, d["n_act"], M + 1))
            for k, act, sl, H in d["rigid"]:
                Mk = Mrel[k, :3, :]
                if act:
                    np.matmul(Mk, H, out=XA[:, sl].reshape(3, -1))
                else:
                    np.matmul(H, Mk.T.astype(dtype), out=out[sl].reshape(-1, 3))
            for i, bs, sl, G in d["joint"]:
                Mb = Mrel[bs, :3, :]  # (bones, 3, 4)
                if twisted[i]:
                    Mb[bs == self._jbones[i, 1]] = Mbu[i, :3, :]
                C = np.empty((3, len(bs), 7))
                C[:, :, 0:3] = Mb[:, :, :3].transpose(1, 0, 2)
                C[:, :, 3:6] = C[:, :, 0:3] * sc[i]
                C[:, :, 6] = Mb[:, :, 3].T
                np.matmul(C.reshape(3, -1), G, out=XA[:, sl].reshape(3, -1))
        else:
            out[:] = X0
            XA = _cm(X0[A])
        lscale = np.cbrt(vscale)
        X1s = self._response(Fm, d, lscale, across)  # p is then the same for a scaled armature
        for i in twisted.nonzero()[0]:
            sl = d["segs"][i]
            X = XA[:, sl]
            self._twist_rows(X, X1s[i], i, tau[i], Mbu[i], d["twist_w"][i])
            if not isinstance(sl, slice):
                XA[:, sl] = X
        R3 = Mrel[:, :3, :3]
        # per bone, a bound on its largest stretch (the square root of the largest row sum of
        # |R^T R|), for the tests of rigid rows
        stretch = np.sqrt(np.abs(np.matmul(R3.transpose(0, 2, 1), R3)).sum(axis=2).max(axis=1))
        f = dict(sides=d["sides"], J=J, n=n, bones=bones, scale=lscale, fade=fade, Mrel=Mrel,
                 stretch=stretch, across=across)
        target = d["volume"] * vscale
        p = np.zeros(len(jp))
        for i, sl in enumerate(d["segs"]):
            # joint i's pressure: the volume between its key rings with its own plane step
            # kept at rest, by two secant steps seeded with the chord of the free response
            sub, cols = d["subs"][i], d["cols"]
            X0, X1 = XA[:, sl][:, sub][..., cols], X1s[i][:, sub][..., cols]
            s = d["seg_sides"][i]
            Jn = n[i] @ J[i]
            d0 = (n[i] @ X0[:, s.rows].reshape(3, -1)).reshape(-1, X0.shape[2]) - Jn
            d1 = (n[i] @ X1[:, s.rows].reshape(3, -1)).reshape(d0.shape)

            def pressed(q, X):  # X = X0 + q X1 with joint i's plane step, in place
                dq = d0 + q * d1
                g = self._soft(s, dq, lscale[i], fade[i])
                if not g.any():
                    return X
                Y = X[:, s.rows] + n[i][:, None, None] * g
                dq += g
                self._restore(n[i], Y, s, dq, g, lscale[i])
                X[:, s.rows] = Y
                return X

            Z = np.empty((3,) + X0.shape)  # p = 0 with contact, and the free response at 0 and 1
            Z[0] = X0
            Z[1] = X0
            np.add(X0, X1, out=Z[2])
            pressed(0.0, Z[0])
            V0, Va, Vb = _volume(Z, J[i])
            dV = Vb - Va  # volume per unit p, no contact
            p1 = (target[i] - V0) / dV if abs(dV) > 1e-300 else 0.0
            V1 = _volume(pressed(p1, X0 + p1 * X1), J[i])
            # the contact can flatten (or, past a fold, reverse) the volume's response to p;
            # the secant's slope is kept within SLOPE_RANGE of the free response's, so that
            # the step stays bounded rather than running off to a blown-up skin (and p moves
            # continuously with the pose: no branch on how small V1 - V0 is)
            slope = dV
            if p1 != 0.0 and abs(dV) > 1e-300:
                slope = dV * min(max((V1 - V0) / (p1 * dV), SLOPE_RANGE[0]), SLOPE_RANGE[1])
            q = p1 + ((target[i] - V1) / slope if abs(slope) > 1e-300 else 0.0)
            # where the target lies between V0 and V1 the root does too: between 0 and p1 (at a
            # strong bend whose crease gives back more than the pressure adds, the bounded slope
            # would step past 0, to a pressure that draws the elbow in)
            if (target[i] - V0) * (target[i] - V1) < 0.0:
                q = min(max(q, min(p1, 0.0)), max(p1, 0.0))
            p[i] = q * fade[i]
            XA[:, sl] += p[i] * X1s[i]
        self.pressure = p * lscale * d["radius"]
        self._press(XA, f)
        self._keep_out(XA, Mrel, f)
        self._order(XA, f)
        oA = out[A]  # a coordinate at a time: twice as fast as one transposed copy
        for c in range(3):
            oA[:, :, c] = XA[c, :, :-1]
        if not isinstance(A, slice):
            out[A] = oA
        return out
