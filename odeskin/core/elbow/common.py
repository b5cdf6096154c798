"""Shared helpers of the Elbow's steps: coordinate-major rows, the closed volume, index runs."""
from __future__ import annotations

import numpy as np

_P1, _P2 = [1, 2, 0], [2, 0, 1]  # cyclic coordinate shifts (cross and triple products)


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-300)


def _run(idx):
    """Sorted unique indices as a slice where they are one contiguous run (a view, not a copy,
    when indexing), else as they are."""
    if len(idx) and idx[-1] - idx[0] + 1 == len(idx):
        return slice(int(idx[0]), int(idx[-1]) + 1)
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

