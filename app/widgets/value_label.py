"""A label for a number that changes every refresh without re-laying out the window.

A plain `QLabel.setText` asks its parent layout to recompute (Qt posts a layout request up to the
main window) whenever the label's size may have changed — at 60 Hz that is a whole-window layout
pass per frame on the GUI thread, which holds the GIL the input thread needs. Qt skips that
request for a widget whose size is fixed, so this label keeps a fixed size that only ever grows
(to the widest text it has shown) and re-fits when its font or style changes. It only shows
text; it never computes the values it is given.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, Qt
from PySide6.QtWidgets import QLabel, QSizePolicy, QWidget

QWIDGETSIZE_MAX = (1 << 24) - 1


def signed(value: float, decimals: int = 2) -> str:
    """`value` with its sign ("+0.25", "-0.40"), never "-0.00": a value that rounds to zero is
    shown as "+0.00" (adding 0.0 turns -0.0 into 0.0)."""
    return f"{round(value, decimals) + 0.0:+.{decimals}f}"


class ValueLabel(QLabel):
    """Right-aligned value text; `set_text` changes it without a layout pass unless it grew."""

    def __init__(self, text: str = "—", parent: QWidget | None = None) -> None:
        super().__init__(text, parent)
        self.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        self._fitted = False

    def set_text(self, text: str) -> None:
        """Show `text`; a no-op when it is already shown."""
        if text == self.text():
            return
        self.setText(text)
        self._fit()

    def _fit(self) -> None:
        self.ensurePolished()  # the style sheet's font decides the size
        hint = self.sizeHint()
        if self._fitted and hint.width() <= self.width() and hint.height() == self.height():
            return
        width = max(hint.width(), self.width()) if self._fitted else hint.width()
        self.setFixedSize(width, hint.height())
        self._fitted = True

    def changeEvent(self, event: QEvent) -> None:
        super().changeEvent(event)
        if event.type() in (QEvent.Type.FontChange, QEvent.Type.StyleChange) and self._fitted:
            # a new font: start again from this text's own size
            self._fitted = False
            self.setMinimumSize(0, 0)
            self.setMaximumSize(QWIDGETSIZE_MAX, QWIDGETSIZE_MAX)
            self._fit()


class MessageLabel(QLabel):
    """A word-wrapped message ("saved …", an error) in an area of `lines` lines that is
    reserved whether a message is shown or not, so a message appearing never moves the widgets
    around it. The full text is also the tooltip (a longer message is cut at the area)."""

    def __init__(self, lines: int = 2, parent: QWidget | None = None) -> None:
        super().__init__("", parent)
        self._lines = lines
        self.setWordWrap(True)
        self.setAlignment(Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignTop)
        self.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        # Ignored width: a long message wraps inside the column instead of widening it.
        self.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Fixed)
        self._fit()

    def set_message(self, text: str) -> None:
        if text != self.text():
            self.setText(text)
            self.setToolTip(text)

    def reserved_lines(self) -> int:
        return self._lines

    def _fit(self) -> None:
        margins = self.contentsMargins()
        height = self.fontMetrics().lineSpacing() * self._lines + margins.top() + margins.bottom()
        height += 2 * self.margin() + 4
        if self.minimumHeight() != height or self.maximumHeight() != height:
            self.setFixedHeight(height)

    def changeEvent(self, event: QEvent) -> None:
        super().changeEvent(event)
        if event.type() in (QEvent.Type.FontChange, QEvent.Type.StyleChange):
            self._fit()  # the style sheet's font decides the reserved height
