"""Telemetry: what each vehicle message changes in the `VehicleState` snapshot, STATUSTEXT
decoding and wording, and flight-mode names per autopilot (pymavlink's mode maps).

Pure functions of a message (and the current snapshot); the link applies the changes under its
state lock and decides which sender to believe."""

from __future__ import annotations

import math
import re
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link.errors import LinkError
from app.core.text import printable
from app.core.types import StatusText, VehicleState

AUTOPILOTS = {
    mavlink2.MAV_AUTOPILOT_PX4: "px4",
    mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
    mavlink2.MAV_AUTOPILOT_GENERIC: "generic",
}
NOT_VEHICLES = frozenset(
    {
        mavlink2.MAV_TYPE_GCS,
        mavlink2.MAV_TYPE_GIMBAL,
        mavlink2.MAV_TYPE_ADSB,
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
    }
)
# Prefixes autopilots put before the reason; the result words already say "denied".
_STATUSTEXT_PREFIX = re.compile(
    r"^(?:PreArm|Arm|Disarm|Arming denied|Disarming denied|Arming refused)\s*[:!]\s*",
    re.IGNORECASE,
)


PREARM_CHECK = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK: set in the health bits when ready
# Messages whose time_boot_ms a vehicle restarts from zero when it reboots (SYS_STATUS has none).
BOOT_TIME_MESSAGES = frozenset(
    {"ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "SYSTEM_TIME", "ATTITUDE_QUATERNION"}
)
REBOOT_STEP_MS = 250  # time_boot_ms this far backwards (same message type) is a restart


def is_vehicle_heartbeat(msg: Any) -> bool:
    """False for another GCS, a gimbal, a companion computer, and for system id 0 (the
    broadcast address, never a vehicle): they are not what we fly."""
    return (
        msg.get_srcSystem() != 0
        and msg.type not in NOT_VEHICLES
        and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
    )


def boot_time_ms(msg: Any) -> int | None:
    """The vehicle's time since boot carried by this message, None for messages without one."""
    if msg.get_type() not in BOOT_TIME_MESSAGES:
        return None
    value = getattr(msg, "time_boot_ms", None)
    return None if value is None else int(value)


def heartbeat_changes(msg: Any, now: int) -> dict[str, Any]:
    """The snapshot fields a vehicle's own HEARTBEAT sets (armed comes only from here)."""
    return {
        "link_up": True,
        "system_id": msg.get_srcSystem(),
        "component_id": msg.get_srcComponent(),
        "autopilot": AUTOPILOTS.get(msg.autopilot, "unknown"),
        "mode": mavutil.mode_string_v10(msg),
        "armed": bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
        "t_heartbeat_ns": now,
    }


def _attitude(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    return {
        "roll": msg.roll,
        "pitch": msg.pitch,
        "yaw": msg.yaw,
        "rollspeed": msg.rollspeed,
        "pitchspeed": msg.pitchspeed,
        "yawspeed": msg.yawspeed,
        "t_attitude_ns": now,
    }


def _global_position(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    changes: dict[str, Any] = {
        "lat": msg.lat / 1e7,
        "lon": msg.lon / 1e7,
        "alt_m": msg.relative_alt / 1000.0,
        "vx": msg.vx / 100.0,
        "vy": msg.vy / 100.0,
        "vz": msg.vz / 100.0,
        "t_position_ns": now,
    }
    if msg.hdg != 65535:
        changes["heading_deg"] = msg.hdg / 100.0
    return changes


def _local_position(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    changes: dict[str, Any] = {"vx": msg.vx, "vy": msg.vy, "vz": msg.vz}
    if state.lat is None:  # no GPS position: altitude from the local frame
        changes["alt_m"] = -msg.z
        changes["t_position_ns"] = now
    return changes


def _vfr_hud(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    return {
        "groundspeed": msg.groundspeed,
        "airspeed": msg.airspeed,
        "climb": msg.climb,
        "throttle_pct": float(msg.throttle),
        "heading_deg": float(msg.heading),
    }


def _sys_status(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    voltage = None if msg.voltage_battery in (0, 65535) else msg.voltage_battery / 1000.0
    remaining = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
    health = int(msg.onboard_control_sensors_health)
    declared = int(msg.onboard_control_sensors_present) | int(msg.onboard_control_sensors_enabled)
    if health & PREARM_CHECK:
        prearm: bool | None = True
    elif declared & PREARM_CHECK or state.autopilot in ("px4", "ardupilot"):
        prearm = False  # PX4 and ArduPilot report readiness in this bit (PX4 not in "present")
    else:
        prearm = None  # a vehicle that does not report it: nothing to wait for
    return {"battery_voltage": voltage, "battery_remaining": remaining, "prearm_ok": prearm}


def _highres_imu(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    return {"accel_body": (msg.xacc, msg.yacc, msg.zacc)}


def _scaled_imu(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    g = 9.80665 / 1000.0  # mG -> m/s²
    return {"accel_body": (msg.xacc * g, msg.yacc * g, msg.zacc * g)}


GIMBAL_YAW_IN_VEHICLE_FRAME = mavlink2.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
GIMBAL_YAW_IN_EARTH_FRAME = mavlink2.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME
GIMBAL_YAW_LOCK = mavlink2.GIMBAL_DEVICE_FLAGS_YAW_LOCK


def gimbal_pitch_yaw(q: Any) -> tuple[float, float] | None:
    """(pitch, yaw) in degrees from a gimbal attitude quaternion (w, x, y, z; the Tait-Bryan
    angles of the ZYX order, pitch up positive); None for a quaternion that is no rotation
    (NaN, or all zero: the gimbal does not know its attitude)."""
    try:
        w, x, y, z = (float(c) for c in q)
    except (TypeError, ValueError):
        return None
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(norm) or norm < 1e-6:
        return None
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x)))))
    yaw = math.degrees(math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))
    return pitch, yaw


def _gimbal_attitude(msg: Any, state: VehicleState, now: int) -> dict[str, Any]:
    """GIMBAL_DEVICE_ATTITUDE_STATUS: the gimbal's pitch and its yaw from the vehicle's nose.
    Its yaw is in the vehicle frame when the flags say so (or, older gimbals, without
    YAW_LOCK); in the earth frame it is turned into the vehicle frame with the vehicle's own
    yaw (ATTITUDE), and left out while that is not known."""
    angles = gimbal_pitch_yaw(msg.q)
    if angles is None:
        return {}
    pitch, yaw = angles
    flags = int(msg.flags)
    earth = bool(flags & GIMBAL_YAW_IN_EARTH_FRAME) or (
        not flags & GIMBAL_YAW_IN_VEHICLE_FRAME and bool(flags & GIMBAL_YAW_LOCK)
    )
    if not earth:
        return {"gimbal_pitch_deg": pitch, "gimbal_yaw_deg": yaw}
    if not state.t_attitude_ns:
        return {"gimbal_pitch_deg": pitch}
    relative = (yaw - math.degrees(state.yaw) + 180.0) % 360.0 - 180.0
    return {"gimbal_pitch_deg": pitch, "gimbal_yaw_deg": relative}


# Message type -> the snapshot fields it changes. HEARTBEAT, STATUSTEXT and COMMAND_ACK are
# handled by the link itself (vehicle identity, text history, command answers).
STATE_UPDATES: dict[str, Callable[[Any, VehicleState, int], dict[str, Any]]] = {
    "ATTITUDE": _attitude,
    "GLOBAL_POSITION_INT": _global_position,
    "LOCAL_POSITION_NED": _local_position,
    "VFR_HUD": _vfr_hud,
    "SYS_STATUS": _sys_status,
    "HIGHRES_IMU": _highres_imu,
    "SCALED_IMU": _scaled_imu,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": _gimbal_attitude,
}


STATUSTEXT_LEN = 50  # characters in one STATUSTEXT
CHUNK_TIMEOUT_NS = 1_000_000_000  # a long text whose last chunk is lost is shown as it arrived
# Bounds against a flood of chunks that never end (a new id each, or one id forever): texts
# being put together at once, and chunks in one text (20 × 50 = 1000 characters).
MAX_OPEN_TEXTS = 16
MAX_CHUNKS = 20


@dataclass(slots=True)
class _Chunks:
    severity: int
    t_first_ns: int
    parts: dict[int, str] = field(default_factory=dict)
    last_seq: int | None = None  # the chunk that ended the text (shorter than 50 characters)


class StatusTextAssembler:
    """MAVLink 2 STATUSTEXT chunks (`id`, `chunk_seq`) back into one text.

    `id == 0`: a text on its own. Otherwise chunks of one id are kept until the chunk that ends
    the text (a NUL in the field, i.e. fewer than 50 characters) and all before it arrived; if the
    end does not come within CHUNK_TIMEOUT_NS, what arrived is released (in order) by expire().
    Bounded: at most MAX_OPEN_TEXTS texts are open (a new one beyond that drops the oldest
    unfinished one, counted in `dropped`), and a text is released as it stands once it holds
    MAX_CHUNKS chunks. Texts come out through `printable` (control characters escaped).
    Thread-safe: add() runs on the receive thread, expire() on the timer thread."""

    def __init__(self, timeout_ns: int = CHUNK_TIMEOUT_NS) -> None:
        self._timeout_ns = timeout_ns
        self._lock = threading.Lock()
        self._open: dict[tuple[int, int, int], _Chunks] = {}  # insertion order = oldest first
        self.dropped = 0

    def add(self, msg: Any, now: int) -> StatusText | None:
        """The whole text when this message completes one, else None."""
        text = _raw_text(msg)
        text_id = int(getattr(msg, "id", 0) or 0)
        if text_id == 0:
            return StatusText(now, int(msg.severity), printable(text.strip()))
        key = (msg.get_srcSystem(), msg.get_srcComponent(), text_id)
        seq = int(getattr(msg, "chunk_seq", 0) or 0)
        with self._lock:
            chunks = self._open.get(key)
            if chunks is None:
                if len(self._open) >= MAX_OPEN_TEXTS:
                    del self._open[next(iter(self._open))]
                    self.dropped += 1
                chunks = self._open[key] = _Chunks(int(msg.severity), now)
            chunks.parts[seq] = text
            if len(text) < STATUSTEXT_LEN:
                chunks.last_seq = seq
            full = len(chunks.parts) >= MAX_CHUNKS
            if not full and (
                chunks.last_seq is None
                or any(n not in chunks.parts for n in range(chunks.last_seq + 1))
            ):
                return None
            del self._open[key]
        return _joined(chunks, now)

    def expire(self, now: int) -> list[StatusText]:
        """Texts whose end did not arrive in time, as far as they came."""
        with self._lock:
            late = [k for k, c in self._open.items() if now - c.t_first_ns >= self._timeout_ns]
            done = [self._open.pop(k) for k in late]
        return [_joined(chunks, now) for chunks in done]


def _joined(chunks: _Chunks, now: int) -> StatusText:
    text = "".join(chunks.parts[n] for n in sorted(chunks.parts))
    return StatusText(now, chunks.severity, printable(text.strip()))


def _raw_text(msg: Any) -> str:
    text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
    return text.split("\x00", 1)[0]


def statustext_detail(text: str) -> str:
    """'Arm: Throttle too high' -> 'throttle too high' (the reason, ready to follow a verb)."""
    detail = _STATUSTEXT_PREFIX.sub("", text.strip())
    if len(detail) > 1 and detail[0].isupper() and not detail[1].isupper():
        detail = detail[0].lower() + detail[1:]
    return detail


MANUAL_THROTTLE = "manual-throttle"
# The pilot's sticks set the throttle directly, attitude is stabilised: what the demo circuit
# (and a pilot used to a plain quad) expects. PX4's default Position mode holds altitude instead.
_MANUAL_THROTTLE_MODES = {"px4": "STABILIZED", "ardupilot": "STABILIZE"}


def resolve_mode_name(name: str, autopilot: str) -> str:
    """A mode name for this autopilot: "manual-throttle" -> PX4 STABILIZED / ArduPilot STABILIZE;
    any other name as given (upper case). Raises LinkError when the alias has no mode here."""
    if name.strip().lower() != MANUAL_THROTTLE:
        return name.strip().upper()
    mode = _MANUAL_THROTTLE_MODES.get(autopilot)
    if mode is None:
        raise LinkError(
            f"no manual-throttle mode known for autopilot {autopilot!r}: give a mode name"
        )
    return mode


def land_mode_name(autopilot: str, mav_type: int) -> str:
    """The autopilot's own land mode: PX4 AUTO.LAND, ArduPilot LAND (QLAND on a plane)."""
    if autopilot == "px4":
        return "AUTO.LAND"
    names = mode_names(autopilot, mav_type)
    for name in ("LAND", "QLAND"):
        if name in names:
            return name
    raise LinkError(
        f"no land mode known for autopilot {autopilot!r}: use one of {', '.join(names) or '-'}"
    )


def hold_mode_name(autopilot: str, mav_type: int) -> str:
    """The autopilot's own hold-position mode: PX4 AUTO.LOITER, ArduPilot BRAKE (Copter: stops
    at once) or LOITER where there is no BRAKE."""
    if autopilot == "px4":
        return "AUTO.LOITER"
    names = mode_names(autopilot, mav_type)
    for name in ("BRAKE", "LOITER"):
        if name in names:
            return name
    raise LinkError(
        f"no hold mode known for autopilot {autopilot!r}: use one of {', '.join(names) or '-'}"
    )


def px4_mode_names() -> list[str]:
    return sorted(mavutil.px4_map)


_PX4_AUTO_MAIN_MODE = 4  # PX4's AUTO main mode: its sub-modes are named AUTO.LAND, AUTO.RTL...


def mode_names(autopilot: str, mav_type: int = mavlink2.MAV_TYPE_QUADROTOR) -> list[str]:
    """The flight-mode names `mode_params` accepts for this autopilot (PX4's AUTO sub-modes as
    AUTO.NAME, as PX4 shows them); ArduPilot's by vehicle type; [] when the autopilot is not
    known yet. The "manual-throttle" alias is not in the list (it resolves to one of these)."""
    if autopilot == "px4":
        return sorted(
            f"AUTO.{key}" if entry[1] == _PX4_AUTO_MAIN_MODE else key
            for key, entry in mavutil.px4_map.items()
        )
    if autopilot == "ardupilot":
        return sorted(mavutil.mode_mapping_byname(mav_type) or {})
    return []


def mode_params(name: str, autopilot: str, mav_type: int) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params 1..3 for a mode name. Raises LinkError listing valid names."""
    key = name.strip().upper()
    if autopilot == "px4":
        key = key.removeprefix("AUTO.")
        entry = mavutil.px4_map.get(key)
        if entry is None:
            raise LinkError(f"PX4 has no mode {name!r}: use one of {', '.join(mode_names('px4'))}")
        base, main, sub = entry
        return float(base), float(main), float(sub)
    mapping = mavutil.mode_mapping_byname(mav_type) or {}
    if key not in mapping:
        valid = ", ".join(sorted(mapping)) or "(none known for this vehicle type)"
        raise LinkError(f"the vehicle has no mode {name!r}: use one of {valid}")
    return float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mapping[key]), 0.0
