"""Hostile evemu recordings (issue 13, case 7): a 100 MB comment line, numbers of 10^400, garbage
after the first chunk, a million events, a spread-out recording; and fuzzing of the reader.

Each regression test failed on the old reader (quadratic line buffer, unchecked numbers, a
traceback from the loop, the whole burst replayed in one read, recorded silence taken for a stale
device). The fuzz tests hold the reader to its contract: `EvemuError` naming FILE:LINE or a valid
result, never another exception, in bounded time.
"""

from __future__ import annotations

import logging
import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from app.core.input import demo, evemu
from app.core.input.evemu import (
    INT32_MAX,
    INT32_MIN,
    MAX_EVENTS_PER_READ,
    EvemuError,
    EvemuSource,
)
from app.core.input.loop import InputLoop
from app.core.input.source import SourceEnded
from app.core.types import EV_ABS

REPO = Path(__file__).resolve().parents[2]
WAITING = "################################\n#      Waiting for events      #\n"
HUGE = "1" + "0" * 400  # 10^400


def header(info=demo.DEMO_STICK) -> str:
    return evemu.format_description(evemu.device_from_info(info)) + WAITING


def report(t_s: float, value: int | str, code: int = 0) -> str:
    sec, usec = divmod(round(t_s * 1e6), 1_000_000)
    text = value if isinstance(value, str) else f"{value:04d}"
    return f"E: {sec}.{usec:06d} 0003 {code:04x} {text}\nE: {sec}.{usec:06d} 0000 0000 0000\n"


def header_lines() -> int:
    return header().count("\n")


class Recorder:
    """InputLoop callbacks: batches and device events."""

    def __init__(self) -> None:
        self.values: list[int] = []
        self.events: list = []

    def on_batch(self, batch) -> None:
        self.values += [e.value for e in batch.events if e.type == EV_ABS]

    def on_device(self, event) -> None:
        self.events.append(event)

    def kinds(self) -> list[str]:
        return [e.kind for e in self.events]


def run_loop_until(loop: InputLoop, done, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if done():
            return True
        loop.run_once(0.05)
    return done()


def run_cli(*args: str, timeout: float = 60.0) -> tuple[subprocess.CompletedProcess, float]:
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "app", *args],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc, time.monotonic() - t0


# ------------------------------------------------------------------ line length
def test_a_100_mb_comment_line_parses_in_linear_time(tmp_path):
    path = tmp_path / "comment.evemu"
    block = b"x" * (1 << 20)
    with open(path, "wb") as fp:
        fp.write(b"# EVEMU 1.3\n# ")
        for _ in range(100):  # 100 MiB in one comment line (the old reader: 160 s)
            fp.write(block)
        fp.write(b"\n" + header().encode() + report(0.0, 600).encode())
        fp.write(b"# " + block * 3 + b"\n")  # and one among the events
        fp.write(report(0.01, 700).encode())
    t0 = time.monotonic()
    dev, events = evemu.parse_file(path)
    parse_s = time.monotonic() - t0
    assert dev.name == demo.DEMO_STICK.identity.name
    assert [e.value for e in events if e.type == EV_ABS] == [600, 700]
    t0 = time.monotonic()
    src = evemu.open_evemu_source(str(path), speed=None)
    values = []
    with pytest.raises(SourceEnded):
        while time.monotonic() - t0 < 30:
            values += [e.value for e in src.read(time.monotonic_ns()) if e.type == EV_ABS]
    replay_s = time.monotonic() - t0
    src.close()
    assert values == [600, 700]
    assert parse_s < 10.0 and replay_s < 10.0, (parse_s, replay_s)


def test_a_line_over_64_kib_that_is_not_a_comment_is_an_error_naming_file_and_line(tmp_path):
    path = tmp_path / "long.evemu"
    path.write_text("# EVEMU 1.3\nN: " + "a" * 70_000 + "\nI: 0003 0001 0002 0001\n")
    with pytest.raises(EvemuError, match=rf"^{re.escape(str(path))}:2: line longer than 64 KiB"):
        evemu.parse_file(path)
    with pytest.raises(EvemuError, match=r":2: line longer than 64 KiB"):
        evemu.open_evemu_source(str(path))


# ------------------------------------------------------------------ numbers
@pytest.mark.parametrize(
    ("line", "what"),
    [
        (f"E: {HUGE}.000000 0003 0000 0001", "event time"),
        ("E: -1.000000 0003 0000 0001", "event time"),
        ("E: 0.9999999 0003 0000 0001", "event time"),
        ("E: 0.000000 10000 0000 0001", "event type"),
    ],
)
def test_an_event_time_of_10e400_s_is_a_clear_error(line, what):
    text = header() + report(0.0, 500) + line + "\n"
    with pytest.raises(EvemuError) as info:
        evemu.parse_text(text, "t.evemu")
    assert str(info.value).startswith(f"t.evemu:{header_lines() + 3}: ")
    assert what in str(info.value)


@pytest.mark.parametrize("field", ["min", "max", "fuzz", "resolution"])
@pytest.mark.parametrize("sign", ["", "-"])
def test_absinfo_of_10e400_is_a_clear_error_and_the_bridge_says_so(tmp_path, field, sign):
    values = {"min": "0", "max": "1023", "fuzz": "0", "flat": "0", "resolution": "0"}
    values[field] = sign + HUGE
    if field == "min" and not sign:
        values["max"] = sign + HUGE  # keep min <= max in question: the number is the problem
    a_line = "A: 00 " + " ".join(values[k] for k in ("min", "max", "fuzz", "flat", "resolution"))
    text = "# EVEMU 1.3\nN: big\nI: 0003 0001 0002 0001\nB: 03 01 00 00 00 00 00 00 00\n"
    text += a_line + "\n" + WAITING + report(0, 5)
    with pytest.raises(EvemuError, match=r"^a\.evemu:5: bad number .*outside"):
        evemu.parse_text(text, "a.evemu")
    if field == "max" and sign == "":  # one CLI run is enough to show the message path
        path = tmp_path / "absinfo.evemu"
        path.write_text(text)
        proc, _ = run_cli("bridge", "--source", f"evemu:{path}", "--duration", "1", "--quiet")
        assert proc.returncode != 0
        assert f"{path}:5:" in proc.stderr and "Traceback" not in proc.stderr, proc.stderr


def test_an_event_value_of_10e400_is_clamped_to_int32_and_reported_once(caplog):
    text = header() + report(0.0, 500)
    text += f"E: 0.010000 0003 0000 {HUGE}\nE: 0.010000 0000 0000 0000\n"
    text += f"E: 0.020000 0003 0001 -{HUGE}\nE: 0.020000 0000 0000 0000\n"
    text += "E: 0.030000 0003 0001 4294967296\nE: 0.030000 0000 0000 0000\n"
    with caplog.at_level(logging.WARNING, logger="app.core.input.evemu"):
        _, events = evemu.parse_text(text, "v.evemu")
    assert [e.value for e in events if e.type == EV_ABS] == [500, INT32_MAX, INT32_MIN, INT32_MAX]
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1 and f"v.evemu:{header_lines() + 3}:" in warnings[0]
    assert "3 values clamped" in warnings[0]


@pytest.mark.slow
def test_the_app_replays_its_own_log_of_a_recording_with_a_10e400_value(tmp_path):
    path = tmp_path / "huge-value.evemu"
    body = "".join(report(i * 0.01, 512) for i in range(20))
    body += "".join(report(0.2 + i * 0.01, HUGE) for i in range(5))
    body += "".join(report(0.3 + i * 0.01, 512) for i in range(150))
    path.write_text(header() + body)
    logs = tmp_path / "logs"
    proc, _ = run_cli(
        "bridge", "--source", f"evemu:{path}", "--log", str(logs), "--duration", "2.5", "--quiet"
    )
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]
    (csv,) = logs.glob("*.csv")
    header_row, *rows = csv.read_text().splitlines()
    col = header_row.split(",").index("roll_raw")
    raws = [int(float(r.split(",")[col])) for r in rows if r.split(",")[col]]
    assert raws and max(raws) <= INT32_MAX
    proc, _ = run_cli("bridge", "--source", f"log:{csv}", "--duration", "1", "--quiet")
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr[-2000:]


# ------------------------------------------------------------------ errors during replay
BAD_TAILS = {
    "parse error": b"E: 1.000000 0003 0000\n",
    "binary data": bytes(range(256)) * 8 + b"\n",
    "time 10^400": f"E: {HUGE}.000000 0003 0000 0001\n".encode(),
}


def _recording_with_bad_tail(tail: bytes, n_reports: int) -> tuple[bytes, int]:
    # Over 2 MiB of good reports first, so the problem is met mid-replay, not at open.
    body = "".join(report(0.0, 100 + i % 800) for i in range(n_reports))
    data = (header() + body).encode()
    return data + tail + report(1.0, 1).encode(), data.count(b"\n") + 1


@pytest.mark.parametrize("kind", ["file", "pipe"])
@pytest.mark.parametrize("tail", list(BAD_TAILS))
def test_a_problem_after_the_first_chunk_ends_the_source_with_its_message_no_traceback(
    tmp_path, caplog, kind, tail
):
    n_reports = 40_000
    data, bad_line = _recording_with_bad_tail(BAD_TAILS[tail], n_reports)
    writer = None
    if kind == "file":
        path = tmp_path / "tail.evemu"
        path.write_bytes(data)
        src = evemu.open_evemu_source(str(path), speed=None)
        name = str(path)
    else:
        r, w = os.pipe()
        name = "pipe"

        def write_all() -> None:
            with os.fdopen(w, "wb") as fp:
                fp.write(data)

        writer = threading.Thread(target=write_all)
        writer.start()
        src = EvemuSource(r, name=name)
    rec = Recorder()
    loop = InputLoop(rec.on_batch, rec.on_device, stale_after_s=1000.0)
    with caplog.at_level(logging.WARNING):
        loop.add_source(src)
        assert run_loop_until(loop, lambda: "lost" in rec.kinds(), timeout_s=60.0)
    loop.close()
    if writer is not None:
        writer.join()
    assert len(rec.values) == n_reports  # everything before the problem was played
    (lost,) = [e for e in rec.events if e.kind == "lost"]
    assert lost.reason.startswith(f"{name}:{bad_line}: "), lost.reason
    assert loop.errors == 0
    assert not [r for r in caplog.records if r.exc_info], "a traceback was logged"
    mentions = [r for r in caplog.records if f"{name}:{bad_line}:" in r.getMessage()]
    assert len(mentions) == 1


@pytest.mark.parametrize("kind", ["file", "pipe"])
def test_a_problem_right_after_the_header_still_opens_and_plays_what_came_before(tmp_path, kind):
    # All of it in the first chunk the source reads while opening (the recorder ran first).
    data = (header() + report(0.0, 300) + report(0.01, 301)).encode() + BAD_TAILS["parse error"]
    bad_line = data.count(b"\n")
    if kind == "file":
        path = tmp_path / "early.evemu"
        path.write_bytes(data)
        name = str(path)
        src = evemu.open_evemu_source(name, speed=None)
    else:
        r, w = os.pipe()
        os.write(w, data)
        os.close(w)
        name = "pipe"
        src = EvemuSource(r, name=name)
    values = []
    with pytest.raises(SourceEnded) as ended:
        for _ in range(100):
            values += [e.value for e in src.read(time.monotonic_ns()) if e.type == EV_ABS]
    src.close()
    assert values == [300, 301]
    assert ended.value.strerror.startswith(f"{name}:{bad_line}: 'E:' needs"), ended.value


# ------------------------------------------------------------------ size and timing
READ_AT_A_TIME = 1 << 20  # a regular file is read lazily, 1 MiB at a time (input-devices.md)


def test_a_burst_of_events_is_handed_out_in_bounded_reads(tmp_path):
    # What is read is counted in bytes (the file's offset), not timed: a loaded machine cannot
    # make it fail, and a reader that took in the whole file at once still would.
    path = tmp_path / "burst.evemu"
    path.write_text(header() + report(0.0, 600) * 100_000)  # 200,000 events, about 5 MB
    size = path.stat().st_size
    fd = os.open(path, os.O_RDONLY)
    src = EvemuSource(fd, name=str(path))

    def taken_in() -> int:
        return os.lseek(fd, 0, os.SEEK_CUR)

    assert taken_in() <= READ_AT_A_TIME < size // 4  # opening reads the header, not the file
    sizes = [len(src.read(time.monotonic_ns())) for _ in range(5)]
    assert sizes == [MAX_EVENTS_PER_READ] * 5  # all due now, yet never more than the bound
    assert taken_in() <= READ_AT_A_TIME  # 5,120 events handed out: nothing more read for them
    delivered = sum(sizes)
    with pytest.raises(SourceEnded):  # and on to the end, every read within the bound
        for _ in range(1000):
            batch = len(src.read(time.monotonic_ns()))
            assert batch <= MAX_EVENTS_PER_READ
            delivered += batch
    assert taken_in() == size and delivered == 200_000  # nothing lost on the way
    src.close()


def test_a_huge_stream_backlog_is_read_in_bounded_memory():
    # `cat big.evemu | motion-cockpit ...`: 4 MB arrive at once; the reader must not queue them
    # all (it reads on as it hands them out, at most MAX_EVENTS_PER_READ a read).
    r, w = os.pipe()
    data = (header() + report(0.0, 600) * 80_000).encode()

    def write_all() -> None:
        with os.fdopen(w, "wb") as fp:
            fp.write(data)

    writer = threading.Thread(target=write_all)
    writer.start()
    src = EvemuSource(r, name="pipe")
    delivered, most_queued = 0, 0
    deadline = time.monotonic() + 30.0
    try:
        while time.monotonic() < deadline:
            try:
                delivered += len(src.read(time.monotonic_ns()))
            except SourceEnded:
                break
            most_queued = max(most_queued, len(src._pending))
    finally:
        writer.join()
        src.close()
    assert delivered == 160_000
    assert most_queued < MAX_EVENTS_PER_READ + 4000  # + one 64 KiB chunk of lines


@pytest.mark.slow
def test_a_million_events_with_duration_stop_on_time(tmp_path):
    path = tmp_path / "million.evemu"
    with open(path, "w") as fp:
        fp.write(header())
        fp.write(report(0.0, 600) * 500_000)  # 10^6 events, all due at once
    proc, wall_s = run_cli(
        "bridge", "--source", f"evemu:{path}", "--duration", "2", "--quiet", timeout=90.0
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    assert wall_s < 7.5, wall_s  # the old reader: the whole file in one read (~12 s here)


def test_a_spread_out_recording_is_not_reported_stale(tmp_path):
    # Stick held right, one report every 0.6 s: recorded silence, longer than stale_after.
    path = tmp_path / "spread.evemu"
    path.write_text(header() + "".join(report(i * 0.6, 1000) for i in range(3)))
    rec = Recorder()
    loop = InputLoop(rec.on_batch, rec.on_device, stale_after_s=0.2)
    loop.add_source(evemu.open_evemu_source(str(path)))
    assert run_loop_until(loop, lambda: "lost" in rec.kinds(), timeout_s=10.0)
    loop.close()
    assert rec.values == [1000, 1000, 1000]
    assert "stale" not in rec.kinds()


def test_a_live_stream_that_goes_silent_off_centre_is_still_stale():
    r, w = os.pipe()
    os.write(w, (header() + report(0.0, 1000)).encode())
    rec = Recorder()
    loop = InputLoop(rec.on_batch, rec.on_device, stale_after_s=0.2)
    loop.add_source(EvemuSource(r, name="pipe"))
    try:
        assert run_loop_until(loop, lambda: "stale" in rec.kinds(), timeout_s=10.0)
    finally:
        loop.close()
        os.close(w)


# ------------------------------------------------------------------ fuzzing
ERROR_RX = re.compile(r"^fuzz\.evemu:\d+: ")
FUZZ = settings(
    max_examples=300,
    deadline=2000,  # ms per example: a hang or a quadratic blow-up fails here
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _check_result(dev: evemu.EvemuDevice, events: list[evemu.RecordedEvent]) -> None:
    assert 0 <= dev.vendor <= 0xFFFF and 0 <= dev.product <= 0xFFFF
    for lo, hi, fuzz, flat, res in dev.absinfo.values():
        assert INT32_MIN <= lo <= hi <= INT32_MAX
        assert all(INT32_MIN <= v <= INT32_MAX for v in (fuzz, flat, res))
    for ev in events:
        assert 0 <= ev.t_ns < 2**63 and INT32_MIN <= ev.value <= INT32_MAX
        assert 0 <= ev.type <= 0x1F and 0 <= ev.code <= 0xFFFF
    dev.info("evemu:fuzz")  # the device description it gives is usable


def _parse_bytes(data: bytes, chunks: list[int]) -> None:
    """The reader's byte path (line splitter + parser), cut into the given chunk sizes."""
    parts, pos = [], 0
    for size in chunks:
        parts.append(data[pos : pos + size])
        pos += size
    parts.append(data[pos:])
    try:
        dev, events = evemu._parse_chunks(parts, "fuzz.evemu")
    except EvemuError as exc:
        assert ERROR_RX.match(str(exc)), str(exc)
        return
    _check_result(dev, events)


@FUZZ
@given(data=st.binary(max_size=3000), chunks=st.lists(st.integers(1, 700), max_size=6))
def test_fuzz_arbitrary_bytes_give_evemu_error_or_a_valid_result(data, chunks):
    _parse_bytes(data, chunks)
    _parse_bytes(header().encode() + data, chunks)


_TOKENS = st.one_of(
    st.sampled_from(
        [
            "0",
            "00",
            "ff",
            "0003",
            "-1",
            "1023",
            "0x1f",
            "zz",
            "",
            "1.5",
            "nan",
            "inf",
            "-0",
            "+7",
            "1_0",
            HUGE,
            "-" + HUGE,
            "9" * 30,
            "0." + "9" * 9,
            "4294967296",
            "0.000001",
            "\x00",
            "١٢",
            "#",
            ":",
        ]
    ),
    st.integers(-(2**40), 2**40).map(str),
    st.integers(0, 2**20).map(lambda v: f"{v:x}"),
    st.text(max_size=8),
)
_LINE = st.tuples(
    st.sampled_from(["N:", "I:", "P:", "B:", "A:", "E:", "L:", "S:", "#", "Q:", "", "E "]),
    st.lists(_TOKENS, max_size=7),
).map(lambda t: " ".join([t[0], *t[1]]))


@FUZZ
@given(lines=st.lists(_LINE, max_size=25), with_header=st.booleans())
def test_fuzz_structured_but_wrong_text_gives_evemu_error_or_a_valid_result(lines, with_header):
    text = (header() if with_header else "") + "\n".join(lines) + "\n"
    try:
        dev, events = evemu.parse_text(text, "fuzz.evemu")
    except EvemuError as exc:
        assert ERROR_RX.match(str(exc)), str(exc)
        return
    _check_result(dev, events)


@FUZZ
@given(lines=st.lists(_LINE, max_size=15))
def test_fuzz_replaying_wrong_text_ends_cleanly(lines):
    # The source path (open, then read to the end) raises only EvemuError or SourceEnded.
    data = (header() + report(0.0, 512) + "\n".join(lines) + "\n").encode()
    with tempfile.NamedTemporaryFile(suffix=".evemu") as fp:
        fp.write(data)
        fp.flush()
        try:
            src = evemu.open_evemu_source(fp.name, speed=None)
        except EvemuError as exc:
            assert str(exc).startswith(f"{fp.name}:")
            return
        try:
            with pytest.raises(SourceEnded):
                for _ in range(1000):
                    for ev in src.read(time.monotonic_ns()):
                        assert INT32_MIN <= ev.value <= INT32_MAX
        finally:
            src.close()


@FUZZ
@given(data=st.binary(max_size=3000), with_header=st.booleans())
def test_fuzz_a_stream_of_arbitrary_bytes_ends_cleanly(data, with_header):
    # The live path: whatever arrives on a pipe, the source opens or refuses with EvemuError,
    # and a replay ends with SourceEnded; never another exception.
    r, w = os.pipe()
    os.write(w, (header().encode() if with_header else b"") + data)
    os.close(w)
    try:
        src = EvemuSource(r, name="fuzz.evemu", header_timeout_s=5.0)
    except EvemuError as exc:
        os.close(r)
        assert ERROR_RX.match(str(exc)), str(exc)
        return
    try:
        with pytest.raises(SourceEnded):
            for _ in range(1000):
                for ev in src.read(time.monotonic_ns()):
                    assert INT32_MIN <= ev.value <= INT32_MAX
    finally:
        src.close()
