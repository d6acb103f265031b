"""One control's deflection as a large horizontal bar: centred (roll, pitch, yaw) or one-sided.

The bar turns amber at full deflection so the pilot sees a saturated axis from across the room.
It paints a value it is given; it never reads devices or computes the value itself.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QRectF, QSize, Qt
from PySide6.QtGui import QColor, QFont, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.widgets import theme
from app.widgets.value_label import signed

FULL_DEFLECTION = 0.98  # |value| at or beyond this is "at the stop"
_REPAINT_STEP = 0.002  # changes smaller than this are not worth a repaint


class ControlBar(QWidget):
    """`centred=True`: value in [-1, 1] grows from the middle; otherwise [0, 1] from the left."""

    def __init__(self, label: str, *, centred: bool = True, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        # paints every pixel: Qt need not repaint the panels behind it at each update
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self._label = label
        self._centred = centred
        self._value = 0.0
        self._present = True
        self._font = QFont()
        self._font_key: tuple = ()
        self.setMinimumSize(180, 34)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.setAccessibleName(f"{label} bar")

    def sizeHint(self) -> QSize:
        return QSize(300, 38)

    @property
    def label(self) -> str:
        return self._label

    @property
    def centred(self) -> bool:
        return self._centred

    def value(self) -> float:
        return self._value

    def set_value(self, value: float) -> None:
        value = float(value)
        if math.isnan(value):  # keep the last good value rather than paint garbage
            return
        lo = -1.0 if self._centred else 0.0
        value = min(1.0, max(lo, value))
        if abs(value - self._value) < _REPAINT_STEP and (
            self.at_full_deflection(value) == self.at_full_deflection()
        ):
            return
        self._value = value
        self.update()

    def set_present(self, present: bool) -> None:
        """A control no device provides is drawn greyed out ("no source")."""
        if present != self._present:
            self._present = present
            self.update()

    def number_text(self) -> str:
        """The number drawn beside the bar: centred controls as ±fraction of full deflection,
        throttle and brakes in % ("54 %"); "—" for a control no device gives."""
        if not self._present:
            return "—"
        return signed(self._value) if self._centred else f"{self._value * 100:.0f} %"

    def is_present(self) -> bool:
        return self._present

    def at_full_deflection(self, value: float | None = None) -> bool:
        v = self._value if value is None else value
        return abs(v) >= FULL_DEFLECTION

    def fill_colour(self) -> QColor:
        """The colour the bar is painted in now (amber at the stop)."""
        if not self._present:
            return theme.GRID
        return theme.LIMIT if self.at_full_deflection() else theme.NORMAL

    def _label_font(self, height: float) -> QFont:
        """The bold font of the label and number, sized to the bar (made once per height)."""
        key = (height, self.font().key())
        if self._font_key != key:
            font = QFont(self.font())
            font.setPointSizeF(max(9.0, height * 0.32))
            font.setBold(True)
            self._font, self._font_key = font, key
        return self._font

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        painter.setRenderHint(QPainter.RenderHint.Antialiasing)
        rect = QRectF(self.rect()).adjusted(1, 1, -1, -1)
        label_w = min(110.0, rect.width() * 0.35)
        track = QRectF(
            rect.left() + label_w, rect.top() + 4, rect.width() - label_w - 70, rect.height() - 8
        )
        painter.fillRect(self.rect(), theme.BACKGROUND)  # the margin: the panel behind it
        painter.fillRect(rect, theme.PANEL)
        painter.fillRect(track, theme.BACKGROUND)
        painter.setPen(QPen(theme.GRID, 1))
        painter.drawRect(track)
        if self._present:
            if self._centred:
                mid = track.center().x()
                w = track.width() / 2 * self._value
                bar = QRectF(min(mid, mid + w), track.top() + 2, abs(w), track.height() - 4)
                painter.fillRect(bar, self.fill_colour())
                painter.setPen(QPen(theme.TEXT, 1))
                painter.drawLine(int(mid), int(track.top()), int(mid), int(track.bottom()))
            else:
                bar = QRectF(
                    track.left(), track.top() + 2, track.width() * self._value, track.height() - 4
                )
                painter.fillRect(bar, self.fill_colour())
        painter.setFont(self._label_font(rect.height()))
        painter.setPen(theme.TEXT if self._present else theme.DIM_TEXT)
        painter.drawText(
            QRectF(rect.left() + 6, rect.top(), label_w - 8, rect.height()),
            Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignLeft,
            self._label,
        )
        painter.drawText(
            QRectF(track.right() + 4, rect.top(), 64, rect.height()),
            Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignRight,
            self.number_text(),
        )
        painter.end()
