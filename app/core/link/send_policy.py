"""When stick commands go on the wire: the SendPolicy settings and the SendSchedule that makes
the send / defer / keepalive / fixed-tick decisions.

SendSchedule is pure state: the caller passes the time and holds one lock around every call
(the link's condition variable), so the decisions are testable without a socket."""

from __future__ import annotations

import math
from dataclasses import dataclass

from app.core.link.errors import LinkError
from app.core.types import ControlFrame

SEND_MODES = ("on-change", "fixed")


@dataclass(frozen=True, slots=True)
class SendPolicy:
    """When stick commands go on the wire.

    "on-change": send each new frame at once unless the previous send was less than
    1/rate_cap_hz ago (then the newest frame goes out at that deadline); resend the latest frame
    at keepalive_hz while nothing changes (0 = no keepalive). "fixed": the latest frame at
    exactly fixed_hz (QGroundControl's default is 25 Hz)."""

    mode: str = "on-change"
    rate_cap_hz: float = 250.0
    keepalive_hz: float = 50.0
    fixed_hz: float = 25.0

    def __post_init__(self) -> None:
        if self.mode not in SEND_MODES:
            raise LinkError(f"send mode {self.mode!r} unknown: use one of {', '.join(SEND_MODES)}")
        if not (self.rate_cap_hz > 0 and math.isfinite(self.rate_cap_hz)):
            raise LinkError(f"rate cap {self.rate_cap_hz} Hz: must be a positive number")
        if not (self.keepalive_hz >= 0 and math.isfinite(self.keepalive_hz)):
            raise LinkError(f"keepalive {self.keepalive_hz} Hz: must be 0 (off) or positive")
        if self.mode == "fixed" and not (self.fixed_hz > 0 and math.isfinite(self.fixed_hz)):
            raise LinkError(f"fixed rate {self.fixed_hz} Hz: must be a positive number")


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
        self.cap_ns = int(1e9 / policy.rate_cap_hz)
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

    def submit(self, frame: ControlFrame, now: int) -> tuple[bool, ControlFrame | None, bool]:
        """A new frame: (send it now, the pending frame it superseded, wake the timer)."""
        if self.fixed_ns:
            superseded, self.pending = self.pending, frame
            wake = self.next_tick_ns == 0
            if wake:
                self.next_tick_ns = now
            return False, superseded, wake
        if self.pending is None and now - self.last_change_ns >= self.cap_ns:
            # reserve the slot: concurrent submits defer
            self.last_send_ns = self.last_change_ns = now
            return True, None, False
        superseded, self.pending = self.pending, frame
        self.pending_deadline_ns = self.last_change_ns + self.cap_ns
        return False, superseded, True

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
                self.last_send_ns = self.last_change_ns = now
        elif (
            self.keepalive_ns
            and self.last_sent is not None
            and now - self.last_send_ns >= self.keepalive_ns
        ):
            out.append(Due(self.last_sent, True, self.gen))
            self.last_send_ns = now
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
