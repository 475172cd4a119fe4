"""Hand-worked profiles for SPEC section 1, each checked against the kernel AND the reference.

Notation in the comments: A(a,b,c) is the SPEC's effective area of point b with current
neighbours a and c, on cell indices and raw elevations:
    A(a,b,c) = 0.5 * ((z_b - z_a) * (c - a) - (z_c - z_a) * (b - a))
"elim iK -> r" means the K-th cell is eliminated next with rating r.
For the distance metrics, d = 2 |A_m| / chord with A_m = A * spacing * z_factor and chord the
length of a-c in metres.
"""
import math

import numpy as np
import pytest

import reference
from conftest import KERNELS
from terrain_sketch.core import rating
from terrain_sketch.core.errors import Cancelled

AREA, DISTANCE, DP = rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER
NAN = math.nan


def _kernel(name):
    def rate(z, metric=AREA, spacing=1.0, z_factor=1.0, valid=None):
        z2 = np.array([[NAN if v is None else v for v in z]], dtype=float)
        v2 = None if valid is None else np.array([valid], dtype=bool)
        out = rating.rate_profiles(z2, valid=v2, metric=metric, spacing=spacing,
                                   z_factor=z_factor, kernel=name)
        assert out.shape == z2.shape and out.dtype == np.float64
        return out[0]
    return rate


def _reference(z, metric=AREA, spacing=1.0, z_factor=1.0, valid=None):
    return np.array(reference.rate_profile(z, metric, spacing, z_factor, valid), dtype=float)


@pytest.fixture(params=KERNELS + ["reference"])
def rate(request):
    """Each hand-worked profile is rated by both kernels and by test/reference.py."""
    return _reference if request.param == "reference" else _kernel(request.param)


def check(got, expected, exact=False):
    expected = np.array(expected, dtype=float)
    got = np.asarray(got)
    np.testing.assert_array_equal(np.isnan(got), np.isnan(expected), err_msg="NaN positions")
    if exact:
        np.testing.assert_array_equal(got, expected)
    else:
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_metric_constants():
    assert (rating.AREA, rating.DISTANCE, rating.DOUGLAS_PEUCKER) == (0, 1, 2)
    assert (reference.AREA, reference.DISTANCE, reference.DOUGLAS_PEUCKER) == (0, 1, 2)


# ---------------------------------------------------------------------------------------------
# signs, zero areas, end cells

def test_crest_positive_valley_negative(rate):
    # z = [0, 2, 0, -2, 0]
    # A(0,1,2) = 0.5*(2*2 - 0*1) = 2;  A(1,2,3) = 0.5*((0-2)*2 - (-2-2)*1) = 0;
    # A(2,3,4) = 0.5*((-2)*2 - 0) = -2.
    # elim i2 -> 0 (zero area).  A(0,1,3) = 0.5*(2*3 - (-2)*1) = 4;
    #   A(1,3,4) = 0.5*((-2-2)*3 - (0-2)*2) = -4.
    # tie |4|: elim i1 -> +4.  A(0,3,4) = 0.5*((-2)*4 - 0) = -4.  elim i3 -> -max(4, 4) = -4.
    check(rate([0, 2, 0, -2, 0]), [0, 4, 0, -4, 0], exact=True)


def test_collinear_points_rate_zero(rate):
    check(rate([1, 2, 3, 4, 5]), [0, 0, 0, 0, 0], exact=True)
    check(rate([3, 3, 3, 3]), [0, 0, 0, 0], exact=True)
    for metric in (DISTANCE, DP):
        check(rate([1, 2, 3, 4, 5], metric, 10.0, 2.0), [0, 0, 0, 0, 0], exact=True)
        check(rate([3, 3, 3, 3], metric, 10.0, 2.0), [0, 0, 0, 0], exact=True)


def test_zero_run_inside_profile(rate):
    # z = [0, 1, 2, 3, 0]: A(0,1,2) = 0.5*(1*2 - 2*1) = 0; A(1,2,3) = 0.5*(1*2 - 2*1) = 0;
    # A(2,3,4) = 0.5*((3-2)*2 - (0-2)*1) = 2.
    # elim i1 -> 0.  A(0,2,3) = 0.5*(2*3 - 3*2) = 0.  elim i2 -> 0.
    # A(0,3,4) = 0.5*(3*4 - 0) = 6.  elim i3 -> 6 (max(6, |0|)).
    check(rate([0, 1, 2, 3, 0]), [0, 0, 0, 6, 0], exact=True)


@pytest.mark.parametrize("metric", [AREA, DISTANCE, DP])
def test_end_cells_zero_and_short_profiles(rate, metric):
    check(rate([7.0], metric), [0])
    check(rate([7.0, 9.0], metric), [0, 0])
    # one interior point: A = 0.5*(3*2) = 3 m^2; d = 2*3/2 = 3 m; the same for DP.
    check(rate([0, 3, 0], metric), [0, 3, 0])
    check(rate([0, -3, 0], metric), [0, -3, 0])
    out = rate([5, 1, 8, 2, 9, 4], metric)
    assert out[0] == 0 and out[-1] == 0
    assert np.all(out[1:-1] != 0)


# ---------------------------------------------------------------------------------------------
# ties: the lowest index goes first

def test_tie_lowest_index_first(rate):
    # z = [0, 1, 1, 0]: A(0,1,2) = 0.5*(1*2 - 1*1) = 0.5; A(1,2,3) = 0.5*(0*2 - (0-1)*1) = 0.5.
    # tie: elim i1 -> 0.5.  A(0,2,3) = 0.5*(1*3 - 0) = 1.5.  elim i2 -> 1.5.
    # (highest index first would give [0, 1.5, 0.5, 0])
    check(rate([0, 1, 1, 0]), [0, 0.5, 1.5, 0], exact=True)


def test_tie_after_zero_elimination(rate):
    # z = [0, 1, 1, 1, 0]: A1 = 0.5*(1*2 - 1*1) = 0.5; A2 = 0; A3 = 0.5*(0*2 - (0-1)*1) = 0.5.
    # elim i2 -> 0.  A(0,1,3) = 0.5*(1*3 - 1*1) = 1; A(1,3,4) = 0.5*(0*3 - (0-1)*2) = 1.
    # tie: elim i1 -> 1.  A(0,3,4) = 0.5*(1*4 - 0) = 2.  elim i3 -> 2.
    # A mirror-symmetric profile with asymmetric ratings (highest first: [0, 2, 0, 1, 0]).
    check(rate([0, 1, 1, 1, 0]), [0, 1, 0, 2, 0], exact=True)


def test_tie_distance_metric_and_clamp(rate):
    # z = [0, 2, 0, -2, 0], DISTANCE, spacing 1: elim i2 -> 0 (A = 0).
    # i1: A(0,1,3) = 4, chord (0,0)-(3,-2) = sqrt(13), d = 8/sqrt(13);
    # i3: A(1,3,4) = -4, chord (1,2)-(4,0) = sqrt(13), d = 8/sqrt(13).  tie: elim i1 -> +8/sqrt13.
    # i3: A(0,3,4) = -4, chord 4, d = 2 < 8/sqrt(13) = 2.219: clamped, elim i3 -> -8/sqrt(13).
    r = 8 / math.sqrt(13)
    check(rate([0, 2, 0, -2, 0], DISTANCE), [0, r, 0, -r, 0])


def test_tie_distance_exact_not_by_rounding(rate):
    # z = [3, 2, 0, 0, 2] in feet: spacing 30 m, z factor 0.3048 (s = 30, f = 0.3048).
    # d = 2|A| s f / sqrt((dx s)^2 + (dz f)^2).
    # i1: A(0,1,2) = 0.5*((2-3)*2 - (0-3)*1) = 0.5, dz = -3: d = s f / sqrt(4 s^2 + 9 f^2) = 0.1524
    # i2: A(1,2,3) = -1, dz = -2;  i3: A(2,3,4) = -1, dz = 2: both d = 2 s f / sqrt(4 s^2 + 4 f^2).
    # elim i1 -> +0.15238.  i2: A(0,2,3) = 0.5*((0-3)*3 - (0-3)*2) = -1.5, dx 3, dz -3:
    #   d = 3 s f / sqrt(9 s^2 + 9 f^2) = s f / sqrt(s^2 + f^2), and i3 is still
    #   2 s f / sqrt(4 s^2 + 4 f^2) = s f / sqrt(s^2 + f^2): an exact tie (the float64 values of
    #   the two expressions differ in the last bit).  Lowest index first:
    #   elim i2 -> -s f/sqrt(s^2+f^2).
    # i3: A(0,3,4) = 0.5*((0-3)*4 - (2-3)*3) = -4.5, dx 4, dz -1: d = 9 s f / sqrt(16 s^2 + f^2).
    s, f = 30.0, 0.3048
    expected = [0, s * f / math.sqrt(4 * s * s + 9 * f * f), -s * f / math.sqrt(s * s + f * f),
                -9 * s * f / math.sqrt(16 * s * s + f * f), 0]
    check(rate([3, 2, 0, 0, 2], DISTANCE, s, f), expected)


def test_tie_douglas_peucker_first_index(rate):
    # z = [0, 5, 5, 0]: section [0,3]: A(0,1,3) = 0.5*(5*3 - 0) = 7.5 = A(0,2,3): tie, split at
    # i1, offset 2*7.5/3 = 5 -> +5.  Section [1,3]: A(1,2,3) = 0.5*(0*2 - (0-5)*1) = 2.5,
    # chord (1,5)-(3,0) = sqrt(29), offset 5/sqrt(29) -> +5/sqrt(29) (min with 5).
    # (last index first would give [0, 5/sqrt(29), 5, 0])
    check(rate([0, 5, 5, 0], DP), [0, 5, 5 / math.sqrt(29), 0])


# ---------------------------------------------------------------------------------------------
# the monotone rule

def test_monotone_rule_clamps_up(rate):
    # z = [0, 2, 0, 2, 1]
    # A(0,1,2) = 0.5*(2*2 - 0) = 2; A(1,2,3) = 0.5*((0-2)*2 - (2-2)*1) = -2;
    # A(2,3,4) = 0.5*((2-0)*2 - (1-0)*1) = 1.5.
    # elim i3 -> 1.5.  A(1,2,4) = 0.5*((0-2)*3 - (1-2)*1) = -2.5.
    # elim i1 -> max(2, 1.5) = 2.  A(0,2,4) = 0.5*(0*4 - 1*2) = -1.
    # elim i2 -> -max(1, 2) = -2   (its area 1 is clamped up to the previous rating 2)
    check(rate([0, 2, 0, 2, 1]), [0, 2, -2, 1.5, 0], exact=True)


def test_monotone_rule_after_zero(rate):
    # z = [0, 0, 0, 2, 1]
    # A1 = 0.5*(0*2 - 0*1) = 0; A2 = 0.5*(0*2 - 2*1) = -1; A3 = 0.5*(2*2 - 1*1) = 1.5.
    # elim i1 -> 0.  A(0,2,3) = 0.5*(0*3 - 2*2) = -2.
    # elim i3 -> 1.5.  A(0,2,4) = 0.5*(0*4 - 1*2) = -1.  elim i2 -> -max(1, 1.5) = -1.5.
    check(rate([0, 0, 0, 2, 1]), [0, 0, -1.5, 1.5, 0], exact=True)


def test_late_zero_keeps_the_bound_and_its_latest_sign(rate):
    """SPEC section 1: the bound (the magnitude of the previous rating) never falls.  A point
    whose area becomes 0 only after a neighbour went is rated with the bound and the sign of
    its latest non-zero area, and the next point is clamped against that bound, not 0.
    (The literal reading this replaces rated i4 0 and then i2 -2.)"""
    # z = [0, 0, 0, 3, 1, 1, 2]
    # A1 = 0; A2 = 0.5*(0*2 - 3*1) = -1.5; A3 = 0.5*(3*2 - 1*1) = 2.5;
    # A4 = 0.5*((1-3)*2 - (1-3)*1) = -1; A5 = 0.5*(0*2 - (2-1)*1) = -0.5.
    # elim i1 -> 0 (bound 0).  A(0,2,3) = 0.5*(0*3 - 3*2) = -3.
    # elim i5 -> -0.5 (bound 0.5).  A(3,4,6) = 0.5*((1-3)*3 - (2-3)*1) = -2.5.
    # tie |2.5| (i3, i4): elim i3 -> 2.5 (bound 2.5).  A(0,2,4) = 0.5*(0*4 - 1*2) = -1;
    #   A(2,4,6) = 0.5*((1-0)*4 - (2-0)*2) = 0: a late zero, latest non-zero area -2.5.
    # elim i4 -> -2.5 (sign -, bound 2.5).  A(0,2,6) = 0.5*(0*6 - 2*2) = -2.
    # elim i2 -> -max(2, 2.5) = -2.5.
    check(rate([0, 0, 0, 3, 1, 1, 2]), [0, 0, -2.5, 2.5, -2.5, -0.5, 0], exact=True)


def test_late_zero_is_kept_as_simplification_keeps_it(rate):
    # z = [0, 0, 0, 0, 1, 0]
    # A1 = 0, A2 = 0, A3 = 0.5*(0*2 - 1*1) = -0.5, A4 = 0.5*(1*2 - 0*1) = 1.
    # elim i1 -> 0, i2 -> 0 (collinear, bound 0).  A3 = A(0,3,4) = 0.5*(0*4 - 1*3) = -1.5.
    # elim i4 -> +1 (bound 1).  A3 = A(0,3,5) = 0.5*(0*5 - 0*3) = 0: a late zero.
    # elim i3 -> sign(-1.5) * 1 = -1.
    # Visvalingam at area 0.5 drops i1 and i2 and stops (least area then 1 > 0.5): it keeps
    # i3, so |rating of i3| must exceed 0.5 (the literal reading rated it 0 and dropped it).
    check(rate([0, 0, 0, 0, 1, 0]), [0, 0, 0, -1, 1, 0], exact=True)


def test_late_zero_takes_the_latest_sign_not_the_first(rate):
    # z = [0, -1, -2, -3, -4, -4, -7, -7]
    # A1 = A2 = A3 = 0 (a straight slope); A4 = 0.5*((-4+3)*2 - (-4+3)*1) = -0.5;
    #   A5 = 0.5*(0*2 - (-7+4)*1) = 1.5; A6 = 0.5*((-7+4)*2 - (-7+4)*1) = -1.5.
    # elim i1, i2, i3 -> 0 (each stays collinear); A4 = A(0,4,5) = 0.5*(-4*5 - (-4)*4) = -2.
    # tie |1.5| (i5, i6): elim i5 -> +1.5 (bound 1.5).  A4 = A(0,4,6) = 0.5*(-4*6 - (-7)*4)
    #   = +2 (its sign flips); A6 = A(4,6,7) = 0.5*((-7+4)*3 - (-7+4)*2) = -1.5.
    # elim i6 -> -1.5.  A4 = A(0,4,7) = 0.5*(-4*7 - (-7)*4) = 0: a late zero whose latest
    #   non-zero area is +2 (its first was -0.5): elim i4 -> +1.5.
    check(rate([0, -1, -2, -3, -4, -4, -7, -7]), [0, 0, 0, 0, 1.5, 1.5, -1.5, 0], exact=True)


def test_late_zero_of_the_distance_metric(rate):
    # z = [0, 5, 2, 15], DISTANCE, spacing 1 (a steep profile: the distance metric meets late
    #   zeros where a point lies on the chord past a nearer, lower neighbour).
    # i1: A(0,1,2) = 0.5*(5*2 - 2*1) = 4, chord (0,0)-(2,2) = sqrt(8): d = 8/sqrt(8) = 2.83;
    # i2: A(1,2,3) = 0.5*((2-5)*2 - (15-5)*1) = -8, chord (1,5)-(3,15) = sqrt(104): d = 1.569.
    # elim i2 -> -16/sqrt(104) (bound 1.569).  i1: A(0,1,3) = 0.5*(5*3 - 15*1) = 0: a late
    #   zero, latest non-zero area +4: elim i1 -> +16/sqrt(104).
    r = 16 / math.sqrt(104)
    check(rate([0, 5, 2, 15], DISTANCE), [0, r, -r, 0])
    # The area metric on the same profile has no late zero: elim i1 -> 4 (|4| < |-8|);
    #   A(0,2,3) = 0.5*(2*3 - 15*2) = -12: elim i2 -> -12.
    check(rate([0, 5, 2, 15]), [0, 4, -12, 0], exact=True)


def test_douglas_peucker_has_no_late_zeros(rate):
    """Douglas-Peucker has no running bound: a point in a straight section rates 0 whatever
    was split before, so the late-zero rule leaves it unaffected.  On the profile of
    test_late_zero_is_kept_as_simplification_keeps_it:"""
    # z = [0, 0, 0, 0, 1, 0]: section [0,5] (flat chord): A(0,4,5) = 0.5*(1*5) = 2.5 largest,
    #   split at i4, offset 2*2.5/5 = 1 -> +1.  [0,4]: chord (0,0)-(4,1), A(0,b,4) = -b/2:
    #   split at i3, A = -1.5, offset 3/sqrt(17) -> -3/sqrt(17) (< 1, not clamped).
    #   [0,3] is straight: i1, i2 stay 0.  [4,5] holds no point.
    check(rate([0, 0, 0, 0, 1, 0], DP), [0, 0, 0, -3 / math.sqrt(17), 1, 0])
    # and on the distance metric's late-zero profile: [0,3]: A(0,1,3) = 0, A(0,2,3) =
    #   0.5*(2*3 - 15*2) = -12: split at i2, offset 24/sqrt(9+225) -> -24/sqrt(234); [0,2]:
    #   A(0,1,2) = 4, chord sqrt(8), offset 8/sqrt(8) = 2.83 > 1.569: clamped -> +24/sqrt(234).
    r = 24 / math.sqrt(234)
    check(rate([0, 5, 2, 15], DP), [0, r, -r, 0])


# ---------------------------------------------------------------------------------------------
# nodata

def test_nodata_splits_runs(rate):
    # runs [5] -> [0]; [1, 3, 2, 7]: A(0,1,2) = 0.5*((3-1)*2 - (2-1)*1) = 1.5,
    # A(1,2,3) = 0.5*((2-3)*2 - (7-3)*1) = -3; elim i1 -> 1.5;
    # A(0,2,3) = 0.5*((2-1)*3 - (7-1)*2) = -4.5; elim i2 -> -4.5.  [4, 6] -> [0, 0].
    z = [5, NAN, 1, 3, 2, 7, NAN, 4, 6]
    check(rate(z), [0, NAN, 0, 1.5, -4.5, 0, NAN, 0, 0], exact=True)


@pytest.mark.parametrize("metric", [AREA, DISTANCE, DP])
def test_nodata_is_not_bridged(rate, metric):
    # [0, 9] and [9, 0] are separate runs of two: all zeros.  Bridging the gap would rate 9s.
    check(rate([0, 9, NAN, 9, 0], metric), [0, 0, NAN, 0, 0], exact=True)
    check(rate([NAN, 0, 2, 0, NAN], metric), [NAN, 0, 2, 0, NAN])
    check(rate([NAN, NAN, NAN], metric), [NAN, NAN, NAN])


def test_valid_mask_splits_runs(rate):
    # cell 3 masked out: runs [0, 2, 0] -> [0, 2, 0] and [0] -> [0].
    check(rate([0, 2, 0, -2, 0], valid=[1, 1, 1, 0, 1]), [0, 2, 0, NAN, 0], exact=True)


# ---------------------------------------------------------------------------------------------
# spacing and z factor

def test_area_scales_with_spacing_and_z_factor(rate):
    # ratings on indices [0, 2, -2, 1.5, 0] (test_monotone_rule_clamps_up), times 30 * 0.5
    check(rate([0, 2, 0, 2, 1], AREA, 30.0, 0.5), [0, 30, -30, 22.5, 0], exact=True)
    # z in feet: multiply by 10 m * 0.3048
    check(rate([0, 2, 0, 2, 1], AREA, 10.0, 0.3048), np.array([0, 2, -2, 1.5, 0]) * 10 * 0.3048)


def test_distance_order_depends_on_scales(rate):
    # z = [0, 1, 0, -4].  AREA: A1 = 0.5*(1*2 - 0) = 1, A2 = 0.5*((0-1)*2 - (-4-1)*1) = 1.5;
    #   elim i1 -> 1; A(0,2,3) = 0.5*(0*3 - (-4)*2) = 4; elim i2 -> 4; at any scales.
    check(rate([0, 1, 0, -4]), [0, 1, 4, 0], exact=True)
    check(rate([0, 1, 0, -4], AREA, 10.0, 0.1), [0, 1, 4, 0])
    # DISTANCE, spacing 1: d1 = 2*1/2 = 1 (chord (0,0)-(2,0)); d2 = 2*1.5/sqrt(2^2+5^2)
    #   = 3/sqrt(29) = 0.557, so i2 goes first -> +3/sqrt(29).  A(0,1,3) = 0.5*(1*3 - (-4)*1)
    #   = 3.5, chord (0,0)-(3,-4) = 5, d = 7/5 -> +1.4.
    check(rate([0, 1, 0, -4], DISTANCE), [0, 1.4, 3 / math.sqrt(29), 0])
    # DISTANCE, spacing 10: d1 = 2*10/20 = 1; d2 = 2*15/sqrt(20^2+5^2) = 30/sqrt(425) = 1.455:
    #   now i1 goes first -> +1.  A(0,2,3) = 4, A_m = 40, chord sqrt(30^2+4^2), d = 80/sqrt(916).
    check(rate([0, 1, 0, -4], DISTANCE, 10.0), [0, 1, 80 / math.sqrt(916), 0])
    # DISTANCE, spacing 1, z factor 0.1 (the same shape, a tenth the size):
    #   d1 = 0.2/2 = 0.1, d2 = 0.3/sqrt(4.25) = 0.1455 -> i1 first -> 0.1; then 0.8/sqrt(9.16).
    check(rate([0, 1, 0, -4], DISTANCE, 1.0, 0.1), [0, 0.1, 0.8 / math.sqrt(9.16), 0])


def test_douglas_peucker_scales_and_parent_clamp(rate):
    # z = [0, -9, 10, 0, 0].  Section [0,4] (flat chord): A(0,1,4) = 0.5*(-9*4) = -18,
    #   A(0,2,4) = 0.5*(10*4) = 20, A(0,3,4) = 0: split at i2, offset = height 10 m.
    # spacing 1: [0,2]: A(0,1,2) = 0.5*(-9*2 - 10*1) = -14, chord sqrt(2^2+10^2) = sqrt(104),
    #   offset 28/sqrt(104) = 2.75;  [2,4]: A(2,3,4) = 0.5*(-10*2 - (-10)*1) = -5,
    #   offset 10/sqrt(104).
    check(rate([0, -9, 10, 0, 0], DP), [0, -28 / math.sqrt(104), 10, -10 / math.sqrt(104), 0])
    # spacing 10: i1 offset 2*140/sqrt(20^2+10^2) = 280/sqrt(500) = 12.52 > 10: clamped to the
    #   parent's 10.  i3: 100/sqrt(500) = 4.47.
    check(rate([0, -9, 10, 0, 0], DP, 10.0), [0, -10, 10, -100 / math.sqrt(500), 0])
    # spacing 10, z factor 2: i2 offset 20; i1: 2*14*20/sqrt(20^2+20^2) = 14*sqrt(2) = 19.8 < 20
    #   (not clamped); i3: 2*5*20/sqrt(800) = 5*sqrt(2).
    check(rate([0, -9, 10, 0, 0], DP, 10.0, 2.0),
          [0, -14 * math.sqrt(2), 20, -5 * math.sqrt(2), 0])


def test_douglas_peucker_clamp_uses_parent_rating_not_parent_offset(rate):
    # z = [0, -3, 1, -3, -1], spacing 3 (x = 0, 3, 6, 9, 12).
    # [0,4]: A(0,1,4) = 0.5*(-3*4 - (-1)*1) = -5.5, A(0,2,4) = 0.5*(1*4 - (-1)*2) = 3,
    #   A(0,3,4) = 0.5*(-3*4 - (-1)*3) = -4.5: split at i1, offset 2*5.5*3/sqrt(12^2+1) =
    #   33/sqrt(145) = 2.7405 -> -2.7405.
    # [1,4]: A(1,2,4) = 0.5*(4*3 - 2*1) = 5, A(1,3,4) = 0.5*(0*3 - 2*2) = -2: split at i2,
    #   offset 30/sqrt(85) = 3.254 > 2.7405 -> clamped, +2.7405.
    # [2,4]: A(2,3,4) = 0.5*(-4*2 - (-2)*1) = -3, offset 18/sqrt(40) = 2.846: larger than i2's
    #   rating 2.7405 (though smaller than i2's offset 3.254) -> clamped, -2.7405.
    r = 33 / math.sqrt(145)
    check(rate([0, -3, 1, -3, -1], DP, 3.0), [0, -r, r, -r, 0])


# ---------------------------------------------------------------------------------------------
# the 2-D API: several rows, spacing per row, rate_dem's spacing per direction

def test_rate_profiles_rows_and_spacing_per_row():
    z = np.array([[0, 2, 0, 2, 1], [0, 0, 0, 2, 1]], dtype=float)
    expected = np.array([[0, 2, -2, 1.5, 0], [0, 0, -15, 15, 0]])
    for impl in (rating.rate_profiles, reference.rate_profiles_reference):
        check(impl(z, metric=AREA, spacing=np.array([1.0, 10.0])), expected, exact=True)


def test_rate_dem_uses_row_and_column_spacing():
    dem = np.array([[0, 0, 0], [0, 3, 0], [0, 0, 0]], dtype=float)
    for impl in (rating.rate_dem, reference.rate_dem_reference):
        # A = 3 on indices in both directions; times row spacing 2 along rows, 5 along columns
        rows, cols = impl(dem, metric=AREA, row_spacing=2.0, col_spacing=5.0)
        check(rows, [[0, 0, 0], [0, 6, 0], [0, 0, 0]], exact=True)
        check(cols, [[0, 0, 0], [0, 15, 0], [0, 0, 0]], exact=True)
        rows, _ = impl(dem, metric=AREA, row_spacing=np.array([1.0, 4.0, 9.0]), col_spacing=5.0)
        check(rows, [[0, 0, 0], [0, 12, 0], [0, 0, 0]], exact=True)
        # distance: the height 3 m (flat chords), whatever the spacing
        rows, cols = impl(dem, metric=DISTANCE, row_spacing=2.0, col_spacing=5.0, z_factor=2.0)
        check(rows, [[0, 0, 0], [0, 6, 0], [0, 0, 0]])
        check(cols, [[0, 0, 0], [0, 6, 0], [0, 0, 0]])


def test_rate_dem_nodata_and_valid_mask():
    dem = np.array([[1, 5, 1, 1], [2, np.nan, 2, 2], [3, 1, 3, 3]], dtype=float)
    for impl in (rating.rate_dem, reference.rate_dem_reference):
        rows, cols = impl(dem)
        assert np.isnan(rows[1, 1]) and np.isnan(cols[1, 1])
        assert np.count_nonzero(np.isnan(rows)) == 1 and np.count_nonzero(np.isnan(cols)) == 1
        # row 0 [1, 5, 1, 1]: A(0,1,2) = 4, A(1,2,3) = 0.5*((1-5)*2 - (1-5)*1) = -2; elim i2 -> -2;
        # A(0,1,3) = 0.5*(4*3 - 0) = 6 -> 6.  Column 1 is [5, nan, 1]: runs of one cell.
        check(rows[0], [0, 6, -2, 0], exact=True)
        check(cols[:, 1], [0, NAN, 0], exact=True)
        mask = np.isfinite(dem)
        mask[0, 2] = False
        rows, cols = impl(dem, valid=mask)
        check(rows[0], [0, 0, NAN, 0], exact=True)


# ---------------------------------------------------------------------------------------------
# progress and cancelling (kernel only)

def test_progress_fractions_and_cancel():
    rng = np.random.default_rng(5)
    z = rng.normal(size=(40, 200))
    seen = []

    def record(fraction):
        seen.append(fraction)
        return True

    out = rating.rate_profiles(z, metric=AREA, progress=record)
    assert seen, "progress was never called"
    assert all(0.0 <= f <= 1.0 for f in seen)
    assert seen == sorted(seen)
    np.testing.assert_array_equal(out, rating.rate_profiles(z, metric=AREA))
    with pytest.raises(Cancelled):
        rating.rate_profiles(z, metric=AREA, progress=lambda f: False)
    with pytest.raises(Cancelled):
        rating.rate_dem(z, metric=DP, progress=lambda f: False)


def test_elevations_that_would_overflow_are_refused():
    with pytest.raises(ValueError, match="elevations beyond 1e\\+100"):
        rating.rate_profiles(np.array([[0.0, 1e200, 0.0]]))
    with pytest.raises(ValueError, match="elevations beyond"):
        rating.rate_profiles(np.array([[0.0, 1e99, 0.0]]), z_factor=20.0)
    with pytest.raises(ValueError, match="spacing beyond 1e\\+100 m"):
        rating.rate_profiles(np.array([[9.0, 0.0, 9.0]]), metric=rating.DISTANCE, spacing=1e208)
    # Invalid cells may hold anything.
    z = np.array([[0.0, 2.0, 0.0, 1e300]])
    valid = np.array([[True, True, True, False]])
    np.testing.assert_array_equal(rating.rate_profiles(z, valid),
                                  [[0.0, 2.0, 0.0, np.nan]])
