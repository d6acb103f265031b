"""`motion-cockpit record DEVICE -o FIFO` as a user runs it (a subprocess, a real FIFO).

Writing a recording into a FIFO is a live stream (`bridge --source evemu:FIFO` reading it in
another terminal). `record` opened the output with a plain open(), which waits in the kernel
for a reader without a word, for ever, and ignores Ctrl-C... until somebody reads. Now it says
it waits for a reader, waits at most --reader-timeout seconds, and says what to do; a reader
that comes gets the recording; Ctrl-C ends the wait."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from app.core.input import evemu

REPO = Path(__file__).resolve().parents[1]
# The device is the test double of a Thrustmaster T-Rudder (no evdev node on a CI machine):
# the command runs as a user runs it, with only evdev.InputDevice swapped for the double.
RUN_RECORD = (
    "import sys; sys.path.insert(0, 'tests/core'); import evdev; "
    "from evdev_fakes import fake_pedals; "
    "evdev.InputDevice = lambda path: fake_pedals(path=path); "
    "from app import cli; sys.exit(cli.main(['record', *sys.argv[1:]]))"
)
BOUND_S = 60.0  # generous: the waits asked for below are 1-2 s


def record(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", RUN_RECORD, *args],
        cwd=REPO,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class Lines:
    """A stream's lines, read on a thread so a test can wait for one."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._new = threading.Condition()
        self._thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self._thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            with self._new:
                self.lines.append(line.rstrip("\n"))
                self._new.notify_all()

    def wait_for(self, words: str, timeout: float = BOUND_S) -> str:
        with self._new:
            self._new.wait_for(lambda: any(words in line for line in self.lines), timeout)
            return next((line for line in self.lines if words in line), "")

    def join(self) -> None:
        self._thread.join(BOUND_S)


def device_node(tmp_path: Path) -> str:
    node = tmp_path / "event7"
    node.touch()  # a path that exists: `record` takes it as the device node
    return str(node)


@pytest.fixture
def recorder(tmp_path):
    """start(reader timeout) -> (FIFO, the `record` process writing into it, its stderr lines);
    a process still running at the end is killed."""
    started: list[subprocess.Popen] = []

    def start(reader_timeout: str) -> tuple[Path, subprocess.Popen, Lines]:
        fifo = tmp_path / "live.evemu"
        os.mkfifo(fifo)
        proc = record(device_node(tmp_path), "-o", str(fifo), "--reader-timeout", reader_timeout)
        started.append(proc)
        return fifo, proc, Lines(proc.stderr)

    yield start
    for proc in started:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_fifo_with_no_reader_is_waited_for_a_bounded_time_and_said(recorder):
    fifo, proc, errors = recorder("1")
    assert proc.wait(timeout=BOUND_S) == 1, errors.lines
    errors.join()
    lines = errors.lines
    waiting = [line for line in lines if "waiting for a reader" in line]
    assert len(waiting) == 1 and str(fifo) in waiting[0], lines
    verdict = lines[-1]
    assert verdict.startswith(f"record: {fifo}: ") and "no program opened it" in verdict, lines
    assert "within 1 s" in verdict and "regular file" in verdict, lines
    assert "bridge --source evemu:" in verdict, lines  # what to start first
    assert not any("wrote" in line for line in lines)


def test_a_reader_that_comes_gets_the_recording(recorder):
    fifo, proc, errors = recorder("30")
    assert errors.wait_for("waiting for a reader"), errors.lines
    with open(fifo, "rb") as reader:  # the reader comes: the recording flows into it
        header = b""
        while b"Waiting for events" not in header:
            chunk = reader.read1(4096)
            assert chunk, header
            header += chunk
        proc.send_signal(signal.SIGINT)  # Ctrl-C ends an open-ended recording
        assert proc.wait(timeout=BOUND_S) == 0, errors.lines
        header += reader.read()
    errors.join()
    desc, events = evemu.parse_text(header.decode())
    assert (desc.vendor, desc.product, desc.name) == (0x044F, 0xB679, "Thrustmaster T-Rudder")
    assert events == []
    assert any(line.startswith("wrote 0 events to") for line in errors.lines), errors.lines


def test_ctrl_c_ends_the_wait_for_a_reader(recorder):
    _fifo, proc, errors = recorder("600")
    assert errors.wait_for("waiting for a reader"), errors.lines
    proc.send_signal(signal.SIGINT)
    # The shell's code for Ctrl-C, long before the 600 s; nothing was written.
    assert proc.wait(timeout=BOUND_S) == 130, errors.lines
