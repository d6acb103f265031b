"""The Mapping tab in the window with the real core (issue 22 item 6) and the gimbal's attitude in
the vehicle panel (issue 22 "Done when": the window shows it), against the built-in vehicle."""

from __future__ import annotations

import time

import pytest

from app.core.types import VehicleState
from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings
from app.widgets.vehicle_panel import VehiclePanel
from tests.widgets.parked_pilot import engage_and_arm, parked_factory

ABS_RZ = 5


@pytest.fixture
def cockpit(qtbot, tmp_path):
    made = []

    def make(**kwargs) -> MainWindow:
        w = MainWindow(
            GuiSettings(),
            StartOptions(sources=()),
            settings_file=tmp_path / "settings.json",
            **kwargs,
        )
        qtbot.addWidget(w)
        w.resize(1600, 1000)
        w.show()
        assert w.start_core(), w.startup_label.text()
        made.append(w)
        return w

    yield make
    for w in made:
        w.stop_core()


def test_the_gimbal_panel_value_says_never_heard_its_angles_and_when_stale(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    now = time.monotonic_ns()
    panel.set_vehicle(VehicleState(), now)
    assert panel.text_of("gimbal") == "—" and "gimbal" not in panel.stale_values()
    heard = VehicleState(
        gimbal_pitch_deg=-30.4,
        gimbal_yaw_deg=20.0,
        t_heard={"gimbal_pitch_deg": now, "gimbal_yaw_deg": now},
    )
    panel.set_vehicle(heard, now)
    assert panel.text_of("gimbal") == "-30° 20°" and "gimbal" not in panel.stale_values()
    pitch_only = VehicleState(gimbal_pitch_deg=-10.0, t_heard={"gimbal_pitch_deg": now})
    panel.set_vehicle(pitch_only, now)
    assert panel.text_of("gimbal") == "-10° ?"  # an earth-framed yaw, no heading yet
    panel.set_vehicle(heard, now + 3_000_000_000)
    assert "gimbal" in panel.stale_values()
    assert "gimbal" in panel.stale_label.text() and "last heard 3 s ago" in panel.stale_label.text()


def test_the_window_shows_the_built_in_vehicles_gimbal(cockpit, qtbot):
    w = cockpit()
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.gimbal_pitch_deg is not None, timeout=8000)
    qtbot.waitUntil(lambda: w.vehicle.text_of("gimbal") != "—", timeout=3000)
    v = w.core.snapshot().vehicle
    assert w.vehicle.text_of("gimbal") == (
        f"{round(v.gimbal_pitch_deg)}° {round(v.gimbal_yaw_deg)}°"
    )
    assert "gimbal" not in w.vehicle.stale_values()


def test_mapping_in_the_window_is_refused_armed_and_runs_in_the_core_disarmed(cockpit, qtbot):
    w = cockpit(core_factory=parked_factory)
    core = w.core
    assert "Mapping" in w.tab_names() and w.select_tab("Mapping")
    page = w.mapping
    engage_and_arm(core, qtbot)
    stick = next(d.device_id for d in core.snapshot().devices if d.info.kind.value == "stick")
    qtbot.waitUntil(lambda: page.row_of(stick, ABS_RZ, False) is not None, timeout=3000)
    running = core.pipeline.profile(stick)
    assert page.select(stick, ABS_RZ, False) and page.choose("aux1")
    page.apply_button.click()
    assert page.message.text().startswith("Refused while the vehicle is armed: ABS_RZ role")
    assert core.pipeline.profile(stick) is running
    core.disarm()
    qtbot.waitUntil(lambda: not core.snapshot().vehicle.armed, timeout=8000)
    qtbot.waitUntil(lambda: not page._armed, timeout=3000)
    assert page.select(stick, ABS_RZ, False) and page.choose("aux1")
    page.apply_button.click()
    assert page.message.text().startswith("Applied: ABS_RZ role yaw → aux1")
    assert core.pipeline.profile(stick).axes[ABS_RZ].role == "aux1"
    qtbot.waitUntil(lambda: "aux1" in core.pipeline.role_sources(), timeout=3000)
    # The Tuning tab edits the profile that runs now: a tuning change keeps the new role.
    assert w.tuning.profile(stick).axes[ABS_RZ].role == "aux1"


def test_the_mode_name_is_completed_from_the_vehicles_modes(cockpit, qtbot):
    w = cockpit()
    qtbot.waitUntil(lambda: w.core.snapshot().vehicle.autopilot != "unknown", timeout=8000)
    names = list(w.core.link.mode_names())
    assert names
    qtbot.waitUntil(lambda: w.mapping.mode_name.completer().model().rowCount() > 0, timeout=3000)
    model = w.mapping.mode_name.completer().model()
    assert [model.index(i, 0).data() for i in range(model.rowCount())] == names
