"""The output mesh: quads between the solved rings (closed around), optional end caps, UVs."""
from __future__ import annotations

import numpy as np


def topology(n_rows: int, M: int, caps: bool, flip: bool):
    """Quads between consecutive rows (closed around), optional n-gon end caps.

    Returns (loop_vertices (nl,), loop_start (nf,), loop_total (nf,)) where vertices are
    numbered row * M + j.
    """
    r = np.arange(n_rows - 1)[:, None]
    j = np.arange(M)[None, :]
    jn = (j + 1) % M
    quads = np.stack([r * M + j, r * M + jn, (r + 1) * M + jn, (r + 1) * M + j], axis=-1).reshape(-1, 4)
    if flip:
        quads = quads[:, ::-1]
    polys = [quads.reshape(-1)]
    totals = [np.full(len(quads), 4)]
    if caps:
        first = np.arange(M)[::-1]
        last = (n_rows - 1) * M + np.arange(M)
        if flip:
            first, last = first[::-1], last[::-1]
        polys += [first, last]
        totals += [np.array([M]), np.array([M])]
    loops = np.concatenate(polys).astype(np.int32)
    total = np.concatenate(totals).astype(np.int32)
    start = np.concatenate([[0], np.cumsum(total)[:-1]]).astype(np.int32)
    return loops, start, total


def uvs(row_s: np.ndarray, M: int, caps: bool, flip: bool) -> np.ndarray:
    """Per-loop UVs (u along the limb, v around it) matching topology()."""
    n_rows = len(row_s)
    r = np.arange(n_rows - 1)[:, None]
    j = np.arange(M)[None, :]
    vj = j / M
    vjn = (j + 1) / M
    u0 = row_s[r] + 0 * j
    u1 = row_s[r + 1] + 0 * j
    q = np.stack([
        np.stack([u0, vj + 0 * r], -1), np.stack([u0, vjn + 0 * r], -1),
        np.stack([u1, vjn + 0 * r], -1), np.stack([u1, vj + 0 * r], -1)], axis=2).reshape(-1, 4, 2)
    if flip:
        q = q[:, ::-1]
    uvs = [q.reshape(-1, 2)]
    if caps:
        # caps take the v of their ring at the end value of u
        c0 = np.stack([np.full(M, row_s[0]), np.arange(M) / M], -1)
        c1 = np.stack([np.full(M, row_s[-1]), np.arange(M) / M], -1)
        c0 = c0[::-1]
        if flip:
            c0, c1 = c0[::-1], c1[::-1]
        uvs += [c0, c1]
    return np.concatenate(uvs).astype(np.float32)


def outward_flip(rings: np.ndarray) -> bool:
    """True if quads built as in topology() would face into the limb."""
    k = len(rings) // 2
    P0, P1 = rings[k], rings[k + 1]
    e_u = P1 - P0
    e_v = np.roll(P0, -1, axis=0) - P0
    # quad (r,j) -> (r,j+1) -> (r+1,j+1): normal = e_v x e_u
    n = np.cross(e_v, e_u)
    out = P0 - P0.mean(axis=0)
    return float(np.sum(n * out)) < 0.0
