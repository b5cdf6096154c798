"""A physical reference for the joint: a quasi-static, compressible neo-Hookean solid of a limb
around rigid bone cores, with frictionless contact on the inner side of the bend.

numpy and scipy only (a bench and test dependency, never imported by the add-on).

The solid is meshed from the limb's skin rings, so every skin vertex is a surface node:
each cross-section is an O-grid, concentric squares of (2n+1)^2 index nodes mapped onto
concentric scaled copies of the ring (ring point q of M = 8n is the outer square's node q),
stacked ring by ring along the limb; every index-space hexahedron is cut into the six Kuhn
tetrahedra (conforming across neighbours), linear (P1) elements.

Energy per unit rest volume (mu, lambda from the Young's modulus and Poisson ratio; the
modulus does not matter when the bones drive the motion):
    W(F) = mu/2 (tr F^T F - 3) - mu ln J + lambda/2 (ln J)^2
Nodes of the bone cores (the inner part of the cross-section, stopping short of each joint)
move rigidly with their bone.  Contact: every node keeps to its own side of the plane that
bisects the bent joint (the rest plane through the joint maps onto it for a symmetric limb),
by the penalty kappa/2 max(0, crossing)^2.  Solved by load stepping over the bend and
projected Newton (each element's Hessian clamped to positive semi-definite) with a
backtracking line search on the energy.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


# ------------------------------------------------------------------ mesh
def _square_perimeter(n: int):
    """Index nodes (i, j) of the (2n+1)^2 grid: their square level m and the fraction of the
    way round their square (counter-clockwise from (m, 0))."""
    ii, jj = np.meshgrid(np.arange(-n, n + 1), np.arange(-n, n + 1), indexing="ij")
    i, j = ii.ravel(), jj.ravel()
    m = np.maximum(np.abs(i), np.abs(j))
    p = np.zeros(len(i), float)
    right_up = (i == m) & (j >= 0)
    top = (j == m) & ~right_up
    left = (i == -m) & ~top & ~right_up
    bottom = (j == -m) & ~left & ~top & ~right_up
    right_down = ~(right_up | top | left | bottom)
    p[right_up] = j[right_up]
    p[top] = m[top] + (m[top] - i[top])
    p[left] = 3 * m[left] + (m[left] - j[left])
    p[bottom] = 5 * m[bottom] + (i[bottom] + m[bottom])
    p[right_down] = 7 * m[right_down] + (j[right_down] + m[right_down])
    t = np.where(m > 0, p / np.maximum(8 * m, 1), 0.0)
    return i, j, m, t


@dataclass
class LimbMesh:
    X: np.ndarray          # (nodes, 3) rest positions
    tets: np.ndarray       # (elements, 4)
    surface: np.ndarray    # (rows, M) node of each skin vertex
    level: np.ndarray      # (nodes,) radius fraction of the node's square in [0, 1]
    row: np.ndarray        # (nodes,) ring (row) of each node
    n: int
    edges: np.ndarray | None = None  # (edge nodes, 2): the vertices of each mid-edge node

    def quadratic(self) -> "LimbMesh":
        """The same mesh with quadratic tetrahedra: a mid-edge node on every edge, whose
        level and row are its ends' mean (the skin vertices keep their node numbers)."""
        X2, tets2, edges = quadratic_nodes(self.X, self.tets)
        mid = lambda a: np.concatenate([a, 0.5 * (a[edges[:, 0]] + a[edges[:, 1]])])  # noqa: E731
        return LimbMesh(X=X2, tets=tets2, surface=self.surface, level=mid(self.level.astype(float)),
                        row=mid(self.row.astype(float)), n=self.n, edges=edges)


def limb_mesh(rings: np.ndarray, smooth: int = 10, core: float = 0.25) -> LimbMesh:
    """The O-grid tetrahedral mesh inside skin rings (rows, M, 3), M a multiple of 8 and at
    least 16.  The first square round the centre lies on the ring scaled by `core` about its
    centre (the bone core's boundary, the same at any refinement: an octagon through eight of
    the ring's points, scaled), the others evenly from there to the skin.  The O-grid's
    square corners are cells with two faces on the skin; where a ring is concave there they
    can invert, so the corners are moved round the ring (by whole ring points) until every
    tetrahedron is positive."""
    rings = np.asarray(rings, float)
    M = rings.shape[1]
    for shift in range(M // 4):
        try:
            mesh = _limb_mesh(np.roll(rings, -shift, axis=1), smooth, core)
        except ValueError:
            if shift == M // 4 - 1:
                raise
            continue
        mesh.surface[:] = np.roll(mesh.surface, shift, axis=1)  # back to the rings' own order
        return mesh


def _limb_mesh(rings: np.ndarray, smooth: int, core: float) -> LimbMesh:
    rings = np.asarray(rings, float)
    K, M, _ = rings.shape
    if M % 8 or M < 16:
        raise ValueError(f"the O-grid needs a multiple of 8 points per ring, at least 16, got {M}")
    n = M // 8
    i, j, m, t = _square_perimeter(n)
    ncs = len(i)
    c = rings.mean(axis=1)                                   # (K, 3)
    q = t * M                                                # fractional ring index
    q0 = np.floor(q).astype(int) % M
    f = q - np.floor(q)
    edge = (1 - f)[None, :, None] * rings[:, q0] + f[None, :, None] * rings[:, (q0 + 1) % M]
    rho = np.where(m == 0, 0.0, core + (1.0 - core) * (m - 1) / (n - 1))  # radius fraction of each square
    X = c[:, None] + rho[None, :, None] * (edge - c[:, None])   # (K, ncs, 3)
    # Laplacian smoothing of the tissue's inner nodes of each cross-section (the skin and the
    # core's boundary stay where they are)
    grid_id = ((i + n) * (2 * n + 1) + (j + n))
    nbr = []
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ok = (np.abs(i + di) <= n) & (np.abs(j + dj) <= n)
        nbr.append(np.where(ok, (i + di + n) * (2 * n + 1) + (j + dj + n), grid_id))
    nbr = np.stack(nbr, axis=1)
    inner = (m > 1) & (m < n)
    for _ in range(smooth):
        X[:, inner] = X[:, nbr[inner]].mean(axis=2)
    # Kuhn tetrahedra of every index hexahedron (k, i, j)
    side = 2 * n + 1
    kk, ai, aj = np.meshgrid(np.arange(K - 1), np.arange(2 * n), np.arange(2 * n), indexing="ij")
    base = np.stack([kk.ravel(), ai.ravel(), aj.ravel()], axis=1)

    def node(o):
        v = base + o
        return v[:, 0] * ncs + v[:, 1] * side + v[:, 2]

    e = np.eye(3, dtype=int)
    tets, parity = [], []
    for perm, sgn in (((0, 1, 2), 1), ((0, 2, 1), -1), ((1, 0, 2), -1),
                      ((1, 2, 0), 1), ((2, 0, 1), 1), ((2, 1, 0), -1)):
        a = np.zeros(3, int)
        b = e[perm[0]]
        cc = b + e[perm[1]]
        tets.append(np.stack([node(a), node(b), node(cc), node(np.ones(3, int))], axis=1))
        parity.append(np.full(len(base), sgn))
    tets = np.concatenate(tets)
    parity = np.concatenate(parity)
    Xf = X.reshape(-1, 3)
    vol = _signed_volumes(Xf, tets)
    orient = np.sign(np.median(vol * parity))
    flip = parity * orient < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    vol = _signed_volumes(Xf, tets)
    if np.any(vol <= 0):
        raise ValueError(f"{int(np.sum(vol <= 0))} inverted tetrahedra in the limb mesh")
    outer = np.flatnonzero(m == n)
    order = np.argsort(np.round(t[outer] * M).astype(int))
    surface = np.arange(K)[:, None] * ncs + outer[order][None, :]
    return LimbMesh(X=Xf, tets=tets, surface=surface,
                    level=np.tile(rho, K), row=np.repeat(np.arange(K), ncs), n=n)


def _signed_volumes(X, tets):
    d = X[tets[:, 1:]] - X[tets[:, [0]]]
    return np.einsum("ei,ei->e", d[:, 0], np.cross(d[:, 1], d[:, 2])) / 6.0


# ------------------------------------------------------------------ material
def lame(poisson: float, young: float = 1.0):
    mu = young / (2 * (1 + poisson))
    lam = young * poisson / ((1 + poisson) * (1 - 2 * poisson))
    return mu, lam


@dataclass
class Contact:
    """Nodes that must keep to one side of a plane: sigma (x - point) . normal <= 0."""
    nodes: np.ndarray
    sigma: np.ndarray
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    kappa: float = 0.0
    eps: float = 1e-4


# the six edges of a tetrahedron, in the order of its quadratic element's edge nodes 4..9
TET_EDGES = np.array([[0, 1], [1, 2], [0, 2], [0, 3], [1, 3], [2, 3]])


def quadratic_nodes(X, tets):
    """The quadratic (P2) tetrahedra of a linear mesh: the mid-edge nodes appended to X, each
    edge shared by its tetrahedra.  Returns (X2, tets2 (E, 10), edges (n_edges, 2))."""
    X = np.asarray(X, float)
    tets = np.asarray(tets, np.int64)
    e = np.sort(tets[:, TET_EDGES].reshape(-1, 2), axis=1)
    edges, inv = np.unique(e, axis=0, return_inverse=True)
    X2 = np.concatenate([X, 0.5 * (X[edges[:, 0]] + X[edges[:, 1]])])
    tets2 = np.concatenate([tets, len(X) + inv.reshape(-1, 6)], axis=1)
    return X2, tets2, edges


def _quadrature(order):
    """Barycentric points (Q, 4) and weights (sum 1) exact for polynomials of degree
    2 (order - 1), which integrates the element's linear stiffness exactly."""
    if order == 1:
        return np.full((1, 4), 0.25), np.ones(1)
    a, b = 0.5854101966249685, 0.1381966011250105
    L = np.full((4, 4), b) + np.eye(4) * (a - b)
    return L, np.full(4, 0.25)


def _shape_gradients(order, L):
    """dN_k / dL_a at barycentric points L (Q, 4): (Q, nodes, 4)."""
    Q = len(L)
    if order == 1:
        return np.broadcast_to(np.eye(4), (Q, 4, 4)).copy()
    d = np.zeros((Q, 10, 4))
    for i in range(4):                      # vertex: L_i (2 L_i - 1)
        d[:, i, i] = 4 * L[:, i] - 1
    for k, (i, j) in enumerate(TET_EDGES):  # edge: 4 L_i L_j
        d[:, 4 + k, i] = 4 * L[:, j]
        d[:, 4 + k, j] = 4 * L[:, i]
    return d


class Solid:
    """Tetrahedra of compressible neo-Hookean material, linear (order 1, 4 nodes) or quadratic
    (order 2, 10 nodes: `tets` (E, 10) from quadratic_nodes; straight-sided): energy, forces,
    projected Hessian.  Quadratic tetrahedra do not lock as Poisson's ratio nears 0.5, where
    linear ones stiffen (their one strain per element cannot keep the volume and bend)."""

    def __init__(self, X, tets, poisson=0.45, young=1.0, order=None):
        self.X = np.asarray(X, float)
        self.tets = np.asarray(tets, np.int64)
        self.order = order or (2 if self.tets.shape[1] == 10 else 1)
        self.mu, self.lam = lame(poisson, young)
        Dm = np.swapaxes(self.X[self.tets[:, 1:4]] - self.X[self.tets[:, [0]]], 1, 2)  # columns
        self.vol = np.linalg.det(Dm) / 6.0
        if np.any(self.vol <= 0):
            raise ValueError("inverted rest tetrahedra")
        Bm = np.linalg.inv(Dm)                               # (E, 3, 3): rows a=1..3, cols j
        GL = np.empty((len(self.tets), 4, 3))                # dL_a / dX_j
        GL[:, 1:] = Bm
        GL[:, 0] = -Bm.sum(axis=1)
        L, self.qw = _quadrature(self.order)
        dNdL = _shape_gradients(self.order, L)               # (Q, nn, 4)
        self.G = np.einsum("qka,eaj->eqkj", dNdL, GL)        # (E, Q, nn, 3): F_ij = sum_k x_ki G_kj
        self.wvol = self.vol[:, None] * self.qw[None, :]     # (E, Q)
        n = len(self.X)
        nn = self.tets.shape[1]
        self.nn = nn
        dof = (3 * self.tets[:, :, None] + np.arange(3)).reshape(-1, 3 * nn)
        rows = np.repeat(dof, 3 * nn, axis=1).ravel()
        cols = np.tile(dof, (1, 3 * nn)).ravel()
        self._dof = dof
        # the Hessian's sparsity pattern, once: each element entry's slot in the CSR data
        key = rows * (3 * n) + cols
        uniq, self._slot = np.unique(key, return_inverse=True)
        self._indices = (uniq % (3 * n)).astype(np.int32)
        self._indptr = np.searchsorted(uniq // (3 * n), np.arange(3 * n + 1)).astype(np.int32)
        self.n_dof = 3 * n
        self.h = float(np.cbrt(np.median(self.vol) * 6.0))  # a typical edge length
        self.h /= self.order                                 # node spacing

    def _B(self, q):
        """dF_ij / dx_(b,k) = delta_ik G_bj at quadrature point q: (E, 9, 3 nn)."""
        G = self.G[:, q]
        E = len(G)
        B = np.zeros((E, 3, 3, self.nn, 3))
        for k in range(3):
            B[:, k, :, :, k] = np.swapaxes(G, 1, 2)
        return B.reshape(E, 9, -1)

    def deformation(self, x):
        """F at every quadrature point: (E, Q, 3, 3)."""
        return np.einsum("eki,eqkj->eqij", x[self.tets], self.G)

    def energy(self, x) -> float:
        F = self.deformation(x)
        J = np.linalg.det(F)
        if np.any(J <= 0) or not np.all(np.isfinite(J)):
            return np.inf
        lnJ = np.log(J)
        W = 0.5 * self.mu * (np.einsum("eqij,eqij->eq", F, F) - 3) - self.mu * lnJ + 0.5 * self.lam * lnJ ** 2
        return float(np.sum(W * self.wvol))

    def gradient_hessian(self, x, hessian=True, project=False):
        mu, lam = self.mu, self.lam
        F = self.deformation(x)
        J = np.linalg.det(F)
        Fi = np.linalg.inv(F)
        FiT = np.swapaxes(Fi, -1, -2)
        lnJ = np.log(J)
        P = mu * (F - FiT) + (lam * lnJ)[..., None, None] * FiT
        fe = np.einsum("eq,eqij,eqkj->eki", self.wvol, P, self.G)  # (E, nn, 3)
        g = np.bincount(self._dof.ravel(), weights=fe.ravel(), minlength=self.n_dof)
        if not hessian:
            return g, None
        Ke = 0.0
        for q in range(len(self.qw)):
            Fiq, lq = Fi[:, q], lnJ[:, q]
            # dP_ij/dF_kl = mu d_ik d_jl + (mu - lam lnJ) Fi_li Fi_jk + lam Fi_ji Fi_lk
            A = (mu * np.eye(9)[None]
                 + (mu - lam * lq)[:, None, None] * np.einsum("eli,ejk->eijkl", Fiq, Fiq).reshape(-1, 9, 9)
                 + lam * np.einsum("eji,elk->eijkl", Fiq, Fiq).reshape(-1, 9, 9))
            if project:  # clamp each element's tangent to positive semi-definite
                A = 0.5 * (A + np.swapaxes(A, 1, 2))
                w, V = np.linalg.eigh(A)
                if np.any(w < 0):
                    A = (V * np.maximum(w, 0)[:, None, :]) @ np.swapaxes(V, 1, 2)
            B = self._B(q)
            Ke = Ke + self.wvol[:, q, None, None] * (np.swapaxes(B, 1, 2) @ A @ B)
        data = np.bincount(self._slot, weights=Ke.ravel(), minlength=len(self._indices))
        H = sp.csr_matrix((data, self._indices, self._indptr), shape=(self.n_dof, self.n_dof))
        return g, H


def _contact_terms(x, c: Contact | None, hessian=True):
    """kappa/2 s(d)^2 with s a smooth max(d, 0) (width eps): convex and C-infinity, so Newton
    does not chatter as nodes come into contact.  It is a penalty: the limit kappa -> inf,
    eps -> 0 is the contact (bend_series continues it there)."""
    if c is None or c.kappa <= 0 or len(c.nodes) == 0:
        return 0.0, None, None
    d = c.sigma * ((x[c.nodes] - c.point) @ c.normal)
    q = np.sqrt(d * d + c.eps * c.eps)
    sm = 0.5 * (d + q)
    s1 = 0.5 * (1 + d / q)
    s2 = 0.5 * c.eps * c.eps / q ** 3
    E = 0.5 * c.kappa * float(sm @ sm)
    gn = (c.kappa * sm * s1 * c.sigma)[:, None] * c.normal[None, :]
    H = None
    if hessian:
        k2 = c.kappa * (s1 * s1 + sm * s2)
        act = k2 > 1e-12 * c.kappa
        nn = np.outer(c.normal, c.normal).ravel()
        dof = 3 * c.nodes[act][:, None] + np.arange(3)
        rows = np.repeat(dof, 3, axis=1).ravel()
        cols = np.tile(dof, (1, 3)).ravel()
        H = (rows, cols, (k2[act][:, None] * nn[None, :]).ravel())
    return E, gn, H


DIRECT_LIMIT = 40000  # unknowns up to which the Newton systems are factorised directly


def _spd_solve(A, b, coords=None, rtol=1e-9):
    """A symmetric positive (semi-)definite system: LU up to DIRECT_LIMIT unknowns, beyond
    that conjugate gradients preconditioned by smoothed-aggregation AMG whose near-null space
    is the solid's six rigid motions (pyamg, a bench dependency), to the relative residual
    `rtol` (an inexact Newton step: loose while the residual is far from zero)."""
    if A.shape[0] <= DIRECT_LIMIT or coords is None:
        return spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A").solve(b)
    import pyamg
    c = coords - coords.mean(axis=0)
    n = len(c)
    B = np.zeros((n, 3, 6))
    B[:, 0, 0] = B[:, 1, 1] = B[:, 2, 2] = 1.0
    B[:, 1, 3], B[:, 2, 3] = -c[:, 2], c[:, 1]
    B[:, 0, 4], B[:, 2, 4] = c[:, 2], -c[:, 0]
    B[:, 0, 5], B[:, 1, 5] = -c[:, 1], c[:, 0]
    A = A.tocsr()
    ml = pyamg.smoothed_aggregation_solver(A, B=B.reshape(-1, 6))
    with warnings.catch_warnings():  # an indefinite tangent stops CG early: the caller's
        warnings.simplefilter("ignore")  # descent test then takes the projected one
        return ml.solve(b, tol=rtol, accel="cg", maxiter=1000)


@dataclass
class SolveReport:
    iterations: int
    residual: float        # final |free force| / (mu h^2): a dimensionless force
    relative: float        # final |free force| / first |free force| of the step
    penetration: float     # largest crossing of the contact plane left, metres
    penalty: list = field(default_factory=list)  # the penalty continuation, PenaltyStep each


def solve(solid: Solid, x0, fixed: np.ndarray, x_fixed, contact: Contact | None = None,
          tol=1e-8, max_iter=40) -> tuple[np.ndarray, SolveReport]:
    """Equilibrium from the guess x0 with the nodes `fixed` (bool, nodes) at x_fixed, or with
    single coordinates held (fixed bool (nodes, 3), x_fixed full positions)."""
    x = np.array(x0, float)
    if np.ndim(fixed) == 2:
        x[fixed] = np.asarray(x_fixed)[fixed]
        free = ~np.asarray(fixed).ravel()
    else:
        x[fixed] = x_fixed
        free = np.repeat(~fixed, 3)
    scale = solid.mu * solid.h ** 2
    coords = None  # the free nodes' positions, when whole nodes are free (the AMG's rigid motions)
    if np.ndim(fixed) == 1:
        coords = solid.X[~np.asarray(fixed)]

    def total(xx):
        return solid.energy(xx) + _contact_terms(xx, contact, False)[0]

    E = total(x)
    if not np.isfinite(E):
        raise FloatingPointError("the initial guess inverts an element")
    r0 = None
    it = 0
    for it in range(1, max_iter + 1):
        g, H = solid.gradient_hessian(x)
        Ec, gc, Hc = _contact_terms(x, contact)
        if gc is not None:
            g = g.copy()
            np.add.at(g.reshape(-1, 3), contact.nodes, gc)
        if Hc is not None:
            H = H + sp.csr_matrix((Hc[2], (Hc[0], Hc[1])), shape=H.shape)
        gf = g[free]
        r = float(np.linalg.norm(gf))
        r0 = r if r0 is None else r0
        if r <= tol * scale * np.sqrt(len(gf)):
            break
        dx = np.zeros_like(g)
        eta = float(np.clip(r / r0, 1e-10, 1e-3))  # the forcing term of the inexact Newton step
        dx[free] = _spd_solve(H[free][:, free], -gf, coords, eta)
        slope = float(g @ dx)
        if not np.isfinite(slope) or slope >= 0:  # indefinite: the projected tangent instead
            Hp = solid.gradient_hessian(x, project=True)[1]
            if Hc is not None:
                Hp = Hp + sp.csr_matrix((Hc[2], (Hc[0], Hc[1])), shape=H.shape)
            dx[free] = _spd_solve(Hp[free][:, free], -gf, coords, eta)
            slope = float(g @ dx)
        dxr = dx.reshape(-1, 3)
        a = 1.0
        while True:
            xn = x + a * dxr
            En = total(xn)
            if np.isfinite(En) and En <= E + 1e-4 * a * slope + 1e-14 * abs(E):
                break
            a *= 0.5
            if a < 1e-8:
                break
        x, E = xn, En
    pen = 0.0
    if contact is not None and len(contact.nodes):
        pen = float(np.max(contact.sigma * ((x[contact.nodes] - contact.point) @ contact.normal), initial=0.0))
    g, _ = solid.gradient_hessian(x, hessian=False)
    _, gc, _ = _contact_terms(x, contact, False)
    if gc is not None:
        np.add.at(g.reshape(-1, 3), contact.nodes, gc)
    r = float(np.linalg.norm(g[free]))
    return x, SolveReport(iterations=it, residual=r / (scale * np.sqrt(max(free.sum(), 1))),
                          relative=r / max(r0, 1e-300), penetration=max(pen, 0.0))


# ------------------------------------------------------------------ a limb on its bones
def apply(T, X):
    return X @ T[:3, :3].T + T[:3, 3]


def smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


@dataclass
class LimbModel:
    """The limb's solid with bone cores and the joint that bends."""
    mesh: LimbMesh
    solid: Solid
    core_bone: np.ndarray   # (nodes,) bone whose core holds the node, -1 for free tissue
    child_side: np.ndarray  # (nodes,) node lies beyond the bending joint (rest)
    blend: np.ndarray       # (nodes,) predictor weight of the child side
    joint: np.ndarray       # rest joint point
    contact_nodes: np.ndarray
    contact_sigma: np.ndarray
    kappa: float


def _limb_line(rings, heads):
    """The ring centres' arc length s, each joint's s (the ring centre nearest its head), the
    rings' mean radii, and the nearest ring to each joint."""
    c = np.asarray(rings, float).mean(axis=1)
    radius = np.linalg.norm(rings - c[:, None], axis=2).mean(axis=1)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(c, axis=0), axis=1))])
    near = [int(np.argmin(np.linalg.norm(c - p, axis=1))) for p in np.asarray(heads, float)[1:]]
    return s, [float(s[k]) for k in near], radius, near


def default_core_rows(rings, heads, core_gap=1.0):
    """The rows that may hold a core: at least core_gap local radii from every joint."""
    s, joints, radius, _ = _limb_line(rings, heads)
    ok = np.ones(len(s), bool)
    for sj in joints:
        ok &= np.abs(s - sj) >= core_gap * float(np.interp(sj, s, radius)) * (1 - 1e-9)
    return ok


def limb_model(rings, heads, tails, joint_bone: int, poisson=0.45, core_fraction=0.25,
               core_gap=1.0, order=2, core_rows=None) -> LimbModel:
    """Cores: the inner `core_fraction` of every cross-section (its octagon, see limb_mesh),
    in rows at least `core_gap` local radii (along the limb) from every joint, or in the rows
    `core_rows` (bool (rows,)) where given (a refinement keeps the same core that way); each
    core rides on its nearest bone.  The joint that bends is the head of bone `joint_bone`.
    `order` 2: quadratic tetrahedra (a mid-edge node is in a core when both its ends are)."""
    mesh = limb_mesh(rings, core=core_fraction)
    if order == 2:
        mesh = mesh.quadratic()
    solid = Solid(mesh.X, mesh.tets, poisson)
    rings = np.asarray(rings, float)
    heads = np.asarray(heads, float)
    tails = np.asarray(tails, float)
    c = rings.mean(axis=1)
    radius = np.linalg.norm(rings - c[:, None], axis=2).mean(axis=1)
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])

    def s_of(p):  # limb parameter of the ring centre nearest a point
        return float(s[int(np.argmin(np.linalg.norm(c - p, axis=1)))])

    joints = [s_of(h) for h in heads[1:]]
    # row -> bone: nearest bone segment to the ring centre
    d = np.empty((len(c), len(heads)))
    for b, (h, t) in enumerate(zip(heads, tails)):
        ab = t - h
        tt = np.clip((c - h) @ ab / (ab @ ab), 0, 1)
        d[:, b] = np.linalg.norm(h + tt[:, None] * ab - c, axis=1)
    row_bone = np.argmin(d, axis=1)
    r_joint = {k: float(np.interp(sj, s, radius)) for k, sj in enumerate(joints)}
    core_row = default_core_rows(rings, heads, core_gap) if core_rows is None else np.asarray(core_rows, bool)
    level_core = core_fraction
    nv = len(mesh.row) if mesh.edges is None else len(mesh.row) - len(mesh.edges)
    vrow = mesh.row[:nv].astype(int)
    in_core = core_row[vrow] & (mesh.level[:nv] <= level_core + 1e-9)
    core_bone = np.where(in_core, row_bone[vrow], -1)
    node_s = s[vrow]
    if mesh.edges is not None:  # mid-edge nodes: in a core when both ends are in it
        a, b = core_bone[mesh.edges[:, 0]], core_bone[mesh.edges[:, 1]]
        core_bone = np.concatenate([core_bone, np.where((a == b) & (a >= 0), a, -1)])
        node_s = np.concatenate([node_s, 0.5 * (node_s[mesh.edges[:, 0]] + node_s[mesh.edges[:, 1]])])
    sj = joints[joint_bone - 1]
    rj = r_joint[joint_bone - 1]
    child_side = node_s > sj + 1e-9
    blend = smoothstep((node_s - sj) / (2 * rj) + 0.5)
    joint = heads[joint_bone]
    # contact: every non-core node within two radii of the joint, not in the joint's own ring
    near = (np.abs(node_s - sj) < 2.0 * rj) & (np.abs(node_s - sj) > 1e-9) & (core_bone < 0)
    nodes = np.flatnonzero(near)
    sigma = np.where(child_side[nodes], -1.0, 1.0)
    kappa = 1e3 * solid.mu * solid.h
    return LimbModel(mesh=mesh, solid=solid, core_bone=core_bone, child_side=child_side,
                     blend=blend, joint=joint, contact_nodes=nodes, contact_sigma=sigma, kappa=kappa)


def bisector(Mrel, joint, parent_dir, child_dir, joint_bone):
    """The posed joint and the normal of the plane bisecting the bend (rest normal: the
    limb's direction at the joint)."""
    Ja = apply(Mrel[joint_bone - 1], joint)
    a = Mrel[joint_bone - 1][:3, :3] @ parent_dir
    b = Mrel[joint_bone][:3, :3] @ child_dir
    nrm = a + b
    return Ja, nrm / np.linalg.norm(nrm)


@dataclass
class PenaltyStep:
    kappa: float           # the penalty, over mu h
    change: float          # largest move of a surface node from the last penalty's solution, m
    penetration: float     # deepest crossing of the contact plane left, m


def step_angles(done, target, step_deg):
    """The load steps' (start, end) angles from `done` to `target` degrees, at most step_deg
    each (either way from the rest)."""
    n = max(1, int(np.ceil(abs(target - done) / step_deg - 1e-9)))
    return [(done + (target - done) * (k - 1) / n, done + (target - done) * k / n) for k in range(1, n + 1)]


def load_step(model, pose_at, joint_bone, x, a0, a1):
    """One load step from a0 to a1 degrees, from the positions x at a0: the bone matrices at
    a1, the predictor (each node moved by the blend of the two sides' increments) and the
    cores' positions."""
    cb = np.maximum(model.core_bone, 0)
    Mp, Mt = np.asarray(pose_at(a0), float), np.asarray(pose_at(a1), float)
    inc_a = Mt[joint_bone - 1] @ np.linalg.inv(Mp[joint_bone - 1])
    inc_b = Mt[joint_bone] @ np.linalg.inv(Mp[joint_bone])
    w = model.blend[:, None]
    guess = (1 - w) * apply(inc_a, x) + w * apply(inc_b, x)
    xf = np.einsum("nij,nj->ni", Mt[cb, :3, :3], model.mesh.X) + Mt[cb, :3, 3]
    return Mt, guess, xf


def load_steps(model, pose_at, joint_bone, x, done, target, step_deg):
    """The load steps from `done` to `target` degrees, at most step_deg each: per step its
    angle and load_step's bone matrices, predictor (from x[0]) and cores' positions.  The
    caller puts each step's solution in x[0] (a one-item list) before the next."""
    for a0, a1 in step_angles(done, target, step_deg):
        yield (a1,) + load_step(model, pose_at, joint_bone, x[0], a0, a1)


def bend_series(model: LimbModel, pose_at, angles, joint_bone: int, parent_dir, child_dir,
                contact=True, step_deg=5.0, tol=1e-8, log=None, penalty_tol=1e-4, max_growth=4, start=0.0,
                halvings=4, max_iter=30, on_angle=None):
    """Equilibria at the bend angles `angles` (degrees, increasing), reached by load steps of
    at most `step_deg`; pose_at(deg) gives the bone matrices rest -> pose, Mrel (nb, 4, 4).
    With contact, each angle's equilibrium is continued in the penalty (x10 at a time, from
    the last solution) until no surface node moves more than `penalty_tol` (m) between the
    last two penalties: the limit of the penalty, not one value of it.  The load steps
    between angles go on from the base penalty's solution.  Returns the positions at each
    angle and the report of its last solve; with contact, each report has a `penalty` list.
    `start`: the angle at which pose_at gives the rest (a joint whose angle is counted between
    its bones, from straight, and that rests bent).  `on_angle(out, reports)` is called after
    each angle (a long solve's progress kept as it goes)."""
    mesh, solid = model.mesh, model.solid
    fixed = model.core_bone >= 0
    x = mesh.X.copy()
    done = float(start)  # the rest pose's angle
    out, reports = [], []
    state = [x]

    def step(a0, a1, depth=0):
        """One load step from the state at a0 to a1; a step whose Newton does not converge
        is taken again from a0 as two of half the angle (a contact or a buckling flesh fold
        turning on within the step), at most `halvings` times, and past that the series stops
        with a RuntimeError."""
        Mt, guess, xf = load_step(model, pose_at, joint_bone, state[0], a0, a1)
        cont = None
        if contact:
            Jp, nrm = bisector(Mt, model.joint, parent_dir, child_dir, joint_bone)
            cont = Contact(model.contact_nodes, model.contact_sigma, Jp, nrm, model.kappa,
                           eps=0.005 * solid.h)
        try:
            xs, rep = solve(solid, guess, fixed, xf[fixed], cont, tol=tol, max_iter=max_iter)
        except FloatingPointError:  # the predictor inverts an element: too long a step
            xs, rep = None, None
        if rep is None or rep.residual > tol:
            if depth < halvings:
                if log:
                    log(f"    {a1:6.1f} deg: not converged"
                        + (f" ({rep.iterations} Newton iterations, residual {rep.residual:.1e})" if rep else "")
                        + f"; two steps of {abs(a1 - a0) / 2:.3g} degrees")
                mid = 0.5 * (a0 + a1)
                step(a0, mid, depth + 1)
                return step(mid, a1, depth + 1)
            # a reference whose own error is not known decides nothing: stop, keeping the
            # angles reached (on_angle), rather than go on from a state out of equilibrium
            raise RuntimeError(f"the load step to {a1:.3f} degrees did not converge in {halvings} halvings"
                               + (f" (residual {rep.residual:.1e})" if rep else " (it inverts an element)"))
        state[0] = xs
        if log:
            log(f"    {a1:6.1f} deg: {rep.iterations} Newton iterations, residual {rep.residual:.1e}")
        return xs, rep, cont, xf

    for target in angles:
        for a0, a1 in step_angles(done, target, step_deg):
            x, rep, cont, xf = step(a0, a1)
        done = target
        xo = x
        if contact:
            rep.penalty = [PenaltyStep(cont.kappa / (solid.mu * solid.h), np.inf, rep.penetration)]
            surf = mesh.surface.ravel()
            for _ in range(max_growth):
                # the smoothing width shrinks with the penalty: the smooth max pushes a node
                # kappa eps^2 / (4 gap) away from the plane when it is clear, so that force
                # must vanish in the limit too
                cont = Contact(cont.nodes, cont.sigma, cont.point, cont.normal, cont.kappa * 10, cont.eps / 10)
                xn, rep_n = solve(solid, xo, fixed, xf[fixed], cont, tol=tol)
                change = float(np.linalg.norm(xn[surf] - xo[surf], axis=1).max())
                rep_n.penalty = rep.penalty + [PenaltyStep(cont.kappa / (solid.mu * solid.h), change,
                                                           rep_n.penetration)]
                xo, rep = xn, rep_n
                if log:
                    log(f"    {target:6.1f} deg, penalty x{cont.kappa / model.kappa:.0e}: surface moved "
                        f"{1000 * change:.3f} mm, deepest crossing {1000 * rep.penetration:.3f} mm")
                if change < penalty_tol:
                    break
        out.append(xo.copy())
        reports.append(rep)
        if on_angle is not None:
            on_angle(out, reports)
    return out, reports
