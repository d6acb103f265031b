"""Invariants of the pure axis maths, checked by hypothesis plus a few worked values."""

import math

import pytest
from hypothesis import assume, example, given
from hypothesis import strategies as st

from app.core.processing import shaping

# A calibrated axis: lo < centre < hi, integers like evdev gives (centre may sit off mid-range).
axes = st.tuples(st.integers(-40000, 40000), st.integers(2, 70000), st.floats(0.02, 0.98)).map(
    lambda t: (t[0], t[0] + max(1, min(t[1] - 1, round(t[1] * t[2]))), t[0] + t[1])
)
unit = st.floats(-1.0, 1.0, allow_nan=False)
dead = st.floats(0.0, 0.5, allow_nan=False)


@given(axes, st.integers(-100000, 100000), st.integers(-100000, 100000))
def test_centred_normalisation_in_range_and_monotonic(axis, a, b):
    lo, centre, hi = axis
    assume(lo < centre < hi)
    ya = shaping.normalise_centred(a, lo, centre, hi)
    yb = shaping.normalise_centred(b, lo, centre, hi)
    assert -1.0 <= ya <= 1.0
    if a <= b:
        assert ya <= yb


@given(axes)
def test_centred_normalisation_fixed_points(axis):
    lo, centre, hi = axis
    assume(lo < centre < hi)
    assert shaping.normalise_centred(centre, lo, centre, hi) == 0.0
    assert shaping.normalise_centred(lo, lo, centre, hi) == -1.0
    assert shaping.normalise_centred(hi, lo, centre, hi) == 1.0
    # Beyond the calibrated range it clamps.
    assert shaping.normalise_centred(lo - 5, lo, centre, hi) == -1.0
    assert shaping.normalise_centred(hi + 5, lo, centre, hi) == 1.0


def test_off_centre_stick_halves_scale_separately():
    # The demo stick rests at 530 of 0..1023: halfway to each stop is ±0.5 on its own half.
    assert shaping.normalise_centred(530, 0, 530, 1023) == 0.0
    assert shaping.normalise_centred(265, 0, 530, 1023) == pytest.approx(-0.5)
    assert shaping.normalise_centred(530 + 493 / 2, 0, 530, 1023) == pytest.approx(0.5)


@given(st.integers(-1000, 1000), st.integers(1, 5000), st.integers(-10000, 10000))
def test_one_sided_normalisation(lo, span, raw):
    hi = lo + span
    y = shaping.normalise_one_sided(raw, lo, hi)
    assert 0.0 <= y <= 1.0
    assert shaping.normalise_one_sided(lo, lo, hi) == 0.0
    assert shaping.normalise_one_sided(hi, lo, hi) == 1.0
    assert shaping.normalise_one_sided(raw + 1, lo, hi) >= y


@given(unit, dead, st.floats(0.0, 0.39, allow_nan=False))
def test_dead_zones_keep_range_sign_and_band(x, centre, end):
    y = shaping.apply_dead_zones(x, centre, end)
    assert -1.0 <= y <= 1.0
    assert y == 0.0 or math.copysign(1.0, y) == math.copysign(1.0, x)
    if abs(x) <= centre:
        assert y == 0.0
    if abs(x) >= 1.0 - end:
        assert abs(y) == 1.0


@given(unit, unit, dead, st.floats(0.0, 0.39, allow_nan=False))
def test_dead_zones_monotonic(a, b, centre, end):
    lo, hi = min(a, b), max(a, b)
    assert shaping.apply_dead_zones(lo, centre, end) <= shaping.apply_dead_zones(hi, centre, end)


@given(st.floats(0.0, 0.45, allow_nan=False), st.floats(0.0, 0.4, allow_nan=False))
def test_dead_zones_continuous_at_both_band_edges(centre, end):
    eps = 1e-9
    # Just outside the centre band the output is just above 0 (no jump to a step value).
    assert shaping.apply_dead_zones(centre + eps, centre, end) < 1e-6
    assert shaping.apply_dead_zones(-(centre + eps), centre, end) > -1e-6
    # Just inside the end band edge the output is just below 1.
    edge = 1.0 - end
    assert shaping.apply_dead_zones(edge - eps, centre, end) > 1.0 - 1e-6


def test_dead_zone_rescales_linearly():
    assert shaping.apply_dead_zone(0.1, 0.1) == 0.0
    assert shaping.apply_dead_zone(0.55, 0.1) == pytest.approx(0.5)
    assert shaping.apply_dead_zone(-1.0, 0.1) == -1.0
    assert shaping.apply_end_dead_zone(0.95, 0.1) == 1.0
    assert shaping.apply_end_dead_zone(0.45, 0.1) == pytest.approx(0.5)


@given(unit, unit, st.floats(0.0, 1.0, allow_nan=False))
def test_expo_monotonic_odd_and_fixed_points(a, b, e):
    lo, hi = min(a, b), max(a, b)
    assert shaping.expo(lo, e) <= shaping.expo(hi, e) + 1e-15
    assert shaping.expo(-a, e) == -shaping.expo(a, e)
    assert shaping.expo(0.0, e) == 0.0
    assert shaping.expo(1.0, e) == pytest.approx(1.0)
    assert shaping.expo(-1.0, e) == pytest.approx(-1.0)


def test_expo_matches_qgroundcontrol_form():
    # e·x³ + (1−e)·x at x = 0.5, e = 0.4: 0.4·0.125 + 0.6·0.5 = 0.35
    assert shaping.expo(0.5, 0.4) == pytest.approx(0.35)


# Monotone point sets over [-1, 1] through (0, 0) with the ends at ±1.
@st.composite
def centred_points(draw):
    n = draw(st.integers(0, 4))
    xs = sorted(draw(st.sets(st.floats(0.01, 0.99), min_size=n, max_size=n)))
    ys = sorted(draw(st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n)))
    half = [(0.0, 0.0), *zip(xs, ys, strict=True), (1.0, 1.0)]
    return shaping.mirrored_points(half)


# Two cases Hypothesis found: a segment one ulp high wobbled between its end values, and a
# segment with a denormal rise turned back by 1e-318 (its tangents had lost their digits).
_ULP_SEGMENT = shaping.mirrored_points(
    [(0.0, 0.0), (0.125, 0.0), (0.12890625, 1.0 - 2**-53), (1.0, 1.0)]
)
_DENORMAL_SEGMENT = shaping.mirrored_points(
    [
        (0.0, 0.0),
        (0.5340667621636762, 1.1754943508222875e-38),
        (0.5586041172433786, 0.606),
        (1.0, 1.0),
    ]
)


@given(centred_points(), unit, unit)
@example(_ULP_SEGMENT, -0.75, -0.76171875)
@example(_DENORMAL_SEGMENT, 1.1754943508222875e-38, 2.337398688313378e-204)
def test_point_curve_monotonic_in_range_and_fixed_points(points, a, b):
    curve = shaping.MonotoneCurve(points)
    lo, hi = min(a, b), max(a, b)
    assert curve(lo) <= curve(hi)
    assert -1.0 <= curve(a) <= 1.0
    assert curve(0.0) == 0.0
    assert curve(-1.0) == -1.0
    assert curve(1.0) == 1.0


def test_point_curve_passes_through_points_and_does_not_overshoot():
    # Sharp knee: a naive cubic spline would overshoot above 0.2 between the flat points.
    points = [(0.0, 0.0), (0.5, 0.2), (0.6, 0.2), (1.0, 1.0)]
    curve = shaping.MonotoneCurve(points)
    for x, y in points:
        assert curve(x) == pytest.approx(y)
    samples = [curve(0.5 + i * 0.001) for i in range(101)]
    assert max(samples) <= 0.2 + 1e-12
    assert curve(0.8) > 0.2


def test_point_curve_rejects_non_monotonic_points():
    with pytest.raises(ValueError, match="must not decrease"):
        shaping.MonotoneCurve([(0.0, 0.0), (0.5, 0.6), (0.7, 0.5), (1.0, 1.0)])
    with pytest.raises(ValueError, match="increase strictly"):
        shaping.MonotoneCurve([(0.0, 0.0), (0.5, 0.2), (0.5, 0.3), (1.0, 1.0)])


def test_curve_points_function_and_mirroring():
    half = [(0.0, 0.0), (0.5, 0.25), (1.0, 1.0)]
    full = shaping.mirrored_points(half)
    assert full[0] == (-1.0, -1.0)
    assert shaping.curve_points(-0.5, full) == pytest.approx(-0.25)
    assert shaping.curve_points(0.3, full) == pytest.approx(-shaping.curve_points(-0.3, full))


@given(unit)
def test_invert(x):
    assert shaping.invert(x, one_sided=False) == -x
    y = abs(x)
    assert shaping.invert(y, one_sided=True) == pytest.approx(1.0 - y)


def test_point_curve_survives_near_flat_segments():
    # Found by hypothesis: a denormal secant overflowed the tangent limiter into NaN.
    curve = shaping.MonotoneCurve(shaping.mirrored_points([(0.0, 0.0), (0.5, 5e-324), (1.0, 1.0)]))
    values = [curve(i / 50.0 - 1.0) for i in range(101)]
    assert all(v == v for v in values)
    assert values == sorted(values)
    assert curve(0.0) == 0.0 and curve(1.0) == 1.0
