"""Filter quality: jitter at rest against lag in motion, for EMA and the 1€ filter.

Signals are what a 10-bit stick (0..1023) gives evdev: the true position plus Gaussian sensor
noise (σ = 2.5 raw counts), quantised to whole counts, clipped to the range, and — as evdev
does — reported only when the value changes (irregular sample times; both filters are
time-aware). Kernel fuzz filtering is not applied (most sticks in devices.json report fuzz 0 for
the main axes or a small one). The app's own `EmaFilter` / `OneEuroFilter` run on the
normalised value exactly as `AxisChain` feeds them (no dead zone here, so nothing hides jitter).

Per setting and report rate (1 kHz and 125 Hz):
- rest: output std (raw counts and MANUAL_CONTROL units) and how often the sent value changes
  (what an on-change link would send while the pilot holds the stick still);
- ramp (full range per second): mean delay of the output behind the true position;
- 1 Hz sine (amplitude 0.5): delay by cross-correlation, and amplitude kept;
- step of half the range in one report: time to 90 % with noise, and where the output stops
  if the sensor goes quiet after the step (no more events: a filter only moves on a sample).
Then the settings the shipped profiles use (profiles/*.json) and the defaults in profiles.py.

Run: python benchmarks/filters.py [--quick] [--json PATH].
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

if __package__ in (None, ""):
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np

from app.core import xdg
from app.core.processing.filters import EmaFilter, OneEuroFilter
from app.core.processing.profiles import FilterConfig
from benchmarks import _harness as h

RAW_MAX = 1023
CENTRE = RAW_MAX / 2.0
HALF = RAW_MAX / 2.0
NOISE_COUNTS = 2.5
RATES_HZ = (1000, 125)
REST_LEVEL = 0.3  # holding a gentle turn: off centre, so no dead zone would matter either

SETTINGS: list[tuple[str, dict[str, Any]]] = [
    ("none", {"type": "none"}),
    *[(f"EMA α={a:g}", {"type": "ema", "alpha": a}) for a in (0.5, 0.3, 0.2, 0.1, 0.05)],
    *[(f"EMA fc={fc:g} Hz", {"type": "ema", "cutoff_hz": fc}) for fc in (20.0, 10.0, 5.0)],
    *[
        (f"1€ fc=2 β={b:g}", {"type": "one_euro", "min_cutoff": 2.0, "beta": b, "d_cutoff": 1.0})
        for b in (0.0, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)
    ],
    ("1€ fc=1 β=5", {"type": "one_euro", "min_cutoff": 1.0, "beta": 5.0, "d_cutoff": 1.0}),
    ("1€ fc=4 β=5", {"type": "one_euro", "min_cutoff": 4.0, "beta": 5.0, "d_cutoff": 1.0}),
]


def make_filter(spec: dict[str, Any]) -> EmaFilter | OneEuroFilter | None:
    if spec["type"] == "ema":
        return EmaFilter(alpha=spec.get("alpha"), cutoff_hz=spec.get("cutoff_hz"))
    if spec["type"] == "one_euro":
        return OneEuroFilter(spec["min_cutoff"], spec["beta"], spec["d_cutoff"])
    return None


def sensor(truth: np.ndarray, rng: np.random.Generator, noise: float = NOISE_COUNTS) -> np.ndarray:
    """True normalised positions → raw counts as the device reports them."""
    raw = np.rint(CENTRE + truth * HALF + rng.normal(0.0, noise, truth.size))
    return np.clip(raw, 0, RAW_MAX).astype(np.int64)


def run_filter(spec: dict[str, Any], raw: np.ndarray, rate_hz: int) -> np.ndarray:
    """Filter output held between events, on the report grid (what the link would see)."""
    f = make_filter(spec)
    period = int(1e9 / rate_hz)
    out = np.empty(raw.size, dtype=np.float64)
    y = (raw[0] - CENTRE) / HALF
    last = None
    t = 1_000_000_000
    for i, r in enumerate(raw.tolist()):
        t += period
        if r != last:  # evdev reports changes only
            last = r
            x = (r - CENTRE) / HALF
            y = f.update(x, t) if f is not None else x
        out[i] = y
    return out


def rest_metrics(spec: dict[str, Any], rate: int, seconds: float, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    truth = np.full(n, REST_LEVEL)
    out = run_filter(spec, sensor(truth, rng), rate)[n // 10 :]  # past the start-up
    sent = np.rint(out * 1000.0)
    return {
        "std_counts": float(np.std(out) * HALF),
        "std_manual_control": float(np.std(sent)),
        "peak_to_peak_manual_control": float(sent.max() - sent.min()),
        "value_changes_per_s": float(np.count_nonzero(np.diff(sent)) / (out.size / rate)),
    }


def ramp_lag_ms(spec: dict[str, Any], rate: int, seed: int) -> float:
    """Mean delay behind a ramp of 2 units/s (−0.8 → +0.8), measured over its middle half."""
    rng = np.random.default_rng(seed)
    speed = 2.0
    t = np.arange(int(0.2 * rate + 0.8 * rate)) / rate
    truth = np.clip(-0.8 + speed * (t - 0.2), -0.8, 0.8)
    out = run_filter(spec, sensor(truth, rng), rate)
    mid = (truth > -0.4) & (truth < 0.4)
    return float(np.mean(truth[mid] - out[mid]) / speed * 1000.0)


def sine_metrics(spec: dict[str, Any], rate: int, seconds: float, seed: int) -> dict[str, float]:
    """1 Hz, amplitude 0.5: least-squares fit of the output to A·sin + B·cos + C over whole
    periods after the first; delay = −phase / ω, gain = √(A² + B²) / 0.5 (noise-free)."""
    rng = np.random.default_rng(seed)
    omega = 2.0 * np.pi
    t = np.arange(int(seconds * rate)) / rate
    truth = 0.5 * np.sin(omega * t)
    out = run_filter(spec, sensor(truth, rng), rate)
    keep = t >= 1.0  # the first period: filter start-up
    tt, yy = t[keep], out[keep]
    basis = np.column_stack([np.sin(omega * tt), np.cos(omega * tt), np.ones_like(tt)])
    (a, b, _c), *_ = np.linalg.lstsq(basis, yy, rcond=None)
    phase = float(np.arctan2(b, a))  # output = R·sin(ωt + phase); a lag is a negative phase
    return {"lag_ms": -phase / omega * 1000.0, "gain": float(np.hypot(a, b) / 0.5)}


def step_metrics(spec: dict[str, Any], rate: int, seed: int) -> dict[str, float | None]:
    """0 → 0.5 in one report. With noise: time to 90 %. Quiet sensor: final fraction reached."""
    rng = np.random.default_rng(seed)
    n = int(0.6 * rate)
    truth = np.where(np.arange(n) < rate // 10, 0.0, 0.5)
    out = run_filter(spec, sensor(truth, rng), rate)
    after = out[rate // 10 :]
    hit = np.flatnonzero(after >= 0.45)
    t90 = float(hit[0] / rate * 1000.0) if hit.size else None
    quiet = run_filter(spec, sensor(truth, rng, noise=0.0), rate)
    return {"to_90pct_ms_noisy": t90, "quiet_sensor_final_fraction": float(quiet[-1] / 0.5)}


def evaluate(rate: int, quick: bool) -> list[dict[str, Any]]:
    rest_s, sine_s = (2.0, 3.0) if quick else (20.0, 10.0)
    rows = []
    for i, (name, spec) in enumerate(SETTINGS):
        seed = 1000 * rate + i
        rows.append(
            {
                "setting": name,
                "filter": spec,
                "rest": rest_metrics(spec, rate, rest_s, seed),
                "ramp_lag_ms": ramp_lag_ms(spec, rate, seed + 1),
                "sine_1hz": sine_metrics(spec, rate, sine_s, seed + 2),
                "step": step_metrics(spec, rate, seed + 3),
            }
        )
    return rows


def shipped_filters() -> dict[str, Any]:
    """What profiles/*.json use per role, and the code's defaults."""
    by_role: dict[str, Counter] = {}
    for path in sorted(xdg.shipped_profiles_dir().glob("*.json")):
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as exc:
            raise SystemExit(f"filters: cannot read shipped profile {path}: {exc}") from exc
        for axis in doc.get("axes", {}).values():
            role = axis.get("role", "unused")
            if role == "unused":
                continue
            f = axis.get("filter", {"type": "none"})
            key = json.dumps(f, sort_keys=True)
            by_role.setdefault(role, Counter())[key] += 1
    return {
        "by_role": {
            role: [{"filter": json.loads(k), "axes": n} for k, n in counts.most_common()]
            for role, counts in sorted(by_role.items())
        },
        "code_default": {
            "FilterConfig()": FilterConfig().type,
            "generic_profile": "no filter (profiles.generic_profile sets none)",
        },
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="shorter signals (smoke test)")
    parser.add_argument("--json", type=Path, help="output file (default benchmarks/results/)")
    args = parser.parse_args(argv)
    started = time.monotonic()
    machine = h.machine_info()
    results = {f"{rate}Hz": evaluate(rate, args.quick) for rate in RATES_HZ}
    shipped = shipped_filters()
    data = {
        "benchmark": "filters",
        "quick": args.quick,
        "machine": machine,
        "wall_time_s": time.monotonic() - started,
        "signal": {
            "axis": f"0..{RAW_MAX} (10-bit), normalised around {CENTRE}",
            "noise_counts_sigma": NOISE_COUNTS,
            "rest_level": REST_LEVEL,
            "ramp_units_per_s": 2.0,
            "sine": "1 Hz, amplitude 0.5",
            "step": "0 → 0.5 in one report",
            "reporting": "changes only (evdev)",
        },
        "results": results,
        "shipped": shipped,
    }
    path = h.write_json(data, args.json, "filters")
    for rate_key, rows in results.items():
        table = []
        for r in rows:
            step = r["step"]
            table.append(
                [
                    r["setting"],
                    h.fmt(r["rest"]["std_counts"], 2),
                    h.fmt(r["rest"]["std_manual_control"], 2),
                    h.fmt(r["rest"]["value_changes_per_s"], 0),
                    h.fmt(r["ramp_lag_ms"], 1),
                    h.fmt(r["sine_1hz"]["lag_ms"], 1),
                    h.fmt(r["sine_1hz"]["gain"], 3),
                    h.fmt(step["to_90pct_ms_noisy"], 1),
                    f"{step['quiet_sensor_final_fraction']:.0%}",
                ]
            )
        h.print_table(
            f"Filters at {rate_key} (noise σ={NOISE_COUNTS} counts)",
            [
                "setting",
                "rest std cnt",
                "rest std MC",
                "MC changes/s",
                "ramp lag ms",
                "sine lag ms",
                "sine gain",
                "step 90% ms",
                "quiet step",
            ],
            table,
        )
    print("\nShipped profiles (profiles/*.json), filter per role:")
    for role, entries in shipped["by_role"].items():
        text = "; ".join(f"{e['axes']}× {json.dumps(e['filter'])}" for e in entries)
        print(f"  {role}: {text}")
    print(f"  code default FilterConfig(): {shipped['code_default']['FilterConfig()']}")
    print(f"\nwrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
