"""MAVLink 2 link to one vehicle, speaking as a ground control station (pymavlink).

It sends the pilot's commands (MANUAL_CONTROL or RC_CHANNELS_OVERRIDE) under a send policy, a
1 Hz GCS heartbeat and arm / disarm / mode commands with retries, and turns telemetry into an
immutable `VehicleState` snapshot. Threads: the caller's (`submit`: the immediate, low-latency
send), `mavlink-rx` (blocking receive with a short timeout: telemetry, acks, link up) and
`mavlink-timer` (deferred and keepalive sends, fixed-rate ticks, heartbeats, command retries,
link lost).

It must never: make `submit()` wait on the receive side, the GUI or the disk; let a malformed
datagram raise out of the receive loop; import Qt.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import select
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.types import CENTRED_ROLES, ROLES, ControlFrame, FrameResult, StatusText, VehicleState

log = logging.getLogger(__name__)

MANUAL_CONTROL = "manual-control"
RC_OVERRIDE = "rc-override"
PROTOCOLS = (MANUAL_CONTROL, RC_OVERRIDE)
SEND_MODES = ("on-change", "fixed")

LINK_LOST_AFTER_S = 3.0
HEARTBEAT_PERIOD_S = 1.0
DEFAULT_TARGET_SYSTEM = (
    1  # MANUAL_CONTROL target before any vehicle heartbeat (ArduPilot/PX4 default)
)
DEFAULT_TARGET_COMPONENT = 1
FORCE_DISARM_MAGIC = 21196  # param2 of MAV_CMD_COMPONENT_ARM_DISARM: disarm even in the air
STATUSTEXT_KEEP = 20
LATENCY_WINDOW = 2000
# stats() recomputes its figures at most this often (a 60 Hz GUI calls it every frame).
STATS_MAX_AGE_NS = 50_000_000
_READ_SIZE = 4096
_RX_TIMEOUT_S = 0.1
_TIMER_MAX_WAIT_S = 0.05
_ACK_TEXT_GRACE_NS = 200_000_000  # after an ack, wait this long for the STATUSTEXT explaining it
_URL_HELP = "use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial DEVICE,BAUD"

_RESULT_WORDS = {
    mavlink2.MAV_RESULT_ACCEPTED: "accepted",
    mavlink2.MAV_RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
    mavlink2.MAV_RESULT_DENIED: "denied",
    mavlink2.MAV_RESULT_UNSUPPORTED: "not supported",
    mavlink2.MAV_RESULT_FAILED: "failed",
    mavlink2.MAV_RESULT_IN_PROGRESS: "in progress",
    6: "cancelled",  # MAV_RESULT_CANCELLED, newer than this pymavlink
}
_AUTOPILOTS = {
    mavlink2.MAV_AUTOPILOT_PX4: "px4",
    mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA: "ardupilot",
    mavlink2.MAV_AUTOPILOT_GENERIC: "generic",
}
_NOT_VEHICLES = frozenset(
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


class LinkError(ValueError):
    """A connection string or setting the link cannot use; the message says what to write."""


@dataclass(frozen=True, slots=True)
class SendPolicy:
    """When stick commands go on the wire.

    "on-change": send each new frame at once unless the previous send was less than
    1/rate_cap_hz ago (then the newest frame goes out at that deadline); resend the latest frame
    at keepalive_hz while nothing changes (0 = no keepalive). "fixed": the latest frame at
    exactly fixed_hz (QGroundControl's default is 25 Hz)."""

    mode: str = "on-change"
    rate_cap_hz: float = 250.0
    keepalive_hz: float = 50.0
    fixed_hz: float = 25.0

    def __post_init__(self) -> None:
        if self.mode not in SEND_MODES:
            raise LinkError(f"send mode {self.mode!r} unknown: use one of {', '.join(SEND_MODES)}")
        if not (self.rate_cap_hz > 0 and math.isfinite(self.rate_cap_hz)):
            raise LinkError(f"rate cap {self.rate_cap_hz} Hz: must be a positive number")
        if not (self.keepalive_hz >= 0 and math.isfinite(self.keepalive_hz)):
            raise LinkError(f"keepalive {self.keepalive_hz} Hz: must be 0 (off) or positive")
        if self.mode == "fixed" and not (self.fixed_hz > 0 and math.isfinite(self.fixed_hz)):
            raise LinkError(f"fixed rate {self.fixed_hz} Hz: must be a positive number")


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


@dataclass(frozen=True, slots=True)
class LinkStats:
    frames_sent: int = 0
    keepalives_sent: int = 0
    send_rate_hz: float = 0.0
    latency_p50_ms: float | None = None
    latency_p99_ms: float | None = None
    latency_max_ms: float | None = None
    bad_datagrams: int = 0
    link_up: bool = False
    last_error: str = ""
    frames_superseded: int = 0
    frames_stopped: int = 0
    heartbeats_sent: int = 0
    messages_received: int = 0
    vehicle_system_id: int = 0


@dataclass(frozen=True, slots=True)
class CommandResult:
    """Outcome of a vehicle command, in words ("arming denied: throttle not at zero").

    `result` is the MAV_RESULT of the ack, None when none came (or not yet: `pending`)."""

    ok: bool
    text: str
    result: int | None = None
    pending: bool = False


class CommandHandle:
    """A command in flight; `wait(timeout)` blocks the caller (never the link) for the answer."""

    def __init__(self, name: str) -> None:
        self.name = name
        self._done = threading.Event()
        self._result: CommandResult | None = None

    @property
    def done(self) -> bool:
        return self._done.is_set()

    @property
    def result(self) -> CommandResult | None:
        return self._result

    def wait(self, timeout: float | None = None) -> CommandResult:
        if self._done.wait(timeout):
            assert self._result is not None
            return self._result
        return CommandResult(False, f"{self.name}: still waiting for the vehicle", pending=True)

    def _resolve(self, result: CommandResult) -> bool:
        if self._done.is_set():
            return False
        self._result = result
        self._done.set()
        return True


@dataclass(slots=True)
class _Command:
    name: str  # "arm", "disarm", "force_disarm", "set_mode"
    verb: str  # "arming", "mode LAND", ...
    command: int
    params: tuple[float, ...]
    handle: CommandHandle
    attempts_left: int
    interval_ns: int
    t_first_ns: int
    next_send_ns: int
    attempts: int = 0
    ack_result: int | None = None
    t_ack_ns: int = 0
    until_disarmed: bool = False


def _is_decimal(text: str) -> bool:
    return text.isascii() and text.isdigit() and len(text) <= 10


def parse_connection(url: str) -> tuple[str, int]:
    """Check a pymavlink connection string; returns (device, baud). Raises LinkError."""
    if not isinstance(url, str) or not url.strip():
        raise LinkError(f"MAVLink connection string is empty: {_URL_HELP}")
    url = url.strip()
    for prefix in ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:"):
        if url.startswith(prefix):
            host, sep, port = url[len(prefix) :].rpartition(":")
            # isascii: str.isdigit() accepts '²' and '٣', which int() refuses.
            if not sep or not host or not _is_decimal(port) or int(port) > 65535:
                raise LinkError(f"MAVLink connection {url!r}: expected {prefix}HOST:PORT")
            return url, 0
    if ":" in url and not url.startswith("/"):
        raise LinkError(f"MAVLink connection {url!r}: unknown kind, {_URL_HELP}")
    device, sep, baud = url.rpartition(",")
    if not sep:
        device, baud = url, "115200"
    if not _is_decimal(baud) or int(baud) <= 0:
        raise LinkError(f"MAVLink connection {url!r}: baud {baud!r} is not a number, {_URL_HELP}")
    if os.path.isfile(device):
        raise LinkError(
            f"MAVLink connection {url!r}: {device} is a regular file, not a serial port"
        )
    return device, int(baud)


def open_mavlink2(url: str, *, source_system: int, source_component: int) -> Any:
    """A pymavlink connection that speaks MAVLink 2 (0xFD frames) with the ardupilotmega dialect,
    whatever dialect / version pymavlink was imported with elsewhere. Raises LinkError, OSError."""
    device, baud = parse_connection(url)
    if not 1 <= source_system <= 255 or not 0 <= source_component <= 255:
        raise LinkError(
            f"MAVLink ids {source_system}/{source_component}: system 1..255, comp 0..255"
        )
    if baud:
        conn = mavutil.mavlink_connection(
            device, baud=baud, source_system=source_system, source_component=source_component
        )
    else:
        conn = mavutil.mavlink_connection(
            device,
            source_system=source_system,
            source_component=source_component,
            autoreconnect=device.startswith("tcp:"),
            retries=1,
        )
    # Our own MAVLink 2 encoder/decoder: independent of pymavlink's global dialect state.
    conn.mav = mavlink2.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False  # no auto-switch of pymavlink's global protocol version
    return conn


def reset_parser(mav: Any) -> None:
    """Forget a partial message: over UDP each datagram stands alone, so garbage with a bogus
    length must not swallow the next datagram."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink2.HEADER_LEN_V1 + 2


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


def statustext_detail(text: str) -> str:
    """'Arm: Throttle too high' -> 'throttle too high' (the reason, ready to follow a verb)."""
    detail = _STATUSTEXT_PREFIX.sub("", text.strip())
    if len(detail) > 1 and detail[0].isupper() and not detail[1].isupper():
        detail = detail[0].lower() + detail[1:]
    return detail


def px4_mode_names() -> list[str]:
    return sorted(mavutil.px4_map)


def mode_params(name: str, autopilot: str, mav_type: int) -> tuple[float, float, float]:
    """MAV_CMD_DO_SET_MODE params 1..3 for a mode name. Raises LinkError listing valid names."""
    key = name.strip().upper()
    if autopilot == "px4":
        key = key.removeprefix("AUTO.")
        entry = mavutil.px4_map.get(key)
        if entry is None:
            raise LinkError(f"PX4 has no mode {name!r}: use one of {', '.join(px4_mode_names())}")
        base, main, sub = entry
        return float(base), float(main), float(sub)
    mapping = mavutil.mode_mapping_byname(mav_type) or {}
    if key not in mapping:
        valid = ", ".join(sorted(mapping)) or "(none known for this vehicle type)"
        raise LinkError(f"the vehicle has no mode {name!r}: use one of {valid}")
    return float(mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(mapping[key]), 0.0


def _percentile(sorted_values: list[int], q: float) -> float:
    index = min(len(sorted_values) - 1, max(0, math.ceil(q * len(sorted_values)) - 1))
    return sorted_values[index] / 1e6


Listener = Callable[[str, Any], None]


class MavlinkLink:
    """GCS side of one MAVLink connection. See the module docstring for the threads."""

    def __init__(
        self,
        url: str,
        *,
        system_id: int = 255,
        component_id: int = 190,
        protocol: str = MANUAL_CONTROL,
        policy: SendPolicy | None = None,
        rc_map: RcChannelMap | dict[str, int] | None = None,
        on_result: Callable[[FrameResult], None] | None = None,
        link_lost_after_s: float = LINK_LOST_AFTER_S,
        command_retry_s: float = 0.5,
        command_attempts: int = 5,
    ) -> None:
        if protocol not in PROTOCOLS:
            raise LinkError(f"protocol {protocol!r} unknown: use one of {', '.join(PROTOCOLS)}")
        parse_connection(url)
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.protocol = protocol
        self.policy = policy or SendPolicy()
        if rc_map is None:
            self.rc_map = RcChannelMap()
        elif isinstance(rc_map, RcChannelMap):
            self.rc_map = rc_map
        else:
            self.rc_map = RcChannelMap.from_dict(rc_map)
        self._on_result = on_result
        self._lost_after_ns = int(link_lost_after_s * 1e9)
        self._retry_ns = int(command_retry_s * 1e9)
        self._attempts = command_attempts
        self._cap_ns = int(1e9 / self.policy.rate_cap_hz)
        self._keepalive_ns = int(1e9 / self.policy.keepalive_hz) if self.policy.keepalive_hz else 0
        self._fixed_ns = int(1e9 / self.policy.fixed_hz) if self.policy.mode == "fixed" else 0

        self._conn: Any = None
        self._mav: Any = None
        self._is_udp = url.startswith("udp")
        # _lock (a Condition): send-policy state only; held for a few attribute updates.
        self._cond = threading.Condition(threading.Lock())
        self._pending: ControlFrame | None = None
        self._pending_deadline_ns = 0
        self._last_sent: ControlFrame | None = None  # what keepalive / fixed ticks repeat
        self._last_send_ns = 0  # any stick datagram (keepalive timing)
        # A datagram carrying a new frame: the rate cap counts these only, so a keepalive never
        # makes the next real change wait for the cap period.
        self._last_change_ns = 0
        self._next_tick_ns = 0
        self._stop_gen = 0
        # _send_lock: pack + socket write + send counters (microseconds).
        self._send_lock = threading.Lock()
        self._frames_sent = 0
        self._keepalives = 0
        self._superseded = 0
        self._stopped = 0
        self._heartbeats = 0
        self._latencies: deque[int] = deque(maxlen=LATENCY_WINDOW)
        self._stats_cache: tuple[int, LinkStats] | None = None
        self._send_times: deque[int] = deque(maxlen=4096)
        self._last_error = ""
        # Receive side.
        self._state_lock = threading.Lock()
        self._vehicle = VehicleState()
        self._target = (DEFAULT_TARGET_SYSTEM, DEFAULT_TARGET_COMPONENT)
        self._vehicle_known = False
        self._mav_type = mavlink2.MAV_TYPE_GENERIC
        self._last_vehicle_hb_ns = 0
        self._statustexts: deque[StatusText] = deque(maxlen=STATUSTEXT_KEEP)
        self._bad_datagrams = 0
        self._received = 0
        self._cmd_lock = threading.Lock()
        self._commands: dict[int, _Command] = {}
        self._listeners: list[Listener] = []
        self._closed = threading.Event()
        self._threads: list[threading.Thread] = []
        self._next_heartbeat_ns = 0

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> MavlinkLink:
        """Open the connection and start the threads. Raises LinkError / OSError."""
        if self._conn is not None:
            return self
        self._conn = open_mavlink2(
            self.url, source_system=self.system_id, source_component=self.component_id
        )
        self._mav = self._conn.mav
        self._closed.clear()
        self._next_heartbeat_ns = time.monotonic_ns()
        for name, target in (("mavlink-rx", self._rx_loop), ("mavlink-timer", self._timer_loop)):
            thread = threading.Thread(target=target, name=name, daemon=True)
            thread.start()
            self._threads.append(thread)
        log.info(
            "MAVLink link on %s as system %d component %d",
            self.url,
            self.system_id,
            self.component_id,
        )
        return self

    def close(self) -> None:
        """Stop sending, stop the threads, close the socket; pending commands fail. Idempotent."""
        if self._conn is None:
            return
        self.stop_sending()
        self._closed.set()
        with self._cond:
            self._cond.notify_all()
        for thread in self._threads:
            if thread is not threading.current_thread():
                thread.join(timeout=1.0)
        self._threads.clear()
        with self._cmd_lock:
            commands = list(self._commands.values())
            self._commands.clear()
        for cmd in commands:
            self._finish(cmd, CommandResult(False, f"{cmd.verb}: link closed before an answer"))
        with self._send_lock:
            conn, self._conn = self._conn, None
        with contextlib.suppress(OSError):
            conn.close()
        with self._state_lock:
            self._vehicle = replace(self._vehicle, link_up=False)

    def __enter__(self) -> MavlinkLink:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def local_address(self) -> tuple[str, int] | None:
        """The UDP address our socket uses (for tests and diagnostics), None for others."""
        port = getattr(self._conn, "port", None)
        if self._is_udp and port is not None:
            with contextlib.suppress(OSError):
                host, number = port.getsockname()[:2]
                return str(host), int(number)
        return None

    def add_listener(self, callback: Listener) -> None:
        """callback(kind, detail) on a link thread: "link_up" (VehicleState), "link_lost"
        (seconds since the last heartbeat), "statustext" (StatusText), "command_result"
        ((name, CommandResult)). Keep it short; it runs on the receive / timer thread."""
        self._listeners = [*self._listeners, callback]

    def remove_listener(self, callback: Listener) -> None:
        self._listeners = [cb for cb in self._listeners if cb is not callback]

    # ------------------------------------------------------------------ stick commands
    def submit(self, frame: ControlFrame) -> None:
        """Hand over the newest frame; never blocks on the network or the receive side."""
        now = time.monotonic_ns()
        superseded: ControlFrame | None = None
        send_now = False
        with self._cond:
            gen = self._stop_gen
            if self._fixed_ns:
                superseded, self._pending = self._pending, frame
                if self._next_tick_ns == 0:
                    self._next_tick_ns = now
                    self._cond.notify()
            elif self._pending is None and now - self._last_change_ns >= self._cap_ns:
                # reserve the slot: concurrent submits defer
                self._last_send_ns = self._last_change_ns = now
                send_now = True
            else:
                superseded, self._pending = self._pending, frame
                self._pending_deadline_ns = self._last_change_ns + self._cap_ns
                self._cond.notify()
        if superseded is not None:
            self._count_superseded(superseded)
        if send_now:
            self._send_frame(frame, gen, keepalive=False)

    def stop_sending(self) -> None:
        """No stick datagram leaves after this returns (deferred, keepalive, fixed ticks
        included) until the next submit()."""
        with self._cond:
            self._stop_gen += 1
            dropped, self._pending = self._pending, None
            self._last_sent = None
            self._next_tick_ns = 0
        with self._send_lock:  # waits for a write in progress on another thread
            pass
        if dropped is not None:
            with self._send_lock:
                self._stopped += 1
            self._report(FrameResult(dropped, "stopped", protocol=self.protocol))

    def _count_superseded(self, frame: ControlFrame) -> None:
        with self._send_lock:
            self._superseded += 1
        self._report(FrameResult(frame, "superseded", protocol=self.protocol))

    def _payload(self, frame: ControlFrame) -> tuple[Any, dict[str, int]]:
        mav = self._mav
        if self.protocol == MANUAL_CONTROL:
            p = manual_control_payload(frame)
            msg = mav.manual_control_encode(
                self._target[0], p["x"], p["y"], p["z"], p["r"], p["buttons"], p.get("buttons2", 0)
            )
            return msg, p
        p = rc_override_payload(frame, self.rc_map)
        chans = [p.get(f"ch{n}", 0) for n in range(1, 19)]
        return mav.rc_channels_override_encode(self._target[0], self._target[1], *chans), p

    def _send_frame(self, frame: ControlFrame, gen: int, *, keepalive: bool) -> None:
        msg, payload = self._payload(frame)
        with self._send_lock:
            if gen != self._stop_gen or self._conn is None:
                sent = False
            else:
                sent = self._write(msg)
                t_sent = time.monotonic_ns()
                if sent:
                    self._send_times.append(t_sent)
                    if keepalive:
                        self._keepalives += 1
                    else:
                        self._frames_sent += 1
                        if frame.t_event_ns and frame.from_input:
                            self._latencies.append(t_sent - frame.t_event_ns)
            if not sent and not keepalive:
                self._stopped += 1
        if sent:
            with self._cond:
                if gen == self._stop_gen:
                    self._last_sent = frame
        if keepalive:
            return
        if sent:
            self._report(FrameResult(frame, "sent", t_sent, self.protocol, payload))
        else:
            self._report(FrameResult(frame, "stopped", protocol=self.protocol))

    def _write(self, msg: Any) -> bool:
        """Pack and write under _send_lock. False when the OS refused the write."""
        mav = self._mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        conn = self._conn
        if getattr(conn, "port", True) is None:  # TCP between reconnects: never block here
            self._last_error = "TCP connection down, reconnecting"
            return False
        try:
            try:
                conn.write(buf)
            except RuntimeError:
                # pymavlink's udpin client set changed under us (rx thread saw a new peer).
                conn.write(buf)
        except (OSError, RuntimeError) as exc:
            self._last_error = f"write to {self.url} failed: {exc}"
            return False
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        return True

    def _report(self, result: FrameResult) -> None:
        if self._on_result is None:
            return
        try:
            self._on_result(result)
        except Exception:  # the consumer's bug must not break sending; it is logged
            log.exception("on_result callback failed for frame %d", result.frame.seq)

    def _send_other(self, msg: Any) -> bool:
        with self._send_lock:
            if self._conn is None:
                return False
            return self._write(msg)

    # ------------------------------------------------------------------ timer thread
    def _timer_loop(self) -> None:
        while not self._closed.is_set():
            now = time.monotonic_ns()
            to_send: list[tuple[ControlFrame, int, bool]] = []
            with self._cond:
                gen = self._stop_gen
                if self._fixed_ns:
                    if self._next_tick_ns and now >= self._next_tick_ns:
                        if self._pending is not None:
                            to_send.append((self._pending, gen, False))
                            self._pending = None
                        elif self._last_sent is not None:
                            to_send.append((self._last_sent, gen, True))
                        self._next_tick_ns += self._fixed_ns
                        if self._next_tick_ns < now:  # fell behind: keep the period, skip ticks
                            self._next_tick_ns = now + self._fixed_ns
                elif self._pending is not None:
                    if now >= self._pending_deadline_ns:
                        to_send.append((self._pending, gen, False))
                        self._pending = None
                        self._last_send_ns = self._last_change_ns = now
                elif (
                    self._keepalive_ns
                    and self._last_sent is not None
                    and now - self._last_send_ns >= self._keepalive_ns
                ):
                    to_send.append((self._last_sent, gen, True))
                    self._last_send_ns = now
            for frame, frame_gen, keepalive in to_send:
                self._send_frame(frame, frame_gen, keepalive=keepalive)
            if now >= self._next_heartbeat_ns:
                self._send_heartbeat()
                self._next_heartbeat_ns = now + int(HEARTBEAT_PERIOD_S * 1e9)
            self._service_commands(now)
            self._check_link(now)
            with self._cond:
                wake = now + int(_TIMER_MAX_WAIT_S * 1e9)
                if self._fixed_ns and self._next_tick_ns:
                    wake = min(wake, self._next_tick_ns)
                elif self._pending is not None:
                    wake = min(wake, self._pending_deadline_ns)
                elif self._keepalive_ns and self._last_sent is not None:
                    wake = min(wake, self._last_send_ns + self._keepalive_ns)
                delay = (wake - time.monotonic_ns()) / 1e9
                if delay > 0 and not self._closed.is_set():
                    self._cond.wait(delay)

    def _send_heartbeat(self) -> None:
        msg = self._mav.heartbeat_encode(
            mavlink2.MAV_TYPE_GCS, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0, mavlink2.MAV_STATE_ACTIVE
        )
        if self._send_other(msg):
            with self._send_lock:
                self._heartbeats += 1

    def _check_link(self, now: int) -> None:
        with self._state_lock:
            if not self._vehicle.link_up or now - self._last_vehicle_hb_ns < self._lost_after_ns:
                return
            self._vehicle = replace(self._vehicle, link_up=False)
            silent_s = (now - self._last_vehicle_hb_ns) / 1e9
        log.warning("link lost: no heartbeat from system %d for %.1f s", self._target[0], silent_s)
        self._emit("link_lost", silent_s)

    def _emit(self, kind: str, detail: Any) -> None:
        for callback in self._listeners:
            try:
                callback(kind, detail)
            except Exception:  # a listener's bug must not stop the link threads; it is logged
                log.exception("link listener %r failed on %s", callback, kind)

    # ------------------------------------------------------------------ receive thread
    def _rx_loop(self) -> None:
        conn = self._conn
        fd = getattr(conn, "fd", None)
        while not self._closed.is_set():
            try:
                if fd is not None:
                    readable, _, _ = select.select([fd], [], [], _RX_TIMEOUT_S)
                    if not readable:
                        continue
                data = conn.recv(_READ_SIZE)
            except (OSError, ValueError) as exc:  # ValueError: fd closed by close()
                if self._closed.is_set():
                    return
                self._last_error = f"receive on {self.url} failed: {exc}"
                log.warning("%s", self._last_error)
                self._closed.wait(_RX_TIMEOUT_S)
                continue
            if not data:
                if fd is None:
                    self._closed.wait(0.005)
                continue
            self._handle_data(data)

    def _handle_data(self, data: bytes) -> None:
        mav = self._mav
        bad = False
        try:
            messages = mav.parse_buffer(data) or []
        except (mavlink2.MAVError, struct.error, ValueError, IndexError, TypeError) as exc:
            messages = []
            bad = True
            self._last_error = f"undecodable data on {self.url}: {exc}"
            reset_parser(mav)
        if self._is_udp and mav.buf_len() > 0:
            bad = True  # a datagram that ends inside a "message": garbage
            reset_parser(mav)
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                bad = True
                continue
            self._received += 1
            try:
                self._dispatch(msg, time.monotonic_ns())
            except (AttributeError, TypeError, ValueError, KeyError, UnicodeError) as exc:
                bad = True
                log.warning(
                    "ignored malformed %s from %d: %s", msg.get_type(), msg.get_srcSystem(), exc
                )
        if bad:
            self._bad_datagrams += 1

    def _dispatch(self, msg: Any, now: int) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, now)
            return
        if not self._vehicle_known or src != self._target[0]:
            return
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg, now)

    def _on_heartbeat(self, msg: Any, now: int) -> None:
        if msg.type in _NOT_VEHICLES or msg.autopilot == mavlink2.MAV_AUTOPILOT_INVALID:
            return  # another GCS, a gimbal, a companion computer
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        came_up = False
        with self._state_lock:
            if self._vehicle.link_up and (src, comp) != self._target:
                return  # a second vehicle: we stay on the first while it is alive
            if (src, comp) != self._target or not self._vehicle_known:
                log.info("vehicle found: system %d component %d", src, comp)
            self._target = (src, comp)
            self._vehicle_known = True
            self._mav_type = msg.type
            self._last_vehicle_hb_ns = now
            came_up = not self._vehicle.link_up
            armed = bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED)
            self._vehicle = replace(
                self._vehicle,
                link_up=True,
                system_id=src,
                component_id=comp,
                autopilot=_AUTOPILOTS.get(msg.autopilot, "unknown"),
                mode=mavutil.mode_string_v10(msg),
                armed=armed,
                t_heartbeat_ns=now,
            )
            state = self._vehicle
        if came_up:
            self._emit("link_up", state)
        if not armed:
            self._disarmed_seen(now)

    def _on_attitude(self, msg: Any, now: int) -> None:
        with self._state_lock:
            self._vehicle = replace(
                self._vehicle,
                roll=msg.roll,
                pitch=msg.pitch,
                yaw=msg.yaw,
                rollspeed=msg.rollspeed,
                pitchspeed=msg.pitchspeed,
                yawspeed=msg.yawspeed,
                t_attitude_ns=now,
            )

    def _on_global_position(self, msg: Any, now: int) -> None:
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
        with self._state_lock:
            self._vehicle = replace(self._vehicle, **changes)

    def _on_local_position(self, msg: Any, now: int) -> None:
        with self._state_lock:
            changes: dict[str, Any] = {"vx": msg.vx, "vy": msg.vy, "vz": msg.vz}
            if self._vehicle.lat is None:  # no GPS position: altitude from the local frame
                changes["alt_m"] = -msg.z
                changes["t_position_ns"] = now
            self._vehicle = replace(self._vehicle, **changes)

    def _on_vfr_hud(self, msg: Any, now: int) -> None:
        with self._state_lock:
            self._vehicle = replace(
                self._vehicle,
                groundspeed=msg.groundspeed,
                airspeed=msg.airspeed,
                climb=msg.climb,
                throttle_pct=float(msg.throttle),
                heading_deg=float(msg.heading),
            )

    def _on_sys_status(self, msg: Any, now: int) -> None:
        voltage = None if msg.voltage_battery in (0, 65535) else msg.voltage_battery / 1000.0
        remaining = None if msg.battery_remaining < 0 else int(msg.battery_remaining)
        with self._state_lock:
            self._vehicle = replace(
                self._vehicle, battery_voltage=voltage, battery_remaining=remaining
            )

    def _on_highres_imu(self, msg: Any, now: int) -> None:
        with self._state_lock:
            self._vehicle = replace(self._vehicle, accel_body=(msg.xacc, msg.yacc, msg.zacc))

    def _on_scaled_imu(self, msg: Any, now: int) -> None:
        g = 9.80665 / 1000.0  # mG -> m/s²
        accel = (msg.xacc * g, msg.yacc * g, msg.zacc * g)
        with self._state_lock:
            self._vehicle = replace(self._vehicle, accel_body=accel)

    def _on_statustext(self, msg: Any, now: int) -> None:
        text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
        entry = StatusText(now, int(msg.severity), text.rstrip("\x00").strip())
        with self._state_lock:
            self._statustexts.append(entry)
            self._vehicle = replace(self._vehicle, statustext=tuple(self._statustexts))
        log.info("vehicle says: %s", entry.text)
        self._emit("statustext", entry)
        with self._cmd_lock:
            waiting = [c for c in self._commands.values() if c.ack_result is not None]
        for cmd in waiting:
            self._finish_acked(cmd)

    def _on_command_ack(self, msg: Any, now: int) -> None:
        with self._cmd_lock:
            cmd = self._commands.get(msg.command)
            if cmd is None:
                return
            if msg.result == mavlink2.MAV_RESULT_IN_PROGRESS:
                cmd.next_send_ns = now + 10 * cmd.interval_ns  # it is working on it: stop nagging
                return
            if cmd.until_disarmed and msg.result != mavlink2.MAV_RESULT_ACCEPTED:
                return  # force disarm keeps going until accepted or disarmed
            cmd.ack_result = msg.result
            cmd.t_ack_ns = now
        if self._statustext_since(cmd.t_first_ns) is not None:
            self._finish_acked(cmd)

    _handlers: ClassVar[dict[str, Callable[[MavlinkLink, Any, int], None]]] = {
        "ATTITUDE": _on_attitude,
        "GLOBAL_POSITION_INT": _on_global_position,
        "LOCAL_POSITION_NED": _on_local_position,
        "VFR_HUD": _on_vfr_hud,
        "SYS_STATUS": _on_sys_status,
        "HIGHRES_IMU": _on_highres_imu,
        "SCALED_IMU": _on_scaled_imu,
        "STATUSTEXT": _on_statustext,
        "COMMAND_ACK": _on_command_ack,
    }

    # ------------------------------------------------------------------ commands
    def arm(self) -> CommandHandle:
        """MAV_CMD_COMPONENT_ARM_DISARM(1), retried until the vehicle acknowledges."""
        return self._command("arm", "arming", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0))

    def disarm(self, force: bool = False) -> CommandHandle:
        """Plain disarm (refused in the air by real autopilots) or force_disarm()."""
        if force:
            return self.force_disarm()
        return self._command(
            "disarm", "disarming", mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, 0.0)
        )

    def force_disarm(self) -> CommandHandle:
        """param2 = 21196: disarm even in the air. Sent now, repeated until accepted or the
        vehicle's heartbeat says disarmed. Non-blocking (the e-stop path calls it)."""
        return self._command(
            "force_disarm",
            "force disarm",
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
            (0.0, float(FORCE_DISARM_MAGIC)),
            interval_ns=200_000_000,
            attempts=50,
            until_disarmed=True,
        )

    def set_mode(self, name: str) -> CommandHandle:
        """MAV_CMD_DO_SET_MODE by name through pymavlink's maps (PX4: main/sub custom mode).

        Raises LinkError (a ValueError) listing the valid names for an unknown mode. Before any
        heartbeat the autopilot is unknown: the handle fails at once and says so."""
        state = self._vehicle
        verb = f"mode {name.strip().upper()}"
        if not self._vehicle_known:
            handle = CommandHandle("set_mode")
            result = CommandResult(False, f"{verb}: no vehicle heartbeat yet, autopilot unknown")
            handle._resolve(result)
            self._emit("command_result", ("set_mode", result))
            return handle
        p1, p2, p3 = mode_params(name, state.autopilot, self._mav_type)
        return self._command("set_mode", verb, mavlink2.MAV_CMD_DO_SET_MODE, (p1, p2, p3))

    def _command(
        self,
        name: str,
        verb: str,
        command: int,
        params: tuple[float, ...],
        *,
        interval_ns: int | None = None,
        attempts: int | None = None,
        until_disarmed: bool = False,
    ) -> CommandHandle:
        now = time.monotonic_ns()
        handle = CommandHandle(name)
        cmd = _Command(
            name=name,
            verb=verb,
            command=command,
            params=params + (0.0,) * (7 - len(params)),
            handle=handle,
            attempts_left=attempts or self._attempts,
            interval_ns=interval_ns or self._retry_ns,
            t_first_ns=now,
            next_send_ns=now,
            until_disarmed=until_disarmed,
        )
        with self._cmd_lock:
            old = self._commands.get(command)
            self._commands[command] = cmd
        if old is not None:
            self._finish(
                old, CommandResult(False, f"{old.verb}: replaced by a newer {name} request")
            )
        if self._conn is None:
            self._finish(cmd, CommandResult(False, f"{verb}: link not started"))
            return handle
        self._send_command(cmd, now)
        return handle

    def _send_command(self, cmd: _Command, now: int) -> None:
        msg = self._mav.command_long_encode(
            self._target[0], self._target[1], cmd.command, min(cmd.attempts, 255), *cmd.params
        )
        cmd.attempts += 1
        cmd.attempts_left -= 1
        cmd.next_send_ns = now + cmd.interval_ns
        self._send_other(msg)

    def _service_commands(self, now: int) -> None:
        with self._cmd_lock:
            commands = list(self._commands.values())
        for cmd in commands:
            if cmd.ack_result is not None:
                if now - cmd.t_ack_ns >= _ACK_TEXT_GRACE_NS:
                    self._finish_acked(cmd)
                continue
            if now < cmd.next_send_ns:
                continue
            if cmd.attempts_left > 0:
                self._send_command(cmd, now)
                continue
            last = self._statustext_since(cmd.t_first_ns)
            text = f"{cmd.verb}: no answer from system {self._target[0]} after {cmd.attempts} tries"
            if last is not None:
                text += f" (vehicle said: {last.text})"
            self._finish(cmd, CommandResult(False, text))

    def _statustext_since(self, t_ns: int) -> StatusText | None:
        texts = self._vehicle.statustext
        return texts[-1] if texts and texts[-1].t_ns >= t_ns else None

    def _finish_acked(self, cmd: _Command) -> None:
        result = cmd.ack_result
        assert result is not None
        word = _RESULT_WORDS.get(result, f"answered {result}")
        text = f"{cmd.verb} {word}"
        said = self._statustext_since(cmd.t_first_ns)
        if said is not None:
            text += f": {statustext_detail(said.text)}"
        self._finish(cmd, CommandResult(result == mavlink2.MAV_RESULT_ACCEPTED, text, result))

    def _disarmed_seen(self, now: int) -> None:
        with self._cmd_lock:
            cmd = self._commands.get(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM)
        if cmd is not None and cmd.until_disarmed and now > cmd.t_first_ns:
            self._finish(
                cmd,
                CommandResult(
                    True, "force disarm: vehicle reports disarmed", mavlink2.MAV_RESULT_ACCEPTED
                ),
            )

    def _finish(self, cmd: _Command, result: CommandResult) -> None:
        with self._cmd_lock:
            if self._commands.get(cmd.command) is cmd:
                del self._commands[cmd.command]
        if cmd.handle._resolve(result):
            (log.info if result.ok else log.warning)("%s", result.text)
            self._emit("command_result", (cmd.name, result))

    # ------------------------------------------------------------------ snapshots
    def vehicle(self) -> VehicleState:
        """The latest telemetry snapshot (immutable; replaced atomically)."""
        return self._vehicle

    def stats(self) -> LinkStats:
        """Counters and latency percentiles. Cheap to call at a GUI's refresh rate: the figures
        are recomputed at most every STATS_MAX_AGE_S, and the lock that submit() needs is held
        only to copy the raw numbers (sorting happens outside it)."""
        now = time.monotonic_ns()
        cached = self._stats_cache
        if cached is not None and now - cached[0] < STATS_MAX_AGE_NS:
            return cached[1]
        with self._send_lock:
            latencies = list(self._latencies)
            send_times = list(self._send_times)
            counts = (
                self._frames_sent,
                self._keepalives,
                self._superseded,
                self._stopped,
                self._heartbeats,
            )
        frames, keepalives, superseded, stopped, heartbeats = counts
        latencies.sort()
        recent = sum(1 for t in send_times if now - t <= 1_000_000_000)
        stats = LinkStats(
            frames_sent=frames,
            keepalives_sent=keepalives,
            send_rate_hz=float(recent),
            latency_p50_ms=_percentile(latencies, 0.50) if latencies else None,
            latency_p99_ms=_percentile(latencies, 0.99) if latencies else None,
            latency_max_ms=latencies[-1] / 1e6 if latencies else None,
            bad_datagrams=self._bad_datagrams,
            link_up=self._vehicle.link_up,
            last_error=self._last_error,
            frames_superseded=superseded,
            frames_stopped=stopped,
            heartbeats_sent=heartbeats,
            messages_received=self._received,
            vehicle_system_id=self._target[0] if self._vehicle_known else 0,
        )
        self._stats_cache = (now, stats)
        return stats
