"""The cockpit window at the sizes of real cockpit panels and desktops (1024×600 up to
1920×1080): no text cut, no widgets overlapping, nothing sticking out (offscreen Qt)."""

from __future__ import annotations

import pytest
from PySide6.QtWidgets import QApplication

from app.core.engine import free_udp_port
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from app.widgets.theme import apply_theme
from tests.widgets.layout_check import overlap_problems, scroll_problems, text_problems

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
            found = text_problems(w) + overlap_problems(w) + scroll_problems(w)
            problems += [f"[{tabs.tabText(index)}] {p}" for p in found]
    w.tabs.setCurrentIndex(0)
    w.side_tabs.setCurrentIndex(0)
    # The banner with its longest alarm hint (shown in the row under the state).
    for alarm in ("LINK LOST", "FAILSAFE", "ESTOP"):
        w.banner.set_alarm(alarm, acknowledged=False)
        QApplication.processEvents()
        problems += [f"[alarm {alarm}] {p}" for p in text_problems(w.banner)]
    w.banner.set_alarm("", acknowledged=False)
    w.timer.start()
    assert problems == [], "\n".join(dict.fromkeys(problems))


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
