"""Data that crosses layer boundaries: events, device descriptions, control frames.

Plain, immutable where possible, cheap to build on the control path. No Qt, no I/O here.
Conventions (DESIGN.md "Contracts"): roll, pitch, yaw in [-1, 1]; throttle in [0, 1];
positive roll = stick right, positive pitch = stick pushed forward (nose down), positive yaw =
right pedal / twist clockwise. Every timestamp is `time.monotonic_ns()` unless named `kernel`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

# Linux input event types and codes we need everywhere (values from linux/input-event-codes.h).
EV_SYN = 0x00
EV_KEY = 0x01
EV_ABS = 0x03
EV_MSC = 0x04
SYN_REPORT = 0
SYN_DROPPED = 3

# The functions an axis can have (profile "role"). The order is the order of log columns.
ROLES: tuple[str, ...] = (
    "roll",
    "pitch",
    "yaw",
    "throttle",
    "toe_brake_left",
    "toe_brake_right",
)
ROLE_UNUSED = "unused"
CENTRED_ROLES = frozenset({"roll", "pitch", "yaw"})
# Roles beyond the four sticks (issue 22): they read -1..1 like a centred axis but never enter the
# neutral check nor the log's role columns (ROLES keeps its order). They travel in
# ControlFrame.aux, keyed by role, only while something gives them.
AUX_ROLES: tuple[str, ...] = ("aux1", "aux2", "aux3", "aux4", "aux5", "aux6")
GIMBAL_ROLES: tuple[str, ...] = ("gimbal_pitch", "gimbal_yaw")
EXTRA_ROLES: tuple[str, ...] = AUX_ROLES + GIMBAL_ROLES
AXIS_ROLES: tuple[str, ...] = ROLES + EXTRA_ROLES
ONE_SIDED_ROLES = frozenset({"throttle", "toe_brake_left", "toe_brake_right"})

# Actions a button can be mapped to in a profile.
ACTIONS: tuple[str, ...] = (
    "estop",
    "estop_reset",
    "arm",
    "disarm",
    "engage",
    "disengage",
    "log_start",
    "log_stop",
    "mode",  # needs an argument: the flight mode name
    "park",
    "land",  # the autopilot's own land mode (PX4 AUTO.LAND, ArduPilot LAND)
    "hold",  # the autopilot's own hold mode (PX4 AUTO.LOITER, ArduPilot BRAKE / LOITER)
    "rtl",  # return to launch (PX4 AUTO.RTL, ArduPilot RTL)
    "gimbal_center",  # gimbal back to level, straight ahead
    "camera_trigger",  # one picture (MAV_CMD_IMAGE_START_CAPTURE / DO_DIGICAM_CONTROL)
    "servo",  # needs channel and pwm: MAV_CMD_DO_SET_SERVO
    "aux_toggle",  # needs aux and values: steps an aux role through 2-3 values (the pipeline's)
)
# Actions the profile may fire on hold / repeat; the rest fire on press or release only.
REPEATABLE_ACTIONS = frozenset({"aux_toggle", "servo", "camera_trigger", "gimbal_center"})


class DeviceKind(StrEnum):
    STICK = "stick"
    THROTTLE = "throttle"
    PEDALS = "pedals"
    GAMEPAD = "gamepad"
    OTHER = "other"


@dataclass(frozen=True, slots=True)
class AxisInfo:
    """One absolute axis as the kernel describes it (struct input_absinfo + its code)."""

    code: int
    name: str  # "ABS_X", or "0x29" for codes python-evdev has no name for
    min: int
    max: int
    fuzz: int = 0
    flat: int = 0
    resolution: int = 0
    value: int = 0  # value when the description was read


@dataclass(frozen=True, slots=True)
class DeviceIdentity:
    """What identifies a device across unplug / replug and across PCs."""

    name: str
    vendor: int
    product: int
    bustype: int = 0x03
    version: int = 0
    phys: str = ""
    uniq: str = ""

    @property
    def usb_id(self) -> str:
        """'044f:b679', the form profiles match on."""
        return f"{self.vendor:04x}:{self.product:04x}"

    @property
    def replug_key(self) -> tuple[int, int, str]:
        """vendor:product plus uniq (serial) or, lacking one, phys: same device after replug."""
        return (self.vendor, self.product, self.uniq or self.phys)


@dataclass(frozen=True, slots=True)
class DeviceInfo:
    """A discovered (or recorded, or demo) input device."""

    path: str  # "/dev/input/event3", "evemu:FILE", "demo:stick"
    identity: DeviceIdentity
    axes: dict[int, AxisInfo] = field(default_factory=dict)
    buttons: tuple[int, ...] = ()
    kind: DeviceKind = DeviceKind.OTHER

    def axis(self, code: int) -> AxisInfo | None:
        return self.axes.get(code)


DEVICE_EVENT_KINDS = frozenset({"added", "lost", "stale", "fresh", "reattached"})


@dataclass(frozen=True, slots=True)
class DeviceEvent:
    """A change in a device's presence or liveness, reported by the input loop.

    `kind`: "added", "lost" (unplugged, read error, recording ended), "stale" (stopped reporting
    while held off-centre), "fresh" (reports again after stale), "reattached" (a lost device is
    back under its old `device_id`; it resumes control only through the neutral check).
    `source` is the new source object for "added" / "reattached" (None otherwise)."""

    kind: str
    device_id: str
    info: DeviceInfo | None
    t_ns: int
    reason: str = ""
    source: object | None = None


@dataclass(slots=True)
class InputEvent:
    """One input event. `t_read_ns` is monotonic_ns at read; `t_kernel_ns` the kernel's stamp
    (CLOCK_REALTIME by default for evdev: only differences between kernel stamps mean much)."""

    type: int
    code: int
    value: int
    t_read_ns: int
    t_kernel_ns: int = 0


@dataclass(slots=True)
class InputBatch:
    """Events of one device between two SYN_REPORTs (the SYN_REPORT itself is not included).

    `resync` carries the full axis/button state after a SYN_DROPPED recovery: the pipeline must
    take it as the device's current state (it replaces, rather than adds to, `events`)."""

    device_id: str
    events: list[InputEvent]
    t_read_ns: int  # newest read time in the batch
    resync: dict[int, int] | None = None  # code -> value (EV_ABS) after SYN_DROPPED
    resync_keys: dict[int, int] | None = None  # code -> 0/1 (EV_KEY) after SYN_DROPPED


@dataclass(frozen=True, slots=True)
class ControlFrame:
    """One processed control command: what the mixer produced for one input batch.

    `t_event_ns` is the read time of the newest event behind this frame (latency origin).
    `raw`, `normalised` give per-role values for logs and the GUI (missing role = no source).
    `actions` are button actions whose button went down in this batch (edge, not level)."""

    roll: float
    pitch: float
    yaw: float
    throttle: float
    buttons: int
    t_event_ns: int
    seq: int
    t_frame_ns: int = 0
    toe_brake_left: float = 0.0
    toe_brake_right: float = 0.0
    raw: dict[str, int] = field(default_factory=dict)
    normalised: dict[str, float] = field(default_factory=dict)
    actions: tuple[str, ...] = ()
    # Extra roles (EXTRA_ROLES) that have a source now: role -> value in [-1, 1]. Absent = no
    # source (MANUAL_CONTROL leaves that extension field off, RC override releases the channel).
    aux: dict[str, float] = field(default_factory=dict)
    # False for frames the idle tick makes (a filter settling on a held stick, a spike hold
    # released): no input event behind them, so they carry no event→datagram latency.
    from_input: bool = True

    def centred(self, seq: int | None = None, t_frame_ns: int | None = None) -> ControlFrame:
        """Same frame with sticks centred and throttle at zero (failsafe / disengage)."""
        return ControlFrame(
            roll=0.0,
            pitch=0.0,
            yaw=0.0,
            throttle=0.0,
            buttons=0,
            t_event_ns=self.t_event_ns,
            seq=self.seq if seq is None else seq,
            t_frame_ns=self.t_frame_ns if t_frame_ns is None else t_frame_ns,
            raw=self.raw,
            normalised=self.normalised,
        )


NEUTRAL_FRAME = ControlFrame(0.0, 0.0, 0.0, 0.0, 0, 0, 0)


class SafetyState(StrEnum):
    DISENGAGED = "DISENGAGED"
    ENGAGED = "ENGAGED"
    ESTOP = "ESTOP"
    FAILSAFE = "FAILSAFE"


@dataclass(frozen=True, slots=True)
class FrameResult:
    """What became of one submitted ControlFrame. The link reports exactly one per submit().

    `outcome`: "sent" (went on the wire, `t_sent_ns` set), "superseded" (a newer frame replaced
    it before its rate-cap deadline), "unchanged" (on-change: the same integers as the last
    datagram, so nothing new went out; the keepalive repeats it), "stopped" (sending was stopped
    before it went out).
    `payload`: MANUAL_CONTROL {"x","y","z","r","buttons"} or RC override {"ch1".."ch8"} (PWM µs)."""

    frame: ControlFrame
    outcome: str
    t_sent_ns: int = 0
    protocol: str = "manual-control"
    payload: dict[str, int] = field(default_factory=dict)

    @property
    def latency_ns(self) -> int | None:
        if self.outcome != "sent" or not self.frame.from_input:
            return None
        return self.t_sent_ns - self.frame.t_event_ns


@dataclass(frozen=True, slots=True)
class StatusText:
    t_ns: int
    severity: int  # MAV_SEVERITY, 0 emergency .. 7 debug
    text: str


# Freshness (docs/safety.md "Freshness"): a value is current while the message that carries it
# was heard within FRESH_S (streamed telemetry) or HEARTBEAT_FRESH_S (the heartbeat's fields).
FRESH_S = 1.5
HEARTBEAT_FRESH_S = 3.5
HEARTBEAT_FIELDS = frozenset(
    {"link_up", "system_id", "component_id", "autopilot", "mode", "armed", "mav_type"}
)


@dataclass(frozen=True, slots=True)
class HeardVehicle:
    """One autopilot heard on the link (flown or not): what its last heartbeat said."""

    system_id: int
    component_id: int
    autopilot: str
    mav_type: int
    armed: bool
    address: tuple[str, int] | None
    t_heard_ns: int


@dataclass(frozen=True, slots=True)
class VehicleState:
    """Thread-safe snapshot of the vehicle as telemetry last described it (immutable).

    Angles in radians, rates in rad/s, distances in metres, speeds in m/s, NED frame for
    velocities. `t_*_ns` are monotonic receive times (0 = never received); `t_heard` has the
    receive time of the message that last set each field (`heard_ns`, `age_s`, `fresh`).
    `epoch` increases on every vehicle change (another system id, the same id from a new
    address, a reboot), `change_reason` says which. `vehicles`: every autopilot heard.
    `system_id` is never 0 and a ground station's heartbeat is never the vehicle."""

    link_up: bool = False
    system_id: int = 0
    component_id: int = 0
    autopilot: str = "unknown"  # "px4", "ardupilot", "generic", "unknown"
    mode: str = ""
    armed: bool = False
    roll: float = 0.0
    pitch: float = 0.0
    yaw: float = 0.0
    rollspeed: float = 0.0
    pitchspeed: float = 0.0
    yawspeed: float = 0.0
    lat: float | None = None  # degrees
    lon: float | None = None
    alt_m: float = 0.0  # relative to home / take-off
    vx: float = 0.0  # north
    vy: float = 0.0  # east
    vz: float = 0.0  # down
    heading_deg: float = 0.0
    groundspeed: float = 0.0
    airspeed: float = 0.0
    climb: float = 0.0
    throttle_pct: float = 0.0
    battery_voltage: float | None = None
    battery_remaining: int | None = None  # percent
    accel_body: tuple[float, float, float] | None = None  # specific force m/s², if sent
    # The gimbal (GIMBAL_DEVICE_ATTITUDE_STATUS): pitch up positive, yaw right of the nose
    # positive, degrees; None = never heard (issue 22).
    gimbal_pitch_deg: float | None = None
    gimbal_yaw_deg: float | None = None
    statustext: tuple[StatusText, ...] = ()
    t_heartbeat_ns: int = 0
    t_attitude_ns: int = 0
    t_position_ns: int = 0
    t_last_message_ns: int = 0  # any message from the vehicle
    prearm_ok: bool | None = None  # SYS_STATUS health bit PREARM_CHECK; None = no SYS_STATUS
    mav_type: int = 0
    address: tuple[str, int] | None = None
    epoch: int = 0
    change_reason: str = ""
    vehicles: tuple[HeardVehicle, ...] = ()
    t_heard: dict[str, int] = field(default_factory=dict)

    def heard_ns(self, name: str) -> int:
        """Monotonic ns when the message carrying `name` was last received (0 = never)."""
        if name in HEARTBEAT_FIELDS:
            return self.t_heartbeat_ns
        return self.t_heard.get(name, 0)

    def age_s(self, name: str, now_ns: int) -> float | None:
        """Seconds since `name` was last heard; None when it never was."""
        heard = self.heard_ns(name)
        return None if heard == 0 else max(0.0, (now_ns - heard) / 1e9)

    def fresh(self, name: str, now_ns: int) -> bool:
        """Heard within its freshness window (FRESH_S; the heartbeat's fields HEARTBEAT_FRESH_S)."""
        age = self.age_s(name, now_ns)
        limit = HEARTBEAT_FRESH_S if name in HEARTBEAT_FIELDS else FRESH_S
        return age is not None and age <= limit
