"""The pressure: the flesh of a bent joint keeps its volume.

A force p w along each curve vertex's outward normal (the rest ring's radial direction,
transformed like every other force): the ODE's answer to it is the beam's
u^2 (1 - u)^2 / 24 bump, and p is chosen per joint each frame so that the closed volume
between the patch's key rings stays at its rest value (two secant steps, with the joint's
plane step applied in each, on at most SECANT_ROWS rows and SECANT_COLUMNS lines of the
patch; where the target lies between the volumes the two steps are taken at, p is the chord's
root between their pressures; a step that turns the pressed skin inside out, so that the
volume moves against the pressure, is halved first; and where the contact bends the volume's
response so far that the root found leaves the joint more than VOLUME_GIVE short or over,
false position brings it to the edge of that band).  The weight w = 1 + k (2 cos^2 a - 1), a the angle of the normal from the
direction across the bend, k = PRESSURE_ACROSS: a bent limb's flesh is squeezed on the
inside of the bend and stretched round its outside, so it widens far less on its sides than
a uniform pressure makes it.
"""
from __future__ import annotations

import numpy as np

from .common import _volume

SECANT_ROWS = 24  # a joint's pressure is found on at most this many rows of its patch
SECANT_COLUMNS = 32  # and on at most this many lines of the skin
SLOPE_RANGE = (0.5, 2.0)  # the secant's slope against the free response's (see evaluate)
PRESSURE_ACROSS = 0.4  # the pressure's weight is 1 + this (2 cos^2 - 1) (see evaluate)
ACROSS_ONSET = 30.0  # degrees of bend between the bones by which that weight is all in
FOLD_HALVINGS = 4  # at most this many halvings of a step that turned the pressed skin inside out
# the share of a joint's volume its flesh may give up, or gain, before the pressure is found
# again: the solid reference (Poisson's ratio 0.45, bench/fem.py) gives up 3.0 % of the bench
# limb's joint at 120 degrees, where the secant's own root is 2.8 % short
VOLUME_GIVE = 0.03
REFINE_STEPS = 3  # at most this many steps of false position towards that band


class Pressure:
    """The Elbow's pressure step (a mixin of Elbow)."""

    def _response(self, Fm, d, lscale, across):
        """The ODE's answer to a pressure of D times the joint's rest radius (whatever the
        rigidity D: the curves' answer is the force over D, and a force of the curves is a
        length, so the secant's first step is the same on a limb of any size) along the posed
        normals, per joint on its segment rows (3, rows, M + 1), times lscale; Fm (joint slots, 3, 3) the slots' force transforms;
        across (joints, 3): the direction across each joint's bend times the share k of the
        weight it carries: a normal at angle a from it is pressed by 1 + k (2 cos^2 a - 1)
        (self.weight, kept for the force display)."""
        N = np.matmul(self._normal_j, np.swapaxes(Fm, -1, -2))
        N /= np.maximum(np.sqrt((N * N).sum(axis=2, keepdims=True)), 1e-300)
        o = across[self._slot_joint]  # (slots, 3)
        k = np.sqrt((o * o).sum(axis=1))
        c = np.matmul(N, o[:, :, None])  # (slots, M, 1): k cos a
        w = 1.0 + 2.0 * c * c / np.maximum(k, 1e-300)[:, None, None] - k[:, None, None]
        N *= w
        self.weight = w[..., 0]
        Y = (self.Ag_j @ N.reshape(len(N), -1)).reshape(len(self.jrows), -1, 3)
        out = []
        for i, (j0, j1) in enumerate(d["jspan"]):
            X1 = np.zeros((3, j1 - j0 + 1, Y.shape[1] + 1))
            X1[:, :-1, :-1] = Y[j0:j1].transpose(2, 0, 1)
            X1[:, :-1, -1] = X1[:, :-1, 0]
            X1 *= lscale[i] * d["radius"][i]
            out.append(X1)
        return out

    def _pressure(self, XA, X1s, d, J, n, lscale, fade, target):
        """Each joint's pressure p (joints,), its response added to the active rows XA in
        place: the volume between its key rings with its own plane step kept at rest."""
        p = np.zeros(len(d["segs"]))
        for i, sl in enumerate(d["segs"]):
            # joint i's pressure: the volume between its key rings with its own plane step
            # kept at rest, by two secant steps seeded with the chord of the free response
            sub, cols = d["subs"][i], d["cols"]
            X0, X1 = XA[:, sl][:, sub][..., cols], X1s[i][:, sub][..., cols]
            s = d["seg_sides"][i]
            Jn = n[i] @ J[i]
            d0 = (n[i] @ X0[:, s.rows].reshape(3, -1)).reshape(-1, X0.shape[2]) - Jn
            d1 = (n[i] @ X1[:, s.rows].reshape(3, -1)).reshape(d0.shape)

            touched = [False]

            def pressed(q, X):  # X = X0 + q X1 with joint i's plane step, in place
                dq = d0 + q * d1
                g = self._soft(s, dq, lscale[i], fade[i])
                if not g.any():
                    return X
                touched[0] = True
                Y = X[:, s.rows] + n[i][:, None, None] * g
                dq += g
                self._restore(n[i], Y, s, dq, g, lscale[i])
                X[:, s.rows] = Y
                return X

            Z = np.empty((3,) + X0.shape)  # p = 0 with contact, and the free response at 0 and 1
            Z[0] = X0
            Z[1] = X0
            np.add(X0, X1, out=Z[2])
            pressed(0.0, Z[0])
            V0, Va, Vb = _volume(Z, J[i])
            dV = Vb - Va  # volume per unit p, no contact
            p1 = (target[i] - V0) / dV if abs(dV) > 1e-300 else 0.0
            V1 = _volume(pressed(p1, X0 + p1 * X1), J[i])
            # a joint folded flat (the horse's hock turned 145 degrees from its rest, its bones
            # side by side): pressed on the wall, the skin at the free response's pressure turns
            # inside out, and the volume moves the other way from the one with no pressure (a
            # positive pressure leaves the patch holding less).  The root then lies nearer 0:
            # halve the step until the volume moves the way the pressure pushes (the secant,
            # bounded below by half the free slope, stepped from the inside-out skin to 21 times
            # the pressure of a degree before, and the leg kept 18 % of its volume)
            for _ in range(FOLD_HALVINGS):
                if p1 * dV * (V1 - V0) >= 0.0:
                    break
                p1 *= 0.5
                V1 = _volume(pressed(p1, X0 + p1 * X1), J[i])
            # the contact can flatten (or, past a fold, reverse) the volume's response to p;
            # the secant's slope is kept within SLOPE_RANGE of the free response's, so that
            # the step stays bounded rather than running off to a blown-up skin (and p moves
            # continuously with the pose: no branch on how small V1 - V0 is)
            slope = dV
            if p1 != 0.0 and abs(dV) > 1e-300:
                slope = dV * min(max((V1 - V0) / (p1 * dV), SLOPE_RANGE[0]), SLOPE_RANGE[1])
            q = p1 + ((target[i] - V1) / slope if abs(slope) > 1e-300 else 0.0)
            # where the target lies between V0 and V1 the root does too, between 0 and p1: the
            # chord through the two (false position) finds it there, bounded by the bracket
            # itself, with no bound on the slope (where the crease's give makes the pressed
            # volume grow faster than twice the free response, the bounded slope stepped past
            # 0 and the bracket's clamp left no pressure at all: the MakeHuman elbow kept 60 %
            # of its joint's volume at 130 degrees, and crossed itself)
            if (target[i] - V0) * (target[i] - V1) < 0.0:
                q = p1 * (target[i] - V0) / (V1 - V0)
            if touched[0] and p1 * dV * (V1 - V0) > 0.0:  # not where the skin turned inside out
                q = self._refine(q, [(0.0, V0), (p1, V1)], dV, target[i],
                                 lambda x: _volume(pressed(x, X0 + x * X1), J[i]))
            p[i] = q * fade[i]
            XA[:, sl] += p[i] * X1s[i]
        return p

    @staticmethod
    def _refine(q, tried, slope, target, volume):
        """The pressure q again where the contact bends the volume's response so far that q
        leaves the joint more than VOLUME_GIVE of its volume short (or over): false position
        towards the edge of that band, between the pressures tried (p, V) that bracket it, or
        else along the chord of the last two (no shallower than half the free response's
        slope, and no step larger than q itself, so a volume that stops following the
        pressure cannot send it off); at most REFINE_STEPS volumes more.  Within the
        band q stays, and at its edge the step is nil, so p moves continuously with the pose
        (at 150 degrees the MakeHuman elbow's crease, pressed on its wall and giving flesh
        back, grows faster than the chord between the tried pressures: the chord's root left
        its joint 19 % short)."""
        lo, hi = target * (1.0 - VOLUME_GIVE), target * (1.0 + VOLUME_GIVE)
        if target < 0.0:
            lo, hi = hi, lo
        tried = list(tried)
        for _ in range(REFINE_STEPS):
            Vq = volume(q)
            if lo <= Vq <= hi:
                break
            aim = lo if Vq < lo else hi
            tried.append((q, Vq))
            below = [t for t in tried if t[1] < aim]
            above = [t for t in tried if t[1] > aim]
            if below and above:  # the nearest pressures either side of the band's edge
                a = min(below, key=lambda t: aim - t[1])
                b = min(above, key=lambda t: t[1] - aim)
                q = a[0] + (b[0] - a[0]) * (aim - a[1]) / (b[1] - a[1])
            else:  # along the chord of the last two, no steeper than half the free response's
                (pa, va), (pb, vb) = tried[-2], tried[-1]
                s = (vb - va) / (pb - pa) if pb != pa else 0.0
                if s * slope <= 0.0:
                    break  # the volume no longer follows the pressure: leave it
                s = slope * max(s / slope, 0.5)
                step = (aim - Vq) / s
                q = q + max(min(step, abs(q)), -abs(q))  # at most doubling (or halving to 0) it
        return q
