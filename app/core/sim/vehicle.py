"""Built-in simulated vehicle: a small quadcopter behind a real MAVLink 2 endpoint that answers
what PX4 (or, on request, ArduPilot) answers.

`SimVehicle` puts the physics of `model.py` on its own socket and thread (system 1, component 1,
MAV_TYPE_QUADROTOR). It answers the requests ground stations and SDKs make at connect and in
flight (commands with NaN in unused params, REQUEST_MESSAGE, parameters encoded as the autopilot
encodes them, mission lists, PING, TIMESYNC, MAVFTP with a NAK), always with an answer, streams
the telemetry MAVSDK and QGroundControl wait for, and chunks long STATUSTEXTs as PX4 does.
`docs/sitl.md` lists what it implements and what it does not.

It must never: share state with the GCS side other than through MAVLink datagrams; block its
caller in `start()` / `stop()` for more than a moment; import Qt.
"""

from __future__ import annotations

import contextlib
import itertools
import logging
import math
import select
import struct
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mav2

from app.core.link import FORCE_DISARM_MAGIC, open_mavlink2, reset_parser
from app.core.sim.autopilots import ARDUPILOT, AUTOPILOTS, PX4, Autopilot, ParamSpec
from app.core.sim.autopilots import autopilot as autopilot_named
from app.core.sim.gimbal import SimGimbal
from app.core.sim.model import (
    ALTCTL,
    LAND,
    LOITER,
    MANUAL_MODES,
    POSCTL,
    SIM_MODES,
    STABILIZED,
    TAKEOFF,
    PilotInput,
    SimParams,
    SimState,
    SimVehicleModel,
)

__all__ = [
    "ALTCTL",
    "ARDUPILOT",
    "AUTOPILOTS",
    "LAND",
    "LOITER",
    "POSCTL",
    "PX4",
    "SIM_MODES",
    "STABILIZED",
    "TAKEOFF",
    "PilotInput",
    "SimCounters",
    "SimParams",
    "SimState",
    "SimVehicle",
    "SimVehicleModel",
]

log = logging.getLogger(__name__)

_EARTH_RADIUS_M = 6_378_137.0
STATUSTEXT_CHUNK = 50  # characters per STATUSTEXT message
_DEFAULT_INTERVALS_S = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 0.5,
    "ATTITUDE": 0.02,
    "GLOBAL_POSITION_INT": 0.1,
    "LOCAL_POSITION_NED": 0.1,
    "VFR_HUD": 0.25,
    "HIGHRES_IMU": 0.02,
    "EXTENDED_SYS_STATE": 0.5,
    "HOME_POSITION": 2.0,
    "GPS_RAW_INT": 0.2,
    "ALTITUDE": 0.1,
    "SYSTEM_TIME": 1.0,
    "RC_CHANNELS": 0.2,
    "GIMBAL_DEVICE_ATTITUDE_STATUS": 0.1,  # the payload (app/core/sim/gimbal.py)
}
# A telemetry round's messages share datagrams up to this size (well under any MTU a
# loopback or LAN path has; one MAVLink 2 message is at most 280 bytes).
TELEMETRY_DATAGRAM_MAX = 1200
# A message may go out this much before it is due, so the wake-up jitter of the loop that
# sends it (which wakes at the fastest message's rate) never pushes it to the round after.
_DUE_SLACK_S = 0.002
_REST_STEP_S = 0.02  # physics step while disarmed on the ground (the telemetry's fastest rate)
_MSG_IDS = {getattr(mav2, f"MAVLINK_MSG_ID_{name}"): name for name in _DEFAULT_INTERVALS_S}
# REQUEST_DATA_STREAM groups, as ArduPilot sorts its messages into them.
_STREAM_GROUPS = {
    mav2.MAV_DATA_STREAM_RAW_SENSORS: ("HIGHRES_IMU",),
    mav2.MAV_DATA_STREAM_EXTENDED_STATUS: ("SYS_STATUS", "GPS_RAW_INT", "EXTENDED_SYS_STATE"),
    mav2.MAV_DATA_STREAM_RC_CHANNELS: ("RC_CHANNELS",),
    mav2.MAV_DATA_STREAM_POSITION: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
    mav2.MAV_DATA_STREAM_EXTRA1: ("ATTITUDE",),
    mav2.MAV_DATA_STREAM_EXTRA2: ("VFR_HUD",),
    mav2.MAV_DATA_STREAM_EXTRA3: ("SYSTEM_TIME", "ALTITUDE"),
}
_PROTOCOL_VERSION_ID = 300  # PROTOCOL_VERSION: in none of this pymavlink's dialects
# MAVFTP (FILE_TRANSFER_PROTOCOL payload): header layout and the answer of a server without FTP.
_FTP_HEADER = struct.Struct("<HBBBBBBI")  # seq, session, opcode, size, req_opcode, burst, pad, ofs
_FTP_NAK = 129
_FTP_ERR_UNKNOWN_COMMAND = 7
_SENSORS = (
    mav2.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav2.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav2.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav2.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav2.MAV_SYS_STATUS_SENSOR_GPS
    | mav2.MAV_SYS_STATUS_AHRS
    | mav2.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav2.MAV_SYS_STATUS_PREARM_CHECK
)
_RC_IN_MODES_WITHOUT_JOYSTICK = (0, 4)  # COM_RC_IN_MODE: RC only / manual control disabled


def _param(value: float, default: float = 0.0) -> float:
    """A command param, with NaN ("unused", as the MAVLink spec says) read as the default."""
    return default if value != value else value


@dataclass(slots=True)
class SimCounters:
    manual_control: int = 0
    manual_control_ignored: int = 0  # not allowed by the autopilot's rule (sender, target, mode)
    manual_control_negative_z: int = 0
    rc_override: int = 0
    commands: int = 0
    unsupported_commands: int = 0
    ftp_requests: int = 0
    bad_datagrams: int = 0
    last_sender: tuple[int, int] = (0, 0)  # of the last pilot input
    gcs_heartbeats: int = 0
    last_heartbeat_from: tuple[int, int] = (0, 0)
    ignored_reasons: dict[str, int] = field(default_factory=dict)
    modes_set: list[str] = field(default_factory=list)  # by DO_SET_MODE / SET_MODE, in order


class SimVehicle:
    """The model on its own MAVLink socket and thread: `SimVehicle(url).start()` / `.stop()`.

    Default URL `udpin:127.0.0.1:14560` (it answers whoever sends to it); `udpout:HOST:PORT`
    makes it push to a GCS listening there, as PX4 SITL does to 14550.

    `autopilot="px4"` (default) or `"ardupilot"` chooses whose dialect it speaks: HEARTBEAT
    autopilot and custom modes, parameter names and encoding, and who may fly it — PX4 takes
    MANUAL_CONTROL from any system aimed at it, ArduPilot only from `gcs_system_id` (its
    MAV_GCS_SYSID; `accept_any_gcs=True` lifts that). A MANUAL_CONTROL with z < 0 is dropped."""

    def __init__(
        self,
        url: str = "udpin:127.0.0.1:14560",
        *,
        system_id: int = 1,
        component_id: int = 1,
        gcs_system_id: int = 255,
        accept_any_gcs: bool = False,
        autopilot: str = PX4,
        params: SimParams | None = None,
        physics_hz: float = 250.0,
    ) -> None:
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.gcs_system_id = gcs_system_id
        self.accept_any_gcs = accept_any_gcs
        self.autopilot: Autopilot = autopilot_named(autopilot)
        params = params or SimParams()
        if not self.autopilot.arm_needs_manual_control:
            params = replace(params, arm_needs_manual_control=False)
        self.model = SimVehicleModel(params)
        self.counters = SimCounters()
        self.gimbal = SimGimbal()  # gimbal and aux channels (issue 22)
        self._dt = 1.0 / physics_hz
        self._lock = threading.Lock()  # the model: stepped here, read by snapshot()
        self._conn: Any = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._intervals = dict(_DEFAULT_INTERVALS_S)
        self._next_due: dict[str, float] = {}
        self._armed_sent = False
        self._t0 = 0.0
        self._text_ids = itertools.cycle(range(1, 65536))  # STATUSTEXT chunk ids, 0 = unchunked
        self._mode_number: int | None = None  # ArduPilot: the number the GCS asked for
        self._specs = {spec.name: spec for spec in self.autopilot.params}
        self._stored = {spec.name: float(spec.default) for spec in self.autopilot.params}
        self._stored["MAV_SYS_ID" if self.autopilot.name == PX4 else "MAV_SYSID"] = system_id
        if self.autopilot.name == ARDUPILOT:
            self._stored["MAV_GCS_SYSID"] = gcs_system_id

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> SimVehicle:
        """Open the socket (raises OSError / ValueError) and run the vehicle thread."""
        if self._thread is not None:
            return self
        self._conn = open_mavlink2(
            self.url, source_system=self.system_id, source_component=self.component_id
        )
        self._stop.clear()
        self._t0 = time.monotonic()
        self._thread = threading.Thread(target=self._run, name="sim-vehicle", daemon=True)
        self._thread.start()
        log.info(
            "simulated vehicle (%s, system %d) on %s", self.autopilot.name, self.system_id, self.url
        )
        return self

    def stop(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._thread = None
        with contextlib.suppress(OSError):
            self._conn.close()
        self._conn = None

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def address(self) -> tuple[str, int]:
        """The local UDP address the vehicle's socket is bound to (port 0 → the chosen port)."""
        host, port = self._conn.port.getsockname()[:2]
        return str(host), int(port)

    def state(self) -> SimState:
        with self._lock:
            return self.model.snapshot()

    def param(self, name: str) -> float:
        """A parameter's current value as a number (KeyError for one this autopilot lacks)."""
        return self._param_value_of(self._specs[name])

    # ------------------------------------------------------------------ the vehicle thread
    def _run(self) -> None:
        next_step = time.monotonic()
        fd = self._conn.fd
        while not self._stop.is_set():
            timeout = max(0.0, next_step - time.monotonic())
            try:
                readable, _, _ = select.select([fd], [], [], timeout)
            except (OSError, ValueError):
                return  # socket closed under us by stop()
            if readable:
                self._receive()
            now = time.monotonic()
            steps = 0
            with self._lock:
                # Disarmed on the ground nothing moves: wake at 50 Hz (the model still sub-steps
                # at 4 ms, so its timers run as before), not at the physics rate.
                dt = self._dt if self.model.armed or not self.model.landed else _REST_STEP_S
                while now >= next_step and steps < 10:
                    self.model.step(dt)
                    self.gimbal.step(dt)
                    next_step += dt
                    steps += 1
                messages = self.model.pop_messages()
            if now - next_step > 0.1:  # stalled (suspended process): do not try to catch up
                next_step = now + self._dt
            for severity, text in messages:
                self._statustext(severity, text)
            self._telemetry(now)

    def _receive(self) -> None:
        conn = self._conn
        known_peers = len(getattr(conn, "clients", ()))
        for _ in range(64):
            try:
                data = conn.recv(4096)
            except OSError as exc:
                log.debug("sim vehicle receive: %s", exc)
                return
            if not data:
                return
            if len(getattr(conn, "clients", ())) != known_peers:  # a new GCS: greet it now
                known_peers = len(conn.clients)
                self._next_due["HEARTBEAT"] = 0.0
            bad = False
            try:
                messages = conn.mav.parse_buffer(data) or []
            except (mav2.MAVError, struct.error, ValueError, IndexError, TypeError):
                messages = []
                bad = True
            if conn.mav.buf_len() > 0:  # ends inside a "message": garbage, never wait for more
                bad = True
                reset_parser(conn.mav)
            bad = bad or any(msg.get_type() == "BAD_DATA" for msg in messages)
            self.counters.bad_datagrams += bad
            for msg in messages:
                if msg.get_type() == "BAD_DATA":
                    continue
                try:
                    self._handle(msg)
                except (AttributeError, TypeError, ValueError, KeyError, UnicodeError) as exc:
                    log.warning("sim vehicle ignored malformed %s: %s", msg.get_type(), exc)

    def _send(self, msg: Any) -> None:
        self._send_batch([msg])

    def _send_batch(self, msgs: list[Any]) -> None:
        """The messages due in one telemetry round, packed back to back into as few writes
        (datagrams) of at most TELEMETRY_DATAGRAM_MAX bytes as they fit in, as an autopilot's
        UDP link may send them: one wake-up of the receiver for the round instead of one per
        message (at rest that was ~160 datagrams/s, now ~50). Sequence numbers and counters
        advance as `MAVLink.send` advances them."""
        mav = self._conn.mav
        chunk: list[bytes] = []
        size = 0
        for msg in msgs:
            buf = msg.pack(mav)
            mav.seq = (mav.seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(buf)
            if chunk and size + len(buf) > TELEMETRY_DATAGRAM_MAX:
                self._write(b"".join(chunk))
                chunk, size = [], 0
            chunk.append(buf)
            size += len(buf)
        if chunk:
            self._write(b"".join(chunk))

    def _write(self, data: bytes) -> None:
        try:
            self._conn.write(data)
        except OSError as exc:
            log.debug("sim vehicle send: %s", exc)

    def _for_us(self, target_system: int, target_component: int | None = None) -> bool:
        if target_system not in (0, self.system_id):
            return False
        return target_component is None or target_component in (0, self.component_id)

    # ------------------------------------------------------------------ pilot input
    def _ignore(self, reason: str) -> None:
        self.counters.manual_control_ignored += 1
        reasons = self.counters.ignored_reasons
        reasons[reason] = reasons.get(reason, 0) + 1

    def _pilot_allowed(self, msg: Any, target: int) -> bool:
        src = msg.get_srcSystem()
        self.counters.last_sender = (src, msg.get_srcComponent())
        if target != self.system_id:
            self._ignore(f"target {target} is not system {self.system_id}")
            return False
        if self.autopilot.pilot_from_gcs_only:
            if not self.accept_any_gcs and src != self.gcs_system_id:
                self._ignore(f"sender system {src} is not the GCS {self.gcs_system_id}")
                return False
        elif int(self._stored["COM_RC_IN_MODE"]) in _RC_IN_MODES_WITHOUT_JOYSTICK:
            self._ignore(f"COM_RC_IN_MODE {int(self._stored['COM_RC_IN_MODE'])} takes no joystick")
            return False
        return True

    # ------------------------------------------------------------------ messages
    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is not None:
            handler(msg)

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.type == mav2.MAV_TYPE_GCS:
            self.counters.gcs_heartbeats += 1
            self.counters.last_heartbeat_from = (msg.get_srcSystem(), msg.get_srcComponent())

    def _on_manual_control(self, msg: Any) -> None:
        if not self._pilot_allowed(msg, msg.target):
            return
        if msg.z < 0:  # as ArduPilot: no negative thrust, the whole message is dropped
            self.counters.manual_control_negative_z += 1
            return
        self.counters.manual_control += 1
        with self._lock:
            self.model.set_pilot_input(msg.x / 1000, msg.y / 1000, msg.z / 1000, msg.r / 1000)
            self.gimbal.manual_control(msg)

    def _on_rc_channels_override(self, msg: Any) -> None:
        if not self._pilot_allowed(msg, msg.target_system):
            return
        self.counters.rc_override += 1
        with self._lock:
            self.gimbal.rc_override(msg)
        # Default ArduPilot/PX4 AETR: ch1 roll, ch2 pitch (reversed: low PWM = forward),
        # ch3 throttle, ch4 yaw. 0 / 65535 leave that axis as it was.
        pilot = self.model.pilot

        def centred(pwm: int, old: float, sign: float = 1.0) -> float:
            return old if pwm in (0, 65535) else sign * (pwm - 1500) / 500.0

        throttle = pilot.throttle
        if msg.chan3_raw not in (0, 65535):
            throttle = (msg.chan3_raw - 1000) / 1000.0
        with self._lock:
            self.model.set_pilot_input(
                centred(msg.chan2_raw, pilot.pitch, -1.0),
                centred(msg.chan1_raw, pilot.roll),
                throttle,
                centred(msg.chan4_raw, pilot.yaw),
            )

    def _on_gimbal_manager_set_pitchyaw(self, msg: Any) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            with self._lock:
                self.gimbal.set_pitchyaw(msg.pitch, msg.yaw, msg.pitch_rate, msg.yaw_rate)

    def _cmd_gimbal_pitchyaw(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        # MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW: angles and rates in degrees (NaN: not given).
        with self._lock:
            self.gimbal.set_pitchyaw(*(math.radians(v) for v in p[:4]))
        self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)

    def _cmd_payload(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        # A servo or a camera shot: nothing to move here; taken and recorded.
        with self._lock:
            self.gimbal.payload_commands.append((cmd, p))
        self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)

    def _on_command_long(self, msg: Any) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            params = (
                msg.param1,
                msg.param2,
                msg.param3,
                msg.param4,
                msg.param5,
                msg.param6,
                msg.param7,
            )
            self._command(msg, msg.command, params)

    def _on_command_int(self, msg: Any) -> None:
        if self._for_us(msg.target_system, msg.target_component):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x, msg.y, msg.z)
            self._command(msg, msg.command, params)

    def _on_set_mode(self, msg: Any) -> None:
        if msg.target_system != self.system_id:
            return
        mode = self.autopilot.mode_from_custom(msg.custom_mode)
        number = msg.custom_mode if self.autopilot.name == ARDUPILOT else None
        result, text = self._set_mode(mode, number, f"custom_mode {msg.custom_mode:#x}")
        # PX4 and ArduPilot acknowledge SET_MODE as the command it stands for.
        self._reply(msg, mav2.MAV_CMD_DO_SET_MODE, result, text)

    def _on_param_request_list(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            for index, spec in enumerate(self.autopilot.params):
                self._send_param(spec, index)

    def _on_param_request_read(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        specs = self.autopilot.params
        if 0 <= msg.param_index < len(specs):
            self._send_param(specs[msg.param_index], msg.param_index)
        elif msg.param_index < 0 and msg.param_id in self._specs:
            spec = self._specs[msg.param_id]
            self._send_param(spec, specs.index(spec))
        # else: an unknown name; PX4 and ArduPilot do not answer either (the GCS times out)

    def _on_param_set(self, msg: Any) -> None:
        if not self._for_us(msg.target_system) or msg.param_id not in self._specs:
            return
        spec = self._specs[msg.param_id]
        self._set_param(spec, self.autopilot.decode_param(spec, msg.param_value))
        self._send_param(spec, self.autopilot.params.index(spec))

    def _on_mission_request_list(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            mav = self._conn.mav
            self._send(
                mav.mission_count_encode(
                    msg.get_srcSystem(), msg.get_srcComponent(), 0, msg.mission_type
                )
            )

    def _on_mission_count(self, msg: Any) -> None:
        # An upload. This vehicle flies no missions: an empty plan is fine, anything else not.
        if self._for_us(msg.target_system):
            result = mav2.MAV_MISSION_ACCEPTED if msg.count == 0 else mav2.MAV_MISSION_UNSUPPORTED
            self._mission_ack(msg, result)

    def _on_mission_clear_all(self, msg: Any) -> None:
        if self._for_us(msg.target_system):
            self._mission_ack(msg, mav2.MAV_MISSION_ACCEPTED)

    def _mission_ack(self, msg: Any, result: int) -> None:
        self._send(
            self._conn.mav.mission_ack_encode(
                msg.get_srcSystem(), msg.get_srcComponent(), result, msg.mission_type
            )
        )

    def _on_request_data_stream(self, msg: Any) -> None:
        if not self._for_us(msg.target_system):
            return
        if msg.req_stream_id == mav2.MAV_DATA_STREAM_ALL:
            names = [n for group in _STREAM_GROUPS.values() for n in group]
        else:
            names = list(_STREAM_GROUPS.get(msg.req_stream_id, ()))
        on = msg.start_stop and msg.req_message_rate > 0
        for name in names:
            self._intervals[name] = 1.0 / msg.req_message_rate if on else 0.0

    def _on_ping(self, msg: Any) -> None:
        if msg.target_system == 0 and msg.target_component == 0:  # a request, not an answer
            self._send(
                self._conn.mav.ping_encode(
                    msg.time_usec, msg.seq, msg.get_srcSystem(), msg.get_srcComponent()
                )
            )

    def _on_timesync(self, msg: Any) -> None:
        if msg.tc1 == 0:  # a request: answer with our clock
            self._send(self._conn.mav.timesync_encode(time.monotonic_ns(), msg.ts1))

    def _on_file_transfer_protocol(self, msg: Any) -> None:
        """No MAVFTP here: a NAK "unknown command" for every request, as a PX4 built without
        FTP answers, so a client (MAVProxy's parameter download) gives up at once and falls back
        to the parameter protocol instead of retrying."""
        if not self._for_us(msg.target_system, msg.target_component):
            return
        self.counters.ftp_requests += 1
        seq, session, opcode = _FTP_HEADER.unpack_from(bytes(msg.payload[:12]))[:3]
        header = _FTP_HEADER.pack((seq + 1) & 0xFFFF, session, _FTP_NAK, 1, opcode, 0, 0, 0)
        payload = [*header, _FTP_ERR_UNKNOWN_COMMAND]
        payload += [0] * (251 - len(payload))
        self._send(
            self._conn.mav.file_transfer_protocol_encode(
                0, msg.get_srcSystem(), msg.get_srcComponent(), payload
            )
        )

    # ------------------------------------------------------------------ commands
    def _command(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        """Every command gets a COMMAND_ACK; the ones this vehicle does not know, UNSUPPORTED."""
        self.counters.commands += 1
        handler = _COMMANDS.get(cmd)
        if handler is None:
            self.counters.unsupported_commands += 1
            self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)
            return
        handler(self, msg, cmd, p)

    def _cmd_arm_disarm(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        force = round(_param(p[1])) == FORCE_DISARM_MAGIC
        with self._lock:
            if _param(p[0]) >= 0.5:
                result, text = self.model.arm(force)
                if self.model.arm_refusal:
                    result, text = self.autopilot.arm_refusal(
                        self.model.arm_refusal, result, text
                    )
            else:
                result, text = self.model.disarm(force)
        self._reply(msg, cmd, result, text)

    def _cmd_set_mode(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        base = _param(p[0])
        if not int(base) & mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._reply(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED, "Only custom modes are supported")
            return
        mode, number = self.autopilot.mode_from_command(_param(p[1], -1.0), _param(p[2]))
        described = self.autopilot.describe_request(_param(p[1], -1.0), _param(p[2]))
        result, text = self._set_mode(mode, number, described)
        self._reply(msg, cmd, result, text)

    def _set_mode(self, mode: str | None, number: int | None, asked: str) -> tuple[int, str]:
        if mode is None:
            choices = ", ".join(self.autopilot.labels())
            return mav2.MAV_RESULT_UNSUPPORTED, f"Mode {asked} not available here (use {choices})"
        with self._lock:
            result, text = self.model.set_mode(mode)
            now_in = self.model.mode
        if result == mav2.MAV_RESULT_ACCEPTED:
            self._mode_number = number
            label = self.autopilot.label(now_in, number)
            self.counters.modes_set.append(label)
            text = f"Mode {label}"
        return result, text

    def _cmd_takeoff(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        home_alt = self.model.p.home_alt_m
        with self._lock:
            if self.autopilot.takeoff_needs_hold_mode and self.model.mode != LOITER:
                result, text = mav2.MAV_RESULT_FAILED, "Takeoff: switch to GUIDED first"
            elif self.autopilot.name == ARDUPILOT:  # param7: metres above home
                result, text = self.model.takeoff(_param(p[6], self.model.p.takeoff_alt_m))
            else:  # PX4: param7 is AMSL; NaN means MIS_TAKEOFF_ALT
                wanted = _param(p[6], home_alt + self.model.p.takeoff_alt_m) - home_alt
                result, text = self.model.takeoff(wanted)
        self._reply(msg, cmd, result, text)

    def _cmd_land(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        with self._lock:
            result, text = self.model.land()
        self._reply(msg, cmd, result, text)

    def _cmd_set_message_interval(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        name = _MSG_IDS.get(round(_param(p[0], -1)))
        if name is None:
            self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)
            return
        interval_us = _param(p[1])
        if interval_us == 0:
            self._intervals[name] = _DEFAULT_INTERVALS_S[name]
        elif interval_us < 0:
            self._intervals[name] = 0.0  # disabled
        else:
            self._intervals[name] = max(0.004, interval_us / 1e6)
        self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)

    def _cmd_get_message_interval(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        msg_id = round(_param(p[0], -1))
        name = _MSG_IDS.get(msg_id)
        if name is None:
            self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)
            return
        self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
        interval = self._intervals[name]
        interval_us = round(interval * 1e6) if interval > 0 else -1
        self._send(self._conn.mav.message_interval_encode(msg_id, interval_us))

    def _cmd_request_message(self, msg: Any, cmd: int, p: tuple[float, ...]) -> None:
        wanted = {
            mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            mav2.MAV_CMD_GET_HOME_POSITION: mav2.MAVLINK_MSG_ID_HOME_POSITION,
            mav2.MAV_CMD_REQUEST_PROTOCOL_VERSION: _PROTOCOL_VERSION_ID,
        }.get(cmd)
        if wanted is None:
            wanted = round(_param(p[0], -1))
        if wanted == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
            self._send(self._autopilot_version())
        elif wanted == _PROTOCOL_VERSION_ID:
            self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
            self._send(_ProtocolVersion())
        elif wanted in _MSG_IDS:
            self._ack(msg, cmd, mav2.MAV_RESULT_ACCEPTED)
            name = _MSG_IDS[wanted]
            self._send(self._encode(name, self.state(), self._boot_ms(), self._conn.mav))
        else:
            self.counters.unsupported_commands += 1
            self._ack(msg, cmd, mav2.MAV_RESULT_UNSUPPORTED)

    def _reply(self, msg: Any, cmd: int, result: int, text: str) -> None:
        accepted = result == mav2.MAV_RESULT_ACCEPTED
        severity = mav2.MAV_SEVERITY_INFO if accepted else mav2.MAV_SEVERITY_CRITICAL
        self._statustext(severity, text)  # before the ack, as autopilots do
        self._ack(msg, cmd, result)

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self._send(
            self._conn.mav.command_ack_encode(
                command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def _statustext(self, severity: int, text: str) -> None:
        """One STATUSTEXT, or for more than 50 characters chunks sharing an `id` with rising
        `chunk_seq`, the last one holding a NUL (an empty chunk when the text fills them)."""
        data = text.encode()
        if len(data) <= STATUSTEXT_CHUNK:
            self._send(self._conn.mav.statustext_encode(severity, data))
            return
        text_id = next(self._text_ids)
        chunks = [data[i : i + STATUSTEXT_CHUNK] for i in range(0, len(data), STATUSTEXT_CHUNK)]
        if len(chunks[-1]) == STATUSTEXT_CHUNK:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self._send(self._conn.mav.statustext_encode(severity, chunk, text_id, seq))

    # ------------------------------------------------------------------ parameters
    def _param_value_of(self, spec: ParamSpec) -> float:
        if spec.field is not None:
            return getattr(self.model.p, spec.field) * spec.scale
        return self._stored[spec.name]

    def _send_param(self, spec: ParamSpec, index: int) -> None:
        wire = self.autopilot.encode_param(spec, self._param_value_of(spec))
        self._send(
            self._conn.mav.param_value_encode(
                spec.name.encode(), wire, spec.kind, len(self.autopilot.params), index
            )
        )

    def _set_param(self, spec: ParamSpec, value: float) -> None:
        if spec.field is not None:
            if value > 0 and math.isfinite(value):
                with self._lock:
                    self.model.p = replace(self.model.p, **{spec.field: value / spec.scale})
            return
        self._stored[spec.name] = value
        if spec.name == "MAV_GCS_SYSID" and 1 <= value <= 255:
            self.gcs_system_id = int(value)  # ArduPilot applies it at once

    # ------------------------------------------------------------------ telemetry
    def _boot_ms(self) -> int:
        return int((time.monotonic() - self._t0) * 1000) & 0xFFFFFFFF

    def _telemetry(self, now: float) -> None:
        armed = self.model.armed
        if armed != self._armed_sent:
            # A change of armed state goes out in a heartbeat at once, not at the next 1 Hz
            # one, so the cockpit's ARMED label follows an arm or disarm within a tick.
            self._armed_sent = armed
            self._next_due["HEARTBEAT"] = 0.0
        due = []
        for name, interval in self._intervals.items():
            if interval <= 0:
                continue
            due_at = self._next_due.get(name, 0.0)
            if now >= due_at - _DUE_SLACK_S:
                due.append(name)
                # From when it was due, not from this wake-up: a loop that woke a little
                # later last round than this one must not skip a round (ATTITUDE "at 50 Hz"
                # went out at ~37 Hz). Late by a whole interval (a stall, or the first one):
                # start again from now.
                following = due_at + interval
                self._next_due[name] = following if following > now else now + interval
        if not due:
            return  # most rounds of the 250 Hz physics loop: no snapshot to build
        state = self.state()
        boot_ms = self._boot_ms()
        mav = self._conn.mav
        self._send_batch([self._encode(name, state, boot_ms, mav) for name in due])

    def _autopilot_version(self) -> Any:
        zeros = [0] * 8
        return self._conn.mav.autopilot_version_encode(
            self.autopilot.capabilities,
            self.autopilot.flight_sw_version,
            0,
            0,
            0,
            zeros,
            zeros,
            zeros,
            0,
            0,
            0x5349_4D00 | self.system_id,  # uid: "SIM" and the system id, stable across runs
        )

    def _lat_lon(self, s: SimState) -> tuple[int, int]:
        p = self.model.p
        lat = p.home_lat + math.degrees(s.north / _EARTH_RADIUS_M)
        lon = p.home_lon + math.degrees(
            s.east / (_EARTH_RADIUS_M * math.cos(math.radians(p.home_lat)))
        )
        return round(lat * 1e7), round(lon * 1e7)

    def _heartbeat(self, s: SimState, mav: Any) -> Any:
        base = mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mav2.MAV_MODE_FLAG_STABILIZE_ENABLED
        if s.mode in MANUAL_MODES:
            base |= mav2.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        else:
            base |= mav2.MAV_MODE_FLAG_AUTO_ENABLED | mav2.MAV_MODE_FLAG_GUIDED_ENABLED
        if s.armed:
            base |= mav2.MAV_MODE_FLAG_SAFETY_ARMED
        status = mav2.MAV_STATE_ACTIVE if s.armed else mav2.MAV_STATE_STANDBY
        return mav.heartbeat_encode(
            mav2.MAV_TYPE_QUADROTOR,
            self.autopilot.mav_autopilot,
            base,
            self.autopilot.custom_mode(s.mode, self._mode_number),
            status,
        )

    def _encode(self, name: str, s: SimState, boot_ms: int, mav: Any) -> Any:
        p = self.model.p
        if name == "HEARTBEAT":
            return self._heartbeat(s, mav)
        if name == "SYS_STATUS":
            # Present, enabled and healthy; the pre-arm bit only once the model's checks pass
            # (and, in a stick mode, with manual control arriving), as PX4 reports it. MAVSDK's
            # is_armable and health_all_ok read exactly these.
            ready = s.armed or (s.mode != LAND and s.prearm_ok)
            health = _SENSORS if ready else _SENSORS & ~(mav2.MAV_SYS_STATUS_PREARM_CHECK)
            current = round(s.thrust_n * 100) if s.armed else 50  # cA, rough
            return mav.sys_status_encode(
                _SENSORS,
                _SENSORS,
                health,
                200,
                round(s.battery_v * 1000),
                current,
                s.battery_pct,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if name == "ATTITUDE":
            return mav.attitude_encode(
                boot_ms, s.roll, s.pitch, s.yaw, s.rollspeed, s.pitchspeed, s.yawspeed
            )
        if name == "GLOBAL_POSITION_INT":
            lat, lon = self._lat_lon(s)
            hdg = round(math.degrees(s.yaw) % 360 * 100) % 36000
            return mav.global_position_int_encode(
                boot_ms,
                lat,
                lon,
                round((p.home_alt_m + s.altitude) * 1000),
                round(s.altitude * 1000),
                round(s.vn * 100),
                round(s.ve * 100),
                round(s.vd * 100),
                hdg,
            )
        if name == "LOCAL_POSITION_NED":
            return mav.local_position_ned_encode(boot_ms, s.north, s.east, s.down, s.vn, s.ve, s.vd)
        if name == "VFR_HUD":
            speed = math.hypot(s.vn, s.ve)
            return mav.vfr_hud_encode(
                speed,
                speed,
                round(math.degrees(s.yaw) % 360) % 360,
                round(s.throttle_out * 100),
                p.home_alt_m + s.altitude,
                -s.vd,
            )
        if name == "HIGHRES_IMU":
            ax, ay, az = s.accel_body
            return mav.highres_imu_encode(
                int((time.monotonic() - self._t0) * 1e6),
                ax,
                ay,
                az,
                s.rollspeed,
                s.pitchspeed,
                s.yawspeed,
                0.2,
                0.0,
                0.4,
                1013.25,
                0.0,
                s.altitude,
                20.0,
                0x1FF,
            )
        if name == "EXTENDED_SYS_STATE":
            if s.landed:
                landed = mav2.MAV_LANDED_STATE_ON_GROUND
            elif s.mode == TAKEOFF:
                landed = mav2.MAV_LANDED_STATE_TAKEOFF
            elif s.mode == LAND:
                landed = mav2.MAV_LANDED_STATE_LANDING
            else:
                landed = mav2.MAV_LANDED_STATE_IN_AIR
            return mav.extended_sys_state_encode(mav2.MAV_VTOL_STATE_MC, landed)
        if name == "HOME_POSITION":
            return mav.home_position_encode(
                round(p.home_lat * 1e7),
                round(p.home_lon * 1e7),
                round(p.home_alt_m * 1000),
                0.0,
                0.0,
                0.0,
                [1.0, 0.0, 0.0, 0.0],
                0.0,
                0.0,
                0.0,
                int((time.monotonic() - self._t0) * 1e6),
            )
        if name == "GPS_RAW_INT":
            lat, lon = self._lat_lon(s)
            cog = round(math.degrees(math.atan2(s.ve, s.vn)) % 360 * 100) % 36000
            return mav.gps_raw_int_encode(
                int((time.monotonic() - self._t0) * 1e6),
                mav2.GPS_FIX_TYPE_3D_FIX,
                lat,
                lon,
                round((p.home_alt_m + s.altitude) * 1000),
                80,  # eph, cm
                120,
                round(math.hypot(s.vn, s.ve) * 100),
                cog,
                12,
            )
        if name == "ALTITUDE":
            amsl = p.home_alt_m + s.altitude
            return mav.altitude_encode(
                int((time.monotonic() - self._t0) * 1e6),
                amsl,
                amsl,
                s.altitude,
                s.altitude,
                s.altitude,  # flat ground at home height
                s.altitude,
            )
        if name == "SYSTEM_TIME":
            return mav.system_time_encode(int(time.time() * 1e6), boot_ms)
        if name == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            with self._lock:
                return self.gimbal.attitude_status(mav, boot_ms)
        # RC_CHANNELS: the pilot input as PWM on the AETR channels, once there was any.
        pilot = self.model.pilot
        aux = dict(self.gimbal.aux_pwm)
        unused = [aux.get(channel, 65535) for channel in range(5, 19)]
        count = max([4, *aux])
        if pilot.t_s is None:
            return mav.rc_channels_encode(boot_ms, 0, *([65535] * 18), 255)
        pwm = [
            round(1500 + 500 * pilot.roll),
            round(1500 - 500 * pilot.pitch),
            round(1000 + 1000 * pilot.throttle),
            round(1500 + 500 * pilot.yaw),
        ]
        return mav.rc_channels_encode(boot_ms, count, *pwm, *unused, 255)


_COMMANDS = {
    mav2.MAV_CMD_COMPONENT_ARM_DISARM: SimVehicle._cmd_arm_disarm,
    mav2.MAV_CMD_DO_SET_MODE: SimVehicle._cmd_set_mode,
    mav2.MAV_CMD_NAV_TAKEOFF: SimVehicle._cmd_takeoff,
    mav2.MAV_CMD_NAV_LAND: SimVehicle._cmd_land,
    mav2.MAV_CMD_SET_MESSAGE_INTERVAL: SimVehicle._cmd_set_message_interval,
    mav2.MAV_CMD_GET_MESSAGE_INTERVAL: SimVehicle._cmd_get_message_interval,
    mav2.MAV_CMD_REQUEST_MESSAGE: SimVehicle._cmd_request_message,
    mav2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: SimVehicle._cmd_request_message,
    mav2.MAV_CMD_GET_HOME_POSITION: SimVehicle._cmd_request_message,
    mav2.MAV_CMD_REQUEST_PROTOCOL_VERSION: SimVehicle._cmd_request_message,
    1000: SimVehicle._cmd_gimbal_pitchyaw,  # MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW
    mav2.MAV_CMD_DO_SET_SERVO: SimVehicle._cmd_payload,
    mav2.MAV_CMD_IMAGE_START_CAPTURE: SimVehicle._cmd_payload,
    mav2.MAV_CMD_DO_DIGICAM_CONTROL: SimVehicle._cmd_payload,
}


class _ProtocolVersion(mav2.MAVLink_message):
    """PROTOCOL_VERSION (id 300), which this pymavlink's dialects lack: MAVLink 2 (200) only,
    down to 100; no spec / library hashes (all zero, as the spec allows)."""

    id = _PROTOCOL_VERSION_ID
    msgname = "PROTOCOL_VERSION"
    crc_extra = 217  # from its definition in common.xml
    unpacker = struct.Struct("<HHH8B8B")

    def __init__(self) -> None:
        super().__init__(_PROTOCOL_VERSION_ID, "PROTOCOL_VERSION")
        self.version, self.min_version, self.max_version = 200, 100, 200

    def pack(self, mav: Any, force_mavlink1: bool = False) -> bytes:
        payload = self.unpacker.pack(self.version, self.min_version, self.max_version, *[0] * 16)
        return self._pack(mav, self.crc_extra, payload, force_mavlink1=force_mavlink1)
