"""The cockpit's main window: every instrument, the safety controls and the E-STOP, fed from the
control core's latest snapshot on a 60 Hz timer.

The window owns one `CockpitCore` at a time (rebuilt when the connection or the sources change)
and runs its input loop in `app.threads.InputThread`. It never sits on the control path: it only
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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from PySide6.QtCore import QObject, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QCloseEvent, QIcon
from PySide6.QtWidgets import (
    QFrame,
    QGroupBox,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QPushButton,
    QScrollArea,
    QSplitter,
    QStackedWidget,
    QTabWidget,
    QVBoxLayout,
    QWidget,
)

from app.core import xdg
from app.core.types import ROLES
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
    StateBanner,
)
from app.widgets.stick_view import StickView
from app.widgets.vehicle_panel import VehiclePanel

log = logging.getLogger(__name__)

REFRESH_HZ = 60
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
NO_MOTION_TEXT = "No motion platform configured — set one in Connections."
MINIMUM_SIZE = (1024, 600)  # a 7" cockpit panel
ENGAGE_NOTE_S = 8.0  # how long a refused engage's reason stays on the banner
NO_CORE_STATE = "NO CONTROL CORE"
# A core just started has no input loop for a moment: not "dead" within this grace.
CORE_START_GRACE_S = 2.0
ESTOP_SENT_TEXT = "E-STOP sent: waiting for the vehicle to confirm disarm"
# With the demo pilot and no mode chosen, as the bridge does: its circuit needs the sticks'
# throttle (PX4's default Position mode holds altitude instead, so it climbed only 3-4 m).
DEMO_MODE_TEXT = (
    "demo pilot: asking the vehicle for its manual-throttle mode (PX4 STABILIZED / ArduPilot "
    "STABILIZE); choose another under Connections → Mode at connect"
)
BLANK = "—"


@dataclass(frozen=True, slots=True)
class StartOptions:
    """How the window starts its core (from the command line)."""

    sources: tuple[str, ...] = ("evdev",)
    fly: bool = False  # engage and arm automatically once neutral (`--demo` implies it)
    log_dir: Path | None = None
    mavlink: str | None = None  # overrides the remembered connection for this run only
    motion_out: str | None = None  # overrides the remembered motion output for this run only
    motion_config: str | None = None  # overrides the remembered motion config for this run only
    # No device found and the built-in vehicle in use: fly the demo pilot instead (bare start).
    demo_fallback: bool = False


class _VerticalScroll(QScrollArea):
    """A tab page that scrolls up and down only: a tall panel scrolls on a 600-pixel screen
    instead of squeezing its fields on top of each other, while its width still counts in the
    layout (no sideways scrolling of a panel that is merely wide)."""

    respect_width = True  # wide layout: the column grows to the page; compact: it scrolls

    def set_respect_width(self, respect: bool) -> None:
        self.respect_width = respect
        policy = (
            Qt.ScrollBarPolicy.ScrollBarAlwaysOff
            if respect
            else Qt.ScrollBarPolicy.ScrollBarAsNeeded
        )
        self.setHorizontalScrollBarPolicy(policy)
        self.updateGeometry()

    def minimumSizeHint(self) -> QSize:
        page = self.widget()
        if not self.respect_width or page is None:
            return QSize(120, 120)
        bar = self.verticalScrollBar().sizeHint().width()
        return QSize(page.minimumSizeHint().width() + bar + 2 * self.frameWidth(), 120)


def _scrolled(page: QWidget) -> QScrollArea:
    area = _VerticalScroll()
    area.setWidget(page)
    area.setWidgetResizable(True)
    area.setFrameShape(QFrame.Shape.NoFrame)
    area.set_respect_width(True)
    return area


class CoreEvents(QObject):
    """Carries the core's listener callbacks (other threads) into the GUI thread as a signal."""

    event = Signal(str, object)

    def __call__(self, kind: str, payload: object) -> None:
        # Emitting from a non-GUI thread: Qt queues it to this object's (the GUI) thread.
        self.event.emit(kind, payload)


def _command_text(payload: object) -> str:
    """('arm', CommandResult(text='arming accepted: ...')) → 'arm: arming accepted: ...'."""
    if isinstance(payload, tuple) and len(payload) == 2:
        name, result = payload
        return f"{name}: {getattr(result, 'text', result)}"
    return str(getattr(payload, "text", payload))


def _connection_error(url: str) -> str:
    """What is wrong with a MAVLink URL, in words ("" = fine or empty: the built-in vehicle)."""
    if not url or not url.strip():
        return ""
    from app.core.link import validate_connection

    # Pure: it opens nothing, and returns the problem in words (None = it can be tried).
    return validate_connection(url.strip()) or ""


def _default_core_factory(config: Any) -> Any:
    from app.core.engine import CockpitCore

    return CockpitCore(config)


class MainWindow(QMainWindow):
    """`core_factory(CoreConfig) -> CockpitCore`; tests may pass their own."""

    core_started = Signal()

    def __init__(
        self,
        settings: GuiSettings,
        options: StartOptions | None = None,
        *,
        core_factory: Callable[[Any], Any] = _default_core_factory,
        settings_file: Path | None = None,
        alarm_player: Any | None = None,
    ) -> None:
        super().__init__()
        self.settings = settings
        self.options = options or StartOptions(sources=tuple(settings.sources))
        self._core_factory = core_factory
        self._settings_file = settings_file
        self.keep_settings = True  # False: nothing is written (a --screenshot run)
        self.core: Any | None = None
        self.input_thread: Any | None = None
        self._sources: tuple[str, ...] = self.options.sources
        self._fly = self.options.fly
        self._startup_error = ""
        self._motion_note = NO_MOTION_TEXT
        self._present_roles: frozenset[str] = frozenset()
        self._devices_key: tuple = ()
        self._last_log_error = ""
        self._engage_note = ""
        self._engage_note_from_engage = False  # the note is the neutral check's refusal
        self._engage_note_until = 0.0
        self._last_state = ""
        self._core_started_at = 0.0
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
        self._build()
        self._events = CoreEvents(self)
        self._events.event.connect(self._on_core_event)

        self._build_shortcuts()
        self._build_alarm(alarm_player)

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

        self.startup_label = QLabel()
        self.startup_label.setObjectName("startupError")
        self.startup_label.setWordWrap(True)
        self.startup_label.hide()

        self.devices = DevicesPanel()
        self.devices.demo_requested.connect(self.fly_demo)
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
        self.tabs = QTabWidget()
        self._tab_chosen = False  # --tab or a click: the compact layout keeps that tab
        self.tabs.tabBarClicked.connect(lambda _index: setattr(self, "_tab_chosen", True))
        self.tabs.setObjectName("mainTabs")
        self.tabs.setUsesScrollButtons(False)  # a tab that does not fit is a layout bug
        self.tabs.addTab(_scrolled(self.tuning), "Tuning")
        self.tabs.addTab(_scrolled(self.connections), "Connections")
        self.tabs.addTab(_scrolled(self.log_panel), "Session log")
        self.motion_panel = self._make_motion_panel()
        if self.motion_panel is not None:
            self.tabs.addTab(_scrolled(self._motion_tab(self.motion_panel)), "Motion")

        self.devices_group = self._group("Devices", self.devices)
        self.controls_group = self._group("Controls", controls)
        self.plot_group = self._group("Input vs output", self.plot)
        self.vehicle_group = self._group("Vehicle", self.vehicle)
        self.link_group = self._group("Link", self.link)
        self.side_tabs = QTabWidget()  # the compact layout's left column
        self.side_tabs.setObjectName("sideTabs")
        self.side_tabs.setUsesScrollButtons(False)
        self.body = ResponsiveBody(self._wide_page(), self._compact_page(), self._arrange)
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

        self.estop_action = application_shortcut(self, "E-STOP", ESTOP_SHORTCUT, self.estop)
        self.ack_action = application_shortcut(
            self, "Acknowledge alarm", ACK_SHORTCUT, self.acknowledge_alarm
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
        # Arming by key is a hold, like the button: F7 down starts the fill, up cancels it.
        self.arm_key = KeyHold(
            self,
            ARM_SHORTCUT,
            self.banner.arm_button.begin_hold,
            self.banner.arm_button.cancel_hold,
        )
        self.mute_action = QAction("Mute alarm sound", self)
        self.mute_action.setCheckable(True)
        self.mute_action.setChecked(self.settings.alarm_muted)
        self.mute_action.toggled.connect(self.set_alarm_muted)
        self.shortcuts_action = window_shortcut(
            self, "Keyboard shortcuts…", HELP_SHORTCUT, self.show_shortcuts
        )
        cockpit = self.menuBar().addMenu("&Cockpit")
        for action in (
            self.engage_action,
            self.disengage_action,
            self.disarm_action,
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

    def _build_alarm(self, player: Any | None) -> None:
        """The alarm follows the core's state (app.alarm.alarm_for); the tone repeats until
        acknowledged (banner click or ACK_SHORTCUT); mutable from the Alarm menu."""
        from app.alarm import AlarmController, SystemPlayer

        self.alarm = AlarmController(
            player if player is not None else SystemPlayer(),
            muted=self.settings.alarm_muted,
            parent=self,
        )
        self.alarm.changed.connect(self.banner.set_alarm)
        self.alarm.notice.connect(self._alarm_notice)
        self.banner.acknowledge_requested.connect(self.acknowledge_alarm)
        # Stays in the status bar's corner (a transition message would overwrite a plain one).
        self.alarm_status = QLabel()
        self.alarm_status.setObjectName("alarmStatus")
        self.statusBar().addPermanentWidget(self.alarm_status)
        self._no_alarm_sound = ""
        self._show_alarm_status()

    def _alarm_notice(self, text: str) -> None:
        self._no_alarm_sound = text
        # The corner keeps it; the message line only when free, so it never hides what the
        # safety authority says (the e-stop's "vehicle disarmed (seen in its heartbeat)").
        if not self.statusBar().currentMessage():
            self.statusBar().showMessage(text, STATUS_MESSAGE_MS)
        self._show_alarm_status()

    def _show_alarm_status(self) -> None:
        if self.settings.alarm_muted:
            text, tip = "alarm sound muted", "Alarm → Mute alarm sound turns it back on"
        elif self._no_alarm_sound:
            text, tip = "no alarm sound", self._no_alarm_sound
        else:
            text, tip = "", ""
        self.alarm_status.setText(text)
        self.alarm_status.setToolTip(tip)
        self.alarm_status.setVisible(bool(text))

    def acknowledge_alarm(self) -> None:
        self.alarm.acknowledge()

    def set_alarm_muted(self, muted: bool) -> None:
        self.settings.alarm_muted = muted
        self.alarm.set_muted(muted)
        self._show_alarm_status()
        self._save_settings()

    def _refresh_alarm(self, snap: Any) -> None:
        from app.alarm import alarm_for

        self.alarm.update(alarm_for(snap))

    # ------------------------------------------------------------------ layout: wide / compact
    def _wide_page(self) -> QWidget:
        """Three columns: devices + controls | plot + tabs | vehicle + link."""
        self._columns: list[QVBoxLayout] = []
        self._wide_split = QSplitter(Qt.Orientation.Horizontal)
        for stretch in (4, 4, 3):
            holder = QWidget()
            column = QVBoxLayout(holder)
            column.setContentsMargins(0, 0, 0, 0)
            self._columns.append(column)
            self._wide_split.addWidget(holder)
            self._wide_split.setStretchFactor(self._wide_split.count() - 1, stretch)
        self._wide_split.setSizes([400, 400, 300])  # initial split in the 4 : 4 : 3 proportion
        return self._wide_split

    def _compact_page(self) -> QWidget:
        """Two columns of tabs: Controls / Devices / Link | Vehicle / Plot / Tuning / …"""
        self._compact_split = QSplitter(Qt.Orientation.Horizontal)
        self._compact_split.addWidget(self.side_tabs)
        self._compact_split.setStretchFactor(0, 3)
        return self._compact_split

    def _arrange(self, compact: bool) -> None:
        """Move the instrument groups into the compact tabs or the wide columns (called by
        ResponsiveBody when the window crosses the wide layout's minimum size)."""
        groups = (
            self.devices_group,
            self.controls_group,
            self.plot_group,
            self.vehicle_group,
            self.link_group,
        )
        current = self.tabs.currentWidget()
        for group in groups:
            for tabs in (self.side_tabs, self.tabs):
                index = tabs.indexOf(group)
                if index >= 0:
                    tabs.removeTab(index)
            for column in self._columns:
                column.removeWidget(group)
            group.setProperty("tabbed", compact)
            group.setTitle("" if compact else group.property("title_text"))
            group.style().unpolish(group)
            group.style().polish(group)
        self._columns[1].removeWidget(self.tabs)
        self.vehicle.set_compact(compact)
        for page in self.tabs.findChildren(_VerticalScroll):
            page.set_respect_width(not compact)
        if compact:
            self.side_tabs.addTab(self.controls_group, "Controls")
            self.side_tabs.addTab(self.devices_group, "Devices")
            self.side_tabs.addTab(self.link_group, "Link")
            self.tabs.insertTab(0, self.vehicle_group, "Vehicle")
            self.tabs.insertTab(1, self.plot_group, "Plot")
            self._compact_split.addWidget(self.tabs)
            self._compact_split.setStretchFactor(1, 7)
            # The bars need less room than the tabs' panels (the motion panel is wide).
            self._compact_split.setSizes([370, 630])
            if not self._tab_chosen:
                current = self.vehicle_group  # the horizon first, not the tuning form
        else:
            left, centre, right = self._columns
            # A third for the device list (a stick, a throttle and pedals show at 1440x900),
            # the tabs get the larger share so the tuning form rarely scrolls.
            left.addWidget(self.devices_group, 1)
            left.addWidget(self.controls_group, 2)
            centre.addWidget(self.plot_group, 2)
            centre.addWidget(self.tabs, 3)
            right.addWidget(self.vehicle_group, 4)
            right.addWidget(self.link_group, 1)
            for group in groups:
                group.show()
        if current is not None and self.tabs.indexOf(current) >= 0:
            self.tabs.setCurrentWidget(current)

    def is_compact(self) -> bool:
        """True when the window shows the compact (tabbed) arrangement."""
        return self.body.is_compact()

    def _show_tab(self, widget: QWidget) -> None:
        """Show the tab whose page is `widget` or holds it (pages sit in scroll areas)."""
        for index in range(self.tabs.count()):
            page = self.tabs.widget(index)
            if page is widget or page.isAncestorOf(widget):
                self.tabs.setCurrentIndex(index)
                return

    def _group(self, title: str, content: QWidget | QVBoxLayout) -> QGroupBox:
        box = QGroupBox(title)
        box.setProperty("title_text", title)  # the compact layout hides it (the tab says it)
        if isinstance(content, QWidget):
            layout = QVBoxLayout(box)
            layout.setContentsMargins(6, 6, 6, 6)
            layout.addWidget(content)
        else:
            content.setContentsMargins(6, 6, 6, 6)
            box.setLayout(content)
        return box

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

    def _motion_tab(self, panel: QWidget) -> QStackedWidget:
        """Page 0 says why there is no live motion data (none configured, or it failed to
        start); page 1 is the live panel. Never stale zeros."""
        self.motion_message = QLabel(NO_MOTION_TEXT)
        self.motion_message.setObjectName("motionMessage")
        self.motion_message.setWordWrap(True)
        self.motion_message.setAlignment(Qt.AlignmentFlag.AlignCenter)
        go = QPushButton("Open Connections")
        go.clicked.connect(lambda: self._show_tab(self.connections))
        message_page = QWidget()
        column = QVBoxLayout(message_page)
        column.addStretch(1)
        column.addWidget(self.motion_message)
        column.addWidget(go, 0, Qt.AlignmentFlag.AlignHCenter)
        column.addStretch(1)
        self.motion_stack = QStackedWidget()
        self.motion_stack.addWidget(message_page)
        self.motion_stack.addWidget(panel)
        return self.motion_stack

    def motion_live(self) -> bool:
        """True when the Motion tab shows the live panel (a motion output is running)."""
        return self.motion_panel is not None and self.motion_stack.currentIndex() == 1

    def select_tab(self, name: str) -> bool:
        """Show the tab whose title is `name` (case-insensitive); False when there is none."""
        for index in range(self.tabs.count()):
            if self.tabs.tabText(index).lower() == name.strip().lower():
                self.tabs.setCurrentIndex(index)
                self._tab_chosen = True
                return True
        return False

    def tab_names(self) -> list[str]:
        return [self.tabs.tabText(i) for i in range(self.tabs.count())]

    # ------------------------------------------------------------------ core lifecycle
    def start_core(self) -> bool:
        """(Re)build the core from the settings and sources; False (and a message in the window,
        no modal dialog) when it could not start. A part that fails is left out and said so in
        the window, the rest flies: a bad motion output → no motion platform; devices that
        cannot be opened → no sources (the vehicle link and the demo button still work)."""
        from app.core.engine import CoreConfig

        self.stop_core()
        s = self.settings
        o = self.options
        mavlink = o.mavlink if o.mavlink is not None else s.mavlink
        motion_out = (o.motion_out if o.motion_out is not None else s.motion_out).strip()
        motion_text = o.motion_config if o.motion_config is not None else s.motion_config
        motion_config = replace(s, motion_config=motion_text).motion_config_path()
        mode = s.mode.strip() or None
        demo_mode = mode is None and "demo" in self._sources
        if demo_mode:
            from app.core.link import MANUAL_THROTTLE

            mode = MANUAL_THROTTLE
        config = CoreConfig(
            sources=list(self._sources),
            mavlink=mavlink or None,
            protocol=s.protocol,
            send_mode=s.send_mode,
            rate_cap_hz=s.rate_cap_hz,  # None: the link's automatic cap (radio budget)
            keepalive_hz=s.keepalive_hz,
            fixed_hz=s.fixed_hz,
            signing_key_file=s.signing_key_path() if mavlink else None,
            mode=mode,
            log_dir=self.options.log_dir,
            motion_out=motion_out or None,
            motion_config=motion_config,
            auto_engage=self._fly,
            auto_arm=self._fly,
        )
        # --fly / the demo button: one-shot, for this core only (the authority arms once, on
        # its first engage). A later reconnect or rescan does not fly by itself again.
        self._fly = False
        core, ran, failures = self._start_first_that_works(config)
        errors = list(dict.fromkeys(str(exc) for _cfg, exc in failures))
        self._startup_error = " ".join(errors)
        # The motion output's own error: one that only attempts with the motion output raised.
        without_motion = {str(exc) for cfg, exc in failures if cfg.motion_out is None}
        motion_errors = [
            str(exc)
            for cfg, exc in failures
            if cfg.motion_out is not None and str(exc) not in without_motion
        ]
        self._motion_note = NO_MOTION_TEXT
        if core is None:
            if motion_out:
                self._motion_note = "Motion output not running: the cockpit could not start."
            self._show_startup_error(f"Cannot start: {self._startup_error}")
            self.timer.start()  # the refresh shows NO CONTROL CORE, never a stale state
            self.refresh()
            return False
        dropped = []
        if motion_out and ran.motion_out is None:
            dropped.append("without the motion platform")
            reason = motion_errors[0] if motion_errors else self._startup_error
            self._motion_note = (
                f"Motion output not running — {reason}\n"
                "Fix it in Connections; the cockpit flies without it."
            )
        if self._sources and not ran.sources:
            dropped.append("without input devices")
        if dropped:
            self._startup_error += f" Flying {' and '.join(dropped)}."
        self.core = core
        self._core_started_at = time.monotonic()
        self._show_startup_error(self._startup_error)
        self._show_profile_problems(core.profiles.problems)
        self._show_motion_page(core.snapshot().motion is not None)
        from app.threads import InputThread

        self.input_thread = InputThread(body=core.run_input, wake=core.wake)
        self.input_thread.failed.connect(self._input_failed)
        self.input_thread.start()
        self.tuning.set_core(core)
        self.timer.start()
        connected = f"connected to {core.link_url or 'the built-in vehicle'}"
        if demo_mode:
            connected += f"; {DEMO_MODE_TEXT}"
        self.statusBar().showMessage(connected, STATUS_MESSAGE_MS)
        self.core_started.emit()
        if not core.snapshot().devices:
            self._no_devices(core, config)
        return True

    def _start_first_that_works(self, config: Any) -> tuple[Any | None, Any, list[tuple]]:
        """Start `config`; on a CoreError try it without the motion output, then without the
        sources, then without both. Returns (core or None, the config that ran, and each failed
        attempt as (config, CoreError))."""
        from app.core.engine import CoreError

        attempts = [config]
        if config.motion_out:
            attempts.append(replace(config, motion_out=None))
        if config.sources:
            attempts.append(replace(config, sources=[]))
            if config.motion_out:
                attempts.append(replace(config, sources=[], motion_out=None))
        failures: list[tuple] = []
        for attempt in attempts:
            core = self._core_factory(attempt)
            # Listen before start: the first events (link up, the mode asked for and its
            # answer) come within milliseconds of it and must not be lost.
            core.add_listener(self._events)
            try:
                core.start()
            except CoreError as exc:
                core.stop()  # a half-started core (link, built-in vehicle) must not linger
                failures.append((attempt, exc))
                continue
            return core, attempt, failures
        return None, config, failures

    def _no_devices(self, core, config) -> None:
        """Say why no device is listed; on a bare start with the built-in vehicle, fall back to
        the demo pilot so the cockpit shows something flying."""
        reason = " ".join(core.startup_notes) or "No joystick, throttle or pedals found."
        self.devices.set_empty_text(reason)
        if self.options.demo_fallback and config.mavlink is None and "demo" not in self._sources:
            self.fly_demo()
            self._show_startup_error(
                f"{reason} Flying the demo pilot against the built-in vehicle; plug a device "
                "in and press Look again."
            )

    def stop_core(self) -> None:
        core, thread = self.core, self.input_thread
        self.core = None
        self.input_thread = None
        self.tuning.set_core(None)
        self._show_motion_page(False)
        self.alarm.update("")  # no core, no state to sound an alarm about
        if core is None:
            return
        if thread is not None and not thread.stop():
            log.error("input thread did not stop within its timeout")
        core.stop()

    def _show_startup_error(self, text: str) -> None:
        self.startup_label.setText(text)
        self.startup_label.setVisible(bool(text))

    def _show_profile_problems(self, problems: list[str]) -> None:
        """Broken, duplicate or shadowing profile files (the store's `FILE: FIELD: problem`
        lines): the first on screen, all of them in the tooltip; the files stay untouched."""
        if not problems:
            self.startup_label.setToolTip("")
            return
        more = f" (and {len(problems) - 1} more: see the tooltip)" if len(problems) > 1 else ""
        note = f"Profile file problem: {problems[0]}{more}"
        self._show_startup_error(f"{self._startup_error} {note}".strip())
        self.startup_label.setToolTip("\n".join(problems))

    def _show_motion_page(self, live: bool) -> None:
        if self.motion_panel is None:
            return
        if self.motion_message.text() != self._motion_note:
            self.motion_message.setText(self._motion_note)
        index = 1 if live else 0
        if self.motion_stack.currentIndex() != index:
            self.motion_stack.setCurrentIndex(index)

    def fly_demo(self) -> None:
        """The demo pilot with the built-in vehicle; engages and arms by itself once neutral."""
        self._sources = ("demo",)
        self._fly = True
        self.start_core()

    def rescan(self) -> None:
        self._sources = tuple(self.settings.sources) or ("evdev",)
        self._fly = False  # --fly and the demo's automatic engage never carry over to devices
        self.start_core()

    def apply_connection(self, settings: GuiSettings) -> None:
        """Connect with the new settings; they are saved only once the new connection came
        up. A bad URL is refused before the running connection is touched; a connection that
        fails to start brings the previous one back, and the reason is shown."""
        # The signing key: none with the built-in vehicle (it does not sign), and one that reads.
        key_errors = [p for p in settings.problems() if p.startswith("signing_key_file")]
        url_error = (
            _connection_error(settings.mavlink)
            or "".join(key_errors[:1])
            or settings.signing_key_problem()
        )
        if url_error:
            self.connections.set_status(f"not applied: {url_error}")
            self.statusBar().showMessage(f"connection not applied: {url_error}", STATUS_MESSAGE_MS)
            return
        previous = (self.settings, self.options)
        self.settings = settings
        self.options = replace(self.options, mavlink=None, motion_out=None, motion_config=None)
        if not self.start_core() or self.core is None:
            error = self._startup_error or self.startup_label.text()
            self.settings, self.options = previous
            restored = self.start_core()
            back = "; back on the previous connection" if restored else ""
            self.connections.set_status(f"not applied, not saved: {error}{back}")
            if restored:
                self._show_startup_error(f"New connection failed: {error}{back}.")
            return
        self._save_settings()
        status = f"connected: {self.core.link_url or 'built-in vehicle'} (saved)"
        if self.core.motion is not None:
            status += f"; motion output to {self.core.config.motion_out}"
        if self._startup_error:
            status += f". {self._startup_error}"
        self.connections.set_status(status)

    def _save_settings(self) -> None:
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
        elif self.core.set_mode(name) is None:
            return  # refused before sending: the core emitted the reason as a command_result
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

    def _input_failed(self, message: str) -> None:
        self._show_startup_error(f"The input thread stopped: {message}. Press Look again.")

    def _log_folder(self) -> Path:
        """Where session logs go: --log-dir, else the remembered folder, else the default."""
        if self.options.log_dir is not None:
            return Path(self.options.log_dir)
        if self.settings.log_dir:
            return Path(self.settings.log_dir).expanduser()
        return xdg.data_dir() / "sessions"  # the session log's own default

    def _log_folder_chosen(self, path: Path) -> None:
        self.settings.log_dir = str(path)
        self._save_settings()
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
        if kind == "statustext":
            text = getattr(payload, "text", str(payload))
            self.statusBar().showMessage(f"vehicle: {text}", STATUS_MESSAGE_MS)
        elif kind == "command_result":
            if isinstance(payload, tuple) and payload and payload[0] == "force_disarm":
                return  # an ack is no proof (any GCS's, or spoofed): the heartbeat says it
            self.statusBar().showMessage(_command_text(payload), STATUS_MESSAGE_MS)
            if isinstance(payload, tuple) and payload[0] == "set_mode":
                self.connections.set_mode_status(str(getattr(payload[1], "text", payload[1])))
            elif isinstance(payload, str):  # a refusal before sending (unknown mode name)
                self.connections.set_mode_status(payload)
        elif kind == "mode_request" and isinstance(payload, tuple) and len(payload) == 2:
            asked, name = payload
            text = f"asking the vehicle for mode {name}" + (f" ({asked})" if asked != name else "")
            self.connections.set_mode_status(text)
            self.statusBar().showMessage(text, STATUS_MESSAGE_MS)
        elif kind == "log_error":
            self.statusBar().showMessage(f"session log: {payload}", STATUS_MESSAGE_MS)
        elif kind == "notice":  # the authority's refusals, said when they change
            self.statusBar().showMessage(str(payload), STATUS_MESSAGE_MS)
        elif kind == "transition" and isinstance(payload, tuple) and len(payload) == 3:
            if self._estop_pending_note:
                return  # "E-STOP sent: waiting for the vehicle..." stays until it confirms
            old, new, reason = payload
            self.statusBar().showMessage(
                f"{getattr(old, 'value', old)} → {getattr(new, 'value', new)}: {reason}",
                STATUS_MESSAGE_MS,
            )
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
            if self.playback is None or core is not None:
                self._show_no_core(core)
            return
        snap = core.snapshot()
        self._blanked = False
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
        self.banner.set_state(state, reason, armed=snap.vehicle.armed)
        self._refresh_alarm(snap)
        if control is not None:
            self._show_control(control)
        self.vehicle.set_vehicle(snap.vehicle)
        self._refresh_mode_names(core, snap.vehicle)
        stats = snap.link
        if stats is not None:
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
            self._show_motion_page(snap.motion is not None)
            if snap.motion is not None and self.motion_panel.isVisible():
                self.motion_panel.update_snapshot(snap.motion)
        if self.refresh_count % PLOT_DIVIDER == 1:
            self.tuning.refresh(snap)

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

    # ------------------------------------------------------------------ the authority's view
    def _core_alive(self, core: Any) -> bool:
        """A core whose input loop runs (or one just started, still bringing it up)."""
        running = getattr(core, "running", True)
        return bool(running) or time.monotonic() - self._core_started_at < CORE_START_GRACE_S

    def _show_control(self, control: Any) -> None:
        """Engage / Arm enabled only when the authority would take them, the blocker as the
        tooltip; the e-stop's status message says what the vehicle confirmed."""
        # Every refresh: the banner's own set_state() may have re-enabled them meanwhile.
        banner = self.banner
        can_engage = control.engage_allowed and control.state.value == "DISENGAGED"
        if banner.engage_button.isEnabled() != can_engage:
            banner.engage_button.setEnabled(can_engage)
        if banner.arm_button.isEnabled() != control.arm_allowed:
            banner.arm_button.setEnabled(control.arm_allowed)
        key = (control.engage_blocker, control.arm_blocker)
        if key != self._control_key:
            self._control_key = key
            banner.engage_button.setToolTip(control.engage_blocker or "Engage (neutral check)")
            banner.arm_button.setToolTip(control.arm_blocker or "Arm the vehicle")
        if self._estop_pending_note and control.estop_detail.startswith(
            ("vehicle disarmed", "link lost")
        ):
            self._estop_pending_note = False
            self.statusBar().showMessage(f"E-STOP: {control.estop_detail}", STATUS_MESSAGE_MS)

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
        for button in (self.banner.arm_button, self.banner.disarm_button):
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
        self.alarm.update("")  # silences a tone still repeating
        self._every_window.remove()
        self.arm_key.remove()
        self.settings.geometry = bytes(self.saveGeometry().toHex()).decode("ascii")
        self._save_settings()
        self.stop_core()
        super().closeEvent(event)
