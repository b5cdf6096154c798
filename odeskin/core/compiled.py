"""Compiled playback: the live skin as pose-space correctives on top of linear blend skinning.

Blender's Armature modifier computes L(x) = sum_b w_b T_b x in C.  A skin P(theta) solved at
pose theta is reproduced exactly by the Armature modifier applied to the corrected rest position
x + delta, with

    delta(theta) = M(theta)^-1 (P(theta) - L(theta)),   M = sum_b w_b R_b,

per vertex (SMPL's pose blend shapes).  delta is fitted, per joint, as a sum of fixed rest-space
shapes (shape keys) weighted by functions of the joint's rotation that Blender's simple-expression
drivers evaluate without Python.

The basis (`Basis`): for each joint the child bone's rotation relative to its parent, split as
Blender's SWING_TWIST_Y driver channels (swing angle w, swing axis direction phi in the bone's XZ
plane, twist t about the bone).  Hat functions:
  - swing: a polar grid, rings at w = step, 2 step, ... up to the limit, and `directions` swing
    axes evenly round the bone; a key's weight is hat(w) * hat(phi).  The rest pose needs no key
    (delta is zero there), so a pose has at most 4 swing keys not zero.
  - twist: nodes every `twist_step` out to +- the twist limit; at most 2 keys not zero.
A joint bent in one plane moves along one direction's keys; weights are clamped to the sampled
range, so a pose beyond it holds the last shape instead of extrapolating.

Numpy only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .transforms import quaternions  # noqa: F401  (the drivers' channels read them; tests and the bench too)

TAU = 2.0 * np.pi


def _c(x) -> float:
    """A constant as a driver expression holds it (7 significant digits)."""
    return float(f"{float(x):.7g}")


def _inverse_step(step) -> float:
    """1 / step for a hat's slope, written with 7 digits and rounded up, a hair (2 ppm) steep:
    a hat is then exactly zero at its neighbours' rounded nodes (1 - |a - b| / step <= 0 there),
    so a key whose weight should be zero is zero, and Blender skips it."""
    x = (1.0 + 2e-6) / float(step)
    e = math.floor(math.log10(abs(x))) - 6
    return math.ceil(x / 10.0 ** e) * 10.0 ** e


_TAU7, _PI7 = _c(TAU), _c(np.pi)


# ----------------------------------------------------------------- rotations
def rotation(axis, angle) -> np.ndarray:
    """Rotation matrix about a unit axis (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def swing_twist_channels(R: np.ndarray) -> np.ndarray:
    """Blender's SWING_TWIST_Y driver channels of local rotations (..., 3, 3): columns
    (ROT_X, ROT_Z, ROT_Y, ROT_W) = (2 asin s.x, 2 asin s.z, twist angle, swing angle), where the
    rotation is swing * twist, the twist about Y and the swing's quaternion s with s.w >= 0."""
    q = quaternions(R)
    w, y = q[..., 0], q[..., 2]
    n = np.hypot(w, y)
    safe = n > 1e-12
    cw = np.where(safe, w / np.where(safe, n, 1), 1.0)
    sy = np.where(safe, y / np.where(safe, n, 1), 0.0)
    twist = 2 * np.arctan2(sy, cw)
    twist = np.where(twist > np.pi, twist - TAU, np.where(twist <= -np.pi, twist + TAU, twist))
    # swing = q * conj(twist), twist = (cw, 0, sy, 0)
    x, z = q[..., 1], q[..., 3]
    s_w = w * cw + y * sy
    s_x = x * cw + z * sy
    s_z = z * cw - x * sy
    sign = np.where(s_w < 0, -1.0, 1.0)
    s_w, s_x, s_z = s_w * sign, s_x * sign, s_z * sign
    out = np.empty(R.shape[:-2] + (4,))
    out[..., 0] = 2 * np.arcsin(np.clip(s_x, -1, 1))
    out[..., 1] = 2 * np.arcsin(np.clip(s_z, -1, 1))
    out[..., 2] = twist
    out[..., 3] = 2 * np.arccos(np.clip(s_w, -1, 1))
    return out


def from_swing_twist(direction, swing, twist) -> np.ndarray:
    """Local rotation(s) (..., 3, 3): a twist about Y, then a swing by `swing` about the axis at
    angle `direction` in the XZ plane (cos d, 0, sin d)."""
    d, s, t = np.broadcast_arrays(np.asarray(direction, float), np.asarray(swing, float),
                                  np.asarray(twist, float))
    out = np.empty(d.shape + (3, 3))
    for idx in np.ndindex(d.shape):
        axis = np.array([np.cos(d[idx]), 0.0, np.sin(d[idx])])
        out[idx] = rotation(axis, s[idx]) @ rotation([0, 1, 0], t[idx])
    return out


# ----------------------------------------------------------------- the basis
@dataclass(frozen=True)
class Basis:
    """Hat functions on one joint's swing and twist (see the module).  Angles in radians.

    Keys: ('S', ring, direction, twist node) for every swing ring and direction and every twist
    node (0 included), weighted hat(w) hat(phi) hat(t); and ('T', 0, 0, twist node) for the
    twist nodes other than 0 on the straight joint, weighted (1 - w / step) hat(t).  The twist
    is a product with the swing because a twisted bend is not a bend plus a twist: the crease
    turns with the twist.  `directions` 1: the swing keys ignore the direction (a hinge whose
    range is taken from its animation).  No twist nodes (twist_limit 0): the twist is ignored.
    `swings` False: a joint that only twists (a forearm's twist bone), its keys the twist
    nodes other than 0 weighted hat(t) alone, so a frame has at most one not zero where the
    nodes are the twist's extremes.
    """
    swing_limit: float = np.radians(150.0)
    swing_step: float = np.radians(50.0)
    directions: int = 8
    direction_phase: float = 0.0
    twist_limit: float = np.radians(90.0)
    twist_step: float = np.radians(90.0)
    swings: bool = True  # False: a joint that only twists, its keys the twist nodes' alone

    @property
    def rings(self) -> np.ndarray:
        n = max(1, int(np.ceil(self.swing_limit / self.swing_step - 1e-9)))
        return self.swing_limit * np.arange(1, n + 1) / n

    @property
    def dirs(self) -> np.ndarray:
        return self.direction_phase + TAU * np.arange(self.directions) / self.directions

    @property
    def twists(self) -> np.ndarray:
        """The twist nodes other than 0, ascending."""
        if self.twist_limit <= 0:
            return np.zeros(0)
        n = max(1, int(np.ceil(self.twist_limit / self.twist_step - 1e-9)))
        t = self.twist_limit * np.arange(1, n + 1) / n
        return np.concatenate([-t[::-1], t])

    def keys(self) -> list[tuple[str, float, float, float]]:
        """(kind, swing ring, direction, twist node) per key."""
        if not self.swings:
            return [("T", 0.0, 0.0, float(t)) for t in self.twists]
        tw = [0.0] + [float(t) for t in self.twists]
        out = [("S", float(a), float(d), t) for t in tw for a in self.rings for d in self.dirs]
        return out + [("T", 0.0, 0.0, float(t)) for t in self.twists]

    def __len__(self) -> int:
        return len(self.keys())

    def _constants(self):
        """Per key the numbers its driver uses, rounded as they are written (7 digits), so the
        weights computed here are the drivers' to rounding: swing limit, ring, 1/ring step,
        5 pi - direction, 1/direction step, twist limit, twist node, 1/twist step."""
        dw = self.rings[0]
        dphi = TAU / self.directions
        dt = self.twists[-1] / (len(self.twists) // 2) if len(self.twists) else 1.0
        iw, ip, it = (_c(_inverse_step(x)) for x in (dw, dphi, dt))
        return [(kind, _c(self.swing_limit), _c(a), iw, _c(5 * np.pi - d), ip,
                 _c(self.twist_limit), _c(t), it) for kind, a, d, t in self.keys()]

    def weights(self, ch: np.ndarray) -> np.ndarray:
        """The keys' weights (N, K) for channels (N, 4) from swing_twist_channels, as the
        drivers of `expressions()` compute them."""
        ch = np.atleast_2d(ch)
        x, z, t, w = ch[:, 0], ch[:, 1], ch[:, 2], ch[:, 3]
        phi = np.arctan2(np.sin(0.5 * z), np.sin(0.5 * x))
        twisted = len(self.twists) > 0
        out = []
        for kind, lim, a, iw, off, ip, tlim, tn, it in self._constants():
            h = np.maximum(0.0, 1.0 - np.abs(np.minimum(w, lim) - a) * iw) if self.swings else np.ones_like(w)
            if kind == "S" and self.directions > 1:
                h = h * np.maximum(0.0, 1.0 - np.abs(np.fmod(phi + off, _TAU7) - _PI7) * ip)
            if twisted:
                h = h * np.maximum(0.0, 1.0 - np.abs(np.minimum(np.maximum(t, -tlim), tlim) - tn) * it)
            out.append(h)
        return np.stack(out, axis=1) if out else np.zeros((len(ch), 0))

    def expressions(self) -> list[str]:
        """A simple-expression driver per key (at most 256 characters, Blender's limit), over
        variables x, z (ROT_X, ROT_Z), t (ROT_Y) and w (ROT_W) of the child bone's
        SWING_TWIST_Y, LOCAL_SPACE transform channels."""
        twisted = len(self.twists) > 0
        out = []
        for kind, lim, a, iw, off, ip, tlim, tn, it in self._constants():
            e = [f"max(0,1-abs(min(w,{lim!r})-{a!r})*{iw!r})"] if self.swings else []
            if kind == "S" and self.directions > 1:
                e.append(f"max(0,1-abs(fmod(atan2(sin(z/2),sin(x/2))+{off!r},{_TAU7!r})-{_PI7!r})*{ip!r})")
            if twisted:
                e.append(f"max(0,1-abs(min(max(t,{-tlim!r}),{tlim!r})-{tn!r})*{it!r})")
            out.append("*".join(e))
        return out

    def variables(self, kind: str) -> tuple:
        """The channels a key's driver reads."""
        v = (("w",) if self.swings else ()) + (("x", "z") if kind == "S" and self.directions > 1 else ())
        return v + (("t",) if len(self.twists) else ())

    def tag(self, key) -> str:
        """A short readable name for a key: swing ring @ direction, twist node (degrees)."""
        kind, a, d, t = key
        if not self.swings:
            return f"T{np.degrees(t):+.0f}"
        s = f"S{np.degrees(a):.0f}" + (f"@{np.degrees(d) % 360:.0f}" if self.directions > 1 else "") \
            if kind == "S" else "S0"
        return s + (f"T{np.degrees(t):+.0f}" if len(self.twists) else "")


# ----------------------------------------------------------------- a hinge's one shape
@dataclass(frozen=True)
class HingeMode:
    """A hinge joint's whole swing range as one shape key: the ring shapes B_i of its hat basis
    (Basis with one direction and no twist) replaced by c_i U, their best rank-one
    approximation, so the key U is weighted by the piecewise-linear function through (0, 0) and
    (ring_i, c_i), held at its last value beyond the last ring (the hats' clamp).  Blender evaluates that function
    natively: the key's driver returns the swing angle w and the driver's F-curve, linear between
    these points with constant extrapolation, maps it to the weight.

    Why: a dense shape key costs the same whatever it moves, and between two rings a hinge's hats
    make two keys not zero; a finger's knuckle bends one crease deeper as it closes (one shape
    growing with the angle), so one key does what two did.  `rings` and `values` are float32, as
    the F-curve stores them; the mode is the hats' sum at every angle to their 2 ppm."""
    rings: tuple
    values: tuple

    def points(self) -> list[tuple[float, float]]:
        """The F-curve's points (angle, weight), the rest pose first."""
        return [(0.0, 0.0)] + [(float(a), float(v)) for a, v in zip(self.rings, self.values)]

    def weights(self, ch: np.ndarray) -> np.ndarray:
        """The key's weight (N, 1) for channels (N, 4) from swing_twist_channels."""
        ch = np.atleast_2d(ch)
        a, v = zip(*self.points())
        return np.interp(ch[:, 3], a, v)[:, None]

    def parts(self) -> list[tuple["HingeMode", float]]:
        """The mode as keys whose weights stay within [0, 1], each with the sign of its shape:
        itself, or where some ring's weight is below 0, its positive part (the shape, weighted
        max(0, c_i) at the rings) and its negative part (the shape turned over, max(0, -c_i)).
        glTF importers read a morph target's weight within [0, 1] (Blender's own clamps it to
        its key's 0..1 slider) and would lose a weight below 0.  Between rings the two
        F-curves' difference is the mode's own (max(c, 0) - max(-c, 0) = c, and the
        interpolation is linear), and only where c changes sign between two rings are both
        not zero."""
        if min(self.values) >= 0.0:
            return [(self, 1.0)]
        pos = HingeMode(self.rings, tuple(max(v, 0.0) for v in self.values))
        neg = HingeMode(self.rings, tuple(max(-v, 0.0) for v in self.values))
        return [(pos, 1.0), (neg, -1.0)]


def hinge_mode(basis: Basis, shapes: np.ndarray, tolerance: float):
    """The HingeMode and its shape (V, 3) standing for a hinge's ring shapes (n, V, 3), if the
    rank-one approximation leaves no point of any ring shape further than `tolerance` from it
    (the weights interpolate between rings, so no angle is further either); else None.  The
    shape is scaled so that the largest weight is 1 (a shape key's value stays within +-1)."""
    if basis.directions != 1 or len(basis.twists) or len(shapes) < 2:
        return None
    n = len(shapes)
    D = shapes.reshape(n, -1)
    U, S, Vt = np.linalg.svd(D, full_matrices=False)
    c, mode = U[:, 0] * S[0], Vt[0]
    big = float(np.abs(c).max())
    if big <= 0.0:
        return None
    sign = 1.0 if c[np.argmax(np.abs(c))] > 0 else -1.0
    c, mode = c * sign / big, mode * sign * big
    resid = np.linalg.norm((D - np.outer(c, mode)).reshape(n, -1, 3), axis=2)
    if float(resid.max()) > tolerance:
        return None
    # as the F-curve stores them (float32)
    rings = tuple(float(x) for x in np.float32([k[2] for k in basis._constants()]))
    return HingeMode(rings, tuple(float(x) for x in np.float32(c))), mode.reshape(shapes.shape[1:])


# ----------------------------------------------------------------- the fit
def lbs(rest: np.ndarray, weights: np.ndarray, motions: np.ndarray):
    """Blender's Armature modifier (linear blend) in numpy: the posed points (V, 3) and each
    point's linear part M = sum_b w_b R_b (V, 3, 3), for rest points (V, 3), deform weights
    (V, B) and bone motions (B, 4, 4) in the mesh's space.  A point with no weight stays put;
    weights are normalised by their sum, as Blender does."""
    W = np.asarray(weights, float)
    tot = W.sum(axis=1)
    has = tot > 1e-4  # Blender's contrib threshold (armature_deform.cc)
    Wn = np.where(has[:, None], W / np.where(has, tot, 1)[:, None], 0.0)
    A = np.einsum("vb,bij->vij", Wn, motions[:, :3, :4])
    A[~has, :, :3] = np.eye(3)
    A[~has, :, 3] = 0.0
    posed = np.einsum("vij,vj->vi", A[:, :, :3], rest) + A[:, :, 3]
    return posed, A[:, :, :3]


def rest_delta(P: np.ndarray, L: np.ndarray, M: np.ndarray) -> np.ndarray:
    """delta = M^-1 (P - L) per point (math note section 7), (..., V, 3): linear blending of the
    rest point moved by delta gives P, since blending is affine in the point."""
    return np.linalg.solve(M, (P - L)[..., None])[..., 0]


def failed_solves(P: np.ndarray, L: np.ndarray, factor: float) -> np.ndarray:
    """The sampled poses (N,) whose skin P is more than `factor` times further (RMS over its
    points) from linear blending L than the median pose's: a live solve that threw the skin off
    the limb, which a fit would spread over every pose near it.  The first pose (rest) is kept."""
    spread = np.sqrt(np.mean(np.sum((P - L) ** 2, axis=-1), axis=1))
    typical = float(np.median(spread[1:])) if len(spread) > 1 else 0.0
    bad = spread > factor * max(typical, 1e-300)
    bad[0] = False
    return bad


def fit(W: np.ndarray, deltas: np.ndarray, ridge: float = 1e-6, weights=None) -> np.ndarray:
    """Least squares shapes B (K, V, 3) with W B ~ deltas, W (N, K) the keys' weights at the
    samples and deltas (N, V, 3), each sample counted `weights` (N,) times (once without); the
    ridge (relative to W's scale) keeps keys no sample reaches at zero rather than
    undetermined."""
    N, K = W.shape
    D = deltas.reshape(N, -1)
    Ww = W if weights is None else W * np.asarray(weights, float)[:, None]
    G = Ww.T @ W
    lam = ridge * max(float(np.trace(G)) / max(K, 1), 1e-12)
    B = np.linalg.solve(G + lam * np.eye(K), Ww.T @ D)
    return B.reshape(K, *deltas.shape[1:])


RIDGES = (1e-6, 1e-4, 1e-3, 1e-2, 3e-2, 1e-1, 3e-1, 1.0, 3.0, 10.0)


def fit_validated(W, deltas, M, R, holdout: float = 0.2, seed: int = 0, kept=None, weights=None):
    """fit() with the ridge chosen on poses it did not fit: a share `holdout` of the samples is
    kept back, each ridge of RIDGES fitted on the rest and scored by the posed-space RMS it
    leaves on the kept poses (M: the points' linear blend parts (N, V, 3, 3), R: their
    residuals P - L (N, V, 3)); no shapes at all is a candidate too, so a pose space the basis
    cannot follow is left to linear blending rather than made worse.  Returns (B, ridge,
    validation RMS, the same with no shapes); B is refitted on every sample.  `kept` (a boolean
    mask of the samples) chooses the poses kept back instead of a random share; `weights` (N,)
    counts each sample that many times, in the fit and in the score."""
    N, K = W.shape
    if kept is None:
        rng = np.random.default_rng(seed)
        kept = np.zeros(N, bool)
        kept[rng.choice(np.arange(1, N), max(1, int(holdout * N)), replace=False)] = True
    w = np.ones(N) if weights is None else np.asarray(weights, float)
    fitw = ~kept
    Wf = W[fitw] * w[fitw, None]
    Gf = Wf.T @ W[fitw]
    Rf = Wf.T @ deltas[fitw].reshape(fitw.sum(), -1)
    scale = max(float(np.trace(Gf)) / max(K, 1), 1e-12)
    Wk, Mk, Rk, wk = W[kept], M[kept], R[kept], w[kept] / w[kept].mean()
    none = float(np.sqrt(np.mean(wk[:, None] * np.sum(Rk ** 2, axis=-1))))
    best = (np.inf, None)
    for r in RIDGES:
        B = np.linalg.solve(Gf + r * scale * np.eye(K), Rf).reshape(K, *deltas.shape[1:])
        e = Rk - np.einsum("nvij,nvj->nvi", Mk, np.einsum("nk,kvi->nvi", Wk, B))
        rms = float(np.sqrt(np.mean(wk[:, None] * np.sum(e ** 2, axis=-1))))
        if rms < best[0]:
            best = (rms, r)
    if best[0] >= none:
        return np.zeros((K,) + deltas.shape[1:]), np.inf, none, none
    return fit(W, deltas, best[1], weights), best[1], best[0], none


def negligible(W: np.ndarray, B: np.ndarray, tolerance: float) -> np.ndarray:
    """The keys (K,) bool that move no point by more than `tolerance` at any of the sampled
    poses (weights W (N, K), shapes B (K, V, 3)): each costs a frame a pass over every vertex
    of the mesh whenever its weight is not zero, for less than the compile may leave anyway."""
    reach = np.abs(W).max(axis=0) if len(W) else np.zeros(B.shape[0])
    size = np.sqrt((B * B).sum(axis=2)).max(axis=1) if B.shape[1] else np.zeros(B.shape[0])
    return reach * size < tolerance


def sample_poses(n: int, n_joints: int, swing_limit: float, twist_limit: float, seed: int = 0,
                 directions=None) -> np.ndarray:
    """Local rotations (n, J, 3, 3) for n poses of J joints at once: each joint's swing
    direction uniform round the bone (or drawn from `directions`), its swing uniform in
    [0, swing_limit] and its twist uniform in [-twist_limit, twist_limit]."""
    rng = np.random.default_rng(seed)
    if directions is None:
        d = rng.uniform(0, TAU, (n, n_joints))
    else:
        d = rng.choice(np.asarray(directions, float), (n, n_joints))
    s = rng.uniform(0, swing_limit, (n, n_joints))
    t = rng.uniform(-twist_limit, twist_limit, (n, n_joints))
    return from_swing_twist(d, s, t)


def node_poses(basis: Basis, n_joints: int) -> np.ndarray:
    """Poses at the basis's nodes, every joint on the same node: (n, J, 3, 3)."""
    rots = [from_swing_twist(d, a, t) for _, a, d, t in basis.keys()]
    return np.repeat(np.stack(rots)[:, None], n_joints, axis=1)


def chain_pose(rest: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Pose matrices (nb, 4, 4) of a bone chain whose bone j > 0 is the child of bone j - 1 and
    has the local rotation local[j - 1] (J = nb - 1, 3, 3) in its rest frame (Blender's
    matrix_basis); the root stays at rest.  pose_j = pose_{j-1} rest_{j-1}^-1 rest_j B_j."""
    rest = np.asarray(rest, float)
    pose = rest.copy()
    for j in range(1, len(rest)):
        B = np.eye(4)
        B[:3, :3] = local[j - 1]
        pose[j] = pose[j - 1] @ np.linalg.inv(rest[j - 1]) @ rest[j] @ B
    return pose


def patch_weights(ev) -> np.ndarray:
    """Deform weights (V, bones) for a ring-bound skin mesh's vertices (an Evaluator's rows), from its patches: each output row
    on its patch's parent and child bones by the blend profile (rigid rows on their bone)."""
    L, S = ev.rig.layout, ev.sampling
    nb = len(ev.rig.rest_pose)
    rows = np.zeros((ev.n_rows, nb))
    r = np.arange(ev.n_rows)
    par, chi = L.patch_parent[S.row_patch], L.patch_child[S.row_patch]
    wc = np.where(par == chi, 0.0, ev.row_w)
    np.add.at(rows, (r, par), 1.0 - wc)
    np.add.at(rows, (r, chi), wc)
    return np.repeat(rows, ev.M, axis=0)
