"""Who the link believes and whom it talks to (issue 12, cases 3, 7, 8, 9; signing; URL errors).

Real loopback UDP: a raw vehicle socket, strangers and spoofers on their own sockets; no mocks
of the wire. Every test here failed on the link before issue 12."""

from __future__ import annotations

import hashlib
import socket
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.link import (
    FORCE_DISARM_MAGIC,
    LinkError,
    MavlinkLink,
    key_from_bytes,
    read_signing_key,
    validate_connection,
)
from app.core.types import ControlFrame
from tests.core.vehicle_double import VehicleDouble

ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
POSCTL = 3 << 16  # PX4 main mode 3 = POSCTL
LAND = (4 << 16) | (6 << 24)  # PX4 AUTO.LAND
KEY = hashlib.sha256(b"cockpit test key").digest()


def wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


def frame(throttle: float = 0.0, seq: int = 1) -> ControlFrame:
    return ControlFrame(0.1, 0.0, 0.0, throttle, 0, time.monotonic_ns(), seq)


class Vehicle(VehicleDouble):
    """A vehicle-side socket: PX4 heartbeats (armed in POSCTL by default, every 0.2 s) to whoever
    it talks to, records every message it receives. `target` None = answer the first sender
    (udpout link); `key` signs what it sends."""

    def __init__(self, target=None, *, base_mode=ARMED, custom_mode=POSCTL, key=None):
        super().__init__(
            target,
            dialect=mavlink,
            follow_sender=False,
            heartbeat=True,
            heartbeat_period=0.2,
            mav_type=mavlink.MAV_TYPE_QUADROTOR,
            autopilot=mavlink.MAV_AUTOPILOT_PX4,
            base_mode=base_mode,
            custom_mode=custom_mode,
            system_status=mavlink.MAV_STATE_ACTIVE,
            key=key,
            poll_s=0.02,
        )

    def force_disarms(self) -> int:
        return sum(
            1
            for m in self.of_type("COMMAND_LONG")
            if m.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
            and round(m.param2) == FORCE_DISARM_MAGIC
        )


class Spoofer:
    """Another program on the network that claims to be system 1 component 1."""

    def __init__(self, key=None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)

    def send(self, msg, to, *, mavlink1: bool = False) -> None:
        self.sock.sendto(msg.pack(self.mav, force_mavlink1=mavlink1), to)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def flown():
    """A link (udpout) to an armed PX4-like vehicle, the link's events, and the vehicle."""
    vehicle = Vehicle()
    events: list[tuple[str, object]] = []
    link = MavlinkLink(
        f"udpout:127.0.0.1:{vehicle.port}", command_retry_s=0.15, command_attempts=40
    )
    link.add_listener(lambda kind, detail: events.append((kind, detail)))
    link.start()
    assert wait_for(lambda: link.vehicle().link_up and link.vehicle().armed), "no vehicle"
    yield link, vehicle, events
    link.close()
    vehicle.close()


def result_texts(events) -> list[str]:
    return [detail[1].text for kind, detail in events if kind == "command_result"]


def ack(mav, command, result, target_system, target_component):
    return mav.command_ack_encode(command, result, 0, 0, target_system, target_component)


ARM_DISARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
COMMANDS = [
    ("arm", lambda link: link.arm(), ARM_DISARM, "arming"),
    ("disarm", lambda link: link.disarm(), ARM_DISARM, "disarming"),
    ("force_disarm", lambda link: link.force_disarm(), ARM_DISARM, "force disarm"),
    ("set_mode", lambda link: link.set_mode("STABILIZED"), mavlink.MAV_CMD_DO_SET_MODE, "mode"),
]


# ---------------------------------------------------------------------- case 3: acks


@pytest.mark.parametrize("result", [mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_DENIED])
@pytest.mark.parametrize(("name", "call", "command", "verb"), COMMANDS)
def test_an_ack_for_another_gcs_never_ends_our_command(flown, name, call, command, verb, result):
    link, vehicle, events = flown
    handle = call(link)
    assert wait_for(lambda: len(vehicle.of_type("COMMAND_LONG")) >= 1)
    # Behind a router we see the vehicle's ack to another GCS (255/230), and a spoofer's ack
    # addressed to us (255/190) from another address.
    vehicle.send(ack(vehicle.mav, command, result, 255, 230))
    spoofer = Spoofer()
    try:
        spoofer.send(ack(spoofer.mav, command, result, 255, 190), link.local_address())
        spoofer.send(ack(spoofer.mav, command, result, 0, 0), link.local_address(), mavlink1=True)
        sent = len(vehicle.of_type("COMMAND_LONG"))
        assert wait_for(lambda: len(vehicle.of_type("COMMAND_LONG")) >= sent + 3), "retries stop"
    finally:
        spoofer.close()
    assert not handle.done, handle.result
    assert not any(verb in text for text in result_texts(events)), result_texts(events)
    assert wait_for(lambda: link.stats().acks_ignored + link.stats().spoofs_ignored >= 3)
    # The vehicle's own ack to us ends it, in words.
    vehicle.send(ack(vehicle.mav, command, mavlink.MAV_RESULT_DENIED, 255, 190))
    answer = handle.wait(3.0)
    if name == "force_disarm":  # keeps going until accepted or disarmed
        assert not answer.ok and answer.pending
        vehicle.send(ack(vehicle.mav, command, mavlink.MAV_RESULT_ACCEPTED, 255, 190))
        assert handle.wait(3.0).ok
    else:
        assert not answer.ok and "denied" in answer.text and answer.text.startswith(verb)


def test_a_mavlink1_ack_without_targets_counts_only_from_the_vehicle(flown):
    link, vehicle, _events = flown
    handle = link.arm()
    assert wait_for(lambda: len(vehicle.of_type("COMMAND_LONG")) >= 1)
    vehicle.send(ack(vehicle.mav, ARM_DISARM, mavlink.MAV_RESULT_ACCEPTED, 0, 0), mavlink1=True)
    answer = handle.wait(3.0)
    assert answer.ok and answer.text.startswith("arming accepted")


def test_force_disarm_sends_one_datagram_per_call_without_blocking(flown):
    link, vehicle, events = flown
    t0 = time.perf_counter()
    handles = [link.force_disarm() for _ in range(8)]
    elapsed = time.perf_counter() - t0
    assert elapsed < 0.5  # non-blocking; generous for a loaded machine
    assert all(h is handles[0] for h in handles)  # one e-stop in flight, not eight
    assert wait_for(lambda: vehicle.force_disarms() >= 8)
    assert not any("replaced" in text for text in result_texts(events))
    # Only the vehicle's own heartbeat showing disarmed ends it.
    vehicle.base_mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    result = handles[0].wait(3.0)
    assert result.ok and "vehicle reports disarmed" in result.text


# ---------------------------------------------------------------------- case 9: spoofed heartbeats


@pytest.mark.parametrize("mavlink1", [False, True])
def test_a_spoofed_heartbeat_does_not_change_what_is_shown(flown, mavlink1):
    link, _vehicle, _events = flown
    assert link.vehicle().armed and link.vehicle().mode == "POSCTL"
    spoofer = Spoofer()
    try:
        hb = spoofer.mav.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR,
            mavlink.MAV_AUTOPILOT_PX4,
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            LAND,
            mavlink.MAV_STATE_ACTIVE,
        )
        att = spoofer.mav.attitude_encode(0, 1.0, 1.0, 1.0, 0, 0, 0)
        deadline = time.monotonic() + 1.0
        seen: set[tuple[bool, str]] = set()
        while time.monotonic() < deadline:
            spoofer.send(hb, link.local_address(), mavlink1=mavlink1)
            spoofer.send(att, link.local_address(), mavlink1=mavlink1)
            state = link.vehicle()
            seen.add((state.armed, state.mode))
            time.sleep(0.02)
        assert wait_for(lambda: link.stats().spoofs_ignored >= 40)
    finally:
        spoofer.close()
    assert seen == {(True, "POSCTL")}
    assert link.vehicle().roll != pytest.approx(1.0)


# ---------------------------------------------------------------------- case 8: udpin ownership


def test_udpin_sends_only_to_the_vehicle_not_to_every_stranger():
    link = MavlinkLink("udpin:127.0.0.1:0").start()
    strangers: list[socket.socket] = []
    vehicle = None
    try:
        address = link.local_address()
        for i in range(200):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.setblocking(False)
            strangers.append(s)
            if i < 100:  # half before the vehicle is known, half after
                s.sendto(b"\x00garbage %d" % i, address)
        vehicle = Vehicle(target=address)
        assert wait_for(lambda: link.vehicle().link_up), "vehicle not found"
        for i, s in enumerate(strangers[100:]):
            s.sendto(b"\xfd\x09garbage %d" % i, address)
        assert wait_for(lambda: link.stats().bad_datagrams >= 150, 5.0)
        for n in range(50):
            link.submit(frame(throttle=n / 100, seq=n + 1))
            time.sleep(0.004)
        assert wait_for(lambda: len(vehicle.of_type("MANUAL_CONTROL")) >= 40, 5.0)
        assert wait_for(lambda: len(vehicle.of_type("HEARTBEAT")) >= 1, 3.0)
        leaked = 0
        for s in strangers:
            while True:
                try:
                    s.recv(4096)
                    leaked += 1
                except BlockingIOError:
                    break
        assert leaked == 0, f"{leaked} datagrams went to strangers"
    finally:
        link.close()
        if vehicle is not None:
            vehicle.close()
        for s in strangers:
            s.close()


# ---------------------------------------------------------------------- case 7: port in use


def test_a_udpin_port_taken_by_another_program_is_refused():
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as pymavlink binds
    other.bind(("127.0.0.1", 0))
    port = other.getsockname()[1]
    try:
        with pytest.raises(LinkError, match=f"port {port} is already in use by another program"):
            MavlinkLink(f"udpin:127.0.0.1:{port}").start()
    finally:
        other.close()
    # And once we hold the port, a later pymavlink-style (SO_REUSEADDR) program cannot share it.
    link = MavlinkLink(f"udpin:127.0.0.1:{port}").start()
    try:
        second = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        second.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        with pytest.raises(OSError):
            second.bind(("127.0.0.1", port))
        second.close()
        with pytest.raises(LinkError, match="already in use"):
            MavlinkLink(f"udpin:127.0.0.1:{port}").start()
    finally:
        link.close()


# ---------------------------------------------------------------------- signing


def test_signed_link_signs_and_ignores_unsigned_or_badly_signed_input():
    vehicle = Vehicle(key=KEY)
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.port}", signing_key=KEY).start()
    try:
        assert wait_for(lambda: link.vehicle().link_up and link.vehicle().armed)
        assert wait_for(lambda: len(vehicle.of_type("HEARTBEAT")) >= 1)
        assert all(m._signed for m in vehicle.messages()), "the link must sign what it sends"
        stats = link.stats()
        assert stats.signed
        # Unsigned and wrongly signed "disarmed in LAND" from the vehicle's own address.
        unsigned = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        wrong = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        wrong.signing.secret_key = hashlib.sha256(b"another key").digest()
        wrong.signing.sign_outgoing = True
        wrong.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        seen: set[bool] = set()
        for _ in range(20):
            for mav in (unsigned, wrong):
                hb = mav.heartbeat_encode(
                    mavlink.MAV_TYPE_QUADROTOR,
                    mavlink.MAV_AUTOPILOT_PX4,
                    mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    LAND,
                    mavlink.MAV_STATE_ACTIVE,
                )
                vehicle.sock.sendto(hb.pack(mav), vehicle.peer)
            seen.add(link.vehicle().armed)
            time.sleep(0.02)
        assert wait_for(lambda: link.stats().signature_rejects >= 40)
        assert seen == {True} and link.vehicle().mode == "POSCTL"
    finally:
        link.close()
        vehicle.close()


def test_unsigned_vehicle_is_not_believed_by_a_signed_link():
    vehicle = Vehicle()
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.port}", signing_key=KEY).start()
    try:
        assert wait_for(lambda: link.stats().signature_rejects >= 3)
        assert not link.vehicle().link_up
    finally:
        link.close()
        vehicle.close()


def test_signing_key_file_raw_or_passphrase(tmp_path):
    raw = bytes(range(32))
    (tmp_path / "raw.key").write_bytes(raw)
    assert read_signing_key(tmp_path / "raw.key") == raw
    (tmp_path / "pass.key").write_text("correct horse battery staple\n")
    expected = hashlib.sha256(b"correct horse battery staple").digest()
    assert read_signing_key(tmp_path / "pass.key") == expected
    assert key_from_bytes(b"  correct horse battery staple ") == expected
    (tmp_path / "empty.key").write_text("\n")
    with pytest.raises(LinkError, match=r"empty\.key.*empty"):
        read_signing_key(tmp_path / "empty.key")
    with pytest.raises(LinkError, match=r"missing\.key"):
        read_signing_key(tmp_path / "missing.key")
    with pytest.raises(LinkError, match="32 bytes"):
        MavlinkLink("udpout:127.0.0.1:14550", signing_key=b"short")


# ---------------------------------------------------------------------- URL errors


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("foo", "unknown kind"),
        ("bogus:1", "unknown kind 'bogus:'"),
        ("udpin:999.1.1.1:99999", "port 99999 is out of range 1..65535"),
        ("udpin:999.1.1.1:99999", "address 999.1.1.1 is not a valid IPv4 address"),
        ("udpin:999.1.1.1:14550", "address 999.1.1.1 is not a valid IPv4 address"),
        ("udpout:127.0.0.1:0", "port 0 is out of range"),
        ("udpout:127.0.0.1:x", "port 'x' is not a number"),
        ("tcp:bad_host:5760", "not a host name"),
        ("udpout:127.0.0.1", "expected udpout:HOST:PORT"),
        ("/dev/ttyUSB0,fast", "baud 'fast' is not a number"),
    ],
)
def test_url_errors_say_what_is_wrong(url, words):
    problem = validate_connection(url)
    assert problem is not None and words in problem
    assert "could not open" not in problem
    with pytest.raises(LinkError) as raised:
        MavlinkLink(url)
    assert str(raised.value) == problem


@pytest.mark.parametrize(
    "url",
    ["udpin:0.0.0.0:14550", "udpin:127.0.0.1:0", "udpout:localhost:14550", "/dev/ttyUSB0,57600"],
)
def test_good_urls_pass_validation(url):
    assert validate_connection(url) is None
