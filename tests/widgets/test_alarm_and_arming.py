"""Alarm (raised and cleared from the core's state, repeats until acknowledged, mutable),
hold-to-arm (button and key) and E-STOP from every window."""

from __future__ import annotations

import time
import wave
from types import SimpleNamespace

import pytest
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QDialog, QFileDialog, QLineEdit

from app.alarm import AlarmController, SystemPlayer, alarm_for, write_tone
from app.core.types import SafetyState, VehicleState
from app.main_window import StartOptions
from app.settings import load_settings
from app.widgets.hold_button import HoldButton
from app.widgets.state_banner import ACK_SHORTCUT, StateBanner
from tests.widgets.parked_pilot import engage_and_arm, parked_factory
from tests.widgets.started_windows import started_windows


class FakePlayer:
    def __init__(self, available: bool = True) -> None:
        self._available = available
        self.plays = 0
        self.stops = 0

    def available(self) -> bool:
        return self._available

    def play(self) -> None:
        self.plays += 1

    def stop(self) -> None:
        self.stops += 1


def snap(state="DISENGAGED", *, link_up=True, armed=False, heartbeat=1, control=None):
    fields = {
        "safety_state": SafetyState(state),
        "vehicle": VehicleState(link_up=link_up, armed=armed, t_heartbeat_ns=heartbeat),
    }
    if control is not None:
        fields["control"] = control
    return SimpleNamespace(**fields)


# ---------------------------------------------------------------- alarm_for (pure)
def test_alarm_for_reads_the_state():
    assert alarm_for(snap("DISENGAGED")) == ""
    assert alarm_for(snap("ENGAGED")) == ""
    assert alarm_for(snap("ESTOP")) == "ESTOP"
    assert alarm_for(snap("FAILSAFE", link_up=False)) == "FAILSAFE"
    assert alarm_for(snap("ENGAGED", link_up=False)) == "LINK LOST"
    assert alarm_for(snap("DISENGAGED", link_up=False, armed=True)) == "LINK LOST"
    # Link down but neither engaged nor armed, or never up (cold start): nothing to alarm.
    assert alarm_for(snap("DISENGAGED", link_up=False)) == ""
    assert alarm_for(snap("ENGAGED", link_up=False, heartbeat=0)) == ""
    # The core's own verdict wins once the snapshot carries it.
    assert alarm_for(snap("ENGAGED", control=SimpleNamespace(alarm="LINK LOST"))) == "LINK LOST"
    assert alarm_for(snap("ESTOP", control=SimpleNamespace(alarm=""))) == ""


# ---------------------------------------------------------------- controller
def test_alarm_repeats_until_acknowledged(qtbot):
    player = FakePlayer()
    alarm = AlarmController(player, repeat_ms=100)
    changes = []
    alarm.changed.connect(lambda a, ack: changes.append((a, ack)))
    alarm.update("ESTOP")
    assert player.plays == 1 and alarm.repeating()
    qtbot.waitUntil(lambda: player.plays >= 3, timeout=5000)  # it repeats by itself
    alarm.update("ESTOP")  # the same state on the next tick changes nothing
    alarm.acknowledge()
    assert not alarm.repeating() and player.stops >= 1
    plays = player.plays
    qtbot.wait(400)  # four repeat periods: no tone after the acknowledge
    assert player.plays == plays
    alarm.update("")  # cleared from the state
    alarm.update("LINK LOST")  # a new alarm sounds again
    assert player.plays == plays + 1 and alarm.repeating()
    assert changes[0] == ("ESTOP", False) and ("ESTOP", True) in changes
    assert changes[-2:] == [("", False), ("LINK LOST", False)]


def test_muted_alarm_flashes_without_sound(qtbot):
    player = FakePlayer()
    alarm = AlarmController(player, muted=True, repeat_ms=50)
    banner = StateBanner()
    qtbot.addWidget(banner)
    alarm.changed.connect(banner.set_alarm)
    alarm.update("FAILSAFE")
    qtbot.wait(200)
    assert player.plays == 0
    assert banner.flashing() and banner.alarm_label.isVisibleTo(banner)
    alarm.set_muted(False)
    qtbot.waitUntil(lambda: player.plays >= 1, timeout=3000)


def test_no_player_is_said_once_and_the_banner_still_flashes(qtbot):
    alarm = AlarmController(FakePlayer(available=False), repeat_ms=50)
    notices = []
    alarm.notice.connect(notices.append)
    banner = StateBanner()
    qtbot.addWidget(banner)
    alarm.changed.connect(banner.set_alarm)
    alarm.update("ESTOP")
    qtbot.wait(200)
    alarm.update("")
    alarm.update("FAILSAFE")
    assert len(notices) == 1 and "no sound player" in notices[0]
    assert banner.flashing()


def test_system_player_runs_the_first_player_on_path(tmp_path, monkeypatch):
    tone = write_tone(tmp_path / "alarm.wav")
    with wave.open(str(tone)) as w:
        assert w.getnchannels() == 1 and w.getnframes() > 0.5 * w.getframerate()
    fake = tmp_path / "bin" / "paplay"
    fake.parent.mkdir()
    played = tmp_path / "played"
    fake.write_text(f'#!/bin/sh\necho "$1" > {played}\n')
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", str(fake.parent))
    player = SystemPlayer(tone=tone)
    assert player.available() and player.description() == "paplay"
    player.play()  # never waits for the player
    deadline = time.monotonic() + 10
    while not played.exists() and time.monotonic() < deadline:
        time.sleep(0.02)
    assert played.read_text().strip() == str(tone)
    assert not SystemPlayer(players=("no-such-player-here",)).available()


# ---------------------------------------------------------------- in the window
def activate(qtbot, window) -> None:
    """Keys reach shortcuts only in the active window (offscreen Qt activates nothing itself)."""
    window.activateWindow()
    qtbot.waitUntil(window.isActiveWindow, timeout=3000)


@pytest.fixture
def cockpit(qtbot, tmp_path):
    with started_windows(qtbot, tmp_path, size=(1280, 800), settings_name="settings.json") as make:
        yield lambda **kwargs: make(StartOptions(sources=()), **kwargs)


def test_estop_raises_the_alarm_click_acknowledges_reset_clears(cockpit, qtbot):
    player = FakePlayer()
    w = cockpit(alarm_player=player)
    w.estop()
    qtbot.waitUntil(lambda: w.banner.alarm() == "ESTOP", timeout=3000)
    assert w.banner.flashing() and player.plays == 1
    assert ACK_SHORTCUT in w.banner.alarm_label.text()
    QTest.mouseClick(w.banner.state_label, Qt.MouseButton.LeftButton)
    assert not w.banner.flashing() and not w.alarm.repeating()
    assert w.banner.state() == "ESTOP"  # acknowledged, still latched
    w.banner.reset_button.click()
    qtbot.waitUntil(lambda: w.banner.alarm() == "", timeout=3000)
    assert not w.banner.flashing()


def test_ack_key_and_mute_setting(cockpit, qtbot, tmp_path):
    player = FakePlayer()
    w = cockpit(alarm_player=player)
    activate(qtbot, w)
    w.mute_action.setChecked(True)
    settings, problems = load_settings(tmp_path / "settings.json")
    assert settings.alarm_muted and not problems  # remembered
    w.estop()
    qtbot.waitUntil(lambda: w.banner.flashing(), timeout=3000)
    assert player.plays == 0  # muted: flashes only
    assert w.alarm_status.isVisible() and "muted" in w.alarm_status.text()
    QTest.keyClick(w, Qt.Key.Key_F9)
    assert not w.banner.flashing()


def test_no_sound_player_stays_said_in_the_status_bar(cockpit, qtbot):
    w = cockpit(alarm_player=FakePlayer(available=False))
    assert not w.alarm_status.isVisible()
    w.estop()
    qtbot.waitUntil(lambda: w.banner.flashing(), timeout=3000)
    qtbot.waitUntil(lambda: w.alarm_status.isVisible(), timeout=3000)
    assert w.alarm_status.text() == "no alarm sound"
    assert "pw-play" in w.alarm_status.toolTip()


# ---------------------------------------------------------------- hold to arm
def test_hold_button_short_click_does_nothing_a_hold_fires(qtbot):
    button = HoldButton("Hold to arm", hold_ms=1000)
    qtbot.addWidget(button)
    button.resize(160, 40)
    button.show()
    fired = []
    button.held.connect(lambda: fired.append(time.monotonic()))
    QTest.mouseClick(button, Qt.MouseButton.LeftButton)
    qtbot.wait(1300)  # longer than the hold: a click must not complete it later
    assert fired == [] and button.progress() == 0.0
    # Press and keep it down: fires after about a second, with the fill growing meanwhile.
    start = time.monotonic()
    QTest.mousePress(button, Qt.MouseButton.LeftButton, pos=QPoint(20, 20))
    qtbot.waitUntil(lambda: 0.2 < button.progress() < 1.0, timeout=3000)
    qtbot.waitUntil(lambda: bool(fired), timeout=5000)
    QTest.mouseRelease(button, Qt.MouseButton.LeftButton, pos=QPoint(20, 20))
    assert fired[0] - start >= 0.95
    assert len(fired) == 1


def test_arm_needs_a_hold_by_button_and_by_key(cockpit, qtbot):
    w = cockpit(alarm_player=FakePlayer())
    arms = []
    w.core.arm = lambda: arms.append(time.monotonic())
    # The authority allows it (its word normally comes with each refresh: held here).
    w.timer.stop()
    w.banner.set_arm_status(True, "")
    activate(qtbot, w)
    QTest.mouseClick(w.banner.arm_button, Qt.MouseButton.LeftButton)
    QTest.keyClick(w, Qt.Key.Key_F7)  # a tap of the key is no hold either
    qtbot.wait(1300)
    assert arms == []
    start = time.monotonic()
    QTest.keyPress(w, Qt.Key.Key_F7)
    qtbot.waitUntil(lambda: bool(arms), timeout=5000)
    QTest.keyRelease(w, Qt.Key.Key_F7)
    assert arms[0] - start >= 0.95
    # With the focus in a text field the held key still reaches the window and arms.
    assert w.select_tab("Connections")
    field = w.connections.findChild(QLineEdit)
    field.setFocus()
    qtbot.waitUntil(field.hasFocus, timeout=2000)
    QTest.keyPress(field, Qt.Key.Key_F7)
    qtbot.waitUntil(lambda: len(arms) == 2, timeout=5000)
    QTest.keyRelease(field, Qt.Key.Key_F7)


def test_engage_disengage_disarm_shortcuts(cockpit, qtbot):
    w = cockpit(alarm_player=FakePlayer())
    calls = []
    w.core.engage = lambda: calls.append("engage")
    w.core.disengage = lambda: calls.append("disengage")
    w.core.disarm = lambda: calls.append("disarm")
    activate(qtbot, w)
    w.timer.stop()  # the refresh would grey Disarm again (the vehicle is disarmed)
    w.banner.disarm_button.setEnabled(True)  # F8 acts only while Disarm is offered
    for key in (Qt.Key.Key_F5, Qt.Key.Key_F6, Qt.Key.Key_F8):
        QTest.keyClick(w, key)
    assert calls == ["engage", "disengage", "disarm"]
    w.show_shortcuts()
    assert {"F12", "F5", "F6", "F7", "F8", "F9"} <= set(w.shortcuts_dialog.keys())


# ---------------------------------------------------------------- E-STOP from every window
def test_f12_from_a_modal_dialog_and_the_wizard(cockpit, qtbot):
    w = cockpit(alarm_player=FakePlayer())
    stops = []
    w.core.estop = lambda source: stops.append(source)
    dialog = QDialog(w)
    dialog.setModal(True)  # shadows the main window: its own shortcuts are blocked
    dialog.show()
    activate(qtbot, dialog)
    QTest.keyClick(dialog, Qt.Key.Key_F12)
    assert stops == ["gui"]
    dialog.close()
    files = QFileDialog(w)
    files.setOption(QFileDialog.Option.DontUseNativeDialog)
    files.setModal(True)
    files.show()
    activate(qtbot, files)
    QTest.keyClick(files, Qt.Key.Key_F12)
    assert len(stops) == 2
    files.close()
    w.fly_demo()
    qtbot.waitUntil(lambda: len(w.core.snapshot().devices) >= 1, timeout=5000)
    w.core.estop = lambda source: stops.append(source)
    w.open_calibration(w.core.snapshot().devices[0].device_id)
    wizard = w.wizard
    wizard.setModal(True)
    activate(qtbot, wizard)
    QTest.keyClick(wizard, Qt.Key.Key_F12)
    assert len(stops) == 3
    wizard.close()


def test_link_lost_while_armed_raises_the_alarm(cockpit, qtbot):
    """The real core: arm the built-in vehicle, then it goes silent; the link timeout in the
    core's state raises the alarm (LINK LOST, or FAILSAFE if the arbiter steps in first)."""
    player = FakePlayer()
    w = cockpit(alarm_player=player, core_factory=parked_factory)
    core = w.core
    engage_and_arm(core, qtbot)
    assert w.banner.alarm() == "" and player.plays == 0
    core.sim_vehicle.stop()
    qtbot.waitUntil(lambda: w.banner.alarm() in ("LINK LOST", "FAILSAFE"), timeout=15000)
    assert w.banner.flashing() and player.plays >= 1
    assert not core.snapshot().vehicle.link_up


def test_alarm_mute_setting_reads_a_bool_and_names_a_bad_value(tmp_path):
    path = tmp_path / "settings.json"
    path.write_text('{"alarm_muted": true}', encoding="utf-8")
    settings, problems = load_settings(path)
    assert settings.alarm_muted is True and problems == []
    path.write_text('{"alarm_muted": "yes"}', encoding="utf-8")
    settings, problems = load_settings(path)
    assert settings.alarm_muted is False
    assert len(problems) == 1 and "alarm_muted" in problems[0] and "expected bool" in problems[0]
