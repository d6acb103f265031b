"""Issue 19 case 8 in the window: the vehicle's words are drawn escaped (message line, vehicle
panel, banner reason), and at most 20 of its lines a second reach the window, the rest counted."""

from __future__ import annotations

from app.core.text import LineBudget
from app.core.types import StatusText, VehicleState
from app.main_window import CoreEvents, MainWindow, StartOptions
from app.settings import GuiSettings
from app.widgets.vehicle_panel import VehiclePanel

ATTACK = "\x1b]0;pwned\x07\x1b[2J\x1b[31mDISARMED"


class FakeClock:
    def __init__(self) -> None:
        self.t = 50.0

    def __call__(self) -> float:
        return self.t


def test_vehicle_panel_draws_the_vehicle_text_and_mode_escaped(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    panel.set_vehicle(
        VehicleState(
            link_up=True,
            mode="POSCTL\x1b[5m",
            statustext=(StatusText(1, 2, ATTACK),),
        )
    )
    shown = panel.statustext.item(0).text()
    assert shown == "CRIT: \\x1b]0;pwned\\x07\\x1b[2J\\x1b[31mDISARMED"
    assert panel.text_of("mode") == "POSCTL\\x1b[5m"


def test_vehicle_panel_takes_20_new_lines_a_second_and_counts_the_rest(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    clock = FakeClock()
    panel._text_budget = LineBudget(clock=clock)
    texts: tuple[StatusText, ...] = ()
    for i in range(100):  # 100 new texts within one second, seen over several refreshes
        texts = (*texts, StatusText(i + 1, 6, f"flood {i}"))[-20:]
        panel.set_vehicle(VehicleState(link_up=True, statustext=texts))
    assert panel.statustext.item(0).text() == "INFO: flood 19"  # the 20th is the last shown
    clock.t += 1.0
    panel.set_vehicle(VehicleState(link_up=True, statustext=texts))  # nothing new
    assert panel.statustext.item(0).text() == "80 more messages"
    texts = (*texts, StatusText(1000, 6, "after the flood"))[-20:]
    panel.set_vehicle(VehicleState(link_up=True, statustext=texts))
    assert panel.statustext.item(0).text() == "INFO: after the flood"
    assert panel.statustext.item(1).text() == "80 more messages"


def test_core_events_pass_20_vehicle_lines_a_second_to_the_gui_thread(qtbot):
    events = CoreEvents()
    events.vehicle_lines = LineBudget(clock=FakeClock())
    got: list[str] = []
    events.event.connect(lambda kind, payload: got.append(kind))
    for i in range(1000):
        events("statustext", StatusText(i, 6, f"flood {i}"))
    events("notice", "engage refused: throttle at 40 %, pull it to zero")
    assert got.count("statustext") == 20
    assert got.count("notice") == 1  # our own words are never held back


def test_message_line_shows_the_vehicle_text_escaped_and_the_held_back_count(qtbot, tmp_path):
    window = MainWindow(
        GuiSettings(), StartOptions(sources=()), settings_file=tmp_path / "settings.json"
    )
    qtbot.addWidget(window)
    clock = FakeClock()
    window._events.vehicle_lines = LineBudget(clock=clock)
    for i in range(25):
        window._events("statustext", StatusText(i, 4, f"{ATTACK} {i}"))
    qtbot.waitUntil(lambda: "DISARMED 19" in window.statusBar().currentMessage())
    shown = window.statusBar().currentMessage()
    assert "\x1b" not in shown and "\\x1b[2J\\x1b[31mDISARMED 19" in shown
    clock.t += 1.0
    window._events("statustext", StatusText(99, 4, "Landing detected"))
    qtbot.waitUntil(lambda: "Landing detected" in window.statusBar().currentMessage())
    assert window.statusBar().currentMessage() == (
        "vehicle: Landing detected (5 more messages not shown)"
    )
    window._events("command_result", ("arm", f"arming denied: {ATTACK}"))
    qtbot.waitUntil(lambda: "arming denied" in window.statusBar().currentMessage())
    assert "\x1b" not in window.statusBar().currentMessage()
