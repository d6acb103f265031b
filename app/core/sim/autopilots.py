"""What the built-in vehicle says when it speaks as PX4 or as ArduPilot: mode numbers, parameter
names and their wire encoding, identity (AUTOPILOT_VERSION) and who may fly it.

The physics (`model.py`) names modes the PX4 way; this module translates both directions. Pure
tables and functions: no I/O, no state.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mav2

from app.core.sim.model import (
    ALTCTL,
    ARM_REFUSED_CHECKS,
    ARM_REFUSED_MODE,
    ARM_REFUSED_THROTTLE,
    ARM_REFUSED_THROTTLE_CENTRE,
    LAND,
    LOITER,
    POSCTL,
    STABILIZED,
    TAKEOFF,
)

PX4 = "px4"
ARDUPILOT = "ardupilot"
AUTOPILOTS = (PX4, ARDUPILOT)

_INT_TYPES = frozenset(
    {
        mav2.MAV_PARAM_TYPE_UINT8,
        mav2.MAV_PARAM_TYPE_INT8,
        mav2.MAV_PARAM_TYPE_UINT16,
        mav2.MAV_PARAM_TYPE_INT16,
        mav2.MAV_PARAM_TYPE_UINT32,
        mav2.MAV_PARAM_TYPE_INT32,
    }
)


@dataclass(frozen=True, slots=True)
class ParamSpec:
    """One parameter: wire type, and the SimParams field it mirrors (value = field · scale).

    field None: a value only stored and reported (identity, calibration ids), or one the
    endpoint itself acts on (system ids, COM_RC_IN_MODE)."""

    name: str
    kind: int  # MAV_PARAM_TYPE_*
    default: float = 0.0
    field: str | None = None
    scale: float = 1.0

    @property
    def is_int(self) -> bool:
        return self.kind in _INT_TYPES


_I32, _I16, _I8, _F = (
    mav2.MAV_PARAM_TYPE_INT32,
    mav2.MAV_PARAM_TYPE_INT16,
    mav2.MAV_PARAM_TYPE_INT8,
    mav2.MAV_PARAM_TYPE_REAL32,
)

PX4_PARAMS = (
    ParamSpec("MAV_SYS_ID", _I32, 1),
    ParamSpec("SYS_HITL", _I32, 0),
    ParamSpec("COM_RC_IN_MODE", _I32, 1),  # 1: MAVLink manual control (joystick) only
    ParamSpec("COM_RC_LOSS_T", _F, field="rc_loss_s"),
    ParamSpec("COM_DISARM_LAND", _F, field="disarm_after_land_s"),
    ParamSpec("COM_DISARM_PRFLT", _F, field="disarm_preflight_s"),
    ParamSpec("MPC_TILTMAX_AIR", _F, field="tilt_max_deg"),
    ParamSpec("MPC_THR_HOVER", _F, field="hover_throttle"),
    ParamSpec("MPC_LAND_SPEED", _F, field="land_speed"),
    ParamSpec("MPC_Z_VEL_MAX_UP", _F, field="climb_rate_max"),
    ParamSpec("MPC_VEL_MANUAL", _F, field="speed_max"),
    ParamSpec("MPC_TKO_SPEED", _F, field="takeoff_speed"),
    ParamSpec("MIS_TAKEOFF_ALT", _F, field="takeoff_alt_m"),
    # Non-zero device ids: "calibrated", what MAVSDK checks when SYS_STATUS says nothing.
    ParamSpec("CAL_ACC0_ID", _I32, 1310988),
    ParamSpec("CAL_GYRO0_ID", _I32, 1310988),
    ParamSpec("CAL_MAG0_ID", _I32, 197388),
)
ARDUPILOT_PARAMS = (
    ParamSpec("MAV_SYSID", _I16, 1),
    ParamSpec("MAV_GCS_SYSID", _I16, 255),
    ParamSpec("DISARM_DELAY", _I8, field="disarm_after_land_s"),
    ParamSpec("ANGLE_MAX", _I16, field="tilt_max_deg", scale=100.0),  # centidegrees
    ParamSpec("PILOT_SPEED_UP", _I16, field="climb_rate_max", scale=100.0),  # cm/s
    ParamSpec("LAND_SPEED", _I16, field="land_speed", scale=100.0),
    ParamSpec("MOT_THST_HOVER", _F, field="hover_throttle"),
    ParamSpec("LOIT_SPEED", _F, field="speed_max", scale=100.0),
)

# PX4 custom modes (main, sub), HEARTBEAT custom_mode = main << 16 | sub << 24.
_PX4_MODES = {
    STABILIZED: (7, 0),
    ALTCTL: (2, 0),
    POSCTL: (3, 0),
    TAKEOFF: (4, 2),
    LOITER: (4, 3),
    LAND: (4, 6),
}
_PX4_BY_NUMBER = {value: key for key, value in _PX4_MODES.items()}
_PX4_LABELS = {
    STABILIZED: "STABILIZED",
    ALTCTL: "ALTCTL",
    POSCTL: "POSCTL",
    TAKEOFF: "AUTO.TAKEOFF",
    LOITER: "AUTO.LOITER",
    LAND: "AUTO.LAND",
}
# ArduCopter mode numbers. Our TAKEOFF is a GUIDED takeoff, our LOITER a GUIDED hold; POSHOLD
# and LOITER both fly as our position-hold stick mode.
_AP_BY_NUMBER = {0: STABILIZED, 2: ALTCTL, 4: LOITER, 5: POSCTL, 9: LAND, 16: POSCTL}
_AP_NUMBER = {STABILIZED: 0, ALTCTL: 2, POSCTL: 5, TAKEOFF: 4, LOITER: 4, LAND: 9}
_AP_NAMES = {0: "STABILIZE", 2: "ALT_HOLD", 4: "GUIDED", 5: "LOITER", 9: "LAND", 16: "POSHOLD"}
# ArduCopter's answers to a refused arm, as its SITL gives them (COMMAND_ACK FAILED, then the
# STATUSTEXT): before its checks pass "Arm: Accels inconsistent" (measured 6 s after start),
# throttle up "Arm: Throttle too high". It needs no MANUAL_CONTROL to arm (it has its own RC).
_AP_ARM_REFUSALS = {
    ARM_REFUSED_MODE: "Arm: Mode not armable",
    ARM_REFUSED_CHECKS: "Arm: Accels inconsistent",
    ARM_REFUSED_THROTTLE: "Arm: Throttle too high",
    ARM_REFUSED_THROTTLE_CENTRE: "Arm: Throttle too high",
}


@dataclass(frozen=True, slots=True)
class Autopilot:
    """One autopilot's dialect of the vehicle."""

    name: str

    @property
    def mav_autopilot(self) -> int:
        return mav2.MAV_AUTOPILOT_PX4 if self.name == PX4 else mav2.MAV_AUTOPILOT_ARDUPILOTMEGA

    @property
    def params(self) -> tuple[ParamSpec, ...]:
        return PX4_PARAMS if self.name == PX4 else ARDUPILOT_PARAMS

    @property
    def pilot_from_gcs_only(self) -> bool:
        """ArduPilot takes pilot input only from MAV_GCS_SYSID; PX4 checks only the target."""
        return self.name == ARDUPILOT

    @property
    def arm_needs_manual_control(self) -> bool:
        """PX4 arms in a stick mode only with manual control arriving; ArduCopter has its RC."""
        return self.name == PX4

    def arm_refusal(self, reason: str, result: int, text: str) -> tuple[int, str]:
        """(MAV_RESULT, STATUSTEXT) for an arm the model refused (`reason` ARM_REFUSED_*,
        `result` / `text` the model's PX4 answer): PX4's as they are, ArduPilot's its own."""
        if self.name == PX4 or reason not in _AP_ARM_REFUSALS:
            return result, text
        return mav2.MAV_RESULT_FAILED, _AP_ARM_REFUSALS[reason]

    @property
    def takeoff_needs_hold_mode(self) -> bool:
        """ArduCopter takes NAV_TAKEOFF only in GUIDED; PX4 switches to AUTO.TAKEOFF itself."""
        return self.name == ARDUPILOT

    # ------------------------------------------------------------------ modes
    def custom_mode(self, mode: str, number_hint: int | None = None) -> int:
        """HEARTBEAT custom_mode for one of our modes (ArduPilot: the number last asked for)."""
        if self.name == PX4:
            main, sub = _PX4_MODES[mode]
            return (main << 16) | (sub << 24)
        if number_hint is not None and _AP_BY_NUMBER.get(number_hint) == mode:
            return number_hint
        return _AP_NUMBER[mode]

    def mode_from_custom(self, custom_mode: int) -> str | None:
        """Our mode for a SET_MODE custom_mode, or None."""
        if self.name == PX4:
            return _PX4_BY_NUMBER.get(((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF))
        return _AP_BY_NUMBER.get(custom_mode)

    def mode_from_command(self, param2: float, param3: float) -> tuple[str | None, int]:
        """(our mode or None, the number asked for) for MAV_CMD_DO_SET_MODE params 2 / 3."""
        main = int(param2) if math.isfinite(param2) else -1
        sub = int(param3) if math.isfinite(param3) else 0
        if self.name == PX4:
            return _PX4_BY_NUMBER.get((main, sub)), main
        return _AP_BY_NUMBER.get(main), main

    def label(self, mode: str, number_hint: int | None = None) -> str:
        """The mode's name as this autopilot's GCS shows it."""
        if self.name == PX4:
            return _PX4_LABELS[mode]
        return _AP_NAMES[self.custom_mode(mode, number_hint)]

    def labels(self) -> list[str]:
        if self.name == PX4:
            return list(_PX4_LABELS.values())
        return [_AP_NAMES[n] for n in sorted(_AP_NAMES)]

    def describe_request(self, param2: float, param3: float) -> str:
        if self.name == PX4:
            return f"custom {param2:g}/{param3:g}"
        return f"number {param2:g}"

    # ------------------------------------------------------------------ parameters
    def encode_param(self, spec: ParamSpec, value: float) -> float:
        """The PARAM_VALUE float for a value: PX4 puts an integer's int32 bytes in the float
        field (bytewise), ArduPilot casts the number to float."""
        if spec.is_int and self.name == PX4:
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return float(value)

    def decode_param(self, spec: ParamSpec, wire: float) -> float:
        """A PARAM_SET's value back as a number (the inverse of encode_param)."""
        if spec.is_int and self.name == PX4:
            return float(struct.unpack("<i", struct.pack("<f", wire))[0])
        if spec.is_int:
            return float(round(wire))
        return float(wire)

    # ------------------------------------------------------------------ identity
    @property
    def capabilities(self) -> int:
        common = (
            mav2.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mav2.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mav2.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        )
        if self.name == PX4:
            return common | mav2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        return (
            common
            | mav2.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mav2.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        )

    @property
    def flight_sw_version(self) -> int:
        # major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE (255 official release)
        if self.name == PX4:
            return (1 << 24) | (15 << 16) | (0 << 8) | 255
        return (4 << 24) | (6 << 16) | (0 << 8) | 255


def autopilot(name: str) -> Autopilot:
    """The Autopilot for "px4" / "ardupilot" (any case). Raises ValueError naming the choices."""
    key = name.strip().lower()
    if key not in AUTOPILOTS:
        raise ValueError(f"autopilot {name!r}: use one of {', '.join(AUTOPILOTS)}")
    return Autopilot(key)
