"""The pressure's search for the volume, on hand-made volume responses where the answer is
known: the Elbow's pressure p is chosen each frame so that the joint keeps its rest volume,
within VOLUME_GIVE of it (the solid reference gives up 3 % of the bench limb's joint at 120
degrees).  Where the contact bends the volume's response, a few more steps (false position
between tried pressures that bracket the band, or else along the chord of the last two, never
shallower than half the free response's slope and never more than doubling p) bring it there.
The expectations are written from that rule, not read back from the module."""
import numpy as np
import pytest

from odeskin.core.elbow.pressure import Pressure

refine = Pressure._refine
TARGET = 1.0
LO, HI = 0.97, 1.03  # the band: 3 % either side of the target


def linear(v0, rate):
    calls = []

    def volume(q):
        calls.append(q)
        return v0 + rate * q
    return volume, calls


def test_a_pressure_whose_volume_is_in_the_band_stays():
    volume, calls = linear(0.5, 0.5)  # p = 1 gives the target exactly
    assert refine(1.02, [(0.0, 0.5), (0.5, 0.75)], 0.5, TARGET, volume) == 1.02
    assert calls == [1.02]  # one volume, to see that it is in the band


def test_pressures_that_bracket_the_band_give_its_edge_by_false_position():
    # the secant undershot (0.8 at p = 0.6) and the tried p = 2 gave 1.5: the chord between the
    # nearest pair either side of the band's lower edge, on a linear response, lands on it
    volume, calls = linear(0.5, 0.5)
    q = refine(0.6, [(0.0, 0.5), (2.0, 1.5)], 0.5, TARGET, volume)
    assert q == pytest.approx(0.6 + 1.4 * (LO - 0.8) / (1.5 - 0.8), rel=1e-12)
    assert volume(q) == pytest.approx(LO, rel=1e-12)
    assert len(calls) == 3  # the first pressure, the one found, and the check above


def test_without_a_bracket_the_chord_of_the_last_two_reaches_the_band():
    # every tried pressure short of the band, the volume linear at 0.2 a unit of p (shallower
    # than the free response's 0.3, but not by half): the chord is the response itself, so
    # one step lands on the band's edge
    volume, calls = linear(0.5, 0.2)
    q = refine(1.5, [(0.0, 0.5), (1.0, 0.7)], 0.3, TARGET, volume)
    assert q == pytest.approx((LO - 0.5) / 0.2, rel=1e-9)
    assert calls[0] == 1.5 and calls[1] == pytest.approx(2.35, rel=1e-12)  # one chord step


def test_a_chord_shallower_than_half_the_free_slope_is_taken_at_half():
    # the volume follows at 0.05 a unit of p, a quarter of the free response's 0.2: the step
    # is taken along half that slope, 0.1, so it falls short and steps again
    volume, calls = linear(0.5, 0.05)
    q = refine(1.0, [(0.0, 0.5), (0.5, 0.525)], 0.2, TARGET, volume)
    # from 1.0 (0.55) the step along 0.1 would be 4.2, more than doubling: held to 2.0 (0.6);
    # from there 3.7, held to 4.0 (0.7); from there 2.7, which the third step takes
    assert calls == pytest.approx([1.0, 2.0, 4.0], rel=1e-12)
    assert q == pytest.approx(4.0 + (LO - 0.7) / 0.1, rel=1e-12)


def test_a_volume_that_stops_following_the_pressure_is_left():
    # more pressure, no more volume (the chord is flat): the search stops where it is
    calls = []

    def volume(q):
        calls.append(q)
        return 0.6
    assert refine(1.0, [(0.0, 0.5), (0.5, 0.6)], 0.2, TARGET, volume) == 1.0
    assert calls == [1.0]


def test_a_volume_over_the_band_is_brought_down_to_its_upper_edge():
    volume, _ = linear(0.5, 0.5)
    q = refine(1.5, [(0.0, 0.5), (1.4, 1.2)], 0.5, TARGET, volume)  # 1.25 at 1.5, over
    assert volume(q) == pytest.approx(HI, rel=1e-12)


@pytest.mark.parametrize("sub", [2, 4, 8])
def test_the_pressure_is_found_on_a_fixed_budget_of_rows_however_fine_the_skin(sub):
    """The secant evaluates the joint's volume several times a frame.  For scrubbing to stay
    as fast at Resolution 8 as at 4, it works on at most 24 of the joint patch's rows (the
    volume is a smooth integral along the patch, so 24 rows spread over it measure it), both
    key rows among them and none skipped twice as far as the others.  A patch of fewer rows
    is measured on all of them."""
    from tests.core.test_elbow_inputs import elbow, make_limb, pose_of
    ev = elbow(*make_limb(), sub=sub)
    ev.evaluate(pose_of(ev.rig.rest_pose, ev.rig.heads, 90.0))
    E = ev._elbow
    d = E._data[1]
    for i, (r0, r1) in enumerate(E.seg):
        n = r1 - r0 + 1
        rows = np.arange(n)[d["subs"][i]]
        assert len(rows) == min(n, 24)
        assert rows[0] == 0 and rows[-1] == n - 1
        gaps = np.diff(rows)
        assert gaps.min() >= 1 and gaps.max() <= 2 * gaps.min() + 1
