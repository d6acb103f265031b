"""Helpers for the conformance tests: a bare pymavlink GCS on a UDP socket, free ports."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class RawGcs:
    """A ground station made of one UDP socket and pymavlink's encoder / parser. Sends to
    `target` if given, else answers whoever last sent to it (a udpin-style listener)."""

    def __init__(
        self,
        *,
        target: tuple[str, int] | None = None,
        bind_port: int = 0,
        system_id: int = 255,
        component_id: int = 190,
    ) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", bind_port))
        self.sock.settimeout(0.05)
        self.target = target
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.received: list[Any] = []

    @property
    def port(self) -> int:
        return int(self.sock.getsockname()[1])

    def send(self, msg: Any) -> None:
        if self.target is None:
            raise RuntimeError("nobody to send to yet: receive a datagram first")
        self.sock.sendto(msg.pack(self.mav), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def command(self, cmd: int, *params: float, target_system: int = 1) -> None:
        """COMMAND_LONG, the params not given 0 (QGC fills them with 0, not NaN)."""
        values = [*params, *([0.0] * (7 - len(params)))]
        self.send(self.mav.command_long_encode(target_system, 1, cmd, 0, *values))

    def collect(self, seconds: float, until: Callable[[Any], bool] | None = None) -> list[Any]:
        """Messages received for up to `seconds`, stopping early at the first `until(msg)`."""
        out: list[Any] = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data, sender = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            if self.target is None:
                self.target = sender
            for msg in self.mav.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                out.append(msg)
                self.received.append(msg)
                if until is not None and until(msg):
                    return out
        return out

    def close(self) -> None:
        self.sock.close()


def of_type(messages: list[Any], name: str) -> list[Any]:
    return [m for m in messages if m.get_type() == name]
