"""Generic profiles: a starting profile for a device no profile matches, from its capabilities.

Roles come from which axes the device has (pedal-like, throttle-like or a stick); no buttons are
mapped and no calibration is invented (the absinfo range is used until the wizard measures it).
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping
from typing import Any

from app.core.processing.profiles.codes import HAT_CODES
from app.core.processing.profiles.format import (
    DEFAULT_DEAD_ZONE_CENTRED,
    DEFAULT_DEAD_ZONE_ONE_SIDED,
    AxisConfig,
    MatchRule,
    Profile,
)
from app.core.types import ONE_SIDED_ROLES, ROLE_UNUSED, DeviceInfo, DeviceKind


def _first_present(codes: Iterable[int], available: Mapping[int, Any]) -> int | None:
    return next((c for c in codes if c in available), None)


ABS_X, ABS_Y, ABS_Z, ABS_RX, ABS_RY, ABS_RZ, ABS_THROTTLE, ABS_RUDDER = range(8)
ABS_GAS, ABS_BRAKE = 0x09, 0x0A


def _looks_like_pedals(info: DeviceInfo) -> bool:
    if info.kind is DeviceKind.PEDALS:
        return True
    if info.kind is not DeviceKind.OTHER or info.buttons:
        return False
    main = {c for c in info.axes if c not in HAT_CODES}
    has_rudder = bool(main & {ABS_RUDDER, ABS_RZ, ABS_Z})
    return has_rudder and {ABS_X, ABS_Y} <= main and len(main) <= 4


def _looks_like_throttle(info: DeviceInfo) -> bool:
    if info.kind is DeviceKind.THROTTLE:
        return True
    return (
        info.kind is DeviceKind.OTHER
        and not ({ABS_X, ABS_Y} <= set(info.axes))
        and bool({ABS_THROTTLE, ABS_Z, ABS_GAS} & set(info.axes))
    )


def generic_profile(info: DeviceInfo) -> Profile:
    """A starting profile for a device no profile matches, derived from its capabilities.

    Pedal-like (kind pedals, or no buttons with X + Y + a rudder-like axis): ABS_RUDDER, else
    ABS_RZ, else ABS_Z → yaw; ABS_X → left toe brake, ABS_Y → right toe brake.
    Throttle-like (kind throttle, or no X/Y pair): ABS_THROTTLE, else ABS_Z, else ABS_GAS →
    throttle. Otherwise a stick: ABS_X → roll, ABS_Y → pitch inverted (pulling back is positive
    raw, pushing forward is positive pitch), ABS_RZ else ABS_RUDDER → yaw, ABS_THROTTLE else
    ABS_Z → throttle. Hats and everything else stay unused; no buttons are mapped; no
    calibration (the absinfo range is used until the wizard measures the device)."""
    roles: dict[int, tuple[str, bool]] = {}
    axes = info.axes
    if _looks_like_pedals(info):
        kind = DeviceKind.PEDALS.value
        rudder = _first_present((ABS_RUDDER, ABS_RZ, ABS_Z), axes)
        if rudder is not None:
            roles[rudder] = ("yaw", False)
        left = _first_present((ABS_X, ABS_BRAKE), axes)
        right = _first_present((ABS_Y, ABS_GAS), axes)
        if left is not None and right is not None and left != right:
            roles[left] = ("toe_brake_left", False)
            roles[right] = ("toe_brake_right", False)
    elif _looks_like_throttle(info):
        kind = DeviceKind.THROTTLE.value
        throttle = _first_present((ABS_THROTTLE, ABS_Z, ABS_GAS), axes)
        if throttle is not None:
            roles[throttle] = ("throttle", False)
    else:
        kind = (
            info.kind.value
            if info.kind in (DeviceKind.STICK, DeviceKind.GAMEPAD)
            else DeviceKind.STICK.value
        )
        if ABS_X in axes:
            roles[ABS_X] = ("roll", False)
        if ABS_Y in axes:
            roles[ABS_Y] = ("pitch", True)
        yaw = _first_present((ABS_RZ, ABS_RUDDER), axes)
        if yaw is not None:
            roles[yaw] = ("yaw", False)
        throttle = _first_present((ABS_THROTTLE, ABS_Z), axes)
        if throttle is not None:
            roles[throttle] = ("throttle", False)
    configs: dict[int, AxisConfig] = {}
    for code in sorted(axes):
        role, invert = roles.get(code, (ROLE_UNUSED, False))
        dead_zone = (
            0.0
            if role == ROLE_UNUSED
            else DEFAULT_DEAD_ZONE_ONE_SIDED
            if role in ONE_SIDED_ROLES
            else DEFAULT_DEAD_ZONE_CENTRED
        )
        configs[code] = AxisConfig(role=role, dead_zone=dead_zone, invert=invert)
    return Profile(
        name=f"Generic: {info.identity.name}",
        match=MatchRule(usb=(info.identity.usb_id,), names=(_glob_escape(info.identity.name),)),
        axes=configs,
        notes=(
            "Derived from the device's capabilities because no profile matched it. Run the "
            "calibration wizard to confirm roles, directions and ranges."
        ),
        kind=kind,
    )


def _glob_escape(name: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", name)
