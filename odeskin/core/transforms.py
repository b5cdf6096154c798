"""Rigid-transform helpers for bone matrices (4x4, column vectors, numpy only)."""
from __future__ import annotations

import numpy as np


def apply(M: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Apply 4x4 matrices M (..., 4, 4) to points P (..., n, 3)."""
    return P @ np.swapaxes(M[..., :3, :3], -1, -2) + M[..., None, :3, 3]


def rotate(R: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Apply 3x3 matrices R (..., 3, 3) to vectors V (..., n, 3)."""
    return V @ np.swapaxes(R, -1, -2)


_AXIS_I = np.array([2, 0, 1])
_AXIS_J = np.array([1, 2, 0])


def log_rotation(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (axis * angle) of rotation matrices R (..., 3, 3)."""
    R = np.asarray(R, float)
    w = R[..., _AXIS_I, _AXIS_J] - R[..., _AXIS_J, _AXIS_I]  # 2 sin(angle) * axis
    s2 = np.sqrt((w * w).sum(axis=-1))
    angle = np.arctan2(s2, R.trace(axis1=-2, axis2=-1) - 1.0)
    # angle / (2 sin angle) -> 1/2 as the angle -> 0 (and w = 0 at exactly 0)
    rv = w * (angle / np.maximum(s2, 1e-300))[..., None]
    # Near pi the antisymmetric part vanishes: take the axis from the symmetric part,
    # (R + R^T) / 2 - cos(angle) I = (1 - cos(angle)) k k^T.
    near_pi = angle > np.pi - 1e-4
    if near_pi.any():
        Rp = R[near_pi]
        cos = (np.trace(Rp, axis1=-2, axis2=-1) - 1.0) / 2.0
        S = (Rp + np.swapaxes(Rp, -1, -2)) / 2.0 - cos[:, None, None] * np.eye(3)
        idx = np.argmax(np.diagonal(S, axis1=-2, axis2=-1), axis=-1)
        axis = S[np.arange(len(Rp)), :, idx]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        # keep the sign consistent with the (small) antisymmetric part
        sgn = np.sign(np.sum(axis * w[near_pi], axis=-1))
        sgn[sgn == 0] = 1.0
        rv[near_pi] = axis * (angle[near_pi] * sgn)[..., None]
    return rv


def exp_rotation(rv: np.ndarray) -> np.ndarray:
    """Rotation matrices of rotation vectors rv (..., 3) (Rodrigues)."""
    rv = np.asarray(rv, float)
    angle = np.linalg.norm(rv, axis=-1)
    safe = np.where(angle < 1e-12, 1.0, angle)
    k = rv / safe[..., None]
    K = np.zeros(rv.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2] = -k[..., 2], k[..., 1]
    K[..., 1, 0], K[..., 1, 2] = k[..., 2], -k[..., 0]
    K[..., 2, 0], K[..., 2, 1] = -k[..., 1], k[..., 0]
    s = np.sin(angle)[..., None, None]
    c = (1.0 - np.cos(angle))[..., None, None]
    return np.eye(3) + s * K + c * (K @ K)



def quaternions(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) as (w, x, y, z) of rotation matrices (..., 3, 3), w >= 0."""
    R = np.asarray(R, float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    q = np.empty(R.shape[:-2] + (4,))
    q[..., 0] = np.sqrt(np.maximum(0.0, 1 + m00 + m11 + m22)) / 2
    q[..., 1] = np.copysign(np.sqrt(np.maximum(0.0, 1 + m00 - m11 - m22)) / 2, R[..., 2, 1] - R[..., 1, 2])
    q[..., 2] = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 + m11 - m22)) / 2, R[..., 0, 2] - R[..., 2, 0])
    q[..., 3] = np.copysign(np.sqrt(np.maximum(0.0, 1 - m00 - m11 + m22)) / 2, R[..., 1, 0] - R[..., 0, 1])
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def twist_angles(R: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """The twist of rotations R (..., 3, 3) about unit axes (..., 3), in (-pi, pi]: R = swing
    twist with the twist about the axis and the swing about an axis normal to it.  A half
    turn's two branches are one rotation; it is taken as +pi."""
    q = quaternions(R)
    s = (q[..., 1:] * axis).sum(axis=-1)
    t = 2.0 * np.arctan2(s, q[..., 0])  # w >= 0: in [-pi, pi]
    return np.where(t <= -np.pi, t + 2.0 * np.pi, t)
