"""Read and analyse a CSV session log: timing, latency, jitter at rest, safety events.

`read_log` parses what it can and collects one warning per bad line ("FILE:LINE: what is
wrong"); it raises `LogReadError` only when nothing at all could be read (missing file, not a
regular file, too large, no header).
Limits (docs/log-format.md): a regular file (never a FIFO or /dev/zero) of at most 4 GiB, lines
of at most 64 KiB (a longer one is skipped with a warning, read in bounded pieces), `t_s` within
±1e9 s (rows outside are skipped), numeric cells finite and within ±1e15 (others count as empty,
with a warning), a sidecar of at most 16 MiB read as `app.core.untrusted` JSON. Linear time.
`analyze` turns the parsed columns into the numbers `motion-cockpit analyze` prints. The format
is the one `app.core.logs.session_log` writes (docs/log-format.md); columns are looked up by
name, so extra or reordered columns are fine.

Offline only: never used on the control path; no Qt here (the PNG report is `app.report`).
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from app.core import untrusted
from app.core.logs.session_log import EVENT_ROW, FRAME_ROW, latency_summary
from app.core.text import printable
from app.core.types import AUX_ROLES, CENTRED_ROLES, EXTRA_ROLES, ROLES

DEFAULT_REST_BAND = 0.02  # ± normalised units the value may wander and still be "at rest"
DEFAULT_REST_MIN_S = 0.5  # shortest stretch that counts as a rest window
_MIN_REST_FRAMES = 3  # a standard deviation needs a few samples to mean anything

NUMERIC_COLUMNS: tuple[str, ...] = (
    *(f"{role}_{part}" for role in ROLES for part in ("raw", "norm", "final")),
    "buttons",
    "latency_us",
    "mc_x",
    "mc_y",
    "mc_z",
    "mc_r",
    "veh_roll_deg",
    "veh_pitch_deg",
    "veh_yaw_deg",
    "veh_alt_m",
    "veh_armed",
)
# Issue 22's additions: read when there, not missed when absent (older logs lack them).
OPTIONAL_NUMERIC_COLUMNS: tuple[str, ...] = (
    *(f"{role}_{part}" for role in EXTRA_ROLES for part in ("raw", "norm", "final")),
    *(f"mc_{role}" for role in AUX_ROLES),
    *(f"rc_ch{i}" for i in range(1, 19)),
)
TEXT_COLUMNS: tuple[str, ...] = ("safety", "outcome", "protocol", "veh_mode")
REQUIRED_COLUMNS: tuple[str, ...] = ("t_s", "row")
_MAX_WARNINGS = 200  # beyond this, count them instead of listing each
MAX_LOG_BYTES = 4 << 30
MAX_LINE_CHARS = 64 << 10  # a session log row is well under 1 KiB
MAX_ABS_TIME_S = 1e9  # ~31 years: any real session time, and float-exact to the microsecond
MAX_ABS_CELL = 1e15  # raw counts, µs, degrees, metres: all far below; beyond, arithmetic breaks
MAX_SIDECAR_BYTES = 16 << 20
MAX_SIDECAR_DEPTH = 32


class LogReadError(Exception):
    """Nothing could be read from the log. The message names the file and the problem."""


class SidecarError(LogReadError):
    """The sidecar could not be read (a warning for analysis; fatal for replay)."""


@dataclass(frozen=True, slots=True)
class LogEvent:
    t_s: float
    kind: str
    detail: str
    line: int


@dataclass
class LogData:
    """The readable part of one log, column by column (frame rows only; NaN = empty cell)."""

    path: Path
    columns: tuple[str, ...]
    t_s: np.ndarray
    seq: np.ndarray
    numeric: dict[str, np.ndarray]
    text: dict[str, list[str]]
    lines: list[int]
    events: list[LogEvent]
    warnings: list[str]
    sidecar: dict[str, Any] | None
    total_lines: int

    @property
    def frames(self) -> int:
        return len(self.t_s)

    def column(self, name: str) -> np.ndarray:
        """A numeric column; all-NaN when the log has no such column."""
        values = self.numeric.get(name)
        return values if values is not None else np.full(self.frames, np.nan)


@dataclass(frozen=True, slots=True)
class AxisJitter:
    """Spread of one control while the pilot holds it still (pooled std over rest windows)."""

    role: str
    rest_frames: int
    windows: int
    rest_s: float
    raw_std_counts: float | None
    norm_std: float | None
    final_std: float | None

    @property
    def filter_ratio(self) -> float | None:
        """final / normalised jitter: below 1 means the filter and dead zone calmed the axis."""
        if self.norm_std is None or self.final_std is None or self.norm_std == 0:
            return None
        return self.final_std / self.norm_std


@dataclass(frozen=True, slots=True)
class Transition:
    t_s: float
    before: str
    after: str


@dataclass(frozen=True, slots=True)
class StoryCounts:
    """What happened to the vehicle, counted from event rows (docs/log-format.md)."""

    link_losses: int = 0
    link_losses_armed: int = 0  # the last frame row before the loss showed the vehicle armed
    links_regained: int = 0
    vehicle_changes: int = 0
    arm_requests: int = 0
    arm_refusals: int = 0
    arms: int = 0
    vehicle_disarms: int = 0
    estops_confirmed: int = 0


@dataclass
class LogAnalysis:
    path: Path
    frames: int
    duration_s: float
    frame_rate_hz: float | None
    sent: int
    send_rate_hz: float | None
    outcomes: dict[str, int]
    latency_us: dict[str, float | int | None]
    jitter: list[AxisJitter]
    transitions: list[Transition]
    estops: int
    failsafes: int
    events: list[LogEvent]
    rows_dropped: int | None
    started_utc: str | None
    app_version: str | None
    rest_band: float
    rest_min_s: float
    warnings: list[str] = field(default_factory=list)
    story: StoryCounts = field(default_factory=lambda: StoryCounts())

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-ready dict (what `analyze --json` prints); a number that is not finite
        becomes null, so the JSON is always valid."""
        return _finite_or_null(self._dict())

    def _dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "frames": self.frames,
            "duration_s": self.duration_s,
            "frame_rate_hz": self.frame_rate_hz,
            "sent": self.sent,
            "send_rate_hz": self.send_rate_hz,
            "outcomes": dict(self.outcomes),
            "latency_us": dict(self.latency_us),
            "jitter_at_rest": {
                j.role: {**asdict(j), "filter_ratio": j.filter_ratio} for j in self.jitter
            },
            "rest_definition": {"band": self.rest_band, "min_s": self.rest_min_s},
            "estops": self.estops,
            "failsafes": self.failsafes,
            **asdict(self.story),
            "transitions": [asdict(t) for t in self.transitions],
            "events": [asdict(e) for e in self.events],
            "rows_dropped": self.rows_dropped,
            "started_utc": self.started_utc,
            "app_version": self.app_version,
            "warnings": list(self.warnings),
        }


def _finite_or_null(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite_or_null(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_or_null(v) for v in value]
    if isinstance(value, np.generic):
        return _finite_or_null(value.item())
    return value


# ---------------------------------------------------------------------- reading
def _split(line: str) -> list[str]:
    # The writer never quotes numeric fields; only text cells with commas need the csv module.
    if '"' not in line:
        return line.split(",")
    return next(csv.reader([line]))


def read_log(path: Path) -> LogData:
    """Parse a session log; bad rows become warnings naming their line. Raises LogReadError when
    the file is missing, unreadable, not a regular file, too large, empty, or has no header."""
    path = Path(path)
    where = untrusted.display_path(path)
    try:
        fd = untrusted.open_regular(path, MAX_LOG_BYTES)
    except FileNotFoundError:
        raise LogReadError(f"{where}: no such file — give the path of a session-*.csv") from None
    except IsADirectoryError:
        raise LogReadError(f"{where}: is a directory — give the path of a session-*.csv") from None
    except OSError as exc:
        raise LogReadError(f"{where}: cannot read: {untrusted.os_error_text(exc)}") from None
    except untrusted.UntrustedInputError as exc:
        raise LogReadError(f"{where}: {exc.message} — give the path of a session-*.csv") from None
    try:
        with open(fd, encoding="utf-8", errors="replace", newline="") as handle:
            return _parse(path, handle)
    except OSError as exc:
        raise LogReadError(f"{where}: cannot read: {untrusted.os_error_text(exc)}") from None


def _lines(
    handle: TextIO,
    warn: Callable[[str], None],
    where: str,
    on_long: Callable[[int, str], None] = lambda _line_no, _piece: None,
) -> Iterator[tuple[int, str]]:
    """(line number, line) with lines longer than MAX_LINE_CHARS skipped (and named): read in
    bounded pieces, so a 100 MB line without a newline costs neither memory nor quadratic time.
    `on_long(line_no, first_piece)` may raise to end the read at such a line."""
    line_no = 0
    while True:
        line = handle.readline(MAX_LINE_CHARS + 1)
        if not line:
            return
        line_no += 1
        if len(line) > MAX_LINE_CHARS and not line.endswith("\n"):
            on_long(line_no, line)
            length = len(line)
            while line and not line.endswith("\n"):
                line = handle.readline(MAX_LINE_CHARS)
                length += len(line)
            warn(
                f"{where}:{line_no}: line of {length} characters, longer than "
                f"{MAX_LINE_CHARS}; skipped"
            )
            continue
        yield line_no, line


def _not_text(piece: str) -> str:
    """What a line that cannot be a header is: NUL bytes, or only too long."""
    nul = piece.find("\0")
    if nul >= 0:
        return f"NUL bytes (the first at character {nul + 1}), not text"
    return f"a line longer than {MAX_LINE_CHARS // 1024} KiB before any header row"


def _cell(text: str) -> float:
    """A numeric cell: NaN when empty; ValueError when not a number; OverflowError when not
    finite or beyond ±MAX_ABS_CELL."""
    if not text:
        return math.nan
    value = float(text)
    if math.isnan(value):
        return math.nan
    if not -MAX_ABS_CELL <= value <= MAX_ABS_CELL:
        raise OverflowError(text)
    return value


def _parse(path: Path, handle: TextIO) -> LogData:
    warnings: list[str] = []
    extra_warnings = 0

    def warn(message: str) -> None:
        nonlocal extra_warnings
        if len(warnings) < _MAX_WARNINGS:
            warnings.append(message)
        else:
            extra_warnings += 1

    header: list[str] | None = None
    index: dict[str, int] = {}
    t_values: list[float] = []
    seq_values: list[float] = []
    numeric_values: dict[str, list[float]] = {}
    text_values: dict[str, list[str]] = {}
    lines: list[int] = []
    events: list[LogEvent] = []
    line_no = 0
    where = untrusted.display_path(path)

    def long_line(number: int, piece: str) -> None:
        # Before the header a session log has nothing this long: a 2 GB file of NUL bytes or
        # one huge line is named at its first 64 KiB, not scanned to its end.
        if header is None:
            raise LogReadError(f"{where}:{number}: {_not_text(piece)}; not a session log")

    for line_no, line in _lines(handle, warn, where, long_line):
        if line_no == 1 and line.startswith("\ufeff"):
            line = line[1:]  # a UTF-8 byte order mark (spreadsheet export): not part of t_s
        line = line.rstrip("\r\n")
        if header is None and "\0" in line:  # a row's NUL bytes are a garbled row below
            raise LogReadError(f"{where}:{line_no}: {_not_text(line)}; not a session log")
        if not line.strip():
            continue
        try:
            fields = _split(line)
        except csv.Error as exc:
            if header is None:
                raise LogReadError(f"{path}:{line_no}: unreadable header: {exc}") from None
            warn(f"{path}:{line_no}: unreadable row ({exc}); skipped")
            continue
        if header is None:
            header = [name.strip() for name in fields]
            missing = [name for name in REQUIRED_COLUMNS if name not in header]
            if missing:
                raise LogReadError(
                    f"{path}:{line_no}: no header row — expected column names including "
                    f"{', '.join(REQUIRED_COLUMNS)} (missing {', '.join(missing)}); is this a "
                    "Motion Cockpit session log?"
                )
            doubled = [name for name in dict.fromkeys(header) if header.count(name) > 1]
            if doubled:
                columns = "; ".join(
                    f"{name} in columns "
                    + " and ".join(str(i + 1) for i, n in enumerate(header) if n == name)
                    for name in doubled[:3]
                )
                raise LogReadError(
                    f"{where}:{line_no}: the header names a column twice ({_short(columns)}); "
                    "which one holds the data is not known — is this a Motion Cockpit session "
                    "log?"
                )
            index = {name: i for i, name in enumerate(header)}
            numeric_values = {
                name: [] for name in (*NUMERIC_COLUMNS, *OPTIONAL_NUMERIC_COLUMNS) if name in index
            }
            text_values = {name: [] for name in TEXT_COLUMNS if name in index}
            absent = [name for name in (*NUMERIC_COLUMNS, *TEXT_COLUMNS) if name not in index]
            if absent:
                warn(f"{path}:{line_no}: header lacks columns {', '.join(absent)}")
            continue
        if len(fields) != len(header):
            hint = "truncated row?" if len(fields) < len(header) else "garbled row?"
            warn(f"{path}:{line_no}: expected {len(header)} fields, got {len(fields)} ({hint})")
            continue
        kind = fields[index["row"]]
        try:
            t_s = float(fields[index["t_s"]])
        except ValueError:
            warn(f"{path}:{line_no}: t_s: {fields[index['t_s']]!r} is not a number; skipped")
            continue
        if not -MAX_ABS_TIME_S <= t_s <= MAX_ABS_TIME_S:  # also NaN and ±inf
            warn(
                f"{path}:{line_no}: t_s: {_short(fields[index['t_s']])} is not a time within "
                f"±{MAX_ABS_TIME_S:g} s; skipped"
            )
            continue
        if kind == EVENT_ROW:
            events.append(
                LogEvent(
                    t_s,
                    fields[index["event"]] if "event" in index else "",
                    fields[index["detail"]] if "detail" in index else "",
                    line_no,
                )
            )
            continue
        if kind != FRAME_ROW:
            warn(f"{path}:{line_no}: row: {kind!r} is neither 'frame' nor 'event'; skipped")
            continue
        parsed: dict[str, float] = {}
        bad = None
        for name in (*numeric_values, "seq"):
            if name not in index:
                continue
            cell = fields[index[name]]
            try:
                parsed[name] = _cell(cell)
            except OverflowError:
                parsed[name] = math.nan
                warn(
                    f"{path}:{line_no}: {name}: {_short(cell)} is not a finite number within "
                    f"±{MAX_ABS_CELL:g}; read as empty"
                )
            except ValueError:
                bad = f"{path}:{line_no}: {name}: {_short(cell)!r} is not a number; row skipped"
                break
        if bad is not None:
            warn(bad)
            continue
        t_values.append(t_s)
        seq_values.append(parsed.get("seq", math.nan))
        for name, values in numeric_values.items():
            values.append(parsed[name])
        for name, texts in text_values.items():
            texts.append(fields[index[name]])
        lines.append(line_no)
    if header is None:
        raise LogReadError(
            f"{path}: empty file, no header row — nothing was logged, or this is not a session log"
        )
    if extra_warnings:
        warnings.append(f"{path}: {extra_warnings} more bad rows not listed")
    return LogData(
        path=path,
        columns=tuple(header),
        t_s=np.asarray(t_values, dtype=float),
        seq=np.asarray(seq_values, dtype=float),
        numeric={name: np.asarray(v, dtype=float) for name, v in numeric_values.items()},
        text=text_values,
        lines=lines,
        events=events,
        warnings=warnings,
        sidecar=_read_sidecar(path, warnings),
        total_lines=line_no,
    )


def _short(text: str) -> str:
    return text if len(text) <= 40 else text[:37] + "..."


def read_sidecar(csv_path: Path) -> dict[str, Any]:
    """The log's JSON sidecar as a dict, within the limits; raises FileNotFoundError when there
    is none and SidecarError (naming the file) when it cannot be read or is not a JSON object."""
    sidecar = csv_path.with_suffix(".json")
    where = untrusted.display_path(sidecar)
    try:
        data = untrusted.read_json_file(
            sidecar, max_bytes=MAX_SIDECAR_BYTES, max_depth=MAX_SIDECAR_DEPTH
        )
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise SidecarError(f"{where}: cannot read: {untrusted.os_error_text(exc)}") from None
    except untrusted.UntrustedInputError as exc:
        position = f":{exc.line}" if exc.line is not None else ""
        what = exc.message.removeprefix("invalid JSON: ")
        what = f"sidecar is not valid JSON ({what})" if what != exc.message else f"sidecar: {what}"
        raise SidecarError(f"{where}{position}: {what}") from None
    if not isinstance(data, dict):
        raise SidecarError(f"{where}: not a JSON object")
    return data


def _read_sidecar(csv_path: Path, warnings: list[str]) -> dict[str, Any] | None:
    try:
        return read_sidecar(csv_path)
    except FileNotFoundError:
        return None
    except SidecarError as exc:
        warnings.append(f"{exc}; sidecar ignored")
        return None


# ---------------------------------------------------------------------- analysis
def rest_windows(
    t_s: np.ndarray, values: np.ndarray, band: float, min_s: float
) -> list[tuple[int, int]]:
    """[start, end) index ranges where `values` stays within a range of 2·band (±band around the
    window's middle) for at least `min_s` seconds. Greedy, left to right; NaN ends a window."""
    windows: list[tuple[int, int]] = []
    n = len(values)
    start = 0
    lo = hi = float(values[0]) if n else math.nan
    width = 2.0 * band

    def close(end: int) -> None:
        if (
            end - start >= _MIN_REST_FRAMES
            and not math.isnan(lo)
            and t_s[end - 1] - t_s[start] >= min_s
        ):
            windows.append((start, end))

    for i in range(1, n):
        v = float(values[i])
        new_lo = min(lo, v)
        new_hi = max(hi, v)
        if math.isnan(v) or math.isnan(lo) or new_hi - new_lo > width:
            close(i)
            start = i
            lo = hi = v
        else:
            lo, hi = new_lo, new_hi
    if n:
        close(n)
    return windows


def pooled_std(values: np.ndarray, windows: list[tuple[int, int]]) -> float | None:
    """Within-window standard deviation pooled over windows (each window's own mean removed, so
    holding the stick at different places does not count as jitter). None without data."""
    squares = 0.0
    dof = 0
    for start, end in windows:
        chunk = values[start:end]
        chunk = chunk[~np.isnan(chunk)]
        if len(chunk) < 2:
            continue
        squares += float(np.sum((chunk - chunk.mean()) ** 2))
        dof += len(chunk) - 1
    if dof == 0:
        return None
    return math.sqrt(squares / dof)


def axis_jitter(data: LogData, role: str, band: float, min_s: float) -> AxisJitter | None:
    """Jitter at rest for one control, or None when the log has no source for it."""
    raw = data.column(f"{role}_raw")
    norm = data.column(f"{role}_norm")
    final = data.column(f"{role}_final")
    has = ~np.isnan(raw) | ~np.isnan(norm)
    if not has.any():
        return None
    t = data.t_s[has]
    raw, norm, final = raw[has], norm[has], final[has]
    # Rest is judged on the normalised value (calibrated, before dead zone and filter), so the
    # filter being evaluated does not decide where it is evaluated.
    basis = norm if not np.isnan(norm).all() else raw
    basis_band = band
    if basis is raw:
        finite = raw[~np.isnan(raw)]
        span = float(finite.max() - finite.min()) if len(finite) else 0.0
        basis_band = band * max(span, 1.0) / (2.0 if role in CENTRED_ROLES else 1.0)
    windows = rest_windows(t, basis, basis_band, min_s)
    rest_frames = sum(end - start for start, end in windows)
    rest_s = sum(float(t[end - 1] - t[start]) for start, end in windows)
    settled = settled_halves(t, windows)
    return AxisJitter(
        role=role,
        rest_frames=rest_frames,
        windows=len(windows),
        rest_s=rest_s,
        raw_std_counts=pooled_std(raw, settled),
        norm_std=pooled_std(norm, settled),
        final_std=pooled_std(final, settled),
    )


def settled_halves(t_s: np.ndarray, windows: list[tuple[int, int]]) -> list[tuple[int, int]]:
    """The second half (in time) of each window. The stick is still from the window's start,
    but a filter's output is still settling there; measuring all three columns on the same
    settled part keeps raw / normalised / final comparable."""
    out = []
    for start, end in windows:
        middle = (float(t_s[start]) + float(t_s[end - 1])) / 2.0
        first = start + int(np.searchsorted(t_s[start:end], middle, side="left"))
        out.append((first, end))
    return out


def safety_transitions(t_s: np.ndarray, states: list[str]) -> list[Transition]:
    """Changes of the safety column, in row order (the first row's state is not a change)."""
    transitions: list[Transition] = []
    previous: str | None = None
    for t, state in zip(t_s, states, strict=True):
        if not state:
            continue
        if previous is not None and state != previous:
            transitions.append(Transition(float(t), previous, state))
        previous = state
    return transitions


PAIR_S = 1.0  # a safety transition and its event row this close together are one occurrence


def _paired(transition_times: list[float], event_times: list[float]) -> int:
    """Occurrences: every event, plus every transition with no event within PAIR_S of it (a
    log written before the event kind existed has only the transition)."""
    lone = sum(1 for t in transition_times if not any(abs(t - e) <= PAIR_S for e in event_times))
    return len(event_times) + lone


def story_counts(events: list[LogEvent], t_s: np.ndarray, armed: np.ndarray) -> StoryCounts:
    """Counts of the vehicle's story from the event rows; `armed` (the veh_armed column, NaN
    where empty) tells whether a link loss happened in flight."""
    kinds = [e.kind for e in events]
    losses = [e for e in events if e.kind == "link_lost"]
    losses_armed = 0
    for event in losses:
        before = int(np.searchsorted(t_s, event.t_s, side="right")) - 1
        if before >= 0 and armed.size > before and armed[before] == 1:
            losses_armed += 1
    regained = 0
    lost = False
    for kind in kinds:
        if kind == "link_lost":
            lost = True
        elif kind == "link_up" and lost:
            regained += 1
            lost = False
    return StoryCounts(
        link_losses=len(losses),
        link_losses_armed=losses_armed,
        links_regained=regained,
        vehicle_changes=kinds.count("vehicle_changed"),
        arm_requests=kinds.count("arm_requested"),
        arm_refusals=kinds.count("arm_refused"),
        arms=kinds.count("armed"),
        vehicle_disarms=kinds.count("vehicle_disarmed"),
        estops_confirmed=kinds.count("estop_confirmed"),
    )


def analyze(
    data: LogData, *, rest_band: float = DEFAULT_REST_BAND, rest_min_s: float = DEFAULT_REST_MIN_S
) -> LogAnalysis:
    """All the numbers `motion-cockpit analyze` reports, from parsed log data."""
    if rest_band <= 0 or rest_min_s <= 0:
        raise ValueError("rest band and rest duration must be positive")
    frames = data.frames
    duration = float(data.t_s.max() - data.t_s.min()) if frames >= 2 else 0.0
    outcomes_col = data.text.get("outcome", [""] * frames)
    outcomes: dict[str, int] = {}
    for outcome in outcomes_col:
        key = outcome or "unsent"
        outcomes[key] = outcomes.get(key, 0) + 1
    sent = outcomes.get("sent", 0)
    latency = data.column("latency_us")
    sent_mask = np.array([o == "sent" for o in outcomes_col], dtype=bool)
    latencies = latency[sent_mask] if len(sent_mask) else latency
    latencies = latencies[~np.isnan(latencies)]
    jitter = [
        j for role in ROLES if (j := axis_jitter(data, role, rest_band, rest_min_s)) is not None
    ]
    transitions = safety_transitions(data.t_s, data.text.get("safety", [""] * frames))
    sidecar = data.sidecar or {}
    summary = sidecar.get("summary") if isinstance(sidecar.get("summary"), dict) else {}
    dropped = summary.get("rows_dropped") if summary else None
    return LogAnalysis(
        path=data.path,
        frames=frames,
        duration_s=duration,
        frame_rate_hz=frames / duration if duration > 0 else None,
        sent=sent,
        send_rate_hz=sent / duration if duration > 0 else None,
        outcomes=outcomes,
        latency_us=latency_summary(latencies.tolist()),
        jitter=jitter,
        transitions=transitions,
        estops=_paired(
            [t.t_s for t in transitions if t.after == "ESTOP"],
            [e.t_s for e in data.events if e.kind == "estop"],
        ),
        failsafes=_paired(
            [t.t_s for t in transitions if t.after == "FAILSAFE"],
            [e.t_s for e in data.events if e.kind == "failsafe"],
        ),
        events=list(data.events),
        story=story_counts(data.events, data.t_s, data.column("veh_armed")),
        rows_dropped=dropped if isinstance(dropped, int) else None,
        started_utc=_text_or_none(sidecar.get("started_utc")),
        app_version=_text_or_none(sidecar.get("app_version")),
        rest_band=rest_band,
        rest_min_s=rest_min_s,
        warnings=list(data.warnings),
    )


def _text_or_none(value: Any) -> str | None:
    return value[:100] if isinstance(value, str) else None


def analyze_file(
    path: Path, *, rest_band: float = DEFAULT_REST_BAND, rest_min_s: float = DEFAULT_REST_MIN_S
) -> tuple[LogData, LogAnalysis]:
    """read_log + analyze. Raises LogReadError when nothing could be read."""
    data = read_log(path)
    return data, analyze(data, rest_band=rest_band, rest_min_s=rest_min_s)


# ---------------------------------------------------------------------- text output
def _num(value: float | int | None, fmt: str = ".1f") -> str:
    return "-" if value is None else format(value, fmt)


def format_text(result: LogAnalysis) -> str:
    """Human-readable report, the default output of `motion-cockpit analyze`."""
    out = [f"{result.path}"]
    origin = []
    if result.started_utc:
        origin.append(f"started {result.started_utc}")
    if result.app_version:
        origin.append(f"app {result.app_version}")
    suffix = f"  ({', '.join(origin)})" if origin else ""
    out.append(f"  duration      {result.duration_s:.3f} s{suffix}")
    out.append(f"  frames        {result.frames}  ({_num(result.frame_rate_hz)} Hz)")
    others = ", ".join(f"{k} {v}" for k, v in sorted(result.outcomes.items()) if k != "sent")
    out.append(
        f"  sent          {result.sent}  ({_num(result.send_rate_hz)} Hz)"
        + (f"; {others}" if others else "")
    )
    lat = result.latency_us
    if lat["count"]:
        out.append(
            f"  latency µs    p50 {_num(lat['p50'])}  p95 {_num(lat['p95'])}  "
            f"p99 {_num(lat['p99'])}  max {_num(lat['max'], '.0f')}  ({lat['count']} sent)"
        )
    else:
        out.append("  latency µs    no sent frames")
    if result.rows_dropped is not None:
        out.append(f"  dropped rows  {result.rows_dropped}")
    out.append(
        f"  jitter at rest (within ±{result.rest_band:g} normalised for ≥ {result.rest_min_s:g} s;"
        " pooled std):"
    )
    if result.jitter:
        out.append(
            f"    {'control':<16}{'rest s':>8}{'windows':>9}{'raw counts':>12}"
            f"{'normalised':>12}{'final':>10}{'final/norm':>12}"
        )
        for j in result.jitter:
            out.append(
                f"    {j.role:<16}{j.rest_s:>8.1f}{j.windows:>9}{_num(j.raw_std_counts, '.2f'):>12}"
                f"{_num(j.norm_std, '.5f'):>12}{_num(j.final_std, '.5f'):>10}"
                f"{_num(j.filter_ratio, '.2f'):>12}"
            )
    else:
        out.append("    no controls with a logged source")
    story = result.story
    out.append(
        f"  e-stops       {result.estops}"
        + (f"  (confirmed disarmed {story.estops_confirmed})" if story.estops_confirmed else "")
    )
    out.append(f"  failsafes     {result.failsafes}")
    out.append(
        f"  link losses   {story.link_losses}  ({story.link_losses_armed} while armed, "
        f"regained {story.links_regained})"
    )
    out.append(f"  vehicle changes {story.vehicle_changes}")
    out.append(
        f"  arm refusals  {story.arm_refusals}  (requests {story.arm_requests}, "
        f"armed {story.arms}, disarmed by the vehicle {story.vehicle_disarms})"
    )
    for tr in result.transitions:
        out.append(f"    {tr.t_s:10.3f} s  {tr.before} → {tr.after}")
    if result.events:
        out.append(f"  events        {len(result.events)}")
        for event in result.events[:50]:
            # A log is a file anyone may have written: its words are shown, never obeyed.
            kind, detail = printable(event.kind), printable(event.detail)
            out.append(f"    {event.t_s:10.3f} s  {kind}: {detail}")
        if len(result.events) > 50:
            out.append(f"    ... {len(result.events) - 50} more")
    return "\n".join(out)
