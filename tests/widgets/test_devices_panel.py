"""Devices panel: which device is which (rows flash when a device moves), the tooltip's identity,
the profile-origin badge, names not cut at a wide window; and the core's side of it."""

from __future__ import annotations

import json
import threading
from dataclasses import dataclass, field, replace

import pytest
from PySide6.QtGui import QColor

from app.core.engine import CockpitCore, CoreConfig, profile_origin
from app.core.input.demo import DEMO_PEDALS, DEMO_STICK, DEMO_THROTTLE
from app.core.input.evdev_source import EvdevSource
from app.core.processing.profiles import ProfileStore, generic_profile, load_profile
from app.core.types import EV_KEY, EV_SYN, SYN_REPORT, DeviceInfo
from app.widgets.devices_panel import FLASH_COLOUR, FLASH_S, DeviceRow, DevicesPanel
from tests.core.evdev_fakes import fake_pedals, fake_stick
from tests.core.test_engine import wait_until

ABS_X = 0


@dataclass(frozen=True)
class Value:
    raw: int


@dataclass(frozen=True)
class Status:
    device_id: str
    info: DeviceInfo
    buttons_down: frozenset[int] = field(default_factory=frozenset)


def rows() -> list[DeviceRow]:
    return [
        DeviceRow("stick", DEMO_STICK.identity.name, "stick", "Demo stick", "connected",
                  DEMO_STICK.identity.usb_id, "demo:stick", "demo/stick", "shipped"),
        DeviceRow("pedals", DEMO_PEDALS.identity.name, "pedals",
                  f"Generic: {DEMO_PEDALS.identity.name}", "connected",
                  DEMO_PEDALS.identity.usb_id, "/dev/input/event7", "usb-0000:00:14.0-2/input0",
                  "generic"),
        DeviceRow("throttle", DEMO_THROTTLE.identity.name, "throttle", "My throttle",
                  "connected", DEMO_THROTTLE.identity.usb_id, "/dev/input/event5", "", "user"),
    ]  # fmt: skip


def statuses(stick_buttons: frozenset[int] = frozenset()) -> list[Status]:
    return [
        Status("stick", DEMO_STICK, stick_buttons),
        Status("pedals", DEMO_PEDALS),
        Status("throttle", DEMO_THROTTLE),
    ]


def axes(stick_x: int, pedal_x: int = 0) -> dict:
    return {"stick": {ABS_X: Value(stick_x)}, "pedals": {ABS_X: Value(pedal_x)}, "throttle": {}}


def row_lit(panel: DevicesPanel, row: int) -> bool:
    colours = {
        panel.table.item(row, c).background().color().rgba()
        for c in range(panel.table.columnCount())
    }
    lit = QColor(FLASH_COLOUR).rgba()
    assert len(colours) == 1, "the whole row lights, not single cells"
    return colours == {lit}


@pytest.fixture
def panel(qtbot):
    p = DevicesPanel()
    qtbot.addWidget(p)
    p.resize(640, 260)
    p.show()
    p.set_rows(rows())
    return p


def test_moving_an_axis_flashes_its_devices_row_for_about_a_second(panel):
    span = DEMO_STICK.axes[ABS_X].max - DEMO_STICK.axes[ABS_X].min
    centre = DEMO_STICK.axes[ABS_X].value
    panel.note_activity(axes(centre), statuses(), now=10.0)  # first sight: a reference only
    assert panel.flashing() == frozenset()
    panel.note_activity(axes(centre + 1), statuses(), now=10.2)  # sensor noise: nothing
    assert panel.flashing() == frozenset()
    panel.note_activity(axes(centre + span // 10), statuses(), now=10.4)
    assert panel.flashing() == {"stick"}
    assert row_lit(panel, 0) and not row_lit(panel, 1) and not row_lit(panel, 2)
    panel.note_activity(axes(centre + span // 10), statuses(), now=10.4 + FLASH_S * 0.5)
    assert panel.flashing() == {"stick"}  # still lit while within the flash time
    panel.note_activity(axes(centre + span // 10), statuses(), now=10.4 + FLASH_S + 0.2)
    assert panel.flashing() == frozenset() and not row_lit(panel, 0)


def test_pressing_a_button_flashes_its_devices_row(panel):
    centre = DEMO_STICK.axes[ABS_X].value
    panel.note_activity(axes(centre), statuses(), now=1.0)
    panel.note_activity(axes(centre), statuses(frozenset({0x120})), now=1.5)
    assert panel.flashing() == {"stick"} and row_lit(panel, 0)
    panel.note_activity(axes(centre), statuses(frozenset({0x120})), now=1.5 + FLASH_S + 0.2)
    assert panel.flashing() == frozenset()  # held, not changing: the flash ends
    panel.note_activity(axes(centre), statuses(), now=5.0)  # released: a change again
    assert panel.flashing() == {"stick"}


def test_activity_is_compared_at_a_limited_rate_and_rows_repaint_only_on_changes(panel):
    painted = []
    original = panel._paint_row
    panel._paint_row = lambda device_id, lit: (painted.append((device_id, lit)),
                                                original(device_id, lit))  # fmt: skip
    centre = DEMO_STICK.axes[ABS_X].value
    panel.note_activity(axes(centre), statuses(), now=0.0)
    # A 60 Hz refresh for 0.5 s with the stick sweeping: it looks at most ~10 times.
    checks = 0
    for i in range(30):
        before = dict(panel._reference.get("stick", {}))
        panel.note_activity(axes(centre + 300 * (i + 1)), statuses(), now=0.05 + i / 60)
        checks += panel._reference.get("stick", {}) != before
    assert 3 <= checks <= 7
    assert painted == [("stick", True)]  # lit once, not repainted per sample


def test_tooltip_names_full_name_node_usb_id_and_phys(panel):
    tip = panel.table.item(1, 0).toolTip()
    assert DEMO_PEDALS.identity.name in tip
    assert "/dev/input/event7" in tip
    assert DEMO_PEDALS.identity.usb_id in tip
    assert "usb-0000:00:14.0-2/input0" in tip
    for c in range(panel.table.columnCount()):  # every cell of the row tells the same
        assert panel.table.item(1, c).toolTip() == tip


def test_badges_tell_user_shipped_and_generic_profiles(panel):
    badge = DevicesPanel.BADGE
    assert [panel.table.item(r, badge).text() for r in range(3)] == ["SHIPPED", "GENERIC", "USER"]
    # The generic fallback is not shown as if it were a profile named after the device.
    assert panel.table.item(1, DevicesPanel.PROFILE).text() == "generic"
    assert "generic" in panel.table.item(1, 0).toolTip().lower()
    colours = {panel.table.item(r, badge).foreground().color().name() for r in range(3)}
    assert len(colours) == 3  # told apart by colour as well as by word


def test_names_are_not_cut_in_a_wide_window_and_elided_only_when_needed(panel, qtbot):
    panel.resize(660, 260)  # about the devices panel's width in a 1920 wide window
    qtbot.waitUntil(lambda: panel.table.viewport().width() > 600)
    for r in range(3):
        assert not panel.name_elided(r), (r, panel.table.columnWidth(0))
    width = sum(panel.table.columnWidth(c) for c in range(panel.table.columnCount()))
    assert width <= panel.table.viewport().width()  # no horizontal scrolling
    panel.resize(300, 260)  # really too narrow: now it elides, the tooltip keeps the name
    qtbot.waitUntil(lambda: panel.table.viewport().width() < 300)
    assert any(panel.name_elided(r) for r in range(3))


# ---------------------------------------------------------------------- the core's side


def test_profile_origin_tells_user_shipped_generic_and_file(tmp_path):
    store = ProfileStore()
    shipped = next(e for e in store.entries() if e.origin == "shipped" and e.profile)
    assert profile_origin(shipped.profile, store) == "shipped"
    assert profile_origin(generic_profile(DEMO_STICK), store) == "generic"
    assert profile_origin(None, store) == ""
    user_path = store.save_user(shipped.profile, "mine.json")
    assert profile_origin(load_profile(user_path), store) == "user"
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text(json.dumps(json.loads(user_path.read_text())))
    assert profile_origin(load_profile(elsewhere), store) == "file"


def test_snapshot_carries_profile_origin_and_held_buttons():
    stick = fake_stick()  # a shipped profile matches it (Extreme 3D Pro)
    unknown = fake_pedals(name="Nobody's Pedals", vendor=0x1234, product=0x5678)
    core = CockpitCore(CoreConfig(sources=[]))
    core.start()
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    try:
        stick_source, pedal_source = EvdevSource(stick), EvdevSource(unknown)
        core.add_source(stick_source)
        core.add_source(pedal_source)
        thread.start()
        assert wait_until(lambda: len(core.snapshot().devices) == 2, 5.0)
        by_id = {d.device_id: d for d in core.snapshot().devices}
        assert by_id[stick_source.device_id].profile_origin == "shipped"
        assert by_id[pedal_source.device_id].profile_origin == "generic"
        assert by_id[stick_source.device_id].info.path == "/dev/input/event99"
        stick.send((EV_KEY, 0x121, 1), (EV_SYN, SYN_REPORT, 0))

        def held():
            d = {s.device_id: s for s in core.snapshot().devices}[stick_source.device_id]
            return d.buttons_down

        assert wait_until(lambda: held() == frozenset({0x121}), 5.0), held()
        stick.send((EV_KEY, 0x121, 0), (EV_SYN, SYN_REPORT, 0))
        assert wait_until(lambda: held() == frozenset(), 5.0)
    finally:
        stop.set()
        core.wake()
        if thread.is_alive():
            thread.join(timeout=3)
        core.stop()


def test_in_the_window_a_flying_demo_device_flashes_its_row(qtbot, tmp_path):
    from app.core.input.demo import demo_sources
    from app.main_window import MainWindow, StartOptions
    from app.settings import GuiSettings
    from tests.test_main_window import shifted_demo_clock

    # The demo script 19 s in: the stick rolls into the turn at 19.5–21 s (and out at 27–28.5 s,
    # should a loaded machine start the window too late for the first).
    def rolling_into_the_turn(config):
        core = CockpitCore(replace(config, sources=[]))
        start = core.start

        def start_with_demo() -> None:
            start()
            for source in demo_sources(clock=shifted_demo_clock(19.0)):
                core.add_source(source)

        core.start = start_with_demo
        return core

    w = MainWindow(
        GuiSettings(),
        StartOptions(sources=()),
        settings_file=tmp_path / "settings.json",
        core_factory=rolling_into_the_turn,
    )
    qtbot.addWidget(w)
    w.resize(1600, 1000)
    w.show()
    try:
        assert w.start_core(), w.startup_label.text()
        qtbot.waitUntil(lambda: len(w.devices.rows()) == 3, timeout=5000)
        badges = {w.devices.table.item(r, DevicesPanel.BADGE).text() for r in range(3)}
        assert badges == {"SHIPPED"}  # the demo devices have shipped profiles
        stick = next(r.device_id for r in w.devices.rows() if r.kind == "stick")
        qtbot.waitUntil(lambda: stick in w.devices.flashing(), timeout=12000)
        assert w.devices.table.item(0, 0).toolTip().startswith("Motion Cockpit Demo")
    finally:
        w.stop_core()
