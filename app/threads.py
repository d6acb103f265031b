"""Qt adapter for the input loop: a QThread that really runs the loop body in its own thread.

`InputThread.run()` calls `body(stop_event)` (e.g. `CockpitCore.run_input`) on the new thread;
nothing of the loop runs on the GUI thread. The core reports back through the thread-safe
`post_device_event` (every event, queued to the GUI) and `post_frame` (rate-limited: at most
`max_frame_hz`, the latest frame wins, never a queue of stale frames). Headless code uses
`app.core.input.loop.HeadlessInputThread` instead; this module is the only one that needs Qt.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from PySide6.QtCore import QObject, Qt, QThread, QTimer, Signal, Slot

log = logging.getLogger(__name__)

GUI_FRAME_HZ = 60.0


class InputThread(QThread):
    """Runs `body(stop_event)` on its own thread; `stop()` sets the event, wakes and waits."""

    device_event = Signal(object)
    frame = Signal(object)
    failed = Signal(str)
    _frame_ready = Signal()

    def __init__(
        self,
        body: Callable[[threading.Event], None],
        *,
        wake: Callable[[], None] | None = None,
        max_frame_hz: float = GUI_FRAME_HZ,
        parent: QObject | None = None,
    ) -> None:
        super().__init__(parent)
        if max_frame_hz <= 0:
            raise ValueError(f"max_frame_hz must be > 0, got {max_frame_hz}")
        self._body = body
        self._wake = wake
        self.stop_event = threading.Event()
        self._period_ns = int(1e9 / max_frame_hz)
        self._lock = threading.Lock()
        self._latest: object | None = None
        self._scheduled = False
        self._last_emit_ns = 0
        self.frames_posted = 0
        self.frames_emitted = 0
        self.run_thread_ident: int | None = None
        # Delivered on the thread this object lives in (the GUI thread), never on the input one.
        self._frame_ready.connect(self._deliver_frame, Qt.ConnectionType.QueuedConnection)

    def run(self) -> None:
        self.run_thread_ident = threading.get_ident()
        try:
            self._body(self.stop_event)
        except Exception as exc:  # surfaced to the GUI; the application keeps running
            log.exception("input thread body failed")
            self.failed.emit(f"{type(exc).__name__}: {exc}")

    def stop(self, timeout_ms: int = 2000) -> bool:
        """Ask the body to return and wait for it. True if the thread ended within the timeout."""
        self.stop_event.set()
        if self._wake is not None:
            self._wake()
        if not self.isRunning():
            return True
        return bool(self.wait(timeout_ms))

    # -- called by the core on the input thread -----------------------------------------
    def post_device_event(self, event: object) -> None:
        """Thread-safe: every device event reaches `device_event` (queued to GUI receivers)."""
        self.device_event.emit(event)

    def post_frame(self, frame: object) -> None:
        """Thread-safe and cheap: keep the newest frame; at most one delivery is pending."""
        with self._lock:
            self._latest = frame
            self.frames_posted += 1
            if self._scheduled:
                return
            self._scheduled = True
        self._frame_ready.emit()

    # -- GUI thread ---------------------------------------------------------------------
    @Slot()
    def _deliver_frame(self) -> None:
        wait_ns = self._last_emit_ns + self._period_ns - time.monotonic_ns()
        if wait_ns > 0:
            QTimer.singleShot(max(1, -(-wait_ns // 1_000_000)), self._deliver_frame)
            return
        with self._lock:
            frame, self._latest = self._latest, None
            self._scheduled = False
        if frame is None:
            return
        self._last_emit_ns = time.monotonic_ns()
        self.frames_emitted += 1
        self.frame.emit(frame)
