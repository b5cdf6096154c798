"""The force models (paper section 2) as a table: how the sculpting-force field goes from the
rest pose to any pose.

Every model carries the rest force P^r with the skeleton (the linear transformation T_theta of
eq. 1).  A model with a pose shape (a sculpted skin at a known pose) also carries the
difference dP = P^s - P^r between that shape's force and the rest force, in the bones' local
frames, scaled per joint by a ratio of the joint's rotation theta to its value theta_s at the
pose shape (eq. 2):

    P^theta = T_theta(P^r) + ratio(theta / theta_s) * T_theta(dP)

The same ratio scales the differences of the key rings and their tangents, so the pose shape
comes back exactly where the ratio is 1.  A model marked `several` takes any number of pose
shapes, each weighted per joint by piecewise_weights (eq. 2 with one pose, a smooth curve
through several).  An entry says whether the model needs a pose shape, what the panel calls
it, its limit, and its ratio; props, panel, operators and the rig read this table, so a model
added with `add()` is offered everywhere.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import RigError

MIN_SHAPE_ANGLE = 1e-3  # radians: a pose shape's pose must bend a joint by more than this


def _no_ratio(r: np.ndarray, limit: float) -> np.ndarray:
    return np.zeros_like(r)


@dataclass(frozen=True)
class ForceModel:
    id: str                 # identifier, as in scripts: model="INTERPOLATION"
    code: int               # number stored in .blend files (rig data and the enum): never reuse
    name: str               # the panel's name
    description: str        # tooltip
    pose_shape: str = ""    # the pose shape it needs ("final", "adjacent"), "" for none
    uses_limit: bool = False  # whether the user's Limit caps the ratio
    several: bool = False   # it takes any number of sculpted poses (see piecewise_weights)
    # ratio(r, limit): the share of dP applied at r = theta / theta_s per joint (r >= 0 when
    # the joint bends towards the pose shape); limit is the user's Limit (0 = none)
    ratio: Callable[[np.ndarray, float], np.ndarray] = _no_ratio

    @property
    def shape_label(self) -> str:
        """What the panel calls the model's pose shape ("Final Pose Shape")."""
        return f"{self.pose_shape.capitalize()} Pose Shape" if self.pose_shape else ""


_TABLE: dict[str, ForceModel] = {}


def add(model: ForceModel) -> ForceModel:
    """Add a force model to the table (its id and code must be new)."""
    if model.id in _TABLE or any(m.code == model.code for m in _TABLE.values()):
        raise ValueError(f"a force model with id {model.id!r} or code {model.code} exists")
    _TABLE[model.id] = model
    return model


def remove(model_id: str) -> None:
    """Take a force model out of the table (models added by extensions or tests)."""
    _TABLE.pop(model_id, None)


def find(model_id: str) -> ForceModel | None:
    """The table's entry for `model_id`, or None."""
    return _TABLE.get(model_id)


def get(model_id: str) -> ForceModel:
    try:
        return _TABLE[model_id]
    except KeyError:
        raise RigError(f"unknown force model {model_id!r}") from None


def by_code(code: int) -> ForceModel:
    for m in _TABLE.values():
        if m.code == int(code):
            return m
    raise RigError(f"unknown force model number {int(code)} (saved by a newer odeskin?)")


def models() -> tuple[ForceModel, ...]:
    """The table, in the order the panel lists it."""
    return tuple(sorted(_TABLE.values(), key=lambda m: m.code))


LINEAR = add(ForceModel(
    "LINEAR", 0, "Linear Transformation",
    "Rest forces follow the bones (paper eq. 1); needs only the rest skin"))
INTERPOLATION = add(ForceModel(
    "INTERPOLATION", 1, "Interpolation",
    "Blend the rest and final pose force fields by theta / theta_f, clamped to [0, 1] "
    "(paper eq. 2); needs a final pose shape",
    pose_shape="final", ratio=lambda r, limit: np.clip(r, 0.0, 1.0)))
EXTRAPOLATION = add(ForceModel(
    "EXTRAPOLATION", 2, "Extrapolation",
    "Continue from the rest pose through a pose adjacent to it and beyond, by theta / theta_a "
    "up to the Limit; needs an adjacent pose shape",
    pose_shape="adjacent", uses_limit=True,
    ratio=lambda r, limit: np.clip(r, 0.0, limit if limit > 0 else np.inf)))

SEVERAL_POSES = add(ForceModel(
    "SEVERAL_POSES", 3, "Several Poses",
    "Go through any number of sculpted pose shapes: between them the force field blends "
    "smoothly by each joint's angle (paper eq. 2 with one pose), past the last it goes on up to "
    "the Limit; needs one or more sculpted pose shapes",
    pose_shape="sculpted", uses_limit=True, several=True))


def _bessel_slopes(x: np.ndarray) -> np.ndarray:
    """Slopes (n + 1, n + 1) at the nodes x (ascending, n >= 2) of the interpolants of the n + 1
    unit data vectors: at each node the derivative of the parabola through it and its two
    neighbours (at an end, through the three nodes nearest it), Bessel's rule.  Row i: the
    slopes at node i, column k: for the data 1 at node k, 0 elsewhere."""
    n = len(x) - 1
    S = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        c = min(max(i, 1), n - 1)  # the middle node of the parabola's three
        j = (c - 1, c, c + 1)
        for a in range(3):  # d/dx of the Lagrange basis polynomial of node j[a], at x[i]
            others = [x[j[b]] for b in range(3) if b != a]
            den = np.prod([x[j[a]] - o for o in others])
            S[i, j[a]] = ((x[i] - others[0]) + (x[i] - others[1])) / den
    return S


def piecewise_weights(theta: np.ndarray, knots: np.ndarray, limit: float = 0.0) -> np.ndarray:
    """Weights (S, n) of S sculpted poses at joint angles theta (n,), each pose at its signed
    angle knots (S,) of the joint (rest is the knot 0 with no weight).  On each side of rest
    the weights interpolate through the rest and that side's knots, 1 at a pose's own knot and
    0 at the others': with one pose on a side, linearly (paper eq. 2); with more, by a cubic
    Hermite curve whose slope at each knot is that of the parabola through the knot and its
    neighbours (Bessel's rule), so the skin's speed does not jump as the joint passes a sculpted
    pose, and a field that grows with the square of the angle (a crease deepening as the joint
    closes) is followed exactly.  Past the outermost knot on a side the weights go on along
    their slope there (extrapolation) up to `limit` times that knot's angle (0 = no limit); on
    a side with no pose, 0.  Poses that do not bend the joint (|knot| < MIN_SHAPE_ANGLE) weigh
    0."""
    theta = np.asarray(theta, float)
    knots = np.asarray(knots, float)
    W = np.zeros((len(knots), len(theta)))
    used = np.flatnonzero(np.abs(knots) >= MIN_SHAPE_ANGLE)
    for side in (1.0, -1.0):
        mine = used[side * knots[used] > 0]
        if len(mine) == 0:
            continue
        order = mine[np.argsort(side * knots[mine])]
        x = np.concatenate([[0.0], side * knots[order]])  # 0 = rest, then the poses outwards
        t = side * theta
        on = t > 0
        if not on.any():
            continue
        t = t[on]
        if limit > 0:
            t = np.minimum(t, limit * x[-1])
        n = len(x) - 1
        if n == 1:
            V = (t / x[1])[None]  # (nodes without rest, angles)
        else:
            S = _bessel_slopes(x)
            i = np.clip(np.searchsorted(x, t, side="right") - 1, 0, n - 1)  # the piece
            hgt = x[i + 1] - x[i]
            past = t > x[-1]
            u = np.where(past, 1.0, (t - x[i]) / hgt)
            h00, h10 = 2 * u ** 3 - 3 * u ** 2 + 1, u ** 3 - 2 * u ** 2 + u
            h01, h11 = -2 * u ** 3 + 3 * u ** 2, u ** 3 - u ** 2
            E = np.eye(n + 1)
            V = (E[:, i] * h00 + E[:, i + 1] * h01 + (S[i].T * h10 + S[i + 1].T * h11) * hgt)
            V = V + np.where(past, S[-1][:, None] * (t - x[-1]), 0.0)  # along the end's slope
            V = V[1:]
        W[np.ix_(order, np.flatnonzero(on))] += V
    return W


def signed_ratios(rv: np.ndarray, axis: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """theta / theta_s per joint: each joint's rotation vector rv (nb, 3) projected on its
    rotation axis at the pose shape, over that angle.  A joint the pose shape does not bend
    follows the most bent one."""
    valid = theta > MIN_SHAPE_ANGLE
    signed = (rv * axis).sum(axis=1)
    r = np.where(valid, signed / np.where(valid, theta, 1.0), 0.0)
    return np.where(valid, r, r[int(np.argmax(theta))])
