"""When stick commands go on the wire: the SendPolicy settings and the SendSchedule that makes
the send / defer / keepalive / fixed-tick decisions.

SendSchedule is pure state: the caller passes the time and holds one lock around every call
(the link's condition variable), so the decisions are testable without a socket."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from app.core.link.errors import LinkError
from app.core.types import ControlFrame

SEND_MODES = ("on-change", "fixed")
DEFAULT_RATE_CAP_HZ = 250.0  # network links; serial links derive theirs from the baud rate
# On a serial link (a telemetry radio, half duplex on the air) everything we send may use this
# share of the line's bytes per second (baud / 10: 8N1); the rest is left for telemetry.
RADIO_SHARE = 0.5
HEARTBEAT_BYTES_PER_S = 21.0  # our 1 Hz GCS HEARTBEAT (MAVLink 2, unsigned)
COMMAND_RESERVE_BYTES_PER_S = 10 * 45.0  # room for ~10 COMMAND_LONG/s (e-stop repeats)


@dataclass(frozen=True, slots=True)
class SendPolicy:
    """When stick commands go on the wire.

    "on-change": send each frame whose wire payload (the integers) changed at once unless the
    previous change was sent less than 1/rate_cap_hz ago (then the newest frame goes out at that
    deadline); resend the latest frame at keepalive_hz while nothing changes (0 = no keepalive).
    "fixed": the latest frame at exactly fixed_hz (QGroundControl's default is 25 Hz).
    rate_cap_hz None = automatic: 250 Hz on a network link, the radio budget on a serial one
    (see `radio_budget`)."""

    mode: str = "on-change"
    rate_cap_hz: float | None = None
    keepalive_hz: float = 50.0
    fixed_hz: float = 25.0

    def __post_init__(self) -> None:
        if self.mode not in SEND_MODES:
            raise LinkError(f"send mode {self.mode!r} unknown: use one of {', '.join(SEND_MODES)}")
        if self.rate_cap_hz is not None and not (
            self.rate_cap_hz > 0 and math.isfinite(self.rate_cap_hz)
        ):
            raise LinkError(f"rate cap {self.rate_cap_hz} Hz: must be a positive number")
        if not (self.keepalive_hz >= 0 and math.isfinite(self.keepalive_hz)):
            raise LinkError(f"keepalive {self.keepalive_hz} Hz: must be 0 (off) or positive")
        if self.mode == "fixed" and not (self.fixed_hz > 0 and math.isfinite(self.fixed_hz)):
            raise LinkError(f"fixed rate {self.fixed_hz} Hz: must be a positive number")


def radio_budget(baud: int) -> float:
    """Bytes per second we may send on a serial line of `baud` (RADIO_SHARE of baud / 10)."""
    return RADIO_SHARE * baud / 10.0


def fit_to_budget(policy: SendPolicy, budget_bytes_per_s: float, frame_bytes: int) -> SendPolicy:
    """An automatic policy whose stick datagrams, heartbeats and a command reserve fit in the
    budget: cap = what is left / bytes per datagram; the keepalive at most half of it (a change
    right after a keepalive may follow it) and a fixed rate at most the cap."""
    left = budget_bytes_per_s - HEARTBEAT_BYTES_PER_S - COMMAND_RESERVE_BYTES_PER_S
    cap = max(1.0, min(DEFAULT_RATE_CAP_HZ, left / frame_bytes))
    return replace(
        policy,
        rate_cap_hz=cap,
        keepalive_hz=min(policy.keepalive_hz, cap / 2),
        fixed_hz=min(policy.fixed_hz, cap),
    )


@dataclass(frozen=True, slots=True)
class Due:
    """A stick datagram the timer must send now: the frame, whether it is a repeat, and the
    stop generation it was decided in (a stop_sending() since then cancels it)."""

    frame: ControlFrame
    keepalive: bool
    gen: int


class SendSchedule:
    """The policy's state: the pending (deferred) frame, the last frame sent, and the times
    of the last send, the last change and the next fixed tick. Not thread-safe by itself."""

    def __init__(self, policy: SendPolicy) -> None:
        self.policy = policy
        self.cap_ns = int(1e9 / (policy.rate_cap_hz or DEFAULT_RATE_CAP_HZ))
        self.keepalive_ns = int(1e9 / policy.keepalive_hz) if policy.keepalive_hz else 0
        self.fixed_ns = int(1e9 / policy.fixed_hz) if policy.mode == "fixed" else 0
        self.pending: ControlFrame | None = None
        self.pending_deadline_ns = 0
        self.last_sent: ControlFrame | None = None  # what keepalive / fixed ticks repeat
        self.last_send_ns = 0  # any stick datagram (keepalive timing)
        # A datagram carrying a new frame: the rate cap counts these only, so a keepalive never
        # makes the next real change wait for the cap period.
        self.last_change_ns = 0
        self.next_tick_ns = 0
        self.gen = 0  # bumped by stop(): decisions taken before it are void
        # What goes on the wire (the integer payload) of the last frame decided for sending and
        # of the pending one: "changed" means a different datagram, not different floats.
        self.last_key: object = None
        self.pending_key: object = None

    def retune(self, policy: SendPolicy) -> None:
        """Take a new cap / keepalive / fixed rate (the radio budget refitted to bigger
        datagrams); what is pending and what was sent stay."""
        self.policy = policy
        self.cap_ns = int(1e9 / (policy.rate_cap_hz or DEFAULT_RATE_CAP_HZ))
        self.keepalive_ns = int(1e9 / policy.keepalive_hz) if policy.keepalive_hz else 0
        self.fixed_ns = int(1e9 / policy.fixed_hz) if policy.mode == "fixed" else 0
        if self.pending is not None:
            self.pending_deadline_ns = self.last_change_ns + self.cap_ns

    def submit(
        self, frame: ControlFrame, now: int, key: object = None
    ) -> tuple[str, ControlFrame | None, bool]:
        """A new frame whose wire payload is `key`: (what to do, the pending frame it superseded,
        wake the timer). What to do: "send" now, "defer" (pending until the cap allows) or
        "unchanged" (on-change: the same datagram as the last one; the keepalive repeats it)."""
        if self.fixed_ns:
            superseded, self.pending = self.pending, frame
            wake = self.next_tick_ns == 0
            if wake:
                self.next_tick_ns = now
            return "defer", superseded, wake
        if self.pending is None and key is not None and key == self.last_key:
            self.last_sent = frame if self.last_sent is not None else None
            return "unchanged", None, False
        if self.pending is None and now - self.last_change_ns >= self.cap_ns:
            # reserve the slot: concurrent submits defer
            self.last_send_ns = self.last_change_ns = now
            self.last_key = key
            return "send", None, False
        superseded, self.pending = self.pending, frame
        self.pending_key = key
        self.pending_deadline_ns = self.last_change_ns + self.cap_ns
        return "defer", superseded, True

    def due(self, now: int) -> list[Due]:
        """What the timer sends at `now`: a deferred frame, a keepalive or a fixed tick."""
        out: list[Due] = []
        if self.fixed_ns:
            if self.next_tick_ns and now >= self.next_tick_ns:
                if self.pending is not None:
                    out.append(Due(self.pending, False, self.gen))
                    self.pending = None
                elif self.last_sent is not None:
                    out.append(Due(self.last_sent, True, self.gen))
                self.next_tick_ns += self.fixed_ns
                if self.next_tick_ns < now:  # fell behind: keep the period, skip ticks
                    self.next_tick_ns = now + self.fixed_ns
        elif self.pending is not None:
            if now >= self.pending_deadline_ns:
                out.append(Due(self.pending, False, self.gen))
                self.pending = None
                self.last_key = self.pending_key
                self.last_send_ns = self.last_change_ns = now
        elif (
            self.keepalive_ns
            and self.last_sent is not None
            and now - self.last_send_ns >= self.keepalive_ns
        ):
            out.append(Due(self.last_sent, True, self.gen))
            # Keep the keepalive on its grid when the timer wakes a little late, so the rate at
            # rest is the stated one; after a long stall start afresh.
            late = now - self.last_send_ns - self.keepalive_ns
            self.last_send_ns = now - late if late < self.keepalive_ns else now
        return out

    def sent(self, frame: ControlFrame, gen: int) -> None:
        """A frame went on the wire: keepalives and fixed ticks repeat it (unless stopped)."""
        if gen == self.gen:
            self.last_sent = frame

    def stop(self) -> ControlFrame | None:
        """Forget everything to send; returns the pending frame that is dropped."""
        self.gen += 1
        dropped, self.pending = self.pending, None
        self.last_sent = None
        self.last_key = self.pending_key = None
        self.next_tick_ns = 0
        return dropped

    def wake_ns(self, now: int, max_wait_ns: int) -> int:
        """When the timer must look again at the latest."""
        wake = now + max_wait_ns
        if self.fixed_ns and self.next_tick_ns:
            wake = min(wake, self.next_tick_ns)
        elif self.pending is not None:
            wake = min(wake, self.pending_deadline_ns)
        elif self.keepalive_ns and self.last_sent is not None:
            wake = min(wake, self.last_send_ns + self.keepalive_ns)
        return wake
