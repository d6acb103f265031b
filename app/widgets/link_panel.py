"""Live link numbers: event → datagram latency (p50 / p99), send rate, frames sent, errors.

Shows numbers the link measured; never measures or estimates anything itself. The numbers change
at 60 Hz, so they are `ValueLabel`s: a new value repaints the label, not the window's layout.
"""

from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QResizeEvent
from PySide6.QtWidgets import QGridLayout, QLabel, QSizePolicy, QWidget

from app.widgets.value_label import ValueLabel


def _fmt_ms(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f} ms"


class _UrlLabel(QLabel):
    """The connection, elided in the middle to the width it gets ("udpout:127…:45123"), the
    whole URL in its tooltip: a long URL must not widen the column (it pushed 1600-pixel
    windows into the compact layout)."""

    def __init__(self) -> None:
        super().__init__("—")
        self._full = "—"
        self.setSizePolicy(QSizePolicy.Policy.Ignored, QSizePolicy.Policy.Preferred)
        self.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)

    def set_text(self, text: str) -> None:
        if text != self._full:
            self._full = text
            self.setToolTip(text)
            self._elide()

    def full_text(self) -> str:
        return self._full

    def _elide(self) -> None:
        shown = self.fontMetrics().elidedText(
            self._full, Qt.TextElideMode.ElideMiddle, max(40, self.width())
        )
        if shown != self.text():
            self.setText(shown)

    def resizeEvent(self, event: QResizeEvent) -> None:
        super().resizeEvent(event)
        self._elide()


class LinkPanel(QWidget):
    FIELDS = ("latency p50", "latency p99", "send rate", "frames sent", "bad datagrams")

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.values: dict[str, ValueLabel | _UrlLabel] = {}
        grid = QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.setVerticalSpacing(2)
        for i, name in enumerate(self.FIELDS):
            caption = QLabel(name.upper())
            caption.setObjectName("caption")
            value = ValueLabel("—")
            value.setObjectName("bigValue" if i < 3 else "value")
            value.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
            self.values[name] = value
            grid.addWidget(caption, i, 0)
            grid.addWidget(value, i, 1, alignment=Qt.AlignmentFlag.AlignRight)
        caption = QLabel("URL")
        caption.setObjectName("caption")
        url = _UrlLabel()
        url.setObjectName("value")
        self.values["url"] = url
        # Beside its caption like the others (its own row cost the right column the height a
        # 1440x900 window no longer has under the banner); elided, it never widens the column.
        grid.addWidget(caption, len(self.FIELDS), 0)
        url.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
        grid.addWidget(url, len(self.FIELDS), 1)
        grid.setColumnStretch(1, 1)  # the room beyond the captions goes to the values (the URL)

    def text_of(self, name: str) -> str:
        value = self.values[name]
        return value.full_text() if isinstance(value, _UrlLabel) else value.text()

    def set_values(
        self,
        *,
        p50_ms: float | None,
        p99_ms: float | None,
        send_rate_hz: float,
        frames_sent: int,
        bad_datagrams: int,
        url: str,
    ) -> None:
        texts = {
            "latency p50": _fmt_ms(p50_ms),
            "latency p99": _fmt_ms(p99_ms),
            "send rate": f"{send_rate_hz:.0f} Hz",
            "frames sent": str(frames_sent),
            "bad datagrams": str(bad_datagrams),
            "url": url or "built-in vehicle",
        }
        for name, text in texts.items():
            self.values[name].set_text(text)
