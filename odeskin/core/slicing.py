"""Cross-section rings from a mesh: slice a limb along its bone chain.

The chain is the polyline through its bones' heads and its last tail.  Each cross-section is
the mesh cut by the plane through a point of the chain, normal to the chain's direction
there; near a joint that direction turns smoothly from one bone's to the next over a few
limb radii, so neighbouring planes do not meet inside the limb.  Only the part of the mesh
the caller marks (the faces the chain's bones weight, or a vertex group) is cut, so a section
that runs out of it (into the torso at the armpit, the pelvis at the crotch, the next finger)
is not one closed loop there.  The slices stop at the first such section from the tip end,
and the rings are spread evenly over the part that is one loop round the chain.

Each ring is resampled to M points evenly by arc length, counter-clockwise about the chain's
direction, starting where it crosses a reference direction that is carried along the chain
without twisting (a rotation-minimising frame), so neighbouring rings do not twist.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import LayoutError


@dataclass
class Chain:
    """The chain as a polyline: its points (n, 3), their arc length (n,), and each bone's
    span of it (bone i runs from s[i] to s[i + 1] when its bones are connected)."""
    points: np.ndarray
    s: np.ndarray

    @classmethod
    def from_bones(cls, heads, tails) -> "Chain":
        heads, tails = np.asarray(heads, float), np.asarray(tails, float)
        pts = np.vstack([heads, tails[-1:]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if np.any(seg <= 1e-9 * max(seg.max(), 1e-300)):
            raise LayoutError("two bones of the chain start at the same point")
        return cls(pts, np.concatenate([[0.0], np.cumsum(seg)]))

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s, blend: float = 0.0):
        """Points (n, 3) and unit directions (n, 3) at arc lengths s; near each inner joint
        the direction turns linearly (then renormalised) from one bone's to the next over
        +-blend of arc length."""
        s = np.clip(np.asarray(s, float), 0.0, self.length)
        i = np.clip(np.searchsorted(self.s, s, side="right") - 1, 0, len(self.s) - 2)
        t = (s - self.s[i]) / (self.s[i + 1] - self.s[i])
        P = self.points[i] + t[:, None] * (self.points[i + 1] - self.points[i])
        d = np.diff(self.points, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        D = d[i].copy()
        if blend > 0 and len(d) > 1:
            for j in range(1, len(d)):  # joint j between bone j - 1 and bone j
                w = np.clip((s - self.s[j]) / (2 * blend) + 0.5, 0.0, 1.0)
                near = np.abs(s - self.s[j]) < blend
                D[near] = (1 - w[near])[:, None] * d[j - 1] + w[near][:, None] * d[j]
        D /= np.linalg.norm(D, axis=1, keepdims=True)
        return P, D

    def project(self, P):
        """Arc length (n,) of the nearest point of the chain to each point P (n, 3), and the
        distance (n,) to it."""
        P = np.asarray(P, float).reshape(-1, 3)
        a, b = self.points[:-1], self.points[1:]
        ab = b - a
        t = np.clip(np.einsum("pkj,kj->pk", P[:, None] - a[None], ab) / np.einsum("kj,kj->k", ab, ab), 0.0, 1.0)
        d = np.linalg.norm(P[:, None] - (a[None] + t[..., None] * ab[None]), axis=2)
        k = np.argmin(d, axis=1)
        r = np.arange(len(P))
        return self.s[k] + t[r, k] * (self.s[k + 1] - self.s[k]), d[r, k]


def nonmanifold_points(V, T) -> np.ndarray:
    """Midpoints (n, 3) of the edges of triangles T that border more than two of them."""
    T = np.asarray(T, np.int64)
    if not len(T):
        return np.zeros((0, 3))
    e = np.sort(np.concatenate([T[:, [0, 1]], T[:, [1, 2]], T[:, [2, 0]]]), axis=1)
    uniq, count = np.unique(e, axis=0, return_counts=True)
    bad = uniq[count > 2]
    return 0.5 * (V[bad[:, 0]] + V[bad[:, 1]])


def sections(V, T, origin, normal):
    """The closed loops and open chains where the plane (origin, normal) cuts triangles T of
    vertices V: a list of (points (n, 3), closed, manifold) (manifold: no cut edge borders more
    than two of the cut triangles).  A vertex on the plane counts as above it,
    so no cut passes exactly through a vertex."""
    h = (V - origin) @ normal
    above = h >= 0.0
    a = above[T]
    cut = np.flatnonzero(a.any(axis=1) & ~a.all(axis=1))
    if len(cut) == 0:
        return []
    tri = T[cut]
    # the two edges of each cut triangle that cross the plane, as sorted vertex pairs
    e = np.stack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]], axis=1)  # (n, 3, 2)
    crosses = above[e[..., 0]] != above[e[..., 1]]
    pairs = np.sort(e[crosses].reshape(-1, 2, 2), axis=2)  # (n, 2 edges, 2)
    keys = pairs[..., 0].astype(np.int64) * len(V) + pairs[..., 1]
    uniq, idx = np.unique(keys.ravel(), return_inverse=True)
    idx = idx.reshape(-1, 2)
    i0, i1 = uniq // len(V), uniq % len(V)
    t = h[i0] / (h[i0] - h[i1])
    pts = V[i0] + t[:, None] * (V[i1] - V[i0])
    # each edge point joins the (one or two) cut triangles it borders: walk point to point
    nbr = [[] for _ in range(len(uniq))]
    for p, q in idx:
        nbr[p].append(q)
        nbr[q].append(p)
    seen = np.zeros(len(uniq), bool)
    out = []
    for comp_start in range(len(uniq)):
        if seen[comp_start]:
            continue
        comp = _component(nbr, comp_start)
        ends = [k for k in comp if len(nbr[k]) == 1]
        start = ends[0] if ends else comp_start
        path, prev, cur = [start], -1, start
        seen[start] = True
        while True:
            nxt = [k for k in nbr[cur] if k != prev and not seen[k]]
            if not nxt:
                break
            prev, cur = cur, nxt[0]
            seen[cur] = True
            path.append(cur)
        seen[list(comp)] = True
        closed = not ends and len(path) == len(comp) and len(path) > 2
        manifold = all(len(nbr[k]) <= 2 for k in comp)
        out.append((pts[path], closed, manifold))
    return out


def _component(nbr, start):
    stack, seen = [start], {start}
    while stack:
        k = stack.pop()
        for j in nbr[k]:
            if j not in seen:
                seen.add(j)
                stack.append(j)
    return seen


def _winding(loop2d) -> float:
    """Winding number of a closed 2D polygon about the origin."""
    ang = np.arctan2(loop2d[:, 1], loop2d[:, 0])
    d = np.diff(np.concatenate([ang, ang[:1]]))
    d = (d + np.pi) % (2 * np.pi) - np.pi
    return float(d.sum() / (2 * np.pi))


@dataclass
class Section:
    loop: np.ndarray | None  # (n, 3) the limb's loop, or None
    why: str                 # why there is none


def section(V, T, origin, normal, reach: float) -> Section:
    """The limb's cross-section at origin: the closed loop nearest it (round it, or within
    reach where the bones run off the limb's centre).  A section that runs out of the part
    of the mesh being sliced within reach has no loop there."""
    basis = _plane_basis(normal)
    best, best_d = None, np.inf
    for pts, closed, manifold in sections(V, T, origin, normal):
        q = (pts - origin) @ basis.T
        d = 0.0 if closed and abs(_winding(q)) > 0.5 else float(np.sqrt((q * q).sum(axis=1)).min())
        if d > reach:
            continue
        if not manifold:
            return Section(None, "the mesh there is not manifold (an edge with more than two faces)")
        if not closed:
            return Section(None, "the section runs out of the part of the mesh that is sliced")
        if d < best_d:
            best, best_d = pts, d
    if best is None:
        return Section(None, "the plane there does not cut the part of the mesh that is sliced")
    return Section(best, "")


def _plane_basis(normal):
    a = np.eye(3)[np.argmin(np.abs(normal))]
    u = np.cross(normal, a)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(normal, u)])


def resample(loop, origin, normal, start_dir, M: int) -> np.ndarray:
    """M points evenly by arc length round a closed loop, counter-clockwise about normal,
    starting where the loop crosses the half-line from origin (a point inside it) along
    start_dir (the outermost crossing)."""
    u = start_dir - (start_dir @ normal) * normal
    u /= np.linalg.norm(u)
    w = np.cross(normal, u)
    q = loop - origin
    x, y = q @ u, q @ w
    if _winding(np.stack([x, y], axis=1)) < 0:  # make it counter-clockwise
        loop, x, y = loop[::-1], x[::-1], y[::-1]
    n = len(loop)
    j = np.arange(n)
    k = (j + 1) % n
    crossing = (y[j] < 0) & (y[k] >= 0)  # the half-line y = 0, x > 0, passed counter-clockwise
    t = np.where(crossing, -y[j] / np.where(crossing, y[k] - y[j], 1.0), 0.0)
    xc = x[j] + t * (x[k] - x[j])
    ok = crossing & (xc > 0)
    if not ok.any():
        raise LayoutError("a cross-section does not wind round its chain")
    c = int(np.argmax(np.where(ok, xc, -np.inf)))
    first = loop[c] + t[c] * (loop[(c + 1) % n] - loop[c])
    ring = np.vstack([[first], loop[(c + 1) % n:], loop[:(c + 1) % n], [first]]) if c + 1 < n else \
        np.vstack([[first], loop, [first]])
    seg = np.linalg.norm(np.diff(ring, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.arange(M) * s[-1] / M
    i = np.clip(np.searchsorted(s, target, side="right") - 1, 0, len(seg) - 1)
    f = (target - s[i]) / np.maximum(seg[i], 1e-300)
    return ring[i] + f[:, None] * (ring[i + 1] - ring[i])


@dataclass
class Result:
    rings: np.ndarray   # (K, M, 3) root to tip
    s: np.ndarray       # (K,) arc length of each ring along the chain
    stopped: str        # where and why the slices stopped short of the chain's root ("" if not)


def _centre(loop):
    """Centroid of a closed polygon's outline (by edge length)."""
    nxt = np.roll(loop, -1, axis=0)
    w = np.linalg.norm(nxt - loop, axis=1)
    return ((loop + nxt) * w[:, None]).sum(axis=0) / (2.0 * w.sum())


def rings_from_mesh(V, T, heads, tails, n_rings: int, n_points: int, start_dir=None,
                    step: float | None = None) -> Result:
    """Slice the triangles T of vertices V along the bone chain (heads, tails) into n_rings
    rings of n_points each, root to tip.

    The chain is probed from its tip towards its root every `step` (default: a fifth of the
    limb's radius at the tip) with planes normal to the bones, until a section is no longer
    one closed loop.  The centres of those sections make the limb's centre line (the bones
    may run off the limb's centre); the rings are cut normal to that line, spread evenly from
    the last good probe to the tip, and so cross the limb square even where the bones do not."""
    V, T = np.asarray(V, float), np.asarray(T, np.int64)
    if n_rings < 4 or n_points < 3:
        raise LayoutError("need at least 4 rings of at least 3 points")
    if len(T) == 0:
        raise LayoutError("the part of the mesh to slice has no faces")
    chain = Chain.from_bones(heads, tails)
    L = chain.length
    # from the tip towards the root: the first section that is one loop gives the limb's
    # radius, and the probes go on from there until one is not
    coarse = np.linspace(L, 0.0, 101)[1:-1]
    P, D = chain.at(coarse)
    s_tip, first = None, None
    for s_k, p, d in zip(coarse, P, D):
        sec = section(V, T, p, d, reach=0.1 * L)
        if sec.loop is not None:
            s_tip, first = s_k, sec.loop
            break
    if first is None:
        raise LayoutError("no plane across the chain cuts the part of the mesh to slice in one loop")
    radius = float(np.linalg.norm(first - _centre(first), axis=1).mean())
    step = 0.2 * radius if step is None else float(step)
    blend = 1.5 * radius
    probes = np.arange(s_tip, -1e-12, -step)
    P, D = chain.at(probes, blend)
    centres, stopped = [], ""
    # an edge with more than two faces is found from the mesh itself, not only where a probe's
    # plane happens to cut it: a fin shorter than the probes' step lies between two planes
    s_bad, d_bad = chain.project(nonmanifold_points(V, T))
    s_prev = s_tip
    for s_k, p, d in zip(probes, P, D):
        reach = max(1.5 * radius, 0.1 * L)
        fin = (s_bad >= s_k) & (s_bad <= s_prev) & (d_bad <= reach + radius)
        if fin.any():
            stopped = (f"{float(s_bad[fin].max()):.3f} of {L:.3f} along the chain from its root: the mesh there "
                       "is not manifold (an edge with more than two faces)")
            break
        s_prev = s_k
        sec = section(V, T, p, d, reach=reach)
        if sec.loop is None:
            stopped = f"{s_k:.3f} of {L:.3f} along the chain from its root: {sec.why}"
            break
        c = _centre(sec.loop)
        radius = 0.7 * radius + 0.3 * float(np.linalg.norm(sec.loop - c, axis=1).mean())
        centres.append(c)
    if s_tip < L - 2 * step:
        tip_note = f"the tip end is {L - s_tip:.3f} short of the chain's tip"
        stopped = f"{stopped}; {tip_note}" if stopped else tip_note
    if len(centres) < 4:
        raise LayoutError(f"the limb is one loop round the chain only at its tip ({stopped})")
    # the centre line, root to tip, smoothed over about a radius; the first and last
    # probes' centres are kept off the ends by half a step so their sections stay good
    C = np.array(centres[::-1])
    k = max(1, int(round(radius / step)))
    kernel = np.ones(2 * k + 1) / (2 * k + 1)
    pad = np.vstack([C[:1].repeat(k, 0), C, C[-1:].repeat(k, 0)])
    C = np.stack([np.convolve(pad[:, j], kernel, mode="valid") for j in range(3)], axis=1)
    line = Chain(C, np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(C, axis=0), axis=1))]))
    s = np.linspace(0.5 * step, line.length - 0.5 * step, n_rings)
    P, _ = line.at(s)
    tang = np.gradient(C, line.s, axis=0)
    D = np.stack([np.interp(s, line.s, tang[:, j]) for j in range(3)], axis=1)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    # the reference direction, carried root to tip without twist (double reflection)
    ref = np.asarray(start_dir, float) if start_dir is not None else _plane_basis(D[0])[0]
    ref = ref - (ref @ D[0]) * D[0]
    if np.linalg.norm(ref) < 1e-9:
        ref = _plane_basis(D[0])[0]
    ref /= np.linalg.norm(ref)
    rings = np.empty((n_rings, n_points, 3))
    for j in range(n_rings):
        if j:
            ref = _transport(ref, P[j - 1], D[j - 1], P[j], D[j])
        sec = section(V, T, P[j], D[j], reach=max(1.5 * radius, 0.1 * L))
        if sec.loop is None:
            raise LayoutError(f"ring {j} of the centre line: {sec.why}")
        rings[j] = resample(sec.loop, _centre(sec.loop), D[j], ref, n_points)
    return Result(rings, s, stopped)


def _transport(r, x0, t0, x1, t1):
    """Rotation-minimising frame: the double-reflection step (Wang et al. 2008)."""
    v1 = x1 - x0
    c1 = v1 @ v1
    if c1 < 1e-300:
        return r
    rL = r - (2 / c1) * (v1 @ r) * v1
    tL = t0 - (2 / c1) * (v1 @ t0) * v1
    v2 = t1 - tL
    c2 = v2 @ v2
    out = rL - (2 / c2) * (v2 @ rL) * v2 if c2 > 1e-300 else rL
    out = out - (out @ t1) * t1
    return out / np.linalg.norm(out)


def limb_weights(P, rings, region=None, fade_root: float = 1.5, fade_tip: float = 1.0,
                 reach: float = 1.3, root_end=None, tip_start=None) -> np.ndarray:
    """How much each point P (n, 3) of a character mesh follows a limb skin whose rest rings
    are `rings` (K, M, 3), root to tip: 1 inside the limb, going smoothly to 0 within
    fade_root radii of the first ring and fade_tip radii of the last (so the rest of the body
    keeps its own deformation with no seam), and from reach to 2 x reach radii off the limb's
    centre line; times `region` (n,), clipped to [0, 1], where given (the chain's weights).
    root_end and tip_start (3,), where given, are where the skin stops riding rigidly on its
    first bone and starts riding on its last (Evaluator.rigid_ends): each fade is done by
    then, so that the mesh does not blend its own crease with the skin's."""
    P = np.asarray(P, float)
    c = rings.mean(axis=1)
    r = np.linalg.norm(rings - c[:, None], axis=2).mean(axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    a, ab = c[:-1], np.diff(c, axis=0)

    def along(Q):  # each point's nearest segment of the centre line, its parameter and distance
        t = np.clip(np.einsum("nki,ki->nk", Q[:, None] - a, ab) / np.einsum("ki,ki->k", ab, ab), 0.0, 1.0)
        d = np.linalg.norm(Q[:, None] - (a + t[..., None] * ab), axis=2)
        k = np.argmin(d, axis=1)
        n = np.arange(len(Q))
        return k, t[n, k], d[n, k]

    k, tk, dk = along(P)
    sp = s[k] + tk * (s[k + 1] - s[k])
    rp = r[k] + tk * (r[k + 1] - r[k])
    lr, lt = fade_root * r[0], fade_tip * r[-1]
    if root_end is not None:
        ke, te, _ = along(np.asarray(root_end, float).reshape(1, 3))
        lr = min(lr, float(s[ke[0]] + te[0] * (s[ke[0] + 1] - s[ke[0]])))
    if tip_start is not None:
        ke, te, _ = along(np.asarray(tip_start, float).reshape(1, 3))
        lt = min(lt, float(s[-1] - (s[ke[0]] + te[0] * (s[ke[0] + 1] - s[ke[0]]))))
    lr, lt = max(lr, 1e-9 * r[0]), max(lt, 1e-9 * r[-1])

    def smooth(x):
        x = np.clip(x, 0.0, 1.0)
        return x * x * (3.0 - 2.0 * x)

    w = smooth(sp / lr) * smooth((s[-1] - sp) / lt)
    w *= 1.0 - smooth((dk / rp - reach) / reach)
    if region is not None:
        w *= np.clip(np.asarray(region, float), 0.0, 1.0)
    return w
