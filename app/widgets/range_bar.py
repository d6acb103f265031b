"""One raw axis during calibration: its full kernel range, the range captured so far, the
current value and (after the rest step) the measured centre.

Paints numbers it is given; the capture (app.core.processing.calibration) measures them.
"""

from __future__ import annotations

from PySide6.QtCore import QRectF, QSize, Qt
from PySide6.QtGui import QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.widgets import theme

FULL_RANGE_SHARE = 0.8  # captured this share of the kernel range: the axis counts as "done"


class RangeBar(QWidget):
    def __init__(self, label: str, lo: int, hi: int, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._label = label
        self._lo, self._hi = lo, max(hi, lo + 1)
        self._seen: tuple[int, int] | None = None
        self._value: int | None = None
        self._centre: float | None = None
        self.setMinimumSize(260, 30)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)

    def sizeHint(self) -> QSize:
        return QSize(420, 32)

    def set_range(self, seen_lo: int, seen_hi: int, value: int) -> None:
        state = ((seen_lo, seen_hi), value)
        if state != (self._seen, self._value):
            self._seen, self._value = state
            self.update()

    def set_centre(self, centre: float | None) -> None:
        if centre != self._centre:
            self._centre = centre
            self.update()

    def captured_share(self) -> float:
        """How much of the kernel range was seen (0..1)."""
        if self._seen is None:
            return 0.0
        return (self._seen[1] - self._seen[0]) / (self._hi - self._lo)

    def complete(self) -> bool:
        return self.captured_share() >= FULL_RANGE_SHARE

    def _x(self, track: QRectF, raw: float) -> float:
        return track.left() + (raw - self._lo) / (self._hi - self._lo) * track.width()

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        rect = QRectF(self.rect())
        painter.fillRect(rect, theme.PANEL)
        label_w = 90.0
        track = QRectF(label_w, 5, rect.width() - label_w - 130, rect.height() - 10)
        painter.fillRect(track, theme.BACKGROUND)
        painter.setPen(QPen(theme.GRID, 1))
        painter.drawRect(track)
        if self._seen is not None:
            x0, x1 = self._x(track, self._seen[0]), self._x(track, self._seen[1])
            colour = theme.FILTERED if self.complete() else theme.NORMAL
            painter.fillRect(
                QRectF(x0, track.top() + 2, max(2.0, x1 - x0), track.height() - 4), colour
            )
        if self._centre is not None:
            painter.setPen(QPen(theme.AIRCRAFT, 2))
            xc = self._x(track, self._centre)
            painter.drawLine(int(xc), int(track.top()), int(xc), int(track.bottom()))
        if self._value is not None:
            painter.setPen(QPen(theme.TEXT, 3))
            xv = self._x(track, self._value)
            painter.drawLine(int(xv), int(track.top()) - 3, int(xv), int(track.bottom()) + 3)
        painter.setPen(theme.TEXT)
        painter.drawText(
            QRectF(4, 0, label_w - 8, rect.height()), Qt.AlignmentFlag.AlignVCenter, self._label
        )
        seen = "—" if self._seen is None else f"{self._seen[0]}..{self._seen[1]}"
        painter.drawText(
            QRectF(track.right() + 6, 0, 124, rect.height()),
            Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignLeft,
            f"{seen} / {self._lo}..{self._hi}",
        )
        painter.end()
