"""Benchmarks: each script runs in --quick mode and writes JSON with the expected keys; the
latency matching and the filter measurements recover known delays from synthetic data.

No speed assertions here: the figures themselves belong in docs/benchmarks.md.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from benchmarks import _harness as h
from benchmarks import filters as filters_bench
from benchmarks import latency as latency_bench

REPO = Path(__file__).resolve().parent.parent


def run_quick(name: str, tmp_path: Path, *extra: str, timeout: float = 90.0) -> dict:
    out = tmp_path / f"{name}.json"
    proc = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / f"{name}.py"), "--quick", "--json", str(out)],
        cwd=tmp_path,  # the scripts must not depend on the working directory
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert out.is_file()
    assert str(out) in proc.stdout  # says where it wrote
    data = json.loads(out.read_text())
    assert data["quick"] is True
    assert data["machine"]["cores"] >= 1
    assert data["machine"]["python"].count(".") == 2
    return data


def test_pipeline_quick_writes_expected_keys(tmp_path):
    data = run_quick("pipeline", tmp_path)
    assert data["benchmark"] == "pipeline"
    cases = {(r["case"], r["axes_per_batch"]) for r in data["pipeline"]}
    for case in ("none", "ema", "one_euro", "shipped Extreme 3D Pro"):
        assert (case, 1) in cases and (case, 4) in cases
    for row in data["pipeline"]:
        assert row["per_batch"]["n"] > 1000
        assert 0 < row["per_batch"]["p50_us"] <= row["per_batch"]["p99_us"]
        assert row["saturation_samples_per_s"] > 0
    four = data["four_devices_4_axes"]
    assert four["core_fraction_at_4x1kHz"] > 0
    assert data["input_read_per_report"]["n"] > 1000
    send = data["safety_and_send_per_frame"]
    assert send["frames_sent"] >= send["n"]  # every timed submit really went out
    assert send["datagrams_received"] > 0
    assert {t["target"] for t in data["targets"]} and all("met" in t for t in data["targets"])


def test_filters_quick_writes_expected_keys_and_sane_ordering(tmp_path):
    data = run_quick("filters", tmp_path)
    assert set(data["results"]) == {"1000Hz", "125Hz"}
    rows = {r["setting"]: r for r in data["results"]["1000Hz"]}
    assert {name for name, _ in filters_bench.SETTINGS} == set(rows)
    none, heavy = rows["none"], rows["EMA α=0.05"]
    # Unfiltered: no lag, and the raw noise shows (σ 2.5 counts, within sampling error).
    assert abs(none["ramp_lag_ms"]) < 0.5 and abs(none["sine_1hz"]["lag_ms"]) < 0.5
    assert 2.0 < none["rest"]["std_counts"] < 3.0
    assert none["step"]["quiet_sensor_final_fraction"] == pytest.approx(1.0, abs=0.01)
    # Heavy smoothing: less jitter, more lag.
    assert heavy["rest"]["std_counts"] < none["rest"]["std_counts"] / 3
    assert heavy["ramp_lag_ms"] > 10 * max(none["ramp_lag_ms"], 0.1)
    shipped = data["shipped"]["by_role"]
    assert "roll" in shipped and shipped["roll"][0]["axes"] >= 1


def test_gui_quick_writes_expected_keys(tmp_path):
    data = run_quick("gui", tmp_path, timeout=120.0)
    for run in ("demo", "input_1khz"):
        r = data[run]
        assert r["refreshes"] > 10
        assert r["refresh_ms"]["p50"] is not None and r["refresh_ms"]["p50"] > 0
        assert r["process_cpu_pct"] > 0
    assert data["demo"]["devices"] == 3
    assert data["input_1khz"]["reports_written"] > 500
    assert data["input_1khz"]["datagrams_received"] > 0
    assert data["peak_rss_mb_this_process"] > 10
    assert data["startup"]["runs"] == 1 and data["startup"]["wall_to_exit_s"][0] > 0


def test_latency_quick_writes_expected_keys(tmp_path):
    data = run_quick("latency", tmp_path, timeout=120.0)
    assert set(data["policies"]) == {"on-change", "fixed-50", "qgc-25", "on-change-no-keepalive"}
    for policy in data["policies"].values():
        for scenario in ("ramp-1k", "ramp-125", "steps"):
            s = policy[scenario]
            assert s["n"] > 0 and s["p50_ms"] is not None, (scenario, s)
        assert policy["ramp-1k"]["datagram_age"]["n"] > 0
    assert data["filtered"]["ramp-1k"]["n"] > 0
    assert data["filtered"]["steps"]["first_change"]["n"] > 0
    assert data["gui_error"] is None and data["gui"]["ramp-1k"]["n"] > 0
    assert 0 < data["switch_interval_s"] < 0.1
    assert data["gui"]["link"]["gui_refreshes"] > 10
    assert set(data["ratios"]) == {"ramp-1k", "ramp-125", "steps"}
    assert {t["target"] for t in data["targets"]} >= {"isolated steps p99 (on-change)"}
    # The evemu-stream runs: steps reach the wire (the old anchor held them ~1 s: none did).
    assert set(data["evemu_stream"]) == set(latency_bench.EVEMU_STREAMS)
    for name, res in data["evemu_stream"].items():
        assert res["steps"]["steps_written"] > 0 and res["steps"]["n"] > 0, name
        assert res["link"][0]["frames_sent"] > 0
    evemu_targets = [t for t in data["targets"] if "evemu" in t["target"]]
    assert len(evemu_targets) == len(latency_bench.EVEMU_STREAMS)


def test_the_evemu_writer_prints_lines_the_app_reads_with_the_recorders_times():
    from app.core.input import evemu
    from benchmarks._wire import evemu_report_bytes

    epoch = time.monotonic_ns() - 2_500_000_000  # the recorder started 2.5 s ago
    parser = evemu.EvemuParser("wire")
    parser.feed_line("N: bench")
    parser.feed_line("I: 0003 1209 be7c 0001")
    lines = evemu_report_bytes(700, epoch).decode().splitlines()
    events = [parser.feed_line(line) for line in lines]
    assert [(e.type, e.code, e.value) for e in events] == [(3, 0, 700), (0, 0, 0)]
    assert 2.5 <= events[0].t_ns / 1e9 < 2.5 + 5.0


# ------------------------------------------------------------------ the analysis itself
def _table() -> np.ndarray:
    return h.roll_table(h.bench_device_info(), h.bench_profile())


def test_roll_table_is_the_apps_mapping_and_strictly_increasing():
    table = _table()
    assert table[0] == -1000 and table[-1] == 1000
    assert np.all(np.diff(table) > 0)  # each raw value has its own MANUAL_CONTROL y


def test_analyse_recovers_known_delays_for_ramp_and_steps():
    table = _table()
    t0 = 10_000_000_000
    writes, datagrams = [], []
    # From rest at the centre (where the engage datagrams left it): a 1 kHz ramp up 512→552,
    # then down to 542; every report on the wire 300 µs later.
    value, t = h.CENTRE, t0
    for i in range(50):
        direction = 1 if i < 40 else -1
        value += direction
        writes.append((t, value, direction, 0))
        datagrams.append((t + 300_000, 1, 0, int(table[value]), 0, 0))
        t += 1_000_000
    # Keepalive resend of the last value: must not count.
    datagrams.append((t + 5_000_000, 1, 0, int(table[value]), 0, 0))
    # Two isolated steps, seen after 2 ms and 7 ms.
    t_s1, t_s2 = t + 100_000_000, t + 200_000_000
    writes += [(t_s1, 600, 1, 4), (t_s2, 450, -1, 4)]
    datagrams += [
        (t_s1 + 2_000_000, 1, 0, int(table[600]), 0, 0),
        (t_s1 + 20_000_000, 1, 0, int(table[600]), 0, 0),  # keepalive
        (t_s2 + 7_000_000, 1, 0, int(table[450]), 0, 0),
    ]
    res = latency_bench.analyse(
        np.array(writes, dtype=np.int64),
        np.array(datagrams, dtype=np.int64),
        table,
        t_s2 + 50_000_000,
        cap_ns=4_000_000,
    )
    ramp = res["ramp-1k"]
    assert ramp["reports_written"] == 50
    assert ramp["report_to_wire_ns"] == [300_000] * 50
    assert ramp["datagram_age_ns"] == [300_000] * 50
    assert res["unmatched_datagrams"] == 0
    steps = res["steps"]
    assert steps["t100_ns"] == [2_000_000, 7_000_000]
    assert steps["first_change_ns"] == [2_000_000, 7_000_000]


def test_analyse_sees_a_fixed_rate_loop_as_waiting_for_the_tick():
    table = _table()
    t0 = 1_000_000_000
    writes = [(t0 + i * 1_000_000, 500 + i, 1, 0) for i in range(1, 81)]
    # A 40 ms loop: ticks at t0+40 ms and t0+80 ms carry the newest value at that moment.
    datagrams = [
        (t0 + 40_000_000, 1, 0, int(table[540]), 0, 0),
        (t0 + 80_000_000 + 100_000, 1, 0, int(table[580]), 0, 0),
    ]
    res = latency_bench.analyse(
        np.array(writes, dtype=np.int64),
        np.array(datagrams, dtype=np.int64),
        table,
        t0 + 200_000_000,
        cap_ns=4_000_000,
    )
    waits = sorted(res["ramp-1k"]["report_to_wire_ns"])
    assert len(waits) == 80
    assert waits[0] == 0 and waits[-1] == 39_100_000  # report 541 waits for the 80 ms tick...
    assert res["ramp-1k"]["datagram_age_ns"] == [0, 100_000]  # ...but each datagram is fresh


def test_filter_measurements_recover_a_known_ema_lag():
    # α fixed per sample, noise-free, every sample a change: lag = (1 − α)/α samples exactly.
    spec = {"type": "ema", "alpha": 0.25}
    t = np.arange(3000) / 1000.0
    raw = np.rint(filters_bench.CENTRE + 400 * np.sin(2 * np.pi * t)).astype(np.int64)
    out = filters_bench.run_filter(spec, raw, 1000)
    assert out[0] == pytest.approx((raw[0] - filters_bench.CENTRE) / filters_bench.HALF)
    lag = filters_bench.ramp_lag_ms({"type": "none"}, 1000, seed=1)
    assert abs(lag) < 0.5
    sine = filters_bench.sine_metrics({"type": "none"}, 1000, 3.0, seed=2)
    assert abs(sine["lag_ms"]) < 0.3 and sine["gain"] == pytest.approx(1.0, abs=0.01)
    ema = filters_bench.sine_metrics(spec, 1000, 3.0, seed=2)
    assert ema["lag_ms"] == pytest.approx(3.0, abs=0.6)  # (1 − 0.25) / 0.25 = 3 samples


def test_cpu_quick_measures_every_scenario_of_the_bridge(tmp_path):
    data = run_quick("cpu", tmp_path, timeout=180.0)
    assert data["benchmark"] == "cpu"
    results = data["results"]
    assert set(results) == {"rest", "demo", "demo_core_only", "held_file", "held_stream"}
    for name, row in results.items():
        assert row["alive_through_window"], f"{name}: the bridge ended inside its window"
        assert 0 < row["cpu_pct"] < 200 and row["window_s"] > 1.0, (name, row)
        assert row["met"] == (row["cpu_pct"] <= row["target_pct"])
