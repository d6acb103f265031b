"""The window in flight (issue 20 items 1-5, 7, 8 and the window side of issue 19): tuning that
cannot flip a control while armed, ENGAGED · ARMED on the banner, Arm by the authority's word,
Apply and reconnect that keeps the running link, E-STOP's words with Land and Hold beside it,
the demo that says it flies, and the vehicle's identity and freshness. Offscreen Qt."""

from __future__ import annotations

import re
import time
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication

from app.core.control.safety import ControlResult
from app.core.engine import CockpitCore, free_udp_port
from app.core.types import HeardVehicle, SafetyState, VehicleState
from app.core_lifecycle import DEMO_REAL_LINK_TEXT, FLY_DEMO_TEXT, STOP_DEMO_TEXT
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from app.shortcuts import SHORTCUTS
from app.widgets.state_banner import (
    ESTOP_SHORTCUT,
    ESTOP_WORDS,
    HOLD_SHORTCUT,
    LAND_SHORTCUT,
    StateBanner,
)
from app.widgets.vehicle_panel import VehiclePanel
from tests.widgets.parked_pilot import engage_and_arm, parked_factory
from tests.widgets.started_windows import started_windows
from tests.widgets.test_tuning_panel import ABS_X, STICK, STICK_PROFILE, FakeCore, attach

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def window(qtbot, tmp_path):
    with started_windows(qtbot, tmp_path, size=(1280, 800)) as make:
        yield make


# ---------------------------------------------------------------- item 1: tuning in flight
@pytest.fixture
def armed_stick_panel(qtbot):
    from app.core.processing.pipeline import Pipeline
    from app.widgets.tuning_panel import TuningPanel

    pipeline = Pipeline()
    pipeline.attach("stick", STICK, STICK_PROFILE)
    panel = TuningPanel()
    qtbot.addWidget(panel)
    panel.resize(900, 520)
    panel.show()
    panel.set_core(FakeCore(pipeline))
    attach(panel)
    assert panel.axis_code() == ABS_X  # roll: not inverted, 4 % dead zone, EMA 8 Hz, linear
    return panel, pipeline


def test_tuning_refuses_invert_and_curve_type_while_armed_with_the_reason(armed_stick_panel):
    panel, pipeline = armed_stick_panel
    sent = []
    panel.config_changed.connect(lambda *args: sent.append(args))
    panel.set_armed(True)
    panel.invert.setChecked(True)
    assert not panel.invert.isChecked()  # the form went back
    assert "Refused while the vehicle is armed" in panel.message.text()
    assert "invert off → on" in panel.message.text()
    panel.curve_type.setCurrentIndex(panel.curve_type.findData("expo"))
    assert panel.curve_kind() == "linear"
    assert "curve linear → expo" in panel.message.text()
    assert sent == [] and pipeline.profile("stick").axis(ABS_X).invert is False


def test_tuning_stages_a_change_of_degree_until_apply_with_before_and_after(armed_stick_panel):
    panel, pipeline = armed_stick_panel
    sent = []
    panel.config_changed.connect(lambda device, code, cfg: sent.append(cfg))
    panel.set_armed(True)
    assert panel.before_curve_data()[0].size == 0  # nothing staged: one curve
    panel.dead_zone.setValue(20.0)
    assert sent == [] and pipeline.profile("stick").axis(ABS_X).dead_zone == pytest.approx(0.04)
    assert "Staged: dead zone 4.0 % → 20.0 %" in panel.message.text()
    assert panel.apply_button.isEnabled() and panel.discard_button.isEnabled()
    # Before (dashed, in use) and after (the change) on the curve: at 10 % input they differ.
    bx, by = panel.before_curve_data()
    ax, ay = panel.curve_data()
    assert np.interp(0.1, bx, by) > 0.0 and np.interp(0.1, ax, ay) == pytest.approx(0.0)
    panel.apply_button.click()
    assert len(sent) == 1 and sent[0].dead_zone == pytest.approx(0.2)
    assert panel.before_curve_data()[0].size == 0 and not panel.apply_button.isEnabled()
    assert "Applied: dead zone 4.0 % → 20.0 %" in panel.message.text()


def test_tuning_discard_goes_back_and_disarmed_edits_are_live(armed_stick_panel):
    panel, _pipeline = armed_stick_panel
    sent = []
    panel.config_changed.connect(lambda device, code, cfg: sent.append(cfg))
    panel.set_armed(True)
    panel.ema_cutoff.setValue(15.0)
    assert panel.staged()
    panel.discard_button.click()
    assert not panel.staged() and panel.ema_cutoff.value() == pytest.approx(8.0)
    assert sent == []
    panel.set_armed(False)  # on the ground: live as before
    panel.invert.setChecked(True)
    assert len(sent) == 1 and sent[0].invert is True


def test_window_passes_the_heartbeats_armed_to_tuning(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    assert not w.tuning.armed()
    engage_and_arm(w.core, qtbot)
    qtbot.waitUntil(w.tuning.armed, timeout=3000)


# ---------------------------------------------------------------- item 2: the banner says ARMED
def test_banner_says_armed_in_words_and_shape_not_only_hue(qtbot):
    banner = StateBanner()
    qtbot.addWidget(banner)
    banner.set_state("ENGAGED", "", armed=True)
    assert banner.state_text() == "ENGAGED · ARMED"
    armed_style = banner.state_label.styleSheet()
    assert "border: 4px solid #ffffff" in armed_style  # the heavy frame: a shape
    banner.set_state("ENGAGED", "", armed=False)
    assert banner.state_text() == "ENGAGED · disarmed"
    disarmed_style = banner.state_label.styleSheet()
    assert "transparent" in disarmed_style
    # Same hue either way (ENGAGED's green): the difference is words and frame.
    colour = re.search(r"background-color: (#\w+)", armed_style).group(1)
    assert colour in disarmed_style
    banner.set_state("FAILSAFE", "", armed=True, armed_note="last heard 5 s ago")
    assert banner.state_text() == "FAILSAFE · ARMED?"
    assert "last heard 5 s ago" in banner.state_label.toolTip()
    banner.set_state("NO CONTROL CORE", "", armed=None)
    assert banner.state_text() == "NO CONTROL CORE"


def test_window_banner_shows_engaged_armed_from_the_heartbeat(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    qtbot.waitUntil(lambda: w.banner.state_text() == "DISENGAGED · disarmed", timeout=5000)
    engage_and_arm(w.core, qtbot)
    qtbot.waitUntil(lambda: w.banner.state_text() == "ENGAGED · ARMED", timeout=3000)
    w.core.disarm()
    qtbot.waitUntil(lambda: w.banner.state_text() == "ENGAGED · disarmed", timeout=5000)


# ---------------------------------------------------------------- item 3: Arm by the authority
def test_arm_button_follows_arm_allowed_with_blocker_and_pending(qtbot):
    banner = StateBanner()
    qtbot.addWidget(banner)
    assert not banner.arm_button.isEnabled()  # nothing said yet: never armable by default
    banner.set_arm_status(False, "throttle at 59 %, pull it to zero to arm")
    assert not banner.arm_button.isEnabled()
    assert banner.arm_button.toolTip() == "throttle at 59 %, pull it to zero to arm"
    banner.set_state("ENGAGED", "", armed=False)  # the state alone never enables it
    assert not banner.arm_button.isEnabled()
    banner.set_arm_status(True, "")
    assert banner.arm_button.isEnabled() and "hold" in banner.arm_button.toolTip().lower()
    banner.set_arm_status(False, "arm requested", "streaming sticks 0.3 s of 0.5 s")
    assert banner.arm_button.text().startswith("Arming")
    assert "streaming sticks 0.3 s of 0.5 s" in banner.arm_button.toolTip()


def test_window_arm_disabled_while_disengaged_and_f7_says_why(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    core = w.core
    qtbot.waitUntil(lambda: core.snapshot().vehicle.link_up, timeout=5000)
    qtbot.waitUntil(lambda: "engage first" in w.banner.arm_button.toolTip(), timeout=3000)
    assert not w.banner.arm_button.isEnabled()
    QTest.keyPress(w, Qt.Key.Key_F7)
    QTest.keyRelease(w, Qt.Key.Key_F7)
    assert "arm not possible" in w.statusBar().currentMessage()
    assert "engage first" in w.statusBar().currentMessage()
    assert core.safety.arms_sent == 0
    qtbot.waitUntil(lambda: core.engage().ok and w.banner.arm_button.isEnabled(), timeout=5000)


# ---------------------------------------------------------------- item 4: Apply and reconnect
def test_apply_is_refused_while_armed_and_the_field_shows_the_running_link(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    engage_and_arm(w.core, qtbot)
    before = w.core
    w.connections.url.setText(f"udpin:127.0.0.1:{free_udp_port()}")
    w.connections.apply_button.click()
    assert w.core is before and before.running
    status = w.connections.status.text()
    assert "not applied" in status and "armed" in status, status
    assert w.connections.url.text() == ""  # the running link: the built-in vehicle
    assert w.core.snapshot().safety_state is SafetyState.ENGAGED  # nothing dropped


def test_apply_is_allowed_once_the_armed_vehicle_is_no_longer_heard(window, qtbot):
    """A lost link flies nothing: a new connection may be the only way back to the vehicle."""
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    engage_and_arm(w.core, qtbot)
    before = w.core
    before.sim_vehicle.stop()
    qtbot.waitUntil(lambda: not before.snapshot().vehicle.link_up, timeout=10000)
    assert before.snapshot().vehicle.armed  # stale, as last heard
    w.connections.send_mode.setCurrentText("fixed")
    w.connections.apply_button.click()
    assert w.core is not before and "(saved)" in w.connections.status.text()


def test_a_rejected_url_reverts_the_field_and_enter_applies(window, qtbot):
    w = window(StartOptions(sources=()))
    before = w.core
    w.connections.url.setText("udpin:999.1.1.1:99999")
    QTest.keyClick(w.connections.url, Qt.Key.Key_Return)  # Enter applies
    assert "not applied" in w.connections.status.text()
    assert w.connections.url.text() == "" and w.core is before


def test_a_new_link_starts_before_the_old_one_stops(window, qtbot):
    log: list[str] = []

    def logging_factory(config):
        core = CockpitCore(config)
        name = config.mavlink or "built-in"
        start, stop = core.start, core.stop
        core.start = lambda: (log.append(f"start {name}"), start())[1]
        core.stop = lambda: (log.append(f"stop {name}"), stop())[1]
        return core

    w = window(StartOptions(sources=()), core_factory=logging_factory)
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    log.clear()
    w.connections.url.setText(url)
    w.connections.apply_button.click()
    assert log[:2] == [f"start {url}", "stop built-in"], log
    assert w.core.config.mavlink == url and "(saved)" in w.connections.status.text()


def test_a_change_on_the_same_endpoint_stops_the_old_link_first(window, qtbot):
    """The same udpin port cannot be bound twice (the link makes it exclusive): the old core
    is stopped first, then the new one takes the port."""
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    w = window(StartOptions(sources=()), GuiSettings(mavlink=url))
    before = w.core
    w.connections.send_mode.setCurrentText("fixed")
    w.connections.apply_button.click()
    assert w.core is not before and not before.running
    assert w.core.config.mavlink == url and w.core.config.send_mode == "fixed"
    assert "(saved)" in w.connections.status.text(), w.connections.status.text()


def test_a_connection_that_fails_keeps_the_running_one(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    before = w.core
    qtbot.waitUntil(lambda: before.snapshot().vehicle.link_up, timeout=5000)
    w.connections.url.setText("/nonexistent/ttyUSB9,57600")
    w.connections.apply_button.click()
    assert w.core is before and before.running  # never stopped, never restarted
    status = w.connections.status.text()
    assert "ttyUSB9" in status and "running connection was kept" in status, status
    assert w.connections.url.text() == ""


def test_the_connection_answer_is_seen_without_scrolling(window, qtbot):
    w = window(StartOptions(sources=()))
    w.resize(1024, 600)
    assert w.select_tab("Connections")
    QApplication.processEvents()
    page = w.connections.parentWidget().parentWidget()  # the tab's scroll area
    page.verticalScrollBar().setValue(page.verticalScrollBar().maximum())
    field = w.connections.motion_config
    field.setText("/nonexistent/rig.json")
    QTest.keyClick(field, Qt.Key.Key_Return)
    QApplication.processEvents()
    status = w.connections.status
    assert status.text(), "no answer"
    assert not status.visibleRegion().isEmpty(), "the answer is scrolled out of view"
    # Above the form: the first thing in the panel.
    assert (
        status.mapTo(w.connections, status.rect().topLeft()).y()
        < field.mapTo(w.connections, field.rect().topLeft()).y()
    )


# ---------------------------------------------------------------- item 5: E-STOP words, Land, Hold
def test_every_estop_text_says_it_kills_the_motors(qtbot):
    banner = StateBanner()
    qtbot.addWidget(banner)
    assert ESTOP_WORDS == "kills the motors: the vehicle falls"
    assert ESTOP_WORDS in banner.estop_button.toolTip()
    assert banner.estop_words.text().replace("\n", " ") == ESTOP_WORDS
    (estop_line,) = [s for s in SHORTCUTS if s.key == ESTOP_SHORTCUT]
    assert ESTOP_WORDS in estop_line.action
    assert ESTOP_WORDS in (ROOT / "docs" / "gui.md").read_text(encoding="utf-8")
    assert {s.key for s in SHORTCUTS} >= {LAND_SHORTCUT, HOLD_SHORTCUT}


def test_the_estop_menu_entry_says_it_too(window, qtbot):
    w = window(StartOptions(sources=()))
    assert ESTOP_WORDS in w.estop_action.text()


def test_land_and_hold_buttons_and_keys_ask_the_core(window, qtbot):
    w = window(StartOptions(sources=()))
    calls = []
    w.core.land = lambda: calls.append("land") or ControlResult("done", "mode LAND asked")
    w.core.hold = lambda: calls.append("hold") or ControlResult("refused", "no vehicle")
    w.banner.land_button.click()
    w.banner.hold_button.click()
    assert "hold refused: no vehicle" in w.statusBar().currentMessage()
    assert w.land_action.shortcut().toString() == LAND_SHORTCUT
    assert w.hold_action.shortcut().toString() == HOLD_SHORTCUT
    w.land_action.trigger()
    w.hold_action.trigger()
    assert calls == ["land", "hold", "land", "hold"]


def test_land_goes_through_the_authority_to_the_vehicle(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    engage_and_arm(w.core, qtbot)
    w.banner.land_button.click()
    qtbot.waitUntil(lambda: "LAND" in w.core.snapshot().vehicle.mode.upper(), timeout=5000)


# ---------------------------------------------------------------- item 7: see test_window_sizes
# (test_the_safety_row_never_moves_for_a_message, and combo boxes / message areas in
# test_nothing_cut_or_overlapping)


# ---------------------------------------------------------------- item 8: the demo says it flies
def test_bare_start_says_the_demo_flies_and_offers_to_stop_it(window, qtbot, tmp_path):
    def no_input(config):
        from dataclasses import replace

        return CockpitCore(replace(config, input_dir=str(tmp_path / "no-input")))

    w = window(StartOptions(sources=("evdev",), demo_fallback=True), core_factory=no_input)
    assert w.core.config.sources == ["demo"] and w.core.config.auto_arm
    assert "demo pilot is flying" in w.startup_label.text()
    assert w.devices.demo_button.text() == STOP_DEMO_TEXT
    w.devices.demo_button.click()  # stops it: back to the devices (none here)
    assert w.core.config.sources == ["evdev"] and not w.core.config.auto_arm
    assert w.devices.demo_button.text() == FLY_DEMO_TEXT


def test_the_demo_never_arms_a_real_link_by_itself(window, qtbot):
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    w = window(StartOptions(sources=("demo",), fly=True, mavlink=url))
    assert not w.core.config.auto_arm and not w.core.config.auto_engage
    assert DEMO_REAL_LINK_TEXT in w.startup_label.text()
    assert w.devices.demo_button.text() == FLY_DEMO_TEXT
    w.stop_core()
    explicit = StartOptions(sources=("demo",), fly=True, fly_explicit=True, mavlink=url)
    w2 = window(explicit)  # --fly given: the operator asked for it (docs/safety.md)
    assert w2.core.config.auto_arm


# ---------------------------------------------------------------- issue 19: identity, freshness
def _vehicle(now_ns: int, *, alt_age_s: float = 0.0, hb_age_s: float = 0.0) -> VehicleState:
    hb = now_ns - int(hb_age_s * 1e9)
    heard = {
        "alt_m": now_ns - int(alt_age_s * 1e9),
        "heading_deg": now_ns,
        "groundspeed": now_ns,
        "climb": now_ns - int(alt_age_s * 1e9),
        "roll": now_ns,
        "battery_voltage": now_ns,
    }
    return VehicleState(
        link_up=True, system_id=1, component_id=1, autopilot="px4", armed=True, alt_m=42.0,
        mav_type=2, t_heartbeat_ns=hb, t_attitude_ns=now_ns, t_heard=heard, battery_voltage=12.1,
        vehicles=(
            HeardVehicle(1, 1, "px4", 2, True, ("127.0.0.1", 18570), hb),
            HeardVehicle(2, 1, "ardupilot", 1, False, ("127.0.0.1", 18571), hb),
        ),
    )  # fmt: skip


def test_vehicle_panel_names_the_system_and_lists_every_vehicle_heard(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    now = time.monotonic_ns()
    panel.set_vehicle(_vehicle(now), now)
    assert panel.identity.text() == "system 1 (+1 heard)"
    items = [panel.choice.itemText(i) for i in range(panel.choice.count())]
    assert items[1] == "system 1 · px4 quadrotor · ARMED (flown)"
    assert items[2] == "system 2 · ardupilot fixed wing · disarmed"
    chosen = []
    panel.vehicle_chosen.connect(chosen.append)
    panel.choice.setCurrentIndex(2)  # as a click does, then the signal
    panel.choice.activated.emit(2)
    assert chosen == [2]
    panel.set_vehicle(_vehicle(now), now)  # the pick stays selected across refreshes
    assert panel.chosen_system() == 2


def test_vehicle_panel_greys_stale_values_and_says_when_last_heard(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    now = time.monotonic_ns()
    panel.set_vehicle(_vehicle(now), now)
    assert panel.stale_values() == [] and panel.stale_label.text() == ""
    panel.set_vehicle(_vehicle(now, alt_age_s=4.2), now)
    assert panel.stale_values() == ["altitude", "climb"]
    assert panel.stale_label.text() == "stale: altitude, climb — last heard 4 s ago"
    assert panel.values["altitude"].toolTip() == "altitude: last heard 4 s ago"
    panel.set_vehicle(_vehicle(now, alt_age_s=9, hb_age_s=9), now)  # everything old
    assert {"altitude", "armed", "mode", "link"} <= set(panel.stale_values())
    assert "last heard 9 s ago" in panel.stale_label.text()


def test_window_names_the_system_and_the_choice_asks_the_core(window, qtbot):
    w = window(StartOptions(sources=()))
    qtbot.waitUntil(lambda: w.vehicle.identity.text().startswith("system "), timeout=5000)
    system_id = w.core.snapshot().vehicle.system_id
    assert system_id != 0
    qtbot.waitUntil(lambda: f"system {system_id}" in w.vehicle_status.text(), timeout=3000)
    w.vehicle.vehicle_chosen.emit(system_id)
    assert f"vehicle system {system_id}" in w.statusBar().currentMessage()
    assert w.core.config.target_system == system_id


def test_the_vehicle_choice_is_refused_while_engaged(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    engage_and_arm(w.core, qtbot)
    w.vehicle.vehicle_chosen.emit(7)
    assert "refused" in w.statusBar().currentMessage()
    assert w.core.config.target_system is None


def test_a_silent_vehicle_greys_the_window_and_the_banner_asks(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    engage_and_arm(w.core, qtbot)
    qtbot.waitUntil(lambda: w.vehicle.stale_values() == [], timeout=3000)
    w.core.sim_vehicle.stop()
    qtbot.waitUntil(lambda: "altitude" in w.vehicle.stale_values(), timeout=5000)
    assert "last heard" in w.vehicle.stale_label.text()
    qtbot.waitUntil(lambda: w.banner.state_text().endswith("ARMED?"), timeout=8000)
    assert "last heard" in w.banner.state_label.toolTip()


def test_the_cores_vehicle_events_are_said(window, qtbot):
    w = window(StartOptions(sources=()))
    w._on_core_event("vehicle_changed", "system 1 → 2 at 127.0.0.1:18571")
    assert w.statusBar().currentMessage() == "vehicle changed: system 1 → 2 at 127.0.0.1:18571"
    w._on_core_event("arm_refused", "temporarily rejected: PreArm: not ready")
    assert w.statusBar().currentMessage() == "arm refused: temporarily rejected: PreArm: not ready"
    w._on_core_event("failsafe_end", "failsafe over: landed")
    assert w.statusBar().currentMessage() == "failsafe over: landed"


def test_look_again_and_the_demo_are_refused_while_a_real_vehicle_flies(qtbot, tmp_path):
    """A profile switch (Look again re-matches every device) or the demo button restart the
    core: refused while an armed vehicle is heard on a real link; the built-in one may."""
    from types import SimpleNamespace

    w = MainWindow(GuiSettings(), StartOptions(sources=()), settings_file=tmp_path / "s.json")
    qtbot.addWidget(w)
    flying = SimpleNamespace(
        running=True,
        config=SimpleNamespace(mavlink="udpin:127.0.0.1:14550"),
        snapshot=lambda: SimpleNamespace(vehicle=VehicleState(link_up=True, armed=True)),
    )
    w.lifecycle.core = flying
    try:
        w.rescan()
        assert w.core is flying
        assert w.statusBar().currentMessage().startswith("Look again refused: the vehicle is armed")
        w.fly_demo()
        assert w.core is flying and "refused" in w.statusBar().currentMessage()
        assert w.lifecycle.restart_refusal("Apply and reconnect", builtin_ok=False)
        flying.config.mavlink = None  # the built-in vehicle: restarting it harms nothing
        assert w.lifecycle.restart_refusal("Look again", builtin_ok=True) == ""
        assert w.lifecycle.restart_refusal("Apply and reconnect", builtin_ok=False)
    finally:
        w.lifecycle.core = None
