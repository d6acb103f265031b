"""Shared pieces of the benchmarks: the fake device over a real pipe, the benchmark profile, the
writer / vehicle processes, statistics, the machine description, tables and JSON.

The device double sits at python-evdev's `InputDevice` boundary (like tests/core/evdev_fakes.py):
`EvdevSource` reads it through a real pipe fd and decodes real `struct input_event` records with
`evdev.InputEvent`, so the app's select loop, pipeline, safety and link run exactly as on
/dev/input/eventN. Nothing here changes the app's behaviour or tunes it for the benchmark.
"""

from __future__ import annotations

import errno
import json
import os
import platform
import struct
import subprocess
import sys
import tempfile
import threading
import time
from array import array
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path
from typing import Any

import evdev
import numpy as np
from evdev import AbsInfo

from app.core.processing.profiles import AxisConfig, FilterConfig, MatchRule, Profile, save_profile
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind, SafetyState
from benchmarks._wire import evemu_report_bytes, report_bytes

REPO = Path(__file__).resolve().parent.parent
RESULTS_DIR = REPO / "benchmarks" / "results"
WIRE = Path(__file__).resolve().with_name("_wire.py")
_EVENT = struct.Struct("llHHi")  # struct input_event on 64-bit Linux
EVENT_SIZE = _EVENT.size

ABS_X, ABS_Y, ABS_RZ, ABS_THROTTLE = 0x00, 0x01, 0x05, 0x06
AXIS_MAX = 1023  # a 10-bit stick, like the Logitech Extreme 3D Pro in devices.json
CENTRE = 512
BENCH_VENDOR, BENCH_PRODUCT = 0x1209, 0xBE7C  # pid.codes test range: no shipped profile matches


# ------------------------------------------------------------------ the device double
class PipeInputDevice:
    """What `EvdevSource` needs of a python-evdev InputDevice, over the read end of a real pipe."""

    def __init__(self, info: DeviceInfo) -> None:
        self.info_ = info
        self.fd, self.writer_fd = os.pipe()
        os.set_blocking(self.fd, False)
        self.path = info.path
        self._closed = False

    def read(self) -> list[evdev.InputEvent]:
        data = os.read(self.fd, EVENT_SIZE * 256)  # BlockingIOError when empty, like evdev
        if not data:
            raise OSError(errno.ENODEV, "No such device")
        unpack = _EVENT.unpack_from
        return [evdev.InputEvent(*unpack(data, i)) for i in range(0, len(data), EVENT_SIZE)]

    def absinfo(self, code: int) -> AbsInfo:
        axis = self.info_.axes[code]
        return AbsInfo(axis.value, axis.min, axis.max, axis.fuzz, axis.flat, axis.resolution)

    def active_keys(self) -> list[int]:
        return []

    def grab(self) -> None:
        """Nothing else reads this pipe: the grab always succeeds."""

    def ungrab(self) -> None:
        """See grab()."""

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            os.close(self.fd)
            os.close(self.writer_fd)

    def send_value(self, value: int, code: int = ABS_X) -> None:
        """One report from this process (neutral before engaging; not the measured input)."""
        os.write(self.writer_fd, report_bytes(value, code))


class EvemuPipe:
    """The read end of a pipe an `evemu-record` writes into (`ssh pi evemu-record ... |`): the
    app reads it with `EvemuSource` as it reads `--source evemu:-`. `epoch_ns` is when the
    recorder started (CLOCK_MONOTONIC): its event times count from there."""

    def __init__(self, epoch_ns: int) -> None:
        self.fd, self.writer_fd = os.pipe()
        self.epoch_ns = epoch_ns
        self._closed = False

    def writer_args(self) -> list[str]:
        return ["--evemu-epoch-ns", str(self.epoch_ns)]

    def write_header(self, info: DeviceInfo) -> None:
        from app.core.input import evemu

        text = evemu.format_description(evemu.device_from_info(info), ["benchmark recorder"])
        os.write(self.writer_fd, (text + "#      Waiting for events      #\n").encode())

    def send_value(self, value: int, code: int = ABS_X) -> None:
        """One report from this process (the neutral before engaging)."""
        os.write(self.writer_fd, evemu_report_bytes(value, self.epoch_ns, code))

    def rest_report(self, t_ns: int) -> bytes:
        """Every axis at rest in one report: evemu records no starting state, so the recorder's
        first report is what tells the app where the axes are."""
        sec, rem = divmod(t_ns, 1_000_000_000)
        stamp = f"{sec}.{rem // 1000:06d}"
        rest = ((ABS_X, CENTRE), (ABS_Y, CENTRE), (ABS_RZ, 128), (ABS_THROTTLE, 0))
        lines = [f"E: {stamp} 0003 {code:04x} {value:04d}\n" for code, value in rest]
        return "".join([*lines, f"E: {stamp} 0000 0000 0000\n"]).encode()

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            os.close(self.writer_fd)  # the reader's source owns and closes `fd`


def bench_device_info() -> DeviceInfo:
    """A stick: X/Y 10-bit at centre, twist 8-bit at centre, throttle 8-bit at zero."""
    axes = {
        ABS_X: AxisInfo(ABS_X, "ABS_X", 0, AXIS_MAX, 0, 0, 0, CENTRE),
        ABS_Y: AxisInfo(ABS_Y, "ABS_Y", 0, AXIS_MAX, 0, 0, 0, CENTRE),
        ABS_RZ: AxisInfo(ABS_RZ, "ABS_RZ", 0, 255, 0, 0, 0, 128),
        ABS_THROTTLE: AxisInfo(ABS_THROTTLE, "ABS_THROTTLE", 0, 255, 0, 0, 0, 0),
    }
    identity = DeviceIdentity("Motion Cockpit benchmark stick", BENCH_VENDOR, BENCH_PRODUCT)
    return DeviceInfo("/dev/input/bench0", identity, axes, (), DeviceKind.STICK)


def bench_profile(filter_config: FilterConfig | None = None, name: str = "benchmark") -> Profile:
    """No dead zone, no spike rejection, linear curve, no calibration (absinfo range), and the
    given filter (none by default): the output then identifies the raw value that produced it."""
    f = filter_config or FilterConfig()
    axes = {
        ABS_X: AxisConfig(role="roll", filter=f),
        ABS_Y: AxisConfig(role="pitch", filter=f),
        ABS_RZ: AxisConfig(role="yaw", filter=f),
        ABS_THROTTLE: AxisConfig(role="throttle", filter=f),
    }
    usb = f"{BENCH_VENDOR:04x}:{BENCH_PRODUCT:04x}"
    return Profile(name=name, match=MatchRule(usb=(usb,)), axes=axes, kind="stick")


def write_profile(profile: Profile, directory: Path) -> Path:
    path = directory / f"{profile.name}.json"
    save_profile(profile, path)
    return path


def roll_table(info: DeviceInfo, profile: Profile) -> np.ndarray:
    """MANUAL_CONTROL y for every raw ABS_X value, computed by the app's own pipeline and payload
    code (so the benchmark's decoding can never drift from what the app sends)."""
    from app.core.link import manual_control_payload
    from app.core.processing.pipeline import Pipeline
    from app.core.types import EV_ABS, InputBatch, InputEvent

    pipe = Pipeline()
    pipe.attach("table", info, profile)
    out = np.empty(AXIS_MAX + 1, dtype=np.int64)
    for raw in range(AXIS_MAX + 1):
        frame = pipe.process(InputBatch("table", [InputEvent(EV_ABS, ABS_X, raw, 0)], 0))
        assert frame is not None
        out[raw] = manual_control_payload(frame)["y"]
    return out


# ------------------------------------------------------------------ the far-end processes
class UdpVehicle:
    """The `vehicle` process of _wire.py: a loopback MAVLink endpoint that records datagrams."""

    def __init__(self) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, str(WIRE), "vehicle"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        assert self._proc.stdout is not None
        line = self._proc.stdout.readline()
        if not line.strip().isdigit():
            err = self._proc.stderr.read().decode() if self._proc.stderr else ""
            raise RuntimeError(f"benchmark vehicle process did not start: {line!r} {err}")
        self.port = int(line)
        self.url = f"udpout:127.0.0.1:{self.port}"

    def stop(self) -> np.ndarray:
        """Stop it; rows (t_recv_ns, peer_port, x, y, z, r) of every MANUAL_CONTROL received."""
        out, err = self._proc.communicate(b"stop\n", timeout=60)
        if self._proc.returncode != 0:
            raise RuntimeError(f"benchmark vehicle process failed: {err.decode().strip()}")
        data = array("q")
        data.frombytes(out)
        return np.asarray(data, dtype=np.int64).reshape(-1, 6)


class EventWriter:
    """The `writer` process of _wire.py, writing into a device's pipe."""

    def __init__(self, device: PipeInputDevice | EvemuPipe, plan: dict) -> None:
        fd, self._log = tempfile.mkstemp(prefix="mc-bench-writes-", suffix=".bin")
        os.close(fd)
        extra = device.writer_args() if isinstance(device, EvemuPipe) else []
        self._proc = subprocess.Popen(
            [
                sys.executable,
                str(WIRE),
                "writer",
                "--fd",
                str(device.writer_fd),
                "--plan",
                json.dumps(plan),
                "--out",
                self._log,
                *extra,
            ],
            pass_fds=(device.writer_fd,),
            stderr=subprocess.PIPE,
        )

    def running(self) -> bool:
        return self._proc.poll() is None

    def wait(self, timeout_s: float = 600.0) -> np.ndarray:
        """Rows (t_write_ns, value, direction, segment) of every report written."""
        _, err = self._proc.communicate(timeout=timeout_s)
        try:
            data = array("q")
            with open(self._log, "rb") as f:
                data.frombytes(f.read())
        finally:
            os.unlink(self._log)
        if self._proc.returncode != 0:
            raise RuntimeError(f"benchmark writer failed: {err.decode().strip()}")
        return np.asarray(data, dtype=np.int64).reshape(-1, 4)


# ------------------------------------------------------------------ the core under test
def settle_heap() -> None:
    """What the bridge and the GUI do once the core is started (`app.core.engine.settle_heap`:
    collect, then freeze start-up's objects); nothing on code from before it existed, so the
    same harness measures the code before and after."""
    from app.core import engine

    settle = getattr(engine, "settle_heap", None)
    if settle is not None:
        settle()


@dataclass
class CoreRun:
    core: Any
    device: PipeInputDevice
    stop: threading.Event | None
    thread: threading.Thread | None


def engage(
    core: Any, device: PipeInputDevice | EvemuPipe, timeout_s: float = 8.0, pump: Any = None
) -> None:
    """Neutral report, then engage; waits (pumping `pump()` if given, e.g. Qt events) until the
    arbiter says ENGAGED. Raises RuntimeError naming the refusal reason."""
    deadline = time.monotonic() + timeout_s
    device.send_value(CENTRE)
    last = ""
    while time.monotonic() < deadline:
        if core.safety.state is SafetyState.ENGAGED:
            return
        result = core.engage()
        last = getattr(result, "reason", "")
        if getattr(result, "status", "") == "refused":
            device.send_value(CENTRE)
        t_end = time.monotonic() + 0.02
        while time.monotonic() < t_end:
            if pump is not None:
                pump()
            else:
                time.sleep(0.005)
    raise RuntimeError(f"benchmark core did not engage in {timeout_s} s: {last}")


@contextmanager
def headless_core(
    url: str, profile_path: Path, policy: dict[str, Any], setup: Any = None
) -> Iterator[CoreRun]:
    """A started, engaged CockpitCore reading a PipeInputDevice on its own input thread, as the
    bridge command runs it (plain thread, `core.run_input`). `setup(core)`, if given, runs
    after the core started and before its input thread does (e.g. `CheckpointProbes`)."""
    from app.core.engine import CockpitCore, CoreConfig
    from app.core.input.evdev_source import EvdevSource

    config = CoreConfig(sources=[], mavlink=url, profile_paths=[profile_path], **policy)
    core = CockpitCore(config)
    core.start()
    info = bench_device_info()
    device = PipeInputDevice(info)
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,), name="input", daemon=True)
    try:
        core.add_source(EvdevSource(device, info=info, device_id="bench-stick"))
        settle_heap()  # as the bridge does before its input thread starts
        if setup is not None:
            setup(core)
        thread.start()
        engage(core, device)
        yield CoreRun(core, device, stop, thread)
    finally:
        stop.set()
        core.wake()
        if thread.is_alive():
            thread.join(timeout=2.0)
        core.stop()


@contextmanager
def headless_evemu_core(
    url: str, profile_path: Path, policy: dict[str, Any], head_start_s: float | None
) -> Iterator[CoreRun]:
    """As `headless_core`, reading a live evemu stream from a pipe (`--source evemu:-`).

    `head_start_s` = S: the recorder started S seconds before the app read the pipe; its
    header and a report every 8 ms of those S seconds (stick at rest) wait in the pipe, as when
    `ssh pi evemu-record | motion-cockpit bridge` starts the recorder first. None: the app
    waits on the pipe first and the recorder starts 0.2 s later."""
    from app.core.engine import CockpitCore, CoreConfig
    from app.core.input.evemu import EvemuSource

    config = CoreConfig(sources=[], mavlink=url, profile_paths=[profile_path], **policy)
    core = CockpitCore(config)
    core.start()
    info = bench_device_info()
    now = time.monotonic_ns()
    device = EvemuPipe(now - int((head_start_s or 0.0) * 1e9))
    opened: list[Any] = []
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,), name="input", daemon=True)
    try:
        if head_start_s is not None:
            device.write_header(info)
            os.write(device.writer_fd, device.rest_report(0))
            period_ns = 8_000_000
            for k in range(1, int(head_start_s * 1e9 / period_ns) + 1):
                sec, rem = divmod(k * period_ns, 1_000_000_000)
                stamp = f"{sec}.{rem // 1000:06d}"
                os.write(
                    device.writer_fd,
                    f"E: {stamp} 0003 0000 {CENTRE:04d}\nE: {stamp} 0000 0000 0000\n".encode(),
                )
            opened.append(EvemuSource(device.fd, name="stdin", device_id="bench-stick"))
        else:
            opener = threading.Thread(
                target=lambda: opened.append(
                    EvemuSource(device.fd, name="stdin", device_id="bench-stick")
                )
            )
            opener.start()
            time.sleep(0.2)  # the app is up and waiting before the recorder starts
            device.epoch_ns = time.monotonic_ns()
            device.write_header(info)
            os.write(device.writer_fd, device.rest_report(0))
            opener.join(timeout=10.0)
            if not opened:
                raise RuntimeError("benchmark: the evemu source did not read the header")
        core.add_source(opened[0])
        settle_heap()  # as the bridge does before its input thread starts
        thread.start()
        engage(core, device)
        yield CoreRun(core, device, stop, thread)  # type: ignore[arg-type]
    finally:
        stop.set()
        core.wake()
        if thread.is_alive():
            thread.join(timeout=2.0)
        core.stop()
        device.close()
        if not opened:
            os.close(device.fd)


class WindowSession:
    """The real main window (offscreen Qt, its own 60 Hz refresh timer and QThread input loop)
    reading a core. Qt is imported here only.

    With `profile_path`: the core reads a PipeInputDevice (`self.device`) with that profile and
    talks to `url`. With `demo=True`: the window's own default core with the scripted demo pilot
    (stick, throttle, pedals) flying the built-in simulated vehicle, as `motion-cockpit --demo`.
    `timed=True` swaps the window's refresh slot for one that times each call of the window's
    own `refresh()` plus the paint it causes (posted update events delivered at once)."""

    def __init__(
        self,
        url: str | None,
        profile_path: Path | None,
        policy: dict[str, Any],
        *,
        timed: bool = False,
        demo: bool = False,
        size: tuple[int, int] = (1600, 1000),
        options: Any = None,
    ) -> None:
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
        from dataclasses import replace

        from PySide6.QtCore import QEventLoop
        from PySide6.QtWidgets import QApplication

        from app.core.engine import CockpitCore
        from app.core.input.evdev_source import EvdevSource
        from app.main_window import MainWindow, StartOptions
        from app.settings import GuiSettings

        self._QEventLoop = QEventLoop
        from app.widgets.theme import apply_theme

        self.app = QApplication.instance() or QApplication(["motion-cockpit-benchmark"])
        apply_theme(self.app)  # the style sheet the app runs with: it changes what a paint costs
        self.device: PipeInputDevice | None = None
        kwargs: dict[str, Any] = {}
        if profile_path is not None:
            info = bench_device_info()
            device = self.device = PipeInputDevice(info)

            def factory(config: Any) -> Any:
                core = CockpitCore(replace(config, sources=[], profile_paths=[profile_path]))
                start = core.start

                def start_with_device() -> None:
                    start()
                    core.add_source(EvdevSource(device, info=info, device_id="bench-stick"))

                core.start = start_with_device
                return core

            kwargs["core_factory"] = factory
        if options is None:
            options = (
                StartOptions(sources=("demo",), fly=True, mavlink=url)
                if demo
                else StartOptions(sources=(), mavlink=url)
            )
        self._tmp = tempfile.TemporaryDirectory(prefix="mc-bench-gui-")
        self.window = MainWindow(
            GuiSettings(**policy),
            options,
            settings_file=Path(self._tmp.name) / "settings.json",
            **kwargs,
        )
        # As `motion-cockpit` runs it (app.commands.gui): the start-up objects frozen out of the
        # garbage collector's reach, where the window has that setting.
        if hasattr(self.window, "freeze_heap"):
            self.window.freeze_heap = True
        self.window.resize(*size)
        self.refresh_ns: list[int] = []
        # Per timed refresh: (start perf_counter_ns, refresh() alone ns, refresh + paint ns).
        self.frames: list[tuple[int, int, int]] = []
        self.trace: FrameTrace | None = None
        if timed:
            self.window.timer.timeout.disconnect(self.window.refresh)
            self.window.timer.timeout.connect(self._timed_refresh)
        self.window.show()
        if not self.window.start_core():
            raise RuntimeError(f"window core did not start: {self.window.startup_label.text()}")
        self.core = self.window.core

    def _timed_refresh(self) -> None:
        trace = self.trace
        if trace is not None:
            trace.frame_begin()
        t0 = time.perf_counter_ns()
        self.window.refresh()
        t1 = time.perf_counter_ns()
        self.app.sendPostedEvents()  # the repaints this refresh asked for, now
        t2 = time.perf_counter_ns()
        self.refresh_ns.append(t2 - t0)
        self.frames.append((t0, t1 - t0, t2 - t0))
        if trace is not None:
            trace.frame_end(t2 - t0)

    def pump(self) -> None:
        self.app.processEvents(self._QEventLoop.ProcessEventsFlag.AllEvents, 5)

    def run_until(self, done: Any, poll_ms: int = 20) -> None:
        """Run the Qt event loop (blocking, as the app does) until `done()` is true."""
        from PySide6.QtCore import QTimer

        loop = self._QEventLoop()
        timer = QTimer()
        timer.setInterval(poll_ms)
        timer.timeout.connect(lambda: loop.quit() if done() else None)
        timer.start()
        if not done():
            loop.exec()
        timer.stop()

    def engage(self) -> None:
        if self.device is None:
            raise RuntimeError("engage(): this session has no benchmark device")
        engage(self.core, self.device, pump=self.pump)

    def close(self) -> None:
        self.window.close()
        self.pump()
        if self.device is not None:
            self.device.close()
        self._tmp.cleanup()


# ------------------------------------------------------------------ frame-time trace
# Histogram bin edges for frame times (ms): fine below one 60 Hz frame, coarse above it.
FRAME_BINS_MS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 12, 14, 16.7, 20, 25, 33.3, 50, 75, 100)
SLOW_EVENT_MS = 2.0  # an event handled between frames for longer than this is listed


def frame_histogram(times_ms: Sequence[float] | np.ndarray) -> list[dict[str, Any]]:
    """Counts of frame times per bin: [{"from_ms", "to_ms" (None = open), "count"}]."""
    a = np.asarray(times_ms, dtype=np.float64)
    edges = [*FRAME_BINS_MS, np.inf]
    counts, _ = np.histogram(a, bins=edges)
    return [
        {"from_ms": float(lo), "to_ms": None if np.isinf(hi) else float(hi), "count": int(n)}
        for lo, hi, n in zip(edges[:-1], edges[1:], counts, strict=True)
    ]


_TRACING_APP: list[Any] = []


def tracing_application(argv: list[str]) -> Any:
    """A QApplication whose `notify` a FrameTrace can hook (timing each event it delivers).
    Must be made before any other QApplication; returns the existing one if there is one."""
    from PySide6.QtWidgets import QApplication

    existing = QApplication.instance()
    if existing is not None:
        return existing

    class TracingApplication(QApplication):
        hook: Any = None

        def notify(self, receiver: Any, event: Any) -> bool:
            hook = self.hook
            if hook is None:
                return super().notify(receiver, event)
            return hook(super().notify, receiver, event)

    app = TracingApplication(argv)
    _TRACING_APP.append(app)
    return app


class FrameTrace:
    """Where each timed frame's time goes: the Python sections of `refresh()` (instance methods
    wrapped with a timer), Qt's paint events per instrument and the other events Qt delivers in
    the frame (through the tracing application's `notify`), and the garbage collector's pauses
    (`gc.callbacks`). Events handled between frames that take longer than SLOW_EVENT_MS are
    listed too: they delay the next frame. Times are inclusive: Qt delivers the paint events
    inside the window's update request, and that inside whatever event carried it. Measurement
    only: the wrapped methods do what they did."""

    def __init__(self, session: WindowSession) -> None:
        import gc

        from PySide6.QtCore import QEvent
        from PySide6.QtWidgets import QApplication

        self.session = session
        self.app = QApplication.instance()
        w = session.window
        self.instruments: dict[int, str] = {}
        named: list[tuple[str, Any]] = [
            *(("bars", bar) for bar in w.bars.values()),
            ("stick", w.stick),
            ("pedals", w.pedals),
            ("horizon", w.vehicle.horizon),
            ("vehicle panel", w.vehicle),
            ("link panel", w.link),
            ("banner", w.banner),
            ("devices", w.devices),
            ("plot", w.plot),
            ("tuning", w.tuning),
            ("status bar", w.statusBar()),
            ("tabs", w.tabs),
        ]
        self._named = named
        for name, widget in named:
            self.instruments[id(widget)] = name
        self._cache: dict[int, str] = {}
        t = QEvent.Type
        self._watched = {
            t.Paint: "paint",
            t.UpdateRequest: "qt: update request (repaint + flush)",
            t.LayoutRequest: "qt: layout request",
            t.Polish: "qt: polish",
            t.PolishRequest: "qt: polish",
            t.StyleChange: "qt: style change",
            t.Resize: "qt: resize",
            t.Move: "qt: move",
            t.Timer: "timer",
            t.MetaCall: "queued signal",
            t.ToolTipChange: "qt: tooltip change",
        }
        self.frames: list[dict[str, int]] = []
        self.gc_pauses: list[dict[str, Any]] = []
        self.between: list[dict[str, Any]] = []
        self.layout_requests = 0
        self._cur: dict[str, int] | None = None
        self._gc_t0 = 0
        self._gc = gc
        self._wrapped: list[tuple[Any, str]] = []

    # -- wiring
    def wrap(self, obj: Any, attr: str, label: str) -> None:
        """Time every call of `obj.attr` (a Python method) into the frame's `label`."""
        fn = getattr(obj, attr, None)
        if fn is None or not callable(fn):
            return
        clock = time.perf_counter_ns

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                cur = self._cur
                if cur is not None:
                    cur[label] = cur.get(label, 0) + clock() - t0

        setattr(obj, attr, timed)
        self._wrapped.append((obj, attr))

    def wrap_refresh_sections(self) -> None:
        """The refresh's own steps (the names the window has; a missing one is skipped)."""
        w = self.session.window
        core = self.session.core
        if core is not None:
            self.wrap(core, "snapshot", "py: core.snapshot()")
        for attr, label in (
            ("_refresh_controls", "py: bars, stick, pedals + plot append"),
            ("_refresh_devices", "py: devices rows"),
            ("_show_state", "py: banner state"),
            ("_show_control", "py: banner buttons (control status)"),
            ("_show_vehicle_status", "py: status-bar vehicle"),
            ("_refresh_mode_names", "py: mode names"),
        ):
            self.wrap(w, attr, label)
        self.wrap(w.alarm_wiring, "refresh", "py: alarm")
        self.wrap(w.devices, "note_activity", "py: devices activity compare")
        self.wrap(w.vehicle, "set_vehicle", "py: vehicle panel + horizon")
        self.wrap(w.vehicle, "set_latency", "py: vehicle latency")
        self.wrap(w.link, "set_values", "py: link panel")
        self.wrap(w.log_panel, "set_log_status", "py: log panel")
        self.wrap(w.tuning, "refresh", "py: tuning marker")
        self.wrap(w.tuning, "set_armed", "py: tuning armed")
        self.wrap(w.plot, "redraw", "py: plot redraw (setData)")

    def start(self) -> None:
        if self.app is not None and hasattr(type(self.app), "hook"):
            self.app.hook = self._notify
        self._gc.callbacks.append(self._on_gc)
        self.session.trace = self

    def stop(self) -> None:
        if self.app is not None and hasattr(type(self.app), "hook"):
            self.app.hook = None
        if self._on_gc in self._gc.callbacks:
            self._gc.callbacks.remove(self._on_gc)
        self.session.trace = None

    def clear(self) -> None:
        self.frames.clear()
        self.gc_pauses.clear()
        self.between.clear()
        self.layout_requests = 0

    # -- per frame
    def frame_begin(self) -> None:
        self._cur = {}

    def frame_end(self, total_ns: int) -> None:
        cur = self._cur
        self._cur = None
        if cur is not None:
            cur["total"] = total_ns
            self.frames.append(cur)

    def _instrument_of(self, widget: Any) -> str:
        key = id(widget)
        name = self._cache.get(key)
        if name is not None:
            return name
        w = widget
        name = ""
        while w is not None:
            name = self.instruments.get(id(w), "")
            if name:
                break
            try:
                w = w.parentWidget()
            except (AttributeError, RuntimeError):
                break
        if not name:
            name = f"other ({type(widget).__name__})"
        self._cache[key] = name
        return name

    def _notify(self, base: Any, receiver: Any, event: Any) -> bool:
        kind = self._watched.get(event.type())
        if kind is None:
            return base(receiver, event)
        frames0 = len(self.frames)
        t0 = time.perf_counter_ns()
        result = base(receiver, event)
        dt = time.perf_counter_ns() - t0
        if kind == "paint":
            kind = "paint: " + self._instrument_of(receiver)
        elif kind == "qt: layout request":
            self.layout_requests += 1
        elif kind in ("timer", "queued signal"):
            kind = f"{kind} → {type(receiver).__name__}"
        cur = self._cur
        if cur is not None:
            cur[kind] = cur.get(kind, 0) + dt
        elif len(self.frames) == frames0 and dt > SLOW_EVENT_MS * 1e6:
            # (an event that held a whole frame — the refresh timer's own — is not "between")
            self.between.append(
                {
                    "event": kind,
                    "receiver": type(receiver).__name__,
                    "ms": dt / 1e6,
                    "t_s": t0 / 1e9,
                }
            )
        return result

    def _on_gc(self, phase: str, info: dict[str, Any]) -> None:
        now = time.perf_counter_ns()
        if phase == "start":
            self._gc_t0 = now
            return
        dt = now - self._gc_t0
        in_frame = self._cur is not None
        self.gc_pauses.append(
            {
                "generation": info.get("generation"),
                "ms": dt / 1e6,
                "collected": info.get("collected"),
                "in_frame": in_frame,
            }
        )
        if in_frame:
            key = f"gc: generation {info.get('generation')}"
            self._cur[key] = self._cur.get(key, 0) + dt  # type: ignore[index]

    # -- results
    def summary(self, budget_ms: float = 1000.0 / 60.0) -> dict[str, Any]:
        frames = self.frames
        n = len(frames)
        keys = sorted({k for f in frames for k in f if k != "total"})
        sections = {}
        for k in keys:
            a = np.asarray([f.get(k, 0) for f in frames], dtype=np.float64) / 1e6
            sections[k] = {
                "mean_ms": float(a.mean()),
                "p99_ms": float(np.percentile(a, 99)),
                "max_ms": float(a.max()),
                "frames_with": int((a > 0).sum()),
            }
        totals = np.asarray([f["total"] for f in frames], dtype=np.float64) / 1e6

        def breakdown(f: dict[str, int]) -> dict[str, float]:
            parts = sorted(
                ((k, v / 1e6) for k, v in f.items() if k != "total"), key=lambda kv: -kv[1]
            )
            return {"total_ms": f["total"] / 1e6, **{k: round(v, 3) for k, v in parts[:8]}}

        worst = sorted(frames, key=lambda f: -f["total"])[:10]
        gcs = self.gc_pauses
        gc_by_gen: dict[str, Any] = {}
        for gen in sorted({g["generation"] for g in gcs}):
            a = np.asarray([g["ms"] for g in gcs if g["generation"] == gen])
            gc_by_gen[str(gen)] = {
                "n": int(a.size),
                "p50_ms": float(np.percentile(a, 50)),
                "max_ms": float(a.max()),
                "in_frame": sum(1 for g in gcs if g["generation"] == gen and g["in_frame"]),
            }
        return {
            "frames": n,
            "over_budget": int((totals > budget_ms).sum()) if n else 0,
            "sections": sections,
            "worst_frames": [breakdown(f) for f in worst],
            "gc": {"pauses": len(gcs), "by_generation": gc_by_gen},
            "slow_events_between_frames": sorted(self.between, key=lambda e: -e["ms"])[:10],
            "layout_requests_per_frame": self.layout_requests / n if n else None,
        }


# ------------------------------------------------------------------ statistics and output
def summary_ms(values_ns: Sequence[int] | np.ndarray) -> dict[str, float | int | None]:
    """n, p50, p99, max, mean in milliseconds (None when there are no samples)."""
    a = np.asarray(values_ns, dtype=np.float64) / 1e6
    if a.size == 0:
        return {"n": 0, "p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    return {
        "n": int(a.size),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


def summary_us(values_ns: Sequence[int] | np.ndarray) -> dict[str, float | int | None]:
    a = np.asarray(values_ns, dtype=np.float64) / 1e3
    if a.size == 0:
        return {"n": 0, "p50_us": None, "p99_us": None, "max_us": None, "mean_us": None}
    return {
        "n": int(a.size),
        "p50_us": float(np.percentile(a, 50)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
        "mean_us": float(a.mean()),
    }


def use_app_switch_interval(override_s: float | None = None) -> float:
    """Set the interpreter's GIL switch interval as `motion-cockpit` does at start-up
    (`app.cli.CONTROL_SWITCH_INTERVAL_S`), or to `override_s`; returns the value in force.
    The benchmarks build the core directly, so without this they would measure Python's 5 ms
    default rather than what the bridge and the GUI run with."""
    if override_s is None:
        try:
            from app.cli import CONTROL_SWITCH_INTERVAL_S as value
        except ImportError:
            print(
                "benchmark: app.cli sets no CONTROL_SWITCH_INTERVAL_S; keeping Python's "
                f"{sys.getswitchinterval() * 1000:g} ms switch interval",
                file=sys.stderr,
            )
            return sys.getswitchinterval()
        override_s = float(value)
    if not override_s > 0:
        raise SystemExit(f"benchmark: --switch-interval {override_s}: must be > 0 seconds")
    sys.setswitchinterval(override_s)
    return sys.getswitchinterval()


def machine_info() -> dict[str, Any]:
    """CPU model, cores, Python, key library versions and the load when the run started."""
    model = platform.processor() or ""
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, timeout=5).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                model = line.split(":", 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass  # lscpu missing: platform's answer stays
    versions = {}
    for name in ("numpy", "pymavlink", "evdev", "PySide6", "pyqtgraph"):
        try:
            versions[name] = version(name if name != "PySide6" else "PySide6-Essentials")
        except Exception as exc:
            versions[name] = f"unknown ({type(exc).__name__})"
    return {
        "cpu_model": model,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "kernel": platform.release(),
        "loadavg_at_start": list(os.getloadavg()),
        "switch_interval_s": sys.getswitchinterval(),
        "versions": versions,
        "date": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
    }


def write_json(data: dict[str, Any], path: Path | None, name: str) -> Path:
    target = Path(path) if path is not None else RESULTS_DIR / f"{name}.json"
    target.parent.mkdir(parents=True, exist_ok=True)
    data = {**data, "loadavg_at_end": list(os.getloadavg())}
    target.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n", encoding="utf-8")
    return target


def fmt(value: float | int | None, digits: int = 3) -> str:
    if value is None:
        return "—"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def print_table(title: str, headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> None:
    cells = [[str(h) for h in headers]] + [[str(c) for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    print(f"\n{title}")
    print("  ".join(h.ljust(w) for h, w in zip(cells[0], widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in cells[1:]:
        print(
            "  ".join(
                c.rjust(w) if i else c.ljust(w)
                for i, (c, w) in enumerate(zip(row, widths, strict=True))
            )
        )


# ------------------------------------------------------------------ checkpoint probes
class _PollProbe:
    """Stands in for the input loop's `select.poll` object: stamps when each wait returns."""

    def __init__(self, inner: Any, out: list[tuple[int, int, int]]) -> None:
        self._inner = inner
        self._out = out

    def register(self, *args: Any) -> None:
        self._inner.register(*args)

    def unregister(self, fd: int) -> None:
        self._inner.unregister(fd)

    def poll(self, timeout_ms: int | None = None) -> list[tuple[int, int]]:
        t0 = time.monotonic_ns()
        ready = self._inner.poll(timeout_ms)
        self._out.append((t0, time.monotonic_ns(), len(ready)))
        return ready


class CheckpointProbes:
    """Benchmark-only checkpoints along event → read → pipeline → safety → encode → sendto in
    a running core, all on `time.monotonic_ns()` (the writer's and the vehicle's clock).

    Installed on the core's own objects (instance attributes that wrap the methods), never in
    the app's code: the hot path the app ships has no probe. Each wrapper costs ~1 µs, which
    the breakdown includes. Records (lists of tuples, appended on the thread that ran them):
    - `polls`: (t_wait_start, t_wait_return, n_ready) of every input-loop wait;
    - `batches`: (t_enter, t_read_ns) of every `_on_batch` (the pipeline's input);
    - `decides`: (t_enter, t_exit, t_event_ns) of every `_decide` (safety + submit + gimbal);
    - `submits`: (t_enter, t_exit, t_event_ns) of every `link.submit`;
    - `sends`: (t_enter, t_exit, keepalive, t_event_ns) of every `_send_frame`;
    - `writes`: (t_enter, t_exit, thread ident) of every `_write` (pack + sendto);
    - `gc`: (t_start, t_stop, generation) of every collection in the process."""

    def __init__(self, core: Any) -> None:
        import gc

        self.polls: list[tuple[int, int, int]] = []
        self.batches: list[tuple[int, int]] = []
        self.decides: list[tuple[int, int, int]] = []
        self.submits: list[tuple[int, int, int]] = []
        self.sends: list[tuple[int, int, bool, int]] = []
        self.writes: list[tuple[int, int, int]] = []
        self.gc: list[tuple[int, int, int]] = []
        self._gc = gc
        self._gc_start = 0
        now = time.monotonic_ns
        loop = core.loop
        loop._poll = _PollProbe(loop._poll, self.polls)
        on_batch = loop._on_batch

        def batch_probe(batch: Any) -> None:
            self.batches.append((now(), batch.t_read_ns))
            on_batch(batch)

        loop._on_batch = batch_probe
        decide = core._decide

        def decide_probe(frame: Any, *, send: bool) -> None:
            t0 = now()
            decide(frame, send=send)
            self.decides.append((t0, now(), frame.t_event_ns))

        core._decide = decide_probe
        link = core.link
        submit, send_frame, write = link.submit, link._send_frame, link._write

        def submit_probe(frame: Any, epoch: int | None = None) -> None:
            t0 = now()
            submit(frame, epoch)
            self.submits.append((t0, now(), frame.t_event_ns))

        def send_probe(frame: Any, gen: int, *, keepalive: bool, **more: Any) -> None:
            t0 = now()
            send_frame(frame, gen, keepalive=keepalive, **more)
            self.sends.append((t0, now(), keepalive, frame.t_event_ns))

        def write_probe(msg: Any) -> bool:
            t0 = now()
            ok = write(msg)
            self.writes.append((t0, now(), threading.get_ident()))
            return ok

        link.submit, link._send_frame, link._write = submit_probe, send_probe, write_probe
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._gc_start = time.monotonic_ns()
        else:
            self.gc.append((self._gc_start, time.monotonic_ns(), int(info["generation"])))

    def close(self) -> None:
        if self._on_gc in self._gc.callbacks:
            self._gc.callbacks.remove(self._on_gc)
