"""The link as real autopilots and radios need it (issue 14): chunked STATUSTEXT, the keepalive
rate at rest measured on the wire, the serial radio budget on a pty pair, and the flight mode
asked for once the vehicle is known. Loopback UDP and a pseudo-terminal; no mocks of the wire."""

from __future__ import annotations

import functools
import os
import select
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.link import MavlinkLink, SendPolicy
from app.core.types import ControlFrame
from tests.core.vehicle_double import VehicleDouble


def wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


def frame(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.0, seq=1) -> ControlFrame:
    return ControlFrame(roll, pitch, yaw, throttle, 0, time.monotonic_ns(), seq)


# Heartbeats as PX4 every 0.25 s by default; `answer(peer, COMMAND_LONG)` scripts the vehicle.
Peer = functools.partial(
    VehicleDouble,
    dialect=mavlink,
    heartbeat=True,
    heartbeat_period=0.25,
    autopilot=mavlink.MAV_AUTOPILOT_PX4,
    base_mode=mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    system_status=mavlink.MAV_STATE_STANDBY,
    poll_s=0.01,
)


@pytest.fixture
def peer():
    p = Peer()
    yield p
    p.close()


def texts(events) -> list[str]:
    return [detail.text for kind, detail in events if kind == "statustext"]


# ---------------------------------------------------------------------- STATUSTEXT chunks


def test_chunked_statustext_is_shown_whole(peer):
    events: list = []
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}")
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        long_text = "Arming denied: Resolve system health failures first"  # 51 characters
        sev = mavlink.MAV_SEVERITY_CRITICAL
        peer.send(peer.mav.statustext_encode(sev, long_text[:50].encode(), 7, 0))
        peer.send(peer.mav.statustext_encode(sev, long_text[50:].encode(), 7, 1))
        peer.send(peer.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, b"Takeoff detected", 0, 0))
        # Out of order: the end first, then the start.
        words = "Preflight Fail: Accel Sensor 0 missing, check the wiring and the mounting"
        peer.send(peer.mav.statustext_encode(sev, words[50:].encode(), 9, 1))
        peer.send(peer.mav.statustext_encode(sev, words[:50].encode(), 9, 0))
        assert wait_for(lambda: len(texts(events)) >= 3)
        assert texts(events) == [long_text, "Takeoff detected", words]
        assert [s.text for s in link.vehicle().statustext] == texts(events)
    finally:
        link.close()


def test_a_lost_last_chunk_is_released_after_the_timeout(peer):
    events: list = []
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}")
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        first = "Arming denied: Resolve system health failures fir"[:50].ljust(50, "s")
        t0 = time.monotonic()
        peer.send(peer.mav.statustext_encode(mavlink.MAV_SEVERITY_CRITICAL, first.encode(), 3, 0))
        time.sleep(0.5)
        assert texts(events) == []  # still waiting for the rest
        assert wait_for(lambda: texts(events), 5.0)
        assert time.monotonic() - t0 >= 0.9  # the 1 s timeout, not earlier
        assert texts(events) == [first]
    finally:
        link.close()


# ---------------------------------------------------------------------- send rate at rest


def test_at_rest_only_the_keepalive_goes_out_on_the_wire(peer):
    results: list = []
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", on_result=results.append).start()
    try:
        assert link.policy.keepalive_hz == 50.0
        # The input loop hands over ~200 frames a second at rest; the floats jitter (sensor
        # noise after shaping) but round to the same integers on the wire.
        start = time.monotonic_ns()
        window = (start + 500_000_000, start + 2_500_000_000)
        seq = 0
        while time.monotonic_ns() < window[1]:
            seq += 1
            jitter = 1e-5 * ((seq * 7919) % 13 - 6)
            link.submit(frame(roll=jitter, pitch=-jitter, yaw=jitter, throttle=0.0001, seq=seq))
            time.sleep(0.005)
        got = peer.of_type("MANUAL_CONTROL", *window)
        rate = len(got) / 2.0
        assert 45.0 <= rate <= 55.0, f"{rate:.1f} Hz on the wire at rest, keepalive is 50"
        assert {(m.x, m.y, m.z, m.r) for m in got} == {(0, 0, 0, 0)}
        assert sum(1 for r in results if r.outcome == "unchanged") >= seq - 5
        stats = link.stats()
        assert stats.frames_sent <= 2 and stats.frames_unchanged >= seq - 5
        # A real change still goes out at once.
        before = len(peer.of_type("MANUAL_CONTROL"))
        link.submit(frame(roll=0.2, seq=seq + 1))
        assert wait_for(lambda: any(m.y == 200 for m in peer.of_type("MANUAL_CONTROL")), 1.0)
        assert results[-1].outcome == "sent" and len(peer.of_type("MANUAL_CONTROL")) > before
    finally:
        link.close()


# ---------------------------------------------------------------------- serial radio budget


class PtyReader:
    """The far end of a pty pair: counts bytes with their arrival times."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.arrivals: list[tuple[int, int]] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            readable, _, _ = select.select([self.fd], [], [], 0.05)
            if readable:
                try:
                    data = os.read(self.fd, 65536)
                except OSError:
                    return
                self.arrivals.append((time.monotonic_ns(), len(data)))

    def bytes_between(self, t0: int, t1: int) -> int:
        return sum(n for t, n in list(self.arrivals) if t0 <= t < t1)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1)


@pytest.mark.parametrize("protocol", ["manual-control", "rc-override"])
def test_serial_57600_stays_within_its_radio_budget(protocol):
    master, slave = os.openpty()
    path = os.ttyname(slave)
    reader = PtyReader(master)
    link = MavlinkLink(f"{path},57600", protocol=protocol).start()
    try:
        budget = 0.5 * 57600 / 10
        assert link.stats().budget_bytes_per_s == budget
        assert link.policy.rate_cap_hz < 250
        # Sticks moving all the time, submitted at ~400 Hz: the link must not exceed its budget.
        start = time.monotonic_ns()
        window = (start + 500_000_000, start + 2_500_000_000)
        seq = 0
        while time.monotonic_ns() < window[1]:
            seq += 1
            link.submit(frame(roll=((seq % 200) - 100) / 100, throttle=(seq % 100) / 100, seq=seq))
            time.sleep(0.0025)
        used = reader.bytes_between(*window) / 2.0
        assert used <= budget, f"{used:.0f} B/s on a 57600 baud line, budget {budget:.0f}"
        assert used >= 0.4 * budget  # and the sticks still get most of what they may use
        stats = link.stats()
        assert stats.bytes_per_s <= budget
    finally:
        link.close()
        reader.close()
        os.close(master)
        os.close(slave)


def test_explicit_rate_cap_overrides_the_radio_budget():
    link = MavlinkLink("/dev/ttyUSB0,57600", policy=SendPolicy(rate_cap_hz=200.0))
    assert link.policy.rate_cap_hz == 200.0 and link.stats().budget_bytes_per_s == 2880.0
    fast = MavlinkLink("/dev/ttyUSB0,921600")
    assert fast.policy.rate_cap_hz > MavlinkLink("/dev/ttyUSB0,57600").policy.rate_cap_hz
    assert MavlinkLink("udpout:127.0.0.1:14550").policy.rate_cap_hz == 250.0
    assert MavlinkLink("udpout:127.0.0.1:14550").stats().budget_bytes_per_s is None


# ---------------------------------------------------------------------- initial flight mode


def _mode_commands(peer: Peer) -> list:
    return [m for m in peer.of_type("COMMAND_LONG") if m.command == mavlink.MAV_CMD_DO_SET_MODE]


def _accept(peer: Peer, msg) -> None:
    peer.send(
        peer.mav.command_ack_encode(
            msg.command, mavlink.MAV_RESULT_ACCEPTED, 0, 0, msg.get_srcSystem(), 190
        )
    )


@pytest.mark.parametrize(
    ("autopilot", "name", "params"),
    [
        (
            mavlink.MAV_AUTOPILOT_PX4,
            "STABILIZED",
            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 7, 0),
        ),
        (
            mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
            "STABILIZE",
            (mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 0, 0),
        ),
    ],
)
def test_manual_throttle_mode_is_asked_for_once_the_vehicle_is_known(autopilot, name, params):
    peer = Peer(autopilot=autopilot, answer=_accept)
    events: list = []
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", initial_mode="manual-throttle")
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    try:
        assert wait_for(lambda: _mode_commands(peer))
        sent = _mode_commands(peer)[0]
        # param1: base mode with CUSTOM_MODE_ENABLED (pymavlink adds more flags for PX4)
        got = (round(sent.param1) & 1, round(sent.param2), round(sent.param3))
        assert got == params
        assert ("mode_request", ("manual-throttle", name)) in events
        assert wait_for(
            lambda: any(
                kind == "command_result" and detail[1].text == f"mode {name} accepted"
                for kind, detail in events
            )
        )
        time.sleep(0.6)  # once, not on every heartbeat (the peer beats every 0.25 s)
        assert len(_mode_commands(peer)) == 1
    finally:
        link.close()
        peer.close()


def test_set_mode_names_per_autopilot_and_unknown_ones_fail_in_words():
    peer = Peer(autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, answer=_accept)
    events: list = []
    link = MavlinkLink(f"udpout:127.0.0.1:{peer.port}", initial_mode="POSCTL")
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        assert wait_for(
            lambda: any(
                kind == "command_result"
                and "mode POSCTL" in detail[1].text
                and "ALT_HOLD" in detail[1].text
                for kind, detail in events
            )
        )
        assert link.set_mode("loiter").wait(3.0).text == "mode LOITER accepted"
        assert round(_mode_commands(peer)[-1].param2) == 5  # ArduCopter LOITER
    finally:
        link.close()
        peer.close()
