"""Small stateful per-axis filters: EMA, the 1€ filter, spike rejection, range validation.

Each has `update(x, t_ns) -> float` and `reset()`. They are time-aware: they use the real
interval between samples (`t_ns`, monotonic nanoseconds), so a stick reporting at 125 Hz and one
at 1 kHz are smoothed the same way. They run per sample on the control path: plain Python, no
allocation per call, no I/O, no locks, no Qt.
"""

from __future__ import annotations

import math

_NS_PER_S = 1e-9
_TWO_PI = 2.0 * math.pi


def smoothing_alpha(cutoff_hz: float, dt_s: float) -> float:
    """α of a first-order low-pass for cut-off `cutoff_hz` over a step of `dt_s` seconds:
    α = 1 / (1 + τ/dt) = dt / (dt + τ) with τ = 1 / (2π·fc)."""
    tau = 1.0 / (_TWO_PI * cutoff_hz)
    return dt_s / (dt_s + tau)


class EmaFilter:
    """Exponential moving average `y = α·x + (1−α)·y₋₁`.

    Two ways to set it:
    - `alpha=`: a fixed α per sample, as the seed project had. This assumes the device's nominal
      report rate: at a different rate the same α gives a different cut-off.
    - `cutoff_hz=`: α is computed from the actual interval each sample (α = dt/(dt+τ),
      τ = 1/(2π·fc)), so the smoothing does not depend on the report rate.
    The first sample passes through unchanged."""

    __slots__ = ("_alpha", "_cutoff_hz", "_t_ns", "_y")

    def __init__(self, *, alpha: float | None = None, cutoff_hz: float | None = None) -> None:
        if (alpha is None) == (cutoff_hz is None):
            raise ValueError("EmaFilter needs exactly one of alpha or cutoff_hz")
        if alpha is not None and not 0.0 < alpha <= 1.0:
            raise ValueError(f"EMA alpha {alpha} is out of range (0, 1]")
        if cutoff_hz is not None and not cutoff_hz > 0.0:
            raise ValueError(f"EMA cut-off {cutoff_hz} Hz must be > 0")
        self._alpha = alpha
        self._cutoff_hz = cutoff_hz
        self._y: float | None = None
        self._t_ns = 0

    def update(self, x: float, t_ns: int) -> float:
        y = self._y
        if y is None:
            self._y = x
            self._t_ns = t_ns
            return x
        if self._alpha is not None:
            a = self._alpha
        else:
            dt = (t_ns - self._t_ns) * _NS_PER_S
            if dt <= 0.0:
                return y  # same instant (or clock misuse): nothing to smooth over
            a = smoothing_alpha(self._cutoff_hz, dt)  # type: ignore[arg-type]
        self._t_ns = t_ns
        y = a * x + (1.0 - a) * y
        self._y = y
        return y

    def reset(self) -> None:
        self._y = None
        self._t_ns = 0


class OneEuroFilter:
    """The 1€ filter (Casiez, Roussel, Vogel, CHI 2012): a low-pass whose cut-off rises with speed.

    Per sample, with Te the real interval since the previous sample:
      dx  = (x − x̂₋₁) / Te,   dx̂ = α(d_cutoff)·dx + (1 − α(d_cutoff))·dx̂₋₁
      fc  = min_cutoff + β·|dx̂|,   x̂ = α(fc)·x + (1 − α(fc))·x̂₋₁
      α(f) = 1 / (1 + τ/Te),  τ = 1/(2π·f).
    At rest it smooths jitter at `min_cutoff`; when the input moves the cut-off goes up and the
    lag goes down. The first sample passes through (x̂ = x, dx̂ = 0)."""

    __slots__ = ("_beta", "_d_cutoff", "_dx", "_min_cutoff", "_t_ns", "_x")

    def __init__(self, min_cutoff: float = 1.0, beta: float = 0.0, d_cutoff: float = 1.0) -> None:
        if not min_cutoff > 0.0:
            raise ValueError(f"1€ min_cutoff {min_cutoff} Hz must be > 0")
        if not beta >= 0.0:
            raise ValueError(f"1€ beta {beta} must be >= 0")
        if not d_cutoff > 0.0:
            raise ValueError(f"1€ d_cutoff {d_cutoff} Hz must be > 0")
        self._min_cutoff = min_cutoff
        self._beta = beta
        self._d_cutoff = d_cutoff
        self._x: float | None = None
        self._dx = 0.0
        self._t_ns = 0

    def update(self, x: float, t_ns: int) -> float:
        prev = self._x
        if prev is None:
            self._x = x
            self._dx = 0.0
            self._t_ns = t_ns
            return x
        te = (t_ns - self._t_ns) * _NS_PER_S
        if te <= 0.0:
            return prev
        self._t_ns = t_ns
        a_d = te / (te + 1.0 / (_TWO_PI * self._d_cutoff))
        dx = a_d * ((x - prev) / te) + (1.0 - a_d) * self._dx
        self._dx = dx
        fc = self._min_cutoff + self._beta * (dx if dx >= 0.0 else -dx)
        a = te / (te + 1.0 / (_TWO_PI * fc))
        y = a * x + (1.0 - a) * prev
        self._x = y
        return y

    def reset(self) -> None:
        self._x = None
        self._dx = 0.0
        self._t_ns = 0


class SpikeRejector:
    """Drops single-sample excursions that the next sample does not confirm.

    A jump larger than `threshold` (in the input's units) from the last good value is held back
    and the last good value is returned instead. The next sample decides: back near the old
    level → it was a spike (dropped, counted in `spikes_dropped`); still far from it → a real
    fast move, accepted at once. A genuine step therefore costs at most one sample.

    evdev reports only changes, so a real step followed by a still stick may never get a next
    sample: `settle(t_ns)` accepts a held jump once it is older than `confirm_ns`; the pipeline
    calls it on later batches."""

    __slots__ = ("_good", "_pending", "_pending_t_ns", "confirm_ns", "spikes_dropped", "threshold")

    def __init__(self, threshold: float, confirm_ns: int = 30_000_000) -> None:
        if not threshold > 0.0:
            raise ValueError(f"spike threshold {threshold} must be > 0")
        self.threshold = threshold
        self.confirm_ns = confirm_ns
        self.spikes_dropped = 0
        self._good: float | None = None
        self._pending: float | None = None
        self._pending_t_ns = 0

    @property
    def holding(self) -> bool:
        """True while a jump waits for its confirming sample."""
        return self._pending is not None

    def update(self, x: float, t_ns: int) -> float:
        good = self._good
        if good is None:
            self._good = x
            return x
        if self._pending is not None:
            self._pending = None
            if abs(x - good) <= self.threshold:
                self.spikes_dropped += 1  # the excursion was not confirmed
            self._good = x
            return x
        if abs(x - good) > self.threshold:
            self._pending = x
            self._pending_t_ns = t_ns
            return good
        self._good = x
        return x

    def settle(self, t_ns: int) -> float | None:
        """Accept a held jump no sample contradicted for `confirm_ns`; returns it, else None."""
        pending = self._pending
        if pending is None or t_ns - self._pending_t_ns < self.confirm_ns:
            return None
        self._pending = None
        self._good = pending
        return pending

    def accept(self, x: float) -> None:
        """Take `x` as the known-good current value (after a resync), dropping any held jump."""
        self._good = x
        self._pending = None

    def reset(self) -> None:
        self._good = None
        self._pending = None


class RangeValidator:
    """Keeps values inside [lo, hi] and NaN out: out-of-range values are clamped and counted in
    `clamped`; a NaN is dropped (the last good value, or `fallback` before any, is returned)
    and counted in `nan_dropped`. Nothing invalid is passed on."""

    __slots__ = ("_last", "clamped", "fallback", "hi", "lo", "nan_dropped")

    def __init__(self, lo: float, hi: float, fallback: float | None = None) -> None:
        if not lo <= hi:
            raise ValueError(f"range {lo}..{hi} is empty")
        self.lo = lo
        self.hi = hi
        self.fallback = lo if fallback is None else fallback
        self.clamped = 0
        self.nan_dropped = 0
        self._last: float | None = None

    def update(self, x: float, t_ns: int = 0) -> float:
        if x != x:  # NaN is the only value not equal to itself; cheaper than math.isnan
            self.nan_dropped += 1
            return self.fallback if self._last is None else self._last
        if x < self.lo:
            self.clamped += 1
            x = self.lo
        elif x > self.hi:
            self.clamped += 1
            x = self.hi
        self._last = x
        return x

    def reset(self) -> None:
        self._last = None
