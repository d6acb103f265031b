"""The cockpit's main window: every instrument, the safety controls and the E-STOP, fed from the
control core's latest snapshot on a 60 Hz timer.

The window owns one `CockpitCore` at a time through `app.core_lifecycle.CoreLifecycle` (built,
rebuilt when the connection or the sources change, its input loop in `app.threads.InputThread`);
`app.window_layout.WindowLayout` places the instruments (wide / compact) and
`app.window_alarm.WindowAlarm` wires the alarm. It never sits on the control path: it only
reads `core.snapshot()` and calls operator commands, so a busy GUI cannot delay a datagram. No
Python loops over samples in the refresh — numpy arrays and `setData` only, `setText` only when
the text changed.

The refresh holds the GIL that the input thread needs, so it is kept short: the bars, stick,
pedals, numbers and horizon update at 60 Hz, while the two pyqtgraph views (the time plot and
the tuning curve's live marker) — most of a frame's Python paint work — are redrawn at 30 Hz, on
alternate ticks, so no tick repaints both. Widgets on hidden tabs are not touched.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QCloseEvent, QIcon
from PySide6.QtWidgets import (
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.core import xdg
from app.core.text import LineBudget, more_messages, printable
from app.core.types import ROLES
from app.core_lifecycle import (
    CORE_START_GRACE_S,
    DEMO_MODE_TEXT,
    CoreLifecycle,
    StartOptions,
    default_core_factory,
)
from app.settings import GuiSettings, save_settings
from app.widgets.connections_panel import ConnectionsPanel
from app.widgets.control_bar import ControlBar
from app.widgets.devices_panel import DeviceRow, DevicesPanel
from app.widgets.link_panel import LinkPanel
from app.widgets.log_panel import LogPanel
from app.widgets.pedal_view import PedalView
from app.widgets.responsive_body import ResponsiveBody
from app.widgets.signal_plot import SignalPlot
from app.widgets.state_banner import (
    ACK_SHORTCUT,
    ARM_SHORTCUT,
    DISARM_SHORTCUT,
    DISENGAGE_SHORTCUT,
    ENGAGE_SHORTCUT,
    ESTOP_SHORTCUT,
    ESTOP_WORDS,
    HOLD_SHORTCUT,
    LAND_SHORTCUT,
    StateBanner,
)
from app.widgets.stick_view import StickView
from app.widgets.vehicle_panel import VehiclePanel
from app.window_alarm import WindowAlarm
from app.window_layout import MAPPING_TAB, NO_MOTION_TEXT, WindowLayout, group, scrolled
from app.window_pace import REFRESH_HZ, WindowPace

# Names other modules and tests import from here.
__all__ = ["DEMO_MODE_TEXT", "NO_MOTION_TEXT", "MainWindow", "StartOptions"]

log = logging.getLogger(__name__)

# The pyqtgraph views redraw every PLOT_DIVIDER-th tick (60 / 2 = 30 Hz), the time plot and the
# tuning marker on different ticks; everything else updates every tick.
PLOT_DIVIDER = 2
BAR_LABELS = {
    "roll": "ROLL",
    "pitch": "PITCH",
    "yaw": "YAW",
    "throttle": "THROTTLE",
    "toe_brake_left": "BRAKE L",
    "toe_brake_right": "BRAKE R",
}
TOE_BRAKES = ("toe_brake_left", "toe_brake_right")
STATUS_MESSAGE_MS = 8000
MINIMUM_SIZE = (1024, 600)  # a 7" cockpit panel
ENGAGE_NOTE_S = 8.0  # how long a refused engage's reason stays on the banner
NO_CORE_STATE = "NO CONTROL CORE"
ESTOP_SENT_TEXT = "E-STOP sent: waiting for the vehicle to confirm disarm"
BLANK = "—"
# The core's vehicle events (issue 19) said in the status bar, with a prefix where the text
# alone would not say what happened.
VEHICLE_EVENTS = {
    "vehicle_changed": "vehicle changed",
    "arm_requested": "",
    "arm_refused": "arm refused",
    "armed": "",
    "vehicle_disarmed": "",
    "failsafe": "",
    "failsafe_end": "",
}


class CoreEvents(QObject):
    """Carries the core's listener callbacks (other threads) into the GUI thread as a signal."""

    event = Signal(str, object)

    def __init__(self, parent: QObject | None = None) -> None:
        super().__init__(parent)
        # A vehicle's words: at most 20 lines a second reach the window, the rest are counted
        # here, before they are queued to the GUI thread (a flood never reaches its queue).
        self.vehicle_lines = LineBudget()

    def __call__(self, kind: str, payload: object) -> None:
        if kind == "statustext" and not self.vehicle_lines.admit():
            return
        # Emitting from a non-GUI thread: Qt queues it to this object's (the GUI) thread.
        self.event.emit(kind, payload)


def _command_text(payload: object) -> str:
    """('arm', CommandResult(text='arming accepted: ...')) → 'arm: arming accepted: ...'."""
    if isinstance(payload, tuple) and len(payload) == 2:
        name, result = payload
        return f"{name}: {getattr(result, 'text', result)}"
    return str(getattr(payload, "text", payload))


class MainWindow(QMainWindow):
    """`core_factory(CoreConfig) -> CockpitCore`; tests may pass their own."""

    core_started = Signal()
    # The app's entry sets it (app.commands.gui): each core's start-up objects are frozen
    # (freeze_heap). Off by default: a test process that builds many windows must not keep
    # the garbage of the earlier ones.
    freeze_heap = False

    def __init__(
        self,
        settings: GuiSettings,
        options: StartOptions | None = None,
        *,
        core_factory: Callable[[Any], Any] = default_core_factory,
        settings_file: Path | None = None,
        alarm_player: Any | None = None,
    ) -> None:
        super().__init__()
        self.settings = settings
        self.options = options or StartOptions(sources=tuple(settings.sources))
        self._settings_file = settings_file
        self.keep_settings = True  # False: nothing is written (a --screenshot run)
        self._present_roles: frozenset[str] = frozenset()
        self._devices_key: tuple = ()
        self._last_log_error = ""
        self._engage_note = ""
        self._engage_note_from_engage = False  # the note is the neutral check's refusal
        self._engage_note_until = 0.0
        self._last_state = ""
        self._estop_pending_note = False
        self._control_key: tuple = ()
        self._blanked = False
        self.playback: Any | None = None  # app.widgets.playback.LogPlayback when a log is open
        self.refresh_count = 0

        self.setWindowTitle("Motion Cockpit")
        self.setObjectName("motion-cockpit")
        icon = xdg.resources_dir() / "motion-cockpit.svg"
        if icon.is_file():
            self.setWindowIcon(QIcon(str(icon)))
        self._events = CoreEvents(self)
        self._events.event.connect(self._on_core_event)
        # The controllers: the core's start / stop / reconnect, the layout, the alarm.
        self.lifecycle = CoreLifecycle(self, core_factory, self._events)
        self.layout_control = WindowLayout(self)
        self._build()

        self._build_shortcuts()
        self.alarm_wiring = WindowAlarm(self, alarm_player)
        self.pace = WindowPace(self)
        self.alarm = self.alarm_wiring.controller  # tests and the refresh read them
        self.alarm_status = self.alarm_wiring.status
        # The vehicle flown, named by its system id, always in the status bar's corner.
        self.vehicle_status = QLabel("no vehicle")
        self.vehicle_status.setObjectName("vehicleStatus")
        self.statusBar().addPermanentWidget(self.vehicle_status)

        self.timer = QTimer(self)
        self.timer.setTimerType(Qt.TimerType.PreciseTimer)
        self.timer.setInterval(round(1000 / REFRESH_HZ))
        self.timer.timeout.connect(self.refresh)

    # ------------------------------------------------------------------ layout
    def _build(self) -> None:
        self.banner = StateBanner()
        self.banner.engage_requested.connect(self.engage)
        self.banner.disengage_requested.connect(lambda: self._command("disengage"))
        self.banner.arm_requested.connect(lambda: self._command("arm"))
        self.banner.disarm_requested.connect(lambda: self._command("disarm"))
        self.banner.reset_estop_requested.connect(lambda: self._command("reset_estop"))
        self.banner.estop_requested.connect(self.estop)
        self.banner.land_requested.connect(lambda: self._command("land"))
        self.banner.hold_requested.connect(lambda: self._command("hold"))

        self.startup_label = QLabel()
        self.startup_label.setObjectName("startupError")
        self.startup_label.setWordWrap(True)
        self.startup_label.hide()

        self.devices = DevicesPanel()
        self.devices.demo_requested.connect(lambda: self.lifecycle.toggle_demo())
        self.devices.calibrate_requested.connect(self.open_calibration)
        self.devices.rescan_button.clicked.connect(self.rescan)

        self.bars: dict[str, ControlBar] = {
            role: ControlBar(BAR_LABELS[role], centred=role in ("roll", "pitch", "yaw"))
            for role in ROLES
        }
        self.stick = StickView()
        self.pedals = PedalView()
        controls = QVBoxLayout()
        for role in ROLES:
            controls.addWidget(self.bars[role])
        views = QHBoxLayout()
        views.addWidget(self.stick, 1)
        views.addWidget(self.pedals, 1)
        controls.addLayout(views, 1)

        self.plot = SignalPlot(seconds=self.settings.plot_seconds)
        self.plot.set_axis(self.settings.plot_axis)
        self.plot.axis_changed.connect(self._plot_axis_changed)

        self.vehicle = VehiclePanel()
        self.vehicle.vehicle_chosen.connect(self.choose_vehicle)
        self.link = LinkPanel()

        self.connections = ConnectionsPanel(self.settings)
        self.connections.apply_requested.connect(self.apply_connection)
        self.connections.mode_requested.connect(self.set_flight_mode)
        self._mode_names_key: tuple = ()
        self.log_panel = LogPanel(self._log_folder())
        self.log_panel.folder_changed.connect(self._log_folder_chosen)
        self.log_panel.start_requested.connect(self.start_log)
        self.log_panel.stop_requested.connect(lambda: self._command("stop_log"))
        self.log_panel.open_requested.connect(self.open_playback)
        self.log_panel.play_toggled.connect(self._play_toggled)
        self.log_panel.seek_requested.connect(self._seek)
        self.log_panel.live_requested.connect(self.close_playback)
        from app.widgets.tuning_panel import TuningPanel

        self.tuning = TuningPanel()
        self.tuning.config_changed.connect(self._tuning_changed)
        self.tuning.profile_saved.connect(self._tuning_save)
        from app.widgets.mapping_page import MappingPage

        self.mapping = MappingPage()  # issue 22: every control's role or action
        self.mapping.profile_applied.connect(self.tuning.reload_profile)
        self.mapping.profile_saved.connect(self._tuning_save)
        self.tabs = QTabWidget()
        # --tab or a click: the compact layout keeps that tab
        self.tabs.tabBarClicked.connect(
            lambda _index: setattr(self.layout_control, "tab_chosen", True)
        )
        self.tabs.setObjectName("mainTabs")
        self.tabs.setUsesScrollButtons(False)  # a tab that does not fit is a layout bug
        self.tabs.addTab(scrolled(self.tuning), "Tuning")
        self.tabs.addTab(self.mapping, MAPPING_TAB)
        self.tabs.addTab(scrolled(self.connections), "Connections")
        self.tabs.addTab(scrolled(self.log_panel), "Session log")
        self.motion_panel = self._make_motion_panel()
        if self.motion_panel is not None:
            self.tabs.addTab(scrolled(self.layout_control.motion_tab(self.motion_panel)), "Motion")

        self.devices_group = group("Devices", self.devices)
        self.controls_group = group("Controls", controls)
        self.plot_group = group("Input vs output", self.plot)
        self.vehicle_group = group("Vehicle", self.vehicle)
        self.link_group = group("Link", self.link)
        self.side_tabs = QTabWidget()  # the compact layout's left column
        self.side_tabs.setObjectName("sideTabs")
        self.side_tabs.setUsesScrollButtons(False)
        self.body = ResponsiveBody(
            self.layout_control.wide_page(),
            self.layout_control.compact_page(),
            self.layout_control.arrange,
        )
        root = QWidget()
        outer = QVBoxLayout(root)
        outer.setContentsMargins(8, 4, 8, 4)
        outer.setSpacing(4)
        outer.addWidget(self.banner)
        outer.addWidget(self.startup_label)
        outer.addWidget(self.body, 1)
        self.setCentralWidget(root)
        self.setMinimumSize(*MINIMUM_SIZE)
        self.statusBar().showMessage("starting…")

    def _build_shortcuts(self) -> None:
        """Keys (app.shortcuts.SHORTCUTS) and the menu bar. E-STOP and acknowledge are added to
        every top-level window (the wizard, file dialogs): an application shortcut on this
        window alone is blocked while a modal dialog is up."""
        from app.shortcuts import (
            HELP_SHORTCUT,
            ActionOnEveryWindow,
            KeyHold,
            application_shortcut,
            window_shortcut,
        )

        self.estop_action = application_shortcut(
            self, f"E-STOP — {ESTOP_WORDS}", ESTOP_SHORTCUT, self.estop
        )
        self.ack_action = application_shortcut(
            self, "Acknowledge alarm", ACK_SHORTCUT, lambda: self.acknowledge_alarm()
        )
        self._every_window = ActionOnEveryWindow([self.estop_action, self.ack_action], self)
        self.addAction(self.estop_action)
        self.addAction(self.ack_action)
        self.engage_action = window_shortcut(self, "Engage", ENGAGE_SHORTCUT, self.engage)
        self.disengage_action = window_shortcut(
            self, "Disengage", DISENGAGE_SHORTCUT, lambda: self._command("disengage")
        )
        self.disarm_action = window_shortcut(
            self, "Disarm", DISARM_SHORTCUT, self.banner.disarm_button.click
        )
        self.land_action = window_shortcut(
            self, "Land (autopilot)", LAND_SHORTCUT, lambda: self._command("land")
        )
        self.hold_action = window_shortcut(
            self, "Hold position (autopilot)", HOLD_SHORTCUT, lambda: self._command("hold")
        )
        # Arming by key is a hold, like the button: F7 down starts the fill, up cancels it.
        self.arm_key = KeyHold(
            self,
            ARM_SHORTCUT,
            self._arm_key_down,
            self.banner.arm_button.cancel_hold,
        )
        self.mute_action = QAction("Mute alarm sound", self)
        self.mute_action.setCheckable(True)
        self.mute_action.setChecked(self.settings.alarm_muted)
        self.mute_action.toggled.connect(lambda muted: self.set_alarm_muted(muted))
        self.shortcuts_action = window_shortcut(
            self, "Keyboard shortcuts…", HELP_SHORTCUT, self.show_shortcuts
        )
        cockpit = self.menuBar().addMenu("&Cockpit")
        for action in (
            self.engage_action,
            self.disengage_action,
            self.disarm_action,
            self.land_action,
            self.hold_action,
            self.estop_action,
        ):
            cockpit.addAction(action)
        alarm = self.menuBar().addMenu("&Alarm")
        alarm.addAction(self.ack_action)
        alarm.addAction(self.mute_action)
        self.menuBar().addMenu("&Help").addAction(self.shortcuts_action)

    def show_shortcuts(self) -> None:
        from app.shortcuts import SHORTCUTS
        from app.widgets.shortcuts_dialog import ShortcutsDialog

        dialog = ShortcutsDialog(SHORTCUTS, self)
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        dialog.show()
        self.shortcuts_dialog = dialog

    def _make_motion_panel(self) -> QWidget | None:
        # Written by the motion helper; the cockpit flies without it.
        try:
            from app.widgets.motion_panel import MotionPanel
        except ImportError as exc:
            log.info("motion panel not available: %s", exc)
            return None
        panel = MotionPanel()
        panel.park_requested.connect(lambda: self._command("park"))
        panel.resume_requested.connect(lambda: self._command("resume_motion"))
        panel.preset_changed.connect(self.set_motion_preset)
        return panel

    def motion_live(self) -> bool:
        """True when the Motion tab shows the live panel (a motion output is running)."""
        return self.motion_panel is not None and self.motion_stack.currentIndex() == 1

    # ------------------------------------------------------------------ delegated controllers
    @property
    def core(self) -> Any | None:
        """The running CockpitCore (None when there is none); CoreLifecycle owns it."""
        return self.lifecycle.core

    @property
    def input_thread(self) -> Any | None:
        return self.lifecycle.input_thread

    @property
    def _core_started_at(self) -> float:
        return self.lifecycle.started_at

    @_core_started_at.setter
    def _core_started_at(self, value: float) -> None:
        self.lifecycle.started_at = value

    def start_core(self) -> bool:
        return self.lifecycle.start()

    def stop_core(self) -> None:
        self.lifecycle.stop()

    def fly_demo(self) -> None:
        self.lifecycle.fly_demo()

    def rescan(self) -> None:
        self.lifecycle.rescan()

    def apply_connection(self, settings: GuiSettings) -> None:
        self.lifecycle.apply_connection(settings)

    def acknowledge_alarm(self) -> None:
        self.alarm_wiring.acknowledge()

    def set_alarm_muted(self, muted: bool) -> None:
        self.alarm_wiring.set_muted(muted)

    def is_compact(self) -> bool:
        """True when the window shows the compact (tabbed) arrangement."""
        return self.body.is_compact()

    def select_tab(self, name: str) -> bool:
        """Show the tab whose title is `name` (case-insensitive); False when there is none."""
        return self.layout_control.select_tab(name)

    def tab_names(self) -> list[str]:
        return self.layout_control.tab_names()

    def show_startup_error(self, text: str) -> None:
        self.startup_label.setText(text)
        self.startup_label.setVisible(bool(text))

    def show_profile_problems(self, problems: list[str]) -> None:
        """Broken, duplicate or shadowing profile files (the store's `FILE: FIELD: problem`
        lines): the first on screen, all of them in the tooltip; the files stay untouched."""
        if not problems:
            self.startup_label.setToolTip("")
            return
        more = f" (and {len(problems) - 1} more: see the tooltip)" if len(problems) > 1 else ""
        note = f"Profile file problem: {problems[0]}{more}"
        self.show_startup_error(f"{self.lifecycle.startup_error} {note}".strip())
        self.startup_label.setToolTip("\n".join(problems))

    def show_motion_page(self, live: bool) -> None:
        if self.motion_panel is None:
            return
        note = self.lifecycle.motion_note
        if self.motion_message.text() != note:
            self.motion_message.setText(note)
        index = 1 if live else 0
        if self.motion_stack.currentIndex() != index:
            self.motion_stack.setCurrentIndex(index)

    def save_settings(self) -> None:
        if not self.keep_settings:
            return
        try:
            save_settings(self.settings, self._settings_file)
        except OSError as exc:
            self.statusBar().showMessage(f"settings not saved: {exc}", STATUS_MESSAGE_MS)

    # ------------------------------------------------------------------ operator commands
    def estop(self) -> None:
        core = self.core
        if core is None or not self._core_alive(core):
            # Nothing was sent: say so instead of claiming an effect.
            self.statusBar().showMessage(
                "E-STOP: NO CONTROL CORE, nothing was sent. Disarm the vehicle another way!",
                STATUS_MESSAGE_MS,
            )
            return
        core.estop("gui")
        # Only the vehicle's heartbeat confirms the disarm; refresh() says when it does.
        self._estop_pending_note = True
        self.statusBar().showMessage(ESTOP_SENT_TEXT)

    def engage(self) -> None:
        if self.core is None or not self._core_alive(self.core):
            self.statusBar().showMessage("engage: NO CONTROL CORE", STATUS_MESSAGE_MS)
            return
        result = self.core.engage()
        status = getattr(result, "status", "")
        reason = getattr(result, "reason", "")
        # The neutral check's refusal stays on the banner until the state changes.
        self._engage_note = reason if status in ("refused", "pending") else ""
        self._engage_note_from_engage = True
        self._engage_note_until = time.monotonic() + ENGAGE_NOTE_S
        if status == "refused":
            self.statusBar().showMessage(f"engage refused: {reason}", STATUS_MESSAGE_MS)

    def set_flight_mode(self, name: str) -> None:
        """Ask the vehicle for a flight mode now; its ack arrives as a "command_result"."""
        if self.core is None or not self._core_alive(self.core):
            text = f"mode {name}: NO CONTROL CORE, nothing was sent"
        else:
            # Through the authority: refused (unknown name, no vehicle...) with the reason.
            result = self.core.set_mode(name)
            if getattr(result, "status", "") == "refused":
                text = f"mode {name} refused: {result.reason}"
            else:
                text = f"mode {name.upper()} asked: waiting for the vehicle's answer"
        self.connections.set_mode_status(text)
        self.statusBar().showMessage(text, STATUS_MESSAGE_MS)

    def set_motion_preset(self, name: str) -> None:
        if self.core is None:
            return
        try:
            self.core.set_motion_preset(name)
        except ValueError as exc:
            self.statusBar().showMessage(f"motion preset: {exc}", STATUS_MESSAGE_MS)
            return
        self.statusBar().showMessage(f"motion preset: {name}", STATUS_MESSAGE_MS)

    def input_failed(self, message: str) -> None:
        self.show_startup_error(f"The input thread stopped: {message}. Press Look again.")

    def _log_folder(self) -> Path:
        """Where session logs go: --log-dir, else the remembered folder, else the default."""
        if self.options.log_dir is not None:
            return Path(self.options.log_dir)
        if self.settings.log_dir:
            return Path(self.settings.log_dir).expanduser()
        return xdg.data_dir() / "sessions"  # the session log's own default

    def _log_folder_chosen(self, path: Path) -> None:
        self.settings.log_dir = str(path)
        self.save_settings()
        self.statusBar().showMessage(f"session logs go to {path}", STATUS_MESSAGE_MS)

    def start_log(self) -> None:
        if self.core is None:
            return
        path = self.core.start_log(self.log_panel.folder())
        if path is not None:
            self.statusBar().showMessage(f"logging to {path}", STATUS_MESSAGE_MS)

    def _command(self, name: str) -> None:
        if self.core is None:
            self.statusBar().showMessage(f"{name}: NO CONTROL CORE", STATUS_MESSAGE_MS)
            return
        result = getattr(self.core, name)()
        # The authority's refusals (arm with a device lost, no heartbeat...) are shown.
        if getattr(result, "status", "") == "refused":
            what = name.replace("_", " ")
            self.statusBar().showMessage(f"{what} refused: {result.reason}", STATUS_MESSAGE_MS)

    def _on_core_event(self, kind: str, payload: object) -> None:
        if self.idle:
            self.wake()  # a state change is shown now, not at the idle rate
        if kind == "statustext":  # the vehicle's words: shown, never obeyed (printable)
            text = printable(getattr(payload, "text", str(payload)))
            held = self._events.vehicle_lines.held_back()
            more = f" ({more_messages(held)} not shown)" if held else ""
            self.statusBar().showMessage(f"vehicle: {text}{more}", STATUS_MESSAGE_MS)
        elif kind == "command_result":
            if isinstance(payload, tuple) and payload and payload[0] == "force_disarm":
                return  # an ack is no proof (any GCS's, or spoofed): the heartbeat says it
            self.statusBar().showMessage(printable(_command_text(payload)), STATUS_MESSAGE_MS)
            if isinstance(payload, tuple) and payload[0] == "set_mode":
                self.connections.set_mode_status(printable(getattr(payload[1], "text", payload[1])))
            elif isinstance(payload, str):  # a refusal before sending (unknown mode name)
                self.connections.set_mode_status(printable(payload))
        elif kind == "mode_request" and isinstance(payload, tuple) and len(payload) == 2:
            asked, name = payload
            text = f"asking the vehicle for mode {name}" + (f" ({asked})" if asked != name else "")
            self.connections.set_mode_status(text)
            self.statusBar().showMessage(text, STATUS_MESSAGE_MS)
        elif kind == "log_error":
            self.statusBar().showMessage(f"session log: {payload}", STATUS_MESSAGE_MS)
        elif kind == "notice":  # the authority's refusals, said when they change
            self.statusBar().showMessage(printable(payload), STATUS_MESSAGE_MS)
        elif kind == "transition" and isinstance(payload, tuple) and len(payload) == 3:
            if self._estop_pending_note:
                return  # "E-STOP sent: waiting for the vehicle..." stays until it confirms
            old, new, reason = payload
            self.statusBar().showMessage(
                f"{getattr(old, 'value', old)} → {getattr(new, 'value', new)}: {reason}",
                STATUS_MESSAGE_MS,
            )
        elif kind in VEHICLE_EVENTS:
            if self._estop_pending_note:
                return  # the e-stop's own confirmation comes first
            text = str(payload)
            prefix = VEHICLE_EVENTS[kind]
            if prefix and not text.lower().startswith(prefix):
                text = f"{prefix}: {text}"
            self.statusBar().showMessage(text, STATUS_MESSAGE_MS)
        elif kind == "device":
            info = getattr(payload, "info", None)
            name = info.identity.name if info is not None else getattr(payload, "device_id", "")
            self.statusBar().showMessage(
                f"device {name}: {getattr(payload, 'kind', '')}", STATUS_MESSAGE_MS
            )

    # ------------------------------------------------------------------ calibration / tuning
    def open_calibration(self, device_id: str) -> None:
        from app.widgets.calibration_wizard import CalibrationWizard

        core = self.core
        if core is None:
            return
        # Calibration holds the controls: the authority disengages first, or refuses while
        # the vehicle is armed, and the pilot sees why.
        hold = core.hold_for_calibration("wizard")
        if not hold.ok:
            self.statusBar().showMessage(f"calibration refused: {hold.reason}", STATUS_MESSAGE_MS)
            self._engage_note = f"calibration refused: {hold.reason}"
            self._engage_note_from_engage = False
            self._engage_note_until = time.monotonic() + ENGAGE_NOTE_S
            return
        wizard = CalibrationWizard(core, device_id, parent=self)
        wizard.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        wizard.finished.connect(lambda _result: core.release_calibration("wizard"))
        wizard.profile_saved.connect(
            lambda path: self.statusBar().showMessage(f"profile saved: {path}", STATUS_MESSAGE_MS)
        )
        wizard.show()
        self.wizard = wizard

    def _tuning_changed(self, device_id: str, code: int, config: Any) -> None:
        if self.core is not None:
            self.core.pipeline.update_axis_config(device_id, code, config)

    def _tuning_save(self, path: object) -> None:
        self.statusBar().showMessage(f"profile saved: {path}", STATUS_MESSAGE_MS)

    # ------------------------------------------------------------------ playback
    def open_playback(self, path: Path) -> None:
        from app.widgets.playback import LogPlayback, PlaybackError

        try:
            self.playback = LogPlayback.open(path)
        except PlaybackError as exc:
            self.statusBar().showMessage(str(exc), STATUS_MESSAGE_MS)
            return
        self.plot.clear()
        self.statusBar().showMessage(
            f"playing back {path} ({self.playback.duration_s:.1f} s)", STATUS_MESSAGE_MS
        )
        self.timer.start()

    def close_playback(self) -> None:
        self.playback = None
        self.plot.clear()

    def _play_toggled(self, playing: bool) -> None:
        if self.playback is not None:
            self.playback.set_playing(playing, time.monotonic())

    def _seek(self, position_s: float) -> None:
        if self.playback is not None:
            self.playback.seek(position_s, time.monotonic())
            self.plot.clear()

    # ------------------------------------------------------------------ refresh (60 Hz)
    def refresh(self) -> None:
        """Read the latest snapshot (or the playback position) and update every instrument."""
        self.refresh_count += 1
        if self.playback is not None:
            self._refresh_playback()
        core = self.core
        if core is None or not self._core_alive(core):
            if self.idle:
                self.wake()  # NO CONTROL CORE is shown at once
            if self.playback is None or core is not None:
                self._show_no_core(core)
            return
        snap = core.snapshot()
        self._blanked = False
        self.pace.core_seen(core)
        if self.playback is None:
            self._refresh_controls(snap)
        self._refresh_devices(snap.devices)
        # Identify: a device that moves flashes its row (compared at 10 Hz inside the panel).
        self.devices.note_activity(snap.axes, snap.devices, time.monotonic())
        state = snap.safety_state.value
        if state != self._last_state:
            self._last_state = state
            if state != "DISENGAGED":
                self._engage_note = ""
        if self._engage_note and time.monotonic() > self._engage_note_until:
            self._engage_note = ""
        control = getattr(snap, "control", None)
        if self._engage_note_from_engage and control is not None and control.engage_allowed:
            self._engage_note = ""  # the refusal's cause is gone (the throttle is at zero now)
        reason = self._engage_note or snap.safety_reason
        if control is not None and not self._engage_note:
            # Engaged, how it came about ("neutral check passed") is history: the status bar
            # said it once; the banner keeps what is true now.
            past = "" if state == "ENGAGED" else snap.safety_reason
            reason = " — ".join(
                part for part in (past, control.estop_detail, control.next_step) if part
            )
        self._show_state(state, reason, snap.vehicle)
        self.alarm_wiring.refresh(snap)
        if control is not None:
            self._show_control(control)
        self.vehicle.set_vehicle(snap.vehicle)
        # In flight a tuning change is refused or staged (a stale "armed" still counts).
        self.tuning.set_armed(snap.vehicle.armed)
        self.mapping.refresh(core, snap)  # the same rule; works only while its tab is shown
        self._show_vehicle_status(snap.vehicle, control)
        self._refresh_mode_names(core, snap.vehicle)
        stats = snap.link
        if stats is not None and self.pace.numbers_due():
            self.link.set_values(
                p50_ms=stats.latency_p50_ms,
                p99_ms=stats.latency_p99_ms,
                send_rate_hz=stats.send_rate_hz,
                frames_sent=stats.frames_sent,
                bad_datagrams=stats.bad_datagrams,
                url=snap.link_url,
            )
            self.vehicle.set_latency(stats.latency_p50_ms, stats.latency_p99_ms)
        status = snap.log
        if status is not None:
            self.log_panel.set_log_status(
                active=status.active,
                path=status.path,
                rows_written=status.rows_written,
                rows_dropped=status.rows_dropped,
                error=status.error or "",
            )
            if status.error and status.error != self._last_log_error:
                self.statusBar().showMessage(f"session log: {status.error}", STATUS_MESSAGE_MS)
            self._last_log_error = status.error or ""
        if self.motion_panel is not None:
            self.show_motion_page(snap.motion is not None)
            if snap.motion is not None and self.motion_panel.isVisible():
                self.motion_panel.update_snapshot(snap.motion)
        if self.refresh_count % PLOT_DIVIDER == 1:
            self.tuning.refresh(snap)
        self.pace.pace(snap)

    # ------------------------------------------------------------------ refresh rate
    @property
    def idle(self) -> bool:
        """The refresh runs at the idle rate: nothing moves (app.window_pace)."""
        return self.pace.idle

    def wake(self) -> None:
        """Back to the full refresh rate now."""
        self.pace.wake()

    def _refresh_mode_names(self, core: Any, vehicle: Any) -> None:
        """The mode combos list the names of the vehicle's autopilot (the link's tables), once
        its heartbeat said which; looked up only when the vehicle changes."""
        key = (id(core), vehicle.autopilot, vehicle.system_id)
        if key == self._mode_names_key:
            return
        self._mode_names_key = key
        link = getattr(core, "link", None)
        names = getattr(link, "mode_names", None)
        self.connections.set_mode_names(list(names()) if callable(names) else [])
        self.mapping.set_mode_names(list(names()) if callable(names) else [])

    # ------------------------------------------------------------------ the authority's view
    def _core_alive(self, core: Any) -> bool:
        """A core whose input loop runs (or one just started, still bringing it up)."""
        return self.lifecycle.alive(core, CORE_START_GRACE_S)

    def _show_control(self, control: Any) -> None:
        """Engage / Arm enabled only when the authority would take them, the blocker as the
        tooltip; the e-stop's status message says what the vehicle confirmed."""
        # Every refresh: the banner's own set_state() may have re-enabled them meanwhile.
        banner = self.banner
        can_engage = control.engage_allowed and control.state.value == "DISENGAGED"
        if banner.engage_button.isEnabled() != can_engage:
            banner.engage_button.setEnabled(can_engage)
        # Arm: the button, F7 and the mapped buttons follow the authority's one rule.
        banner.set_arm_status(
            control.arm_allowed, control.arm_blocker, getattr(control, "arm_pending", "")
        )
        key = control.engage_blocker
        if key != self._control_key:
            self._control_key = key
            banner.engage_button.setToolTip(control.engage_blocker or "Engage (neutral check)")
        if self._estop_pending_note and control.estop_detail.startswith(
            ("vehicle disarmed", "link lost")
        ):
            self._estop_pending_note = False
            self.statusBar().showMessage(f"E-STOP: {control.estop_detail}", STATUS_MESSAGE_MS)

    def _show_state(self, state: str, reason: str, vehicle: Any) -> None:
        """The banner's two facts: the authority's state and the vehicle's armed state from its
        heartbeat ("ENGAGED · ARMED"); a stale heartbeat says how old it is."""
        note = ""
        now_ns = time.monotonic_ns()
        if not vehicle.fresh("armed", now_ns):
            age = vehicle.age_s("armed", now_ns)
            note = "no heartbeat heard yet" if age is None else f"last heard {age:.0f} s ago"
        # The reason may quote the vehicle (an e-stop denied "by the vehicle: <its words>").
        self.banner.set_state(state, printable(reason), armed=vehicle.armed, armed_note=note)

    def _show_vehicle_status(self, vehicle: Any, control: Any) -> None:
        text = getattr(control, "vehicle_text", "") if control is not None else ""
        if not text:
            text = (
                f"system {vehicle.system_id} ({vehicle.autopilot})"
                if vehicle.system_id
                else "no vehicle heard"
            )
        others = getattr(control, "other_vehicles", 0) if control is not None else 0
        if others:
            text += f"; {others} other vehicle{'s' if others > 1 else ''} heard, not flown"
        text = f"vehicle: {text}"
        if self.vehicle_status.text() != text:
            self.vehicle_status.setText(text)

    def choose_vehicle(self, system_id: int | None) -> None:
        """The vehicle choice: ask the core to fly this system id (None: the first autopilot
        heard). The authority refuses it while engaged; its answer is shown."""
        core = self.core
        if core is None:
            self.statusBar().showMessage("vehicle choice: NO CONTROL CORE", STATUS_MESSAGE_MS)
            return
        result = core.select_vehicle(system_id)
        text = getattr(result, "reason", "") or str(result)
        what = "first vehicle heard" if system_id is None else f"system {system_id}"
        refused = getattr(result, "status", "") == "refused"
        self.statusBar().showMessage(
            f"vehicle {what}: {'refused: ' if refused else ''}{text}", STATUS_MESSAGE_MS
        )

    def _arm_key_down(self) -> None:
        """F7 pressed: the hold starts when the authority allows arming; otherwise say why."""
        button = self.banner.arm_button
        if not button.isEnabled():
            self.statusBar().showMessage(f"arm not possible: {button.toolTip()}", STATUS_MESSAGE_MS)
            return
        button.begin_hold()

    def show_demo_state(self, flying: bool) -> None:
        """The Devices panel's demo button says what a press does: fly it, or stop it."""
        from app.core_lifecycle import FLY_DEMO_TEXT, STOP_DEMO_TEXT

        button = self.devices.demo_button
        # While it flies, Stop is Look again (back to the devices): one button, not two.
        self.devices.rescan_button.setVisible(not flying)
        text = STOP_DEMO_TEXT if flying else FLY_DEMO_TEXT
        if button.text() != text:
            button.setText(text)
            button.setToolTip(
                "Stop the demo pilot and go back to your devices (the built-in vehicle restarts "
                "on the ground)"
                if flying
                else "Fly the scripted demo pilot (against the built-in vehicle it engages and "
                "arms by itself; on a real link it never does)"
            )

    def _show_no_core(self, core: Any) -> None:
        """No core, or a dead one: say so, blank every readout, disable what needs a core."""
        why = (
            "the cockpit could not start — see the message above; fix it in Connections"
            if core is None
            else "the control core stopped — press Look again or Apply in Connections"
        )
        if core is not None and not self._blanked:
            # Its input loop is gone but its link may still repeat the last sticks: stop them.
            core.safety.disengage("input loop stopped")
        self.banner.set_state(NO_CORE_STATE, f"No stick commands are sent: {why}", armed=None)
        self.banner.set_arm_status(False, "no control core")
        self.vehicle_status.setText("vehicle: none (no control core)")
        for button in (self.banner.disarm_button,):
            if button.isEnabled():
                button.setEnabled(False)
        self._control_key = ()
        if self._blanked:
            return
        self._blanked = True
        for bar in self.bars.values():
            bar.set_value(0.0)
            bar.set_present(False)
        self._present_roles = frozenset()
        self.stick.set_position(0.0, 0.0)
        self.pedals.set_values(0.0)
        self.devices.set_rows([])
        self._devices_key = ()
        self.devices.set_empty_text(f"No control core: {why}.")
        for panel in (self.vehicle, self.link):
            for label in getattr(panel, "values", {}).values():
                setter = getattr(label, "set_text", None) or label.setText
                setter(BLANK)

    def _refresh_controls(self, snap: Any) -> None:
        frame = snap.frame
        if frame is None:
            return
        values = {
            "roll": frame.roll,
            "pitch": frame.pitch,
            "yaw": frame.yaw,
            "throttle": frame.throttle,
            "toe_brake_left": frame.toe_brake_left,
            "toe_brake_right": frame.toe_brake_right,
        }
        self._show_controls(values, snap.dead_zones)
        role = self.plot.axis()
        self.plot.append(snap.t_ns / 1e9, frame.normalised.get(role, values[role]), values[role])
        if self.refresh_count % PLOT_DIVIDER == 0:
            self.plot.redraw(snap.t_ns / 1e9)

    def _show_controls(self, values: dict[str, float], dead_zones: dict[str, float]) -> None:
        for role, bar in self.bars.items():
            bar.set_value(values[role])
        self.stick.set_position(values["roll"], values["pitch"])
        self.stick.set_dead_zone(dead_zones.get("roll", 0.0), dead_zones.get("pitch", 0.0))
        self.pedals.set_values(values["yaw"], values["toe_brake_left"], values["toe_brake_right"])

    def _refresh_devices(self, devices: tuple) -> None:
        key = tuple(
            (d.device_id, d.profile_name, d.state, d.roles, getattr(d, "profile_origin", ""))
            for d in devices
        )
        if key == self._devices_key:
            return
        self._devices_key = key
        rows = [
            DeviceRow(
                device_id=d.device_id,
                name=d.info.identity.name,
                kind=d.info.kind.value,
                profile=d.profile_name or "generic",
                state=d.state,
                usb_id=d.info.identity.usb_id,
                node=d.info.path,
                phys=d.info.identity.phys,
                origin=getattr(d, "profile_origin", ""),
            )
            for d in devices
        ]
        self.devices.set_rows(rows)
        present = frozenset(r for d in devices if d.state == "connected" for r in d.roles)
        self._set_present_roles(present)
        self.tuning.set_devices(devices)

    def _set_present_roles(self, present: frozenset[str]) -> None:
        if present == self._present_roles:
            return
        self._present_roles = present
        for role, bar in self.bars.items():
            bar.set_present(role in present)
            if role in TOE_BRAKES:
                bar.setVisible(role in present)
        self.pedals.set_has_brakes(any(r in present for r in TOE_BRAKES))

    def _refresh_playback(self) -> None:
        pb = self.playback
        assert pb is not None
        now = time.monotonic()
        pb.advance(now)
        values = pb.values_at_position()
        self._show_controls(values, {})
        self._set_present_roles(pb.roles_present())
        if self.refresh_count % PLOT_DIVIDER == 0:
            self.plot.show_window(*pb.window(self.plot.axis(), self.plot.seconds()))
        self.log_panel.set_playback(
            path=pb.path, duration_s=pb.duration_s, position_s=pb.position_s, playing=pb.playing
        )
        if self.core is None:
            self.banner.set_state(pb.safety_at_position(), "playback")

    def _plot_axis_changed(self, role: str) -> None:
        self.settings.plot_axis = role

    # ------------------------------------------------------------------ shutdown
    def closeEvent(self, event: QCloseEvent) -> None:
        self.timer.stop()
        self.alarm_wiring.silence()  # silences a tone still repeating
        self._every_window.remove()
        self.arm_key.remove()
        self.settings.geometry = bytes(self.saveGeometry().toHex()).decode("ascii")
        self.save_settings()
        self.stop_core()
        super().closeEvent(event)
