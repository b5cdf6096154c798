"""Compiled playback's maths (odeskin.core.compiled), without Blender: the swing-twist channels,
the hat basis and its driver expressions, linear blending, the rest-space corrective and the fit.
Blender's own driver values are checked against these in tests/blender/test_compiled.py."""
import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from odeskin.core import Evaluator, Rig, compiled as cc
from tests.kit import limbs

angles = st.floats(-math.pi, math.pi, allow_nan=False)
swings = st.floats(0.0, math.radians(175), allow_nan=False)
twists = st.floats(-math.radians(175), math.radians(175), allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(d=angles, s=swings, t=twists)
def test_channels_give_back_the_swing_and_twist_a_rotation_was_made_of(d, s, t):
    ch = cc.swing_twist_channels(cc.from_swing_twist(d, s, t)[None])[0]
    assert ch[3] == pytest.approx(s, abs=1e-6)  # swing angle
    assert ch[2] == pytest.approx(t, abs=1e-6)  # twist about Y
    if s > 1e-3:  # the swing axis (cos d, 0, sin d), read through 2 asin of the quaternion's x, z
        phi = math.atan2(math.sin(ch[1] / 2), math.sin(ch[0] / 2))
        assert abs(math.remainder(phi - d, 2 * math.pi)) <= 1e-5


def test_a_pure_swing_about_x_reads_as_blender_documents():
    """ROT_X = 2 asin(q.x) of the swing (a swing of 60 degrees about X reads 60 degrees)."""
    ch = cc.swing_twist_channels(cc.rotation([1, 0, 0], math.radians(60))[None])[0]
    assert np.allclose(ch, [math.radians(60), 0.0, 0.0, math.radians(60)], atol=1e-12)


BASES = [cc.Basis(), cc.Basis(math.radians(120), math.radians(40), 6, 0.3, math.radians(60), math.radians(30)),
         cc.Basis(math.radians(90), math.radians(30), 1, 0.5, 0.0, 1.0)]
TWIST_ONLY = [cc.Basis(math.radians(5), math.radians(5), 1, 0.0, math.radians(50), math.radians(50), swings=False),
              cc.Basis(math.radians(5), math.radians(5), 1, 0.0, math.radians(90), math.radians(30), swings=False)]


@pytest.mark.parametrize("basis", BASES + TWIST_ONLY)
def test_each_key_is_one_at_its_own_node_and_zero_at_the_others(basis):
    R = cc.node_poses(basis, 1)[:, 0]
    W = basis.weights(cc.swing_twist_channels(R))
    assert np.abs(W - np.eye(len(basis))).max() <= 1e-5  # the constants are rounded to 7 digits


@pytest.mark.parametrize("basis", BASES)
def test_weights_are_a_partition_of_unity_away_from_rest_and_zero_at_rest(basis):
    """Hats: in [0, 1], at most 8 not zero, summing to 1 once the joint is bent past the first
    ring or twisted past the first twist node (the rest pose itself is no key: its corrective is
    zero), and clamped beyond the range."""
    rng = np.random.default_rng(1)
    n = 400
    d = rng.uniform(-np.pi, np.pi, n)
    s = rng.uniform(basis.rings[0], basis.swing_limit * 1.15, n)  # past the limit too
    t = rng.uniform(-1.2, 1.2, n) * max(basis.twist_limit, 1e-9)
    W = basis.weights(cc.swing_twist_channels(cc.from_swing_twist(d, s, t)))
    assert W.min() >= 0 and W.max() <= 1 + 1e-9
    assert (W > 0).sum(axis=1).max() <= 8
    assert np.allclose(W.sum(axis=1), 1.0, atol=1e-5)
    assert np.abs(basis.weights(cc.swing_twist_channels(np.eye(3)[None]))).max() == 0.0


@pytest.mark.parametrize("basis", TWIST_ONLY)
def test_a_joint_that_only_twists_has_twist_keys_alone(basis):
    """A twist bone's basis: keys at the twist nodes other than 0 only, weighed by the twist
    alone whatever the small swing, zero at rest and untwisted, in [0, 1]; with its nodes at
    the twist's extremes a frame has at most one key not zero, with more at most two."""
    assert all(k[0] == "T" for k in basis.keys()) and len(basis) == len(basis.twists)
    assert all(basis.variables(k[0]) == ("t",) for k in basis.keys())
    rng = np.random.default_rng(4)
    n = 300
    t = rng.uniform(-1.2, 1.2, n) * basis.twist_limit
    a = basis.weights(cc.swing_twist_channels(cc.from_swing_twist(rng.uniform(-np.pi, np.pi, n),
                                                                  rng.uniform(0, basis.swing_limit, n), t)))
    b = basis.weights(cc.swing_twist_channels(cc.from_swing_twist(np.zeros(n), np.zeros(n), t)))
    assert np.allclose(a, b, atol=1e-9)
    assert a.min() >= 0.0 and a.max() <= 1.0 + 1e-9
    assert (a > 0).sum(axis=1).max() <= (1 if len(basis.twists) == 2 else 2)
    assert np.abs(basis.weights(cc.swing_twist_channels(np.eye(3)[None]))).max() == 0.0


def _eval_expression(expr, x, z, t, w):
    """A driver expression evaluated with Python's math module: the simple-expression
    functions have these meanings (Blender's BLI_expr_pylike_eval)."""
    env = {"max": max, "min": min, "abs": abs, "fmod": math.fmod, "atan2": math.atan2, "sin": math.sin,
           "x": x, "z": z, "t": t, "w": w, "__builtins__": {}}
    return eval(expr, env)


@pytest.mark.parametrize("basis", BASES + TWIST_ONLY)
def test_driver_expressions_compute_the_same_weights(basis):
    rng = np.random.default_rng(2)
    R = cc.from_swing_twist(rng.uniform(-np.pi, np.pi, 30), rng.uniform(0, 2.8, 30), rng.uniform(-2, 2, 30))
    ch = cc.swing_twist_channels(R)
    W = basis.weights(ch)
    exprs = basis.expressions()
    assert all(len(e) <= 256 for e in exprs)  # Blender's limit on a driver expression
    for i, (x, z, t, w) in enumerate(ch):
        got = [_eval_expression(e, x, z, t, w) for e in exprs]
        assert np.allclose(got, W[i], atol=1e-12)


def test_linear_blending_is_blenders_sum_of_bone_motions():
    rng = np.random.default_rng(3)
    V, B = 50, 3
    rest = rng.normal(size=(V, 3))
    W = rng.random((V, B)) * (rng.random((V, B)) > 0.3)
    W[0] = 0.0  # no weight: the point stays
    motions = np.stack([np.eye(4)] * B)
    for b in range(B):
        motions[b, :3, :3] = cc.rotation(rng.normal(size=3), rng.uniform(0, 3))
        motions[b, :3, 3] = rng.normal(size=3)
    L, M = cc.lbs(rest, W, motions)
    for v in range(V):  # the sum written out point by point
        tot = W[v].sum()
        if tot <= 1e-4:
            assert np.allclose(L[v], rest[v]) and np.allclose(M[v], np.eye(3))
            continue
        want = sum(W[v, b] / tot * (motions[b, :3, :3] @ rest[v] + motions[b, :3, 3]) for b in range(B))
        assert np.allclose(L[v], want)
        assert np.allclose(M[v], sum(W[v, b] / tot * motions[b, :3, :3] for b in range(B)))


def test_blending_the_corrected_rest_point_gives_the_target_exactly():
    rng = np.random.default_rng(4)
    rest = rng.normal(size=(20, 3))
    W = rng.random((20, 2)) + 0.1
    motions = np.stack([np.eye(4)] * 2)
    motions[1, :3, :3] = cc.rotation([0, 0, 1], 1.9)
    L, M = cc.lbs(rest, W, motions)
    P = L + rng.normal(scale=0.05, size=L.shape)  # any skin
    delta = cc.rest_delta(P, L, M)
    assert np.allclose(cc.lbs(rest + delta, W, motions)[0], P, atol=1e-12)


def test_fit_recovers_shapes_the_data_was_made_from_and_keeps_none_for_noise():
    rng = np.random.default_rng(5)
    basis = cc.Basis(math.radians(120), math.radians(60), 4, 0.0, math.radians(60), math.radians(60))
    R = cc.sample_poses(300, 1, basis.swing_limit, basis.twist_limit, seed=6)[:, 0]
    Wk = basis.weights(cc.swing_twist_channels(R))
    B_true = rng.normal(size=(len(basis), 40, 3))
    D = np.einsum("nk,kvi->nvi", Wk, B_true)
    M = np.broadcast_to(np.eye(3), D.shape + (3,)).copy()
    B, ridge, valid, plain = cc.fit_validated(Wk, D, M, D)
    assert np.abs(B - B_true).max() <= 1e-3 and valid <= 1e-3 * plain
    # poses kept back that contradict the fitted ones: every ridge makes them worse than no
    # shapes at all, so none are kept
    kept = np.arange(len(R)) % 5 == 1
    contra = np.where(kept[:, None, None], -D, D)
    B, ridge, valid, plain = cc.fit_validated(Wk, contra, M, contra, kept=kept)
    assert ridge == np.inf and not B.any() and valid == plain


def test_a_pose_whose_skin_was_thrown_off_the_limb_is_found_and_rest_is_kept():
    rng = np.random.default_rng(7)
    L = rng.normal(size=(50, 30, 3))
    P = L + rng.normal(scale=0.01, size=L.shape) * rng.uniform(0.5, 2.0, (50, 1, 1))  # ordinary poses
    assert not cc.failed_solves(P, L, 5.0).any()
    P[17, 3] += 10.0  # one vertex 10 m off: a failed solve
    P[0] = L[0] + 10.0  # the rest pose is never left out
    bad = cc.failed_solves(P, L, 5.0)
    assert bad.tolist() == [i == 17 for i in range(50)]
    assert not cc.failed_solves(P * 1e-4, L * 1e-4, 5.0)[1:17].any()  # relative: any scale


def test_the_whole_compile_in_numpy_reproduces_the_live_skin_at_rest_and_beats_blending():
    """The bench limb's live Elbow skin as the teacher: the correctives fitted on sampled poses
    leave the rest pose exact and, at poses never sampled, most of what blending misses gone."""
    rings, h, t, m = limbs.tube([1.0, 1.0], n_rings=13, n_points=16, radius=0.15, bulge=0.3)
    ev = Evaluator(Rig(rings, h, t, m, D_bind=1.0, formulation="ELBOW"), 2)
    W = cc.patch_weights(ev)
    assert np.allclose(W.sum(axis=1), 1.0)
    rest = ev.evaluate(m).reshape(-1, 3)
    basis = cc.Basis(math.radians(150), math.radians(50), 8, 0.0, math.radians(90), math.radians(90))

    def data(R):
        P, L, M = [], [], []
        for r in R:
            pose = cc.chain_pose(m, r)
            P.append(ev.evaluate(pose).reshape(-1, 3))
            lb, mb = cc.lbs(rest, W, pose @ np.linalg.inv(m))
            L.append(lb)
            M.append(mb)
        return np.array(P), np.array(L), np.array(M)
    R = cc.sample_poses(500, 1, basis.swing_limit, basis.twist_limit, seed=0)
    R[0] = np.eye(3)
    P, L, M = data(R)
    Wk = basis.weights(cc.swing_twist_channels(R[:, 0]))
    B, *_ = cc.fit_validated(Wk, cc.rest_delta(P, L, M), M, P - L)
    Rt = cc.sample_poses(40, 1, math.radians(140), math.radians(90), seed=99)
    Rt[0] = np.eye(3)
    Pt, Lt, Mt = data(Rt)
    Ct = Lt + np.einsum("nvij,nvj->nvi", Mt, np.einsum("nk,kvi->nvi", basis.weights(cc.swing_twist_channels(Rt[:, 0])), B))
    assert np.abs(Ct[0] - Pt[0]).max() <= 1e-12  # rest: no key is on
    err_c = np.sqrt(np.mean(np.sum((Ct - Pt) ** 2, axis=-1)))
    err_l = np.sqrt(np.mean(np.sum((Lt - Pt) ** 2, axis=-1)))
    assert err_c <= 0.5 * err_l, (err_c, err_l)


HINGE = cc.Basis(math.radians(85), math.radians(17), 1, 0.4, 0.0, 1.0)


def _hinge_shapes(rng, n_points=50, spread=0.0):
    """Ring shapes of a crease that deepens with the angle (s_i U), and a second shape mixed in
    by `spread`: a hinge whose crease changes its form as it closes."""
    U, V = rng.normal(size=(2, n_points, 3))
    s = np.linspace(0.2, 1.0, len(HINGE))
    return s[:, None, None] * U + spread * np.sin(3 * s)[:, None, None] * V


@settings(max_examples=50, deadline=None)
@given(w=st.floats(0.0, math.radians(120), allow_nan=False), seed=st.integers(0, 1000))
def test_a_hinges_one_shape_is_its_rings_hats_where_they_are_one_shape(w, seed):
    """Ring shapes that are multiples of one shape: the mode's single key, weighted by the
    F-curve's piecewise-linear function of the swing, moves every point as the hats' keys do,
    at every angle, beyond the last ring too (both hold the last shape)."""
    shapes = _hinge_shapes(np.random.default_rng(seed))
    mode, shape = cc.hinge_mode(HINGE, shapes, tolerance=1e-9 * np.abs(shapes).max())
    ch = cc.swing_twist_channels(cc.from_swing_twist(0.4, w, 0.0)[None])
    hats = np.einsum("nk,kvi->nvi", HINGE.weights(ch), shapes)
    one = mode.weights(ch)[:, :, None, None] * shape[None, None]
    assert np.abs(one[:, 0] - hats).max() <= 1e-5 * np.abs(shapes).max()
    assert max(abs(v) for v in mode.values) == pytest.approx(1.0, abs=1e-7)  # a key's value within +-1


def test_a_hinge_whose_crease_changes_form_keeps_its_hats():
    """The second shape mixed in leaves points further than the tolerance from any one shape:
    no mode, the hats stay (and a basis with directions or twist is never folded)."""
    rng = np.random.default_rng(3)
    shapes = _hinge_shapes(rng, spread=0.3)
    assert cc.hinge_mode(HINGE, shapes, tolerance=0.01) is None
    assert cc.hinge_mode(HINGE, shapes, tolerance=10.0) is not None
    # the same decision and weights for a limb at any scale (the tolerance scales with it)
    mode, shape = cc.hinge_mode(HINGE, shapes, tolerance=10.0)
    for k in (0.01, 100.0):
        assert cc.hinge_mode(HINGE, shapes * k, tolerance=0.01 * k) is None
        mk, sk = cc.hinge_mode(HINGE, shapes * k, tolerance=10.0 * k)
        assert np.allclose(mk.values, mode.values, rtol=0, atol=1e-6) and np.allclose(sk, shape * k, rtol=1e-6, atol=0)
    assert cc.hinge_mode(cc.Basis(), np.ones((len(cc.Basis()), 4, 3)), tolerance=10.0) is None
    assert cc.hinge_mode(cc.Basis(math.radians(90), math.radians(30), 1, 0.0, math.radians(30), math.radians(30)),
                         np.ones((6, 4, 3)), tolerance=10.0) is None


def test_a_key_that_moves_nothing_much_at_the_sampled_poses_is_negligible():
    """A key is left out when at every sampled pose its weight times its largest move stays
    under the tolerance: a large shape the poses hardly weigh, or a small shape at full
    weight; a key over it at one pose only is kept."""
    rng = np.random.default_rng(3)
    W = rng.uniform(0.0, 1.0, (40, 4))
    W[:, 0] *= 1e-3              # a big shape hardly weighed
    W[7, 2] = 1.0                # one pose weighs the small shape of key 2 fully
    B = np.zeros((4, 10, 3))
    B[0, 3] = (0.0, 0.0, 0.2)    # 0.2 m, weighed at most 1e-3: 0.2 mm
    B[1, 5] = (0.0, 3e-4, 0.0)   # 0.3 mm at weights below 1
    B[2, 1] = (0.0, 0.0, 4e-4)   # 0.4 mm, fully weighed at pose 7
    B[3] = rng.normal(0.0, 0.01, (10, 3))
    small = cc.negligible(W, B, 3.5e-4)
    assert small.tolist() == [True, True, False, False]
    assert not cc.negligible(W, B, 1e-5).any()


@settings(max_examples=30, deadline=None)
@given(w=st.floats(0.0, math.radians(120), allow_nan=False), seed=st.integers(0, 1000))
def test_a_hinge_whose_shape_turns_over_as_it_closes_is_two_keys_weighted_within_0_and_1(w, seed):
    """A crease that bulges one way at small angles and the other way closed (ring shapes
    s_i U, s_i changing sign): one shape would be weighted below 0 at some rings, which Blender
    plays but glTF importers read as 0 (Blender's own clamps a morph weight to its key's 0..1
    slider).  The mode's parts are two keys, the shape and the shape turned over, each weighted
    within [0, 1], and together they move every point as the hats' keys do, at every angle."""
    U = np.random.default_rng(seed).normal(size=(50, 3))
    s = np.linspace(-0.3, 1.0, len(HINGE))
    shapes = s[:, None, None] * U
    mode, shape = cc.hinge_mode(HINGE, shapes, tolerance=1e-9 * np.abs(shapes).max())
    parts = mode.parts()
    assert len(parts) == 2 and all(min(p.values) >= 0.0 and max(p.values) <= 1.0 for p, _ in parts)
    ch = cc.swing_twist_channels(cc.from_swing_twist(0.4, w, 0.0)[None])
    hats = np.einsum("nk,kvi->nvi", HINGE.weights(ch), shapes)
    two = sum(p.weights(ch)[:, :, None, None] * sign * shape[None, None] for p, sign in parts)
    assert np.abs(two[:, 0] - hats).max() <= 1e-5 * np.abs(shapes).max()
    one, _ = cc.hinge_mode(HINGE, np.abs(s)[:, None, None] * U, tolerance=1e-9)
    assert one.parts() == [(one, 1.0)]  # one that never turns over stays one key


def test_a_sample_counted_k_times_fits_as_k_copies_of_it():
    """fit() with weights: a sample counted 3 times gives the shapes that 3 copies of it give
    (the compile counts the animation's own frames, the ones that play, as much together as
    all its other samples)."""
    rng = np.random.default_rng(11)
    W = rng.random((40, 6))
    D = rng.normal(size=(40, 9, 3))
    w = np.ones(40)
    w[:5] = 3.0
    copies = np.concatenate([W] + [W[:5]] * 2), np.concatenate([D] + [D[:5]] * 2)
    for ridge in (1e-6, 1e-2):
        # the ridge is relative to W's scale, which the copies change as the counts do
        assert np.allclose(cc.fit(W, D, ridge, weights=w), cc.fit(*copies, ridge), rtol=1e-9, atol=1e-12)
    assert not np.allclose(cc.fit(W, D, 1e-6, weights=w), cc.fit(W, D, 1e-6), rtol=1e-6)
