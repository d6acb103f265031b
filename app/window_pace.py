"""The cockpit window's refresh rate and heap (issue 23): `WindowPace`.

- **Idle rate.** Nothing moves (disengaged, disarmed, sticks and horizon still, no playback) for
  IDLE_AFTER_S: the refresh drops to IDLE_REFRESH_HZ. The first movement seen, any core event (a
  state change, the e-stop, a lost link or device, an arm) or a lost core brings REFRESH_HZ back
  at once; engaged or armed the window never slows down.
- **Numbers.** The link's statistics (latency, send rate, frames sent) change every frame and
  cannot be read at 60 Hz: they are shown at NUMBERS_HZ.
- **Heap.** Once a core runs (its first refresh; with `MainWindow.freeze_heap`, as the app runs),
  the objects built so far are moved out of the garbage collector's reach: a full collection of
  the ~100,000 objects the window, pymavlink and pyqtgraph make took 58-66 ms holding the GIL
  (the single 46-76 ms frames, and a stall of the input thread too); after gc.freeze() it takes
  well under a millisecond. The core's start (core_lifecycle, engine.settle_heap) has already
  collected and frozen the heap once; this later, cheap pass freezes what the first refreshes
  made (plot items, caches) without another full collection.

GUI thread only; never on the control path.
"""

from __future__ import annotations

import gc
import time
from typing import TYPE_CHECKING, Any

from PySide6.QtCore import QTimer

if TYPE_CHECKING:
    from app.main_window import MainWindow

REFRESH_HZ = 60
IDLE_REFRESH_HZ = 10
IDLE_AFTER_S = 1.0
NUMBERS_HZ = 10
GC_FREEZE_AFTER_MS = 1000


def freeze_heap() -> None:
    """Collect the young generations (cheap), then freeze every object alive now: the full
    collections that follow skip them (the window's widgets, the imported modules, the core)."""
    gc.collect(1)
    gc.freeze()


class WindowPace:
    """Decides, per refresh, the window timer's rate, when the numbers are due and when the
    heap is frozen."""

    def __init__(self, window: MainWindow) -> None:
        self.w = window
        self.idle = False  # the refresh runs at IDLE_REFRESH_HZ: nothing moves
        self._motion_key: tuple = ()
        self._still_since = 0.0
        self._numbers_at = 0.0
        self._heap_frozen_for: Any | None = None  # the core whose start-up objects are frozen

    def core_seen(self, core: Any) -> None:
        """A refresh with a live core: freeze its start-up objects once, a moment later."""
        if self.w.freeze_heap and self._heap_frozen_for is not core:
            self._heap_frozen_for = core
            QTimer.singleShot(GC_FREEZE_AFTER_MS, freeze_heap)

    def numbers_due(self) -> bool:
        now = time.monotonic()
        if now - self._numbers_at >= 1.0 / NUMBERS_HZ:
            self._numbers_at = now
            return True
        return False

    def pace(self, snap: Any) -> None:
        """60 Hz while anything moves or the vehicle could fly; IDLE_REFRESH_HZ once nothing
        has moved for IDLE_AFTER_S while disengaged and disarmed."""
        frame, vehicle = snap.frame, snap.vehicle
        sticks = (
            ()
            if frame is None
            else (
                round(frame.roll * 500),
                round(frame.pitch * 500),
                round(frame.yaw * 500),
                round(frame.throttle * 500),
                round(frame.toe_brake_left * 500),
                round(frame.toe_brake_right * 500),
            )
        )
        key = (sticks, round(vehicle.roll * 1000), round(vehicle.pitch * 1000))
        now = time.monotonic()
        calm = (
            snap.safety_state.value == "DISENGAGED"
            and not vehicle.armed
            and self.w.playback is None
            and key == self._motion_key
        )
        self._motion_key = key
        if not calm:
            self._still_since = now
            if self.idle:
                self.wake()
        elif not self.idle and now - self._still_since >= IDLE_AFTER_S:
            self.idle = True
            self.w.timer.setInterval(round(1000 / IDLE_REFRESH_HZ))

    def wake(self) -> None:
        """Back to 60 Hz now (something moved, or the core said something happened)."""
        self._still_since = time.monotonic()
        if self.idle:
            self.idle = False
            timer = self.w.timer
            timer.setInterval(round(1000 / REFRESH_HZ))
            if timer.isActive():
                timer.start()  # the next tick one 60 Hz period from now
