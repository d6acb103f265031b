"""A scripted MAVLink vehicle on real loopback UDP for the link tests: a vehicle-side socket with
pymavlink's bare encoder/parser on a thread that records every message it receives (time, the raw
datagram, the message) and, once it knows whom to talk to, sends heartbeats. No mocks of the wire.

Imported as `from tests.core.vehicle_double import VehicleDouble` (pyproject's pytest
`pythonpath = ["."]`), the one module name for every user, as test_engine does for `evdev_fakes`.
Each test file binds its own defaults (`functools.partial` or a small subclass), so a bare
`RawPeer()` / `Peer()` / `Vehicle()` / `ScriptedVehicle()` / `ArduPilotDouble()` there behaves
as it always did."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable
from types import ModuleType

from pymavlink.dialects.v20 import ardupilotmega


class VehicleDouble:
    """The vehicle side of a link test.

    `peer` None = answer whoever sent last (a udpout link), or with `follow_sender=False` keep
    to the first sender; a fixed address = always talk to it (a udpin link has to hear from the
    vehicle first). `answer(double, msg)` is called for every
    COMMAND_LONG received, outside the lock, so it may `send` a scripted reply. `base_mode` and
    `custom_mode` are read at every heartbeat: a test may change them to script the vehicle."""

    def __init__(
        self,
        peer: tuple[str, int] | None = None,
        *,
        follow_sender: bool = True,
        dialect: ModuleType = ardupilotmega,
        system_id: int = 1,
        heartbeat: bool = True,
        heartbeat_period: float = 0.25,
        mav_type: int | None = None,
        autopilot: int | None = None,
        base_mode: int = 0,
        custom_mode: int = 0,
        system_status: int | None = None,
        answer: Callable[[VehicleDouble, object], None] | None = None,
        key: bytes | None = None,
        poll_s: float = 0.02,
    ) -> None:
        self.m = dialect
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(poll_s)
        self.port = self.sock.getsockname()[1]
        self.mav = dialect.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self.mav.robust_parsing = True
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.heartbeat = heartbeat
        self.heartbeat_period = heartbeat_period
        self.mav_type = dialect.MAV_TYPE_QUADROTOR if mav_type is None else mav_type
        self.autopilot = dialect.MAV_AUTOPILOT_PX4 if autopilot is None else autopilot
        self.base_mode = base_mode
        self.custom_mode = custom_mode
        self.system_status = dialect.MAV_STATE_STANDBY if system_status is None else system_status
        self.answer = answer
        self._follow = peer is None and follow_sender
        self.peer = peer
        self.received: list[tuple[int, bytes, object]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            try:
                data, addr = self.sock.recvfrom(4096)
                if self.peer is None or self._follow:
                    self.peer = addr
                now = time.monotonic_ns()
                msgs = self.mav.parse_buffer(data) or []
                with self._lock:
                    self.received.extend((now, data, m) for m in msgs)
                if self.answer is not None:
                    for m in msgs:
                        if m.get_type() == "COMMAND_LONG":
                            self.answer(self, m)
            except TimeoutError:
                pass
            except OSError:
                return
            if self.heartbeat and self.peer and time.monotonic() >= next_beat:
                self.send(
                    self.mav.heartbeat_encode(
                        self.mav_type,
                        self.autopilot,
                        self.base_mode,
                        self.custom_mode,
                        self.system_status,
                    )
                )
                next_beat = time.monotonic() + self.heartbeat_period

    def send(self, msg, *, mavlink1: bool = False) -> None:
        """Send to the peer as this vehicle; the sequence number advances as a real one's does."""
        self.sock.sendto(msg.pack(self.mav, force_mavlink1=mavlink1), self.peer)
        self.mav.seq = (self.mav.seq + 1) % 256

    def messages(self) -> list:
        """Every message received so far, in order."""
        with self._lock:
            return [m for _t, _d, m in self.received]

    def of_type(self, name: str, since_ns: int = 0, until_ns: int | None = None) -> list:
        """The messages of type `name` received at `since_ns` <= t < `until_ns` (monotonic ns)."""
        with self._lock:
            return [
                m
                for t, _d, m in self.received
                if m.get_type() == name and t >= since_ns and (until_ns is None or t < until_ns)
            ]

    def raw(self) -> list[bytes]:
        """The datagram each received message came in (one entry per message)."""
        with self._lock:
            return [d for _t, d, _m in self.received]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1)
        self.sock.close()
