"""The input loop: one poll() over every source, a wake pipe and hotplug; batches per SYN_REPORT.

Runs on the input thread. Each iteration waits on the sources' fds (and timed sources' deadlines),
reads what is there, cuts the events into one `InputBatch` per SYN_REPORT and hands it to
`on_batch`; SYN_DROPPED is recovered as the kernel documents it (drop up to and including the next
SYN_REPORT, then resync from the device's state). It reports device presence and liveness as
`DeviceEvent`s: added, lost (read error, unplug, recording ended), reattached (same replug key),
stale (silent while held off-centre, for a source that can stall without telling us: a stream
such as `evemu:-`; an evdev device is never stale for being silent, the kernel says when it is
gone) and fresh. Every wait is until the next real deadline; a deadline in the past is handled
once, never re-polled. It never waits on the GUI, the disk or the network, never dies from a
source's or a callback's exception, and imports no Qt.
"""

from __future__ import annotations

import logging
import os
import select
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from app.core.input import devices
from app.core.input.source import Source, SourceEnded
from app.core.types import (
    EV_ABS,
    EV_SYN,
    SYN_DROPPED,
    SYN_REPORT,
    DeviceEvent,
    DeviceInfo,
    DeviceKind,
    InputBatch,
    InputEvent,
)

log = logging.getLogger(__name__)

STALE_AFTER_S = 0.5
OFF_CENTRE_FRACTION = 0.10  # of half range: a stick held further out than this is "deflected"
_POLL_IN = select.POLLIN | select.POLLPRI
_IDLE_TIMEOUT_S = 1.0

_STICK_CENTRED = frozenset(
    {devices.ABS_X, devices.ABS_Y, devices.ABS_RX, devices.ABS_RY, devices.ABS_RZ}
)


def can_stall(source: Source) -> bool:
    """A source that can fall silent without telling us (a stream: `evemu:-`, a FIFO, a remote
    recorder), so silence while held off-centre means stale. An evdev device reports only
    changes and the kernel tells us when it is gone (ENODEV, hotplug): a still hand is not a
    stale device (docs/safety.md)."""
    return bool(getattr(source, "can_stall", False))


def default_centred_axes(info: DeviceInfo) -> set[int]:
    """Axes that rest in the middle of their range (stale check); the engine can refine this from
    profile roles with `InputLoop.set_centred_axes`."""
    if info.kind in (DeviceKind.STICK, DeviceKind.GAMEPAD):
        return {c for c in info.axes if c in _STICK_CENTRED}
    if info.kind is DeviceKind.PEDALS and devices.ABS_RUDDER in info.axes:
        return {devices.ABS_RUDDER}
    return set()


class Hotplug(Protocol):
    """Tells the loop about new device nodes."""

    def fileno(self) -> int | None: ...

    def next_due_ns(self) -> int | None: ...

    def poll(self, now_ns: int) -> list[Source]: ...

    def forget(self, path: str) -> None: ...

    def close(self) -> None: ...


class RescanHotplug:
    """Hotplug without udev: rescan `input_dir` every `interval_s` for new `event*` nodes.

    `opener(path)` returns a Source for nodes discovery accepts, else None."""

    def __init__(
        self,
        input_dir: str | os.PathLike[str],
        opener: Callable[[str], Source | None],
        *,
        interval_s: float = 1.0,
        known: Iterable[str] = (),
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self.input_dir = str(input_dir)
        self._opener = opener
        self._interval_ns = int(interval_s * 1e9)
        self._clock = clock
        self._known = set(known)
        self._next_ns = clock() + self._interval_ns

    def fileno(self) -> int | None:
        return None

    def next_due_ns(self) -> int | None:
        return self._next_ns

    def poll(self, now_ns: int) -> list[Source]:
        if now_ns < self._next_ns:
            return []
        self._next_ns = now_ns + self._interval_ns
        try:
            nodes = devices.event_nodes(self.input_dir)
        except OSError as exc:  # directory gone (container) or unreadable: try again later
            log.debug("rescan of %s: %s", self.input_dir, exc)
            return []
        present = set(nodes)
        self._known &= present  # a vanished node may come back with the same name
        found = []
        for path in nodes:
            if path in self._known:
                continue
            self._known.add(path)
            source = self._opener(path)
            if source is not None:
                found.append(source)
        return found

    def forget(self, path: str) -> None:
        self._known.discard(path)

    def close(self) -> None:
        self._known.clear()


class UdevHotplug:
    """Hotplug through a udev netlink monitor (pyudev): new input nodes as udev announces them,
    after its rules (permissions, uaccess) have run."""

    def __init__(self, opener: Callable[[str], Source | None], *, input_dir: str = "/dev/input"):
        import pyudev

        self._opener = opener
        self._input_dir = input_dir
        self._monitor = pyudev.Monitor.from_netlink(pyudev.Context())
        self._monitor.filter_by("input")
        self._monitor.start()

    def fileno(self) -> int | None:
        return self._monitor.fileno()

    def next_due_ns(self) -> int | None:
        return None

    def poll(self, now_ns: int) -> list[Source]:
        found = []
        while True:
            device = self._monitor.poll(timeout=0)
            if device is None:
                return found
            node = device.device_node or ""
            if device.action != "add" or not Path(node).name.startswith("event"):
                continue
            if Path(node).parent != Path(self._input_dir):
                continue
            source = self._opener(node)
            if source is not None:
                found.append(source)

    def forget(self, path: str) -> None:
        """udev announces every new node, nothing to forget."""

    def close(self) -> None:
        self._monitor.stop()


def make_hotplug(
    opener: Callable[[str], Source | None],
    *,
    input_dir: str = devices.DEFAULT_INPUT_DIR,
    known: Iterable[str] = (),
) -> Hotplug:
    """udev monitor where udev runs (and `input_dir` is the real /dev/input), else a rescan."""
    if input_dir == devices.DEFAULT_INPUT_DIR and os.path.exists("/run/udev/control"):
        try:
            return UdevHotplug(opener, input_dir=input_dir)
        except (ImportError, OSError) as exc:
            log.info("udev monitor unavailable (%s); rescanning %s once a second", exc, input_dir)
    return RescanHotplug(input_dir, opener, known=known)


@dataclass(slots=True)
class _Tracked:
    source: Source
    device_id: str
    pending: list[InputEvent] = field(default_factory=list)
    dropping: bool = False
    abs_values: dict[int, int] = field(default_factory=dict)
    centred: set[int] = field(default_factory=set)
    last_report_ns: int = 0
    stale: bool = False
    # The silence start last checked and found centred: its deadline is spent until a report.
    checked_since: int = -1


class InputLoop:
    """Select loop over all sources (see module docstring). Not thread-safe except `wake()`,
    `add_source()` and `remove_source()`, which may be called from any thread."""

    def __init__(
        self,
        on_batch: Callable[[InputBatch], None],
        on_device_event: Callable[[DeviceEvent], None],
        *,
        hotplug: Hotplug | None = None,
        stale_after_s: float = STALE_AFTER_S,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        self._on_batch = on_batch
        self._on_device_event = on_device_event
        self.hotplug = hotplug
        self._stale_after_ns = int(stale_after_s * 1e9)
        self._clock = clock
        self._tracked: dict[str, _Tracked] = {}
        self._lost: dict[tuple[int, int, str], str] = {}
        self._poll = select.poll()
        self._registered: dict[int, int] = {}  # fd -> events mask
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        os.set_blocking(self._wake_w, False)
        self._poll.register(self._wake_r, _POLL_IN)
        self._requests: list[tuple[str, Any]] = []
        self._requests_lock = threading.Lock()
        self._loop_thread: threading.Thread | None = None
        self._closed = False
        self.batches = 0
        self.errors = 0

    # ------------------------------------------------------------------ sources
    def add_source(self, source: Source) -> None:
        """Start reading `source` (reports "added", or "reattached" for a lost device's replug)."""
        if self._on_other_thread():
            self._request("add", source)
            return
        now = self._clock()
        key = source.info.identity.replug_key
        kind = "added"
        if key in self._lost and self._lost[key] not in self._tracked:
            source.device_id = self._lost.pop(key)
            kind = "reattached"
        else:
            base, n = source.device_id, 2
            while source.device_id in self._tracked:
                source.device_id = f"{base}#{n}"
                n += 1
        tracked = _Tracked(
            source,
            source.device_id,
            abs_values={c: a.value for c, a in source.info.axes.items()},
            centred=default_centred_axes(source.info) if can_stall(source) else set(),
            last_report_ns=now,
        )
        self._tracked[source.device_id] = tracked
        self._emit(DeviceEvent(kind, source.device_id, source.info, now, source=source))

    def remove_source(self, device_id: str) -> None:
        """Stop reading and close a source (no "lost" event: the caller asked for it)."""
        if self._on_other_thread():
            self._request("remove", device_id)
            return
        tracked = self._tracked.pop(device_id, None)
        if tracked is not None:
            self._close_source(tracked)

    def set_centred_axes(self, device_id: str, codes: Iterable[int]) -> None:
        """Which axes of a device rest in the middle (stale check), e.g. from profile roles.
        Ignored for a source that cannot stall (`can_stall`): it is never stale."""
        tracked = self._tracked.get(device_id)
        if tracked is not None and can_stall(tracked.source):
            tracked.centred = set(codes)
            tracked.checked_since = -1

    def device_ids(self) -> list[str]:
        return list(self._tracked)

    def source(self, device_id: str) -> Source | None:
        tracked = self._tracked.get(device_id)
        return tracked.source if tracked else None

    def is_stale(self, device_id: str) -> bool:
        tracked = self._tracked.get(device_id)
        return bool(tracked and tracked.stale)

    def _on_other_thread(self) -> bool:
        thread = self._loop_thread
        return thread is not None and thread is not threading.current_thread()

    def _request(self, what: str, arg: Any) -> None:
        with self._requests_lock:
            self._requests.append((what, arg))
        self.wake()

    def _apply_requests(self) -> None:
        with self._requests_lock:
            requests, self._requests = self._requests, []
        for what, arg in requests:
            if what == "add":
                self.add_source(arg)
            else:
                self.remove_source(arg)

    # ------------------------------------------------------------------ running
    def wake(self) -> None:
        """Make a waiting `run_once` return now (thread-safe)."""
        try:
            os.write(self._wake_w, b"\0")
        except BlockingIOError:
            pass  # pipe full: a wake-up is already pending
        except OSError as exc:  # closed on shutdown
            log.debug("wake after close: %s", exc)

    def run(self, stop_event: Any) -> None:
        """Loop until `stop_event.is_set()`; call `wake()` after setting it to return at once."""
        self._loop_thread = threading.current_thread()
        try:
            while not stop_event.is_set() and not self._closed:
                self.run_once(_IDLE_TIMEOUT_S)
        finally:
            self._loop_thread = None
            self._apply_requests()

    def run_once(self, timeout_s: float = _IDLE_TIMEOUT_S) -> int:
        """One wait + read + dispatch round. Returns the number of batches handed to on_batch."""
        self._apply_requests()
        before = self.batches
        now = self._clock()
        fd_map = self._sync_poll()
        deadline = now + int(timeout_s * 1e9)
        for tracked in self._tracked.values():
            due = tracked.source.next_due_ns()
            if due is not None and due < deadline:
                deadline = due
        if self.hotplug is not None:
            due = self.hotplug.next_due_ns()
            if due is not None and due < deadline:
                deadline = due
        stale_due = self._next_stale_deadline()
        if stale_due is not None and stale_due < deadline:
            deadline = stale_due
        wait_ms = max(0, -(-(deadline - now) // 1_000_000))  # round up: do not wake early
        try:
            ready = self._poll.poll(wait_ms)
        except InterruptedError:
            ready = []
        now = self._clock()
        readable: set[str] = set()
        hotplug_ready = False
        hotplug_fd = self.hotplug.fileno() if self.hotplug is not None else None
        for fd, _mask in ready:
            if fd == self._wake_r:
                self._drain_wake()
            elif fd == hotplug_fd:
                hotplug_ready = True
            elif fd in fd_map:
                # Data, or HUP / error: either way read() sees it and reports what it finds.
                readable.add(fd_map[fd])
        for device_id, tracked in list(self._tracked.items()):
            if device_id not in self._tracked:
                continue
            due = tracked.source.next_due_ns() if device_id not in readable else None
            if device_id in readable or (due is not None and due <= now):
                self._read(tracked, now)
        if self.hotplug is not None:
            due = self.hotplug.next_due_ns()
            if hotplug_ready or (due is not None and due <= now):
                self._poll_hotplug(now)
        self._check_stale(self._clock())
        self._apply_requests()
        return self.batches - before

    def _sync_poll(self) -> dict[int, str]:
        """Register the fds of the current sources (they can change: a replay at its end)."""
        wanted: dict[int, str] = {}
        for device_id, tracked in self._tracked.items():
            try:
                fd = tracked.source.fileno()
            except (OSError, ValueError):
                fd = None
            if fd is not None:
                wanted[fd] = device_id
        if self.hotplug is not None:
            hfd = self.hotplug.fileno()
            if hfd is not None:
                wanted[hfd] = ""
        for fd in list(self._registered):
            if fd not in wanted:
                self._poll.unregister(fd)
                del self._registered[fd]
        for fd in wanted:
            if fd not in self._registered:
                self._poll.register(fd, _POLL_IN)
                self._registered[fd] = _POLL_IN
        return {fd: d for fd, d in wanted.items() if d}

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 4096):
                pass
        except BlockingIOError:
            pass  # drained

    # ------------------------------------------------------------------ reading
    def _read(self, tracked: _Tracked, now: int) -> None:
        source = tracked.source
        try:
            events = source.read(now)
        except SourceEnded as exc:
            self._lose(tracked, str(exc.strerror or exc), now)  # the message, no "[Errno 61]"
            return
        except OSError as exc:
            self._lose(tracked, f"read failed: {exc.strerror or exc} (errno {exc.errno})", now)
            return
        except Exception as exc:  # a broken source must not take the others down
            self.errors += 1
            log.exception("input source %s raised while reading; dropping it", tracked.device_id)
            self._lose(tracked, f"source error: {type(exc).__name__}: {exc}", now)
            return
        if events:
            self._dispatch(tracked, events)

    def _dispatch(self, tracked: _Tracked, events: list[InputEvent]) -> None:
        pending = tracked.pending
        for ev in events:
            if ev.type == EV_SYN:
                if ev.code == SYN_REPORT:
                    if tracked.dropping:
                        tracked.dropping = False
                        pending.clear()
                        self._resync(tracked, ev.t_read_ns)
                    elif pending:
                        self._emit_batch(tracked, pending, ev.t_read_ns)
                        pending = tracked.pending = []
                elif ev.code == SYN_DROPPED:
                    tracked.dropping = True
                    pending.clear()
                continue
            if tracked.dropping:
                continue
            pending.append(ev)

    def _emit_batch(self, tracked: _Tracked, events: list[InputEvent], t_read_ns: int) -> None:
        values = tracked.abs_values
        for ev in events:
            if ev.type == EV_ABS:
                values[ev.code] = ev.value
        self._report_alive(tracked, t_read_ns)
        self._deliver(InputBatch(tracked.device_id, events, t_read_ns))

    def _resync(self, tracked: _Tracked, t_read_ns: int) -> None:
        try:
            state = tracked.source.current_state()
            keys = tracked.source.key_state()
        except OSError as exc:
            self._lose(tracked, f"state query after SYN_DROPPED failed: {exc}", t_read_ns)
            return
        tracked.abs_values.update(state)
        self._report_alive(tracked, t_read_ns)
        self._deliver(
            InputBatch(tracked.device_id, [], t_read_ns, resync=dict(state), resync_keys=keys)
        )

    def _deliver(self, batch: InputBatch) -> None:
        self.batches += 1
        try:
            self._on_batch(batch)
        except Exception:  # the control path keeps running; the failure is logged with context
            self.errors += 1
            log.exception(
                "on_batch failed for device %s (%d events)", batch.device_id, len(batch.events)
            )

    def _emit(self, event: DeviceEvent) -> None:
        try:
            self._on_device_event(event)
        except Exception:
            self.errors += 1
            log.exception("on_device_event failed for %s %s", event.kind, event.device_id)

    # ------------------------------------------------------------------ loss, staleness
    def _lose(self, tracked: _Tracked, reason: str, now: int) -> None:
        if self._tracked.get(tracked.device_id) is not tracked:
            return
        del self._tracked[tracked.device_id]
        info = tracked.source.info
        self._lost[info.identity.replug_key] = tracked.device_id
        self._close_source(tracked)
        path = getattr(tracked.source, "path", info.path)
        if self.hotplug is not None:
            self.hotplug.forget(path)
        log.warning("input device lost: %s (%s): %s", tracked.device_id, info.identity.name, reason)
        self._emit(DeviceEvent("lost", tracked.device_id, info, now, reason))

    def _close_source(self, tracked: _Tracked) -> None:
        try:
            tracked.source.close()
        except OSError as exc:
            log.debug("closing %s: %s", tracked.device_id, exc)

    def _poll_hotplug(self, now: int) -> None:
        assert self.hotplug is not None
        try:
            found = self.hotplug.poll(now)
        except OSError as exc:
            log.warning("hotplug check failed: %s", exc)
            return
        for source in found:
            self.add_source(source)

    def _off_centre(self, tracked: _Tracked) -> bool:
        axes = tracked.source.info.axes
        for code in tracked.centred:
            axis = axes.get(code)
            if axis is None or axis.max <= axis.min:
                continue
            half = (axis.max - axis.min) / 2.0
            value = tracked.abs_values.get(code, axis.value)
            if abs(value - (axis.min + half)) > OFF_CENTRE_FRACTION * half:
                return True
        return False

    @staticmethod
    def _silent_since(tracked: _Tracked) -> int:
        """When the device's unexpected silence began: a timed source (a recording) that has its
        next event scheduled later is silent by its schedule until then, not stale."""
        due = tracked.source.next_due_ns()
        return max(tracked.last_report_ns, due or 0)

    def _watched(self, tracked: _Tracked) -> int | None:
        """The silence start whose deadline is still to be checked, or None: not watched (no
        centred axes, a source that cannot stall, the check switched off) or already stale, or
        this silence was checked once and found centred (only a report can change that)."""
        if self._stale_after_ns <= 0 or tracked.stale or not tracked.centred:
            return None
        since = self._silent_since(tracked)
        return None if since == tracked.checked_since else since

    def _next_stale_deadline(self) -> int | None:
        best = None
        for tracked in self._tracked.values():
            since = self._watched(tracked)
            if since is None:
                continue
            due = since + self._stale_after_ns
            if best is None or due < best:
                best = due
        return best

    def _check_stale(self, now: int) -> None:
        for tracked in list(self._tracked.values()):
            since = self._watched(tracked)
            if since is None or now - since <= self._stale_after_ns:
                continue
            tracked.checked_since = since
            if self._off_centre(tracked):
                tracked.stale = True
                silent_ms = (now - tracked.last_report_ns) // 1_000_000
                self._emit(
                    DeviceEvent(
                        "stale",
                        tracked.device_id,
                        tracked.source.info,
                        now,
                        f"no report for {silent_ms} ms while held off-centre",
                    )
                )

    def _report_alive(self, tracked: _Tracked, t_ns: int) -> None:
        tracked.last_report_ns = t_ns
        tracked.checked_since = -1
        if tracked.stale:
            tracked.stale = False
            self._emit(DeviceEvent("fresh", tracked.device_id, tracked.source.info, t_ns))

    # ------------------------------------------------------------------ shutdown
    def close(self) -> None:
        """Close every source, the hotplug monitor and the wake pipe. Idempotent."""
        if self._closed:
            return
        self._closed = True
        for tracked in list(self._tracked.values()):
            self._close_source(tracked)
        self._tracked.clear()
        if self.hotplug is not None:
            try:
                self.hotplug.close()
            except OSError as exc:
                log.debug("closing hotplug: %s", exc)
        for fd in (self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError as exc:
                log.debug("closing wake pipe: %s", exc)


class HeadlessInputThread:
    """Runs an input-loop body on a plain thread (no Qt): the headless twin of InputThread."""

    def __init__(
        self,
        body: Callable[[threading.Event], None],
        *,
        wake: Callable[[], None] | None = None,
        name: str = "cockpit-input",
    ) -> None:
        self._body = body
        self._wake = wake
        self.stop_event = threading.Event()
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def _run(self) -> None:
        try:
            self._body(self.stop_event)
        except Exception as exc:  # reported to whoever joins; the process keeps running
            self.error = exc
            log.exception("input thread body failed")

    def start(self) -> None:
        self._thread.start()

    def is_alive(self) -> bool:
        return self._thread.is_alive()

    def stop(self, timeout_s: float = 2.0) -> bool:
        """Set the stop event, wake the loop, wait. True if the thread ended in time."""
        self.stop_event.set()
        if self._wake is not None:
            self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout_s)
        return not self._thread.is_alive()
