"""`motion-cockpit analyze`: text and JSON output, warnings for damaged logs, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.cli import main
from app.core.logs.session_log import COLUMNS, SessionLog
from app.core.types import ControlFrame, FrameResult

BASE_NS = 2_000_000_000


def write_log(directory: Path, latencies_us: list[int], states: list[str] | None = None) -> Path:
    log = SessionLog(directory, clock=lambda: BASE_NS)
    path = log.open({"app_version": "cli-test"})
    states = states or ["ENGAGED"] * len(latencies_us)
    for i, (latency, state) in enumerate(zip(latencies_us, states, strict=True)):
        raw = 512 + (i % 5) - 2
        frame = ControlFrame(
            roll=0.0, pitch=0.0, yaw=0.0, throttle=0.2, buttons=0,
            t_event_ns=BASE_NS + i * 5_000_000, seq=i + 1,
            raw={"roll": raw}, normalised={"roll": (raw - 512) / 512},
        )  # fmt: skip
        result = FrameResult(frame, "sent", frame.t_event_ns + latency * 1000, payload={"x": 0})
        log.write_frame(frame, result, state, None)
    log.note_event("transition", "ENGAGED->ESTOP: button")
    log.close()
    return path


def test_json_output_has_the_numbers(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    latencies = list(range(300, 300 + 7 * 400, 7))  # 400 known latencies
    states = ["ENGAGED"] * 300 + ["ESTOP"] * 100
    path = write_log(tmp_path, latencies, states)
    assert main(["analyze", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["frames"] == 400 and out["sent"] == 400
    assert out["duration_s"] == pytest.approx(399 * 0.005)
    assert out["send_rate_hz"] == pytest.approx(400 / (399 * 0.005))
    for q in (50, 95, 99):
        assert out["latency_us"][f"p{q}"] == pytest.approx(np.percentile(latencies, q))
    assert out["latency_us"]["max"] == latencies[-1]
    assert out["estops"] == 1 and out["failsafes"] == 0
    assert (
        out["transitions"][0]["before"] == "ENGAGED" and out["transitions"][0]["after"] == "ESTOP"
    )
    roll = out["jitter_at_rest"]["roll"]
    assert roll["windows"] == 1 and roll["raw_std_counts"] > 1.0  # raw cycles 510..514
    assert roll["final_std"] == 0.0 and roll["filter_ratio"] == 0.0  # final held at 0
    assert out["rows_dropped"] == 0 and out["app_version"] == "cli-test"
    assert out["events"][0]["kind"] == "transition"
    assert out["warnings"] == [] and out["report"] is None


def test_text_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_log(tmp_path, [1000] * 200)
    assert main(["analyze", str(path)]) == 0
    out = capsys.readouterr().out
    assert "latency µs    p50 1000.0" in out
    assert "jitter at rest" in out and "roll" in out
    assert "e-stops       0" in out


def test_damaged_log_warns_with_line_and_still_analyses(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write_log(tmp_path, [800] * 100)
    with path.open("a") as fh:
        fh.write("0.600000,101,frame,51")  # the crash cut this row short
    assert main(["analyze", str(path), "--json"]) == 0
    captured = capsys.readouterr()
    assert json.loads(captured.out)["frames"] == 100
    assert f"{path}:103: expected {len(COLUMNS)} fields, got 4 (truncated row?)" in captured.err


def test_unreadable_logs_exit_1_with_message(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["analyze", str(tmp_path / "nope.csv")]) == 1
    assert "nope.csv: no such file" in capsys.readouterr().err
    junk = tmp_path / "junk.csv"
    junk.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
    assert main(["analyze", str(junk)]) == 1
    err = capsys.readouterr().err
    assert "junk.csv" in err and ("no header" in err or "unreadable header" in err)


def test_report_writes_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_log(tmp_path, [500 + i for i in range(300)])
    report = tmp_path / "out" / "report.png"
    assert main(["analyze", str(path), "--report", str(report)]) == 0
    assert report.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report.stat().st_size > 5000
    assert str(report) in capsys.readouterr().out
