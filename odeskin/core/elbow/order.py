"""Order: the rows squeezed against the wall stay in order, so the crease does not fold.

Along every line of the skin, each side's rows are put in order along the plane's normal (a
row nearer the joint no further from the plane than the rows beyond it, the rows at the joint
between the two sides), and the skin at the wall in order along the plane too (nearer the
joint across the bend as it comes nearer the joint along the limb): the inner side squeezed
against the wall otherwise folds over itself.

Along the normal the least step from row to row is a hair (ORDER_STEP wall widths), but for
the skin of the joint itself, within LAYER_REACH widths of the plane at rest: there the skin
turns over from one side of the crease to the other, and the rows at that fold are layers of
skin with a thickness, LAYER_STEP widths apart.
"""
from __future__ import annotations

import numpy as np

from .pressure import PRESSURE_ACROSS

ORDER_STEP = 1e-3  # the least step between rows put in order, along the normal and across the bend, in wall widths
# the least step along the plane's normal between the rows of the joint's own skin, within
# LAYER_REACH wall widths of the plane at rest, in wall widths (going over linearly to
# ORDER_STEP at LAYER_REACH).  At the fold of a twisted crease the rows on the wall turn over
# into the joint's rows, and with a hair of a step the fold's edge lay on its next row, at the
# same distance from the wall to a hundredth of a millimetre, so that a tenth of a millimetre of
# the slide crossed them: the elliptic bench limb bent 60-150 degrees about six axes and twisted
# +-30/60/90 (144 poses) crossed itself in 14 pairs over 5 poses, and in none with these.  The
# same step for every row of a side (some 30 on the bench limb at Resolution 2, 59 at
# Resolution 8) adds up past the room the wall leaves: 0.04 crossed the elliptic limb in 99
# pairs at 150 degrees, and 0.03 the limb of 64 points at Resolution 8 at 160.  Reaches of 4-6
# widths clear the 144 poses; 3 leaves 4 pairs, and 6 makes a bent joint follow a twist less
# evenly (the elliptic limb bent 120 degrees about a slant axis, turned a degree at a time:
# largest move 4.9 times the median, 4.3 with the hair's step alone, 4.6 with 4)
LAYER_STEP = 0.02
LAYER_REACH = 4.0
# the order across the bend takes in skin over this much more than a wall width from its wall
# (0 from ORDER_RAMP + 1 widths out, all of it from 1), and the rows the plane step has moved by
# up to ORDER_ONSET of a wall width hold the rows nearer the joint in order as far as it moved
# them (and their neighbours as much): ramps, so the skin moves continuously with the pose.
# Taken in at once, at a wall width, a vertex that the twist's spiral left far across the bend
# from the row beyond it was put in order in one step, and a row the plane step began to move
# put every row nearer the joint in order against it: on the bench limb bent 60 degrees and
# twisted 90, jumps of 67 mm at Resolution 8 and 15 mm at Resolution 2 in a step of a hundredth
# of a degree.  Over the elliptic bench limb bent 60-150 degrees about six axes and twisted
# +-30/60/90 (144 poses), a ramp of 0.1 / 0.25 / 0.5 / 1 width crossed itself in 18 / 20 / 24 /
# 33 pairs (20 taken in at once), every one leaving no jump over 1.2 mm (inputs.md's jumps
# table: that is the crease at 150 degrees, a motion that shrinks with the step); an onset of
# 0.025 / 0.05 / 0.1 width left jumps of 4.5 / 1.2 / 1.2 mm and 18 / 19 pairs at 0.05 / 0.1
ORDER_RAMP = 0.1
ORDER_ONSET = 0.05
# a row of skin is a strip of the sheet: the order across the bend may slide it across, but not
# turn it back along itself.  Where a row runs along e (a twisted crease's rows, where they turn
# round the sides of the limb), two neighbours moved by different amounts pass each other along
# the row, and the row folds within itself: the bench limb of 17 rings of 64 points at Resolution
# 2, bent 60 degrees and twisted 90, crossed itself in 16 pairs within one row after this step.
# Both ends of a segment that would turn back are moved less, so that it keeps ROW_KEEP of its
# length along itself, over ROW_PASSES passes (a vertex takes the less of its two segments'
# shares).  Over 9 limbs of 17-33 rings, 24-64 points and Resolution 2-8, round and elliptic,
# bent 30-150 degrees about four axes and twisted +-45/90 (1440 poses), the crossing pairs went
# from 1290 to 972, no limb's total rising (17 x 64 at Resolution 2: 144 -> 8); on a subset a keep
# of 0.1 / 0.3 / 0.6 left 565 / 565 / 638 pairs (652 before), 8 passes 636 / 630
ROW_KEEP = 0.3
ROW_PASSES = 3


class Order:
    """The Elbow's order step (a mixin of Elbow)."""

    @staticmethod
    def _order_steps(sig, rest, step, layer=0.0, reach=0.0):
        """The order each side keeps along the plane's normal, from its rest distances rest
        (R, M + 1) from the rest plane: the least step from row to row is `step`, or `layer`
        between rows that stood at the plane at rest, going over linearly to `step` where the
        nearer of the two stood `reach` from it, or the rest step where that is smaller (or
        the rows stood out of order at rest, as they may by a joint bent at rest), so the
        rest pose is already in order.  The side's rows are its
        parent side, its rows at the joint, then its child side; returns the end of the
        parent sequence (the rows at the joint close it) with its cumulative steps, the start
        of the child sequence (from the rows at the joint) with its steps summed to its far
        end, and the cumulative steps of the whole side, all for an unscaled armature."""
        pe = int(np.count_nonzero(sig >= 0))
        cs = len(sig) - int(np.count_nonzero(sig <= 0))

        def ramp(d):
            least = step
            if reach > 0.0:
                near = np.minimum(np.abs(d[:-1]), np.abs(d[1:]))
                least = step + (layer - step) * np.clip(1.0 - near * (1.0 / reach), 0.0, 1.0)
            return np.concatenate([np.zeros((1, d.shape[1])),
                                   np.cumsum(np.minimum(least, np.diff(d, axis=0)), axis=0)])
        kc = ramp(rest[cs:])
        return (pe, ramp(rest[:pe])), (cs, kc[-1] - kc), ramp(rest)

    def _order(self, X, f):
        """Each side's rows in order along the plane's normal, in place: along every line of
        the skin, a row nearer the joint is nearer the plane than the rows beyond it, by a
        small step (a fold of the inner side, squeezed against the wall, would otherwise
        cross itself); on the parent side and the child side the rows nearer the joint move,
        towards the plane, then across the joint the child side gives way.  The order is the
        rest's (see _order_steps), so the rest pose does not move."""
        for i, s in enumerate(f["sides"]):
            if not f["touched"][i]:
                continue  # out of contact: the joint's own rows as solved, which do not fold
            self._order_across(X, f, i)
            idx = f["moved"][i].nonzero()[0]
            if len(idx) and not self._order_rows(X, f, i, max(int(idx[0]) - 1, 0), int(idx[-1]) + 2):
                self._order_rows(X, f, i, 0, len(f["moved"][i]))

    @staticmethod
    def _order_across(X, f, i):
        """The skin at the wall, in order along the plane itself: along every line, each
        side's rows come nearer the joint across the bend (along e, the direction in the plane
        that points into the crease) as they come nearer the joint along the limb, so a line
        squeezed against the wall does not loop back over itself in the crease.  The rows in
        contact (the plane step moved them, or a neighbour) hold the rows nearer the joint to
        that order, and skin within a wall width of its wall (and part of the way up to
        ORDER_RAMP more) moves to it, along e (so its distance from the plane, and the order
        along the plane's normal, stay as they are)."""
        k = float(np.sqrt(f["across"][i] @ f["across"][i]))
        if k < 1e-9:
            return  # straight: no direction across the bend
        e = f["across"][i] * (-1.0 / k)
        # a joint has an inside of its bend, and a crease to order across, as far as it is bent:
        # the across direction's share of the pressure's weight, all in by ACROSS_ONSET degrees
        # (tangents._state).  Ordered in full at any bend, a joint bent 0.5-2 degrees and twisted
        # 40-90, whose lines spiral round it and so stand at different places across the bend
        # from row to row without any fold, crossed itself (a 28-ring limb at Resolution 1: 3-12
        # pairs; 5 of 200 random limbs bent 0-30 degrees and twisted up to 90, now none)
        bent = min(k / PRESSURE_ACROSS, 1.0)
        s = f["sides"][i]
        hit = f["hit"][i].nonzero()[0]
        if not len(hit):
            return
        (pe, _), (cs, _), _ = s.order
        whole = X[:, s.rows]
        sc = f["scale"][i]
        step = ORDER_STEP * s.width * sc
        En = np.array((e, f["n"][i]))
        # how far each row is in contact: its largest plane step, all in at ORDER_ONSET wall
        # widths, and its neighbours as much (a row beside the contact holds the order too)
        own = np.minimum(f["depth"][i] * (1.0 / ORDER_ONSET), 1.0)
        held = own.copy()
        np.maximum(held[1:], own[:-1], out=held[1:])
        np.maximum(held[:-1], own[1:], out=held[:-1])
        changed = False
        for a, b, flip in ((0, pe, False), (cs, len(s.sig), True)):
            if b - a < 2:
                continue
            Y = whole[:, a:b]
            qd = (En @ Y.reshape(3, -1)).reshape((2,) + Y.shape[1:])  # along e and along n
            t = s.sig[a:b] * (qd[1] - En[1] @ f["J"][i]) - s.wall[a:b] * sc  # how far past its wall
            # how far each vertex is taken into the order: 0 ORDER_RAMP + 1 wall widths short of
            # its wall, all of it from a wall width
            share = np.clip((t * (1.0 / (s.width * sc)) + 1.0) * (1.0 / ORDER_RAMP) + 1.0, 0.0, 1.0)
            if s.two is not None:
                # the rows at the joint, drawn to the plane from both sides, have no wall of
                # their own (theirs is where they stood at rest, so they always stand at it):
                # they are in the crease as far as the more pressed of their neighbours holds
                # them there, by the membrane's depth in the wall (0 a wall width short of it,
                # 1 at it).  Held to the order as if pressed, a joint bent 30 degrees and
                # twisted 180, whose lines spiral round it and so stand at different places
                # across the bend from row to row without any fold, had its joint row pulled
                # in to 83 % of its area.  (By the less pressed neighbour, as the membrane
                # slides them, the elliptic bench limb bent and twisted 90 degrees crossed
                # itself in 26 pairs over 144 poses, against 17 held as if pressed; by the more
                # pressed, in 20)
                tw = a + s.two[a:b].nonzero()[0]
                tw = tw[(tw > 0) & (tw < len(s.sig) - 1)]
                if len(tw):
                    nb = np.stack([tw - 1, tw + 1])  # (2, rows at the joint): their neighbours
                    tn = s.sig[nb] * (np.einsum("i,irkm->rkm", En[1], whole[:, nb]) - En[1] @ f["J"][i]) \
                        - s.wall[nb] * sc
                    share[tw - a] = np.clip(tn.max(axis=0) * (1.0 / (s.width * sc)) + 1.0, 0.0, 1.0)
            q = qd[0]
            # from the far end towards the joint: each vertex no further across the bend than
            # the rows beyond it hold it (by ORDER_STEP less a row), as far as it is in the
            # order; a row holds the rows nearer the joint where it stands once ordered, as far
            # as it is in contact (a row out of contact is lifted clear of the bound by `lift`)
            order = np.arange(b - a)[::-1] if flip else np.arange(b - a)
            qk = q + step * np.arange(b - a)[::-1 if flip else 1][:, None]
            hr = held[a:b]
            live = order[(share[order].max(axis=1) > 0.0) | (hr[order] > 0.0)]
            if not len(live):
                continue
            lift = float(np.ptp(q)) + s.width * sc
            move = np.zeros_like(q)
            bound = np.full(q.shape[1:], np.inf)
            for r in live:
                mv = share[r] * np.minimum(bound - qk[r], 0.0)
                move[r] = mv
                np.minimum(bound, qk[r] + mv + (1.0 - hr[r]) * lift, out=bound)
            if not move.any():
                continue
            move *= f["fade"][i] * bent
            _unturned(Y, e, move)
            Y += e[:, None, None] * move
            changed = True
        if changed and not isinstance(s.rows, slice):
            X[:, s.rows] = whole

    @staticmethod
    def _order_rows(X, f, i, lo, hi):
        """_order on side i's rows lo:hi.  Rows that are still a rigid copy of their rest keep
        their order among themselves, so the rows from one before the first moved row to one
        after the last are enough, unless the child side has to give way beyond them: then
        nothing is moved and False returned."""
        s = f["sides"][i]
        R = len(f["moved"][i])
        hi = min(hi, R)
        whole = X[:, s.rows]
        Y = whole[:, lo:hi]
        n, sc = f["n"][i], f["scale"][i]
        dist = (n @ Y.reshape(3, -1)).reshape(Y.shape[1:])
        (pe, kp), (cs, kc), kg = s.order
        want = dist.copy()
        a, b = lo, min(hi, pe)
        if b - a > 1:
            k = sc * kp[a:b]
            want[:b - lo] = np.maximum.accumulate(want[:b - lo] - k, axis=0) + k
        a, b = max(lo, cs), hi
        if b - a > 1:
            k = sc * kc[a - cs:b - cs]
            want[a - lo:] = np.minimum.accumulate((want[a - lo:] + k)[::-1], axis=0)[::-1] - k
        k = sc * kg[lo:hi]
        want = np.maximum.accumulate(want - k, axis=0) + k
        if hi < R and (n @ whole[:, hi] - sc * kg[hi] < want[-1] - k[-1]).any():
            return False
        move = want - dist
        move[np.abs(move) <= 1e-9 * s.width * sc] = 0.0  # rounding, not a fold
        if move.any():
            Y += n[:, None, None] * (f["fade"][i] * move)
            if not isinstance(s.rows, slice):
                X[:, s.rows] = whole
        return True


def _unturned(Y, e, move):
    """The moves `move` (rows, M + 1) along the unit e of the rows Y (3, rows, M + 1), closed
    rings (the last column the first again), scaled down in place where they would turn a
    segment of a row back on itself: a segment s whose ends move by m0 and m1 becomes
    s + e (m1 - m0), which keeps ROW_KEEP of its length along s while
    (e . s)(m1 - m0) >= -(1 - ROW_KEEP) |s|^2.  Where that fails, both ends' moves are scaled
    by the share that meets it, a vertex by the less of its two segments' shares."""
    Yc = Y[:, :, :-1]
    s = np.roll(Yc, -1, axis=2) - Yc  # (3, rows, M): each row's segment m -> m + 1
    ss = np.einsum("irm,irm->rm", s, s)
    es = np.einsum("i,irm->rm", e, s)
    m = move[:, :-1]
    for _ in range(ROW_PASSES):
        turn = es * (np.roll(m, -1, axis=1) - m)
        bad = turn < -(1.0 - ROW_KEEP) * ss
        if not bad.any():
            break
        share = np.ones_like(turn)
        share[bad] = (1.0 - ROW_KEEP) * ss[bad] / -turn[bad]
        m *= np.minimum(share, np.roll(share, 1, axis=1))
    move[:, -1] = move[:, 0]
