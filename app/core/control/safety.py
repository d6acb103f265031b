"""Safety arbiter: the one place that decides whether stick commands flow to the vehicle.

States DISENGAGED → ENGAGED → (ESTOP | FAILSAFE). Engaging needs the neutral check (roll, pitch,
yaw centred within their dead zone plus a margin, throttle at or below 5 %, held for 300 ms). An
e-stop stops stick commands, force-disarms and parks the motion platform, and stays latched until
`reset_estop()`. A lost or stale control device while engaged triggers the configured failsafe
("land", "stop" or "disarm"; see docs/safety.md).

Pure logic: no Qt, no I/O, the clock is injected. Thread-safe (GUI and input thread both call
in). It must never block: side effects go through `SafetyActions`, whose methods are
non-blocking, and they run after the arbiter's lock is released (except `filter`'s `submit`).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol

from app.core.types import ControlFrame, SafetyState

log = logging.getLogger(__name__)

FAILSAFE_ACTIONS = ("land", "stop", "disarm")
_SWEEP_AFTER_NS = 5_000_000  # second stop_sending, for a frame submitted just after the first
_MAX_TRANSITIONS = 1000


class SafetyActions(Protocol):
    """What the arbiter can make happen. Every method must return at once (no waiting)."""

    def stop_sending(self) -> None: ...

    def force_disarm(self) -> None: ...

    def set_mode(self, name: str) -> None: ...

    def park_motion(self) -> None: ...


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    """Neutral check and failsafe settings.

    `land_throttle` is the throttle sent during a "land" failsafe: mid-stick, which holds the
    climb rate in altitude-controlled modes and is close to hover in a stabilised manual mode,
    so a refused mode change does not drop the vehicle."""

    failsafe_action: str = "land"
    neutral_margin: float = 0.05
    throttle_max: float = 0.05
    hold_s: float = 0.3
    engage_timeout_s: float = 5.0
    land_mode: str = "LAND"
    land_throttle: float = 0.5
    default_dead_zone: float = 0.0

    def __post_init__(self) -> None:
        if self.failsafe_action not in FAILSAFE_ACTIONS:
            raise ValueError(
                f"failsafe action {self.failsafe_action!r} unknown: use one of "
                f"{', '.join(FAILSAFE_ACTIONS)}"
            )
        for name in ("neutral_margin", "throttle_max", "hold_s", "engage_timeout_s"):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"safety setting {name} = {value!r}: must be 0 or more")
        if not 0.0 <= self.land_throttle <= 1.0:
            raise ValueError(f"land_throttle {self.land_throttle!r}: must be in 0..1")


@dataclass(frozen=True, slots=True)
class EngageResult:
    status: str  # "engaged" | "pending" | "refused"
    reason: str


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


_CONTROL_ACTIONS = frozenset({"estop", "estop_reset", "engage", "disengage"})


class SafetyArbiter:
    """See the module docstring. `filter(frame)` on the input thread; the rest from anywhere."""

    def __init__(
        self,
        config: SafetyConfig | None = None,
        actions: SafetyActions | None = None,
        *,
        clock: Callable[[], int] = time.monotonic_ns,
        on_transition: Callable[[SafetyState, SafetyState, str], None] | None = None,
    ) -> None:
        self.config = config or SafetyConfig()
        self._actions = actions
        self._clock = clock
        self._on_transition = on_transition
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
    def engage_pending(self) -> bool:
        return self._pending_since_ns is not None

    @property
    def faults(self) -> dict[str, str]:
        """device id -> "lost" / "stale" for control devices not (yet) back."""
        with self._lock:
            return {device: fault.kind for device, fault in self._faults.items()}

    def set_dead_zones(self, dead_zones: dict[str, float]) -> None:
        """Per-role dead zone widths (normalised units) used by the neutral check."""
        with self._lock:
            self._dead_zones = {role: abs(float(width)) for role, width in dead_zones.items()}

    # ------------------------------------------------------------------ control path
    def filter(
        self,
        frame: ControlFrame,
        submit: Callable[[ControlFrame], None] | None = None,
    ) -> ControlFrame | None:
        """What to send for this frame; None = send nothing.

        ENGAGED: the frame. DISENGAGED, ESTOP: None. FAILSAFE: "land" a centred frame (throttle
        `land_throttle`), "stop" / "disarm" None. Button edges in `frame.actions` ("estop",
        "estop_reset", "engage", "disengage") act first. Given `submit`, the result is passed to
        it under the arbiter's lock, so an e-stop from another thread cannot slip in between the
        decision and the send."""
        effects = _Effects()
        with self._lock:
            now = self._clock()
            for action in frame.actions:
                self._frame_action(action.partition(":")[0], now, effects)
            self._last_frame = frame
            self._observe(frame, now)
            self._advance(now, effects)
            out = self._output(frame)
            if out is None:
                self._sweep(now, effects)
            elif submit is not None:
                submit(out)
        self._run(effects)
        return out

    def tick(self, now_ns: int | None = None) -> None:
        """Timers without new frames: neutral hold of a still stick, engage timeout."""
        effects = _Effects()
        with self._lock:
            now = self._clock() if now_ns is None else now_ns
            if self._last_frame is not None:
                self._observe(self._last_frame, now)
            self._advance(now, effects)
            if self._output_state() is None:
                self._sweep(now, effects)
        self._run(effects)

    # ------------------------------------------------------------------ operator commands
    def request_engage(self) -> EngageResult:
        """Engage now if the neutral check has held, "pending" while it holds, else refused
        with what to fix ("pitch at +0.32, centre it")."""
        effects = _Effects()
        with self._lock:
            result = self._request_engage(self._clock(), effects)
        self._run(effects)
        return result

    def disengage(self, reason: str = "operator") -> None:
        """Stop sending (ENGAGED / FAILSAFE → DISENGAGED). An e-stop stays latched."""
        effects = _Effects()
        with self._lock:
            self._disengage(reason, self._clock(), effects)
        self._run(effects)

    def estop(self, source: str = "operator") -> None:
        """Stop stick commands, force-disarm, park the motion platform; latched until reset.
        Called again while latched, the actions repeat (a second press re-sends the disarm)."""
        effects = _Effects()
        with self._lock:
            self._estop(source, self._clock(), effects)
        self._run(effects)

    def reset_estop(self) -> bool:
        """ESTOP → DISENGAGED; engaging then needs a fresh neutral check. False if not latched."""
        effects = _Effects()
        with self._lock:
            done = self._reset_estop(self._clock(), effects)
        self._run(effects)
        return done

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

    # ------------------------------------------------------------------ internals (locked)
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

    def _request_engage(self, now: int, effects: _Effects) -> EngageResult:
        if self._state is SafetyState.ENGAGED:
            return self._result(EngageResult("engaged", "already engaged"))
        if self._state is SafetyState.ESTOP:
            return self._result(EngageResult("refused", f"{self._reason}: reset the e-stop first"))
        fault = self._fault_text()
        if fault is not None:
            return self._refuse(fault, effects)
        if self._last_frame is not None:
            self._observe(self._last_frame, now)
            if self._neutral_since_ns is None:
                return self._refuse(self._problem, effects)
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
        if self._hold_done(now) and not self._faults:
            self._engage(now, effects)
            self._result(EngageResult("engaged", "neutral check passed"))
        elif now - self._pending_since_ns > int(self.config.engage_timeout_s * 1e9):
            problem = self._problem if self._last_frame is not None else "no control input"
            self._refuse(
                f"not neutral within {self.config.engage_timeout_s:g} s: {problem}", effects
            )

    def _refuse(self, reason: str, effects: _Effects) -> EngageResult:
        self._pending_since_ns = None
        log.warning("engage refused: %s", reason)
        return self._result(EngageResult("refused", reason))

    def _result(self, result: EngageResult) -> EngageResult:
        self.last_engage_result = result
        return result

    def _engage(self, now: int, effects: _Effects) -> None:
        self._pending_since_ns = None
        self._transition(SafetyState.ENGAGED, "neutral check passed", now, effects)

    def _disengage(self, reason: str, now: int, effects: _Effects) -> None:
        self._pending_since_ns = None
        if self._state is SafetyState.ESTOP:
            log.warning("disengage (%s) ignored: e-stop latched, reset it", reason)
            return
        if self._state is SafetyState.DISENGAGED:
            return
        self._transition(SafetyState.DISENGAGED, reason, now, effects)
        self._stop(effects)

    def _estop(self, source: str, now: int, effects: _Effects) -> None:
        actions = self._actions
        if actions is not None:  # stop first: nothing may follow the e-stop on the wire
            effects.calls += [actions.stop_sending, actions.force_disarm, actions.park_motion]
        self._sweep_due = True
        self._pending_since_ns = None
        self._neutral_since_ns = None
        if self._state is not SafetyState.ESTOP:
            self._transition(SafetyState.ESTOP, f"e-stop from {source}", now, effects)
        else:
            log.warning("e-stop from %s while latched: disarm sent again", source)

    def _reset_estop(self, now: int, effects: _Effects) -> bool:
        if self._state is not SafetyState.ESTOP:
            return False
        self._neutral_since_ns = None  # a fresh neutral check, counted from now
        self._transition(SafetyState.DISENGAGED, "e-stop reset", now, effects)
        return True

    def _failsafe(self, reason: str, now: int, effects: _Effects) -> None:
        action = self.config.failsafe_action
        self._neutral_since_ns = None
        self._transition(SafetyState.FAILSAFE, f"{reason}: failsafe {action}", now, effects)
        actions = self._actions
        if actions is None:
            return
        if action == "land":
            effects.calls.append(lambda: actions.set_mode(self.config.land_mode))
            send_frame = getattr(actions, "send_frame", None)
            if send_frame is not None and self._last_frame is not None:
                frame = self._land_frame(self._last_frame, now)
                effects.calls.append(lambda: send_frame(frame))
            else:  # nobody to send the centred frame: never repeat the pilot's last one
                effects.calls.append(actions.stop_sending)
                self._sweep_due = True
        elif action == "stop":
            self._stop(effects)
        else:
            self._stop(effects)
            effects.calls.append(actions.force_disarm)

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

    def _transition(self, new: SafetyState, reason: str, now: int, effects: _Effects) -> None:
        old = self._state
        if old is new:
            self._reason = reason
            return
        self._state = new
        self._reason = reason
        self._t_state_ns = now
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
        if self._on_transition is not None:
            for entry in effects.transitions:
                self._on_transition(entry.old, entry.new, entry.reason)
