"""MAVLink link on real loopback UDP: against the simulated vehicle, and against a raw pymavlink
peer that records exactly what went on the wire (no mocks of the wire)."""

from __future__ import annotations

import functools
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.core.link import (
    LinkError,
    MavlinkLink,
    RcChannelMap,
    SendPolicy,
    manual_control_payload,
    parse_connection,
    rc_override_payload,
    statustext_detail,
)
from app.core.sim.vehicle import SimVehicle
from app.core.types import ControlFrame
from tests.core.vehicle_double import VehicleDouble


def frame(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.0, buttons=0, seq=1) -> ControlFrame:
    return ControlFrame(roll, pitch, yaw, throttle, buttons, time.monotonic_ns(), seq)


def wait_for(condition, timeout: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.005)
    return condition()


# The original raw peer: common dialect, silent unless asked, heartbeats every 0.5 s.
RawPeer = functools.partial(
    VehicleDouble, dialect=mavlink, heartbeat=False, heartbeat_period=0.5, poll_s=0.02
)


@pytest.fixture
def peer():
    p = RawPeer()
    yield p
    p.close()


def make_link(port: int, results=None, **kwargs) -> MavlinkLink:
    on_result = results.append if results is not None else None
    return MavlinkLink(f"udpout:127.0.0.1:{port}", on_result=on_result, **kwargs).start()


@pytest.fixture
def sim():
    vehicle = SimVehicle("udpin:127.0.0.1:0").start()
    yield vehicle
    vehicle.stop()


@pytest.fixture
def sim_link(sim):
    events: list[tuple[str, object]] = []
    link = MavlinkLink(f"udpout:127.0.0.1:{sim.address[1]}")
    link.add_listener(lambda kind, detail: events.append((kind, detail)))  # before any event
    link.start()
    assert wait_for(lambda: link.vehicle().link_up), "vehicle not found"
    yield sim, link, events
    link.close()


# ---------------------------------------------------------------------- pure helpers


def test_manual_control_contract_and_clamping():
    p = manual_control_payload(frame(roll=0.25, pitch=-0.5, yaw=0.75, throttle=0.6, buttons=5))
    assert p == {"x": -500, "y": 250, "z": 600, "r": 750, "buttons": 5}
    p = manual_control_payload(frame(roll=3.0, pitch=float("nan"), throttle=-0.2))
    assert (p["y"], p["x"], p["z"]) == (1000, 0, 0)  # z never negative, NaN never sent
    assert manual_control_payload(frame(throttle=1.7))["z"] == 1000
    assert manual_control_payload(frame(buttons=0x30001))["buttons2"] == 3


def test_rc_override_default_aetr_with_pitch_reversed():
    p = rc_override_payload(frame(roll=0.5, pitch=0.5, throttle=0.25, yaw=-1.0), RcChannelMap())
    assert p == {
        "ch1": 1750,
        "ch2": 1250,  # stick forward = lower PWM, as ArduPilot expects
        "ch3": 1250,
        "ch4": 1000,
        "ch5": 0,  # unused: 0 releases the channel back to the RC radio
        "ch6": 0,
        "ch7": 0,
        "ch8": 0,
    }


def test_bad_settings_say_what_to_write():
    with pytest.raises(LinkError, match="udpin:HOST:PORT"):
        parse_connection("bogus:1")
    with pytest.raises(LinkError, match="expected udpout:HOST:PORT"):
        parse_connection("udpout:127.0.0.1")
    assert parse_connection("/dev/ttyACM0,57600") == ("/dev/ttyACM0", 57600)
    with pytest.raises(LinkError, match="channel 3 given to both"):
        RcChannelMap({"roll": 3, "throttle": 3})
    with pytest.raises(LinkError, match="on-change, fixed"):
        SendPolicy(mode="sometimes")
    with pytest.raises(LinkError, match="protocol"):
        MavlinkLink("udpout:127.0.0.1:1", protocol="sbus")


def test_statustext_detail_reads_after_a_verb():
    assert statustext_detail("Arm: Throttle too high") == "throttle too high"
    assert statustext_detail("PreArm: GPS not healthy") == "gPS not healthy".replace("gPS", "GPS")
    assert statustext_detail("Arming denied: throttle not at zero") == "throttle not at zero"


# ---------------------------------------------------------------------- against the sim vehicle


def test_vehicle_found_and_heartbeats_both_ways(sim_link):
    sim, link, events = sim_link
    state = link.vehicle()
    assert (state.system_id, state.component_id, state.autopilot) == (1, 1, "px4")
    assert state.mode == "STABILIZED" and not state.armed
    assert events[0][0] == "link_up"
    assert wait_for(lambda: sim.counters.gcs_heartbeats >= 1)  # ours reached it
    assert sim.counters.last_heartbeat_from == (255, 190)
    assert wait_for(
        lambda: (
            link.vehicle().lat is not None
            and link.vehicle().t_attitude_ns > 0
            and link.vehicle().battery_voltage is not None
        )
    )
    state = link.vehicle()
    assert state.accel_body is not None and state.accel_body[2] == pytest.approx(-9.81, abs=0.1)
    assert state.battery_voltage and state.battery_voltage > 15
    assert link.stats().vehicle_system_id == 1


def wait_ready(link) -> None:
    """Until the vehicle's SYS_STATUS says ready (start-up checks, manual control arriving)."""
    assert wait_for(lambda: link.vehicle().prearm_ok, 10.0), link.vehicle()


def test_arm_refused_with_throttle_up_accepted_at_zero(sim_link):
    sim, link, _events = sim_link
    link.submit(frame(throttle=0.5))
    assert wait_for(lambda: sim.model.pilot.throttle > 0.4)
    wait_ready(link)
    result = link.arm().wait(3)
    assert not result.ok and "high throttle" in result.text, result.text
    link.submit(frame(throttle=0.0, seq=2))
    assert wait_for(lambda: sim.model.pilot.throttle == 0.0)
    result = link.arm().wait(3)
    assert result.ok and result.text.startswith("arming accepted")
    assert wait_for(lambda: link.vehicle().armed, 2.5)


def test_force_disarm_in_the_air(sim_link):
    sim, link, _events = sim_link
    link.submit(frame())
    wait_ready(link)
    assert link.arm().wait(3).ok
    seq = 0
    deadline = time.monotonic() + 5
    while sim.state().altitude < 1.0 and time.monotonic() < deadline:
        seq += 1
        link.submit(frame(throttle=0.8, seq=seq))
        time.sleep(0.02)
    assert sim.state().altitude >= 1.0
    plain = link.disarm().wait(3)
    assert not plain.ok and "in the air" in plain.text
    forced = link.force_disarm().wait(3)
    assert forced.ok, forced.text
    assert not sim.state().armed
    assert wait_for(lambda: not link.vehicle().armed, 2.5)


def test_set_mode_by_name_and_unknown_mode_lists_the_valid_ones(sim_link):
    sim, link, _events = sim_link
    result = link.set_mode("altctl").wait(3)
    assert result.ok and sim.state().mode == "ALTCTL"
    assert wait_for(lambda: link.vehicle().mode == "ALTCTL", 2.5)
    with pytest.raises(LinkError, match="POSCTL"):
        link.set_mode("HOVERISH")


def test_garbage_on_the_gcs_port_is_counted_and_ignored(sim_link):
    sim, link, _events = sim_link
    address = link.local_address()
    assert address is not None
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk.sendto(b"hello, not mavlink", address)
    junk.sendto(b"\xfd\xff\x00\x00\x00\x01\x01", address)  # a header claiming 255 bytes
    junk.sendto(bytes(range(256)) * 2, address)
    junk.close()
    assert wait_for(lambda: link.stats().bad_datagrams >= 3)
    before_att = link.vehicle().t_attitude_ns
    before_input = sim.counters.manual_control
    link.submit(frame(throttle=0.02))
    assert wait_for(lambda: link.vehicle().t_attitude_ns > before_att)
    assert wait_for(lambda: sim.counters.manual_control > before_input)
    assert link.vehicle().link_up


def test_link_lost_within_1_5_s_of_streamed_telemetry_and_recovered(sim):
    """Issue 19.7: a vehicle that streams telemetry is lost 1.5 s after its last message (not
    3 s after its last heartbeat); the same vehicle back (restarted: its time since boot went
    backwards) is a vehicle change, said once."""
    port = sim.address[1]
    events: list[tuple[float, str]] = []
    link = MavlinkLink(f"udpout:127.0.0.1:{port}")
    # Before start: the first link_up can come within a millisecond of it.
    link.add_listener(lambda kind, _detail: events.append((time.monotonic(), kind)))
    link.start()
    try:
        assert wait_for(lambda: link.vehicle().link_up and link.vehicle().t_attitude_ns > 0)
        # Up for a while, so the restarted one's time since boot is clearly behind it.
        assert wait_for(lambda: sim._boot_ms() > 2500)
        sim.stop()
        killed = time.monotonic()
        assert wait_for(lambda: any(k == "link_lost" for _t, k in events), 4.0)
        lost_at = next(t for t, k in events if k == "link_lost")
        assert 1.0 <= lost_at - killed <= 2.5  # 1.5 s after the last message, generous
        assert not link.vehicle().link_up and not link.stats().link_up
        epoch = link.vehicle().epoch
        revived = SimVehicle(f"udpin:127.0.0.1:{port}").start()
        try:
            assert wait_for(lambda: link.vehicle().link_up, 3.0)
            assert wait_for(lambda: link.vehicle().epoch == epoch + 1, 3.0)
            assert "restarted" in link.vehicle().change_reason
            # The event follows the state change on the receive thread: wait for it.
            assert wait_for(lambda: any(k == "vehicle_changed" for _t, k in events), 3.0)
            kinds = [k for _t, k in events if k in ("link_up", "link_lost", "vehicle_changed")]
            assert kinds == ["link_up", "link_lost", "link_up", "vehicle_changed"]
            assert "heartbeat" in [k for _t, k in events]
        finally:
            revived.stop()
    finally:
        link.close()


# ---------------------------------------------------------------------- against a raw peer


def test_gcs_heartbeat_identity_and_mavlink2_bytes(peer):
    link = make_link(peer.port, system_id=250, component_id=191)
    try:
        assert wait_for(lambda: peer.of_type("HEARTBEAT"))
        beat = peer.of_type("HEARTBEAT")[0]
        assert (beat.type, beat.autopilot) == (mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)
        assert (beat.get_srcSystem(), beat.get_srcComponent()) == (250, 191)
        assert all(data[0] == 0xFD for data in peer.raw())
    finally:
        link.close()


def test_manual_control_values_and_target_follow_the_vehicle(peer):
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(keepalive_hz=0))
    try:
        link.submit(frame(roll=0.25, pitch=-0.5, yaw=0.75, throttle=0.6, buttons=5))
        assert wait_for(lambda: peer.of_type("MANUAL_CONTROL"))
        msg = peer.of_type("MANUAL_CONTROL")[0]
        assert (msg.x, msg.y, msg.z, msg.r, msg.buttons) == (-500, 250, 600, 750, 5)
        assert msg.target == 1  # no vehicle heartbeat yet: the default system id
        assert results[0].outcome == "sent" and results[0].payload["x"] == -500
        assert results[0].t_sent_ns >= results[0].frame.t_event_ns
        # A GCS-type heartbeat is not a vehicle; a quadrotor with system 7 is.
        peer.send(
            peer.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        )
        time.sleep(0.1)
        assert not link.vehicle().link_up
        peer.mav.srcSystem = 7
        peer.send(
            peer.mav.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0x81, 2, 4
            )
        )
        assert wait_for(lambda: link.vehicle().link_up)
        state = link.vehicle()
        assert (state.system_id, state.autopilot, state.mode, state.armed) == (
            7,
            "ardupilot",
            "ALT_HOLD",
            True,
        )
        link.submit(frame(throttle=0.1, seq=2))
        assert wait_for(lambda: len(peer.of_type("MANUAL_CONTROL")) >= 2)
        assert peer.of_type("MANUAL_CONTROL")[-1].target == 7
    finally:
        link.close()


def test_on_change_rate_cap_sends_newest_frame(peer):
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(rate_cap_hz=250, keepalive_hz=0))
    try:
        time.sleep(0.05)
        start = time.monotonic()
        for i in range(100):
            link.submit(frame(roll=i / 100, seq=i))
            time.sleep(0.0001)
        elapsed = time.monotonic() - start
        time.sleep(0.1)
        got = peer.of_type("MANUAL_CONTROL")
        allowed = int(elapsed / 0.004) + 2  # one per 4 ms window, plus the first and the last
        assert 2 <= len(got) <= allowed, (len(got), elapsed)
        assert got[-1].y == 990  # the newest frame, never a stale one
        assert len(results) == 100  # exactly one result per submit
        outcomes = [r.outcome for r in results]
        assert outcomes.count("sent") == len(got)
        assert outcomes.count("superseded") == 100 - len(got)
        assert [r.frame.seq for r in results if r.outcome == "sent"][-1] == 99
        stats = link.stats()
        assert stats.frames_sent == len(got) and stats.frames_superseded == 100 - len(got)
        assert stats.latency_p50_ms is not None
        assert 0 <= stats.latency_p50_ms <= stats.latency_p99_ms <= stats.latency_max_ms
    finally:
        link.close()


def test_keepalive_resends_latest_at_its_rate(peer):
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(keepalive_hz=50))
    try:
        time.sleep(0.05)
        since = time.monotonic_ns()
        link.submit(frame(pitch=0.3))
        time.sleep(1.0)
        rate = link.stats().send_rate_hz
        link.stop_sending()  # then the count on the wire and the link's counters can agree
        elapsed = (time.monotonic_ns() - since) / 1e9
        sent = lambda: link.stats().frames_sent + link.stats().keepalives_sent  # noqa: E731
        assert wait_for(lambda: len(peer.of_type("MANUAL_CONTROL", since)) == sent())
        got = peer.of_type("MANUAL_CONTROL", since)
        assert 25 <= len(got) / elapsed <= 60  # 50 Hz, generous for a loaded CI machine
        assert all(m.x == 300 for m in got)
        assert len(results) == 1  # keepalives are not reported per frame
        stats = link.stats()
        assert stats.frames_sent == 1 and stats.keepalives_sent == len(got) - 1
        assert 25 <= rate <= 60
    finally:
        link.close()


def test_a_change_right_after_a_keepalive_is_not_held_by_the_rate_cap(peer):
    # Cap 5 Hz (200 ms), keepalive 20 Hz (50 ms): 260 ms after the first frame the cap has
    # passed for changes, but a keepalive went out under 50 ms ago. The change goes out at once.
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(rate_cap_hz=5, keepalive_hz=20))
    try:
        time.sleep(0.05)
        link.submit(frame(pitch=0.1, seq=1))
        time.sleep(0.26)
        assert link.stats().keepalives_sent >= 3
        link.submit(frame(pitch=0.9, seq=2))
        assert wait_for(lambda: any(r.frame.seq == 2 for r in results), timeout=1.0)
        second = next(r for r in results if r.frame.seq == 2)
        assert second.outcome == "sent"
        assert second.latency_ns is not None and second.latency_ns < 50e6  # not ~150 ms later
    finally:
        link.close()


def test_fixed_mode_sends_the_latest_at_a_fixed_rate(peer):
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(mode="fixed", fixed_hz=25))
    try:
        time.sleep(0.05)
        since = time.monotonic_ns()
        for i in range(200):  # input at up to 200 Hz for about 1 s
            link.submit(frame(yaw=(i % 10) / 10, seq=i))
            time.sleep(0.005)
        elapsed = (time.monotonic_ns() - since) / 1e9
        got = peer.of_type("MANUAL_CONTROL", since)
        assert 15 <= len(got) / elapsed <= 30, (len(got), elapsed)  # 25 Hz whatever the input
        time.sleep(0.1)
        assert len(results) == 200
        assert {r.outcome for r in results} == {"sent", "superseded"}
    finally:
        link.close()


def test_rc_override_with_a_custom_channel_map(peer):
    link = make_link(
        peer.port,
        protocol="rc-override",
        rc_map={"throttle": 1, "roll": 2, "pitch": 3, "yaw": 4},
        policy=SendPolicy(keepalive_hz=0),
    )
    try:
        link.submit(frame(roll=-1.0, pitch=1.0, throttle=0.75, yaw=0.5))
        assert wait_for(lambda: peer.of_type("RC_CHANNELS_OVERRIDE"))
        msg = peer.of_type("RC_CHANNELS_OVERRIDE")[0]
        chans = (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw, msg.chan5_raw)
        assert chans == (1750, 1000, 1000, 1750, 0)
        assert (msg.target_system, msg.target_component) == (1, 1)
    finally:
        link.close()


def test_stop_sending_silences_pending_and_keepalive(peer):
    results: list = []
    link = make_link(peer.port, results, policy=SendPolicy(rate_cap_hz=5, keepalive_hz=50))
    try:
        link.submit(frame(roll=0.1, seq=1))
        link.submit(frame(roll=0.2, seq=2))  # deferred by the 5 Hz cap
        link.stop_sending()
        time.sleep(0.3)
        # Only frame 1 ever went out: no deferred frame 2, no keepalive repeats of frame 1.
        assert [m.y for m in peer.of_type("MANUAL_CONTROL")] == [100]
        assert [(r.frame.seq, r.outcome) for r in results] == [(1, "sent"), (2, "stopped")]
        link.submit(frame(roll=0.3, seq=3))  # the next submit resumes
        assert wait_for(lambda: peer.of_type("MANUAL_CONTROL")[-1].y == 300)
    finally:
        link.close()


def test_command_without_answer_fails_in_words(peer):
    link = make_link(peer.port, command_retry_s=0.05, command_attempts=3)
    try:
        result = link.arm().wait(2)
        assert not result.ok and result.result is None
        assert "no answer" in result.text and "after 3 tries" in result.text
        assert len(peer.of_type("COMMAND_LONG")) == 3
        early = link.set_mode("LAND").wait(0.1)
        assert not early.ok and "no vehicle heartbeat yet" in early.text
    finally:
        link.close()
