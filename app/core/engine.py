"""The control core: wires sources → pipeline → safety → MAVLink link, plus log and motion output.

Both front ends use it: the headless bridge (`motion-cockpit bridge`) and the GUI. The input
thread runs `run_input()`; everything on it (read → frame → datagram) is non-blocking. The GUI
only ever calls `snapshot()` and the operator commands. No Qt here.
"""

from __future__ import annotations

import errno
import gc
import logging
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from app import __version__
from app.core import xdg
from app.core.control.safety import ControlResult, ControlStatus, SafetyArbiter, SafetyConfig
from app.core.input.evdev_source import hotplug_opener
from app.core.input.loop import InputLoop, make_hotplug
from app.core.input.opener import open_sources
from app.core.link import (
    LinkStats,
    MavlinkLink,
    SendPolicy,
    manual_control_payload,
    read_signing_key,
)
from app.core.link.accessories import (
    GimbalAngles,
    GimbalRates,
    camera_command,
    encode_pitchyaw_angles,
    encode_pitchyaw_rates,
    gimbal_center_command,
    servo_command,
)
from app.core.logs.session_log import LogStatus, SessionLog, device_to_dict
from app.core.logs.story import SessionEvents
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import (
    GIMBAL_PITCH_DEG,
    GIMBAL_YAW_DEG,
    Profile,
    ProfileError,
    ProfileStore,
    load_profile,
    profile_to_dict,
)
from app.core.types import (
    CENTRED_ROLES,
    ControlFrame,
    DeviceInfo,
    FrameResult,
    InputBatch,
    SafetyState,
    VehicleState,
)

log = logging.getLogger(__name__)

# The input thread sleeps until its next real deadline (a device event, a timed source's next
# event, a stale check) or one of these ticks, whichever is first; it never polls. Filters still
# moving towards a held input (and spike-held jumps) need the short one; the authority's timers
# (neutral hold, pending arm, force-disarm repeats at 10 Hz, the end of a failsafe) need 20 ms.
FILTER_TICK_S = 0.005
AUTHORITY_TICK_S = 0.02
# While nothing comes from the devices in FAILSAFE / ESTOP (a lost stick sends no events), the
# session log still gets a row this often, so the landing or the fall is in it.
QUIET_LOG_PERIOD_NS = 20_000_000


def settle_heap() -> None:
    """Collect once, then move every object alive now (modules, classes, the window's widgets,
    the started core) out of the cyclic garbage collector's reach (`gc.freeze()`).

    Call it at start-up once the core is started and before its input thread runs (the bridge,
    the GUI after each core start): a full collection walks every tracked object while holding
    the GIL — 60-80 ms with the window's ~100 000 objects, ~10 ms headless — and it comes at a
    moment nobody chose, stalling the input thread and the window's frame alike. Frozen objects
    are never walked again; what is made later is collected as usual. Each call first unfreezes
    and collects, so a core replaced since the last call (a reconnect) is freed, not kept."""
    gc.unfreeze()
    gc.collect()
    gc.freeze()


class CoreError(RuntimeError):
    """A start-up problem the user must fix (bad source, port in use, bad profile...)."""


@dataclass
class CoreConfig:
    sources: list[str] = field(default_factory=lambda: ["demo"])
    mavlink: str | None = None  # None: the built-in simulated vehicle on loopback
    protocol: str = "manual-control"
    send_mode: str = "on-change"
    rate_cap_hz: float | None = None  # None: 250 Hz on a network link, the radio budget on serial
    keepalive_hz: float = 50.0
    fixed_hz: float = 25.0
    system_id: int = 255
    component_id: int = 190
    rc_map: dict[str, int] | None = None
    profile_paths: list[Path] = field(default_factory=list)  # forced profiles, matched by device
    failsafe_action: str = "land"
    stale_after_s: float = 2.0  # silent this long while held off-centre: stale (input-devices.md)
    grab: bool = False
    input_dir: str = "/dev/input"
    log_dir: Path | None = None  # set: log from the start into this dir
    motion_out: str | None = None
    motion_config: Path | None = None
    auto_engage: bool = False
    auto_arm: bool = False
    sim_vehicle_url: str | None = None  # where the built-in vehicle listens (default: free port)
    signing_key_file: Path | None = None  # MAVLink 2 signing key (32 raw bytes or a passphrase)
    mode: str | None = None  # flight mode asked for once the vehicle is known ("manual-throttle")
    # The vehicle to fly (--target-system, the GUI's vehicle choice); None: the first autopilot
    # heard (never system id 0, never a ground station).
    target_system: int | None = None
    arm_timeout_s: float = 30.0  # a TEMPORARILY_REJECTED arm is retried (1 Hz) this long


@dataclass(frozen=True, slots=True)
class AxisValue:
    role: str
    raw: int
    normalised: float
    final: float


@dataclass(frozen=True, slots=True)
class DeviceStatus:
    """One device as the front ends show it. `info` carries the full name, the node
    (`info.path`, "/dev/input/event3"), the USB id (`info.identity.usb_id`) and phys."""

    device_id: str
    info: DeviceInfo
    profile_name: str
    state: str  # "connected" | "lost" | "stale"
    roles: tuple[str, ...]
    profile_origin: str = ""  # see profile_origin(): "user" | "shipped" | "generic" | "file"
    buttons_down: frozenset[int] = frozenset()  # key codes held now (identify a device)


PROFILE_ORIGINS = ("user", "shipped", "generic", "file")


def profile_origin(profile: Profile | None, store: ProfileStore) -> str:
    """Where a device's profile comes from: "user" (a file in the user profile dir), "shipped"
    (one shipped with the app), "generic" (no file matched: derived from the device's
    capabilities), "file" (a --profile file outside both dirs); "" for no profile.

    The one place that decides it, so the devices panel, the wizard and the CLI agree."""
    if profile is None:
        return ""
    source = profile.source
    if source is None:
        return "generic"
    for entry in store.entries():
        if entry.path == source:
            return entry.origin
    for origin, directory in (("user", store.user_dir), ("shipped", store.shipped_dir)):
        try:
            if Path(source).resolve().is_relative_to(Path(directory).resolve()):
                return origin
        except OSError:
            continue
    return "file"


@dataclass(frozen=True, slots=True)
class CoreSnapshot:
    t_ns: int
    frame: ControlFrame | None
    axes: dict[str, dict[int, AxisValue]]
    devices: tuple[DeviceStatus, ...]
    safety_state: SafetyState
    safety_reason: str
    vehicle: VehicleState
    link: LinkStats | None
    log: LogStatus | None
    motion: Any | None
    dead_zones: dict[str, float]
    link_url: str
    # The safety authority's view in words (app.core.control.safety.ControlStatus).
    control: ControlStatus = field(default_factory=ControlStatus)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


class _SafetyActions:
    """What the arbiter may make happen; forwards to the link and the motion output."""

    def __init__(self, core: CockpitCore) -> None:
        self._core = core

    def stop_sending(self) -> None:
        if self._core.link is not None:
            self._core.link.stop_sending()

    def force_disarm(self) -> None:
        if self._core.link is not None:
            self._core.link.force_disarm()

    def cancel_force_disarm(self) -> None:
        # E-stop reset: the link's own force-disarm repeats end now, not seconds later.
        cancel = getattr(self._core.link, "cancel_force_disarm", None)
        if cancel is not None:
            cancel("e-stop reset")

    def arm(self) -> None:
        # The only call of link.arm() in the application: the authority decides when.
        if self._core.link is not None:
            self._core.link.arm()

    def disarm(self) -> None:
        if self._core.link is not None:
            self._core.link.disarm()

    def set_mode(self, name: str) -> None:
        if self._core.link is not None:
            try:
                self._core.link.set_mode(name)
            except ValueError as exc:
                log.error("mode change to %s impossible: %s", name, exc)
                self._core._emit("command_result", str(exc))
                self._core.safety.mode_answered(False, str(exc))

    def park_motion(self) -> None:
        self._core.park("estop", estop=True)

    def send_frame(self, frame: ControlFrame) -> None:
        """Land failsafe: centred sticks go out now; the link's keepalive repeats them. Also
        the first frame after an engage made by a timer (the stick held still)."""
        self._core._submit(frame)


class CockpitCore:
    def __init__(self, config: CoreConfig, *, clock: Callable[[], int] = time.monotonic_ns):
        self.config = config
        self._clock = clock
        self.profiles = ProfileStore(xdg.shipped_profiles_dir(), xdg.user_profiles_dir())
        self.pipeline = Pipeline(clock=clock)
        self.link: MavlinkLink | None = None
        self.sim_vehicle: Any | None = None
        self.motion: Any | None = None
        self.session_log: SessionLog | None = None
        self.safety = SafetyArbiter(
            SafetyConfig(
                failsafe_action=config.failsafe_action,
                auto_engage=config.auto_engage,
                auto_arm=config.auto_arm,
                # The looping demo pilot against the built-in vehicle may re-arm for its next
                # circuit; nothing else ever re-arms by itself (docs/safety.md).
                demo_loop=config.auto_arm and config.mavlink is None and config.sources == ["demo"],
                arm_timeout_s=config.arm_timeout_s,
            ),
            _SafetyActions(self),
            clock=clock,
            on_transition=self._on_transition,
            on_notice=lambda text: self._emit("notice", text),
            on_event=self._emit,
        )
        self.loop = InputLoop(
            self._on_batch, self._on_device_event, stale_after_s=config.stale_after_s
        )
        self.link_url = config.mavlink or ""
        self._forced: list[Profile] = []
        # Profile problems already said (each names device, profile and field): a replug says
        # them again at debug level only (a loose cable must not repeat them ten times).
        self._said_problems: set[str] = set()
        self._devices: dict[str, DeviceStatus] = {}
        self._listeners: list[Callable[[str, Any], None]] = []
        # The vehicle's story (link lost / regained, vehicle changed, arm, failsafe, e-stop...)
        # as event rows in the session log, by event kind (app/core/logs/story.py).
        self.add_listener(SessionEvents(lambda: self.session_log))
        self._batch_listeners: list[Callable[[InputBatch], None]] = []
        self._latest_frame: ControlFrame | None = None
        self._gimbal = GimbalRates()
        self._gimbal_angles: GimbalAngles | None = None  # a profile's "gimbal_mode": "angle"
        self._gimbal_aux: dict[str, float] | None = None  # the last frame out's aux (issue 22)
        self._round_frame: ControlFrame | None = None  # newest frame of this loop round
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._started = False
        self._input_alive = False
        self._last_quiet_row_ns = 0
        self._decided_this_round = False
        self.startup_notes: list[str] = []
        self.estops = 0
        self.failsafes = 0

    # ------------------------------------------------------------------ start / stop
    def start(self) -> None:
        """Open vehicle link (and the built-in vehicle), profiles and sources. Raises CoreError."""
        cfg = self.config
        for path in cfg.profile_paths:
            try:
                self._forced.append(load_profile(Path(path)))
            except ProfileError as exc:
                raise CoreError(f"--profile {path}: {exc}") from exc
        if cfg.mavlink is None:
            self._start_sim_vehicle()
        self._start_link()
        opened: list[str] = []
        try:
            for spec in cfg.sources:
                try:
                    sources = open_sources(
                        spec, input_dir=cfg.input_dir, grab=cfg.grab, vehicle=self._vehicle_now
                    )
                except OSError as exc:
                    if spec != "evdev" or exc.errno != errno.ENODEV:
                        raise
                    # No device yet: hotplug picks them up when they are plugged in.
                    self.startup_notes.append(str(exc.strerror or exc))
                    log.warning("%s", exc.strerror or exc)
                    sources = []
                for source in sources:
                    self.add_source(source)
                    opened.append(source.info.path)
        except (OSError, ValueError) as exc:
            self.stop()
            raise CoreError(f"--source {spec}: {exc}") from exc
        if any(spec.split(":", 1)[0] == "evdev" for spec in cfg.sources):
            self.loop.hotplug = make_hotplug(
                hotplug_opener(grab=cfg.grab), input_dir=cfg.input_dir, known=opened
            )
        if cfg.motion_out:
            self._start_motion()
        if cfg.log_dir is not None:
            self.start_log(cfg.log_dir)
        self._started = True

    def _vehicle_now(self) -> VehicleState | None:
        """The vehicle as the current link last saw it (for the demo pilot; never blocks)."""
        link = self.link
        return link.vehicle() if link is not None else None

    def _start_sim_vehicle(self) -> None:
        from app.core.sim.vehicle import SimVehicle

        url = self.config.sim_vehicle_url or f"udpin:127.0.0.1:{free_udp_port()}"
        try:
            self.sim_vehicle = SimVehicle(url)
            self.sim_vehicle.start()
        except OSError as exc:
            raise CoreError(f"built-in simulated vehicle cannot listen on {url}: {exc}") from exc
        self.link_url = url.replace("udpin:", "udpout:", 1)

    def _start_link(self) -> None:
        cfg = self.config
        policy = SendPolicy(
            mode=cfg.send_mode,
            rate_cap_hz=cfg.rate_cap_hz,
            keepalive_hz=cfg.keepalive_hz,
            fixed_hz=cfg.fixed_hz,
        )
        try:
            key = read_signing_key(cfg.signing_key_file) if cfg.signing_key_file else None
            self.link = MavlinkLink(
                self.link_url,
                signing_key=key,
                initial_mode=cfg.mode,
                target_system=cfg.target_system,
                system_id=cfg.system_id,
                component_id=cfg.component_id,
                protocol=cfg.protocol,
                policy=policy,
                rc_map=cfg.rc_map,
                on_result=self._on_result,
            )
            self.link.add_listener(self._on_link_event)
            self._apply_rc_channels()
            self.link.start()
        except (OSError, ValueError) as exc:
            raise CoreError(f"MAVLink connection {self.link_url}: {exc}") from exc

    def _start_motion(self) -> None:
        from app.core.motion.config import MotionConfig
        from app.core.motion.output import MotionOutput
        from app.core.motion.sinks import open_sink

        cfg = self.config
        try:
            motion_cfg = (
                MotionConfig.load(cfg.motion_config)
                if cfg.motion_config
                else MotionConfig.default()
            )
            sink = open_sink(cfg.motion_out or "")
        except (OSError, ValueError) as exc:
            raise CoreError(f"motion output {cfg.motion_out}: {exc}") from exc
        self.motion = MotionOutput(motion_cfg, sink)
        assert self.link is not None
        self.motion.start(self.link.vehicle)

    def stop(self) -> None:
        """Disengage cleanly: centred sticks (throttle held), then stop sending; close all."""
        self._stop.set()
        self.loop.wake()
        if self.link is not None and self.safety.state is SafetyState.ENGAGED:
            frame = self._latest_frame
            if frame is not None:
                centred = replace(frame, roll=0.0, pitch=0.0, yaw=0.0, actions=())
                self.link.submit(centred)
                time.sleep(0.05)
        self.safety.disengage("shutdown")
        if self.motion is not None:
            self.motion.stop()
        if self.link is not None:
            self.link.stop_sending()
            self.link.close()
        self.loop.close()
        self.stop_log()
        if self.sim_vehicle is not None:
            self.sim_vehicle.stop()

    # ------------------------------------------------------------------ sources
    def add_source(self, source: Any) -> None:
        """Start reading a source; it is attached to the pipeline when the loop reports it."""
        self.loop.add_source(source)

    def _attach(self, device_id: str, info: DeviceInfo) -> None:
        profile = self._profile_for(info)
        for problem in self.pipeline.attach(device_id, info, profile):
            self._say_once(problem)  # each names the device, its USB id, the profile, the field
        self.safety.set_dead_zones(self.pipeline.dead_zones())
        centred = [code for role, code in profile.role_axes().items() if role in CENTRED_ROLES]
        self.loop.set_centred_axes(device_id, centred)
        self._apply_rc_channels()

    def apply_profile(self, device_id: str, profile: Profile) -> None:
        """A mapping change from the window (the Mapping tab), applied the way a tuning change
        is (`Pipeline.update_profile`, from the caller's thread): the device runs with `profile`
        from its next event; the neutral check's dead zones, the stale check's centred axes and
        the RC channels of extra roles follow it, as at attach. The window refuses it while the
        vehicle is armed (app.core.processing.live_edit)."""
        self.pipeline.update_profile(device_id, profile)
        self.safety.set_dead_zones(self.pipeline.dead_zones())
        centred = [code for role, code in profile.role_axes().items() if role in CENTRED_ROLES]
        self.loop.set_centred_axes(device_id, centred)
        self._apply_rc_channels()
        with self._lock:
            old = self._devices.get(device_id)
            if old is not None:
                self._devices[device_id] = replace(old, profile_name=profile.name)

    def _apply_rc_channels(self) -> None:
        """The profiles' RC channels for aux / gimbal roles into the link's map (issue 22)."""
        link = self.link
        extra = self.pipeline.rc_channels()
        if link is None or not extra:
            return  # no extra channels: the map's own (an unused extra channel is released)
        try:
            link.rc_map = link.rc_map.with_extra(extra)
        except ValueError as exc:
            self._say_once(f"profile rc_channels {extra} not used: {exc}")

    def _say_once(self, problem: str) -> None:
        if problem in self._said_problems:
            log.debug("%s (said before)", problem)
            return
        self._said_problems.add(problem)
        log.warning("%s", problem)

    def _profile_for(self, info: DeviceInfo) -> Profile:
        for profile in self._forced:
            if profile.matches(info):
                return profile
        return self.profiles.match(info)

    def _set_device(self, device_id: str, info: DeviceInfo | None, state: str) -> None:
        with self._lock:
            old = self._devices.get(device_id)
            info = info or (old.info if old else None)
            if info is None:
                return
            profile = self.pipeline.profile(device_id)
            self._devices[device_id] = DeviceStatus(
                device_id,
                info,
                profile.name if profile else "",
                state,
                (),
                profile_origin(profile, self.profiles),
            )

    @property
    def running(self) -> bool:
        """True while the core is started, not stopped, and its input loop is running."""
        return self._started and not self._stop.is_set() and self._input_alive

    def run_input(self, stop_event: threading.Event) -> None:
        """Body of the input thread: the select loop until `stop_event` (or stop()) is set."""
        self._input_alive = True
        try:
            while not (stop_event.is_set() or self._stop.is_set()):
                self.input_round(FILTER_TICK_S if self.pipeline.settling else AUTHORITY_TICK_S)
        finally:
            self._input_alive = False

    def input_round(self, timeout_s: float = 0.0) -> None:
        """One round of the input thread: read, decide, send, then the authority's timers."""
        self._decided_this_round = False
        self.loop.run_once(timeout_s)
        self._flush_round()
        now = self._clock()
        frame = self.pipeline.tick(now)
        if frame is not None:
            self._dispatch(frame)
        link = self.link
        self.safety.tick(now, link.vehicle() if link is not None else None)
        if self.safety.state is not SafetyState.ENGAGED:
            self._gimbal_aux = None
        self._send_gimbal(now)
        if not self._decided_this_round:
            self._log_quiet_row(now)

    def _log_quiet_row(self, now: int) -> None:
        """FAILSAFE / ESTOP with no device events (the lost stick is silent): log what goes
        out and the vehicle anyway, so the session log keeps the landing or the fall."""
        log_ = self.session_log
        link = self.link
        state = self.safety.state
        if log_ is None or link is None or state not in (SafetyState.FAILSAFE, SafetyState.ESTOP):
            return
        if now - self._last_quiet_row_ns < QUIET_LOG_PERIOD_NS:
            return
        self._last_quiet_row_ns = now
        base = self._latest_frame or ControlFrame(0.0, 0.0, 0.0, 0.0, 0, 0, 0)
        shown = self.safety.output_view(base)
        assert shown is not None
        frame = replace(shown, t_event_ns=0, t_frame_ns=now, actions=(), from_input=False)
        result = None
        if state is SafetyState.FAILSAFE and self.safety.config.failsafe_action == "land":
            # The link's keepalive repeats the centred land frame: that is what goes out.
            payload = manual_control_payload(frame) if link.protocol == "manual-control" else {}
            result = FrameResult(frame, "keepalive", protocol=link.protocol, payload=payload)
        log_.write_frame(frame, result, state.value, link.vehicle())

    def wake(self) -> None:
        self.loop.wake()

    # ------------------------------------------------------------------ control path
    def _on_batch(self, batch: InputBatch) -> None:
        frame = self.pipeline.process(batch)
        for listener in self._batch_listeners:
            listener(batch)
        if frame is None:
            return
        # Batches read in the same loop round (stick, throttle and pedals reporting together)
        # coalesce: every frame is decided (its button actions act at once), but only the
        # round's newest goes to the link, so the others' changes do not wait for the rate cap.
        earlier = self._round_frame
        self._round_frame = frame
        self._latest_frame = frame
        if earlier is not None:
            self._decide(earlier, send=False)

    def _flush_round(self) -> None:
        frame = self._round_frame
        if frame is not None:
            self._round_frame = None
            self._decide(frame, send=True)

    def _dispatch(self, frame: ControlFrame) -> None:
        self._latest_frame = frame
        self._decide(frame, send=True)

    def _decide(self, frame: ControlFrame, *, send: bool) -> None:
        self._decided_this_round = True
        if frame.actions:
            self._handle_actions(frame.actions)
        link = self.link
        assert link is not None
        # The vehicle first: a vehicle change ends the engagement before this frame can go out.
        out = self.safety.filter(frame, self._submit if send else None, link.vehicle())
        self._gimbal_aux = out.aux if out is not None else None
        self._send_gimbal(frame.t_frame_ns or self._clock())
        log_ = self.session_log
        if log_ is None:
            return
        if out is None:
            log_.write_frame(frame, None, self.safety.state.value, link.vehicle())
        elif not send:  # a newer frame of the same round carries its values to the wire
            result = FrameResult(out, "superseded", protocol=link.protocol)
            log_.write_frame(frame, result, self.safety.state.value, link.vehicle())

    def _submit(self, frame: ControlFrame) -> None:
        """To the link, for the vehicle the operator engaged with only (the link drops a frame
        meant for an earlier vehicle epoch)."""
        link = self.link
        if link is not None:
            link.submit(frame, epoch=self.safety.engaged_epoch)

    def _on_result(self, result: FrameResult) -> None:
        log_ = self.session_log
        if log_ is not None and self.link is not None:
            # Log the pipeline's values (what replay reproduces); the payload says what was sent.
            latest = self._latest_frame
            frame = result.frame
            if latest is not None and latest.seq == frame.seq:
                frame = latest
            log_.write_frame(frame, result, self.safety.state.value, self.link.vehicle())

    def _handle_actions(self, actions: tuple[str, ...]) -> None:
        # estop / engage / disengage / estop_reset are the arbiter's (it reads frame.actions).
        for action in actions:
            name, _, arg = action.partition(":")
            if name == "arm":
                self.arm()
            elif name == "disarm":
                self.disarm()
            elif name == "mode" and arg:
                self.set_mode(arg)
            elif name == "land":
                self.land()
            elif name == "hold":
                self.hold()
            elif name == "rtl":
                self.set_mode("RTL")
            elif name in ("camera_trigger", "servo", "gimbal_center"):
                if "estop" not in actions:  # pressed with the e-stop: the e-stop wins
                    self.payload_command(name, arg)
            elif name == "log_start":
                self._off_input_thread(self.start_log, self.config.log_dir)
            elif name == "log_stop":
                self._off_input_thread(self.stop_log)
            elif name == "park":
                self.park("button")

    # --- issue 22: camera, servo, gimbal ---
    def payload_command(self, name: str, arg: str = "") -> ControlResult:
        """A camera shot ("camera_trigger"), a servo ("servo", arg "CHANNEL:PWM") or the gimbal
        to centre ("gimbal_center"): a request to the authority, refused during an e-stop."""
        link = self.link
        if link is None:
            return ControlResult("refused", "no vehicle link")
        self._observe_vehicle()
        if name == "camera_trigger":
            verb, command, params = camera_command(link.vehicle().autopilot)
        elif name == "servo":
            channel, _, pwm = arg.partition(":")
            verb, command, params = servo_command(int(channel), int(pwm))
        else:
            verb, command, params = gimbal_center_command()
        return self.safety.request_command(
            verb, lambda: link.vehicle_command(name, verb, command, params)
        )

    def _send_gimbal(self, now: int) -> None:
        """Gimbal rates (Gimbal Protocol v2) from the frame the authority let out; a zero rate
        once when nothing goes out any more. Roles mapped to RC channels go there instead."""
        link = self.link
        if link is None:
            return
        aux = self._gimbal_aux
        if aux is not None and link.protocol == "rc-override":
            aux = {r: v for r, v in aux.items() if r not in link.rc_map.channels}
        profile = self.pipeline.gimbal_profile()
        if profile is not None and profile.gimbal_mode == "angle":
            pitch_range = profile.gimbal_pitch_deg or GIMBAL_PITCH_DEG
            yaw_range = profile.gimbal_yaw_deg or GIMBAL_YAW_DEG
            angles_out = self._gimbal_angles
            if angles_out is None or (angles_out.pitch_range, angles_out.yaw_range) != (
                pitch_range, yaw_range
            ):
                angles_out = self._gimbal_angles = GimbalAngles(pitch_range, yaw_range)
            angle_aux, aux = aux, None  # a rate still running (another profile) stops, once
        else:
            angles_out, angle_aux = None, None
            if profile is not None and profile.gimbal_rate_dps is not None:
                self._gimbal.max_rate_dps = profile.gimbal_rate_dps
        rates = self._gimbal.update(aux, now)
        if rates is not None:
            pitch_rate, yaw_rate = rates
            link.send_message(
                lambda mav, s, c: encode_pitchyaw_rates(mav, s, c, pitch_rate, yaw_rate)
            )
        if angles_out is not None:
            angles = angles_out.update(angle_aux, now)
            if angles is not None:
                pitch, yaw = angles
                link.send_message(lambda mav, s, c: encode_pitchyaw_angles(mav, s, c, pitch, yaw))

    # --- end issue 22 ---

    @staticmethod
    def _off_input_thread(func: Callable[..., Any], *args: Any) -> None:
        """Disk work a button asked for (open / close a log) runs on its own short thread: the
        input thread never waits for the disk."""
        threading.Thread(target=func, args=args, name=func.__name__, daemon=True).start()

    # ------------------------------------------------------------------ events
    def _on_device_event(self, event: Any) -> None:
        kind = event.kind
        device_id = event.device_id
        if kind in ("added", "reattached") and event.info is not None:
            self._attach(device_id, event.info)
        if kind == "added":
            self._set_device(device_id, event.info, "connected")
        elif kind == "lost":
            self._set_device(device_id, None, "lost")
            self.safety.device_lost(device_id)
        elif kind == "stale":
            self._set_device(device_id, None, "stale")
            self.safety.device_stale(device_id)
        elif kind in ("fresh", "reattached"):
            self._set_device(device_id, event.info, "connected")
            self.safety.device_fresh(device_id)
        self._emit("device", event)

    def _on_transition(self, old: SafetyState, new: SafetyState, reason: str) -> None:
        if new is SafetyState.ESTOP:
            self.estops += 1
        elif new is SafetyState.FAILSAFE:
            self.failsafes += 1
            self.park("failsafe")
        elif (
            new is SafetyState.ENGAGED
            and self.motion is not None
            and self.motion.snapshot().reason in ("estop", "failsafe")
        ):
            # Parked by an e-stop or failsafe: a new engage (neutral check passed) resumes it.
            # A park the operator asked for stays until the operator resumes.
            self.motion.resume()
        log_ = self.session_log
        if log_ is not None:
            log_.note_event("transition", f"{old.value}->{new.value}: {reason}")
        self._emit("transition", (old, new, reason))

    def _on_link_event(self, kind: str, detail: Any) -> None:
        # Every vehicle fact wakes the input thread, whose authority then sees it at once (it
        # does not wait for its next tick, and a short armed spell is not missed).
        self.loop.wake()
        if kind == "heartbeat":
            return
        # Link loss needs no action here: the motion output parks by itself when telemetry goes
        # stale and eases back in when it returns; the authority sees it in its next tick.
        # Answers the authority waits on go to it (it decides what they mean).
        if kind == "command_result" and isinstance(detail, tuple):
            name, result = detail
            text = str(getattr(result, "text", result))
            if name == "force_disarm":
                # The authority repeats force-disarm at 10 Hz and reports its confirmation from
                # the heartbeat (snapshot().control.estop_detail): one line per repeat says
                # nothing.
                if "replaced by a newer" in text:
                    return
            elif name == "arm":
                self.safety.arm_answered(getattr(result, "result", None), text)
            elif name == "set_mode":
                self.safety.mode_answered(bool(getattr(result, "ok", False)), text)
        elif kind == "mode_request" and isinstance(detail, tuple):
            self.safety.mode_requested(str(detail[1]))
        elif kind == "command_refused" and isinstance(detail, tuple):
            text = str(getattr(detail[1], "text", detail[1]))
            if detail[0] == "force_disarm":
                self.safety.force_disarm_refused(text)
            self._emit("notice", text)
            return
        self._emit(kind, detail)

    def _emit(self, kind: str, payload: Any) -> None:
        for listener in list(self._listeners):
            try:
                listener(kind, payload)
            except Exception:  # a listener's bug must not break the control core
                log.exception("listener %r failed on %s", listener, kind)

    def add_listener(self, callback: Callable[[str, Any], None]) -> None:
        self._listeners.append(callback)

    def add_batch_listener(self, callback: Callable[[InputBatch], None]) -> None:
        self._batch_listeners = [*self._batch_listeners, callback]

    def remove_batch_listener(self, callback: Callable[[InputBatch], None]) -> None:
        self._batch_listeners = [cb for cb in self._batch_listeners if cb is not callback]

    # ------------------------------------------------------------------ operator commands
    # Every engage, arm, disarm, e-stop and calibration hold goes through the authority
    # (self.safety); nothing here calls link.arm() or engages by itself.
    def _observe_vehicle(self) -> None:
        if self.link is not None:
            self.safety.observe_vehicle(self.link.vehicle())

    def engage(self) -> ControlResult:
        self._observe_vehicle()
        return self.safety.request_engage()

    def disengage(self) -> ControlResult:
        return self.safety.disengage("operator")

    def estop(self, source: str = "operator") -> ControlResult:
        return self.safety.estop(source)

    def reset_estop(self) -> ControlResult:
        self._observe_vehicle()
        if self.safety.reset_estop():
            return ControlResult("done", "e-stop reset: engage again when ready (nothing re-arms)")
        return ControlResult("refused", "no e-stop latched")

    def arm(self) -> ControlResult:
        self._observe_vehicle()
        return self.safety.request_arm()

    def disarm(self) -> ControlResult:
        return self.safety.request_disarm()

    def hold_for_calibration(self, who: str = "calibration") -> ControlResult:
        self._observe_vehicle()
        return self.safety.hold_for_calibration(who)

    def release_calibration(self, who: str = "calibration") -> ControlResult:
        return self.safety.release_calibration(who)

    def set_mode(self, name: str) -> ControlResult:
        """Ask the vehicle for a flight mode, through the authority. A name the autopilot does
        not have is refused with the list of its modes (also emitted as a "command_result")."""
        link = self.link
        if link is None:
            return ControlResult("refused", "no vehicle link")
        self._observe_vehicle()
        try:
            resolved = link.resolve_mode(name)
        except ValueError as exc:
            self._emit("command_result", str(exc))
            return ControlResult("refused", str(exc))
        return self.safety.request_mode(resolved)

    def land(self) -> ControlResult:
        """The autopilot's own land mode (PX4 AUTO.LAND, ArduPilot LAND): a stop that is not a
        fall. Through the authority; refused with the reason."""
        return self.set_mode("land")

    def hold(self) -> ControlResult:
        """The autopilot's own hold mode (PX4 AUTO.LOITER, ArduPilot BRAKE, else LOITER)."""
        return self.set_mode("hold")

    def select_vehicle(self, system_id: int | None) -> ControlResult:
        """Fly this system id (None: the first autopilot heard): the GUI's vehicle choice.
        Refused unless disengaged; the change ends nothing else (a new engage is needed)."""
        link = self.link
        if link is None:
            return ControlResult("refused", "no vehicle link")
        state = self.safety.state
        if state is not SafetyState.DISENGAGED:
            return ControlResult(
                "refused", f"{state.value}: disengage (or reset the e-stop) before choosing"
            )
        try:
            text = link.select_vehicle(system_id)
        except ValueError as exc:
            return ControlResult("refused", str(exc))
        self.config.target_system = system_id
        self._observe_vehicle()
        return ControlResult("done", text)

    def park(self, reason: str = "operator", *, estop: bool = False) -> None:
        if self.motion is not None:
            self.motion.park(reason, estop=estop)

    def resume_motion(self) -> None:
        if self.motion is not None:
            self.motion.resume()

    def set_motion_preset(self, name: str) -> None:
        """gentle / moderate / aggressive; ValueError names the valid ones."""
        if self.motion is not None:
            self.motion.set_preset(name)

    def start_log(self, directory: Path | None = None) -> Path | None:
        if self.session_log is not None and self.session_log.status().active:
            return self.session_log.status().path
        # A disk error while logging (ENOSPC) becomes a "log_error" event: the bridge prints it
        # on its status output, the GUI shows it.
        session_log = SessionLog(
            Path(directory) if directory else None,
            on_error=lambda message: self._emit("log_error", message),
        )
        try:
            path = session_log.open(self.session_metadata())
        except OSError as exc:
            # The log's own message already says "session log not started: ..."; said once.
            self._emit("log_error", str(exc))
            log.info("%s", exc)
            return None
        self.session_log = session_log
        return path

    def stop_log(self) -> None:
        session_log = self.session_log
        if session_log is None:
            return
        stats = self.link.stats() if self.link is not None else None
        summary = {"estops": self.estops, "failsafes": self.failsafes}
        if stats is not None:
            summary.update(
                frames_sent=stats.frames_sent,
                keepalives_sent=stats.keepalives_sent,
                bad_datagrams=stats.bad_datagrams,
            )
        session_log.close(summary)

    def session_metadata(self) -> dict[str, Any]:
        devices = []
        profiles = {}
        for device_id, status in self._devices.items():
            devices.append(device_to_dict(device_id, status.info))
            profile = self.pipeline.profile(device_id)
            if profile is not None:
                profiles[device_id] = profile_to_dict(profile)
        cfg = self.config
        return {
            "app_version": __version__,
            "devices": devices,
            "profiles": profiles,
            "role_sources": {
                role: {"device_id": dev, "code": code}
                for role, (dev, code) in self.pipeline.role_sources().items()
            },
            "connection": self.link_url,
            "builtin_vehicle": cfg.mavlink is None,
            "protocol": cfg.protocol,
            "send_policy": {
                "mode": cfg.send_mode,
                # What the link applies (an automatic cap is resolved from the link's kind).
                "rate_cap_hz": self.link.policy.rate_cap_hz if self.link else cfg.rate_cap_hz,
                "keepalive_hz": self.link.policy.keepalive_hz if self.link else cfg.keepalive_hz,
                "fixed_hz": self.link.policy.fixed_hz if self.link else cfg.fixed_hz,
            },
        }

    # ------------------------------------------------------------------ state for front ends
    def snapshot(self) -> CoreSnapshot:
        axes: dict[str, dict[int, AxisValue]] = {}
        for device_id, per_axis in self.pipeline.axis_snapshot().items():
            axes[device_id] = {
                code: AxisValue(v.role, v.raw, v.normalised, v.final)
                for code, v in per_axis.items()
            }
        # Roles now: who owns what changes as devices come and go (pedals take yaw).
        owners: dict[str, list[str]] = {}
        for role, (dev, _code) in self.pipeline.role_sources().items():
            owners.setdefault(dev, []).append(role)
        held = self.pipeline.buttons_down()
        with self._lock:
            devices = tuple(
                replace(
                    d,
                    roles=tuple(owners.get(d.device_id, ())),
                    buttons_down=held.get(d.device_id, frozenset()),
                )
                for d in self._devices.values()
            )
        link = self.link
        if link is not None:
            self.safety.observe_vehicle(link.vehicle())
        control = self.safety.status()
        # What is sent is what is shown: a lost device's last values are not shown as live,
        # and in a failsafe the frame is the centred one that goes out.
        lost = {d.device_id for d in devices if d.state == "lost"}
        for device_id in lost:
            axes.pop(device_id, None)
        return CoreSnapshot(
            t_ns=self._clock(),
            frame=self.safety.output_view(self._latest_frame),
            axes=axes,
            devices=devices,
            safety_state=control.state,
            safety_reason=control.reason,
            vehicle=link.vehicle() if link is not None else VehicleState(),
            link=link.stats() if link is not None else None,
            log=self.session_log.status() if self.session_log is not None else None,
            motion=self.motion.snapshot() if self.motion is not None else None,
            dead_zones=self.pipeline.dead_zones(),
            link_url=self.link_url,
            control=control,
        )
