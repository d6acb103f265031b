"""A button that acts only after it is held down for a while (hold-to-arm, as QGroundControl's
slide-to-arm): a short click does nothing but say "hold", a hold fills the button from the left
and emits `held` when full. Releasing early cancels.

The same hold can be driven from the keyboard (`begin_hold` on key press, `cancel_hold` on key
release), so a shortcut is as deliberate as the mouse. Emits a request only; the core decides.
"""

from __future__ import annotations

from PySide6.QtCore import QElapsedTimer, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QMouseEvent, QPainter, QPaintEvent
from PySide6.QtWidgets import QPushButton, QWidget

HOLD_MS = 1000
_TICK_MS = 16
FILL = QColor(255, 170, 0, 120)


class HoldButton(QPushButton):
    held = Signal()
    hold_cancelled = Signal()

    def __init__(self, text: str, hold_ms: int = HOLD_MS, parent: QWidget | None = None) -> None:
        super().__init__(text, parent)
        self.hold_ms = hold_ms
        self._clock = QElapsedTimer()
        self._timer = QTimer(self)
        self._timer.setInterval(_TICK_MS)
        self._timer.timeout.connect(self._tick)
        self._progress = 0.0
        self.setToolTip(f"Hold for {hold_ms / 1000:.0f} s to arm (a click does nothing)")

    def progress(self) -> float:
        """0..1, how full the hold is (0 when not held)."""
        return self._progress

    def holding(self) -> bool:
        return self._timer.isActive()

    def begin_hold(self) -> None:
        if not self.isEnabled() or self.holding():
            return
        self._clock.start()
        self._progress = 0.0
        self._timer.start()
        self.setDown(True)

    def cancel_hold(self) -> None:
        if not self.holding():
            return
        self._timer.stop()
        self._reset()
        self.hold_cancelled.emit()

    def _reset(self) -> None:
        self._progress = 0.0
        self.setDown(False)
        self.update()

    def _tick(self) -> None:
        if not self.isEnabled():
            self.cancel_hold()
            return
        # Elapsed wall time, not counted ticks: a busy GUI thread cannot make the hold shorter.
        self._progress = min(1.0, self._clock.elapsed() / self.hold_ms)
        self.update()
        if self._progress >= 1.0:
            self._timer.stop()
            self._reset()
            self.held.emit()

    def mousePressEvent(self, event: QMouseEvent) -> None:
        if event.button() == Qt.MouseButton.LeftButton:
            self.begin_hold()
            event.accept()
            return
        super().mousePressEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        if event.button() == Qt.MouseButton.LeftButton:
            self.cancel_hold()  # no-op when the hold already completed
            event.accept()
            return
        super().mouseReleaseEvent(event)

    def paintEvent(self, event: QPaintEvent) -> None:
        super().paintEvent(event)
        if self._progress <= 0.0:
            return
        painter = QPainter(self)
        rect = QRectF(self.rect()).adjusted(2, 2, -2, -2)
        rect.setWidth(rect.width() * self._progress)
        painter.fillRect(rect, FILL)
        painter.end()
