"""What the vehicle says about itself: which vehicle (system id, autopilot, type), horizon,
heading, altitude, speed, mode, armed, link, battery, and the latest STATUSTEXT messages
("Arm: Gyros inconsistent" must reach the pilot).

Every value carries when it was last heard (`VehicleState.fresh` / `age_s`): a stale one is
greyed (and crossed with "?"), and the line under the numbers says which and "last heard N s
ago" — never an old altitude that looks live. The vehicle choice lists every vehicle heard on
the link (system id, autopilot, type, armed); picking one emits `vehicle_chosen` (None = the
first autopilot heard) and the window asks the core to fly that one.

Takes a `VehicleState` snapshot; never talks to the link.
"""

from __future__ import annotations

import math
from collections import deque

from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtWidgets import (
    QBoxLayout,
    QComboBox,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QSizePolicy,
    QStyle,
    QStyleOptionComboBox,
    QVBoxLayout,
    QWidget,
)

from app.core.text import LineBudget, more_messages, printable
from app.core.types import StatusText, VehicleState
from app.widgets.attitude_indicator import AttitudeIndicator
from app.widgets.value_label import MessageLabel, ValueLabel, signed

STATUSTEXT_LINES = 6
_SEVERITY = ("EMERG", "ALERT", "CRIT", "ERROR", "WARN", "NOTICE", "INFO", "DEBUG")


# Each shown value and the VehicleState field whose message carries it (for its freshness).
SOURCE_FIELD = {
    "heading": "heading_deg",
    "altitude": "alt_m",
    "speed": "groundspeed",
    "climb": "climb",
    "mode": "mode",
    "armed": "armed",
    "link": "link_up",
    "battery": "battery_voltage",
    "gimbal": "gimbal_pitch_deg",
}
AUTOMATIC = "first vehicle heard"
CAPTIONS = {"gimbal": "GIMBAL P / Y"}


def _set_text(label: ValueLabel, text: str) -> None:
    label.set_text(text)


def mav_type_name(mav_type: int) -> str:
    """MAV_TYPE number → "quadrotor", "fixed wing" (the number when unknown)."""
    from pymavlink.dialects.v20 import common

    entry = common.enums["MAV_TYPE"].get(mav_type)
    if entry is None:
        return f"type {mav_type}"
    return entry.name.removeprefix("MAV_TYPE_").replace("_", " ").lower()


def vehicle_words(system_id: int, autopilot: str, mav_type: int, armed: bool) -> str:
    """ "system 1 · px4 quadrotor · disarmed": how the vehicle choice names a vehicle."""
    return (
        f"system {system_id} · {autopilot} {mav_type_name(mav_type)} · "
        f"{'ARMED' if armed else 'disarmed'}"
    )


def gimbal_text(v: VehicleState) -> str:
    """The gimbal's pitch and yaw from GIMBAL_DEVICE_ATTITUDE_STATUS, whole degrees ("-30° 20°":
    pitch up positive, yaw right of the nose positive; short, so the compact grid's column
    keeps its width); "—" when never heard, "?" for a yaw not given in a frame we can use."""
    pitch = getattr(v, "gimbal_pitch_deg", None)
    if pitch is None:
        return "—"
    yaw = getattr(v, "gimbal_yaw_deg", None)
    return f"{round(pitch)}° {'?' if yaw is None else f'{round(yaw)}°'}"


def age_text(age_s: float | None) -> str:
    return "never heard" if age_s is None else f"last heard {age_s:.0f} s ago"


class _ChoiceBox(QComboBox):
    """The vehicle choice: as wide as the entry shown (whole), not as its widest entry; the
    list shows every entry whole. Sized to "system 1 · ardupilot fixed wing · disarmed
    (flown)" it widened the right column past what a 1440x900 window has."""

    def __init__(self) -> None:
        super().__init__()
        self.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToMinimumContentsLengthWithIcon)
        self.setMinimumContentsLength(1)
        self.currentIndexChanged.connect(self.updateGeometry)

    def _for_text(self, text: str) -> QSize:
        option = QStyleOptionComboBox()
        self.initStyleOption(option)
        metrics = self.fontMetrics()
        contents = QSize(metrics.horizontalAdvance(text) + 4, metrics.height())
        return self.style().sizeFromContents(
            QStyle.ContentsType.CT_ComboBox, option, contents, self
        )

    def sizeHint(self) -> QSize:
        return self._for_text(self.currentText()).expandedTo(super().sizeHint())

    def minimumSizeHint(self) -> QSize:
        return self._for_text(self.currentText()).expandedTo(super().minimumSizeHint())

    def showPopup(self) -> None:
        view = self.view()
        widest = view.sizeHintForColumn(0) if self.count() else 0
        view.setMinimumWidth(widest + view.verticalScrollBar().sizeHint().width())
        super().showPopup()


class VehiclePanel(QWidget):
    FIELDS = (
        "heading",
        "altitude",
        "speed",
        "climb",
        "mode",
        "armed",
        "link",
        "battery",
        "gimbal",
    )
    vehicle_chosen = Signal(object)  # int system id, or None for the first autopilot heard

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self.identity = QLabel("no vehicle heard")
        self.identity.setObjectName("vehicleIdentity")
        self.identity.setToolTip("The vehicle flown: its system id, autopilot and type")
        self.choice = _ChoiceBox()
        self.choice.setObjectName("vehicleChoice")
        self.choice.setToolTip(
            "Every vehicle heard on the link (system id, autopilot, type, armed). Picking one "
            "flies that one (refused while engaged); the others are shown, never flown."
        )
        self.choice.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.choice.addItem(AUTOMATIC, None)
        self.choice.activated.connect(self._chosen)
        self._choice_key: tuple = ()
        self.stale_label = MessageLabel(1)
        self.stale_label.setObjectName("staleValues")
        self._stale_key: tuple = ()
        self.horizon = AttitudeIndicator()
        self.values: dict[str, ValueLabel] = {}
        self._captions: dict[str, QLabel] = {}
        grid = QGridLayout()
        grid.setHorizontalSpacing(10)
        grid.setVerticalSpacing(2)
        for name in self.FIELDS:
            caption = QLabel(CAPTIONS.get(name, name.upper()))
            caption.setObjectName("caption")
            value = ValueLabel("—")  # changes at 60 Hz without a layout pass
            value.setObjectName("bigValue")
            self.values[name] = value
            self._captions[name] = caption
        # Compact layouts keep the Link panel behind a tab: the latency is shown here then.
        self.latency_caption = QLabel("LATENCY P50 / P99")
        self.latency_caption.setObjectName("caption")
        latency = ValueLabel("—")
        latency.setObjectName("bigValue")
        self.values["latency"] = latency
        self._captions["latency"] = self.latency_caption
        self._grid = grid
        self._columns = 0
        self._place_values(2)
        self._show_latency(False)
        self.statustext = QListWidget()
        self.statustext.setObjectName("statustext")
        self.statustext.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.statustext.setMaximumHeight(110)
        # At least two lines (the newest first), not the list's stock 76 px: with the vehicle
        # choice and the stale line the wide column no longer fitted under a 1440x900 banner.
        lines = 2 * self.statustext.fontMetrics().lineSpacing()
        self.statustext.setMinimumHeight(lines + 2 * self.statustext.frameWidth() + 8)
        # The vehicle's words: escaped (app.core.text.printable), at most 20 new lines a
        # second, the rest counted ("312 more messages"); newest first.
        self._text_budget = LineBudget()
        self._last_seen: StatusText | None = None
        self._shown: deque[str] = deque(maxlen=STATUSTEXT_LINES)
        # Wide: horizon over the numbers. Compact (a short screen): horizon beside them.
        self._top = QBoxLayout(QBoxLayout.Direction.TopToBottom)
        self._top.setContentsMargins(0, 0, 0, 0)
        self._top.addWidget(self.horizon, 3)
        self._top.addLayout(grid)
        choose = QHBoxLayout()
        choose.setContentsMargins(0, 0, 0, 0)
        choose.addWidget(self.identity)
        choose.addWidget(self.choice, 1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(choose)
        layout.addLayout(self._top, 3)
        layout.addWidget(self.stale_label)
        layout.addWidget(self.statustext, 1)

    def _place_values(self, columns: int) -> None:
        """Each value right under its caption (not across the column: compact layouts left
        them far apart), `columns` pairs a row, the latency on a row of its own under them, the
        rows packed at the top. Wide: two columns (four rows, the latency hidden); compact:
        three (three rows and the latency), so the numbers beside the horizon fit the height
        a 1024x600 screen leaves them."""
        if columns == self._columns:
            return
        self._columns = columns
        grid = self._grid
        names = (*self.FIELDS, "latency")
        for name in names:
            grid.removeWidget(self._captions[name])
            grid.removeWidget(self.values[name])
        left = Qt.AlignmentFlag.AlignLeft
        for i, name in enumerate(self.FIELDS):
            row, column = (i // columns) * 2, i % columns
            grid.addWidget(self._captions[name], row, column)
            grid.addWidget(self.values[name], row + 1, column, alignment=left)
        row = ((len(self.FIELDS) - 1) // columns + 1) * 2
        grid.addWidget(self.latency_caption, row, 0, 1, columns)
        grid.addWidget(self.values["latency"], row + 1, 0, 1, columns, alignment=left)
        for r in range(max(grid.rowCount(), row + 3)):
            grid.setRowStretch(r, 1 if r == row + 2 else 0)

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
        self._place_values(3 if compact else 2)
        direction = (
            QBoxLayout.Direction.LeftToRight if compact else QBoxLayout.Direction.TopToBottom
        )
        if self._top.direction() != direction:
            self._top.setDirection(direction)
            self._top.setStretch(0, 3)
            self._top.setStretch(1, 2 if compact else 0)

    def text_of(self, name: str) -> str:
        return self.values[name].text()

    def chosen_system(self) -> int | None:
        data = self.choice.currentData()
        return None if data is None else int(data)

    def _chosen(self, index: int) -> None:
        data = self.choice.itemData(index)
        self.vehicle_chosen.emit(None if data is None else int(data))

    def _set_choice(self, v: VehicleState) -> None:
        """The vehicles heard, rebuilt only when one appears, goes or changes its armed state;
        the operator's pick stays selected."""
        heard = tuple(
            (h.system_id, h.autopilot, h.mav_type, h.armed) for h in getattr(v, "vehicles", ())
        )
        key = (heard, v.system_id if v.link_up else 0)
        if key == self._choice_key:
            return
        self._choice_key = key
        picked = self.choice.currentData()
        self.choice.blockSignals(True)
        self.choice.clear()
        flying = f" (system {v.system_id})" if v.link_up and v.system_id else ""
        self.choice.addItem(AUTOMATIC + flying, None)
        for system_id, autopilot, mav_type, armed in heard:
            flown = " (flown)" if v.link_up and system_id == v.system_id else ""
            words = vehicle_words(system_id, autopilot, mav_type, armed)
            self.choice.addItem(words + flown, system_id)
        index = self.choice.findData(picked) if picked is not None else 0
        self.choice.setCurrentIndex(max(0, index))
        self.choice.blockSignals(False)
        self.choice.updateGeometry()  # its width follows the entry shown (signals were blocked)

    def _set_identity(self, v: VehicleState) -> None:
        if v.system_id:
            text = f"system {v.system_id}"
            others = max(0, len(getattr(v, "vehicles", ())) - 1)
            if others:
                text += f" (+{others} heard)"
        else:
            text = "no vehicle"
        if self.identity.text() != text:
            self.identity.setText(text)

    def set_vehicle(self, v: VehicleState, now_ns: int | None = None) -> None:
        """Show `v`; `now_ns` (monotonic) decides what is stale (default: now)."""
        import time

        now = time.monotonic_ns() if now_ns is None else now_ns
        self._set_identity(v)
        self._set_choice(v)
        attitude_fresh = v.fresh("roll", now)
        self.horizon.set_attitude(
            v.roll, v.pitch, valid=v.t_attitude_ns > 0 and (attitude_fresh or not v.t_heard)
        )
        _set_text(self.values["heading"], f"{v.heading_deg % 360:03.0f}°")
        _set_text(self.values["altitude"], f"{v.alt_m:.1f} m")
        speed = v.groundspeed if v.groundspeed else math.hypot(v.vx, v.vy)
        _set_text(self.values["speed"], f"{speed:.1f} m/s")
        _set_text(self.values["climb"], f"{signed(v.climb, 1)} m/s")
        _set_text(self.values["mode"], printable(v.mode, 40) if v.mode else "—")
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
        _set_text(self.values["gimbal"], gimbal_text(v))
        self._show_freshness(v, now)
        self._set_statustext(v.statustext)

    def _show_freshness(self, v: VehicleState, now_ns: int) -> None:
        """Grey each value whose message is older than its freshness window; say which and how
        old under the numbers. Values never heard keep "—" and are not listed."""
        stale: list[tuple[str, float]] = []
        for name, source in SOURCE_FIELD.items():
            age = v.age_s(source, now_ns)
            old = age is not None and not v.fresh(source, now_ns)
            label = self.values[name]
            if old:
                stale.append((name, age))
            if bool(label.property("stale")) != old:
                label.setProperty("stale", old)
                label.style().unpolish(label)
                label.style().polish(label)
            tip = f"{name}: {age_text(age)}" if old else ""
            if label.toolTip() != tip:
                label.setToolTip(tip)
        # Whole seconds: the line changes once a second, not every frame.
        key = tuple((name, int(age)) for name, age in stale)
        if key == self._stale_key:
            return
        self._stale_key = key
        if not stale:
            self.stale_label.set_message("")
            return
        oldest = max(age for _name, age in stale)
        names = ", ".join(name for name, _age in stale)
        self.stale_label.set_message(f"stale: {names} — {age_text(oldest)}")

    def stale_values(self) -> list[str]:
        """The names of the values shown greyed (stale) now."""
        return [name for name, label in self.values.items() if label.property("stale")]

    def _set_flag(self, name: str, text: str, level: str) -> None:
        label = self.values[name]
        _set_text(label, text)
        if label.property("level") != level:
            label.setProperty("level", level)
            label.style().unpolish(label)
            label.style().polish(label)

    def _set_statustext(self, messages: tuple) -> None:
        new = list(messages)
        if self._last_seen is not None:
            for i in range(len(new) - 1, -1, -1):
                if new[i] == self._last_seen:
                    new = new[i + 1 :]
                    break
        if new:
            self._last_seen = new[-1]
        changed = False
        held = self._text_budget.held_back()
        if held:
            self._shown.append(more_messages(held))
            changed = True
        for m in new:
            if not self._text_budget.admit():
                continue
            severity = (
                _SEVERITY[m.severity] if 0 <= m.severity < len(_SEVERITY) else str(m.severity)
            )
            self._shown.append(f"{severity}: {printable(m.text, 200)}")
            changed = True
        if not changed:
            return
        self.statustext.clear()
        for line in reversed(self._shown):
            self.statustext.addItem(line)
