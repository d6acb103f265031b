"""SessionLog: CSV + sidecar round trip, crash safety, disk full, queue overflow, naming."""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from datetime import datetime, timedelta
from pathlib import Path

import numpy as np
import pytest

from app.core.logs.analysis import read_log
from app.core.logs.session_log import COLUMNS, SessionLog, SessionLogError
from app.core.types import ControlFrame, FrameResult, SafetyState, VehicleState

REPO = Path(__file__).resolve().parents[2]
BASE_NS = 5_000_000_000  # the injected clock: session starts here


def make_frame(i: int, *, raw: int = 512, t_ns: int | None = None) -> ControlFrame:
    norm = (raw - 512) / 512
    return ControlFrame(
        roll=norm * 0.5,
        pitch=-0.25,
        yaw=0.0,
        throttle=0.4,
        buttons=i % 4,
        t_event_ns=BASE_NS + i * 4_000_000 if t_ns is None else t_ns,
        seq=i + 1,
        raw={"roll": raw, "pitch": 300, "throttle": 100},
        normalised={"roll": norm, "pitch": -0.4, "throttle": 0.4},
    )


def sent(frame: ControlFrame, latency_us: int) -> FrameResult:
    return FrameResult(
        frame,
        "sent",
        t_sent_ns=frame.t_event_ns + latency_us * 1000,
        payload={"x": -250, "y": int(frame.roll * 1000), "z": 400, "r": 0, "buttons": 0},
    )


def wait_for(predicate, timeout_s: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return predicate()


def test_round_trip_rows_sidecar_and_latency_percentiles(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    latencies = rng.integers(200, 5000, size=400).tolist()
    log = SessionLog(tmp_path, clock=lambda: BASE_NS, flush_interval_s=0.05)
    vehicle = VehicleState(
        link_up=True, roll=0.1, pitch=-0.2, yaw=1.0, alt_m=12.5, mode="LOITER", armed=True,
        t_attitude_ns=1, t_heartbeat_ns=1,
    )  # fmt: skip
    metadata = {"devices": [{"device_id": "stick", "usb_id": "046d:c215"}], "connection": "udp"}
    path = log.open(metadata)
    for i, latency in enumerate(latencies):
        frame = make_frame(i, raw=500 + i % 7)
        log.write_frame(frame, sent(frame, latency), SafetyState.ENGAGED, vehicle)
    unsent = make_frame(len(latencies))
    log.write_frame(unsent, None, "DISENGAGED", None)
    log.close({"estops": 0, "frames_sent": len(latencies)})

    assert path.parent == tmp_path and path.name.startswith("session-") and path.suffix == ".csv"
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(COLUMNS)
    assert len(lines) == 1 + len(latencies) + 1
    status = log.status()
    assert status.rows_written == len(latencies) + 1
    assert status.rows_dropped == 0 and status.error is None and not status.active

    data = read_log(path)
    assert data.warnings == []
    assert data.frames == len(latencies) + 1
    np.testing.assert_allclose(data.t_s[:3], [0.0, 0.004, 0.008])
    np.testing.assert_array_equal(data.column("roll_raw")[:7], [500, 501, 502, 503, 504, 505, 506])
    np.testing.assert_allclose(data.column("roll_norm")[0], (500 - 512) / 512, atol=1e-6)
    np.testing.assert_allclose(data.column("roll_final")[0], (500 - 512) / 1024, atol=1e-6)
    assert np.isnan(data.column("yaw_raw")).all()  # no source for yaw: empty cells
    np.testing.assert_array_equal(data.column("latency_us")[:-1], latencies)
    assert np.isnan(data.column("latency_us")[-1])
    assert data.text["safety"][0] == "ENGAGED" and data.text["safety"][-1] == "DISENGAGED"
    assert data.text["outcome"][-1] == ""
    np.testing.assert_allclose(data.column("veh_roll_deg")[0], np.degrees(0.1), atol=0.01)
    assert data.text["veh_mode"][0] == "LOITER"
    assert data.column("mc_x")[0] == -250

    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["devices"] == metadata["devices"]
    assert sidecar["connection"] == "udp"
    assert sidecar["csv"] == path.name and sidecar["log_format"] == 1
    assert sidecar["started_utc"].endswith("Z")
    summary = sidecar["summary"]
    assert summary["rows"] == len(latencies) + 1 and summary["rows_dropped"] == 0
    assert summary["frames_sent"] == len(latencies)  # the caller's entries are merged in
    for q in (50, 95, 99):
        assert summary["latency_us"][f"p{q}"] == pytest.approx(np.percentile(latencies, q))
    assert summary["latency_us"]["max"] == max(latencies)
    assert summary["duration_s"] == pytest.approx(len(latencies) * 0.004)
    assert summary["outcomes"] == {"sent": len(latencies), "unsent": 1}


def test_events_become_rows_and_sidecar_entries(tmp_path: Path) -> None:
    clock_value = [BASE_NS]
    log = SessionLog(tmp_path, clock=lambda: clock_value[0])
    path = log.open({})
    log.write_frame(make_frame(0), None, "ENGAGED", None)
    clock_value[0] = BASE_NS + 1_500_000_000
    log.note_event("estop", "button BTN_TRIGGER, then\nreset, later")
    log.write_frame(make_frame(1), None, "ESTOP", None)
    log.close()
    data = read_log(path)
    assert data.frames == 2
    assert len(data.events) == 1
    event = data.events[0]
    assert event.kind == "estop"
    assert event.detail == "button BTN_TRIGGER, then reset, later"  # one line per row
    assert event.t_s == pytest.approx(1.5)
    summary = json.loads(path.with_suffix(".json").read_text())["summary"]
    assert summary["estops"] == 1  # ENGAGED -> ESTOP in the safety column
    assert summary["events"][0]["kind"] == "estop"
    assert summary["event_rows"] == 1


def test_rc_override_payload_fills_channels(tmp_path: Path) -> None:
    log = SessionLog(tmp_path)
    path = log.open({})
    frame = make_frame(0)
    channels = {f"ch{i}": 1000 + 100 * i for i in range(1, 9)}
    log.write_frame(
        frame,
        FrameResult(frame, "sent", frame.t_event_ns + 1000, "rc-override", channels),
        "ENGAGED",
        None,
    )
    log.close()
    header, row = path.read_text().splitlines()
    cells = dict(zip(header.split(","), row.split(","), strict=True))
    assert [cells[f"rc_ch{i}"] for i in range(1, 9)] == [str(1000 + 100 * i) for i in range(1, 9)]
    assert cells["mc_x"] == "" and cells["protocol"] == "rc-override"
    assert cells["latency_us"] == "1"


def test_default_directory_and_no_clobbering(tmp_path: Path) -> None:
    sessions = tmp_path / "xdg-data" / "motion-cockpit" / "sessions"  # conftest's XDG_DATA_HOME
    sessions.mkdir(parents=True)
    now = datetime.now()
    taken = []
    for delta in (0, 1, 2):
        name = "session-" + (now + timedelta(seconds=delta)).strftime("%Y%m%d-%H%M%S") + ".csv"
        (sessions / name).write_text("someone else's data\n")
        taken.append(sessions / name)
    log = SessionLog()
    path = log.open({})
    log.close()
    assert path.parent == sessions
    assert path not in taken
    assert all(p.read_text() == "someone else's data\n" for p in taken)
    assert path.stem.startswith("session-") and path.stem.count("-") == 3  # suffix -1, -2, ...


def test_unwritable_directory_gives_clear_error(tmp_path: Path) -> None:
    blocker = tmp_path / "not-a-dir"
    blocker.write_text("x")
    log = SessionLog(blocker / "logs")
    with pytest.raises(SessionLogError) as info:
        log.open({})
    message = str(info.value)
    assert str(blocker / "logs") in message and "writable directory" in message
    assert log.status().error == message
    assert not log.status().active
    log.write_frame(make_frame(0), None, "ENGAGED", None)  # a no-op, not an exception
    log.close()


class _DiskFullFile:
    """A file that accepts the header, then fails every write with ENOSPC."""

    def __init__(self) -> None:
        self.writes = 0

    def write(self, data: bytes) -> int:
        self.writes += 1
        if self.writes > 1:
            raise OSError(errno.ENOSPC, "No space left on device")
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_disk_full_stops_logging_with_message_and_control_continues(tmp_path: Path) -> None:
    fake = _DiskFullFile()
    log = SessionLog(tmp_path, opener=lambda path: fake, flush_interval_s=0.02)
    path = log.open({})
    for i in range(50):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert wait_for(lambda: log.status().error is not None)
    status = log.status()
    assert "disk full" in status.error and "ENOSPC" in status.error
    assert str(path) in status.error and "control continues" in status.error
    assert not status.active
    assert status.rows_written == 0 and status.rows_dropped == 50
    started = time.perf_counter()
    for i in range(10_000):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert time.perf_counter() - started < 2.0  # generous: each call returns at once
    log.close()
    summary = json.loads(path.with_suffix(".json").read_text())["summary"]
    assert "disk full" in summary["error"]


class _StuckFile:
    """A file whose writes (after the header) wait until released: a hung disk."""

    def __init__(self) -> None:
        self.release = threading.Event()
        self.data = bytearray()
        self.calls = 0

    def write(self, data: bytes) -> int:
        self.calls += 1
        if self.calls > 1:
            self.release.wait(10)
        self.data += data
        return len(data)

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_queue_overflow_drops_and_counts_without_blocking(tmp_path: Path) -> None:
    stuck = _StuckFile()
    log = SessionLog(tmp_path, opener=lambda path: stuck, queue_size=10, flush_interval_s=0.01)
    log.open({})
    log.write_frame(make_frame(0), None, "ENGAGED", None)
    assert wait_for(lambda: stuck.calls >= 2)  # the writer is now stuck in write()
    started = time.perf_counter()
    for i in range(1, 500):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    elapsed = time.perf_counter() - started
    assert elapsed < 1.0  # generous: nothing waited for the stuck disk
    assert log.status().rows_dropped >= 500 - 1 - 10
    stuck.release.set()
    log.close()
    status = log.status()
    assert status.rows_written + status.rows_dropped == 500
    assert stuck.data.decode().count("\n") == 1 + status.rows_written


def test_rows_reach_disk_within_flush_interval_without_close(tmp_path: Path) -> None:
    log = SessionLog(tmp_path, flush_interval_s=0.1)
    path = log.open({})
    for i in range(5):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert wait_for(lambda: len(path.read_text().splitlines()) == 6, timeout_s=3.0)
    assert log.status().rows_written == 5 and log.status().active
    log.close()


_KILLED_WRITER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from app.core.logs.session_log import SessionLog
    from app.core.types import ControlFrame, FrameResult
    log = SessionLog(Path(sys.argv[1]), flush_interval_s=0.02)
    path = log.open({"note": "killed mid-session"})
    print(path, flush=True)
    i = 0
    while True:
        t = time.monotonic_ns()
        frame = ControlFrame(0.1, 0.2, 0.0, 0.5, 0, t, i, raw={"roll": 600 + i % 50},
                             normalised={"roll": 0.17})
        log.write_frame(frame, FrameResult(frame, "sent", t + 900_000, payload={"x": 1}),
                        "ENGAGED", None)
        i += 1
        if i % 20 == 0:
            time.sleep(0.001)
    """
)


def test_killed_writer_leaves_parseable_file(tmp_path: Path) -> None:
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(tmp_path)],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    try:
        path = Path(proc.stdout.readline().strip())
        assert wait_for(lambda: path.exists() and path.stat().st_size > 20_000, timeout_s=10)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    data = read_log(path)
    assert data.frames > 100
    # Whole batches go out in one write(), so at most the very last line may be cut.
    assert all(f":{len(path.read_text().splitlines())}:" in w for w in data.warnings)
    assert len(data.warnings) <= 1
    np.testing.assert_array_equal(data.column("latency_us"), 900)
    sidecar = json.loads(path.with_suffix(".json").read_text())
    assert sidecar["note"] == "killed mid-session" and sidecar["summary"] is None


def test_write_before_open_and_after_close_are_no_ops(tmp_path: Path) -> None:
    log = SessionLog(tmp_path)
    log.write_frame(make_frame(0), None, "ENGAGED", None)
    log.note_event("estop", "before open")
    path = log.open({})
    log.close()
    log.write_frame(make_frame(1), None, "ENGAGED", None)
    log.close()  # twice is fine
    assert path.read_text().count("\n") == 1  # header only
    assert log.status().rows_written == 0 and log.status().rows_dropped == 0
    with pytest.raises(RuntimeError):
        log.open({})


def test_invalid_arguments_rejected(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="queue_size"):
        SessionLog(tmp_path, queue_size=0)
    with pytest.raises(ValueError, match="flush_interval_s"):
        SessionLog(tmp_path, flush_interval_s=0)
