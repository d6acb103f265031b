"""Issue 22's profile additions: extra roles, hat directions, detents, button axes, actions with
triggers, layers (the e-stop the same in every layer), button order, RC channel map; today's
profiles load unchanged."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from app.core.processing import profiles as P

SHIPPED = Path(__file__).resolve().parents[2] / "profiles"

HOTAS = {
    "format": "motion-cockpit-profile",
    "version": 1,
    "name": "Test HOTAS",
    "match": {"usb": ["1209:0010"]},
    "axes": {
        "ABS_X": {"role": "roll"},
        "ABS_Y": {"role": "pitch", "invert": True},
        "ABS_Z": {"role": "throttle"},
        "ABS_RX": {"role": "aux1", "curve": {"type": "expo", "expo": 0.2}},
        "ABS_RY": {"role": "aux2", "invert": True},
        "ABS_HAT1X": {"role": "gimbal_yaw"},
        "ABS_HAT1Y": {"role": "gimbal_pitch", "invert": True},
    },
    "detents": {"THR_IDLE": {"axis": "ABS_Z", "below": 0.05}},
    "buttons": {
        "BTN_BASE6": {"action": "estop"},
        "BTN_TRIGGER": {"action": "camera_trigger"},
        "BTN_THUMB": {"action": "servo", "channel": 9, "pwm": 1900, "on": "release"},
        "BTN_TOP": {"action": "aux_toggle", "aux": "aux3", "values": [-1, 0, 1]},
        "BTN_TOP2": {"action": "land", "on": "hold", "hold_s": 1.0},
        "HAT0_UP_RIGHT": {"action": "gimbal_center"},
        "HAT0_UP": {"action": "mode", "mode": "LOITER"},
        "THR_IDLE": {"action": "disarm", "on": "hold", "hold_s": 2.0},
    },
    "button_axes": {"aux4": {"up": "BTN_BASE", "down": "BTN_BASE2", "step": 0.25}},
    "layers": [
        {
            "name": "shift",
            "button": "BTN_PINKIE",
            "buttons": {"BTN_TRIGGER": {"action": "rtl"}, "HAT0_UP": {"action": "hold"}},
        },
        {"name": "third", "button": "BTN_BASE3", "latch": True, "buttons": {}},
    ],
    "button_order": {"first_bit": 16, "buttons": ["BTN_TRIGGER", "HAT0_UP", "THR_IDLE"]},
    "rc_channels": {"aux1": 5, "aux2": 6, "gimbal_pitch": 7},
}


def _doc(**changes):
    doc = json.loads(json.dumps(HOTAS))
    for key, value in changes.items():
        if value is None:
            doc.pop(key, None)
        else:
            doc[key] = value
    return doc


def _problems(doc) -> list[str]:
    with pytest.raises(P.ProfileError) as err:
        P.parse_profile(doc, "h.json")
    return err.value.problems


def test_every_shipped_profile_of_todays_format_loads_and_saves_unchanged():
    for path in sorted(SHIPPED.glob("*.json")):
        original = json.loads(path.read_text(encoding="utf-8"))
        profile = P.load_profile(path)
        written = P.profile_to_dict(profile)
        again = P.parse_profile(written)
        assert again == profile, path.name
        # Nothing of the new format appears unless the file uses it.
        for key in ("detents", "button_axes", "layers", "button_order", "rc_channels"):
            assert (key in written) == (key in original), (path.name, key)
        for code, button in profile.buttons.items():
            assert button.on == "press", (path.name, code)


def test_hotas_profile_parses_every_new_form():
    prof = P.parse_profile(HOTAS, "h.json")
    roles = prof.role_axes()
    assert roles["aux1"] == P.axis_code("ABS_RX")
    assert roles["gimbal_pitch"] == P.axis_code("ABS_HAT1Y")
    assert prof.axes[P.axis_code("ABS_RY")].invert
    (detent,) = prof.detents
    assert detent.name == "THR_IDLE" and detent.below == 0.05 and detent.above is None
    assert prof.buttons[detent.code].action == "disarm"
    assert prof.buttons[detent.code].hold_s == 2.0
    servo = prof.buttons[P.button_code("BTN_THUMB")]
    assert servo.action_name == "servo:9:1900" and servo.on == "release"
    toggle = prof.buttons[P.button_code("BTN_TOP")]
    assert toggle.aux == "aux3" and toggle.values == (-1.0, 0.0, 1.0)
    assert prof.buttons[P.hat_button(0, "UP_RIGHT")].action == "gimbal_center"
    (axis,) = prof.button_axes
    assert axis.role == "aux4" and axis.step == 0.25
    assert axis.up == P.button_code("BTN_BASE")
    shift, third = prof.layers
    assert shift.button == P.button_code("BTN_PINKIE") and not shift.latch
    assert shift.buttons[P.button_code("BTN_TRIGGER")].action == "rtl"
    assert third.latch
    assert prof.button_order.first_bit == 16
    assert prof.button_order.buttons == (
        P.button_code("BTN_TRIGGER"),
        P.hat_button(0, "UP"),
        0x2000,
    )
    assert prof.rc_channels == {"aux1": 5, "aux2": 6, "gimbal_pitch": 7}


def test_hotas_profile_round_trips_through_the_written_document():
    prof = P.parse_profile(HOTAS, "h.json")
    again = P.parse_profile(json.loads(json.dumps(P.profile_to_dict(prof))))
    assert again == prof


def test_estop_cannot_be_remapped_in_a_layer_nor_bound_only_in_one():
    layers = [{"button": "BTN_PINKIE", "buttons": {"BTN_BASE6": {"action": "arm"}}}]
    assert (
        "h.json: layers[0].buttons.BTN_BASE6: the e-stop button is the e-stop in every layer: "
        "it cannot be remapped" in _problems(_doc(layers=layers))
    )
    layers = [{"button": "BTN_PINKIE", "buttons": {"BTN_DEAD": {"action": "estop"}}}]
    assert (
        "h.json: layers[0].buttons.BTN_DEAD: an e-stop belongs in the base buttons "
        "(the same in every layer)" in _problems(_doc(layers=layers))
    )
    layers = [{"button": "BTN_BASE6", "buttons": {}}]
    assert any(
        p.startswith("h.json: layers[0].button: BTN_BASE6 is already bound")
        for p in _problems(_doc(layers=layers))
    )
    buttons = {"BTN_BASE6": {"action": "estop", "on": "hold"}}
    assert 'h.json: buttons.BTN_BASE6.on: an e-stop fires on "press", at once, never later' in (
        _problems(_doc(buttons=buttons))
    )


def test_validation_names_file_and_field_for_every_new_form():
    doc = _doc(
        buttons={
            "HAT4_UP": {"action": "land"},
            "BTN_TRIGGER": {"action": "servo", "channel": 0, "pwm": 3000},
            "BTN_THUMB": {"action": "arm", "on": "repeat"},
            "BTN_TOP": {"action": "aux_toggle", "aux": "aux9", "values": [0, 1, 0.5, 1]},
            "BTN_TOP2": {"action": "land", "hold_s": 1.0},
        },
        detents={"BTN_FOO": {"axis": "ABS_Z", "above": 0.9}, "LOW": {"axis": "ABS_Z"}},
        button_axes={"aux1": {"up": "BTN_BASE", "down": "BTN_BASE"}},
        button_order={"first_bit": 30, "buttons": ["BTN_BASE", "BTN_BASE2", "BTN_BASE3"]},
        rc_channels={"aux1": 4, "roll": 6, "aux2": 7, "aux3": 7},
        layers=[{"button": "BTN_PINKIE"}, {"button": "BTN_BASE3"}, {"button": "BTN_BASE4"}],
    )
    problems = _problems(doc)
    expected = [
        "h.json: buttons.HAT4_UP: is not a button, hat direction (HAT0_UP ... HAT3_DOWN_RIGHT) "
        "or detent name",
        "h.json: buttons.BTN_TRIGGER.channel: 0 is not a servo output 1..16",
        "h.json: buttons.BTN_TRIGGER.pwm: 3000 is not a pulse width 800..2200 µs",
        'h.json: buttons.BTN_THUMB.on: "repeat" is for aux_toggle, camera_trigger, '
        'gimbal_center, servo, not "arm"',
        'h.json: buttons.BTN_TOP.aux: "aux9" is not one of aux1, aux2, aux3, aux4, aux5, aux6',
        "h.json: buttons.BTN_TOP.values: [0, 1, 0.5, 1] is not 2 or 3 numbers in -1..1",
        'h.json: buttons.BTN_TOP2.hold_s: not used with "on": "press"',
        "h.json: detents.BTN_FOO: a detent name is A-Z, 0-9, _ (up to 32) and not a button's name",
        "h.json: detents.LOW: needs exactly one of above or below",
        'h.json: button_axes.aux1: "aux1" is already given to ABS_RX',
        "h.json: button_order.buttons: 3 buttons from bit 30 do not fit in the 32-bit mask",
        "h.json: rc_channels.aux1: 4 is not an RC channel 5..18",
        'h.json: rc_channels.roll: "roll" is not one of aux1, aux2, aux3, aux4, aux5, aux6, '
        "gimbal_pitch, gimbal_yaw",
        "h.json: rc_channels.aux3: channel 7 is already given to aux2",
        "h.json: layers: must be a list of at most 2 layers (a 2nd and 3rd map)",
    ]
    for line in expected:
        assert line in problems, (line, problems)


def test_role_conflicts_between_axes_button_axes_and_aux_toggles():
    doc = _doc(button_axes={"aux3": {"up": "BTN_BASE", "down": "BTN_BASE2"}})
    assert 'h.json: button_axes.aux3: "aux3" is already given to an aux_toggle button' in (
        _problems(doc)
    )
    buttons = dict(HOTAS["buttons"])
    buttons["BTN_DEAD"] = {"action": "aux_toggle", "aux": "aux1"}
    assert 'h.json: buttons.BTN_DEAD.aux: "aux1" is already given to ABS_RX' in _problems(
        _doc(buttons=buttons)
    )
    doc = _doc(button_axes={"aux5": {"up": "BTN_TRIGGER", "down": "BTN_BASE2"}})
    assert "h.json: button_axes.aux5.up: BTN_TRIGGER already has an action in buttons" in (
        _problems(doc)
    )


def test_unknown_role_message_lists_the_new_roles():
    doc = _doc(axes={"ABS_X": {"role": "wobble"}})
    (line,) = [p for p in _problems(doc) if "axes.ABS_X.role" in p]
    assert (
        "aux6" in line
        and "gimbal_yaw" in line
        and line.startswith('h.json: axes.ABS_X.role: "wobble"')
    )


def test_hat_direction_names_and_codes_agree():
    seen = set()
    for hat in range(4):
        for direction in (
            "UP",
            "DOWN",
            "LEFT",
            "RIGHT",
            "UP_LEFT",
            "UP_RIGHT",
            "DOWN_LEFT",
            "DOWN_RIGHT",
        ):
            code = P.hat_button(hat, direction)
            assert P.button_name(code) == f"HAT{hat}_{direction}"
            assert P.button_code(f"HAT{hat}_{direction}") == code
            assert code > 0x2FF  # never a kernel key code
            seen.add(code)
    assert len(seen) == 32
