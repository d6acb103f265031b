"""Small things seen on screen (issue 20 item 10): no negative zero, visible check boxes and
spin-box arrows, a plain Close in the F1 dialog, F8 only when Disarm is offered, and a
--screenshot run that leaves the user's settings alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QImage
from PySide6.QtWidgets import (
    QApplication,
    QCheckBox,
    QDialogButtonBox,
    QDoubleSpinBox,
    QVBoxLayout,
    QWidget,
)

from app.core import xdg
from app.widgets.control_bar import ControlBar
from app.widgets.shortcuts_dialog import ShortcutsDialog
from app.widgets.theme import STYLE_SHEET_FILE
from app.widgets.value_label import signed
from tests.widgets.parked_pilot import engage_and_arm
from tests.widgets.started_windows import started_windows

TREE = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("value", "decimals", "text"),
    [
        (-0.001, 2, "+0.00"),
        (-0.0049, 2, "+0.00"),
        (-0.0, 2, "+0.00"),
        (-0.006, 2, "-0.01"),
        (0.25, 2, "+0.25"),
        (-0.04, 1, "+0.0"),
        (-0.06, 1, "-0.1"),
    ],
)
def test_signed_never_shows_negative_zero(value, decimals, text):
    assert signed(value, decimals) == text


def test_a_centred_bar_just_below_zero_reads_plus_zero(qtbot):
    bar = ControlBar("ROLL")
    qtbot.addWidget(bar)
    bar.set_present(True)
    bar.set_value(-0.001)
    assert bar.number_text() == "+0.00"
    bar.set_value(-0.5)
    assert bar.number_text() == "-0.50"


def test_f1_dialog_close_button_has_no_stock_icon(qtbot):
    dialog = ShortcutsDialog(())
    qtbot.addWidget(dialog)
    close = dialog.findChild(QDialogButtonBox).button(QDialogButtonBox.StandardButton.Close)
    assert close.icon().isNull() and close.text().replace("&", "") == "Close"


def _sheet() -> str:
    path = xdg.resources_dir() / STYLE_SHEET_FILE
    return path.read_text(encoding="utf-8").replace("%ARROWS%", path.parent.as_posix())


def _grey(widget: QWidget) -> np.ndarray:
    image = widget.grab().toImage().convertToFormat(QImage.Format.Format_Grayscale8)
    rows = np.frombuffer(image.constBits(), dtype=np.uint8).reshape(
        image.height(), image.bytesPerLine()
    )
    return rows[:, : image.width()].astype(int)


def test_unchecked_box_and_spin_arrows_stand_out_on_the_dark_theme(qtbot):
    holder = QWidget()
    holder.setStyleSheet(_sheet())
    box = QCheckBox("inverted")
    spin = QDoubleSpinBox()
    spin.setFixedWidth(140)
    layout = QVBoxLayout(holder)
    layout.addWidget(box)
    layout.addWidget(spin)
    qtbot.addWidget(holder)
    holder.show()
    qtbot.waitExposed(holder)
    assert not box.isChecked()
    indicator = _grey(box)[:, :20]
    # The unchecked box's border (#9aa0ae, grey ~160) against the panel (~20).
    assert (indicator > 120).sum() >= 30
    arrows = _grey(spin)[:, -16:]
    assert (arrows > 180).sum() >= 10  # the light arrows (#ebeef5) in both step buttons
    top, bottom = arrows[: arrows.shape[0] // 2], arrows[arrows.shape[0] // 2 :]
    assert (top > 180).any() and (bottom > 180).any()


def test_f8_disarms_only_while_the_disarm_button_is_offered(qtbot, tmp_path):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    from app.main_window import MainWindow, StartOptions
    from app.settings import GuiSettings

    w = MainWindow(GuiSettings(), StartOptions(sources=()), settings_file=tmp_path / "s.json")
    qtbot.addWidget(w)
    w.show()
    w.activateWindow()
    qtbot.waitUntil(w.isActiveWindow, timeout=3000)
    calls = []
    w._command = lambda name: calls.append(name)
    w.banner.disarm_button.clicked.disconnect()
    w.banner.disarm_button.clicked.connect(lambda: calls.append("disarm"))
    w.banner.disarm_button.setEnabled(False)
    QTest.keyClick(w, Qt.Key.Key_F8)
    assert calls == []
    w.banner.disarm_button.setEnabled(True)
    QTest.keyClick(w, Qt.Key.Key_F8)
    assert calls == ["disarm"]


def test_screenshot_run_leaves_the_settings_file_alone(tmp_path):
    settings = tmp_path / "settings.json"
    settings.write_text(json.dumps({"tab": "Plot"}) + "\n", encoding="utf-8")
    before = settings.read_bytes()
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "app",
            "--demo",
            "--size",
            "1100x700",
            "--quit-after",
            "2",
            "--settings",
            str(settings),
            "--screenshot",
            str(tmp_path / "shot.png"),
        ],
        cwd=TREE,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "shot.png").exists()
    assert settings.read_bytes() == before
    assert not list(tmp_path.glob(".settings-*"))


# ---------------------------------------------------------------- words said once
def _acked(statustext: str) -> str:
    import time

    from pymavlink.dialects.v20 import common as mav2

    from app.core.link.commands import CommandQueue
    from app.core.types import StatusText

    said: list[StatusText] = []
    queue = CommandQueue(
        send=lambda *a: None,
        emit=lambda *a: None,
        statustexts=lambda: tuple(said),
        target_system=lambda: 1,
        retry_ns=10**9,
        attempts=3,
    )
    handle = queue.start(
        "set_mode", "mode STABILIZED", mav2.MAV_CMD_DO_SET_MODE, (1.0,), connected=True
    )
    said.append(StatusText(time.monotonic_ns(), 6, statustext))
    queue.on_ack(mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_RESULT_ACCEPTED, time.monotonic_ns())
    result = handle.wait(1.0)
    assert result is not None
    return result.text


def test_a_command_answer_does_not_repeat_its_own_words():
    assert _acked("mode STABILIZED") == "mode STABILIZED accepted"
    assert _acked("Mode Stabilized") == "mode STABILIZED accepted"
    assert _acked("Switched to stabilized") == "mode STABILIZED accepted: switched to stabilized"


def test_the_estop_next_step_does_not_repeat_the_confirmation():
    from app.core.control.safety import SafetyArbiter, SafetyConfig
    from app.core.types import SafetyState, VehicleState

    class Actions:
        def __getattr__(self, name):
            return lambda *a, **k: None

    arbiter = SafetyArbiter(SafetyConfig(), Actions(), clock=lambda: 10**9)
    arbiter.estop("test")
    assert arbiter.state is SafetyState.ESTOP
    arbiter.observe_vehicle(VehicleState(link_up=True, armed=False, t_heartbeat_ns=2 * 10**9))
    arbiter.tick(3 * 10**9, VehicleState(link_up=True, armed=False, t_heartbeat_ns=2 * 10**9))
    status = arbiter.status()
    words = " — ".join(p for p in (status.estop_detail, status.next_step) if p)
    assert words.lower().count("disarmed") <= 1, words
    assert "Reset E-stop" in status.next_step


@pytest.fixture
def demo_window(qtbot, tmp_path):
    from app.main_window import StartOptions

    with started_windows(qtbot, tmp_path, size=(1280, 800)) as make:
        yield lambda: make(StartOptions(sources=("demo",)))


def test_engaged_banner_says_the_next_step_not_neutral_check_passed(demo_window, qtbot):
    w = demo_window()
    # The demo pilot rests (throttle zero: the vehicle is not armed) until the vehicle is known.
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.link_up, timeout=10000)
    qtbot.waitUntil(lambda: w.core.snapshot().control.engage_allowed, timeout=10000)
    w.engage()
    qtbot.waitUntil(lambda: w.banner.state() == "ENGAGED", timeout=10000)
    qtbot.waitUntil(lambda: "Arm" in w.banner.reason(), timeout=5000)
    assert "neutral check passed" not in w.banner.reason()
    assert w.core.snapshot().safety_reason == "neutral check passed"  # the core still knows


def test_an_engage_refusal_leaves_the_banner_once_its_cause_is_gone(demo_window, qtbot):
    from dataclasses import replace

    from app.core.control.safety import EngageResult

    w = demo_window()
    qtbot.waitUntil(lambda: w.core.snapshot().control.engage_allowed, timeout=10000)
    real_snapshot = w.core.snapshot
    refusing = [True]

    def snapshot():
        snap = real_snapshot()
        if refusing[0]:  # the throttle is still up: the authority would refuse
            return replace(snap, control=replace(snap.control, engage_allowed=False))
        return snap

    w.core.snapshot = snapshot
    w.core.engage = lambda: EngageResult("refused", "throttle at 5 %, pull it to zero")
    w.engage()
    qtbot.waitUntil(lambda: w.banner.reason() == "throttle at 5 %, pull it to zero", timeout=3000)
    count = w.refresh_count
    qtbot.waitUntil(lambda: w.refresh_count > count + 3, timeout=3000)
    assert w.banner.reason() == "throttle at 5 %, pull it to zero"  # stays while it holds
    refusing[0] = False  # throttle pulled to zero: the authority would engage now
    qtbot.waitUntil(lambda: "throttle at 5 %" not in w.banner.reason(), timeout=3000)
    assert w.bars["throttle"].number_text() == "0 %"
    assert "Engage" in w.banner.reason()  # the authority's own next step instead


# ---------------------------------------------------------------- widths and places
def test_a_long_link_url_is_elided_and_never_widens_the_panel(qtbot):
    from app.widgets.link_panel import LinkPanel

    panel = LinkPanel()
    qtbot.addWidget(panel)
    url = "udpout:vehicle-over-the-long-radio-link.example.org:14550"
    panel.set_values(
        p50_ms=0.4, p99_ms=2.0, send_rate_hz=50, frames_sent=9, bad_datagrams=0, url=url
    )
    assert panel.minimumSizeHint().width() < 260
    panel.resize(240, 300)
    panel.show()
    qtbot.waitExposed(panel)
    label = panel.values["url"]
    assert panel.text_of("url") == url and label.toolTip() == url
    assert "…" in label.text() and label.text().startswith("udpout:")
    assert label.fontMetrics().horizontalAdvance(label.text()) <= label.width()


def test_compact_vehicle_values_sit_right_under_their_captions(qtbot):
    from PySide6.QtWidgets import QLabel

    from app.core.types import VehicleState
    from app.widgets.vehicle_panel import VehiclePanel

    panel = VehiclePanel()
    qtbot.addWidget(panel)
    panel.set_compact(True)
    panel.resize(900, 330)  # a short, wide tab page: horizon beside the numbers
    panel.show()
    qtbot.waitExposed(panel)
    panel.set_vehicle(VehicleState(link_up=True, alt_m=12.0, climb=-0.01, mode="STABILIZED"))
    captions = {c.text().lower(): c for c in panel.findChildren(QLabel, "caption")}
    for name in ("heading", "altitude", "climb", "mode"):
        caption, value = captions[name], panel.values[name]
        assert abs(value.x() - caption.x()) <= 4, name  # left edges line up
        gap = value.y() - (caption.y() + caption.height())
        assert 0 <= gap <= 12, (name, gap)  # right below, not across a stretched row
    assert panel.text_of("climb") == "+0.0 m/s"  # and never "-0.0"


def test_motion_values_never_show_negative_zero():
    from app.widgets.motion_panel import format_pose_value

    assert format_pose_value("heave", -0.0001) == "+0.000 m"
    assert format_pose_value("roll", -0.0001) == "+0.0 °"
    assert format_pose_value("surge", -0.25) == "-0.250 m"


@pytest.mark.parametrize(
    ("lo", "hi", "seen"),
    [
        (0, 1023, (20, 1011)),
        (0, 255, (10, 99)),
        (-32768, 32767, (-9999, 9999)),
        (0, 1023, (0, 1023)),
    ],
)
def test_range_text_fits_whatever_the_measured_numbers(qtbot, lo, hi, seen):
    """'20..1011 / 0..1023' is wider than '0..1023 / 0..1023': it was cut to '0..102'."""
    from app.widgets.range_bar import RangeBar

    holder = QWidget()
    holder.setStyleSheet(_sheet())  # the cockpit's font decides the widths
    bar = RangeBar("Roll (ABS_X)", lo, hi, holder)
    qtbot.addWidget(holder)
    holder.show()
    bar.resize(bar.minimumSizeHint())
    bar.set_range(*seen, seen[0])
    assert bar.range_text().startswith(f"{seen[0]}..{seen[1]}")
    assert bar.text_fits(), (bar.range_text(), bar.width())


def test_at_1920x1080_the_tuning_device_box_shows_the_whole_name(demo_window, qtbot, qapp):
    from app.widgets.theme import apply_theme

    apply_theme(qapp)  # the cockpit's fonts decide what fits
    try:
        w = demo_window()
        w.resize(1920, 1080)
        assert w.select_tab("Tuning")
        combo = w.tuning.device
        qtbot.waitUntil(lambda: combo.count() == 3, timeout=10000)
        qtbot.waitUntil(lambda: not w.is_compact(), timeout=5000)
        QApplication.processEvents()
        names = [combo.itemText(i) for i in range(combo.count())]
        widest = max(combo.fontMetrics().horizontalAdvance(n) for n in names)
        assert combo.width() >= widest + 24, (names, combo.width())  # text + the arrow
    finally:
        qapp.setStyleSheet("")


def test_compact_layout_shows_the_latency_beside_the_vehicle(demo_window, qtbot):
    w = demo_window()
    w.resize(1366, 768)
    qtbot.waitUntil(w.is_compact, timeout=5000)
    assert w.select_tab("Vehicle")
    # The demo pilot rests (sticks centred, throttle closed: nothing changes, nothing is sent
    # but the first frame) until the vehicle is armed; armed, it flies and the link measures
    # each frame's latency.
    engage_and_arm(w.core, qtbot, timeout_ms=10000)
    latency = w.vehicle.values["latency"]
    qtbot.waitUntil(lambda: w.vehicle.text_of("latency").endswith(" ms"), timeout=10000)
    assert latency.isVisible() and not w.link.isVisible()  # the Link tab is not the one shown
    p50, p99 = (float(x) for x in w.vehicle.text_of("latency").removesuffix(" ms").split(" / "))
    assert 0 < p50 <= p99
    w.resize(1920, 1080)
    qtbot.waitUntil(lambda: not w.is_compact(), timeout=5000)
    assert not latency.isVisible() and w.link.isVisible()  # wide: the Link panel says it


def test_devices_profile_names_are_whole_or_hidden_and_the_columns_fill_the_table(qtbot):
    from app.core.input.demo import DEMO_PEDALS, DEMO_STICK, DEMO_THROTTLE
    from app.widgets.devices_panel import DeviceRow, DevicesPanel

    panel = DevicesPanel()
    qtbot.addWidget(panel)
    panel.resize(900, 260)
    panel.show()
    # Shipped profiles named like their devices, as the demo's are.
    devices = ((DEMO_STICK, "stick"), (DEMO_THROTTLE, "throttle"), (DEMO_PEDALS, "pedals"))
    panel.set_rows(
        [
            DeviceRow(i.path, i.identity.name, kind, i.identity.name, "connected", origin="shipped")
            for i, kind in devices
        ]
    )
    table = panel.table
    metrics = table.fontMetrics()
    shown_whole = hidden = 0
    for width in range(320, 900, 20):
        panel.resize(width, 260)
        QApplication.processEvents()
        available = table.viewport().width()
        columns = [c for c in range(table.columnCount()) if not table.isColumnHidden(c)]
        assert sum(table.columnWidth(c) for c in columns) == available, width  # fills it
        if table.isColumnHidden(DevicesPanel.PROFILE):
            hidden += 1
            continue
        shown_whole += 1
        for r in range(table.rowCount()):
            text = table.item(r, DevicesPanel.PROFILE).text()
            need = metrics.horizontalAdvance(text)
            assert need < table.columnWidth(DevicesPanel.PROFILE), (width, text)  # not cut
    assert shown_whole and hidden  # the sweep saw both
