"""The Mapping tab (issue 22 item 6): every axis, hat and button of every attached device, live,
with what it does (its role, or its action in each layer) and the MANUAL_CONTROL bit it fills;
press a button or move an axis and its row is selected (the devices panel's identify rule, per
control); choose a role or an action (with its mode name, servo channel and pulse, or aux role
and values), Apply puts it into the running pipeline at once, the way a tuning change goes, and
Save profile writes the device's user profile through the profile store.

The rules are the core's (`app.core.processing.mapping`, `live_edit`): while the vehicle's
heartbeat says armed (a stale "armed" counts) every change is refused with the reason; the
e-stop and the layer buttons are shown fixed and not offered; two controls claiming one role
are both marked and a line says which (on one device the profile cannot hold it: not applied,
and Save refuses with the parser's `FILE: FIELD: problem` lines, the old file untouched).

Refreshed from the window's snapshot only while the tab is shown: held buttons every refresh
(a short press is not missed), the table's values at LIVE_HZ, `setText` only on change.
"""

from __future__ import annotations

import time
from typing import Any

from PySide6.QtCore import QStringListModel, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QFont, QResizeEvent
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QCompleter,
    QGridLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QLineEdit,
    QPushButton,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QVBoxLayout,
    QWidget,
)

from app.core.processing import mapping
from app.core.processing.live_edit import NONE, STRUCTURAL, armed_refusal
from app.core.processing.mapping import (
    ACTION_CHOICES,
    HAT,
    NO_ACTION,
    ROLE_CHOICES,
    ActivityWatch,
    Control,
    Edit,
    MappingEdits,
)
from app.core.processing.profiles import ButtonConfig, Profile, ProfileError
from app.core.processing.profiles.codes import HAT_CODES
from app.core.types import AUX_ROLES, REPEATABLE_ACTIONS, ROLE_UNUSED
from app.widgets.devices_panel import MOVE_SHARE
from app.widgets.value_label import MessageLabel, signed

LIVE_HZ = 15.0
COLUMNS = ("Control", "Live", "Does", "Layer 2", "Layer 3", "Bit")
CONTROL, LIVE, DOES, LAYER2, LAYER3, BIT = range(len(COLUMNS))
CONFLICT_LINES = 2  # conflicts listed under the table; the rest in its tooltip
PRESSED_COLOUR = QColor(64, 196, 255, 110)
CONFLICT_COLOURS = {True: QColor(255, 80, 80, 120), False: QColor(255, 170, 0, 100)}
MESSAGE_LINES = 2
KEEP = "(as now)"  # the choice that keeps a button driving a role with another
NEEDS = {
    "mode": "the flight mode's name",
    "servo": "the servo output and its pulse",
    "aux_toggle": "the aux role and its 2-3 values",
}
TIPS = {
    "follow": "Press a button or move an axis on a device: its row is selected here.",
    "choice": "What the selected control does: a role for an axis, an action for a button.",
    "layer": "Which map of the button you change: the base one or one of its layers.",
    "apply": (
        "Put the choice into the running pipeline now (refused while the vehicle is armed). "
        "Save profile keeps it."
    ),
    "save": (
        "Write the changed devices' profiles into your user profile dir (one file per device; "
        "a file that does not load is never overwritten)."
    ),
    "revert": "Drop the choices not applied (a conflict on one device) for the selected device.",
}


def _item(table: QTableWidget, row: int, column: int) -> QTableWidgetItem:
    item = table.item(row, column)
    if item is None:
        item = QTableWidgetItem()
        table.setItem(row, column, item)
    return item


def _set(item: QTableWidgetItem, text: str, tip: str | None = None) -> None:
    if item.text() != text:
        item.setText(text)
    if tip is not None and item.toolTip() != tip:
        item.setToolTip(tip)


class MappingPage(QWidget):
    profile_applied = Signal(str, object)  # device id, Profile now running
    profile_saved = Signal(object)  # Path

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._core: Any | None = None
        self._armed = False
        self._edits = MappingEdits()
        self._unsaved: set[str] = set()
        self._watch = ActivityWatch(MOVE_SHARE)
        self._controls: list[Control | None] = []  # per row; None: a device's heading row
        self._row_of: dict[tuple[str, int, bool], int] = {}
        self._profiles: dict[str, Profile] = {}  # device id -> the profile shown (with edits)
        self._infos: dict[str, Any] = {}
        self._names: dict[str, str] = {}
        self._table_key: tuple = ()
        self._lit: dict[int, bool] = {}  # row -> its Live cell is lit (pressed)
        self._next_live = 0.0
        self._loading = False
        self.conflicts: list[mapping.Conflict] = []

        self.follow = QCheckBox("Select what I press or move")
        self.follow.setChecked(True)
        self.follow.setToolTip(TIPS["follow"])
        self.table = QTableWidget(0, len(COLUMNS))
        self.table.setObjectName("mappingTable")
        self.table.setHorizontalHeaderLabels(list(COLUMNS))
        self.table.verticalHeader().setVisible(False)
        self.table.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        self.table.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.table.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.table.setWordWrap(False)
        self.table.setMinimumHeight(120)
        header = self.table.horizontalHeader()
        # Widths are set when the rows are built (never per value: with ResizeToContents every
        # Live value's setText measured every row again, about 1 ms a change).
        for column in range(len(COLUMNS)):
            mode = QHeaderView.ResizeMode.Fixed
            if column == DOES:
                mode = QHeaderView.ResizeMode.Stretch
            header.setSectionResizeMode(column, mode)
        self.table.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.table.setTextElideMode(Qt.TextElideMode.ElideRight)
        self.table.itemSelectionChanged.connect(self._row_chosen)

        self.selected_label = QLabel("Press a button or move an axis, or pick a row.")
        self.selected_label.setObjectName("mappingSelected")
        self.selected_label.setWordWrap(True)
        self.layer_box = QComboBox()
        self.layer_box.setToolTip(TIPS["layer"])
        self.layer_box.currentIndexChanged.connect(self._layer_chosen)
        self.choice = QComboBox()
        self.choice.setObjectName("mappingChoice")
        self.choice.setToolTip(TIPS["choice"])
        self.choice.currentIndexChanged.connect(self._show_params)
        self.mode_name = QLineEdit()
        self.mode_name.setPlaceholderText("LOITER")
        self.mode_name.setToolTip("The flight mode's name, as the autopilot names it")
        self._mode_names = QStringListModel(self)
        completer = QCompleter(self._mode_names, self)
        completer.setCaseSensitivity(Qt.CaseSensitivity.CaseInsensitive)
        self.mode_name.setCompleter(completer)
        self.servo_channel = QSpinBox()
        self.servo_channel.setRange(1, 16)
        self.servo_channel.setPrefix("output ")
        self.servo_pwm = QSpinBox()
        self.servo_pwm.setRange(800, 2200)
        self.servo_pwm.setSingleStep(50)
        self.servo_pwm.setValue(1500)
        self.servo_pwm.setSuffix(" µs")
        self.aux_role = QComboBox()
        for role in AUX_ROLES:
            self.aux_role.addItem(role, role)
        self.aux_values = QLineEdit("-1 1")
        self.aux_values.setToolTip("2 or 3 values in -1..1 the button steps through")
        self.params = QWidget()
        params = QHBoxLayout(self.params)
        params.setContentsMargins(0, 0, 0, 0)
        for widget in (
            self.mode_name,
            self.servo_channel,
            self.servo_pwm,
            self.aux_role,
            self.aux_values,
        ):
            params.addWidget(widget)
        self.apply_button = QPushButton("Apply")
        self.apply_button.setObjectName("mappingApply")
        self.apply_button.setToolTip(TIPS["apply"])
        self.apply_button.clicked.connect(self.apply)
        self.save_button = QPushButton("Save profile")
        self.save_button.setObjectName("mappingSave")
        self.save_button.setToolTip(TIPS["save"])
        self.save_button.clicked.connect(self.save)
        self.revert_button = QPushButton("Revert")
        self.revert_button.setToolTip(TIPS["revert"])
        self.revert_button.clicked.connect(self.revert)
        # Two lines kept for it (the rest in its tooltip): at 1024x600 the table needs the room.
        self.conflict_label = MessageLabel(2)
        self.conflict_label.setObjectName("mappingConflicts")
        self.message = MessageLabel(MESSAGE_LINES)
        self.message.setObjectName("mappingMessage")

        editor = QGridLayout()
        editor.setContentsMargins(0, 0, 0, 0)
        editor.addWidget(self.selected_label, 0, 0, 1, 5)
        editor.addWidget(QLabel("Map"), 1, 0)
        editor.addWidget(self.layer_box, 1, 1)
        editor.addWidget(QLabel("Does"), 1, 2)
        editor.addWidget(self.choice, 1, 3)
        editor.addWidget(self.apply_button, 1, 4)
        editor.addWidget(self.params, 2, 0, 1, 5)
        editor.setColumnStretch(3, 1)
        bottom = QHBoxLayout()
        bottom.addStretch(1)
        bottom.addWidget(self.revert_button)
        bottom.addWidget(self.save_button)
        layout = QVBoxLayout(self)
        layout.addWidget(self.follow)
        layout.addWidget(self.table, 1)
        layout.addWidget(self.conflict_label)
        layout.addLayout(editor)
        layout.addLayout(bottom)
        layout.addWidget(self.message)
        self._show_editor(None)

    # ------------------------------------------------------------------ data in
    def set_core(self, core: Any | None) -> None:
        """A new core (or none): nothing chosen is carried over."""
        self._core = core
        self._edits.clear()
        self._unsaved.clear()
        self._watch.reset()
        self._table_key = ()
        self._profiles.clear()
        self._controls = []
        self._row_of = {}
        self.table.setRowCount(0)
        self._show_editor(None)

    def set_mode_names(self, names: list[str]) -> None:
        """The vehicle's flight-mode names (the link's tables), offered while typing one."""
        if self._mode_names.stringList() != list(names):
            self._mode_names.setStringList(list(names))

    def set_armed(self, armed: bool) -> None:
        self._armed = armed

    def refresh(self, core: Any | None, snap: Any) -> None:
        """From the window's refresh (60 Hz): only while the tab is shown."""
        if core is not self._core:
            self.set_core(core)
        self.set_armed(bool(snap.vehicle.armed))
        if core is None or not self.isVisible():
            return
        self._infos = {d.device_id: d.info for d in snap.devices}
        self._names = {d.device_id: d.info.identity.name for d in snap.devices}
        held = {d.device_id: frozenset(d.buttons_down) for d in snap.devices}
        now = time.monotonic()
        live = now >= self._next_live
        if live:
            self._next_live = now + 1.0 / LIVE_HZ
            self._rebuild_if_changed(snap)
        touched = self._watch.update(snap.axes if live else {}, self._infos, held)
        if touched is not None and self.follow.isChecked():
            self._select_touched(touched, snap)
        if live:
            self._show_live(snap, held)

    def _devices(self, snap: Any) -> list[str]:
        """The devices attached now (a lost one is not listed: nothing of it is live)."""
        core = self._core
        return [
            d.device_id
            for d in snap.devices
            if d.state != "lost" and core.pipeline.profile(d.device_id) is not None
        ]

    def _rebuild_if_changed(self, snap: Any) -> None:
        core = self._core
        ids = self._devices(snap)
        running = {d: core.pipeline.profile(d) for d in ids}
        layout = core.pipeline.mask_layout()
        in_use = core.pipeline.role_sources()
        key = (
            tuple((d, id(running[d]), tuple(self._edits.of(d))) for d in ids),
            tuple(layout.items()),
            tuple(sorted(in_use.items())),
        )
        if key == self._table_key:
            return
        self._table_key = key
        self._profiles = {d: self._edits.candidate(d, running[d]) for d in ids}
        self._build_table(ids, layout, in_use)

    def _build_table(self, ids: list[str], layout: dict, in_use: dict) -> None:
        selected = self.selected()
        rows: list[Control | None] = []
        for device_id in ids:
            rows.append(None)
            rows += mapping.controls_of(
                device_id, self._infos[device_id], self._profiles[device_id]
            )
        bits = {(dev, name): bit for bit, (dev, name) in layout.items()}
        claims = {d: mapping.claims_of(d, self._infos[d], self._profiles[d]) for d in ids}
        self.conflicts = mapping.find_conflicts(claims, self._names, in_use)
        marked: dict[tuple[str, int, bool], mapping.Conflict] = {}
        for conflict in self.conflicts:
            for claim in conflict.claims:
                marked[(claim.device_id, claim.code, claim.is_button)] = conflict
        self._loading = True
        self.table.clearSpans()
        self._controls = rows
        self._row_of = {c.key: r for r, c in enumerate(rows) if c is not None}
        self._lit = {}
        for row in range(len(rows)):
            item = self.table.item(row, LIVE)
            if item is not None:
                item.setBackground(QBrush())
        self.table.setRowCount(len(rows))
        has_layers = [False, False]
        device_index = -1
        for row, control in enumerate(rows):
            if control is None:
                device_index += 1
                self._heading_row(row, ids[device_index])
                continue
            profile = self._profiles[control.device_id]
            kind = "hat axis" if control.kind == HAT else control.kind
            _set(_item(self.table, row, CONTROL), control.name, f"{control.name} ({kind})")
            binding = mapping.binding_of(profile, control, 0)
            text = binding.text + (" (fixed)" if binding.fixed else "")
            conflict = marked.get(control.key)
            tip = binding.fixed or (conflict.text if conflict is not None else "")
            does = _item(self.table, row, DOES)
            _set(does, ("⚠ " if conflict is not None else "") + text, tip)
            colour = CONFLICT_COLOURS[conflict.same_device] if conflict is not None else None
            does.setBackground(QBrush(colour) if colour is not None else QBrush())
            for i, column in enumerate((LAYER2, LAYER3)):
                cell = _item(self.table, row, column)
                if control.is_button and i < len(profile.layers):
                    has_layers[i] = True
                    layer = mapping.binding_of(profile, control, i + 1)
                    _set(cell, f"{profile.layers[i].name}: {layer.text}")
                else:
                    _set(cell, "")
            bit = bits.get((control.device_id, control.name)) if control.is_button else None
            _set(
                _item(self.table, row, BIT),
                "" if bit is None else str(bit),
                ""
                if bit is None
                else f"MANUAL_CONTROL bit {bit} ({'buttons2' if bit >= 16 else 'buttons'})",
            )
        self.table.setColumnHidden(LAYER2, not has_layers[0])
        self.table.setColumnHidden(LAYER3, not has_layers[1])
        self._fit_columns(rows)
        self._loading = False
        self._show_conflicts()
        if selected is not None and selected.key in self._row_of:
            self.select(*selected.key, scroll=False)
        else:
            self._show_editor(self.selected())

    def _fit_columns(self, rows: list[Control | None]) -> None:
        """Each fixed column as wide as its widest text (the Live column as its widest value
        can be), measured once per rebuild; the Does column takes the rest."""
        metrics = self.table.fontMetrics()
        pad = 18
        header = self.table.horizontalHeader()
        widest = {CONTROL: 0, LAYER2: 0, LAYER3: 0, BIT: 0}
        for row, control in enumerate(rows):
            if control is None:
                continue
            for column in widest:
                item = self.table.item(row, column)
                if item is not None and item.text():
                    widest[column] = max(widest[column], metrics.horizontalAdvance(item.text()))
        widest[LIVE] = metrics.horizontalAdvance("-32768  +1.00")
        for column, width in widest.items():
            need = max(width + pad, header.sectionSizeFromContents(column).width())
            if header.sectionSize(column) != need:
                header.resizeSection(column, need)

    def _heading_row(self, row: int, device_id: str) -> None:
        """A device's name across the row, above its controls (not selectable)."""
        name = self._names.get(device_id, device_id)
        info = self._infos.get(device_id)
        item = _item(self.table, row, CONTROL)
        _set(item, name, f"{name}\n{info.path} · USB {info.identity.usb_id}" if info else name)
        font = QFont(item.font())
        font.setBold(True)
        item.setFont(font)
        item.setFlags(Qt.ItemFlag.ItemIsEnabled)
        for column in range(1, len(COLUMNS)):
            cell = _item(self.table, row, column)
            cell.setFlags(Qt.ItemFlag.ItemIsEnabled)
            _set(cell, "")
        self.table.setSpan(row, CONTROL, 1, len(COLUMNS))

    def _show_conflicts(self) -> None:
        """The roles claimed twice on one line, then the line saying which for the selected
        control's conflict (else the first one's); every line in the tooltip."""
        lines = [c.text for c in self.conflicts]
        if not lines:
            self.conflict_label.setVisible(False)
            return
        selected = self.selected()
        chosen = next(
            (
                c
                for c in self.conflicts
                if selected is not None
                and any((k.device_id, k.code, k.is_button) == selected.key for k in c.claims)
            ),
            self.conflicts[0],
        )
        roles = ", ".join(c.role for c in self.conflicts)
        text = f"⚠ Claimed twice: {roles}. {chosen.text}"
        width = self.conflict_label.width()
        if width > 50:  # what its two lines hold (a word-wrap's slack kept), the rest elided
            metrics = self.conflict_label.fontMetrics()
            text = metrics.elidedText(text, Qt.TextElideMode.ElideRight, int(width * 1.8))
        if self.conflict_label.text() != text:
            self.conflict_label.setText(text)
        self.conflict_label.setToolTip("\n".join(lines))
        self.conflict_label.setVisible(True)

    def resizeEvent(self, event: QResizeEvent) -> None:
        super().resizeEvent(event)
        self._show_conflicts()

    def conflict_lines(self) -> list[str]:
        return [c.text for c in self.conflicts]

    def _show_live(self, snap: Any, held: dict[str, frozenset[int]]) -> None:
        """The Live column of the rows on screen only (a scrolled-to row is filled at the next
        update, 1/15 s later): the refresh holds the GIL the input thread needs."""
        raws: dict[str, dict[int, int]] = {}
        first = max(0, self.table.rowAt(0))
        last = self.table.rowAt(self.table.viewport().height() - 1)
        last = len(self._controls) - 1 if last < 0 else last
        for row in range(first, min(last, len(self._controls) - 1) + 1):
            control = self._controls[row]
            if control is None:
                continue
            per_axis = snap.axes.get(control.device_id)
            item = _item(self.table, row, LIVE)
            pressed = False
            if not control.is_button:
                value = per_axis.get(control.code) if per_axis is not None else None
                text = "—" if value is None else f"{value.raw}  {signed(value.final)}"
            elif per_axis is None:
                text = "—"
            elif control.code >= 0x1000:
                pressed = self._virtual_down(control, per_axis, raws)
                text = "pressed" if pressed else "·"
            else:
                pressed = control.code in held.get(control.device_id, frozenset())
                text = "pressed" if pressed else "·"
            _set(item, text)
            if self._lit.get(row, False) != pressed:
                self._lit[row] = pressed
                item.setBackground(QBrush(PRESSED_COLOUR) if pressed else QBrush())

    def _virtual_down(self, control: Control, per_axis: dict, raws: dict) -> bool:
        """A hat direction or a detent: down as the pipeline decides it from its axis."""
        profile = self._profiles[control.device_id]
        for detent in profile.detents:
            if detent.code == control.code:
                value = per_axis.get(detent.axis)
                if value is None:
                    return False
                if detent.above is not None:
                    return value.final > detent.above
                return detent.below is not None and value.final < detent.below
        raw = raws.get(control.device_id)
        if raw is None:
            raw = raws[control.device_id] = {c: v.raw for c, v in per_axis.items()}
        down = mapping.hat_directions_down(
            self._infos[control.device_id], raw, mapping.eight_way_hats(profile)
        )
        return control.code in down

    # ------------------------------------------------------------------ selection
    def row_texts(self, row: int) -> list[str]:
        return [_item(self.table, row, c).text() for c in range(len(COLUMNS))]

    def row_of(self, device_id: str, code: int, is_button: bool) -> int | None:
        return self._row_of.get((device_id, code, is_button))

    def selected(self) -> Control | None:
        rows = self.table.selectionModel().selectedRows() if self.table.selectionModel() else []
        if not rows:
            return None
        row = rows[0].row()
        return self._controls[row] if 0 <= row < len(self._controls) else None

    def controls(self) -> list[Control]:
        """The controls listed, in table order (without the devices' heading rows)."""
        return [c for c in self._controls if c is not None]

    def select(self, device_id: str, code: int, is_button: bool, *, scroll: bool = True) -> bool:
        row = self._row_of.get((device_id, code, is_button))
        if row is None:
            return False
        if self.table.currentRow() != row or self.selected() is None:
            self.table.selectRow(row)
        else:
            self._show_editor(self._controls[row])
        if scroll:
            self.table.scrollToItem(_item(self.table, row, CONTROL))
        return True

    def _select_touched(self, touched: tuple[str, int, bool], snap: Any) -> None:
        device_id, code, is_button = touched
        if not is_button and code in HAT_CODES:
            per_axis = snap.axes.get(device_id, {})
            info = self._infos.get(device_id)
            profile = self._profiles.get(device_id)
            if info is not None and profile is not None:
                raw = {c: v.raw for c, v in per_axis.items()}
                down = mapping.hat_directions_down(info, raw, mapping.eight_way_hats(profile))
                hat = (code - 0x10) // 2
                for direction in sorted(down):
                    if (direction - 0x1000) // 8 == hat and self.select(device_id, direction, True):
                        return
        self.select(device_id, code, is_button)

    def _row_chosen(self) -> None:
        if not self._loading:
            self._show_editor(self.selected())
            self._show_conflicts()

    # ------------------------------------------------------------------ the editor
    def _show_editor(self, control: Control | None) -> None:
        self._loading = True
        self.layer_box.clear()
        self.choice.clear()
        profile = self._profiles.get(control.device_id) if control is not None else None
        if control is None or profile is None:
            self.selected_label.setText("Press a button or move an axis, or pick a row.")
            for widget in (self.layer_box, self.choice, self.apply_button):
                widget.setEnabled(False)
            self._loading = False
            self._show_params()
            return
        name = self._names.get(control.device_id, control.device_id)
        if control.is_button:
            for i, layer in enumerate(mapping.layer_names(profile)):
                self.layer_box.addItem(layer, i)
            for action in ACTION_CHOICES:
                self.choice.addItem(action, action)
        else:
            self.layer_box.addItem("base", 0)
            for role in ROLE_CHOICES:
                self.choice.addItem(role, role)
        self.layer_box.setEnabled(control.is_button and self.layer_box.count() > 1)
        self._loading = False
        self._fill_choice(control, profile)
        binding = mapping.binding_of(profile, control, 0)
        fixed = f" — fixed: {binding.fixed}" if binding.fixed else ""
        self.selected_label.setText(f"{name} · {control.name}: {binding.text}{fixed}")
        self.selected_label.setToolTip(binding.fixed)
        self.choice.setEnabled(not binding.fixed)
        self.apply_button.setEnabled(not binding.fixed)

    def _layer(self) -> int:
        data = self.layer_box.currentData()
        return int(data) if data is not None else 0

    def _layer_chosen(self) -> None:
        control = self.selected()
        if self._loading or control is None:
            return
        profile = self._profiles.get(control.device_id)
        if profile is not None:
            self._fill_choice(control, profile)

    def _fill_choice(self, control: Control, profile: Profile) -> None:
        """The form shows what the control does now in the chosen map."""
        self._loading = True
        keep = self.choice.findData(KEEP)
        if keep >= 0:
            self.choice.removeItem(keep)
        if control.is_button:
            layer = self._layer()
            buttons = profile.buttons if layer == 0 else profile.layers[layer - 1].buttons
            binding = buttons.get(control.code)
            current = binding.action if binding is not None else NO_ACTION
            driven = mapping.binding_of(profile, control, layer)
            if binding is None and driven.role:
                # It drives a role with another button (button_axes): that is kept unless an
                # action (or none) is chosen for it.
                self.choice.insertItem(0, f"as now: {driven.text}", KEEP)
                current = KEEP
            if binding is not None:
                if binding.mode:
                    self.mode_name.setText(binding.mode)
                if binding.channel is not None and binding.pwm is not None:
                    self.servo_channel.setValue(binding.channel)
                    self.servo_pwm.setValue(binding.pwm)
                if binding.aux is not None:
                    self.aux_role.setCurrentIndex(max(0, self.aux_role.findData(binding.aux)))
                    self.aux_values.setText(" ".join(f"{v:g}" for v in binding.values))
        else:
            cfg = profile.axes.get(control.code)
            role = cfg.role if cfg is not None else ROLE_UNUSED
            current = mapping.NO_ROLE if role == ROLE_UNUSED else role
        self.choice.setCurrentIndex(max(0, self.choice.findData(current)))
        self._loading = False
        self._show_params()

    def _show_params(self, *_: object) -> None:
        action = str(self.choice.currentData() or "")
        self.mode_name.setVisible(action == "mode")
        self.servo_channel.setVisible(action == "servo")
        self.servo_pwm.setVisible(action == "servo")
        self.aux_role.setVisible(action == "aux_toggle")
        self.aux_values.setVisible(action == "aux_toggle")
        self.params.setVisible(action in NEEDS)

    def choose(self, choice: str) -> bool:
        """Pick `choice` (a role or an action) in the list; False when it is not offered."""
        index = self.choice.findData(choice)
        if index < 0 or not self.choice.isEnabled():
            return False
        self.choice.setCurrentIndex(index)
        return True

    def _binding_from_form(self, old: ButtonConfig | None) -> ButtonConfig | None:
        """The chosen action as a binding (ValueError for unreadable aux values); its trigger
        is kept where the new action allows it."""
        action = str(self.choice.currentData() or NO_ACTION)
        if action == NO_ACTION:
            return None
        on, hold_s, repeat_s = "press", 0.0, 0.0
        keeps = old is not None and (old.on != "repeat" or action in REPEATABLE_ACTIONS)
        if old is not None and keeps and action != "estop":
            on, hold_s, repeat_s = old.on, old.hold_s, old.repeat_s
        values: tuple[float, ...] = ()
        if action == "aux_toggle":
            try:
                values = tuple(float(v) for v in self.aux_values.text().replace(",", " ").split())
            except ValueError:
                raise ValueError(
                    f"aux values {self.aux_values.text()!r}: give 2 or 3 numbers in -1..1"
                ) from None
        return ButtonConfig(
            action=action,
            mode=self.mode_name.text().strip() if action == "mode" else None,
            on=on,
            hold_s=hold_s,
            repeat_s=repeat_s,
            channel=self.servo_channel.value() if action == "servo" else None,
            pwm=self.servo_pwm.value() if action == "servo" else None,
            aux=str(self.aux_role.currentData()) if action == "aux_toggle" else None,
            values=values,
        )

    # ------------------------------------------------------------------ apply, save, revert
    def set_message(self, text: str) -> None:
        self.message.set_message(text)

    def _where(self, profile: Profile) -> str:
        store = getattr(self._core, "profiles", None)
        return str(store.user_path_for(profile)) if store is not None else profile.name

    def apply(self) -> None:
        """The choice into the running pipeline now (refused while armed, with the reason)."""
        control = self.selected()
        core = self._core
        if control is None or core is None:
            self.set_message("Select a control first: press it, move it, or pick its row.")
            return
        device_id = control.device_id
        running = core.pipeline.profile(device_id)
        if running is None:
            self.set_message(f"{self._names.get(device_id, device_id)} is not attached now.")
            return
        shown = self._edits.candidate(device_id, running)
        fixed = mapping.binding_of(shown, control, 0).fixed
        if fixed:
            self.set_message(f"{control.name}: {fixed}.")
            return
        layer = self._layer() if control.is_button else 0
        if self.choice.currentData() == KEEP:
            self.set_message("No change: the control already does that.")
            return
        try:
            if control.is_button:
                buttons = shown.buttons if layer == 0 else shown.layers[layer - 1].buttons
                edit = Edit(
                    control.code,
                    True,
                    layer=layer,
                    binding=self._binding_from_form(buttons.get(control.code)),
                )
            else:
                edit = Edit(control.code, False, role=str(self.choice.currentData()))
        except ValueError as exc:
            self.set_message(str(exc))
            return
        candidate = mapping.apply_edits(shown, [edit])
        change = mapping.change_words(running, candidate)
        if self._armed_now() and change.kind == STRUCTURAL:
            self.set_message(armed_refusal(change))
            return
        problems = mapping.validate(candidate, self._where(candidate))
        if problems:
            own = mapping.claims_of(device_id, self._infos[device_id], candidate)
            on_one = [
                c
                for c in mapping.find_conflicts({device_id: own}, self._names, {})
                if c.same_device
            ]
            if not on_one:
                self.set_message("Not applied: " + "\n".join(problems))
                return
            self._edits.add(device_id, edit)
            self._table_key = ()
            self.set_message("Not applied (a conflict, below): " + "\n".join(problems))
            self._rebuild_now()
            return
        self._edits.clear(device_id)
        if change.kind == NONE:
            self._table_key = ()
            self._rebuild_now()
            self.set_message("No change: the control already does that.")
            return
        core.apply_profile(device_id, candidate)
        self._unsaved.add(device_id)
        self.profile_applied.emit(device_id, candidate)
        self.set_message(f"Applied: {change.words}. Save profile keeps it.")
        self._rebuild_now()

    def _armed_now(self) -> bool:
        """Armed as the last refresh saw it, or as the core's vehicle says at this click (the
        vehicle may have armed since the last refresh)."""
        snapshot = getattr(self._core, "snapshot", None)
        live = bool(snapshot().vehicle.armed) if callable(snapshot) else False
        return self._armed or live

    def _rebuild_now(self) -> None:
        self._table_key = ()
        self._next_live = 0.0

    def revert(self) -> None:
        control = self.selected()
        devices = [control.device_id] if control is not None else self._edits.devices()
        for device_id in devices:
            self._edits.clear(device_id)
        self._rebuild_now()
        self.set_message("Reverted: the running profile is shown." if devices else "")

    def save(self) -> None:
        """Write each changed device's profile (the selected device's when none changed)."""
        core = self._core
        store = getattr(core, "profiles", None)
        if core is None or store is None:
            return
        control = self.selected()
        devices = sorted(self._unsaved | set(self._edits.devices()))
        if not devices and control is not None:
            devices = [control.device_id]
        if not devices:
            self.set_message("Select a control of the device to save.")
            return
        lines = []
        for device_id in devices:
            running = core.pipeline.profile(device_id)
            if running is None:
                continue
            profile = self._edits.candidate(device_id, running)
            try:
                path = store.save_user_profile(profile)
            except ProfileError as exc:
                lines += ["Not saved:", *exc.problems]
                continue
            self._unsaved.discard(device_id)
            lines.append(f"saved {path}")
            self.profile_saved.emit(path)
        self.set_message("\n".join(lines))
