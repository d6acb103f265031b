"""The window with an `evemu:FIFO` source (offscreen Qt, a real FIFO, the built-in vehicle).

Opening an evemu stream waits for its writer and its header (up to 30 s). That wait ran inside
the core's start on the GUI thread, so the window froze at start-up, or on Look again onto such
a source, until a recorder wrote. Now the stream is opened on its own thread: the window runs
on and says the source waits for a writer, and the device comes up when one writes."""

from __future__ import annotations

import errno
import os
import threading
from dataclasses import replace

import pytest
from PySide6.QtCore import QTimer

from app import core_lifecycle
from app.core.input import demo, evemu
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings

WAITING = "################################\n#      Waiting for events      #\n"
STICK = demo.DEMO_STICK.identity.name
EVENTS = "E: 0.000000 0003 0000 0600\nE: 0.000000 0000 0000 0000\n"


class Writer:
    """The recorder's end of the FIFO, on a thread (an open for writing waits for a reader);
    it keeps the FIFO open until closed, as a live recorder does."""

    def __init__(self, path, text: str) -> None:
        self.written = threading.Event()
        self._out = None
        self._thread = threading.Thread(target=self._write, args=(path, text), daemon=True)
        self._thread.start()

    def _write(self, path, text: str) -> None:
        self._out = open(path, "w")  # noqa: SIM115 - kept open like a live recorder; close()
        self._out.write(text)
        self._out.flush()
        self.written.set()

    def close(self) -> None:
        self._thread.join(5)
        if self._out is not None:
            self._out.close()


def recording() -> str:
    return evemu.format_description(evemu.device_from_info(demo.DEMO_STICK)) + WAITING + EVENTS


@pytest.fixture
def fifo(tmp_path):
    path = tmp_path / "stick.fifo"
    os.mkfifo(path)
    return path


@pytest.fixture
def make_window(qtbot, tmp_path):
    def make(sources: tuple[str, ...]) -> MainWindow:
        settings = GuiSettings()
        w = MainWindow(
            settings, StartOptions(sources=sources), settings_file=tmp_path / "settings.json"
        )
        qtbot.addWidget(w)
        w.show()
        return w

    return make


class Ticks:
    """A 20 ms QTimer on the GUI thread: it counts only while the event loop runs."""

    def __init__(self, parent) -> None:
        self.count = 0
        self.timer = QTimer(parent)
        self.timer.setInterval(20)
        self.timer.timeout.connect(self._tick)
        self.timer.start()

    def _tick(self) -> None:
        self.count += 1


def device_names(w: MainWindow) -> list[str]:
    core = w.core
    return [d.info.identity.name for d in core.snapshot().devices] if core is not None else []


def no_reader(path) -> bool:
    """Nobody holds the FIFO open for reading (an open for writing without blocking fails)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_NONBLOCK)
    except OSError as exc:
        return exc.errno == errno.ENXIO
    os.close(fd)
    return False


def opener_threads() -> list[threading.Thread]:
    return [t for t in threading.enumerate() if t.name.startswith("evemu-open")]


def test_the_window_runs_on_while_an_evemu_fifo_has_no_writer_then_its_device_comes(
    make_window, qtbot, fifo
):
    w = make_window((f"evemu:{fifo}",))
    ticks = Ticks(w)
    started: list[bool] = []
    QTimer.singleShot(0, lambda: started.append(w.start_core()))
    # The start returns and the event loop keeps running while nobody writes.
    qtbot.waitUntil(lambda: bool(started) and ticks.count >= 10, timeout=10000)
    assert started == [True], w.startup_label.text()
    label = w.startup_label.text()
    assert "waiting for a writer" in label and str(fifo) in label, label
    assert "waiting for a writer" in w.devices.empty_label.text()
    assert "without input devices" not in label  # it is not left out: it waits
    assert device_names(w) == []
    seen = ticks.count
    qtbot.waitUntil(lambda: ticks.count >= seen + 10, timeout=5000)  # still no writer: runs on
    writer = Writer(fifo, recording())
    try:
        qtbot.waitUntil(lambda: STICK in device_names(w), timeout=15000)
        qtbot.waitUntil(lambda: [r.name for r in w.devices.rows()] == [STICK], timeout=5000)
        qtbot.waitUntil(lambda: "waiting for a writer" not in w.startup_label.text())
        assert writer.written.is_set()
    finally:
        w.stop_core()
        writer.close()


def test_look_again_onto_an_evemu_fifo_does_not_wait_and_leaving_it_closes_the_fifo(
    make_window, qtbot, fifo
):
    w = make_window(("demo",))
    assert w.start_core(), w.startup_label.text()
    ticks = Ticks(w)
    w.settings = replace(w.settings, sources=[f"evemu:{fifo}"])
    done: list[bool] = []
    QTimer.singleShot(0, lambda: (w.rescan(), done.append(True)))
    qtbot.waitUntil(lambda: bool(done) and ticks.count >= 10, timeout=10000)
    assert "waiting for a writer" in w.startup_label.text(), w.startup_label.text()
    assert opener_threads()
    assert not no_reader(fifo)  # the waiting source holds it open
    # Back to the demo before any writer came: the wait ends and the FIFO is let go.
    w.settings = replace(w.settings, sources=["demo"])
    w.rescan()
    qtbot.waitUntil(lambda: not opener_threads(), timeout=5000)
    assert no_reader(fifo)
    assert "waiting for a writer" not in w.startup_label.text()
    w.stop_core()


def test_no_header_within_the_wait_is_said_and_the_cockpit_runs_on(
    make_window, qtbot, fifo, monkeypatch
):
    monkeypatch.setattr(core_lifecycle, "STREAM_HEADER_TIMEOUT_S", 0.5)
    w = make_window((f"evemu:{fifo}",))
    assert w.start_core(), w.startup_label.text()
    qtbot.waitUntil(lambda: "no complete evemu header" in w.startup_label.text(), timeout=10000)
    text = w.startup_label.text()
    assert str(fifo) in text and "Look again" in text, text
    assert "waiting for a writer" not in text
    assert "no complete evemu header" in w.devices.empty_label.text()
    assert w.core is not None and w.core.snapshot().vehicle is not None
    w.stop_core()
