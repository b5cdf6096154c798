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
