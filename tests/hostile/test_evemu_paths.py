"""evemu input as a path a user names (issue 21 cases 7, 8, 9).

Each failed on main: `calibrate evemu:FIFO` waited in open() for a writer without a word (and a
bridge in that wait ignored SIGTERM), a header of 10**6 `A:` lines took 40 s and ignored
--duration, and an axis with no recorded event started at its minimum, so a stick-only
recording without ABS_RZ was refused for ever with "yaw at -1.00"."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from app.core.input import demo, evemu
from app.core.input.evemu import MAX_HEADER_BYTES, EvemuError, EvemuSource

ABS_RZ = 5  # linux/input-event-codes.h

REPO = Path(__file__).resolve().parents[2]
WAITING = "################################\n#      Waiting for events      #\n"


def _popen(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "app", *args],
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_line(stream, words: str, timeout: float = 20.0) -> str:
    """The first line of `stream` holding `words` (read on a thread, bounded in time)."""
    found: list[str] = []
    done = threading.Event()

    def read() -> None:
        for line in stream:
            if words in line:
                found.append(line)
                break
        done.set()

    threading.Thread(target=read, daemon=True).start()
    done.wait(timeout)
    return found[0] if found else ""


# ---------------------------------------------------------------------- case 7


def test_calibrate_on_an_evemu_fifo_says_it_waits_for_a_writer_and_ctrl_c_ends_it(tmp_path):
    fifo = tmp_path / "stick.fifo"
    os.mkfifo(fifo)
    proc = _popen("calibrate", f"evemu:{fifo}")
    try:
        line = _wait_line(proc.stderr, "waiting for a writer on FIFO")
        assert line and str(fifo) in line
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode != 0


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_bridge_waiting_for_a_writer_on_an_evemu_fifo_ends_cleanly_on_a_signal(tmp_path, sig):
    fifo = tmp_path / "stick.fifo"
    os.mkfifo(fifo)
    proc = _popen("bridge", "--source", f"evemu:{fifo}")
    try:
        assert _wait_line(proc.stderr, "waiting for a writer on FIFO")
        start = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=10)
        assert time.monotonic() - start < 5
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0


def test_an_evemu_fifo_replays_once_a_writer_comes(tmp_path):
    fifo = tmp_path / "stick.fifo"
    os.mkfifo(fifo)
    fd, is_fifo = evemu.untrusted.open_stream(fifo, 1 << 20)  # opens at once: no writer yet
    assert is_fifo
    text = evemu.format_description(evemu.device_from_info(demo.DEMO_STICK)) + WAITING

    def write() -> None:
        with open(fifo, "w") as out:
            out.write(text + "E: 0.000000 0003 0000 0700\nE: 0.000000 0000 0000 0000\n")

    writer = threading.Thread(target=write)
    writer.start()
    source = EvemuSource(fd, name=str(fifo), header_timeout_s=10)
    writer.join(5)
    assert source.info.identity.name == demo.DEMO_STICK.identity.name
    source.close()


@pytest.mark.parametrize("kind", ["zero", "folder"])
def test_an_evemu_path_that_is_a_device_or_a_folder_is_refused_unread(tmp_path, kind):
    path = "/dev/zero" if kind == "zero" else str(tmp_path)
    start = time.monotonic()
    with pytest.raises(OSError) as caught:
        evemu.open_evemu_source(path)
    assert time.monotonic() - start < 2
    assert path in str(caught.value) and "not a regular file or a FIFO" in str(caught.value)


# ---------------------------------------------------------------------- case 8


def test_a_header_of_a_million_a_lines_is_refused_at_its_limit(tmp_path):
    path = tmp_path / "huge-header.evemu"
    head = evemu.format_description(evemu.device_from_info(demo.DEMO_STICK))
    path.write_text(head + "A: 00 0 1023 3 63 0\n" * 1_000_000 + WAITING)
    start = time.monotonic()
    with pytest.raises(EvemuError, match=f"header longer than {MAX_HEADER_BYTES >> 20} MiB"):
        evemu.open_evemu_source(str(path))
    assert time.monotonic() - start < 5


def test_bridge_with_a_huge_evemu_header_fails_within_its_duration(tmp_path):
    path = tmp_path / "huge-header.evemu"
    head = evemu.format_description(evemu.device_from_info(demo.DEMO_STICK))
    path.write_text(head + "A: 00 0 1023 3 63 0\n" * 1_000_000 + WAITING)
    start = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "app", "bridge", "--source", f"evemu:{path}", "--duration", "2"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert time.monotonic() - start < 15
    assert proc.returncode == 2 and "header longer than" in proc.stderr


# ---------------------------------------------------------------------- case 9


def _stick_device() -> evemu.EvemuDevice:
    return evemu.EvemuDevice(
        name="Stick",
        vendor=0x1234,
        product=0x5678,
        bits={3: {0, 1, ABS_RZ}},
        absinfo={0: (0, 1023, 0, 0, 0), 1: (0, 1023, 0, 0, 0), ABS_RZ: (0, 255, 0, 0, 0)},
    )


def _source(tmp_path: Path, text: str) -> EvemuSource:
    path = tmp_path / "rec.evemu"
    path.write_text(text)
    return evemu.open_evemu_source(str(path))


EVENTS = "E: 0.000000 0003 0000 0600\nE: 0.000000 0000 0000 0000\n"


def test_an_axis_with_no_recorded_event_starts_at_its_centre(tmp_path):
    dev = _stick_device()
    source = _source(tmp_path, evemu.format_description(dev) + WAITING + EVENTS)
    assert source.info.axes[0].value == 600  # its first recorded value
    assert source.info.axes[1].value == 511
    assert source.info.axes[ABS_RZ].value == 127  # not 0, its minimum ("yaw at -1.00")
    source.close()


def test_an_axis_with_no_event_starts_at_the_value_evemu_record_wrote(tmp_path):
    dev = _stick_device()
    text = evemu.format_description(dev).replace(
        "#     Event code 5 (ABS_RZ)\n#       Value        127",
        "#     Event code 5 (ABS_RZ)\n#       Value        131",
    )
    assert "Value        131" in text
    source = _source(tmp_path, text + WAITING + EVENTS)
    assert source.info.axes[ABS_RZ].value == 131
    source.close()


def test_an_older_motion_cockpit_recording_does_not_trust_its_made_up_values(tmp_path):
    dev = _stick_device()
    text = evemu.format_description(dev, ["Recorded by motion-cockpit record"])
    text = text.replace(f"# {evemu.VALUES_MARK}\n", "").replace(
        "Value        127", "Value          0"
    )
    source = _source(tmp_path, text + WAITING + EVENTS)
    assert source.info.axes[ABS_RZ].value == 127
    source.close()


def test_a_real_devices_values_are_written_into_the_header(tmp_path):
    dev = _stick_device()
    dev.values = {0: 500, 1: 520, ABS_RZ: 140}
    parsed, _events = evemu.parse_text(evemu.format_description(dev) + WAITING)
    assert parsed.values == {0: 500, 1: 520, ABS_RZ: 140}
