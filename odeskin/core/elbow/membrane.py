"""Membrane: the skin pressed on the wall slides on it, in tension, and does not fold.

Skin squeezed into a crease is held against the other side by the contact's normal force but
is free to slide along it (the two sides are skin on skin: next to no friction).  A stretched
membrane free to slide in a plane takes the equilibrium of its in-plane tension, each point
at the mean of its neighbours: a discrete harmonic map, which from a disc onto a convex
region is one to one (Tutte's embedding theorem), so the pressed sheet does not fold over
itself wherever the bend's plane cuts the rings.  The step takes MEMBRANE_STEPS damped Jacobi
steps (rate MEMBRANE_RATE) of that relaxation, in the wall's plane only (the distance from
the wall, and so the wall and the order along its normal, stay), each vertex moved by its
depth in the wall: 0 a wall width short of it and 1 at it, so skin out of contact does not
move and the skin moves continuously with the pose.  Rows at the joint, drawn to the plane
from both sides, slide as far as the less pressed of their neighbours, and so does a vertex
that stood within a wall width of the plane at rest (its wall is past the plane) and is held
more than a width out of that wall between two pressed ones: it lies in their sheet, and
held still they slide past it (the rear leg's hock at 145-159 degrees between its bones).
Each neighbour weighs the same (Tutte's own weights: any positive weights give a map that
does not fold; weights by the rest spacings let a fine Resolution's close rows overtake each
other on the wall).  The flesh between skin and bone holds the membrane off the bones: it
does not slide within the bones' keep-out (keepout.py), and slides fully from twice as far,
until the bones close past RELEASE_FROM.  Sliding is tangential: it moves no flesh into or
out of the limb.  What volume the slide's facets change, over the rows it moves (the joint's
contact rows, which reach past its key rings), bulges back where the skin is clear of the
wall, as the wall's give does (wall.py), so the joint keeps the volume its pressure found.
(Measured over the joint's segment alone, flesh slid across a key ring counted as lost, and
the give put back up to 5 % of the patch's volume at 160 degrees that the slide had not
taken.)
"""
from __future__ import annotations

import numpy as np

from .common import _segment_distance, _volume
from .keepout import BONE_CLEARANCE, RELEASE_FROM, RELEASE_TO, bones_angle, ramp
from .wall import RESTORE_CLEAR

# damped Jacobi steps of the pressed membrane's relaxation (2 already unfold the bench limb's
# sheets bent about slant axes; 8 leave room)
MEMBRANE_STEPS = 8
# and this many more for a twisted joint that is bent, blended in from a twist of TWIST_FROM over
# HOLD_TWIST more (and, as its twist's shares, from 30 to 60 degrees of bend: twist.creased) so that
# the skin moves continuously with the pose.  The rows a twist turns come to the wall
# sheared against each other round the crease, further from the equilibrium of the sheet's
# tension than the rows of a bend alone, and damped Jacobi steps close that distance slowly.
# The bench limb was bent 60-150 degrees about six axes and twisted by up to +-90 degrees, 144
# poses each, with the twist's crease shares (twist.py).  The round / elliptic limb crossed
# itself in 36 / 160 pairs with 8 steps, in 0 / 27 with 32 and in 0 / 19 with 48 (the steps
# alone, with the blend's shares: 4 / 151).  The cost is a less even follow of the twist: turned
# a degree at a time while bent 120 degrees, the largest move is 3.5 times the median (1.4 with
# 8 steps); over bends of 45-120 degrees the worst ratio went from 6.9 to 4.1.  A joint that is
# not twisted slides as before.  More steps there take its crease further from the physical
# reference: the bench limb at 60 degrees is 4.94 mm from it, and was 5.24 with 24 steps at rate 0.9.
TWIST_STEPS = 40
# the twist from which a bent joint's further steps and the hold of its key rows come in, and
# over how much more they are all in (a ramp, for continuity).  A knee's flexion axis a few
# degrees off the bone's own (the MakeHuman knee's 5 degrees of twist) crosses no crease, and
# 40 further steps at every bent frame made the animated MakeHuman body's live frame about a
# third slower
TWIST_FROM = np.radians(10.0)
HOLD_TWIST = np.radians(10.0)
# and further steps for a joint closed past CLOSE_FROM degrees between its bones (all in from
# CLOSE_TO): the bones' inner sides meet, and the sheet pressed on the wall reaches past the key
# rows, rows stacked over several wall widths that the 8 steps leave folded on a fine mesh.  A
# damped Jacobi step (rate 1/2, four neighbours) spreads a point's pull by a quarter of a row
# squared in each direction, so k steps relax the sheet over sqrt(k) / 2 rows: the joint takes
# enough to relax it over CLOSE_REACH of its radius, however many rows that is (close_steps),
# at most TWIST_STEPS.  Elliptic limbs (1.8) of 37-39 rings of 37-38 points at Resolution 4,
# 11 rows to a radius, closed to 142 and 154.5 degrees folded in 7 and 41 pairs with 8 steps,
# 14-18 / 7-35 with 4-8 more and none with 24-64 more; of 13 rings at Resolution 1 (0.9 rows
# to a radius) they folded in 5-8 pairs with 24-40 more, none with up to 16.
CLOSE_FROM, CLOSE_TO = 135.0, 145.0
CLOSE_REACH = 0.3
# a twisted joint's further steps relax its sheet over at least TWIST_REACH of its radius, the
# reach TWIST_STEPS give the bench limb at Resolution 2 (5 rows to a radius), where they were
# measured: k steps relax sqrt(k) / 2 rows, so a finer mesh takes more, up to TWIST_STEPS_MAX.
# The bench limb of 17 rings of 64 points at Resolution 8 (10 rows to a radius) bent 60 and 90
# degrees and twisted +-60, +-90 and 270 crossed itself in 8, 20, 17, 41 and 8-17 pairs with 40
# further steps, and in 0-3 with 153; each such frame costs it half as much again (5.8 -> 8.6 ms)
TWIST_REACH = 0.635
TWIST_STEPS_MAX = 160


def twist_steps(rows_per_radius: float) -> int:
    """The further membrane steps of a twisted joint, for its rows per joint radius."""
    return int(min(TWIST_STEPS_MAX, max(TWIST_STEPS, np.ceil(4.0 * (TWIST_REACH * rows_per_radius) ** 2))))


def close_steps(rows_per_radius: float) -> int:
    """The further membrane steps of a joint closed past CLOSE_TO, for its rows per joint radius."""
    return int(min(TWIST_STEPS, np.ceil(4.0 * (CLOSE_REACH * rows_per_radius) ** 2)))


# a vertex a wall width out of its own wall joins the slide of the pressed vertices either
# side of it over a further HELD_RAMP wall widths (a ramp, so the skin moves continuously
# with the pose; from 0 to half a width the rear leg's hock and the MakeHuman knee's driven
# faces are alike)
HELD_RAMP = 0.25
# each step moves a vertex this share of the way to its neighbours' mean (damped: a full step
# would flip a checkerboard pattern back and forth)
MEMBRANE_RATE = 0.5
# the membrane is held off the bones by their keep-out while the bones stand apart; from
# RELEASE_FROM to RELEASE_TO degrees between the bones it is let go: there the bones' inner
# sides meet near the wall (the bench limb's crease holds skin nearer them than the keep-out
# from about 115 degrees), the skin cannot be both on the wall and clear of both bones, and
# the pushes off the bones would send a crease vertex across the joint
# (RELEASE_FROM, RELEASE_TO: keepout.py, whose rows at the joint are let go over the same range)


class Membrane:
    """The Elbow's membrane step (a mixin of Elbow)."""

    def _membrane(self, X, f, segs, spans, J):
        """The membrane step on X (3, rows, M + 1), in place: the slide, then the volume it
        drew in from each joint's span (spans: its segment and contact rows, segs: its
        segment, J: its point) given back as an offset outward from each ring's centre of
        the segment where the skin is clear of the walls, scaled to the volume lost (or taken
        back, inward, where the slide added some)."""
        if not any(f["touched"]):
            return
        before = [_volume(X[:, sp], J[i]) for i, sp in enumerate(spans)]
        free = self._slide(X, f, segs)
        if free is None:
            return
        for i, (sl, sp) in enumerate(zip(segs, spans)):
            after = _volume(X[:, sp], J[i])
            if after == before[i]:
                continue
            Y = X[:, sl]
            R = (Y - Y[:, :, :-1].mean(axis=2, keepdims=True)) * free[sl]
            Z = X[:, sp].copy()  # the span with the segment moved 1e-3 of the way along R
            at = slice(sl.start - sp.start, sl.stop - sp.start) if isinstance(sl, slice) else slice(None)
            Z[:, at] += 1e-3 * R
            rate = (_volume(Z, J[i]) - after) * 1e3  # the volume's rate along R
            if rate > 1e-12 * abs(before[i]):
                X[:, sl] += R * ((before[i] - after) / rate)

    @staticmethod
    def _slide(X, f, segs):
        """The pressed skin of each side of X (3, rows, M + 1), in place, relaxed in the wall's
        plane towards the mean of its four neighbours along the lines and round the rings (and
        the rows of a twisted joint's patch between its key rows, which the twist turned, some
        steps further: twist_steps; segs: each joint's segment, key row to key row).  Returns
        where the skin is clear of the walls (rows, M + 1), 0 to 1, if any slid, else None."""
        free = None
        for i, s in enumerate(f["sides"]):
            if not f["touched"][i]:
                continue  # out of contact: nothing pressed
            whole = X[:, s.rows]
            n, sc = f["n"][i], f["scale"][i]
            a = s.width * sc
            P = whole[:, :, :-1]  # the ring points, not the closing copy
            dist = np.einsum("i,irm->rm", n, P) - n @ f["J"][i]
            t = (s.sig * dist - s.wall[:, :-1] * sc) * (1.0 / a)  # how far past its wall, in wall widths
            # depth in the wall: 0 a wall width short of it, 1 at it
            h = np.minimum(np.maximum(t + 1.0, 0.0), 1.0)
            if s.two is not None:
                # rows at the joint, drawn to the plane from both sides, lie between the two
                # sides' pressed sheets: they slide as far as the less pressed of their neighbours
                # (on their own they would overtake the rows stacked beside them on the wall)
                tw = s.two.nonzero()[0]
                tw = tw[(tw > 0) & (tw < len(h) - 1)]
                h[tw] = np.minimum(h[tw - 1], h[tw + 1])
            # a vertex whose wall is past the plane (it stood within a wall width of the plane
            # at rest) and that is held out of it, between two pressed ones, lies in their
            # sheet: it slides as far as the less pressed of them, or they slide past it
            relaxed = s.wall[1:-1, :-1] > 0.0
            if relaxed.any():
                held = np.minimum(np.maximum((-1.0 - t[1:-1]) * (1.0 / HELD_RAMP), 0.0), 1.0)
                held = np.where(relaxed, held, 0.0)
                h[1:-1] = np.maximum(h[1:-1], held * np.minimum(h[:-2], h[2:]))
            h[0] = h[-1] = 0.0  # the side's end rows have no neighbour beyond: they hold the sheet
            act = np.flatnonzero(h.any(axis=1))
            if not len(act):
                continue
            if free is None:
                free = np.ones(X.shape[1:])
            # where the flesh the slide draws in may bulge: as the wall's give, the skin
            # RESTORE_CLEAR to twice that wall widths and more clear of the wall
            at = np.arange(X.shape[1])[s.rows]
            clear = np.minimum(np.maximum(-t * (1.0 / RESTORE_CLEAR) - 1.0, 0.0), 1.0)
            free[at, :-1] = np.minimum(free[at, :-1], clear)
            h *= MEMBRANE_RATE * f["fade"][i]
            lo, hi = max(int(act[0]) - 1, 0), min(int(act[-1]) + 2, len(h))  # and their neighbours
            Q, hq = P[:, lo:hi], h[lo:hi, None].transpose(1, 0, 2)
            need = BONE_CLEARANCE * s.clearance * sc
            ends = f["bones"][i]
            theta = bones_angle(ends)
            release = ramp(theta, RELEASE_FROM, RELEASE_TO)
            # held off the bones: no slide within the keep-out, all of it from twice as far
            # (by where the skin stands before the slide, which moves it by a fraction of that)
            Qp = np.moveaxis(Q, 0, -1)
            c = np.full(Q.shape[1:], 1.0)
            for k in range(2):
                dk = _segment_distance(Qp, ends[k, 0], ends[k, 1])[0]
                np.minimum(c, dk * (1.0 / max(need[k], 1e-300)) - 1.0, out=c)
            hq = hq * np.minimum(np.maximum(c, release), 1.0)
            # in the wall's plane: two unit directions across n, the points' coordinates along
            # them, each ring padded with its neighbours across the seam
            e1 = np.cross(n, np.eye(3)[int(np.argmin(np.abs(n)))])
            e1 /= np.sqrt(e1 @ e1)
            E = np.array((e1, np.cross(n, e1)))
            B = np.empty((2, Q.shape[1], Q.shape[2] + 2))
            Z = B[:, :, 1:-1]
            Z[...] = np.einsum("ji,irm->jrm", E, Q)
            Z0 = Z.copy()
            # the twisted steps' share: f["twist"] is the twist times how far the joint's crease
            # has closed (twist.creased: a straight joint's twist presses no crease)
            twisted = min(max(float(f["twist"][i]) - TWIST_FROM, 0.0) / HOLD_TWIST, 1.0)
            closed = ramp(theta, CLOSE_FROM, CLOSE_TO) if s.close_steps else 0.0
            further = max(twisted, closed)  # the further steps' share
            steps = MEMBRANE_STEPS + max(s.twist_steps if twisted > 0.0 else 0, s.close_steps if closed > 0.0 else 0)
            ht = hq  # the further steps' weights: a closed joint's whole sheet
            if twisted > 0.0:
                # only the rows the twist turned slide further.  The key rows and the skin beyond
                # them ride on their bones (Evaluator.rigid_ends, where a driven mesh fades to its
                # own deformation), and from a twist of TWIST_FROM + HOLD_TWIST on they do not slide at all:
                # the twist's rows beside them, sheared round the crease, would drag them along
                # the wall (by up to 7 mm on the bench limb bent 90 degrees, twisted 90).  Once
                # the bones close past RELEASE_FROM, the crease reaches past the key rows and
                # they slide again (held there, the bench limb of 24 rings bent 147 degrees
                # folded in a pair at any twist)
                # (and all of it as the joint closes: the key rows slide with the crease)
                turned = np.isin(at[lo:hi], np.arange(X.shape[1])[segs[i]][1:-1])
                ht = hq * np.maximum(turned, closed)[None, :, None]
                hq = hq * (1.0 - twisted * (1.0 - release) * (~turned)[None, :, None])
            for k in range(steps):
                if k == MEMBRANE_STEPS:
                    Zb = Z.copy()  # the sheet as untwisted steps leave it
                B[:, :, 0], B[:, :, -1] = Z[:, :, -1], Z[:, :, 0]
                d = B[:, :, :-2] + B[:, :, 2:]
                d[:, 1:-1] += Z[:, :-2] + Z[:, 2:]
                d *= 0.25  # (the end rows, whose weight is 0, are not moved)
                d -= Z
                d *= hq if k < MEMBRANE_STEPS else ht
                Z += d
            if 0.0 < further < 1.0 and steps > MEMBRANE_STEPS:  # the ramps blend the further steps in
                Z[...] = Zb + further * (Z - Zb)
            Q += np.einsum("ji,jrm->irm", E, Z - Z0)
            whole[:, :, -1] = whole[:, :, 0]
            if not isinstance(s.rows, slice):
                X[:, s.rows] = whole
        if free is not None:
            free[:, -1] = free[:, 0]
        return free
