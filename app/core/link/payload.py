"""Stick payload encoding: a ControlFrame as MANUAL_CONTROL integers or RC_CHANNELS_OVERRIDE
PWM values (with the role -> channel map). Pure functions; NaN and out-of-range values never
reach the wire."""

from __future__ import annotations

from dataclasses import dataclass, field

from app.core.link.errors import LinkError
from app.core.types import CENTRED_ROLES, ROLES, ControlFrame

MANUAL_CONTROL = "manual-control"
RC_OVERRIDE = "rc-override"
PROTOCOLS = (MANUAL_CONTROL, RC_OVERRIDE)


@dataclass(frozen=True, slots=True)
class RcChannelMap:
    """RC_CHANNELS_OVERRIDE layout: role -> channel (1..18), and the roles sent reversed.

    Default is ArduPilot's AETR with pitch reversed: stick forward (pitch > 0) = lower PWM, as a
    transmitter does it. Centred roles map [-1, 1] to 1000..2000 µs, one-sided [0, 1] likewise."""

    channels: dict[str, int] = field(
        default_factory=lambda: {"roll": 1, "pitch": 2, "throttle": 3, "yaw": 4}
    )
    reversed_roles: frozenset[str] = frozenset({"pitch"})

    def __post_init__(self) -> None:
        seen: dict[int, str] = {}
        for role, channel in self.channels.items():
            if role not in ROLES:
                raise LinkError(f"rc map: role {role!r} unknown: use one of {', '.join(ROLES)}")
            if not isinstance(channel, int) or not 1 <= channel <= 18:
                raise LinkError(f"rc map: {role} -> {channel!r}: channel must be 1..18")
            if channel in seen:
                raise LinkError(
                    f"rc map: channel {channel} given to both {seen[channel]} and {role}"
                )
            seen[channel] = role
        for role in self.reversed_roles:
            if role not in ROLES:
                raise LinkError(f"rc map: reversed role {role!r} unknown")

    @classmethod
    def from_dict(cls, channels: dict[str, int]) -> RcChannelMap:
        """A plain role -> channel dict (profiles, CLI); pitch stays reversed."""
        return cls(channels=dict(channels))


def _axis(value: float, lo: float, hi: float) -> float:
    if value != value:  # NaN: never on the wire
        return 0.0
    return lo if value < lo else hi if value > hi else value


def manual_control_payload(frame: ControlFrame) -> dict[str, int]:
    """x = pitch·1000, y = roll·1000, z = throttle·1000 (0..1000, never negative), r = yaw·1000."""
    payload = {
        "x": round(_axis(frame.pitch, -1.0, 1.0) * 1000),
        "y": round(_axis(frame.roll, -1.0, 1.0) * 1000),
        "z": round(_axis(frame.throttle, 0.0, 1.0) * 1000),
        "r": round(_axis(frame.yaw, -1.0, 1.0) * 1000),
        "buttons": frame.buttons & 0xFFFF,
    }
    if frame.buttons >> 16:
        payload["buttons2"] = (frame.buttons >> 16) & 0xFFFF
    return payload


def rc_override_payload(frame: ControlFrame, rc_map: RcChannelMap) -> dict[str, int]:
    """PWM µs per channel "ch1".."ch8" (+ mapped channels above 8); unused ch1..8 = 0 (release)."""
    payload = {f"ch{n}": 0 for n in range(1, 9)}
    for role, channel in rc_map.channels.items():
        value = getattr(frame, role)
        if role in CENTRED_ROLES:
            v = _axis(value, -1.0, 1.0)
            if role in rc_map.reversed_roles:
                v = -v
            pwm = 1500 + 500 * v
        else:
            v = _axis(value, 0.0, 1.0)
            if role in rc_map.reversed_roles:
                v = 1.0 - v
            pwm = 1000 + 1000 * v
        payload[f"ch{channel}"] = round(pwm)
    return payload
