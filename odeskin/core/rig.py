"""A skin rig: rest force field, the three force models and per-frame evaluation.

Force models (paper section 2):
  LINEAR         eq. 1: forces follow the bones through the 3x3 part of M_g M_r^-1,
                 blended with per-node weights.
  INTERPOLATION  eq. 2: rest and final-pose fields, blended by theta / theta_f
                 (clamped to [0, 1]).
  EXTRAPOLATION  eq. 2 with the pose adjacent to rest in place of the final pose,
                 used beyond theta_a (optionally limited).

Formulations (how a patch's curves are carried by the skeleton):
  JOINT_FRAME    (default) the ODE is solved in a frame that turns about the joint with a
                 smooth profile spanning the patch (mid-bone to mid-bone); the solved curves
                 are carried by it.
                 Keeps the joint's volume and does not fold.
  PLAIN          the paper as written: key rings and tangents move rigidly with their
                 bones, forces are transformed, the ODE is solved in world space.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import beam, layout as lay, transforms as tf

FORMULATIONS = ("JOINT_FRAME", "PLAIN")
MODELS = ("LINEAR", "INTERPOLATION", "EXTRAPOLATION")
MIN_TARGET_ANGLE = 1e-3  # radians: a final/adjacent pose must bend a joint by more


class RigError(ValueError):
    """Raised for input that cannot be bound."""


PROFILE = 1  # the blend profile rigs are bound with now (stored with each rig)


def profile(u, joint_u, width: float, version: int = PROFILE) -> np.ndarray:
    """Blend weight of the child bone along a patch: 0 at u = 0, 1 at u = 1, C1 with zero
    slope at both ends (a smoothstep).

    Version 1: the smoothstep runs in u (arc length along the patch), so the turn is spread
    evenly over both sides of a joint that is off the patch's middle; a width below 1
    shrinks the ramp towards the joint.  Version 0 (rigs bound before version 1 existed):
    u is first remapped by a power law that puts the joint at weight 1/2, which crowds the
    turn into the shorter side and folds it sooner.
    """
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    ju = np.clip(np.asarray(joint_u, float), 0.05, 0.95)
    w = max(float(width), 1e-3)
    if version == 0:
        t = u ** (np.log(0.5) / np.log(ju))
        t = np.clip((t - 0.5) / w + 0.5, 0.0, 1.0)
    else:
        t = np.clip((u - ju) / w + ju, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


@dataclass
class Rig:
    rest_rings: np.ndarray      # (K, M, 3) rest skin, world space
    heads: np.ndarray           # (nb, 3) rest bone heads
    tails: np.ndarray           # (nb, 3) rest bone tails
    rest_pose: np.ndarray       # (nb, 4, 4) rest bone matrices M_r (world)
    D_bind: float               # flexural rigidity the force fields were computed with
    formulation: str = "JOINT_FRAME"
    blend_width: float = 1.0
    profile_version: int = PROFILE  # blend profile version (see profile())
    model: str = "LINEAR"
    limit: float = 0.0          # extrapolation: largest theta / theta_a (0 = none)
    layout: lay.Layout = field(init=False, repr=False)
    key_pos: np.ndarray = field(init=False, repr=False)
    key_tan: np.ndarray = field(init=False, repr=False)
    rest_force: np.ndarray = field(init=False, repr=False)
    d_key_pos: np.ndarray = field(init=False, repr=False)
    d_key_tan: np.ndarray = field(init=False, repr=False)
    d_force: np.ndarray = field(init=False, repr=False)
    joint_axis: np.ndarray = field(init=False, repr=False)
    joint_theta: np.ndarray = field(init=False, repr=False)
    revision: int = field(init=False, default=0)  # counts set_target() calls (evaluator caches)

    # ------------------------------------------------------------------ bind
    def __post_init__(self):
        if self.formulation not in FORMULATIONS:
            raise RigError(f"unknown formulation {self.formulation!r}")
        if self.model not in MODELS:
            raise RigError(f"unknown model {self.model!r}")
        if not np.isfinite(self.D_bind) or self.D_bind <= 0:
            raise RigError("flexural rigidity must be positive")
        self.rest_rings = lay.check_rings(self.rest_rings)
        self.rest_pose = np.asarray(self.rest_pose, float).reshape(-1, 4, 4)
        if not np.all(np.isfinite(self.rest_pose)):
            raise RigError("bone matrices contain NaN or infinite values")
        if np.any(np.abs(np.linalg.det(self.rest_pose[:, :3, :3])) < 1e-12):
            raise RigError("a bone matrix is singular (zero scale)")
        self._rest_inv = np.linalg.inv(self.rest_pose)
        self.layout = lay.plan(self.rest_rings, self.heads, self.tails)
        L = self.layout
        self._joint_h = np.concatenate([L.joint_point, np.ones((L.n_patches, 1))], axis=1)
        # per patch: the joint's row of joint_rotvecs (row 0, always zero, inside one bone)
        self._patch_rv = np.where(L.patch_parent != L.patch_child, L.patch_child, 0)
        # Kh = sum_i k_i E_i: E_i = [[e_i]x, -[e_i]x J], [0, 0]] turns about the joint point J
        E = np.zeros((L.n_patches, 3, 4, 4))
        for i in range(3):
            C = np.cross(np.eye(3)[i], np.eye(3))  # rows e_i x e_j: the columns of [e_i]x
            E[:, i, :3, :3] = C.T
            E[:, i, :3, 3] = -(L.joint_point @ C)
        self._skew_basis = E.reshape(L.n_patches, 3, 16)
        self.key_pos = self.rest_rings[L.key_rings]
        self.key_tan = lay.tangents(self.rest_rings, L.s, L.key_rings)
        self.rest_force = self._invert(self.rest_rings[L.slot_ring], self.key_pos, self.key_tan)
        nb = len(self.rest_pose)
        self.d_key_pos = np.zeros_like(self.key_pos)
        self.d_key_tan = np.zeros_like(self.key_tan)
        self.d_force = np.zeros_like(self.rest_force)
        self.joint_axis = np.zeros((nb, 3))
        self.joint_theta = np.zeros(nb)

    @property
    def size(self) -> float:
        return float(np.ptp(self.rest_rings.reshape(-1, 3), axis=0).max())

    def _invert(self, slot_pos, key_pos, key_tan) -> np.ndarray:
        """Nodal forces reproducing slot positions, patch by patch (the inverse problem)."""
        L = self.layout
        lengths = L.patch_length()
        F = np.zeros_like(slot_pos)
        for p, sl in enumerate(L.patch_slots):
            F[sl] = beam.rest_force(
                L.slot_u[sl], slot_pos[sl], key_pos[p], key_tan[p] * lengths[p],
                key_pos[p + 1], key_tan[p + 1] * lengths[p], self.D_bind)
        return F

    # ------------------------------------------------------------- skeleton
    def relative(self, pose: np.ndarray) -> np.ndarray:
        """M_g M_r^-1 for each bone."""
        return self.motion(pose)[0]

    def joint_rotvecs(self, Mrel: np.ndarray) -> np.ndarray:
        """Rotation vector of each bone relative to its parent in the chain (row 0: zero)."""
        R = Mrel[:, :3, :3]
        Rt = np.swapaxes(R, -1, -2)
        return self._rotvecs(R, Rt, np.abs(R @ Rt - _EYE).max() <= 1e-6)

    def motion(self, pose: np.ndarray):
        """Relative bone motions M_g M_r^-1 (nb, 4, 4) and joint rotation vectors (nb, 3).

        The per-frame entry: unscaled bones (the usual case) pass one orthonormality test,
        which NaN fails too; anything else gets the full checks.
        """
        pose = np.asarray(pose, float)
        if pose.shape != self.rest_pose.shape:
            pose = pose.reshape(-1, 4, 4)
            if pose.shape != self.rest_pose.shape:
                raise RigError(f"expected {len(self.rest_pose)} bone matrices, got {len(pose)}")
        Mrel = pose @ self._rest_inv
        R = Mrel[:, :3, :3]
        Rt = np.swapaxes(R, -1, -2)
        rigid = np.abs(R @ Rt - _EYE).max() <= 1e-6
        if not rigid:
            if not np.all(np.isfinite(Mrel)):
                raise RigError("bone matrices contain NaN or infinite values")
            det = np.linalg.det(R)
            if np.any(np.abs(det) < 1e-12):
                raise RigError(f"bone {int(np.argmin(np.abs(det)))} of the chain is scaled to zero")
        return Mrel, self._rotvecs(R, Rt, rigid)

    @staticmethod
    def _rotvecs(R, Rt, rigid: bool) -> np.ndarray:
        rv = np.zeros((len(R), 3))
        if len(R) > 1:
            if rigid:
                Q = Rt[:-1] @ R[1:]  # the inverse of a rotation is its transpose
            else:
                Q = np.linalg.solve(R[:-1], R[1:])
                # scale on a bone (not on the whole armature) leaves Q not quite a rotation
                if np.abs(Q @ np.swapaxes(Q, -1, -2) - _EYE).max() > 1e-6:
                    Q = _orthonormal(Q)
            rv[1:] = tf.log_rotation(Q)
        return rv

    def weights(self, patch: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Child-bone weight at parameter u of each patch (the blend profile)."""
        return profile(u, self.layout.joint_u[patch], self.blend_width, self.profile_version)

    def frame_maps(self, Mrel: np.ndarray, rv: np.ndarray):
        """The four per-patch affine maps A0..A3 (P, 4, 12) of the joint frames, and phi (P,).

        Rodrigues' formula about the joint point J, expanded: the frame at child weight w of
        patch p is A0 + sin(w phi) A1 + (1 - cos(w phi)) A2 + w A3 with A0 = M_a,
        A1 = M_a Kh, A2 = M_a Kh^2 (Kh: the axis' skew matrix acting on x - J) and A3 the
        translation (M_b - M_a) J; each a flattened 3x4 [R | t].
        """
        L = self.layout
        jrv = rv[self._patch_rv]  # zero for patches inside one bone
        phi = np.sqrt((jrv * jrv).sum(axis=1))
        k = jrv / np.maximum(phi, 1e-300)[:, None]
        Kh = (k[:, None, :] @ self._skew_basis).reshape(-1, 4, 4)
        Ma = Mrel[L.patch_parent, :3, :]
        G = np.empty((len(phi), 4, 3, 4))
        G[:, 0] = Ma
        G[:, 1] = MK = Ma @ Kh
        G[:, 2] = MK @ Kh
        G[:, 3] = 0.0
        G[:, 3, :, 3] = ((Mrel[L.patch_child, :3, :] - Ma) @ self._joint_h[..., None])[..., 0]
        return G.reshape(-1, 4, 12), phi

    def frames(self, Mrel: np.ndarray, rv: np.ndarray, patch: np.ndarray, w: np.ndarray):
        """Rigid frames turning about each patch's joint by w times the joint rotation.

        R = R_a exp(w log(R_a^-1 R_b)) and an offset keeping the joint on both bones;
        w = 0 gives the parent bone's motion, w = 1 the child's.  Returns rotation
        (n, 3, 3) and offset (n, 3).
        """
        G, phi = self.frame_maps(Mrel, rv)
        ang = w * phi[patch]
        coef = np.stack([np.ones_like(w), np.sin(ang), 1.0 - np.cos(ang), w], axis=1)
        X = (coef[:, None, :] @ G[patch]).reshape(-1, 3, 4)
        return X[:, :, :3], X[:, :, 3]

    def slot_force_matrices(self, Mrel: np.ndarray) -> np.ndarray:
        """Blended 3x3 force transforms per slot: sum_j w_j (M_gj M_rj^-1)_3x3 (eq. 1)."""
        L = self.layout
        w = self.weights(L.slot_patch, L.slot_u)
        Ra = Mrel[L.patch_parent[L.slot_patch], :3, :3]
        Rb = Mrel[L.patch_child[L.slot_patch], :3, :3]
        return (1 - w)[:, None, None] * Ra + w[:, None, None] * Rb

    # --------------------------------------------------------------- target
    def set_target(self, rings, pose, model: str, limit: float = 0.0) -> None:
        """Final (INTERPOLATION) or adjacent (EXTRAPOLATION) skin at a known pose."""
        if model not in ("INTERPOLATION", "EXTRAPOLATION"):
            raise RigError("a target shape is used by the interpolation and extrapolation models")
        rings = lay.check_rings(rings)
        if rings.shape != self.rest_rings.shape:
            raise RigError(
                f"the {'final' if model == 'INTERPOLATION' else 'adjacent'} shape has "
                f"{rings.shape[0]} rings x {rings.shape[1]} points, the rest shape "
                f"{self.rest_rings.shape[0]} x {self.rest_rings.shape[1]}")
        if len(self.rest_pose) < 2:
            raise RigError("the interpolation and extrapolation models need at least two bones")
        L = self.layout
        Mrel = self.relative(pose)
        rv = self.joint_rotvecs(Mrel)
        theta = np.linalg.norm(rv, axis=1)
        if theta.max() < MIN_TARGET_ANGLE:
            raise RigError("the target pose does not bend any joint; pick the frame where "
                           "the armature holds the final or adjacent pose")
        axis = np.where(theta[:, None] > MIN_TARGET_ANGLE, rv / np.maximum(theta, 1e-300)[:, None], 0.0)
        Minv = np.linalg.inv(Mrel)
        B_t = rings[L.key_rings]
        T_t = lay.tangents(rings, L.s, L.key_rings)
        kb = L.key_bone
        B_loc = tf.apply(Minv[kb], B_t)
        T_loc = tf.rotate(Minv[kb, :3, :3], T_t)
        if self.formulation == "PLAIN":
            F_t = self._invert(rings[L.slot_ring], B_t, T_t)
            F_loc = tf.rotate(np.linalg.inv(self.slot_force_matrices(Mrel)), F_t)
        else:
            R, t = self.frames(Mrel, rv, L.slot_patch, self.weights(L.slot_patch, L.slot_u))
            P = rings[L.slot_ring] - t[:, None, :]
            P_loc = tf.rotate(np.linalg.inv(R), P)
            F_loc = self._invert(P_loc, B_loc, T_loc)
        self.d_key_pos = B_loc - self.key_pos
        self.d_key_tan = T_loc - self.key_tan
        self.d_force = F_loc - self.rest_force
        self.joint_axis = axis
        self.joint_theta = theta
        self.model = model
        self.limit = float(limit)
        self.revision += 1

    def joint_ratios(self, rv: np.ndarray) -> np.ndarray:
        """theta / theta_f (theta_a) per joint, clamped as the model says; zero for LINEAR."""
        if self.model == "LINEAR":
            return np.zeros(len(rv))
        th = self.joint_theta
        valid = th > MIN_TARGET_ANGLE
        signed = (rv * self.joint_axis).sum(axis=1)
        r = np.where(valid, signed / np.where(valid, th, 1.0), 0.0)
        dominant = int(np.argmax(th))
        r = np.where(valid, r, r[dominant])
        hi = 1.0 if self.model == "INTERPOLATION" else (self.limit if self.limit > 0 else np.inf)
        return np.clip(r, 0.0, hi)

    def spread(self, r: np.ndarray):
        """Per-patch and per-key-ring ratios from per-joint ones (a key ring shared by two
        patches takes the mean of theirs); linear in r."""
        L = self.layout
        pr = r[np.maximum(L.patch_joint, 0)]
        kr = np.empty(len(L.key_rings))
        kr[0], kr[-1] = pr[0], pr[-1]
        kr[1:-1] = 0.5 * (pr[:-1] + pr[1:])
        return pr, kr

    def ratios(self, rv: np.ndarray):
        """theta / theta_f per patch and per key ring for the current joint rotations."""
        return self.spread(self.joint_ratios(rv))

    # ------------------------------------------------------------ storage
    def to_arrays(self) -> dict:
        K, M, _ = self.rest_rings.shape
        return {
            "shape": np.array([K, M, len(self.rest_pose)], dtype=np.int32),
            "rest_rings": self.rest_rings, "heads": np.asarray(self.heads, float),
            "tails": np.asarray(self.tails, float), "rest_pose": self.rest_pose,
            "D_bind": np.array([self.D_bind]), "blend_width": np.array([self.blend_width]),
            "profile": np.array([self.profile_version], dtype=np.int32),
            "limit": np.array([self.limit]),
            "formulation": np.array([FORMULATIONS.index(self.formulation)], dtype=np.int32),
            "model": np.array([MODELS.index(self.model)], dtype=np.int32),
            "rest_force": self.rest_force, "key_tan": self.key_tan,
            "d_key_pos": self.d_key_pos, "d_key_tan": self.d_key_tan, "d_force": self.d_force,
            "joint_axis": self.joint_axis, "joint_theta": self.joint_theta,
        }

    @classmethod
    def from_arrays(cls, d: dict) -> "Rig":
        """Rebuild a bound rig from stored arrays (no inversion is redone for targets)."""
        K, M, nb = (int(v) for v in np.asarray(d["shape"]).reshape(-1))
        rig = cls(
            rest_rings=np.asarray(d["rest_rings"], float).reshape(K, M, 3),
            heads=np.asarray(d["heads"], float).reshape(nb, 3),
            tails=np.asarray(d["tails"], float).reshape(nb, 3),
            rest_pose=np.asarray(d["rest_pose"], float).reshape(nb, 4, 4),
            D_bind=float(d["D_bind"][0]), formulation=FORMULATIONS[int(d["formulation"][0])],
            blend_width=float(d["blend_width"][0]),
            profile_version=int(d["profile"][0]) if "profile" in d else 0)
        rig.rest_force = np.asarray(d["rest_force"], float).reshape(rig.rest_force.shape)
        rig.key_tan = np.asarray(d["key_tan"], float).reshape(rig.key_tan.shape)
        rig.d_key_pos = np.asarray(d["d_key_pos"], float).reshape(rig.key_pos.shape)
        rig.d_key_tan = np.asarray(d["d_key_tan"], float).reshape(rig.key_tan.shape)
        rig.d_force = np.asarray(d["d_force"], float).reshape(rig.rest_force.shape)
        rig.joint_axis = np.asarray(d["joint_axis"], float).reshape(-1, 3)
        rig.joint_theta = np.asarray(d["joint_theta"], float).reshape(-1)
        rig.model = MODELS[int(d["model"][0])]
        rig.limit = float(d["limit"][0])
        rig.revision += 1
        return rig


_EYE = np.eye(3)


def _orthonormal(Q: np.ndarray) -> np.ndarray:
    """Nearest rotations (removes scale left by scaled armatures)."""
    U, _, Vt = np.linalg.svd(Q)
    R = U @ Vt
    neg = np.linalg.det(R) < 0
    if np.any(neg):
        U[neg, :, -1] *= -1
        R = U @ Vt
    return R


class Evaluator:
    """Per-frame evaluation of a rig at a fixed output resolution.

    All matrices that depend only on the layout and resolution are built once.  For the
    joint-frame formulation the solve itself is precomputed (the local curves are affine in
    1/D and the joints' ratios), so a frame is the bones' joint frames, one vector-matrix
    product (none for the linear model) and one batched 3x4 affine product written straight
    into the (rows, points, 3) output; the plain formulation solves with one matrix product.
    Work arrays are coordinate-major (rows, 3 or 4, points).  `dtype=np.float32` halves the
    work for mesh output; float64 is the default for checking.
    """

    def __init__(self, rig: Rig, subdivisions: int = 4, dtype=np.float64):
        self.rig = rig
        self.dtype = np.dtype(dtype)
        L = rig.layout
        self.sampling = S = lay.sample(L, subdivisions)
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
        self.row_w = rig.weights(S.row_patch, S.row_u)
        # per-row frame coefficients (1, sin, 1 - cos, w) scattered into each row's patch block
        P = L.n_patches
        at = np.arange(nr)[:, None] * (4 * P) + S.row_patch[:, None] * 4 + np.arange(4)
        self._coef = np.zeros((nr, 4 * P))
        self._coef.flat[at[:, 0]] = 1.0
        self._coef.flat[at[:, 3]] = self.row_w
        self._at_sin, self._at_cos = at[:, 1], at[:, 2]
        self._static_local = None  # the linear model's local curves, and their cache key
        self._static_key = None
        self._basis = None  # built on first use (joint-frame formulation)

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
        joints = []
        for j in range(len(rig.rest_pose) if rig.model != "LINEAR" else 0):  # no deltas
            e = np.zeros(len(rig.rest_pose))
            e[j] = 1.0
            pr, kr = rig.spread(e)
            if not np.any(kr) and not np.any(pr):
                continue
            sr = pr[L.slot_patch]
            parts.append(cm(self.Hm, kr[:, None, None] * rig.d_key_pos)
                         + cm(self.Hd, kr[:, None, None] * rig.d_key_tan))
            parts.append(cm(self.Ag, sr[:, None, None] * rig.d_force))
            joints.append(j)
        basis = np.zeros((len(parts), nr, 4, M), dtype=self.dtype)
        for i, part in enumerate(parts):
            basis[i, :, :3] = part
        basis[0, :, 3] = 1.0
        return basis.reshape(len(parts), -1), np.array(joints, dtype=int)

    def _local(self, r, D):
        """Local curves (rows, 4, points), homogeneous, for joint ratios r and rigidity D."""
        rig = self.rig
        key = (rig.model, rig.revision)
        if self._basis is None or self._basis[0] != key:  # built once per bound target
            self._basis = (key,) + self._curve_basis()
        _, basis, joints = self._basis
        c = np.empty(len(basis), dtype=self.dtype)
        c[0], c[1] = 1.0, 1.0 / D
        c[2::2] = r[joints]
        c[3::2] = r[joints] / D
        return (c @ basis).reshape(self.n_rows, 4, self.M)

    def evaluate(self, pose, D: float | None = None) -> np.ndarray:
        """Skin positions (rows, M, 3), C-contiguous, for bone matrices `pose` (nb, 4, 4)."""
        rig = self.rig
        L = rig.layout
        D = rig.D_bind if D is None else float(D)
        if not np.isfinite(D) or D <= 0:
            raise RigError("flexural rigidity must be positive")
        Mrel, rv = rig.motion(pose)
        if rig.formulation == "PLAIN":
            pr, kr = rig.ratios(rv)
            sr = pr[L.slot_patch]
            kb = L.key_bone
            B = tf.apply(Mrel[kb], rig.key_pos + kr[:, None, None] * rig.d_key_pos)
            T = tf.rotate(Mrel[kb, :3, :3], rig.key_tan + kr[:, None, None] * rig.d_key_tan)
            F = tf.rotate(rig.slot_force_matrices(Mrel),
                          rig.rest_force + sr[:, None, None] * rig.d_force)
            return self._solve(B, T, F, D)
        if rig.model == "LINEAR":
            if self._static_key != (D, rig.revision):  # the linear model's curves stay
                self._static_local = self._local(np.zeros(len(rv)), D)
                self._static_key = (D, rig.revision)
            local_h = self._static_local
        else:
            local_h = self._local(rig.joint_ratios(rv), D)
        # frame of every row: C @ G, C holding (1, sin, 1 - cos, w) in the row's patch block
        G, phi = rig.frame_maps(Mrel, rv)
        ang = self.row_w * phi[self.sampling.row_patch]
        C = self._coef
        C.flat[self._at_sin] = np.sin(ang)
        C.flat[self._at_cos] = 1.0 - np.cos(ang)
        X = (C @ G.reshape(-1, 12)).astype(self.dtype).reshape(-1, 3, 4)
        out = np.empty((self.n_rows, self.M, 3), dtype=self.dtype)
        np.matmul(X, local_h, out=out.transpose(0, 2, 1))  # written straight into (rows, M, 3)
        return out
