"""Issue 22 in the pipeline: extra roles through the full chain into ControlFrame.aux, hat
directions (4-way and 8-way), detents, button axes, aux toggles, triggers on release / hold /
repeat, layers with the e-stop in every layer, and the 32-bit button mask."""

from __future__ import annotations

import json

import pytest
from processing_devices import abs_, batch, key
from test_profile_hotas import HOTAS

from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import parse_profile
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind

MS = 1_000_000
X, Y, Z, RX, RY = 0, 1, 2, 3, 4
HAT0X, HAT0Y, HAT1X, HAT1Y = 0x10, 0x11, 0x12, 0x13
TRIGGER, THUMB, THUMB2, TOP, TOP2, PINKIE = range(0x120, 0x126)
BASE, BASE2, BASE3, BASE4, BASE5, BASE6 = range(0x126, 0x12C)
DEAD = 0x12F
HAPPY = [0x2C0 + i for i in range(24)]

INFO = DeviceInfo(
    "/dev/input/event9",
    DeviceIdentity("Test HOTAS", 0x1209, 0x0010),
    {
        X: AxisInfo(X, "ABS_X", 0, 1023, value=512),
        Y: AxisInfo(Y, "ABS_Y", 0, 1023, value=512),
        Z: AxisInfo(Z, "ABS_Z", 0, 255, value=0),
        RX: AxisInfo(RX, "ABS_RX", 0, 255, value=128),
        RY: AxisInfo(RY, "ABS_RY", 0, 255, value=0),
        HAT0X: AxisInfo(HAT0X, "ABS_HAT0X", -1, 1),
        HAT0Y: AxisInfo(HAT0Y, "ABS_HAT0Y", -1, 1),
        HAT1X: AxisInfo(HAT1X, "ABS_HAT1X", -1, 1),
        HAT1Y: AxisInfo(HAT1Y, "ABS_HAT1Y", -1, 1),
    },
    (*range(0x120, 0x12C), DEAD, *HAPPY),
    DeviceKind.STICK,
)


def _profile(**changes):
    doc = json.loads(json.dumps(HOTAS))
    doc.update(changes)
    return parse_profile(doc, "h.json")


@pytest.fixture
def hotas():
    p = Pipeline()
    p.attach("h", INFO, _profile())
    return p


def test_sliders_and_hat_axes_take_the_full_chain_into_aux(hotas):
    f = hotas.process(batch("h", 1 * MS, abs_(RX, 255), abs_(RY, 0), abs_(HAT1Y, -1)))
    assert f.aux["aux1"] == pytest.approx(1.0)  # expo keeps the stops at the stops
    assert f.aux["aux2"] == pytest.approx(1.0)  # inverted: raw 0 reads +1
    assert f.aux["gimbal_pitch"] == pytest.approx(1.0)  # hat up (-1), inverted
    assert f.aux["gimbal_yaw"] == 0.0
    f = hotas.process(batch("h", 2 * MS, abs_(RX, 160)))
    # 160 of 0..255 around 127.5: 0.255 of the half range, dead zone 0.05 rescaled, then expo.
    x = ((160 - 127.5) / 127.5 - 0.05) / 0.95
    assert f.aux["aux1"] == pytest.approx(0.2 * x**3 + 0.8 * x, abs=1e-6)
    assert "aux5" not in f.aux  # nothing gives it: absent, not zero
    assert set(f.aux) == {"aux1", "aux2", "aux3", "aux4", "gimbal_pitch", "gimbal_yaw"}


def test_hat_directions_fire_and_a_bound_diagonal_makes_the_hat_8_way(hotas):
    f = hotas.process(batch("h", 1 * MS, abs_(HAT0Y, -1)))
    assert f.actions == ("mode:LOITER",)  # HAT0_UP
    f = hotas.process(batch("h", 2 * MS, abs_(HAT0X, 1)))
    assert f.actions == ("gimbal_center",)  # up + right = HAT0_UP_RIGHT, bound: 8-way
    f = hotas.process(batch("h", 3 * MS, abs_(HAT0X, 0)))
    assert f.actions == ("mode:LOITER",)  # back to plain up: a new press of HAT0_UP
    f = hotas.process(batch("h", 4 * MS, abs_(HAT0Y, 0)))
    assert f.actions == ()


def test_a_4_way_hat_holds_both_neighbours_on_a_diagonal():
    buttons = {
        "BTN_BASE6": {"action": "estop"},
        "HAT0_UP": {"action": "land"},
        "HAT0_RIGHT": {"action": "rtl"},
    }
    p = Pipeline()
    p.attach("h", INFO, _profile(buttons=buttons, button_order=None, layers=None))
    f = p.process(batch("h", 1 * MS, abs_(HAT0Y, -1), abs_(HAT0X, 1)))
    assert sorted(f.actions) == ["land", "rtl"]


def test_detent_fires_once_with_hysteresis_and_hold_timer_runs_on_ticks(hotas):
    f = hotas.process(batch("h", 1 * MS, abs_(Z, 200)))  # throttle up, off the detent
    assert f.actions == ()
    f = hotas.process(batch("h", 2 * MS, abs_(Z, 0)))  # back to idle: detent down
    assert f.actions == ()  # disarm is on hold (2 s)
    assert hotas.settling  # a hold timer runs: the input thread ticks at the filter rate
    assert hotas.tick(int(1.5e9)) is None
    f = hotas.tick(2 * MS + int(2e9))
    assert f is not None and f.actions == ("disarm",) and not f.from_input
    assert hotas.tick(2 * MS + int(3e9)) is None  # once
    # Hysteresis: 0.06 is above "below 0.05" but inside its 0.02 band: still held.
    f = hotas.process(batch("h", 5 * MS, abs_(Z, 16)))
    assert f.buttons & (1 << 18)  # THR_IDLE is bit 16 + 2 in the profile's button_order
    f = hotas.process(batch("h", 6 * MS, abs_(Z, 40)))
    assert not f.buttons & (1 << 18)


def test_release_hold_and_repeat_triggers():
    buttons = dict(HOTAS["buttons"])
    buttons["BTN_DEAD"] = {
        "action": "camera_trigger",
        "on": "repeat",
        "hold_s": 0.5,
        "repeat_s": 0.2,
    }
    p = Pipeline()
    p.attach("h", INFO, _profile(buttons=buttons))
    assert p.process(batch("h", 0, key(THUMB, 1))).actions == ()
    assert p.process(batch("h", 1 * MS, key(THUMB, 0))).actions == ("servo:9:1900",)
    assert p.process(batch("h", 0, key(TOP2, 1))).actions == ()  # land on a 1 s hold
    assert p.process(batch("h", 500 * MS, key(TOP2, 0))).actions == ()  # let go early: nothing
    assert p.tick(2000 * MS) is None
    assert p.process(batch("h", 3000 * MS, key(DEAD, 1))).actions == ("camera_trigger",)
    fired = []
    for t in range(3000, 4100, 5):
        f = p.tick(t * MS)
        if f is not None:
            fired.extend((t, a) for a in f.actions)
    # First repeat at +0.5 s, then every 0.2 s: 3.5, 3.7, 3.9 (then 4.1 is past the loop).
    assert [t for t, _ in fired] == [3500, 3700, 3900]
    p.process(batch("h", 4100 * MS, key(DEAD, 0)))
    assert not p.settling


def test_button_axis_steps_and_aux_toggle_cycles(hotas):
    f = hotas.process(batch("h", 1 * MS, key(BASE, 1)))
    assert f.aux["aux4"] == 0.25
    hotas.process(batch("h", 2 * MS, key(BASE, 0)))
    f = hotas.process(batch("h", 3 * MS, key(BASE, 1)))
    assert f.aux["aux4"] == 0.5  # each press one step; releases keep it
    for i in range(4):
        hotas.process(batch("h", (4 + 2 * i) * MS, key(BASE2, 1)))
        f = hotas.process(batch("h", (5 + 2 * i) * MS, key(BASE2, 0)))
    assert f.aux["aux4"] == -0.5
    assert f.aux["aux3"] == -1.0  # the toggle's first value until pressed
    values = []
    for i in range(4):
        values.append(hotas.process(batch("h", (20 + 2 * i) * MS, key(TOP, 1))).aux["aux3"])
        hotas.process(batch("h", (21 + 2 * i) * MS, key(TOP, 0)))
    assert values == [0.0, 1.0, -1.0, 0.0]


def test_spring_button_axis_gives_the_role_while_held():
    p = Pipeline()
    axes = dict(HOTAS["axes"])
    del axes["ABS_HAT1Y"]
    prof = _profile(
        axes=axes, button_axes={"gimbal_pitch": {"up": "BTN_BASE4", "down": "BTN_BASE5"}}
    )
    p.attach("h", INFO, prof)
    assert p.process(batch("h", 1 * MS, key(BASE4, 1))).aux["gimbal_pitch"] == 1.0
    assert p.process(batch("h", 2 * MS, key(BASE5, 1))).aux["gimbal_pitch"] == 0.0  # both
    assert p.process(batch("h", 3 * MS, key(BASE4, 0))).aux["gimbal_pitch"] == -1.0
    assert p.process(batch("h", 4 * MS, key(BASE5, 0))).aux["gimbal_pitch"] == 0.0


def test_layers_remap_buttons_but_never_the_estop(hotas):
    assert hotas.process(batch("h", 1 * MS, key(TRIGGER, 1))).actions == ("camera_trigger",)
    hotas.process(batch("h", 2 * MS, key(TRIGGER, 0)))
    hotas.process(batch("h", 3 * MS, key(PINKIE, 1)))  # shift held
    assert hotas.process(batch("h", 4 * MS, key(TRIGGER, 1))).actions == ("rtl",)
    assert hotas.process(batch("h", 5 * MS, key(BASE6, 1))).actions == ("estop",)
    assert hotas.process(batch("h", 6 * MS, abs_(HAT0Y, -1))).actions == ("hold",)
    # Not in the layer: falls through to the base map.
    assert hotas.process(batch("h", 7 * MS, key(TOP, 1))).aux["aux3"] == 0.0
    hotas.process(batch("h", 8 * MS, key(PINKIE, 0), key(TRIGGER, 0), abs_(HAT0Y, 0)))
    assert hotas.process(batch("h", 9 * MS, key(TRIGGER, 1))).actions == ("camera_trigger",)
    # The third map latches: one press on, one press off.
    hotas.process(batch("h", 10 * MS, key(BASE3, 1), key(BASE3, 0), key(TRIGGER, 0)))
    assert hotas.process(batch("h", 11 * MS, key(TRIGGER, 1))).actions == ("camera_trigger",)


def test_layer_switch_mid_hold_keeps_the_binding_of_the_press():
    buttons = dict(HOTAS["buttons"])
    buttons["BTN_THUMB2"] = {"action": "land", "on": "release"}
    layers = [
        {"button": "BTN_PINKIE", "buttons": {"BTN_THUMB2": {"action": "rtl", "on": "release"}}}
    ]
    p = Pipeline()
    p.attach("h", INFO, _profile(buttons=buttons, layers=layers))
    p.process(batch("h", 1 * MS, key(THUMB2, 1)))
    p.process(batch("h", 2 * MS, key(PINKIE, 1)))
    assert p.process(batch("h", 3 * MS, key(THUMB2, 0))).actions == ("land",)


def test_mask_carries_32_buttons_in_the_stated_order_and_from_two_devices():
    # Without a button_order: the roll owner's buttons in code order, now 32 of them.
    p = Pipeline()
    p.attach("h", INFO, _profile(button_order=None))
    f = p.process(batch("h", 1 * MS, key(HAPPY[18], 1)))  # 13 joystick buttons before it
    assert f.buttons == 1 << 31
    # With one: bits where the profile puts them, also from a device that does not own roll.
    p = Pipeline()
    p.attach("h", INFO, _profile())
    throttle = DeviceInfo(
        "/dev/input/event10",
        DeviceIdentity("Test Throttle", 0x1209, 0x0011),
        {Z: AxisInfo(Z, "ABS_Z", 0, 255)},
        (TRIGGER, THUMB),
        DeviceKind.THROTTLE,
    )
    other = {
        "format": "motion-cockpit-profile",
        "version": 1,
        "name": "Test Throttle",
        "match": {"usb": ["1209:0011"]},
        "axes": {"ABS_Z": {"role": "throttle"}},
        "button_order": {"first_bit": 0, "buttons": ["BTN_THUMB", "BTN_TRIGGER"]},
    }
    # The HOTAS without its throttle axis (and so without the detent on it).
    axes = {k: v for k, v in HOTAS["axes"].items() if k != "ABS_Z"}
    buttons = {k: v for k, v in HOTAS["buttons"].items() if k != "THR_IDLE"}
    order = {"first_bit": 16, "buttons": ["BTN_TRIGGER", "HAT0_UP"]}
    p = Pipeline()
    p.attach("h", INFO, _profile(axes=axes, detents=None, buttons=buttons, button_order=order))
    p.attach("t", throttle, parse_profile(other, "t.json"))
    f = p.process(batch("t", 1 * MS, key(THUMB, 1)))
    assert f.buttons == 1 << 0
    f = p.process(batch("h", 2 * MS, key(TRIGGER, 1), abs_(HAT0Y, -1)))
    assert f.buttons == (1 << 0) | (1 << 16) | (1 << 17)


def test_mask_layout_names_device_and_control_per_bit_and_layers_are_reported(hotas):
    layout = hotas.mask_layout()
    assert layout == {16: ("h", "BTN_TRIGGER"), 17: ("h", "HAT0_UP"), 18: ("h", "THR_IDLE")}
    assert hotas.layers() == {"h": ""}
    hotas.process(batch("h", 1 * MS, key(PINKIE, 1)))
    assert hotas.layers() == {"h": "shift"}
    plain = Pipeline()
    plain.attach("h", INFO, _profile(button_order=None))
    layout = plain.mask_layout()
    assert layout[0] == ("h", "BTN_TRIGGER") and layout[31] == ("h", "BTN_TRIGGER_HAPPY19")
    assert len(layout) == 32


def test_bridge_status_line_names_layer_aux_and_pressed_buttons(hotas):
    from types import SimpleNamespace

    from app.commands.bridge import _hotas_text

    hotas.process(batch("h", 1 * MS, key(PINKIE, 1)))
    f = hotas.process(batch("h", 2 * MS, key(TRIGGER, 1), abs_(RX, 255)))
    text = _hotas_text(SimpleNamespace(pipeline=hotas), f)
    assert text.startswith(" | layer shift | aux1 +1.00 ")
    assert text.endswith(" | buttons BTN_TRIGGER")
