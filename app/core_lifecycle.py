"""The cockpit window's control core: build it from the settings and sources, start it (leaving
out a part that fails, and saying so), run its input loop on `app.threads.InputThread`, stop it,
and apply a new connection from the Connections tab.

`CoreLifecycle` owns the running `CockpitCore` and its input thread; `MainWindow.core` reads it.
It decides nothing about safety: the core's authority does. GUI thread only; never on the
control path (starting a core is the operator's request, not a frame).

A new connection is made before the old one is broken: Apply and reconnect starts the new core
while the running one keeps flying, and only swaps when the new one is up; when the new one
needs what the old one holds (the same MAVLink endpoint or motion port) and could not start
beside it, the old one is stopped first and comes back if the new one fails. While the vehicle
is armed, Apply and reconnect is refused (and so are Look again and the demo button on a real
link): restarting the link in the air is never one click. The demo pilot engages and arms by
itself only against the built-in vehicle (or with an explicit `--fly`), never on a real link.

A source that waits for a writer (`evemu:FIFO`, `evemu:-`) is not opened in the core's start:
`StreamOpener` opens it on its own thread (the wait for the writer and the evemu header, up to
STREAM_HEADER_TIMEOUT_S), the window says the source waits, and its device is added to the
running core when the header has come. Stopping the core calls the wait off.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import QObject, Qt, Signal, Slot

from app.settings import GuiSettings
from app.window_layout import NO_MOTION_TEXT

if TYPE_CHECKING:
    from app.main_window import MainWindow

log = logging.getLogger(__name__)

STATUS_MESSAGE_MS = 8000
# With the demo pilot and no mode chosen, as the bridge does: its circuit needs the sticks'
# throttle (PX4's default Position mode holds altitude instead, so it climbed only 3-4 m).
DEMO_MODE_TEXT = (
    "demo pilot: asking the vehicle for its manual-throttle mode (PX4 STABILIZED / ArduPilot "
    "STABILIZE); choose another under Connections → Mode at connect"
)
FLY_DEMO_TEXT = "Fly the demo pilot"
STOP_DEMO_TEXT = "Stop the demo pilot"
DEMO_FLYING_TEXT = (
    "The demo pilot is flying the built-in simulated vehicle: it engages and arms by itself. "
    f"{STOP_DEMO_TEXT} (Devices) ends it."
)
DEMO_REAL_LINK_TEXT = (
    "The demo pilot's sticks go to a real vehicle link: it never engages or arms by itself "
    "there — Engage and Arm by hand, or clear the MAVLink connection for the built-in vehicle."
)
# A core just started has no input loop for a moment: not "dead" within this grace.
CORE_START_GRACE_S = 2.0
ARMED_REFUSAL = "the vehicle is armed — land and disarm first (the running link stays up)"
# How long a stream source (evemu:FIFO) may take to send its header, as in the bridge.
STREAM_HEADER_TIMEOUT_S = 30.0


def waiting_text(spec: str) -> str:
    """What the window says while a stream source waits for its writer."""
    return (
        f"{spec}: waiting for a writer (up to {STREAM_HEADER_TIMEOUT_S:.0f} s); the device "
        "appears when its recorder starts writing."
    )


class StreamOpener(QObject):
    """Opens one stream source spec on its own thread, so the wait for its writer and header
    never runs on the GUI thread. `on_finished(opener, sources, error text)` is called on the
    thread this object lives in (the GUI thread: created there); `cancel()` ends the wait
    within 0.25 s and closes the FIFO."""

    _finished = Signal(object, str)

    def __init__(
        self,
        spec: str,
        core: Any,
        on_finished: Callable[[StreamOpener, list[Any], str], None],
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        self.spec = spec
        self.core = core  # the core the sources are for; another one running by then: closed
        self._on_finished = on_finished
        self._cancel = threading.Event()
        self._thread = threading.Thread(target=self._open, name=f"evemu-open {spec}", daemon=True)
        # Emitted on the opener's thread, delivered on this object's (the GUI) thread.
        self._finished.connect(self._deliver, Qt.ConnectionType.QueuedConnection)

    def start(self) -> None:
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    def _open(self) -> None:
        from app.core.input.opener import open_sources
        from app.core.untrusted import WaitCancelled

        try:
            sources = open_sources(
                self.spec, header_timeout_s=STREAM_HEADER_TIMEOUT_S, cancel=self._cancel
            )
        except WaitCancelled:
            return  # the core stopped while it waited: the FIFO is closed already
        except (OSError, ValueError) as exc:
            sources, error = [], f"{self.spec}: {exc}"
        else:
            error = ""
        if self._cancel.is_set():
            close_sources(sources)
            return
        try:
            self._finished.emit(sources, error)
        except RuntimeError:  # the window (this object's parent) is gone: nobody takes them
            close_sources(sources)

    @Slot(object, str)
    def _deliver(self, sources: list[Any], error: str) -> None:
        self._on_finished(self, sources, error)


def close_sources(sources: list[Any]) -> None:
    from app.core.input.source import close_all

    close_all(sources)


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
    # `--fly` given on the command line: the operator asked for automation on a real link too.
    # `fly` alone (implied by --demo, the demo button) automates the built-in vehicle only.
    fly_explicit: bool = False


def connection_error(url: str) -> str:
    """What is wrong with a MAVLink URL, in words ("" = fine or empty: the built-in vehicle)."""
    if not url or not url.strip():
        return ""
    from app.core.link import validate_connection

    # Pure: it opens nothing, and returns the problem in words (None = it can be tried).
    return validate_connection(url.strip()) or ""


def default_core_factory(config: Any) -> Any:
    from app.core.engine import CockpitCore

    return CockpitCore(config)


class CoreLifecycle:
    """Start / stop / apply-and-reconnect of the window's one `CockpitCore`."""

    def __init__(
        self,
        window: MainWindow,
        core_factory: Callable[[Any], Any],
        listener: Callable[[str, object], None],
    ) -> None:
        self.w = window
        self._factory = core_factory
        self._listener = listener
        self.core: Any | None = None
        self.input_thread: Any | None = None
        self.sources: tuple[str, ...] = window.options.sources
        self.fly = window.options.fly
        self.startup_error = ""
        self.motion_note = NO_MOTION_TEXT
        self.started_at = 0.0
        self.running_settings: GuiSettings = window.settings  # what the running core was built from
        self.demo_flying = False  # the demo pilot automates the built-in vehicle now
        self.streams: list[StreamOpener] = []  # stream sources still waiting for their writer

    # ------------------------------------------------------------------ start / stop
    def start(self) -> bool:
        """(Re)build the core from the settings and sources; False (and a message in the window,
        no modal dialog) when it could not start. A part that fails is left out and said so in
        the window, the rest flies: a bad motion output → no motion platform; devices that
        cannot be opened → no sources (the vehicle link and the demo button still work)."""
        self.stop()
        return self._bring_up(keep_old=False)

    def config(self) -> tuple[Any, bool, bool]:
        """(CoreConfig from the window's settings and options, demo mode asked, automation on).
        Consumes the one-shot `fly`."""
        from app.core.engine import CoreConfig

        w = self.w
        s = w.settings
        o = w.options
        mavlink = o.mavlink if o.mavlink is not None else s.mavlink
        motion_out = (o.motion_out if o.motion_out is not None else s.motion_out).strip()
        motion_text = o.motion_config if o.motion_config is not None else s.motion_config
        motion_config = replace(s, motion_config=motion_text).motion_config_path()
        mode = s.mode.strip() or None
        demo_mode = mode is None and "demo" in self.sources
        if demo_mode:
            from app.core.link import MANUAL_THROTTLE

            mode = MANUAL_THROTTLE
        # The automation (engage once neutral, arm once) for the built-in vehicle, or on a real
        # link only when the operator gave --fly: a demo never arms a real vehicle by itself.
        fly = self.fly and (not mavlink or o.fly_explicit)
        config = CoreConfig(
            sources=list(self.sources),
            mavlink=mavlink or None,
            protocol=s.protocol,
            send_mode=s.send_mode,
            rate_cap_hz=s.rate_cap_hz,  # None: the link's automatic cap (radio budget)
            keepalive_hz=s.keepalive_hz,
            fixed_hz=s.fixed_hz,
            signing_key_file=s.signing_key_path() if mavlink else None,
            mode=mode,
            log_dir=o.log_dir,
            motion_out=motion_out or None,
            motion_config=motion_config,
            auto_engage=fly,
            auto_arm=fly,
        )
        # --fly / the demo button: one-shot, for this core only (the authority arms once, on
        # its first engage). A later reconnect or rescan does not fly by itself again.
        self.fly = False
        return config, demo_mode, fly

    def _bring_up(self, *, keep_old: bool) -> bool:
        """Start a core from the settings. `keep_old`: the running core keeps flying until the
        new one is up (then it is stopped); when nothing could start beside it and the new
        configuration shares the old one's endpoints, the old one is stopped and it is tried
        once more. False: no new core (the old one, if kept, still runs)."""
        w = self.w
        config, demo_mode, fly = self.config()
        # A stream source waits for its writer: opened beside the running core, not in its start.
        from app.core.input.opener import waits_for_a_writer

        waiting = [spec for spec in config.sources if waits_for_a_writer(spec)]
        if waiting:
            config = replace(config, sources=[s for s in config.sources if s not in waiting])
        old_config = getattr(self.core, "config", None)
        core, ran, failures = self._start_first_that_works(config)
        if core is None and keep_old and self.core is not None and _shares(old_config, config):
            self.stop()
            core, ran, failures = self._start_first_that_works(config)
        if core is None and keep_old and self.core is not None:
            self.startup_error = " ".join(dict.fromkeys(str(exc) for _cfg, exc in failures))
            return False
        self.stop()
        motion_out = config.motion_out or ""
        errors = list(dict.fromkeys(str(exc) for _cfg, exc in failures))
        self.startup_error = " ".join(errors)
        # The motion output's own error: one that only attempts with the motion output raised.
        without_motion = {str(exc) for cfg, exc in failures if cfg.motion_out is None}
        motion_errors = [
            str(exc)
            for cfg, exc in failures
            if cfg.motion_out is not None and str(exc) not in without_motion
        ]
        self.motion_note = NO_MOTION_TEXT
        if core is None:
            if motion_out:
                self.motion_note = "Motion output not running: the cockpit could not start."
            w.show_startup_error(f"Cannot start: {self.startup_error}")
            w.timer.start()  # the refresh shows NO CONTROL CORE, never a stale state
            w.refresh()
            return False
        dropped = []
        if motion_out and ran.motion_out is None:
            dropped.append("without the motion platform")
            reason = motion_errors[0] if motion_errors else self.startup_error
            self.motion_note = (
                f"Motion output not running — {reason}\n"
                "Fix it in Connections; the cockpit flies without it."
            )
        if self.sources and not ran.sources and not waiting:
            dropped.append("without input devices")
        if dropped:
            self.startup_error += f" Flying {' and '.join(dropped)}."
        self.core = core
        self.running_settings = w.settings
        self.started_at = time.monotonic()
        self.demo_flying = fly and "demo" in self.sources and config.mavlink is None
        if "demo" in self.sources and config.mavlink is not None and not fly:
            self.startup_error = f"{self.startup_error} {DEMO_REAL_LINK_TEXT}".strip()
        elif self.demo_flying:
            self.startup_error = f"{self.startup_error} {DEMO_FLYING_TEXT}".strip()
        for spec in waiting:
            self.startup_error = f"{self.startup_error} {waiting_text(spec)}".strip()
        w.show_demo_state(self.demo_flying)
        w.show_startup_error(self.startup_error)
        w.show_profile_problems(core.profiles.problems)
        w.show_motion_page(core.snapshot().motion is not None)
        from app.core.engine import settle_heap
        from app.threads import InputThread

        settle_heap()  # the window and the new core built: no full collection over them later
        self.input_thread = InputThread(body=core.run_input, wake=core.wake)
        self.input_thread.failed.connect(w.input_failed)
        self.input_thread.start()
        w.tuning.set_core(core)
        w.timer.start()
        connected = f"connected to {core.link_url or 'the built-in vehicle'}"
        if demo_mode:
            connected += f"; {DEMO_MODE_TEXT}"
        w.statusBar().showMessage(connected, STATUS_MESSAGE_MS)
        w.core_started.emit()
        for spec in waiting:
            self._open_stream(spec, core)
        if not core.snapshot().devices:
            self._no_devices(core, config)
        return True

    # ------------------------------------------------------------------ stream sources
    def _open_stream(self, spec: str, core: Any) -> None:
        opener = StreamOpener(spec, core, self._stream_opened, parent=self.w)
        self.streams.append(opener)
        opener.start()

    def _stream_opened(self, opener: StreamOpener, sources: list[Any], error: str) -> None:
        """GUI thread: the stream's header came (its device joins the running core) or the
        wait failed (said in the window; Look again tries once more)."""
        if opener in self.streams:
            self.streams.remove(opener)
        opener.deleteLater()
        core = self.core
        if opener.cancelled or opener.core is not core or core is None:
            close_sources(sources)
            return
        for source in sources:
            core.add_source(source)
        text = self.startup_error.replace(waiting_text(opener.spec), "")
        if error:
            error = f"{error} — start the recorder, then press Look again."
            text = f"{text} {error}"
            self.w.statusBar().showMessage(error, STATUS_MESSAGE_MS)
        self.startup_error = " ".join(text.split())
        self.w.show_startup_error(self.startup_error)
        self.w.show_profile_problems(core.profiles.problems)
        if not sources and not core.snapshot().devices:
            self.w.devices.set_empty_text(" ".join([error, self._waiting_note()]).strip())

    def _waiting_note(self) -> str:
        return " ".join(waiting_text(o.spec) for o in self.streams)

    def _cancel_streams(self) -> None:
        # Not deleted here: a delivery already queued still comes and closes what it carries.
        for opener in self.streams:
            opener.cancel()
        self.streams = []

    def stop_demo(self) -> None:
        """Stop the demo pilot flying the built-in vehicle: back to the remembered devices (the
        built-in vehicle restarts on the ground with the new core). The operator said no to
        the demo: a bare start's fallback does not fly it again."""
        self.w.options = replace(self.w.options, demo_fallback=False)
        self.rescan()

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
            core = self._factory(attempt)
            # Listen before start: the first events (link up, the mode asked for and its
            # answer) come within milliseconds of it and must not be lost.
            core.add_listener(self._listener)
            try:
                core.start()
            except CoreError as exc:
                core.stop()  # a half-started core (link, built-in vehicle) must not linger
                failures.append((attempt, exc))
                continue
            return core, attempt, failures
        return None, config, failures

    def _no_devices(self, core: Any, config: Any) -> None:
        """Say why no device is listed; on a bare start with the built-in vehicle, fall back to
        the demo pilot so the cockpit shows something flying."""
        w = self.w
        if self.streams:  # a stream source is on its way: no fallback, say what it waits for
            w.devices.set_empty_text(self._waiting_note())
            return
        reason = " ".join(core.startup_notes) or "No joystick, throttle or pedals found."
        w.devices.set_empty_text(reason)
        if w.options.demo_fallback and config.mavlink is None and "demo" not in self.sources:
            self.fly_demo()
            w.show_startup_error(
                f"{reason} The demo pilot is flying the built-in simulated vehicle (it engages "
                f"and arms by itself); plug a device in and press Look again, or "
                f"{STOP_DEMO_TEXT}."
            )

    def stop(self) -> None:
        w = self.w
        core, thread = self.core, self.input_thread
        self.core = None
        self.input_thread = None
        self._cancel_streams()
        w.tuning.set_core(None)
        w.show_motion_page(False)
        w.alarm_wiring.silence()  # no core, no state to sound an alarm about
        if core is None:
            return
        if thread is not None and not thread.stop():
            log.error("input thread did not stop within its timeout")
        core.stop()

    def alive(self, core: Any, grace_s: float) -> bool:
        """A core whose input loop runs (or one just started, still bringing it up)."""
        running = getattr(core, "running", True)
        return bool(running) or time.monotonic() - self.started_at < grace_s

    # ------------------------------------------------------------------ operator requests
    def vehicle_armed(self) -> bool:
        """The running core flies an armed vehicle: its heartbeat says armed on a link that is
        up, and its input loop runs. A lost link or a dead core flies nothing any more, and a
        new connection may be the only way back to the vehicle: then a restart is allowed."""
        core = self.core
        if core is None or not self.alive(core, CORE_START_GRACE_S):
            return False
        vehicle = core.snapshot().vehicle
        return bool(vehicle.armed and vehicle.link_up)

    def restart_refusal(self, what: str, *, builtin_ok: bool) -> str:
        """Why restarting the core now is refused ("" = it may): while the vehicle is armed.
        `builtin_ok`: the built-in vehicle may be restarted armed (it restarts on the ground;
        nothing real flies)."""
        if not self.vehicle_armed():
            return ""
        if builtin_ok and not getattr(getattr(self.core, "config", None), "mavlink", None):
            return ""
        return f"{what} refused: {ARMED_REFUSAL}"

    def _refuse(self, refusal: str) -> None:
        self.w.statusBar().showMessage(refusal, STATUS_MESSAGE_MS)

    def fly_demo(self) -> None:
        """The demo pilot: engages and arms by itself once neutral against the built-in vehicle
        (on a real link it only streams its sticks: never armed by itself)."""
        refusal = self.restart_refusal("the demo pilot", builtin_ok=True)
        if refusal:
            self._refuse(refusal)
            return
        self.sources = ("demo",)
        self.fly = True
        self.start()

    def toggle_demo(self) -> None:
        """The Devices panel's demo button: fly it, or stop it while it flies."""
        if self.demo_flying:
            self.stop_demo()
        else:
            self.fly_demo()

    def rescan(self) -> None:
        refusal = self.restart_refusal("Look again", builtin_ok=True)
        if refusal:
            self._refuse(refusal)
            return
        self.sources = tuple(self.w.settings.sources) or ("evdev",)
        self.fly = False  # --fly and the demo's automatic engage never carry over to devices
        self.start()

    def apply_connection(self, settings: GuiSettings) -> None:
        """Connect with the new settings; they are saved only once the new connection came
        up. Refused while the vehicle is armed. A bad URL is refused before the running
        connection is touched (the field shows the running one again); the new connection is
        started while the old one keeps running and replaces it only once it is up; one that
        fails leaves the old one running (or, when they share an endpoint, brings it back),
        and the reason is shown."""
        w = self.w
        refusal = self.restart_refusal("Apply and reconnect", builtin_ok=False)
        if refusal:
            w.connections.set_status(f"not applied: {refusal}")
            w.connections.show_running(self.running_settings)
            self._refuse(refusal)
            return
        # The signing key: none with the built-in vehicle (it does not sign), and one that reads.
        key_errors = [p for p in settings.problems() if p.startswith("signing_key_file")]
        url_error = (
            connection_error(settings.mavlink)
            or "".join(key_errors[:1])
            or settings.signing_key_problem()
        )
        if url_error:
            w.connections.set_status(f"not applied: {url_error}")
            w.connections.show_running(self.running_settings, url_only=True)
            w.statusBar().showMessage(f"connection not applied: {url_error}", STATUS_MESSAGE_MS)
            return
        previous = (w.settings, w.options)
        had_core = self.core is not None
        w.settings = settings
        w.options = replace(w.options, mavlink=None, motion_out=None, motion_config=None)
        if not self._bring_up(keep_old=True) or self.core is None:
            error = self.startup_error or w.startup_label.text()
            w.settings, w.options = previous
            if self.core is not None:
                kept = "; the running connection was kept"
            elif had_core:
                kept = "; back on the previous connection" if self.start() else ""
            else:
                kept = ""
            w.connections.set_status(f"not applied, not saved: {error}{kept}")
            w.connections.show_running(self.running_settings, url_only=True)
            if kept and self.core is not None:
                w.show_startup_error(f"New connection failed: {error}{kept}.")
            return
        w.save_settings()
        status = f"connected: {self.core.link_url or 'built-in vehicle'} (saved)"
        if self.core.motion is not None:
            status += f"; motion output to {self.core.config.motion_out}"
        if self.startup_error:
            status += f". {self.startup_error}"
        w.connections.set_status(status)


def _shares(old: Any, new: Any) -> bool:
    """The new configuration needs an endpoint the old core holds (the same MAVLink URL or
    motion output): it may fail only because the old one is still running."""
    if old is None:
        return False
    same_link = bool(old.mavlink) and old.mavlink == new.mavlink
    same_motion = bool(old.motion_out) and old.motion_out == new.motion_out
    return same_link or same_motion
