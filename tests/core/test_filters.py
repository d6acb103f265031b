"""Filters: the 1€ filter against a hand-worked trace, EMA timing, 1€ vs EMA lag, spikes, ranges."""

import math
import random

import pytest

from app.core.processing.filters import EmaFilter, OneEuroFilter, RangeValidator, SpikeRejector

MS = 1_000_000  # ns


def test_one_euro_matches_hand_worked_trace():
    # Casiez et al. 2012, min_cutoff = 1 Hz, beta = 0.5, d_cutoff = 1 Hz, Te = 10 ms.
    # alpha(fc) = 1 / (1 + tau/Te), tau = 1/(2π fc):  alpha(1 Hz) = 1 / (1 + 15.9155) = 0.059117.
    # k  x    dx = (x − x̂₋₁)/Te   dx̂ = 0.059117·dx + 0.940883·dx̂₋₁   fc = 1 + 0.5|dx̂|   x̂
    # 0  0    —                    0                                  —                 0
    # 1  1    100                  5.9117                             3.9559 (α .19907) 0.19907
    # 2  1    80.0926              10.2971                            6.1486 (α .27867) 0.42227
    # 3  1    57.7733              13.1038                            7.5519 (α .32180) 0.60818
    # 4  0.5  −10.8184             11.6896                            6.8448 (α .30073) 0.57565
    f = OneEuroFilter(min_cutoff=1.0, beta=0.5, d_cutoff=1.0)
    expected = [0.0, 0.19907, 0.42227, 0.60818, 0.57565]
    got = [f.update(x, k * 10 * MS) for k, x in enumerate([0.0, 1.0, 1.0, 1.0, 0.5])]
    assert got == pytest.approx(expected, abs=2e-5)


def test_one_euro_with_zero_beta_is_a_fixed_low_pass():
    f = OneEuroFilter(min_cutoff=2.0, beta=0.0)
    f.update(0.0, 0)
    a = 1.0 / (1.0 + (1.0 / (2 * math.pi * 2.0)) / 0.004)
    assert f.update(1.0, 4 * MS) == pytest.approx(a)


def test_one_euro_ignores_repeated_timestamp_and_resets():
    f = OneEuroFilter(1.0, 0.1)
    f.update(0.2, 5 * MS)
    assert f.update(0.9, 5 * MS) == 0.2  # dt = 0: nothing to filter over
    f.reset()
    assert f.update(0.7, 6 * MS) == 0.7


def test_ema_fixed_alpha_is_the_seed_formula():
    f = EmaFilter(alpha=0.25)
    assert f.update(1.0, 0) == 1.0
    assert f.update(0.0, 1 * MS) == pytest.approx(0.75)
    assert f.update(0.0, 2 * MS) == pytest.approx(0.5625)


def _step_response(make, rate_hz, t_s):
    f = make()
    period = int(1e9 / rate_hz)
    f.update(0.0, 0)
    y = 0.0
    for k in range(1, int(t_s * rate_hz) + 1):
        y = f.update(1.0, k * period)
    return y


def test_ema_cutoff_does_not_depend_on_report_rate_but_fixed_alpha_does():
    by_cutoff = [_step_response(lambda: EmaFilter(cutoff_hz=2.0), r, 0.1) for r in (125, 1000)]
    # Continuous first-order response at 0.1 s with fc = 2 Hz: 1 − e^(−0.1·2π·2) = 0.715.
    assert by_cutoff[0] == pytest.approx(0.715, abs=0.05)
    assert by_cutoff[1] == pytest.approx(0.715, abs=0.05)
    by_alpha = [_step_response(lambda: EmaFilter(alpha=0.05), r, 0.1) for r in (125, 1000)]
    assert by_alpha[1] - by_alpha[0] > 0.3  # same α, 8× the samples: much faster


def test_ema_rejects_bad_settings():
    with pytest.raises(ValueError):
        EmaFilter()
    with pytest.raises(ValueError):
        EmaFilter(alpha=0.5, cutoff_hz=3.0)
    with pytest.raises(ValueError, match="alpha"):
        EmaFilter(alpha=1.5)
    with pytest.raises(ValueError, match="min_cutoff"):
        OneEuroFilter(min_cutoff=0.0)


def _rest_then_ramp(rate_hz=250, seed=7):
    """Jitter ±0.01 at rest for 2 s, then a ramp of 1.5/s for 0.5 s (same jitter)."""
    rng = random.Random(seed)
    period = int(1e9 / rate_hz)
    samples = []
    for k in range(int(2.5 * rate_hz)):
        t = k / rate_hz
        truth = 0.0 if t < 2.0 else 1.5 * (t - 2.0)
        samples.append((k * period, truth, truth + rng.uniform(-0.01, 0.01)))
    return samples


def _run(f, samples):
    rest, ramp = [], []
    for t_ns, truth, x in samples:
        y = f.update(x, t_ns)
        if 1.0 <= t_ns / 1e9 < 2.0:
            rest.append(y)
        elif t_ns / 1e9 >= 2.2:
            ramp.append(abs(y - truth))
    mean = sum(rest) / len(rest)
    jitter = math.sqrt(sum((y - mean) ** 2 for y in rest) / len(rest))
    return jitter, sum(ramp) / len(ramp)


def test_one_euro_lags_less_than_ema_at_equal_jitter():
    samples = _rest_then_ramp()
    euro_jitter, euro_lag = _run(OneEuroFilter(min_cutoff=1.0, beta=5.0), samples)
    # Find the EMA cut-off that leaves the same jitter at rest (bisection on cut-off).
    lo, hi = 0.05, 50.0
    for _ in range(40):
        mid = math.sqrt(lo * hi)
        jitter, _ = _run(EmaFilter(cutoff_hz=mid), samples)
        lo, hi = (mid, hi) if jitter < euro_jitter else (lo, mid)
    ema_jitter, ema_lag = _run(EmaFilter(cutoff_hz=lo), samples)
    assert ema_jitter == pytest.approx(euro_jitter, rel=0.05)
    assert euro_lag < 0.5 * ema_lag


def test_spike_rejector_drops_unconfirmed_single_sample():
    s = SpikeRejector(threshold=100)
    assert s.update(500, 0) == 500
    assert s.update(1020, 1 * MS) == 500  # held
    assert s.holding
    assert s.update(505, 2 * MS) == 505  # next sample is back: it was a spike
    assert s.spikes_dropped == 1
    assert not s.holding


def test_spike_rejector_accepts_real_step_after_one_sample():
    s = SpikeRejector(threshold=100)
    s.update(500, 0)
    assert s.update(900, 1 * MS) == 500  # the one sample a genuine step costs
    assert s.update(905, 2 * MS) == 905
    assert s.update(910, 3 * MS) == 910
    assert s.spikes_dropped == 0
    # Small moves are never held.
    assert s.update(980, 4 * MS) == 980


def test_spike_rejector_settles_a_held_step_with_no_next_sample():
    s = SpikeRejector(threshold=100, confirm_ns=30 * MS)
    s.update(500, 0)
    s.update(900, 10 * MS)
    assert s.settle(20 * MS) is None  # too early to tell
    assert s.settle(41 * MS) == 900
    assert not s.holding
    assert s.update(903, 50 * MS) == 903


def test_range_validator_clamps_and_counts_and_drops_nan():
    v = RangeValidator(0, 1023)
    assert v.update(-5) == 0
    assert v.update(2000) == 1023
    assert v.update(512) == 512
    assert v.clamped == 2
    assert v.update(float("nan")) == 512
    assert v.nan_dropped == 1
    fresh = RangeValidator(-1.0, 1.0, fallback=0.0)
    assert fresh.update(float("nan")) == 0.0
