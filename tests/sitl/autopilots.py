"""Real autopilots for the test suite: PX4 SITL (SIH quad) and ArduCopter SITL, run from
`<project root>/../shared/sitl` (docs/sitl.md, "The SITL tests").

What is here:
- `Autopilot`: one autopilot process on its own instance number and work folder, with an
  `Observer` on its observer link (PX4: the onboard link, it sends to UDP 14540+i; ArduCopter:
  `--serial1 udpclient:127.0.0.1:14700+I`); `start()` returns once its first heartbeat is seen
  there, `stop()` always ends it (SIGTERM, then SIGKILL).
- `Observer`: what the vehicle says, heard with pymavlink on that link, never through our own
  status line: armed, mode, altitude, heading, the pre-arm bit, STATUSTEXT, RC_CHANNELS.
- `Tap`: a transparent UDP relay between the vehicle's GCS link and `motion-cockpit bridge`: it
  forwards every datagram both ways (one relay socket per vehicle address, so the bridge sees
  one address per vehicle, as it would without the tap) and records what the bridge sent
  (MANUAL_CONTROL, RC override, commands, with their targets) and when the vehicle last spoke.
- `Bridge`: `python -m app bridge` as a subprocess, its output lines stamped on arrival.
- `StickStream`: a live evemu stream (a Logitech Extreme 3D Pro) the test moves by hand; closing
  it is a device loss.
- `AutopilotPool`: the module-scoped owner of the running autopilot: reuses it while it is
  landed, disarmed and ready (ArduCopter needs 15-30 s to be ready to arm), starts a fresh one
  otherwise; at most one SITL at a time unless a test asks for a second vehicle.

Instances 0-3 only (another helper may run instance 6 by hand). Everything waits on events with
a deadline; nothing here sleeps for a fixed time to let something happen.
"""

from __future__ import annotations

import atexit
import contextlib
import io
import math
import os
import re
import select
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

REPO = Path(__file__).resolve().parents[2]
SITL_DIR = REPO.parent / "shared" / "sitl"
PX4 = "px4"
ARDUCOPTER = "arducopter"
KINDS = (PX4, ARDUCOPTER)
# Instance numbers: PX4 0 (and 1 for the second vehicle), ArduCopter 2. 0-3 are ours.
PX4_INSTANCE = 0
PX4_SECOND_INSTANCE = 1
ARDUCOPTER_INSTANCE = 2
PX4_GCS_PORT = 14550  # every PX4 instance sends its GCS link here
OBSERVER_SYSTEM_ID = 250  # the observer is not the GCS (255): ArduCopter takes no sticks from it
PREARM_BIT = mav2.MAV_SYS_STATUS_PREARM_CHECK
FIRST_HEARTBEAT_S = 30.0  # about 1 s on an idle machine
READY_S = 120.0  # ArduCopter: 15-30 s idle; more under load
STOP_S = 5.0  # SIGTERM, then SIGKILL


def sitl_missing_reason(sitl_dir: Path = SITL_DIR) -> str | None:
    """Why the SITL tests cannot run here (None: they can)."""
    for script in ("run-px4", "run-arducopter"):
        if not os.access(sitl_dir / script, os.X_OK):
            return f"no real autopilots: {sitl_dir / script} is absent (see docs/sitl.md)"
    return None


# ---------------------------------------------------------------------------------------------
# PX4's module commands
_px4_links_dir: Path | None = None
_px4_links_lock = threading.Lock()


def px4_module_links() -> Path | None:
    """A folder of `px4-<module>` symlinks to the px4 binary, or None when the shipped ones work.

    PX4's start-up script runs its modules as `px4-param`, `px4-commander`, ... which must be
    links to `px4`. A copy of the tree made without symlinks (a git checkout with
    core.symlinks=false, an archive tool) leaves 3-byte text files "px4" there, and PX4 then
    stops at "px4-param: Permission denied" / "no autostart file found". The shell goes on
    along PATH after a file it cannot execute, so real links later in PATH repair it without
    touching the read-only tree."""
    global _px4_links_dir
    bin_dir = SITL_DIR / "px4" / "bin"
    probe = bin_dir / "px4-param"
    if probe.is_symlink() or os.access(probe, os.X_OK):
        return None
    with _px4_links_lock:
        if _px4_links_dir is None:
            links = Path(tempfile.mkdtemp(prefix="px4-module-links-"))
            atexit.register(shutil.rmtree, links, ignore_errors=True)
            target = bin_dir / "px4"
            for entry in bin_dir.iterdir():
                if entry.name.startswith("px4-") and entry.suffix != ".sh":
                    (links / entry.name).symlink_to(target)
            _px4_links_dir = links
        return _px4_links_dir


# ---------------------------------------------------------------------------------------------
def wrap_deg(angle: float) -> float:
    return (angle + 180.0) % 360.0 - 180.0


class WaitTimeout(AssertionError):
    pass


def wait_until(predicate: Callable[[], Any], timeout: float, what: str, poll: float = 0.02):
    """predicate()'s first truthy value within `timeout` s, else AssertionError naming `what`."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise WaitTimeout(f"not within {timeout:g} s: {what}")
        time.sleep(poll)


@dataclass
class VehicleView:
    """The latest of what the vehicle said on the observer link (times: time.monotonic())."""

    heartbeats: int = 0
    t_heartbeat: float = 0.0
    armed: bool = False
    custom_mode: int = 0
    base_mode: int = 0
    prearm_ok: bool | None = None
    t_prearm_ok: float | None = None  # first SYS_STATUS with the pre-arm bit set
    alt_m: float | None = None  # GLOBAL_POSITION_INT relative_alt: above home
    # LOCAL_POSITION_NED -z: above the estimator's origin. PX4 SIH's relative_alt jumps by
    # 1.1-1.7 m between two messages 20 ms apart in flight (8-10 times in 12 s, measured
    # 2026-12-25; docs/sitl.md) while its AMSL `alt` and local z move smoothly: a test of
    # holding a height on PX4 reads this one.
    local_alt_m: float | None = None
    heading_deg: float | None = None
    roll_deg: float = 0.0
    pitch_deg: float = 0.0
    landed_state: int | None = None
    rc_channels: tuple[int, ...] = ()
    t_rc: float = 0.0
    # The vehicle's own MANUAL_CONTROL (PX4 streams it once asked with SET_MESSAGE_INTERVAL):
    # field -> value of the latest one, and when it came.
    manual_control: dict[str, int] = field(default_factory=dict)
    t_manual_control: float = 0.0
    gps_fix: int = 0  # GPS_RAW_INT fix_type
    ekf_flags: int = 0  # EKF_STATUS_REPORT flags (ArduPilot)
    texts: list[tuple[float, str]] = field(default_factory=list)
    armed_changes: list[tuple[float, bool]] = field(default_factory=list)  # heartbeat-seen
    modes_seen: list[tuple[float, int]] = field(default_factory=list)


class Observer:
    """pymavlink on the autopilot's observer link: a thread that keeps a `VehicleView`."""

    def __init__(self, url: str, system_id: int, *, request_streams: bool) -> None:
        self.url = url
        self.system_id = system_id
        self.request_streams = request_streams
        self.view = VehicleView()
        self._lock = threading.Lock()
        self._conn = mavutil.mavlink_connection(
            url,
            source_system=OBSERVER_SYSTEM_ID,
            source_component=mav2.MAV_COMP_ID_USER1,
            dialect="ardupilotmega",
        )
        self._stop = threading.Event()
        self._streams_asked = 0.0
        self._thread = threading.Thread(target=self._run, name=f"observer {url}", daemon=True)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self._conn.close()

    def snapshot(self) -> VehicleView:
        with self._lock:
            v = self.view
            return VehicleView(**{**v.__dict__, "texts": list(v.texts),
                                  "manual_control": dict(v.manual_control),
                                  "armed_changes": list(v.armed_changes),
                                  "modes_seen": list(v.modes_seen)})

    def wait(self, predicate: Callable[[VehicleView], Any], timeout: float, what: str):
        def check():
            with self._lock:
                return predicate(self.view)

        try:
            return wait_until(check, timeout, what)
        except WaitTimeout as exc:
            v = self.snapshot()
            raise WaitTimeout(
                f"{exc} (vehicle: armed {v.armed}, mode {v.custom_mode:#x}, alt {v.alt_m}, "
                f"prearm {v.prearm_ok}, last texts {[t for _, t in v.texts[-6:]]})"
            ) from None

    def text_since(self, t0: float, pattern: str) -> str | None:
        rx = re.compile(pattern, re.IGNORECASE)
        with self._lock:
            for t, text in self.view.texts:
                if t >= t0 and rx.search(text):
                    return text
        return None

    def send_command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG from the observer (test housekeeping only, never the system under
        test's job)."""
        p = [*params, 0, 0, 0, 0, 0, 0, 0][:7]
        self._conn.mav.command_long_send(self.system_id, 1, command, 0, *p)

    def _run(self) -> None:
        chunks: dict[int, str] = {}
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.2)
            except (OSError, mav2.MAVError):
                continue
            if msg is None:
                self._ask_streams()
                continue
            if msg.get_srcSystem() != self.system_id or msg.get_srcComponent() != 1:
                continue
            now = time.monotonic()
            kind = msg.get_type()
            with self._lock:
                v = self.view
                if kind == "HEARTBEAT":
                    if msg.type == mav2.MAV_TYPE_GCS:
                        continue
                    armed = bool(msg.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED)
                    if v.heartbeats == 0 or armed != v.armed:
                        v.armed_changes.append((now, armed))
                    if v.heartbeats == 0 or msg.custom_mode != v.custom_mode:
                        v.modes_seen.append((now, msg.custom_mode))
                    v.heartbeats += 1
                    v.t_heartbeat = now
                    v.armed = armed
                    v.custom_mode = msg.custom_mode
                    v.base_mode = msg.base_mode
                elif kind == "SYS_STATUS":
                    v.prearm_ok = bool(msg.onboard_control_sensors_health & PREARM_BIT)
                    if v.prearm_ok and v.t_prearm_ok is None:
                        v.t_prearm_ok = now
                elif kind == "GLOBAL_POSITION_INT":
                    v.alt_m = msg.relative_alt / 1000.0
                elif kind == "LOCAL_POSITION_NED":
                    v.local_alt_m = -msg.z
                elif kind == "ATTITUDE":
                    v.heading_deg = math.degrees(msg.yaw) % 360.0
                    v.roll_deg = math.degrees(msg.roll)
                    v.pitch_deg = math.degrees(msg.pitch)
                elif kind == "EXTENDED_SYS_STATE":
                    v.landed_state = msg.landed_state
                elif kind == "RC_CHANNELS":
                    v.rc_channels = tuple(
                        getattr(msg, f"chan{i}_raw") for i in range(1, msg.chancount + 1)
                    )
                    v.t_rc = now
                elif kind == "MANUAL_CONTROL":
                    v.manual_control = {
                        name: getattr(msg, name)
                        for name in ("x", "y", "z", "r", "buttons", "enabled_extensions",
                                     "aux1", "aux2", "aux3", "aux4", "aux5", "aux6")
                    }
                    v.t_manual_control = now
                elif kind == "GPS_RAW_INT":
                    v.gps_fix = msg.fix_type
                elif kind == "EKF_STATUS_REPORT":
                    v.ekf_flags = msg.flags
                elif kind == "STATUSTEXT":
                    text = msg.text
                    if msg.id:  # chunked (PX4): join the pieces of one id
                        text = chunks.pop(msg.id, "") + text if msg.chunk_seq else text
                        if len(msg.text) == 50:
                            chunks[msg.id] = text
                            continue
                    v.texts.append((now, text))
            if kind == "HEARTBEAT":
                self._ask_streams()

    def _ask_streams(self) -> None:
        # ArduCopter streams on SERIAL1 only when asked; ask again now and then (once per 5 s)
        # until it answers with positions, as a GCS does.
        if not self.request_streams or self.view.heartbeats == 0:
            return
        now = time.monotonic()
        if self.view.alt_m is not None and now - self._streams_asked < 30.0:
            return
        if now - self._streams_asked < 5.0:
            return
        self._streams_asked = now
        with contextlib.suppress(OSError):
            self._conn.mav.request_data_stream_send(
                self.system_id, 1, mav2.MAV_DATA_STREAM_ALL, 10, 1
            )


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sent:
    """One message the bridge sent, as the tap saw it."""

    t: float
    to: tuple[str, int]  # the vehicle address it was forwarded to
    msg: Any

    @property
    def kind(self) -> str:
        return self.msg.get_type()


class Tap:
    """A transparent UDP relay: the vehicle sends to `vehicle_port` (PX4: 14550); the bridge
    listens on `bridge_port` (`--mavlink udpin:127.0.0.1:<bridge_port>`).

    One relay socket per vehicle address, so the bridge sees each vehicle at its own address
    and its answers go back to that vehicle only: the bridge cannot tell the tap is there.
    `allowed` (vehicle source ports) keeps out autopilots that are not this test's (another
    PX4 instance on the machine also sends to 14550)."""

    def __init__(self, vehicle_port: int, allowed_ports: set[int] | None = None) -> None:
        from app.core.engine import free_udp_port

        self.bridge_port = free_udp_port()
        self.allowed_ports = allowed_ports
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind(("127.0.0.1", vehicle_port))
        self._relays: dict[tuple[str, int], socket.socket] = {}
        self._by_relay: dict[int, tuple[str, int]] = {}
        self._parsers: dict[tuple[str, int], Any] = {}
        self._lock = threading.Lock()
        self.sent: list[Sent] = []
        self.last_from_vehicle: dict[tuple[str, int], float] = {}
        self.vehicle_messages: dict[tuple[str, int], int] = {}
        self.vehicle_system: dict[tuple[str, int], int] = {}
        self.vehicle_types: dict[str, int] = {}  # message kinds the vehicles sent the bridge
        self.vehicle_said: list[tuple[float, str]] = []  # their COMMAND_ACKs and STATUSTEXTs
        self.dropped = 0
        self._stop = threading.Event()
        self._wake_r, self._wake_w = os.pipe()
        self._thread = threading.Thread(target=self._run, name="tap", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"udpin:127.0.0.1:{self.bridge_port}"

    def close(self) -> None:
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=2.0)
        for sock in [self._front, *self._relays.values()]:
            sock.close()
        os.close(self._wake_r)
        os.close(self._wake_w)

    def messages(self, kind: str | tuple[str, ...], since: float = 0.0) -> list[Sent]:
        kinds = (kind,) if isinstance(kind, str) else kind
        with self._lock:
            return [s for s in self.sent if s.t >= since and s.kind in kinds]

    def last_vehicle_time(self) -> float:
        with self._lock:
            return max(self.last_from_vehicle.values(), default=0.0)

    def wait_sent(self, predicate: Callable[[Sent], bool], timeout: float, what: str,
                  since: float = 0.0) -> Sent:
        def find():
            with self._lock:
                return next((s for s in self.sent if s.t >= since and predicate(s)), None)

        return wait_until(find, timeout, what)

    def _relay_for(self, addr: tuple[str, int]) -> socket.socket:
        relay = self._relays.get(addr)
        if relay is None:
            relay = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            relay.bind(("127.0.0.1", 0))
            self._relays[addr] = relay
            self._by_relay[relay.fileno()] = addr
            self._parsers[addr] = mav2.MAVLink(None)
            self._parsers[("bridge", *addr)] = mav2.MAVLink(None)
        return relay

    def _run(self) -> None:
        while not self._stop.is_set():
            socks = [self._front, *self._relays.values()]
            try:
                readable, _, _ = select.select([*socks, self._wake_r], [], [], 0.5)
            except (OSError, ValueError):
                return
            for sock in readable:
                if sock == self._wake_r:
                    continue
                try:
                    data, addr = sock.recvfrom(65536)
                except OSError:  # the bridge is not listening (yet, or any more)
                    continue
                now = time.monotonic()
                if sock is self._front:
                    self._from_vehicle(data, addr, now)
                else:
                    self._from_bridge(sock, data, now)

    def _from_vehicle(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        if self.allowed_ports is not None and addr[1] not in self.allowed_ports:
            self.dropped += 1
            return
        relay = self._relay_for(addr)
        try:
            messages = self._parsers[addr].parse_buffer(data) or []
        except mav2.MAVError:
            messages = []
        with self._lock:
            self.last_from_vehicle[addr] = now
            self.vehicle_messages[addr] = self.vehicle_messages.get(addr, 0) + len(messages)
            for msg in messages:
                kind = msg.get_type()
                self.vehicle_types[kind] = self.vehicle_types.get(kind, 0) + 1
                if kind == "HEARTBEAT":
                    self.vehicle_system[addr] = msg.get_srcSystem()
                elif kind == "COMMAND_ACK":
                    self.vehicle_said.append((now, f"ACK {msg.command} result {msg.result}"))
                elif kind == "STATUSTEXT":
                    self.vehicle_said.append((now, f"TEXT {msg.text!r}"))
        with contextlib.suppress(OSError):
            relay.sendto(data, ("127.0.0.1", self.bridge_port))

    def _from_bridge(self, relay: socket.socket, data: bytes, now: float) -> None:
        addr = self._by_relay[relay.fileno()]
        try:
            messages = self._parsers[("bridge", *addr)].parse_buffer(data) or []
        except mav2.MAVError:
            messages = []
        with self._lock:
            self.sent.extend(Sent(now, addr, m) for m in messages if m.get_type() != "BAD_DATA")
        with contextlib.suppress(OSError):
            self._front.sendto(data, addr)


def target_of(msg: Any) -> int | None:
    """The system a stick or command message is addressed to (None: not one of those)."""
    kind = msg.get_type()
    if kind == "MANUAL_CONTROL":
        return msg.target
    if kind in ("RC_CHANNELS_OVERRIDE", "COMMAND_LONG", "COMMAND_INT", "SET_MODE",
                "PARAM_SET", "SET_POSITION_TARGET_LOCAL_NED"):
        return msg.target_system
    return None


def is_arm_request(msg: Any) -> bool:
    return (
        msg.get_type() in ("COMMAND_LONG", "COMMAND_INT")
        and msg.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM
        and msg.param1 >= 0.5
    )


def is_force_disarm(msg: Any) -> bool:
    return (
        msg.get_type() in ("COMMAND_LONG", "COMMAND_INT")
        and msg.command == mav2.MAV_CMD_COMPONENT_ARM_DISARM
        and msg.param1 < 0.5
        and round(msg.param2) == 21196
    )


def sticks_neutral(msg: Any) -> bool:
    """MANUAL_CONTROL with centred sticks and throttle at zero."""
    return msg.x == 0 and msg.y == 0 and msg.r == 0 and msg.z <= 0


def sticks_centred(msg: Any) -> bool:
    """MANUAL_CONTROL with roll, pitch and yaw centred (any throttle)."""
    return msg.x == 0 and msg.y == 0 and msg.r == 0


# ---------------------------------------------------------------------------------------------
class Autopilot:
    """One real autopilot process (PX4 SITL or ArduCopter SITL) with its observer."""

    def __init__(self, kind: str, instance: int, workdir: Path) -> None:
        if kind not in KINDS:
            raise ValueError(f"autopilot {kind!r}: use one of {KINDS}")
        if not 0 <= instance <= 3:
            raise ValueError("the SITL tests use instances 0-3 only")
        self.kind = kind
        self.instance = instance
        self.workdir = workdir
        self.proc: subprocess.Popen | None = None
        self.observer: Observer | None = None
        self.t_started = 0.0
        self.t_first_heartbeat = 0.0
        self.t_ready: float | None = None
        self._log = None
        self.starts = 0

    @property
    def system_id(self) -> int:
        return self.instance + 1

    @property
    def gcs_port(self) -> int:
        """Where the vehicle sends its GCS link (our tap listens there)."""
        return PX4_GCS_PORT if self.kind == PX4 else 14550 + 10 * self.instance

    @property
    def gcs_source_ports(self) -> set[int] | None:
        """The vehicle's GCS link source port (PX4: it listens on 18570+i and sends from it);
        None where it is an ephemeral port (ArduCopter's udpclient)."""
        return {18570 + self.instance} if self.kind == PX4 else None

    @property
    def observer_port(self) -> int:
        return 14540 + self.instance if self.kind == PX4 else 14700 + self.instance

    @property
    def label(self) -> str:
        return f"{self.kind} -i {self.instance} (system {self.system_id})"

    def command(self) -> list[str]:
        if self.kind == PX4:
            return [str(SITL_DIR / "run-px4"), "-i", str(self.instance), "-w", str(self.workdir)]
        return [
            str(SITL_DIR / "run-arducopter"),
            "-I",
            str(self.instance),
            "-w",
            str(self.workdir),
            "--",
            "--serial1",
            f"udpclient:127.0.0.1:{self.observer_port}",
        ]

    def start(self) -> Autopilot:
        """Start it; return once its first heartbeat arrived on the observer link."""
        self.stop()
        self.workdir.mkdir(parents=True, exist_ok=True)
        # The observer listens before the autopilot starts: its first heartbeat is not missed.
        self.observer = Observer(
            f"udpin:127.0.0.1:{self.observer_port}",
            self.system_id,
            request_streams=self.kind == ARDUCOPTER,
        )
        env = dict(os.environ)
        links = px4_module_links() if self.kind == PX4 else None
        if links is not None:
            env["PATH"] = f"{env.get('PATH', '/usr/bin:/bin')}:{links}"
        self.starts += 1
        self._log = open(self.workdir / f"autopilot-{self.starts}.log", "wb")  # noqa: SIM115
        self.t_started = time.monotonic()
        self.t_ready = None
        self.proc = subprocess.Popen(
            self.command(),
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,  # its own process group: stop() ends all of it
        )
        try:
            self.observer.wait(
                lambda v: v.heartbeats > 0 or self.proc.poll() is not None,
                FIRST_HEARTBEAT_S,
                f"first heartbeat of {self.label}",
            )
            if self.proc.poll() is not None:
                raise AssertionError(
                    f"{self.label} exited {self.proc.returncode}:\n{self.log_tail()}"
                )
        except BaseException:
            self.stop()
            raise
        self.t_first_heartbeat = time.monotonic()
        return self

    def wait_ready(self, timeout: float = READY_S) -> float:
        """Until its SYS_STATUS pre-arm health bit is set; returns seconds since start."""
        assert self.observer is not None
        self.observer.wait(lambda v: v.prearm_ok, timeout, f"{self.label} ready to arm")
        if self.t_ready is None:
            self.t_ready = time.monotonic()
        return self.t_ready - self.t_started

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def px4_listener(self, topic: str) -> dict[str, str]:
        """PX4's own `listener TOPIC -n 1` (its uORB topic as the modules see it), run as a
        client of this instance's px4 server: field -> value text. Empty: never published."""
        assert self.kind == PX4
        exe = (px4_module_links() or SITL_DIR / "px4" / "bin") / "px4-listener"
        out = subprocess.run(
            [str(exe), "--instance", str(self.instance), topic, "-n", "1"],
            capture_output=True, text=True, timeout=20, cwd=self.workdir,
        )
        fields = {}
        for line in out.stdout.splitlines():
            name, sep, value = line.strip().partition(":")
            if sep and name and " " not in name:
                fields[name] = value.strip()
        return fields

    def kill(self) -> None:
        """SIGKILL now (a crashed autopilot); the observer stays for the restart."""
        if self.proc is not None and self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(timeout=STOP_S)

    def stop(self) -> None:
        proc, self.proc = self.proc, None
        if proc is not None and proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=STOP_S)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=STOP_S)
        if proc is not None:  # children left in its group (none expected): end them too
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
        if self.observer is not None:
            self.observer.close()
            self.observer = None
        if self._log is not None:
            self._log.close()
            self._log = None

    def log_tail(self, lines: int = 30) -> str:
        path = self.workdir / f"autopilot-{self.starts}.log"
        try:
            text = path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def reusable(self) -> bool:
        """Landed, disarmed, upright and still ready: a next test may fly it as it is."""
        if not self.alive() or self.observer is None:
            return False
        v = self.observer.snapshot()
        return (
            not v.armed
            and bool(v.prearm_ok)
            and v.alt_m is not None
            and abs(v.alt_m) < 1.0
            and abs(v.roll_deg) < 15.0
            and abs(v.pitch_deg) < 15.0
            and time.monotonic() - v.t_heartbeat < 3.0
        )

    # -- modes, as the observer sees them ----------------------------------------------------
    def mode_number(self, name: str) -> int:
        """HEARTBEAT custom_mode for a mode name of this autopilot (pymavlink's maps)."""
        if self.kind == PX4:
            main, sub = {
                "POSCTL": (3, 0), "ALTCTL": (2, 0), "STABILIZED": (7, 0), "MANUAL": (1, 0),
                "AUTO.LAND": (4, 6), "AUTO.LOITER": (4, 3),
            }[name]
            return (main << 16) | (sub << 24)
        return {label: number for number, label in mavutil.mode_mapping_acm.items()}[name]

    def in_land_mode(self, custom_mode: int) -> bool:
        if self.kind == PX4:
            return custom_mode == self.mode_number("AUTO.LAND")
        return custom_mode == 9


class AutopilotPool:
    """The running autopilot of a test module: `ready(kind)` reuses it when landed, disarmed
    and ready, else starts a fresh one and waits until it is ready; `fresh(kind)` always
    starts anew. Only one runs at a time (plus `second_px4()` for the two-vehicle test)."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.current: Autopilot | None = None
        self.extra: list[Autopilot] = []
        self.fresh_starts: list[tuple[str, float]] = []  # (kind, seconds to first heartbeat)

    def _instance(self, kind: str) -> int:
        return PX4_INSTANCE if kind == PX4 else ARDUCOPTER_INSTANCE

    def fresh(self, kind: str) -> Autopilot:
        self.stop_all()
        workdir = Path(tempfile.mkdtemp(prefix=f"{kind}-", dir=self.root))
        ap = Autopilot(kind, self._instance(kind), workdir)
        self.current = ap
        ap.start()
        self.fresh_starts.append((kind, ap.t_first_heartbeat - ap.t_started))
        return ap

    def ready(self, kind: str) -> Autopilot:
        ap = self.current
        if ap is not None and ap.kind == kind and not self.extra:
            with contextlib.suppress(WaitTimeout):
                # A vehicle that has just landed disarms by itself within a few seconds.
                wait_until(ap.reusable, 15.0, f"{ap.label} landed, disarmed and ready")
                return ap
        ap = self.fresh(kind)
        ap.wait_ready()
        return ap

    def second_px4(self) -> Autopilot:
        workdir = Path(tempfile.mkdtemp(prefix="px4-second-", dir=self.root))
        ap = Autopilot(PX4, PX4_SECOND_INSTANCE, workdir)
        self.extra.append(ap)
        ap.start()
        return ap

    def stop_all(self) -> None:
        for ap in [*self.extra, self.current]:
            if ap is not None:
                ap.stop()
        self.extra = []
        self.current = None


# ---------------------------------------------------------------------------------------------
class Bridge:
    """`python -m app bridge ...` as a user runs it; stdout lines stamped with their arrival."""

    def __init__(self, *args: str, stdin: bool = False) -> None:
        self.args = args
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.t_started = time.monotonic()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app", "bridge", *args],
            cwd=REPO,
            env=env,
            stdin=subprocess.PIPE if stdin else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self.lines: list[tuple[float, str]] = []
        self.errors: list[str] = []
        self._threads = [
            threading.Thread(target=self._read, args=(self.proc.stdout, self.lines, True),
                             daemon=True),
            threading.Thread(target=self._read, args=(self.proc.stderr, self.errors, False),
                             daemon=True),
        ]
        for t in self._threads:
            t.start()

    @staticmethod
    def _read(stream, into: list, stamped: bool) -> None:
        for line in stream:
            line = line.rstrip("\n")
            into.append((time.monotonic(), line) if stamped else line)

    def output(self) -> str:
        return "\n".join(line for _, line in list(self.lines)) + (
            "\n[stderr]\n" + "\n".join(self.errors) if self.errors else ""
        )

    def find(self, pattern: str, since: float = 0.0) -> tuple[float, str] | None:
        rx = re.compile(pattern)
        for t, line in list(self.lines):
            if t >= since and rx.search(line):
                return t, line
        return None

    def wait_line(self, pattern: str, timeout: float, since: float = 0.0) -> tuple[float, str]:
        try:
            return wait_until(
                lambda: self.find(pattern, since) or (self.proc.poll() is not None and
                                                      self.find(pattern, since)),
                timeout,
                f"bridge line /{pattern}/",
            )
        except WaitTimeout as exc:
            raise WaitTimeout(f"{exc}; bridge output:\n{self.tail()}") from None

    def tail(self, status_lines: int = 12) -> str:
        """Every event line with its time since the bridge started, the last status lines."""
        lines = list(self.lines)
        status = [i for i, (_, line) in enumerate(lines) if line.startswith("[")]
        keep = set(status[-status_lines:])
        out = [
            f"{t - self.t_started:7.2f} {line}"
            for i, (t, line) in enumerate(lines)
            if not line.startswith("[") or i in keep
        ]
        err = self.errors[-10:]
        return "\n".join(out) + ("\n[stderr]\n" + "\n".join(err) if err else "")

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def stop(self) -> int:
        """SIGTERM (a clean exit 0 is the documented answer), then SIGKILL."""
        if self.proc.stdin is not None:
            with contextlib.suppress(OSError, ValueError):
                self.proc.stdin.close()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5)
        for t in self._threads:
            t.join(timeout=2)
        return self.proc.returncode


@contextlib.contextmanager
def running(*bridges: Bridge, tap: Tap | None = None) -> Iterator[None]:
    """The bridges are stopped at the end, whatever happened; a failed assertion inside
    carries their output (and the last messages the tap saw them send)."""
    try:
        yield
    except AssertionError as exc:
        parts = [str(exc)]
        for bridge in bridges:
            parts.append(f"--- bridge {' '.join(bridge.args)}\n{bridge.tail()}")
        if tap is not None:
            t0 = bridges[0].t_started if bridges else 0.0
            said = [f"{t - t0:7.2f} {text}" for t, text in tap.vehicle_said[-20:]]
            parts.append("--- the vehicle said to the bridge\n" + "\n".join(said))
            parts.append(f"--- message kinds from the vehicle: {tap.vehicle_types}")
            recent = [f"{s.t - t0:7.2f} {s.msg}" for s in tap.sent[-3:]]
            parts.append("--- last sent\n" + "\n".join(recent))
        raise AssertionError("\n".join(parts)) from None
    finally:
        for bridge in bridges:
            bridge.stop()


# ---------------------------------------------------------------------------------------------
LOGITECH_FIXTURE = REPO / "tests" / "fixtures" / "logitech-extreme-3d-pro.evemu"


class StickStream:
    """A live evemu stream of a Logitech Extreme 3D Pro (its shipped profile maps it): a
    thread writes one report every 20 ms with the current targets, moving at most 0.04 per
    report (the profile's spike rejection would drop a jump). `close()` ends the stream while
    the sticks are where they are: a device loss."""

    PERIOD_S = 0.02
    MAX_STEP = 0.04

    def __init__(self, sink) -> None:
        self._sink = sink  # a binary file object (the bridge's stdin, a FIFO)
        self._lock = threading.Lock()
        self._target = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "throttle": 0.0}
        self._now = dict(self._target)
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self.t_closed: float | None = None
        self.reports = 0
        self._buttons: list[int] = []
        header = []
        for line in LOGITECH_FIXTURE.read_text().splitlines():
            if line.startswith("E:"):
                break
            header.append(line)
        self._write("\n".join(header) + "\n")
        self._report()
        self._thread = threading.Thread(target=self._run, name="stick stream", daemon=True)
        self._thread.start()

    def set(self, **targets: float) -> None:
        with self._lock:
            for name, value in targets.items():
                if name not in self._target:
                    raise KeyError(name)
                self._target[name] = value

    def press(self, code: int) -> None:
        """Press and release a button (evdev key code; BTN_BASE 0x126 engages on this
        stick's profile)."""
        with self._lock:
            self._buttons.append(code)

    def settled(self) -> bool:
        with self._lock:
            return self._now == self._target

    def wait_settled(self, timeout: float = 5.0) -> None:
        wait_until(self.settled, timeout, "stick stream at its targets")

    def close(self) -> float:
        """End the stream (EOF at the reader) where the sticks are. Returns when it ended."""
        self._stop.set()
        self._thread.join(timeout=2)
        with self._lock:
            buttons, self._buttons = tuple(self._buttons), []
        if buttons:  # pressed just before the end: they still go out
            with contextlib.suppress(OSError, ValueError):
                self._report(buttons)
        self.t_closed = time.monotonic()
        with contextlib.suppress(OSError, ValueError):
            self._sink.close()
        return self.t_closed

    def _write(self, text: str) -> None:
        self._sink.write(text if isinstance(self._sink, io.TextIOBase) else text.encode())
        self._sink.flush()

    def _raw(self) -> dict[int, int]:
        n = self._now
        return {
            0x00: round(511.5 + 511.5 * n["roll"]),  # ABS_X, right = higher
            0x01: round(511.5 - 511.5 * n["pitch"]),  # ABS_Y, forward = 0 (profile inverts)
            0x05: round(127.5 + 127.5 * n["yaw"]),  # ABS_RZ twist
            0x06: round(255 * (1.0 - n["throttle"])),  # ABS_THROTTLE, forward = 0 = full
        }

    def _report(self, buttons: tuple[int, ...] = ()) -> None:
        t = time.monotonic() - self._t0
        lines = [f"E: {t:.6f} 0003 {code:04x} {value:04d}" for code, value in self._raw().items()]
        lines.append(f"E: {t:.6f} 0000 0000 0000")
        for value in (1, 0):  # each button down in one report, up in the next
            if not buttons:
                break
            t += 0.001
            lines += [f"E: {t:.6f} 0001 {code:04x} {value:04d}" for code in buttons]
            lines.append(f"E: {t:.6f} 0000 0000 0000")
        self._write("\n".join(lines) + "\n")
        self.reports += 1

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                for name, target in self._target.items():
                    now = self._now[name]
                    step = max(-self.MAX_STEP, min(self.MAX_STEP, target - now))
                    self._now[name] = target if abs(target - now) <= self.MAX_STEP else now + step
                buttons, self._buttons = tuple(self._buttons), []
            try:
                self._report(buttons)
            except (OSError, ValueError):
                return  # the reader went away
            next_t += self.PERIOD_S
            self._stop.wait(max(0.0, next_t - time.monotonic()))


# ---------------------------------------------------------------------------------------------
@contextlib.contextmanager
def tapped(ap: Autopilot, *more: Autopilot) -> Iterator[Tap]:
    """A Tap on `ap`'s GCS link (and on the other autopilots', which must share the port)."""
    ports = ap.gcs_source_ports
    for other in more:
        assert other.gcs_port == ap.gcs_port
        if ports is not None and other.gcs_source_ports is not None:
            ports = ports | other.gcs_source_ports
    tap = Tap(ap.gcs_port, ports)
    try:
        yield tap
    finally:
        tap.close()

