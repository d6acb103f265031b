"""Hostile session logs and a full disk (issue 13 cases 4 and 5).

Case 4: ENOSPC while logging stops the log with a message (status, on_error, the engine's
"log_error" event), the CSV's last row is whole, and the sidecar says "stopped: disk full at
row N" even though the disk is full (the reserve file makes room for it). Control never waits.
Case 5: `analyze --report` with 1e308 in t_s, `analyze --json` with inf cells, replay of a log
with inf raw values or ±1e308 t_s, sidecars nested deep or with `"bustype": Infinity`, and
`analyze /dev/zero`: each is one clear line and a non-zero exit (or a valid result), never a
traceback, a signal or a hang. Plus hypothesis fuzzing of the CSV and sidecar readers.
"""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.cli import main
from app.core.input.log_replay import LogReplayError, open_log_sources
from app.core.logs import session_log as SL
from app.core.logs.analysis import LogReadError, analyze, read_log
from app.core.logs.session_log import COLUMNS, SessionLog, device_from_dict, device_to_dict
from app.core.types import AxisInfo, ControlFrame, DeviceIdentity, DeviceInfo, DeviceKind

REPO = Path(__file__).resolve().parents[2]
FAST_S = 5.0  # generous bound for one hostile read on a loaded machine


def wait_for(predicate, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def make_frame(seq: int) -> ControlFrame:
    return ControlFrame(
        roll=0.25,
        pitch=-0.5,
        yaw=0.0,
        throttle=0.4,
        buttons=0,
        t_event_ns=10_000_000_000 + seq * 4_000_000,
        seq=seq + 1,
        raw={"roll": 600},
        normalised={"roll": 0.2},
    )


# ---------------------------------------------------------------------- case 4: disk full
class _SmallDisk:
    """A real file on a 'disk' with `budget` bytes free: a write takes what fits (a short
    write) and the next one fails with ENOSPC, as write(2) does on a full filesystem."""

    def __init__(self, path: Path, budget: int) -> None:
        self.file = open(path, "xb", buffering=0)  # noqa: SIM115 - closed by the log
        self.budget = budget

    def write(self, data) -> int:
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        n = min(len(data), self.budget)
        self.budget -= n
        return self.file.write(bytes(data[:n]))

    def truncate(self, size: int) -> int:
        return self.file.truncate(size)

    def flush(self) -> None:
        self.file.flush()

    def fileno(self) -> int:
        return self.file.fileno()

    def close(self) -> None:
        self.file.close()


def _header_len() -> int:
    return len(",".join(COLUMNS)) + 1


def test_disk_full_keeps_whole_rows_and_says_where_it_stopped(tmp_path):
    heard: list[str] = []
    budget = _header_len() + 5000  # room for some rows, then a short write mid-row
    log = SessionLog(
        tmp_path,
        opener=lambda path: _SmallDisk(path, budget),
        flush_interval_s=0.02,
        on_error=heard.append,
    )
    path = log.open({})
    started = time.perf_counter()
    for i in range(400):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert time.perf_counter() - started < 1.0  # the control path never waits on the disk
    assert wait_for(lambda: log.status().error is not None)
    log.close()
    status = log.status()
    assert "disk full" in status.error and "ENOSPC" in status.error
    assert f"at row {status.rows_written}" in status.error
    assert heard == [status.error]  # once, for the bridge's output and the GUI
    text = path.read_text()
    assert text.endswith("\n")  # the partial row was cut off
    lines = text.splitlines()
    assert all(len(line.split(",")) == len(COLUMNS) for line in lines)
    rows = len(lines) - 1
    assert 0 < rows == status.rows_written < 400
    summary = json.loads(path.with_suffix(".json").read_text())["summary"]
    assert summary["stopped"] == f"disk full at row {rows}"
    assert summary["rows"] == rows and summary["rows_dropped"] == 400 - rows
    # The reader sees exactly the whole rows, no warning about a truncated one.
    data = read_log(path)
    assert data.frames == rows and data.warnings == []
    assert not list(tmp_path.glob(".*.reserve"))  # the reserve is given back at close


def test_summary_fits_on_a_full_disk_thanks_to_the_reserve(tmp_path, monkeypatch):
    """The disk is full for the sidecar too until the reserve file is deleted."""
    real_write = SessionLog._write_sidecar

    def write_sidecar(self):
        if self._metadata.get("summary") is not None and list(tmp_path.glob(".*.reserve")):
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(self)

    monkeypatch.setattr(SessionLog, "_write_sidecar", write_sidecar)
    log = SessionLog(tmp_path, opener=lambda path: _SmallDisk(path, _header_len() + 300))
    path = log.open({})
    assert list(tmp_path.glob(".*.reserve"))  # held while logging
    for i in range(50):
        log.write_frame(make_frame(i), None, "ENGAGED", None)
    assert wait_for(lambda: log.status().error is not None)
    log.close()
    summary = json.loads(path.with_suffix(".json").read_text())["summary"]
    assert summary["stopped"].startswith("disk full at row ")
    assert not list(tmp_path.glob("*.tmp"))


def test_engine_reports_disk_full_as_a_log_error_event(tmp_path, monkeypatch):
    from app.core.engine import CockpitCore, CoreConfig

    monkeypatch.setattr(SL, "_default_opener", lambda path: _SmallDisk(path, _header_len() + 800))
    core = CockpitCore(CoreConfig(sources=["demo"], auto_engage=True))
    events: list[tuple[str, object]] = []
    core.add_listener(lambda kind, payload: events.append((kind, payload)))
    core.start()
    stop = threading.Event()
    runner = threading.Thread(target=core.run_input, args=(stop,), daemon=True)
    runner.start()
    try:
        assert core.start_log(tmp_path) is not None
        assert wait_for(lambda: any(k == "log_error" for k, _ in events), timeout=30)
        message = next(p for k, p in events if k == "log_error")
        assert "disk full" in str(message) and "control continues" in str(message)
        frames = core.snapshot().frame.seq if core.snapshot().frame else -1
        assert wait_for(
            lambda: core.snapshot().frame is not None and core.snapshot().frame.seq > frames + 5
        )  # the demo keeps flying
    finally:
        stop.set()
        core.wake()
        runner.join(5)
        core.stop()


# ---------------------------------------------------------------------- case 5: numbers
STICK = DeviceInfo(
    "/dev/input/event5",
    DeviceIdentity("Logitech Logitech Extreme 3D", 0x046D, 0xC215),
    {0: AxisInfo(0, "ABS_X", 0, 1023, 3, 63, 0, 512)},
    (),
    DeviceKind.STICK,
)


def _row(t_s: str, seq: int, roll_raw: str = "512", latency: str = "800") -> str:
    cells = dict.fromkeys(COLUMNS, "")
    cells.update(
        t_s=t_s, seq=str(seq), row="frame", roll_raw=roll_raw, roll_norm="0.0",
        roll_final="0.0", safety="ENGAGED", outcome="sent", latency_us=latency,
    )  # fmt: skip
    return ",".join(cells[c] for c in COLUMNS)


def _write_log(directory: Path, rows: list[str], sidecar: str | None = None) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "session-hostile.csv"
    path.write_text(",".join(COLUMNS) + "\n" + "\n".join(rows) + "\n")
    if sidecar is None:
        sidecar = json.dumps(
            {
                "devices": [device_to_dict("stick", STICK)],
                "role_sources": {"roll": {"device_id": "stick", "code": 0}},
            }
        )
    path.with_suffix(".json").write_text(sidecar)
    return path


def _good_rows(n: int = 20) -> list[str]:
    return [_row(f"{i * 0.01:.6f}", i, str(500 + i)) for i in range(n)]


def _run(*args: str, timeout: float = 90) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app", *args],
        cwd=REPO,
        env=dict(os.environ, QT_QPA_PLATFORM="offscreen"),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_report_with_1e308_in_t_s_is_drawn_without_a_crash(tmp_path):
    path = _write_log(tmp_path, [*_good_rows(), _row("1e308", 99), _row("-1e308", 100)])
    png = tmp_path / "r.png"
    proc = _run("analyze", str(path), "--report", str(png))
    assert proc.returncode == 0, proc.stderr  # not 139 (SIGSEGV), not a traceback
    assert "Traceback" not in proc.stderr
    assert "t_s: 1e308 is not a time within ±1e+09 s; skipped" in proc.stderr
    assert png.stat().st_size > 0


def test_report_time_axis_ends_for_a_tiny_span_far_from_zero(tmp_path):
    rows = [_row(f"{999_999_999 + i * 1e-7:.7f}", i) for i in range(5)]
    path = _write_log(tmp_path, rows)
    proc = _run("analyze", str(path), "--report", str(tmp_path / "r.png"), timeout=60)
    assert proc.returncode == 0, proc.stderr


def test_analyze_json_with_inf_cells_is_valid_json(tmp_path, capsys):
    rows = [*_good_rows(), _row("0.5", 50, roll_raw="inf", latency="inf"), _row("0.6", 51, "nan")]
    path = _write_log(tmp_path, rows)
    assert main(["analyze", str(path), "--json"]) == 0
    captured = capsys.readouterr()

    def no_constants(name):
        raise AssertionError(f"{name} in analyze --json output")

    doc = json.loads(captured.out, parse_constant=no_constants)
    assert doc["frames"] == 22
    assert "roll_raw: inf is not a finite number within ±1e+15; read as empty" in captured.err
    assert "Traceback" not in captured.err


def test_replay_with_inf_raw_values_and_huge_times(tmp_path):
    rows = [
        *_good_rows(),
        _row("0.3", 30, roll_raw="inf"),
        _row("1e308", 31, "600"),
        _row("-1e308", 32, "601"),
        _row("0.4", 33, "1e12"),  # finite, but not a 32-bit raw value
    ]
    path = _write_log(tmp_path, rows)
    sources = open_log_sources(path, realtime=False)
    assert len(sources) == 1
    # Every replayed value is a real raw value.
    values = []
    for _ in range(100):
        try:
            events = sources[0].read(time.monotonic_ns())
        except Exception as exc:  # SourceEnded ends the replay
            assert type(exc).__name__ == "SourceEnded"
            break
        values.extend(e.value for e in events if e.type == 3)
    assert values and all(abs(v) < 2**31 for v in values)


def test_bridge_replays_a_hostile_log(tmp_path):
    rows = [*_good_rows(), _row("0.3", 30, roll_raw="inf"), _row("1e308", 31, "600")]
    path = _write_log(tmp_path, rows)
    proc = _run("bridge", "--source", f"log:{path}", "--duration", "1")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


@pytest.mark.parametrize(
    "sidecar",
    [
        '{"devices": ' + "[" * 100_000 + "]" * 100_000 + "}",
        json.dumps({"devices": [{**device_to_dict("stick", STICK), "bustype": 3}]}).replace(
            '"bustype": 3', '"bustype": Infinity'
        ),
        json.dumps({"devices": [{**device_to_dict("stick", STICK), "bustype": 1e300}]}),
        json.dumps({"devices": [{**device_to_dict("stick", STICK), "version": 10**19}]}),
    ],
    ids=["deep", "infinity", "float-1e300", "huge-int"],
)
def test_bad_sidecars_are_one_clear_error(tmp_path, sidecar, capsys):
    path = _write_log(tmp_path, _good_rows(), sidecar)
    with pytest.raises(LogReplayError) as info:
        open_log_sources(path, realtime=False)
    message = str(info.value)
    assert str(path.with_suffix(".json")) in message and "\n" not in message
    # analyze still analyses the CSV and names the sidecar as a warning.
    assert main(["analyze", str(path)]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_bridge_with_a_bad_sidecar_says_so(tmp_path):
    path = _write_log(tmp_path, _good_rows(), '{"devices": ' + "[" * 50_000 + "}")
    proc = _run("bridge", "--source", f"log:{path}", "--duration", "1")
    assert proc.returncode != 0
    assert "Traceback" not in proc.stderr
    assert "nested deeper than" in proc.stderr


@pytest.mark.parametrize("target", ["/dev/zero", "fifo", "dir"])
def test_analyze_refuses_what_is_not_a_regular_file(tmp_path, target):
    if target == "fifo":
        target = str(tmp_path / "session.csv")
        os.mkfifo(target)
    elif target == "dir":
        target = str(tmp_path)
    start = time.monotonic()
    proc = _run("analyze", target, timeout=60)
    assert time.monotonic() - start < 60
    assert proc.returncode == 1
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"analyze: {target}: ")
    assert "regular file" in line or "directory" in line


def test_a_100_mb_line_is_skipped_in_linear_time(tmp_path):
    path = _write_log(tmp_path, _good_rows())
    with open(path, "a") as handle:
        handle.write("x" * (20 << 20))  # 20 MB, no newline
        handle.write("\n" + _row("0.9", 90) + "\n")
    start = time.monotonic()
    data = read_log(path)
    assert time.monotonic() - start < 20  # generous; linear in the size
    assert data.frames == 21
    assert any("characters, longer than" in w for w in data.warnings)


# ---------------------------------------------------------------------- fuzz
def _check_log(tmp_path: Path, csv_bytes: bytes, sidecar: bytes | None) -> None:
    path = tmp_path / "fuzz.csv"
    path.write_bytes(csv_bytes)
    side = path.with_suffix(".json")
    if sidecar is None:
        side.unlink(missing_ok=True)
    else:
        side.write_bytes(sidecar)
    start = time.monotonic()
    try:
        data = read_log(path)
    except LogReadError as exc:
        assert str(exc).startswith(str(path))
    else:
        result = analyze(data)
        json.dumps(result.to_dict(), allow_nan=False)  # always valid JSON
    try:
        open_log_sources(path, realtime=False)
    except LogReplayError:
        pass
    assert time.monotonic() - start < FAST_S


_cells = st.one_of(
    st.sampled_from(["", "0", "1e308", "-1e308", "inf", "-inf", "nan", "1e999", "x", '"a,b"']),
    st.floats().map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
)


@st.composite
def _csv_docs(draw) -> bytes:
    rows = [",".join(COLUMNS)] if draw(st.booleans()) else []
    for _ in range(draw(st.integers(0, 8))):
        n = draw(st.sampled_from([len(COLUMNS), len(COLUMNS) - 1, 3]))
        cells = [draw(_cells) for _ in range(n)]
        if n > 2:
            cells[2] = draw(st.sampled_from(["frame", "event", "x"]))
        rows.append(",".join(cells))
    return ("\n".join(rows)).encode()


_json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(-(10**25), 10**25), st.floats(), st.text(max_size=8)
)
_json = st.recursive(
    _json_leaf,
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=15,
)


@st.composite
def _sidecars(draw) -> bytes:
    device = device_to_dict("stick", STICK)
    for key in draw(st.lists(st.sampled_from(sorted(device)), max_size=3)):
        device[key] = draw(_json)
    doc = {"devices": [device], "role_sources": {"roll": {"device_id": "stick", "code": 0}}}
    if draw(st.booleans()):
        doc[draw(st.sampled_from(["devices", "role_sources", "summary"]))] = draw(_json)
    return json.dumps(doc).encode()


FUZZ = settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@FUZZ
@given(csv_bytes=st.binary(max_size=1500), sidecar=st.one_of(st.none(), st.binary(max_size=300)))
def test_fuzz_log_arbitrary_bytes(tmp_path, csv_bytes, sidecar):
    _check_log(tmp_path, csv_bytes, sidecar)


@FUZZ
@given(csv_bytes=_csv_docs(), sidecar=_sidecars())
def test_fuzz_log_structured_but_wrong(tmp_path, csv_bytes, sidecar):
    _check_log(tmp_path, csv_bytes, sidecar)


@settings(max_examples=200, deadline=None)
@given(entry=_json)
def test_fuzz_device_from_dict(entry):
    try:
        device_from_dict(entry, "x")
    except ValueError:
        pass


def test_device_from_dict_round_trips():
    device_id, info = device_from_dict(device_to_dict("stick", STICK), "x")
    assert (device_id, info.identity, info.axes) == ("stick", STICK.identity, STICK.axes)
