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


NOT_MOVED_TEXT = "move it"
TRACK_MIN_PX = 120
GAP_PX = 8
PAINT_TRACK_MIN_PX = 20  # below the minimum size the track shrinks to this, then text clips


class RangeBar(QWidget):
    """`label` names the axis ("Roll (ABS_X)"); its width and the range text's width come from
    the font, so neither is clipped ("-32768..32767 / -32768..32767" fits)."""

    def __init__(self, label: str, lo: int, hi: int, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._label = label
        self._lo, self._hi = lo, max(hi, lo + 1)
        self._seen: tuple[int, int] | None = None
        self._value: int | None = None
        self._centre: float | None = None
        self._peers: list[RangeBar] = []  # bars whose widths this one lines up with
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.setToolTip(
            f"{label}: the bar is the kernel's range {self._lo}..{self._hi}; the fill is the "
            "range measured so far (shown once the control moved); the line is where it is now."
        )

    def label(self) -> str:
        return self._label

    def align_with(self, others: list[RangeBar]) -> None:
        """Use the widest label and range text of `others` (self included), so the tracks of
        a column of bars line up. Measured when drawn: the style sheet's font decides."""
        self._peers = list(others)
        self.updateGeometry()
        self.update()

    def _label_width(self) -> int:
        return max(b._own_label_width() for b in self._peers or [self])

    def _text_width(self) -> int:
        return max(b._own_text_width() for b in self._peers or [self])

    def _own_label_width(self) -> int:
        self.ensurePolished()
        return self.fontMetrics().horizontalAdvance(self._label) + GAP_PX

    def _own_text_width(self) -> int:
        self.ensurePolished()
        # The widest the text can get: the measured range in the widest numbers the kernel's
        # range holds ("20..1011" is wider than "0..1023": it was cut to "0..102").
        metrics = self.fontMetrics()
        numbers = [str(self._lo), str(self._hi), "8" * len(str(abs(self._hi)))]
        if self._lo < 0:
            numbers.append("-" + "8" * len(str(abs(self._lo))))
        number = max(numbers, key=metrics.horizontalAdvance)
        widest = f"{number}..{number} / {self._lo}..{self._hi}"
        return (
            max(
                metrics.horizontalAdvance(widest),
                metrics.horizontalAdvance(f"{NOT_MOVED_TEXT} / {self._lo}..{self._hi}"),
            )
            + GAP_PX
        )

    def sizeHint(self) -> QSize:
        return QSize(self._label_width() + 2 * TRACK_MIN_PX + self._text_width(), 32)

    def minimumSizeHint(self) -> QSize:
        return QSize(self._label_width() + TRACK_MIN_PX + self._text_width(), 30)

    def set_range(self, seen_lo: int, seen_hi: int, value: int) -> None:
        """The measured range so far and the current value."""
        state = ((seen_lo, seen_hi), value)
        if state != (self._seen, self._value):
            self._seen, self._value = state
            self.update()

    def set_not_moved(self, value: int) -> None:
        """Not moved yet: no measured range is shown (a resting value is not a range), only
        where the control is."""
        if (self._seen, self._value) != (None, value):
            self._seen, self._value = None, value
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

    def range_text(self) -> str:
        """The text at the right end: measured range / kernel range ("2..1021 / 0..1023")."""
        seen = NOT_MOVED_TEXT if self._seen is None else f"{self._seen[0]}..{self._seen[1]}"
        return f"{seen} / {self._lo}..{self._hi}"

    def text_fits(self) -> bool:
        """True when the label and the widest range text are drawn unclipped at this width,
        and the text shown now fits the room kept for it."""
        shown = self.fontMetrics().horizontalAdvance(self.range_text()) + GAP_PX
        return (
            self.width() >= self._label_width() + PAINT_TRACK_MIN_PX + self._text_width()
            and shown <= self._text_width()
        )

    def _x(self, track: QRectF, raw: float) -> float:
        return track.left() + (raw - self._lo) / (self._hi - self._lo) * track.width()

    def paintEvent(self, event: QPaintEvent) -> None:
        painter = QPainter(self)
        rect = QRectF(self.rect())
        painter.fillRect(rect, theme.PANEL)
        label_w, text_w = self._label_width(), self._text_width()
        track_w = max(rect.width() - label_w - text_w, float(PAINT_TRACK_MIN_PX))
        track = QRectF(label_w, 5, track_w, rect.height() - 10)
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
            QRectF(4, 0, label_w - GAP_PX, rect.height()),
            Qt.AlignmentFlag.AlignVCenter,
            self._label,
        )
        painter.setPen(theme.TEXT if self._seen is not None else theme.DIM_TEXT)
        painter.drawText(
            QRectF(track.right() + GAP_PX // 2, 0, text_w, rect.height()),
            Qt.AlignmentFlag.AlignVCenter | Qt.AlignmentFlag.AlignLeft,
            self.range_text(),
        )
        painter.end()
