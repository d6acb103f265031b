"""Issue 24: a steady hand is not a stale device, and the input thread never spins.

evdev reports only changes: a stick held against its stop sends nothing for as long as it is
held, and the kernel says when the device is gone. Only a source that can stall without telling
us (a stream such as `evemu:-`) is called stale for silence while deflected. Both cases run the
whole core (input loop, pipeline, authority, link) on loopback; the CPU guards are generous
sanity bounds (the targets live in benchmarks/cpu.py)."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

from app.core.engine import CockpitCore, CoreConfig
from app.core.input.evemu import EvemuSource
from app.core.types import SafetyState
from tests.core.test_engine import Cockpit, wait_until
from tests.core.vehicle_double import VehicleDouble

FIXTURES = Path(__file__).parents[1] / "fixtures"
HELD_X = 680  # of 0..1023: a steady bank to the right


def test_a_deflection_held_10_s_on_an_evdev_device_stays_engaged_and_keeps_being_sent():
    vehicle = VehicleDouble()
    c = Cockpit(mavlink=f"udpout:127.0.0.1:{vehicle.port}")
    try:
        assert wait_until(lambda: c.core.link.vehicle().link_up, 5.0), "no vehicle heartbeat"
        c.send(c.stick, x=512, y=512, rz=128, throttle=255)
        c.send(c.pedals, z=512)
        assert wait_until(lambda: c.core.snapshot().frame is not None, 5.0), "no frame"
        answers = []
        assert wait_until(
            lambda: answers.append(c.core.engage()) or c.core.safety.state is SafetyState.ENGAGED,
            5.0,
            step=0.2,
        ), (c.core.safety.reason, answers[-3:])
        c.send(c.stick, x=HELD_X)  # ...and then nothing: the hand holds the bank
        assert wait_until(lambda: c.core.snapshot().frame.roll > 0.2, 2.0)
        held_from = time.monotonic_ns()
        cpu0, wall0 = time.process_time(), time.monotonic()
        states = set()
        while time.monotonic() - wall0 < 10.0:
            states.add(c.core.safety.state)
            time.sleep(0.05)  # sampling the state as a pilot's glance would
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        assert states == {SafetyState.ENGAGED}, c.core.safety.reason
        sent = vehicle.of_type("MANUAL_CONTROL", since_ns=held_from + 500_000_000)
        assert len(sent) >= 9.5 * 25, f"only {len(sent)} MANUAL_CONTROL in 9.5 s of holding"
        rolls = {m.y for m in sent}
        assert len(rolls) == 1 and rolls.pop() > 200, "the held roll is what keeps going out"
        # The whole process (core, link, the vehicle double, this loop): a spinning input
        # thread alone took 100 % of a core.
        assert cpu < 0.5, f"{cpu:.0%} of a core while a stick is held still"
    finally:
        c.close()
        vehicle.close()


class _Stream:
    """A live `evemu:-` stream of the Extreme 3D Pro fixture's device: header, then reports."""

    def __init__(self) -> None:
        text = (FIXTURES / "logitech-extreme-3d-pro.evemu").read_text()
        header = "".join(line for line in text.splitlines(keepends=True) if line[:2] != "E:")
        self.read_fd, self.write_fd = os.pipe()
        os.write(self.write_fd, header.encode())
        self.source = EvemuSource(self.read_fd, name="-")
        self.t_s = 0.0

    def report(self, **axes: int) -> None:
        codes = {"x": 0x00, "y": 0x01, "rz": 0x05, "throttle": 0x06}
        self.t_s += 0.01
        stamp = f"{self.t_s:.6f}"
        lines = [f"E: {stamp} 0003 {codes[k]:04x} {v:04d}\n" for k, v in axes.items()]
        os.write(self.write_fd, "".join([*lines, f"E: {stamp} 0000 0000 0000\n"]).encode())

    def close(self) -> None:
        os.close(self.write_fd)


def test_a_stalled_stream_while_deflected_goes_to_the_failsafe_within_its_threshold():
    stale_after = 0.5
    core = CockpitCore(CoreConfig(sources=[], stale_after_s=stale_after, failsafe_action="land"))
    core.start()
    stream = _Stream()
    core.add_source(stream.source)
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        assert wait_until(lambda: core.link.vehicle().link_up, 5.0), "no vehicle heartbeat"
        stream.report(x=512, y=512, rz=128, throttle=255)  # centred, throttle closed
        assert wait_until(lambda: core.snapshot().frame is not None, 5.0), "no frame"
        answers = []
        assert wait_until(
            lambda: answers.append(core.engage()) or core.safety.state is SafetyState.ENGAGED,
            5.0,
            step=0.2,
        ), (core.safety.reason, answers[-3:])
        # Centred and silent well past the threshold: fine, and the input thread sleeps.
        cpu0, wall0 = time.process_time(), time.monotonic()
        assert not wait_until(lambda: core.safety.state is not SafetyState.ENGAGED, 3 * stale_after)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - wall0)
        assert cpu < 0.5, f"{cpu:.0%} of a core with a silent centred stream"
        stream.report(x=HELD_X)  # deflected, and then the stream stalls
        deflected = time.monotonic()
        assert wait_until(lambda: core.safety.state is SafetyState.FAILSAFE, stale_after + 2.0)
        took = time.monotonic() - deflected
        assert took >= stale_after * 0.9, f"failsafe after {took:.2f} s, before the threshold"
        assert "stale" in core.safety.reason
        snap = core.snapshot()
        assert (snap.frame.roll, snap.frame.pitch) == (0.0, 0.0)  # the land frame goes out
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
        stream.close()
