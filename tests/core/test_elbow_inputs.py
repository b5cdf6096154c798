"""The Elbow over the whole space of inputs: every bend direction, every twist, every scale,
ring counts and sections nobody tuned on.  Expectations are physical (a twisted forearm keeps
its cross-sections; a limb's shape does not depend on the unit it is modelled in; skin does
not pass through itself), never read back from the module."""
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st

from odeskin.core import Rig, Evaluator, transforms as tf
from odeskin.core.elbow.thinning import FLESH_POISSON
from tests.kit import contact, limbs, metrics


def make_limb(n_rings=33, n_points=32, ellipse=1.0, phase=0.0, scale=1.0, bulge=0.3):
    """The bench limb (two 1 m bones, radius 150 mm, a muscle on each), its sections
    stretched to an ellipse of axis ratio `ellipse`, the rings' first point turned by `phase`
    radians about the bone, everything scaled by `scale`."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=n_rings, n_points=n_points, radius=0.15,
                                bulge=bulge)
    rings = rings.copy()
    ang = np.arctan2(rings[..., 1], rings[..., 0]) + phase
    r = np.hypot(rings[..., 0], rings[..., 1])
    # the same ellipse whatever the phase: the points move along it, the section does not
    k = np.sqrt(ellipse)
    rings[..., 0], rings[..., 1] = r * np.cos(ang) * k, r * np.sin(ang) / k
    m = m.copy()
    m[:, :3, 3] *= scale
    return rings * scale, h * scale, t * scale, m


def pose_of(m, h, bend_deg, axis_deg=0.0, twist_deg=0.0):
    """The child bone bent by bend_deg about an axis at axis_deg from X in the plane normal
    to the bone (through the joint), and twisted by twist_deg about its own axis."""
    a = np.radians(axis_deg)
    pose = limbs.bend_pose(m, h, [0.0, np.radians(bend_deg)], axis=(np.cos(a), np.sin(a), 0.0))
    T = np.eye(4)
    T[:3, :3] = tf.exp_rotation(np.array([0.0, np.radians(twist_deg), 0.0]))  # bone Y: its axis
    pose[1] = pose[1] @ T
    return pose


def similarity(scale=1.0):
    """An armature object's transform in the scene: turned, moved and scaled by `scale`."""
    G = np.eye(4)
    G[:3, :3] = tf.exp_rotation(np.array([0.3, -0.2, 0.5])) * scale
    G[:3, 3] = (0.4, -1.0, 2.0)
    return G


def elbow(rings, h, t, m, sub=2):
    return Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), sub)


@settings(max_examples=20, deadline=None)
@given(log_s=st.floats(-2.0, 2.0), axis=st.floats(0.0, 180.0), bend=st.floats(0.0, 160.0),
       twist=st.floats(-179.0, 179.0), ellipse=st.sampled_from([1.0, 1.8]))
# found exploring: the keep-out's passes off one bone and then the other pushed a vertex again
# for a rounding error at one scale and not at the other (0.76 mm apart at 1 m and at 10 m)
@example(log_s=1.0, axis=0.0, bend=131.0, twist=179.0, ellipse=1.0)
@example(log_s=2.0, axis=0.0, bend=140.0, twist=179.0, ellipse=1.0)
def test_a_scaled_limb_poses_to_the_same_skin_scaled(log_s, axis, bend, twist, ellipse):
    """A limb modelled in centimetres or in kilometres is the same limb: its posed skin is the
    metre limb's skin scaled, to 1e-6 of its size, from 1 cm to 100 m."""
    s = 10.0 ** log_s
    one = elbow(*make_limb(ellipse=ellipse))
    big = elbow(*make_limb(ellipse=ellipse, scale=s))
    m1, h1 = one.rig.rest_pose, one.rig.heads
    ms, hs = big.rig.rest_pose, big.rig.heads
    a = one.evaluate(pose_of(m1, h1, bend, axis, twist))
    b = big.evaluate(pose_of(ms, hs, bend, axis, twist))
    assert np.abs(b / s - a).max() <= 1e-6 * one.rig.size


@settings(max_examples=12, deadline=None)
@given(g=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3), axis=st.floats(0.0, 180.0),
       bend=st.floats(0.0, 150.0), twist=st.floats(-90.0, 90.0), ellipse=st.sampled_from([1.0, 1.8]))
@example(g=[0.7, -0.4, 0.2], axis=31.0, bend=120.0, twist=40.0, ellipse=1.8)
def test_a_limb_lying_any_way_at_rest_poses_to_the_same_skin_turned(g, axis, bend, twist, ellipse):
    """Where a limb lies in the scene at rest is no part of its shape: the limb modelled turned
    and moved by a rigid motion G (rings, bones and rest pose), posed by the same bend and
    twist, is the skin of the upright limb moved by G, to 1e-6 of its size (the contact's
    reach, its wall and the order along it are found in the limb's own frame, not along the
    scene's axes)."""
    rings, h, t, m = make_limb(ellipse=ellipse)
    one = elbow(rings, h, t, m)
    G = np.eye(4)
    G[:3, :3] = tf.exp_rotation(np.asarray(g, float))
    G[:3, 3] = (0.4, -1.0, 2.0)
    turned = elbow(tf.apply(G, rings), tf.apply(G, h), tf.apply(G, t), G @ m)
    pose = pose_of(m, h, bend, axis, twist)
    a = one.evaluate(pose)
    b = turned.evaluate(G @ pose)
    assert np.abs(tf.apply(G, a) - b).max() <= 1e-6 * one.rig.size


def test_a_single_precision_skin_is_single_precision_and_the_double_one_rounded():
    """The add-on evaluates in float32 (half the work for the mesh it writes): the skin comes
    back as float32, the double-precision skin rounded to float32's precision (1e-6 of the
    limb, a fraction of a millimetre), at a pose that presses the crease."""
    one = elbow(*make_limb(ellipse=1.8))
    single = Evaluator(one.rig, 2, dtype=np.float32)
    m, h = one.rig.rest_pose, one.rig.heads
    pose = pose_of(m, h, 120.0, 31.0, 40.0)
    a, b = one.evaluate(pose), single.evaluate(pose)
    assert b.dtype == np.float32
    assert np.abs(a - b).max() <= 1e-5 * one.rig.size


TWISTS = [0, 45, 90, 135, 170, 179, 180, 181, 190, 225, 270, 315, 359]


@pytest.mark.parametrize("bend, twist", [(0.0, tw) for tw in TWISTS]
                         + [(b, tw) for b in (30.0, 60.0) for tw in (-90, -45, 45, 90)]
                         + [(b, tw) for b in (30.0, 40.0) for tw in (170, 180, 190, 270)])
def test_a_twisted_joint_keeps_its_cross_sections(bend, twist):
    """Twisting the child about its own axis turns the skin along the joint, each section in
    its own plane, as a forearm does: no section loses more than a tenth of its area (a blend
    between two rings turned against each other would keep cos(twist / 2) of it: 4 % at 170
    degrees), at any twist of a straight joint, at a forearm's +-90 degrees bent, and at a
    half turn of a joint bent 30-40 degrees (whose lines spiral round the joint: the order
    across the bend once pulled its joint row in to 83 % of its area there)."""
    ev = elbow(*make_limb())
    rest = ev.evaluate(ev.rig.rest_pose)
    X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, bend, 0.0, twist))
    assert (metrics.ring_areas(X) / metrics.ring_areas(rest)).min() >= 0.9


@pytest.mark.parametrize("ellipse", [1.0, 1.8])
@pytest.mark.parametrize("twist", TWISTS)
def test_a_twisted_straight_joint_does_not_cross_itself(ellipse, twist):
    """The twist turns each section rigidly, by a share that grows smoothly along the joint,
    so lines become gentle helices and no face passes through another."""
    ev = elbow(*make_limb(ellipse=ellipse))
    X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, 0.0, 0.0, twist))
    assert contact.grid_crossings(X) == 0


@pytest.mark.parametrize("bend, most", [(0.0, 179.0)])
def test_the_skin_follows_a_twist_smoothly(bend, most):
    """Twisted a degree at a time from -179 to 179 degrees, no vertex jumps: the largest move
    from one step to the next is within twice the median move (a twist is a rigid turn of the
    child's skin, so every step moves it by nearly the same amount)."""
    ev = elbow(*make_limb())
    m, h = ev.rig.rest_pose, ev.rig.heads
    X = np.stack([ev.evaluate(pose_of(m, h, bend, 0.0, tw)) for tw in np.arange(-most, most + 0.5, 1.0)])
    steps = np.abs(np.diff(X, axis=0)).max(axis=(1, 2, 3))
    assert steps.max() <= 2.0 * np.median(steps)


@settings(max_examples=30, deadline=None)
@given(axis=st.floats(0.0, 180.0), bend=st.floats(0.0, 30.0), twist=st.floats(-90.0, 90.0),
       n_rings=st.integers(13, 40), n_points=st.integers(12, 40), ellipse=st.sampled_from([1.0, 1.4, 1.8]),
       phase=st.floats(0.0, 2 * np.pi), sub=st.sampled_from([1, 2]))
# found by a sweep: nearly straight joints whose forearm turns, where the lines spiral round the
# joint and the order across a bend of a degree or two took that for a fold
@example(axis=64.3, bend=2.0, twist=67.0, n_rings=28, n_points=40, ellipse=1.0, phase=1.535, sub=1)
@example(axis=64.3, bend=0.5, twist=90.0, n_rings=28, n_points=40, ellipse=1.0, phase=0.0, sub=1)
@example(axis=71.0, bend=14.0, twist=-82.0, n_rings=24, n_points=38, ellipse=1.0, phase=0.0, sub=1)
def test_a_nearly_straight_joint_whose_forearm_turns_does_not_cross_itself(axis, bend, twist, n_rings,
                                                                          n_points, ellipse, phase, sub):
    """A straight arm's forearm turning (pronation, up to 90 degrees either way) with the elbow
    a little bent, any bend direction, ring count and section: no two faces cross."""
    ev = elbow(*make_limb(n_rings=n_rings, n_points=n_points, ellipse=ellipse, phase=phase), sub)
    X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, bend, axis, twist))
    assert contact.grid_crossings(X) == 0


@pytest.mark.parametrize("ellipse", [1.0, 1.8])
@pytest.mark.parametrize("bend, axis", [(45.0, 0.0), (90.0, 60.0), (120.0, 31.0)])
def test_a_bent_joint_follows_a_twist_without_a_jump(ellipse, bend, axis):
    """Bent, and twisted a degree at a time from -90 to 90 degrees (through the first degrees of
    twist, where the twisted membrane's steps and the hold of the key rows blend in), no vertex
    moves more than five times the median move in one step: the crease slides on its wall as
    the twist turns it, less evenly than a straight joint turns (the worst measured is 4.1 times,
    elliptic at 120 degrees), but without a jump (a vertex sent across the crease moves by a
    good part of the radius, 50 times the median)."""
    ev = elbow(*make_limb(ellipse=ellipse))
    m, h = ev.rig.rest_pose, ev.rig.heads
    X = np.stack([ev.evaluate(pose_of(m, h, bend, axis, tw)) for tw in np.arange(-90.0, 90.5, 1.0)])
    steps = np.abs(np.diff(X, axis=0)).max(axis=(1, 2, 3))
    assert steps.max() <= 5.0 * np.median(steps)


@pytest.mark.parametrize("ellipse", [1.0, 1.8])
@pytest.mark.parametrize("bend", [60.0, 90.0, 120.0, 150.0])
def test_a_bent_joint_twisted_as_a_forearm_turns_does_not_cross_itself(ellipse, bend):
    """A bent elbow whose forearm is turned (pronation is up to 90 degrees, much of it at the
    elbow) keeps its crease clear, whatever the bend axis: the rows pressed on each other in
    the crease take little of the twist, the sheet they make slides on the wall to its
    tension's equilibrium, and the rows at the crease's fold keep a layer of skin between them.
    Round and elliptic limbs (axis ratio 1.8) twisted by +-30, 60 and 90 degrees, bent about
    six axes 30 degrees apart (with a hair's step between the fold's rows, the elliptic limb
    crossed itself in 14 pairs over 5 of these poses, at 90 and 150 degrees)."""
    ev = ELBOWS[ellipse]
    m, h = ev.rig.rest_pose, ev.rig.heads
    crossed = [(axis, t) for axis in range(0, 180, 30) for t in (-90.0, -60.0, -30.0, 30.0, 60.0, 90.0)
               if contact.grid_crossings(ev.evaluate(pose_of(m, h, bend, axis, t)))]
    assert crossed == []


FEW_RINGS = elbow(*make_limb(n_rings=17, n_points=64), 2)  # rings 125 mm apart, points 15 mm


# the membrane's sheet at its edge: bent 60 degrees and twisted 90, the slide moves the
# pressed vertices of the row beside the key row 19-32 mm and their free neighbours not at all,
# and two of that row's quads face inward (with Thinning off too, and for -90); thinned, one
# pair of them crosses, at each of the four axes
SHEET_EDGE = "the membrane's slide folds the edge of a twisted sheet on few rings: a pair thinned"


@pytest.mark.parametrize("bend, thinning", [
    (60.0, 0.0), (90.0, 0.0), (120.0, 0.0),
    pytest.param(60.0, FLESH_POISSON, marks=pytest.mark.xfail(strict=True, reason=SHEET_EDGE)),
    (90.0, FLESH_POISSON), (120.0, FLESH_POISSON)])
def test_a_limb_of_few_rings_and_many_points_twisted_as_a_forearm_turns_does_not_cross_itself(bend, thinning):
    """The same forearm turn on a limb sliced into few rings of many points: its rows, far
    apart along the limb and closely spaced round it, run along the direction across the bend
    where a twisted crease turns round the limb's sides, and the order across the bend,
    moving each of their vertices as far as its own line needs, folded a row within itself
    (16 pairs bent 60 degrees and twisted -90, 3 bent 90).  Bent about four axes, twisted
    +-45 and +-90 degrees, with Thinning off and at the reference's 0.45."""
    m, h = FEW_RINGS.rig.rest_pose, FEW_RINGS.rig.heads
    FEW_RINGS.thinning = thinning
    try:
        crossed = [(axis, t) for axis in (0.0, 45.0, 90.0, 135.0) for t in (-90.0, -45.0, 45.0, 90.0)
                   if contact.grid_crossings(FEW_RINGS.evaluate(pose_of(m, h, bend, axis, t)))]
    finally:
        FEW_RINGS.thinning = 0.0
    assert crossed == []


def test_an_elliptic_joint_closed_to_120_degrees_and_twisted_to_90_does_not_cross_itself():
    """Further round on an elliptic limb: closed to 120 degrees and twisted by 60 or 90 degrees
    either way, about four axes.  The sections' long axes turn against each other, and the
    rows beside the joint, if they took the steepest part of the twist, would fold in the crease
    (with the blend's shares and the twisted membrane's steps, six axes and twists of +-30 to
    +-90 degrees crossed it in 43 pairs at this bend)."""
    ev = elbow(*make_limb(ellipse=1.8))
    m, h = ev.rig.rest_pose, ev.rig.heads
    crossed = [(axis, t) for axis in range(0, 180, 45) for t in (-90.0, -60.0, 60.0, 90.0)
               if contact.grid_crossings(ev.evaluate(pose_of(m, h, 120.0, axis, t)))]
    assert crossed == []


@pytest.mark.parametrize("bend", [30.0, 45.0, 60.0, 90.0, 150.0])
def test_the_twists_shares_go_from_the_blend_to_the_creases_as_the_joint_bends(bend):
    """crease_shares: 0 at the parent's key row and 1 at the child's, growing along the patch;
    straight (and to 30 degrees), the blend's own shares; from 60 degrees on, flat at the joint
    (its slope there zero, where the blend's is steepest), symmetric about it, and steepest at
    the key rows, where the blend is flat."""
    from odeskin.core.elbow.twist import crease_shares
    ev = elbow(*make_limb())
    E = ev._elbow
    r0, r1 = E.seg[0]
    u = np.append(ev.sampling.row_u[r0:r1], 1.0)
    w = np.append(ev.row_w[r0:r1], 1.0)
    c = crease_shares(w, u, np.radians(bend))
    assert c[0] == pytest.approx(0.0, abs=1e-12) and c[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(c) >= -1e-12)
    if bend <= 30.0:
        assert np.array_equal(c, w)
        return
    slope = np.gradient(c, u)
    mid = np.argmin(np.abs(u - 0.5))
    if bend >= 60.0:
        assert abs(slope[mid]) <= 0.05 and slope[0] >= 1.8 and slope[-1] >= 1.8
        assert np.allclose(c + c[::-1], 1.0, atol=1e-9)
    else:  # half way: between the two, at every row
        crease = u + np.sin(2 * np.pi * u) / (2 * np.pi)
        lo, hi = np.minimum(w, crease), np.maximum(w, crease)
        assert np.all((c >= lo - 1e-12) & (c <= hi + 1e-12)) and not np.array_equal(c, w)


def test_a_twist_is_taken_the_short_way_round():
    """A bone's pose is a rotation, which does not say how many turns it took: 270 degrees
    one way is 90 the other, and the skin is the same for both."""
    ev = elbow(*make_limb())
    m, h = ev.rig.rest_pose, ev.rig.heads
    a = ev.evaluate(pose_of(m, h, 40.0, 20.0, 270.0))
    b = ev.evaluate(pose_of(m, h, 40.0, 20.0, -90.0))
    assert np.abs(a - b).max() <= 1e-9 * ev.rig.size


@settings(max_examples=40, deadline=None)
@given(axis=st.floats(0.0, 180.0), bend=st.floats(0.0, 155.0), n_rings=st.integers(13, 40),
       n_points=st.integers(12, 40), ellipse=st.sampled_from([1.0, 1.4, 1.8]),
       phase=st.floats(0.0, 2 * np.pi), sub=st.sampled_from([1, 2, 4]))
# found by this test: the joint's row pushed 68 mm off a bone, across the other's side, at
# 142-150 degrees (the keep-out now lets the rows at the joint go as the bones meet)
@example(axis=74.125, bend=142.0, n_rings=28, n_points=19, ellipse=1.4, phase=6.21875, sub=4)
@example(axis=74.125, bend=150.0, n_rings=28, n_points=19, ellipse=1.4, phase=6.21875, sub=4)
def test_a_joint_bent_any_way_does_not_cross_itself(axis, bend, n_rings, n_points, ellipse, phase, sub):
    """Skin does not pass through itself, whatever the bend direction against the rings'
    points: any axis in the plane normal to the bone, any bend to 155 degrees, any ring count,
    points per ring and Resolution, round or elliptic, the rings' first point anywhere.  (The
    contact holds the skin within 5 joint radii, which meets the other side up to 157 degrees:
    at 159-160 the coarsest limbs, 13 rings at Resolution 1, cross beyond it.)"""
    ev = elbow(*make_limb(n_rings=n_rings, n_points=n_points, ellipse=ellipse, phase=phase), sub)
    X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, bend, axis))
    assert contact.grid_crossings(X) == 0


@pytest.mark.parametrize("axis, bend, n_rings, n_points, phase, sub", [(100.0, 142.0, 39, 38, 0.0, 4),
                                                                      (77.75, 154.5, 37, 37, 1.313, 4),
                                                                      (5.4, 150.7, 13, 29, 0.58, 1),
                                                                      (10.1, 149.0, 13, 37, 2.93, 1)])
def test_an_elliptic_joint_closed_past_140_degrees_does_not_cross_itself(axis, bend, n_rings, n_points, phase, sub):
    """Two draws of test_a_joint_bent_any_way_does_not_cross_itself, found exploring: fine
    elliptic limbs (37-39 rings of 37-38 points, 1.8 : 1, Resolution 4) closed to 142 and
    154.5 degrees, whose crease's sheet on the wall spans more rows than the membrane's 8 steps
    relax (7 and 41 pairs with them alone); and two coarse ones (13 rings, Resolution 1, under
    a row to a radius), which as many further steps as the fine ones need fold (5-8 pairs)."""
    ev = elbow(*make_limb(n_rings=n_rings, n_points=n_points, ellipse=1.8, phase=phase), sub)
    X = ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, bend, axis))
    assert contact.grid_crossings(X) == 0


@pytest.mark.parametrize("n_rings, n_points, sub", [(33, 32, 2), (17, 24, 4), (24, 20, 2)])
@pytest.mark.parametrize("bend", [80.0, 90.0, 100.0])
def test_an_elliptic_joint_bent_about_each_axis_does_not_cross_itself(n_rings, n_points, sub, bend):
    """The elliptic limb (axes 1.8 : 1) bent about 12 axes 15 degrees apart: the crease's
    skin, pressed flat on the wall, is a sheet whose rows and rings run slant to the bend, and
    it does not fold over itself at any of them."""
    ev = elbow(*make_limb(n_rings=n_rings, n_points=n_points, ellipse=1.8), sub)
    m, h = ev.rig.rest_pose, ev.rig.heads
    assert [contact.grid_crossings(ev.evaluate(pose_of(m, h, bend, a))) for a in range(0, 180, 15)] == [0] * 12


@pytest.mark.parametrize("ellipse", [1.0, 1.8])
def test_a_joint_closed_to_160_degrees_lays_its_far_parts_on_each_other_without_crossing(ellipse):
    """Bent 160 degrees about each of 12 axes, the bench limb's two bones are 20 degrees
    apart: its round section meets itself 0.88 m from the joint (the bones' lines 0.30 m
    apart there, the two radii 0.31 m), further out than a joint's usual contact reaches;
    no two faces cross, there or in the crease."""
    ev = elbow(*make_limb(ellipse=ellipse))
    m, h = ev.rig.rest_pose, ev.rig.heads
    assert [contact.grid_crossings(ev.evaluate(pose_of(m, h, 160.0, a))) for a in range(0, 180, 15)] == [0] * 12


@pytest.mark.parametrize("ellipse", [1.0, 1.8])
@pytest.mark.parametrize("axis", [0.0, 31.0, 60.0, 90.0])
def test_the_skin_bends_smoothly_to_160_degrees_about_any_axis(ellipse, axis):
    """Bent half a degree at a time from 0 to 160 degrees, in the plane of the rings' first
    point or off it, no vertex jumps: in every 10-degree window the largest step is within 5
    times the median one (a crease vertex sent across a bone moves by a good part of the
    radius in one step).  And the joint closes without pinching its flesh away: at 150
    degrees no section of the limb keeps less than half its rest area."""
    ev = elbow(*make_limb(ellipse=ellipse))
    m, h = ev.rig.rest_pose, ev.rig.heads
    bends = np.arange(0.0, 160.25, 0.5)
    X = np.stack([ev.evaluate(pose_of(m, h, b, axis)) for b in bends])
    steps = np.abs(np.diff(X, axis=0)).max(axis=(1, 2, 3))
    for w in range(16):
        s = steps[20 * w:20 * w + 20]
        assert s.max() <= 5.0 * np.median(s), (10 * w, s.max() / np.median(s))
    area = metrics.ring_areas(X[int(np.flatnonzero(bends == 150.0)[0])]) / metrics.ring_areas(X[0])
    assert area.min() >= 0.5, area.min()


def test_a_limb_of_three_bones_bent_at_its_second_joint_does_not_cross_itself():
    """A chain of three bones, straight at its first joint and bent 90 degrees at its second
    about each of 12 axes: the second joint's crease does not fold (the straight joint's
    contact, untouched, leaves the next joint's to do its work)."""
    rings, h, t, m = limbs.tube([1.0, 1.0, 1.0], n_rings=49, n_points=32, radius=0.15, bulge=0.3)
    rings = rings.copy()
    rings[..., 0] *= np.sqrt(1.8)
    rings[..., 1] /= np.sqrt(1.8)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    for axis in np.radians(np.arange(0, 180, 15)):
        pose = limbs.bend_pose(m, h, [0.0, 0.0, np.radians(90.0)], axis=(np.cos(axis), np.sin(axis), 0.0))
        assert contact.grid_crossings(ev.evaluate(pose)) == 0, np.degrees(axis)


@pytest.mark.parametrize("scale", [0.25, 4.0])
def test_a_scaled_armature_scales_a_pressed_crease(scale):
    """Every bone scaled by the same similarity (an armature object scaled in the scene): the
    skin of a joint pressed into its crease, bent 120 degrees about a slant axis, is the
    unscaled skin moved by that similarity."""
    ev = elbow(*make_limb(ellipse=1.8))
    m, h = ev.rig.rest_pose, ev.rig.heads
    G = similarity(scale)
    pose = pose_of(m, h, 120.0, 31.0)
    a, b = ev.evaluate(pose), ev.evaluate(G @ pose)
    assert np.abs(tf.apply(G, a) - b).max() <= 1e-9 * ev.rig.size * max(scale, 1.0)


@pytest.mark.parametrize("scale", [0.25, 4.0])
def test_a_scaled_armature_scales_the_force_field_with_its_pressure(scale):
    """The force field the skin solves (D C'''' = F, the one the panel draws), pressure
    included: C is a length and u is not, so an armature scaled by s (every bone by the same
    similarity) scales the skin by s and so its field by s, turned with it.  The joint bent
    120 degrees about a slant axis presses its crease, so the pressure is a good part of F."""
    ev = elbow(*make_limb(ellipse=1.8))
    m, h = ev.rig.rest_pose, ev.rig.heads
    G = similarity(scale)
    pose = pose_of(m, h, 120.0, 31.0)
    ev.evaluate(pose)
    assert np.all(ev._elbow.pressure > 0.0)  # the joint is pressed
    F = ev.forces(pose)
    ev.evaluate(G @ pose)
    Fs = ev.forces(G @ pose)
    assert np.abs(tf.rotate(G[:3, :3], F) - Fs).max() <= 1e-9 * np.abs(Fs).max()


def _with_and_without_the_membrane(monkeypatch, ev, pose):
    """The skin at pose, and the skin with the membrane's slide switched off."""
    from odeskin.core.elbow import membrane
    X = ev.evaluate(pose)
    monkeypatch.setattr(membrane, "MEMBRANE_STEPS", 0)
    X0 = ev.evaluate(pose)
    monkeypatch.undo()
    return X, X0


@pytest.mark.parametrize("ellipse, bend, axis", [(1.0, 120.0, 0.0), (1.0, 140.0, 31.0), (1.8, 120.0, 60.0),
                                                 (1.8, 150.0, 0.0), (1.0, 160.0, 90.0)])
def test_the_crease_slides_along_its_wall_and_loses_no_flesh(monkeypatch, ellipse, bend, axis):
    """Skin pressed into the crease slides along the other side (skin on skin, next to no
    friction); sliding is tangential, so it neither pushes the skin through the wall nor off
    it, and the flesh it draws towards the joint bulges back beside the crease: with the
    slide and without it, the limb holds the same volume (to 0.1 % of the joint's own patch,
    1.25 radii either side), and skin within 10 mm of the plane bisecting the bend stays as
    far from that plane."""
    ev = elbow(*make_limb(ellipse=ellipse))
    m, h = ev.rig.rest_pose, ev.rig.heads
    pose = pose_of(m, h, bend, axis)
    X, X0 = _with_and_without_the_membrane(monkeypatch, ev, pose)
    assert np.abs(X - X0).max() > 0.002  # the slide does act here
    rest = ev.evaluate(m)
    z = rest.mean(axis=1)[:, 2]
    patch = metrics.closed_volume(rest[np.abs(z - 1.0) <= 1.25 * 0.15 + 1e-6])
    assert abs(metrics.closed_volume(X) - metrics.closed_volume(X0)) <= 1e-3 * patch
    # the plane bisecting the bend: through the joint, normal to the sum of the bones' directions
    up = np.array([0.0, 0.0, 1.0])
    down = pose[1][:3, :3] @ np.linalg.solve(m[1][:3, :3], up)
    n = (up + down) / np.linalg.norm(up + down)
    d, d0 = (X - (0.0, 0.0, 1.0)) @ n, (X0 - (0.0, 0.0, 1.0)) @ n
    near = np.abs(d0) <= 0.01
    assert near.sum() >= 8
    assert np.abs(d[near] - d0[near]).max() <= 1e-9


def test_the_skin_rides_on_its_end_bones_up_to_its_joints_key_rings():
    """Evaluator.rigid_ends, where a driven mesh's fades must be done: on the bench limb (joint
    at z = 1 m, Joint Reach 1.25 radii of 0.15 m) the key rings at z = 0.8125 and 1.1875.
    Whatever way the joint bends up to a right angle, the skin before the first moves by less
    than 2 mm, a hundredth of the limb's radius (the crease's give beside it), and past the
    second it moves with the child bone to within that."""
    ev = elbow(*make_limb())
    m, h = ev.rig.rest_pose, ev.rig.heads
    root, tip = ev.rigid_ends()
    assert root[2] == pytest.approx(1.0 - 1.25 * 0.15, abs=1e-9) and tip[2] == pytest.approx(1.0 + 1.25 * 0.15, abs=1e-9)
    rest = ev.evaluate(m)
    z = rest.mean(axis=1)[:, 2]
    for bend, axis, twist in ((90.0, 31.0, 0.0), (90.0, 90.0, 40.0), (30.0, 0.0, -90.0), (60.0, 150.0, 70.0)):
        pose = pose_of(m, h, bend, axis, twist)
        X = ev.evaluate(pose)
        assert np.abs(X[z <= root[2] + 1e-9] - rest[z <= root[2] + 1e-9]).max() <= 2e-3
        T = pose[1] @ np.linalg.inv(m[1])
        moved = rest @ T[:3, :3].T + T[:3, 3]
        assert np.abs(X[z >= tip[2] - 1e-9] - moved[z >= tip[2] - 1e-9]).max() <= 2e-3


def test_a_skin_on_one_bone_has_no_joint_to_blend_before():
    rings, h, t, m = limbs.tube([1.0], n_rings=9, n_points=16, radius=0.15)
    assert Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2).rigid_ends() == (None, None)


def test_the_elbows_closed_volume_and_segment_distance_are_exact_on_simple_shapes():
    """The Elbow's own measures, against closed forms: the volume of a prism of regular M-gons
    (its rows, capped by fans from their centroids) is the polygon's area times its length,
    wherever the origin of the sum, and the same tube moved off its axis; a point's distance
    from a bone's segment is to its nearest end beyond either end."""
    from odeskin.core.elbow.common import _cm, _segment_distance, _volume
    M, r, h = 12, 0.3, 2.0
    a = 2 * np.pi * np.arange(M) / M
    rows = np.stack([np.stack([r * np.cos(a), r * np.sin(a), np.full(M, z)], -1)
                     for z in np.linspace(0.0, h, 5)]) + np.array([0.7, -0.2, 0.4])
    want = 0.5 * M * r * r * np.sin(2 * np.pi / M) * h
    for origin in (np.zeros(3), np.array([3.0, 1.0, -2.0])):
        assert abs(abs(_volume(_cm(rows), origin)) - want) <= 1e-12
    # a tapered tube: the frustum of two regular M-gons
    taper = rows.copy()
    c = taper.mean(axis=1, keepdims=True)
    taper = c + (taper - c) * np.linspace(1.0, 0.5, 5)[:, None, None]
    A0, A1 = 0.5 * M * r * r * np.sin(2 * np.pi / M), 0.5 * M * (0.5 * r) ** 2 * np.sin(2 * np.pi / M)
    assert abs(abs(_volume(_cm(taper), np.array([1.0, 2.0, 3.0]))) - h / 3 * (A0 + A1 + np.sqrt(A0 * A1))) <= 1e-12
    head, tail = np.zeros(3), np.array([0.0, 0.0, 1.0])
    P = np.array([[0.3, 0.0, 0.5], [0.0, 0.4, 1.5], [0.0, -0.2, -0.7]])
    d, foot = _segment_distance(P, head, tail)
    assert np.allclose(d, [0.3, np.hypot(0.4, 0.5), np.hypot(0.2, 0.7)], atol=1e-12)
    assert np.allclose(foot, [[0, 0, 0.5], [0, 0, 1.0], [0, 0, 0]], atol=1e-12)


def fine_limb():
    """The compiled bench's limb: 17 rings of 64 points at Resolution 8 (129 rows)."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=17, n_points=64, radius=0.15, bulge=0.3)
    return elbow(rings, h, t, m, sub=8)


FINE = fine_limb()
ELBOWS = {e: elbow(*make_limb(ellipse=e)) for e in (1.0, 1.8)}
STEP = 0.025  # degrees: the forearm's tip, 1 m from the joint, moves 0.44 mm


def assert_no_jump(skin, x0, step=STEP, n=8):
    """Over n steps of `step` from x0 (skin(x): the skin at x), no vertex jumps: a step of
    more than 2 mm is taken again in two halves, and the larger half is at most three quarters
    of the whole (a motion, however fast, halves with the step; a jump stays whole)."""
    X = [skin(x0 + step * k) for k in range(n + 1)]
    for k in range(n):
        whole = np.linalg.norm(X[k + 1] - X[k], axis=-1).max()
        if whole <= 2e-3:
            continue
        mid = skin(x0 + step * (k + 0.5))
        half = max(np.linalg.norm(mid - X[k], axis=-1).max(), np.linalg.norm(X[k + 1] - mid, axis=-1).max())
        assert half <= 0.75 * whole, (x0 + step * k, whole, half)


@settings(max_examples=6, deadline=None)
@given(bend=st.floats(100.0, 160.0), axis=st.floats(0.0, 180.0))
# found by second differences at half-degree steps: pushed off the parent bone a crease vertex
# landed on the child bone's axis and went from there in any direction (10 mm at 134.9); the
# give took the area lost on a spread of the rows that moved as a row came in (6 mm at 140.5)
@example(bend=134.8, axis=0.0)
@example(bend=140.4, axis=0.0)
def test_the_skin_moves_continuously_as_the_joint_closes(bend, axis):
    """Turned by a fortieth of a degree at a time through a fifth of a degree, no vertex of the
    skin jumps (a crease that slides fast, as where the forearm's skin comes down onto the
    upper arm's past 157 degrees, halves with the step)."""
    m, h = FINE.rig.rest_pose, FINE.rig.heads
    assert_no_jump(lambda b: FINE.evaluate(pose_of(m, h, b, axis)), bend)


@settings(max_examples=8, deadline=None)
@given(bend=st.floats(20.0, 100.0), twist=st.floats(-90.0, 90.0), axis=st.floats(0.0, 180.0),
       ellipse=st.sampled_from([1.0, 1.8]), which=st.sampled_from(["bend", "twist"]))
# found by inputs.md's jumps table: the order across the bend took a vertex in at once as it
# came within a wall width of its wall, and put every row nearer the joint in order against a
# row the plane step began to move (15 mm on the round limb bent 60 and twisted 90, 13 mm on the
# elliptic one bent 30 and twisted -60)
@example(bend=60.0, twist=90.0, axis=0.0, ellipse=1.0, which="bend")
@example(bend=30.0, twist=-60.0, axis=0.0, ellipse=1.8, which="twist")
@example(bend=90.0, twist=90.0, axis=0.0, ellipse=1.0, which="bend")
def test_a_twisted_joint_moves_continuously_as_it_bends_and_turns(bend, twist, axis, ellipse, which):
    ev = ELBOWS[ellipse]
    m, h = ev.rig.rest_pose, ev.rig.heads
    if which == "bend":
        assert_no_jump(lambda b: ev.evaluate(pose_of(m, h, b, axis, twist)), bend)
    else:
        assert_no_jump(lambda t: ev.evaluate(pose_of(m, h, bend, axis, t)), twist)


@pytest.mark.parametrize("bend, twist", [(60.0, 90.0), (60.0, -90.0), (30.0, 90.0)])
def test_a_fine_twisted_joint_moves_continuously(bend, twist):
    """The compiled bench's limb at Resolution 8, where the order's jumps were largest (67 mm
    bent 60 and twisted 90)."""
    m, h = FINE.rig.rest_pose, FINE.rig.heads
    assert_no_jump(lambda b: FINE.evaluate(pose_of(m, h, b, 0.0, twist)), bend)
    assert_no_jump(lambda t: FINE.evaluate(pose_of(m, h, bend, 0.0, t)), twist)


@pytest.mark.parametrize("bend, twist", [
    pytest.param(60.0, 90.0, marks=pytest.mark.xfail(strict=True, reason="a pair is left in the crease")),
    pytest.param(90.0, 90.0, marks=pytest.mark.xfail(strict=True, reason="a pair is left in the crease")),
    (60.0, -90.0), (90.0, -90.0), (60.0, 270.0), (90.0, 270.0)])
def test_a_fine_twisted_joint_does_not_cross_itself(bend, twist):
    """The bench limb at Resolution 8 (10 rows to a radius) bent and twisted as far as a forearm
    turns: its twisted sheet relaxes over as much of its radius as a coarser one's does (40
    further steps left it folded in 8-41 pairs)."""
    m, h = FINE.rig.rest_pose, FINE.rig.heads
    assert contact.grid_crossings(FINE.evaluate(pose_of(m, h, bend, 0.0, twist))) == 0
