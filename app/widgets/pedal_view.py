"""Rudder pedals: yaw drawn as the two pedals moving fore and aft, toe brakes as fills.

Paints the values it is given (yaw in [-1, 1], brakes in [0, 1]); never computes them.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QRectF, QSize, Qt
from PySide6.QtGui import QColor, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.widgets import theme
from app.widgets.value_label import signed


def _percent(value: float) -> str:
    """A toe brake's travel in percent: 0.54 → "54 %"."""
    return f"{value * 100:.0f} %"


class PedalView(QWidget):
    """Right pedal forward = positive yaw. Brakes are hidden when no device provides them."""

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        # paints every pixel: Qt need not repaint the panels behind it at each update
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self._yaw = 0.0
        self._brakes = (0.0, 0.0)
        self._has_brakes = False
        self.setMinimumSize(150, 96)  # as short as the stick view beside it (1024x600)
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Preferred)
        self.setAccessibleName("rudder pedals")

    def sizeHint(self) -> QSize:
        return QSize(200, 150)

    def values(self) -> tuple[float, float, float]:
        return self._yaw, self._brakes[0], self._brakes[1]

    def brake_texts(self) -> tuple[str, str]:
        """The numbers drawn in the left and right pedal ("54 %")."""
        return (_percent(self._brakes[0]), _percent(self._brakes[1]))

    def has_brakes(self) -> bool:
        return self._has_brakes

    def set_values(self, yaw: float, brake_left: float = 0.0, brake_right: float = 0.0) -> None:
        if math.isnan(yaw) or math.isnan(brake_left) or math.isnan(brake_right):
            return
        yaw = min(1.0, max(-1.0, yaw))
        brakes = (min(1.0, max(0.0, brake_left)), min(1.0, max(0.0, brake_right)))
        if (
            abs(yaw - self._yaw) < 0.002
            and abs(brakes[0] - self._brakes[0]) < 0.002
            and abs(brakes[1] - self._brakes[1]) < 0.002
        ):
            return
        self._yaw, self._brakes = yaw, brakes
        self.update()

    def set_has_brakes(self, present: bool) -> None:
        if present != self._has_brakes:
            self._has_brakes = present
            self.update()

    def pedal_rects(self) -> tuple[QRectF, QRectF]:
        """Left and right pedal rectangles as painted now (right forward = up for yaw > 0)."""
        r = QRectF(self.rect()).adjusted(8, 8, -8, -24)
        w = r.width() * 0.3
        h = r.height() * 0.45
        travel = (r.height() - h) / 2
        cy = r.center().y() - h / 2
        left = QRectF(r.left() + r.width() * 0.1, cy + self._yaw * travel, w, h)
        right = QRectF(r.right() - r.width() * 0.1 - w, cy - self._yaw * travel, w, h)
        return left, right

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        painter.setRenderHint(QPainter.RenderHint.Antialiasing)
        painter.fillRect(self.rect(), theme.PANEL)
        area = QRectF(self.rect()).adjusted(8, 8, -8, -24)
        painter.fillRect(area, theme.BACKGROUND)
        painter.setPen(QPen(theme.GRID, 1, Qt.PenStyle.DashLine))
        painter.drawLine(
            int(area.left()), int(area.center().y()), int(area.right()), int(area.center().y())
        )
        colour = theme.LIMIT if abs(self._yaw) >= 0.98 else theme.NORMAL
        for rect, brake in zip(self.pedal_rects(), self._brakes, strict=True):
            painter.setPen(QPen(colour, 2))
            painter.setBrush(QColor(colour.red(), colour.green(), colour.blue(), 60))
            painter.drawRoundedRect(rect, 6, 6)
            if self._has_brakes and brake > 0.0:
                fill = QRectF(
                    rect.left(),
                    rect.bottom() - rect.height() * brake,
                    rect.width(),
                    rect.height() * brake,
                )
                painter.fillRect(fill.adjusted(2, 0, -2, -2), theme.RAW)
        painter.setPen(theme.TEXT)
        if self._has_brakes:
            for rect, brake in zip(self.pedal_rects(), self._brakes, strict=True):
                painter.drawText(rect, Qt.AlignmentFlag.AlignCenter, _percent(brake))
        painter.drawText(
            QRectF(0, self.height() - 22, self.width(), 20),
            Qt.AlignmentFlag.AlignCenter,
            f"yaw {signed(self._yaw)}",
        )
        painter.end()
