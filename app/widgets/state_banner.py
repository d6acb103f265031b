"""The safety state in big letters (DISENGAGED / ENGAGED / ESTOP / FAILSAFE) and its controls.

The state line says both facts: the authority's state and the vehicle's armed state from its
heartbeat — "ENGAGED · ARMED" / "ENGAGED · disarmed" — in words and shape, not only in hue
(ARMED in capitals inside a heavy white frame; disarmed in lower case, no frame), so a
colour-blind pilot reads it the same. Engage / Disengage, hold-to-arm / Disarm, Reset E-stop,
Land and Hold (the autopilot's own modes: a way to stop that is not a fall) and the large
E-STOP button that is always visible and says what it does: it kills the motors, the vehicle
falls. The banner only emits requests; the safety arbiter in the core decides. The reason
under the state sits in an area of fixed height (the full text in its tooltip), so a message
never moves the button row. An alarm (`set_alarm`) flashes the state until it is
acknowledged: a click on the banner or the acknowledge key.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt, QTimer, Signal
from PySide6.QtWidgets import QGridLayout, QLabel, QPushButton, QSizePolicy, QVBoxLayout, QWidget

from app.widgets import theme
from app.widgets.hold_button import HoldButton
from app.widgets.value_label import MessageLabel

# Function keys: they never type into a text field, and F1..F12 sit in one row above the hands.
ESTOP_SHORTCUT = "F12"
ENGAGE_SHORTCUT = "F5"
DISENGAGE_SHORTCUT = "F6"
ARM_SHORTCUT = "F7"  # hold it down for the arm hold time, like the button
DISARM_SHORTCUT = "F8"
ACK_SHORTCUT = "F9"
LAND_SHORTCUT = "F10"
HOLD_SHORTCUT = "F11"
FLASH_MS = 350
REASON_LINES = 2  # the reason's area keeps this height whatever it says
ESTOP_WORDS = "kills the motors: the vehicle falls"
ESTOP_TIP = (
    f"E-STOP {ESTOP_WORDS}. Stops stick commands, force-disarms the vehicle (in the air too) "
    f"and parks the motion platform. Shortcut {ESTOP_SHORTCUT} works from every window. "
    f"Latches until Reset E-stop. To stop without a fall use Land ({LAND_SHORTCUT}) or Hold "
    f"({HOLD_SHORTCUT})."
)
LAND_TIP = (
    f"Land ({LAND_SHORTCUT}): the autopilot's own landing mode (PX4 AUTO.LAND, ArduPilot LAND) "
    "— it descends and disarms by itself. Asked through the safety authority; the vehicle's "
    "answer shows in the status bar."
)
HOLD_TIP = (
    f"Hold ({HOLD_SHORTCUT}): the autopilot holds its position (PX4 AUTO.LOITER, ArduPilot "
    "BRAKE or LOITER). Asked through the safety authority; the vehicle's answer shows in the "
    "status bar."
)
ARMED_WORD = "ARMED"
DISARMED_WORD = "disarmed"


def state_text(state: str, armed: bool | None, stale: bool = False) -> str:
    """ "ENGAGED · ARMED", "ENGAGED · disarmed", "ENGAGED · ARMED?" (the heartbeat that said it
    is stale; how old is in the tooltip); the state alone when there is no vehicle state to
    show (None: no core, playback)."""
    if armed is None:
        return state
    word = ARMED_WORD if armed else DISARMED_WORD
    return f"{state} · {word}{'?' if stale else ''}"


class StateBanner(QWidget):
    engage_requested = Signal()
    disengage_requested = Signal()
    arm_requested = Signal()
    disarm_requested = Signal()
    estop_requested = Signal()
    reset_estop_requested = Signal()
    acknowledge_requested = Signal()
    land_requested = Signal()
    hold_requested = Signal()

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._state = ""
        self.state_label = QLabel()
        self.state_label.setObjectName("stateBanner")
        self.state_label.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.state_label.setMinimumWidth(300)
        # Fixed height: the state's words never change the banner's height (nor the buttons').
        self.state_label.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self._armed: bool | None = None
        self._armed_note = ""
        self.reason_label = MessageLabel(REASON_LINES)
        self.reason_label.setObjectName("stateReason")
        self.reason_label.setAlignment(Qt.AlignmentFlag.AlignHCenter | Qt.AlignmentFlag.AlignTop)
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
        self.disarm_button.setEnabled(False)
        self.reset_button = self._button("Reset E-stop", self.reset_estop_requested)
        # Arm waits for the authority's word (set_arm_status): disabled until a core says yes.
        self.arm_button.setEnabled(False)
        self.land_button = self._button(f"Land ({LAND_SHORTCUT})", self.land_requested)
        self.land_button.setObjectName("landButton")
        self.land_button.setToolTip(LAND_TIP)
        self.hold_button = self._button(f"Hold ({HOLD_SHORTCUT})", self.hold_requested)
        self.hold_button.setObjectName("holdButton")
        self.hold_button.setToolTip(HOLD_TIP)
        self.estop_button = QPushButton(f"E-STOP\n[{ESTOP_SHORTCUT}]")
        self.estop_button.setObjectName("estopButton")
        self.estop_button.setFocusPolicy(Qt.FocusPolicy.NoFocus)
        self.estop_button.setMinimumSize(150, 80)
        self.estop_button.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Expanding)
        self.estop_button.setToolTip(ESTOP_TIP)
        self.estop_button.clicked.connect(self.estop_requested)
        self.estop_words = QLabel(ESTOP_WORDS.replace(": ", ":\n"))
        self.estop_words.setObjectName("estopWords")
        self.estop_words.setAlignment(Qt.AlignmentFlag.AlignCenter)
        self.estop_words.setToolTip(ESTOP_TIP)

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
        # The alarm's hint sits beside the state (its room kept while hidden); the reason gets
        # the whole width for its two lines.
        grid.addWidget(self.state_label, 0, 0, 1, columns - 1)
        grid.addWidget(self.alarm_label, 0, columns - 1)
        grid.addWidget(self.reason_label, 1, 0, 1, columns)
        for column, button in enumerate(buttons):
            grid.addWidget(button, 2, column)
        # Land and Hold beside the E-STOP: the ways to stop that are not a fall.
        stops = QVBoxLayout()
        stops.setSpacing(4)
        stops.addWidget(self.land_button, 1)
        stops.addWidget(self.hold_button, 1)
        grid.addLayout(stops, 0, columns, 3, 1)
        estop = QVBoxLayout()
        estop.setSpacing(2)
        estop.addWidget(self.estop_button, 1)
        estop.addWidget(self.estop_words)
        grid.addLayout(estop, 0, columns + 1, 3, 1)
        # The banner's height is its content's: nothing below it (a start-up message, a
        # narrower body) can stretch or squeeze it, so the button row stays where it is.
        self.setSizePolicy(QSizePolicy.Policy.Preferred, QSizePolicy.Policy.Fixed)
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
            # Two short lines: the alarm's name is in the state beside it.
            self.alarm_label.setText(f"click here or\n{ACK_SHORTCUT} to acknowledge")
            self.alarm_label.setToolTip(f"{alarm}: click the banner or press {ACK_SHORTCUT}")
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
        # Armed is a shape as well as a word: a heavy white frame; disarmed: a thin dim one of
        # the same width, so the text never moves when it changes.
        frame = "border: 4px solid #ffffff;" if self._armed else "border: 4px solid transparent;"
        if self._flash_on:
            # The inverse: a white banner in the alarm colour, seen from the corner of the eye.
            style = f"background-color: #ffffff; color: {colour}; {frame}"
            if self._armed:
                style = f"background-color: #ffffff; color: {colour}; border: 4px solid {colour};"
        else:
            style = f"background-color: {colour}; {frame}"
        if self.state_label.styleSheet() != style:
            self.state_label.setStyleSheet(style)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if event.type() == QEvent.Type.MouseButtonPress and self._alarm:
            self.acknowledge_requested.emit()
            return True
        return super().eventFilter(watched, event)

    def reason(self) -> str:
        return self.reason_label.text()

    def armed(self) -> bool | None:
        """The armed state the banner shows (None: none shown)."""
        return self._armed

    def state_text(self) -> str:
        return self.state_label.text()

    def set_state(
        self, state: str, reason: str = "", armed: bool | None = None, armed_note: str = ""
    ) -> None:
        """Show the arbiter's state and the vehicle's armed state (from its heartbeat; None =
        none to show; `armed_note` = "last heard N s ago" when that heartbeat is stale). Only
        touches widgets when something changed. Arm is enabled by `set_arm_status` alone."""
        changed = state != self._state or armed != self._armed or armed_note != self._armed_note
        if state != self._state:
            self._state = state
            self.engage_button.setEnabled(state == "DISENGAGED")
            self.disengage_button.setEnabled(state in ("ENGAGED", "FAILSAFE"))
            self.reset_button.setEnabled(state == "ESTOP")
        if changed:
            self._armed = armed
            self._armed_note = armed_note
            self.state_label.setText(state_text(state, armed, bool(armed_note)))
            word = "armed" if armed else "disarmed"
            self.state_label.setToolTip(f"vehicle {word} when {armed_note}" if armed_note else "")
            self._paint_state()
        if reason != self.reason_label.text():
            self.reason_label.set_message(reason)
        if armed is not None and self.disarm_button.isEnabled() != armed:
            self.disarm_button.setEnabled(armed)

    def set_arm_status(self, allowed: bool, blocker: str, pending: str = "") -> None:
        """The authority's word on arming (ControlStatus.arm_allowed / arm_blocker /
        arm_pending): enabled only when allowed, the blocker as the tooltip; a pending arm
        request shows on the button and in its tooltip."""
        if self.arm_button.isEnabled() != allowed:
            self.arm_button.setEnabled(allowed)
        text = f"Arming… ({ARM_SHORTCUT})" if pending else f"Hold to arm ({ARM_SHORTCUT})"
        if self.arm_button.text() != text:
            self.arm_button.setText(text)
        if pending:
            tip = f"arm requested: {pending}"
        elif allowed:
            tip = (
                f"Press and hold for 1 s (the button fills), or hold {ARM_SHORTCUT}: arming is "
                "never one accidental click."
            )
        else:
            tip = blocker or "arming is not possible now"
        if self.arm_button.toolTip() != tip:
            self.arm_button.setToolTip(tip)
