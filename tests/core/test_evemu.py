"""evemu format: round trip, fixtures built from devices.json facts, replay timing, pipes."""

from __future__ import annotations

import io
import json
import os
import threading
import time
from pathlib import Path

import pytest

from app.core.input import demo, evemu
from app.core.input.evemu import EvemuError, EvemuSource, RecordedEvent
from app.core.input.loop import InputLoop
from app.core.input.source import SourceEnded
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, DeviceKind

FIXTURES = Path(__file__).parents[1] / "fixtures"
# A copy of the team's shared/devices/devices.json (real device facts with their sources).
DEVICES_JSON = FIXTURES / "devices.json"


def _replay_all(src: EvemuSource) -> list:
    out = []
    with pytest.raises(SourceEnded):
        for _ in range(100000):
            out.extend(src.read(time.monotonic_ns()))
    return out


def test_round_trip_write_parse_gives_identical_description_and_events():
    dev = evemu.device_from_info(demo.DEMO_STICK)
    buf = io.StringIO()
    writer = evemu.EvemuWriter(buf, dev, ["round trip"])
    t0 = 5_000_000_000
    written = [
        (t0, EV_ABS, 0, 530),
        (t0, EV_KEY, 0x120, 1),
        (t0, EV_SYN, SYN_REPORT, 0),
        (t0 + 4_001_000, EV_ABS, 1, -3),
        (t0 + 4_001_000, EV_SYN, SYN_REPORT, 0),
    ]
    for w in written:
        writer.write_event(*w)
    parsed, events = evemu.parse_text(buf.getvalue())
    assert parsed == dev
    assert [(e.type, e.code, e.value) for e in events] == [w[1:] for w in written]
    assert [e.t_ns for e in events] == [w[0] - t0 for w in written]
    info = parsed.info("evemu:x")
    want = demo.DEMO_STICK.identity
    got = info.identity
    assert (got.name, got.vendor, got.product, got.bustype, got.version) == (
        want.name,
        want.vendor,
        want.product,
        want.bustype,
        want.version,
    )
    assert info.buttons == demo.DEMO_STICK.buttons
    assert {c: (a.min, a.max, a.fuzz, a.flat) for c, a in info.axes.items()} == {
        c: (a.min, a.max, a.fuzz, a.flat) for c, a in demo.DEMO_STICK.axes.items()
    }


def test_bitmask_lines_are_laid_out_like_evemu_record():
    text = (FIXTURES / "logitech-extreme-3d-pro.evemu").read_text()
    b_lines = [line for line in text.splitlines() if line.startswith("B:")]
    per_type = {}
    for line in b_lines:
        per_type[line.split()[1]] = per_type.get(line.split()[1], 0) + 1
    assert per_type == {
        "00": 1,
        "01": 12,
        "02": 1,
        "03": 1,
        "04": 1,
        "05": 1,
        "11": 1,
        "12": 1,
        "14": 1,
        "15": 2,
    }
    # BTN_TRIGGER..BTN_BASE6 = 0x120..0x12b: byte 36 = 0xff, byte 37 = 0x0f (5th key line)
    key_line_5 = [line for line in b_lines if line.startswith("B: 01")][4].split()[2:]
    assert key_line_5[4:6] == ["ff", "0f"]
    assert "B: 03 63 00 03 00 00 00 00 00" in b_lines  # X Y RZ THROTTLE, HAT0X HAT0Y


def test_tfrp_fixture_matches_the_observed_absinfo_in_devices_json():
    dev, events = evemu.parse_file(FIXTURES / "tfrp-t-rudder.evemu")
    facts = json.loads(DEVICES_JSON.read_text())
    tfrp = next(d for d in facts if d["product_id"] == "0xb679")
    assert dev.name == tfrp["evdev_name"]
    assert (dev.vendor, dev.product) == (int(tfrp["vendor_id"], 16), int(tfrp["product_id"], 16))
    assert dev.version == int(tfrp["version"], 16)
    for name, ax in tfrp["axes"].items():
        code = {"ABS_X": 0, "ABS_Y": 1, "ABS_Z": 2}[name]
        assert dev.absinfo[code] == (ax["min"], ax["max"], ax["fuzz"], ax["flat"], ax["resolution"])
    assert EV_KEY not in dev.bits
    assert dev.info("evemu:t").kind is DeviceKind.PEDALS
    assert events and events[-1].type == EV_SYN


def test_extreme_3d_fixture_has_the_stated_ranges_and_twelve_buttons():
    dev, _ = evemu.parse_file(FIXTURES / "logitech-extreme-3d-pro.evemu")
    info = dev.info("evemu:e3d")
    assert info.identity.usb_id == "046d:c215"
    assert info.kind is DeviceKind.STICK
    assert (info.axes[6].min, info.axes[6].max) == (0, 255)  # ABS_THROTTLE
    assert (info.axes[0x11].min, info.axes[0x11].max) == (-1, 1)  # hat
    assert info.buttons == tuple(range(0x120, 0x12C))


def test_reads_a_real_evemu_record_file_layout():
    # The layout evemu-record 2.x writes, typed from its format: comments, L:/S: lines absent,
    # 5-field A: lines (older 1.x without resolution), trailing comments on E: lines.
    text = "\n".join(
        [
            "# EVEMU 1.2",
            '# Input device name: "Thrustmaster T-Rudder"',
            "N: Thrustmaster T-Rudder",
            "I: 0003 044f b679 0110",
            "P: 00 00 00 00 00 00 00 00",
            "B: 00 0b 00 00 00 00 00 00 00",
            "B: 03 07 00 00 00 00 00 00 00",
            "A: 00 0 1023 3 63",
            "A: 01 0 1023 3 63",
            "A: 02 0 1023 3 63",
            "################################",
            "#      Waiting for events      #",
            "################################",
            "E: 0.000001 0003 0002 0512\t# EV_ABS / ABS_Z                512",
            "E: 0.000001 0000 0000 0000\t# ------------ SYN_REPORT (0) ---------- +0ms",
            "E: 0.010123 0003 0002 -001",
            "",
        ]
    )
    dev, events = evemu.parse_text(text, "t.evemu")
    assert dev.absinfo[2] == (0, 1023, 3, 63, 0)
    assert events[0] == RecordedEvent(0, 1, EV_ABS, 2, 512)
    assert events[2].value == -1 and events[2].t_ns == 10_123_000


@pytest.mark.parametrize(
    ("bad", "where", "what"),
    [
        ("E: 0.1 0003 0000", ":4:", "sec.usec type code value"),
        ("A: zz 0 1 0 0 0", ":4:", "bad number"),
        ("Q: 1", ":4:", "unknown line type"),
        ("A: 00 10 0 0 0 0", ":4:", "min 10 > max 0"),
    ],
)
def test_malformed_line_names_file_and_line(bad, where, what):
    text = f"# EVEMU 1.3\nN: x\nI: 0003 0001 0002 0001\n{bad}\n"
    with pytest.raises(EvemuError) as info:
        evemu.parse_text(text, "bad.evemu")
    assert str(info.value).startswith("bad.evemu" + where)
    assert what in str(info.value)


def test_missing_identity_is_reported():
    with pytest.raises(EvemuError, match="no 'I:' line"):
        evemu.parse_text("N: x\nE: 0.0 0003 0000 0001\n", "f.evemu")


def test_fixture_replays_fast_with_identity_and_state(tmp_path):
    src = evemu.open_evemu_source(str(FIXTURES / "demo-throttle.evemu"), speed=None)
    assert src.info.identity.usb_id == "1209:0002"
    events = _replay_all(src)
    n_lines = sum(
        1
        for line in (FIXTURES / "demo-throttle.evemu").read_text().splitlines()
        if line.startswith("E:")
    )
    assert len(events) == n_lines
    last_throttle = [e.value for e in events if e.type == EV_ABS][-1]
    assert src.current_state()[6] == last_throttle
    src.close()


def test_replay_at_real_time_keeps_the_recorded_gaps():
    path = FIXTURES / "logitech-extreme-3d-pro.evemu"
    _, recorded = evemu.parse_file(path)
    src = evemu.open_evemu_source(str(path), speed=1.0)
    got = []
    start = time.monotonic_ns()
    with pytest.raises(SourceEnded):
        while time.monotonic_ns() - start < 3e9:
            due = src.next_due_ns()
            now = time.monotonic_ns()
            if due and due > now:
                time.sleep(min(0.002, (due - now) / 1e9))
            got.extend(src.read(time.monotonic_ns()))
    elapsed = (time.monotonic_ns() - start) / 1e9
    rec_span = (recorded[-1].t_ns - recorded[0].t_ns) / 1e9
    assert rec_span == pytest.approx(0.29)
    assert rec_span - 0.01 <= elapsed < rec_span + 0.5
    reports_rec = [e.t_ns for e in recorded if e.type == EV_SYN]
    reports_got = [e.t_read_ns for e in got if e.type == EV_SYN]
    assert len(reports_got) == len(reports_rec)
    for i in range(1, len(reports_rec)):
        gap_rec = reports_rec[i] - reports_rec[0]
        gap_got = reports_got[i] - reports_got[0]
        assert abs(gap_got - gap_rec) < 40_000_000  # 40 ms: generous for a loaded CI box
    src.close()


def test_pipe_replay_is_incremental_and_buffers_partial_lines():
    r, w = os.pipe()
    header = evemu.format_description(evemu.device_from_info(demo.DEMO_PEDALS))
    os.write(w, header.encode() + b"#      Waiting for events      #\n")
    src = EvemuSource(r, name="pipe", speed=1.0)
    assert src.info.identity.usb_id == "1209:0003"
    assert src.fileno() == r  # a pipe is waited on, not polled
    assert src.read(time.monotonic_ns()) == []
    os.write(w, b"E: 0.000000 0003 0007 0600\nE: 0.000000 0000 00")  # second line incomplete
    first = src.read(time.monotonic_ns())
    assert [(e.code, e.value) for e in first] == [(7, 600)]
    os.write(w, b"00 0000\nE: 10.000000 0003 0007 0700\n")  # recorded 10 s later
    second = src.read(time.monotonic_ns())
    # Live input: an event that arrives earlier than its recorded time predicts moves the
    # stream's anchor; it is not held back to the recorded spacing.
    assert [(e.type, e.code, e.value) for e in second] == [
        (EV_SYN, SYN_REPORT, 0),
        (EV_ABS, 7, 700),
    ]
    assert src.next_due_ns() is None and src.current_state()[7] == 700
    os.close(w)
    with pytest.raises(SourceEnded):
        src.read(time.monotonic_ns())
    assert src.fileno() is None
    src.close()


# ------------------------------------------------------------------ live stream timing (issue 13)
def _report(t_s: float, value: int, code: int = 0) -> bytes:
    sec, usec = divmod(round(t_s * 1e6), 1_000_000)
    return (
        f"E: {sec}.{usec:06d} 0003 {code:04x} {value:04d}\nE: {sec}.{usec:06d} 0000 0000 0000\n"
    ).encode()


def _stick_header() -> bytes:
    text = evemu.format_description(evemu.device_from_info(demo.DEMO_STICK))
    return (text + "#      Waiting for events      #\n").encode()


class FakeClock:
    def __init__(self, t_ns: int) -> None:
        self.t_ns = t_ns

    def __call__(self) -> int:
        return self.t_ns


@pytest.mark.parametrize("recorder_head_start_s", [0.0, 0.5, 1.0])
def test_stream_backlog_goes_out_at_once_and_adds_no_delay_to_live_events(
    recorder_head_start_s,
):
    # The recorder ran `recorder_head_start_s` before the app read: its reports (every 10 ms)
    # wait in the pipe. Then the app reads, and the recorder goes on writing live.
    r, w = os.pipe()
    backlog = b"".join(
        _report(i * 0.01, 100 + i) for i in range(int(recorder_head_start_s / 0.01) + 1)
    )
    os.write(w, _stick_header() + backlog)
    start_ns = 50_000_000_000
    clock = FakeClock(start_ns)
    src = EvemuSource(r, name="pipe", clock=clock)
    got = src.read(clock.t_ns)
    while len(got) < backlog.count(b"\n"):  # more than one chunk: read on at the same instant
        more = src.read(clock.t_ns)
        assert more, "backlog not delivered at once"
        got += more
    assert all(e.t_read_ns == start_ns for e in got)
    for k in range(1, 30):
        # Live: written (and read) k*10 ms after the app started, recorded as such.
        clock.t_ns = start_ns + k * 10_000_000
        os.write(w, _report(recorder_head_start_s + k * 0.01, 600 + k))
        due = src.next_due_ns()
        assert due is None or due <= clock.t_ns
        events = src.read(clock.t_ns)
        assert [(e.type, e.value) for e in events] == [(EV_ABS, 600 + k), (EV_SYN, 0)], k
    assert src.lateness_ns() == 0
    os.close(w)
    src.close()


def test_fifo_start_up_lateness_is_not_kept(tmp_path):
    # The first event is read 5 ms after it was written (the app was busy starting); the next
    # ones are read at once. They must not inherit the first one's 5 ms.
    fifo = tmp_path / "live.fifo"
    os.mkfifo(fifo)
    rfd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    wfd = os.open(fifo, os.O_WRONLY)
    os.set_blocking(rfd, True)
    os.write(wfd, _stick_header())
    clock = FakeClock(7_000_000_000)
    src = EvemuSource(rfd, name=str(fifo), clock=clock)
    os.write(wfd, _report(0.0, 500))
    clock.t_ns += 5_000_000
    assert [e.value for e in src.read(clock.t_ns)] == [500, 0]
    for k in range(1, 20):
        clock.t_ns = 7_000_000_000 + k * 4_000_000  # recorded every 4 ms, read when written
        os.write(wfd, _report(k * 0.004, 500 + k))
        assert [e.value for e in src.read(clock.t_ns)] == [500 + k, 0], k
    # Jitter is measured against the earliest arrival, not the start-up's.
    clock.t_ns = 7_000_000_000 + 80_000_000 + 3_000_000  # recorded at 80 ms, read 3 ms late
    os.write(wfd, _report(0.080, 400))
    assert [e.value for e in src.read(clock.t_ns)] == [400, 0]
    assert src.lateness_ns() == 3_000_000
    os.close(wfd)
    src.close()


def test_live_pipe_events_reach_the_loop_within_50_ms_of_their_write():
    # Real time: a recorder thread that started 0.5 s before the app writes a report every
    # 10 ms; the input loop reads the pipe. Each live report must come out soon after its write.
    r, w = os.pipe()
    head_start_s = 0.5
    os.write(w, _stick_header() + b"".join(_report(i * 0.01, 100) for i in range(50)))
    written: dict[int, int] = {}
    delivered: dict[int, int] = {}
    done = threading.Event()

    def recorder() -> None:
        t0 = time.monotonic()
        for k in range(60):
            value = 200 + k
            written[value] = time.monotonic_ns()
            os.write(w, _report(head_start_s + time.monotonic() - t0, value))
            if done.wait(0.01):
                return

    def on_batch(batch) -> None:
        for ev in batch.events:
            if ev.type == EV_ABS and ev.value >= 200:
                delivered[ev.value] = time.monotonic_ns()

    loop = InputLoop(on_batch, lambda e: None, stale_after_s=1000.0)
    loop.add_source(EvemuSource(r, name="pipe"))
    thread = threading.Thread(target=recorder)
    thread.start()
    deadline = time.monotonic() + 20.0
    try:
        while len(delivered) < 60 and time.monotonic() < deadline:
            loop.run_once(0.05)
    finally:
        done.set()
        thread.join()
        loop.close()
        os.close(w)
    delays_ms = sorted((delivered[v] - written[v]) / 1e6 for v in delivered)
    assert len(delays_ms) == 60
    assert delays_ms[len(delays_ms) // 2] < 50.0, delays_ms  # the old anchor: ~500 ms each
    assert delays_ms[-1] < 400.0, delays_ms


def test_looped_file_restarts(tmp_path):
    path = tmp_path / "short.evemu"
    with open(path, "w") as fp:
        writer = evemu.EvemuWriter(fp, evemu.device_from_info(demo.DEMO_THROTTLE))
        writer.write_event(0, EV_ABS, 6, 10)
        writer.write_event(0, EV_SYN, SYN_REPORT, 0)
    src = evemu.open_evemu_source(str(path), speed=None, loop=True)
    values = []
    for _ in range(10):
        values += [e.value for e in src.read(time.monotonic_ns()) if e.type == EV_ABS]
    assert values.count(10) >= 3 and src.loops_done >= 2
    src.close()


def test_missing_file_names_it():
    with pytest.raises(OSError, match=r"evemu recording /nonexistent\.evemu"):
        evemu.open_evemu_source("/nonexistent.evemu")
