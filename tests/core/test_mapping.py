"""The Mapping tab's model (issue 22 item 6, app/core/processing/mapping.py) and the pipeline's
`update_profile`, which puts a mapping change into the running pipeline."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pytest

from app.core.input import evemu
from app.core.input.demo import DEMO_PEDALS, DEMO_STICK
from app.core.processing import mapping
from app.core.processing.live_edit import STRUCTURAL
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import ButtonConfig, ProfileStore, button_code
from app.core.processing.profiles.codes import hat_button
from app.core.types import EV_ABS, EV_KEY, InputBatch, InputEvent

ROOT = Path(__file__).resolve().parents[2]
X52_FIXTURE = ROOT / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
ABS_X, ABS_Y, ABS_RZ, ABS_HAT0X, ABS_HAT0Y = 0, 1, 5, 0x10, 0x11


@pytest.fixture
def store(tmp_path):
    return ProfileStore(ROOT / "profiles", tmp_path / "user")


@pytest.fixture
def x52(store):
    desc, _events = evemu.parse_file(X52_FIXTURE)
    info = desc.info("evemu:x52")
    return info, store.match(info)


def key(code: int, down: bool, t: int = 1) -> InputBatch:
    return InputBatch("dev", [InputEvent(EV_KEY, code, int(down), t)], t)


def test_every_axis_hat_and_button_of_the_x52_is_listed(x52):
    info, profile = x52
    controls = mapping.controls_of("x52", info, profile)
    names = [c.name for c in controls]
    assert [c.code for c in controls if not c.is_button] == sorted(info.axes)
    assert {c.kind for c in controls if c.code in (ABS_HAT0X, ABS_HAT0Y)} == {mapping.HAT}
    hat_rows = [n for n in names if n.startswith("HAT0_")]
    assert hat_rows == ["HAT0_UP", "HAT0_DOWN", "HAT0_LEFT", "HAT0_RIGHT"]  # 4-way: no diagonal
    buttons = [c.code for c in controls if c.is_button and c.code < 0x1000]
    assert buttons == sorted(info.buttons) and len(buttons) == 34
    # What each does: roles, the hat's button axes, the e-stop fixed.
    by_name = {c.name: c for c in controls}
    assert mapping.binding_of(profile, by_name["ABS_THROTTLE"]).text == "aux2"
    assert mapping.binding_of(profile, by_name["ABS_HAT0X"]).text == "none"
    up = mapping.binding_of(profile, by_name["HAT0_UP"])
    assert up.text == "gimbal_pitch + (with HAT0_DOWN)" and not up.fixed
    estop = mapping.binding_of(profile, by_name["BTN_BASE6"])
    assert estop.text == "estop" and estop.fixed == mapping.ESTOP_FIXED


def test_a_role_and_an_action_change_the_profile_and_say_what_changed(store):
    profile = store.match(DEMO_STICK)
    trigger = button_code("BTN_TRIGGER")
    changed = mapping.apply_edits(
        profile,
        [
            mapping.Edit(ABS_RZ, False, role="aux1"),
            mapping.Edit(trigger, True, binding=ButtonConfig("mode", mode="LOITER")),
        ],
    )
    assert changed.axes[ABS_RZ].role == "aux1"
    assert changed.axes[ABS_RZ].dead_zone == profile.axes[ABS_RZ].dead_zone  # only the role
    assert changed.buttons[trigger].action_name == "mode:LOITER"
    edit = mapping.change_words(profile, changed)
    assert edit.kind == STRUCTURAL
    assert edit.changes == ("ABS_RZ role yaw → aux1", "BTN_TRIGGER none → mode LOITER")
    assert mapping.validate(changed, "x.json") == []
    assert mapping.change_words(profile, profile).kind == "none"


def test_an_action_on_a_hat_direction_ends_its_button_axis(x52):
    _info, profile = x52
    up = hat_button(0, "UP")
    changed = mapping.with_binding(profile, up, 0, ButtonConfig("camera_trigger"))
    assert [a.role for a in changed.button_axes] == ["gimbal_yaw"]
    words = mapping.change_words(profile, changed).changes
    assert "HAT0_UP / HAT0_DOWN no longer drive gimbal_pitch" in words
    assert mapping.validate(changed, "x52.json") == []


def test_one_role_twice_on_one_device_is_a_conflict_the_parser_refuses(store):
    profile = store.match(DEMO_STICK)
    both = mapping.with_role(profile, ABS_Y, "roll")
    problems = mapping.validate(both, "/u/demo-stick.json")
    assert problems == ['/u/demo-stick.json: axes.ABS_Y.role: "roll" is already given to ABS_X']
    claims = {"stick": mapping.claims_of("stick", DEMO_STICK, both)}
    [conflict] = mapping.find_conflicts(claims, {"stick": "Stick"}, {})
    assert conflict.role == "roll" and conflict.same_device
    assert {c.name for c in conflict.claims} == {"ABS_X", "ABS_Y"}
    assert "not applied, not saved" in conflict.text


def test_one_role_on_two_devices_says_which_the_mixer_uses(store):
    pipeline = Pipeline()
    stick, pedals = store.match(DEMO_STICK), store.match(DEMO_PEDALS)
    pipeline.attach("stick", DEMO_STICK, stick)
    pipeline.attach("pedals", DEMO_PEDALS, pedals)
    claims = {
        "stick": mapping.claims_of("stick", DEMO_STICK, stick),
        "pedals": mapping.claims_of("pedals", DEMO_PEDALS, pedals),
    }
    names = {"stick": "Demo Stick", "pedals": "Demo Pedals"}
    [conflict] = mapping.find_conflicts(claims, names, pipeline.role_sources())
    assert conflict.role == "yaw" and not conflict.same_device
    assert conflict.text == (
        "yaw: Demo Stick ABS_RZ and Demo Pedals ABS_RUDDER — Demo Pedals's is used"
    )


def test_update_profile_runs_the_new_mapping_from_the_next_event(store):
    pipeline = Pipeline()
    profile = store.match(DEMO_STICK)
    pipeline.attach("other", DEMO_PEDALS, store.match(DEMO_PEDALS))
    pipeline.attach("dev", DEMO_STICK, profile)
    trigger, engage = button_code("BTN_TRIGGER"), button_code("BTN_BASE")
    assert pipeline.process(key(trigger, True)).actions == ()
    pipeline.process(key(trigger, False))
    pipeline.process(key(engage, True, 2))  # held across the change
    changed = mapping.apply_edits(
        profile,
        [
            mapping.Edit(trigger, True, binding=ButtonConfig("rtl")),
            mapping.Edit(ABS_RZ, False, role="aux3"),
        ],
    )
    pipeline.update_profile("dev", changed)
    assert pipeline.profile("dev") is changed
    assert pipeline.process(key(trigger, True, 3)).actions == ("rtl",)
    for i, raw in enumerate(range(612, 1024, 100)):  # within the spike threshold per step
        t = 1_000_000_000 + i * 8_000_000
        frame = pipeline.process(InputBatch("dev", [InputEvent(EV_ABS, ABS_RZ, raw, t)], t))
    assert frame.aux["aux3"] > 0.5  # the twist now gives aux3
    assert pipeline.role_sources()["yaw"][0] == "other"  # the pedals' rudder, as before
    assert pipeline.buttons_down()["dev"] == frozenset({trigger, engage})
    pipeline.process(key(engage, False, 5))  # the key held across the change comes up
    assert pipeline.buttons_down()["dev"] == frozenset({trigger})


def test_the_identify_rule_per_control(store):
    @dataclass
    class Value:
        raw: int

    watch = mapping.ActivityWatch(0.02)
    infos = {"stick": DEMO_STICK}
    rest = {"stick": {ABS_X: Value(530), ABS_Y: Value(498)}}
    assert watch.update(rest, infos, {"stick": frozenset()}) is None  # first sight: rest
    noise = {"stick": {ABS_X: Value(535), ABS_Y: Value(498)}}  # < 2 % of 1023
    assert watch.update(noise, infos, {"stick": frozenset()}) is None
    moved = {"stick": {ABS_X: Value(560), ABS_Y: Value(800)}}
    assert watch.update(moved, infos, {"stick": frozenset()}) == ("stick", ABS_Y, False)
    trigger = button_code("BTN_TRIGGER")
    pressed = watch.update(moved, infos, {"stick": frozenset({trigger})})
    assert pressed == ("stick", trigger, True)
    assert watch.update(moved, infos, {"stick": frozenset({trigger})}) is None  # still held


def test_hat_directions_follow_the_pipelines_rule(x52):
    info, profile = x52
    hat_x, hat_y = info.axes[ABS_HAT0X], info.axes[ABS_HAT0Y]
    centre = {ABS_HAT0X: (hat_x.min + hat_x.max) // 2, ABS_HAT0Y: (hat_y.min + hat_y.max) // 2}
    assert mapping.hat_directions_down(info, centre) == frozenset()
    up_right = {ABS_HAT0X: hat_x.max, ABS_HAT0Y: hat_y.min}
    four = mapping.hat_directions_down(info, up_right, mapping.eight_way_hats(profile))
    assert four == {hat_button(0, "UP"), hat_button(0, "RIGHT")}
    assert mapping.hat_directions_down(info, up_right, frozenset({0})) == {
        hat_button(0, "UP_RIGHT")
    }


def test_layers_per_control_and_the_estop_stays_in_the_base_map(store, tmp_path):
    import json

    from app.core.processing.profiles import load_profile

    document = json.loads((ROOT / "profiles" / "demo-stick.json").read_text(encoding="utf-8"))
    document["layers"] = [
        {"name": "shift", "button": "BTN_PINKIE", "buttons": {"BTN_TRIGGER": {"action": "rtl"}}}
    ]
    del document["buttons"]["BTN_PINKIE"]
    path = tmp_path / "layered.json"
    path.write_text(json.dumps(document), encoding="utf-8")
    profile = load_profile(path)
    controls = {c.name: c for c in mapping.controls_of("stick", DEMO_STICK, profile)}
    trigger, thumb = controls["BTN_TRIGGER"], controls["BTN_THUMB"]
    assert mapping.layer_names(profile) == ["base", "shift"]
    assert mapping.binding_of(profile, trigger, 1).text == "rtl"
    assert mapping.binding_of(profile, thumb, 1).text == "= base"
    pinkie = mapping.binding_of(profile, controls["BTN_PINKIE"])
    assert pinkie.text == "layer shift (held)" and pinkie.fixed == mapping.LAYER_FIXED
    # A layer binding changes that layer only; an e-stop in a layer is the parser's refusal.
    changed = mapping.with_binding(profile, thumb.code, 1, ButtonConfig("land"))
    assert changed.layers[0].buttons[thumb.code].action == "land"
    assert thumb.code not in changed.buttons
    assert mapping.change_words(profile, changed).changes == ("BTN_THUMB (shift) none → land",)
    estop = mapping.with_binding(profile, thumb.code, 1, ButtonConfig("estop"))
    assert mapping.validate(estop, "f.json") == [
        "f.json: layers[0].buttons.BTN_THUMB: an e-stop belongs in the base buttons (the same "
        "in every layer)"
    ]
