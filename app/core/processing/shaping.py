"""Pure maths of one axis: calibrated normalisation, dead zones, response curves, inversion.

Numbers in, numbers out: no state, no I/O, no Qt, no imports beyond `math`. Everything here runs
per sample on the control path, so it stays plain Python arithmetic (a few hundred ns a call).
Centred values live in [-1, 1], one-sided values (throttle, toe brakes) in [0, 1].
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def normalise_centred(raw: float, lo: float, centre: float, hi: float) -> float:
    """Raw value → [-1, 1], each half scaled on its own; centre → 0, lo → -1, hi → 1, clamps.

    A stick resting off mid-range (centre 530 of 0..1023) still reads exactly 0 at rest and ±1
    at its stops. Monotonic non-decreasing in `raw` when lo <= centre <= hi."""
    if raw == centre:
        return 0.0
    if raw < centre:
        if raw <= lo:
            return -1.0
        return (raw - centre) / (centre - lo)
    if raw >= hi:
        return 1.0
    return (raw - centre) / (hi - centre)


def normalise_one_sided(raw: float, lo: float, hi: float) -> float:
    """Raw value → [0, 1] for throttles and toe brakes; lo → 0, hi → 1, clamps outside."""
    if raw <= lo:
        return 0.0
    if raw >= hi:
        return 1.0
    return (raw - lo) / (hi - lo)


def apply_dead_zones(x: float, centre: float, end: float = 0.0) -> float:
    """Centre band → 0 and end band → ±1, the travel between rescaled linearly; continuous.

    `centre` and `end` are fractions of the half range (0 <= centre, 0 <= end, centre + end < 1).
    Works for one-sided values too: on [0, 1] the "centre" band is the rest end (0)."""
    magnitude = -x if x < 0.0 else x
    if magnitude <= centre:
        return 0.0
    if magnitude >= 1.0 - end:
        return -1.0 if x < 0.0 else 1.0
    scaled = (magnitude - centre) / (1.0 - centre - end)
    return -scaled if x < 0.0 else scaled


def apply_dead_zone(x: float, width: float) -> float:
    """Centre dead zone with rescale: |x| <= width → 0, continuous at the band edge, keeps ±1."""
    return apply_dead_zones(x, width, 0.0)


def apply_end_dead_zone(x: float, width: float) -> float:
    """End dead zone: saturate to ±1 once |x| >= 1 - width (before the mechanical stop)."""
    return apply_dead_zones(x, 0.0, width)


def expo(x: float, e: float) -> float:
    """QGroundControl's expo `e·x³ + (1−e)·x` for e in [0, 1]: odd, monotonic, keeps 0 and ±1."""
    return e * x * x * x + (1.0 - e) * x


def invert(x: float, one_sided: bool) -> float:
    """Reverse an axis: centred x → -x, one-sided x → 1 - x (so the rest end stays the rest end)."""
    return 1.0 - x if one_sided else -x


_LINEAR_BELOW = 1e-9


class MonotoneCurve:
    """A response curve through control points: monotone cubic (Fritsch–Carlson) interpolation.

    Points are (x, y) with strictly increasing x and non-decreasing y. Between points the curve is
    a cubic Hermite segment whose tangents are limited so it never overshoots or turns back, so
    a monotone set of points gives a monotone curve. Outside the first / last point it holds the
    end value. Build once (attach time), call per sample."""

    __slots__ = ("_m", "_xs", "_ys")

    def __init__(self, points: Sequence[tuple[float, float]]) -> None:
        if len(points) < 2:
            raise ValueError("a curve needs at least two points")
        xs = [float(p[0]) for p in points]
        ys = [float(p[1]) for p in points]
        for i in range(len(xs) - 1):
            if not xs[i + 1] > xs[i]:
                raise ValueError(f"curve x values must increase strictly (point {i + 1})")
            if ys[i + 1] < ys[i]:
                raise ValueError(f"curve y values must not decrease (point {i + 1})")
        self._xs = xs
        self._ys = ys
        self._m = _fritsch_carlson_tangents(xs, ys)

    @property
    def points(self) -> list[tuple[float, float]]:
        return list(zip(self._xs, self._ys, strict=True))

    def __call__(self, x: float) -> float:
        xs = self._xs
        ys = self._ys
        if x <= xs[0]:
            return ys[0]
        last = len(xs) - 1
        if x >= xs[last]:
            return ys[last]
        # Few points (typically 3..9): a linear scan is cheaper than bisect's call overhead.
        k = 0
        while xs[k + 1] < x:
            k += 1
        lo = ys[k]
        hi = ys[k + 1]
        dy = hi - lo
        if dy == 0.0:
            return lo  # a flat segment: Fritsch-Carlson gives it zero tangents
        h = xs[k + 1] - xs[k]
        t = (x - xs[k]) / h
        if dy < _LINEAR_BELOW:
            # A rise far below any output's resolution (MANUAL_CONTROL's is 1/1000): a straight
            # line, which rounding cannot turn back, where the tangents have lost their digits.
            return lo + dy * t
        t2 = t * t
        t3 = t2 * t
        # The Hermite segment as lo + dy * s(t), s rising from 0 to 1: a segment only an ulp or two
        # high then rounds to its two end values in order instead of wobbling between them.
        s = (
            t2 * (3.0 - 2.0 * t)
            + h * ((t3 - 2.0 * t2 + t) * self._m[k] + (t3 - t2) * self._m[k + 1]) / dy
        )
        y = lo + dy * s
        # Rounding can step a hair outside the segment; the limited tangents guarantee it is tiny.
        if y < lo:
            return lo
        if y > hi:
            return hi
        return y


def _fritsch_carlson_tangents(xs: list[float], ys: list[float]) -> list[float]:
    n = len(xs)
    secants = [(ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]) for i in range(n - 1)]
    tangents = [0.0] * n
    tangents[0] = secants[0]
    tangents[n - 1] = secants[n - 2]
    for i in range(1, n - 1):
        left, right = secants[i - 1], secants[i]
        tangents[i] = 0.0 if left * right <= 0.0 else (left + right) / 2.0
    for i in range(n - 1):
        d = secants[i]
        if d == 0.0:
            # A flat segment stays flat: both its end tangents must be zero.
            tangents[i] = 0.0
            tangents[i + 1] = 0.0
            continue
        a = tangents[i] / d
        b = tangents[i + 1] / d
        s = a * a + b * b
        if not math.isfinite(s):
            # A near-flat segment (denormal secant): flat tangents are always monotone.
            tangents[i] = 0.0
            tangents[i + 1] = 0.0
        elif s > 9.0:
            tau = 3.0 / math.sqrt(s)
            tangents[i] = tau * a * d
            tangents[i + 1] = tau * b * d
    return tangents


def mirrored_points(points: Sequence[tuple[float, float]]) -> list[tuple[float, float]]:
    """Points given for the positive half (starting at (0, 0)) → the odd-symmetric full curve."""
    positive = [(float(x), float(y)) for x, y in points]
    negative = [(-x, -y) for x, y in reversed(positive) if x > 0.0]
    return negative + positive


def curve_points(x: float, points: Sequence[tuple[float, float]]) -> float:
    """One-off evaluation of the monotone curve through `points` (the pipeline builds
    `MonotoneCurve` once instead)."""
    return MonotoneCurve(points)(x)
