"""Crossing faces of a skin grid, in numpy: pairs of triangles that share no vertex and pass
through each other (the count Blender's BVHTree.overlap gives, checked against it in
tests/blender/test_joint.py), so core tests can count them without Blender."""
from __future__ import annotations

import numpy as np


def grid_triangles(n_rows: int, M: int) -> np.ndarray:
    """The triangles of a closed-ring grid (rows, M) as vertex indices (two per quad)."""
    r, j = np.meshgrid(np.arange(n_rows - 1), np.arange(M), indexing="ij")
    a = r * M + j
    b = r * M + (j + 1) % M
    c = (r + 1) * M + (j + 1) % M
    d = (r + 1) * M + j
    q = np.stack([a, b, c, d], axis=-1).reshape(-1, 4)
    return np.concatenate([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


def _segments_hit(P0, P1, A, B, C, eps):
    """Whether segments P0-P1 cross triangles ABC (all (n, 3)), strictly inside both."""
    d = P1 - P0
    e1, e2 = B - A, C - A
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    ok = np.abs(det) > eps
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = P0 - A
    u = np.einsum("ij,ij->i", s, h) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    return ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)


def crossing_pairs(V: np.ndarray, tris: np.ndarray, chunk: int = 256, pairs: bool = False):
    """How many pairs of triangles that share no vertex intersect (with `pairs`, the pairs
    themselves as indices into tris, (n, 2))."""
    V = np.asarray(V, float).reshape(-1, 3)
    T = V[tris]  # (n, 3, 3)
    lo, hi = T.min(axis=1), T.max(axis=1)
    order = np.argsort(lo[:, 0])
    tris, T, lo, hi = tris[order], T[order], lo[order], hi[order]
    eps = 1e-14 * max(float(np.ptp(V, axis=0).max()), 1e-300) ** 2
    n, found = len(tris), []
    for s in range(0, n, chunk):
        e = min(s + chunk, n)
        # candidates j > i among those whose x range can still reach the chunk's
        stop = int(np.searchsorted(lo[:, 0], hi[s:e, 0].max(), side="right"))
        J = np.arange(s, stop)
        I = np.arange(s, e)
        ov = np.all((lo[I, None] <= hi[None, J]) & (lo[None, J] <= hi[I, None]), axis=2)
        ov &= J[None, :] > I[:, None]
        ii, jj = np.nonzero(ov)
        ii, jj = I[ii], J[jj]
        shared = (tris[ii][:, :, None] == tris[jj][:, None, :]).any(axis=(1, 2))
        ii, jj = ii[~shared], jj[~shared]
        if not len(ii):
            continue
        A, B = T[ii], T[jj]
        hit = np.zeros(len(ii), bool)
        for k in range(3):
            p0, p1 = A[:, k], A[:, (k + 1) % 3]
            hit |= _segments_hit(p0, p1, B[:, 0], B[:, 1], B[:, 2], eps)
            p0, p1 = B[:, k], B[:, (k + 1) % 3]
            hit |= _segments_hit(p0, p1, A[:, 0], A[:, 1], A[:, 2], eps)
        found.append(np.stack([order[ii[hit]], order[jj[hit]]], axis=1))
    found = np.concatenate(found) if found else np.zeros((0, 2), int)
    return found if pairs else len(found)


def grid_crossings(X: np.ndarray) -> int:
    """Crossing pairs of a skin grid X (rows, M, 3)."""
    X = np.asarray(X, float)
    return crossing_pairs(X.reshape(-1, 3), grid_triangles(X.shape[0], X.shape[1]))
