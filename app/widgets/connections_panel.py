"""Where the commands go: MAVLink connection string, output protocol, send policy, MAVLink 2
signing key, flight mode at connect, and where the motion platform's cues go (output spec and
config file). Also the live flight-mode control: the names come from the link package's tables
for the vehicle's autopilot (`set_mode_names`); "Set mode" emits `mode_requested` and the
window shows the vehicle's answer (`set_mode_status`).

Edits a copy of `GuiSettings` and emits it on Apply (the button, or Enter in any text field);
the main window saves it (app/settings.py) and reconnects, or refuses it (while the vehicle is
armed, a bad URL) and puts the running connection back in the field (`show_running`). Apply and
its answer sit at the top, in a message area of fixed height: the error is seen without
scrolling and never moves the form. An empty connection string means the built-in simulated
vehicle; an empty motion output means no platform. Values are checked with
`GuiSettings.problems()` before Apply is emitted. This panel never opens a connection, a port
or a file itself (the Browse dialog only picks a name).
"""

from __future__ import annotations

from dataclasses import replace

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFileDialog,
    QFormLayout,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app.core.link import MANUAL_THROTTLE
from app.core.motion.sinks import SPEC_HELP
from app.settings import PROTOCOLS, SEND_MODES, GuiSettings
from app.widgets.value_label import MessageLabel

STATUS_LINES = 3

CONNECTION_HINT = (
    "Empty = built-in simulated vehicle. PX4 / ArduPilot SITL: udpin:127.0.0.1:14550, "
    "tcp:127.0.0.1:5760; serial: /dev/ttyACM0,57600"
)
MOTION_OUT_HINT = f"Empty = no motion platform. Otherwise {SPEC_HELP}."
SIGNING_HINT = (
    "MAVLink 2 signing key: a file with 32 raw bytes or a passphrase (MAVProxy's "
    "`signing setup`). Empty = unsigned. The built-in vehicle does not sign."
)
CONNECT_MODE_HINT = (
    "Flight mode asked for once the vehicle is known. Empty = leave the vehicle's mode "
    "(the demo pilot then asks for manual-throttle: PX4 STABILIZED / ArduPilot STABILIZE)."
)
AUTO_RATE_TEXT = "auto"  # rate cap None: 250 Hz on a network link, the radio budget on serial
MOTION_CONFIG_HINT = (
    "Motion cueing / platform configuration (JSON, see docs/motion-output.md). "
    "Empty = the shipped default rig (symmetric 6-DOF, moderate preset, MCMO packets)."
)


def _caption(text: str) -> QLabel:
    label = QLabel(text)
    label.setObjectName("caption")
    label.setWordWrap(True)
    return label


def _rate_box(value: float) -> QDoubleSpinBox:
    box = QDoubleSpinBox()
    box.setRange(1.0, 1000.0)
    box.setDecimals(0)
    box.setSuffix(" Hz")
    box.setValue(value)
    return box


def _mode_items(names: list[str], *, leave: bool) -> list[str]:
    # "" = leave the vehicle's mode (only at connect); the alias works on every known autopilot.
    return ["", MANUAL_THROTTLE, *names] if leave else [MANUAL_THROTTLE, *names]


def _mode_combo(text: str, *, leave: bool) -> QComboBox:
    """Editable: the list is the vehicle's names once known, and any name may be typed (the
    link refuses an unknown one and lists the valid names)."""
    box = QComboBox()
    box.setEditable(True)
    box.setInsertPolicy(QComboBox.InsertPolicy.NoInsert)
    box.addItems(_mode_items([], leave=leave))
    box.setCurrentText(text)
    return box


class ConnectionsPanel(QWidget):
    apply_requested = Signal(object)  # GuiSettings
    mode_requested = Signal(str)  # a flight-mode name (or "manual-throttle") to set now

    def __init__(self, settings: GuiSettings, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._settings = settings
        self.url = QLineEdit(settings.mavlink)
        self.url.setPlaceholderText("built-in simulated vehicle")
        self.url.setToolTip(CONNECTION_HINT)
        self.protocol = QComboBox()
        self.protocol.addItems(list(PROTOCOLS))
        self.protocol.setCurrentText(settings.protocol)
        self.send_mode = QComboBox()
        self.send_mode.addItems(list(SEND_MODES))
        self.send_mode.setCurrentText(settings.send_mode)
        self.rate_cap = _rate_box(0.0)
        # 0 shows "auto": no cap chosen, the link picks it (a radio gets its byte budget).
        self.rate_cap.setMinimum(0.0)
        self.rate_cap.setSpecialValueText(AUTO_RATE_TEXT)
        self.rate_cap.setValue(settings.rate_cap_hz or 0.0)
        self.rate_cap.setToolTip(
            "auto = 250 Hz on a network link, the radio's byte budget on a serial one"
        )
        self.signing_key = QLineEdit(settings.signing_key_file)
        self.signing_key.setPlaceholderText("unsigned")
        self.signing_key.setToolTip(SIGNING_HINT)
        self.signing_browse = QPushButton("Browse…")
        self.signing_browse.setToolTip("Pick a MAVLink 2 signing key file")
        self.signing_browse.clicked.connect(self._browse_signing_key)
        self.connect_mode = _mode_combo(settings.mode, leave=True)
        self.connect_mode.lineEdit().setPlaceholderText("leave the vehicle's mode")
        self.connect_mode.setToolTip(CONNECT_MODE_HINT)
        self.flight_mode = _mode_combo("", leave=False)
        self.flight_mode.lineEdit().setPlaceholderText("mode name")
        self.set_mode_button = QPushButton("Set mode")
        self.set_mode_button.setToolTip("Ask the vehicle for this flight mode now")
        self.set_mode_button.clicked.connect(self._request_mode)
        self.mode_status = QLabel("vehicle's answer: —")
        self.mode_status.setObjectName("caption")
        self.mode_status.setWordWrap(True)
        self._mode_names: list[str] = []
        self.keepalive = _rate_box(settings.keepalive_hz)
        self.fixed = _rate_box(settings.fixed_hz)
        self.send_mode.currentTextChanged.connect(self._mode_changed)
        self.motion_out = QLineEdit(settings.motion_out)
        self.motion_out.setPlaceholderText("no motion platform")
        self.motion_out.setToolTip(MOTION_OUT_HINT)
        self.motion_config = QLineEdit(settings.motion_config)
        self.motion_config.setPlaceholderText("shipped default rig")
        self.motion_config.setToolTip(MOTION_CONFIG_HINT)
        self.browse_button = QPushButton("Browse…")
        self.browse_button.setToolTip("Pick a motion configuration JSON file")
        self.browse_button.clicked.connect(self._browse_motion_config)
        self.apply_button = QPushButton("Apply and reconnect")
        self.apply_button.setToolTip(
            "Start the new connection beside the running one and switch when it is up (or "
            "press Enter in a field); refused while the vehicle is armed"
        )
        self.apply_button.clicked.connect(self._apply)
        for field in (self.url, self.signing_key, self.motion_out, self.motion_config):
            field.returnPressed.connect(self._apply)
        self.connect_mode.lineEdit().returnPressed.connect(self._apply)
        self.status = MessageLabel(STATUS_LINES)
        self.status.setObjectName("connectionStatus")
        form = QFormLayout()
        form.addRow("MAVLink", self.url)
        form.addRow("", _caption(CONNECTION_HINT))
        form.addRow("Protocol", self.protocol)
        form.addRow("Send", self.send_mode)
        form.addRow("Rate cap", self.rate_cap)
        form.addRow("Keepalive", self.keepalive)
        form.addRow("Fixed rate", self.fixed)
        key_row = QHBoxLayout()
        key_row.addWidget(self.signing_key, 1)
        key_row.addWidget(self.signing_browse)
        form.addRow("Signing key", key_row)
        form.addRow("", _caption(SIGNING_HINT))
        form.addRow("Mode at connect", self.connect_mode)
        form.addRow("Motion out", self.motion_out)
        form.addRow("", _caption(MOTION_OUT_HINT))
        config_row = QHBoxLayout()
        config_row.addWidget(self.motion_config, 1)
        config_row.addWidget(self.browse_button)
        form.addRow("Motion config", config_row)
        buttons = QHBoxLayout()
        buttons.addWidget(self.status, 1)
        buttons.addWidget(self.apply_button, 0, Qt.AlignmentFlag.AlignTop)
        mode_box = QGroupBox("Flight mode now")
        mode_row = QHBoxLayout()
        mode_row.addWidget(self.flight_mode, 1)
        mode_row.addWidget(self.set_mode_button)
        mode_layout = QVBoxLayout(mode_box)
        mode_layout.addLayout(mode_row)
        mode_layout.addWidget(self.mode_status)
        layout = QVBoxLayout(self)
        layout.addLayout(buttons)  # first: the answer to Apply is seen without scrolling
        layout.addWidget(mode_box)
        layout.addLayout(form)
        layout.addStretch(1)
        self._mode_changed(self.send_mode.currentText())

    def _mode_changed(self, mode: str) -> None:
        self.rate_cap.setEnabled(mode == "on-change")
        self.keepalive.setEnabled(mode == "on-change")
        self.fixed.setEnabled(mode == "fixed")

    def edited_settings(self) -> GuiSettings:
        """The settings as the form shows them (other fields kept from the last applied)."""
        return replace(
            self._settings,
            mavlink=self.url.text().strip(),
            protocol=self.protocol.currentText(),
            send_mode=self.send_mode.currentText(),
            rate_cap_hz=self.rate_cap.value() or None,  # 0 = "auto"
            keepalive_hz=self.keepalive.value(),
            fixed_hz=self.fixed.value(),
            motion_out=self.motion_out.text().strip(),
            motion_config=self.motion_config.text().strip(),
            signing_key_file=self.signing_key.text().strip(),
            mode=self.connect_mode.currentText().strip(),
        )

    def set_mode_names(self, names: list[str]) -> None:
        """The vehicle's mode names (from the link's tables); [] = autopilot not known yet.
        The typed or chosen text of each combo is kept."""
        if names == self._mode_names:
            return
        self._mode_names = list(names)
        for combo in (self.connect_mode, self.flight_mode):
            text = combo.currentText()
            combo.blockSignals(True)
            combo.clear()
            combo.addItems(_mode_items(names, leave=combo is self.connect_mode))
            combo.setCurrentText(text)
            combo.blockSignals(False)

    def mode_names(self) -> list[str]:
        return list(self._mode_names)

    def set_mode_status(self, text: str) -> None:
        text = f"vehicle's answer: {text}"
        if self.mode_status.text() != text:
            self.mode_status.setText(text)

    def _request_mode(self) -> None:
        name = self.flight_mode.currentText().strip()
        if not name:
            self.set_mode_status("no mode chosen: pick or type a mode name")
            return
        self.mode_requested.emit(name)

    def _browse_signing_key(self) -> None:
        start = self.signing_key.text().strip()
        path, _ = QFileDialog.getOpenFileName(self, "MAVLink 2 signing key", start)
        if path:
            self.signing_key.setText(path)

    def _browse_motion_config(self) -> None:
        start = self.motion_config.text().strip()
        path, _ = QFileDialog.getOpenFileName(
            self, "Motion configuration", start, "Motion config (*.json);;All files (*)"
        )
        if path:
            self.motion_config.setText(path)

    def set_status(self, text: str) -> None:
        self.status.set_message(text)
        # The answer is where the eye is: scroll the tab back to it when it is out of view.
        parent = self.parentWidget()
        while parent is not None and not hasattr(parent, "ensureWidgetVisible"):
            parent = parent.parentWidget()
        if parent is not None:
            parent.ensureWidgetVisible(self.status)

    def show_running(self, settings: GuiSettings, *, url_only: bool = False) -> None:
        """Put the running connection back in the form after a refusal (the URL field alone,
        or every field), so the form never shows a connection that is not the one in use."""
        self._settings = settings
        self.url.setText(settings.mavlink)
        if url_only:
            return
        self.protocol.setCurrentText(settings.protocol)
        self.send_mode.setCurrentText(settings.send_mode)
        self.rate_cap.setValue(settings.rate_cap_hz or 0.0)
        self.keepalive.setValue(settings.keepalive_hz)
        self.fixed.setValue(settings.fixed_hz)
        self.signing_key.setText(settings.signing_key_file)
        self.connect_mode.setCurrentText(settings.mode)
        self.motion_out.setText(settings.motion_out)
        self.motion_config.setText(settings.motion_config)

    def _apply(self) -> None:
        settings = self.edited_settings()
        problems = settings.problems()
        key_problem = settings.signing_key_problem()
        if key_problem:
            problems.append(key_problem)
        if problems:
            self.set_status("; ".join(problems))
            return
        self._settings = settings
        self.apply_requested.emit(settings)
