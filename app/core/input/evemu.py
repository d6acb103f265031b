"""evemu recordings: parse and write the `evemu-record` text format, and replay it as a source.

The format (evemu 1.3): `# ` comments, `N:` name, `I:` bus vendor product version (hex), `P:`
property bytes, `B:` event-code bitmask bytes per type, `A:` code min max fuzz flat resolution,
then `E: sec.usec type code value` lines. A replayed recording presents the recorded device's
identity and absinfo, so profiles match it as they match the real device. The parser is
incremental: it also replays a pipe written in real time (`ssh pi evemu-record ... |`), where an
event plays at its arrival (see `EvemuSource`).

The reader states its limits (docs/input-devices.md "Limits of the evemu reader"): linear time,
lines up to MAX_LINE_BYTES, every number within the kernel's types; a problem is an EvemuError
"FILE:LINE: problem" and nothing else. Never imports Qt; `EvemuSource.read()` never blocks.
"""

from __future__ import annotations

import errno
import logging
import os
import re
import stat
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import TextIO

from app.core import untrusted
from app.core.input import devices
from app.core.input.source import SourceEnded, is_fifo_or_tty
from app.core.types import (
    EV_ABS,
    EV_KEY,
    EV_SYN,
    SYN_REPORT,
    AxisInfo,
    DeviceIdentity,
    DeviceInfo,
    InputEvent,
)

FORMAT_VERSION = "1.3"
# Highest code per event type as libevdev reports it; evemu writes one B: line per 8 bytes.
_TYPE_MAX = {
    0x01: 0x2FF,  # EV_KEY
    0x02: 0x0F,  # EV_REL
    0x03: 0x3F,  # EV_ABS
    0x04: 0x07,  # EV_MSC
    0x05: 0x10,  # EV_SW
    0x11: 0x0F,  # EV_LED
    0x12: 0x07,  # EV_SND
    0x14: 0x01,  # EV_REP
    0x15: 0x7F,  # EV_FF
}
_TYPE_NAMES = {
    0x00: "EV_SYN",
    0x01: "EV_KEY",
    0x02: "EV_REL",
    0x03: "EV_ABS",
    0x04: "EV_MSC",
    0x05: "EV_SW",
    0x11: "EV_LED",
    0x12: "EV_SND",
    0x14: "EV_REP",
    0x15: "EV_FF",
}
_PROP_BYTES = 8
log = logging.getLogger(__name__)
_READ_CHUNK = 65536  # one read() from a stream
_FILE_CHUNK = 1 << 20  # one read() from a regular file
# Limits the reader states (docs/input-devices.md "Limits of the evemu reader").
MAX_LINE_BYTES = 64 * 1024  # evemu-record writes lines under 200 bytes
MAX_EVENT_SEC = 2**32 - 1  # event times: 0..~136 years (evemu 1.x wrote absolute Unix times)
INT32_MIN, INT32_MAX = -(2**31), 2**31 - 1  # absinfo and event values are __s32 in the kernel
MAX_EVENTS_PER_READ = 1024  # one read() hands the loop at most this many events
MAX_HEADER_BYTES = 1 << 20  # evemu-record writes a few KiB of header; 10**6 `A:` lines are not one
MAX_FILE_BYTES = 16 << 30  # a regular recording file (hours at 1 kHz are well under 1 GiB)
# Headers written since issue 21 say their "Value" lines are readings; older ones written by
# `motion-cockpit record` put the kernel's 0 there, so their values are not used.
VALUES_MARK = "Axis values: read at the start of the recording"
_OLD_OURS_MARK = "Recorded by motion-cockpit record"
_COMMENT_TYPE = re.compile(r"#\s+Event type (\d+)")
_COMMENT_CODE = re.compile(r"#\s+Event code (\d+)")
_COMMENT_VALUE = re.compile(r"#\s+Value\s+(-?\d{1,11})\s*$")
_EV_MAX = 0x1F
_ABS_MAX = 0x3F
_MAX_CODE = 0x2FF  # KEY_MAX, the largest code of any event type
_MAX_PROP = 0x1F  # INPUT_PROP_MAX


class EvemuError(ValueError):
    """A malformed recording; the message starts with FILE:LINE."""


@dataclass(frozen=True, slots=True)
class RecordedEvent:
    sec: int
    usec: int
    type: int
    code: int
    value: int

    @property
    def t_ns(self) -> int:
        return self.sec * 1_000_000_000 + self.usec * 1000


@dataclass(slots=True)
class EvemuDevice:
    """The device description block of a recording."""

    name: str = ""
    bustype: int = 0
    vendor: int = 0
    product: int = 0
    version: int = 0
    props: set[int] = field(default_factory=set)
    bits: dict[int, set[int]] = field(default_factory=dict)  # type -> codes (EV_SYN excluded)
    absinfo: dict[int, tuple[int, int, int, int, int]] = field(default_factory=dict)
    # Axis values at the start of the recording (evemu-record's "#   Value" comments), where
    # known; not part of the device's identity, so not compared.
    values: dict[int, int] = field(default_factory=dict, compare=False)

    def start_value(self, code: int) -> int:
        """Where a replayed axis starts before its first event: its recorded value at the start
        if the header has one, else the centre of its range (never its minimum: a pedal or a
        stick axis that never moves must not read as full deflection)."""
        lo, hi = self.absinfo[code][0], self.absinfo[code][1]
        if code in self.values:
            return min(max(self.values[code], lo), hi)
        return (lo + hi) // 2

    def identity(self, phys: str = "", uniq: str = "") -> DeviceIdentity:
        return DeviceIdentity(
            name=self.name,
            vendor=self.vendor,
            product=self.product,
            bustype=self.bustype,
            version=self.version,
            phys=phys,
            uniq=uniq,
        )

    def info(self, path: str, phys: str = "") -> DeviceInfo:
        axes = {}
        for code, (lo, hi, fuzz, flat, res) in sorted(self.absinfo.items()):
            axes[code] = AxisInfo(
                code, devices.abs_name(code), lo, hi, fuzz, flat, res, self.start_value(code)
            )
        buttons = [c for c in self.bits.get(EV_KEY, ()) if devices.is_joystick_button(c)]
        return devices.build_info(path, self.identity(phys), axes, buttons)


def device_from_info(info: DeviceInfo, props: Iterable[int] = ()) -> EvemuDevice:
    """Description block for a DeviceInfo (demo devices, tests)."""
    ident = info.identity
    bits: dict[int, set[int]] = {}
    if info.buttons:
        bits[EV_KEY] = set(info.buttons)
    if info.axes:
        bits[EV_ABS] = set(info.axes)
    return EvemuDevice(
        name=ident.name,
        bustype=ident.bustype,
        vendor=ident.vendor,
        product=ident.product,
        version=ident.version,
        props=set(props),
        bits=bits,
        absinfo={
            c: (a.min, a.max, a.fuzz, a.flat, a.resolution) for c, a in sorted(info.axes.items())
        },
        values={c: a.value for c, a in info.axes.items()},
    )


def device_from_evdev(device: object) -> EvemuDevice:
    """Description block of a python-evdev InputDevice: every capability, not only ours."""
    caps = device.capabilities(absinfo=True)  # type: ignore[attr-defined]
    bits: dict[int, set[int]] = {}
    absinfo: dict[int, tuple[int, int, int, int, int]] = {}
    values: dict[int, int] = {}
    for ev_type, codes in caps.items():
        if ev_type == EV_SYN:
            continue
        for entry in codes:
            if ev_type == EV_ABS:
                code, ai = entry
                absinfo[code] = (ai.min, ai.max, ai.fuzz, ai.flat, ai.resolution)
                values[code] = ai.value
            else:
                code = entry
            bits.setdefault(ev_type, set()).add(code)
    try:
        props = set(device.input_props())  # type: ignore[attr-defined]
    except (OSError, AttributeError):
        props = set()
    info = device.info  # type: ignore[attr-defined]
    return EvemuDevice(
        name=str(device.name),  # type: ignore[attr-defined]
        bustype=info.bustype,
        vendor=info.vendor,
        product=info.product,
        version=info.version,
        props=props,
        bits=bits,
        absinfo=absinfo,
        values=values,
    )


def _mask_bytes(codes: Iterable[int], nbytes: int) -> list[int]:
    out = [0] * nbytes
    for code in codes:
        if 0 <= code < nbytes * 8:
            out[code >> 3] |= 1 << (code & 7)
    return out


def _hex8(values: list[int]) -> str:
    return " ".join(f"{v:02x}" for v in values)


def _code_name(ev_type: int, code: int) -> str:
    if ev_type == EV_ABS:
        return devices.abs_name(code)
    if ev_type == EV_KEY:
        return devices.button_name(code)
    if ev_type == EV_SYN:
        return {
            SYN_REPORT: "SYN_REPORT",
            1: "SYN_CONFIG",
            2: "SYN_MT_REPORT",
            3: "SYN_DROPPED",
        }.get(code, f"0x{code:x}")
    return f"0x{code:x}"


def format_description(dev: EvemuDevice, comments: Iterable[str] = ()) -> str:
    """Header + description block exactly as evemu-record lays it out."""
    lines = [f"# EVEMU {FORMAT_VERSION}"]
    lines += [f"# {c}" if c else "#" for c in comments]
    lines.append(f"# {VALUES_MARK}")
    lines.append(f'# Input device name: "{dev.name}"')
    lines.append(
        f"# Input device ID: bus {dev.bustype:#04x} vendor {dev.vendor:#04x} "
        f"product {dev.product:#04x} version {dev.version:#04x}"
    )
    lines.append("# Supported events:")
    lines.append("#   Event type 0 (EV_SYN)")
    for code in (0, 1, 3):
        lines.append(f"#     Event code {code} ({_code_name(EV_SYN, code)})")
    for ev_type in sorted(dev.bits):
        codes = sorted(dev.bits[ev_type])
        if not codes:
            continue
        lines.append(f"#   Event type {ev_type} ({_TYPE_NAMES.get(ev_type, hex(ev_type))})")
        for code in codes:
            lines.append(f"#     Event code {code} ({_code_name(ev_type, code)})")
            if ev_type == EV_ABS and code in dev.absinfo:
                lo, hi, fuzz, flat, res = dev.absinfo[code]
                for label, value in (
                    ("Value", dev.start_value(code)),
                    ("Min", lo),
                    ("Max", hi),
                    ("Fuzz", fuzz),
                    ("Flat", flat),
                    ("Resolution", res),
                ):
                    lines.append(f"#       {label:<10s}{value:6d}")
    lines.append("# Properties:")
    for prop in sorted(dev.props):
        lines.append(f"#   Property  type {prop}")
    lines.append(f"N: {dev.name}")
    lines.append(f"I: {dev.bustype:04x} {dev.vendor:04x} {dev.product:04x} {dev.version:04x}")
    lines.append("P: " + _hex8(_mask_bytes(dev.props, _PROP_BYTES)))
    # evemu always writes this fixed EV_SYN line ("because older versions printed exactly that").
    lines.append("B: 00 0b 00 00 00 00 00 00 00")
    for ev_type, max_code in _TYPE_MAX.items():
        nbytes = ((max_code + 1) + 7) // 8
        padded = (nbytes + 7) // 8 * 8
        mask = _mask_bytes(dev.bits.get(ev_type, ()), padded)
        for i in range(0, nbytes, 8):
            lines.append(f"B: {ev_type:02x} " + _hex8(mask[i : i + 8]))
    for code in sorted(dev.absinfo):
        lo, hi, fuzz, flat, res = dev.absinfo[code]
        lines.append(f"A: {code:02x} {lo} {hi} {fuzz} {flat} {res}")
    return "\n".join(lines) + "\n"


def format_event(ev: RecordedEvent, since_report_ms: int | None = None) -> str:
    """One `E:` line with evemu's trailing comment."""
    head = f"E: {ev.sec}.{ev.usec:06d} {ev.type:04x} {ev.code:04x} {ev.value:04d}\t"
    if ev.type == EV_SYN and ev.code == SYN_REPORT:
        delta = f" +{since_report_ms}ms" if since_report_ms is not None else ""
        return head + f"# ------------ SYN_REPORT (0) ----------{delta}\n"
    type_name = _TYPE_NAMES.get(ev.type, f"0x{ev.type:x}")
    return head + f"# {type_name} / {_code_name(ev.type, ev.code):<20s} {ev.value}\n"


class EvemuWriter:
    """Writes a recording: the description once, then events with times relative to the first."""

    def __init__(self, fp: TextIO, device: EvemuDevice, comments: Iterable[str] = ()) -> None:
        self._fp = fp
        fp.write(format_description(device, comments))
        fp.write("################################\n")
        fp.write("#      Waiting for events      #\n")
        fp.write("################################\n")
        self._t0_ns: int | None = None
        self._last_report_ns: int | None = None
        self.events_written = 0

    def write_event(self, t_ns: int, ev_type: int, code: int, value: int) -> None:
        """`t_ns` on any clock (kernel time, monotonic); only differences are kept."""
        if self._t0_ns is None:
            self._t0_ns = t_ns
        rel = max(0, t_ns - self._t0_ns)
        sec, rem = divmod(rel, 1_000_000_000)
        ev = RecordedEvent(sec, rem // 1000, ev_type, code, value)
        since = None
        if ev_type == EV_SYN and code == SYN_REPORT:
            if self._last_report_ns is not None:
                since = (rel - self._last_report_ns) // 1_000_000
            else:
                since = 0
            self._last_report_ns = rel
        self._fp.write(format_event(ev, since))
        self.events_written += 1

    def flush(self) -> None:
        self._fp.flush()


_NUMBER = re.compile(r"[+-]?[0-9]+\Z")
_HEX = re.compile(r"(?:0[xX])?[0-9a-fA-F]{1,8}\Z")


def _hex(token: str, what: str, max_value: int) -> int:
    """A hex field (evemu writes `%02x` / `%04x`) in 0..max_value."""
    if not _HEX.match(token):
        raise ValueError(f"{what} {token[:20]!r} is not a hex number")
    value = int(token, 16)
    if value > max_value:
        raise ValueError(f"{what} 0x{value:x} is above 0x{max_value:x}")
    return value


def _digits(token: str) -> int:
    return len(token.lstrip("+-").lstrip("0"))


def _int(token: str, what: str, lo: int = INT32_MIN, hi: int = INT32_MAX) -> int:
    """A decimal field in lo..hi. The digit count is checked first, so 10^400 costs one
    comparison and never a big-number conversion."""
    if not _NUMBER.match(token):
        raise ValueError(f"{what} {token[:20]!r} is not a whole number")
    if _digits(token) > 19:
        raise ValueError(f"{what} {token[:20]}... is outside {lo}..{hi}")
    value = int(token)
    if not lo <= value <= hi:
        raise ValueError(f"{what} {value} is outside {lo}..{hi}")
    return value


def _clamped_int32(token: str) -> tuple[int, bool]:
    """An event value as the kernel holds it (__s32): clamped, and whether it had to be."""
    if not _NUMBER.match(token):
        raise ValueError(f"event value {token[:20]!r} is not a whole number")
    if _digits(token) > 10:
        return (INT32_MIN if token.startswith("-") else INT32_MAX), True
    value = int(token)
    clamped = min(max(value, INT32_MIN), INT32_MAX)
    return clamped, clamped != value


def _is_comment(line: bytes | bytearray) -> bool:
    return line[:64].lstrip().startswith(b"#")


class _LineSplitter:
    """Cuts byte chunks into lines in linear time, holding at most `limit` bytes of one line.

    A longer comment line (`#`) is skipped in bounded memory and comes out as an empty comment
    `b"#"`, so line numbers stay right; any other longer line comes out as None (an error)."""

    def __init__(self, limit: int = MAX_LINE_BYTES) -> None:
        self._limit = limit
        self._buf = bytearray()
        self._skipping = False

    def feed(self, chunk: bytes) -> list[bytes | None]:
        out: list[bytes | None] = []
        start, size = 0, len(chunk)
        while start < size:
            nl = chunk.find(b"\n", start)
            if self._skipping:
                if nl < 0:
                    return out
                self._skipping = False
                out.append(b"#")
                start = nl + 1
                continue
            if nl < 0:
                self._buf += chunk[start:]
                if len(self._buf) > self._limit:
                    if _is_comment(self._buf):
                        self._skipping = True
                    else:
                        out.append(None)
                    self._buf.clear()
                return out
            if self._buf:
                line = bytes(self._buf) + chunk[start:nl]
                self._buf.clear()
            else:
                line = chunk[start:nl]
            if len(line) > self._limit:
                out.append(b"#" if _is_comment(line) else None)
            else:
                out.append(line)
            start = nl + 1
        return out

    def finish(self) -> list[bytes | None]:
        """The last line when the data ends without a newline."""
        if self._skipping:
            self._skipping = False
            return [b"#"]
        if not self._buf:
            return []
        line = bytes(self._buf)
        self._buf.clear()
        return [line]


class EvemuParser:
    """Line-by-line parser; `feed_line` returns the event on an `E:` line, else None.

    Every field is checked against the kernel's own limits (u16 ids, s32 absinfo, EV_MAX,
    ABS_MAX, KEY_MAX); a problem is an `EvemuError` "FILE:LINE: problem". Event values outside
    s32 are clamped (the kernel cannot deliver them) and counted in `values_clamped`."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.device = EvemuDevice()
        self.line_no = 0
        self.header_done = False
        self.values_clamped = 0
        self.first_clamp: str | None = None
        self._seen_n = False
        self._seen_i = False
        self._b_lines: dict[int, int] = {}
        self._p_lines = 0
        self._header_bytes = 0
        self._comment_type: int | None = None
        self._comment_code: int | None = None
        self._values: dict[int, int] = {}
        self._old_ours = False
        self._values_marked = False

    def _error(self, message: str) -> EvemuError:
        return EvemuError(f"{self.name}:{self.line_no}: {message}")

    def finish_header(self) -> None:
        """Header complete (first event, 'Waiting for events', or end of file): validate it."""
        if self.header_done:
            return
        if not self._seen_n:
            raise self._error("no 'N:' line (device name) before the events; not an evemu file?")
        if not self._seen_i:
            raise self._error("no 'I:' line (bus vendor product version) before the events")
        if self._values_marked or not self._old_ours:
            self.device.values = {
                code: value for code, value in self._values.items() if code in self.device.absinfo
            }
        self.header_done = True

    def feed_raw(self, raw: bytes | None) -> RecordedEvent | None:
        """One line as `_LineSplitter` gives it (None: a line over the length limit)."""
        if raw is None:
            self.line_no += 1
            raise self._error(
                f"line longer than {MAX_LINE_BYTES // 1024} KiB (not an evemu recording?)"
            )
        return self.feed_line(raw.decode("utf-8", "replace"))

    def feed_line(self, line: str) -> RecordedEvent | None:
        self.line_no += 1
        text = line.rstrip("\r\n")
        if len(text) > MAX_LINE_BYTES:
            if text.lstrip().startswith("#"):
                return None
            raise self._error(f"line longer than {MAX_LINE_BYTES // 1024} KiB")
        if not self.header_done:
            self._header_bytes += len(text) + 1
            if self._header_bytes > MAX_HEADER_BYTES:
                raise self._error(
                    f"header longer than {MAX_HEADER_BYTES >> 20} MiB before the first event "
                    "(evemu-record writes a few KiB); not an evemu recording?"
                )
        if not text.strip():
            return None
        if text.startswith("#"):
            if self._seen_n and "Waiting for events" in text:
                self.finish_header()
            elif not self.header_done:
                self._header_comment(text)
            return None
        prefix, sep, rest = text.partition(":")
        if not sep or len(prefix) != 1:
            raise self._error(f"expected 'X: ...' (N, I, P, B, A or E), got {text[:40]!r}")
        try:
            if prefix == "E":
                return self._event(rest)
            if self.header_done:
                raise self._error(f"'{prefix}:' line after the events started")
            if prefix == "N":
                self.device.name = rest[1:] if rest.startswith(" ") else rest
                self._seen_n = True
            elif prefix == "I":
                tokens = rest.split()
                if len(tokens) != 4:
                    raise self._error("'I:' needs: bus vendor product version (hex)")
                bus, vendor, product, version = (
                    _hex(t, what, 0xFFFF)
                    for t, what in zip(tokens, ("bus", "vendor", "product", "version"), strict=True)
                )
                self.device.bustype, self.device.vendor = bus, vendor
                self.device.product, self.device.version = product, version
                self._seen_i = True
            elif prefix == "P":
                for i, token in enumerate(rest.split()):
                    self._set_bits(
                        self.device.props,
                        self._p_lines * 8 + i,
                        _hex(token, "byte", 0xFF),
                        _MAX_PROP,
                        "property",
                    )
                self._p_lines += 1
            elif prefix == "B":
                tokens = rest.split()
                if len(tokens) < 2:
                    raise self._error("'B:' needs a type and mask bytes")
                ev_type = _hex(tokens[0], "event type", _EV_MAX)
                mask = [_hex(t, "byte", 0xFF) for t in tokens[1:]]
                n = self._b_lines.get(ev_type, 0)
                self._b_lines[ev_type] = n + 1
                if ev_type != EV_SYN:
                    codes = self.device.bits.setdefault(ev_type, set())
                    for i, b in enumerate(mask):
                        self._set_bits(codes, n * 8 + i, b, _MAX_CODE, "event code")
                    if not codes:
                        del self.device.bits[ev_type]
            elif prefix == "A":
                tokens = rest.split()
                if len(tokens) not in (5, 6):
                    raise self._error("'A:' needs: code min max fuzz flat [resolution]")
                code = _hex(tokens[0], "axis code", _ABS_MAX)
                lo, hi, fuzz, flat = (
                    _int(t, f"axis 0x{code:02x} {what}")
                    for t, what in zip(tokens[1:5], ("min", "max", "fuzz", "flat"), strict=True)
                )
                res = _int(tokens[5], f"axis 0x{code:02x} resolution") if len(tokens) == 6 else 0
                if lo > hi:
                    raise self._error(f"axis 0x{code:02x}: min {lo} > max {hi}")
                self.device.absinfo[code] = (lo, hi, fuzz, flat, res)
            elif prefix in ("L", "S"):
                pass  # LED / switch initial state (evemu 2.x): not used by a joystick
            else:
                raise self._error(f"unknown line type '{prefix}:'")
        except ValueError as exc:
            if isinstance(exc, EvemuError):
                raise
            raise self._error(f"bad number in {text[:60]!r}: {exc}") from exc
        return None

    def _header_comment(self, text: str) -> None:
        """evemu-record's description block: the axes' values at the start ("#   Value")."""
        if VALUES_MARK in text:
            self._values_marked = True
        elif _OLD_OURS_MARK in text:
            self._old_ours = True
        elif match := _COMMENT_TYPE.match(text):
            self._comment_type, self._comment_code = int(match.group(1)), None
        elif match := _COMMENT_CODE.match(text):
            self._comment_code = int(match.group(1))
        elif (match := _COMMENT_VALUE.match(text)) and self._comment_type == EV_ABS:
            value = int(match.group(1))
            code = self._comment_code
            if code is not None and code <= _ABS_MAX and INT32_MIN <= value <= INT32_MAX:
                self._values[code] = value

    def _set_bits(self, target: set[int], byte_index: int, value: int, limit: int, what: str):
        if not value:
            return
        if byte_index * 8 + value.bit_length() - 1 > limit:
            raise self._error(f"{what} bit beyond 0x{limit:x} set")
        for bit in range(8):
            if value & (1 << bit):
                target.add(byte_index * 8 + bit)

    def _event(self, rest: str) -> RecordedEvent:
        if not self.header_done:
            self.finish_header()
        body = rest.split("#", 1)[0].split()
        if len(body) != 4:
            raise self._error("'E:' needs: sec.usec type code value")
        stamp, ev_type, code, value = body
        sec_text, dot, usec_text = stamp.partition(".")
        if not dot:
            raise self._error(f"event time {stamp[:20]!r} is not sec.usec")
        sec = _int(sec_text, "event time (s)", 0, MAX_EVENT_SEC)
        usec = _int(usec_text, "event time (µs)", 0, 999_999)
        raw, clamped = _clamped_int32(value)
        if clamped:
            self.values_clamped += 1
            if self.first_clamp is None:
                self.first_clamp = (
                    f"{self.name}:{self.line_no}: event value {value[:24]} is outside the kernel's "
                    f"32-bit range; clamped to {raw}"
                )
        return RecordedEvent(
            sec, usec, _hex(ev_type, "event type", _EV_MAX), _hex(code, "event code", 0xFFFF), raw
        )


def _parse_chunks(chunks: Iterable[bytes], name: str) -> tuple[EvemuDevice, list[RecordedEvent]]:
    parser = EvemuParser(name)
    splitter = _LineSplitter()
    events: list[RecordedEvent] = []
    for chunk in chunks:
        for raw in splitter.feed(chunk):
            ev = parser.feed_raw(raw)
            if ev is not None:
                events.append(ev)
    for raw in splitter.finish():
        ev = parser.feed_raw(raw)
        if ev is not None:
            events.append(ev)
    parser.finish_header()
    if parser.first_clamp:
        log.warning("%s (%d values clamped)", parser.first_clamp, parser.values_clamped)
    return parser.device, events


def parse_text(text: str, name: str = "<text>") -> tuple[EvemuDevice, list[RecordedEvent]]:
    """Whole recording from a string (the same limits as a file)."""
    return _parse_chunks([text.encode("utf-8", "replace")], name)


def parse_file(path: str | os.PathLike[str]) -> tuple[EvemuDevice, list[RecordedEvent]]:
    """Whole recording from a regular file, read in chunks (linear time). Raises EvemuError
    naming FILE:LINE, or OSError naming the file."""
    name = str(path)
    try:
        fd = untrusted.open_regular(path, MAX_FILE_BYTES)
    except untrusted.UntrustedInputError as exc:
        raise OSError(errno.EINVAL, f"evemu recording {name}: {exc.message}") from None
    with open(fd, "rb") as fp:
        return _parse_chunks(iter(lambda: fp.read(_FILE_CHUNK), b""), name)


class EvemuSource:
    """Replays a recording (file, FIFO, pipe, socket or stdin) as a source.

    A regular file replays at its recorded timing from when replay starts (`speed=2.0` twice as
    fast, `speed=None` as fast as possible); `loop=True` restarts it at its end, otherwise read()
    raises SourceEnded. It is read lazily, a chunk at a time, so a huge file starts at once.

    A stream is live input, so its timing is the arrival: an event is due at
    `max(arrival, anchor + offset)`, where `anchor` (arrival − recorded time) moves earlier
    whenever an event arrives earlier than it predicts: the stream's minimum lateness. The event
    itself is one of those arrivals, so the due time is never later than its arrival: events
    queued while the app started (the recorder ran first) go out at once as one backlog (the
    latest state wins) and add no delay to the ones after. `lateness_ns()` says how late the
    newest event came relative to that minimum (network or recorder jitter).

    A malformed line met during replay ends the source: read() delivers the events before it,
    then raises SourceEnded with the "FILE:LINE: problem" message (the loop reports the device
    lost with it). read() never blocks and hands out at most MAX_EVENTS_PER_READ events."""

    def __init__(
        self,
        fd: int,
        *,
        name: str,
        speed: float | None = 1.0,
        loop: bool = False,
        device_id: str | None = None,
        header_timeout_s: float = 30.0,
        clock: Callable[[], int] = time.monotonic_ns,
        cancel: threading.Event | None = None,
    ) -> None:
        if speed is not None and not speed > 0:
            raise ValueError(f"{name}: replay speed must be > 0 (or None for as fast as possible)")
        self._fd = fd
        self._name = name
        self._speed = speed
        self._clock = clock
        self._stream = is_fifo_or_tty(fd)
        if not self._stream and not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(errno.EINVAL, f"{name}: not a regular file, pipe, FIFO or socket")
        self._loop = loop and not self._stream
        self._parser = EvemuParser(name)
        self._lines = _LineSplitter()
        self._eof = False
        self._closed = False
        self._error: EvemuError | None = None
        self._clamp_reported = False
        self._pending: deque[tuple[RecordedEvent, int]] = deque()  # (event, due or arrival ns)
        self._anchor: tuple[int, int] | None = None  # file: (monotonic ns, recorded ns)
        self._stream_anchor: int | None = None  # stream: min(arrival - recorded time)
        self._lateness_ns = 0
        self.events_replayed = 0
        self.loops_done = 0
        # Set by another thread (the window's opener): the wait for the header ends with
        # untrusted.WaitCancelled within 0.25 s.
        self._cancel = cancel
        self._read_header(header_timeout_s)
        self.info = self._with_first_values(self._parser.device.info(f"evemu:{name}"))
        self.device_id = device_id or f"evemu:{os.path.basename(name) or name}"
        self._abs = {code: axis.value for code, axis in self.info.axes.items()}
        self._keys = dict.fromkeys(self.info.buttons, 0)
        if self._stream:
            os.set_blocking(fd, False)

    @property
    def can_stall(self) -> bool:
        """A stream (pipe, FIFO, socket, stdin) can go silent without an end: the loop watches
        it for staleness. A file cannot: it replays to its end and then reports it."""
        return self._stream

    # -- reading ------------------------------------------------------------------------
    def _read_header(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        said = False
        while not self._parser.header_done and not self._eof:
            if self._stream:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(
                        errno.ETIMEDOUT,
                        f"{self._name}: no complete evemu header within {timeout_s:.0f} s "
                        "(is evemu-record running at the other end?)",
                    )

                def say(left: float = left) -> None:
                    # The one documented wait at start-up: said once, and SIGTERM ends it.
                    log.warning(
                        "%s: waiting for a writer on %s (up to %.0f s; Ctrl-C to stop)",
                        self._name,
                        "stdin" if self._name == "stdin" else "FIFO",
                        left,
                    )

                if not untrusted.wait_readable(
                    self._fd, left, announce=None if said else say, cancel=self._cancel
                ):
                    said = True
                    continue
                said = True
            self._pull()
            if self._error is not None and not self._parser.header_done:
                raise self._error  # a broken header: the source never opens
        # A problem after the header in the same chunk is read()'s: the events before it play.
        if not self._parser.header_done:
            self._parser.finish_header()

    def _with_first_values(self, info: DeviceInfo) -> DeviceInfo:
        """evemu does not record the axes' state at the start; the first recorded value of each
        axis (among the events already read) is the best stand-in, so a replay does not begin
        with a jump from 0 that the pipeline would take for a spike."""
        first: dict[int, int] = {}
        for ev, _arrival in self._pending:
            if ev.type == EV_ABS and ev.code in info.axes and ev.code not in first:
                first[ev.code] = ev.value
        if not first:
            return info
        axes = {
            code: replace(axis, value=first.get(code, axis.value))
            for code, axis in info.axes.items()
        }
        return replace(info, axes=axes)

    def _pull(self, arrival: int | None = None) -> None:
        """Read one chunk and parse its complete lines into the pending queue; `arrival` is the
        time the data counts as arrived (the loop's wake-up time when read() pulls it)."""
        if self._eof or self._closed or self._error is not None:
            return
        try:
            chunk = os.read(self._fd, _READ_CHUNK if self._stream else _FILE_CHUNK)
        except BlockingIOError:
            return
        if arrival is None:
            arrival = self._clock()
        if not chunk:
            self._eof = True
            self._feed(self._lines.finish(), arrival)
            return
        self._feed(self._lines.feed(chunk), arrival)

    def _feed(self, lines: list[bytes | None], arrival: int) -> None:
        parser = self._parser
        try:
            for raw in lines:
                ev = parser.feed_raw(raw)
                if ev is not None:
                    self._pending.append((ev, arrival))
        except EvemuError as exc:
            self._error = exc  # the events before it still play; read() then ends the source
        if parser.first_clamp and not self._clamp_reported:
            self._clamp_reported = True
            log.warning("%s (further clamps not reported)", parser.first_clamp)

    def _fill(self) -> None:
        """A file: read on until an event is pending, the end, or 4 chunks (a huge comment block
        is skipped over several calls, so one call never stalls the loop)."""
        for _ in range(4):
            if self._pending or self._eof or self._error is not None:
                return
            self._pull()

    def _due(self, ev: RecordedEvent, arrival: int) -> int:
        if self._stream:
            return self._stream_due(ev, arrival)
        if self._speed is None:
            return arrival
        if self._anchor is None:
            self._anchor = (self._clock(), ev.t_ns)  # a file starts when replay starts
        mono0, rec0 = self._anchor
        return max(arrival, mono0 + int((ev.t_ns - rec0) / self._speed))

    def _stream_due(self, ev: RecordedEvent, arrival: int) -> int:
        lateness = arrival - ev.t_ns
        if self._stream_anchor is None or lateness < self._stream_anchor:
            self._stream_anchor = lateness  # arrived earlier than predicted: move the anchor
        self._lateness_ns = lateness - self._stream_anchor
        return max(arrival, self._stream_anchor + ev.t_ns)

    def lateness_ns(self) -> int:
        """A stream: how much later than the stream's earliest the newest event arrived."""
        return self._lateness_ns

    def _restart(self) -> None:
        os.lseek(self._fd, 0, os.SEEK_SET)
        self._parser = EvemuParser(self._name)
        self._lines = _LineSplitter()
        self._eof = False
        self._anchor = None
        self.loops_done += 1
        self._read_header(1.0)

    # -- Source protocol ----------------------------------------------------------------
    def fileno(self) -> int | None:
        if self._closed or not self._stream or self._eof or self._error is not None:
            return None
        return self._fd

    def next_due_ns(self) -> int | None:
        if self._closed:
            return None
        if not self._pending and not self._stream:
            self._fill()
        if self._pending:
            ev, arrival = self._pending[0]
            return self._due(ev, arrival)
        if self._eof or self._error is not None or not self._stream:
            return 0  # read() now reports the end (or goes on reading a long comment block)
        return None

    def read(self, now_ns: int) -> list[InputEvent]:
        if self._closed:
            raise SourceEnded(f"{self._name}: replay closed")
        if self._stream:
            if len(self._pending) < MAX_EVENTS_PER_READ:  # a huge backlog: bounded memory
                self._pull(now_ns)
        else:
            self._fill()
        out: list[InputEvent] = []
        pending = self._pending
        if self._anchor is None and pending and not self._stream:
            self._anchor = (now_ns, pending[0][0].t_ns)  # replay starts with the first read
        while pending and len(out) < MAX_EVENTS_PER_READ:
            ev, arrival = pending[0]
            if self._due(ev, arrival) > now_ns:
                break
            pending.popleft()
            if ev.type == EV_ABS:
                self._abs[ev.code] = ev.value
            elif ev.type == EV_KEY:
                self._keys[ev.code] = 1 if ev.value else 0
            out.append(InputEvent(ev.type, ev.code, ev.value, now_ns, ev.t_ns))
            if not pending and not self._stream:
                self._fill()
        self.events_replayed += len(out)
        if not out and not pending:
            if self._error is not None:
                raise SourceEnded(
                    f"{self._error} (replay stopped after {self.events_replayed} events)"
                )
            if self._eof:
                if self._loop and self.events_replayed:
                    self._restart()
                    return out
                raise SourceEnded(
                    f"{self._name}: recording ended after {self.events_replayed} events"
                )
        return out

    def current_state(self) -> dict[int, int]:
        return dict(self._abs)

    def key_state(self) -> dict[int, int]:
        return dict(self._keys)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            os.close(self._fd)
        except OSError as exc:
            log.debug("%s: close: %s", self._name, exc)


def open_evemu_source(
    path: str, *, speed: float | None = 1.0, loop: bool = False, **kwargs: object
) -> EvemuSource:
    """Replay `path` ('-' = stdin, a FIFO, a socket or a regular file). Raises OSError /
    EvemuError naming it (a directory or block device is refused, not read)."""
    if path == "-":
        fd = os.dup(0)
        name = "stdin"
    else:
        # Non-blocking: a FIFO opens at once even with no writer yet (the header wait then says
        # so); a device (/dev/zero), a folder or a socket is refused unread.
        try:
            fd, _fifo = untrusted.open_stream(path, MAX_FILE_BYTES)
        except untrusted.UntrustedInputError as exc:
            raise untrusted.PathError(
                errno.EINVAL, f"evemu recording {untrusted.short_path(path)}: {exc.message}"
            ) from None
        except OSError as exc:
            raise untrusted.PathError(
                exc.errno, f"evemu recording {untrusted.short_path(path)}: {exc.strerror}"
            ) from exc
        name = path
    try:
        return EvemuSource(fd, name=name, speed=speed, loop=loop, **kwargs)  # type: ignore[arg-type]
    except (OSError, ValueError):
        os.close(fd)
        raise


__all__ = [
    "EvemuDevice",
    "EvemuError",
    "EvemuParser",
    "EvemuSource",
    "EvemuWriter",
    "RecordedEvent",
    "device_from_evdev",
    "device_from_info",
    "format_description",
    "format_event",
    "open_evemu_source",
    "parse_file",
    "parse_text",
]
