"""Connection strings and the pymavlink connection: checking a URL, opening a MAVLink 2
connection independent of pymavlink's global dialect state, and resetting its parser.

Pure checks (`parse_connection`) raise LinkError with what to write; `open_mavlink2` also raises
OSError from the operating system."""

from __future__ import annotations

import os
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link.errors import LinkError

URL_HELP = "use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial DEVICE,BAUD"


def parse_connection(url: str) -> tuple[str, int]:
    """Check a pymavlink connection string; returns (device, baud). Raises LinkError."""
    if not isinstance(url, str) or not url.strip():
        raise LinkError(f"MAVLink connection string is empty: {URL_HELP}")
    url = url.strip()
    for prefix in ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:"):
        if url.startswith(prefix):
            host, sep, port = url[len(prefix) :].rpartition(":")
            if not sep or not host or not port.isdigit() or int(port) > 65535:
                raise LinkError(f"MAVLink connection {url!r}: expected {prefix}HOST:PORT")
            return url, 0
    if ":" in url and not url.startswith("/"):
        raise LinkError(f"MAVLink connection {url!r}: unknown kind, {URL_HELP}")
    device, sep, baud = url.rpartition(",")
    if not sep:
        device, baud = url, "115200"
    if not baud.isdigit() or int(baud) <= 0:
        raise LinkError(f"MAVLink connection {url!r}: baud {baud!r} is not a number, {URL_HELP}")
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
