"""Run under a real X server (DISPLAY set, QT_QPA_PLATFORM=xcb) by test_hold_to_arm.py: a window
wired like the cockpit's F7 (KeyHold → HoldButton), printing one line per event on stdout:
READY <window id>, KEY <P|R> <auto-repeat 0|1>, HELD <ms since the first press>, CANCELLED <ms>.
Quits on stdin EOF."""

from __future__ import annotations

import sys

from PySide6.QtCore import QElapsedTimer, QEvent, QObject, QSocketNotifier
from PySide6.QtGui import QKeyEvent
from PySide6.QtWidgets import QApplication, QVBoxLayout, QWidget

from app.shortcuts import KeyHold
from app.widgets.hold_button import HoldButton
from app.widgets.state_banner import ARM_SHORTCUT


class KeyLog(QObject):
    """Sees the F7 events before KeyHold does (installed after it: filters run newest first)."""

    def __init__(self, key: int, clock: QElapsedTimer) -> None:
        super().__init__()
        self._key = key
        self._clock = clock

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        kind = event.type()
        if (
            kind in (QEvent.Type.KeyPress, QEvent.Type.KeyRelease)
            and isinstance(event, QKeyEvent)
            and event.key() == self._key
        ):
            if kind == QEvent.Type.KeyPress and not self._clock.isValid():
                self._clock.start()
            say(f"KEY {'P' if kind == QEvent.Type.KeyPress else 'R'} {int(event.isAutoRepeat())}")
        return False


def say(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def main() -> int:
    app = QApplication(sys.argv)
    window = QWidget()
    window.setWindowTitle("hold-key-harness")
    button = HoldButton(f"Hold to arm ({ARM_SHORTCUT})")
    QVBoxLayout(window).addWidget(button)
    clock = QElapsedTimer()
    keyhold = KeyHold(window, ARM_SHORTCUT, button.begin_hold, button.cancel_hold)
    keylog = KeyLog(keyhold._key, clock)
    window.installEventFilter(keylog)
    button.held.connect(lambda: say(f"HELD {clock.elapsed()}"))
    button.hold_cancelled.connect(lambda: say(f"CANCELLED {clock.elapsed()}"))
    stdin = QSocketNotifier(sys.stdin.fileno(), QSocketNotifier.Type.Read)

    def stdin_ready() -> None:
        line = sys.stdin.readline()
        if not line:
            app.quit()
        elif line.strip() == "RESET":
            clock.invalidate()
            say("RESET")

    stdin.activated.connect(stdin_ready)
    window.resize(300, 120)
    window.show()
    window.activateWindow()
    say(f"READY {int(window.winId())}")
    return app.exec()


if __name__ == "__main__":
    sys.exit(main())
