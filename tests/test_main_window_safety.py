"""The window shows the safety authority's truth (issue 12): no core or a dead core is said and
blanked, E-STOP claims only what the vehicle confirmed, the wizard holds the controls, a failed
reconnect is neither saved nor silent, Arm/Engage say why they are disabled, --fly is one-shot."""

from __future__ import annotations

import pytest

from app.core.types import SafetyState
from app.main_window import ESTOP_SENT_TEXT, NO_CORE_STATE, MainWindow, StartOptions
from app.settings import GuiSettings, load_settings
from tests.widgets.parked_pilot import engage_and_arm, parked_factory
from tests.widgets.started_windows import started_windows


@pytest.fixture
def window(qtbot, tmp_path):
    with started_windows(qtbot, tmp_path) as make:
        yield make


def status_text(w: MainWindow) -> str:
    return w.statusBar().currentMessage()


def arm_and_wait(w: MainWindow, qtbot) -> None:
    """Engage and arm through the authority (the parked pilot's sticks at rest)."""
    engage_and_arm(w.core, qtbot)
    qtbot.waitUntil(lambda: w.core.snapshot().control.armed, timeout=5000)


def test_estop_says_sent_until_the_heartbeat_confirms_the_disarm(window, qtbot):
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    arm_and_wait(w, qtbot)
    shown: list[str] = []  # every status message (a vehicle STATUSTEXT may follow at once)
    w.statusBar().messageChanged.connect(shown.append)
    w.banner.estop_button.click()
    assert status_text(w) == ESTOP_SENT_TEXT  # not "vehicle disarmed" before it is seen
    confirmed = "E-STOP: vehicle disarmed (seen in its heartbeat)"
    qtbot.waitUntil(lambda: confirmed in shown, timeout=5000)
    assert shown.index(ESTOP_SENT_TEXT) < shown.index(confirmed)
    assert "vehicle disarmed (seen in its heartbeat)" in w.banner.reason()
    # Latched: Arm is disabled and says why.
    assert not w.banner.arm_button.isEnabled()
    assert "reset the e-stop" in w.banner.arm_button.toolTip()


def test_dead_core_shows_no_control_core_and_blanks_every_readout(window, qtbot):
    w = window(StartOptions(sources=("demo",), fly=True))
    core = w.core
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ENGAGED, timeout=10000)
    qtbot.waitUntil(lambda: w.vehicle.text_of("link").startswith("up"), timeout=5000)
    assert w.input_thread.stop()  # the input loop ends: the core no longer controls anything
    w._core_started_at -= 60  # past the start-up grace
    qtbot.waitUntil(lambda: w.banner.state() == NO_CORE_STATE, timeout=3000)
    # Its link would go on repeating the last sticks (keepalive): the window stops them.
    assert core.safety.state is SafetyState.DISENGAGED
    qtbot.wait(100)  # anything in flight on loopback lands
    received = core.sim_vehicle.counters.manual_control
    qtbot.wait(300)
    assert core.sim_vehicle.counters.manual_control == received
    assert w.vehicle.text_of("link") == "—" and w.vehicle.text_of("armed") == "—"
    assert w.link.text_of("send rate") == "—"
    assert not w.banner.engage_button.isEnabled() and not w.banner.arm_button.isEnabled()
    w.banner.estop_button.click()
    assert "nothing was sent" in status_text(w)


def test_startup_failure_is_no_control_core(qtbot, tmp_path):
    settings = GuiSettings(mavlink="/nonexistent/ttyUSB9,57600")
    w = MainWindow(settings, StartOptions(sources=()), settings_file=tmp_path / "s.json")
    qtbot.addWidget(w)
    assert not w.start_core()
    assert w.banner.state() == NO_CORE_STATE
    assert w.timer.isActive()
    w.banner.estop_button.click()
    assert "nothing was sent" in status_text(w)


@pytest.mark.parametrize(
    "url, words",
    [("udpin:999.1.1.1:99999", "udpin"), ("/nonexistent/ttyUSB9,57600", "ttyUSB9")],
)
def test_failed_reconnect_is_not_saved_and_says_why(window, qtbot, tmp_path, url, words):
    """Case 5: a bad URL (refused before the running link is touched) or one that fails to
    start (the previous connection comes back) is shown and never saved."""
    w = window(StartOptions(sources=()))
    before = w.core
    w.connections.url.setText(url)
    w.connections.apply_button.click()
    assert w.core is not None and w.core.link_url != url
    assert w.settings.mavlink != url
    saved = tmp_path / "s.json"
    assert not saved.exists() or load_settings(saved)[0].mavlink != url
    shown = w.connections.status.text()
    assert "not applied" in shown and words in shown, shown
    if url.startswith("udpin"):
        assert w.core is before  # refused up front: the running connection was never touched
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.link_up, timeout=5000)


def test_wizard_refused_while_armed_and_holds_the_controls_otherwise(window, qtbot):
    """Case 4: the wizard never flies the drone."""
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    core = w.core
    qtbot.waitUntil(lambda: len(core.snapshot().devices) == 3, timeout=5000)
    device_id = core.snapshot().devices[0].device_id
    arm_and_wait(w, qtbot)
    w.open_calibration(device_id)
    assert "calibration refused" in status_text(w) and "armed" in status_text(w)
    assert getattr(w, "wizard", None) is None
    core.disarm()
    qtbot.waitUntil(lambda: not core.snapshot().control.armed, timeout=5000)
    w.open_calibration(device_id)
    assert w.wizard is not None
    control = core.snapshot().control
    assert control.calibration_hold == "wizard"
    assert core.engage().status == "refused"
    qtbot.waitUntil(lambda: "calibration" in w.banner.engage_button.toolTip(), timeout=2000)
    assert not w.banner.engage_button.isEnabled()
    w.wizard.reject()
    qtbot.waitUntil(lambda: core.snapshot().control.calibration_hold == "", timeout=2000)
    assert core.snapshot().safety_state is SafetyState.DISENGAGED


def test_fly_is_one_shot_disengage_stands(window, qtbot):
    """Case 2 in the GUI: with --fly the demo engages once; Disengage stands."""
    w = window(StartOptions(sources=("demo",), fly=True))
    core = w.core
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ENGAGED, timeout=10000)
    qtbot.waitUntil(lambda: w.banner.disengage_button.isEnabled(), timeout=2000)
    # The arm goes out once the sticks streamed 0.5 s and the mode was answered (issue 19).
    qtbot.waitUntil(lambda: core.safety.arms_sent == 1, timeout=10000)
    w.banner.disengage_button.click()
    qtbot.wait(1500)
    assert core.snapshot().safety_state is SafetyState.DISENGAGED
    assert core.safety.arms_sent == 1


def test_arm_and_engage_disabled_with_the_reason_while_a_device_is_lost(window, qtbot):
    """Case 11 in the GUI: Arm is not clickable with the stick lost; the tooltip says why.
    (Arm needs the engagement since issue 19/20: disengaged, it says "engage first".)"""
    w = window(StartOptions(sources=()), core_factory=parked_factory)
    core = w.core
    qtbot.waitUntil(lambda: len(core.snapshot().devices) == 3, timeout=5000)
    qtbot.waitUntil(lambda: core.snapshot().vehicle.link_up, timeout=5000)
    qtbot.waitUntil(lambda: "engage first" in w.banner.arm_button.toolTip(), timeout=5000)
    assert not w.banner.arm_button.isEnabled()
    core.safety.device_lost("demo:stick", "stick")
    qtbot.waitUntil(
        lambda: w.banner.engage_button.toolTip() == "stick lost, reconnect it", timeout=2000
    )
    assert not w.banner.engage_button.isEnabled()
    assert not w.banner.arm_button.isEnabled()
    for _ in range(5):  # stays so: the banner's own refresh does not re-enable it
        qtbot.wait(50)
        assert not w.banner.arm_button.isEnabled()
    core.safety.device_fresh("demo:stick")
    qtbot.waitUntil(lambda: "engage first" in w.banner.arm_button.toolTip(), timeout=2000)
    qtbot.waitUntil(lambda: core.engage().ok and w.banner.arm_button.isEnabled(), timeout=5000)
