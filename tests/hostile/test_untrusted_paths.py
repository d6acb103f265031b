"""The path rules every opener shares (app/core/untrusted.py, issue 21): streams only where
documented and never blocking, output folders bounded, output files regular only, and waits
that SIGINT / SIGTERM end even where the process's own handler does nothing."""

from __future__ import annotations

import operator
import os
import signal
import threading
import time

import pytest

from app.core import untrusted as U


def test_open_stream_opens_a_fifo_without_a_writer_at_once(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    start = time.monotonic()
    fd, is_fifo = U.open_stream(fifo, 100)
    try:
        assert is_fifo and time.monotonic() - start < 1
        assert not U.wait_readable(fd, 0.05)  # no writer: nothing to read, and no false EOF
    finally:
        os.close(fd)


def test_another_thread_calls_a_wait_for_a_writer_off(tmp_path):
    # The window waits for an evemu FIFO's writer on a thread of its own and ends that wait
    # when the core stops: long before the wait's own timeout (600 s here).
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    fd, _is_fifo = U.open_stream(fifo, 100)
    cancel, waiting, outcome = threading.Event(), threading.Event(), []

    def wait() -> None:
        try:
            U.wait_readable(fd, 600.0, announce=waiting.set, cancel=cancel)
        except U.WaitCancelled as exc:
            outcome.append(exc)

    waiter = threading.Thread(target=wait, daemon=True)
    try:
        waiter.start()
        assert waiting.wait(10)  # it waits: no writer
        cancel.set()
        waiter.join(10)
        assert not waiter.is_alive() and len(outcome) == 1
        assert "called off" in str(outcome[0])
    finally:
        os.close(fd)


def test_open_for_writing_waits_for_a_reader_a_bounded_time_then_writes_to_it(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    said = []
    with pytest.raises(U.UntrustedInputError, match="no program opened it for reading within"):
        U.open_for_writing(fifo, 0.2, announce=lambda: said.append(1))
    assert said == [1]  # said once, while it waited
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
    try:
        fd = U.open_for_writing(fifo, 0.2)
        os.write(fd, b"E: 0.000000 0000 0000 0000\n")
        os.close(fd)
        assert os.read(reader, 100) == b"E: 0.000000 0000 0000 0000\n"
    finally:
        os.close(reader)
    plain = tmp_path / "plain.evemu"
    plain.write_text("old")
    fd = U.open_for_writing(plain, 0.2)  # a regular file: replaced as open(path, "w") does
    os.write(fd, b"new")
    os.close(fd)
    assert plain.read_text() == "new"


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/full"])
def test_open_stream_refuses_devices(path):
    with pytest.raises(U.UntrustedInputError, match="character device"):
        U.open_stream(path, 100)


def test_open_stream_states_the_size_limit(tmp_path):
    big = tmp_path / "big"
    big.write_bytes(b"x" * 2048)
    with pytest.raises(U.UntrustedInputError, match="larger than the limit of 1 KiB"):
        U.open_stream(big, 1024)


def test_a_wait_ends_on_sigterm_even_with_a_do_nothing_handler(tmp_path):
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    fd, _ = U.open_stream(fifo, 100)
    previous = signal.signal(signal.SIGTERM, operator.is_)  # what the bridge installs
    done = threading.Event()

    def keep_signalling() -> None:  # until the wait has ended: no guess at when it began
        while not done.wait(0.05):
            os.kill(os.getpid(), signal.SIGTERM)

    sender = threading.Thread(target=keep_signalling)
    sender.start()
    start = time.monotonic()
    try:
        with pytest.raises(U.WaitInterrupted) as caught:
            U.wait_readable(fd, 20)
    finally:
        done.set()
        sender.join()
        os.close(fd)
    assert caught.value.signum == signal.SIGTERM and time.monotonic() - start < 5
    assert signal.getsignal(signal.SIGTERM) is operator.is_  # restored
    signal.signal(signal.SIGTERM, previous)


def test_prepare_directory_creates_bounded_levels_without_recursion(tmp_path):
    ok = tmp_path.joinpath(*"abcdefgh")
    assert U.prepare_directory(ok) == ok and ok.is_dir()
    with pytest.raises(U.UntrustedInputError, match="more than 16 new folder levels"):
        U.prepare_directory(tmp_path.joinpath(*(["d"] * 17)))
    assert not (tmp_path / "d").exists()
    with pytest.raises(U.UntrustedInputError, match="longer than the system's limit"):
        U.prepare_directory(tmp_path.joinpath(*(["d"] * 3000)))
    with pytest.raises(U.UntrustedInputError, match="empty path"):
        U.prepare_directory("")


def test_write_regular_file_replaces_only_a_regular_file(tmp_path):
    target = tmp_path / "out" / "report.png"
    U.write_regular_file(target, b"one")
    U.write_regular_file(target, b"two")
    assert target.read_bytes() == b"two"
    assert [p.name for p in target.parent.iterdir()] == ["report.png"]  # no temporary left
    fifo = tmp_path / "fifo.png"
    os.mkfifo(fifo)
    for bad, words in ((fifo, "FIFO"), ("/dev/full", "character device"), (tmp_path, "directory")):
        with pytest.raises(U.UntrustedInputError, match=words):
            U.write_regular_file(bad, b"x")


def test_long_paths_are_shown_as_one_readable_line():
    shown = U.short_path("/tmp/" + "n" * 4000 + "\nx")
    assert "\n" not in shown and len(shown) < 200 and "4007 characters" in shown
