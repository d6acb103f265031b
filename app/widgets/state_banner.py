"""The safety state in big letters (DISENGAGED / ENGAGED / ESTOP / FAILSAFE) and its controls.

Engage / Disengage, hold-to-arm / Disarm, Reset E-stop and the large E-STOP button that is always
visible. The banner only emits requests; the safety arbiter in the core decides. The neutral
check's reason (why engaging was refused) is shown under the state. An alarm (`set_alarm`)
flashes the state until it is acknowledged: a click on the banner or the acknowledge key.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, QTimer, Signal
from PySide6.QtWidgets import QGridLayout, QLabel, QPushButton, QSizePolicy, QWidget

from app.widgets import theme
from app.widgets.hold_button import HoldButton

# Function keys: they never type into a text field, and F1..F12 sit in one row above the hands.
ESTOP_SHORTCUT = "F12"
ENGAGE_SHORTCUT = "F5"
DISENGAGE_SHORTCUT = "F6"
ARM_SHORTCUT = "F7"  # hold it down for the arm hold time, like the button
DISARM_SHORTCUT = "F8"
ACK_SHORTCUT = "F9"
FLASH_MS = 350


class StateBanner(QWidget):
    engage_requested = Signal()
    disengage_requested = Signal()
    arm_requested = Signal()
    disarm_requested = Signal()
    estop_requested = Signal()
    reset_estop_requested = Signal()
    acknowledge_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._state = ""
        self.state_label = QLabel()
        self.state_label.setObjectName("stateBanner")
        self.state_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.state_label.setMinimumWidth(300)
        self.state_label.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.reason_label = QLabel()
        self.reason_label.setObjectName("stateReason")
        self.reason_label.setWordWrap(True)
        self.reason_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.alarm_label = QLabel()
        self.alarm_label.setObjectName("alarmHint")
        self.alarm_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        # Keeps its room when hidden: an alarm appearing must not make the layout jump.
        policy = self.alarm_label.sizePolicy()
        policy.setRetainSizeWhenHidden(True)
        self.alarm_label.setSizePolicy(policy)
        self.alarm_label.hide()
        self._alarm = ""
        self._alarm_acknowledged = True
        self._flash_on = False
        self._flash = QTimer(self)
        self._flash.setInterval(FLASH_MS)
        self._flash.timeout.connect(self._toggle_flash)
        for label in (self.state_label, self.reason_label, self.alarm_label):
            label.installEventFilter(self)
            label.setCursor(Qt.CursorShape.PointingHandCursor)

        self.engage_button = self._button(f"Engage ({ENGAGE_SHORTCUT})", self.engage_requested)
        self.disengage_button = self._button(
            f"Disengage ({DISENGAGE_SHORTCUT})", self.disengage_requested
        )
        self.arm_button = HoldButton(f"Hold to arm ({ARM_SHORTCUT})")
        self.arm_button.setObjectName("armButton")
        self.arm_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.arm_button.held.connect(self.arm_requested)
        self.arm_button.setToolTip(
            f"Press and hold for 1 s (the button fills), or hold {ARM_SHORTCUT}: arming is never "
            "one accidental click."
        )
        self.disarm_button = self._button(f"Disarm ({DISARM_SHORTCUT})", self.disarm_requested)
        self.reset_button = self._button("Reset E-stop", self.reset_estop_requested)
        self.estop_button = QPushButton(f"E-STOP\n[{ESTOP_SHORTCUT}]")
        self.estop_button.setObjectName("estopButton")
        self.estop_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.estop_button.setMinimumSize(170, 90)
        self.estop_button.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Expanding)
        self.estop_button.setToolTip(
            f"Stop everything now: centred sticks, zero throttle, vehicle disarmed. Shortcut "
            f"{ESTOP_SHORTCUT} works from every window. Latches until Reset E-stop."
        )
        self.estop_button.clicked.connect(self.estop_requested)

        # One row of buttons under the state: the banner stays short on a 600-pixel-high panel.
        buttons = (
            self.engage_button,
            self.disengage_button,
            self.arm_button,
            self.disarm_button,
            self.reset_button,
        )
        grid = QGridLayout(self)
        grid.setContentsMargins(0, 0, 0, 0)
        grid.setVerticalSpacing(4)
        columns = len(buttons)
        grid.addWidget(self.state_label, 0, 0, 1, columns)
        grid.addWidget(self.reason_label, 1, 0, 1, 2)
        grid.addWidget(self.alarm_label, 1, 2, 1, columns - 2)
        for column, button in enumerate(buttons):
            grid.addWidget(button, 2, column)
        grid.addWidget(self.estop_button, 0, columns, 3, 1)
        self.set_state("DISENGAGED", "")

    def _button(self, text: str, signal: Signal) -> QPushButton:
        button = QPushButton(text)
        # No keyboard focus: Space / Enter must never press Engage or Arm by accident.
        button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        button.clicked.connect(signal)
        return button

    def state(self) -> str:
        return self._state

    # ------------------------------------------------------------------ alarm
    def set_alarm(self, alarm: str, acknowledged: bool = False) -> None:
        """Flash the state while `alarm` ("ESTOP", "FAILSAFE", "LINK LOST") is unacknowledged;
        "" or acknowledged shows the state steady again."""
        self._alarm = alarm
        self._alarm_acknowledged = acknowledged
        flashing = bool(alarm) and not acknowledged
        if flashing:
            self.alarm_label.setText(f"{alarm}: click here or {ACK_SHORTCUT} to acknowledge")
            if not self._flash.isActive():
                self._flash_on = True
                self._flash.start()
        else:
            self._flash.stop()
            self._flash_on = False
        self.alarm_label.setVisible(flashing)
        self._paint_state()

    def alarm(self) -> str:
        return self._alarm

    def flashing(self) -> bool:
        return self._flash.isActive()

    def _toggle_flash(self) -> None:
        self._flash_on = not self._flash_on
        self._paint_state()

    def _paint_state(self) -> None:
        colour = theme.STATE_COLOURS.get(self._state, theme.PANEL).name()
        if self._alarm == "LINK LOST" and self._flash.isActive():
            colour = theme.STATE_COLOURS["FAILSAFE"].name()
        if self._flash_on:
            # The inverse: a white banner in the alarm colour, seen from the corner of the eye.
            style = f"background-color: #ffffff; color: {colour};"
        else:
            style = f"background-color: {colour};"
        if self.state_label.styleSheet() != style:
            self.state_label.setStyleSheet(style)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if event.type() == QEvent.Type.MouseButtonPress and self._alarm:
            self.acknowledge_requested.emit()
            return True
        return super().eventFilter(watched, event)

    def reason(self) -> str:
        return self.reason_label.text()

    def set_state(self, state: str, reason: str = "", armed: bool | None = None) -> None:
        """Show the arbiter's state; only touches widgets when something changed."""
        if state != self._state:
            self._state = state
            self.state_label.setText(state)
            self._paint_state()
            self.engage_button.setEnabled(state == "DISENGAGED")
            self.disengage_button.setEnabled(state in ("ENGAGED", "FAILSAFE"))
            self.reset_button.setEnabled(state == "ESTOP")
        if reason != self.reason_label.text():
            self.reason_label.setText(reason)
        if armed is not None:
            can_arm = not armed and state != "ESTOP"
            if self.arm_button.isEnabled() != can_arm:
                self.arm_button.setEnabled(can_arm)
            if self.disarm_button.isEnabled() != armed:
                self.disarm_button.setEnabled(armed)
