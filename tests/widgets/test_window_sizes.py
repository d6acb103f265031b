"""The cockpit window at the sizes of real cockpit panels and desktops (1024×600 up to
1920×1080): no text cut, no widgets overlapping, nothing sticking out (offscreen Qt)."""

from __future__ import annotations

import pytest
from PySide6.QtWidgets import QApplication

from app.core.engine import free_udp_port
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from app.widgets.theme import apply_theme
from tests.widgets.layout_check import (
    combo_problems,
    message_problems,
    overlap_problems,
    scroll_problems,
    text_problems,
)

SIZES = (
    (1024, 600),
    (1280, 800),
    (1366, 768),
    (1440, 900),
    (1600, 1000),
    (1920, 1080),
    (3840, 2160),
)


class SilentPlayer:
    def available(self) -> bool:
        return False

    def play(self) -> None:
        pass

    def stop(self) -> None:
        pass


@pytest.fixture(scope="module")
def flying_window(qapp, tmp_path_factory):
    apply_theme(qapp)  # the real style sheet: its fonts and paddings decide what fits
    settings_file = tmp_path_factory.mktemp("sizes") / "settings.json"
    w = MainWindow(
        GuiSettings(),
        # A motion output on loopback, so the live Motion panel is laid out and checked too.
        StartOptions(sources=("demo",), fly=True, motion_out=f"udp:127.0.0.1:{free_udp_port()}"),
        settings_file=settings_file,
        alarm_player=SilentPlayer(),
    )
    w.show()
    assert w.start_core(), w.startup_label.text()
    assert w.motion_live(), w.motion_message.text()
    yield w
    w.stop_core()
    w.close()
    qapp.setStyleSheet("")


def settle(qtbot, w, size) -> None:
    w.resize(*size)
    QApplication.processEvents()
    minimum = w.minimumSizeHint().expandedTo(w.minimumSize())
    assert (w.width(), w.height()) == size, (
        f"the window cannot be {size[0]}x{size[1]}: its layout needs at least "
        f"{minimum.width()}x{minimum.height()}, so a screen that size cuts it off"
    )
    qtbot.waitUntil(lambda: len(w.core.snapshot().devices) == 3, timeout=5000)
    qtbot.wait(150)  # a few refresh ticks: live values in every label
    QApplication.processEvents()


@pytest.mark.parametrize("size", SIZES, ids=[f"{w}x{h}" for w, h in SIZES])
def test_nothing_cut_or_overlapping(flying_window, qtbot, size):
    w = flying_window
    settle(qtbot, w, size)
    problems = []
    w.timer.stop()  # values stand still: a label that just grew gets its layout pass first
    w.refresh()
    QApplication.processEvents()
    # Every tab of both tab widgets, each shown in turn (only what is visible can be checked).
    for tabs in (w.side_tabs, w.tabs):
        if not tabs.isVisible():
            continue
        for index in range(tabs.count()):
            tabs.setCurrentIndex(index)
            QApplication.processEvents()
            found = (
                text_problems(w)
                + overlap_problems(w)
                + scroll_problems(w)
                + combo_problems(w)
                + message_problems(w)
            )
            problems += [f"[{tabs.tabText(index)}] {p}" for p in found]
    w.tabs.setCurrentIndex(0)
    w.side_tabs.setCurrentIndex(0)
    # The banner with its longest alarm hint (shown in the row under the state).
    for alarm in ("LINK LOST", "FAILSAFE", "ESTOP"):
        w.banner.set_alarm(alarm, acknowledged=False)
        QApplication.processEvents()
        problems += [f"[alarm {alarm}] {p}" for p in text_problems(w.banner)]
    w.banner.set_alarm("", acknowledged=False)
    # Both facts on the banner, in their longest words, fit every layout (issue 20 item 2).
    for state, armed, note in (
        ("DISENGAGED", False, "no heartbeat heard yet"),
        ("FAILSAFE", True, "last heard 12 s ago"),
        ("ENGAGED", True, ""),
        ("NO CONTROL CORE", None, ""),
    ):
        w.banner.set_state(state, "", armed=armed, armed_note=note)
        QApplication.processEvents()
        problems += [f"[state {state}] {p}" for p in text_problems(w.banner)]
    # The longest words the message areas are given, shown whole in their reserved lines.
    for reason in LONG_REASONS:
        w.banner.set_state("DISENGAGED", reason, armed=False)
        QApplication.processEvents()
        problems += [f"[reason] {p}" for p in message_problems(w.banner)]
    w.timer.start()
    assert problems == [], "\n".join(dict.fromkeys(problems))


# The longest reasons the authority and the window put under the banner.
LONG_REASONS = (
    "not engaged yet — engages by itself once the sticks are centred and the throttle at zero",
    "calibration refused: the vehicle is armed: land and disarm first, then calibrate",
    "No stick commands are sent: the control core stopped — press Look again or Apply in "
    "Connections",
)
SAFETY_ROW = (
    "engage_button",
    "disengage_button",
    "arm_button",
    "disarm_button",
    "reset_button",
    "land_button",
    "hold_button",
    "estop_button",
)


@pytest.mark.parametrize("size", SIZES[:3] + SIZES[5:6], ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_safety_row_never_moves_for_a_message(flying_window, qtbot, size):
    """Issue 20 item 7: the buttons' places do not depend on any message — a reason that
    wraps, the start-up box, an alarm, a status message, a stale vehicle, the state's words."""
    w = flying_window
    settle(qtbot, w, size)
    w.timer.stop()  # the refresh would put its own words back meanwhile
    banner = w.banner

    def places() -> dict[str, tuple[int, int, int, int]]:
        QApplication.processEvents()
        return {
            name: (
                getattr(banner, name).mapTo(w, getattr(banner, name).rect().topLeft()).toTuple()
                + getattr(banner, name).size().toTuple()
            )
            for name in SAFETY_ROW
        }

    before = places()
    changes = {
        "short reason": lambda: banner.set_state("ENGAGED", "ok", armed=True),
        "wrapping reason": lambda: banner.set_state("DISENGAGED", " ".join(LONG_REASONS)),
        "armed state words": lambda: banner.set_state(
            "FAILSAFE", "link lost", armed=True, armed_note="last heard 9 s ago"
        ),
        "start-up box": lambda: w.show_startup_error(
            "Cannot open /dev/input/event7: permission denied. " * 6
        ),
        "no start-up box": lambda: w.show_startup_error(""),
        "alarm": lambda: banner.set_alarm("LINK LOST", acknowledged=False),
        "alarm acknowledged": lambda: banner.set_alarm("LINK LOST", acknowledged=True),
        "status message": lambda: w.statusBar().showMessage("vehicle: " + "PreArm: x " * 30),
        "connection error": lambda: w.connections.set_status("not applied: " + "bad " * 80),
    }
    try:
        for what, change in changes.items():
            change()
            assert places() == before, f"the safety row moved after: {what}"
    finally:
        banner.set_alarm("", acknowledged=False)
        w.show_startup_error("")
        w.timer.start()


def test_small_screens_get_the_compact_layout(flying_window, qtbot):
    w = flying_window
    assert (w.minimumWidth(), w.minimumHeight()) == (1024, 600)
    settle(qtbot, w, (1024, 600))
    assert w.is_compact()
    assert w.tabs.currentWidget() is w.vehicle_group  # the horizon, not a settings form
    assert w.vehicle.horizon.isVisible() and w.bars["roll"].isVisible()
    assert {"Vehicle", "Plot", "Tuning", "Motion"} <= set(w.tab_names())
    assert w.select_tab("Session log") and w.log_panel.isVisible()
    settle(qtbot, w, (1920, 1080))
    assert not w.is_compact()
    # Wide: everything at once, the tabs hold the settings only.
    assert w.vehicle.horizon.isVisible() and w.plot.isVisible() and w.devices.isVisible()
    assert "Vehicle" not in w.tab_names()
    assert w.tabs.currentWidget().isAncestorOf(w.log_panel)  # the chosen tab stays


def test_the_check_finds_cut_text_and_overlap(flying_window, qtbot):
    """The layout checks are not vacuous: the same window squeezed below its minimum (as a
    window manager may force it) reports cut buttons and overlapping instruments."""
    from PySide6.QtWidgets import QLayout

    w = flying_window
    layout = w.layout()
    layout.setSizeConstraint(QLayout.SizeConstraint.SetNoConstraint)
    w.setMinimumSize(0, 0)
    try:
        w.resize(700, 420)
        QApplication.processEvents()
        assert (w.width(), w.height()) == (700, 420)
        problems = text_problems(w) + overlap_problems(w)
        assert any("button text cut" in p for p in problems), problems
        assert any("overlap" in p or "sticks out" in p for p in problems), problems
    finally:
        layout.setSizeConstraint(QLayout.SizeConstraint.SetDefaultConstraint)
        w.setMinimumSize(1024, 600)


def test_the_combo_and_message_checks_find_what_is_cut(qtbot):
    """Not vacuous: a combo narrower than its text and a message longer than its area are
    reported; the same at a fitting size are not."""
    from PySide6.QtWidgets import QComboBox, QVBoxLayout, QWidget

    from app.widgets.value_label import MessageLabel

    page = QWidget()
    qtbot.addWidget(page)
    column = QVBoxLayout(page)
    combo = QComboBox()
    combo.addItem("system 2 · ardupilot fixed wing · disarmed")
    message = MessageLabel(1)
    message.set_message("not applied: " + "the port is taken by another program " * 4)
    column.addWidget(combo)
    column.addWidget(message)
    combo.setFixedWidth(90)  # as a squeezed layout would leave it
    page.resize(120, 120)
    page.show()
    QApplication.processEvents()
    assert any("combo text cut" in p for p in combo_problems(page))
    assert any("message cut" in p for p in message_problems(page))
    combo.setFixedWidth(600)
    page.resize(2400, 120)
    QApplication.processEvents()
    assert combo_problems(page) == [] and message_problems(page) == []


@pytest.mark.parametrize("size", [(1440, 900), (1600, 1000)], ids=["1440x900", "1600x1000"])
def test_three_columns_from_1440x900_as_the_docs_promise(flying_window, qtbot, size):
    """docs/gui.md: the three columns from 1440×900 — flying, with the motion output live and
    the link's URL shown (a long URL or the Motion panel's width once pushed 1600×1000 into
    the compact layout)."""
    w = flying_window
    settle(qtbot, w, (1024, 600))
    assert w.is_compact()
    settle(qtbot, w, size)
    qtbot.waitUntil(lambda: w.link.text_of("url").startswith("udpout:"), timeout=5000)
    w.refresh()
    QApplication.processEvents()
    w.resize(size[0], size[1] - 1)  # measured again with every live text in place
    w.resize(*size)
    QApplication.processEvents()
    assert not w.is_compact(), f"compact at {size}"
    settle(qtbot, w, (1366, 768))
    assert w.is_compact()
