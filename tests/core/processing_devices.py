"""Device descriptions and batch builders shared by the processing-layer tests.

The demo devices are the identities the demo source uses (see profiles/demo-*.json); the others
copy facts from shared/devices/devices.json.
"""

from pathlib import Path

from app.core.processing.profiles import load_profile
from app.core.types import (
    EV_ABS,
    EV_KEY,
    AxisInfo,
    DeviceIdentity,
    DeviceInfo,
    DeviceKind,
    InputBatch,
    InputEvent,
)

SHIPPED = Path(__file__).resolve().parents[2] / "profiles"
X, Y, Z, RX, RY, RZ, THR, RUD = range(8)
BTN_TRIGGER, BTN_THUMB, BTN_BASE, BTN_BASE2 = 0x120, 0x121, 0x126, 0x127

DEMO_STICK = DeviceInfo(
    "demo:stick",
    DeviceIdentity("Motion Cockpit Demo Stick", 0x1209, 0x0001, 0x06, 1),
    {
        X: AxisInfo(X, "ABS_X", 0, 1023, 3, 63, 0, 530),
        Y: AxisInfo(Y, "ABS_Y", 0, 1023, 3, 63, 0, 498),
        RZ: AxisInfo(RZ, "ABS_RZ", 0, 1023, 3, 63, 0, 512),
    },
    tuple(range(0x120, 0x128)),
    DeviceKind.STICK,
)
DEMO_THROTTLE = DeviceInfo(
    "demo:throttle",
    DeviceIdentity("Motion Cockpit Demo Throttle", 0x1209, 0x0002, 0x06, 1),
    {THR: AxisInfo(THR, "ABS_THROTTLE", 0, 255, 0, 15, 0, 0)},
    (BTN_TRIGGER, BTN_THUMB),
    DeviceKind.THROTTLE,
)
DEMO_PEDALS = DeviceInfo(
    "demo:pedals",
    DeviceIdentity("Motion Cockpit Demo Pedals", 0x1209, 0x0003, 0x06, 1),
    {
        RUD: AxisInfo(RUD, "ABS_RUDDER", 0, 1023, 3, 63, 0, 509),
        X: AxisInfo(X, "ABS_X", 0, 1023, 3, 63, 0, 0),
        Y: AxisInfo(Y, "ABS_Y", 0, 1023, 3, 63, 0, 0),
    },
    (),
    DeviceKind.PEDALS,
)
TFRP = DeviceInfo(
    "/dev/input/event7",
    DeviceIdentity("Thrustmaster T-Rudder", 0x044F, 0xB679, 3, 0x110),
    {c: AxisInfo(c, n, 0, 1023, 3, 63) for c, n in ((X, "ABS_X"), (Y, "ABS_Y"), (Z, "ABS_Z"))},
    (),
)
EXTREME_3D = DeviceInfo(
    "/dev/input/event5",
    DeviceIdentity("Logitech Logitech Extreme 3D Pro", 0x046D, 0xC215, 3, 0x0110),
    {
        X: AxisInfo(X, "ABS_X", 0, 1023, value=512),
        Y: AxisInfo(Y, "ABS_Y", 0, 1023, value=512),
        RZ: AxisInfo(RZ, "ABS_RZ", 0, 255, value=128),
        THR: AxisInfo(THR, "ABS_THROTTLE", 0, 255, value=255),
    },
    tuple(range(0x120, 0x12C)),
    DeviceKind.STICK,
)


def shipped(name: str):
    return load_profile(SHIPPED / name)


def batch(device_id: str, t_ns: int, *events: tuple[int, int, int]) -> InputBatch:
    """events: (type, code, value), all read at t_ns."""
    return InputBatch(device_id, [InputEvent(t, c, v, t_ns) for t, c, v in events], t_ns)


def abs_(code: int, value: int) -> tuple[int, int, int]:
    return (EV_ABS, code, value)


def key(code: int, value: int) -> tuple[int, int, int]:
    return (EV_KEY, code, value)
