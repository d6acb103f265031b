"""Main window with the real control core (demo pilot, built-in vehicle) on offscreen Qt."""

from __future__ import annotations

import re
import socket
import time
from dataclasses import replace

import numpy as np
import pytest
from PySide6.QtCore import Qt, QTimer
from PySide6.QtTest import QTest

from app.core.engine import CockpitCore
from app.core.input.demo import demo_sources
from app.core.types import SafetyState
from app.main_window import NO_MOTION_TEXT, MainWindow, StartOptions
from app.settings import GuiSettings, load_settings
from app.widgets.state_banner import ESTOP_SHORTCUT
from tests.widgets.started_windows import started_windows

FLYING_AT_S = 21.0  # into the demo script: climbing turn, sticks and throttle off centre


def shifted_demo_clock(seconds: float):
    """Demo time base whose start lies `seconds` in the past: the script begins mid-flight."""
    first = [True]

    def clock() -> int:
        if first[0]:
            first[0] = False
            return time.monotonic_ns() - int(seconds * 1e9)
        return time.monotonic_ns()

    return clock


def mid_flight_factory(config):
    core = CockpitCore(replace(config, sources=[]))
    start = core.start

    def start_with_demo() -> None:
        start()
        for source in demo_sources(clock=shifted_demo_clock(FLYING_AT_S)):
            core.add_source(source)

    core.start = start_with_demo
    return core


@pytest.fixture
def window(qtbot, tmp_path):
    # The wide layout: every panel visible at once.
    with started_windows(qtbot, tmp_path, size=(1600, 1000), settings_name="settings.json") as make:
        yield make


def test_window_builds_and_bars_follow_demo(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=mid_flight_factory)
    seen = []
    snapshot = w.core.snapshot

    def recording_snapshot():
        snap = snapshot()
        seen.append(snap)
        return snap

    w.core.snapshot = recording_snapshot
    qtbot.waitUntil(lambda: len(w.devices.rows()) == 3, timeout=3000)
    qtbot.waitUntil(lambda: seen and seen[-1].frame is not None, timeout=3000)
    throttles = []
    for _ in range(5):
        qtbot.wait(120)
        w.timer.stop()  # compare against the very snapshot the last refresh used
        w.refresh()
        frame = seen[-1].frame
        assert w.bars["roll"].value() == pytest.approx(frame.roll, abs=0.003)
        assert w.bars["pitch"].value() == pytest.approx(frame.pitch, abs=0.003)
        assert w.bars["yaw"].value() == pytest.approx(frame.yaw, abs=0.003)
        assert w.bars["throttle"].value() == pytest.approx(frame.throttle, abs=0.003)
        assert w.stick.position() == pytest.approx((frame.roll, frame.pitch), abs=0.003)
        throttles.append(w.bars["throttle"].value())
        w.timer.start()
    assert max(throttles) > 0.2  # mid-flight: the bars show real deflection, not rest
    assert {r.kind for r in w.devices.rows()} == {"stick", "throttle", "pedals"}
    assert not w.devices.empty_label.isVisible()
    assert len(w.plot.buffer) > 5  # the time plot is being fed


def test_no_devices_is_said_with_a_demo_offer(window, qtbot):
    w = window(StartOptions(sources=()))
    assert w.devices.empty_label.isVisible()  # no devices: said in the window, with a demo offer
    assert w.devices.demo_button.isVisible()


def test_estop_button_and_shortcut_disarm_vehicle(window, qtbot):
    from tests.widgets.parked_pilot import engage_and_arm, parked_factory

    w = window(StartOptions(sources=()), core_factory=parked_factory)
    core = w.core
    engage_and_arm(core, qtbot)
    # Keys reach shortcuts only in the active window, and offscreen Qt activates nothing itself.
    w.activateWindow()
    qtbot.waitUntil(w.isActiveWindow, timeout=3000)
    QTest.keyClick(w, Qt.Key.Key_F12)
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ESTOP, timeout=1000)
    qtbot.waitUntil(lambda: not core.snapshot().vehicle.armed, timeout=4000)
    qtbot.waitUntil(lambda: w.banner.state() == "ESTOP", timeout=1000)
    assert ESTOP_SHORTCUT in w.banner.estop_button.text()
    # Reset, arm again, and this time use the button.
    w.banner.reset_button.click()
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.DISENGAGED, timeout=1000)
    engage_and_arm(core, qtbot)
    w.banner.estop_button.click()
    qtbot.waitUntil(lambda: not core.snapshot().vehicle.armed, timeout=4000)
    assert core.snapshot().safety_state is SafetyState.ESTOP


def test_estop_shortcut_is_application_wide(window):
    w = window(StartOptions(sources=()))
    assert w.estop_action.shortcutContext() == Qt.ShortcutContext.ApplicationShortcut
    assert w.estop_action.shortcut().toString() == ESTOP_SHORTCUT


def test_busy_gui_does_not_delay_datagrams(window, qtbot):
    w = window(StartOptions(sources=("demo",), fly=True))
    core = w.core
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ENGAGED, timeout=8000)
    counts = {}

    def busy_slot() -> None:
        counts["before"] = core.sim_vehicle.counters.manual_control
        # Frames the input thread handed to the link: sent, or unchanged on the wire (at rest
        # the demo's sticks round to the same integers and only the keepalive goes out).
        link = core.snapshot().link
        sent_before = link.frames_sent + link.frames_unchanged
        time.sleep(0.2)  # the GUI thread is stuck in a slot
        counts["after"] = core.sim_vehicle.counters.manual_control
        link = core.snapshot().link
        counts["sent"] = link.frames_sent + link.frames_unchanged - sent_before

    QTimer.singleShot(0, busy_slot)
    qtbot.waitUntil(lambda: "after" in counts, timeout=2000)
    # 50 Hz keepalive at least: ~10 datagrams in 200 ms; demand a generous 4.
    assert counts["after"] - counts["before"] >= 4, counts
    assert counts["sent"] >= 4, counts


def test_engage_refusal_reason_is_shown(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=mid_flight_factory)
    qtbot.waitUntil(lambda: w.core.snapshot().frame is not None, timeout=3000)
    # No engage without a vehicle heartbeat: on a loaded machine it may come after the frame.
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.link_up, timeout=5000)
    qtbot.waitUntil(w.banner.engage_button.isEnabled, timeout=2000)
    w.banner.engage_button.click()
    # Mid-flight the sticks are off centre / throttle is up: the neutral check refuses.
    words = ("throttle", "roll", "pitch", "yaw")
    qtbot.waitUntil(lambda: any(word in w.banner.reason() for word in words), timeout=2000)
    assert w.core.snapshot().safety_state is SafetyState.DISENGAGED


def test_connection_settings_are_remembered(window, qtbot, tmp_path):
    w = window(StartOptions(sources=()))
    w.connections.send_mode.setCurrentText("fixed")
    w.connections.fixed.setValue(40)
    w.connections.apply_button.click()
    assert w.core is not None and w.core.config.send_mode == "fixed"
    assert w.core.config.fixed_hz == 40
    saved, problems = load_settings(tmp_path / "settings.json")
    assert problems == []
    assert saved.send_mode == "fixed" and saved.fixed_hz == 40.0


def test_demo_button_starts_demo_pilot(window, qtbot):
    w = window(StartOptions(sources=()))
    w.devices.demo_button.click()
    qtbot.waitUntil(lambda: len(w.devices.rows()) == 3, timeout=3000)
    assert w.core.config.auto_engage and w.core.config.auto_arm
    assert not w.devices.empty_label.isVisible()


def test_tuning_reaches_pipeline_at_once_and_saves(window, qtbot):
    from app.core import xdg
    from app.core.processing.profiles import load_profile

    w = window(StartOptions(sources=("demo",)))
    qtbot.waitUntil(lambda: w.tuning.device.count() == 3, timeout=3000)
    assert w.select_tab("Tuning")
    device_id, code = w.tuning.device_id(), w.tuning.axis_code()
    w.tuning.dead_zone.setValue(20.0)  # shown in %
    assert w.core.pipeline.profile(device_id).axis(code).dead_zone == pytest.approx(0.2)
    x, y = w.tuning.curve_data()
    assert np.all(y[np.abs(x) < 0.19] == 0.0) and y[-1] == pytest.approx(1.0)
    w.tuning.save_button.click()
    saved = list(xdg.user_profiles_dir().glob("*.json"))
    assert len(saved) == 1
    assert load_profile(saved[0]).axis(code).dead_zone == pytest.approx(0.2)


def test_session_log_plays_back_in_bars(window, qtbot, tmp_path):
    from app.core.logs.session_log import COLUMNS

    log = tmp_path / "session.csv"
    lines = [",".join(COLUMNS)]
    for i in range(50):
        cells = dict.fromkeys(COLUMNS, "")
        cells.update(t_s=f"{i * 0.02:.2f}", seq=str(i), row="frame", safety="ENGAGED")
        cells.update(roll_norm=f"{i / 50:.3f}", roll_final=f"{i / 50:.3f}", throttle_final="0.7")
        lines.append(",".join(cells[c] for c in COLUMNS))
    log.write_text("\n".join(lines) + "\n")
    w = window(StartOptions(sources=()))
    w.open_playback(log)
    w._seek(0.5)
    w.refresh()
    assert w.bars["roll"].value() == pytest.approx(0.5, abs=0.01)
    assert w.bars["throttle"].value() == pytest.approx(0.7)
    assert w.log_panel.play_button.isEnabled()
    assert "0.50 s" in w.log_panel.time_label.text()
    w.close_playback()
    w.refresh()
    assert not w.log_panel.play_button.isEnabled() or w.playback is None


def no_input_factory(input_dir):
    """A core whose evdev discovery looks at an empty dir, whatever hardware this machine has."""

    def make(config):
        return CockpitCore(replace(config, input_dir=str(input_dir)))

    return make


def test_bare_start_without_devices_falls_back_to_demo(window, qtbot, tmp_path):
    factory = no_input_factory(tmp_path / "no-input")
    w = window(StartOptions(sources=("evdev",), demo_fallback=True), core_factory=factory)
    qtbot.waitUntil(lambda: len(w.devices.rows()) == 3, timeout=3000)
    assert w.core.config.sources == ["demo"]
    assert "demo pilot" in w.startup_label.text()
    assert "no-input" in w.startup_label.text()  # and says why


def test_no_devices_says_why_without_fallback(window, qtbot, tmp_path):
    factory = no_input_factory(tmp_path / "no-input")
    w = window(StartOptions(sources=("evdev",)), core_factory=factory)
    assert len(w.devices.rows()) == 0
    assert w.core.config.sources == ["evdev"]
    assert "no-input" in w.devices.empty_label.text()


# ---------------------------------------------------------------------------- motion output


@pytest.fixture
def motion_receiver():
    """A UDP socket on loopback standing in for the motion platform controller."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(3.0)
    yield sock
    sock.close()


def motion_window(qtbot, tmp_path, settings: GuiSettings, options: StartOptions) -> MainWindow:
    w = MainWindow(settings, options, settings_file=tmp_path / "settings.json")
    qtbot.addWidget(w)
    w.resize(1400, 900)
    w.show()
    return w


def test_motion_output_from_settings_feeds_the_motion_tab(qtbot, tmp_path, motion_receiver):
    port = motion_receiver.getsockname()[1]
    settings = GuiSettings(motion_out=f"udp:127.0.0.1:{port}")
    w = motion_window(qtbot, tmp_path, settings, StartOptions(sources=("demo",)))
    try:
        assert w.start_core(), w.startup_label.text()
        assert w.core.config.motion_out == f"udp:127.0.0.1:{port}"
        assert w.core.config.motion_config is None  # empty = the shipped default rig
        assert motion_receiver.recv(2048)  # real packets reach the platform's port
        assert w.select_tab("Motion")
        qtbot.waitUntil(w.motion_live, timeout=2000)
        footer = w.motion_panel.footer_label
        qtbot.waitUntil(lambda: bool(re.search(r"packets [1-9]", footer.text())), timeout=3000)
        assert f"udp:127.0.0.1:{port}" in w.motion_panel.footer_label.text()
        assert not w.startup_label.isVisible()

        # Preset: the panel's combo reaches the output.
        panel = w.motion_panel
        panel.preset_combo.setCurrentIndex(panel.preset_combo.findText("aggressive"))
        qtbot.waitUntil(lambda: w.core.motion.snapshot().preset == "aggressive", timeout=2000)
        assert "aggressive" in w.statusBar().currentMessage()

        # Park, then Resume, from the panel's buttons.
        panel.park_button.click()
        qtbot.waitUntil(lambda: w.core.motion.snapshot().reason == "operator", timeout=2000)
        assert w.core.motion.snapshot().parked
        qtbot.waitUntil(panel.resume_button.isEnabled, timeout=2000)
        panel.resume_button.click()
        qtbot.waitUntil(lambda: w.core.motion.snapshot().reason != "operator", timeout=2000)
    finally:
        w.stop_core()


def test_unknown_preset_is_reported_in_the_status_bar(qtbot, tmp_path, motion_receiver):
    port = motion_receiver.getsockname()[1]
    settings = GuiSettings(motion_out=f"udp:127.0.0.1:{port}")
    w = motion_window(qtbot, tmp_path, settings, StartOptions(sources=()))
    try:
        assert w.start_core(), w.startup_label.text()
        w.set_motion_preset("wild")
        assert "unknown washout preset 'wild'" in w.statusBar().currentMessage()
    finally:
        w.stop_core()


def test_bad_motion_config_is_shown_and_the_cockpit_flies_without_it(qtbot, tmp_path):
    bad = tmp_path / "rig.json"
    bad.write_text("{not json")
    settings = GuiSettings(motion_out="udp:127.0.0.1:9", motion_config=str(bad))
    w = motion_window(qtbot, tmp_path, settings, StartOptions(sources=("demo",), fly=True))
    try:
        assert w.start_core()
        core = w.core
        assert core.motion is None and core.config.motion_out is None
        assert core.config.sources == ["demo"]  # the devices were kept
        assert str(bad) in w.startup_label.text()
        assert "without the motion platform" in w.startup_label.text()
        assert w.startup_label.isVisible()
        w.select_tab("motion")
        w.refresh()
        assert not w.motion_live()
        assert "not running" in w.motion_message.text() and str(bad) in w.motion_message.text()
        # ...and it still flies: the demo engages and commands reach the built-in vehicle.
        qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ENGAGED, timeout=8000)
        qtbot.waitUntil(lambda: core.sim_vehicle.counters.manual_control > 10, timeout=3000)
    finally:
        w.stop_core()


def test_bad_motion_output_and_bad_source_are_both_named(qtbot, tmp_path):
    settings = GuiSettings(motion_out="serial:/nonexistent/tty-motion,115200")
    options = StartOptions(sources=(f"evemu:{tmp_path / 'missing.evemu'}",))
    w = motion_window(qtbot, tmp_path, settings, options)
    try:
        assert w.start_core()
        text = w.startup_label.text()
        assert "tty-motion" in text and "missing.evemu" in text
        assert "without the motion platform and without input devices" in text
        assert w.core.config.sources == [] and w.core.config.motion_out is None
        assert "tty-motion" in w.motion_message.text()
        assert "missing.evemu" not in w.motion_message.text()  # only the motion output's error
    finally:
        w.stop_core()


def test_no_motion_output_says_so_instead_of_zeros(window):
    w = window(StartOptions(sources=("demo",)))
    assert w.core.config.motion_out is None
    w.select_tab("Motion")
    w.refresh()
    assert not w.motion_live()
    assert w.motion_message.text() == NO_MOTION_TEXT
    assert w.motion_message.isVisible() and not w.motion_panel.isVisible()


def test_motion_settings_apply_persist_and_reach_the_core(window, tmp_path, motion_receiver):
    port = motion_receiver.getsockname()[1]
    w = window(StartOptions(sources=()))
    w.connections.motion_out.setText(f" udp:127.0.0.1:{port} ")
    w.connections.apply_button.click()
    assert w.core.config.motion_out == f"udp:127.0.0.1:{port}"
    assert w.core.motion is not None
    assert f"motion output to udp:127.0.0.1:{port}" in w.connections.status.text()
    saved, problems = load_settings(tmp_path / "settings.json")
    assert problems == [] and saved.motion_out == f"udp:127.0.0.1:{port}"
    # A malformed spec is refused in the panel and never reaches the core.
    core = w.core
    w.connections.motion_out.setText("udp:127.0.0.1")
    w.connections.apply_button.click()
    assert w.core is core
    assert "motion_out" in w.connections.status.text()
    assert "missing port" in w.connections.status.text()


def test_time_plot_redraws_on_alternate_ticks_while_bars_follow_every_tick(window, qtbot):
    """The pyqtgraph plot is the costly paint: it is redrawn every second tick (30 Hz), the
    bars every tick; the plot still gets one sample per tick."""
    w = window(StartOptions(sources=()), core_factory=mid_flight_factory)
    qtbot.waitUntil(lambda: w.core.snapshot().frame is not None, timeout=3000)
    w.timer.stop()
    redraws = []
    redraw = w.plot.redraw
    w.plot.redraw = lambda *a, **k: (redraws.append(w.refresh_count), redraw(*a, **k))
    samples0 = len(w.plot.buffer)
    bar_values = []
    for _ in range(8):
        qtbot.wait(12)
        w.refresh()
        bar_values.append(w.bars["roll"].value())
        assert w.bars["roll"].value() == pytest.approx(w.core.snapshot().frame.roll, abs=0.05)
    assert len(w.plot.buffer) - samples0 == 8  # a sample per tick
    assert len(redraws) == 4 and all(n % 2 == 0 for n in redraws)
    x, y = w.plot.filtered_curve.getData()
    assert x is not None and len(x) > 5 and np.all(np.isfinite(y))
    assert x[-1] == pytest.approx(0.0, abs=0.05)  # newest sample at "now" on the x axis
