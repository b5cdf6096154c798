"""The Elbow's order step on hand-made sides, where every row's place is known.

The order is a rule about the skin squeezed into a crease: along every line of the skin, a
row's distance from the contact plane steps from row to row by at least a least step (or by
its rest step, where that is smaller), and along the plane itself each side's rows come
nearer the joint across the bend as they come nearer the joint along the limb.  Where a row
is out of that order, the rows nearer the joint give way (on each side, and across the
joint the child side).  These tests build one side of rows stacked along a limb by hand, put
a row out of order, and check where it went; the expectations are written from the rule, not
read back from the module."""
from types import SimpleNamespace

import numpy as np
import pytest

from odeskin.core.elbow.order import Order

N = np.array([0.0, 0.0, 1.0])  # the contact plane's normal
E = np.array([1.0, 0.0, 0.0])  # the direction in the plane across the bend
WIDTH = 0.01  # the wall's width, 10 mm
REST_STEP = 0.02  # rest rows 20 mm apart along the plane's normal
LEAST = 1e-3 * WIDTH  # ORDER_STEP wall widths: the least step, 10 um


def side(sig, scale=1.0, columns=5, rows=None, layer=0.0, reach=0.0):
    """A side of len(sig) rows of `columns` vertices (the last the first again, as the
    Elbow's rings are wrapped), its rest rows REST_STEP apart along N, and the f of one joint
    at armature scale `scale`.  sig: +1 parent side, 0 at the joint, -1 child side."""
    sig = np.asarray(sig, float)
    R = len(sig)
    rest = (np.arange(R) - R / 2.0)[:, None] * REST_STEP * np.ones(columns)
    s = SimpleNamespace(rows=slice(0, R) if rows is None else rows,
                        sig=np.where(sig == 0, 1.0, sig)[:, None], width=WIDTH,
                        wall=np.zeros((R, columns)), two=(sig == 0) if (sig == 0).any() else None)
    s.order = Order._order_steps(sig, rest, LEAST, layer, reach)
    X = np.zeros((3, R, columns))
    X[1] = np.linspace(0.0, 0.1, columns) * scale  # spread along the line's third direction
    X[2] = rest * scale
    f = dict(sides=[s], n=[N], J=[np.zeros(3)], scale=[scale], fade=[1.0], touched=[True],
             moved=[np.zeros(R, bool)], hit=[np.zeros(R, bool)], depth=[np.zeros(R)], across=[np.zeros(3)])
    return X, f


def press(f, rows, depth=1.0):
    """The plane step moved these rows of the side, each by `depth` wall widths at most."""
    f["hit"][0][rows] = True
    f["depth"][0][rows] = depth


def ordered_along_normal(z, tol=1e-12):
    """Every line's rows step up along the normal by at least the least step."""
    return bool(np.all(np.diff(z, axis=0) >= LEAST - tol))


SIG = [1, 1, 1, 1, 1, 1, -1, -1, -1, -1, -1, -1]  # parent rows 0-5, child rows 6-11


def test_the_rest_pose_is_already_in_order():
    for sig in (SIG, [1, 1, 1, 0, 0, -1, -1, -1]):
        X, f = side(sig)
        before = X.copy()
        assert Order._order_rows(X, f, 0, 0, len(sig))
        np.testing.assert_array_equal(X, before)


def test_a_parent_row_that_fell_behind_the_row_before_it_steps_past_it():
    X, f = side(SIG)
    X[2, 4] = X[2, 3] - 0.005  # row 4 fell 5 mm below row 3
    want = X.copy()
    want[2, 4] = X[2, 3] + LEAST  # it gives way: the least step past row 3; nothing else moves
    assert Order._order_rows(X, f, 0, 0, len(SIG))
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_rows_at_the_joints_fold_step_past_each_other_by_a_layer_of_skin():
    """Near the plane at rest (the joint's own skin, where it turns over into the crease) the
    least step is a layer's thickness, going over linearly to the hair's step at `reach` from
    the plane: row 5 stood 20 mm from it at rest, row 4 40 mm and row 1 100 mm."""
    layer, reach = 0.008, 0.05
    X, f = side(SIG, layer=layer, reach=reach)
    X[2, 5] = X[2, 4] - 0.005  # row 5 fell 5 mm below row 4: the pair's nearer row stood 20 mm out
    X[2, 1] = X[2, 0] - 0.005  # and row 1 below row 0, 100 mm out: past the reach
    want = X.copy()
    want[2, 5] = X[2, 4] + LEAST + (layer - LEAST) * (1.0 - 0.020 / reach)
    want[2, 1] = X[2, 0] + LEAST
    assert Order._order_rows(X, f, 0, 0, len(SIG))
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)
    # the rest pose is in order with the layers too (the rest steps, 20 mm, are the larger)
    X, f = side(SIG, layer=layer, reach=reach)
    before = X.copy()
    assert Order._order_rows(X, f, 0, 0, len(SIG))
    np.testing.assert_array_equal(X, before)


def test_a_child_row_that_overtook_the_row_beyond_it_falls_back_behind_it():
    X, f = side(SIG)
    X[2, 7] = X[2, 8] + 0.005  # the child's row 7 (nearer the joint) passed its row 8
    want = X.copy()
    # the child's row nearer the joint gives way, the row beyond it stays where it is
    want[2, 7] = X[2, 8] - LEAST
    assert Order._order_rows(X, f, 0, 0, len(SIG))
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_across_the_joint_the_child_side_gives_way():
    X, f = side(SIG)
    X[2, 5] = X[2, 7] + 0.003  # the parent's last row passed the child's first two
    want = X.copy()
    z5 = X[2, 5]
    want[2, 6] = z5 + LEAST  # the child's rows move on past it, the parent's row stays
    want[2, 7] = z5 + 2 * LEAST
    assert Order._order_rows(X, f, 0, 0, len(SIG))
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_the_rows_at_the_joint_follow_the_parent_side_up_to_the_child_side():
    # rows 0-1 parent, 2-3 at the joint (on both sides' sequences), 4-5 child
    X, f = side([1, 1, 0, 0, -1, -1])
    z = X[2]
    z[2] = z[4] - 0.005  # the first joint row 15 mm up (rest 20 mm below row 4)
    z[3] = z[1] + 0.002  # the second joint row fell 18 mm, behind the first
    z2, z4 = z[2].copy(), z[4].copy()
    want = X.copy()
    want[2, 3] = z2 + LEAST  # the later joint row gives way to the earlier one ...
    assert Order._order_rows(X, f, 0, 0, 6)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)
    # ... and a joint row pushed past the child side stops short of it
    X, f = side([1, 1, 0, 0, -1, -1])
    z = X[2]
    z[2] = z[4] + 0.010  # the first joint row 10 mm past the child's first row
    z[3] = z[1] + 0.002
    z4 = z[4].copy()
    assert Order._order_rows(X, f, 0, 0, 6)
    np.testing.assert_allclose(X[2, 2], z4 - 2 * LEAST, rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[2, 3], z4 - LEAST, rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[2, 4], z4, rtol=0, atol=1e-15)


@pytest.mark.parametrize("seed", range(6))
def test_any_tangle_of_rows_comes_out_in_order_moving_only_along_the_normal(seed):
    rng = np.random.default_rng(seed)
    sig = [1] * 4 + [0] * (seed % 3) + [-1] * 5
    X, f = side(sig)
    X[2] += rng.normal(0.0, 0.02, X[2].shape)
    X[2, :, -1] = X[2, :, 0]
    before = X.copy()
    assert Order._order_rows(X, f, 0, 0, len(sig))
    assert ordered_along_normal(X[2])
    np.testing.assert_array_equal(X[:2], before[:2])
    np.testing.assert_array_equal(X[2, :, -1], X[2, :, 0])  # the wrapped column too
    # the least motion's signature: a row already in order with every row before it and
    # every row after it keeps its place
    z0 = before[2]
    for r in range(len(sig)):
        keep = (np.all(z0[r] >= z0[:r] + LEAST * np.arange(r, 0, -1)[:, None] - 1e-12, axis=0)
                & np.all(z0[r + 1:] >= z0[r] + LEAST * np.arange(1, len(sig) - r)[:, None] - 1e-12, axis=0))
        np.testing.assert_array_equal(X[2, r][keep], z0[r][keep])


def test_a_scaled_armature_orders_the_scaled_skin_the_same_way():
    rng = np.random.default_rng(7)
    noise = rng.normal(0.0, 0.02, (12, 5))
    out = []
    for scale in (1.0, 3.0):
        X, f = side(SIG, scale=scale)
        X[2] += noise * scale
        assert not ordered_along_normal(X[2] / scale)  # it has work to do
        Order._order_rows(X, f, 0, 0, len(SIG))
        out.append(X / scale)
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-12)
    assert ordered_along_normal(out[0][2])


def test_rows_not_in_one_run_are_written_back_where_they_came_from():
    R = len(SIG)
    where = np.arange(R) * 2 + 1  # the side's rows are every other row of the skin
    Xs, fs = side(SIG)
    Xs[2, 4] = Xs[2, 3] - 0.005
    X = np.full((3, 2 * R + 1, 5), 7.0)  # the other rows, which the order must not touch
    X[:, where] = Xs
    _, f = side(SIG, rows=where)
    Order._order_rows(Xs, fs, 0, 0, R)
    Order._order_rows(X, f, 0, 0, R)
    np.testing.assert_array_equal(X[:, where], Xs)
    others = np.setdiff1d(np.arange(2 * R + 1), where)
    assert np.all(X[:, others] == 7.0)


def test_the_order_moves_the_rows_a_push_moved_against_their_unmoved_neighbours():
    X, f = side(SIG)
    X[2, 3] = X[2, 2] - 0.005  # a push moved row 3 behind row 2, which it did not move
    f["moved"][0][3] = True
    want = X.copy()
    want[2, 3] = X[2, 2] + LEAST
    Order()._order(X, f)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)
    X, f = side(SIG)
    X[2, 3] = X[2, 4] + 0.005  # ... or past row 4
    f["moved"][0][3] = True
    Order()._order(X, f)
    assert ordered_along_normal(X[2])


def test_a_row_beyond_the_moved_ones_out_of_order_has_the_whole_side_ordered():
    X, f = side(SIG)
    f["moved"][0][2:4] = True  # the push moved rows 2-3
    X[2, 3] = X[2, 2] + 0.001
    X[2, 5] = X[2, 3] - 0.002  # and row 5, which it did not move, is behind row 3
    Order()._order(X, f)
    assert ordered_along_normal(X[2])


def test_a_side_out_of_contact_is_left_as_solved():
    X, f = side(SIG)
    X[2, 4] = X[2, 3] - 0.005
    f["moved"][0][4] = True
    f["touched"][0] = False
    before = X.copy()
    Order()._order(X, f)
    np.testing.assert_array_equal(X, before)


# along the plane: the rows squeezed against the wall, nearer the joint across the bend as
# they come nearer it along the limb

SIG10 = [1] * 5 + [-1] * 5  # parent rows 0-4, child rows 5-9


def squeezed(scale=1.0, rows=None):
    """The side of SIG10 with every vertex on its wall (the plane, wall 0), the rows in order
    across the bend: along E, the parent's rows 50, 40, .. 10 mm towards the joint and the
    child's 10, 20, .. 50 mm away from it."""
    X, f = side(SIG10, scale=scale, rows=rows)
    X[2] = 0.0
    X[0] = np.concatenate([np.arange(5, 0, -1), np.arange(1, 6)])[:, None] * 0.01 * scale
    f["across"] = [-0.7 * E]  # the across direction's share k = 0.7, pointing out of the crease
    return X, f


def assert_put_in_order_across(X, f, row, beyond):
    """The order across the bend moves row `row` alone, to the least step short of row
    `beyond` (further from the joint), and nothing else."""
    want = X.copy()
    want[0, row] = X[0, beyond] - LEAST
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_rows_in_order_across_the_bend_do_not_move():
    X, f = squeezed()
    press(f, np.s_[:])
    before = X.copy()
    Order._order_across(X, f, 0)
    np.testing.assert_array_equal(X, before)


def test_a_parent_row_that_came_back_across_the_bend_is_put_in_order():
    X, f = squeezed()
    X[0, 3] = X[0, 2] + 0.005  # row 3 came back 5 mm past row 2 (nearer the joint, it should be short of it)
    press(f, np.s_[2:4])
    assert_put_in_order_across(X, f, 3, 2)


def test_a_child_row_that_came_back_across_the_bend_is_put_in_order():
    X, f = squeezed()
    X[0, 6] = X[0, 7] + 0.005  # the child's row 6 passed row 7 beyond it
    press(f, np.s_[6:8])
    assert_put_in_order_across(X, f, 6, 7)  # the row nearer the joint gives way


def test_skin_clear_of_its_wall_is_not_put_in_order_across_the_bend():
    X, f = squeezed()
    X[0, 3] = X[0, 2] + 0.005
    press(f, np.s_[2:4])
    X[2, 3] = -1.5 * WIDTH  # row 3 a wall width and a half short of its wall (the plane)
    before = X.copy()
    Order._order_across(X, f, 0)
    np.testing.assert_array_equal(X, before)
    X[2, 3] = -0.5 * WIDTH  # half a width: it is put in order
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X[0, 3], X[0, 2] - LEAST, rtol=0, atol=1e-15)


def test_a_row_out_of_contact_holds_no_order_across_the_bend():
    # the parent side: rows 2-4 came back across the bend, each 5 mm past the row beyond it,
    # and the plane moved only row 3, so rows 2-4 are in contact (row 3 and its neighbours)
    # and row 1 is not: row 2 stays where it is, and rows 3 and 4 come back short of it
    X, f = squeezed()
    X[0, 2] = X[0, 1] + 0.005
    X[0, 3] = X[0, 2] + 0.005
    X[0, 4] = X[0, 3] + 0.005
    press(f, np.s_[3])
    want = X.copy()
    want[0, 3] = X[0, 2] - LEAST
    want[0, 4] = X[0, 2] - 2 * LEAST
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)
    # the child side: rows 7-5 came back past the row beyond each, the plane moved only row 6
    X, f = squeezed()
    X[0, 7] = X[0, 8] + 0.005
    X[0, 6] = X[0, 7] + 0.005
    X[0, 5] = X[0, 6] + 0.005
    press(f, np.s_[6])
    want = X.copy()
    want[0, 6] = X[0, 7] - LEAST
    want[0, 5] = X[0, 7] - 2 * LEAST
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_a_row_comes_into_contact_as_the_plane_moves_it_and_holds_the_order_as_far_as_it_is_in():
    # row 2 of the parent side, 5 mm further across the bend than row 3 nearer the joint: row 3
    # is in order against it.  Pressed by nothing, row 2 holds nothing; moved by ORDER_ONSET
    # (a twentieth of a wall width) or more, it holds row 3 all the way; between, the deeper
    # the further, and no small step of the depth moves it far (a ramp, not a switch)
    depths = np.linspace(0.0, 0.06, 61)
    got = []
    for depth in depths:
        X, f = squeezed()
        X[0, 3] = X[0, 2] + 0.005
        f["depth"][0][2] = depth
        f["hit"][0][2] = depth > 0
        f["hit"][0][3] = True  # row 3 itself pressed a hair (it is on its wall)
        f["depth"][0][3] = 1e-9
        before = X[0, 3].copy()
        Order._order_across(X, f, 0)
        got.append(float((before - X[0, 3]).mean()))
    full = 0.005 + LEAST
    assert got[0] == pytest.approx(0.0, abs=1e-9)
    assert all(g == pytest.approx(full, abs=1e-12) for g in got[50:])  # from 0.05 on
    assert all(b >= a - 1e-15 for a, b in zip(got, got[1:]))  # the deeper, the further
    assert max(np.diff(got)) < 0.3 * full  # a thousandth of a wall width moves it less than a third


def test_skin_just_beyond_a_wall_width_from_its_wall_is_taken_into_the_order_part_of_the_way():
    # all of the way a wall width short of its wall, none 1.1 widths short (ORDER_RAMP), half
    # at 1.05, a quarter at 1.075
    for short, share in ((1.0, 1.0), (1.05, 0.5), (1.075, 0.25), (1.1, 0.0), (1.2, 0.0)):
        X, f = squeezed()
        X[0, 3] = X[0, 2] + 0.005
        press(f, np.s_[2:4])
        X[2, 3] = -short * WIDTH
        before = X[0, 3].copy()
        Order._order_across(X, f, 0)
        np.testing.assert_allclose(before - X[0, 3], share * (0.005 + LEAST), rtol=0, atol=1e-12)


def test_a_straight_joint_has_no_order_across_the_bend():
    X, f = squeezed()
    X[0, 3] = X[0, 2] + 0.005
    press(f, np.s_[:])
    f["across"] = [np.zeros(3)]
    before = X.copy()
    Order._order_across(X, f, 0)
    np.testing.assert_array_equal(X, before)


def test_the_order_across_the_bend_is_the_same_for_a_scaled_armature():
    out = []
    for scale in (1.0, 4.0):
        X, f = squeezed(scale)
        f["sides"][0].wall[:] = 0.5 * WIDTH  # the walls half a width past the plane
        X[2] = 0.5 * WIDTH * np.array(SIG10)[:, None] * scale  # every vertex on its wall
        X[0, 3] = X[0, 2] + 0.005 * scale
        X[0, 6] = X[0, 7] + 0.005 * scale
        X[2, 3] = (0.5 - 1.2) * WIDTH * scale  # parent side: 1.2 wall widths short of its wall, stays
        X[2, 6] = 0.0  # child side: half a width short of its wall, put in order
        press(f, np.s_[:])
        Order._order_across(X, f, 0)
        out.append(X / scale)
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-12)
    assert np.all(out[0][0, 3] > out[0][0, 2])  # left out of it
    assert np.all(out[0][0, 6] < out[0][0, 7])  # put in order


def test_rows_not_in_one_run_are_put_in_order_across_the_bend_where_they_are():
    where = np.arange(10) * 2
    Xs, fs = squeezed()
    Xs[0, 3] = Xs[0, 2] + 0.005
    Xs[0, 6] = Xs[0, 7] + 0.005
    press(fs, np.s_[:])
    X = np.full((3, 21, 5), 7.0)
    X[:, where] = Xs
    _, f = squeezed(rows=where)
    press(f, np.s_[:])
    Order._order_across(Xs, fs, 0)
    Order._order_across(X, f, 0)
    np.testing.assert_array_equal(X[:, where], Xs)
    assert np.all(X[:, 1::2] == 7.0)


def test_the_first_row_of_a_side_a_push_moved_is_ordered_against_the_next():
    X, f = side(SIG)
    X[2, 1] = X[2, 0] - 0.004  # the push moved row 0 past row 1 (row 1 now behind it)
    f["moved"][0][0] = True
    Order()._order(X, f)
    assert ordered_along_normal(X[2])
    np.testing.assert_array_equal(X[2, 0], side(SIG)[0][2, 0])  # row 0, the far one, stays


def test_a_row_just_short_of_the_least_step_beyond_the_moved_ones_still_orders_the_side():
    X, f = side(SIG)
    f["moved"][0][2:4] = True  # the window is rows 1-4; row 5 beyond it
    X[2, 5] = X[2, 4] + 0.5 * LEAST  # in order, but by less than the least step
    X[2, 1] = X[2, 0] - 0.003  # and row 1 behind row 0 (the whole side is ordered again)
    Order()._order(X, f)
    assert ordered_along_normal(X[2])


def test_the_rows_at_the_joint_follow_the_parent_side_when_a_push_moved_one_of_them():
    X, f = side([1, 1, 0, 0, -1, -1])
    z = X[2]
    z[2] = z[4] - 0.005
    z[3] = z[1] + 0.002  # the push moved joint row 3 behind joint row 2
    f["moved"][0][3] = True  # the window: rows 2-4, two of them the parent side's (at the joint)
    want = X.copy()
    want[2, 3] = z[2] + LEAST
    Order()._order(X, f)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_two_child_rows_in_a_window_order_as_the_child_side_does():
    X, f = side(SIG)
    X[2, 7] = X[2, 8] + 0.005
    want = X.copy()
    want[2, 7] = X[2, 8] - LEAST  # the row nearer the joint gives way, as on the whole side
    assert Order._order_rows(X, f, 0, 7, 9)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_across_the_bend_both_sides_are_put_in_order_when_the_plane_moved_rows_on_both():
    X, f = squeezed()
    X[0, 6] = X[0, 7] + 0.005  # a child row out of order; the parent side is in order
    press(f, np.s_[:])
    assert_put_in_order_across(X, f, 6, 7)


def test_across_the_bend_the_first_row_the_plane_moved_is_ordered_against_the_row_beyond():
    X, f = squeezed()
    X[0, 1] = X[0, 0] + 0.005  # row 1 came back past row 0
    press(f, np.s_[1])
    assert_put_in_order_across(X, f, 1, 0)


def test_skin_a_wall_width_from_its_wall_is_still_put_in_order_across_the_bend():
    X, f = squeezed()
    X[0, 3] = X[0, 2] + 0.005
    press(f, np.s_[2:4])
    X[2, 3] = -WIDTH  # exactly a wall width short of its wall
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X[0, 3], X[0, 2] - LEAST, rtol=0, atol=1e-15)


def test_a_row_at_the_joint_is_put_in_order_across_the_bend_as_far_as_a_neighbour_is_pressed():
    # rows 0-3 parent, 4 at the joint (its wall where it stood: it is always at it), 5-8 child
    sig = [1, 1, 1, 1, 0, -1, -1, -1, -1]
    out = {}
    for depth in (0.0, 0.5, 1.0, 1.5):  # its neighbours this many wall widths short of their walls
        X, f = side(sig)
        s = f["sides"][0]
        X[2] = 0.0
        s.wall[4] = 0.0  # the joint row's own wall: where it stands
        X[2, 3] = -depth * WIDTH  # parent neighbour (sig +1): short of its wall below it
        X[2, 5] = depth * WIDTH  # child neighbour (sig -1): short of its wall above it
        X[0] = np.array([5, 4, 3, 2, 3, 2, 3, 4, 5])[:, None] * 0.01  # the joint row 10 mm back past row 3
        f["across"] = [-0.7 * E]
        press(f, np.s_[:])
        x3 = X[0, 3].copy()
        Order._order_across(X, f, 0)
        out[depth] = X[0, 4] - (x3 - LEAST)  # how far short of its place in the order it is left
    np.testing.assert_allclose(out[0.0], 0.0, atol=1e-15)  # neighbours pressed: in order
    assert np.all((out[0.5] > 1e-4) & (out[0.5] < 0.01 - 1e-4))  # half pressed: part of the way
    np.testing.assert_allclose(out[1.0], 0.01 + LEAST, atol=1e-15)  # a width clear: left alone
    np.testing.assert_allclose(out[1.5], 0.01 + LEAST, atol=1e-15)

    # one neighbour pressed on its wall holds it in the crease
    X, f = side(sig)
    X[2] = 0.0
    X[2, 5] = 1.5 * WIDTH  # the child neighbour clear of its wall, the parent one on it
    X[0] = np.array([5, 4, 3, 2, 3, 2, 3, 4, 5])[:, None] * 0.01
    f["across"] = [-0.7 * E]
    press(f, np.s_[:])
    x3 = X[0, 3].copy()
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(X[0, 4], x3 - LEAST, atol=1e-15)


def test_a_joint_barely_bent_has_next_to_no_crease_to_order_across():
    # the across direction comes in with the bend: its length is the share of the pressure's
    # weight across the bend (0.4 all in, by 30 degrees); a tenth of that orders a tenth of the way
    moves = {}
    for k in (0.04, 0.2, 0.4, 0.8):
        X, f = squeezed()
        X[0, 3] = X[0, 2] + 0.005
        press(f, np.s_[2:4])
        f["across"] = [-k * E]
        x3 = X[0, 3].copy()
        Order._order_across(X, f, 0)
        moves[k] = x3 - X[0, 3]
    full = 0.005 + LEAST
    np.testing.assert_allclose(moves[0.04], 0.1 * full, atol=1e-12)
    np.testing.assert_allclose(moves[0.2], 0.5 * full, atol=1e-12)
    np.testing.assert_allclose(moves[0.4], full, atol=1e-12)
    np.testing.assert_allclose(moves[0.8], full, atol=1e-12)


def test_skin_on_the_ramp_beside_a_row_out_of_contact_is_still_taken_into_the_order():
    # the plane moved only row 2, so rows 1-3 are in contact and row 4 is not; row 4 came back
    # 5 mm past row 3 and stands 1.05 wall widths short of its wall: half way into the order,
    # held by row 3 though it holds nothing itself
    X, f = squeezed()
    X[0, 4] = X[0, 3] + 0.005
    press(f, np.s_[2])
    X[2, 4] = -1.05 * WIDTH
    before = X[0, 4].copy()
    Order._order_across(X, f, 0)
    np.testing.assert_allclose(before - X[0, 4], 0.5 * (0.005 + LEAST), rtol=0, atol=1e-12)


def _ring_along_e(M=16, radius=0.1, phase=0.0):
    """One row: a ring of M points in the plane of E and the third direction (the last the
    first again), from the angle `phase`, so that on its two sides the row runs along E."""
    a = phase + 2 * np.pi * np.arange(M + 1) / M
    Y = np.zeros((3, 1, M + 1))
    Y[0, 0] = radius * np.cos(a)
    Y[1, 0] = radius * np.sin(a)
    return Y


def _segments(Y):
    return np.diff(Y[:, 0], axis=1)  # (3, M): segment m -> m + 1, the last back to the first


@pytest.mark.parametrize("k, phase", [(4, 0.0), (12, 0.0), (0, np.pi / 2)])
def test_the_order_across_does_not_turn_a_row_back_on_itself(k, phase):
    """Where the row runs along E, one vertex asked to move across the bend by more than its
    segment's length would pass its neighbour and fold the row: at k = 4 the row runs along
    -E, so the move takes the vertex past the next one; at k = 12 along +E, past the one
    before.  Scaled down, every segment still points the way it did (the row has not turned
    back on itself), each move stays towards the joint (negative) and no larger than asked,
    and the vertex still moves."""
    from odeskin.core.elbow.order import _unturned
    Y = _ring_along_e(phase=phase)  # phase pi / 2: the ring's seam, vertex 0, where it runs along -E
    M = Y.shape[2] - 1
    move = np.zeros((1, M + 1))
    seg = np.linalg.norm(_segments(Y)[:, k])
    move[0, k] = -3.0 * seg
    if k == 0:
        move[0, M] = move[0, 0]  # the seam's vertex, twice
    asked = move.copy()
    _unturned(Y, E, move)
    after = Y + E[:, None, None] * move
    before_s, after_s = _segments(Y), _segments(after)
    assert np.all(np.einsum("im,im->m", before_s, after_s) > 0.0)
    assert np.all(move <= 0.0) and np.all(move >= asked)
    assert move[0, k] < -0.5 * seg  # held back, not cancelled
    assert move[0, M] == move[0, 0]  # the ring stays closed


def test_the_order_across_leaves_moves_that_turn_no_row_alone():
    """Moves that keep every segment pointing its way, a whole row moved as one or a vertex
    moved where the row runs across E, are left exactly as asked."""
    from odeskin.core.elbow.order import _unturned
    Y = _ring_along_e()
    M = Y.shape[2] - 1
    whole = np.full((1, M + 1), -0.5)  # the row moved as one: no segment changes
    asked = whole.copy()
    _unturned(Y, E, whole)
    assert np.array_equal(whole, asked)
    across = np.zeros((1, M + 1))
    across[0, 0] = across[0, M] = -0.05  # at a = 0 the row runs along the third direction
    asked = across.copy()
    _unturned(Y, E, across)
    assert np.array_equal(across, asked)
