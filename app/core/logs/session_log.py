"""Crash-safe CSV session log: one row per control frame, written by its own thread.

`SessionLog.write_frame` is called on the control path (input thread and link thread). It only
puts a tuple of immutable values into a bounded queue and returns; formatting, disk writes and
flushes happen on the writer thread. When the queue is full, rows are dropped and counted, never
waited for. A disk error (ENOSPC, EIO, a vanished directory) stops the log with a clear message in
`status().error` and through `on_error` (the engine turns it into a "log_error" event that the
bridge prints and the GUI shows); control keeps running. Rows are written whole: a write that
ends mid-row is cut back to the last whole row, and the sidecar's summary says
`"stopped": "disk full at row N"`. A small reserve file beside the log is held while logging and
removed just before the final sidecar is written, so that summary fits even on a full disk.
The format is documented in docs/log-format.md.

This module must never block the caller of `write_frame` / `note_event`, never import Qt, and
never raise from the control path.
"""

from __future__ import annotations

import bisect
import csv
import dataclasses
import enum
import errno
import io
import itertools
import json
import math
import os
import queue
import tempfile
import threading
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, BinaryIO, NoReturn

from app import __version__
from app.core import untrusted, xdg
from app.core.types import (
    AUX_ROLES,
    EXTRA_ROLES,
    ROLES,
    AxisInfo,
    ControlFrame,
    DeviceIdentity,
    DeviceInfo,
    DeviceKind,
    FrameResult,
    VehicleState,
)

LOG_FORMAT_VERSION = 1
FRAME_ROW = "frame"
EVENT_ROW = "event"
RC_CHANNELS = 8
RC_CHANNELS_MAX = 18  # issue 22: channels 9-18 carry aux / gimbal roles by a profile's map

# Column order is part of the format (docs/log-format.md); readers look columns up by name.
ROLE_COLUMNS: tuple[str, ...] = tuple(
    f"{role}_{part}" for role in ROLES for part in ("raw", "norm", "final")
)
# Issue 22's extra roles (aux1-aux6, gimbal_pitch, gimbal_yaw), after the six flight roles.
EXTRA_ROLE_COLUMNS: tuple[str, ...] = tuple(
    f"{role}_{part}" for role in EXTRA_ROLES for part in ("raw", "norm", "final")
)
MC_COLUMNS: tuple[str, ...] = ("mc_x", "mc_y", "mc_z", "mc_r")
MC_AUX_COLUMNS: tuple[str, ...] = tuple(f"mc_{role}" for role in AUX_ROLES)
RC_COLUMNS: tuple[str, ...] = tuple(f"rc_ch{i}" for i in range(1, RC_CHANNELS_MAX + 1))
VEHICLE_COLUMNS: tuple[str, ...] = (
    "veh_roll_deg",
    "veh_pitch_deg",
    "veh_yaw_deg",
    "veh_alt_m",
    "veh_mode",
    "veh_armed",
)
COLUMNS: tuple[str, ...] = (
    "t_s",
    "seq",
    "row",
    *ROLE_COLUMNS,
    *EXTRA_ROLE_COLUMNS,
    "buttons",
    "safety",
    "outcome",
    "protocol",
    *MC_COLUMNS,
    *MC_AUX_COLUMNS,
    *RC_COLUMNS,
    "latency_us",
    *VEHICLE_COLUMNS,
    "event",
    "detail",
)

_STOP = object()  # queue sentinel: the writer thread drains up to it and exits
_MAX_BATCH_ROWS = 256  # rows formatted per GIL hold before the writer yields (see _run)
_MAX_PENDING_ROWS = 2048  # write early rather than buffer more than this between flushes
_MAX_SIDECAR_EVENTS = 1000
_INT_LIMIT = 2**31  # evdev codes and values are 32-bit
SIDECAR_RESERVE_BYTES = 64 << 10  # room for the final sidecar (events are capped at 1000)

Opener = Callable[[Path], BinaryIO]


class SessionLogError(OSError):
    """The log could not be started (directory or file not writable). The message says why."""


class _PartialWrite(OSError):
    """A write failed after `written` bytes of the batch reached the file."""

    def __init__(self, cause: OSError, written: int) -> None:
        super().__init__(cause.errno, cause.strerror)
        self.cause = cause
        self.written = written


@dataclass(frozen=True, slots=True)
class LogStatus:
    """What the GUI and the bridge show about the log. `error` is None while all is well."""

    path: Path | None
    rows_written: int
    rows_dropped: int
    error: str | None
    active: bool


def percentile(sorted_values: list[float] | list[int], q: float) -> float:
    """q-th percentile (0..100) of an ascending list, linear between closest ranks (numpy's
    default method). Raises ValueError on an empty list."""
    if not sorted_values:
        raise ValueError("percentile of no values")
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile {q} outside 0..100")
    pos = (len(sorted_values) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(sorted_values) - 1)
    frac = pos - lo
    return float(sorted_values[lo]) + (float(sorted_values[hi]) - float(sorted_values[lo])) * frac


def latency_summary(latencies_us: Iterable[int | float]) -> dict[str, float | int | None]:
    """count, p50, p95, p99, max of event→datagram latencies in µs (None when there are none)."""
    values = sorted(latencies_us)
    if not values:
        return {"count": 0, "p50": None, "p95": None, "p99": None, "max": None}
    return {
        "count": len(values),
        "p50": percentile(values, 50),
        "p95": percentile(values, 95),
        "p99": percentile(values, 99),
        "max": float(values[-1]),
    }


def device_to_dict(device_id: str, info: DeviceInfo) -> dict[str, Any]:
    """Sidecar description of one device: identity, kind, absinfo of every axis, buttons."""
    ident = info.identity
    return {
        "device_id": device_id,
        "path": info.path,
        "name": ident.name,
        "usb_id": ident.usb_id,
        "bustype": ident.bustype,
        "version": ident.version,
        "phys": ident.phys,
        "uniq": ident.uniq,
        "kind": info.kind.value,
        "axes": [axis_to_dict(a) for a in info.axes.values()],
        "buttons": list(info.buttons),
    }


def axis_to_dict(axis: AxisInfo) -> dict[str, Any]:
    """One axis's code, name and absinfo as JSON (sidecars, `devices --json`)."""
    return {
        "code": axis.code,
        "name": axis.name,
        "min": axis.min,
        "max": axis.max,
        "fuzz": axis.fuzz,
        "flat": axis.flat,
        "resolution": axis.resolution,
        "value": axis.value,
    }


def device_from_dict(data: Mapping[str, Any], where: str) -> tuple[str, DeviceInfo]:
    """Inverse of `device_to_dict`. `where` names the place for messages ("FILE.json: devices[0]").

    Raises ValueError with `where: field: what is wrong` on a malformed entry."""

    def need(mapping: Mapping[str, Any], key: str, kind: type, ctx: str) -> Any:
        if key not in mapping:
            raise ValueError(f"{ctx}: field '{key}' is missing")
        value = mapping[key]
        if kind is int:
            return whole(mapping, key, None, ctx)
        if kind is str and not isinstance(value, str):
            raise ValueError(f"{ctx}: {key}: expected a string, got {_shown(value)}")
        return value

    def whole(mapping: Mapping[str, Any], key: str, default: int | None, ctx: str) -> int:
        # Integers only, within the 32-bit range evdev uses: a sidecar is user-editable text.
        value = mapping.get(key, default)
        if value is None:
            value = default if default is not None else 0
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{ctx}: {key}: expected an integer, got {_shown(value)}")
        if not -_INT_LIMIT <= value < _INT_LIMIT:
            raise ValueError(f"{ctx}: {key}: {value} is outside the 32-bit range")
        return value

    def text(mapping: Mapping[str, Any], key: str, default: str) -> str:
        value = mapping.get(key, default)
        return value if isinstance(value, str) else default

    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected an object, got {type(data).__name__}")
    device_id = need(data, "device_id", str, where)
    usb_id = data.get("usb_id")
    if isinstance(usb_id, str) and ":" in usb_id:
        vendor_text, _, product_text = usb_id.partition(":")
        try:
            vendor, product = int(vendor_text, 16), int(product_text, 16)
        except ValueError:
            raise ValueError(
                f"{where}: usb_id: expected 'vvvv:pppp' in hex, got {_shown(usb_id)}"
            ) from None
        if not (0 <= vendor <= 0xFFFF and 0 <= product <= 0xFFFF):
            raise ValueError(f"{where}: usb_id: expected 'vvvv:pppp' in hex, got {_shown(usb_id)}")
    else:
        vendor = whole(data, "vendor", 0, where)
        product = whole(data, "product", 0, where)
    identity = DeviceIdentity(
        name=text(data, "name", device_id),
        vendor=vendor,
        product=product,
        bustype=whole(data, "bustype", 0x03, where),
        version=whole(data, "version", 0, where),
        phys=text(data, "phys", ""),
        uniq=text(data, "uniq", ""),
    )
    axes: dict[int, AxisInfo] = {}
    raw_axes = data.get("axes", [])
    if not isinstance(raw_axes, list):
        raise ValueError(f"{where}: axes: expected a list, got {type(raw_axes).__name__}")
    for i, axis in enumerate(raw_axes):
        ctx = f"{where}: axes[{i}]"
        if not isinstance(axis, Mapping):
            raise ValueError(f"{ctx}: expected an object")
        code = need(axis, "code", int, ctx)
        if not 0 <= code <= 0x3F:
            raise ValueError(f"{ctx}: code: {code} is not an absolute axis code (0..63)")
        lo = need(axis, "min", int, ctx)
        hi = need(axis, "max", int, ctx)
        if hi <= lo:
            raise ValueError(f"{ctx}: min {lo} must be below max {hi}")
        axes[code] = AxisInfo(
            code=code,
            name=text(axis, "name", f"0x{code:02x}"),
            min=lo,
            max=hi,
            fuzz=whole(axis, "fuzz", 0, ctx),
            flat=whole(axis, "flat", 0, ctx),
            resolution=whole(axis, "resolution", 0, ctx),
            value=whole(axis, "value", lo, ctx),
        )
    try:
        kind = DeviceKind(data.get("kind", DeviceKind.OTHER.value))
    except (ValueError, TypeError):
        kind = DeviceKind.OTHER
    buttons = data.get("buttons", [])
    if not isinstance(buttons, list) or not all(
        isinstance(b, int) and not isinstance(b, bool) and 0 <= b <= 0x2FF for b in buttons
    ):
        raise ValueError(f"{where}: buttons: expected a list of key codes (0..0x2ff)")
    path = text(data, "path", device_id)
    return device_id, DeviceInfo(
        path=path, identity=identity, axes=axes, buttons=tuple(buttons), kind=kind
    )


def _shown(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _jsonable(obj: Any) -> Any:
    # json.dumps default=: dataclasses, enums, paths and sets become plain JSON values.
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, set | frozenset | tuple):
        return list(obj)
    raise TypeError(f"session log metadata: {type(obj).__name__} is not JSON serialisable")


def _utc_text(moment: datetime) -> str:
    return moment.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def _clean_text(value: object) -> str:
    # One physical line per row, so readers can name the line of a bad row.
    return str(value).replace("\r", " ").replace("\n", " ")


def _describe_os_error(exc: OSError, action: str, path: Path) -> str:
    code = errno.errorcode.get(exc.errno or 0, "")
    if exc.errno == errno.ENOSPC:
        what = "disk full"
    elif exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        what = "not writable"
    else:
        what = exc.strerror or str(exc)
    tag = f" ({code})" if code else ""
    return f"{what} {action} {path}{tag}"


def _default_opener(path: Path) -> BinaryIO:
    # Unbuffered + exclusive create: one write() syscall per flushed batch of whole rows, so a
    # killed process leaves whole rows; "x" never clobbers an existing log.
    return open(path, "xb", buffering=0)


class SessionLog:
    """One session's CSV log + JSON sidecar. Open once, write frames, close once."""

    def __init__(
        self,
        directory: Path | None = None,
        *,
        queue_size: int = 8192,
        flush_interval_s: float = 0.5,
        opener: Opener | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
        on_error: Callable[[str], None] | None = None,
    ) -> None:
        if queue_size < 1:
            raise ValueError(f"queue_size must be at least 1, got {queue_size}")
        if flush_interval_s <= 0:
            raise ValueError(f"flush_interval_s must be positive, got {flush_interval_s}")
        self._directory = Path(directory) if directory is not None else None
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
        self._flush_interval_s = flush_interval_s
        self._opener = opener or _default_opener
        self._clock = clock
        self._on_error = on_error
        self._bytes_written = 0  # bytes of whole rows (and the header) in the CSV
        self._stopped: str | None = None  # "disk full at row N" when logging stopped early
        self._reserve_path: Path | None = None
        self._accepting = False  # read without a lock on the control path (a bool is atomic)
        self._drop_lock = threading.Lock()
        self._dropped = 0
        self._written = 0
        self._error: str | None = None
        self._path: Path | None = None
        self._sidecar_path: Path | None = None
        self._metadata: dict[str, Any] = {}
        self._file: BinaryIO | None = None
        self._thread: threading.Thread | None = None
        self._start_ns = 0
        self._opened = False
        self._closed = False
        # Writer-thread state, read by close() after the thread has ended.
        self._latencies_us: list[int] = []
        self._events: list[dict[str, Any]] = []
        self._first_t_ns: int | None = None
        self._last_t_ns: int | None = None
        self._event_rows = 0
        self._state_entries: dict[str, int] = {}
        self._last_safety: str | None = None
        self._outcomes: dict[str, int] = {}

    # ------------------------------------------------------------------ lifecycle
    def open(self, metadata: dict[str, Any]) -> Path:
        """Create the CSV (header) and the sidecar, start the writer; return the CSV path.

        Raises SessionLogError (an OSError) with a message naming the path and the fix; the same
        message is in `status().error`."""
        if self._opened:
            raise RuntimeError("SessionLog.open() called twice; make a new SessionLog per session")
        self._opened = True
        directory = self._directory or (xdg.data_dir() / "sessions")
        try:
            # Level by level within a bounded depth: a 2,000-deep path is one line, never the
            # recursion of mkdir(parents=True).
            untrusted.prepare_directory(directory)
        except untrusted.UntrustedInputError as exc:
            self._fail_open(
                f"session log not started: {untrusted.short_path(directory)} {exc.message}"
                " — choose a writable directory (bridge --log DIR)"
            )
        self._start_ns = self._clock()
        started = datetime.now(UTC)
        stem = "session-" + datetime.now().strftime("%Y%m%d-%H%M%S")
        header = (",".join(COLUMNS) + "\n").encode("ascii")
        for attempt in range(1000):
            candidate = directory / (f"{stem}.csv" if attempt == 0 else f"{stem}-{attempt}.csv")
            if candidate.with_suffix(".json").exists():
                continue
            try:
                file = self._opener(candidate)
            except FileExistsError:
                continue
            except OSError as exc:
                self._fail_open(
                    f"session log not started: {_describe_os_error(exc, 'creating', candidate)}"
                    " — choose a writable directory (bridge --log DIR)"
                )
            break
        else:
            self._fail_open(f"session log not started: 1000 logs named {stem}* in {directory}")
        self._file = file
        self._path = candidate
        self._sidecar_path = candidate.with_suffix(".json")
        try:
            self._write_all(header)
            self._bytes_written = len(header)
        except OSError as exc:
            self._close_file()
            self._fail_open(
                "session log not started: "
                f"{_describe_os_error(exc, 'writing', candidate)} — free space or choose another"
                " directory"
            )
        meta = dict(metadata)
        meta.setdefault("app_version", __version__)
        meta.update(
            log_format=LOG_FORMAT_VERSION,
            csv=candidate.name,
            started_utc=_utc_text(started),
            started_monotonic_ns=self._start_ns,
            summary=None,
        )
        self._metadata = meta
        try:
            self._write_sidecar()
        except (OSError, TypeError, ValueError) as exc:
            self._close_file()
            detail = (
                _describe_os_error(exc, "writing", self._sidecar_path)
                if isinstance(exc, OSError)
                else f"{self._sidecar_path}: {exc}"
            )
            self._fail_open(f"session log not started: {detail}")
        self._make_reserve(candidate)
        self._accepting = True
        self._thread = threading.Thread(target=self._run, name="session-log-writer", daemon=True)
        self._thread.start()
        return candidate

    def close(self, summary: dict[str, Any] | None = None, *, timeout_s: float = 5.0) -> None:
        """Stop accepting rows, write what is queued, fsync, and add the summary to the sidecar.

        `summary` entries (e.g. the engine's estops / failsafes / frames_sent) are merged over the
        log's own. Safe to call twice and after an error."""
        if self._closed or not self._opened:
            return
        self._closed = True
        self._accepting = False
        thread = self._thread
        if thread is not None:
            try:
                self._queue.put(_STOP, timeout=timeout_s)
            except queue.Full:
                self._set_error(f"session log {self._path}: writer stuck, queue did not drain")
            thread.join(timeout_s)
            if thread.is_alive():
                self._set_error(f"session log {self._path}: writer did not finish in {timeout_s}s")
                return
        if self._file is not None:
            try:
                os.fsync(self._file.fileno())
            except (OSError, AttributeError, io.UnsupportedOperation, ValueError):
                pass  # fsync is best effort (pipes, test files); data was already written
            if self._unlinked():  # deleted since the last flush: kept elsewhere before closing
                self._stop_unlinked()
            self._close_file()
        self._drop_reserve()  # its space is for the sidecar below
        if self._sidecar_path is None:
            return
        self._metadata["summary"] = self._summary(summary)
        try:
            self._write_sidecar()
            if not self._sidecar_path.exists():  # the folder went between write and rename
                raise FileNotFoundError(
                    errno.ENOENT, "its folder was removed", str(self._sidecar_path)
                )
        except OSError as exc:
            if exc.errno != errno.ENOSPC:
                self._set_error(f"session log summary not written: {self._sidecar_path}: {exc}")
                return
            # Still no room: the event list is the only part that can be long; drop it.
            self._metadata["summary"]["events"] = []
            self._metadata["summary"]["events_dropped_for_space"] = True
            try:
                self._write_sidecar()
            except OSError as exc2:
                self._set_error(f"session log summary not written: {self._sidecar_path}: {exc2}")
        except (TypeError, ValueError) as exc:
            self._set_error(f"session log summary not written: {self._sidecar_path}: {exc}")

    def status(self) -> LogStatus:
        return LogStatus(
            path=self._path,
            rows_written=self._written,
            rows_dropped=self._dropped,
            error=self._error,
            active=self._accepting,
        )

    @property
    def sidecar_path(self) -> Path | None:
        return self._sidecar_path

    # ------------------------------------------------------------------ control path
    def write_frame(
        self,
        frame: ControlFrame,
        result: FrameResult | None,
        safety_state: str,
        vehicle: VehicleState | None,
    ) -> None:
        """Queue one frame row. Never blocks, never raises; a full queue drops and counts it.

        All arguments are immutable snapshots, so only references are queued (the frame's raw /
        normalised dicts must not be mutated after the frame is emitted)."""
        if not self._accepting:
            return
        try:
            self._queue.put_nowait((FRAME_ROW, frame, result, safety_state, vehicle))
        except queue.Full:
            with self._drop_lock:
                self._dropped += 1

    def note_event(self, kind: str, detail: str) -> None:
        """Log an event (estop, failsafe, transition, ...) as an `event` row stamped now."""
        if not self._accepting:
            return
        try:
            self._queue.put_nowait((EVENT_ROW, self._clock(), kind, detail))
        except queue.Full:
            with self._drop_lock:
                self._dropped += 1

    # ------------------------------------------------------------------ writer thread
    def _run(self) -> None:
        pending: list[list[str]] = []
        last_flush = time.monotonic()
        stopping = False
        while not stopping:
            wait = max(0.0, last_flush + self._flush_interval_s - time.monotonic())
            try:
                item = self._queue.get(timeout=wait)
            except queue.Empty:
                item = None
            # Format a bounded batch, then yield the GIL (the sleep below / the next get), so
            # the input thread is never held off for long by log formatting.
            count = 0
            while item is not None:
                if item is _STOP:
                    stopping = True
                    break
                pending.append(self._format(item))
                count += 1
                if count >= _MAX_BATCH_ROWS:
                    break
                try:
                    item = self._queue.get_nowait()
                except queue.Empty:
                    item = None
            due = time.monotonic() - last_flush >= self._flush_interval_s
            if pending and (due or stopping or len(pending) >= _MAX_PENDING_ROWS):
                if not self._flush_rows(pending):
                    return
                pending = []
            if due or not pending:
                last_flush = time.monotonic()
            if count >= _MAX_BATCH_ROWS:
                time.sleep(0)

    def _flush_rows(self, rows: list[list[str]]) -> bool:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        pieces: list[bytes] = []
        for row in rows:  # one piece per row, so a failed write can be cut back to a whole row
            buffer.seek(0)
            buffer.truncate()
            writer.writerow(row)
            pieces.append(buffer.getvalue().encode("utf-8"))
        ends = list(itertools.accumulate(map(len, pieces)))  # each row's end within the batch
        data = b"".join(pieces)
        try:
            self._write_all(data)
        except OSError as exc:
            written = exc.written if isinstance(exc, _PartialWrite) else 0
            cause = exc.cause if isinstance(exc, _PartialWrite) else exc
            whole = bisect.bisect_right(ends, written)  # rows that reached the file whole
            boundary = ends[whole - 1] if whole else 0
            self._count_written(rows[:whole])
            self._bytes_written += boundary
            if written > boundary:
                self._truncate_partial_row()
            self._accepting = False
            lost = len(rows) - whole + self._discard_queue()
            with self._drop_lock:
                self._dropped += lost
            assert self._path is not None
            if cause.errno == errno.ENOSPC:
                self._stopped = f"disk full at row {self._written}"
            else:
                self._stopped = f"write error at row {self._written}: {cause.strerror or cause}"
            self._set_error(
                f"session log stopped: {_describe_os_error(cause, 'writing', self._path)} at row "
                f"{self._written} — free space and start a new log; control continues"
            )
            self._close_file()
            if self._on_error is not None and self._error is not None:
                try:
                    self._on_error(self._error)
                except Exception:  # a listener's fault must not kill the writer's cleanup
                    pass
            return False
        self._count_written(rows)
        self._bytes_written += len(data)
        if self._unlinked():
            self._stop_unlinked()
            return False
        return True

    def _unlinked(self) -> bool:
        """The CSV was deleted (or its folder removed) while open: every write still succeeds,
        into an inode nobody can reach, so it is asked of the open file (st_nlink == 0)."""
        try:
            return os.fstat(self._file.fileno()).st_nlink == 0  # type: ignore[union-attr]
        except (OSError, AttributeError, ValueError, io.UnsupportedOperation):
            return False  # a pipe or a test file without a descriptor: nothing to ask

    def _stop_unlinked(self) -> None:
        """Stop like a full disk, after copying what the deleted CSV holds to a place that
        exists (the default session folder, else the temporary folder), and say where."""
        assert self._path is not None
        gone = self._path
        self._accepting = False
        with self._drop_lock:
            self._dropped += self._discard_queue()
        kept = self._rescue_rows()
        self._stopped = f"log file deleted at row {self._written}"
        where = (
            f"the {self._written} rows written are kept in {kept}"
            if kept is not None
            else f"the {self._written} rows written could not be kept anywhere"
        )
        self._set_error(
            f"session log stopped: {gone} was deleted (its folder removed?) at row "
            f"{self._written}; {where} — start a new log; control continues"
        )
        self._close_file()
        if kept is not None:
            self._path = kept
            self._sidecar_path = kept.with_suffix(".json")
            self._metadata["csv"] = kept.name
        else:
            self._sidecar_path = None
        if self._on_error is not None and self._error is not None:
            try:
                self._on_error(self._error)
            except Exception:  # a listener's fault must not kill the writer's cleanup
                pass

    def _rescue_rows(self) -> Path | None:
        """Copy the open, deleted CSV (through /proc/self/fd) to a folder that exists."""
        assert self._file is not None and self._path is not None
        try:
            source = os.open(f"/proc/self/fd/{self._file.fileno()}", os.O_RDONLY | os.O_CLOEXEC)
        except (OSError, AttributeError, ValueError, io.UnsupportedOperation):
            return None
        try:
            for folder in (xdg.data_dir() / "sessions", Path(tempfile.gettempdir())):
                if folder == self._path.parent:
                    continue
                try:
                    untrusted.prepare_directory(folder)
                except untrusted.UntrustedInputError:
                    continue
                for attempt in range(100):
                    name = f"rescued-{self._path.stem}{f'-{attempt}' if attempt else ''}.csv"
                    target = folder / name
                    try:
                        out = os.open(target, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
                    except FileExistsError:
                        continue
                    except OSError:
                        break
                    try:
                        os.lseek(source, 0, os.SEEK_SET)
                        while chunk := os.read(source, 1 << 20):
                            os.write(out, chunk)
                    except OSError:
                        os.close(out)
                        target.unlink(missing_ok=True)
                        break
                    os.close(out)
                    return target
            return None
        finally:
            os.close(source)

    def _count_written(self, rows: list[list[str]]) -> None:
        frames = sum(1 for row in rows if row[2] == FRAME_ROW)
        self._written += frames
        self._event_rows += len(rows) - frames

    def _truncate_partial_row(self) -> None:
        # Cut the file back to the last whole row, so readers never see half a row. Truncating
        # frees space, so it works on a full disk; a file object without truncate (a pipe, a
        # test fake) keeps what it has.
        truncate = getattr(self._file, "truncate", None)
        if truncate is None:
            return
        try:
            truncate(self._bytes_written)
        except (OSError, ValueError, io.UnsupportedOperation):
            pass

    def _make_reserve(self, csv_path: Path) -> None:
        path = csv_path.with_name(f".{csv_path.name}.reserve")
        try:
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except OSError:
            return  # no reserve: the summary may then not fit on a full disk, nothing worse
        try:
            os.write(fd, bytes(SIDECAR_RESERVE_BYTES))
        except OSError:
            os.close(fd)
            path.unlink(missing_ok=True)
            return
        os.close(fd)
        self._reserve_path = path

    def _drop_reserve(self) -> None:
        path, self._reserve_path = self._reserve_path, None
        if path is not None:
            try:
                path.unlink(missing_ok=True)
            except OSError:
                pass

    def _discard_queue(self) -> int:
        lost = 0
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return lost
            if item is not _STOP:
                lost += 1

    def _write_all(self, data: bytes) -> None:
        """Write all of `data`; on failure raise _PartialWrite saying how much got written."""
        assert self._file is not None
        view = memoryview(data)
        written = 0
        try:
            while view:
                n = self._file.write(view)
                if n is None:  # non-blocking raw file with nothing written; treat as a stall
                    raise OSError(errno.EAGAIN, "write would block")
                view = view[n:]
                written += n
            self._file.flush()
        except _PartialWrite:
            raise
        except OSError as exc:
            raise _PartialWrite(exc, written) from exc

    def _format(self, item: tuple[Any, ...]) -> list[str]:
        if item[0] == EVENT_ROW:
            _, t_ns, kind, detail = item
            self._note_event_summary(t_ns, str(kind), str(detail))
            row = [""] * len(COLUMNS)
            row[0] = f"{(t_ns - self._start_ns) / 1e9:.6f}"
            row[2] = EVENT_ROW
            row[-2] = _clean_text(kind)
            row[-1] = _clean_text(detail)
            return row
        _, frame, result, safety_state, vehicle = item
        t_ns = frame.t_event_ns or frame.t_frame_ns or self._clock()
        if self._first_t_ns is None:
            self._first_t_ns = t_ns
        self._last_t_ns = t_ns
        row = [f"{(t_ns - self._start_ns) / 1e9:.6f}", str(frame.seq), FRAME_ROW]
        raw = frame.raw
        normalised = frame.normalised
        for role in ROLES:
            value = raw.get(role)
            row.append("" if value is None else str(int(value)))
            norm = normalised.get(role)
            row.append("" if norm is None else f"{norm:.6f}")
            row.append(f"{getattr(frame, role):.6f}")
        aux = frame.aux
        for role in EXTRA_ROLES:  # empty: nothing gives that role now
            value = aux.get(role)
            if value is None:
                row.extend(("", "", ""))
                continue
            raw_value = raw.get(role)
            row.append("" if raw_value is None else str(int(raw_value)))
            norm = normalised.get(role)
            row.append("" if norm is None else f"{norm:.6f}")
            row.append(f"{value:.6f}")
        row.append(str(frame.buttons))
        safety = _clean_text(getattr(safety_state, "value", safety_state))
        row.append(safety)
        if safety != self._last_safety:
            self._state_entries[safety] = self._state_entries.get(safety, 0) + 1
            self._last_safety = safety
        if result is None:
            row.extend([""] * (2 + len(MC_COLUMNS) + len(MC_AUX_COLUMNS) + len(RC_COLUMNS) + 1))
            self._outcomes["unsent"] = self._outcomes.get("unsent", 0) + 1
        else:
            row.append(_clean_text(result.outcome))
            row.append(_clean_text(result.protocol))
            self._outcomes[result.outcome] = self._outcomes.get(result.outcome, 0) + 1
            payload = result.payload
            for key in ("x", "y", "z", "r", *AUX_ROLES):  # aux: only those sent (enabled)
                value = payload.get(key)
                row.append("" if value is None else str(int(value)))
            for i in range(1, RC_CHANNELS_MAX + 1):
                value = payload.get(f"ch{i}")
                row.append("" if value is None else str(int(value)))
            latency_ns = result.latency_ns
            if latency_ns is None:
                row.append("")
            else:
                latency_us = latency_ns // 1000
                self._latencies_us.append(latency_us)
                row.append(str(latency_us))
        if vehicle is None or not (
            vehicle.t_attitude_ns or vehicle.t_heartbeat_ns or vehicle.t_position_ns
        ):
            row.extend([""] * len(VEHICLE_COLUMNS))
        else:
            row.extend(
                (
                    f"{math.degrees(vehicle.roll):.2f}",
                    f"{math.degrees(vehicle.pitch):.2f}",
                    f"{math.degrees(vehicle.yaw):.2f}",
                    f"{vehicle.alt_m:.2f}",
                    _clean_text(vehicle.mode),
                    "1" if vehicle.armed else "0",
                )
            )
        row.extend(("", ""))
        return row

    def _note_event_summary(self, t_ns: int, kind: str, detail: str) -> None:
        if len(self._events) < _MAX_SIDECAR_EVENTS:
            t_s = round((t_ns - self._start_ns) / 1e9, 6)
            self._events.append({"t_s": t_s, "kind": kind, "detail": detail})

    # ------------------------------------------------------------------ helpers
    def _summary(self, extra: dict[str, Any] | None) -> dict[str, Any]:
        duration = 0.0
        if self._first_t_ns is not None and self._last_t_ns is not None:
            duration = (self._last_t_ns - self._first_t_ns) / 1e9
        summary: dict[str, Any] = {
            "rows": self._written,
            "event_rows": self._event_rows,
            "rows_dropped": self._dropped,
            "duration_s": round(duration, 6),
            "estops": self._state_entries.get("ESTOP", 0),
            "failsafes": self._state_entries.get("FAILSAFE", 0),
            "outcomes": dict(self._outcomes),
            "latency_us": latency_summary(self._latencies_us),
            "events": list(self._events),
            "ended_utc": _utc_text(datetime.now(UTC)),
            "error": self._error,
            "stopped": self._stopped,
        }
        if extra:
            summary.update(extra)
        return summary

    def _write_sidecar(self) -> None:
        assert self._sidecar_path is not None
        text = json.dumps(self._metadata, indent=2, default=_jsonable)
        tmp = self._sidecar_path.with_name(self._sidecar_path.name + ".tmp")
        try:
            with open(tmp, "w", encoding="utf-8") as fh:
                fh.write(text + "\n")
            os.replace(tmp, self._sidecar_path)
        except OSError:
            tmp.unlink(missing_ok=True)  # never leave a half sidecar behind
            raise

    def _close_file(self) -> None:
        file, self._file = self._file, None
        if file is not None:
            try:
                file.close()
            except OSError as exc:
                if self._error is None:
                    self._set_error(f"session log {self._path}: closing failed: {exc}")

    def _set_error(self, message: str) -> None:
        if self._error is None:
            self._error = message

    def _fail_open(self, message: str) -> NoReturn:
        self._set_error(message)
        raise SessionLogError(message)
