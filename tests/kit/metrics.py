"""Shape measures of a skin grid (rows, M, 3): enclosed volume and cross-section areas."""
from __future__ import annotations

import numpy as np


def ring_areas(grid: np.ndarray) -> np.ndarray:
    """Area of each cross-section polygon (its vector area's length)."""
    P = np.asarray(grid, float)
    c = P.mean(axis=1, keepdims=True)
    a = P - c
    cross = np.cross(a, np.roll(a, -1, axis=1))
    return 0.5 * np.linalg.norm(cross.sum(axis=1), axis=1)


def closed_volume(grid: np.ndarray) -> float:
    """Volume enclosed by the tube grid closed with flat fans at both ends."""
    P = np.asarray(grid, float)
    nr, M, _ = P.shape
    j = np.arange(M)
    jn = (j + 1) % M
    tris = []
    for r in range(nr - 1):
        a, b, c, d = P[r, j], P[r, jn], P[r + 1, jn], P[r + 1, j]
        tris += [(a, b, c), (a, c, d)]
    c0, c1 = P[0].mean(axis=0), P[-1].mean(axis=0)
    tris.append((np.broadcast_to(c0, (M, 3)), P[0, jn], P[0, j]))
    tris.append((np.broadcast_to(c1, (M, 3)), P[-1, j], P[-1, jn]))
    vol = 0.0
    for a, b, c in tris:
        vol += np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0
    return abs(vol)


def volume_between_planes(grid: np.ndarray, planes) -> float:
    """Volume of the tube grid (rows, M, 3) inside every half-space a . x <= b of `planes`
    [(a, b), ...]: the region between cutting planes, in space (what a solid keeps there,
    whichever material lies in it).  The tube's open ends must lie outside the region.  By the
    divergence theorem about a point on every plane (the caps the planes cut then add
    nothing): each surface triangle clipped to the region (Sutherland-Hodgman), its signed
    tetrahedra to that point summed."""
    P = np.asarray(grid, float)
    nr, M, _ = P.shape
    A = np.array([np.asarray(a, float) for a, _ in planes])
    b = np.array([float(v) for _, v in planes])
    O = np.linalg.lstsq(A, b, rcond=None)[0]  # on every plane (two planes meet in a line)
    if np.abs(A @ O - b).max() > 1e-9 * max(1.0, np.abs(b).max()):
        raise ValueError("the planes have no common point (parallel planes)")
    j, jn = np.arange(M), (np.arange(M) + 1) % M
    a_, b_, c_, d_ = P[:-1, j], P[:-1, jn], P[1:, jn], P[1:, j]
    T = np.concatenate([np.stack([a_, b_, c_], axis=-2).reshape(-1, 3, 3),
                        np.stack([a_, c_, d_], axis=-2).reshape(-1, 3, 3)]) - O
    Ab = b - A @ O  # the planes about O: a . y <= 0 (b - a . O = 0)
    s = np.einsum("kj,tvj->tvk", A, T) - Ab  # (tri, vertex, plane): <= 0 inside
    inside = (s <= 0).all(axis=(1, 2))
    vol = np.einsum("ij,ij->i", T[inside, 0], np.cross(T[inside, 1], T[inside, 2])).sum()
    for t in np.flatnonzero(~inside & ~(s > 0).all(axis=1).any(axis=1)):  # not wholly out of a plane
        poly = list(T[t])
        for k in range(len(A)):
            out, n = [], len(poly)
            for i in range(n):
                p, q = poly[i], poly[(i + 1) % n]
                sp, sq = A[k] @ p - Ab[k], A[k] @ q - Ab[k]
                if sp <= 0:
                    out.append(p)
                if sp * sq < 0:
                    out.append(p + (q - p) * (sp / (sp - sq)))
            poly = out
            if len(poly) < 3:
                break
        for i in range(1, len(poly) - 1):
            vol += poly[0] @ np.cross(poly[i], poly[i + 1])
    return abs(vol) / 6.0
