"""MAVLink 2 link to one vehicle, speaking as a ground control station (pymavlink).

`MavlinkLink` composes the pieces of this package: the connection (`connection`), the stick
payload (`payload`), the send decisions (`send_policy`), command retries and acks (`commands`),
telemetry into an immutable `VehicleState` (`telemetry`) and the statistics (`stats`). It sends
the pilot's commands (MANUAL_CONTROL or RC_CHANNELS_OVERRIDE), a 1 Hz GCS heartbeat and arm /
disarm / mode commands. Threads: the caller's (`submit`: the immediate, low-latency send),
`mavlink-rx` (blocking receive with a short timeout: telemetry, acks, link up) and
`mavlink-timer` (deferred and keepalive sends, fixed-rate ticks, heartbeats, command retries,
link lost).

It must never: make `submit()` wait on the receive side, the GUI or the disk; let a malformed
datagram raise out of the receive loop; import Qt.
"""

from __future__ import annotations

import contextlib
import logging
import select
import struct
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link.commands import (
    FORCE_DISARM_MAGIC,
    CommandHandle,
    CommandQueue,
    CommandResult,
)
from app.core.link.connection import is_serial, open_mavlink2, parse_connection, reset_parser
from app.core.link.errors import LinkError
from app.core.link.payload import (
    MANUAL_CONTROL,
    PROTOCOLS,
    RcChannelMap,
    encode_manual_control,
    manual_control_payload,
    rc_override_payload,
)
from app.core.link.send_policy import (
    DEFAULT_RATE_CAP_HZ,
    SendPolicy,
    SendSchedule,
    fit_to_budget,
    radio_budget,
)
from app.core.link.signing import SignatureDrops, enable_signing
from app.core.link.stats import LATENCY_WINDOW, STATS_MAX_AGE_NS, LinkStats, percentile_ms
from app.core.link.telemetry import (
    AUTOPILOTS,
    REBOOT_STEP_MS,
    STATE_UPDATES,
    StatusTextAssembler,
    boot_time_ms,
    heartbeat_changes,
    hold_mode_name,
    is_vehicle_heartbeat,
    land_mode_name,
    mode_names,
    mode_params,
    resolve_mode_name,
)
from app.core.types import (
    FRESH_S,
    HEARTBEAT_FRESH_S,
    ControlFrame,
    FrameResult,
    HeardVehicle,
    StatusText,
    VehicleState,
)

log = logging.getLogger(__name__)

# Link lost (docs/safety.md "Freshness"): no message at all from the vehicle for this long. A
# vehicle that streams telemetry is given FRESH_S, one that only sends heartbeats (1 Hz) more.
LINK_LOST_AFTER_S = HEARTBEAT_FRESH_S
TELEMETRY_LOST_AFTER_S = FRESH_S
_STREAMING_NS = 2_000_000_000  # telemetry this close before its last message: it streams
_LAST_MESSAGE_STEP_NS = 50_000_000  # VehicleState.t_last_message_ns is this exact, at worst
HEARD_VEHICLES_KEEP_NS = 30_000_000_000  # a vehicle silent this long leaves the list
HEARTBEAT_PERIOD_S = 1.0
# ArduPilot sends no telemetry on a link until asked: its status (SYS_STATUS, whose pre-arm bit
# the authority waits on before arming), position, attitude and VFR_HUD, at these rates (Hz).
ARDUPILOT_STREAMS = (
    (mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (mavlink2.MAV_DATA_STREAM_POSITION, 5),
    (mavlink2.MAV_DATA_STREAM_EXTRA1, 10),
    (mavlink2.MAV_DATA_STREAM_EXTRA2, 5),
    (mavlink2.MAV_DATA_STREAM_EXTRA3, 2),
)
# Messages no stream group carries, asked one by one (MAV_CMD_SET_MESSAGE_INTERVAL, in µs):
# ArduCopter sends its mount's GIMBAL_DEVICE_ATTITUDE_STATUS only when asked (issue 22).
ARDUPILOT_MESSAGE_INTERVALS_US = (
    (mavlink2.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS, 100_000),  # 10 Hz
)
# MANUAL_CONTROL target before any vehicle heartbeat (ArduPilot/PX4 default; --target-system
# when given). The safety authority sends no sticks before a vehicle is known; only direct use
# of the link does. A target of 0 (broadcast) is never used: a vehicle's id is never 0.
DEFAULT_TARGET_SYSTEM = 1
DEFAULT_TARGET_COMPONENT = 1
STATUSTEXT_KEEP = 20
_READ_SIZE = 4096
_UDP_MAX = 65535
_RX_TIMEOUT_S = 0.1
_TIMER_MAX_WAIT_S = 0.05

Listener = Callable[[str, Any], None]


def _address(addr: tuple[str, int] | None) -> str:
    return f"{addr[0]}:{addr[1]}" if addr else "the link"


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
        signing_key: bytes | None = None,
        initial_mode: str | None = None,
        target_system: int | None = None,
        telemetry_lost_after_s: float = TELEMETRY_LOST_AFTER_S,
    ) -> None:
        if protocol not in PROTOCOLS:
            raise LinkError(f"protocol {protocol!r} unknown: use one of {', '.join(PROTOCOLS)}")
        _device, baud = parse_connection(url)
        if target_system is not None and not 0 < target_system < 256:
            raise LinkError(f"target system {target_system}: must be 1..255 (0 is broadcast)")
        # None: the first autopilot heard becomes the vehicle (and stays it for the run).
        self.target_system = target_system
        self.url = url
        self.system_id = system_id
        self.component_id = component_id
        self.protocol = protocol
        policy = policy or SendPolicy()
        if rc_map is None:
            self.rc_map = RcChannelMap()
        elif isinstance(rc_map, RcChannelMap):
            self.rc_map = rc_map
        else:
            self.rc_map = RcChannelMap.from_dict(rc_map)
        if signing_key is not None and len(signing_key) != 32:
            raise LinkError(f"signing key must be 32 bytes, got {len(signing_key)}")
        self._signing_key = signing_key
        # A serial link is a radio until proven otherwise: an automatic rate cap fits a budget.
        self.budget_bytes_per_s = radio_budget(baud) if is_serial(url) else None
        # The automatic cap counts the largest datagram seen so far: a frame with fields the
        # count did not have (MANUAL_CONTROL's aux1-6 with enabled_extensions, RC channels
        # above 8) refits it on the spot (`_count_datagram`), so the budget stays true.
        self._budget_policy = policy if policy.rate_cap_hz is None else None
        self._budget_shapes: dict[tuple[str, ...], int] = {}
        self.budget_frame_bytes = 0
        if policy.rate_cap_hz is None:
            if self.budget_bytes_per_s is not None:
                self.budget_frame_bytes = self._frame_bytes()
                policy = fit_to_budget(policy, self.budget_bytes_per_s, self.budget_frame_bytes)
            else:
                policy = replace(policy, rate_cap_hz=DEFAULT_RATE_CAP_HZ)
        self.policy = policy
        self._on_result = on_result
        self.initial_mode = initial_mode
        self._initial_mode_asked = False
        # (asked name, the autopilot's name) once the initial mode was requested, for callers
        # that attach their listener after start() and missed the "mode_request" event.
        self.mode_request: tuple[str, str] | None = None
        self._lost_after_ns = int(link_lost_after_s * 1e9)
        self._telemetry_lost_after_ns = int(telemetry_lost_after_s * 1e9)

        self._conn: Any = None
        self._mav: Any = None
        kind = url.strip().split(":", 1)[0]
        self._is_udp = kind.startswith("udp")
        # udpin / udpout: we read the socket ourselves to know who sent each datagram, and a
        # listener writes only to the vehicle (pymavlink's udpin writes to every past sender).
        self._own_udp = kind in ("udpin", "udp", "udpout")
        self._udp_listener = kind in ("udpin", "udp")
        self._vehicle_addr: tuple[str, int] | None = None  # where the vehicle's heartbeat came from
        self._peer_addr: tuple[str, int] | None = None  # last sender of valid MAVLink
        self._acks_ignored = 0
        self._signature_rejects = 0
        self.signature_drops = SignatureDrops()  # per sender; its first notice is emitted
        self._spoofs_ignored = 0
        # _cond: guards _schedule (the send-policy state); held for a few attribute updates.
        self._cond = threading.Condition(threading.Lock())
        self._schedule = SendSchedule(self.policy)
        # _send_lock: pack + socket write + send counters (microseconds).
        self._send_lock = threading.Lock()
        # (frame, target, message, payload) of the last new frame sent: its keepalives re-pack
        # that message (new sequence number) instead of encoding the frame again, so the timer
        # thread holds the GIL for less while the input thread may be waiting for it.
        self._last_encoded: tuple[ControlFrame, tuple[int, int], Any, dict[str, int]] | None = None
        self._frames_sent = 0
        self._keepalives = 0
        self._superseded = 0
        self._stopped = 0
        self._unchanged = 0
        self._heartbeats = 0
        self._latencies: deque[int] = deque(maxlen=LATENCY_WINDOW)
        self._stats_cache: tuple[int, LinkStats] | None = None
        self._send_times: deque[int] = deque(maxlen=4096)
        self._tx_bytes: deque[tuple[int, int]] = deque(maxlen=8192)  # (t, bytes) of every write
        self._last_error = ""
        # Receive side.
        self._state_lock = threading.Lock()
        self._vehicle = VehicleState()
        self._target = (target_system or DEFAULT_TARGET_SYSTEM, DEFAULT_TARGET_COMPONENT)
        self._vehicle_known = False
        self._mav_type = mavlink2.MAV_TYPE_GENERIC
        self._last_vehicle_hb_ns = 0
        self._last_vehicle_msg_ns = 0
        self._last_telemetry_ns = 0
        self._boot_ms: dict[str, int] = {}  # per message type: the vehicle's last time_boot_ms
        self._epoch = 0  # the vehicle's epoch (VehicleState.epoch); guarded by _cond for submit
        self._heard: dict[tuple[int, int], HeardVehicle] = {}
        self._statustexts: deque[StatusText] = deque(maxlen=STATUSTEXT_KEEP)
        self._chunks = StatusTextAssembler()
        self._bad_datagrams = 0
        self._received = 0
        self._commands = CommandQueue(
            send=self._send_command,
            emit=self._emit,
            statustexts=lambda: self._vehicle.statustext,
            target_system=lambda: self._target[0],
            retry_ns=int(command_retry_s * 1e9),
            attempts=command_attempts,
        )
        self._listeners: list[Listener] = []
        self._closed = threading.Event()
        self._threads: list[threading.Thread] = []
        self._next_heartbeat_ns = 0

    def _frame_bytes(self) -> int:
        """Bytes of one stick datagram at full deflection (MAVLink 2 trims trailing zeros, so
        this is the largest), signature included when signing."""
        mav = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        full = ControlFrame(1.0, 1.0, 1.0, 1.0, 0xFFFF_FFFF, 0, 0)
        if self.protocol == MANUAL_CONTROL:
            p = manual_control_payload(full)
            msg = encode_manual_control(mav, 255, p)
        else:
            p = rc_override_payload(full, self.rc_map)
            chans = [p.get(f"ch{n}", 0) for n in range(1, 19)]
            msg = mav.rc_channels_override_encode(255, 255, *chans)
        return len(msg.pack(mav)) + (13 if self._signing_key is not None else 0)

    def _datagram_bytes(self, p: dict[str, int]) -> int:
        """Bytes of the largest datagram with the fields of payload `p` (every field that is
        there at a non-zero value: MAVLink 2 trims only trailing zeros), signature included."""
        mav = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=self.component_id)
        if self.protocol == MANUAL_CONTROL:
            full = {key: (0xFFFF if key.startswith("buttons") else 1000) for key in p}
            full["enabled_extensions"] = p.get("enabled_extensions", 0) or 0
            msg = encode_manual_control(mav, 255, full)
        else:
            chans = [2000 if f"ch{n}" in p else 0 for n in range(1, 19)]
            msg = mav.rc_channels_override_encode(255, 255, *chans)
        return len(msg.pack(mav)) + (13 if self._signing_key is not None else 0)

    def _count_datagram(self, p: dict[str, int]) -> None:
        """On an automatic radio budget: a payload with fields not counted before (aux values,
        buttons2, higher RC channels) whose datagram is bigger refits the cap to it."""
        shape = tuple(p)
        if shape in self._budget_shapes:
            return
        size = self._datagram_bytes(p)
        self._budget_shapes[shape] = size
        if size <= self.budget_frame_bytes or self._budget_policy is None:
            return
        assert self.budget_bytes_per_s is not None
        policy = fit_to_budget(self._budget_policy, self.budget_bytes_per_s, size)
        with self._cond:
            self.budget_frame_bytes = size
            self.policy = policy
            self._schedule.retune(policy)
        log.info(
            "radio budget: stick datagrams now %d bytes (extension fields), rate cap %.0f Hz",
            size, policy.rate_cap_hz,
        )

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> MavlinkLink:
        """Open the connection and start the threads. Raises LinkError / OSError."""
        if self._conn is not None:
            return self
        self._conn = open_mavlink2(
            self.url, source_system=self.system_id, source_component=self.component_id
        )
        self._mav = self._conn.mav
        if self._signing_key is not None:
            enable_signing(self._mav, self._signing_key)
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
        self._commands.fail_all("link closed before an answer")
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
        ((name, CommandResult)), "heartbeat" (VehicleState, every heartbeat of the vehicle).
        Keep it short; it runs on the receive / timer thread."""
        self._listeners = [*self._listeners, callback]

    def remove_listener(self, callback: Listener) -> None:
        self._listeners = [cb for cb in self._listeners if cb is not callback]

    # ------------------------------------------------------------------ stick commands
    def submit(self, frame: ControlFrame, epoch: int | None = None) -> None:
        """Hand over the newest frame; never blocks on the network or the receive side.

        `epoch`: the vehicle epoch the frame is meant for (the one the operator engaged with).
        When the vehicle has changed since, the frame is dropped ("stopped"): no stick frame
        reaches a vehicle the operator did not engage with, whatever the caller saw last."""
        now = time.monotonic_ns()
        key = self._wire_key(frame)
        if self.budget_frame_bytes:
            self._count_datagram(key[2])
        with self._cond:
            # Checked under _cond: a vehicle change bumps the epoch and stops the schedule under
            # it too, so a frame either is refused here or its generation is already stale.
            if epoch is not None and epoch != self._epoch:
                action, superseded, wake = "wrong vehicle", None, False
            else:
                gen = self._schedule.gen
                action, superseded, wake = self._schedule.submit(frame, now, key)
            if wake:
                self._cond.notify()
        if action == "wrong vehicle":
            with self._send_lock:
                self._stopped += 1
            self._report(FrameResult(frame, "stopped", protocol=self.protocol))
            return
        if superseded is not None:
            self._count_superseded(superseded)
        if action == "send":
            self._send_frame(frame, gen, keepalive=False, payload=key[2])
        elif action == "unchanged":
            with self._send_lock:
                self._unchanged += 1
            self._report(FrameResult(frame, "unchanged", protocol=self.protocol, payload=key[2]))

    def _wire_key(self, frame: ControlFrame) -> tuple[Any, ...]:
        """What the datagram would carry: target and the integer payload (floats that round to
        the same integers are the same command)."""
        if self.protocol == MANUAL_CONTROL:
            p = manual_control_payload(frame)
        else:
            p = rc_override_payload(frame, self.rc_map)
        return (self._target, tuple(sorted(p.items())), p)

    def stop_sending(self) -> None:
        """No stick datagram leaves after this returns (deferred, keepalive, fixed ticks
        included) until the next submit()."""
        with self._cond:
            dropped = self._schedule.stop()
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

    def _payload(
        self, frame: ControlFrame, p: dict[str, int] | None = None
    ) -> tuple[Any, dict[str, int]]:
        """The message for `frame`; `p`: its payload dict when already computed (`_wire_key`)."""
        mav = self._mav
        if self.protocol == MANUAL_CONTROL:
            p = p if p is not None else manual_control_payload(frame)
            return encode_manual_control(mav, self._target[0], p), p
        p = p if p is not None else rc_override_payload(frame, self.rc_map)
        chans = [p.get(f"ch{n}", 0) for n in range(1, 19)]
        return mav.rc_channels_override_encode(self._target[0], self._target[1], *chans), p

    def _send_frame(
        self,
        frame: ControlFrame,
        gen: int,
        *,
        keepalive: bool,
        payload: dict[str, int] | None = None,
    ) -> None:
        target = self._target
        last = self._last_encoded
        if keepalive and last is not None and last[0] is frame and last[1] == target:
            msg, payload = last[2], last[3]  # a repeat: the message object packs with a new seq
        else:
            msg, payload = self._payload(frame, payload)
        with self._send_lock:
            if gen != self._schedule.gen or self._conn is None:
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
        if sent and not keepalive and self._target == target:
            self._last_encoded = (frame, target, msg, payload)
        with self._cond:
            if sent:
                self._schedule.sent(frame, gen)
            elif not keepalive and gen == self._schedule.gen:
                self._schedule.last_key = None  # not on the wire: the next frame must go out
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
            if self._udp_listener:
                dest = self._vehicle_addr or self._peer_addr
                if dest is None:
                    self._last_error = "nothing has sent MAVLink to our udpin port yet"
                    return False
                conn.port.sendto(buf, dest)
            else:
                conn.write(buf)
        except (OSError, RuntimeError) as exc:
            self._last_error = f"write to {self.url} failed: {exc}"
            return False
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(buf)
        self._tx_bytes.append((time.monotonic_ns(), len(buf)))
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
        max_wait_ns = int(_TIMER_MAX_WAIT_S * 1e9)
        while not self._closed.is_set():
            now = time.monotonic_ns()
            with self._cond:
                due = self._schedule.due(now)
            for item in due:
                self._send_frame(item.frame, item.gen, keepalive=item.keepalive)
            if now >= self._next_heartbeat_ns:
                self._send_heartbeat()
                self._next_heartbeat_ns = now + int(HEARTBEAT_PERIOD_S * 1e9)
            self._commands.service(now)
            for entry in self._chunks.expire(now):
                self._add_statustext(entry)
            self._check_link(now)
            with self._cond:
                wake = self._schedule.wake_ns(now, max_wait_ns)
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

    def _lost_after(self) -> int:
        """How long the vehicle may be silent (no message at all): FRESH_S for a vehicle that
        was streaming telemetry up to its last message, HEARTBEAT_FRESH_S for heartbeats only."""
        streams = (
            self._last_telemetry_ns > 0
            and self._last_telemetry_ns >= self._last_vehicle_msg_ns - _STREAMING_NS
        )
        return self._telemetry_lost_after_ns if streams else self._lost_after_ns

    def _check_link(self, now: int) -> None:
        with self._state_lock:
            if not self._vehicle.link_up or now - self._last_vehicle_msg_ns < self._lost_after():
                return
            self._vehicle = replace(self._vehicle, link_up=False)
            silent_s = (now - self._last_vehicle_msg_ns) / 1e9
        log.warning("link lost: no message from system %d for %.1f s", self._target[0], silent_s)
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
        sock = conn.port if self._own_udp else None
        while not self._closed.is_set():
            addr: tuple[str, int] | None = None
            try:
                if fd is not None:
                    readable, _, _ = select.select([fd], [], [], _RX_TIMEOUT_S)
                    if not readable:
                        continue
                if sock is not None:
                    try:
                        data, addr = sock.recvfrom(_UDP_MAX)
                    except (BlockingIOError, ConnectionRefusedError, InterruptedError):
                        continue  # ICMP "port unreachable" of a udpout peer not up yet
                else:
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
            self._handle_data(data, addr)

    def _handle_data(self, data: bytes, addr: tuple[str, int] | None = None) -> None:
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
                if "signature" in str(getattr(msg, "reason", "")):
                    self._signature_rejects += 1
                    said = self.signature_drops.note(msg.get_msgbuf(), addr)
                    if said is not None:
                        log.info("%s", said)
                        self._emit("notice", said)
                continue
            self._received += 1
            if addr is not None and self._peer_addr != addr:
                self._peer_addr = addr
            try:
                self._dispatch(msg, time.monotonic_ns(), addr)
            except (AttributeError, TypeError, ValueError, KeyError, UnicodeError) as exc:
                bad = True
                log.warning(
                    "ignored malformed %s from %d: %s", msg.get_type(), msg.get_srcSystem(), exc
                )
        if bad:
            self._bad_datagrams += 1

    def _dispatch(self, msg: Any, now: int, addr: tuple[str, int] | None = None) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, now, addr)
            return
        # Only the vehicle we fly speaks for it: its system id, from its address. (Unsigned,
        # anyone who can reach our port from that address and knows the ids can still lie;
        # docs/safety.md "What the link trusts".)
        if not self._vehicle_known or msg.get_srcSystem() != self._target[0]:
            return
        if addr != self._vehicle_addr:
            self._spoofs_ignored += 1
            return
        self._last_vehicle_msg_ns = now
        boot = boot_time_ms(msg)
        if boot is not None:
            last = self._boot_ms.get(kind)
            self._boot_ms[kind] = boot
            if last is not None and boot < last - REBOOT_STEP_MS:
                self._vehicle_changed(
                    f"system {self._target[0]} restarted (its time since boot went back from "
                    f"{last / 1000:.1f} s to {boot / 1000:.1f} s)",
                    now,
                )
        if now - self._vehicle.t_last_message_ns > _LAST_MESSAGE_STEP_NS:
            with self._state_lock:  # not per message: this snapshot is replaced at most 20 Hz
                self._vehicle = replace(self._vehicle, t_last_message_ns=now)
        if kind == "STATUSTEXT":
            self._on_statustext(msg, now)
        elif kind == "COMMAND_ACK":
            self._on_command_ack(msg, now)
        else:
            update = STATE_UPDATES.get(kind)
            if update is not None:
                self._last_telemetry_ns = now
                with self._state_lock:
                    v = self._vehicle
                    changes = update(msg, v, now)
                    heard = dict(v.t_heard)
                    for name in changes:
                        if not name.startswith("t_"):
                            heard[name] = now
                    self._vehicle = replace(v, **changes, t_heard=heard, t_last_message_ns=now)

    def _on_command_ack(self, msg: Any, now: int) -> None:
        """An ack counts only from the vehicle's own component and only when addressed to us.
        Acks without targets (MAVLink 1, or 0 = unset) come from the vehicle, which is checked
        above: behind a router every GCS sees every ack, and one for another GCS must never end
        our retries or be reported as our result."""
        target_system = getattr(msg, "target_system", 0) or 0
        target_component = getattr(msg, "target_component", 0) or 0
        if (
            msg.get_srcComponent() != self._target[1]
            or target_system not in (0, self.system_id)
            or target_component not in (0, self.component_id)
        ):
            self._acks_ignored += 1
            log.debug(
                "ignored COMMAND_ACK %d from %d/%d for %d/%d",
                msg.command,
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                target_system,
                target_component,
            )
            return
        self._commands.on_ack(msg.command, msg.result, now)

    def _on_heartbeat(self, msg: Any, now: int, addr: tuple[str, int] | None = None) -> None:
        if not is_vehicle_heartbeat(msg):
            return  # another GCS, a gimbal, a companion computer, system id 0
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        came_up = False
        change = ""
        with self._state_lock:
            heard = self._note_heard(msg, src, comp, addr, now)
            v = self._vehicle
            ours = self._vehicle_known and (src, comp) == self._target
            if ours and addr == self._vehicle_addr:
                pass  # the vehicle we fly
            elif self.target_system is not None and src != self.target_system:
                self._vehicle = replace(v, vehicles=heard)
                return  # another vehicle: listed, never flown
            elif self._vehicle_known and (not ours or v.link_up):
                # Our vehicle is alive (the same ids from elsewhere: a spoof, or a restart we
                # take once the old address fell silent), or another system: it is only listed.
                # Another system id becomes the vehicle only when the operator chooses it.
                if ours:
                    self._spoofs_ignored += 1
                self._vehicle = replace(v, vehicles=heard)
                return
            elif self._vehicle_known:
                # Ours went silent and now speaks from a new address: restarted, or a new link.
                change = (
                    f"system {src} now at {_address(addr)} (was {_address(self._vehicle_addr)})"
                )
            if not self._vehicle_known or change:
                log.info("vehicle found: system %d component %d at %s", src, comp, addr)
            first = not self._vehicle_known
            self._last_vehicle_hb_ns = now
            self._last_vehicle_msg_ns = now
            came_up = not v.link_up
            if first or change:
                with self._cond:
                    self._epoch += 1
                    dropped = self._schedule.stop()
                with self._send_lock:
                    self._vehicle_addr = addr
                    self._target = (src, comp)
                self._boot_ms.clear()
                self._vehicle_known = True
                epoch = self._epoch
            else:
                dropped = None
                epoch = v.epoch
            self._mav_type = msg.type
            self._vehicle = replace(
                v,
                **heartbeat_changes(msg, now),
                mav_type=msg.type,
                address=addr,
                epoch=epoch,
                change_reason=change or v.change_reason,
                vehicles=heard,
                t_last_message_ns=now,
                prearm_ok=None if change else v.prearm_ok,
            )
            state = self._vehicle
        if change:
            self._initial_mode_asked = False  # asked again of the new vehicle
            self._after_change(change, dropped)
        if (came_up or change) and state.autopilot == "ardupilot":
            self._request_streams()
        if came_up:
            self._emit("link_up", state)
        if (came_up or change) and self.initial_mode and not self._initial_mode_asked:
            self._initial_mode_asked = True
            self._ask_initial_mode(state)
        if not state.armed:
            self._commands.on_disarmed(now)
        self._emit("heartbeat", state)  # the authority's thread wakes for every vehicle fact

    def _request_streams(self) -> None:
        """Ask an ArduPilot vehicle for its telemetry (REQUEST_DATA_STREAM, as MAVProxy does),
        and for the messages no stream carries (MAV_CMD_SET_MESSAGE_INTERVAL: the gimbal's
        attitude). Sent once per vehicle, like the stream requests; the ack is not waited for."""
        for stream, rate_hz in ARDUPILOT_STREAMS:
            msg = self._mav.request_data_stream_encode(
                self._target[0], self._target[1], stream, rate_hz, 1
            )
            self._send_other(msg)
        for msg_id, interval_us in ARDUPILOT_MESSAGE_INTERVALS_US:
            msg = self._mav.command_long_encode(
                self._target[0],
                self._target[1],
                mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                float(msg_id),
                float(interval_us),
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
            )
            self._send_other(msg)

    def _note_heard(
        self, msg: Any, src: int, comp: int, addr: tuple[str, int] | None, now: int
    ) -> tuple[HeardVehicle, ...]:
        """Every autopilot heard (under _state_lock): the list the operator chooses from."""
        self._heard[(src, comp)] = HeardVehicle(
            system_id=src,
            component_id=comp,
            autopilot=AUTOPILOTS.get(msg.autopilot, "unknown"),
            mav_type=int(msg.type),
            armed=bool(msg.base_mode & mavlink2.MAV_MODE_FLAG_SAFETY_ARMED),
            address=addr,
            t_heard_ns=now,
        )
        old = [k for k, h in self._heard.items() if now - h.t_heard_ns > HEARD_VEHICLES_KEEP_NS]
        for key in old:
            del self._heard[key]
        return tuple(self._heard[k] for k in sorted(self._heard))

    def _vehicle_changed(self, reason: str, now: int) -> None:
        """A reboot seen in the telemetry (receive thread): a new epoch, sticks stopped."""
        with self._state_lock:
            with self._cond:
                self._epoch += 1
                dropped = self._schedule.stop()
            self._boot_ms.clear()
            self._vehicle = replace(
                self._vehicle, epoch=self._epoch, change_reason=reason, prearm_ok=None
            )
        self._initial_mode_asked = False
        self._after_change(reason, dropped)
        state = self._vehicle
        if self.initial_mode:
            self._initial_mode_asked = True
            self._ask_initial_mode(state)

    def _after_change(self, reason: str, dropped: ControlFrame | None) -> None:
        """What a vehicle change does outside the state lock: the dropped frame is reported,
        every command in flight to the old vehicle ends (never retried to the new one), and
        listeners hear "vehicle_changed"."""
        log.warning("vehicle changed: %s", reason)
        if dropped is not None:
            with self._send_lock:
                self._stopped += 1
            self._report(FrameResult(dropped, "stopped", protocol=self.protocol))
        self._commands.fail_all(f"vehicle changed ({reason}): not sent again")
        self._emit("vehicle_changed", reason)

    def select_vehicle(self, system_id: int | None) -> str:
        """Fly this system id from now on (None: the first autopilot heard). The operator's
        vehicle choice; the safety authority must be disengaged (the core checks). When that
        vehicle is heard already it becomes the vehicle at once (a vehicle change), else with
        its next heartbeat. Returns what happened, in words."""
        if system_id is not None and not 0 < system_id < 256:
            raise LinkError(f"system id {system_id}: must be 1..255 (0 is broadcast)")
        with self._state_lock:
            self.target_system = system_id
            if system_id is None or (self._vehicle_known and self._target[0] == system_id):
                return f"flying system {self._target[0]}" if self._vehicle_known else "waiting"
            heard = [h for h in self._heard.values() if h.system_id == system_id]
            if not heard:
                with self._cond:
                    self._epoch += 1
                    dropped = self._schedule.stop()
                self._vehicle_known = False
                with self._send_lock:
                    self._target = (system_id, DEFAULT_TARGET_COMPONENT)
                    self._vehicle_addr = None
                self._vehicle = replace(
                    self._vehicle,
                    link_up=False,
                    epoch=self._epoch,
                    change_reason=f"system {system_id} chosen, not heard yet",
                )
                reason = f"system {system_id} chosen: waiting for its heartbeat"
            else:
                pick = heard[0]
                old = self._target[0] if self._vehicle_known else None
                with self._cond:
                    self._epoch += 1
                    dropped = self._schedule.stop()
                with self._send_lock:
                    self._target = (pick.system_id, pick.component_id)
                    self._vehicle_addr = pick.address
                self._vehicle_known = True
                self._boot_ms.clear()
                self._mav_type = pick.mav_type
                now = time.monotonic_ns()
                self._last_vehicle_hb_ns = self._last_vehicle_msg_ns = pick.t_heard_ns
                self._last_telemetry_ns = 0
                reason = f"system {old} -> system {pick.system_id} (chosen by the operator)"
                self._vehicle = replace(
                    VehicleState(),
                    link_up=now - pick.t_heard_ns < self._lost_after_ns,
                    system_id=pick.system_id,
                    component_id=pick.component_id,
                    autopilot=pick.autopilot,
                    armed=pick.armed,
                    mav_type=pick.mav_type,
                    address=pick.address,
                    epoch=self._epoch,
                    change_reason=reason,
                    vehicles=self._vehicle.vehicles,
                    t_heartbeat_ns=pick.t_heard_ns,
                    t_last_message_ns=pick.t_heard_ns,
                )
            state = self._vehicle
        self._initial_mode_asked = False
        self._after_change(reason, dropped)
        if state.link_up and self.initial_mode:
            self._initial_mode_asked = True
            self._ask_initial_mode(state)
        return reason

    def _on_statustext(self, msg: Any, now: int) -> None:
        entry = self._chunks.add(msg, now)
        if entry is not None:
            self._add_statustext(entry)

    def _add_statustext(self, entry: StatusText) -> None:
        with self._state_lock:
            self._statustexts.append(entry)
            self._vehicle = replace(self._vehicle, statustext=tuple(self._statustexts))
        log.info("vehicle says: %s", entry.text)
        self._emit("statustext", entry)
        self._commands.on_statustext()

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

    def cancel_force_disarm(self, why: str = "e-stop reset") -> bool:
        """End a force disarm in flight at once (no more repeats). True if one was running."""
        return self._commands.cancel("force_disarm", f"force disarm: cancelled ({why})")

    def force_disarm(self) -> CommandHandle:
        """param2 = 21196: disarm even in the air. Sends one COMMAND_LONG now, every call, and
        never blocks; the link repeats it every 0.2 s until an ACCEPTED ack addressed to us or the
        vehicle's heartbeat says disarmed. A call while one is in flight sends one more datagram
        and returns the same handle (the safety authority calls this at ~10 Hz)."""
        return self._command(
            "force_disarm",
            "force disarm",
            mavlink2.MAV_CMD_COMPONENT_ARM_DISARM,
            (0.0, float(FORCE_DISARM_MAGIC)),
            interval_ns=200_000_000,
            attempts=50,
            until_disarmed=True,
            reuse=True,
        )

    def set_mode(self, name: str) -> CommandHandle:
        """MAV_CMD_DO_SET_MODE by name through pymavlink's maps (PX4: main/sub custom mode).

        Raises LinkError (a ValueError) listing the valid names for an unknown mode. Before any
        heartbeat the autopilot is unknown: the handle fails at once and says so."""
        state = self._vehicle
        verb = f"mode {name.strip().upper()}"
        if not self._vehicle_known:
            result = CommandResult(False, f"{verb}: no vehicle heartbeat yet, autopilot unknown")
            return self._commands.resolved("set_mode", result)
        name = resolve_mode_name(name, state.autopilot)
        verb = f"mode {name}"
        p1, p2, p3 = mode_params(name, state.autopilot, self._mav_type)
        return self._command("set_mode", verb, mavlink2.MAV_CMD_DO_SET_MODE, (p1, p2, p3))

    def resolve_mode(self, name: str) -> str:
        """The autopilot's own name for `name` (aliases such as "manual-throttle", "land",
        "hold" resolved). Raises LinkError listing the valid modes; before any heartbeat the
        autopilot is unknown and that is said."""
        if not self._vehicle_known:
            raise LinkError(f"mode {name}: no vehicle heartbeat yet, autopilot unknown")
        state = self._vehicle
        key = name.strip().lower()
        if key == "land":
            resolved = land_mode_name(state.autopilot, self._mav_type)
        elif key == "hold":
            resolved = hold_mode_name(state.autopilot, self._mav_type)
        else:
            resolved = resolve_mode_name(name, state.autopilot)
        mode_params(resolved, state.autopilot, self._mav_type)  # raises with the list
        return resolved

    def mode_names(self) -> list[str]:
        """The mode names this vehicle's autopilot and type accept ([] before a heartbeat)."""
        if not self._vehicle_known:
            return []
        return mode_names(self._vehicle.autopilot, self._mav_type)

    def _ask_initial_mode(self, state: VehicleState) -> None:
        """The mode asked for at start, once the heartbeat told the autopilot. The request is an
        event ("mode_request", (asked name, resolved name)); the answer a "command_result"."""
        asked = self.initial_mode or ""
        try:
            name = resolve_mode_name(asked, state.autopilot)
            self.mode_request = (asked, name)
            self._emit("mode_request", (asked, name))
            self.set_mode(name)
        except LinkError as exc:
            result = CommandResult(False, f"mode {asked}: {exc}")
            self._commands.resolved("set_mode", result)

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
        reuse: bool = False,
    ) -> CommandHandle:
        return self._commands.start(
            name,
            verb,
            command,
            params,
            connected=self._conn is not None,
            interval_ns=interval_ns,
            attempts=attempts,
            until_disarmed=until_disarmed,
            reuse=reuse,
        )

    def _send_command(self, command: int, confirmation: int, params: tuple[float, ...]) -> bool:
        msg = self._mav.command_long_encode(
            self._target[0], self._target[1], command, confirmation, *params
        )
        return self._send_other(msg)

    # --- issue 22: payload commands (camera, servo, gimbal); app/core/link/accessories.py ---
    def vehicle_command(
        self, name: str, verb: str, command: int, params: tuple[float, ...]
    ) -> CommandHandle:
        """A COMMAND_LONG to the vehicle, retried until it answers (the answer in words)."""
        return self._command(name, verb, command, params)

    def send_message(self, build: Callable[[Any, int, int], Any]) -> bool:
        """Send `build(mav, target_system, target_component)` now; False with no connection."""
        with self._send_lock:
            if self._conn is None:
                return False
            return self._write(build(self._mav, self._target[0], self._target[1]))

    # --- end issue 22 ---

    @property
    def epoch(self) -> int:
        """The vehicle's epoch (VehicleState.epoch): 0 before any vehicle."""
        return self._epoch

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
            tx_bytes = list(self._tx_bytes)
            unchanged = self._unchanged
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
        recent_bytes = sum(n for t, n in tx_bytes if now - t <= 1_000_000_000)
        stats = LinkStats(
            frames_sent=frames,
            keepalives_sent=keepalives,
            send_rate_hz=float(recent),
            latency_p50_ms=percentile_ms(latencies, 0.50),
            latency_p99_ms=percentile_ms(latencies, 0.99),
            latency_max_ms=latencies[-1] / 1e6 if latencies else None,
            bad_datagrams=self._bad_datagrams,
            link_up=self._vehicle.link_up,
            last_error=self._last_error,
            frames_superseded=superseded,
            frames_stopped=stopped,
            heartbeats_sent=heartbeats,
            messages_received=self._received,
            vehicle_system_id=self._target[0] if self._vehicle_known else 0,
            signed=self._signing_key is not None,
            signature_rejects=self._signature_rejects,
            acks_ignored=self._acks_ignored,
            spoofs_ignored=self._spoofs_ignored,
            frames_unchanged=unchanged,
            rate_cap_hz=float(self.policy.rate_cap_hz or 0.0),
            bytes_per_s=float(recent_bytes),
            budget_bytes_per_s=self.budget_bytes_per_s,
        )
        self._stats_cache = (now, stats)
        return stats
