"""Mixer: who owns which control when stick, throttle and pedals fly together."""

from app.core.processing.mixer import (
    MixerDevice,
    button_bits,
    device_kind,
    resolve_roles,
    toe_brake_yaw,
)
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind

X, Y, Z, RZ, THR, RUD = 0, 1, 2, 5, 6, 7

STICK = MixerDevice("stick", "stick", {"roll": X, "pitch": Y, "yaw": RZ, "throttle": THR}, order=1)
THROTTLE = MixerDevice("thr", "throttle", {"throttle": Z}, order=2)
PEDALS = MixerDevice(
    "pedals", "pedals", {"yaw": RUD, "toe_brake_left": X, "toe_brake_right": Y}, order=3
)
BRAKES_ONLY = MixerDevice("tfrp", "pedals", {"toe_brake_left": X, "toe_brake_right": Y}, order=3)


def test_stick_throttle_pedals_each_own_their_controls():
    roles = resolve_roles([STICK, THROTTLE, PEDALS])
    assert roles.sources["roll"] == ("stick", X)
    assert roles.sources["pitch"] == ("stick", Y)
    assert roles.sources["throttle"] == ("thr", Z)  # the quadrant beats the stick's lever
    assert roles.sources["yaw"] == ("pedals", RUD)  # pedals beat the stick's twist
    assert roles.sources["toe_brake_left"] == ("pedals", X)
    assert roles.yaw_from_toe_brakes is None
    assert roles.buttons_device == "stick"


def test_stick_alone_keeps_twist_and_lever():
    roles = resolve_roles([STICK])
    assert roles.sources["yaw"] == ("stick", RZ)
    assert roles.sources["throttle"] == ("stick", THR)


def test_pedals_without_rudder_give_yaw_from_toe_brakes():
    roles = resolve_roles([STICK, BRAKES_ONLY])
    assert roles.yaw_from_toe_brakes == "tfrp"
    assert "yaw" not in roles.sources  # not a single axis
    assert roles.owner("yaw") == "tfrp"
    assert roles.sources["toe_brake_right"] == ("tfrp", Y)


def test_profile_can_ask_for_toe_brake_yaw_even_with_a_rudder():
    pedals = MixerDevice("pedals", "pedals", PEDALS.roles, yaw_source="toe_brakes", order=3)
    roles = resolve_roles([STICK, pedals])
    assert roles.yaw_from_toe_brakes == "pedals"
    rudder_only = MixerDevice("tfrp", "pedals", BRAKES_ONLY.roles, yaw_source="rudder", order=3)
    roles = resolve_roles([STICK, rudder_only])
    assert roles.yaw_from_toe_brakes is None
    assert roles.sources["yaw"] == ("stick", RZ)  # these pedals give no yaw at all


def test_preferred_owner_overrides_the_rules():
    roles = resolve_roles([STICK, PEDALS], preferred={"yaw": "stick"})
    assert roles.sources["yaw"] == ("stick", RZ)
    # A preference for a device that cannot give the role is ignored.
    roles = resolve_roles([STICK, PEDALS], preferred={"roll": "pedals"})
    assert roles.sources["roll"] == ("stick", X)


def test_ties_go_to_the_device_attached_first():
    second = MixerDevice("stick2", "stick", {"roll": X, "pitch": Y}, order=5)
    assert resolve_roles([second, STICK]).sources["roll"] == ("stick", X)


def test_no_devices_no_roles():
    roles = resolve_roles([])
    assert roles.sources == {} and roles.buttons_device is None


def test_device_kind_prefers_profile_then_input_layer_then_roles():
    info = DeviceInfo("x", DeviceIdentity("x", 1, 2), {X: AxisInfo(X, "ABS_X", 0, 1)})
    assert device_kind(info, {"roll": X}, "pedals") == "pedals"
    assert device_kind(info, {"roll": X}, None) == "stick"
    assert device_kind(info, {"yaw": X}, None) == "pedals"
    assert device_kind(info, {"throttle": X}, None) == "throttle"
    typed = DeviceInfo("x", info.identity, info.axes, kind=DeviceKind.THROTTLE)
    assert device_kind(typed, {"roll": X}, None) == "throttle"


def test_toe_brake_yaw_is_right_minus_left():
    assert toe_brake_yaw(0.0, 1.0) == 1.0
    assert toe_brake_yaw(1.0, 0.0) == -1.0
    assert toe_brake_yaw(0.5, 0.5) == 0.0


def test_button_bits_ascending_code_order_first_16():
    codes = [0x2C0 + i for i in range(10)] + [0x120 + i for i in range(16)]
    bits = button_bits(codes)
    assert bits[0x120] == 1 and bits[0x121] == 2 and bits[0x12F] == 1 << 15
    assert 0x2C0 not in bits  # the 17th button and later do not fit MANUAL_CONTROL's mask
