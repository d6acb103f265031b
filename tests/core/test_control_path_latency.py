"""What issue 23 changed on the control path, as behaviour: start-up settles the heap (no full
collection over start-up's objects later), and keepalives re-pack the last frame's message
instead of encoding it again — each repeat still a valid datagram with its own sequence number,
and a new frame's values in every repeat after it. The speed targets live in
benchmarks/latency.py; nothing here is timed."""

from __future__ import annotations

import functools
import gc
import time
import weakref

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.core.engine import settle_heap
from app.core.link import MavlinkLink, SendPolicy
from app.core.types import ControlFrame
from tests.core.vehicle_double import VehicleDouble

RawPeer = functools.partial(
    VehicleDouble, dialect=mavlink, heartbeat=False, heartbeat_period=0.5, poll_s=0.02
)


class _Node:
    """A GC-tracked object that can sit in a reference cycle and be watched by a weakref."""

    def __init__(self) -> None:
        self.other: object = None


def wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


@pytest.fixture
def thawed():
    """settle_heap() freezes the whole test process's heap: give it back afterwards."""
    yield
    gc.unfreeze()
    gc.collect()


@pytest.fixture
def peer():
    p = RawPeer()
    yield p
    p.close()


def _cycle() -> weakref.ref:
    a, b = _Node(), _Node()
    a.other, b.other = b, a
    return weakref.ref(a)


# ---------------------------------------------------------------------- the heap at start-up


def test_settle_heap_collects_garbage_and_freezes_what_lives(thawed):
    dead = _cycle()  # unreachable already, held only by its own cycle
    alive = _Node()
    alive.other = alive
    settle_heap()
    assert dead() is None, "a cycle that was garbage at start-up must be collected, not frozen"
    assert gc.get_freeze_count() > 0
    assert not any(o is alive for o in gc.get_objects()), "a live object must be frozen"


def test_settle_heap_again_frees_what_the_last_call_froze(thawed):
    # A reconnect replaces the core: what the first call froze and is garbage since must go.
    holder = [_Node()]
    holder[0].other = holder[0]
    watched = weakref.ref(holder[0])
    settle_heap()
    holder.clear()  # now only its own cycle holds it, inside the frozen generation
    gc.collect()
    assert watched() is not None, "frozen: an ordinary collection must not reach it"
    settle_heap()
    assert watched() is None


# ---------------------------------------------------------------------- keepalive repeats


def _frame(seq: int, **values: float) -> ControlFrame:
    v = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "throttle": 0.0, **values}
    return ControlFrame(v["roll"], v["pitch"], v["yaw"], v["throttle"], 0, time.monotonic_ns(), seq)


def test_keepalives_are_valid_datagrams_each_with_its_own_sequence_number(peer):
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", policy=SendPolicy(keepalive_hz=50)).start()
    try:
        since = time.monotonic_ns()
        link.submit(_frame(1, pitch=0.3, roll=-0.2, throttle=0.4))
        # The double parses with pymavlink: a repeat with a stale CRC would be BAD_DATA.
        assert wait_for(lambda: len(peer.of_type("MANUAL_CONTROL", since)) >= 6)
        link.stop_sending()
        got = peer.of_type("MANUAL_CONTROL", since)
        assert all((m.x, m.y, m.z, m.r) == (300, -200, 400, 0) for m in got)
        seqs = [m.get_seq() for m in got]
        assert len(set(seqs)) == len(seqs), f"repeats reused a sequence number: {seqs}"
        assert link.stats().keepalives_sent >= len(got) - 1 >= 5
    finally:
        link.close()


def test_keepalives_after_a_new_frame_carry_the_new_frame(peer):
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", policy=SendPolicy(keepalive_hz=50)).start()
    try:
        link.submit(_frame(1, pitch=0.3))
        assert wait_for(lambda: link.stats().keepalives_sent >= 3)
        link.submit(_frame(2, pitch=-0.6, yaw=0.25))
        since = time.monotonic_ns()
        keepalives = link.stats().keepalives_sent
        assert wait_for(lambda: link.stats().keepalives_sent >= keepalives + 3)
        assert wait_for(lambda: len(peer.of_type("MANUAL_CONTROL", since)) >= 3)
        link.stop_sending()
        got = peer.of_type("MANUAL_CONTROL", since)
        # The first may be a repeat of frame 1 the timer had decided just before frame 2 came.
        assert len(got) >= 3 and all((m.x, m.r) == (-600, 250) for m in got[1:])
    finally:
        link.close()
