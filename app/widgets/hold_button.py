"""A button that acts only after it is held down for a while (hold-to-arm, as QGroundControl's
slide-to-arm): a short click does nothing but say "hold", a hold fills the button from the left
and emits `held` when full. Releasing early cancels.

The same hold can be driven from the keyboard (`begin_hold` on key press, `cancel_hold` on key
release), so a shortcut is as deliberate as the mouse. A key held under X11 auto-repeat arrives
as release/press pairs that Qt does not always mark as auto-repeat, so a key release ends the
hold only once the key has stayed up for KEY_REPEAT_GRACE_MS; a press within it continues the
same hold, and the hold never completes while a release is being confirmed. Emits a request
only; the core decides.
"""

from __future__ import annotations

from PySide6.QtCore import QElapsedTimer, QPoint, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import QColor, QMouseEvent, QPainter, QPaintEvent
from PySide6.QtWidgets import QPushButton, QToolTip, QWidget

HOLD_MS = 1000
_TICK_MS = 16
# X11 sends an auto-repeat's release and its press back to back (same server time, 40 ms apart
# at the default 25 Hz); 100 ms also covers a busy GUI thread between the two.
KEY_REPEAT_GRACE_MS = 100
HINT_MS = 3000
FILL = QColor(255, 170, 0, 120)


class HoldButton(QPushButton):
    held = Signal()
    hold_cancelled = Signal()

    def __init__(
        self,
        text: str,
        hold_ms: int = HOLD_MS,
        parent: QWidget | None = None,
        *,
        repeat_grace_ms: int = KEY_REPEAT_GRACE_MS,
    ) -> None:
        super().__init__(text, parent)
        self.hold_ms = hold_ms
        self._clock = QElapsedTimer()
        self._timer = QTimer(self)
        self._timer.setInterval(_TICK_MS)
        self._timer.timeout.connect(self._tick)
        self._release = QTimer(self)
        self._release.setSingleShot(True)
        self._release.setInterval(repeat_grace_ms)
        self._release.timeout.connect(lambda: self._cancel_now())
        self._progress = 0.0
        self.hint = f"Keep it held for {hold_ms / 1000:g} s, until the bar is full"
        self.setToolTip(f"Hold for {hold_ms / 1000:g} s to arm (a click does nothing)")

    def progress(self) -> float:
        """0..1, how full the hold is (0 when not held)."""
        return self._progress

    def holding(self) -> bool:
        return self._timer.isActive()

    def begin_hold(self) -> None:
        """Key or mouse down. Within KEY_REPEAT_GRACE_MS of a key release: the same hold."""
        if self._release.isActive():
            self._release.stop()  # an auto-repeat's release/press pair: the key never went up
            return
        if not self.isEnabled() or self.holding():
            return
        self._clock.start()
        self._progress = 0.0
        self._timer.start()
        self.setDown(True)

    def cancel_hold(self) -> None:
        """Key up: ends the hold once the key stays up for KEY_REPEAT_GRACE_MS."""
        if self.holding() and not self._release.isActive():
            self._release.start()

    def release_pending(self) -> bool:
        """A key release is being confirmed (the hold cannot complete meanwhile)."""
        return self._release.isActive()

    def _cancel_now(self, hint: bool = True) -> None:
        """The key or mouse button is up (or the button went disabled): the hold is over."""
        self._release.stop()
        if not self.holding():
            return
        self._timer.stop()
        self._reset()
        self.hold_cancelled.emit()
        if hint:  # released too early: say how, where the pilot looks
            QToolTip.showText(
                self.mapToGlobal(QPoint(0, self.height())), self.hint, self, msecShowTime=HINT_MS
            )

    def _reset(self) -> None:
        self._progress = 0.0
        self.setDown(False)
        self.update()

    def _tick(self) -> None:
        if not self.isEnabled():
            self._cancel_now(hint=False)
            return
        # Elapsed wall time, not counted ticks: a busy GUI thread cannot make the hold shorter.
        self._progress = min(1.0, self._clock.elapsed() / self.hold_ms)
        self.update()
        if self._progress >= 1.0 and not self._release.isActive():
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
            self._cancel_now()  # a mouse button does not auto-repeat; no-op after completion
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
