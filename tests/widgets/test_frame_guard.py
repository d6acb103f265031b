"""Guards on the window's frame cost (issue 23): a refresh that changes nothing paints no
instrument, the window drops to its idle rate only when nothing moves and wakes on any core
event, the start-up heap is frozen out of the garbage collector's reach (a full collection of it
was the 46-76 ms frames), and no refresh + paint of the flying demo costs the GUI thread anywhere
near a frame's worth of CPU. The targets themselves (p99 <= 8 ms, none over 16.7 ms) are held by
`benchmarks/gui.py`, not here."""

from __future__ import annotations

import gc
import time

import pytest
from PySide6.QtCore import QEvent, QObject
from PySide6.QtWidgets import QApplication, QWidget

from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from app.window_pace import IDLE_REFRESH_HZ, REFRESH_HZ

# GUI-thread CPU time (not wall time: a descheduled process does not count) of one refresh
# plus the paint it causes. A frame of the flying demo costs a few milliseconds; 50 ms of CPU
# would be a whole-window repolish, a layout pass or a full garbage collection per frame.
FRAME_CPU_GUARD_S = 0.050


class PaintCounter(QObject):
    """Counts the paint events of the instruments (and everything inside them) by name."""

    def __init__(self, instruments: dict[str, QWidget], ignore: tuple[QWidget, ...] = ()) -> None:
        super().__init__()
        self.counts: dict[str, int] = {}
        self._names: dict[int, str] = {}
        skip = {id(w) for widget in ignore for w in (widget, *widget.findChildren(QWidget))}
        for name, widget in instruments.items():
            for w in (widget, *widget.findChildren(QWidget)):
                if id(w) not in skip:
                    self._names[id(w)] = name
                    w.installEventFilter(self)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if event.type() == QEvent.Type.Paint:
            name = self._names.get(id(watched), "?")
            self.counts[name] = self.counts.get(name, 0) + 1
        return False


def instruments(w: MainWindow) -> dict[str, QWidget]:
    """The 60 Hz instruments and the number panels (not the device list, whose rows stop
    flashing by the clock, nor the status bar, which core events write; see `not_counted`)."""
    named: dict[str, QWidget] = {f"bar {role}": bar for role, bar in w.bars.items()}
    named.update(
        stick=w.stick,
        pedals=w.pedals,
        vehicle=w.vehicle,
        link=w.link,
        plot=w.plot,
        tuning=w.tuning,
        banner=w.banner,
    )
    return named


def not_counted(w: MainWindow) -> tuple[QWidget, ...]:
    """The vehicle's message list: its lines are let through by a per-second budget ("3 more
    messages" appears when the second is over), so it may change with the same snapshot."""
    return (w.vehicle.statustext,)


@pytest.fixture
def flying(qtbot, tmp_path):
    """The real window (wide layout) flying the demo pilot against the built-in vehicle."""
    w = MainWindow(
        GuiSettings(), StartOptions(sources=("demo",), fly=True), settings_file=tmp_path / "s.json"
    )
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    try:
        assert w.start_core(), w.startup_label.text()
        qtbot.waitUntil(lambda: w.core.snapshot().vehicle.armed, timeout=20000)
        yield w
    finally:
        w.close()


def test_a_refresh_with_nothing_changed_paints_no_instrument(flying, qtbot):
    w = flying
    app = QApplication.instance()
    counter = PaintCounter(instruments(w), not_counted(w))
    live = w.core.snapshot
    w.timer.stop()
    painted = None
    for _attempt in range(3):
        snap = live()
        t_taken = time.monotonic()
        w.core.snapshot = lambda snap=snap: snap
        # The link numbers are shown at 10 Hz: make the first refresh below one that shows
        # them, or a refresh counted later may be the first to show this snapshot's numbers
        # (CI, loaded: {'link': 2}).
        w.pace._numbers_at = float("-inf")
        for _ in range(2):  # the first refreshes show this snapshot
            w.refresh()
            app.sendPostedEvents()
        app.processEvents()
        counter.counts.clear()
        for _ in range(12):  # the plot's and the tuning marker's alternate ticks included
            w.refresh()
            app.sendPostedEvents()
        app.processEvents()
        painted = dict(counter.counts)
        # Ages are judged against the clock: far from any freshness edge only if quick.
        if time.monotonic() - t_taken < 1.0:
            break
    assert painted == {}, f"repainted with nothing changed: {painted}"
    assert not w.idle, "engaged and armed: the window never drops to the idle rate"

    # The same counter sees the paints of a moving demo: the assertion above can fail.
    w.core.snapshot = live
    w.timer.start()
    qtbot.waitUntil(lambda: counter.counts.get("plot", 0) > 0, timeout=10000)
    qtbot.waitUntil(lambda: any(k.startswith("bar ") for k in counter.counts), timeout=20000)


def test_no_refresh_of_the_flying_demo_costs_a_frame_of_cpu(flying, qtbot):
    w = flying
    app = QApplication.instance()
    w.timer.timeout.disconnect(w.refresh)
    costs: list[float] = []

    def timed_refresh() -> None:
        t0 = time.thread_time()
        w.refresh()
        app.sendPostedEvents()  # the paint this refresh caused, now
        costs.append(time.thread_time() - t0)

    w.timer.timeout.connect(timed_refresh)
    qtbot.waitUntil(lambda: len(costs) >= 180, timeout=30000)
    worst = max(costs)
    assert worst < FRAME_CPU_GUARD_S, (
        f"a refresh + paint took {worst * 1000:.1f} ms of GUI-thread CPU "
        f"(median {sorted(costs)[len(costs) // 2] * 1000:.2f} ms over {len(costs)} frames)"
    )


def test_an_idle_window_slows_down_and_any_core_event_wakes_it(qtbot, tmp_path):
    """No device, the built-in vehicle on the ground, disengaged: nothing moves, so the
    refresh drops to the idle rate; a core event (a state change, a notice) brings 60 Hz back
    before the next idle tick."""
    w = MainWindow(GuiSettings(), StartOptions(sources=()), settings_file=tmp_path / "s.json")
    qtbot.addWidget(w)
    w.show()
    try:
        assert w.start_core(), w.startup_label.text()
        qtbot.waitUntil(lambda: w.idle, timeout=15000)
        assert w.timer.interval() == round(1000 / IDLE_REFRESH_HZ)
        w._events("notice", "something happened")  # as the core's listener calls it
        qtbot.waitUntil(lambda: not w.idle, timeout=5000)
        assert w.timer.interval() == round(1000 / REFRESH_HZ)
    finally:
        w.close()


def test_the_start_up_heap_is_frozen_when_the_app_asks(qtbot, tmp_path):
    """With `freeze_heap` (as `motion-cockpit` sets it) the objects alive once the core runs
    are frozen: a full collection then walks only what came after, not the window's
    ~100,000 objects (58-66 ms holding the GIL before)."""
    w = MainWindow(
        GuiSettings(), StartOptions(sources=("demo",), fly=True), settings_file=tmp_path / "s.json"
    )
    w.freeze_heap = True
    qtbot.addWidget(w)
    w.show()
    frozen_before = gc.get_freeze_count()
    try:
        assert w.start_core(), w.startup_label.text()
        qtbot.waitUntil(lambda: gc.get_freeze_count() > frozen_before, timeout=10000)
        frozen = gc.get_freeze_count()
        tracked = len(gc.get_objects())
        assert frozen > 20000, frozen
        assert tracked < frozen / 4, (tracked, frozen)
    finally:
        w.close()
        gc.unfreeze()  # the rest of this test process collects as usual
