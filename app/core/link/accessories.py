"""What a HOTAS drives besides the sticks (issue 22): a camera shot, a servo, the gimbal.

Commands (COMMAND_LONG, retried until answered, through `MavlinkLink.vehicle_command`):
- camera shot: MAV_CMD_IMAGE_START_CAPTURE (one image) — on ArduPilot MAV_CMD_DO_DIGICAM_CONTROL
  with "shoot", which its camera library takes from the autopilot itself;
- servo: MAV_CMD_DO_SET_SERVO (output, PWM µs);
- gimbal centre: MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW to pitch 0°, yaw 0° (Gimbal Protocol v2).

Gimbal rates (`GimbalRates`): the roles gimbal_pitch / gimbal_yaw in -1..1 as
GIMBAL_MANAGER_SET_PITCHYAW rates (angles NaN, so the manager takes them as rates), scaled by the
profile's `max_rate_dps`; sent at most `rate_hz` and once more when the value changes, and a zero
rate once when the controls stop (disengage, e-stop, failsafe) so the gimbal does not keep
turning. The engine calls these only for frames the safety authority let out, and the commands
only through `SafetyArbiter.request_command`.

Gimbal angles (`GimbalAngles`, a profile's `"gimbal_mode": "angle"`): the roles in -1..1 map
linearly onto the profile's angle ranges (min at -1, max at +1) and go as
GIMBAL_MANAGER_SET_PITCHYAW angles with the rates NaN (a role nothing gives: its angle NaN too,
that axis left alone); sent at most `rate_hz` while they change and once a second while they do
not. When the controls stop nothing more is sent: the gimbal stays at the last angle.

Pure encoding and rate limiting here; no sockets of its own.
"""

from __future__ import annotations

import math
from typing import Any

DEFAULT_MAX_RATE_DPS = 60.0
GIMBAL_SEND_HZ = 20.0
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
MAV_CMD_IMAGE_START_CAPTURE = 2000
MAV_CMD_DO_DIGICAM_CONTROL = 203
MAV_CMD_DO_SET_SERVO = 183
# GIMBAL_MANAGER_FLAGS_ROLL_LOCK | PITCH_LOCK: pitch is earth-framed, yaw follows the vehicle.
GIMBAL_FLAGS = 4 | 8


def camera_command(autopilot: str) -> tuple[str, int, tuple[float, ...]]:
    """(verb, command, params) for one picture on this autopilot."""
    if autopilot == "ardupilot":
        return "camera shot", MAV_CMD_DO_DIGICAM_CONTROL, (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    # id 0 = all cameras, interval 0, one image, sequence 0.
    return "camera shot", MAV_CMD_IMAGE_START_CAPTURE, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0)


def servo_command(channel: int, pwm: int) -> tuple[str, int, tuple[float, ...]]:
    return f"servo {channel} to {pwm} µs", MAV_CMD_DO_SET_SERVO, (float(channel), float(pwm))


def gimbal_center_command() -> tuple[str, int, tuple[float, ...]]:
    nan = math.nan
    params = (0.0, 0.0, nan, nan, float(GIMBAL_FLAGS), 0.0, 0.0)
    return "gimbal centre", MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, params


def pitchyaw_rates(pitch: float, yaw: float, max_rate_dps: float) -> tuple[float, float]:
    """Roles in -1..1 (NaN = 0) to rad/s, clamped to ±max_rate_dps."""
    out = []
    for v in (pitch, yaw):
        v = 0.0 if v != v else -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
        out.append(math.radians(v * max_rate_dps))
    return out[0], out[1]


def encode_pitchyaw_rates(
    mav: Any, target_system: int, target_component: int, pitch_rate: float, yaw_rate: float
) -> Any:
    return mav.gimbal_manager_set_pitchyaw_encode(
        target_system, target_component, GIMBAL_FLAGS, 0, math.nan, math.nan, pitch_rate, yaw_rate
    )


def pitchyaw_angles(
    pitch: float | None,
    yaw: float | None,
    pitch_range: tuple[float, float],
    yaw_range: tuple[float, float],
) -> tuple[float, float]:
    """Roles in -1..1 (None or NaN: not given -> NaN) to angles in rad over the ranges (deg)."""
    out = []
    for v, (lo, hi) in ((pitch, pitch_range), (yaw, yaw_range)):
        if v is None or v != v:
            out.append(math.nan)
            continue
        v = -1.0 if v < -1.0 else 1.0 if v > 1.0 else v
        out.append(math.radians(lo + (v + 1.0) / 2.0 * (hi - lo)))
    return out[0], out[1]


def encode_pitchyaw_angles(
    mav: Any, target_system: int, target_component: int, pitch: float, yaw: float
) -> Any:
    return mav.gimbal_manager_set_pitchyaw_encode(
        target_system, target_component, GIMBAL_FLAGS, 0, pitch, yaw, math.nan, math.nan
    )


class GimbalAngles:
    """Turns the frames that go out into GIMBAL_MANAGER_SET_PITCHYAW angle messages (module
    docstring). `update` returns the (pitch, yaw) angles in rad to send now, or None."""

    def __init__(
        self,
        pitch_range: tuple[float, float],
        yaw_range: tuple[float, float],
        rate_hz: float = GIMBAL_SEND_HZ,
    ) -> None:
        self.pitch_range = pitch_range
        self.yaw_range = yaw_range
        self.period_ns = int(1e9 / rate_hz)
        self._last: tuple[float, float] | None = None
        self._last_ns = 0

    def update(self, aux: dict[str, float] | None, now_ns: int) -> tuple[float, float] | None:
        if aux is None or not ("gimbal_pitch" in aux or "gimbal_yaw" in aux):
            self._last = None  # stopped: nothing is sent, the gimbal stays where it is
            return None
        angles = pitchyaw_angles(
            aux.get("gimbal_pitch"), aux.get("gimbal_yaw"), self.pitch_range, self.yaw_range
        )
        last = self._last
        same = last is not None and all(
            a == b or (a != a and b != b) for a, b in zip(angles, last, strict=True)
        )
        if last is not None:
            elapsed = now_ns - self._last_ns
            # A change: at most rate_hz (the next tick sends it); no change: once a second.
            if elapsed < (self.period_ns * 20 if same else self.period_ns):
                return None
        self._last = angles
        self._last_ns = now_ns
        return angles


class GimbalRates:
    """Turns the frames that go out into GIMBAL_MANAGER_SET_PITCHYAW rate messages (see the
    module docstring). `update` returns the (pitch, yaw) rates to send now, or None."""

    def __init__(
        self, max_rate_dps: float = DEFAULT_MAX_RATE_DPS, rate_hz: float = GIMBAL_SEND_HZ
    ) -> None:
        self.max_rate_dps = max_rate_dps
        self.period_ns = int(1e9 / rate_hz)
        self._last: tuple[float, float] | None = None
        self._last_ns = 0

    def update(self, aux: dict[str, float] | None, now_ns: int) -> tuple[float, float] | None:
        """`aux`: the out-going frame's aux values, None when nothing goes out (not engaged).
        Called per frame and per authority tick: a held rate is repeated at `rate_hz`."""
        still = (0.0, 0.0)
        if aux is None or not ("gimbal_pitch" in aux or "gimbal_yaw" in aux):
            if self._last is None or self._last == still:
                return None
            rates = still  # the controls stopped: the gimbal stops too, once
        else:
            rates = pitchyaw_rates(
                aux.get("gimbal_pitch", 0.0), aux.get("gimbal_yaw", 0.0), self.max_rate_dps
            )
            period = self.period_ns if rates != still else self.period_ns * 20
            if rates == self._last and now_ns - self._last_ns < period:
                return None
        self._last = rates
        self._last_ns = now_ns
        return rates


__all__ = [
    "DEFAULT_MAX_RATE_DPS",
    "GimbalAngles",
    "GimbalRates",
    "camera_command",
    "encode_pitchyaw_angles",
    "encode_pitchyaw_rates",
    "gimbal_center_command",
    "pitchyaw_angles",
    "pitchyaw_rates",
    "servo_command",
]
