"""Link statistics: the LinkStats snapshot and latency percentiles over a window of sends."""

from __future__ import annotations

import math
from dataclasses import dataclass

LATENCY_WINDOW = 2000
# stats() recomputes its figures at most this often (a 60 Hz GUI calls it every frame).
STATS_MAX_AGE_NS = 50_000_000


@dataclass(frozen=True, slots=True)
class LinkStats:
    frames_sent: int = 0
    keepalives_sent: int = 0
    send_rate_hz: float = 0.0
    latency_p50_ms: float | None = None
    latency_p99_ms: float | None = None
    latency_max_ms: float | None = None
    bad_datagrams: int = 0
    link_up: bool = False
    last_error: str = ""
    frames_superseded: int = 0
    frames_stopped: int = 0
    heartbeats_sent: int = 0
    messages_received: int = 0
    vehicle_system_id: int = 0
    signed: bool = False  # MAVLink 2 signing on: unsigned / badly signed input is dropped
    signature_rejects: int = 0  # messages dropped for a missing or bad signature
    acks_ignored: int = 0  # COMMAND_ACKs not addressed to us (another GCS behind a router)
    spoofs_ignored: int = 0  # vehicle-id messages from an address that is not the vehicle's
    frames_unchanged: int = 0  # submitted frames with the same integers as the last datagram
    rate_cap_hz: float = 0.0  # the cap in force (automatic on serial: from the radio budget)
    bytes_per_s: float = 0.0  # everything we sent in the last second
    budget_bytes_per_s: float | None = None  # serial: what we allow ourselves; None: no budget


def percentile_ms(sorted_ns: list[int], q: float) -> float | None:
    """The q-quantile (nearest rank) of sorted nanosecond values, in ms; None when empty."""
    if not sorted_ns:
        return None
    index = min(len(sorted_ns) - 1, max(0, math.ceil(q * len(sorted_ns)) - 1))
    return sorted_ns[index] / 1e6
