"""The Elbow's keep-out on hand-made skin around two bones, where every vertex's place is known.

Flesh cannot pass through bone: no skin comes nearer a bone of its joint than half its rest
clearance (BONE_CLEARANCE 0.5, the physical figure: the flesh between skin and bone squeezed
to half).  A vertex nearer than that is pushed out radially from the bone, exactly to that
distance; a push that carries skin past its side's wall is brought back onto the wall along
the wall's normal; skin at the joint itself is let go as the two bones close on it.  The
expectations are the geometry of each case, written here, not read from the module."""
from types import SimpleNamespace

import numpy as np
import pytest

from odeskin.core.elbow.keepout import KeepOut

N = np.array([0.0, 0.0, 1.0])  # the contact plane's normal
CLEAR = 0.15  # the skin's rest clearance from each bone, 150 mm
NEED = 0.5 * CLEAR  # the keep-out distance: half the rest clearance


def bones(bend_deg=0.0, scale=1.0):
    """One joint at the origin: the parent bone along +Y up to it, the child bone from it bent
    by bend_deg towards +Z (the angle between the bones' directions)."""
    b = np.radians(bend_deg)
    return scale * np.array([[[[0.0, -1.0, 0.0], [0.0, 0.0, 0.0]],
                              [[0.0, 0.0, 0.0], [0.0, np.cos(b), np.sin(b)]]]])


def side(sig, columns=5, scale=1.0, rows=None, two=None, bend_deg=0.0):
    """A side of len(sig) rows of `columns` vertices at CLEAR from the bones' axis (Y), the
    last column the first again; the f of its one joint."""
    sig = np.asarray(sig, float)
    R = len(sig)
    y = np.linspace(-0.5, 0.5, R)
    a = np.linspace(0.0, 2 * np.pi, columns)
    X = scale * np.array([CLEAR * np.cos(a)[None].repeat(R, 0), y[:, None].repeat(columns, 1),
                          CLEAR * np.sin(a)[None].repeat(R, 0)])
    X[:, :, -1] = X[:, :, 0]
    s = SimpleNamespace(rows=slice(0, R) if rows is None else rows, sig=sig[:, None],
                        two=two, wall=np.full((R, columns), 1.0), width=0.01,
                        clearance=np.array([CLEAR, CLEAR]), carrier=np.full(R, -1), groups=(),
                        own=np.zeros(R, bool))
    f = dict(sides=[s], bones=bones(bend_deg, scale), n=[N], J=[np.zeros(3)], scale=[scale],
             fade=[1.0], hit=[np.zeros(R, bool)], stretch=None)
    return X, f


class Joint(KeepOut):
    """The keep-out of a rig whose one joint's bones are bones 0 and 1."""
    _jbones = np.array([[0, 1]])


SIG = [1.0] * 5 + [-1.0] * 5  # parent rows 0-4 (y < 0), child rows 5-9 (y > 0)


def test_a_vertex_too_near_a_bone_goes_out_to_half_its_clearance_radially():
    X, f = side(SIG)
    P = X[:, 8, 1].copy()  # a child row's vertex, at y = 0.39
    r = np.hypot(P[0], P[2])
    X[[0, 2], 8, 1] *= 0.2 * CLEAR / r  # squeezed to 30 mm from the child bone
    want = X.copy()
    want[[0, 2], 8, 1] = P[[0, 2]] * NEED / r  # out to 75 mm, in the same direction
    s = f["sides"][0]
    moved = KeepOut._push(X, np.arange(10), s, 0, f["bones"], f)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-12)
    assert list(moved) == [8]


def test_a_faded_joint_pushes_part_of_the_way():
    X, f = side(SIG)
    X[[0, 2], 8, 1] *= 0.2
    f["fade"] = [0.5]
    KeepOut._push(X, np.arange(10), f["sides"][0], 0, f["bones"], f)
    # halfway from 30 mm to 75 mm
    assert np.hypot(X[0, 8, 1], X[2, 8, 1]) == pytest.approx(0.5 * (0.2 * CLEAR + NEED), abs=1e-12)


def test_skin_clear_of_the_bone_is_not_pushed():
    X, f = side(SIG)
    X[[0, 2], 8, 1] *= 0.51  # 76.5 mm: just clear of 75
    before = X.copy()
    moved = KeepOut._push(X, np.arange(10), f["sides"][0], 0, f["bones"], f)
    np.testing.assert_array_equal(X, before)
    assert len(moved) == 0


def test_the_keep_out_scales_with_the_armature():
    out = []
    for scale in (1.0, 5.0):
        X, f = side(SIG, scale=scale)
        X[[0, 2], 8, 1] *= 0.2
        X[[0, 2], 2, 3] *= 0.4
        KeepOut._push(X, np.arange(10), f["sides"][0], 0, f["bones"], f)
        out.append(X / scale)
    np.testing.assert_allclose(out[1], out[0], rtol=0, atol=1e-12)
    assert np.hypot(out[0][0, 2, 3], out[0][2, 2, 3]) == pytest.approx(NEED, abs=1e-12)


def test_a_push_past_the_sides_wall_comes_back_onto_the_wall_along_its_normal():
    X, f = side(SIG)
    s = f["sides"][0]
    s.wall[:] = 0.0  # the wall on the plane z = 0: the child side (sig -1) may not go below it
    X[:, 7, 1] = (0.01, X[1, 7, 1], -0.02)  # 22 mm from the bone, 20 mm past the wall
    y = X[1, 7, 1]
    KeepOut._push(X, np.arange(10), s, 0, f["bones"], f)
    k = NEED / np.hypot(0.01, 0.02)  # pushed out radially ...
    np.testing.assert_allclose(X[:, 7, 1], (0.01 * k, y, 0.0), rtol=0, atol=1e-12)  # ... then back up onto z = 0


@pytest.mark.parametrize("bend, kept", [(60.0, 1.0), (120.0, 0.5), (150.0, 0.0)])
def test_the_skin_at_the_joint_is_let_go_as_the_bones_close_on_it(bend, kept):
    # a row at the joint (sig 0, held on the plane from both sides, no wall of its own)
    two = np.zeros(10, bool)
    two[5] = True
    X, f = side(SIG, two=two, bend_deg=bend)
    s = f["sides"][0]
    s.sig[5] = 1.0
    X[:, 5, 1] = (0.02, 0.0, 0.0)  # 20 mm from both bones, at the joint
    KeepOut._push(X, np.array([5]), s, 0, f["bones"], f)
    # pushed by the share the bones leave it: all of it up to 115 degrees between the bones,
    # none from 125, half at 120
    assert X[0, 5, 1] == pytest.approx(0.02 + kept * (NEED - 0.02), abs=1e-12)


def test_rows_not_in_one_run_are_pushed_where_they_are():
    X, f = side(SIG)
    X[[0, 2], 8, 1] *= 0.2
    X[[0, 2], 6, 2] *= 0.3
    want = X.copy()
    KeepOut._push(want, np.arange(10), f["sides"][0], 0, f["bones"], f)
    got = X.copy()
    moved = KeepOut._push(got, np.array([6, 8]), f["sides"][0], 0, f["bones"], f)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert list(moved) == [6, 8]


def test_the_step_pushes_a_side_off_both_bones_and_names_the_rows_it_moved():
    X, f = side(SIG)
    X[[0, 2], 2, 1] *= 0.2  # near the parent bone
    X[[0, 2], 8, 3] *= 0.3  # near the child bone
    s = f["sides"][0]
    s.own[4] = True  # the joint's own patch
    f["hit"][0][3] = True  # the plane step moved row 3
    Joint()._keep_out(X, None, f)
    assert np.hypot(X[0, 2, 1], X[2, 2, 1]) == pytest.approx(NEED, abs=1e-12)
    assert np.hypot(X[0, 8, 3], X[2, 8, 3]) == pytest.approx(NEED, abs=1e-12)
    assert list(np.flatnonzero(f["moved"][0])) == [2, 3, 4, 8]
    assert f["touched"] == [True]


def test_a_side_the_step_did_not_move_is_not_touched():
    X, f = side(SIG)
    Joint()._keep_out(X, None, f)
    assert f["touched"] == [False]
    assert not f["moved"][0].any()


def test_the_step_pushes_the_rows_of_a_side_not_in_one_run_in_place():
    X, f = side(SIG)
    X[[0, 2], 8, 1] *= 0.2
    where = np.arange(10) * 2
    big = np.full((3, 20, 5), 7.0)
    big[:, where] = X
    _, g = side(SIG, rows=where)
    Joint()._keep_out(X, None, f)
    Joint()._keep_out(big, None, g)
    np.testing.assert_allclose(big[:, where], X, rtol=0, atol=1e-15)
    assert np.all(big[:, 1::2] == 7.0)


def two_sides():
    """Two joints' sides over the same ten rows (a thigh's twist joint and the knee)."""
    X, f = side(SIG)
    _, g = side(SIG)
    for k in ("sides", "n", "J", "scale", "fade", "hit"):
        f[k] = f[k] + g[k]
    f["bones"] = np.concatenate([f["bones"], g["bones"]])
    return X, f


class TwoJoints(KeepOut):
    _jbones = np.array([[0, 1], [1, 2]])


def test_skin_a_push_carried_past_another_joints_wall_is_brought_back_onto_it():
    X, f = two_sides()
    f["sides"][1].wall[7, 1] = 0.0  # the second joint's wall on z = 0 at one vertex of row 7
    f["hit"][1][7] = True  # in contact there
    X[2, 7, 1] = -0.1  # 100 mm past it (child side), but clear of both bones
    want = X.copy()
    want[2, 7, 1] = 0.0
    TwoJoints()._keep_out(X, None, f)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)
    # the rows at the joint have no wall of their own
    X, f = two_sides()
    f["sides"][1].wall[7, 1] = 0.0
    f["sides"][1].two = np.arange(10) == 7
    f["hit"][1][7] = True
    X[2, 7, 1] = -0.1
    before = X.copy()
    TwoJoints()._keep_out(X, None, f)
    np.testing.assert_array_equal(X, before)


def rigid_parent_side(bend_deg):
    """SIG's side with the parent side's rows (0-4) rigid copies of their rest on bone 0
    (carrier 0, unmoved by the plane), their rest centres on the bone's axis and radius CLEAR;
    the child bone bent by bend_deg, so that folded back it comes within reach of them."""
    X, f = side(SIG, bend_deg=bend_deg)
    s = f["sides"][0]
    s.carrier = np.array([0] * 5 + [-1] * 5)
    rows = np.arange(5)
    c0 = np.array([np.zeros(5), X[1, :5, 0], np.zeros(5)])
    s.groups = ((0, rows, c0, np.full(5, CLEAR)),)
    f["stretch"] = np.ones(2)
    Mrel = np.repeat(np.eye(4)[None], 2, axis=0)  # bone 0 at rest: its rows are where they were
    return X, f, Mrel


def test_rigid_rows_of_one_bone_that_the_other_bone_folds_onto_are_pushed_off_it():
    X, f, Mrel = rigid_parent_side(180.0)
    f["bones"][0, 1] = [[0.0, 0.0, 0.1], [0.0, -1.0, 0.1]]  # folded back along the parent's rows, 100 mm up
    Joint()._keep_out(X, Mrel, f)
    b = f["bones"][0, 1]
    for r in range(5):
        dist = [np.linalg.norm(np.cross(X[:, r, m] - b[0], b[1] - b[0])) / np.linalg.norm(b[1] - b[0])
                for m in range(4)]
        # nowhere nearer the child bone than the keep-out distance
        assert min(dist) >= NEED - 1e-9
    assert f["moved"][0][:5].any()  # it had rows to push


def test_rigid_rows_of_one_bone_clear_of_the_other_bone_are_left_alone():
    X, f, Mrel = rigid_parent_side(60.0)
    before = X.copy()
    Joint()._keep_out(X, Mrel, f)
    np.testing.assert_array_equal(X[:, :5], before[:, :5])


SHIFT = np.array([0.3, -0.2, 0.5])


def moved_and_short(X, f, length=0.6):
    """The same skin and joint SHIFT away, with bones `length` long (the skin's rows, 0.5 either
    side of the joint, still along them)."""
    X = X + SHIFT[:, None, None]
    b = f["bones"].copy()  # each bone shortened towards the joint
    b[0, 0, 0] = b[0, 0, 1] - (b[0, 0, 1] - b[0, 0, 0]) * length
    b[0, 1, 1] = b[0, 1, 0] + (b[0, 1, 1] - b[0, 1, 0]) * length
    f = dict(f, bones=b + SHIFT, J=[j + SHIFT for j in f["J"]])
    return X, f


def test_the_keep_out_is_the_same_wherever_the_limb_stands_and_however_long_its_bones_are():
    X, f = side(SIG)
    X[[0, 2], 8, 1] *= 0.2  # near the child bone
    X[[0, 2], 2, 3] *= 0.4  # near the parent bone
    X[:, 7, 2] = (0.0, X[1, 7, 2], 0.01)  # 10 mm from the child bone, straight above it
    Y, g = moved_and_short(X.copy(), f)
    Joint()._keep_out(X, None, f)
    Joint()._keep_out(Y, None, g)
    np.testing.assert_allclose(Y - SHIFT[:, None, None], X, rtol=0, atol=1e-12)
    assert np.hypot(X[0, 8, 1], X[2, 8, 1]) == pytest.approx(NEED, abs=1e-12)


def test_rigid_rows_the_other_bone_folds_onto_are_pushed_off_it_wherever_the_limb_stands():
    X, f, Mrel = rigid_parent_side(180.0)
    f["bones"][0, 1] = [[0.0, 0.0, 0.1], [0.0, -1.0, 0.1]]
    Y, g = moved_and_short(X.copy(), f, length=1.0)
    s = SimpleNamespace(**vars(f["sides"][0]))
    g["sides"] = [s]
    b, rows, c0, rho = s.groups[0]
    s.groups = ((b, rows, c0 + SHIFT[:, None], rho),)
    M2 = Mrel.copy()  # bone 0 at rest in the shifted world too: its motion is the identity
    Joint()._keep_out(X, Mrel, f)
    Joint()._keep_out(Y, M2, g)
    np.testing.assert_allclose(Y - SHIFT[:, None, None], X, rtol=0, atol=1e-12)
    assert f["moved"][0][:5].any()


def test_a_side_with_rows_at_the_joint_still_brings_its_other_skin_back_onto_its_wall():
    X, f = two_sides()
    s = f["sides"][1]
    s.wall[7, 1] = 0.0
    s.two = np.arange(10) == 5  # a row at the joint, which has no wall of its own
    f["hit"][1][7] = True
    X[2, 7, 1] = -0.1  # 100 mm past its wall, clear of both bones
    X[2, 5, 1] = -0.1  # and the joint's row as far: it stays
    want = X.copy()
    want[2, 7, 1] = 0.0
    TwoJoints()._keep_out(X, None, f)
    np.testing.assert_allclose(X, want, rtol=0, atol=1e-15)


def test_skin_squeezed_between_two_bones_goes_out_between_them_to_clear_both():
    # bones 45 degrees apart (bent 135): a vertex on the bisector of the angle between them,
    # 100 mm from the joint, is 38 mm from each bone's axis.  Clear of both it is 75 mm from
    # each: on the bisector, 75 / sin(22.5 degrees) = 196 mm from the joint, in one push
    X, f = side(SIG, bend_deg=135.0)
    b = np.radians(135.0)
    bisector = np.array([0.0, -1.0, 0.0]) + np.array([0.0, np.cos(b), np.sin(b)])
    bisector /= np.linalg.norm(bisector)
    X[:, 4, 1] = 0.1 * bisector
    KeepOut._push(X, np.arange(10), f["sides"][0], 0, f["bones"], f)
    np.testing.assert_allclose(X[:, 4, 1], NEED / np.sin(np.radians(22.5)) * bisector, rtol=0, atol=1e-12)


def test_skin_pushed_off_one_bone_onto_the_others_axis_moves_with_the_skin():
    # bones 30 degrees apart (bent 150).  P lies on the child bone's axis, 75 mm (the keep-out
    # distance) from the parent's; the vertex is 65 mm straight below it, 10 mm from the
    # parent's axis, so a push off the parent alone puts it on the child's axis, where no
    # direction is radial.  However the vertex stands within a micrometre of there, the step
    # puts it in the same place, clear of both bones
    u = np.array([0.0, np.cos(np.radians(150.0)), np.sin(np.radians(150.0))])
    P = 0.15 * u
    x = P - np.array([0.0, 0.0, NEED - 0.01])
    got = []
    for dx in ([0, 0, 0], [1e-6, 0, 0], [0, 1e-6, 0], [0, 0, 1e-6], [-1e-6, 0, 0], [0, 0, -1e-6]):
        X, f = side(SIG, bend_deg=150.0)
        X[:, 4, 1] = x + np.array(dx, float)
        f["hit"][0][4] = True
        Joint()._keep_out(X, None, f)
        got.append(X[:, 4, 1].copy())
        b = f["bones"][0]
        for k in range(2):
            a, d = b[k, 0], b[k, 1] - b[k, 0]
            t = np.clip((got[-1] - a) @ d / (d @ d), 0.0, 1.0)
            assert np.linalg.norm(got[-1] - a - t * d) >= NEED - 1e-4  # clear of both bones
    spread = max(np.linalg.norm(g - got[0]) for g in got)
    assert spread < 1e-4  # 100 times the move of the skin at most, not a jump


def test_skin_clear_of_one_bone_pushed_off_the_other_towards_it_goes_out_between_them():
    # bones 45 degrees apart (bent 135).  The vertex is 80 mm from the parent's axis (clear of
    # its 75) and 30 mm from the child's: pushed off the child alone it would go 45 mm towards
    # the parent, into its keep-out.  Clear of both, it ends where both are 75 mm away: on the
    # bisector, 75 / sin(22.5 degrees) from the joint
    X, f = side(SIG, bend_deg=135.0)
    z = 0.08
    y = -z - 0.03 * np.sqrt(2.0)  # 30 mm from the child's axis, which runs along (0, -1, 1) / sqrt 2
    X[:, 4, 1] = (0.0, y, z)
    KeepOut._push(X, np.arange(10), f["sides"][0], 0, f["bones"], f)
    b = np.radians(135.0)
    bisector = np.array([0.0, -1.0, 0.0]) + np.array([0.0, np.cos(b), np.sin(b)])
    bisector /= np.linalg.norm(bisector)
    np.testing.assert_allclose(X[:, 4, 1], NEED / np.sin(np.radians(22.5)) * bisector, rtol=0, atol=1e-12)
