"""What the vehicle says about itself: horizon, heading, altitude, speed, mode, armed, link,
and the latest STATUSTEXT messages ("Arm: Gyros inconsistent" must reach the pilot).

Takes a `VehicleState` snapshot; never talks to the link.
"""

from __future__ import annotations

import math

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QBoxLayout,
    QGridLayout,
    QLabel,
    QListWidget,
    QVBoxLayout,
    QWidget,
)

from app.core.types import VehicleState
from app.widgets.attitude_indicator import AttitudeIndicator
from app.widgets.value_label import ValueLabel, signed

STATUSTEXT_LINES = 6
_SEVERITY = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")


def _set_text(label: ValueLabel, text: str) -> None:
    label.set_text(text)


class VehiclePanel(QWidget):
    FIELDS = ("heading", "altitude", "speed", "climb", "mode", "armed", "link", "battery")

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.horizon = AttitudeIndicator()
        self.values: dict[str, ValueLabel] = {}
        grid = QGridLayout()
        grid.setHorizontalSpacing(10)
        grid.setVerticalSpacing(2)
        for i, name in enumerate(self.FIELDS):
            caption = QLabel(name.upper())
            caption.setObjectName("caption")
            value = ValueLabel("—")  # changes at 60 Hz without a layout pass
            value.setObjectName("bigValue")
            self.values[name] = value
            # The value right under its caption (not across the column: compact layouts left
            # them far apart), and the rows packed at the top.
            grid.addWidget(caption, (i // 2) * 2, i % 2)
            grid.addWidget(value, (i // 2) * 2 + 1, i % 2, alignment=Qt.AlignmentFlag.AlignLeft)
        # Compact layouts keep the Link panel behind a tab: the latency is shown here then.
        row = len(self.FIELDS)
        self.latency_caption = QLabel("LATENCY P50 / P99")
        self.latency_caption.setObjectName("caption")
        latency = ValueLabel("—")
        latency.setObjectName("bigValue")
        self.values["latency"] = latency
        grid.addWidget(self.latency_caption, row, 0, 1, 2)
        grid.addWidget(latency, row + 1, 0, 1, 2, alignment=Qt.AlignmentFlag.AlignLeft)
        grid.setRowStretch(row + 2, 1)
        self._show_latency(False)
        self.statustext = QListWidget()
        self.statustext.setObjectName("statustext")
        self.statustext.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.statustext.setMaximumHeight(110)
        self._last_statustext: tuple = ()
        self._grid = grid
        # Wide: horizon over the numbers. Compact (a short screen): horizon beside them.
        self._top = QBoxLayout(QBoxLayout.Direction.TopToBottom)
        self._top.setContentsMargins(0, 0, 0, 0)
        self._top.addWidget(self.horizon, 3)
        self._top.addLayout(grid)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(self._top, 3)
        layout.addWidget(self.statustext, 1)

    def _show_latency(self, shown: bool) -> None:
        self.latency_caption.setVisible(shown)
        self.values["latency"].setVisible(shown)

    def set_latency(self, p50_ms: float | None, p99_ms: float | None) -> None:
        """The link's event → datagram latency, as the link measured it."""
        if p50_ms is None or p99_ms is None:
            _set_text(self.values["latency"], "—")
        else:
            _set_text(self.values["latency"], f"{p50_ms:.2f} / {p99_ms:.2f} ms")

    def set_compact(self, compact: bool) -> None:
        """Horizon beside the numbers (compact) or above them (wide); the latency shown here
        only in compact (wide: the Link panel beside it shows it)."""
        self._show_latency(compact)
        direction = (
            QBoxLayout.Direction.LeftToRight if compact else QBoxLayout.Direction.TopToBottom
        )
        if self._top.direction() != direction:
            self._top.setDirection(direction)
            self._top.setStretch(0, 3)
            self._top.setStretch(1, 2 if compact else 0)

    def text_of(self, name: str) -> str:
        return self.values[name].text()

    def set_vehicle(self, v: VehicleState) -> None:
        self.horizon.set_attitude(v.roll, v.pitch, valid=v.t_attitude_ns > 0)
        _set_text(self.values["heading"], f"{v.heading_deg % 360:03.0f}°")
        _set_text(self.values["altitude"], f"{v.alt_m:.1f} m")
        speed = v.groundspeed if v.groundspeed else math.hypot(v.vx, v.vy)
        _set_text(self.values["speed"], f"{speed:.1f} m/s")
        _set_text(self.values["climb"], f"{signed(v.climb, 1)} m/s")
        _set_text(self.values["mode"], v.mode or "—")
        self._set_flag("armed", "ARMED" if v.armed else "disarmed", "warn" if v.armed else "")
        if v.link_up:
            link = f"up ({v.autopilot})" if v.autopilot != "unknown" else "up"
        else:
            link = "DOWN"
        self._set_flag("link", link, "" if v.link_up else "bad")
        if v.battery_voltage is None:
            battery = "—"
        elif v.battery_remaining is None:
            battery = f"{v.battery_voltage:.1f} V"
        else:
            battery = f"{v.battery_voltage:.1f} V {v.battery_remaining}%"
        _set_text(self.values["battery"], battery)
        self._set_statustext(v.statustext)

    def _set_flag(self, name: str, text: str, level: str) -> None:
        label = self.values[name]
        _set_text(label, text)
        if label.property("level") != level:
            label.setProperty("level", level)
            label.style().unpolish(label)
            label.style().polish(label)

    def _set_statustext(self, messages: tuple) -> None:
        recent = tuple(messages[-STATUSTEXT_LINES:])
        if recent == self._last_statustext:
            return
        self._last_statustext = recent
        self.statustext.clear()
        for m in reversed(recent):
            severity = (
                _SEVERITY[m.severity] if 0 <= m.severity < len(_SEVERITY) else str(m.severity)
            )
            self.statustext.addItem(f"{severity}: {m.text}")
