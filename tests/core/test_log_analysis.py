"""Log analysis: percentiles, rates, jitter at rest, safety transitions, damaged logs."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core.logs.analysis import (
    LogReadError,
    analyze,
    analyze_file,
    format_text,
    read_log,
    rest_windows,
)
from app.core.logs.session_log import COLUMNS, SessionLog, percentile
from app.core.types import ControlFrame, FrameResult

BASE_NS = 1_000_000_000
DT_NS = 4_000_000  # 250 Hz


def frame_at(i: int, raw: int, final: float) -> ControlFrame:
    norm = (raw - 512) / 512
    return ControlFrame(
        roll=final,
        pitch=0.0,
        yaw=0.0,
        throttle=0.0,
        buttons=0,
        t_event_ns=BASE_NS + i * DT_NS,
        seq=i + 1,
        raw={"roll": raw},
        normalised={"roll": norm},
    )


def write_log(directory: Path, rows: list[tuple[ControlFrame, FrameResult | None, str]]) -> Path:
    log = SessionLog(directory, clock=lambda: BASE_NS)
    path = log.open({"app_version": "test"})
    for frame, result, state in rows:
        log.write_frame(frame, result, state, None)
    log.close()
    return path


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=1, max_size=200),
    st.floats(0, 100),
)
def test_percentile_matches_numpy_linear(values: list[float], q: float) -> None:
    assert percentile(sorted(values), q) == pytest.approx(
        float(np.percentile(values, q)), rel=1e-9, abs=1e-6
    )


def test_percentile_rejects_bad_input() -> None:
    with pytest.raises(ValueError):
        percentile([], 50)
    with pytest.raises(ValueError):
        percentile([1.0], 101)


def test_latency_rates_and_outcomes_from_known_frames(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    latencies = rng.integers(100, 9000, size=500)
    rows = []
    for i, latency in enumerate(latencies.tolist()):
        frame = frame_at(i, 512, 0.0)
        if i % 10 == 9:
            rows.append((frame, FrameResult(frame, "superseded"), "ENGAGED"))
        else:
            result = FrameResult(frame, "sent", frame.t_event_ns + latency * 1000, payload={"x": 0})
            rows.append((frame, result, "ENGAGED"))
    path = write_log(tmp_path, rows)
    _, result = analyze_file(path)
    sent_latencies = [lat for i, lat in enumerate(latencies.tolist()) if i % 10 != 9]
    assert result.frames == 500
    assert result.duration_s == pytest.approx(499 * DT_NS / 1e9)
    assert result.sent == 450 and result.outcomes == {"sent": 450, "superseded": 50}
    assert result.send_rate_hz == pytest.approx(450 / result.duration_s)
    assert result.frame_rate_hz == pytest.approx(500 / result.duration_s)
    for q in (50, 95, 99):
        assert result.latency_us[f"p{q}"] == pytest.approx(np.percentile(sent_latencies, q))
    assert result.latency_us["max"] == max(sent_latencies)
    assert result.latency_us["count"] == 450
    assert result.rows_dropped == 0  # from the sidecar summary
    assert result.app_version == "test"
    assert result.warnings == []


def test_jitter_at_rest_raw_normalised_and_final(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    rest_a = 512 + rng.integers(-3, 4, size=300)  # 1.2 s held at centre
    moving = [100 if k % 2 else 950 for k in range(20)]  # far outside any rest band
    rest_b = 800 + rng.integers(-4, 5, size=200)  # 0.8 s held off-centre
    raws = [*rest_a.tolist(), *moving, *rest_b.tolist()]
    rows = []
    smoothed = 0.0
    finals = []
    for i, raw in enumerate(raws):
        smoothed += 0.1 * ((raw - 512) / 512 - smoothed)  # an EMA standing in for the filter
        finals.append(smoothed)
        rows.append((frame_at(i, raw, smoothed), None, "ENGAGED"))
    path = write_log(tmp_path, rows)
    _, result = analyze_file(path, rest_band=0.02, rest_min_s=0.5)
    (jitter,) = result.jitter  # only roll has a source
    assert jitter.role == "roll"
    assert jitter.windows == 2

    def pooled(a: np.ndarray, b: np.ndarray) -> float:
        ss = ((a - a.mean()) ** 2).sum() + ((b - b.mean()) ** 2).sum()
        return math.sqrt(ss / (len(a) - 1 + len(b) - 1))

    # Rest is judged on the normalised value (not the lagging final), so windows are exact;
    # the statistics use each window's second half in time, after the filter has settled.
    assert jitter.rest_frames == len(rest_a) + len(rest_b)
    half_a = slice(len(rest_a) - len(rest_a) // 2, len(rest_a))
    half_b = slice(len(rest_b) - len(rest_b) // 2, len(rest_b))
    assert jitter.raw_std_counts == pytest.approx(pooled(rest_a[half_a], rest_b[half_b]))
    norm_a, norm_b = (rest_a - 512) / 512, (rest_b - 512) / 512
    assert jitter.norm_std == pytest.approx(pooled(norm_a[half_a], norm_b[half_b]), rel=1e-4)
    final = np.asarray(finals)
    fa, fb = final[: len(rest_a)], final[len(rest_a) + len(moving) :]
    assert jitter.final_std == pytest.approx(pooled(fa[half_a], fb[half_b]), rel=1e-3, abs=1e-6)
    assert jitter.filter_ratio is not None and jitter.filter_ratio < 1.0


def test_rest_windows_needs_minimum_duration() -> None:
    t = np.arange(100) * 0.004  # 0.4 s of perfectly still input
    values = np.zeros(100)
    assert rest_windows(t, values, 0.02, 0.5) == []
    assert rest_windows(t, values, 0.02, 0.3) == [(0, 100)]
    values[50] = 0.5  # one excursion splits it
    assert rest_windows(t, values, 0.02, 0.15) == [(0, 50), (51, 100)]


def test_estops_and_failsafes_from_safety_transitions(tmp_path: Path) -> None:
    states = ["DISENGAGED"] * 5 + ["ENGAGED"] * 5 + ["ESTOP"] * 3 + ["DISENGAGED"] * 2
    states += ["ENGAGED"] * 4 + ["FAILSAFE"] * 2 + ["ESTOP"] * 2
    rows = [(frame_at(i, 512, 0.0), None, s) for i, s in enumerate(states)]
    path = write_log(tmp_path, rows)
    _, result = analyze_file(path)
    assert result.estops == 2 and result.failsafes == 1
    assert [(t.before, t.after) for t in result.transitions] == [
        ("DISENGAGED", "ENGAGED"),
        ("ENGAGED", "ESTOP"),
        ("ESTOP", "DISENGAGED"),
        ("DISENGAGED", "ENGAGED"),
        ("ENGAGED", "FAILSAFE"),
        ("FAILSAFE", "ESTOP"),
    ]
    assert result.transitions[1].t_s == pytest.approx(10 * DT_NS / 1e9)
    text = format_text(result)
    assert "e-stops       2" in text and "ENGAGED → ESTOP" in text


def test_truncated_and_garbled_rows_are_named_and_the_rest_analysed(tmp_path: Path) -> None:
    rows = [(frame_at(i, 500 + i, 0.0), None, "ENGAGED") for i in range(40)]
    path = write_log(tmp_path, rows)
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[10].split(",")
    cells[3] = "5x9"  # roll_raw of line 11
    lines[10] = ",".join(cells)
    lines[20] = "\x00\x00garbage\n"
    text = "".join(lines) + "0.200000,41,fra"  # a row cut off by a crash
    path.write_text(text)
    data = read_log(path)
    assert data.frames == 38
    assert any(f"{path}:11: roll_raw: '5x9' is not a number" in w for w in data.warnings)
    assert any(
        w.startswith(f"{path}:21: expected {len(COLUMNS)} fields, got 1") for w in data.warnings
    )
    assert f"{path}:42: expected {len(COLUMNS)} fields, got 3 (truncated row?)" in data.warnings
    result = analyze(data)
    assert result.frames == 38 and len(result.warnings) == 3
    assert 10 not in [int(s) for s in data.seq]  # line 11 held seq 10


def test_unreadable_logs_raise_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(LogReadError, match="no such file"):
        read_log(tmp_path / "missing.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(LogReadError, match="no header"):
        read_log(empty)
    other = tmp_path / "other.csv"
    other.write_text("a,b,c\n1,2,3\n")
    with pytest.raises(LogReadError, match=r"other.csv:1: no header row.*t_s"):
        read_log(other)


def test_header_only_log_analyses_as_empty(tmp_path: Path) -> None:
    path = write_log(tmp_path, [])
    _, result = analyze_file(path)
    assert result.frames == 0 and result.duration_s == 0.0
    assert result.send_rate_hz is None and result.latency_us["p50"] is None
    assert "no sent frames" in format_text(result)


def test_bad_sidecar_is_a_warning_not_a_failure(tmp_path: Path) -> None:
    path = write_log(tmp_path, [(frame_at(0, 512, 0.0), None, "ENGAGED")])
    path.with_suffix(".json").write_text("{not json")
    data = read_log(path)
    assert data.frames == 1 and data.sidecar is None
    assert any("sidecar is not valid JSON" in w for w in data.warnings)
