"""The stick seen from above: roll across, pitch up/down (forward = up), dead zone drawn.

Paints the values it is given; the dead zone is the pipeline's, passed in, never computed here.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QBrush, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.widgets import theme


class StickView(QWidget):
    """Square crosshair with a dot at (roll, pitch) and the dead-zone box around the centre."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        # paints every pixel: Qt need not repaint the panels behind it at each update
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self._roll = 0.0
        self._pitch = 0.0
        self._dead_roll = 0.0
        self._dead_pitch = 0.0
        # 96 px tall: the compact Controls tab at 1024x600 fits six bars and the stick with a
        # three-line banner reason above it.
        self.setMinimumSize(150, 96)
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Preferred)
        self.setAccessibleName("stick position")

    def sizeHint(self) -> QSize:
        return QSize(200, 200)

    def hasHeightForWidth(self) -> bool:
        return True

    def heightForWidth(self, width: int) -> int:
        return width

    def position(self) -> tuple[float, float]:
        return self._roll, self._pitch

    def dead_zone(self) -> tuple[float, float]:
        return self._dead_roll, self._dead_pitch

    def set_position(self, roll: float, pitch: float) -> None:
        if math.isnan(roll) or math.isnan(pitch):
            return
        roll = min(1.0, max(-1.0, roll))
        pitch = min(1.0, max(-1.0, pitch))
        if abs(roll - self._roll) < 0.002 and abs(pitch - self._pitch) < 0.002:
            return
        self._roll, self._pitch = roll, pitch
        self.update()

    def set_dead_zone(self, roll_width: float, pitch_width: float) -> None:
        """Dead-zone half-widths in normalised units (0.05 = 5 % each side of centre)."""
        roll_width = min(1.0, max(0.0, roll_width))
        pitch_width = min(1.0, max(0.0, pitch_width))
        if (roll_width, pitch_width) != (self._dead_roll, self._dead_pitch):
            self._dead_roll, self._dead_pitch = roll_width, pitch_width
            self.update()

    def square(self) -> QRectF:
        side = min(self.width(), self.height()) - 8
        return QRectF((self.width() - side) / 2, (self.height() - side) / 2, side, side)

    def dot_centre(self) -> QPointF:
        """Where the dot is drawn (pitch forward = up on screen)."""
        sq = self.square()
        half = sq.width() / 2
        return QPointF(sq.center().x() + self._roll * half, sq.center().y() - self._pitch * half)

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        painter.setRenderHint(QPainter.RenderHint.Antialiasing)
        painter.fillRect(self.rect(), theme.PANEL)
        sq = self.square()
        half = sq.width() / 2
        c = sq.center()
        painter.fillRect(sq, theme.BACKGROUND)
        painter.setPen(QPen(theme.GRID, 1))
        painter.drawRect(sq)
        painter.drawLine(QPointF(sq.left(), c.y()), QPointF(sq.right(), c.y()))
        painter.drawLine(QPointF(c.x(), sq.top()), QPointF(c.x(), sq.bottom()))
        painter.drawEllipse(c, half / 2, half / 2)
        dz = QRectF(
            c.x() - self._dead_roll * half,
            c.y() - self._dead_pitch * half,
            2 * self._dead_roll * half,
            2 * self._dead_pitch * half,
        )
        painter.fillRect(dz, theme.DEAD_ZONE)
        painter.setPen(QPen(theme.DIM_TEXT, 1, Qt.PenStyle.DashLine))
        painter.drawRect(dz)
        at_stop = max(abs(self._roll), abs(self._pitch)) >= 0.98
        colour = theme.LIMIT if at_stop else theme.NORMAL
        dot = self.dot_centre()
        painter.setPen(QPen(colour, 2))
        painter.drawLine(c, dot)
        painter.setBrush(QBrush(colour))
        painter.drawEllipse(dot, max(5.0, half * 0.07), max(5.0, half * 0.07))
        painter.setPen(theme.DIM_TEXT)
        painter.drawText(
            sq.adjusted(4, 2, -4, -2),
            Qt.AlignmentFlag.AlignTop | Qt.AlignmentFlag.AlignHCenter,
            "fwd",
        )
        painter.end()
