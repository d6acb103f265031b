"""Connection strings and the pymavlink connection: checking a URL, opening a MAVLink 2
connection independent of pymavlink's global dialect state, and resetting its parser.

Pure checks (`parse_connection`) raise LinkError with what to write; `open_mavlink2` also raises
OSError from the operating system."""

from __future__ import annotations

import errno
import ipaddress
import os
import re
import socket
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link.errors import LinkError

URL_HELP = "use udpin:HOST:PORT, udpout:HOST:PORT, tcp:HOST:PORT or a serial DEVICE,BAUD"
# pymavlink's kinds: "udp:" is udpin, "tcpin:" listens. A port 0 on a listener = any free port.
_NETWORK_KINDS = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")
_LISTENERS = ("udpin:", "udp:", "tcpin:")
_UDP_LISTENERS = ("udpin:", "udp:")
_HOSTNAME = re.compile(
    r"^(?=.{1,253}$)[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?"
    r"(?:\.[A-Za-z0-9](?:[A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$"
)


def _host_problem(host: str) -> str | None:
    shown = host if host.isprintable() else repr(host)  # one line, whatever was typed
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            return f"address {host} is not a valid IPv4 address"
        return None
    if host.startswith("[") or ":" in host:
        return f"address {shown}: IPv6 is not supported by pymavlink, use IPv4 or a host name"
    if not _HOSTNAME.match(host):
        return f"address {host!r} is not a host name"
    return None


def _is_decimal(text: str) -> bool:
    """ASCII digits only, at most 10: str.isdigit() accepts '²' and '٣', which int() refuses."""
    return text.isascii() and text.isdigit() and len(text) <= 10


def parse_connection(url: str) -> tuple[str, int]:
    """Check a pymavlink connection string; returns (device, baud). Raises LinkError saying
    what is wrong: the kind, the address, the port range, the baud rate."""
    if not isinstance(url, str) or not url.strip():
        raise LinkError(f"MAVLink connection string is empty: {URL_HELP}")
    url = url.strip()
    for prefix in _NETWORK_KINDS:
        if url.startswith(prefix):
            host, sep, port = url[len(prefix) :].rpartition(":")
            if not sep or not host or not port:
                raise LinkError(f"MAVLink connection {url!r}: expected {prefix}HOST:PORT")
            problems = []
            if not _is_decimal(port):
                problems.append(f"port {port!r} is not a number")
            elif not (0 if prefix in _LISTENERS else 1) <= int(port) <= 65535:
                problems.append(f"port {int(port)} is out of range 1..65535")
            host_problem = _host_problem(host)
            if host_problem:
                problems.append(host_problem)
            if problems:
                raise LinkError(f"MAVLink connection {url!r}: {'; '.join(problems)}")
            return url, 0
    kind, colon, _rest = url.partition(":")
    if colon and not url.startswith("/"):
        raise LinkError(f"MAVLink connection {url!r}: unknown kind {kind + ':'!r}, {URL_HELP}")
    device, sep, baud = url.rpartition(",")
    if not sep:
        device, baud = url, "115200"
    if not device.startswith("/"):
        raise LinkError(
            f"MAVLink connection {url!r}: unknown kind: not HOST:PORT after udpin:, udpout: or "
            "tcp:, and not a serial device path such as /dev/ttyUSB0,57600"
        )
    if not _is_decimal(baud) or int(baud) <= 0:
        raise LinkError(f"MAVLink connection {url!r}: baud {baud!r} is not a number, {URL_HELP}")
    if os.path.isfile(device):
        raise LinkError(
            f"MAVLink connection {url!r}: {device} is a regular file, not a serial port"
        )
    return device, int(baud)


def validate_connection(url: str) -> str | None:
    """What is wrong with a connection string, in words, or None when it can be tried.

    Pure (no socket is opened): the GUI calls it before it tears down a working link."""
    try:
        parse_connection(url)
    except LinkError as exc:
        return str(exc)
    return None


def is_serial(url: str) -> bool:
    """A serial DEVICE[,BAUD] connection (not a network one)."""
    return not url.strip().startswith(_NETWORK_KINDS)


def _refuse_taken_udp_port(url: str) -> None:
    """pymavlink binds udpin with SO_REUSEADDR, so a second program on the same port would
    start silently and share (steal) the vehicle's datagrams. Probe with a plain socket first."""
    rest = url.strip().split(":", 1)[1]
    host, _, port_text = rest.rpartition(":")
    port = int(port_text)
    if port == 0:
        return
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        probe.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise LinkError(
                f"port {port} is already in use by another program (a second bridge, "
                "sim-vehicle, MAVProxy or ground station?): stop it or use another port"
            ) from None
        raise
    finally:
        probe.close()


def open_mavlink2(url: str, *, source_system: int, source_component: int) -> Any:
    """A pymavlink connection that speaks MAVLink 2 (0xFD frames) with the ardupilotmega dialect,
    whatever dialect / version pymavlink was imported with elsewhere. Raises LinkError, OSError.

    A UDP listening port already bound by another program is refused (LinkError), and ours is
    made exclusive once bound, so a later program on the same port fails instead of sharing."""
    device, baud = parse_connection(url)
    if not 1 <= source_system <= 255 or not 0 <= source_component <= 255:
        raise LinkError(
            f"MAVLink ids {source_system}/{source_component}: system 1..255, comp 0..255"
        )
    udp_listener = device.startswith(_UDP_LISTENERS)
    if udp_listener:
        _refuse_taken_udp_port(device)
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
    if udp_listener:
        # Linux checks SO_REUSEADDR of the bound socket when another binds: clear ours.
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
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
