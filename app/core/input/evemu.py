"""evemu recordings: parse and write the `evemu-record` text format, and replay it as a source.

The format (evemu 1.3): `# ` comments, `N:` name, `I:` bus vendor product version (hex), `P:`
property bytes, `B:` event-code bitmask bytes per type, `A:` code min max fuzz flat resolution,
then `E: sec.usec type code value` lines. A replayed recording presents the recorded device's
identity and absinfo, so profiles match it as they match the real device. The parser is
incremental: it also replays a pipe written in real time (`ssh pi evemu-record ... |`).
Never imports Qt; `EvemuSource.read()` never blocks.
"""

from __future__ import annotations

import errno
import logging
import os
import select
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import TextIO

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
_READ_CHUNK = 65536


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
            # The kernel starts every axis at 0 (clamped) until the first report arrives.
            axes[code] = AxisInfo(
                code, devices.abs_name(code), lo, hi, fuzz, flat, res, min(max(0, lo), hi)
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
    )


def device_from_evdev(device: object) -> EvemuDevice:
    """Description block of a python-evdev InputDevice: every capability, not only ours."""
    caps = device.capabilities(absinfo=True)  # type: ignore[attr-defined]
    bits: dict[int, set[int]] = {}
    absinfo: dict[int, tuple[int, int, int, int, int]] = {}
    for ev_type, codes in caps.items():
        if ev_type == EV_SYN:
            continue
        for entry in codes:
            if ev_type == EV_ABS:
                code, ai = entry
                absinfo[code] = (ai.min, ai.max, ai.fuzz, ai.flat, ai.resolution)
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
                    ("Value", min(max(0, lo), hi)),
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


def _hex(token: str) -> int:
    return int(token, 16)


class EvemuParser:
    """Line-by-line parser; `feed_line` returns the event on an `E:` line, else None."""

    def __init__(self, name: str) -> None:
        self.name = name
        self.device = EvemuDevice()
        self.line_no = 0
        self.header_done = False
        self._seen_n = False
        self._seen_i = False
        self._b_lines: dict[int, int] = {}
        self._p_lines = 0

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
        self.header_done = True

    def feed_line(self, line: str) -> RecordedEvent | None:
        self.line_no += 1
        text = line.rstrip("\r\n")
        if not text.strip():
            return None
        if text.startswith("#"):
            if self._seen_n and "Waiting for events" in text:
                self.finish_header()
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
                bus, vendor, product, version = (_hex(t) for t in rest.split())
                self.device.bustype, self.device.vendor = bus, vendor
                self.device.product, self.device.version = product, version
                self._seen_i = True
            elif prefix == "P":
                for i, b in enumerate(_hex(t) for t in rest.split()):
                    self._set_bits(self.device.props, self._p_lines * 8 + i, b)
                self._p_lines += 1
            elif prefix == "B":
                tokens = [_hex(t) for t in rest.split()]
                if len(tokens) < 2:
                    raise self._error("'B:' needs a type and mask bytes")
                ev_type, mask = tokens[0], tokens[1:]
                n = self._b_lines.get(ev_type, 0)
                self._b_lines[ev_type] = n + 1
                if ev_type != EV_SYN:
                    codes = self.device.bits.setdefault(ev_type, set())
                    for i, b in enumerate(mask):
                        self._set_bits(codes, n * 8 + i, b)
                    if not codes:
                        del self.device.bits[ev_type]
            elif prefix == "A":
                tokens = rest.split()
                if len(tokens) not in (5, 6):
                    raise self._error("'A:' needs: code min max fuzz flat [resolution]")
                code = _hex(tokens[0])
                lo, hi, fuzz, flat = (int(t) for t in tokens[1:5])
                res = int(tokens[5]) if len(tokens) == 6 else 0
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
            raise self._error(f"bad number in {text[:60]!r} ({exc})") from exc
        return None

    @staticmethod
    def _set_bits(target: set[int], byte_index: int, value: int) -> None:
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
            raise self._error(f"event time {stamp!r} is not sec.usec")
        return RecordedEvent(int(sec_text), int(usec_text), _hex(ev_type), _hex(code), int(value))


def parse_text(text: str, name: str = "<text>") -> tuple[EvemuDevice, list[RecordedEvent]]:
    """Whole recording from a string."""
    parser = EvemuParser(name)
    events = []
    for line in text.splitlines():
        ev = parser.feed_line(line)
        if ev is not None:
            events.append(ev)
    parser.finish_header()
    return parser.device, events


def parse_file(path: str | os.PathLike[str]) -> tuple[EvemuDevice, list[RecordedEvent]]:
    with open(path, encoding="utf-8", errors="replace") as fp:
        return parse_text(fp.read(), str(path))


class EvemuSource:
    """Replays a recording (file, FIFO or pipe) as a source, at its recorded timing.

    `speed=None` replays as fast as possible (tests); `speed=2.0` twice as fast. On a pipe an
    event goes out when it has arrived and its recorded time has come, whichever is later.
    `loop=True` restarts a file at its end; otherwise read() raises SourceEnded."""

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
    ) -> None:
        if speed is not None and speed <= 0:
            raise ValueError(f"{name}: replay speed must be > 0 (or None for as fast as possible)")
        self._fd = fd
        self._name = name
        self._speed = speed
        self._clock = clock
        self._stream = is_fifo_or_tty(fd)
        self._loop = loop and not self._stream
        self._parser = EvemuParser(name)
        self._buf = b""
        self._eof = False
        self._closed = False
        self._pending: deque[tuple[RecordedEvent, int]] = deque()  # (event, arrival ns)
        self._anchor: tuple[int, int] | None = None  # (monotonic ns, recorded ns)
        self.events_replayed = 0
        self.loops_done = 0
        self._read_header(header_timeout_s)
        self.info = self._with_first_values(self._parser.device.info(f"evemu:{name}"))
        self.device_id = device_id or f"evemu:{os.path.basename(name) or name}"
        self._abs = {code: axis.value for code, axis in self.info.axes.items()}
        self._keys = dict.fromkeys(self.info.buttons, 0)
        if self._stream:
            os.set_blocking(fd, False)

    # -- reading ------------------------------------------------------------------------
    def _read_header(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not self._parser.header_done and not self._eof:
            if self._stream:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(
                        errno.ETIMEDOUT,
                        f"{self._name}: no complete evemu header within {timeout_s:.0f} s "
                        "(is evemu-record running at the other end?)",
                    )
                ready, _, _ = select.select([self._fd], [], [], left)
                if not ready:
                    continue
            self._pull()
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
        """Read what is available and parse complete lines into the pending queue; `arrival` is
        the time the data counts as arrived (the loop's wake-up time when read() pulls it)."""
        if self._eof or self._closed:
            return
        try:
            chunk = os.read(self._fd, _READ_CHUNK)
        except BlockingIOError:
            return
        if arrival is None:
            arrival = self._clock()
        if not chunk:
            self._eof = True
            if self._buf:
                self._feed(self._buf.decode("utf-8", "replace"), arrival)
                self._buf = b""
            return
        data = self._buf + chunk
        *lines, self._buf = data.split(b"\n")
        for raw in lines:
            self._feed(raw.decode("utf-8", "replace"), arrival)

    def _feed(self, line: str, arrival: int) -> None:
        ev = self._parser.feed_line(line)
        if ev is not None:
            self._pending.append((ev, arrival))

    def _due(self, ev: RecordedEvent, arrival: int) -> int:
        if self._speed is None:
            return arrival
        if self._anchor is None:
            # A pipe's first event plays when it arrived; a file starts when replay starts.
            self._anchor = (arrival if self._stream else self._clock(), ev.t_ns)
        mono0, rec0 = self._anchor
        return max(arrival, mono0 + int((ev.t_ns - rec0) / self._speed))

    def _restart(self) -> None:
        os.lseek(self._fd, 0, os.SEEK_SET)
        self._parser = EvemuParser(self._name)
        self._buf = b""
        self._eof = False
        self._anchor = None
        self.loops_done += 1
        self._read_header(1.0)

    # -- Source protocol ----------------------------------------------------------------
    def fileno(self) -> int | None:
        if self._closed or not self._stream or self._eof:
            return None
        return self._fd

    def next_due_ns(self) -> int | None:
        if self._closed:
            return None
        if not self._pending and not self._stream:
            self._pull()
        if self._pending:
            ev, arrival = self._pending[0]
            return self._due(ev, arrival)
        if self._eof:
            return 0  # read() now reports the end (or restarts a looped file)
        return None

    def read(self, now_ns: int) -> list[InputEvent]:
        if self._closed:
            raise SourceEnded(f"{self._name}: replay closed")
        if self._stream or len(self._pending) < 64:
            self._pull(now_ns)
        out: list[InputEvent] = []
        pending = self._pending
        while pending:
            ev, arrival = pending[0]
            if self._due(ev, arrival) > now_ns:
                break
            pending.popleft()
            if ev.type == EV_ABS:
                self._abs[ev.code] = ev.value
            elif ev.type == EV_KEY:
                self._keys[ev.code] = 1 if ev.value else 0
            out.append(InputEvent(ev.type, ev.code, ev.value, now_ns, ev.t_ns))
            if not pending and not self._eof and not self._stream:
                self._pull(now_ns)
        self.events_replayed += len(out)
        if not out and not pending and self._eof:
            if self._loop and self.events_replayed:
                self._restart()
                return out
            raise SourceEnded(f"{self._name}: recording ended after {self.events_replayed} events")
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
    """Replay `path` ('-' = stdin, a FIFO, or a file). Raises OSError / EvemuError naming it."""
    if path == "-":
        fd = os.dup(0)
        name = "stdin"
    else:
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError as exc:
            raise OSError(exc.errno, f"evemu recording {path}: {exc.strerror}") from exc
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
