"""Replay a session log's raw axis values as input sources, at their logged timing.

`open_log_sources("session-....csv")` reads the log and its JSON sidecar (devices with absinfo,
role → device + axis code) and returns one timed source per logged device. Each log row becomes
one batch — EV_ABS events for the axes whose raw value changed, then SYN_REPORT — on the right
device, so the *current* pipeline and profiles re-process a real flight frame by frame (re-tune
filters on real data).
Events are stamped with the logged time shifted to now (so time-aware filters see the logged
intervals). `realtime=False` delivers rows as fast as the loop reads them (tests).

Buttons are deliberately not replayed: the log holds the mixed button bitmask, not key codes,
and replaying a recorded arm or e-stop press into a live link would be dangerous.
No Qt, no blocking in read(), never writes to the log it reads.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.core.input.source import SourceEnded
from app.core.logs.analysis import LogReadError, SidecarError, read_log, read_sidecar
from app.core.logs.session_log import device_from_dict
from app.core.types import (
    EV_ABS,
    EV_MSC,
    EV_SYN,
    EXTRA_ROLES,
    ROLES,
    SYN_REPORT,
    DeviceInfo,
    InputEvent,
)

log = logging.getLogger(__name__)

RAW_LIMIT = 2**31  # evdev raw values are signed 32-bit
MSC_SCAN = 0x04  # linux/input-event-codes.h; real devices send it with button presses
_MAX_STEPS_PER_READ = 256  # keep one read() short so the loop stays responsive in fast mode


class LogReplayError(ValueError):
    """The log cannot be replayed; the message names the file, the field and the fix."""


@dataclass(frozen=True, slots=True)
class ReplayStep:
    """One batch to deliver: axis values for one device, then SYN_REPORT, at `t_ns`."""

    t_ns: int  # logged time since session start
    device: int  # index into the timeline's sources
    changes: tuple[tuple[int, int], ...]  # (axis code, raw value)
    line: int  # CSV line it came from (for messages)


class ReplayTimeline:
    """Global row order and one clock anchor, shared by all sources of one log, so batches of
    different devices come out in logged order whatever order the loop polls sources in."""

    def __init__(
        self,
        steps: list[ReplayStep],
        *,
        realtime: bool = True,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.steps = steps
        self.realtime = realtime
        self.cursor = 0
        self._clock = clock
        self._anchor_ns: int | None = None
        self._t0_ns = steps[0].t_ns if steps else 0

    @property
    def finished(self) -> bool:
        return self.cursor >= len(self.steps)

    def head(self) -> ReplayStep | None:
        return None if self.finished else self.steps[self.cursor]

    def anchor_ns(self) -> int:
        if self._anchor_ns is None:
            self._anchor_ns = self._clock()
        return self._anchor_ns

    def stamp_ns(self, step: ReplayStep) -> int:
        """Monotonic stamp for a step: the anchor plus its logged offset."""
        return self.anchor_ns() + (step.t_ns - self._t0_ns)

    def due_ns(self, step: ReplayStep) -> int:
        """When the step may be read: its stamp in real time, at once in fast mode."""
        return self.stamp_ns(step) if self.realtime else self.anchor_ns()


class LogReplaySource:
    """One logged device as a timed source (docs/architecture.md "Input")."""

    def __init__(
        self, device_id: str, info: DeviceInfo, index: int, timeline: ReplayTimeline, name: str
    ) -> None:
        self.device_id = device_id
        self.info = info
        self._index = index
        self._timeline = timeline
        self._name = name
        self._abs = {code: axis.value for code, axis in info.axes.items()}
        self._keys = dict.fromkeys(info.buttons, 0)
        self._closed = False
        self.rows_replayed = 0

    def fileno(self) -> int | None:
        return None

    def next_due_ns(self) -> int | None:
        if self._closed:
            return None
        step = self._timeline.head()
        if step is None:
            return 0  # read() now reports the end of the log
        if step.device != self._index:
            return None  # another device's row is next; it is that source's turn
        return self._timeline.due_ns(step)

    def read(self, now_ns: int) -> list[InputEvent]:
        if self._closed:
            raise SourceEnded(f"{self._name}: replay closed")
        timeline = self._timeline
        out: list[InputEvent] = []
        steps = 0
        while steps < _MAX_STEPS_PER_READ:
            step = timeline.head()
            if step is None or step.device != self._index or timeline.due_ns(step) > now_ns:
                break
            timeline.cursor += 1
            steps += 1
            stamp = timeline.stamp_ns(step)
            for code, value in step.changes:
                self._abs[code] = value
                out.append(InputEvent(EV_ABS, code, value, stamp, step.t_ns))
            if not step.changes:
                out.append(InputEvent(EV_MSC, MSC_SCAN, 0, stamp, step.t_ns))
            out.append(InputEvent(EV_SYN, SYN_REPORT, 0, stamp, step.t_ns))
        self.rows_replayed += steps
        if not out and timeline.finished:
            raise SourceEnded(f"{self._name}: log ended after {self.rows_replayed} rows")
        return out

    def current_state(self) -> dict[int, int]:
        return dict(self._abs)

    def key_state(self) -> dict[int, int]:
        return dict(self._keys)

    def close(self) -> None:
        self._closed = True


def _load_sidecar(csv_path: Path) -> dict[str, Any]:
    sidecar = csv_path.with_suffix(".json")
    try:
        return read_sidecar(csv_path)  # regular file, size and depth limits, finite numbers
    except FileNotFoundError:
        raise LogReplayError(
            f"{sidecar}: sidecar not found — replay needs the session's JSON sidecar (devices and "
            f"role sources) next to {csv_path.name}"
        ) from None
    except SidecarError as exc:
        raise LogReplayError(str(exc)) from None


def _role_sources(data: Mapping[str, Any], sidecar: Path) -> dict[str, tuple[str, int]]:
    raw = data.get("role_sources")
    if not isinstance(raw, Mapping) or not raw:
        raise LogReplayError(
            f"{sidecar}: role_sources: missing or empty — this log does not say which device axis "
            "fed each control, so it cannot be replayed"
        )
    out: dict[str, tuple[str, int]] = {}
    for role, entry in raw.items():
        where = f"{sidecar}: role_sources.{role}"
        if role not in ROLES and role not in EXTRA_ROLES:
            raise LogReplayError(
                f"{where}: unknown control (expected one of {', '.join(ROLES + EXTRA_ROLES)})"
            )
        if isinstance(entry, Mapping):
            device_id = entry.get("device_id")
            code = entry.get("code", entry.get("axis_code"))
        elif isinstance(entry, list | tuple) and len(entry) == 2:
            device_id, code = entry
        else:
            raise LogReplayError(f"{where}: expected {{'device_id': ..., 'code': ...}}")
        if not isinstance(device_id, str) or isinstance(code, bool) or not isinstance(code, int):
            raise LogReplayError(f"{where}: expected a device_id string and an integer axis code")
        out[role] = (device_id, code)
    return out


def _load_devices(data: Mapping[str, Any], sidecar: Path) -> dict[str, DeviceInfo]:
    raw = data.get("devices")
    if not isinstance(raw, list) or not raw:
        raise LogReplayError(f"{sidecar}: devices: missing or empty — nothing to replay")
    devices: dict[str, DeviceInfo] = {}
    for i, entry in enumerate(raw):
        try:
            device_id, info = device_from_dict(entry, f"{sidecar}: devices[{i}]")
        except (ValueError, TypeError) as exc:
            raise LogReplayError(str(exc)) from None
        devices[device_id] = info
    return devices


def build_timeline_steps(
    rows: list[tuple[int, int, dict[str, int]]],
    device_axes: list[list[tuple[str, int]]],
) -> list[ReplayStep]:
    """Steps from rows of (t_ns, line, {role: raw}) and, per device, its (role, code) pairs.

    The devices start at the first row's values (their AxisInfo.value; the pipeline primes its
    chains with it, filters unstarted, as at attach). Rows emit only changed axes; a row with no
    change (the first row, a button press, an axis we do not log) still produced a frame, so it
    becomes a batch with one EV_MSC/MSC_SCAN event (which the pipeline ignores; an empty batch
    would not reach it) on the device that changed last."""
    steps: list[ReplayStep] = []
    first = rows[0][2] if rows else {}
    last: list[dict[int, int]] = [
        {code: first[role] for role, code in axes if role in first} for axes in device_axes
    ]
    last_device = next((i for i, axes in enumerate(device_axes) if axes), 0)
    for t_ns, line, values in rows:
        emitted = False
        for index, axes in enumerate(device_axes):
            changes = []
            for role, code in axes:
                value = values.get(role)
                if value is None or last[index].get(code) == value:
                    continue
                last[index][code] = value
                changes.append((code, value))
            if changes:
                steps.append(ReplayStep(t_ns, index, tuple(changes), line))
                last_device = index
                emitted = True
        if not emitted:
            steps.append(ReplayStep(t_ns, last_device, (), line))
    return steps


def open_log_sources(
    path: str | Path,
    *,
    realtime: bool = True,
    clock: Callable[[], int] = time.monotonic_ns,
) -> list[LogReplaySource]:
    """One source per logged device, fed from the log's raw values. Raises LogReplayError
    (a ValueError) naming the file and field when the log or sidecar cannot be replayed."""
    csv_path = Path(path)
    sidecar_path = csv_path.with_suffix(".json")
    metadata = _load_sidecar(csv_path)
    devices = _load_devices(metadata, sidecar_path)
    role_sources = _role_sources(metadata, sidecar_path)
    for role, (device_id, code) in list(role_sources.items()):
        info = devices.get(device_id)
        if info is None:
            raise LogReplayError(
                f"{sidecar_path}: role_sources.{role}: device {device_id!r} is not in devices"
            )
        if role in EXTRA_ROLES and info.axes and code not in info.axes:
            # An aux / gimbal role given by buttons (button_axes, aux_toggle): buttons are not
            # replayed, so neither is it.
            log.info("replay: %s comes from buttons on %s: not replayed", role, device_id)
            del role_sources[role]
            continue
        if info.axes and code not in info.axes:
            raise LogReplayError(
                f"{sidecar_path}: role_sources.{role}: device {device_id!r} has no axis code "
                f"{code} (it has {', '.join(str(c) for c in sorted(info.axes))})"
            )
    try:
        data = read_log(csv_path)
    except LogReadError as exc:
        raise LogReplayError(str(exc)) from None
    for warning in data.warnings:
        log.warning("replay: %s", warning)
    rows: list[tuple[int, int, dict[str, int]]] = []
    for role in [r for r in role_sources if r in EXTRA_ROLES and f"{r}_raw" not in data.numeric]:
        # A log from before issue 22's columns names aux roles it has no values for.
        log.warning("replay: %s: no %s_raw column (an older log): %s not replayed",
                    csv_path, role, role)
        del role_sources[role]
    raw_columns = {role: data.column(f"{role}_raw") for role in role_sources}
    for role, column in raw_columns.items():
        # evdev values are signed 32-bit; a larger logged value cannot have come from a device.
        bad = np.abs(column) > RAW_LIMIT
        if bad.any():
            first = int(np.argmax(bad))
            log.warning(
                "replay: %s:%d: %s_raw: %d value(s) beyond the 32-bit raw range read as empty",
                csv_path,
                data.lines[first],
                role,
                int(bad.sum()),
            )
            column[bad] = np.nan
    seq = data.seq
    order = sorted(
        range(data.frames),
        key=lambda i: (seq[i] if not math.isnan(seq[i]) else math.inf, data.t_s[i]),
    )
    for i in order:
        values = {
            role: round(float(column[i]))
            for role, column in raw_columns.items()
            if not math.isnan(column[i])
        }
        rows.append((round(float(data.t_s[i]) * 1e9), data.lines[i], values))
    if not rows:
        raise LogReplayError(f"{csv_path}: no frame rows with raw values — nothing to replay")
    device_ids = list(devices)
    device_axes: list[list[tuple[str, int]]] = [[] for _ in device_ids]
    for role, (device_id, code) in role_sources.items():
        device_axes[device_ids.index(device_id)].append((role, code))
    steps = build_timeline_steps(rows, device_axes)
    timeline = ReplayTimeline(steps, realtime=realtime, clock=clock)
    first_values = rows[0][2]
    sources = []
    for index, device_id in enumerate(device_ids):
        info = devices[device_id]
        axes = dict(info.axes)
        for role, code in device_axes[index]:
            if role in first_values and code in axes:
                # The pipeline primes each chain with this, as it does at attach.
                axes[code] = dataclasses.replace(axes[code], value=first_values[role])
        replay_id = f"log:{device_id}"
        replay_info = dataclasses.replace(info, path=f"log:{csv_path}#{device_id}", axes=axes)
        name = f"{csv_path.name} [{device_id}]"
        sources.append(LogReplaySource(replay_id, replay_info, index, timeline, name))
    return sources
