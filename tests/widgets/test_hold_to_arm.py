"""Hold-to-arm by key is a physical hold: X11 key repeat (release/press pairs, not always marked
auto-repeat by Qt) continues the same hold instead of restarting it; a real release ends it and
the hold never completes while that release is being confirmed (issue 20 item 6)."""

from __future__ import annotations

import os
import queue
import select
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from PySide6.QtCore import QEvent, Qt
from PySide6.QtGui import QKeyEvent
from PySide6.QtWidgets import QApplication, QToolTip, QVBoxLayout, QWidget

from app.shortcuts import KeyHold
from app.widgets.hold_button import KEY_REPEAT_GRACE_MS, HoldButton

REPO = Path(__file__).resolve().parents[2]


def key(widget: QWidget, kind: QEvent.Type, auto_repeat: bool = False) -> None:
    QApplication.sendEvent(
        widget, QKeyEvent(kind, Qt.Key.Key_F7, Qt.KeyboardModifier.NoModifier, "", auto_repeat)
    )


@pytest.fixture
def rig(qtbot):
    """A window wired like the cockpit's F7: KeyHold on the window drives the HoldButton."""

    def make(**button_kwargs):
        window = QWidget()
        button = HoldButton("Hold to arm (F7)", **button_kwargs)
        QVBoxLayout(window).addWidget(button)
        qtbot.addWidget(window)
        window.show()
        hold = KeyHold(window, "F7", button.begin_hold, button.cancel_hold)
        events: list[tuple[str, float]] = []
        button.held.connect(lambda: events.append(("held", time.monotonic())))
        button.hold_cancelled.connect(lambda: events.append(("cancelled", time.monotonic())))
        return window, button, hold, events

    return make


def test_unmarked_repeat_pairs_continue_one_hold_and_it_arms_once(rig, qtbot):
    window, button, _hold, events = rig()
    start = time.monotonic()
    key(window, QEvent.Type.KeyPress)
    qtbot.waitUntil(lambda: button.progress() > 0.3, timeout=3000)
    # X11 repeat as Qt sometimes delivers it: plain release + press pairs every 40 ms.
    pairs = 0
    while not events and time.monotonic() - start < 5.0:
        key(window, QEvent.Type.KeyRelease)
        key(window, QEvent.Type.KeyPress)
        pairs += 1
        qtbot.wait(40)
    key(window, QEvent.Type.KeyRelease)
    assert pairs >= 5, "the repeats must have come during the hold"
    assert [kind for kind, _ in events] == ["held"], events
    assert events[0][1] - start >= 0.95  # the whole second, not restarted by a repeat
    qtbot.wait(KEY_REPEAT_GRACE_MS * 3)
    assert [kind for kind, _ in events] == ["held"]  # the final release after the arm: nothing


def test_marked_repeats_are_ignored(rig, qtbot):
    window, button, _hold, events = rig()
    key(window, QEvent.Type.KeyPress)
    qtbot.waitUntil(lambda: button.progress() > 0.2, timeout=3000)
    for _ in range(5):
        key(window, QEvent.Type.KeyRelease, auto_repeat=True)
        key(window, QEvent.Type.KeyPress, auto_repeat=True)
    assert button.holding() and not button.release_pending()
    qtbot.waitUntil(lambda: bool(events), timeout=5000)
    assert [kind for kind, _ in events] == ["held"]


def test_a_real_release_ends_the_hold_after_the_grace_and_a_late_press_starts_over(rig, qtbot):
    window, button, _hold, events = rig(hold_ms=3000)
    key(window, QEvent.Type.KeyPress)
    qtbot.waitUntil(lambda: button.progress() > 0.1, timeout=3000)
    released = time.monotonic()
    key(window, QEvent.Type.KeyRelease)
    assert button.release_pending() and button.holding()
    qtbot.waitUntil(lambda: bool(events), timeout=3000)
    assert [kind for kind, _ in events] == ["cancelled"]
    assert time.monotonic() - released >= KEY_REPEAT_GRACE_MS / 1000 * 0.9
    assert button.progress() == 0.0 and not button.holding()
    key(window, QEvent.Type.KeyPress)  # pressed again later: a new hold from zero
    assert button.holding() and button.progress() < 0.1
    key(window, QEvent.Type.KeyRelease)


def test_the_hold_never_completes_while_a_release_is_being_confirmed(rig, qtbot):
    # A grace longer than the hold: released at a third, the fill reaches the end meanwhile,
    # and the release is confirmed: no arm.
    window, button, _hold, events = rig(hold_ms=1000, repeat_grace_ms=1500)
    key(window, QEvent.Type.KeyPress)
    qtbot.waitUntil(lambda: button.progress() > 0.3, timeout=3000)
    key(window, QEvent.Type.KeyRelease)
    qtbot.waitUntil(lambda: button.progress() >= 1.0 or bool(events), timeout=3000)
    assert events == []
    qtbot.waitUntil(lambda: bool(events), timeout=4000)
    assert [kind for kind, _ in events] == ["cancelled"]


def test_a_short_click_says_to_hold(rig, qtbot):
    _window, button, _hold, events = rig()
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)
    assert [kind for kind, _ in events] == ["cancelled"]
    qtbot.waitUntil(QToolTip.isVisible, timeout=2000)
    assert QToolTip.text() == button.hint
    assert "held for 1 s" in button.hint


# ---------------------------------------------------------------- under a real X server
def _start_xvfb() -> tuple[subprocess.Popen, str]:
    read_fd, write_fd = os.pipe()
    xvfb = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write_fd), "-screen", "0", "640x480x24", "-nolisten", "tcp"],
        pass_fds=(write_fd,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write_fd)
    number = b""
    deadline = time.monotonic() + 20
    while not number.endswith(b"\n") and time.monotonic() < deadline:
        ready, _, _ = select.select([read_fd], [], [], 1.0)
        if ready:
            chunk = os.read(read_fd, 16)
            if not chunk:
                break
            number += chunk
    os.close(read_fd)
    if not number.strip():
        _stop(xvfb)
        pytest.fail("Xvfb did not report its display within 20 s")
    return xvfb, f":{number.decode().strip()}"


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=5)


class Harness:
    def __init__(self, display: str) -> None:
        env = dict(os.environ, DISPLAY=display, QT_QPA_PLATFORM="xcb", PYTHONPATH=str(REPO))
        self.env = env
        self.process = subprocess.Popen(
            [sys.executable, "-m", "tests.widgets.hold_key_harness"],
            cwd=REPO,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.put(line.strip())
        self.lines.put("EOF")

    def until(self, prefix: str, timeout: float) -> list[str]:
        """Lines up to and including the first that starts with `prefix`."""
        seen: list[str] = []
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            seen.append(line)
            if line.startswith(prefix) or line == "EOF":
                return seen
        return seen

    def xdotool(self, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            ["xdotool", *args], env=self.env, capture_output=True, text=True, timeout=10
        )

    def send(self, line: str) -> None:
        assert self.process.stdin is not None
        self.process.stdin.write(line + "\n")
        self.process.stdin.flush()

    def close(self) -> None:
        if self.process.stdin is not None and self.process.poll() is None:
            self.process.stdin.close()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            _stop(self.process)


@pytest.mark.skipif(
    not (shutil.which("Xvfb") and shutil.which("xdotool")),
    reason="needs a real X server: Xvfb and xdotool (apt-get install xvfb xdotool)",
)
def test_f7_held_under_x11_key_repeat_arms_once_and_a_tap_does_not():
    xvfb, display = _start_xvfb()
    harness = None
    try:
        harness = Harness(display)
        ready = harness.until("READY", 30)
        if not ready or not ready[-1].startswith("READY"):
            assert harness.process.stderr is not None
            harness.close()
            err = harness.process.stderr.read()
            if "platform plugin" in err:
                pytest.skip(f"Qt's xcb platform plugin does not load here: {err.strip()[:300]}")
            pytest.fail(f"harness did not start: {ready} {err}")
        window_id = ready[-1].split()[1]
        if shutil.which("xset"):
            assert harness.xdotool("version").returncode == 0
            subprocess.run(["xset", "r", "on"], env=harness.env, check=True, timeout=10)
            subprocess.run(["xset", "r", "rate", "660", "25"], env=harness.env, timeout=10)
        deadline = time.monotonic() + 10
        while harness.xdotool("windowfocus", "--sync", window_id).returncode != 0:
            assert time.monotonic() < deadline, "could not focus the harness window"
            time.sleep(0.1)  # the window is not mapped yet: poll the X server, 100 ms apart
        # Held: down until the hold fires (the server repeats F7 from 660 ms, every 40 ms).
        assert harness.xdotool("keydown", "F7").returncode == 0
        lines = harness.until("HELD", 10)
        assert harness.xdotool("keyup", "F7").returncode == 0
        assert lines and lines[-1].startswith("HELD"), lines
        assert not any(line.startswith("CANCELLED") for line in lines), lines
        assert int(lines[-1].split()[1]) >= 950, lines
        repeats = [line for line in lines if line.startswith("KEY R")]
        assert len(repeats) >= 3, f"the X server did not repeat F7 (key repeat off?): {lines}"
        # A tap: down for 300 ms, well before the repeat starts; cancelled, never held.
        harness.send("RESET")
        assert harness.until("RESET", 5)[-1] == "RESET"
        assert harness.xdotool("keydown", "F7").returncode == 0
        assert harness.until("KEY P", 5)[-1].startswith("KEY P")
        assert harness.xdotool("sleep", "0.3", "keyup", "F7").returncode == 0
        lines = harness.until("CANCELLED", 5)
        assert lines and lines[-1].startswith("CANCELLED"), lines
        assert not any(line.startswith("HELD") for line in lines), lines
        assert not any(line.startswith("HELD") for line in harness.until("HELD", 1.5))
    finally:
        if harness is not None:
            harness.close()
        _stop(xvfb)
