"""The per-frame kernel: a bound rig's skin (and its force field) for a pose of the bones."""
from __future__ import annotations

import numpy as np

from . import beam, elbow, forces, patches, transforms as tf
from .errors import RigError
from .rig import Rig


class Evaluator:
    """Per-frame evaluation of a rig at a fixed output resolution.

    All matrices that depend only on the layout and resolution are built once.  For the
    joint-frame formulation the solve itself is precomputed (the local curves are affine in
    1/D and the joints' ratios), so a frame is the bones' joint frames, one vector-matrix
    product (none for a model without a pose shape) and one batched 3x4 affine product
    written straight into the (rows, points, 3) output; the plain formulation solves with
    one matrix product.  Work arrays are coordinate-major (rows, 3 or 4, points).
    `dtype=np.float32` halves the work for mesh output; float64 is the default for checking.
    """

    def __init__(self, rig: Rig, subdivisions: int = 4, dtype=np.float64):
        self.rig = rig
        self.dtype = np.dtype(dtype)
        L = rig.layout
        self.sampling = S = patches.sample(L, subdivisions)
        nr, nk, ns = len(S.row_u), len(L.key_rings), len(L.slot_u)
        H = beam.hermite_basis(S.row_u)
        lengths = L.patch_length()[S.row_patch]
        rows = np.arange(nr)
        Hm = np.zeros((nr, nk))
        Hd = np.zeros((nr, nk))
        Hm[rows, S.row_patch] = H[:, 0]
        Hm[rows, S.row_patch + 1] = H[:, 2]
        Hd[rows, S.row_patch] = H[:, 1] * lengths
        Hd[rows, S.row_patch + 1] = H[:, 3] * lengths
        Ag = np.zeros((nr, ns))
        for p, sl in enumerate(L.patch_slots):
            r = S.row_patch == p
            Ag[np.ix_(r, np.arange(ns)[sl])] = beam.load_matrix(S.row_u[r], L.slot_u[sl])
        self.Hm, self.Hd, self.Ag = Hm, Hd, Ag
        self.W = np.hstack([Hm, Hd, Ag]).astype(self.dtype)
        self.M = rig.rest_rings.shape[1]
        self.row_w = rig.joints.weights(S.row_patch, S.row_u)
        # per-row frame coefficients (1, sin, 1 - cos, w) scattered into each row's patch block
        P = L.n_patches
        at = np.arange(nr)[:, None] * (4 * P) + S.row_patch[:, None] * 4 + np.arange(4)
        self._coef = np.zeros((nr, 4 * P))
        self._coef.flat[at[:, 0]] = 1.0
        self._coef.flat[at[:, 3]] = self.row_w
        self._at_sin, self._at_cos = at[:, 1], at[:, 2]
        self._static_local = None  # a model without pose shape: its local curves, cache key
        self._static_key = None
        self._basis = None  # built on first use (joint-frame formulation)
        self._row_interp = None  # rows from curve vertices, for row_forces()
        self._elbow = elbow.Elbow(self) if rig.formulation == "ELBOW" else None

    @property
    def crease_room(self) -> float:
        """Elbow: the least width of the soft wall in a crease, in metres (0: set by the skin's
        rows alone); room for the faces of a coarser mesh the skin drives to follow it."""
        return self._elbow.room if self._elbow is not None else 0.0

    @crease_room.setter
    def crease_room(self, value: float) -> None:
        if self._elbow is not None:
            self._elbow.room = max(float(value), 0.0)

    @property
    def thinning(self) -> float:
        """Elbow: the flesh's Poisson's ratio, by which skin stretched round the outside of a
        bent joint draws in (0: off; odeskin.core.elbow.thinning)."""
        return self._elbow.thinning if self._elbow is not None else 0.0

    @thinning.setter
    def thinning(self, value: float) -> None:
        if self._elbow is not None:
            self._elbow.thinning = min(max(float(value), 0.0), 0.5)

    def rigid_ends(self):
        """Where the skin rides on its first bone and on its last: the rest centres of the
        rows where an Elbow's first joint patch starts and its last one ends (its key rings,
        Joint Reach radii either side of the joint); None at an end where that patch reaches
        the skin's first (or last) row, and for the other formulations, whose patches run
        mid-bone to mid-bone; with Thinning, where the bands beyond those key rings end (or
        the key ring, where the band runs to the skin's end).  (A
        mesh the skin drives blends into its own deformation there:
        where both follow one bone they agree, while across a joint's patch the skin's
        crease and the mesh's own do not, and a blend of the two folds.)"""
        E = self._elbow
        if E is None or not len(E.seg):
            return None, None
        centres = self.evaluate(self.rig.rest_pose).mean(axis=1)
        r0, r1 = E.seg[0][0], E.seg[-1][1]
        if E.thinning > 0.0:  # with Thinning, the bands beyond the key rings swell too
            bands = E._data[1]["thin_band"]
            first = [b for b in bands[0] if b[3][0] < r0]
            last = [b for b in bands[-1] if b[3][0] > r1]
            past0 = int(first[0][3][-1]) - 1 if first else r0  # the first row past the band
            past1 = int(last[0][3][-1]) + 1 if last else r1
            # a band that runs to the skin's end leaves no rigid row past it: the mesh then
            # blends over the band, a few per cent fuller than the bone carries it, not over
            # the crease (a finger's, whose bands reach its knuckle and its tip)
            r0 = past0 if past0 > 0 else r0
            r1 = past1 if past1 < len(centres) - 1 else r1
        return (centres[r0] if r0 > 0 else None), (centres[r1] if r1 < len(centres) - 1 else None)

    @property
    def n_rows(self) -> int:
        return len(self.sampling.row_u)

    def _solve(self, B, T, F, D):
        """C = Hm B + Hd T + (1/D) A F for all curves at once: (rows, points, 3)."""
        stacked = np.concatenate([B, T, F / D], axis=0)  # (n, points, 3)
        n, M = stacked.shape[:2]
        return (self.W @ stacked.reshape(n, 3 * M).astype(self.dtype)).reshape(self.n_rows, M, 3)

    def _curve_basis(self):
        """The joint-frame models' local curves are affine in 1/D and in the joints' ratios r:
        local = G0 + F0 / D + sum_j r_j (Gj + Fj / D), with G the key-ring (Hermite) part and
        F the force part of the solve.  Rows of the returned (parts, rows * 4 * points) basis,
        coordinate-major with a fourth row of ones on G0 (homogeneous); and the joints used."""
        rig, L = self.rig, self.rig.layout
        nr, M = self.n_rows, self.M

        def cm(A, X):  # A (rows, n) times X (n, points, 3) -> (rows, 3, points)
            return (A @ X.reshape(len(X), -1)).reshape(nr, M, 3).transpose(0, 2, 1)

        parts = [cm(self.Hm, rig.key_pos) + cm(self.Hd, rig.key_tan), cm(self.Ag, rig.rest_force)]
        joints = []  # (pose shape, joint) of each pair of parts
        nb = len(rig.rest_pose)
        for k, (dk, dt, df) in enumerate(rig.differences()):  # none without a pose shape
            for j in range(nb):
                e = np.zeros(nb)
                e[j] = 1.0
                pr, kr = rig.spread(e)
                if not np.any(kr) and not np.any(pr):
                    continue
                sr = pr[L.slot_patch]
                parts.append(cm(self.Hm, kr[:, None, None] * dk) + cm(self.Hd, kr[:, None, None] * dt))
                parts.append(cm(self.Ag, sr[:, None, None] * df))
                joints.append((k, j))
        basis = np.zeros((len(parts), nr, 4, M), dtype=self.dtype)
        for i, part in enumerate(parts):
            basis[i, :, :3] = part
        basis[0, :, 3] = 1.0
        return basis.reshape(len(parts), -1), np.array(joints, dtype=int).reshape(-1, 2)

    def _local(self, W, D):
        """Local curves (rows, 4, points), homogeneous, for the pose shapes' weights per joint
        W (S, nb) and rigidity D."""
        rig = self.rig
        key = (rig.model, rig.revision)
        if self._basis is None or self._basis[0] != key:  # built once per bound pose shape
            self._basis = (key,) + self._curve_basis()
        _, basis, joints = self._basis
        c = np.empty(len(basis), dtype=self.dtype)
        c[0], c[1] = 1.0, 1.0 / D
        w = W[joints[:, 0], joints[:, 1]] if len(joints) else np.zeros(0)
        c[2::2] = w
        c[3::2] = w / D
        return (c @ basis).reshape(self.n_rows, 4, self.M)

    def evaluate(self, pose, D: float | None = None) -> np.ndarray:
        """Skin positions (rows, M, 3), C-contiguous, for bone matrices `pose` (nb, 4, 4)."""
        rig = self.rig
        L = rig.layout
        D = rig.D_bind if D is None else float(D)
        if not np.isfinite(D) or D <= 0:
            raise RigError("flexural rigidity must be positive")
        J = rig.joints
        E = self._elbow
        if E is not None and E.fast():  # only the joints' patches are solved
            return E.evaluate(J.motion(pose, rotations=False)[0], D, self.dtype)
        Mrel, rv = J.motion(pose)
        if rig.formulation in ("PLAIN", "ELBOW"):
            key_pos, key_tan, force = rig.key_pos, rig.key_tan, rig.rest_force
            share = np.zeros(L.n_patches)  # how much of the pose shapes each patch shows
            for w, (dk, dt, df) in zip(rig.shape_weights(rv), rig.differences()):
                pr, kr = rig.spread(w)
                key_pos = key_pos + kr[:, None, None] * dk
                key_tan = key_tan + kr[:, None, None] * dt
                force = force + pr[L.slot_patch][:, None, None] * df
                share += np.abs(pr)
            kb = L.key_bone
            B = tf.apply(Mrel[kb], key_pos)
            T = tf.rotate(Mrel[kb, :3, :3], key_tan)
            Fm = J.force_matrices(Mrel)
            F = tf.rotate(Fm, force)
            if E is None:
                return self._solve(B, T, F, D)
            fade = 1.0 - np.clip(share[E.joint_patches], 0.0, 1.0)
            return E.evaluate(Mrel, D, self.dtype, (B, T, F, Fm, force), fade)
        if not forces.get(rig.model).pose_shape:
            if self._static_key != (D, rig.revision):  # these curves stay from frame to frame
                self._static_local = self._local(np.zeros((0, len(rv))), D)
                self._static_key = (D, rig.revision)
            local_h = self._static_local
        else:
            local_h = self._local(rig.shape_weights(rv), D)
        # frame of every row: C @ G, C holding (1, sin, 1 - cos, w) in the row's patch block
        G, phi = J.frame_maps(Mrel, rv)
        ang = self.row_w * phi[self.sampling.row_patch]
        C = self._coef
        C.flat[self._at_sin] = np.sin(ang)
        C.flat[self._at_cos] = 1.0 - np.cos(ang)
        X = (C @ G.reshape(-1, 12)).astype(self.dtype).reshape(-1, 3, 4)
        out = np.empty((self.n_rows, self.M, 3), dtype=self.dtype)
        np.matmul(X, local_h, out=out.transpose(0, 2, 1))  # written straight into (rows, M, 3)
        return out

    def forces(self, pose) -> np.ndarray:
        """The frame's sculpting-force field F (D C'''' = F) at the curve vertices, in the
        pose's space: (slots, M, 3), one entry per (patch, ring) slot (a key ring shared by two
        patches has one in each; `rig.layout.slot_ring` names the ring)."""
        rig = self.rig
        L, J = rig.layout, rig.joints
        Mrel, rv = J.motion(pose)
        F_local = rig.rest_force
        for w, (_, _, df) in zip(rig.shape_weights(rv), rig.differences()):
            F_local = F_local + rig.spread(w)[0][L.slot_patch][:, None, None] * df
        if rig.formulation == "JOINT_FRAME":
            R, _ = J.slot_frames(Mrel, rv)
        else:
            R = J.force_matrices(Mrel)
        F = tf.rotate(R, F_local)
        if self._elbow is not None:  # the pressure of the last evaluated frame, with its weights
            E = self._elbow
            rows = np.isin(L.slot_patch, E.joint_patches)
            idx = np.searchsorted(E.joint_patches, L.slot_patch[rows])
            p = np.zeros((len(L.slot_u), self.M))
            p[rows] = (E.pressure[idx] * rig.D_bind)[:, None] * E.weight
            # along the posed unit normals, as the solve presses (pressure.py: _response); the
            # force transforms carry a scaled armature's scale, which the pressure has already
            F = F + p[:, :, None] * elbow._unit(tf.rotate(R, E.normal))
        return F

    def row_forces(self, pose) -> np.ndarray:
        """The force field at every output ring (rows, M, 3): forces(pose) interpolated
        linearly in u between the curve vertices of each row's patch."""
        if self._row_interp is None:
            L, S = self.rig.layout, self.sampling
            A = np.zeros((self.n_rows, len(L.slot_u)))
            for r, (p, u) in enumerate(zip(S.row_patch, S.row_u)):
                sl = L.patch_slots[p]
                us = L.slot_u[sl]
                k = int(np.clip(np.searchsorted(us, u, side="right") - 1, 0, len(us) - 2))
                t = (u - us[k]) / (us[k + 1] - us[k])
                A[r, sl.start + k] = 1.0 - t
                A[r, sl.start + k + 1] = t
            self._row_interp = A
        F = self.forces(pose)
        return (self._row_interp @ F.reshape(len(F), -1)).reshape(self.n_rows, self.M, 3)
