"""A pilot who holds everything at rest (sticks centred, throttle closed, pedals centred),
reporting at 125 Hz like the demo pilot's devices: what the authority's arm interlock needs
(engaged, throttle at zero, sticks streaming) for GUI tests that arm the built-in vehicle."""

from __future__ import annotations

import random
import time
from dataclasses import replace

from app.core.engine import CockpitCore
from app.core.input.demo import (
    DEMO_PEDALS,
    DEMO_STICK,
    DEMO_THROTTLE,
    DemoClock,
    DemoDeviceSource,
    DemoPilot,
    Pose,
    pedals_raw,
    stick_raw,
    throttle_raw,
)
from app.core.types import SafetyState

REST = Pose()


def parked_sources(rate_hz: float = 125.0) -> list[DemoDeviceSource]:
    timebase = DemoClock(rate_hz, time.monotonic_ns)
    pilot = DemoPilot(rate_hz)  # its poses are ignored: every report is the rest pose
    return [
        DemoDeviceSource(
            info, lambda _pose, raw=raw: raw(REST), timebase, random.Random(name), pilot
        )
        for name, info, raw in (
            ("stick", DEMO_STICK, stick_raw),
            ("throttle", DEMO_THROTTLE, throttle_raw),
            ("pedals", DEMO_PEDALS, pedals_raw),
        )
    ]


def parked_factory(config) -> CockpitCore:
    """`MainWindow(core_factory=...)`: a core with the parked pilot as its devices."""
    core = CockpitCore(replace(config, sources=[]))
    start = core.start

    def start_with_pilot() -> None:
        start()
        for source in parked_sources():
            core.add_source(source)

    core.start = start_with_pilot
    return core


def engage_and_arm(core, qtbot, timeout_ms: int = 8000) -> None:
    """Engage (neutral check) and arm through the authority; waits for the heartbeat's armed."""
    qtbot.waitUntil(lambda: core.snapshot().vehicle.link_up, timeout=timeout_ms)
    qtbot.waitUntil(lambda: len(core.snapshot().devices) == 3, timeout=timeout_ms)
    qtbot.waitUntil(
        lambda: core.engage().ok or core.snapshot().safety_state is SafetyState.ENGAGED,
        timeout=timeout_ms,
    )
    qtbot.waitUntil(lambda: core.snapshot().safety_state is SafetyState.ENGAGED, timeout=timeout_ms)
    result = core.arm()
    assert result.ok, result.reason
    qtbot.waitUntil(lambda: core.snapshot().vehicle.armed, timeout=timeout_ms)
