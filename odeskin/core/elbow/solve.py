"""The Elbow's constants and its per-frame solve, the steps in order: the joints' patches,
their twist, the pressure, the thinning, the plane step, the bones' keep-out, the order, the
membrane."""
from __future__ import annotations

import numpy as np

from .. import beam, transforms as tf
from .common import _cm, _run, _segment_distance, _unit, _volume
from .keepout import KeepOut
from .membrane import Membrane, close_steps, twist_steps
from .order import LAYER_REACH, LAYER_STEP, ORDER_STEP, Order
from .pressure import SECANT_COLUMNS, SECANT_ROWS, Pressure
from .tangents import Tangents
from .thinning import Thinning, column_lengths
from .twist import Twist, crease_shares, creased
from .wall import CONTACT_REACH, CREASE_GAP, FREE_REACH, WALL_WIDTH, Wall, _Side


class Elbow(Tangents, Twist, Pressure, Thinning, Wall, KeepOut, Order, Membrane):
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
        self.thinning = 0.0  # the flesh's Poisson's ratio for the thinning (0: off; see thinning.py)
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

        def near(i, reach):
            """Rows of joint i's contact: within `reach` joint radii of it, or with a point
            within `reach` times its own distance from its bone's line.  Skin that reaches
            further from its bone than the joint's radius meets the other side further from the
            joint: at a bend beta, a point h from the bone's line and d along it from the joint
            reaches the bisecting plane once d < h tan(beta / 2) (a thick limb on a thin joint,
            a slanted ring)."""
            before, after = halves[i]
            at = ~before & ~after & (S.row_patch == jp[i])
            jr = np.flatnonzero(S.row_patch == jp[i])
            radius = np.linalg.norm(Xr[jr] - centre[jr][:, None], axis=2).mean()
            axis = np.where((before | at)[:, None], self.dir_a[i], self.dir_b[i])  # (rows, 3)
            rel = Xr - J[i]
            along = np.einsum("rmi,ri->rm", rel, axis)
            lateral = np.linalg.norm(rel - along[..., None] * axis[:, None], axis=2)
            return ((np.linalg.norm(centre - J[i], axis=1) <= reach * radius)
                    | np.any(np.abs(along) <= reach * lateral, axis=1)), radius

        reached = [near(i, CONTACT_REACH) for i in range(len(jp))]  # (rows, the joint's radius)
        sides = []  # (global rows, sig, wall) per joint
        radii = []  # the joint patch's mean rest radius
        for i, p in enumerate(jp):
            before, after = halves[i]
            if i > 0:  # not past the neighbouring joints
                before = before & halves[i - 1][1]
            if i + 1 < len(jp):
                after = after & halves[i + 1][0]
            at = ~before & ~after & (S.row_patch == p)
            close, radius = reached[i]
            # and on to FREE_REACH where no other joint's contact reaches: a limb closed
            # past 2 atan(CONTACT_REACH) lays its forearm on its upper arm further out
            others = np.zeros(nr, bool)
            for j in range(len(jp)):
                if j != i:
                    others |= reached[j][0]
            close = close | (near(i, FREE_REACH)[0] & ~others)
            rows = np.flatnonzero(close & (before | after | at))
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
                                                    ORDER_STEP * width, LAYER_STEP * width, LAYER_REACH * width)
            out_sides[-1].close_steps = close_steps(radii[i] / spacing)
            out_sides[-1].twist_steps = twist_steps(radii[i] / spacing)
        segs = [as_index(np.arange(r0, r1 + 1)) for (r0, r1) in self.seg]
        # each joint's span: its segment and its contact rows, which reach past the key rings
        # (the membrane's slide moves them all: its volume is measured over the span, so that
        # flesh slid across a key ring is not counted as lost)
        spans = []
        for i, (r0, r1) in enumerate(self.seg):
            rows = sides[i][0]
            lo, hi = (min(r0, int(rows[0])), max(r1, int(rows[-1]))) if len(rows) else (r0, r1)
            g = np.arange(lo, hi + 1)
            sp = as_index(g) if active[g].all() else segs[i]
            spans.append(sp if isinstance(sp, slice) and isinstance(segs[i], slice) else segs[i])
        twist_w = [np.append(self.ev.row_w[r0:r1], 1.0) for (r0, r1) in self.seg]
        twist_u = [np.append(S.row_u[r0:r1], 1.0) for (r0, r1) in self.seg]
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
                 sides=out_sides, segs=segs, spans=spans, twist_w=twist_w, twist_u=twist_u, subs=subs, seg_sides=seg_sides, volume=volume, cols=cols, radius=np.array(radii),
                 n_act=len(A), jspan=list(zip(jpos[:-1], jpos[1:])),
                 # the thinning's rest column lengths and its shape along each patch
                 thin_rest=[np.maximum(column_lengths(XrA[:, sl]), 1e-300) for sl in segs],
                 thin_shape=[np.sin(np.pi * u) ** 2 for u in twist_u],
                 thin_band=self._bands(Xr, local))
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
            tau, Mbu, bend = self._twists(Mrel, fade)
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
        # a twisted joint's patch by its swing, and its response to the pressure, before the
        # twist: the thinning's stretch of the lines along the limb is the swing's
        swing = {i: (XA[:, d["segs"][i]].copy(), X1s[i].copy())
                 for i in twisted.nonzero()[0]} if self.thinning > 0.0 else {}
        for i in twisted.nonzero()[0]:
            sl = d["segs"][i]
            X = XA[:, sl]
            self._twist_rows(X, X1s[i], i, tau[i], Mbu[i],
                             crease_shares(d["twist_w"][i], d["twist_u"][i], bend[i]))
            if not isinstance(sl, slice):
                XA[:, sl] = X
        R3 = Mrel[:, :3, :3]
        # per bone, a bound on its largest stretch (the square root of the largest row sum of
        # |R^T R|), for the tests of rigid rows
        stretch = np.sqrt(np.abs(np.matmul(R3.transpose(0, 2, 1), R3)).sum(axis=2).max(axis=1))
        f = dict(sides=d["sides"], J=J, n=n, bones=bones, scale=lscale, fade=fade, Mrel=Mrel,
                 stretch=stretch, across=across, twist=np.abs(tau) * creased(bend))
        target = d["volume"] * vscale
        p = self._pressure(XA, X1s, d, J, n, lscale, fade, target)
        self.pressure = p * lscale * d["radius"]
        if self.thinning > 0.0:
            lost = self._thin(XA, d, self._stretches(XA, swing, p, d, lscale), fade)
            self._fill_bands(XA, d, lost, vscale)
        self._press(XA, f)
        self._keep_out(XA, Mrel, f)
        self._order(XA, f)
        self._membrane(XA, f, d["segs"], d["spans"], J)
        oA = out[A]  # a coordinate at a time: twice as fast as one transposed copy
        for c in range(3):
            oA[:, :, c] = XA[c, :, :-1]
        if not isinstance(A, slice):
            out[A] = oA
        return out
