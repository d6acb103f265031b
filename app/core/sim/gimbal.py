"""The built-in vehicle's payload (issue 22): a two-axis gimbal and the pilot's aux channels.

The gimbal takes Gimbal Protocol v2 (GIMBAL_MANAGER_SET_PITCHYAW: a finite angle is an angle
target, NaN with a finite rate a rate; MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW likewise), moves at
most `max_rate_dps` towards it within pitch −90..+30° and yaw −180..180°, and reports
GIMBAL_DEVICE_ATTITUDE_STATUS (quaternion, yaw in the vehicle frame). The aux channels are what
the pilot's MANUAL_CONTROL extension (aux1..aux6, as RC 5..10) or RC_CHANNELS_OVERRIDE (5..18)
last set, in µs, for RC_CHANNELS. No I/O, no clock: the vehicle steps it and encodes from it.
"""

from __future__ import annotations

import math
from typing import Any

PITCH_RANGE_DEG = (-90.0, 30.0)
YAW_RANGE_DEG = (-180.0, 180.0)
MAX_RATE_DPS = 90.0
# GIMBAL_DEVICE_FLAGS_ROLL_LOCK | PITCH_LOCK: pitch is earth-framed, yaw follows the vehicle.
STATUS_FLAGS = 4 | 8
AUX_FIRST_CHANNEL = 5


def _finite(value: float) -> bool:
    return isinstance(value, float | int) and math.isfinite(value)


class SimGimbal:
    """Pitch / yaw with rate limits; `aux_pwm` the aux channels (channel number -> µs)."""

    def __init__(self, max_rate_dps: float = MAX_RATE_DPS) -> None:
        self.max_rate_dps = max_rate_dps
        self.pitch_deg = 0.0
        self.yaw_deg = 0.0
        self.pitch_rate_dps = 0.0  # what it moves at now
        self.yaw_rate_dps = 0.0
        self._target: list[float | None] = [None, None]  # angle targets (None: rate control)
        self._rate = [0.0, 0.0]  # rate targets, °/s
        self.aux_pwm: dict[int, int] = {}
        self.commands = 0  # setpoints taken (messages and commands)
        self.payload_commands: list[tuple[int, tuple[float, ...]]] = []  # servo, camera: seen

    # --- inputs ---

    def set_pitchyaw(self, pitch: float, yaw: float, pitch_rate: float, yaw_rate: float) -> None:
        """Angles in rad (NaN: not an angle), rates in rad/s (NaN: none), as the protocol has."""
        self.commands += 1
        for i, (angle, rate) in enumerate(((pitch, pitch_rate), (yaw, yaw_rate))):
            if _finite(angle):
                self._target[i] = math.degrees(angle)
                self._rate[i] = 0.0
            elif _finite(rate):
                self._target[i] = None
                self._rate[i] = math.degrees(rate)

    def manual_control(self, msg: Any) -> None:
        """MANUAL_CONTROL: aux(i+1) (±1000) with its enabled_extensions bit -> RC 5 + i."""
        enabled = getattr(msg, "enabled_extensions", 0) or 0
        for i in range(6):
            if enabled & (1 << (2 + i)):
                value = max(-1000, min(1000, getattr(msg, f"aux{i + 1}", 0)))
                self.aux_pwm[AUX_FIRST_CHANNEL + i] = round(1500 + value / 2)

    def rc_override(self, msg: Any) -> None:
        """RC_CHANNELS_OVERRIDE channels 5..18: a value sets it; 0 (release) forgets it."""
        for channel in range(AUX_FIRST_CHANNEL, 19):
            pwm = getattr(msg, f"chan{channel}_raw", 0)
            if pwm == 0 or (channel > 8 and pwm == 65534):
                self.aux_pwm.pop(channel, None)
            elif pwm != 65535 and 800 <= pwm <= 2200:
                self.aux_pwm[channel] = pwm

    # --- time ---

    def step(self, dt: float) -> None:
        limit = self.max_rate_dps
        moved = []
        for i, (lo, hi) in enumerate((PITCH_RANGE_DEG, YAW_RANGE_DEG)):
            now = self.pitch_deg if i == 0 else self.yaw_deg
            target = self._target[i]
            if target is not None:
                want = (min(max(target, lo), hi) - now) / dt if dt > 0 else 0.0
            else:
                want = self._rate[i]
            rate = max(-limit, min(limit, want))
            new = min(max(now + rate * dt, lo), hi)
            moved.append((new, (new - now) / dt if dt > 0 else 0.0))
        (self.pitch_deg, self.pitch_rate_dps), (self.yaw_deg, self.yaw_rate_dps) = moved

    # --- outputs ---

    def quaternion(self) -> tuple[float, float, float, float]:
        """w, x, y, z of roll 0, pitch, yaw (the ZYX order MAVLink uses)."""
        cp, sp = (
            math.cos(math.radians(self.pitch_deg) / 2),
            math.sin(math.radians(self.pitch_deg) / 2),
        )
        cy, sy = math.cos(math.radians(self.yaw_deg) / 2), math.sin(math.radians(self.yaw_deg) / 2)
        return cp * cy, -sp * sy, sp * cy, cp * sy

    def attitude_status(self, mav: Any, boot_ms: int) -> Any:
        return mav.gimbal_device_attitude_status_encode(
            0,
            0,
            boot_ms,
            STATUS_FLAGS,
            list(self.quaternion()),
            0.0,
            math.radians(self.pitch_rate_dps),
            math.radians(self.yaw_rate_dps),
            0,
        )


def pitch_yaw_from_quaternion(q: list[float] | tuple[float, ...]) -> tuple[float, float]:
    """(pitch, yaw) in degrees from a GIMBAL_DEVICE_ATTITUDE_STATUS quaternion (roll 0)."""
    w, x, y, z = q
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))))
    yaw = math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return pitch, yaw
