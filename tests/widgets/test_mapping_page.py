"""The Mapping tab (issue 22 item 6): the controls of the demo devices and of the X52 recording,
live; a press selects its row; a role chosen and saved loads back from the user profile; a
conflict marks both rows and says which; armed, a change is refused with the reason and nothing
is written; a bad save leaves the old file as it was; the e-stop is fixed. Offscreen Qt."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from app.core.engine import AxisValue, DeviceStatus
from app.core.input import evemu
from app.core.input.demo import DEMO_PEDALS, DEMO_STICK, DEMO_THROTTLE
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import ProfileStore, button_code, load_profile
from app.core.processing.profiles.codes import hat_button
from app.core.types import EV_ABS, EV_KEY, InputBatch, InputEvent, VehicleState
from app.widgets.mapping_page import CONTROL, DOES, LIVE, MappingPage

ROOT = Path(__file__).resolve().parents[2]
X52_FIXTURE = ROOT / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
ABS_X, ABS_Y, ABS_RZ, ABS_HAT0X, ABS_HAT0Y = 0, 1, 5, 0x10, 0x11
TRIGGER = button_code("BTN_TRIGGER")


class PageCore:
    """What the page uses of CockpitCore: the pipeline, the profile store, apply_profile."""

    def __init__(self, store: ProfileStore) -> None:
        self.pipeline = Pipeline()
        self.profiles = store
        self.infos: dict = {}
        self.applied: list = []
        self.t = 1_000_000_000

    def attach(self, device_id: str, info) -> None:
        self.infos[device_id] = info
        self.pipeline.attach(device_id, info, self.profiles.match(info))

    def apply_profile(self, device_id, profile) -> None:
        self.pipeline.update_profile(device_id, profile)
        self.applied.append((device_id, profile))

    def event(self, device_id: str, kind: int, code: int, value: int) -> None:
        self.t += 8_000_000
        batch = InputBatch(device_id, [InputEvent(kind, code, value, self.t)], self.t)
        self.pipeline.process(batch)

    def snapshot(self, armed: bool = False):
        held = self.pipeline.buttons_down()
        axes = {
            d: {c: AxisValue(v.role, v.raw, v.normalised, v.final) for c, v in per.items()}
            for d, per in self.pipeline.axis_snapshot().items()
        }
        devices = tuple(
            DeviceStatus(d, info, self.pipeline.profile(d).name, "connected", (), "", held[d])
            for d, info in self.infos.items()
        )
        return SimpleNamespace(axes=axes, devices=devices, vehicle=VehicleState(armed=armed))


@pytest.fixture
def store(tmp_path):
    return ProfileStore(ROOT / "profiles", tmp_path / "user")


@pytest.fixture
def page(qtbot, store):
    core = PageCore(store)
    for name, info in (("stick", DEMO_STICK), ("throttle", DEMO_THROTTLE), ("pedals", DEMO_PEDALS)):
        core.attach(name, info)
    widget = MappingPage()
    qtbot.addWidget(widget)
    widget.resize(900, 700)
    widget.show()
    widget.refresh(core, core.snapshot())
    return widget, core


def refresh(widget: MappingPage, core: PageCore, armed: bool = False) -> None:
    widget._next_live = 0.0  # the 15 Hz table update is due now (tests do not wait for it)
    widget.refresh(core, core.snapshot(armed))


def texts(widget: MappingPage, device_id: str, code: int, is_button: bool) -> list[str]:
    row = widget.row_of(device_id, code, is_button)
    assert row is not None, (device_id, code)
    return widget.row_texts(row)


def test_the_demo_devices_controls_are_listed_live_with_what_they_do(page):
    widget, core = page
    listed = {(c.device_id, c.code, c.is_button) for c in widget.controls()}
    expected = {
        (device_id, code, False) for device_id, info in core.infos.items() for code in info.axes
    } | {(device_id, code, True) for device_id, info in core.infos.items() for code in info.buttons}
    assert listed == expected  # the demo devices have no hats
    assert texts(widget, "stick", ABS_X, False)[DOES] == "roll"
    assert texts(widget, "throttle", TRIGGER, True)[DOES] == "arm"
    assert texts(widget, "stick", TRIGGER, True)[-1] == "0"  # the roll owner's bit 0
    core.event("stick", EV_ABS, ABS_X, 1023)
    core.event("stick", EV_KEY, TRIGGER, 1)
    refresh(widget, core)
    assert texts(widget, "stick", ABS_X, False)[LIVE].startswith("1023")
    assert texts(widget, "stick", TRIGGER, True)[LIVE] == "pressed"


def test_the_x52_recordings_controls_are_listed_with_its_hat_and_mask(qtbot, store):
    desc, _events = evemu.parse_file(X52_FIXTURE)
    info = desc.info("evemu:x52")
    core = PageCore(store)
    core.attach("x52", info)
    widget = MappingPage()
    qtbot.addWidget(widget)
    widget.show()
    widget.refresh(core, core.snapshot())
    controls = widget.controls()
    assert len(controls) == len(info.axes) + 4 + len(info.buttons)  # 11 axes, 4 hat ways, 34
    assert texts(widget, "x52", 6, False)[DOES] == "aux2"  # ABS_THROTTLE: the slider
    assert texts(widget, "x52", hat_button(0, "UP"), True)[DOES].startswith("gimbal_pitch +")
    assert texts(widget, "x52", button_code("BTN_BASE6"), True)[DOES] == "estop (fixed)"
    # The hat pushed up shows its direction pressed, and selects that row.
    hat_y = info.axes[ABS_HAT0Y]
    core.event("x52", EV_ABS, ABS_HAT0Y, hat_y.min)
    refresh(widget, core)
    assert texts(widget, "x52", hat_button(0, "UP"), True)[LIVE] == "pressed"
    selected = widget.selected()
    assert selected is not None and selected.code == hat_button(0, "UP")
    assert widget.choice.currentText() == "as now: gimbal_pitch + (with HAT0_DOWN)"
    widget.apply_button.click()
    assert widget.message.text() == "No change: the control already does that."
    # An action for one of the pair ends the pair (both buttons), and says so.
    assert widget.choose("camera_trigger")
    widget.apply_button.click()
    assert "HAT0_UP / HAT0_DOWN no longer drive gimbal_pitch" in widget.message.text()
    running = core.pipeline.profile("x52")
    assert [a.role for a in running.button_axes] == ["gimbal_yaw"]
    assert running.buttons[hat_button(0, "UP")].action == "camera_trigger"


def test_pressing_a_button_selects_its_row(page):
    widget, core = page
    assert widget.selected() is None
    core.event("throttle", EV_KEY, button_code("BTN_THUMB"), 1)
    widget.refresh(core, core.snapshot())
    selected = widget.selected()
    assert selected is not None and (selected.device_id, selected.name) == ("throttle", "BTN_THUMB")
    assert "BTN_THUMB: disarm" in widget.selected_label.text()
    assert widget.choice.currentData() == "disarm"
    # Unticked, a press selects nothing.
    widget.follow.setChecked(False)
    core.event("stick", EV_KEY, TRIGGER, 1)
    widget.refresh(core, core.snapshot())
    assert widget.selected().device_id == "throttle"


def test_a_role_chosen_and_saved_loads_back_from_the_user_profile(page, store):
    widget, core = page
    assert widget.select("stick", ABS_RZ, False)
    assert widget.choose("aux4")
    widget.apply_button.click()
    assert "Applied: ABS_RZ role yaw → aux4" in widget.message.text()
    assert core.pipeline.profile("stick").axes[ABS_RZ].role == "aux4"  # running now
    assert core.applied and core.applied[-1][0] == "stick"
    refresh(widget, core)
    assert texts(widget, "stick", ABS_RZ, False)[DOES] == "aux4"
    saved = []
    widget.profile_saved.connect(saved.append)
    widget.save_button.click()
    assert len(saved) == 1 and saved[0].parent == store.user_dir
    assert f"saved {saved[0]}" in widget.message.text()
    loaded = load_profile(saved[0])
    assert loaded.axes[ABS_RZ].role == "aux4"
    assert loaded.axes[ABS_X] == core.pipeline.profile("stick").axes[ABS_X]  # the rest kept
    assert store.match(DEMO_STICK).axes[ABS_RZ].role == "aux4"  # the store uses it from now


def test_an_action_with_its_mode_name_applies_and_the_estop_is_fixed(page):
    widget, core = page
    assert widget.select("stick", TRIGGER, True)
    assert widget.choose("mode")
    assert widget.mode_name.isVisibleTo(widget)
    widget.mode_name.setText("LOITER")
    widget.apply_button.click()
    assert core.pipeline.profile("stick").buttons[TRIGGER].action_name == "mode:LOITER"
    core.event("stick", EV_KEY, TRIGGER, 1)
    assert core.pipeline.last_frame.actions == ("mode:LOITER",)
    # The e-stop: shown fixed, not offered.
    estop = button_code("BTN_BASE2")
    assert widget.select("stick", estop, True)
    assert "fixed: the e-stop" in widget.selected_label.text()
    assert not widget.choice.isEnabled() and not widget.apply_button.isEnabled()
    assert not widget.choose("none")


def test_one_role_on_two_devices_marks_both_rows_and_says_which_is_used(page):
    widget, core = page
    rz, rudder = texts(widget, "stick", ABS_RZ, False), texts(widget, "pedals", 7, False)
    assert rz[DOES] == "⚠ yaw" and rudder[DOES] == "⚠ yaw"
    [line] = widget.conflict_lines()
    assert line == (
        "yaw: Motion Cockpit Demo Stick ABS_RZ and Motion Cockpit Demo Pedals ABS_RUDDER — "
        "Motion Cockpit Demo Pedals's is used"
    )
    assert widget.conflict_label.text().startswith("⚠ Claimed twice: yaw. yaw: Motion Cockpit")
    assert line in widget.conflict_label.toolTip() and widget.conflict_label.isVisible()
    # Moving the stick's twist to another role ends the conflict.
    widget.select("stick", ABS_RZ, False)
    widget.choose("aux1")
    widget.apply_button.click()
    refresh(widget, core)
    assert widget.conflict_lines() == [] and not widget.conflict_label.isVisible()
    assert texts(widget, "pedals", 7, False)[DOES] == "yaw"


def test_one_role_twice_on_one_device_is_shown_not_applied_and_not_saved(page, store):
    widget, core = page
    widget.select("stick", ABS_X, False)
    widget.choose("aux2")
    widget.apply_button.click()
    widget.save_button.click()  # a good file first: the stick's user profile
    [path] = store.user_dir.glob("*.json")
    good = path.read_bytes()
    widget.select("stick", ABS_Y, False)
    widget.choose("aux2")
    widget.apply_button.click()
    assert "Not applied (a conflict" in widget.message.text()
    assert core.pipeline.profile("stick").axes[ABS_Y].role == "pitch"  # still running as it was
    refresh(widget, core)
    assert texts(widget, "stick", ABS_X, False)[DOES] == "⚠ aux2"
    assert texts(widget, "stick", ABS_Y, False)[DOES] == "⚠ aux2"
    assert any("one profile gives a role once" in line for line in widget.conflict_lines())
    widget.save_button.click()
    message = widget.message.text()
    assert message.startswith("Not saved:")
    assert f'{path}: axes.ABS_Y.role: "aux2" is already given to ABS_X' in message
    assert path.read_bytes() == good  # the old file, as it was
    widget.select("stick", ABS_Y, False)
    widget.revert_button.click()
    refresh(widget, core)
    assert texts(widget, "stick", ABS_Y, False)[DOES] == "pitch"


def test_a_broken_user_file_is_never_overwritten(page, store):
    widget, _core = page
    store.user_dir.mkdir(parents=True)
    broken = store.user_dir / "demo-stick.json"
    broken.write_text('{"format": "motion-cockpit-profile", "version": 1, "name": ', "utf-8")
    before = broken.read_bytes()
    store.reload()
    widget.select("stick", ABS_RZ, False)
    widget.choose("aux5")
    widget.apply_button.click()
    widget.save_button.click()
    assert "not saved: the existing file is not a valid profile" in widget.message.text()
    assert broken.read_bytes() == before


def test_a_change_while_armed_is_refused_with_the_reason_and_nothing_is_written(page, store):
    widget, core = page
    refresh(widget, core, armed=True)
    running = core.pipeline.profile("stick")
    widget.select("stick", ABS_RZ, False)
    widget.choose("aux1")
    widget.apply_button.click()
    message = widget.message.text()
    assert message.startswith("Refused while the vehicle is armed: ABS_RZ role yaw → aux1")
    assert "Land and disarm first." in message
    widget.select("stick", TRIGGER, True)
    widget.choose("rtl")
    widget.apply_button.click()
    assert "BTN_TRIGGER none → rtl" in widget.message.text()
    assert core.pipeline.profile("stick") is running and core.applied == []
    assert not store.user_dir.exists() or not list(store.user_dir.iterdir())  # nothing written
    refresh(widget, core, armed=True)
    assert texts(widget, "stick", ABS_RZ, False)[DOES] == "⚠ yaw"  # nothing pending either
    refresh(widget, core, armed=False)
    widget.select("stick", TRIGGER, True)
    widget.choose("rtl")
    widget.apply_button.click()
    assert core.pipeline.profile("stick").buttons[TRIGGER].action == "rtl"
    assert widget.table.item(widget.row_of("stick", TRIGGER, True), CONTROL).text() == "BTN_TRIGGER"


def test_a_layers_binding_is_shown_and_changed_in_that_layer_only(qtbot, store):
    import json

    from app.widgets.mapping_page import LAYER2

    document = json.loads((ROOT / "profiles" / "demo-stick.json").read_text(encoding="utf-8"))
    document["layers"] = [
        {"name": "shift", "button": "BTN_PINKIE", "buttons": {"BTN_TRIGGER": {"action": "rtl"}}}
    ]
    del document["buttons"]["BTN_PINKIE"]
    store.user_dir.mkdir(parents=True)
    (store.user_dir / "demo-stick.json").write_text(json.dumps(document), encoding="utf-8")
    store.reload()
    core = PageCore(store)
    core.attach("stick", DEMO_STICK)
    widget = MappingPage()
    qtbot.addWidget(widget)
    widget.show()
    widget.refresh(core, core.snapshot())
    thumb = button_code("BTN_THUMB")
    assert texts(widget, "stick", TRIGGER, True)[LAYER2] == "shift: rtl"
    assert texts(widget, "stick", thumb, True)[LAYER2] == "shift: = base"
    pinkie = texts(widget, "stick", button_code("BTN_PINKIE"), True)
    assert pinkie[DOES] == "layer shift (held) (fixed)"
    widget.select("stick", thumb, True)
    widget.layer_box.setCurrentIndex(widget.layer_box.findText("shift"))
    assert widget.choose("land")
    widget.apply_button.click()
    running = core.pipeline.profile("stick")
    assert running.layers[0].buttons[thumb].action == "land" and thumb not in running.buttons
    refresh(widget, core)
    assert texts(widget, "stick", thumb, True)[LAYER2] == "shift: land"
    assert texts(widget, "stick", thumb, True)[DOES] == "none"
