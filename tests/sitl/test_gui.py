"""The window (offscreen) flies the real PX4 (issue 18): connect, engage, arm through the same
request the hold-to-arm button makes, climb, E-STOP, disarmed as the vehicle's heartbeat says."""

from __future__ import annotations

import os
import threading

from app.core.types import SafetyState
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from tests.sitl.autopilots import PX4, StickStream, tapped

CONFIRMED = "E-STOP: vehicle disarmed (seen in its heartbeat)"


def test_window_connects_engages_arms_climbs_and_estops_px4(pool, qtbot, tmp_path):
    ap = pool.ready(PX4)
    obs = ap.observer
    fifo = tmp_path / "stick.evemu"
    os.mkfifo(fifo)
    holder: dict[str, StickStream] = {}

    # The window's evemu source opens the FIFO when the core starts; the writer side opens
    # it on a thread (an open for writing waits for the reader).
    def writer():
        holder["sticks"] = StickStream(open(fifo, "wb"))  # noqa: SIM115 - closed by close()

    with tapped(ap) as tap:
        threading.Thread(target=writer, daemon=True).start()
        w = MainWindow(
            GuiSettings(),
            StartOptions(sources=(f"evemu:{fifo}",), mavlink=tap.url),
            settings_file=tmp_path / "settings.json",
        )
        qtbot.addWidget(w)
        w.show()
        try:
            assert w.start_core(), w.startup_label.text()
            core = w.core
            shown: list[str] = []
            w.statusBar().messageChanged.connect(shown.append)
            events: list[tuple[str, object]] = []
            core.add_listener(lambda kind, payload: events.append((kind, payload)))
            qtbot.waitUntil(lambda: core.snapshot().vehicle.link_up, timeout=15000)
            qtbot.waitUntil(lambda: "sticks" in holder, timeout=5000)
            sticks = holder["sticks"]
            qtbot.waitUntil(w.banner.engage_button.isEnabled, timeout=5000)  # the refresh
            w.banner.engage_button.click()
            engaged = SafetyState.ENGAGED
            try:
                qtbot.waitUntil(lambda: core.snapshot().safety_state is engaged, timeout=10000)
            except qtbot.TimeoutError:
                snap = core.snapshot()
                raise AssertionError(
                    f"not engaged: {snap.safety_state} ({snap.safety_reason}); engage button "
                    f"{w.banner.engage_button.isEnabled()} {w.banner.engage_button.toolTip()!r}; "
                    f"reason {w.banner.reason()!r}; events {events}; status {shown}"
                ) from None
            qtbot.waitUntil(w.banner.arm_button.isEnabled, timeout=5000)
            w.banner.arm_button.held.emit()  # what the button emits after its 1 s hold
            qtbot.waitUntil(lambda: obs.snapshot().armed, timeout=60000)
            sticks.set(throttle=0.85)
            qtbot.waitUntil(lambda: (obs.snapshot().alt_m or 0) > 3.0, timeout=60000)
            w.banner.estop_button.click()
            qtbot.waitUntil(lambda: not obs.snapshot().armed, timeout=2000)
            qtbot.waitUntil(lambda: CONFIRMED in shown, timeout=5000)
            assert "vehicle disarmed (seen in its heartbeat)" in w.banner.reason()
            assert core.snapshot().safety_state is SafetyState.ESTOP
        finally:
            w.stop_core()
            if "sticks" in holder:
                holder["sticks"].close()
