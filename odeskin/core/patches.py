"""Key rings, patches on a skeleton, and sampling along u (paper section 3).

The skin is K cross-section rings from root to tip, M points each.  Key rings
(the first ring, the ring nearest the middle of each bone, the last ring) are
rigidly attached to one bone each and split the limb into patches, each
spanning at most one joint.  In every patch, curve n runs through point n of
its rings; the rings are the curve vertices (the paper's V_mni) and carry the
nodal sculpting forces.  Neighbouring patches share a key ring and its
tangents, so the surface is C1 across it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import LayoutError




@dataclass
class Layout:
    s: np.ndarray            # (K,) arc-length parameter of ring centroids along the limb
    key_rings: np.ndarray    # (nk,) ring index of each key ring
    key_bone: np.ndarray     # (nk,) bone each key ring is attached to
    patch_parent: np.ndarray  # (np,) bone at the patch start
    patch_child: np.ndarray  # (np,) bone at the patch end
    patch_joint: np.ndarray  # (np,) joint that drives the patch (child bone index), -1 if none
    joint_point: np.ndarray  # (np, 3) rest position of the joint the patch spans
    joint_u: np.ndarray      # (np,) patch parameter of that joint
    slot_patch: np.ndarray   # (ns,) patch of each force slot (patch, node)
    slot_ring: np.ndarray    # (ns,) ring of each force slot
    slot_u: np.ndarray       # (ns,) patch parameter u of each slot
    patch_slots: list        # per patch: slice into the slots

    @property
    def n_patches(self) -> int:
        return len(self.patch_parent)

    def patch_length(self) -> np.ndarray:
        return self.s[self.key_rings[1:]] - self.s[self.key_rings[:-1]]


def _project_on_polyline(q: np.ndarray, pts: np.ndarray, s: np.ndarray) -> float:
    """Arc-length parameter of the point of the polyline `pts` nearest to q."""
    a, b = pts[:-1], pts[1:]
    ab = b - a
    L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300)
    t = np.clip(np.einsum("ij,ij->i", q - a, ab) / L2, 0.0, 1.0)
    foot = a + t[:, None] * ab
    i = int(np.argmin(np.linalg.norm(foot - q, axis=1)))
    return float(s[i] + t[i] * (s[i + 1] - s[i]))


def ring_parameter(rings: np.ndarray) -> np.ndarray:
    c = rings.mean(axis=1)
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


# A ring point this many times further from the rings' middle than the typical point is no part of
# a limb (a typo, a vertex snapped to infinity): a limb's rings lie within a few of its lengths.
ABSURD = 1e4


def check_rings(rings) -> np.ndarray:
    rings = np.asarray(rings, dtype=np.float64)
    if rings.ndim != 3 or rings.shape[2] != 3:
        raise LayoutError("rings must be an array of shape (rings, points, 3)")
    K, M, _ = rings.shape
    if K < 4:
        raise LayoutError(f"need at least 4 cross-section rings, got {K}")
    if M < 3:
        raise LayoutError(f"each ring needs at least 3 points, got {M}")
    bad = ~np.all(np.isfinite(rings), axis=2)
    if bad.any():
        k, m = (int(i) for i in np.argwhere(bad)[0])
        raise LayoutError(f"ring {k}, point {m} has a NaN or infinite coordinate")
    pts = rings.reshape(-1, 3)
    dist = np.linalg.norm(pts - np.median(pts, axis=0), axis=1)
    typical = float(np.median(dist))
    if typical > 0 and dist.max() > ABSURD * typical:
        k, m = divmod(int(np.argmax(dist)), M)
        raise LayoutError(f"ring {k}, point {m} lies absurdly far from the other rings ({dist.max():.3g} from "
                          f"their middle, where the rest lie within about {typical:.3g}): a stray point?")
    seg = np.linalg.norm(np.diff(rings.mean(axis=1), axis=0), axis=1)
    size = max(np.ptp(rings.reshape(-1, 3), axis=0).max(), 1e-300)
    if np.any(seg <= 1e-9 * size):
        k = int(np.argmax(seg <= 1e-9 * size))
        raise LayoutError(f"rings {k} and {k + 1} coincide (zero-length segment)")
    return rings


def root_first(rings: np.ndarray, root_head) -> tuple[np.ndarray, bool]:
    """The rings ordered root to tip: reversed (a copy) when the last ring is nearer the root
    bone's head than the first.  Returns the rings and whether they were reversed."""
    head = np.asarray(root_head, float)
    if np.linalg.norm(rings[0].mean(0) - head) > np.linalg.norm(rings[-1].mean(0) - head):
        return rings[::-1].copy(), True
    return rings, False


def ring_radius(rings: np.ndarray) -> np.ndarray:
    """Mean distance of each ring's points from its centroid (a local limb radius)."""
    return np.linalg.norm(rings - rings.mean(axis=1, keepdims=True), axis=2).mean(axis=1)


JOINT_REACH = 1.25  # the elbow layout's key rings, in local radii either side of a joint (the default)


def _joint_keys(rings, s, c, heads, reach: float, mid_ring):
    """Key rings `reach` local radii either side of each joint (the elbow layout), one per
    side, attached to the bone on that side; a bone too short for two gets its middle ring."""
    K, nb = len(rings), len(heads)
    radius = ring_radius(rings)
    sides = [[] for _ in range(nb)]  # per bone: its key rings, root to tip
    for j in range(1, nb):
        sj = _project_on_polyline(heads[j], c, s)
        rj = float(np.interp(sj, s, radius))
        at = int(np.argmin(np.abs(s - sj)))
        # the rings nearest the joint that are still within reach: beyond them, rigid
        inside = np.abs(s - sj) <= reach * rj + 1e-12
        lo = int(np.argmax(inside)) if inside.any() else at
        hi = int(len(s) - 1 - np.argmax(inside[::-1])) if inside.any() else at
        lo = min(lo, at - 1) if s[at] >= sj else min(lo, at)
        hi = max(hi, at + 1) if s[at] <= sj else max(hi, at)
        sides[j - 1].append(max(lo, 0))
        sides[j].append(min(hi, K - 1))
    keys = [(0, 0)]
    for b in range(nb):
        rr = sorted(sides[b])
        if len(rr) == 2 and rr[1] <= rr[0]:
            rr = [mid_ring[b]]
        keys += [(r, b) for r in rr]
    keys.append((K - 1, nb - 1))
    out = []
    for r, b in keys:  # the ends may coincide with a joint's key ring
        if out and out[-1][0] == r:
            if b != out[-1][1]:
                raise LayoutError("bones are too short for the rings near a joint; add rings")
            continue
        out.append((r, b))
    return out


def plan(rings: np.ndarray, heads: np.ndarray, tails: np.ndarray, keys: str = "MID",
         reach: float = JOINT_REACH) -> Layout:
    """Lay out patches for rings (K, M, 3) on a bone chain (heads/tails (nb, 3)).

    keys="MID": a key ring near each bone's middle (each patch spans mid-bone to mid-bone).
    keys="JOINT": key rings `reach` local radii before and after each joint, so a patch spans
    just the joint and every other patch lies inside one bone.
    """
    rings = check_rings(rings)
    heads = np.asarray(heads, float).reshape(-1, 3)
    tails = np.asarray(tails, float).reshape(-1, 3)
    nb = len(heads)
    if nb < 1:
        raise LayoutError("the bone chain is empty")
    blen = np.linalg.norm(tails - heads, axis=1)
    if not np.all(np.isfinite(blen)) or np.any(blen <= 1e-9):
        raise LayoutError(f"bone {int(np.argmin(blen))} of the chain has zero length")
    K = len(rings)
    c = rings.mean(axis=1)
    s = ring_parameter(rings)
    # key ring of each bone: the ring nearest the bone's middle along the limb
    mids = [_project_on_polyline((h + t) / 2, c, s) for h, t in zip(heads, tails)]
    mid_ring = [int(np.argmin(np.abs(s - m))) for m in mids]
    if keys == "JOINT" and nb > 1:
        keys = _joint_keys(rings, s, c, heads, float(reach), mid_ring)
    else:
        keys = [(0, 0)] + [(r, j) for j, r in enumerate(mid_ring)] + [(K - 1, nb - 1)]
        # drop the end entries when a bone's middle ring is the first/last ring
        if keys[1][0] == 0:
            keys.pop(0)
        if keys[-2][0] == K - 1:
            keys.pop()
    rr = [k[0] for k in keys]
    if any(b <= a for a, b in zip(rr, rr[1:])):
        raise LayoutError(
            "bones are too short for the rings: two bones share the same ring near their "
            "middle, or the rings run past the chain; add rings or check the bone order")
    key_rings = np.array(rr, dtype=np.int64)
    key_bone = np.array([k[1] for k in keys], dtype=np.int64)
    parent = key_bone[:-1]
    child = key_bone[1:]
    if np.any((child - parent) > 1):
        raise LayoutError("a bone of the chain has no ring near its middle; add rings")
    n_p = len(parent)
    joint = np.where(child != parent, child, -1)
    # patches inside one bone are driven by the joint at the bone's head (the first bone's:
    # the joint at its tail)
    for p in range(n_p):
        if joint[p] < 0 and nb > 1:
            joint[p] = max(int(parent[p]), 1)
    jpt = np.zeros((n_p, 3))
    ju = np.full(n_p, 0.5)
    for p in range(n_p):
        a, b = key_rings[p], key_rings[p + 1]
        if child[p] != parent[p]:
            jpt[p] = heads[child[p]]
            sj = _project_on_polyline(jpt[p], c[a:b + 1], s[a:b + 1])
            ju[p] = np.clip((sj - s[a]) / (s[b] - s[a]), 0.05, 0.95)
        else:
            jpt[p] = c[a]
    slot_patch, slot_ring, slot_u, slices = [], [], [], []
    for p in range(n_p):
        a, b = key_rings[p], key_rings[p + 1]
        start = len(slot_ring)
        ring_ids = np.arange(a, b + 1)
        slot_ring.extend(ring_ids)
        slot_patch.extend([p] * len(ring_ids))
        u = (s[ring_ids] - s[a]) / (s[b] - s[a])
        u[0], u[-1] = 0.0, 1.0
        slot_u.extend(u)
        slices.append(slice(start, len(slot_ring)))
    return Layout(
        s=s, key_rings=key_rings, key_bone=key_bone, patch_parent=parent, patch_child=child,
        patch_joint=joint, joint_point=jpt, joint_u=ju,
        slot_patch=np.array(slot_patch, dtype=np.int64), slot_ring=np.array(slot_ring, dtype=np.int64),
        slot_u=np.array(slot_u, dtype=float), patch_slots=slices,
    )


def tangents(rings: np.ndarray, s: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """dP/ds at rings `idx`: derivative of the parabola through the ring and its neighbours."""
    K = len(rings)
    out = np.empty((len(idx),) + rings.shape[1:])
    for n, k in enumerate(np.asarray(idx)):
        i0 = min(max(k - 1, 0), K - 3)
        x0, x1, x2 = s[i0], s[i0 + 1], s[i0 + 2]
        f0, f1, f2 = rings[i0], rings[i0 + 1], rings[i0 + 2]
        x = s[k]
        # derivative of the Lagrange parabola at x
        l0 = (2 * x - x1 - x2) / ((x0 - x1) * (x0 - x2))
        l1 = (2 * x - x0 - x2) / ((x1 - x0) * (x1 - x2))
        l2 = (2 * x - x0 - x1) / ((x2 - x0) * (x2 - x1))
        out[n] = l0 * f0 + l1 * f1 + l2 * f2
    return out


@dataclass
class Sampling:
    row_patch: np.ndarray  # (nr,) patch of each output ring
    row_u: np.ndarray      # (nr,) patch parameter of each output ring
    row_s: np.ndarray      # (nr,) limb parameter in [0, 1] (for UVs)
    ring_rows: np.ndarray  # (K,) output row of each input ring


def sample(layout: Layout, subdivisions: int) -> Sampling:
    """Output rings: every input ring plus `subdivisions - 1` rings between neighbours."""
    n = int(subdivisions)
    if n < 1:
        raise LayoutError("resolution must be at least 1 output ring per ring interval")
    s = layout.s
    K = len(s)
    ring_patch = np.searchsorted(layout.key_rings, np.arange(K), side="right") - 1
    ring_patch = np.clip(ring_patch, 0, layout.n_patches - 1)
    t = np.arange(n) / n
    ks = np.repeat(np.arange(K - 1), n)
    tt = np.tile(t, K - 1)
    row_sv = np.concatenate([s[ks] + tt * (s[ks + 1] - s[ks]), [s[-1]]])
    row_patch = np.concatenate([ring_patch[ks], [layout.n_patches - 1]])
    a = s[layout.key_rings[row_patch]]
    b = s[layout.key_rings[row_patch + 1]]
    row_u = np.clip((row_sv - a) / (b - a), 0.0, 1.0)
    return Sampling(row_patch=row_patch, row_u=row_u, row_s=row_sv / s[-1],
                    ring_rows=np.arange(K) * n)
