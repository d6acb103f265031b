"""The devices the cockpit reads: name, class, profile in use (with a badge saying whether it is
the user's, a shipped one or the generic fallback) and state (connected/lost/stale).

Which device is which: moving an axis or pressing a button on a device flashes its row for about
a second. That is driven by the snapshot (raw axis values and held buttons), checked at most
`ACTIVITY_HZ` times a second, and only touches the table when a row starts or stops flashing —
never per input event. The tooltip of a row names the full name, the node (/dev/input/eventN),
the USB id (vendor:product) and phys.

With no device it says so in the panel (no modal dialog) and offers the demo pilot. It shows
rows it is given; it never opens devices.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QBrush, QColor, QResizeEvent
from PySide6.QtWidgets import (
    QAbstractItemView,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QPushButton,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.widgets import theme

NO_DEVICES_TEXT = (
    "No joystick, throttle or pedals found. Plug one in and press Look again, check that you "
    "may read /dev/input/event* (packaging/udev), or fly the demo pilot."
)

FLASH_S = 1.0  # how long a row stays lit after its device moved
ACTIVITY_HZ = 10.0  # how often the snapshot is compared for movement (not per event)
# An axis counts as moved when its raw value left the last reference by this share of its range
# (or its fuzz, when larger): sensor noise on a resting stick must not keep its row lit.
MOVE_SHARE = 0.02
FLASH_COLOUR = QColor(64, 196, 255, 90)
CELL_PAD = 18  # a cell's margins and padding around its text (style sheet: 4 px a side)

# Profile origin → (badge text, badge colour, what it means).
BADGES: dict[str, tuple[str, QColor, str]] = {
    "user": ("USER", QColor(90, 230, 140), "your own profile (user profile dir)"),
    "shipped": ("SHIPPED", QColor(64, 196, 255), "a profile shipped with Motion Cockpit"),
    "generic": (
        "GENERIC",
        QColor(255, 170, 0),
        "no profile matches this device: a generic one derived from its axes — calibrate it",
    ),
    "file": ("FILE", QColor(200, 160, 255), "a profile file given on the command line"),
}
GENERIC_PREFIX = "Generic: "


@dataclass(frozen=True, slots=True)
class DeviceRow:
    device_id: str
    name: str  # the full name the device reports
    kind: str  # "stick", "throttle", "pedals", ...
    profile: str
    state: str  # "connected", "lost", "stale"
    usb_id: str = ""  # vendor:product, "044f:b679"
    node: str = ""  # "/dev/input/event3", "evemu:FILE", "demo:stick"
    phys: str = ""  # "usb-0000:00:14.0-2/input0"
    origin: str = ""  # "user" | "shipped" | "generic" | "file" (engine.profile_origin)

    def profile_text(self) -> str:
        """The profile column: the generic fallback is named by its badge, not by repeating the
        device's name ("Generic: Thrustmaster …" would look like a real profile)."""
        if self.origin == "generic" or self.profile.startswith(GENERIC_PREFIX):
            return "generic"
        return self.profile or "generic"

    def badge(self) -> str:
        origin = self.origin or ("generic" if self.profile_text() == "generic" else "")
        return BADGES[origin][0] if origin in BADGES else ""

    def tooltip(self) -> str:
        origin = BADGES.get(self.origin or "")
        lines = [
            self.name,
            f"node: {self.node or '—'}",
            f"USB id: {self.usb_id or '—'}",
            f"phys: {self.phys or '—'}",
            f"class: {self.kind}",
            f"profile: {self.profile or 'generic'}"
            + (f" — {origin[0].lower()}: {origin[2]}" if origin else ""),
            f"state: {self.state}",
            "Move an axis or press a button on the device: its row flashes.",
        ]
        return "\n".join(lines)


class DevicesPanel(QWidget):
    demo_requested = Signal()
    calibrate_requested = Signal(str)  # device_id

    COLUMNS = ("Device", "Class", "Profile", "Source", "State")
    NAME, KIND, PROFILE, BADGE, STATE = range(5)

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._rows: tuple[DeviceRow, ...] = ()
        # identify: per device, the reference raw values / held buttons and when it last moved
        self._reference: dict[str, dict[int, int]] = {}
        self._buttons: dict[str, frozenset[int]] = {}
        self._moved_at: dict[str, float] = {}
        self._lit: set[str] = set()
        self._next_check = 0.0
        self.table = QTableWidget(0, len(self.COLUMNS))
        self.table.setHorizontalHeaderLabels(list(self.COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        header = self.table.horizontalHeader()
        header.setStretchLastSection(False)
        # Widths are set by _fit_columns: each column gets what its text needs, and only when
        # the panel is too narrow for all of it are the name and profile elided.
        for col in range(len(self.COLUMNS)):
            header.setSectionResizeMode(col, QHeaderView.ResizeMode.Fixed)
        self.table.setWordWrap(False)
        # Names differ at the end ("... Demo Stick" / "... Demo Pedals"): keep both ends visible.
        self.table.setTextElideMode(Qt.TextElideMode.ElideMiddle)
        self.empty_label = QLabel(NO_DEVICES_TEXT)
        self.empty_label.setWordWrap(True)
        self.empty_label.setObjectName("noDevices")
        self.demo_button = QPushButton("Fly the demo pilot")
        self.demo_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.demo_button.clicked.connect(self.demo_requested)
        self.rescan_button = QPushButton("Look again")
        self.rescan_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.rescan_button.setToolTip("Search /dev/input again for joysticks, throttles and pedals")
        self.calibrate_button = QPushButton("Calibrate…")
        self.calibrate_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.calibrate_button.setToolTip(
            "Measure the selected device's ranges and centre and assign its axes by moving them"
        )
        self.calibrate_button.clicked.connect(self._calibrate_selected)
        buttons = QHBoxLayout()
        buttons.addWidget(self.demo_button)
        buttons.addWidget(self.rescan_button)
        buttons.addStretch(1)
        buttons.addWidget(self.calibrate_button)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self.empty_label)
        layout.addWidget(self.table, 1)
        layout.addLayout(buttons)
        self._show_empty(True)

    def rows(self) -> tuple[DeviceRow, ...]:
        return self._rows

    def set_rows(self, rows: Sequence[DeviceRow]) -> None:
        """Rebuild the table only when something changed (called at 60 Hz)."""
        rows = tuple(rows)
        if rows == self._rows:
            return
        self._rows = rows
        self.table.setRowCount(len(rows))
        for r, row in enumerate(rows):
            tip = row.tooltip()
            texts = (row.name, row.kind, row.profile_text(), row.badge(), row.state)
            for c, text in enumerate(texts):
                item = self.table.item(r, c)
                if item is None:
                    item = QTableWidgetItem()
                    self.table.setItem(r, c, item)
                if item.text() != text:
                    item.setText(text)
                if item.toolTip() != tip:
                    item.setToolTip(tip)
                if c == self.NAME:
                    item.setData(Qt.ItemDataRole.UserRole, row.device_id)
                elif c == self.BADGE:
                    badge = BADGES.get(row.origin or ("generic" if text == "GENERIC" else ""))
                    colour = badge[1] if badge is not None else theme.DIM_TEXT
                    item.setForeground(QBrush(colour))
                    item.setTextAlignment(Qt.AlignmentFlag.AlignCenter)
                    font = item.font()
                    font.setBold(True)
                    item.setFont(font)
                elif c == self.STATE:
                    colour = theme.DEVICE_STATE_COLOURS.get(row.state, theme.TEXT)
                    item.setForeground(QBrush(colour))
        ids = {row.device_id for row in rows}
        for store in (self._reference, self._buttons, self._moved_at):
            for gone in set(store) - ids:
                del store[gone]
        self._lit &= ids
        for device_id in self._lit:
            self._paint_row(device_id, True)
        self._show_empty(not rows)
        self._fit_columns()

    # ------------------------------------------------------------------ identify a device
    def note_activity(
        self, axes: Mapping[str, Mapping[int, Any]], devices: Sequence[Any], now: float
    ) -> None:
        """Flash the row of a device whose raw axis values moved or whose held buttons changed.

        `axes`: the snapshot's device id → axis code → value with `.raw`; `devices`: the
        snapshot's `DeviceStatus`es (their `info.axes` give each axis's range and fuzz, their
        `buttons_down` the keys held). Called every refresh; it compares at most ACTIVITY_HZ
        times a second and repaints a row only when it starts or stops flashing."""
        if now < self._next_check:
            return
        self._next_check = now + 1.0 / ACTIVITY_HZ
        infos = {d.device_id: d.info for d in devices}
        for device_id, per_axis in axes.items():
            reference = self._reference.setdefault(device_id, {})
            info = infos.get(device_id)
            moved = False
            for code, value in per_axis.items():
                raw = int(value.raw)
                ref = reference.get(code)
                if ref is None:
                    reference[code] = raw  # first sight: where it rests is not a movement
                    continue
                axis = info.axes.get(code) if info is not None else None
                span = (axis.max - axis.min) if axis is not None else 0
                fuzz = axis.fuzz if axis is not None else 0
                if abs(raw - ref) >= max(MOVE_SHARE * span, fuzz, 1):
                    reference[code] = raw
                    moved = True
            if moved:
                self._moved_at[device_id] = now
        for d in devices:
            held = frozenset(getattr(d, "buttons_down", frozenset()))
            before = self._buttons.get(d.device_id)
            self._buttons[d.device_id] = held
            if before is not None and held != before:
                self._moved_at[d.device_id] = now
        lit = {d for d, t in self._moved_at.items() if now - t < FLASH_S}
        for device_id in lit ^ self._lit:
            self._paint_row(device_id, device_id in lit)
        self._lit = lit

    def flashing(self) -> frozenset[str]:
        """Device ids whose rows are lit now."""
        return frozenset(self._lit)

    def _paint_row(self, device_id: str, lit: bool) -> None:
        for r, row in enumerate(self._rows):
            if row.device_id != device_id:
                continue
            brush = QBrush(FLASH_COLOUR) if lit else QBrush()
            for c in range(self.table.columnCount()):
                item = self.table.item(r, c)
                if item is not None:
                    item.setBackground(brush)

    # ------------------------------------------------------------------ column widths
    def resizeEvent(self, event: QResizeEvent) -> None:
        super().resizeEvent(event)
        self._fit_columns()

    def needed_width(self, column: int) -> int:
        """Pixels the widest text of `column` (and its header) needs, unelided."""
        metrics = self.table.fontMetrics()
        header = self.table.horizontalHeader()
        widest = 0
        for r in range(self.table.rowCount()):
            item = self.table.item(r, column)
            if item is not None:
                widest = max(widest, metrics.horizontalAdvance(item.text()))
        return max(widest + CELL_PAD, header.sectionSizeFromContents(column).width())

    def _fit_columns(self) -> None:
        """Full names first: when the panel is too narrow for every column, the class and then
        the profile name give way (both stay in the row's tooltip; the badge still tells the
        profile's origin), and only a panel too narrow for name + badge + state elides names.
        A profile name is shown whole or not at all ("Motion… Stick" beside the device's full
        name said nothing), and the columns always fill the table: the name takes the rest."""
        available = self.table.viewport().width()
        if available <= 0:
            return
        need = [self.needed_width(c) for c in range(len(self.COLUMNS))]
        fixed = need[self.NAME] + need[self.BADGE] + need[self.STATE]
        widths = list(need)
        if fixed + need[self.KIND] + need[self.PROFILE] <= available:
            shown = set(range(len(self.COLUMNS)))
        elif fixed + need[self.PROFILE] <= available:
            shown = {self.NAME, self.PROFILE, self.BADGE, self.STATE}
        else:
            shown = {self.NAME, self.BADGE, self.STATE}
        for c in set(range(len(self.COLUMNS))) - shown:
            widths[c] = 0
        spare = available - sum(widths)
        if spare >= 0:
            widths[self.NAME] += spare
        else:
            widths[self.NAME] = max(40, need[self.NAME] + spare)  # really too narrow
        # With the profile's name hidden, its badge column is "the profile".
        badge_title = self.COLUMNS[self.BADGE] if self.PROFILE in shown else "Profile"
        title_item = self.table.horizontalHeaderItem(self.BADGE)
        if title_item is not None and title_item.text() != badge_title:
            title_item.setText(badge_title)
        header = self.table.horizontalHeader()
        for c, w in enumerate(widths):
            hidden = c not in shown
            if self.table.isColumnHidden(c) != hidden:
                self.table.setColumnHidden(c, hidden)
            if not hidden and header.sectionSize(c) != w:
                header.resizeSection(c, w)

    def name_elided(self, row: int) -> bool:
        """True when row `row`'s name does not fit its column (it is shown elided)."""
        item = self.table.item(row, self.NAME)
        if item is None:
            return False
        needed = self.table.fontMetrics().horizontalAdvance(item.text()) + CELL_PAD
        return needed > self.table.columnWidth(self.NAME)

    # ------------------------------------------------------------------ selection
    def selected_device(self) -> str | None:
        items = self.table.selectedItems()
        if items:
            item = self.table.item(items[0].row(), 0)
            return str(item.data(Qt.ItemDataRole.UserRole))
        return self._rows[0].device_id if self._rows else None

    def _calibrate_selected(self) -> None:
        device_id = self.selected_device()
        if device_id is not None:
            self.calibrate_requested.emit(device_id)

    def set_empty_text(self, text: str) -> None:
        """Why no device is listed (e.g. the discovery's explanation), shown when empty."""
        text = text or NO_DEVICES_TEXT
        if self.empty_label.text() != text:
            self.empty_label.setText(text)

    def _show_empty(self, empty: bool) -> None:
        self.empty_label.setVisible(empty)
        self.calibrate_button.setEnabled(not empty)
