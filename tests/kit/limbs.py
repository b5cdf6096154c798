"""Procedural limbs: rings around a straight bone chain (used by demos, tests, benchmarks)."""
from __future__ import annotations

import numpy as np

from odeskin.core import transforms as tf


def bone_matrix(head, tail, roll_ref=(1.0, 0.0, 0.0)) -> np.ndarray:
    """A 4x4 bone matrix with Y along the bone (Blender's convention)."""
    head = np.asarray(head, float)
    y = np.asarray(tail, float) - head
    y /= np.linalg.norm(y)
    x = np.asarray(roll_ref, float) - np.dot(roll_ref, y) * y
    if np.linalg.norm(x) < 1e-6:
        x = np.array([0.0, 0.0, 1.0]) - y[2] * y
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    M = np.eye(4)
    M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = x, y, z, head
    return M


def chain(lengths, axis=(0.0, 0.0, 1.0)):
    """Heads, tails and rest matrices of a straight chain starting at the origin."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    heads = ends[:-1, None] * axis
    tails = ends[1:, None] * axis
    mats = np.stack([bone_matrix(h, t) for h, t in zip(heads, tails)])
    return heads, tails, mats


def tube(lengths, n_rings=17, n_points=32, radius=0.1, bulge=0.0, axis_offset=0.0):
    """Rings around a straight chain along +Z; `bulge` adds a muscle on each bone."""
    heads, tails, mats = chain(lengths)
    total = float(np.sum(lengths))
    z = np.linspace(0.0, total, n_rings)
    ang = 2 * np.pi * np.arange(n_points) / n_points
    r = np.full(n_rings, float(radius))
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    for a, b in zip(ends[:-1], ends[1:]):
        t = np.clip((z - a) / (b - a), 0, 1)
        r = r + bulge * radius * np.sin(np.pi * t) ** 2
    x = r[:, None] * np.cos(ang)[None, :] + axis_offset
    y = r[:, None] * np.sin(ang)[None, :]
    rings = np.stack([x, y, np.broadcast_to(z[:, None], x.shape)], axis=-1)
    return rings, heads, tails, mats


def bend_pose(mats, heads, angles, axis=(1.0, 0.0, 0.0)) -> np.ndarray:
    """Pose matrices: bone j rotated by angles[j] about `axis` through its head, chained (FK)."""
    pose = np.array(mats, float)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    acc = np.eye(4)
    for j in range(len(mats)):
        R = np.eye(4)
        R[:3, :3] = tf.exp_rotation(axis * angles[j])
        T1, T2 = np.eye(4), np.eye(4)
        T1[:3, 3] = -heads[j]
        T2[:3, 3] = heads[j]
        acc = acc @ (T2 @ R @ T1)
        pose[j] = acc @ mats[j]
    return pose
