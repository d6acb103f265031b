"""Stick payload encoding: a ControlFrame as MANUAL_CONTROL integers or RC_CHANNELS_OVERRIDE
PWM values (with the role -> channel map). Pure functions; NaN and out-of-range values never
reach the wire."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.core.link.errors import LinkError
from app.core.types import AUX_ROLES, AXIS_ROLES, CENTRED_ROLES, EXTRA_ROLES, ControlFrame

MANUAL_CONTROL = "manual-control"
RC_OVERRIDE = "rc-override"
PROTOCOLS = (MANUAL_CONTROL, RC_OVERRIDE)
RC_RELEASE_HIGH = 65534  # RC_CHANNELS_OVERRIDE ch9-18: back to the RC radio


@dataclass(frozen=True, slots=True)
class RcChannelMap:
    """RC_CHANNELS_OVERRIDE layout: role -> channel (1..18), and the roles sent reversed. Extra
    roles (aux1..aux6, gimbal_pitch / gimbal_yaw) come from the profiles' `rc_channels`
    (`with_extra`); an extra role nothing gives at the moment releases its channel (0 on
    ch1-8, RC_RELEASE_HIGH on ch9-18).

    Default is ArduPilot's AETR with pitch reversed: stick forward (pitch > 0) = lower PWM, as a
    transmitter does it. Centred roles map [-1, 1] to 1000..2000 µs, one-sided [0, 1] likewise."""

    channels: dict[str, int] = field(
        default_factory=lambda: {"roll": 1, "pitch": 2, "throttle": 3, "yaw": 4}
    )
    reversed_roles: frozenset[str] = frozenset({"pitch"})

    def __post_init__(self) -> None:
        seen: dict[int, str] = {}
        for role, channel in self.channels.items():
            if role not in AXIS_ROLES:
                raise LinkError(
                    f"rc map: role {role!r} unknown: use one of {', '.join(AXIS_ROLES)}"
                )
            if not isinstance(channel, int) or not 1 <= channel <= 18:
                raise LinkError(f"rc map: {role} -> {channel!r}: channel must be 1..18")
            if channel in seen:
                raise LinkError(
                    f"rc map: channel {channel} given to both {seen[channel]} and {role}"
                )
            seen[channel] = role
        for role in self.reversed_roles:
            if role not in AXIS_ROLES:
                raise LinkError(f"rc map: reversed role {role!r} unknown")

    @classmethod
    def from_dict(cls, channels: dict[str, int]) -> RcChannelMap:
        """A plain role -> channel dict (profiles, CLI); pitch stays reversed."""
        return cls(channels=dict(channels))

    def with_extra(self, extra: dict[str, int]) -> RcChannelMap:
        """This map plus extra roles' channels (a profile's rc_channels): LinkError when one
        takes a channel the map already uses."""
        base = {role: ch for role, ch in self.channels.items() if role not in EXTRA_ROLES}
        return RcChannelMap(channels={**base, **extra}, reversed_roles=self.reversed_roles)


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
    aux = frame.aux
    if aux:
        # MANUAL_CONTROL's extension: enabled_extensions bit 2 + i says aux(i+1) is valid.
        enabled = 0
        for i, role in enumerate(AUX_ROLES):
            value = aux.get(role)
            if value is not None:
                payload[role] = round(_axis(value, -1.0, 1.0) * 1000)
                enabled |= 1 << (2 + i)
        if enabled:
            payload["enabled_extensions"] = enabled
    return payload


def encode_manual_control(mav: Any, target_system: int, p: dict[str, int]) -> Any:
    """The MANUAL_CONTROL message for a `manual_control_payload` dict (extension fields zero
    when absent; MAVLink 2 trims them off the wire then)."""
    return mav.manual_control_encode(
        target_system,
        p["x"],
        p["y"],
        p["z"],
        p["r"],
        p["buttons"],
        p.get("buttons2", 0),
        p.get("enabled_extensions", 0),
        0,
        0,
        *(p.get(role, 0) for role in AUX_ROLES),
    )


def rc_override_payload(frame: ControlFrame, rc_map: RcChannelMap) -> dict[str, int]:
    """PWM µs per channel "ch1".."ch8" (+ mapped channels above 8); unused ch1..8 = 0 (release)."""
    payload = {f"ch{n}": 0 for n in range(1, 9)}
    for role, channel in rc_map.channels.items():
        if role in EXTRA_ROLES:
            extra = frame.aux.get(role)
            if extra is None:
                # Nothing gives it now: release the channel (MAVLink: 0 on ch1-8, UINT16_MAX-1
                # on ch9-18, where 0 means "ignore").
                payload[f"ch{channel}"] = 0 if channel <= 8 else RC_RELEASE_HIGH
                continue
            value = extra
        else:
            value = getattr(frame, role)
        if role in CENTRED_ROLES or role in EXTRA_ROLES:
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
