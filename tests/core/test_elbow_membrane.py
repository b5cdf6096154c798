"""The Elbow's membrane step on a hand-made sheet pressed on its wall, where every vertex's
slide is known: the pressed skin slides in the wall's plane towards the mean of its four
neighbours (a damped Jacobi step of a membrane's in-plane tension, rate MEMBRANE_RATE), each
vertex by its depth in the wall (0 a wall width short of it, 1 at it), the side's end rows
held.  A vertex that stood within a wall width of the plane at rest (its wall lies past the
plane) and that is held more than a width out of that wall between two pressed vertices lies
in their sheet: it slides as far as the less pressed of them, over a ramp of HELD_RAMP wall
widths.  The expectations are written from that rule, not read back from the module."""
import numpy as np
import pytest

from odeskin.core.elbow import membrane
from odeskin.core.elbow.membrane import Membrane
from odeskin.core.elbow.wall import _Side

WIDTH = 0.01  # the wall's width, 10 mm
RATE = 0.5  # each step moves a vertex half-way to its neighbours' mean (MEMBRANE_RATE)
RAMP = 0.25  # the held vertex's ramp, in wall widths (HELD_RAMP)
R, M = 5, 6  # rows along the limb, points round a ring


def sheet(held_t=None, relaxed=True):
    """A side of R rows of M points (and the closing copy) pressed flat on the wall z = 0, its
    points scattered in the wall's plane; with held_t, vertex (2, 1) stood within a wall width
    of the plane at rest (its wall, 2 mm, lies past the plane; with relaxed False it does not)
    and is held held_t wall widths out of it."""
    rng = np.random.default_rng(3)
    X = np.zeros((3, R, M + 1))
    X[0, :, :M] = np.arange(M)[None, :] * 0.02 + rng.normal(0.0, 0.004, (R, M))
    X[1, :, :M] = np.arange(R)[:, None] * 0.02 + rng.normal(0.0, 0.004, (R, M))
    wall = np.zeros((R, M + 1))
    if held_t is not None:
        wall[2, :] = 0.002 if relaxed else 0.0
        X[2, 2, 1] = wall[2, 1] + held_t * WIDTH  # the parent side (sig +1): t = (z - wall) / width
    X[:, :, M] = X[:, :, 0]
    s = _Side(slice(0, R), np.ones((R, 1)), None, wall, WIDTH, np.array([1e-6, 1e-6]))
    far = np.array([[[50.0, 0.0, 0.0], [50.0, 0.0, 1.0]], [[50.0, 0.0, 1.0], [50.0, 0.0, 2.0]]])
    f = dict(sides=[s], touched=[True], n=[np.array([0.0, 0.0, 1.0])], scale=[1.0], J=[np.zeros(3)],
             fade=[1.0], bones=[far], twist=[0.0])
    return X, f


def one_step(monkeypatch, X, f):
    monkeypatch.setattr(membrane, "MEMBRANE_STEPS", 1)
    before = X.copy()
    Membrane._slide(X, f, [slice(0, R)])
    return before


def pull(X, r, c):
    """The in-plane pull on vertex (r, c): its four neighbours' mean less itself."""
    nb = X[:2, r, [(c - 1) % M, (c + 1) % M]].sum(axis=1) + X[:2, r - 1, c] + X[:2, r + 1, c]
    return 0.25 * nb - X[:2, r, c]


def test_the_pressed_sheet_slides_towards_its_neighbours_mean_in_the_walls_plane(monkeypatch):
    X, f = sheet()
    before = one_step(monkeypatch, X, f)
    for r in (1, 2, 3):
        for c in range(M):
            np.testing.assert_allclose(X[:2, r, c], before[:2, r, c] + RATE * pull(before, r, c), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(X[2], before[2])  # along the wall's normal nothing moves
    np.testing.assert_array_equal(X[:, [0, R - 1]], before[:, [0, R - 1]])  # the end rows hold
    np.testing.assert_array_equal(X[:, :, M], X[:, :, 0])


@pytest.mark.parametrize("t", [-1.05, -1.1, -1.2, -1.5])
def test_a_vertex_held_out_of_its_wall_between_pressed_ones_slides_with_them(monkeypatch, t):
    X, f = sheet(held_t=t)
    before = one_step(monkeypatch, X, f)
    share = min(max((-1.0 - t) / RAMP, 0.0), 1.0)  # its neighbours along the line are at the wall
    np.testing.assert_allclose(X[:2, 2, 1], before[:2, 2, 1] + share * RATE * pull(before, 2, 1),
                               rtol=0, atol=1e-15)
    assert X[2, 2, 1] == before[2, 2, 1]


def test_a_held_vertex_slides_as_far_as_the_less_pressed_of_its_neighbours(monkeypatch):
    X, f = sheet(held_t=-1.5)  # all in: it would slide as far as a pressed vertex
    X[2, 3, 1] = -0.5 * WIDTH  # its neighbour beyond, half a width short of its wall: depth 0.5
    before = one_step(monkeypatch, X, f)
    np.testing.assert_allclose(X[:2, 2, 1], before[:2, 2, 1] + 0.5 * RATE * pull(before, 2, 1),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[:2, 3, 1], before[:2, 3, 1] + 0.5 * RATE * pull(before, 3, 1),
                               rtol=0, atol=1e-15)


def test_a_row_at_the_joint_slides_as_far_as_the_less_pressed_of_its_neighbours(monkeypatch):
    """A row at the joint is drawn to the plane from both sides and lies between the two
    sides' pressed sheets: it slides as far as the less pressed of its neighbours along the
    line (on its own it would overtake the rows stacked beside it)."""
    X, f = sheet()
    f["sides"][0].two = np.arange(R) == 2
    X[2, 3, 1] = -0.5 * WIDTH  # the row beyond it: half a width short of its wall, depth 0.5
    X[2, 0, 1] = -2.0 * WIDTH  # and the end row, out of contact (the end rows hold anyway)
    before = one_step(monkeypatch, X, f)
    np.testing.assert_allclose(X[:2, 2, 1], before[:2, 2, 1] + 0.5 * RATE * pull(before, 2, 1),
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(X[:2, 2, 3], before[:2, 2, 3] + RATE * pull(before, 2, 3),
                               rtol=0, atol=1e-15)  # where both neighbours are at the wall


def test_a_vertex_out_of_its_wall_that_stood_clear_of_the_plane_at_rest_does_not_slide(monkeypatch):
    X, f = sheet(held_t=-1.5, relaxed=False)  # its wall is the plane's side: it is simply clear
    before = one_step(monkeypatch, X, f)
    np.testing.assert_array_equal(X[:, 2, 1], before[:, 2, 1])
