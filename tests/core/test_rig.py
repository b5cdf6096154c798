"""Force models on a skeleton: rigid motion, rest, final and adjacent poses, continuity."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from odeskin.core import Rig, Evaluator, RigError, transforms as tf
from tests.kit import limbs, metrics
from odeskin.core import LayoutError

FORMS = ("JOINT_FRAME", "PLAIN", "ELBOW")
LINEAR_FORMS = ("JOINT_FRAME", "PLAIN")  # whose curves are affine in the pose shape's ratio and 1/D


def limb(n_bones=2, n_rings=17, n_points=24):
    rings, h, t, m = limbs.tube([1.0] * n_bones, n_rings=n_rings, n_points=n_points,
                               radius=0.15, bulge=0.35)
    return rings, h, t, m


def sculpt(rings, heads, amount=0.04):
    """A target shape: a bulge around the elbow that is not a rigid motion."""
    z = rings[..., 2]
    c = rings.mean(axis=1, keepdims=True)
    radial = rings - c
    bump = amount * np.exp(-((z - heads[1][2]) / 0.2) ** 2)[..., None]
    out = rings + radial * bump / 0.15
    out[..., 0] += 0.5 * bump[..., 0] * np.sin(3 * rings[..., 1] / 0.15)
    return out


def rigid(rotvec, trans):
    M = np.eye(4)
    M[:3, :3] = tf.exp_rotation(np.asarray(rotvec))
    M[:3, 3] = trans
    return M


vec3 = st.tuples(*[st.floats(-3.0, 3.0, allow_nan=False)] * 3)


@settings(max_examples=40, deadline=None)
@given(rv=vec3, tr=vec3, form=st.sampled_from(FORMS), bend=st.floats(-2.0, 2.0),
       model=st.sampled_from(["LINEAR", "INTERPOLATION", "EXTRAPOLATION"]))
def test_rigid_motion_of_all_bones_moves_skin_rigidly(rv, tr, form, bend, model):
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    if model != "LINEAR":
        pose_t = limbs.bend_pose(m, h, [0, 0.8, 0.4])
        target = Evaluator(rig, 1).evaluate(pose_t)
        rig.set_pose_shape(sculpt(target, h), pose_t, model)
    ev = Evaluator(rig, 3)
    base_pose = limbs.bend_pose(m, h, [0, bend, -0.5 * bend])
    G = rigid(rv, tr)
    a = ev.evaluate(base_pose)
    b = ev.evaluate(G @ base_pose)
    assert np.abs(tf.apply(G, a) - b).max() <= 1e-9 * rig.size


@settings(max_examples=30, deadline=None)
@given(bends=st.lists(vec3, min_size=3, max_size=3), g=vec3, dtype=st.sampled_from([np.float64, np.float32]))
def test_joint_frame_evaluation_matches_a_row_by_row_reference(bends, g, dtype):
    """The per-frame fast path (expanded Rodrigues, one batched product) against the definition:
    row r of patch p is the rest solution moved by R_a exp(w log(R_a^-1 R_b)) about the joint
    point J, whose image moves from M_a J to M_b J with the weight w."""
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    ev = Evaluator(rig, 3, dtype=dtype)
    local = Evaluator(rig, 3).evaluate(m)  # rest pose: the frames are the identity
    pose = rigid(g, [0.3, -0.2, 0.5]) @ m
    for j, rv in enumerate(bends):
        pose[j:] = rigid(0.5 * np.asarray(rv), [0, 0, 0]) @ pose[j:]
    Mrel = pose @ np.linalg.inv(m)
    L, S = rig.layout, ev.sampling
    want = np.empty_like(local)
    for r, (p, w) in enumerate(zip(S.row_patch, ev.row_w)):
        a, b = L.patch_parent[p], L.patch_child[p]
        Ra, Rb = Mrel[a, :3, :3], Mrel[b, :3, :3]
        R = Ra @ tf.exp_rotation(w * tf.log_rotation(Ra.T @ Rb))
        J = L.joint_point[p]
        moved_J = (1 - w) * (Mrel[a, :3, :3] @ J + Mrel[a, :3, 3]) + w * (Mrel[b, :3, :3] @ J + Mrel[b, :3, 3])
        want[r] = (local[r] - J) @ R.T + moved_J
    got = ev.evaluate(pose)
    assert got.dtype == dtype and got.flags.c_contiguous
    tol = 1e-9 if dtype == np.float64 else 2e-6
    assert np.abs(got - want).max() <= tol * rig.size


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("n_bones", [1, 2, 4])
def test_rest_pose_reproduces_rest_rings(form, n_bones):
    rings, h, t, m = limb(n_bones, n_rings=8 * n_bones + 1)
    rig = Rig(rings, h, t, m, D_bind=3.0, formulation=form)
    for sub in (1, 5):
        ev = Evaluator(rig, sub)
        out = ev.evaluate(m)
        assert np.abs(out[ev.sampling.ring_rows] - rings).max() <= 1e-9 * rig.size


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("rest_bend", [0.6, 1.2])
def test_a_limb_bent_at_rest_reproduces_its_rest_rings(form, rest_bend):
    """A limb modelled bent (a horse's hock): its rings near the joint turn part of the way
    with the child bone, over less than the limb's radius, so at rest they already stand
    across the plane that bisects the joint and out of order along its normal on the inner
    side; the rest pose still gives the rest rings exactly."""
    rings, h, t, m = limb(2, n_rings=25)
    pose = limbs.bend_pose(m, h, [0.0, rest_bend])
    J = h[1]
    share = np.clip((rings.mean(axis=1)[:, 2] - J[2]) / 0.12 + 0.5, 0.0, 1.0)  # 0 -> 1 over 0.12 m
    share = share * share * (3 - 2 * share)
    bent = np.empty_like(rings)
    for k, w in enumerate(share):
        R = tf.exp_rotation(np.array([rest_bend * w, 0.0, 0.0]))
        bent[k] = (rings[k] - J) @ R.T + J
    heads, tails = h.copy(), t.copy()
    tails[1] = (pose[1] @ np.linalg.inv(m[1]) @ np.append(t[1], 1.0))[:3]
    rig = Rig(bent, heads, tails, pose, D_bind=1.0, formulation=form)
    for sub in (1, 3):
        ev = Evaluator(rig, sub)
        out = ev.evaluate(pose)
        assert np.abs(out[ev.sampling.ring_rows] - bent).max() <= 1e-9 * rig.size


@pytest.mark.parametrize("form", FORMS)
def test_interpolation_hits_rest_and_final_and_moves_continuously(form):
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    theta_f = 1.4
    pose_f = limbs.bend_pose(m, h, [0, theta_f])
    final = sculpt(Evaluator(rig, 1).evaluate(pose_f), h)
    rig.set_pose_shape(final, pose_f, "INTERPOLATION")
    ev = Evaluator(rig, 4)
    rr = ev.sampling.ring_rows
    assert np.abs(ev.evaluate(m)[rr] - rings).max() <= 1e-9 * rig.size
    assert np.abs(ev.evaluate(pose_f)[rr] - final).max() <= 1e-9 * rig.size
    # between: continuous in theta (small steps give small changes), and beyond theta_f clamped
    thetas = np.linspace(0, theta_f, 57)
    shapes = np.array([ev.evaluate(limbs.bend_pose(m, h, [0, th])) for th in thetas])
    steps = np.abs(np.diff(shapes, axis=0)).max(axis=(1, 2, 3))
    assert steps.max() < 4 * np.median(steps) and steps.max() < 0.05 * rig.size
    # halfway the sculpt is half applied: different from both the linear model and the final
    lin = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    mid = limbs.bend_pose(m, h, [0, theta_f / 2])
    assert np.abs(ev.evaluate(mid) - Evaluator(lin, 4).evaluate(mid)).max() > 1e-3


@pytest.mark.parametrize("form", FORMS)
def test_extrapolation_hits_adjacent_and_continues_beyond(form):
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    theta_a = 0.35
    pose_a = limbs.bend_pose(m, h, [0, theta_a])
    adjacent = sculpt(Evaluator(rig, 1).evaluate(pose_a), h, amount=0.01)
    rig.set_pose_shape(adjacent, pose_a, "EXTRAPOLATION")
    ev = Evaluator(rig, 2)
    rr = ev.sampling.ring_rows
    assert np.abs(ev.evaluate(m)[rr] - rings).max() <= 1e-9 * rig.size
    assert np.abs(ev.evaluate(pose_a)[rr] - adjacent).max() <= 1e-9 * rig.size
    # beyond theta_a the sculpt keeps growing linearly with theta
    lin = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation=form), 2)
    dev = []
    for k in (1, 2, 3):
        p = limbs.bend_pose(m, h, [0, k * theta_a])
        dev.append(np.abs(ev.evaluate(p) - lin.evaluate(p)).max())
    assert dev[0] < dev[1] < dev[2]
    # an optional limit stops the growth
    rig.limit = 2.0
    ev2 = Evaluator(rig, 2)
    p2, p3 = (limbs.bend_pose(m, h, [0, k * theta_a]) for k in (2, 3))
    d2 = np.abs(ev2.evaluate(p2) - lin.evaluate(p2)).max()
    d3 = np.abs(ev2.evaluate(p3) - lin.evaluate(p3)).max()
    assert d3 < dev[2] and abs(d2 - dev[1]) < 1e-12


def test_stiffness_scales_the_sculpt():
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=2.0)
    ev = Evaluator(rig, 2)
    zero_force = Rig(rings, h, t, m, D_bind=2.0)
    zero_force.rest_force[:] = 0
    base = Evaluator(zero_force, 2).evaluate(m)
    sculpt_1 = ev.evaluate(m) - base
    sculpt_2 = ev.evaluate(m, D=4.0) - base
    assert np.allclose(sculpt_2, sculpt_1 / 2.0, atol=1e-12)


@pytest.mark.parametrize("form", FORMS)
def test_an_evaluator_follows_its_rig_through_set_pose_shape(form):
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    ev = Evaluator(rig, 1)
    pose_f = limbs.bend_pose(m, h, [0, 1.0])
    linear = ev.evaluate(pose_f)  # fills the evaluator's caches for the linear model
    final = sculpt(linear, h)
    rig.set_pose_shape(final, pose_f, "INTERPOLATION")
    assert np.abs(ev.evaluate(pose_f) - final).max() <= 1e-9 * rig.size
    rig.set_pose_shape(sculpt(linear, h, amount=0.02), pose_f, "INTERPOLATION")
    assert np.abs(ev.evaluate(pose_f) - sculpt(linear, h, amount=0.02)).max() <= 1e-9 * rig.size


def test_storage_round_trip_is_identical():
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    pose_f = limbs.bend_pose(m, h, [0, 1.0])
    rig.set_pose_shape(sculpt(Evaluator(rig, 1).evaluate(pose_f), h), pose_f, "INTERPOLATION")
    back = Rig.from_arrays({k: np.asarray(v).reshape(-1) for k, v in rig.to_arrays().items()})
    p = limbs.bend_pose(m, h, [0, 0.6])
    assert np.array_equal(Evaluator(rig, 3).evaluate(p), Evaluator(back, 3).evaluate(p))


@settings(max_examples=60, deadline=None)
@given(ju=st.floats(0.05, 0.95), width=st.floats(0.05, 1.0))
def test_blend_profile_turns_no_faster_than_a_smoothstep_over_its_ramp(ju, width):
    """Rings fold on the inside of a bend where the turn per unit length peaks, so the profile
    must not crowd the turn into the shorter side of an off-centre joint: its slope stays at the
    1.5 / ramp-length of a smoothstep wherever the joint sits; 0 -> 1 monotone, C1 at the ends."""
    from odeskin.core.joints import profile
    u = np.linspace(0.0, 1.0, 4001)
    w = profile(u, ju, width)
    slope = np.gradient(w, u)
    assert w[0] == 0.0 and w[-1] == 1.0 and np.all(np.diff(w) >= -1e-12)
    assert slope.max() <= 1.5 / width * (1 + 1e-3)
    assert abs(slope[0]) < 1e-2 and abs(slope[-1]) < 1e-2
    if abs(ju - 0.5) >= 0.2 and width == 1.0:
        # the version bound before: the joint forced to 1/2 steepens the short side
        assert np.gradient(profile(u, ju, width, version=0), u).max() > 1.6


def test_rigs_stored_before_the_profile_version_keep_their_profile():
    rings, h, t, m = limb(2)
    rings = rings.copy()
    rig = Rig(rings, h, t, m, D_bind=1.0)
    d = {k: np.asarray(v).reshape(-1) for k, v in rig.to_arrays().items()}
    assert int(d["profile"][0]) == 1
    old = dict(d)
    del old["profile"]
    back = Rig.from_arrays(old)
    assert back.profile_version == 0
    # a joint off its patch's middle (bones 1.0 and 0.6 long) tells the two profiles apart
    rings2, h2, t2, m2 = limbs.tube([1.0, 0.6], n_rings=17, n_points=24, radius=0.15, bulge=0.35)
    new_rig = Rig(rings2, h2, t2, m2, D_bind=1.0)
    old_rig = Rig(rings2, h2, t2, m2, D_bind=1.0, profile_version=0)
    p = limbs.bend_pose(m2, h2, [0, 1.5])
    a, b = Evaluator(new_rig, 2).evaluate(p), Evaluator(old_rig, 2).evaluate(p)
    assert np.abs(a - b).max() > 1e-3 * new_rig.size


def _one_point(r, k, j, value):
    r = r.copy()
    r[k, j, 0] = value
    return r


def test_a_limb_at_any_scale_is_not_absurd():
    """The absurd-coordinate check is relative: a millimetre limb and a 10 km one bind, and so
    does one whose last ring lies far along (a long last segment is still a limb)."""
    for s in (1e-3, 1.0, 1e4):
        rings, h, t, m = limb(2)
        m = m.copy()
        m[:, :3, 3] *= s
        far = rings * s
        far[-1] += np.array([0.0, 0.0, 20.0 * s])
        Rig(far, h * s, t * s, m, D_bind=1.0)


@pytest.mark.parametrize("bad, msg", [
    (lambda r: r[:3], "at least 4"),
    (lambda r: r[:, :2], "at least 3 points"),
    (lambda r: np.where(np.arange(r.shape[0])[:, None, None] == 3, np.nan, r), "ring 3, point 0 has a NaN"),
    (lambda r: np.concatenate([r[:5], r[4:5], r[5:]]), "coincide"),
    (lambda r: _one_point(r, 3, 7, 1e30), "ring 3, point 7 lies absurdly far"),
    (lambda r: _one_point(r, 2, 4, -np.inf), "ring 2, point 4 has a NaN or infinite"),
])
def test_bad_rings_are_reported(bad, msg):
    rings, h, t, m = limb(2)
    with pytest.raises(LayoutError, match=msg):
        Rig(bad(rings), h, t, m, D_bind=1.0)


def test_target_that_does_not_bend_is_reported():
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    with pytest.raises(RigError, match="does not bend"):
        rig.set_pose_shape(rings, m, "INTERPOLATION")


def test_bad_poses_are_reported():
    rings, h, t, m = limb(2)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0), 2)
    bad = m.copy()
    bad[1, :3, :3] = 0.0
    with pytest.raises(RigError, match="scaled to zero"):
        ev.evaluate(bad)
    bad = m.copy()
    bad[0, 0, 3] = np.nan
    with pytest.raises(RigError, match="NaN"):
        ev.evaluate(bad)
    with pytest.raises(RigError, match="expected 2 bone matrices"):
        ev.evaluate(m[:1])


@pytest.mark.parametrize("form", FORMS)
def test_force_field_for_display_is_the_rest_force_carried_by_the_bones(form):
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=2.0, formulation=form)
    ev = Evaluator(rig, 2)
    assert np.abs(ev.forces(m) - rig.rest_force).max() <= 1e-12 * np.abs(rig.rest_force).max()
    # a rigid motion of the whole skeleton turns the forces with it and does not move them
    G = rigid([0.4, -1.1, 0.3], [2.0, -1.0, 0.5])
    pose = limbs.bend_pose(m, h, [0, 0.9, -0.5])
    a, b = ev.forces(pose), ev.forces(G @ pose)
    assert np.abs(tf.rotate(G[:3, :3], a) - b).max() <= 1e-9 * np.abs(a).max()
    assert ev.forces(pose).shape == (len(rig.layout.slot_ring), rings.shape[1], 3)


def test_plain_force_field_at_the_final_pose_is_the_final_shapes_inverse():
    """Eq. 2 at theta = theta_f: the force field is the one whose ODE passes through the final
    pose shape (the inverse problem solved at that pose, in world space)."""
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation="PLAIN")
    pose_f = limbs.bend_pose(m, h, [0, 1.2])
    final = sculpt(Evaluator(rig, 1).evaluate(pose_f), h)
    rig.set_pose_shape(final, pose_f, "INTERPOLATION")
    L = rig.layout
    from odeskin.core import patches
    want = rig.invert(final[L.slot_ring], final[L.key_rings], patches.tangents(final, L.s, L.key_rings))
    got = Evaluator(rig, 1).forces(pose_f)
    assert np.abs(got - want).max() <= 1e-9 * np.abs(want).max()


def test_force_model_table_entries():
    from odeskin.core import forces
    ids = [m.id for m in forces.models()]
    assert ids[:3] == ["LINEAR", "INTERPOLATION", "EXTRAPOLATION"]
    assert [forces.get(i).code for i in ids[:3]] == [0, 1, 2]  # the numbers 0.1.0 files hold
    assert forces.INTERPOLATION.shape_label == "Final Pose Shape"
    assert forces.EXTRAPOLATION.shape_label == "Adjacent Pose Shape" and forces.EXTRAPOLATION.uses_limit
    r = np.array([-0.5, 0.5, 1.5, 3.0])
    assert np.array_equal(forces.INTERPOLATION.ratio(r, 0.0), [0.0, 0.5, 1.0, 1.0])
    assert np.array_equal(forces.EXTRAPOLATION.ratio(r, 0.0), [0.0, 0.5, 1.5, 3.0])
    assert np.array_equal(forces.EXTRAPOLATION.ratio(r, 2.0), [0.0, 0.5, 1.5, 2.0])
    with pytest.raises(ValueError):
        forces.add(forces.ForceModel("LINEAR", 50, "x", "x"))
    with pytest.raises(RigError, match="unknown force model"):
        Rig(*limb(2), D_bind=1.0, model="NOPE")


@pytest.fixture
def full_sculpt_model():
    """A toy model applying the whole pose-shape difference at every pose (ratio 1)."""
    from odeskin.core import forces
    model = forces.add(forces.ForceModel("FULL", 91, "Full", "ratio 1", pose_shape="final",
                                         ratio=lambda r, limit: np.ones_like(r)))
    yield model
    forces.remove(model.id)


@pytest.mark.parametrize("form", LINEAR_FORMS)
@pytest.mark.parametrize("model, limit", [("INTERPOLATION", 0.0), ("EXTRAPOLATION", 0.0),
                                          ("EXTRAPOLATION", 2.5)])
def test_the_sculpt_is_applied_by_theta_over_theta_s(form, model, limit, full_sculpt_model):
    """Eq. 2: the skin at theta is the linear model's plus theta / theta_s (clamped to [0, 1]
    for interpolation; to [0, Limit] for extrapolation) times the pose shape's whole
    difference, which the curves, affine in the ratio, carry exactly."""
    rings, h, t, m = limb(2)
    theta_s = 0.7
    pose_s = limbs.bend_pose(m, h, [0, theta_s])
    lin = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    shape = sculpt(Evaluator(lin, 1).evaluate(pose_s), h)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    rig.set_pose_shape(shape, pose_s, model, limit)
    full = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    full.set_pose_shape(shape, pose_s, "FULL")
    ev, ev_full, ev_lin = Evaluator(rig, 2), Evaluator(full, 2), Evaluator(lin, 2)
    hi = 1.0 if model == "INTERPOLATION" else (limit or np.inf)
    for theta in np.linspace(-0.5, 4.0 * theta_s, 15):
        p = limbs.bend_pose(m, h, [0, theta])
        S, S1, S0 = ev.evaluate(p), ev_full.evaluate(p), ev_lin.evaluate(p)
        assert np.abs(S1 - S0).max() > 1e-3 * rig.size  # the sculpt is there to be scaled
        k = np.clip(theta / theta_s, 0.0, hi)
        assert np.abs(S - (S0 + k * (S1 - S0))).max() <= 1e-9 * rig.size, theta


def test_extrapolation_limit_survives_storage():
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    pose_a = limbs.bend_pose(m, h, [0, 0.35])
    rig.set_pose_shape(sculpt(Evaluator(rig, 1).evaluate(pose_a), h, amount=0.01), pose_a,
                       "EXTRAPOLATION", limit=2.0)
    back = Rig.from_arrays({k: np.asarray(v).reshape(-1) for k, v in rig.to_arrays().items()})
    assert back.model == "EXTRAPOLATION" and back.limit == 2.0
    beyond = limbs.bend_pose(m, h, [0, 3 * 0.35])  # past the limit: the sculpt stopped at 2
    assert np.array_equal(Evaluator(rig, 2).evaluate(beyond), Evaluator(back, 2).evaluate(beyond))
    unlimited = Rig.from_arrays({**{k: np.asarray(v).reshape(-1) for k, v in rig.to_arrays().items()},
                                 "limit": np.array([0.0])})
    assert np.abs(Evaluator(unlimited, 2).evaluate(beyond)
                  - Evaluator(back, 2).evaluate(beyond)).max() > 1e-6 * rig.size


# ------------------------------------------------------------- layout and joints
def test_ring_tangents_are_exact_for_a_quadratic_limb():
    """Tangents d/ds at the rings come from the parabola through each ring and its
    neighbours: exact where the limb's rings lie on a quadratic in s (uneven spacing too)."""
    from odeskin.core import patches
    z = np.array([0.0, 0.1, 0.35, 0.5, 0.9, 1.2, 1.25, 1.6])
    ang = 2 * np.pi * np.arange(6) / 6
    r = 0.1 + 0.3 * z - 0.1 * z ** 2          # radius, quadratic in z (= s here)
    dr = 0.3 - 0.2 * z
    rings = np.stack([r[:, None] * np.cos(ang), r[:, None] * np.sin(ang),
                      np.broadcast_to(z[:, None], (8, 6))], axis=-1)
    want = np.stack([dr[:, None] * np.cos(ang), dr[:, None] * np.sin(ang), np.ones((8, 6))], axis=-1)
    s = patches.ring_parameter(rings)
    assert np.allclose(s, z)
    got = patches.tangents(rings, s, np.arange(8))
    assert np.abs(got - want).max() < 1e-12


def test_key_rings_sit_nearest_each_bones_middle_and_end_patches_follow_the_nearest_joint():
    from odeskin.core import patches
    rings, h, t, m = limbs.tube([1.0, 0.5, 0.8], n_rings=47, n_points=8, radius=0.1)
    L = patches.plan(rings, h, t)
    z = rings[:, 0, 2]
    mids = (h[:, 2] + t[:, 2]) / 2
    assert list(L.key_rings[1:-1]) == [int(np.argmin(abs(z - mz))) for mz in mids]
    assert L.key_rings[0] == 0 and L.key_rings[-1] == 46
    assert list(L.patch_joint) == [1, 1, 2, 2]   # the end patches lie inside bones 0 and 2
    # each joint's place in its patch, as a share of the patch's length
    for p in (1, 2):
        a, b = z[L.key_rings[p]], z[L.key_rings[p + 1]]
        assert L.joint_u[p] == pytest.approx((h[p, 2] - a) / (b - a), abs=1e-12)


def test_output_rings_subdivide_each_ring_interval_evenly():
    from odeskin.core import patches
    rings, h, t, m = limbs.tube([1.0, 0.6], n_rings=9, n_points=6, radius=0.1)
    rings[:, :, 2] = np.array([0, 0.1, 0.3, 0.6, 0.8, 1.0, 1.2, 1.5, 1.6])[:, None]
    L = patches.plan(rings, h, t)
    S = patches.sample(L, 4)
    s = L.s
    want = np.concatenate([np.linspace(a, b, 5)[:-1] for a, b in zip(s[:-1], s[1:])] + [[s[-1]]])
    assert np.allclose(S.row_s * s[-1], want)
    assert np.array_equal(S.ring_rows, np.arange(9) * 4)
    for r, (p, u) in enumerate(zip(S.row_patch, S.row_u)):
        a, b = s[L.key_rings[p]], s[L.key_rings[p + 1]]
        assert a - 1e-12 <= want[r] <= b + 1e-12
        assert u == pytest.approx((want[r] - a) / (b - a), abs=1e-12)


def test_version_0_profile_puts_weight_one_half_at_the_joint():
    from odeskin.core.joints import profile
    u = np.linspace(0, 1, 201)
    for ju in (0.2, 0.5, 0.7):
        for width in (1.0, 0.5):
            w = profile(u, ju, width, version=0)
            assert profile(ju, ju, width, version=0) == pytest.approx(0.5, abs=1e-12)
            assert w[0] == 0.0 and w[-1] == 1.0 and np.all(np.diff(w) >= -1e-12)
            # the power-law remap: u ** (log 1/2 / log ju), then a ramp of the given width
            t = np.clip((u ** (np.log(0.5) / np.log(ju)) - 0.5) / width + 0.5, 0, 1)
            assert np.allclose(w, t * t * (3 - 2 * t))
    # version 1 with a narrow ramp turns only around the joint
    w1 = profile(u, 0.3, 0.4)
    assert np.all(w1[u <= 0.3 - 0.4 * 0.3] == 0.0) and np.all(w1[u >= 0.3 + 0.4 * 0.7] == 1.0)


@settings(max_examples=30, deadline=None)
@given(rv=vec3, tr=vec3, scale=st.floats(0.2, 5.0), form=st.sampled_from(FORMS))
def test_uniform_scaling_of_the_skeleton_scales_the_skin(rv, tr, scale, form):
    """A similarity of every bone (a scaled armature) moves the skin by that similarity."""
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    ev = Evaluator(rig, 2)
    G = rigid(rv, tr)
    G[:3, :3] *= scale
    pose = limbs.bend_pose(m, h, [0, 0.7, -0.4])
    a, b = ev.evaluate(pose), ev.evaluate(G @ pose)
    assert np.abs(tf.apply(G, a) - b).max() <= 1e-9 * rig.size * max(scale, 1.0)


def test_a_bone_scaled_alone_keeps_its_joint_rotation():
    """Scale on one bone leaves the relative rotation of its joint not quite a rotation: the
    nearest rotation is taken, so the joint turns as it would unscaled."""
    from odeskin.core.joints import orthonormal
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    pose = limbs.bend_pose(m, h, [0, 0.6, 0.3])
    scaled = pose.copy()
    scaled[2, :3, :3] = scaled[2, :3, :3] @ np.diag([1.0, 1.5, 1.0])
    _, rv = rig.joints.motion(pose)
    _, rv_s = rig.joints.motion(scaled)
    assert np.abs(rv - rv_s).max() < 1e-9
    Q = tf.exp_rotation(np.array([[0.2, -0.4, 1.0]]))[0] @ np.diag([1.0, 2.0, 0.5])
    R = orthonormal(Q[None])[0]
    assert np.allclose(R @ R.T, np.eye(3)) and np.linalg.det(R) > 0


@pytest.mark.parametrize("angle", [np.pi, np.pi - 3e-5, np.pi - 2e-4])
def test_rotation_log_near_a_half_turn(angle):
    rng = np.random.default_rng(5)
    for _ in range(20):
        k = rng.normal(size=3)
        k /= np.linalg.norm(k)
        R = tf.exp_rotation(k * angle)
        rv = tf.log_rotation(R[None])[0]
        assert np.linalg.norm(rv) == pytest.approx(angle, abs=1e-9)
        assert np.abs(tf.exp_rotation(rv) - R).max() < 1e-9
        if angle < np.pi:  # the axis keeps its sign short of the half turn
            assert np.dot(rv, k) > 0


def test_storage_round_trip_keeps_formulation_and_profile():
    rings, h, t, m = limbs.tube([1.0, 0.6], n_rings=17, n_points=24, radius=0.15, bulge=0.35)
    for form in FORMS:
        rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form, blend_width=0.6)
        back = Rig.from_arrays({k: np.asarray(v).reshape(-1) for k, v in rig.to_arrays().items()})
        assert back.formulation == form and back.profile_version == 1 and back.blend_width == 0.6
        p = limbs.bend_pose(m, h, [0, 1.3])
        assert np.array_equal(Evaluator(rig, 2).evaluate(p), Evaluator(back, 2).evaluate(p))


@pytest.mark.parametrize("form", LINEAR_FORMS)
def test_a_pose_shapes_sculpt_scales_with_one_over_D(form):
    """Away from the key rings the curves are affine in 1/D, sculpt differences included:
    S(D) = S_inf + K / D for the interpolation model as for the linear one."""
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    pose_f = limbs.bend_pose(m, h, [0, 1.0])
    rig.set_pose_shape(sculpt(Evaluator(rig, 1).evaluate(pose_f), h), pose_f, "INTERPOLATION")
    ev = Evaluator(rig, 3)
    p = limbs.bend_pose(m, h, [0, 0.6])
    S1, S2, S4 = (ev.evaluate(p, D=d) for d in (1.0, 2.0, 4.0))
    assert np.abs((S1 - S2) - 2 * (S2 - S4)).max() <= 1e-9 * rig.size
    assert np.abs(S1 - S2).max() > 1e-4 * rig.size


def test_a_joint_the_pose_shape_does_not_bend_follows_the_most_bent_one():
    from odeskin.core import forces
    rings, h, t, m = limb(3)
    rig = Rig(rings, h, t, m, D_bind=1.0)
    pose_f = limbs.bend_pose(m, h, [0, 0.9, 0.0])  # only the first joint bends
    rig.set_pose_shape(sculpt(Evaluator(rig, 1).evaluate(pose_f), h), pose_f, "EXTRAPOLATION")
    _, rv = rig.joints.motion(limbs.bend_pose(m, h, [0, 0.45, 0.2]))
    r = forces.signed_ratios(rv, rig.joint_axis, rig.joint_theta)
    assert r[1] == pytest.approx(0.5, abs=1e-12) and r[2] == pytest.approx(0.5, abs=1e-12)


@pytest.mark.parametrize("form", FORMS)
def test_forces_at_the_output_rings_pass_through_the_curve_vertices(form):
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    ev = Evaluator(rig, 3)
    pose = limbs.bend_pose(m, h, [0, 0.8])
    F, Fr = ev.forces(pose), ev.row_forces(pose)
    L, S = rig.layout, ev.sampling
    # at an input ring the row's force is its curve vertex's force in the row's patch
    for k, r in enumerate(S.ring_rows):
        p = S.row_patch[r]
        slot = L.patch_slots[p].start + int(np.argmin(abs(L.slot_u[L.patch_slots[p]] - S.row_u[r])))
        assert np.abs(Fr[r] - F[slot]).max() <= 1e-12 * np.abs(F).max()
    # between two rings of one patch: on the segment between their forces
    k = next(k for k in range(len(rings) - 1) if k + 1 not in set(L.key_rings))
    r = S.ring_rows[k] + 1
    a, b = Fr[S.ring_rows[k]], Fr[S.ring_rows[k + 1]]
    assert np.abs(Fr[r] - (a + (b - a) / 3)).max() <= 1e-9 * np.abs(F).max()


@settings(max_examples=25, deadline=None)
@given(bends=st.lists(vec3, min_size=4, max_size=4), sub=st.sampled_from([1, 3, 16]),
       scale=st.floats(0.5, 2.0), D=st.floats(0.3, 3.0), twists=st.lists(vec3, min_size=4, max_size=4))
def test_elbow_per_joint_basis_matches_the_full_solve(bends, sub, scale, D, twists):
    """ELBOW with the linear model solves only its joints' patches, from a basis affine in
    the two bones' motions and the tangent scale, and carries every other row rigidly; the
    full world-space solve (the path every pose-shape model takes) must give the same skin,
    across three joints, bends to 170 degrees, each bone twisted about its own axis, a scaled
    armature and another D."""
    rings, h, t, m = limb(4, n_rings=21)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW")
    fast, full = Evaluator(rig, sub), Evaluator(rig, sub)
    full._elbow.general = True
    S = np.diag([scale, scale, scale, 1.0])
    for rv, tv in zip(bends, twists):
        rv = np.clip(np.asarray(rv), -1.7, 1.7)
        pose = S @ limbs.bend_pose(m, h, [0.0, rv[0], rv[1], rv[2]], axis=(1.0, 0.3 * rv[2], 0.0))
        for j, a in zip((1, 2, 3), np.clip(np.asarray(tv), -3.0, 3.0)):
            T = np.eye(4)
            T[:3, :3] = tf.exp_rotation(np.array([0.0, a, 0.0]))  # about the bone's own axis (its Y)
            pose[j] = pose[j] @ T
        a, b = fast.evaluate(pose, D), full.evaluate(pose, D)
        assert np.abs(a - b).max() <= 1e-9 * rig.size * scale
        assert np.allclose(fast._elbow.pressure, full._elbow.pressure, rtol=1e-7, atol=1e-12)


@pytest.mark.parametrize("D", [0.0916, 7.5])
def test_elbow_skin_is_the_same_whatever_the_rigidity_it_is_bound_with(D):
    """Bind reproduces the rings at any stiffness, and so must the elbow's bent joint: its
    pressure is found per unit D (the secant's first step along the response to a pressure
    of D), so a rig bound with another D gives the same skin, through the contact, to 150
    degrees."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    a = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    b = Evaluator(Rig(rings, h, t, m, D_bind=D, formulation="ELBOW"), 2)
    for deg in (30, 90, 120, 150):
        pose = limbs.bend_pose(m, h, [0.0, np.radians(deg)])
        assert np.abs(a.evaluate(pose) - b.evaluate(pose)).max() <= 1e-9 * a.rig.size
        assert np.allclose(a._elbow.pressure, b._elbow.pressure, rtol=1e-9, atol=1e-12)


def _bend_sweep(lo, hi, step):
    """The bench limb's Elbow skin bent from lo to hi degrees in small steps: the largest
    move of any vertex from one step to the next, and the median of those moves."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    prev, moves = None, []
    for deg in np.arange(lo, hi, step):
        X = ev.evaluate(limbs.bend_pose(m, h, [0.0, np.radians(deg)]))
        if prev is not None:
            moves.append(np.abs(X - prev).max())
        prev = X
    return max(moves), float(np.median(moves))


@pytest.mark.parametrize("lo, hi", [(0, 65), (65, 125), (125, 145), (145, 160)])
def test_elbow_skin_moves_smoothly_as_the_joint_bends(lo, hi):
    """Bent a quarter of a degree at a time, no vertex of the skin jumps: the largest move
    from one step to the next stays within a few times the typical one (a vertex the contact
    sent to the other side of a bone would move by a good part of the limb's radius)."""
    largest, typical = _bend_sweep(lo, hi, 0.25)
    assert largest <= 5.0 * typical


LIMIT = ("from about 115 degrees the bones meet near the bisecting plane: the crease's wall holds skin "
         "there nearer them than the keep-out")


@pytest.mark.parametrize("degrees, offset, axis", [
    (60, 0.0, (1, 0, 0)), (90, 0.0, (1, 0, 0)), (115, 0.0, (1, 0, 0)),
    # the bones 80 mm off the limb's centre, bent towards that side: here the keep-out holds
    # the skin (without it the skin comes to 29 % of its rest clearance)
    (90, 0.08, (0, 1, 0)), (115, 0.08, (0, 1, 0)),
    pytest.param(120, 0.0, (1, 0, 0), marks=pytest.mark.xfail(strict=True, reason=LIMIT)),
    pytest.param(150, 0.0, (1, 0, 0), marks=pytest.mark.xfail(strict=True, reason=LIMIT))])
def test_elbow_skin_keeps_half_its_rest_clearance_from_the_joints_bones(degrees, offset, axis):
    """The elbow's keep-out: no skin vertex comes nearer either bone of the joint than half
    the skin's rest clearance from that bone (BONE_CLEARANCE)."""

    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3, axis_offset=offset)
    pose = limbs.bend_pose(m, h, [0.0, np.radians(degrees)], axis=axis)
    assert np.all(_bone_clearance_share(rings, h, t, m, pose) >= 0.5 * (1 - 1e-9))  # half, as documented


def _bone_clearance_share(rings, h, t, m, pose, keep_out=True):
    """The least distance of the Elbow skin (resolution 2) from each bone of a two-bone limb
    at `pose`, over its rest value; without the bones' keep-out when keep_out is False."""
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    if not keep_out:
        def none(X, Mrel, f):  # the step's bookkeeping, with no push
            f["moved"] = [s.own | f["hit"][i] for i, s in enumerate(f["sides"])]
            f["touched"] = [bool(f["hit"][i].any()) for i in range(len(f["sides"]))]
        ev._elbow._keep_out = none

    def clearance(X, p, b):
        a, z = tf.apply(p[b] @ np.linalg.inv(m[b]), np.array([h[b], t[b]]))
        P = X.reshape(-1, 3)
        u = np.clip((P - a) @ (z - a) / ((z - a) @ (z - a)), 0.0, 1.0)
        return np.linalg.norm(P - (a + u[:, None] * (z - a)), axis=1).min()
    rest, X = ev.evaluate(m), ev.evaluate(pose)
    return np.array([clearance(X, pose, b) / clearance(rest, m, b) for b in (0, 1)])


def test_the_keep_out_moves_the_skin_off_a_bone_just_far_enough():
    """Bent 115 degrees, the bench limb's crease comes to 49 % of the skin's rest clearance
    from its bones without the keep-out; with it, the skin nearest each bone is pushed out to
    half its rest clearance and no further (flesh moved off a bone just clear of it).  With
    its bones 100 mm off the limb's centre and bent towards them by 120 degrees, where the
    crease's wall holds the skin nearer than that, the skin without the keep-out touches the
    bones (under 1 % of its rest clearance) and with it stays clear by a few per cent.  An
    armature scaled in the scene scales the keep-out with it."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    pose = limbs.bend_pose(m, h, [0.0, np.radians(115.0)])
    assert np.all(_bone_clearance_share(rings, h, t, m, pose, keep_out=False) < 0.495)
    assert np.abs(_bone_clearance_share(rings, h, t, m, pose) - 0.5).max() <= 1e-6
    G = np.eye(4)  # the armature object scaled 3 times (and turned, moved): 3 times as far
    G[:3, :3] = tf.exp_rotation(np.array([0.3, -0.2, 0.5])) * 3.0
    G[:3, 3] = (0.4, -1.0, 2.0)
    assert np.abs(_bone_clearance_share(rings, h, t, m, G @ pose) / 3.0 - 0.5).max() <= 1e-6
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3, axis_offset=0.1)
    pose = limbs.bend_pose(m, h, [0.0, np.radians(120.0)], axis=(0, -1, 0))
    assert np.all(_bone_clearance_share(rings, h, t, m, pose, keep_out=False) < 0.01)
    assert np.all(_bone_clearance_share(rings, h, t, m, pose) > 0.02)


def _two_sculpts(form, bends=(0.7, 1.4)):
    rings, h, t, m = limb(2)
    rig = Rig(rings, h, t, m, D_bind=1.0, formulation=form)
    shapes = []
    for k, b in enumerate(bends):
        pose = limbs.bend_pose(m, h, [0, b])
        base = Evaluator(rig, 1).evaluate(pose)
        shapes.append((sculpt(base, h, amount=0.03 * (k + 1)), pose))
    return rig, h, m, shapes


@pytest.mark.parametrize("form", FORMS)
def test_several_poses_are_each_exact_and_the_skin_is_continuous_between(form):
    rig, h, m, shapes = _two_sculpts(form)
    rig.set_pose_shapes(shapes, "SEVERAL_POSES")
    ev = Evaluator(rig, 1)
    for rings, pose in shapes:
        assert np.abs(ev.evaluate(pose) - rings).max() <= 1e-9 * rig.size
    assert np.abs(ev.evaluate(m) - rig.rest_rings).max() <= 1e-9 * rig.size
    # continuous: small steps of the bend make small steps of the skin, through both poses
    theta = np.linspace(0.0, 2.0, 201)
    X = np.stack([ev.evaluate(limbs.bend_pose(m, h, [0, a])) for a in theta])
    steps = np.abs(np.diff(X, axis=0)).max(axis=(1, 2, 3))
    assert steps.max() <= 5 * np.median(steps) + 1e-12
    # and it differs from one sculpt only: the second sculpt is not the first's extrapolation
    one = Rig(rig.rest_rings, rig.heads, rig.tails, rig.rest_pose, 1.0, formulation=form)
    one.set_pose_shapes(shapes[:1], "SEVERAL_POSES")
    assert np.abs(Evaluator(one, 1).evaluate(shapes[1][1]) - shapes[1][0]).max() > 1e-3 * rig.size


@pytest.mark.parametrize("form", LINEAR_FORMS)
def test_several_poses_with_one_pose_is_the_extrapolation_model(form):
    rig, h, m, shapes = _two_sculpts(form)
    a = Rig(rig.rest_rings, rig.heads, rig.tails, rig.rest_pose, 1.0, formulation=form)
    b = Rig(rig.rest_rings, rig.heads, rig.tails, rig.rest_pose, 1.0, formulation=form)
    a.set_pose_shapes(shapes[:1], "SEVERAL_POSES", limit=2.0)
    b.set_pose_shape(*shapes[0], "EXTRAPOLATION", limit=2.0)
    for bend in (0.0, 0.3, 0.7, 1.1, 1.6, 2.4):
        pose = limbs.bend_pose(m, h, [0, bend])
        assert np.abs(Evaluator(a, 1).evaluate(pose) - Evaluator(b, 1).evaluate(pose)).max() <= 1e-9 * rig.size


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.1, 2.6), min_size=2, max_size=4, unique=True),
       st.lists(st.floats(-2.6, -0.1), min_size=0, max_size=2, unique=True),
       st.floats(-1.0, 1.0), st.floats(-1.0, 1.0))
def test_several_poses_blend_smoothly_and_follow_a_field_growing_with_the_squared_angle(up, down, a, b):
    """The weights of several pose shapes: 1 at a pose's own angle and 0 at the others'; on
    each side of rest a field that grows as a theta + b theta^2 (a crease deepening with the
    square of the bend) sampled at the poses is given back at every angle between rest and the
    last pose; the weights' slope is the same either side of each pose (no jump in the skin's
    speed as the joint passes a sculpt); past the Limit they hold."""
    from hypothesis import assume
    from odeskin.core import forces
    knots = np.array(sorted(up) + sorted(down))
    for side in (1.0, -1.0):  # poses apart from each other and from rest
        x = np.sort(side * knots[side * knots > 0])
        assume(len(x) == 0 or np.diff(np.concatenate([[0.0], x])).min() >= 0.05)
    W = forces.piecewise_weights(knots, knots)
    assert np.allclose(W, np.eye(len(knots)), atol=1e-12)
    q = lambda t: a * t + b * t * t  # noqa: E731
    for side in (1.0, -1.0):
        x = side * knots[side * knots > 0]
        if len(x) == 0:
            assert not forces.piecewise_weights(side * np.array([0.5, 1.0]), knots).any()
            continue
        theta = side * np.linspace(0.0, x.max(), 97)
        W = forces.piecewise_weights(theta, knots)
        if len(x) == 1:  # one pose on a side: the paper's straight blend
            assert np.allclose(W[side * knots > 0][0], theta / knots[side * knots > 0][0], atol=1e-12)
            continue
        assert np.allclose(q(knots) @ W, q(theta), atol=1e-9)
        for k in x:  # slopes either side of each pose
            e = 1e-6
            Wl, W0, Wr = (forces.piecewise_weights(side * np.array([k + d]), knots)[:, 0] for d in (-e, 0, e))
            assert np.allclose((W0 - Wl) / e, (Wr - W0) / e, atol=1e-4 * (1 + np.abs(W0 - Wl).max() / e))
    hi = knots.max()
    held = forces.piecewise_weights(np.array([1.5 * hi, 2.0 * hi, 3.0 * hi]), knots, limit=1.5)
    assert np.allclose(held, held[:, :1])


def test_several_poses_skin_passes_a_sculpted_pose_without_a_kink():
    """The skin's own speed as the joint bends through the first of two sculpted poses is the
    same just before and just after it: piecewise linear weights (a kink at every sculpt)
    would change it by the difference of the two pieces' slopes."""
    rig, h, m, shapes = _two_sculpts("JOINT_FRAME")
    rig.set_pose_shapes(shapes, "SEVERAL_POSES")
    ev = Evaluator(rig, 1)
    X = lambda b: ev.evaluate(limbs.bend_pose(m, h, [0, b]))  # noqa: E731
    e = 1e-4
    left, right = (X(0.7) - X(0.7 - e)) / e, (X(0.7 + e) - X(0.7)) / e
    assert np.abs(right - left).max() <= 0.02 * np.abs(left).max()


def test_several_poses_survive_storage_and_refuse_two_poses_at_one_bend():
    rig, h, m, shapes = _two_sculpts("JOINT_FRAME")
    rig.set_pose_shapes(shapes, "SEVERAL_POSES", limit=1.5)
    back = Rig.from_arrays(rig.to_arrays())
    assert back.model == "SEVERAL_POSES" and len(back.more) == 1 and back.limit == 1.5
    for bend in (0.35, 1.0, 1.9, 2.5):
        pose = limbs.bend_pose(m, h, [0, bend])
        assert np.array_equal(Evaluator(back, 1).evaluate(pose), Evaluator(rig, 1).evaluate(pose))
    with pytest.raises(RigError, match="same angle"):
        rig.set_pose_shapes([shapes[0], shapes[0]], "SEVERAL_POSES")
    with pytest.raises(RigError, match="takes one pose shape"):
        rig.set_pose_shapes(shapes, "INTERPOLATION")


def _ring_area(P):
    Q = P - P.mean(axis=0)
    return 0.5 * np.linalg.norm(np.cross(Q, np.roll(Q, -1, axis=0)).sum(axis=0))


def test_the_creases_wall_gives_back_beside_it_the_area_it_takes_from_a_ring():
    """A ring flattened by the wall gets area back at its points clear of the wall only,
    outward in its plane, and never more than it lost; a row the wall barely moved and a row
    at the joint are left as they are."""
    from odeskin.core import elbow

    C, a = 48, 0.1
    th = np.linspace(0.0, 2 * np.pi, C, endpoint=False)
    ring = np.stack([np.cos(th), np.sin(th), np.zeros(C)], axis=1)  # unit circle; plane normal +y
    wall = 0.5
    pressed = ring.copy()
    pressed[:, 1] = np.minimum(pressed[:, 1], wall)  # flattened against the wall
    Y0 = np.repeat(elbow._cm(ring[None]), 3, axis=1)  # three rows (3, 3, C + 1)
    Y = np.repeat(elbow._cm(pressed[None]), 3, axis=1)
    barely = ring.copy()
    barely[:, 1] = np.minimum(barely[:, 1], 1.0 - 0.05 * a)  # moved by under a tenth of a
    Y[:, 1] = elbow._cm(barely[None])[:, 0]  # wall width (half of it): given nothing
    side = elbow._Side(None, np.ones((3, 1)), np.array([False, False, True]),
                       np.full((3, C + 1), wall / a) * a, a, np.ones(2))
    side.wall = np.full((3, C + 1), wall)
    dist = Y[1].copy()  # the signed distance from the plane y = 0 (n = +y)
    before = Y.copy()
    g = Y[1] - Y0[1]
    elbow.Elbow._restore(np.array([0.0, 1.0, 0.0]), Y, side, dist, g, 1.0)
    A0, A1 = _ring_area(ring), _ring_area(pressed)
    got = [_ring_area(Y[:, r, :-1].T) for r in range(3)]
    assert A1 < got[0] <= A0 + 1e-12
    assert got[2] == A1  # the row at the joint
    np.testing.assert_array_equal(Y[:, 1:], before[:, 1:])
    move = (Y[:, 0, :-1] - before[:, 0, :-1]).T
    near = pressed[:, 1] > wall - 1.5 * a  # within 1.5 widths of the wall
    assert np.all(move[near] == 0.0) and np.any(move[~near] != 0.0)
    radial = pressed - pressed.mean(axis=0)
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    along = (move * radial).sum(axis=1)
    assert np.all(along >= 0.0)
    np.testing.assert_allclose(move, along[:, None] * radial, atol=1e-15)  # outward, in the plane


def test_elbow_crease_room_widens_the_band_the_crease_keeps_clear():
    """The soft wall is at least the crease room wide (room for a coarser mesh the skin drives
    to follow the crease): with room the skin squeezed against the plane bisecting a 120 degree
    bend lies further from it, on both sides, and without room as before."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15, bulge=0.3)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    pose = limbs.bend_pose(m, h, [0.0, np.radians(120.0)])
    plain = ev.evaluate(pose)
    M = pose[1] @ np.linalg.inv(m[1])
    n = np.array([0.0, 0.0, 1.0]) + M[:3, 2]
    n /= np.linalg.norm(n)
    J = np.array([0.0, 0.0, 1.0])

    def crease_band(X):  # the mean distance from the plane of the skin within 0.1 m of it
        d = np.abs((X.reshape(-1, 3) - J) @ n)
        return d[d < 0.1].mean()

    ev.crease_room = 0.12
    roomy = ev.evaluate(pose)
    assert crease_band(roomy) > crease_band(plain) + 0.005
    ev.crease_room = 0.0
    assert np.abs(ev.evaluate(pose) - plain).max() <= 1e-12


def test_elbow_presses_across_the_bend_more_than_along_the_joints_axis():
    """The joint's pressure weight is 1 + k (2 cos^2 a - 1), a the angle of a posed normal
    from the direction across the bend (in the bend plane, normal to the bisecting plane): on
    the ring at the joint, turned halfway, 1 + k on the inside and outside of the bend, 1 - k
    on its sides, near 1 on average (0.97, 0.93, 0.87 at 60, 90, 120 degrees); towards the
    key rings, whose normals lean out of the bisecting plane by up to half the bend, at most
    1 + k cos(bend).  It comes in with the bend (all 1 on a straight limb), as the square of
    the distance between the two bones' unit directions, all in by 30 degrees between them:
    k sin^2(bend / 2) / sin^2(15 degrees) below 30."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=33, n_points=32, radius=0.15)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    E, k = ev._elbow, 0.4  # the documented share across the bend
    ev.evaluate(m)
    assert np.abs(E.weight - 1.0).max() <= 1e-12
    for deg in (15.0, 40.0, 60.0, 90.0, 120.0):
        ev.evaluate(limbs.bend_pose(m, h, [0.0, np.radians(deg)]))  # about x: the bend plane is y-z
        kd = k * min(np.sin(np.radians(deg) / 2) ** 2 / np.sin(np.radians(15.0)) ** 2, 1.0)
        w_slot = E.w_slot[E.jslots]
        mid = np.abs(w_slot - 0.5) < 1e-9  # the ring at the joint
        assert mid.any()
        radial = rings[E.rig.layout.slot_ring[E.jslots][mid]]
        radial = radial - radial.mean(axis=1, keepdims=True)
        cos = radial[..., 1] / np.linalg.norm(radial, axis=2)  # the across direction is +-y there
        # (the normals turn by eq. 1's blend of the two bones' rotations, which keeps those
        # in the bend plane and those along the joint's axis, and bends the others)
        inout, sides = np.abs(np.abs(cos) - 1.0) < 1e-9, np.abs(cos) < 1e-9
        assert inout.sum() == 2 * len(radial) and sides.sum() == 2 * len(radial)
        assert np.abs(E.weight[mid][inout] - (1.0 + kd)).max() <= 1e-9
        assert np.abs(E.weight[mid][sides] - (1.0 - kd)).max() <= 1e-9
        assert np.abs(E.weight[mid].mean(axis=1) - 1.0).max() <= 0.15  # 0.97, 0.93, 0.87
        ends = (w_slot < 1e-9) | (w_slot > 1 - 1e-9)
        assert E.weight[ends].max() <= 1.0 + kd * np.cos(np.radians(deg)) + 1e-9
        assert E.weight.min() >= 1.0 - kd - 1e-9


def test_the_sliced_arm_keeps_its_crease_in_order_along_the_wall():
    """The MakeHuman arm as Rings from Mesh slices it, its elbow bent 90 to 102 degrees
    between its bones: the skin squeezed against the crease's wall is put in order along the
    wall as well as along its normal (nearer the joint across the bend as it comes nearer the
    joint along the limb), so no two faces cross (left out of order along the wall, the skin
    crosses itself in 16 and 20 pairs at 90 and 96 degrees)."""
    from tests.kit import contact, makehuman as mh
    ev, elbow = mh.sliced_arm()
    assert [contact.grid_crossings(ev.evaluate(elbow(d))) for d in (90, 93, 96, 99, 102)] == [0] * 5


def test_the_sliced_leg_bent_past_120_degrees_does_not_cross_itself():
    """The MakeHuman leg as Rings from Mesh slices it, its knee bent 120 and 125 degrees
    between its bones: no two faces cross.  The chain's twist joint inside the thigh has
    contact rows that reach the knee's; its push off the thigh bone once carried them across
    the knee's wall (4 pairs at each angle)."""
    from tests.kit import contact, makehuman as mh
    ev, knee = mh.sliced_leg()
    assert [contact.grid_crossings(ev.evaluate(knee(d))) for d in (110, 120, 125)] == [0, 0, 0]


def test_elbow_pressure_holds_as_a_strongly_bent_joint_closes():
    """Flesh does not give up its volume as an elbow closes: bent from 110 to 150 degrees
    between its bones, the MakeHuman arm's elbow keeps a pressure within a factor of two of
    its value at 110, and its patch at least 94 % of its rest volume (where the crease's give
    made the pressed volume grow faster than the secant's bounded slope allowed, the
    pressure fell to 0 from 130 degrees and the patch kept 62 %; where it grew faster than
    the chord between the secant's two pressures, the chord's root kept 81 % at 150)."""
    from tests.kit import makehuman as mh
    ev, elbow = mh.sliced_arm()
    rest = ev.evaluate(ev.rig.rest_pose)
    r0, r1 = ev._elbow.seg[1]
    v0 = metrics.closed_volume(rest[r0:r1 + 1])
    ev.evaluate(elbow(110))
    p110 = ev._elbow.pressure[1]
    assert p110 > 0.0
    for deg in (120, 130, 140, 150):
        X = ev.evaluate(elbow(deg))
        assert 0.5 * p110 <= ev._elbow.pressure[1] <= 2.0 * p110, deg
        assert metrics.closed_volume(X[r0:r1 + 1]) >= 0.94 * v0, deg


@pytest.mark.parametrize("room", [0.0, 0.014])
def test_a_forearm_laid_on_its_upper_arm_keeps_the_arms_volume(room):
    """The MakeHuman arm bent 135 and 150 degrees between its bones, with no crease room or
    the 14 mm the driven body needs: the whole arm keeps its volume to within 5 %.  Beyond the
    elbow's key rings the forearm and upper arm lie on each other, where no pressure reaches;
    flesh pressed on the wall there bulges beside it, all of it (given back over the whole
    ring, part of it landed on the wall, and the arm kept 88 % at 150 with the room)."""
    from tests.kit import makehuman as mh
    ev, elbow = mh.sliced_arm()
    ev._elbow.room = room
    rest = metrics.closed_volume(ev.evaluate(ev.rig.rest_pose))
    for deg in (135, 150):
        assert metrics.closed_volume(ev.evaluate(elbow(deg))) >= 0.95 * rest, deg


def test_elbow_pressure_does_not_draw_a_strongly_bent_joint_in():
    """Past about 130 degrees the MakeHuman arm's crease gives back more volume than the
    pressure adds, and the secant's bounded slope stepped past 0 to a pressure that drew the
    elbow in (to -98 at 154 degrees, the elbow's tip through the skin): the pressure that keeps
    the volume lies between 0 and the secant's first step, and is kept there."""
    from tests.kit import makehuman as mh
    ev, elbow = mh.sliced_arm()
    for deg in range(90, 156, 8):
        ev.evaluate(elbow(deg))
        assert ev._elbow.pressure[1] >= 0.0, deg
