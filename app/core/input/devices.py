"""Input device discovery: find evdev joysticks, throttles and pedals and describe them.

Builds `DeviceInfo` (identity, absinfo per axis, buttons, kind) from a python-evdev
`InputDevice`, classifies devices from their capabilities alone (udev's joystick tag is unreliable
for pedals without buttons), and reports plainly why nothing was found (no `/dev/input`, no
permission). Never imports Qt; never grabs or writes to a device.
"""

from __future__ import annotations

import errno
import logging
import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core.processing import profiles as profile_format
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind

log = logging.getLogger(__name__)

DEFAULT_INPUT_DIR = "/dev/input"

# Codes from linux/input-event-codes.h.
ABS_X, ABS_Y, ABS_Z, ABS_RX, ABS_RY, ABS_RZ = 0x00, 0x01, 0x02, 0x03, 0x04, 0x05
ABS_THROTTLE, ABS_RUDDER, ABS_WHEEL, ABS_GAS, ABS_BRAKE = 0x06, 0x07, 0x08, 0x09, 0x0A
ABS_HAT0X, ABS_HAT3Y = 0x10, 0x17
ABS_MT_FIRST = 0x2F  # ABS_MT_SLOT: multi-touch from here on (touch screens, not controls)
BTN_JOYSTICK_FIRST, BTN_JOYSTICK_LAST = 0x120, 0x12F
BTN_GAMEPAD_FIRST, BTN_GAMEPAD_LAST = 0x130, 0x13E
BTN_DIGI_FIRST, BTN_DIGI_LAST = 0x140, 0x14F  # pens, fingers: tablets and touchpads
BTN_TRIGGER_HAPPY_FIRST, BTN_TRIGGER_HAPPY_LAST = 0x2C0, 0x2E7
INPUT_PROP_POINTER, INPUT_PROP_DIRECT, INPUT_PROP_ACCELEROMETER = 0, 1, 6
EV_KEY, EV_ABS = 0x01, 0x03

UDEV_FIX = (
    "install the udev rule: sudo cp packaging/udev/70-motion-cockpit.rules /etc/udev/rules.d/ "
    "&& sudo udevadm control --reload && sudo udevadm trigger, then replug the device "
    "(or add yourself to the 'input' group: sudo usermod -aG input $USER, and log in again)"
)


# One naming of codes for the whole app: the profile format's (stable, documented), so the
# `devices` table, recordings and profiles all call an axis or button the same.
def abs_name(code: int) -> str:
    """'ABS_X' for 0, '0x29' for codes the kernel header names no axis for."""
    return profile_format.axis_name(code)


def button_name(code: int) -> str:
    """'BTN_TRIGGER' for 0x120, '0x12c' for unnamed codes."""
    return profile_format.button_name(code)


def abs_code(name: str) -> int:
    """Inverse of `abs_name`: 'ABS_RUDDER' -> 7, '0x29' -> 41. Raises ValueError if unknown."""
    code = profile_format.axis_code(name)
    if code is None:
        raise ValueError(f"unknown axis name {name!r} (expected ABS_* or a hex code like 0x29)")
    return code


def is_joystick_button(code: int) -> bool:
    return (
        BTN_JOYSTICK_FIRST <= code <= BTN_GAMEPAD_LAST
        or BTN_TRIGGER_HAPPY_FIRST <= code <= BTN_TRIGGER_HAPPY_LAST
    )


def _main_axes(axes: Iterable[int]) -> set[int]:
    """Axes that carry a control, i.e. not hats."""
    return {a for a in axes if not ABS_HAT0X <= a <= ABS_HAT3Y}


def classify(axes: Iterable[int], buttons: Iterable[int]) -> DeviceKind:
    """Kind of a device from its absolute axes and joystick buttons alone.

    Pedals: ABS_RUDDER only, or no buttons and ABS_RUDDER or exactly three axes (udev often
    misses these). Gamepad: buttons from BTN_GAMEPAD (0x130) and none in the joystick block.
    Throttle: ABS_THROTTLE / ABS_Z without a full X/Y stick. Stick: X and Y."""
    main = _main_axes(axes)
    joy_buttons = [b for b in buttons if is_joystick_button(b)]
    has_joystick_block = any(BTN_JOYSTICK_FIRST <= b <= BTN_JOYSTICK_LAST for b in joy_buttons)
    has_gamepad_block = any(BTN_GAMEPAD_FIRST <= b <= BTN_GAMEPAD_LAST for b in joy_buttons)
    if not main and not joy_buttons:
        return DeviceKind.OTHER
    if main == {ABS_RUDDER}:
        return DeviceKind.PEDALS
    if not joy_buttons and main and (ABS_RUDDER in main or len(main) == 3):
        return DeviceKind.PEDALS
    if has_gamepad_block and not has_joystick_block:
        return DeviceKind.GAMEPAD
    has_stick = ABS_X in main and ABS_Y in main
    if (ABS_THROTTLE in main or ABS_Z in main) and not has_stick:
        return DeviceKind.THROTTLE
    if has_stick:
        return DeviceKind.STICK
    return DeviceKind.OTHER


def build_info(
    path: str,
    identity: DeviceIdentity,
    axes: dict[int, AxisInfo],
    buttons: Iterable[int],
) -> DeviceInfo:
    """DeviceInfo with its kind worked out from the capabilities."""
    button_tuple = tuple(sorted(set(buttons)))
    return DeviceInfo(
        path=path,
        identity=identity,
        axes=dict(sorted(axes.items())),
        buttons=button_tuple,
        kind=classify(axes.keys(), button_tuple),
    )


def device_info_from_evdev(device: Any, path: str | None = None) -> DeviceInfo:
    """DeviceInfo of a python-evdev `InputDevice` (or anything with the same attributes)."""
    caps = device.capabilities(absinfo=True)
    axes: dict[int, AxisInfo] = {}
    for entry in caps.get(EV_ABS, []):
        code, absinfo = entry
        axes[code] = AxisInfo(
            code=code,
            name=abs_name(code),
            min=int(absinfo.min),
            max=int(absinfo.max),
            fuzz=int(absinfo.fuzz),
            flat=int(absinfo.flat),
            resolution=int(absinfo.resolution),
            value=int(absinfo.value),
        )
    buttons = [c for c in caps.get(EV_KEY, []) if is_joystick_button(c)]
    info = device.info
    identity = DeviceIdentity(
        name=str(device.name),
        vendor=int(info.vendor),
        product=int(info.product),
        bustype=int(info.bustype),
        version=int(info.version),
        phys=str(device.phys or ""),
        uniq=str(device.uniq or ""),
    )
    return build_info(str(path or device.path), identity, axes, buttons)


def is_control_device(info: DeviceInfo, props: Iterable[int] = ()) -> bool:
    """True for devices a pilot flies with: absolute axes or joystick buttons, and not a touchpad,
    tablet, touch screen or accelerometer (those also have ABS_X / ABS_Y)."""
    props = set(props)
    if props & {INPUT_PROP_POINTER, INPUT_PROP_DIRECT, INPUT_PROP_ACCELEROMETER}:
        return False
    if any(code >= ABS_MT_FIRST for code in info.axes):
        return False
    if any(is_joystick_button(b) for b in info.buttons):
        return True
    return bool(_main_axes(info.axes))


@dataclass(frozen=True, slots=True)
class DiscoveryProblem:
    path: str
    errno: int
    message: str


@dataclass(slots=True)
class Discovery:
    """What a scan of the input directory found."""

    input_dir: str
    devices: list[DeviceInfo] = field(default_factory=list)
    problems: list[DiscoveryProblem] = field(default_factory=list)
    dir_missing: bool = False
    nodes_seen: int = 0

    @property
    def permission_denied(self) -> list[DiscoveryProblem]:
        return [p for p in self.problems if p.errno in (errno.EACCES, errno.EPERM)]

    def explanation(self) -> str:
        """One paragraph for the user when nothing (or not everything) could be opened."""
        if self.dir_missing:
            return (
                f"No input devices: {self.input_dir} does not exist on this machine (no evdev "
                "devices, or a container without /dev/input). Plug in a device, run on the "
                "host, or try a recording (--source evemu:FILE) or the demo (--source demo). "
                f"When devices appear but cannot be opened: {UDEV_FIX}."
            )
        denied = self.permission_denied
        if denied:
            paths = ", ".join(p.path for p in denied)
            return f"Permission denied (EACCES) opening {paths}. Fix: {UDEV_FIX}."
        if not self.devices:
            return (
                f"No joystick, throttle or pedals found in {self.input_dir} "
                f"({self.nodes_seen} event nodes looked at). Check the cable and `dmesg`; "
                "if the device is there but listed as a keyboard or accelerometer, "
                f"{UDEV_FIX}."
            )
        return ""


Opener = Callable[[str], Any]


def _open_input_device(path: str) -> Any:
    from evdev import InputDevice

    return InputDevice(path)


def event_nodes(input_dir: str | os.PathLike[str] = DEFAULT_INPUT_DIR) -> list[str]:
    """Sorted `event*` nodes in `input_dir` (event2 before event10). Raises FileNotFoundError."""
    names = [n for n in os.listdir(input_dir) if n.startswith("event") and n[5:].isdigit()]
    names.sort(key=lambda n: int(n[5:]))
    return [str(Path(input_dir) / n) for n in names]


def probe(path: str, opener: Opener | None = None) -> tuple[DeviceInfo | None, Any]:
    """Open `path`, describe it; returns (info, device) for control devices, else (None, None)
    after closing it. OSError (EACCES, ENODEV...) propagates to the caller."""
    device = (opener or _open_input_device)(path)
    try:
        info = device_info_from_evdev(device, path)
        try:
            props = device.input_props()
        except (OSError, AttributeError):
            props = []
    except (OSError, AttributeError, TypeError, ValueError):
        _close_quietly(device, path)
        raise
    if not is_control_device(info, props):
        _close_quietly(device, path)
        return None, None
    return info, device


def _close_quietly(device: Any, path: str) -> None:
    try:
        device.close()
    except OSError as exc:
        log.debug("closing %s: %s", path, exc)


def discover(
    input_dir: str | os.PathLike[str] = DEFAULT_INPUT_DIR,
    *,
    opener: Opener | None = None,
    keep_open: bool = False,
) -> tuple[Discovery, dict[str, Any]]:
    """Scan `input_dir` for control devices.

    Returns the Discovery and, when `keep_open`, the opened devices by path (caller closes them);
    otherwise every device is closed before returning and the dict is empty."""
    result = Discovery(input_dir=str(input_dir))
    opened: dict[str, Any] = {}
    try:
        nodes = event_nodes(input_dir)
    except FileNotFoundError:
        result.dir_missing = True
        return result, opened
    except PermissionError as exc:
        result.problems.append(DiscoveryProblem(str(input_dir), errno.EACCES, str(exc)))
        return result, opened
    result.nodes_seen = len(nodes)
    for path in nodes:
        try:
            info, device = probe(path, opener)
        except OSError as exc:
            code = exc.errno or 0
            result.problems.append(DiscoveryProblem(path, code, exc.strerror or str(exc)))
            continue
        except (AttributeError, TypeError, ValueError) as exc:
            result.problems.append(DiscoveryProblem(path, 0, f"unreadable description: {exc}"))
            continue
        if info is None:
            continue
        result.devices.append(info)
        if keep_open:
            opened[path] = device
        else:
            _close_quietly(device, path)
    return result, opened


def discover_devices(
    input_dir: str | os.PathLike[str] = DEFAULT_INPUT_DIR, *, opener: Opener | None = None
) -> Discovery:
    """Scan and close again: the description of every control device in `input_dir`."""
    return discover(input_dir, opener=opener)[0]


def resolve_device(
    spec: str,
    input_dir: str | os.PathLike[str] = DEFAULT_INPUT_DIR,
    *,
    opener: Opener | None = None,
) -> str:
    """Path of the device meant by `spec`: a path, a usb id '044f:b679', or part of a name.

    Raises LookupError naming the candidates when nothing or several devices match."""
    if os.sep in spec and os.path.exists(spec):
        return spec
    found = discover_devices(input_dir, opener=opener)
    wanted = spec.lower()
    by_id = [d for d in found.devices if d.identity.usb_id == wanted]
    matches = by_id or [d for d in found.devices if wanted in d.identity.name.lower()]
    if len(matches) == 1:
        return matches[0].path
    listing = ", ".join(f"{d.path} ({d.identity.usb_id} {d.identity.name})" for d in found.devices)
    if not matches:
        why = found.explanation() or f"known devices: {listing}"
        raise LookupError(f"no device matches {spec!r}. {why}")
    raise LookupError(f"{spec!r} matches several devices, give the path: {listing}")
