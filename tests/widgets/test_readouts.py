"""Readouts in the units a pilot reads: throttle and toe brakes in %, sticks as ±fraction."""

from __future__ import annotations

from PySide6.QtGui import QFont, QFontMetrics

from app.widgets.control_bar import ControlBar
from app.widgets.pedal_view import PedalView


def test_throttle_and_brakes_read_in_percent_sticks_as_signed_fraction(qtbot):
    throttle = ControlBar("THROTTLE", centred=False)
    brake = ControlBar("BRAKE L", centred=False)
    roll = ControlBar("ROLL")
    for bar in (throttle, brake, roll):
        qtbot.addWidget(bar)
    throttle.set_value(0.54)
    brake.set_value(1.0)
    roll.set_value(-0.25)
    assert throttle.number_text() == "54 %"
    assert brake.number_text() == "100 %"
    assert roll.number_text() == "-0.25"
    throttle.set_present(False)
    assert throttle.number_text() == "—"


def test_the_widest_percent_fits_the_number_box(qtbot):
    bar = ControlBar("THROTTLE", centred=False)
    qtbot.addWidget(bar)
    bar.resize(400, 40)
    font = QFont(bar.font())
    font.setPointSizeF(max(9.0, bar.height() * 0.32))  # as paintEvent draws it
    font.setBold(True)
    assert QFontMetrics(font).horizontalAdvance("100 %") <= 64


def test_pedal_view_shows_toe_brakes_in_percent(qtbot):
    view = PedalView()
    qtbot.addWidget(view)
    view.set_has_brakes(True)
    view.set_values(0.0, 0.54, 0.07)
    assert view.brake_texts() == ("54 %", "7 %")


def test_armed_label_and_banner_come_from_one_snapshot_each_tick(qtbot, tmp_path):
    """The vehicle panel's ARMED and the banner's Arm / Disarm buttons never disagree: each
    refresh reads the core's snapshot once and feeds both from it."""
    from app.main_window import MainWindow, StartOptions
    from app.settings import GuiSettings

    w = MainWindow(GuiSettings(), StartOptions(sources=("demo",), fly=True),
                   settings_file=tmp_path / "settings.json")  # fmt: skip
    qtbot.addWidget(w)
    w.show()
    try:
        assert w.start_core(), w.startup_label.text()
        calls = []
        snapshot = w.core.snapshot
        w.core.snapshot = lambda: (calls.append(1), snapshot())[1]
        seen = []
        refresh = w.refresh

        def checked_refresh():
            calls.clear()
            refresh()
            seen.append(
                (len(calls), w.vehicle.text_of("armed"), w.banner.disarm_button.isEnabled())
            )

        w.timer.timeout.disconnect()
        w.timer.timeout.connect(checked_refresh)
        # The demo engages and arms by itself once neutral: watch the transition tick by tick.
        qtbot.waitUntil(lambda: bool(seen) and seen[-1][1] == "ARMED", timeout=15000)
        qtbot.wait(100)
    finally:
        w.stop_core()
    assert any(text != "ARMED" for _n, text, _b in seen)  # the transition was watched
    for reads, text, disarm_enabled in seen:
        assert reads == 1
        assert (text == "ARMED") == disarm_enabled
