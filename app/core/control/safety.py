"""Safety authority: the one place that decides whether stick commands flow, and who may engage,
arm, disarm, stop and calibrate (docs/safety.md).

States DISENGAGED → ENGAGED → (ESTOP | FAILSAFE). Engaging needs a vehicle heartbeat on the link,
no lost control device, no calibration in progress and the neutral check (roll, pitch, yaw
centred within their dead zone plus a margin, throttle at or below 5 %, held for 300 ms). An
e-stop stops stick commands, force-disarms (repeated about 10 Hz from `tick()` until the
vehicle's own heartbeat shows it disarmed, or the link is declared lost) and parks the motion
platform; it stays latched until `reset_estop()`. A lost or stale control device while engaged
triggers the configured failsafe ("land", "stop" or "disarm"); once the vehicle is seen
disarmed the failsafe is over and the status says what to do next.

Automation is one-shot: `auto_engage` engages once, `auto_arm` arms once on the first engage.
An operator's Disengage or E-stop, any disarm the operator did not ask for, or a failsafe ends
the automation for the run; nothing re-arms or re-engages until the operator asks. The only
exception is `demo_loop` (the demo pilot against the built-in vehicle), which may re-arm after
each of its own landings while it stays engaged — and says so in `auto_arm_note`.

Arming is a request the authority keeps until it can be answered (docs/safety.md "Arming"):
engaged, throttle at zero and sticks streaming for `arm_stream_s`, any mode asked for answered,
the vehicle's pre-arm checks passed where it reports them (SYS_STATUS health bit); then one arm.
A TEMPORARILY_REJECTED answer is retried at most every `arm_retry_s` until `arm_timeout_s`;
DENIED / FAILED, a disengage, a disarm or an e-stop end it.

The vehicle is the one the operator engaged with: a vehicle change (`VehicleState.epoch`: another
system id, the same id from a new address, a reboot) while engaged ends the engagement, and a
new engage with the neutral check is needed; an e-stop stays latched and force-disarms the new
vehicle until its heartbeat shows it disarmed.

Pure logic: no Qt, no I/O, the clock is injected, the vehicle is what `observe_vehicle()` was
last told. Thread-safe (GUI, signals and the input thread all call in). It never blocks: side
effects go through `SafetyActions`, whose methods are non-blocking, and they run after the
lock is released (except `filter`'s `submit`, which must run under it; see docs/safety.md).
"""

from __future__ import annotations

import logging
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol

from app.core.types import ControlFrame, SafetyState, VehicleState

log = logging.getLogger(__name__)

FAILSAFE_ACTIONS = ("land", "stop", "disarm")
_SWEEP_AFTER_NS = 5_000_000  # second stop_sending, for a frame submitted just after the first
_MAX_TRANSITIONS = 1000
_DEMO_REARM_AFTER_NS = 3_000_000_000  # the demo circuit waits this long on the ground
ALARMS = ("", "ESTOP", "FAILSAFE", "LINK LOST")
# MAV_RESULT values the arm request reads (the link's CommandResult.result).
_ACCEPTED = 0
_TEMPORARILY_REJECTED = 1
_ARM_ANSWER_WAIT_NS = 5_000_000_000  # the link retries an unanswered arm for about 2.5 s
_ARMED_AFTER_ACCEPT_NS = 3_000_000_000  # accepted: the heartbeat should show armed by then
_MODE_ANSWER_WAIT_NS = 5_000_000_000
# MAV_TYPE numbers to words for the status ("system 1 (px4, quadrotor)").
MAV_TYPE_WORDS = {
    1: "fixed wing",
    2: "quadrotor",
    3: "coaxial",
    4: "helicopter",
    10: "ground rover",
    12: "submarine",
    13: "hexarotor",
    14: "octorotor",
    15: "tricopter",
    19: "VTOL",
    20: "VTOL",
    21: "VTOL",
    22: "VTOL",
}


def describe_vehicle(v: VehicleState) -> str:
    """'system 1 (px4, quadrotor) at 127.0.0.1:18570', '' before any vehicle."""
    if v.system_id == 0:
        return ""
    kind = MAV_TYPE_WORDS.get(v.mav_type, f"type {v.mav_type}" if v.mav_type else "")
    what = ", ".join(part for part in (v.autopilot, kind) if part and part != "unknown")
    where = f" at {v.address[0]}:{v.address[1]}" if v.address else ""
    return f"system {v.system_id}{f' ({what})' if what else ''}{where}"


class SafetyActions(Protocol):
    """What the authority can make happen. Every method must return at once (no waiting).

    Optional, looked up with getattr: `send_frame(frame)` (land failsafe), `arm()`, `disarm()`
    (an adapter without them cannot arm or disarm: the request is refused and says so)."""

    def stop_sending(self) -> None: ...

    def force_disarm(self) -> None: ...

    def set_mode(self, name: str) -> None: ...

    def park_motion(self) -> None: ...


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Neutral check, failsafe and automation settings.

    `land_throttle` is the throttle sent during a "land" failsafe: mid-stick, which holds the
    climb rate in altitude-controlled modes and is close to hover in a stabilised manual mode,
    so a refused mode change does not drop the vehicle. `require_vehicle`: no engage and no arm
    without a vehicle heartbeat on the link."""

    failsafe_action: str = "land"
    neutral_margin: float = 0.05
    throttle_max: float = 0.05
    hold_s: float = 0.3
    engage_timeout_s: float = 5.0
    land_mode: str = "LAND"
    land_throttle: float = 0.5
    # Failsafe land: the centred frame goes out at once, the land mode is asked this much later.
    # Real PX4 takes the step from deflected to centred sticks right after a switch to AUTO.LAND
    # for the pilot taking over ("Pilot took over using sticks": back to POSCTL, hovering); with
    # the sticks centred for 1 s first it stays in LAND (0.05 and 0.5 s were overridden).
    land_mode_after_s: float = 1.0
    default_dead_zone: float = 0.0
    require_vehicle: bool = True
    auto_engage: bool = False
    auto_arm: bool = False
    demo_loop: bool = False
    estop_repeat_s: float = 0.1
    # Arming (docs/safety.md "Arming"): sticks streaming with throttle at zero this long first,
    # TEMPORARILY_REJECTED retried this often, the request given up after this long; a vehicle
    # that has sent no SYS_STATUS yet is given status_wait_s to send one.
    arm_stream_s: float = 0.5
    arm_retry_s: float = 1.0
    arm_timeout_s: float = 30.0
    status_wait_s: float = 2.0

    def __post_init__(self) -> None:
        if self.failsafe_action not in FAILSAFE_ACTIONS:
            raise ValueError(
                f"failsafe action {self.failsafe_action!r} unknown: use one of "
                f"{', '.join(FAILSAFE_ACTIONS)}"
            )
        for name in (
            "neutral_margin",
            "throttle_max",
            "hold_s",
            "engage_timeout_s",
            "arm_stream_s",
            "arm_retry_s",
            "arm_timeout_s",
            "status_wait_s",
            "land_mode_after_s",
        ):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"safety setting {name} = {value!r}: must be 0 or more")
        if not 0.0 <= self.land_throttle <= 1.0:
            raise ValueError(f"land_throttle {self.land_throttle!r}: must be in 0..1")
        if not self.estop_repeat_s > 0:
            raise ValueError(f"estop_repeat_s {self.estop_repeat_s!r}: must be more than 0")


@dataclass(frozen=True, slots=True)
class EngageResult:
    """The answer to an operator request, in words.

    status: "engaged" | "pending" | "refused" (engage), "done" (any other request carried out
    or sent), "refused" (not done; `reason` says why and what to do)."""

    status: str
    reason: str

    @property
    def ok(self) -> bool:
        return self.status != "refused"


ControlResult = EngageResult  # the same answer for every operator request


@dataclass(frozen=True, slots=True)
class ControlStatus:
    """What the GUI and the bridge show: the authority's state in the pilot's words.

    `armed` and `vehicle_known` come from the vehicle's heartbeat (never from an ack).
    `alarm`: "" | "ESTOP" | "FAILSAFE" | "LINK LOST" (the link is down while engaged or armed)."""

    state: SafetyState = SafetyState.DISENGAGED
    reason: str = "not engaged yet"
    armed: bool = False
    vehicle_known: bool = False
    link_up: bool = False
    engage_allowed: bool = False
    engage_blocker: str = "no control core"
    arm_allowed: bool = False
    arm_blocker: str = "no control core"
    estop_detail: str = ""
    next_step: str = ""
    calibration_hold: str = ""
    auto_arm_note: str = ""
    alarm: str = ""
    # What a pending arm request waits for ("" = none pending), in words.
    arm_pending: str = ""
    # The vehicle flown ("system 1 (px4, quadrotor) at 127.0.0.1:18570") and how many other
    # autopilots are heard but not flown; the last vehicle change in words.
    vehicle_text: str = ""
    other_vehicles: int = 0
    vehicle_change: str = ""


class Transition(NamedTuple):
    """One state change: (t_ns, from, to, reason)."""

    t_ns: int
    old: SafetyState
    new: SafetyState
    reason: str


@dataclass(slots=True)
class _Fault:
    kind: str  # "lost" | "stale"
    name: str


@dataclass(slots=True)
class _Effects:
    calls: list[Callable[[], None]] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    notices: list[str] = field(default_factory=list)
    events: list[tuple[str, str]] = field(default_factory=list)


@dataclass(slots=True)
class _ArmRequest:
    """An arm the authority keeps until it can be answered (docs/safety.md "Arming")."""

    auto: bool
    t_start_ns: int
    t_sent_ns: int = 0  # 0: not sent (waiting), else waiting for the answer since then
    t_accepted_ns: int = 0
    t_retry_ns: int = 0  # TEMPORARILY_REJECTED: not before then
    words: str = ""  # the vehicle's last words about it
    waiting: str = ""  # what it waits for now
    sent: int = 0


_CONTROL_ACTIONS = frozenset({"estop", "estop_reset", "engage", "disengage"})
_NUMBER = re.compile(r"[-+]?\d+(\.\d+)?")


class SafetyArbiter:
    """See the module docstring. `filter(frame)` and `tick()` on the input thread; the rest
    from anywhere."""

    def __init__(
        self,
        config: SafetyConfig | None = None,
        actions: SafetyActions | None = None,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        on_transition: Callable[[SafetyState, SafetyState, str], None] | None = None,
        on_notice: Callable[[str], None] | None = None,
        on_event: Callable[[str, str], None] | None = None,
    ) -> None:
        self.config = config or SafetyConfig()
        self._actions = actions
        self._clock = clock
        self._on_transition = on_transition
        self._on_notice = on_notice
        self._on_event = on_event
        self._lock = threading.RLock()
        self._state = SafetyState.DISENGAGED
        self._reason = "not engaged yet"
        self._transitions: list[Transition] = []
        self._t_state_ns = clock()
        self._dead_zones: dict[str, float] = {}
        self._faults: dict[str, _Fault] = {}
        self._last_frame: ControlFrame | None = None
        self._neutral_since_ns: int | None = None
        self._problem = "no control input yet"
        self._pending_since_ns: int | None = None
        self._sweep_due = False
        self.last_engage_result = EngageResult("refused", "not requested")
        # Vehicle as the link last reported it (heartbeat-based).
        self._vehicle = VehicleState()
        self._vehicle_known = False
        self._seen_armed = False
        # Automation: one-shot flags, cleared for good by the events the module docstring names.
        self._auto_engage = self.config.auto_engage
        self._auto_arm = self.config.auto_arm
        self._demo_rearm = False
        self._last_arm_ns = 0
        self._armed_since_arm = False
        self._operator_disarm = False
        # E-stop confirmation.
        self._estop_t_ns = 0
        self._estop_confirm = ""  # "" | "pending" | "confirmed" | "link lost"
        self._last_force_ns = 0
        self.force_disarms_sent = 0
        # Failsafe, calibration, what to say next.
        self._failsafe_t_ns = 0
        self._land_mode_due_ns: int | None = None  # failsafe land: when to ask the land mode
        self._after_failsafe = False
        self._calibration: dict[str, str] = {}
        self._self_disarm_note = ""
        self._last_notice_key = ""
        self.arm_requests = 0
        self.arms_sent = 0
        self.auto_arms_sent = 0
        # Arming as a request; modes asked for and not answered yet.
        self._arm_req: _ArmRequest | None = None
        self._throttle_zero_since_ns: int | None = None
        self._mode_pending = ""
        self._mode_asked_ns = 0
        # Vehicle identity: the epoch seen last, the one engaged with, when it was first seen.
        self._epoch = 0
        self._engaged_epoch = 0
        self._epoch_since_ns = clock()
        self._vehicle_change = ""
        self._estop_refusal = ""
        self._estop_confirm_said = False
        self._stream_started = False

    # ------------------------------------------------------------------ read-only views
    @property
    def state(self) -> SafetyState:
        return self._state

    @property
    def reason(self) -> str:
        return self._reason

    @property
    def transitions(self) -> list[Transition]:
        with self._lock:
            return list(self._transitions)

    @property
    def engaged_epoch(self) -> int:
        """The vehicle epoch the operator engaged with: the link sends sticks only to it."""
        return self._engaged_epoch

    @property
    def arm_pending(self) -> bool:
        return self._arm_req is not None

    @property
    def engage_pending(self) -> bool:
        return self._pending_since_ns is not None

    @property
    def faults(self) -> dict[str, str]:
        """device id -> "lost" / "stale" for control devices not (yet) back."""
        with self._lock:
            return {device: fault.kind for device, fault in self._faults.items()}

    @property
    def estop_confirm(self) -> str:
        """ "" (no e-stop), "pending", "confirmed" (disarmed in a heartbeat), "link lost"."""
        return self._estop_confirm

    def set_dead_zones(self, dead_zones: dict[str, float]) -> None:
        """Per-role dead zone widths (normalised units) used by the neutral check."""
        with self._lock:
            self._dead_zones = {role: abs(float(width)) for role, width in dead_zones.items()}

    def output_view(self, frame: ControlFrame | None) -> ControlFrame | None:
        """The frame as it goes out in this state, for displays: the failsafe's centred frame
        instead of the pilot's stale one. Other states show the pilot's sticks unchanged."""
        if frame is None:
            return None
        with self._lock:
            if self._state is SafetyState.FAILSAFE and self.config.failsafe_action == "land":
                return self._land_frame(frame, frame.t_frame_ns)
            if self._state is SafetyState.FAILSAFE:
                return frame.centred()
        return frame

    # ------------------------------------------------------------------ control path
    def filter(
        self,
        frame: ControlFrame,
        submit: Callable[[ControlFrame], None] | None = None,
        vehicle: VehicleState | None = None,
    ) -> ControlFrame | None:
        """What to send for this frame; None = send nothing.

        ENGAGED: the frame. DISENGAGED, ESTOP: None. FAILSAFE: "land" a centred frame (throttle
        `land_throttle`), "stop" / "disarm" None. Button edges in `frame.actions` ("estop",
        "estop_reset", "engage", "disengage") act first. Given `submit`, the result is passed to
        it under the arbiter's lock, so an e-stop from another thread cannot slip in between the
        decision and the send. `vehicle`: the link's latest telemetry, read first, so a vehicle
        change ends the engagement before this frame can go out."""
        effects = _Effects()
        with self._lock:
            now = self._clock()
            if vehicle is not None:
                self._set_vehicle(vehicle, now, effects)
            for action in frame.actions:
                self._frame_action(action.partition(":")[0], now, effects)
            self._last_frame = frame
            self._observe(frame, now)
            self._advance(now, effects)
            out = self._output(frame)
            self._throttle_watch(out, now)
            if out is None:
                self._sweep(now, effects)
            elif submit is not None:
                submit(out)
        self._run(effects)
        return out

    def tick(self, now_ns: int | None = None, vehicle: VehicleState | None = None) -> None:
        """Timers without new frames: neutral hold of a still stick, engage timeout, the
        one-shot automation, e-stop force-disarm repeats and their confirmation, the end of a
        failsafe. `vehicle`: the link's latest telemetry (same as `observe_vehicle`)."""
        effects = _Effects()
        with self._lock:
            now = self._clock() if now_ns is None else now_ns
            if vehicle is not None:
                self._set_vehicle(vehicle, now, effects)
            if self._last_frame is not None:
                self._observe(self._last_frame, now)
            self._advance(now, effects)
            self._automation(now, effects)
            self._vehicle_watch(now, effects)
            self._land_mode_watch(now, effects)
            self._start_stream(now, effects)
            self._arm_watch(now, effects)
            if self._mode_pending and now - self._mode_asked_ns > _MODE_ANSWER_WAIT_NS:
                self._mode_pending = ""
            if self._output_state() is None:
                self._sweep(now, effects)
        self._run(effects)

    def observe_vehicle(self, vehicle: VehicleState) -> None:
        """The link's latest telemetry (link_up, armed from the heartbeat, its receive time)."""
        effects = _Effects()
        with self._lock:
            self._set_vehicle(vehicle, self._clock(), effects)
        self._run(effects)

    # ------------------------------------------------------------------ operator commands
    def request_engage(self) -> EngageResult:
        """Engage now if the neutral check has held, "pending" while it holds, else refused
        with what to fix ("pitch at +0.32, centre it", "no vehicle heartbeat on the link")."""
        effects = _Effects()
        with self._lock:
            result = self._request_engage(self._clock(), effects)
        self._run(effects)
        return result

    def disengage(self, reason: str = "operator") -> EngageResult:
        """Stop sending (ENGAGED / FAILSAFE → DISENGAGED). An e-stop stays latched. An
        operator's disengage ends the automation: nothing re-engages until asked."""
        effects = _Effects()
        with self._lock:
            if reason != "shutdown":
                self._end_automation()
            result = self._disengage(reason, self._clock(), effects)
        self._run(effects)
        return result

    def estop(self, source: str = "operator") -> EngageResult:
        """Stop stick commands, force-disarm, park the motion platform; latched until reset.
        Called again while latched it changes nothing: the force-disarm already repeats."""
        effects = _Effects()
        with self._lock:
            self._estop(source, self._clock(), effects)
        self._run(effects)
        return EngageResult("done", self._estop_words())

    def reset_estop(self) -> bool:
        """ESTOP → DISENGAGED; engaging then needs a fresh neutral check. False if not latched.
        Never re-engages or re-arms."""
        effects = _Effects()
        with self._lock:
            done = self._reset_estop(self._clock(), effects)
        self._run(effects)
        return done

    def request_arm(self) -> EngageResult:
        """The operator asks to arm: sent once if nothing blocks it, else refused with why."""
        effects = _Effects()
        with self._lock:
            self.arm_requests += 1
            now = self._clock()
            blocker = self._arm_blocker()
            if blocker:
                result = self._refuse_request("arm", blocker, effects)
            elif self._arm_req is not None:
                result = EngageResult("pending", f"arm already asked: {self._arm_pending_words()}")
            else:
                self._start_arm(now, effects, auto=False)
                self._arm_watch(now, effects)
                result = EngageResult("pending", self._arm_pending_words() or "arm sent")
        self._run(effects)
        return result

    def arm_answered(self, result: int | None, text: str) -> None:
        """The vehicle's answer to our arm (the link's "command_result" for "arm"): `result` is
        the MAV_RESULT, None when none came (no answer, replaced, vehicle changed)."""
        effects = _Effects()
        with self._lock:
            self._arm_answer(result, text, self._clock(), effects)
        self._run(effects)

    def mode_requested(self, name: str) -> None:
        """A mode was asked of the vehicle outside request_mode (the link's initial mode): an
        arm waits for its answer."""
        with self._lock:
            self._mode_pending = name or "?"
            self._mode_asked_ns = self._clock()

    def mode_answered(self, ok: bool, text: str) -> None:
        """The answer to a mode request (accepted, refused, no answer)."""
        effects = _Effects()
        with self._lock:
            asked, self._mode_pending = self._mode_pending, ""
            if asked and not ok and self._arm_req is not None:
                self._end_arm(f"arm not sent: {text}", effects, refused=True)
        self._run(effects)

    def request_mode(self, name: str, why: str = "operator") -> EngageResult:
        """Ask the vehicle for a flight mode (already resolved to the autopilot's name by the
        caller): refused while the e-stop is latched or with no vehicle."""
        effects = _Effects()
        with self._lock:
            if self._state is SafetyState.ESTOP:
                result = self._refuse_request(
                    f"mode {name}", f"{self._reason}: reset the e-stop first", effects
                )
            elif not self._vehicle.link_up:
                result = self._refuse_request(
                    f"mode {name}", "no vehicle heartbeat on the link: no mode to change", effects
                )
            elif self._actions is None:
                result = EngageResult("refused", "no vehicle link")
            else:
                self._mode_pending = name
                self._mode_asked_ns = self._clock()
                actions = self._actions
                effects.calls.append(lambda: actions.set_mode(name))
                log.info("mode %s asked (%s)", name, why)
                result = EngageResult("done", f"mode {name} asked: waiting for the vehicle")
        self._run(effects)
        return result

    # --- issue 22: payload commands (camera, servo, gimbal) ---
    def request_command(
        self, what: str, call: Callable[[], object], why: str = "operator"
    ) -> EngageResult:
        """A command that changes what the vehicle carries does (a camera shot, a servo, the
        gimbal), not how it flies: refused while the e-stop is latched or with no vehicle, else
        `call` runs outside the lock."""
        effects = _Effects()
        with self._lock:
            if self._state is SafetyState.ESTOP:
                result = self._refuse_request(
                    what, f"{self._reason}: reset the e-stop first", effects
                )
            elif not self._vehicle.link_up:
                result = self._refuse_request(what, "no vehicle heartbeat on the link", effects)
            else:
                effects.calls.append(call)
                log.info("%s asked (%s)", what, why)
                result = EngageResult("done", f"{what} asked: waiting for the vehicle")
        self._run(effects)
        return result

    # --- end issue 22 ---

    def force_disarm_refused(self, text: str) -> None:
        """The vehicle answered our force-disarm with something else than ACCEPTED (DENIED):
        the e-stop goes on, and its status says so with the vehicle's words."""
        with self._lock:
            if self._state is SafetyState.ESTOP:
                self._estop_refusal = text

    def request_disarm(self) -> EngageResult:
        """The operator asks to disarm (a plain disarm, which autopilots refuse in the air; use
        the e-stop to force it). Always allowed; ends the demo's re-arming."""
        effects = _Effects()
        with self._lock:
            self._operator_disarm = True
            self._demo_rearm = False
            self._auto_arm = False
            if self._arm_req is not None:
                self._end_arm("arm cancelled: the operator disarmed", effects, refused=False)
            disarm = getattr(self._actions, "disarm", None)
            if disarm is None:
                return EngageResult("refused", "no vehicle link to disarm over")
            effects.calls.append(disarm)
        self._run(effects)
        return EngageResult("done", "disarm sent: waiting for the vehicle")

    def hold_for_calibration(self, who: str = "calibration") -> EngageResult:
        """Calibration takes the controls: refused while the vehicle is armed; disengages
        first when engaged; engaging and arming are refused until `release_calibration`."""
        effects = _Effects()
        with self._lock:
            result = self._hold_for_calibration(who, effects)
        self._run(effects)
        return result

    def _hold_for_calibration(self, who: str, effects: _Effects) -> EngageResult:
        if self._vehicle.armed and self._vehicle.link_up:
            return self._refuse_request(
                "calibration",
                "the vehicle is armed: land and disarm it before calibrating",
                effects,
            )
        if self._state is SafetyState.ESTOP and self._estop_now() == "pending":
            return self._refuse_request(
                "calibration", "e-stop: waiting for the vehicle to confirm disarm", effects
            )
        self._end_automation()
        if self._state in (SafetyState.ENGAGED, SafetyState.FAILSAFE):
            self._disengage(f"calibration ({who})", self._clock(), effects)
        self._pending_since_ns = None
        self._calibration[who] = who
        log.info("controls held for calibration by %s", who)
        return EngageResult("done", f"controls held for calibration ({who}): nothing is sent")

    def release_calibration(self, who: str = "calibration") -> EngageResult:
        """Calibration is over: the controls are free again (nothing re-engages by itself)."""
        with self._lock:
            if self._calibration.pop(who, None) is None:
                return EngageResult("refused", f"no calibration hold by {who}")
            log.info("calibration by %s released the controls", who)
        return EngageResult("done", "calibration over: engage to fly")

    # ------------------------------------------------------------------ device health
    def device_lost(self, device_id: str, name: str | None = None) -> None:
        self._device_fault(device_id, "lost", name)

    def device_stale(self, device_id: str, name: str | None = None) -> None:
        self._device_fault(device_id, "stale", name)

    def device_fresh(self, device_id: str) -> None:
        """The device is back (fresh data or reattached). A failsafe stays until re-engaged."""
        with self._lock:
            fault = self._faults.pop(device_id, None)
        if fault is not None:
            log.info("control device %s is back (was %s)", fault.name, fault.kind)

    def _device_fault(self, device_id: str, kind: str, name: str | None) -> None:
        effects = _Effects()
        with self._lock:
            now = self._clock()
            label = name or device_id
            self._faults[device_id] = _Fault(kind, label)
            if self._state is SafetyState.ENGAGED:
                self._failsafe(f"{label} {kind}", now, effects)
            elif self._pending_since_ns is not None:
                self._refuse(f"{label} {kind}, reconnect it", effects)
            else:
                log.warning("control device %s %s (state %s)", label, kind, self._state.value)
        self._run(effects)

    # ------------------------------------------------------------------ status for displays
    def status(self) -> ControlStatus:
        """A frozen view of everything the pilot needs to see (see `ControlStatus`)."""
        with self._lock:
            v = self._vehicle
            engage_blocker = self._engage_blocker()
            arm_blocker = self._arm_blocker()
            return ControlStatus(
                state=self._state,
                reason=self._reason,
                armed=v.armed and self._vehicle_known,
                vehicle_known=self._vehicle_known,
                link_up=v.link_up,
                engage_allowed=not engage_blocker,
                engage_blocker=engage_blocker,
                arm_allowed=not arm_blocker,
                arm_blocker=arm_blocker,
                estop_detail=self._estop_words(),
                next_step=self._next_step(engage_blocker),
                calibration_hold=", ".join(self._calibration),
                auto_arm_note=self._auto_arm_note(),
                alarm=self._alarm(),
                arm_pending=self._arm_pending_words(),
                vehicle_text=describe_vehicle(v) if self._vehicle_known else "",
                other_vehicles=sum(
                    1
                    for h in v.vehicles
                    if (h.system_id, h.component_id) != (v.system_id, v.component_id)
                ),
                vehicle_change=self._vehicle_change,
            )

    # ------------------------------------------------------------------ internals (locked)
    def _set_vehicle(self, vehicle: VehicleState, now: int, effects: _Effects) -> None:
        self._vehicle = vehicle
        if vehicle.epoch != self._epoch:
            old, self._epoch = self._epoch, vehicle.epoch
            self._epoch_since_ns = now
            if old != 0:
                self._on_vehicle_change(vehicle, now, effects)
        if vehicle.link_up:
            self._vehicle_known = True
            if self._state is SafetyState.ESTOP:
                # Every heartbeat counts: armed again after a confirmed disarm is unconfirmed.
                self._estop_confirm = self._estop_now()

    def _on_vehicle_change(self, v: VehicleState, now: int, effects: _Effects) -> None:
        """Another vehicle (system id, address) or the same one rebooted: nothing the operator
        engaged with or asked for carries over to it."""
        what = v.change_reason or f"vehicle changed to system {v.system_id}"
        self._vehicle_change = what
        self._seen_armed = False
        self._self_disarm_note = ""
        if self._arm_req is not None:
            self._end_arm(f"arm cancelled: vehicle changed ({what})", effects, refused=False)
        if self._state is SafetyState.ESTOP:
            # Still latched: the new vehicle is force-disarmed until its heartbeat shows it.
            self._estop_t_ns = now
            self._estop_confirm = "pending"
            self._estop_confirm_said = False
            self._estop_refusal = ""
            self._force_disarm(now, effects)
            self._notice(f"vehicle changed during the e-stop ({what}): force-disarming it", effects)
            return
        if self._state in (SafetyState.ENGAGED, SafetyState.FAILSAFE):
            self._end_automation()
            self._transition(
                SafetyState.DISENGAGED,
                f"vehicle changed ({what}): engage again (neutral check) to fly it",
                now,
                effects,
            )
            self._stop(effects)
        else:
            self._notice(f"vehicle changed: {what}", effects)
        self._pending_since_ns = None

    def _frame_action(self, name: str, now: int, effects: _Effects) -> None:
        if name not in _CONTROL_ACTIONS:
            return  # arm / disarm / mode / log / park: the engine's job
        if name == "estop":
            self._estop("button", now, effects)
        elif name == "estop_reset":
            self._reset_estop(now, effects)
        elif name == "engage":
            self._request_engage(now, effects)
        else:
            self._end_automation()
            self._disengage("button", now, effects)

    def neutral_problem(self, frame: ControlFrame) -> str | None:
        """None when the frame passes the neutral check, else what to fix, in words."""
        cfg = self.config
        for role in ("roll", "pitch", "yaw"):
            normalised = frame.normalised.get(role)
            if normalised is not None:  # before the dead zone: compare with its width
                value = normalised
                limit = self._dead_zones.get(role, cfg.default_dead_zone) + cfg.neutral_margin
            else:  # only the final value: the dead zone already made it 0 inside the band
                value = getattr(frame, role)
                limit = cfg.neutral_margin
            if not abs(value) <= limit:  # also catches NaN
                return f"{role} at {value:+.2f}, centre it"
        if not frame.throttle <= cfg.throttle_max:
            return f"throttle at {frame.throttle * 100:.0f} %, pull it to zero"
        return None

    def _observe(self, frame: ControlFrame, now: int) -> None:
        problem = self.neutral_problem(frame)
        if problem is None:
            if self._neutral_since_ns is None:
                self._neutral_since_ns = now
        else:
            self._neutral_since_ns = None
            self._problem = problem

    def _hold_done(self, now: int) -> bool:
        since = self._neutral_since_ns
        return since is not None and now - since >= int(self.config.hold_s * 1e9)

    def _fault_text(self) -> str | None:
        if not self._faults:
            return None
        fault = next(iter(self._faults.values()))
        return f"{fault.name} {fault.kind}, reconnect it"

    def _no_vehicle_text(self) -> str | None:
        if not self.config.require_vehicle or self._vehicle.link_up:
            return None
        if self._vehicle_known:
            return "vehicle link lost: no heartbeat from the vehicle"
        return "no vehicle heartbeat on the link yet: is the vehicle running and sending to us?"

    def _engage_blocker(self) -> str:
        """Why engaging is refused now, before the neutral check ("" = may try)."""
        if self._state is SafetyState.ENGAGED:
            return "already engaged"
        if self._state is SafetyState.ESTOP:
            return f"{self._reason}: reset the e-stop first"
        if self._calibration:
            return f"calibration in progress ({', '.join(self._calibration)}): finish it first"
        return self._fault_text() or self._no_vehicle_text() or ""

    def _arm_blocker(self) -> str:
        if self._state is SafetyState.ESTOP:
            return f"{self._reason}: reset the e-stop first"
        if self._calibration:
            return f"calibration in progress ({', '.join(self._calibration)}): finish it first"
        fault = self._fault_text()
        if fault:
            return fault
        if self._state is SafetyState.FAILSAFE:
            return "failsafe active: let the vehicle land, then engage again"
        if not self._vehicle.link_up:
            return "no vehicle heartbeat on the link: cannot arm"
        if self._vehicle.armed:
            return "already armed"
        if getattr(self._actions, "arm", None) is None:
            return "no vehicle link to arm over"
        if self._state is not SafetyState.ENGAGED:
            return "engage first: arming needs the sticks streaming, centred, throttle at zero"
        frame = self._last_frame
        if frame is not None and not frame.throttle <= self.config.throttle_max:
            return f"throttle at {frame.throttle * 100:.0f} %, pull it to zero to arm"
        return ""

    def _request_engage(self, now: int, effects: _Effects, *, auto: bool = False) -> EngageResult:
        if self._state is SafetyState.ENGAGED:
            return self._result(EngageResult("engaged", "already engaged"))
        blocker = self._engage_blocker()
        if blocker:
            return self._refuse(blocker, effects, auto=auto)
        if self._last_frame is not None:
            self._observe(self._last_frame, now)
            if self._neutral_since_ns is None:
                return self._refuse(self._problem, effects, auto=auto)
            if self._hold_done(now):
                self._engage(now, effects)
                return self._result(EngageResult("engaged", "neutral check passed"))
        if self._pending_since_ns is None:
            self._pending_since_ns = now
        waiting = "waiting for control input" if self._last_frame is None else "hold it"
        return self._result(EngageResult("pending", f"sticks centred, throttle at zero: {waiting}"))

    def _advance(self, now: int, effects: _Effects) -> None:
        if self._pending_since_ns is None:
            return
        if self._state in (SafetyState.ENGAGED, SafetyState.ESTOP):
            self._pending_since_ns = None
            return
        blocker = self._engage_blocker()
        if blocker:
            self._refuse(blocker, effects)
        elif self._hold_done(now):
            self._engage(now, effects)
            self._result(EngageResult("engaged", "neutral check passed"))
        elif now - self._pending_since_ns > int(self.config.engage_timeout_s * 1e9):
            problem = self._problem if self._last_frame is not None else "no control input"
            self._refuse(
                f"not neutral within {self.config.engage_timeout_s:g} s: {problem}", effects
            )

    def _refuse(self, reason: str, effects: _Effects, *, auto: bool = False) -> EngageResult:
        self._pending_since_ns = None
        text = f"{'auto-engage waiting' if auto else 'engage refused'}: {reason}"
        self._notice(text, effects)
        return self._result(EngageResult("refused", reason))

    def _refuse_request(self, what: str, reason: str, effects: _Effects) -> EngageResult:
        self._notice(f"{what} refused: {reason}", effects)
        return EngageResult("refused", reason)

    def _notice(self, text: str, effects: _Effects) -> None:
        # Said when it changes, not per tick: the numbers in "roll at +0.33" do not count.
        key = _NUMBER.sub("#", text)
        if key == self._last_notice_key:
            return
        self._last_notice_key = key
        log.info("%s", text)  # info: the notice itself reaches the operator (said once there)
        effects.notices.append(text)

    def _result(self, result: EngageResult) -> EngageResult:
        self.last_engage_result = result
        return result

    def _engage(self, now: int, effects: _Effects) -> None:
        self._pending_since_ns = None
        self._auto_engage = False
        self._after_failsafe = False
        self._self_disarm_note = ""
        self._last_notice_key = ""
        self._engaged_epoch = self._vehicle.epoch
        self._throttle_zero_since_ns = None  # counted from the first frame sent
        self._stream_started = False
        self._transition(SafetyState.ENGAGED, "neutral check passed", now, effects)
        if self._auto_arm:  # --arm / --fly: on the first engage of the run, and only then
            self._auto_arm = False
            if self._vehicle.link_up and not self._vehicle.armed and not self._arm_blocker():
                self._start_arm(now, effects, auto=True)
                self._demo_rearm = self.config.demo_loop

    def _start_arm(self, now: int, effects: _Effects, *, auto: bool) -> None:
        """A new arm request: kept until it can be sent (`_arm_watch`)."""
        self._arm_req = _ArmRequest(auto=auto, t_start_ns=now)
        self._armed_since_arm = False
        self._operator_disarm = False
        self._self_disarm_note = ""
        self._last_notice_key = ""
        who = "automatic, --arm" if auto else "operator"
        log.info("arm requested (%s)", who)
        effects.events.append(("arm_requested", f"arm requested ({who})"))

    def _send_arm(self, now: int, effects: _Effects) -> None:
        arm = getattr(self._actions, "arm", None)
        req = self._arm_req
        if arm is None or req is None:
            return
        self._last_arm_ns = now
        req.t_sent_ns = now
        req.sent += 1
        req.waiting = ""
        self.arms_sent += 1
        if req.auto:
            self.auto_arms_sent += 1
        log.info("arm sent (%s, try %d)", "automatic" if req.auto else "operator", req.sent)
        effects.calls.append(arm)

    def _end_arm(self, text: str, effects: _Effects, *, refused: bool) -> None:
        """The request is over without the vehicle armed: said once, as a notice (and as an
        "arm_refused" event when the vehicle refused)."""
        self._arm_req = None
        self._notice(text, effects)
        if refused:
            effects.events.append(("arm_refused", text))

    def _arm_wait(self, now: int) -> str:
        """What the pending arm still waits for ("" = may be sent now)."""
        cfg = self.config
        v = self._vehicle
        if not v.link_up:
            return "waiting for the vehicle's heartbeat"
        if self._mode_pending:
            return f"waiting for the vehicle to answer mode {self._mode_pending}"
        since = self._throttle_zero_since_ns
        if since is None:
            frame = self._last_frame
            throttle = frame.throttle * 100 if frame is not None else 0.0
            return f"throttle at {throttle:.0f} %: pull it to zero to arm"
        streamed = (now - since) / 1e9
        if streamed < cfg.arm_stream_s:
            return f"streaming sticks {streamed:.1f} s of {cfg.arm_stream_s:g} s"
        if v.prearm_ok is False:
            return "waiting for the vehicle's pre-arm checks"
        if (
            v.prearm_ok is None
            and v.autopilot in ("px4", "ardupilot")  # they report readiness in SYS_STATUS
            and now - self._epoch_since_ns < int(cfg.status_wait_s * 1e9)
        ):
            return "waiting for the vehicle's status (SYS_STATUS)"
        return ""

    def _arm_watch(self, now: int, effects: _Effects) -> None:
        req = self._arm_req
        if req is None:
            return
        v = self._vehicle
        cfg = self.config
        if v.link_up and v.armed:
            self._arm_req = None  # done: the heartbeat shows it ("armed" is said by the watch)
            return
        if self._state is not SafetyState.ENGAGED:
            self._end_arm("arm cancelled: not engaged", effects, refused=False)
            return
        if now - req.t_start_ns > int(cfg.arm_timeout_s * 1e9):
            words = f": the vehicle said {req.words}" if req.words else f": {req.waiting}"
            self._end_arm(
                f"arm given up after {cfg.arm_timeout_s:g} s{words}",
                effects,
                refused=bool(req.words),
            )
            return
        if req.t_accepted_ns:
            if now - req.t_accepted_ns > _ARMED_AFTER_ACCEPT_NS:
                self._end_arm(
                    "arm accepted, but the vehicle's heartbeat does not show it armed",
                    effects,
                    refused=False,
                )
            return
        if req.t_sent_ns:
            if now - req.t_sent_ns > _ARM_ANSWER_WAIT_NS:
                self._end_arm("arm: no answer from the vehicle", effects, refused=False)
            return
        if now < req.t_retry_ns:
            left = (req.t_retry_ns - now) / 1e9
            req.waiting = f"vehicle says not yet: {req.words}, retry in {left:.0f} s"
            return
        req.waiting = self._arm_wait(now)
        if not req.waiting:
            self._send_arm(now, effects)

    def _arm_answer(self, result: int | None, text: str, now: int, effects: _Effects) -> None:
        req = self._arm_req
        if req is None or not req.t_sent_ns or req.t_accepted_ns:
            return  # not an answer to a request in flight (or already accepted)
        if result == _ACCEPTED:
            req.t_accepted_ns = now
            return
        words = text.split(":", 1)[1].strip() if ":" in text else text
        if result == _TEMPORARILY_REJECTED:
            req.t_sent_ns = 0
            req.t_retry_ns = now + int(self.config.arm_retry_s * 1e9)
            if words != req.words:  # said once per change of the vehicle's words
                req.words = words
                self._notice(f"arm: the vehicle says not yet ({words}): retrying", effects)
                effects.events.append(("arm_refused", f"temporarily rejected: {words}"))
            return
        if "replaced by a newer" in text:
            return
        req.words = words
        self._end_arm(text, effects, refused=result is not None)

    def _arm_pending_words(self) -> str:
        req = self._arm_req
        if req is None:
            return ""
        if req.t_accepted_ns:
            return "accepted: waiting for the vehicle's heartbeat to show it armed"
        if req.t_sent_ns:
            return "arm sent: waiting for the vehicle's answer"
        now = self._clock()
        if now < req.t_retry_ns:
            left = (req.t_retry_ns - now) / 1e9
            return f"vehicle says not yet: {req.words}, retry in {left:.0f} s"
        return req.waiting or "arm requested"

    def _throttle_watch(self, out: ControlFrame | None, now: int) -> None:
        """How long sticks with the throttle at zero have been going out (arming needs it)."""
        engaged = out is not None and self._state is SafetyState.ENGAGED
        if not engaged or not out.throttle <= self.config.throttle_max:
            self._throttle_zero_since_ns = None
        elif self._throttle_zero_since_ns is None:
            self._throttle_zero_since_ns = now
        if engaged:
            self._stream_started = True

    def _start_stream(self, now: int, effects: _Effects) -> None:
        """Engaged by a timer with the stick still (no new frame): the last frame goes out now,
        so the vehicle gets manual control (an arm needs it) and the keepalive repeats it."""
        send_frame = getattr(self._actions, "send_frame", None)
        frame = self._last_frame
        if self._state is not SafetyState.ENGAGED or self._stream_started or frame is None:
            return
        if send_frame is None:
            return
        self._stream_started = True
        out = replace(frame, actions=(), t_frame_ns=now, from_input=False)
        self._throttle_watch(out, now)
        effects.calls.append(lambda: send_frame(out))

    def _end_automation(self) -> None:
        self._auto_engage = False
        self._auto_arm = False
        self._demo_rearm = False

    def _automation(self, now: int, effects: _Effects) -> None:
        if (
            self._auto_engage
            and self._state is SafetyState.DISENGAGED
            and self._pending_since_ns is None
        ):
            self._request_engage(now, effects, auto=True)
        if (
            self._demo_rearm
            and self._state is SafetyState.ENGAGED
            and self._vehicle.link_up
            and not self._vehicle.armed
            and self._armed_since_arm
            and now - self._last_arm_ns >= _DEMO_REARM_AFTER_NS
            and self._arm_req is None
            and not self._arm_blocker()
        ):
            # The demo circuit landed and the built-in vehicle disarmed itself: next circuit.
            self._start_arm(now, effects, auto=True)

    def _vehicle_watch(self, now: int, effects: _Effects) -> None:
        v = self._vehicle
        fresh = v.link_up and v.t_heartbeat_ns > 0
        if fresh and v.armed:
            if not self._seen_armed:
                effects.events.append(
                    ("armed", f"{describe_vehicle(v)} armed (seen in its heartbeat)")
                )
            self._seen_armed = True
            self._armed_since_arm = True
        elif fresh and self._seen_armed:
            self._seen_armed = False
            if self._state is not SafetyState.ESTOP and not self._operator_disarm:
                effects.events.append(
                    ("vehicle_disarmed", f"{describe_vehicle(v)} disarmed (seen in its heartbeat)")
                )
            if not self._operator_disarm and self._state is not SafetyState.ESTOP:
                # Landed and auto-disarmed, another GCS, a vehicle-side failsafe: not ours.
                if not self._demo_rearm:
                    self._auto_arm = False
                self._self_disarm_note = (
                    f"the vehicle disarmed by itself or another ground station"
                    f"{f' (mode {v.mode})' if v.mode else ''}"
                )
                self._notice(f"{self._self_disarm_note}: Arm to fly again", effects)
            self._operator_disarm = False
        if self._state is SafetyState.ESTOP:
            self._estop_watch(now, effects)
        elif (
            self._state is SafetyState.FAILSAFE
            and v.link_up
            and v.t_heartbeat_ns > self._failsafe_t_ns
            and not v.armed
        ):
            self._after_failsafe = True
            self._transition(
                SafetyState.DISENGAGED,
                "failsafe over: the vehicle is disarmed (seen in its heartbeat)",
                now,
                effects,
            )
            self._stop(effects)

    def _estop_now(self) -> str:
        """The e-stop's confirmation from the vehicle as it is now: "confirmed" only from a
        heartbeat since the e-stop that says disarmed; a link lost after that stays confirmed."""
        v = self._vehicle
        if not v.link_up:
            return "confirmed" if self._estop_confirm == "confirmed" else "link lost"
        if v.t_heartbeat_ns > self._estop_t_ns and not v.armed:
            return "confirmed"
        return "pending"

    def _estop_watch(self, now: int, effects: _Effects) -> None:
        confirm = self._estop_now()
        if confirm == "confirmed" and not self._estop_confirm_said:
            self._estop_confirm_said = True  # once per confirmation (armed again: said again)
            log.warning("e-stop: vehicle disarmed (seen in its heartbeat)")
            effects.events.append(
                ("estop_confirmed", "e-stop: vehicle disarmed (seen in its heartbeat)")
            )
        elif confirm == "pending":
            self._estop_confirm_said = False
        self._estop_confirm = confirm
        # Armed, or no heartbeat since the e-stop yet: keep force-disarming (also after the
        # link came back, or when something re-armed it while latched).
        if confirm == "pending" and now - self._last_force_ns >= int(
            self.config.estop_repeat_s * 1e9
        ):
            self._force_disarm(now, effects)

    def _force_disarm(self, now: int, effects: _Effects) -> None:
        if self._actions is not None:
            self._last_force_ns = now
            self.force_disarms_sent += 1
            effects.calls.append(self._actions.force_disarm)

    def _disengage(self, reason: str, now: int, effects: _Effects) -> EngageResult:
        self._pending_since_ns = None
        if self._state is SafetyState.ESTOP:
            log.warning("disengage (%s) ignored: e-stop latched, reset it", reason)
            return EngageResult("refused", "e-stop latched: nothing is sent; reset it to go on")
        if self._state is SafetyState.DISENGAGED:
            return EngageResult("done", "not engaged")
        self._transition(SafetyState.DISENGAGED, reason, now, effects)
        self._stop(effects)
        return EngageResult("done", "disengaged: nothing is sent")

    def _estop(self, source: str, now: int, effects: _Effects) -> None:
        self._end_automation()
        self._pending_since_ns = None
        self._neutral_since_ns = None
        if self._state is SafetyState.ESTOP:
            return  # latched: the force-disarm repeats from tick(); a burst is one e-stop
        actions = self._actions
        if actions is not None:  # stop first: nothing may follow the e-stop on the wire
            effects.calls += [actions.stop_sending]
        self._sweep_due = True
        self._estop_t_ns = now
        self._estop_confirm = "pending"
        self._estop_confirm_said = False
        self._estop_refusal = ""
        self._transition(SafetyState.ESTOP, f"e-stop from {source}", now, effects)
        effects.events.append(("estop", f"e-stop from {source}"))
        self._force_disarm(now, effects)
        if actions is not None:
            effects.calls.append(actions.park_motion)

    def _reset_estop(self, now: int, effects: _Effects) -> bool:
        if self._state is not SafetyState.ESTOP:
            return False
        self._end_automation()
        self._neutral_since_ns = None  # a fresh neutral check, counted from now
        self._estop_confirm = ""
        self._estop_refusal = ""
        self._transition(SafetyState.DISENGAGED, "e-stop reset", now, effects)
        cancel = getattr(self._actions, "cancel_force_disarm", None)
        if cancel is not None:  # every force-disarm the link still repeats ends now
            effects.calls.append(cancel)
        return True

    def _failsafe(self, reason: str, now: int, effects: _Effects) -> None:
        action = self.config.failsafe_action
        self._neutral_since_ns = None
        self._end_automation()
        self._failsafe_t_ns = now
        self._transition(SafetyState.FAILSAFE, f"{reason}: failsafe {action}", now, effects)
        effects.events.append(("failsafe", f"{reason}: failsafe {action}"))
        actions = self._actions
        if actions is None:
            return
        if action == "land":
            send_frame = getattr(actions, "send_frame", None)
            if send_frame is not None and self._last_frame is not None:
                frame = self._land_frame(self._last_frame, now)
                effects.calls.append(lambda: send_frame(frame))
                # The land mode once the centred sticks have streamed a moment (SafetyConfig).
                self._land_mode_due_ns = now + int(self.config.land_mode_after_s * 1e9)
                self._land_mode_watch(now, effects)
            else:  # nobody to send the centred frame: never repeat the pilot's last one
                effects.calls.append(lambda: actions.set_mode(self.config.land_mode))
                effects.calls.append(actions.stop_sending)
                self._sweep_due = True
        elif action == "stop":
            self._stop(effects)
        else:
            self._stop(effects)
            effects.calls.append(actions.force_disarm)

    def _land_mode_watch(self, now: int, effects: _Effects) -> None:
        due = self._land_mode_due_ns
        if due is None:
            return
        if self._state is not SafetyState.FAILSAFE:
            self._land_mode_due_ns = None  # disengaged or e-stopped meanwhile: not asked
        elif now >= due and self._actions is not None:
            self._land_mode_due_ns = None
            actions, mode = self._actions, self.config.land_mode
            effects.calls.append(lambda: actions.set_mode(mode))

    def _stop(self, effects: _Effects) -> None:
        if self._actions is not None:
            effects.calls.append(self._actions.stop_sending)
        self._sweep_due = True

    def _sweep(self, now: int, effects: _Effects) -> None:
        # A frame that passed filter() just before the state changed may reach the link right
        # after the first stop_sending (when the engine submits outside our lock): stop again.
        if self._sweep_due and now - self._t_state_ns >= _SWEEP_AFTER_NS:
            self._sweep_due = False
            if self._actions is not None:
                effects.calls.append(self._actions.stop_sending)

    def _land_frame(self, frame: ControlFrame, now: int) -> ControlFrame:
        return replace(
            frame,
            roll=0.0,
            pitch=0.0,
            yaw=0.0,
            throttle=self.config.land_throttle,
            buttons=0,
            actions=(),
            t_frame_ns=now,
        )

    def _output_state(self) -> bool | None:
        if self._state is SafetyState.ENGAGED:
            return True
        if self._state is SafetyState.FAILSAFE and self.config.failsafe_action == "land":
            return True
        return None

    def _output(self, frame: ControlFrame) -> ControlFrame | None:
        if self._state is SafetyState.ENGAGED:
            return frame
        if self._state is SafetyState.FAILSAFE and self.config.failsafe_action == "land":
            return self._land_frame(frame, frame.t_frame_ns)
        return None

    # ------------------------------------------------------------------ words (locked)
    def _estop_words(self) -> str:
        if self._state is not SafetyState.ESTOP:
            return ""
        confirm = self._estop_now()
        if confirm == "confirmed":
            return "vehicle disarmed (seen in its heartbeat)"
        if confirm == "link lost":
            return "link lost: disarm NOT confirmed"
        if self._estop_refusal:
            return (
                f"{self._estop_refusal}; force-disarm still sent ({self.force_disarms_sent}x) "
                "until its heartbeat shows it disarmed"
            )
        return (
            f"force-disarm sent ({self.force_disarms_sent}x): waiting for the vehicle's "
            "heartbeat to show it disarmed"
        )

    def _next_step(self, engage_blocker: str) -> str:
        state = self._state
        if state is SafetyState.ESTOP:
            confirm = self._estop_now()
            if confirm == "confirmed":
                return "centre the sticks, throttle to zero, then Reset E-stop"
            if confirm == "link lost":
                return "check the vehicle before you go near it"
            return "keep clear of the vehicle"
        if state is SafetyState.FAILSAFE:
            fault = self._fault_text() or "control device back"
            action = self.config.failsafe_action
            if action == "land":
                return f"failsafe: the vehicle is landing on its own; {fault}"
            return f"failsafe {action}: {fault}"
        if self._calibration:
            return "calibrating: finish or close the calibration to fly"
        if self._after_failsafe:
            fault = self._fault_text()
            if fault:
                return f"landed and disarmed after the failsafe: {fault}, then Engage and Arm"
            return "landed and disarmed after the failsafe: Engage, then Arm to fly again"
        if state is SafetyState.ENGAGED:
            if self._vehicle.link_up and not self._vehicle.armed:
                if self._self_disarm_note:
                    return f"{self._self_disarm_note}: Arm to fly again"
                return "engaged, vehicle disarmed: Arm to fly"
            if not self._vehicle.link_up:
                return "vehicle link lost: commands may not arrive"
            return ""
        if engage_blocker:
            return engage_blocker
        if self._auto_engage:
            return "engages by itself once the sticks are centred and the throttle at zero"
        return "Engage to fly (sticks centred, throttle at zero)"

    def _auto_arm_note(self) -> str:
        if self._demo_rearm:
            return (
                "demo pilot on the built-in vehicle: re-arms after each landing for the next "
                "circuit (only here)"
            )
        if self._auto_arm and self.config.demo_loop:
            return (
                "arms on the first engage once the vehicle is ready; the demo pilot on the "
                "built-in vehicle then re-arms "
                "after each landing for the next circuit (only here)"
            )
        if self._auto_arm:
            return "arms once, on the first engage, as soon as the vehicle is ready"
        if self.config.auto_arm:
            return "automatic arm used or cancelled: arming again is up to you"
        return ""

    def _alarm(self) -> str:
        if self._state is SafetyState.ESTOP:
            return "ESTOP"
        if self._state is SafetyState.FAILSAFE:
            return "FAILSAFE"
        v = self._vehicle
        if (
            self._vehicle_known
            and not v.link_up
            and (self._state is SafetyState.ENGAGED or v.armed)
        ):
            return "LINK LOST"
        return ""

    def _transition(self, new: SafetyState, reason: str, now: int, effects: _Effects) -> None:
        old = self._state
        if old is new:
            self._reason = reason
            return
        self._state = new
        self._reason = reason
        self._t_state_ns = now
        if old is SafetyState.FAILSAFE:
            effects.events.append(("failsafe_end", f"failsafe over: {reason}"))
        if new is not SafetyState.ENGAGED and self._arm_req is not None:
            self._end_arm(f"arm cancelled: {reason}", effects, refused=False)
        entry = Transition(now, old, new, reason)
        self._transitions.append(entry)
        if len(self._transitions) > _MAX_TRANSITIONS:
            del self._transitions[0]
        level = (
            logging.WARNING if new in (SafetyState.ESTOP, SafetyState.FAILSAFE) else logging.INFO
        )
        log.log(level, "safety %s -> %s: %s", old.value, new.value, reason)
        effects.transitions.append(entry)

    def _run(self, effects: _Effects) -> None:
        for call in effects.calls:
            call()
        if self._on_notice is not None:
            for text in effects.notices:
                self._on_notice(text)
        if self._on_transition is not None:
            for entry in effects.transitions:
                self._on_transition(entry.old, entry.new, entry.reason)
        if self._on_event is not None:
            for kind, text in effects.events:
                self._on_event(kind, text)
