"""Event code names (linux/input-event-codes.h): profiles name axes and buttons this way.

`axis_name`/`axis_code` and `button_name`/`button_code` convert both ways; codes without a kernel
name are written as hex ('0x29'). Pure data: no I/O.
"""

from __future__ import annotations

import re

ABS_NAMES: dict[int, str] = {
    0x00: "ABS_X",
    0x01: "ABS_Y",
    0x02: "ABS_Z",
    0x03: "ABS_RX",
    0x04: "ABS_RY",
    0x05: "ABS_RZ",
    0x06: "ABS_THROTTLE",
    0x07: "ABS_RUDDER",
    0x08: "ABS_WHEEL",
    0x09: "ABS_GAS",
    0x0A: "ABS_BRAKE",
    0x10: "ABS_HAT0X",
    0x11: "ABS_HAT0Y",
    0x12: "ABS_HAT1X",
    0x13: "ABS_HAT1Y",
    0x14: "ABS_HAT2X",
    0x15: "ABS_HAT2Y",
    0x16: "ABS_HAT3X",
    0x17: "ABS_HAT3Y",
    0x18: "ABS_PRESSURE",
    0x19: "ABS_DISTANCE",
    0x1A: "ABS_TILT_X",
    0x1B: "ABS_TILT_Y",
    0x1C: "ABS_TOOL_WIDTH",
    0x20: "ABS_VOLUME",
    0x21: "ABS_PROFILE",
    0x28: "ABS_MISC",
}
ABS_CODES: dict[str, int] = {name: code for code, name in ABS_NAMES.items()}
HAT_CODES = frozenset(range(0x10, 0x18))

_JOYSTICK_BUTTONS = (
    "BTN_TRIGGER",
    "BTN_THUMB",
    "BTN_THUMB2",
    "BTN_TOP",
    "BTN_TOP2",
    "BTN_PINKIE",
    "BTN_BASE",
    "BTN_BASE2",
    "BTN_BASE3",
    "BTN_BASE4",
    "BTN_BASE5",
    "BTN_BASE6",
)
_GAMEPAD_BUTTONS = (
    "BTN_SOUTH",
    "BTN_EAST",
    "BTN_C",
    "BTN_NORTH",
    "BTN_WEST",
    "BTN_Z",
    "BTN_TL",
    "BTN_TR",
    "BTN_TL2",
    "BTN_TR2",
    "BTN_SELECT",
    "BTN_START",
    "BTN_MODE",
    "BTN_THUMBL",
    "BTN_THUMBR",
)
BUTTON_NAMES: dict[int, str] = {0x100 + i: f"BTN_{i}" for i in range(10)}
BUTTON_NAMES.update({0x120 + i: name for i, name in enumerate(_JOYSTICK_BUTTONS)})
BUTTON_NAMES[0x12F] = "BTN_DEAD"
BUTTON_NAMES.update({0x130 + i: name for i, name in enumerate(_GAMEPAD_BUTTONS)})
BUTTON_NAMES.update({0x2C0 + i: f"BTN_TRIGGER_HAPPY{i + 1}" for i in range(40)})
BUTTON_CODES: dict[str, int] = {name: code for code, name in BUTTON_NAMES.items()}
# Aliases the kernel header also defines.
BUTTON_CODES.update({"BTN_JOYSTICK": 0x120, "BTN_GAMEPAD": 0x130, "BTN_A": 0x130, "BTN_B": 0x131})
BUTTON_CODES.update({"BTN_X": 0x133, "BTN_Y": 0x134})

# Hat directions as buttons (issue 22): not kernel codes, but codes of our own above the kernel's
# KEY_MAX (0x2ff), so they live in the same tables as real buttons. HATn_UP is ABS_HATnY at its
# negative end (the kernel's "up"), HATn_LEFT ABS_HATnX at its negative end.
HAT_DIRECTIONS = (
    "UP",
    "DOWN",
    "LEFT",
    "RIGHT",
    "UP_LEFT",
    "UP_RIGHT",
    "DOWN_LEFT",
    "DOWN_RIGHT",
)
HAT_BUTTON_BASE = 0x1000
HAT_BUTTON_NAMES: dict[int, str] = {
    HAT_BUTTON_BASE + hat * 8 + i: f"HAT{hat}_{d}"
    for hat in range(4)
    for i, d in enumerate(HAT_DIRECTIONS)
}
HAT_BUTTON_CODES: dict[str, int] = {name: code for code, name in HAT_BUTTON_NAMES.items()}


def hat_button(hat: int, direction: str) -> int:
    """The code of hat `hat`'s direction ('UP', 'DOWN_LEFT', ...)."""
    return HAT_BUTTON_BASE + hat * 8 + HAT_DIRECTIONS.index(direction)


def is_hat_button(code: int) -> bool:
    return HAT_BUTTON_BASE <= code < HAT_BUTTON_BASE + 32


def is_diagonal(code: int) -> bool:
    return is_hat_button(code) and (code - HAT_BUTTON_BASE) % 8 >= 4


_HEX_CODE = re.compile(r"^0x[0-9a-fA-F]{1,4}$")


def axis_name(code: int) -> str:
    """'ABS_X' for 0, '0x29' for codes without a kernel name."""
    return ABS_NAMES.get(code, f"0x{code:02x}")


def axis_code(name: str) -> int | None:
    """0 for 'ABS_X', 41 for '0x29'; None when the text names no absolute axis."""
    if name in ABS_CODES:
        return ABS_CODES[name]
    if _HEX_CODE.match(name):
        code = int(name, 16)
        return code if code <= 0x3F else None
    return None


def button_name(code: int) -> str:
    """'BTN_TRIGGER', 'HAT0_UP' for a hat direction, '0x12c' for codes without a name."""
    return BUTTON_NAMES.get(code) or HAT_BUTTON_NAMES.get(code) or f"0x{code:03x}"


def button_code(name: str) -> int | None:
    """A kernel button name, a hat direction ('HAT1_DOWN_LEFT') or a hex key code."""
    if name in BUTTON_CODES:
        return BUTTON_CODES[name]
    if name in HAT_BUTTON_CODES:
        return HAT_BUTTON_CODES[name]
    if _HEX_CODE.match(name):
        code = int(name, 16)
        return code if 0x100 <= code <= 0x2FF else None
    return None
