"""Discovery and classification from capabilities (devices.json facts), with fake device nodes."""

from __future__ import annotations

import errno

import pytest
from evdev_fakes import FakeInputDevice, fake_pedals, fake_stick

from app.core.input import devices
from app.core.input.devices import classify
from app.core.types import DeviceKind

X, Y, Z, RX, RY, RZ, THR, RUD, HX, HY = 0, 1, 2, 3, 4, 5, 6, 7, 0x10, 0x11
JOY12 = list(range(0x120, 0x12C))


@pytest.mark.parametrize(
    ("axes", "buttons", "kind"),
    [
        ([X, Y, Z], [], DeviceKind.PEDALS),  # Thrustmaster TFRP: 3 axes, no buttons
        ([X, Y, RZ], [], DeviceKind.PEDALS),  # 3-axis pedals without buttons (Saitek-like)
        ([RUD], [], DeviceKind.PEDALS),  # rudder only
        ([RUD], [0x120], DeviceKind.PEDALS),  # rudder only, even with a button
        ([X, Y, RUD], [], DeviceKind.PEDALS),  # demo pedals: toe brakes + rudder
        ([X, Y, RZ, THR, HX, HY], JOY12, DeviceKind.STICK),  # Logitech Extreme 3D Pro
        ([X, Y, Z, RZ, HX, HY], JOY12[:6], DeviceKind.STICK),  # Saitek ST290 (throttle = Z)
        ([THR], [0x120, 0x121], DeviceKind.THROTTLE),  # demo throttle
        ([Z, RX], JOY12, DeviceKind.THROTTLE),  # throttle quadrant on ABS_Z
        ([X, Y, RX, RY, HX, HY], list(range(0x130, 0x13E)), DeviceKind.GAMEPAD),
        ([], [], DeviceKind.OTHER),
        ([HX, HY], [], DeviceKind.OTHER),
    ],
)
def test_classify(axes, buttons, kind):
    assert classify(axes, buttons) is kind


def _dir_with_nodes(tmp_path, names):
    d = tmp_path / "input"
    d.mkdir()
    for n in names:
        (d / n).write_bytes(b"")
    return d


def test_discover_describes_control_devices_and_skips_others(tmp_path):
    d = _dir_with_nodes(tmp_path, ["event10", "event2", "event3", "mouse0", "js0"])
    fakes = {
        f"{d}/event2": fake_stick(path=f"{d}/event2"),
        f"{d}/event10": fake_pedals(path=f"{d}/event10"),
        # a keyboard: keys but no axes, no joystick buttons
        f"{d}/event3": FakeInputDevice("AT keyboard", 1, 1, {}, keys=[30, 31], path=f"{d}/event3"),
    }
    found = devices.discover_devices(d, opener=fakes.__getitem__)
    assert [i.path for i in found.devices] == [f"{d}/event2", f"{d}/event10"]  # numeric order
    stick, pedals = found.devices
    assert stick.kind is DeviceKind.STICK and stick.identity.usb_id == "046d:c215"
    assert stick.axes[6].name == "ABS_THROTTLE" and stick.axes[6].max == 255
    assert len(stick.buttons) == 12
    assert pedals.kind is DeviceKind.PEDALS
    assert found.nodes_seen == 3
    assert all(f.closed for f in fakes.values())  # discovery closes what it opened
    assert found.explanation() == ""


def test_touchpad_and_accelerometer_are_not_control_devices(tmp_path):
    d = _dir_with_nodes(tmp_path, ["event0", "event1"])
    fakes = {
        f"{d}/event0": FakeInputDevice("Touchpad", 2, 7, {0: (0, 4000, 0, 0, 0)}, props=[0]),
        f"{d}/event1": FakeInputDevice("Accel", 2, 8, {0: (0, 10, 0, 0, 0)}, props=[6]),
    }
    found = devices.discover_devices(d, opener=fakes.__getitem__)
    assert found.devices == []
    assert "No joystick, throttle or pedals" in found.explanation()


def test_permission_denied_names_eacces_and_the_udev_fix(tmp_path):
    d = _dir_with_nodes(tmp_path, ["event0"])

    def deny(path):
        raise PermissionError(errno.EACCES, "Permission denied", path)

    found = devices.discover_devices(d, opener=deny)
    assert [p.errno for p in found.permission_denied] == [errno.EACCES]
    text = found.explanation()
    assert "EACCES" in text and "70-motion-cockpit.rules" in text and "input" in text


def test_missing_input_dir_is_explained(tmp_path):
    found = devices.discover_devices(tmp_path / "nope")
    assert found.dir_missing
    assert "does not exist" in found.explanation()


def test_resolve_device_by_usb_id_or_name(tmp_path):
    d = _dir_with_nodes(tmp_path, ["event0", "event1"])

    def opener(path):
        return fake_stick(path=path) if path.endswith("0") else fake_pedals(path=path)

    assert devices.resolve_device("044f:b679", d, opener=opener) == f"{d}/event1"
    assert devices.resolve_device("extreme 3d", d, opener=opener) == f"{d}/event0"
    with pytest.raises(LookupError, match="no device matches"):
        devices.resolve_device("x52", d, opener=opener)


def test_abs_names_round_trip_and_unknown_codes():
    assert devices.abs_name(0x07) == "ABS_RUDDER"
    assert devices.abs_name(0x29) == "0x29"
    assert devices.abs_code("ABS_THROTTLE") == 6
    assert devices.abs_code("0x29") == 0x29
