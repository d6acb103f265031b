"""`motion-cockpit bridge`: the headless cockpit — devices in, MAVLink out, no GUI.

One status line a second. SIGUSR1 fires the e-stop (a wired switch on a headless cockpit
computer can send it), SIGUSR2 resets it. SIGINT / SIGTERM disengage cleanly and exit 0.

Signals only write to the main loop's wake pipe (`app.signal_pipe`, installed by `app.cli`
before anything slow is imported); the main loop reads the pipe and acts, on the main thread,
outside any lock. A signal that came while the bridge was still loading or starting its core is
in the pipe and acted on as soon as the core exists: an e-stop is latched and carried out when
the vehicle appears, SIGTERM / SIGINT exit 0.

What the vehicle says is printed through `app.core.text.printable` (control characters and
escape sequences shown as `\x1b`, never obeyed), at most 20 STATUSTEXT lines a second.
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import queue
import signal
import sys
import threading
import time
from pathlib import Path

from app.commands._arguments import (
    component_id,
    mavlink_id,
    rate_hz,
    rate_hz_or_off,
    seconds,
    stale_seconds,
)
from app.core.text import LineBudget, more_messages, printable
from app.core.types import SafetyState, VehicleState
from app.signal_pipe import SignalPipe, take_early

PROTOCOLS = ("manual-control", "rc-override")
SEND_MODES = ("on-change", "fixed")
FAILSAFE_ACTIONS = ("land", "stop", "disarm")
LINE_CHARS = 2000  # one printed line at most (a status line is ~250)
# What happened to the vehicle (docs/log-format.md, event kinds): printed as they come.
STORY_EVENTS = (
    "vehicle_changed",
    "arm_requested",
    "arm_refused",
    "armed",
    "vehicle_disarmed",
    "failsafe",
    "failsafe_end",
    "estop",
    "estop_confirmed",
)
# What the core logs as a warning and also reports as an event the bridge prints (logger: the
# messages' starts). The event's line on stdout is the one a pilot reads; the log's copy on
# stderr would tell the same loss twice, so it is dropped while the bridge prints events.
TOLD_AS_EVENTS = {
    "app.core.link.mavlink_link": ("link lost:", "vehicle changed:"),  # link_lost, vehicle_changed
    "app.core.input.loop": ("input device lost:",),  # device lost
    # device lost / stale while not engaged; estop_confirmed
    "app.core.control.safety": ("control device %s %s (state", "e-stop: vehicle disarmed"),
}


class ToldAsEvents(logging.Filter):
    """Drops the log records of TOLD_AS_EVENTS for one logger (see there)."""

    def __init__(self, starts: tuple[str, ...]) -> None:
        super().__init__()
        self._starts = starts

    def filter(self, record: logging.LogRecord) -> bool:
        return not (isinstance(record.msg, str) and record.msg.startswith(self._starts))


@contextlib.contextmanager
def events_told_once(printing: bool):
    """While the bridge prints the core's events (`printing`), the core's warnings that say the
    same are not logged too; with --quiet (no event lines) they are the pilot's only word."""
    if not printing:
        yield
        return
    installed = []
    for name, starts in TOLD_AS_EVENTS.items():
        logger, told = logging.getLogger(name), ToldAsEvents(starts)
        logger.addFilter(told)
        installed.append((logger, told))
    try:
        yield
    finally:
        for logger, told in installed:
            logger.removeFilter(told)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bridge",
        help="fly a MAVLink vehicle from input devices, headless",
        description=(
            "Read input devices, shape the signals and send MANUAL_CONTROL (or RC override) to "
            "a MAVLink vehicle. Without --mavlink the built-in simulated vehicle is started on "
            "loopback. SIGUSR1 = e-stop, SIGUSR2 = reset e-stop, Ctrl-C = disengage and exit."
        ),
    )
    p.add_argument(
        "--source",
        action="append",
        metavar="SPEC",
        help="evdev | evdev:/dev/input/eventN | evemu:FILE (evemu:- = stdin) | demo | log:FILE; "
        "repeat for several devices (default: demo)",
    )
    p.add_argument(
        "--mavlink",
        metavar="URL",
        help="pymavlink connection string, e.g. "
        "udpin:0.0.0.0:14550, udpout:127.0.0.1:14560, tcp:127.0.0.1:5760, "
        "/dev/ttyUSB0,57600 (default: built-in simulated vehicle)",
    )
    p.add_argument(
        "--profile",
        action="append",
        type=Path,
        default=[],
        metavar="PATH",
        help="use this profile for the device it matches (repeatable)",
    )
    p.add_argument(
        "--engage", action="store_true", help="engage as soon as the neutral check passes"
    )
    p.add_argument(
        "--arm",
        action="store_true",
        help="arm the vehicle once engaged and ready: after 0.5 s of sticks at throttle zero, the "
        "mode asked for accepted and the vehicle's pre-arm checks passed; once per run",
    )
    p.add_argument(
        "--arm-timeout",
        type=seconds,
        default=30.0,
        metavar="S",
        help="retry an arm the vehicle answers 'not yet' (TEMPORARILY_REJECTED) each second for "
        "at most S seconds (default 30)",
    )
    p.add_argument(
        "--target-system",
        type=mavlink_id,
        default=None,
        metavar="N",
        help="fly the vehicle with MAVLink system id N (1..255) and no other; default: the first "
        "autopilot heard (never id 0, never a ground station)",
    )
    p.add_argument("--duration", type=seconds, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--log",
        metavar="DIR",
        help="write a CSV session log into DIR (a writable folder; at most 16 missing levels "
        "are created)",
    )
    p.add_argument("--send-mode", choices=SEND_MODES, default="on-change")
    p.add_argument(
        "--rate",
        type=rate_hz,
        default=25.0,
        metavar="HZ",
        help="send rate in fixed mode (default 25, QGroundControl's)",
    )
    p.add_argument(
        "--rate-cap",
        type=rate_hz,
        default=None,
        metavar="HZ",
        help="on-change: at most this many datagrams a second (default 250; on a serial radio "
        "link what fits half of its bytes per second)",
    )
    p.add_argument(
        "--keepalive",
        type=rate_hz_or_off,
        default=50.0,
        metavar="HZ",
        help="on-change: resend the latest frame at this rate (default 50)",
    )
    p.add_argument("--protocol", choices=PROTOCOLS, default="manual-control")
    p.add_argument(
        "--failsafe",
        choices=FAILSAFE_ACTIONS,
        default="land",
        help="on device loss while engaged (default land)",
    )
    p.add_argument(
        "--stale-after",
        type=stale_seconds,
        default=2.0,
        metavar="S",
        help="a stream source (evemu:-, a FIFO) silent this long while held off-centre counts "
        "as stale (failsafe when engaged; default 2, 0 = off); an evdev device is never stale "
        "for silence, the kernel reports its loss",
    )
    p.add_argument(
        "--system-id", type=mavlink_id, default=255, help="our GCS system id (default 255)"
    )
    p.add_argument("--component-id", type=component_id, default=190, help="our component id (190)")
    p.add_argument(
        "--grab",
        action="store_true",
        help="exclusive access to evdev devices (no other program sees them)",
    )
    p.add_argument(
        "--connect-timeout",
        type=seconds,
        default=10.0,
        metavar="S",
        help="fail when no vehicle heartbeat arrives within S seconds (default 10)",
    )
    p.add_argument(
        "--motion-out",
        metavar="SPEC",
        help="motion platform output: udp:HOST:PORT or serial:DEVICE,BAUD",
    )
    p.add_argument(
        "--motion-config",
        type=Path,
        metavar="FILE",
        help="motion cueing / platform configuration (JSON)",
    )
    p.add_argument(
        "--mode",
        metavar="NAME",
        help="flight mode to ask for once the vehicle is known: PX4 POSCTL, ALTCTL, STABILIZED, "
        "MANUAL, ACRO...; ArduPilot STABILIZE, ALT_HOLD, LOITER...; or manual-throttle "
        "(STABILIZED / STABILIZE). Default with --source demo: manual-throttle",
    )
    p.add_argument(
        "--signing-key",
        type=Path,
        metavar="FILE",
        help="MAVLink 2 signing: FILE holds 32 raw bytes or a passphrase (SHA-256, as MAVProxy's "
        "'signing setup'); sends signed, ignores unsigned or badly signed messages",
    )
    p.add_argument("--quiet", action="store_true", help="no status lines")
    p.set_defaults(func=run)


def _vehicle_text(v: VehicleState, now_ns: int, other_vehicles: int) -> str:
    """'sys 1 STABILIZED ARMED alt 12.3 m hdg 90.0'; a value not heard within its freshness
    window (docs/safety.md "Freshness") is "stale", never its last number."""
    if not v.system_id:
        return "no vehicle link"
    who = f"sys {v.system_id}"
    if not v.link_up:
        return f"{who} link lost (last heard {_age(v, now_ns)} ago)"
    mode = (v.mode or "?") if v.fresh("mode", now_ns) else "stale"
    armed = ("ARMED" if v.armed else "disarmed") if v.fresh("armed", now_ns) else "armed? stale"
    alt = f"alt {v.alt_m:6.1f} m" if v.fresh("alt_m", now_ns) else "alt stale"
    hdg = f"hdg {v.heading_deg:5.1f}" if v.fresh("heading_deg", now_ns) else "hdg stale"
    others = f" (+{other_vehicles} other heard, not flown)" if other_vehicles else ""
    return f"{who} {mode} {armed} {alt} {hdg}{others}"


def _age(v: VehicleState, now_ns: int) -> str:
    last = v.t_last_message_ns or v.t_heartbeat_ns
    return f"{(now_ns - last) / 1e9:.1f} s" if last else "never"


def _status_line(core, started: float) -> str:
    snap = core.snapshot()
    control = snap.control
    link = snap.link
    v = snap.vehicle
    rate = f"{link.send_rate_hz:5.0f} Hz" if link else "  -  "
    lat = (
        f"p50 {link.latency_p50_ms:.3f} ms p99 {link.latency_p99_ms:.3f} ms"
        if link and link.latency_p50_ms is not None and link.latency_p99_ms is not None
        else "p50 - p99 -"
    )
    vehicle = _vehicle_text(v, time.monotonic_ns(), control.other_vehicles)
    f = snap.frame
    sticks = (
        f"r {f.roll:+.2f} p {f.pitch:+.2f} y {f.yaw:+.2f} t {f.throttle:.2f}" if f else "no input"
    )
    reason = (
        f" ({snap.safety_reason})"
        if snap.safety_reason and (snap.safety_state is not SafetyState.ENGAGED)
        else ""
    )
    detail = f" | {control.estop_detail}" if control.estop_detail else ""
    if control.arm_pending:
        detail += f" | arm: {control.arm_pending}"
    if control.alarm and control.alarm not in ("ESTOP",):
        detail += f" | {control.alarm}: {control.next_step}"
    radio = ""
    if link and link.budget_bytes_per_s:
        radio = f" | radio {link.bytes_per_s:.0f}/{link.budget_bytes_per_s:.0f} B/s"
    return (
        f"[{time.monotonic() - started:6.1f}s] {snap.safety_state.value}{reason} | send {rate} "
        f"{lat}{radio} | {sticks} | {vehicle}{detail}{_hotas_text(core, f)}"
    )


def _hotas_text(core, frame) -> str:
    """Issue 22: the layer in use, the aux values, and which button each set mask bit is (with
    its device when several devices fill the mask)."""
    pipeline = getattr(core, "pipeline", None)  # a core seen only through its snapshot: none
    if pipeline is None:
        return ""
    parts = [f"layer {name}" for name in pipeline.layers().values() if name]
    if frame is not None and frame.aux:
        parts.append(" ".join(f"{role} {value:+.2f}" for role, value in frame.aux.items()))
    if frame is not None and frame.buttons:
        layout = pipeline.mask_layout()
        several = len({device for device, _name in layout.values()}) > 1
        names = []
        for bit in range(32):
            if frame.buttons >> bit & 1:
                device, name = layout.get(bit, ("?", f"bit {bit}"))
                names.append(f"{name}@{device}" if several else name)
        parts.append("buttons " + " ".join(names))
    return "".join(f" | {part}" for part in parts)


def run(args: argparse.Namespace) -> int:
    from app.core.engine import CoreConfig

    if not 0 < args.system_id < 256 or not 0 < args.component_id < 256:
        print("bridge: --system-id and --component-id must be 1..255", file=sys.stderr)
        return 2
    if args.signing_key is not None and args.mavlink is None:
        print(
            "bridge: --signing-key needs --mavlink: the built-in simulated vehicle does not sign",
            file=sys.stderr,
        )
        return 2
    log_dir, problem = _check_paths(args)
    problem = problem or _check_mode(args.mode)
    if problem:
        print(f"bridge: {problem}", file=sys.stderr)
        return 2
    sources = args.source or ["demo"]
    # The demo pilot flies a manual-throttle circuit; PX4's default Position mode would hold
    # altitude and the circuit would barely climb.
    demo_mode = args.mode is None and "demo" in sources
    config = CoreConfig(
        sources=sources,
        mavlink=args.mavlink,
        protocol=args.protocol,
        send_mode=args.send_mode,
        rate_cap_hz=args.rate_cap,
        keepalive_hz=args.keepalive,
        fixed_hz=args.rate,
        system_id=args.system_id,
        component_id=args.component_id,
        profile_paths=list(args.profile),
        failsafe_action=args.failsafe,
        stale_after_s=args.stale_after,
        grab=args.grab,
        log_dir=log_dir,
        motion_out=args.motion_out,
        motion_config=args.motion_config,
        auto_engage=args.engage,
        auto_arm=args.arm,
        signing_key_file=args.signing_key,
        mode="manual-throttle" if demo_mode else args.mode,
        target_system=args.target_system,
        arm_timeout_s=args.arm_timeout,
    )
    # Installed by app.cli before anything slow (a signal since then is in it); a fresh one when
    # run() is called some other way (a test calling main() in-process).
    signals = take_early() or SignalPipe()
    try:
        with events_told_once(printing=not args.quiet):
            return _run(args, config, signals, demo_mode)
    finally:
        signals.close()


def _run(args: argparse.Namespace, config, signals: SignalPipe, demo_mode: bool) -> int:
    from app.core.engine import CockpitCore, CoreError, settle_heap

    # Events arrive on the input and link threads; they only queue a line. The main thread
    # prints, so a slow or paused stdout never holds up the control path.
    messages: queue.SimpleQueue[str] = queue.SimpleQueue()
    devices_listed = threading.Event()  # devices found at start are listed once, not as events
    # A vehicle's words are data: at most 20 STATUSTEXT lines a second, the rest counted.
    vehicle_lines = LineBudget()

    def on_event(kind, payload):
        if args.quiet:
            return
        if kind == "mode_request":
            messages.put(_mode_note(payload, demo_mode))
        elif kind == "statustext":
            if vehicle_lines.admit():
                messages.put(f"bridge: statustext: {_describe(payload)}")
        elif kind in (
            "notice",
            "command_result",
            "log_error",
            "transition",
            "link_lost",
            "link_up",
            *STORY_EVENTS,
        ):
            messages.put(f"bridge: {kind}: {_describe(payload)}")
        elif kind == "device" and devices_listed.is_set():
            messages.put(f"bridge: device {_device_text(payload)}")

    def print_messages() -> None:
        held = vehicle_lines.held_back()
        if held:
            messages.put(f"bridge: statustext: {more_messages(held)} (not shown: over 20 a second)")
        while True:
            try:
                line = messages.get_nowait()
            except queue.Empty:
                return
            print(printable(line, LINE_CHARS), flush=True)  # the vehicle's words never steer

    stop = threading.Event()
    core = CockpitCore(config)
    core.add_listener(on_event)  # before start: the first events come within milliseconds
    try:
        core.start()
    except CoreError as exc:
        from app.core.untrusted import WaitInterrupted

        print(f"bridge: {exc}", file=sys.stderr)
        # SIGINT / SIGTERM while waiting for a writer on an evemu FIFO: the documented clean exit.
        return 0 if isinstance(exc.__cause__, WaitInterrupted) else 2

    def wait_and_handle_signals(timeout_s: float) -> None:
        """The main thread's only wait: up to `timeout_s` for a signal, then act on it (and on
        any other already pending) here, on the main thread, outside any lock."""
        for signum in signals.wait(timeout_s):
            if signum == signal.SIGUSR1:
                core.estop("SIGUSR1")  # latched already: nothing more (a burst is one e-stop)
            elif signum == signal.SIGUSR2:
                core.reset_estop()
            elif signum in (signal.SIGINT, signal.SIGTERM):
                stop.set()
                core.wake()

    # Signals that came while the bridge loaded and started (kept in the pipe since app.cli's
    # first line): an e-stop is latched now and carried out when the vehicle appears; SIGTERM /
    # SIGINT make the run below end at once, with exit 0.
    wait_and_handle_signals(0.0)
    if not args.quiet:
        for note in core.startup_notes:
            print(f"bridge: {note}", flush=True)
        for problem in core.profiles.problems:  # broken / duplicate profile files, named once
            print(f"bridge: profile: {problem}", flush=True)
        auto_note = core.snapshot().control.auto_arm_note
        if auto_note:
            print(f"bridge: --arm {auto_note}", flush=True)
        for device in core.snapshot().devices:
            ident = device.info.identity
            roles = ", ".join(device.roles) or "no controls"
            line = (
                f"bridge: device {device.device_id}: {ident.name} ({ident.usb_id}, "
                f"{device.info.kind.value}) profile {device.profile_name!r}: {roles}"
            )
            print(printable(line, LINE_CHARS), flush=True)  # a device's name is not ours either
    devices_listed.set()
    settle_heap()  # no full collection over start-up's objects while flying (engine.py)
    input_thread = threading.Thread(target=core.run_input, args=(stop,), name="input")
    input_thread.start()
    started = time.monotonic()
    exit_code = 0
    try:
        if not _wait_for_vehicle(core, args.connect_timeout, stop, wait_and_handle_signals):
            if not stop.is_set():
                print(
                    f"bridge: no heartbeat from a vehicle at {core.link_url} within "
                    f"{args.connect_timeout:g} s — is it running and sending to us? "
                    "(see docs/sitl.md for connection strings)",
                    file=sys.stderr,
                )
                exit_code = 3
        elif mode_problem := vehicle_mode_problem(config.mode, core.link):
            print(f"bridge: {mode_problem}", file=sys.stderr)
            exit_code = 2
        else:
            next_status = time.monotonic()
            while not stop.is_set():
                now = time.monotonic()
                if args.duration is not None and now - started >= args.duration:
                    break
                print_messages()
                if now >= next_status:
                    if not args.quiet:
                        print(printable(_status_line(core, started), LINE_CHARS), flush=True)
                    next_status += 1.0
                wait_and_handle_signals(0.05)
    finally:
        stop.set()
        core.wake()
        input_thread.join(timeout=2.0)
        print_messages()
        if not args.quiet:
            print(printable(_status_line(core, started), LINE_CHARS), flush=True)
        core.stop()
        print_messages()
        if not args.quiet:
            status = core.session_log.status() if core.session_log else None
            if status is not None and status.path:
                print(f"bridge: session log {status.path} ({status.rows_written} rows)")
    return exit_code


def known_mode_names() -> list[str]:
    """Every flight-mode name --mode may give before the autopilot is known: PX4's (AUTO.LAND
    or LAND), ArduPilot's for copters, planes, rovers and subs, and the manual-throttle alias."""
    from pymavlink import mavutil

    from app.core.link import MANUAL_THROTTLE, mode_names

    names = set(mode_names("px4")) | set(mavutil.px4_map)
    for mav_type in (
        mavutil.mavlink.MAV_TYPE_QUADROTOR,
        mavutil.mavlink.MAV_TYPE_FIXED_WING,
        mavutil.mavlink.MAV_TYPE_GROUND_ROVER,
        mavutil.mavlink.MAV_TYPE_SUBMARINE,
    ):
        names |= set(mavutil.mode_mapping_byname(mav_type) or {})
    return [*sorted(names), MANUAL_THROTTLE]


def _check_mode(mode: str | None) -> str:
    """The --mode name checked against every autopilot's table before anything starts."""
    if mode is None:
        return ""
    name = mode.strip()
    if not name:
        return "--mode '': give a flight-mode name, or leave --mode out to keep the vehicle's mode"
    known = known_mode_names()
    if name.upper() in known or name.lower() in known:
        return ""
    shown = name if len(name) <= 40 and name.isprintable() else f"{name[:40]!r}..."
    return f"--mode {shown}: neither PX4 nor ArduPilot has this mode; one of: {', '.join(known)}"


def vehicle_mode_problem(mode: str | None, link) -> str:
    """Once the vehicle is known: "" when its autopilot has `mode` (or the table is unknown),
    else the line naming the vehicle's own modes."""
    if not mode or link is None:
        return ""
    from app.core.link import LinkError
    from app.core.link.telemetry import resolve_mode_name

    names = link.mode_names()
    if not names:
        return ""
    vehicle = link.vehicle()
    try:
        name = resolve_mode_name(mode, vehicle.autopilot)
    except LinkError as exc:
        return f"--mode {mode}: {exc}"
    if name in names or f"AUTO.{name.removeprefix('AUTO.')}" in names:
        return ""
    return (
        f"--mode {mode}: vehicle system {vehicle.system_id} ({vehicle.autopilot}) has no such "
        f"mode; its modes: {', '.join(names)}"
    )


def _check_paths(args: argparse.Namespace) -> tuple[Path | None, str]:
    """The paths the options name, checked before anything starts: (the log folder, "") or
    (None, the one-line problem naming the option)."""
    from app.core import untrusted

    if args.motion_config is not None and args.motion_out is None:
        return None, (
            f"--motion-config {untrusted.short_path(args.motion_config)} needs --motion-out: "
            "without a platform output nothing reads it"
        )
    if args.log is None:
        return None, ""
    try:
        return untrusted.prepare_directory(args.log), ""
    except untrusted.UntrustedInputError as exc:
        shown = untrusted.short_path(args.log) if args.log else "''"
        return None, f"--log {shown}: {exc.message}"


def _mode_note(request: tuple[str, str], demo_mode: bool) -> str:
    """The line telling which mode the bridge asked for (request: asked name, autopilot's)."""
    name = request[1]
    if demo_mode:
        return f"bridge: demo pilot flies a manual-throttle circuit: asking the vehicle for {name}"
    return f"bridge: asking the vehicle for mode {name}"


def _wait_for_vehicle(core, timeout_s: float, stop: threading.Event, wait) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not stop.is_set():
        if core.link is not None and core.link.vehicle().link_up:
            return True
        wait(0.05)
    return False


def _device_text(event) -> str:
    """'lost: evemu:rec.evemu (Demo Stick): recording ended after 80 events' (a DeviceEvent)."""
    info = getattr(event, "info", None)
    name = f" ({info.identity.name})" if info is not None else ""
    reason = f": {event.reason}" if getattr(event, "reason", "") else ""
    return f"{event.kind}: {event.device_id}{name}{reason}"


def _describe(payload) -> str:
    if isinstance(payload, VehicleState):
        return (
            f"vehicle system {payload.system_id} ({payload.autopilot}), "
            f"mode {payload.mode or '?'}, {'armed' if payload.armed else 'disarmed'}"
        )
    if isinstance(payload, float):  # link_lost: seconds without any message from the vehicle
        return f"no message from the vehicle for {payload:.1f} s"
    if isinstance(payload, tuple) and len(payload) == 3:
        old, new, reason = payload
        return f"{getattr(old, 'value', old)} -> {getattr(new, 'value', new)}: {reason}"
    if isinstance(payload, tuple) and len(payload) == 2 and hasattr(payload[1], "text"):
        return str(payload[1].text)  # command_result: (name, CommandResult)
    text = getattr(payload, "text", None)
    return str(text if text is not None else payload)
