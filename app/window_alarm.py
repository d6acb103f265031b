"""The cockpit window's alarm wiring: the `AlarmController` (app.alarm) fed from each snapshot,
the banner's flashing, acknowledge (banner click or the acknowledge key), mute (remembered in
the settings) and the "no alarm sound" / "alarm sound muted" corner of the status bar.

What raises an alarm is `app.alarm.alarm_for(snapshot)`: the window never decides safety.
GUI thread only.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from PySide6.QtWidgets import QLabel

from app.alarm import AlarmController, SystemPlayer, alarm_for

if TYPE_CHECKING:
    from app.main_window import MainWindow

STATUS_MESSAGE_MS = 8000


class WindowAlarm:
    """The alarm follows the core's state; the tone repeats until acknowledged; mutable."""

    def __init__(self, window: MainWindow, player: Any | None) -> None:
        self.w = window
        self.controller = AlarmController(
            player if player is not None else SystemPlayer(),
            muted=window.settings.alarm_muted,
            parent=window,
        )
        self.controller.changed.connect(window.banner.set_alarm)
        self.controller.notice.connect(self.notice)
        window.banner.acknowledge_requested.connect(self.acknowledge)
        # Stays in the status bar's corner (a transition message would overwrite a plain one).
        self.status = QLabel()
        self.status.setObjectName("alarmStatus")
        window.statusBar().addPermanentWidget(self.status)
        self.no_sound = ""
        self.show_status()

    def notice(self, text: str) -> None:
        self.no_sound = text
        bar = self.w.statusBar()
        # The corner keeps it; the message line only when free, so it never hides what the
        # safety authority says (the e-stop's "vehicle disarmed (seen in its heartbeat)").
        if not bar.currentMessage():
            bar.showMessage(text, STATUS_MESSAGE_MS)
        self.show_status()

    def show_status(self) -> None:
        if self.w.settings.alarm_muted:
            text, tip = "alarm sound muted", "Alarm → Mute alarm sound turns it back on"
        elif self.no_sound:
            text, tip = "no alarm sound", self.no_sound
        else:
            text, tip = "", ""
        self.status.setText(text)
        self.status.setToolTip(tip)
        self.status.setVisible(bool(text))

    def acknowledge(self) -> None:
        self.controller.acknowledge()

    def set_muted(self, muted: bool) -> None:
        self.w.settings.alarm_muted = muted
        self.controller.set_muted(muted)
        self.show_status()
        self.w.save_settings()

    def refresh(self, snap: Any) -> None:
        self.controller.update(alarm_for(snap))

    def silence(self) -> None:
        """No core, no state to sound an alarm about (also silences a tone still repeating)."""
        self.controller.update("")
