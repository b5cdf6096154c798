"""Joints: bone motion from rest, the blend profile across each joint, and the joint frames.

Formulations (how a patch's curves are carried by the skeleton):
  ELBOW        (the add-on's default for the linear model) key rings 1.25 local radii either side of
               each joint, so everything else rides rigidly on its bone; the joint's patch is
               solved in world space like PLAIN, with the key tangents lengthened round the
               bend, a pressure (mostly across the bend) that keeps the joint's volume and
               contact on the inner side (see elbow/).
  JOINT_FRAME  (the add-on's default with a pose shape; Rig's default) the ODE is solved in a frame that turns about the joint with a smooth
               profile spanning the patch (mid-bone to mid-bone); the solved curves are
               carried by it.  Keeps the joint's volume and does not fold.
  PLAIN        the paper as written: key rings and tangents move rigidly with their bones,
               forces are transformed (paper eq. 1), the ODE is solved in world space.
"""
from __future__ import annotations

import numpy as np

from . import transforms as tf
from .errors import RigError
from .patches import Layout

FORMULATIONS = ("JOINT_FRAME", "PLAIN", "ELBOW")  # stored by index: append only
PROFILE = 1  # the blend profile rigs are bound with now (stored with each rig)

_EYE = np.eye(3)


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


def orthonormal(Q: np.ndarray) -> np.ndarray:
    """Nearest rotations (removes scale left by scaled armatures)."""
    U, _, Vt = np.linalg.svd(Q)
    R = U @ Vt
    neg = np.linalg.det(R) < 0
    if np.any(neg):
        U[neg, :, -1] *= -1
        R = U @ Vt
    return R


class Joints:
    """The skeleton side of a bound rig: rest bone matrices M_r, each patch's joint and its
    blend profile, and the per-patch constants of the joint frames."""

    def __init__(self, layout: Layout, rest_pose, blend_width: float = 1.0,
                 profile_version: int = PROFILE):
        rest_pose = np.asarray(rest_pose, float).reshape(-1, 4, 4)
        if not np.all(np.isfinite(rest_pose)):
            raise RigError("bone matrices contain NaN or infinite values")
        if np.any(np.abs(np.linalg.det(rest_pose[:, :3, :3])) < 1e-12):
            raise RigError("a bone matrix is singular (zero scale)")
        self.layout = L = layout
        self.rest_pose = rest_pose
        self.rest_inv = np.linalg.inv(rest_pose)
        self.blend_width = float(blend_width)
        self.profile_version = int(profile_version)
        self._joint_h = np.concatenate([L.joint_point, np.ones((L.n_patches, 1))], axis=1)
        # per patch: the joint's row of the rotation vectors (row 0, always zero, inside one bone)
        self._patch_rv = np.where(L.patch_parent != L.patch_child, L.patch_child, 0)
        # Kh = sum_i k_i E_i: E_i = [[e_i]x, -[e_i]x J], [0, 0]] turns about the joint point J
        E = np.zeros((L.n_patches, 3, 4, 4))
        for i in range(3):
            C = np.cross(np.eye(3)[i], np.eye(3))  # rows e_i x e_j: the columns of [e_i]x
            E[:, i, :3, :3] = C.T
            E[:, i, :3, 3] = -(L.joint_point @ C)
        self._skew_basis = E.reshape(L.n_patches, 3, 16)

    # ------------------------------------------------------------ motion
    def motion(self, pose: np.ndarray, rotations: bool = True):
        """Relative bone motions M_g M_r^-1 (nb, 4, 4) and joint rotation vectors (nb, 3):
        each bone's rotation relative to its parent in the chain (row 0: zero); None for
        the rotation vectors unless `rotations`.

        The per-frame entry: unscaled bones (the usual case) pass one orthonormality test,
        which NaN fails too; anything else gets the full checks.
        """
        pose = np.asarray(pose, float)
        if pose.shape != self.rest_pose.shape:
            pose = pose.reshape(-1, 4, 4)
            if pose.shape != self.rest_pose.shape:
                raise RigError(f"expected {len(self.rest_pose)} bone matrices, got {len(pose)}")
        Mrel = pose @ self.rest_inv
        R = Mrel[:, :3, :3]
        Rt = np.swapaxes(R, -1, -2)
        rigid = np.abs(R @ Rt - _EYE).max() <= 1e-6
        if not rigid:
            if not np.all(np.isfinite(Mrel)):
                raise RigError("bone matrices contain NaN or infinite values")
            det = np.linalg.det(R)
            if np.any(np.abs(det) < 1e-12):
                raise RigError(f"bone {int(np.argmin(np.abs(det)))} of the chain is scaled to zero")
        return Mrel, (self._rotvecs(R, Rt, rigid) if rotations else None)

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
                    Q = orthonormal(Q)
            rv[1:] = tf.log_rotation(Q)
        return rv

    # ----------------------------------------------------------- profile
    def weights(self, patch: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Child-bone weight at parameter u of each patch (the blend profile)."""
        return profile(u, self.layout.joint_u[patch], self.blend_width, self.profile_version)

    # ------------------------------------------------------------ frames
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

    def slot_frames(self, Mrel: np.ndarray, rv: np.ndarray):
        """The joint frames at the curve vertices (force slots): rotation and offset."""
        L = self.layout
        return self.frames(Mrel, rv, L.slot_patch, self.weights(L.slot_patch, L.slot_u))

    def force_matrices(self, Mrel: np.ndarray) -> np.ndarray:
        """Blended 3x3 force transforms per slot: sum_j w_j (M_gj M_rj^-1)_3x3 (eq. 1)."""
        L = self.layout
        w = self.weights(L.slot_patch, L.slot_u)
        Ra = Mrel[L.patch_parent[L.slot_patch], :3, :3]
        Rb = Mrel[L.patch_child[L.slot_patch], :3, :3]
        return (1 - w)[:, None, None] * Ra + w[:, None, None] * Rb
