"""The GUI's flight-mode control, mode at connect, signing-key setting and automatic rate cap
(issues 12 and 14): the window passes them to the core, the vehicle's answer is shown in words,
a signing key that cannot work is refused before anything is touched."""

from __future__ import annotations

import json
import os

import pytest

from app.core.engine import CockpitCore, free_udp_port
from app.core.link import mode_names
from app.main_window import DEMO_MODE_TEXT, MainWindow, StartOptions
from app.settings import GuiSettings, load_settings, save_settings
from app.widgets.connections_panel import AUTO_RATE_TEXT, ConnectionsPanel

KEY = b"0123456789abcdef0123456789abcdef"  # 32 raw bytes


@pytest.fixture
def window(qtbot, tmp_path):
    """make(options, settings) -> a shown window with its core started; `configs` collects
    every CoreConfig the window built."""
    windows: list[MainWindow] = []
    configs: list = []

    def factory(config):
        configs.append(config)
        return CockpitCore(config)

    def make(options: StartOptions, settings: GuiSettings | None = None) -> MainWindow:
        w = MainWindow(
            settings or GuiSettings(),
            options,
            settings_file=tmp_path / "s.json",
            core_factory=factory,
        )
        qtbot.addWidget(w)
        w.show()
        assert w.start_core(), w.startup_label.text()
        windows.append(w)
        return w

    make.configs = configs
    yield make
    for w in windows:
        w.stop_core()


def combo_items(combo) -> list[str]:
    return [combo.itemText(i) for i in range(combo.count())]


# ------------------------------------------------------------------ settings
def test_new_settings_round_trip_and_rate_cap_defaults_to_automatic(tmp_path):
    assert GuiSettings().rate_cap_hz is None and GuiSettings().mode == ""
    key = tmp_path / "key"
    key.write_bytes(KEY)
    s = GuiSettings(mavlink="udpin:127.0.0.1:14550", mode="ALT_HOLD", signing_key_file=str(key))
    path = save_settings(s, tmp_path / "settings.json")
    loaded, problems = load_settings(path)
    assert problems == [] and loaded == s and loaded.rate_cap_hz is None
    # An explicit cap (also as a JSON integer) still works; null is automatic.
    path.write_text(json.dumps({"rate_cap_hz": 120}))
    loaded, problems = load_settings(path)
    assert problems == [] and loaded.rate_cap_hz == 120.0
    path.write_text(json.dumps({"rate_cap_hz": None}))
    assert load_settings(path) == (GuiSettings(), [])


def test_bad_new_settings_are_named_and_fall_back(tmp_path):
    path = tmp_path / "settings.json"
    path.write_text(
        json.dumps(
            {
                "rate_cap_hz": 5000,
                "mode": "POSCTL; rm -rf",
                "signing_key_file": "/some/key",  # with the built-in vehicle
            }
        )
    )
    loaded, problems = load_settings(path)
    assert loaded.rate_cap_hz is None and loaded.mode == "" and loaded.signing_key_file == ""
    assert any("rate_cap_hz" in p and "0..1000" in p for p in problems)
    assert any(p.startswith(f"{path}: mode:") and "flight-mode name" in p for p in problems)
    assert any("signing_key_file" in p and "does not sign" in p for p in problems)
    path.write_text(json.dumps({"rate_cap_hz": "fast", "mode": 3}))
    loaded, problems = load_settings(path)
    assert any("rate_cap_hz: expected a number or null" in p for p in problems)
    assert any("mode: expected str" in p for p in problems)


def test_signing_key_problem_uses_the_link_readers_words(tmp_path):
    missing = GuiSettings(mavlink="udpin:127.0.0.1:14550", signing_key_file=str(tmp_path / "no"))
    assert missing.signing_key_problem() == (
        f"signing_key_file: signing key file {tmp_path / 'no'}: No such file or directory"
    )
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    assert "FIFO (named pipe), not a regular file" in (
        replace_key(missing, fifo).signing_key_problem()
    )
    empty = tmp_path / "empty"
    empty.write_bytes(b"  \n")
    problem = replace_key(missing, empty).signing_key_problem()
    assert problem.startswith(f"signing_key_file: signing key file {empty}: signing key is empty")
    big = tmp_path / "big"
    big.write_bytes(b"x" * 10_000)
    assert "10000 bytes" in replace_key(missing, big).signing_key_problem()
    good = tmp_path / "good"
    good.write_bytes(KEY)
    assert replace_key(missing, good).signing_key_problem() == ""


def replace_key(settings: GuiSettings, path) -> GuiSettings:
    from dataclasses import replace

    return replace(settings, signing_key_file=str(path))


# ------------------------------------------------------------------ the Connections panel
def test_panel_rate_cap_auto_and_explicit(qtbot):
    panel = ConnectionsPanel(GuiSettings())
    qtbot.addWidget(panel)
    assert panel.rate_cap.text() == AUTO_RATE_TEXT
    assert panel.edited_settings().rate_cap_hz is None
    panel.rate_cap.setValue(100)
    assert panel.edited_settings().rate_cap_hz == 100.0
    shown = ConnectionsPanel(GuiSettings(rate_cap_hz=75.0))
    qtbot.addWidget(shown)
    assert shown.edited_settings().rate_cap_hz == 75.0


def test_panel_refuses_a_signing_key_for_the_built_in_vehicle_and_an_unreadable_one(
    qtbot, tmp_path
):
    panel = ConnectionsPanel(GuiSettings())
    qtbot.addWidget(panel)
    emitted: list = []
    panel.apply_requested.connect(emitted.append)
    key = tmp_path / "key"
    key.write_bytes(KEY)
    panel.signing_key.setText(str(key))
    panel.apply_button.click()
    assert emitted == []
    assert "built-in simulated vehicle does not sign" in panel.status.text()
    panel.url.setText("udpin:127.0.0.1:14550")
    key.chmod(0)
    try:
        readable = key.open("rb")  # root reads anything: then the file is readable here
        readable.close()
    except PermissionError:
        panel.apply_button.click()
        assert emitted == [] and "Permission denied" in panel.status.text()
    key.chmod(0o600)
    key.write_bytes(b"")
    panel.apply_button.click()
    assert emitted == [] and "signing key is empty" in panel.status.text()
    key.write_bytes(KEY)
    panel.apply_button.click()
    assert len(emitted) == 1 and emitted[0].signing_key_file == str(key)


def test_panel_mode_lists_follow_the_link_tables(qtbot):
    panel = ConnectionsPanel(GuiSettings(mode="LOITER"))
    qtbot.addWidget(panel)
    assert panel.connect_mode.currentText() == "LOITER"  # kept though not listed yet
    panel.set_mode_names(mode_names("ardupilot"))
    assert combo_items(panel.flight_mode) == ["manual-throttle", *mode_names("ardupilot")]
    assert combo_items(panel.connect_mode)[:2] == ["", "manual-throttle"]
    assert "ALT_HOLD" in combo_items(panel.connect_mode)
    assert panel.connect_mode.currentText() == "LOITER"
    panel.connect_mode.setCurrentText("")
    assert panel.edited_settings().mode == ""
    with qtbot.waitSignal(panel.mode_requested, timeout=1000) as blocker:
        panel.flight_mode.setCurrentText("alt_hold")
        panel.set_mode_button.click()
    assert blocker.args == ["alt_hold"]


# ------------------------------------------------------------------ the window
def test_window_passes_auto_rate_cap_key_and_mode_to_the_core(window, tmp_path):
    key = tmp_path / "key"
    key.write_bytes(KEY)
    url = f"udpin:127.0.0.1:{free_udp_port()}"
    w = window(
        StartOptions(sources=()),
        GuiSettings(mavlink=url, signing_key_file=str(key), mode="POSCTL"),
    )
    config = window.configs[-1]
    assert config.rate_cap_hz is None  # the link picks its automatic cap
    assert config.signing_key_file == key and config.mode == "POSCTL"
    assert w.core.link.policy.rate_cap_hz == 250.0  # UDP: the automatic cap
    assert w.core.link.initial_mode == "POSCTL"
    w.settings.rate_cap_hz = 90.0  # an explicit cap still reaches the link
    assert w.start_core()
    assert window.configs[-1].rate_cap_hz == 90.0 and w.core.link.policy.rate_cap_hz == 90.0


def test_window_refuses_a_signing_key_it_cannot_read_without_touching_the_link(window, tmp_path):
    w = window(StartOptions(sources=()))
    core = w.core
    bad = GuiSettings(mavlink="udpin:127.0.0.1:14550", signing_key_file=str(tmp_path / "none"))
    w.apply_connection(bad)
    assert w.core is core  # the running connection was not touched
    assert "not applied" in w.connections.status.text()
    assert "No such file or directory" in w.connections.status.text()
    w.apply_connection(GuiSettings(signing_key_file=str(tmp_path / "none")))
    assert w.core is core and "does not sign" in w.connections.status.text()


def test_demo_pilot_asks_for_manual_throttle_and_says_so(window, qtbot):
    w = window(StartOptions(sources=("demo",)))
    assert window.configs[-1].mode == "manual-throttle"
    assert DEMO_MODE_TEXT in w.statusBar().currentMessage()
    sim = w.core.sim_vehicle
    qtbot.waitUntil(lambda: "STABILIZED" in sim.counters.modes_set, timeout=10000)
    qtbot.waitUntil(lambda: "accepted" in w.connections.mode_status.text(), timeout=10000)
    assert "STABILIZED" in w.connections.mode_status.text()


def test_demo_pilot_keeps_a_chosen_mode(window):
    w = window(StartOptions(sources=("demo",)), GuiSettings(mode="ALTCTL"))
    assert window.configs[-1].mode == "ALTCTL"
    assert DEMO_MODE_TEXT not in w.statusBar().currentMessage()


def test_no_mode_without_the_demo_leaves_the_vehicles_mode(window):
    window(StartOptions(sources=()))
    assert window.configs[-1].mode is None


def test_mode_control_sets_the_mode_and_shows_the_answer(window, qtbot):
    w = window(StartOptions(sources=()))
    sim = w.core.sim_vehicle
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.autopilot == "px4", timeout=10000)
    # The names are the link's table for this vehicle, not a copy.
    qtbot.waitUntil(lambda: w.connections.mode_names() == w.core.link.mode_names(), timeout=3000)
    items = combo_items(w.connections.flight_mode)
    assert {"POSCTL", "ALTCTL", "STABILIZED", "MANUAL", "ACRO", "AUTO.LAND"} <= set(items)
    w.connections.flight_mode.setCurrentText("ALTCTL")
    w.connections.set_mode_button.click()
    assert "waiting for the vehicle's answer" in w.connections.mode_status.text()
    qtbot.waitUntil(lambda: "accepted" in w.connections.mode_status.text(), timeout=10000)
    assert sim.counters.modes_set[-1] == "ALTCTL"
    assert "ALTCTL" in w.statusBar().currentMessage()
    # A name the autopilot does not have: the link's words, nothing sent.
    sent = len(sim.counters.modes_set)
    w.connections.flight_mode.setCurrentText("STABILIZE")
    w.connections.set_mode_button.click()
    qtbot.waitUntil(lambda: "has no mode" in w.connections.mode_status.text(), timeout=3000)
    assert "AUTO.LAND" in w.connections.mode_status.text()  # lists the valid names
    assert len(sim.counters.modes_set) == sent


def test_mode_control_without_a_core_says_nothing_was_sent(window):
    w = window(StartOptions(sources=()))
    w.stop_core()
    w.connections.flight_mode.setCurrentText("POSCTL")
    w.connections.set_mode_button.click()
    assert "NO CONTROL CORE" in w.connections.mode_status.text()
