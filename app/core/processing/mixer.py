"""Which (device, axis) feeds which control when several devices fly together.

The stick gives roll and pitch, a throttle quadrant the throttle, the pedals yaw — from their
rudder axis, or from the difference of the two toe brakes (right − left) when they have no
rudder axis or their profile says so. Ownership is decided once, when devices come and go
(`resolve_roles`), never per sample; the pipeline binds the result to its per-axis chains.

Rules, in the words a pilot would use:
- roll / pitch: a stick first, then a gamepad, then anything else.
- yaw: pedals first (a stick's twist then stays unused), then a stick's twist, then others.
- throttle: a throttle device first, then a stick's built-in throttle, then others.
- toe brakes: pedals.
- Same rank: the device attached first wins. `preferred` (role → device id) overrides all this
  when that device can give the role ("use the twist for yaw even with pedals").
- aux1..aux6, gimbal_pitch / gimbal_yaw: the device attached first that gives them.
- Buttons bitmask: from the device that owns roll (else pitch), plus every device whose profile
  states a `button_order` (the pipeline ORs those in).
No I/O, no Qt, no per-sample work here except `toe_brake_yaw`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from app.core.types import AXIS_ROLES, ROLE_UNUSED, DeviceInfo, DeviceKind

# Rank per role and device kind: lower wins.
_RANKS: dict[str, dict[str, int]] = {
    "roll": {"stick": 0, "gamepad": 1, "other": 2, "throttle": 3, "pedals": 4},
    "pitch": {"stick": 0, "gamepad": 1, "other": 2, "throttle": 3, "pedals": 4},
    "yaw": {"pedals": 0, "stick": 1, "gamepad": 2, "other": 3, "throttle": 4},
    "throttle": {"throttle": 0, "stick": 1, "gamepad": 2, "other": 3, "pedals": 4},
    "toe_brake_left": {"pedals": 0, "stick": 1, "gamepad": 1, "other": 1, "throttle": 1},
    "toe_brake_right": {"pedals": 0, "stick": 1, "gamepad": 1, "other": 1, "throttle": 1},
}


@dataclass(frozen=True, slots=True)
class MixerDevice:
    """What the mixer needs to know about one attached device."""

    device_id: str
    kind: str  # a DeviceKind value
    roles: Mapping[str, int]  # role → axis code, used roles only
    yaw_source: str = "auto"  # auto / rudder / toe_brakes (from the profile)
    order: int = 0  # attach order; earlier wins a tie

    @property
    def brake_yaw(self) -> bool:
        """True when this device's yaw is right toe brake − left toe brake."""
        has_brakes = "toe_brake_left" in self.roles and "toe_brake_right" in self.roles
        if self.yaw_source == "toe_brakes":
            return has_brakes
        if self.yaw_source == "auto":
            return has_brakes and "yaw" not in self.roles
        return False

    def gives(self, role: str) -> bool:
        if role == "yaw":
            return self.brake_yaw or (self.yaw_source != "toe_brakes" and "yaw" in self.roles)
        return role in self.roles


@dataclass(frozen=True, slots=True)
class RoleMap:
    """The outcome: single-axis sources, brake-derived yaw, and whose buttons form the mask."""

    sources: dict[str, tuple[str, int]] = field(default_factory=dict)  # role → (device, code)
    yaw_from_toe_brakes: str | None = None  # device id, when yaw = right − left of its brakes
    buttons_device: str | None = None

    def owner(self, role: str) -> str | None:
        if role == "yaw" and self.yaw_from_toe_brakes is not None:
            return self.yaw_from_toe_brakes
        source = self.sources.get(role)
        return source[0] if source else None


def device_kind(info: DeviceInfo, roles: Mapping[str, int], profile_kind: str | None) -> str:
    """The kind the mixer ranks a device by: the profile's, else the input layer's, else guessed
    from the roles its profile gives it (roll or pitch → stick, yaw or brakes only → pedals,
    throttle only → throttle)."""
    if profile_kind:
        return profile_kind
    if info.kind is not DeviceKind.OTHER:
        return info.kind.value
    used = set(roles)
    if used & {"roll", "pitch"}:
        return DeviceKind.STICK.value
    if used and used <= {"yaw", "toe_brake_left", "toe_brake_right"}:
        return DeviceKind.PEDALS.value
    if used == {"throttle"}:
        return DeviceKind.THROTTLE.value
    return DeviceKind.OTHER.value


def resolve_roles(
    devices: Sequence[MixerDevice], preferred: Mapping[str, str] | None = None
) -> RoleMap:
    """Decide which device owns each role (see the module docstring for the rules)."""
    preferred = preferred or {}
    owners: dict[str, MixerDevice] = {}
    for role in AXIS_ROLES:
        candidates = [d for d in devices if d.gives(role)]
        if not candidates:
            continue
        chosen = next((d for d in candidates if d.device_id == preferred.get(role)), None)
        if chosen is None:
            ranks = _RANKS.get(role, {})  # aux and gimbal roles: the device attached first
            chosen = min(candidates, key=lambda d: (ranks.get(d.kind, 5), d.order))
        owners[role] = chosen
    # Brake-derived yaw reads that device's brakes, so it must own them too.
    yaw_owner = owners.get("yaw")
    yaw_from_brakes = yaw_owner.device_id if yaw_owner is not None and yaw_owner.brake_yaw else None
    if yaw_owner is not None and yaw_from_brakes is not None:
        owners["toe_brake_left"] = yaw_owner
        owners["toe_brake_right"] = yaw_owner
    sources: dict[str, tuple[str, int]] = {}
    for role, device in owners.items():
        if role == "yaw" and yaw_from_brakes is not None:
            continue
        code = device.roles.get(role)
        if code is not None:
            sources[role] = (device.device_id, code)
    buttons_owner = owners.get("roll") or owners.get("pitch")
    return RoleMap(
        sources=sources,
        yaw_from_toe_brakes=yaw_from_brakes,
        buttons_device=buttons_owner.device_id if buttons_owner is not None else None,
    )


def toe_brake_yaw(left: float, right: float) -> float:
    """Yaw from two toe brakes in [0, 1]: right − left, in [-1, 1] (right pedal = positive yaw)."""
    return right - left


def button_bits(buttons: Sequence[int], limit: int = 16) -> dict[int, int]:
    """button code → its mask bit (1 << i) where i is its place in ascending code order; the
    first `limit` buttons only (MANUAL_CONTROL carries 16)."""
    return {code: 1 << i for i, code in enumerate(sorted(set(buttons))[:limit])}


def used_roles(axes: Mapping[int, object]) -> dict[str, int]:
    """role → code from a profile's axis configs (objects with a `role` attribute)."""
    out: dict[str, int] = {}
    for code, cfg in axes.items():
        role = getattr(cfg, "role", ROLE_UNUSED)
        if role != ROLE_UNUSED and role not in out:
            out[role] = code
    return out
