"""Simulated vehicle: deterministic physics and flight logic, and its MAVLink endpoint
(driven by a raw pymavlink GCS on loopback, not by our link)."""

from __future__ import annotations

import collections
import itertools
import math
import random
import socket
import struct
import time
import types

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.core.sim.vehicle import (
    ALTCTL,
    LAND,
    LOITER,
    POSCTL,
    STABILIZED,
    TAKEOFF,
    TELEMETRY_DATAGRAM_MAX,
    SimParams,
    SimVehicle,
    SimVehicleModel,
)

NAN = float("nan")


def wait_for(predicate, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return bool(predicate())


def fly(model: SimVehicleModel, seconds: float, **sticks: float) -> None:
    """Hold the sticks for `seconds`, refreshing the input at 50 Hz like a GCS would."""
    pilot = model.pilot
    values = {
        "pitch": pilot.pitch,
        "roll": pilot.roll,
        "throttle": pilot.throttle,
        "yaw": pilot.yaw,
    }
    values.update(sticks)
    for _ in range(round(seconds * 50)):
        model.set_pilot_input(**values)
        model.step(0.02)


def ready(model: SimVehicleModel) -> SimVehicleModel:
    """Neutral sticks streaming until the model's own pre-arm bit says ready (its start-up
    checks take `checks_s` of model time), as a GCS waits for it."""
    for _ in range(1000):
        if model.prearm_ok():
            return model
        fly(model, 0.02, throttle=0.0)
    raise AssertionError(f"not ready after {model.t:.1f} s of model time")


def airborne(altitude: float = 3.0) -> SimVehicleModel:
    model = ready(SimVehicleModel())
    assert model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED
    while model.pos[2] > -altitude:
        fly(model, 0.1, throttle=0.75)
    fly(model, 1.0, throttle=0.5)
    return model


def test_sits_on_the_ground_and_never_falls_through():
    model = SimVehicleModel()
    fly(model, 2.0, throttle=0.0)
    s = model.snapshot()
    assert s.down == 0.0 and s.landed and not s.armed
    assert s.accel_body[2] == pytest.approx(-9.80665, abs=0.01)  # IMU at rest reads -g
    model.arm()
    fly(model, 2.0, throttle=0.3)  # below hover: stays down
    assert model.snapshot().down == 0.0


def test_climbs_with_throttle_above_hover():
    model = ready(SimVehicleModel())
    assert model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED
    fly(model, 2.0, throttle=0.7)
    s = model.snapshot()
    assert s.altitude > 2.0 and s.vd < -0.5 and not s.landed
    assert 0.6 < s.throttle_out <= 0.7


def test_rolls_right_with_positive_roll_and_respects_tilt_limit():
    model = airborne()
    fly(model, 1.5, roll=0.5)
    s = model.snapshot()
    assert math.degrees(s.roll) == pytest.approx(17.5, abs=2.0)
    assert s.ve > 0.5  # rolled right, moves east (yaw 0 = north)
    fly(model, 1.5, roll=1.0)
    assert math.degrees(model.snapshot().roll) <= 35.0 * 1.05


def test_pitch_forward_is_nose_down_and_moves_forward():
    model = airborne()
    fly(model, 1.5, pitch=0.6)
    s = model.snapshot()
    assert s.pitch < math.radians(-15)
    assert s.vn > 0.5


def test_yaws_with_r():
    model = airborne()
    yaw0 = model.snapshot().yaw
    fly(model, 1.0, yaw=0.5)
    s = model.snapshot()
    assert s.yawspeed == pytest.approx(math.radians(75), rel=0.1)
    assert s.yaw - yaw0 > math.radians(50)


def test_altctl_holds_altitude_with_centred_throttle():
    model = airborne()
    model.set_mode(ALTCTL)
    start = model.snapshot().altitude
    fly(model, 3.0, throttle=0.5)
    assert abs(model.snapshot().altitude - start) < 0.3
    fly(model, 1.0, throttle=1.0)
    assert model.snapshot().altitude > start + 1.5


def test_manual_control_loss_lands_then_disarms():
    model = airborne()
    for _ in range(60):  # 1.2 s with no pilot input
        model.step(0.02)
    assert model.mode == LAND
    texts = [text for _sev, text in model.pop_messages()]
    assert "Manual control lost" in texts
    for _ in range(1500):
        model.step(0.02)
        if not model.armed:
            break
    s = model.snapshot()
    assert s.landed and s.down == 0.0 and not s.armed
    assert any("disarmed" in t.lower() for _sev, t in model.pop_messages())


def test_arming_waits_for_the_checks_and_for_manual_control_as_px4_does():
    model = SimVehicleModel(SimParams(checks_s=2.0, manual_arm_s=0.05))
    # Start-up checks not done: "try again later", in PX4's words; the pre-arm bit is off.
    result, text = model.arm()
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert text == "Arming denied: Resolve system health failures first"
    assert model.arm_refusal == "checks" and not model.prearm_ok()
    for _ in range(100):  # 2 s of model time, nobody flying it
        model.step(0.02)
    assert model.checks_passed
    # STABILIZED without manual control: still not ready, and an arm in the same instant as
    # the first MANUAL_CONTROL is refused.
    assert not model.prearm_ok()
    model.set_pilot_input(0, 0, 0, 0)
    assert model.prearm_ok()  # the bit follows the input at once; the arm wants a moment more
    assert model.arm()[0] == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert model.arm_refusal == "manual_control"
    fly(model, 0.06, throttle=0.0)
    model.set_pilot_input(0, 0, 0.4, 0)
    result, text = model.arm()
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert text == "Arming denied: high throttle"
    model.set_pilot_input(0, 0, 0.0, 0)
    assert model.arm() == (mavlink.MAV_RESULT_ACCEPTED, "Armed by external command")
    assert model.arm_refusal == ""


def test_manual_control_lost_clears_the_prearm_bit_and_posctl_then_needs_it_too():
    model = ready(SimVehicleModel(SimParams(start_mode=POSCTL, checks_s=1.0)))
    for _ in range(60):  # 1.2 s without input (COM_RC_LOSS_T 1 s)
        model.step(0.02)
    assert not model.prearm_ok()
    assert model.arm()[0] == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    fly(model, 0.1, throttle=0.0)
    assert model.prearm_ok() and model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED


def test_posctl_arms_without_manual_control_ever_seen_as_px4_at_start():
    model = SimVehicleModel(SimParams(start_mode=POSCTL, checks_s=1.0))
    for _ in range(60):
        model.step(0.02)
    assert model.prearm_ok() and model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED


def test_without_the_manual_control_rule_only_the_checks_count():
    model = SimVehicleModel(SimParams(checks_s=0.5, arm_needs_manual_control=False))
    assert model.arm()[0] == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    for _ in range(30):
        model.step(0.02)
    assert model.prearm_ok() and model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED


def test_arming_rules_and_forced_disarm_in_the_air():
    model = ready(SimVehicleModel())
    model.set_pilot_input(0, 0, 0.4, 0)
    result, text = model.arm()
    assert result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    assert text == "Arming denied: high throttle"
    model.set_pilot_input(0, 0, 0.0, 0)
    assert model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED
    fly(model, 2.0, throttle=0.7)
    result, text = model.disarm()
    assert result == mavlink.MAV_RESULT_DENIED and "in the air" in text
    assert model.disarm(force=True)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert not model.armed
    for _ in range(500):
        model.step(0.02)
    assert model.snapshot().down == 0.0  # fell, and stopped at the ground


def test_unknown_mode_is_refused_with_the_choices():
    model = SimVehicleModel()
    result, text = model.set_mode("MISSION")
    assert result == mavlink.MAV_RESULT_UNSUPPORTED and "STABILIZED" in text
    assert model.set_mode("AUTO.LAND")[0] == mavlink.MAV_RESULT_ACCEPTED
    assert model.mode == LAND


def test_deterministic_for_the_same_inputs():
    def run() -> tuple:
        model = ready(SimVehicleModel(SimParams(mass_kg=1.2)))
        assert model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED
        for i in range(400):
            model.set_pilot_input(math.sin(i / 30), math.cos(i / 20) * 0.5, 0.65, 0.2)
            model.step(0.004 if i % 3 else 0.01)
        return model.snapshot()

    first, second = run(), run()
    assert first == second
    assert first.altitude > 0.5  # and it did something


def test_posctl_holds_position_and_altitude_and_flies_by_velocity():
    model = airborne()
    model.set_pilot_input(0, 0, 0.5, 0)
    assert model.set_mode(POSCTL)[0] == mavlink.MAV_RESULT_ACCEPTED
    fly(model, 3.0, throttle=0.5)  # brake, then hold
    held = model.snapshot()
    fly(model, 3.0, throttle=0.5)
    s = model.snapshot()
    assert math.hypot(s.north - held.north, s.east - held.east) < 0.3
    assert abs(s.altitude - held.altitude) < 0.3
    fly(model, 4.0, pitch=0.5, throttle=0.5)  # half stick forward: about half of 5 m/s north
    s = model.snapshot()
    assert s.vn == pytest.approx(2.5, abs=0.5) and abs(s.ve) < 0.3
    assert s.pitch < 0  # nose down to go forward


def test_takeoff_climbs_to_the_takeoff_altitude_then_holds():
    model = SimVehicleModel()
    result, text = model.takeoff(3.0)
    assert result == mavlink.MAV_RESULT_DENIED and "not armed" in text
    ready(model)
    assert model.arm()[0] == mavlink.MAV_RESULT_ACCEPTED
    assert model.takeoff(3.0)[0] == mavlink.MAV_RESULT_ACCEPTED and model.mode == TAKEOFF
    for _ in range(1000):  # no pilot input needed: an automatic mode
        model.step(0.02)
        if model.mode == LOITER:
            break
    assert model.mode == LOITER
    assert any("Takeoff complete" in t for _s, t in model.pop_messages())
    for _ in range(150):
        model.step(0.02)
    assert model.snapshot().altitude == pytest.approx(3.0, abs=0.25)


def test_disarmed_by_landing_only_with_the_throttle_low():
    model = airborne(2.0)
    for _ in range(300):  # down with the throttle a little below hover
        fly(model, 0.1, throttle=0.45)
        if model.landed:
            break
    fly(model, 3.0, throttle=0.45)  # sitting there with the throttle mid-low
    assert model.landed and model.armed  # PX4 does not call it landed with throttle up
    fly(model, 1.0, throttle=0.1)
    assert model.armed  # 2 s COM_DISARM_LAND not over yet
    fly(model, 1.5, throttle=0.1)
    assert not model.armed
    texts = [t for _s, t in model.pop_messages()]
    assert texts[-2:] == ["Landing detected", "Disarmed by landing"]


# ---------------------------------------------------------------------- MAVLink endpoint


class RawGcs:
    """A GCS made of a UDP socket and pymavlink's bare encoder / parser."""

    def __init__(self, port: int, system_id: int = 255, component_id: int = 190) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.target = ("127.0.0.1", port)
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.raw: list[bytes] = []

    def send(self, msg) -> None:
        self.sock.sendto(msg.pack(self.mav), self.target)
        self.mav.seq = (self.mav.seq + 1) % 256

    def heartbeat(self) -> None:
        self.send(
            self.mav.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
        )

    def collect(self, seconds: float, until=None) -> list:
        out = []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            try:
                data = self.sock.recv(4096)
            except TimeoutError:
                continue
            self.raw.append(data)
            for msg in self.mav.parse_buffer(data) or []:
                out.append(msg)
                if until is not None and until(msg):
                    return out
        return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def sim():
    vehicle = SimVehicle("udpin:127.0.0.1:0").start()
    yield vehicle
    vehicle.stop()


@pytest.fixture
def gcs(sim):
    client = RawGcs(sim.address[1])
    client.heartbeat()
    yield client
    client.close()


def of_type(messages, name):
    return [m for m in messages if m.get_type() == name]


def test_endpoint_sends_px4_quadrotor_heartbeat_and_telemetry_in_mavlink2(sim, gcs):
    messages = gcs.collect(1.5)
    beats = of_type(messages, "HEARTBEAT")
    assert beats and beats[0].type == mavlink.MAV_TYPE_QUADROTOR
    assert beats[0].autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert beats[0].get_srcSystem() == 1 and beats[0].get_srcComponent() == 1
    assert all(raw[0] == 0xFD for raw in gcs.raw)
    attitude = of_type(messages, "ATTITUDE")
    assert 30 <= len(attitude) <= 100  # ~50 Hz over ~1.5 s (from the first datagram on)
    assert of_type(messages, "GLOBAL_POSITION_INT") and of_type(messages, "LOCAL_POSITION_NED")
    assert of_type(messages, "VFR_HUD") and of_type(messages, "SYS_STATUS")
    imu = of_type(messages, "HIGHRES_IMU")
    assert imu and imu[-1].zacc == pytest.approx(-9.81, abs=0.05)


def test_a_telemetry_round_shares_datagrams_of_whole_messages_in_sequence(sim, gcs):
    """The messages due in one telemetry round go out back to back in one datagram (a second
    one only past TELEMETRY_DATAGRAM_MAX bytes): the receiver wakes once per round, not once
    per message. Each datagram holds whole messages only, and the sequence numbers run on
    across datagrams with no gap, as one message per datagram had them."""
    messages = gcs.collect(1.5)
    assert len(messages) > 100  # ~160 messages/s at rest
    sizes, per_datagram, leftovers = [], [], 0
    for data in gcs.raw:
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        parsed = parser.parse_buffer(data) or []
        leftovers += parser.buf_len()
        assert all(m.get_type() != "BAD_DATA" for m in parsed), parsed
        sizes.append(len(data))
        per_datagram.append(len(parsed))
    assert leftovers == 0, "a datagram ends inside a message"
    assert max(sizes) <= TELEMETRY_DATAGRAM_MAX
    # ATTITUDE and HIGHRES_IMU are both due every 20 ms: never alone in their round.
    assert len(gcs.raw) <= len(messages) / 1.8, (len(gcs.raw), len(messages))
    assert max(per_datagram) >= 3
    seqs = [m.get_seq() for m in messages]
    gaps = [(a, b) for a, b in itertools.pairwise(seqs) if b != (a + 1) % 256]
    assert not gaps, gaps[:5]


def test_telemetry_keeps_its_rate_when_the_loop_wakes_with_jitter():
    """The loop wakes every 20 ms at rest, a little late by a varying amount; a 50 Hz message
    is due every round and must go out every round (it went out at ~37 Hz when its next time
    was counted from the wake-up). Deterministic: the rounds' times are given."""
    vehicle = SimVehicle("udpin:127.0.0.1:0")
    vehicle._conn = types.SimpleNamespace(mav=mavlink.MAVLink(None))
    sent: list[str] = []
    vehicle._send_batch = lambda msgs: sent.extend(m.get_type() for m in msgs)
    jitter = random.Random(7)
    rounds = 500
    for k in range(rounds):
        vehicle._telemetry(100.0 + 0.02 * k + jitter.uniform(0.0, 0.0015))
    counts = collections.Counter(sent)
    assert counts["ATTITUDE"] == rounds  # interval 20 ms
    assert counts["HIGHRES_IMU"] == rounds
    assert abs(counts["GLOBAL_POSITION_INT"] - rounds / 5) <= 1  # 100 ms
    assert abs(counts["HEARTBEAT"] - rounds / 50) <= 1  # 1 s
    # A stall of 0.5 s: one message when it ends, not a burst to catch up.
    before = len([n for n in sent if n == "ATTITUDE"])
    vehicle._telemetry(100.0 + 0.02 * rounds + 0.5)
    assert collections.Counter(sent)["ATTITUDE"] == before + 1


def test_manual_control_filtering_like_px4_any_sender_aimed_at_it(sim, gcs):
    mav = gcs.mav
    gcs.send(mav.manual_control_encode(1, 0, 0, 300, 0, 0))
    mavsdk = RawGcs(sim.address[1], system_id=245)  # MAVSDK's default system id
    mavsdk.send(mavsdk.mav.manual_control_encode(1, 0, 0, 400, 0, 0))
    gcs.send(mav.manual_control_encode(2, 0, 0, 900, 0, 0))  # wrong target
    gcs.send(mav.manual_control_encode(1, 0, 0, -100, 0, 0))  # negative z: dropped whole
    assert wait_for(lambda: sim.counters.manual_control_negative_z == 1)
    mavsdk.close()
    counters = sim.counters
    assert counters.manual_control == 2
    assert counters.manual_control_ignored == 1
    assert counters.last_sender == (255, 190)
    assert sim.model.pilot.throttle == pytest.approx(0.4)


def test_manual_control_filtering_like_ardupilot_only_its_gcs():
    vehicle = SimVehicle("udpin:127.0.0.1:0", autopilot="ardupilot").start()
    gcs = RawGcs(vehicle.address[1])
    stranger = RawGcs(vehicle.address[1], system_id=245)
    try:
        gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 300, 0, 0))
        stranger.send(stranger.mav.manual_control_encode(1, 0, 0, 900, 0, 0))
        gcs.send(gcs.mav.manual_control_encode(2, 0, 0, 900, 0, 0))  # wrong target
        assert wait_for(lambda: vehicle.counters.manual_control_ignored == 2)
        assert vehicle.counters.manual_control == 1
        assert vehicle.model.pilot.throttle == pytest.approx(0.3)
        reasons = vehicle.counters.ignored_reasons
        assert reasons == {"sender system 245 is not the GCS 255": 1, "target 2 is not system 1": 1}
    finally:
        gcs.close()
        stranger.close()
        vehicle.stop()


def test_answers_what_gcs_tools_ask_at_connect(sim, gcs):
    mav = gcs.mav
    gcs.send(mav.param_request_list_encode(1, 1))
    gcs.send(mav.mission_request_list_encode(1, 1, 0))
    gcs.send(
        mav.command_long_encode(
            1,
            1,
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            0,
            mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            0,
            0,
            0,
            0,
            0,
            0,
        )
    )
    gcs.send(
        mav.command_long_encode(
            1,
            1,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mavlink.MAVLINK_MSG_ID_ATTITUDE,
            100_000,
            0,
            0,
            0,
            0,
            0,
        )
    )
    gcs.send(mav.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0))  # a user command
    messages = gcs.collect(1.0)
    params = of_type(messages, "PARAM_VALUE")
    assert params and len(params) == params[0].param_count
    assert {p.param_id for p in params} >= {"COM_RC_LOSS_T", "MAV_SYS_ID"}
    assert [m.count for m in of_type(messages, "MISSION_COUNT")] == [0]
    assert of_type(messages, "AUTOPILOT_VERSION")[0].capabilities & (
        mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    )
    acks = {m.command: m.result for m in of_type(messages, "COMMAND_ACK")}
    assert acks[mavlink.MAV_CMD_REQUEST_MESSAGE] == mavlink.MAV_RESULT_ACCEPTED
    assert acks[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] == mavlink.MAV_RESULT_ACCEPTED
    assert acks[31000] == mavlink.MAV_RESULT_UNSUPPORTED
    later = gcs.collect(1.0)
    assert 5 <= len(of_type(later, "ATTITUDE")) <= 15  # now 10 Hz


def test_set_mode_message_and_command_change_the_heartbeat_mode(sim, gcs):
    mav = gcs.mav
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    gcs.send(mav.set_mode_encode(1, custom, 2 << 16))  # PX4 ALTCTL
    acks = gcs.collect(1.0, until=lambda m: m.get_type() == "COMMAND_ACK")
    assert of_type(acks, "COMMAND_ACK")[-1].result == mavlink.MAV_RESULT_ACCEPTED
    assert sim.state().mode == ALTCTL
    gcs.send(
        mav.command_long_encode(1, 1, mavlink.MAV_CMD_DO_SET_MODE, 0, custom, 4, 6, 0, 0, 0, 0)
    )
    beat = gcs.collect(
        2.0, until=lambda m: m.get_type() == "HEARTBEAT" and (m.custom_mode >> 24) == 6
    )[-1]
    assert beat.get_type() == "HEARTBEAT" and sim.state().mode == LAND
    assert sim.state().mode != STABILIZED


def test_garbage_does_not_disturb_the_endpoint(sim, gcs):
    gcs.sock.sendto(b"\xfd\xff\x00\x00garbage", gcs.target)
    gcs.sock.sendto(bytes(range(256)), gcs.target)
    gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 200, 0, 0))
    time.sleep(0.2)
    assert sim.counters.bad_datagrams >= 2
    assert sim.counters.manual_control == 1


# ---------------------------------------------------------------------- what PX4 answers


def command(gcs: RawGcs, cmd: int, *params: float) -> None:
    """COMMAND_LONG with the unused params NaN, as MAVSDK fills them."""
    values = [*params, *([NAN] * (7 - len(params)))]
    gcs.send(gcs.mav.command_long_encode(1, 1, cmd, 0, *values))


def ack_for(gcs: RawGcs, cmd: int, seconds: float = 3.0):
    found = gcs.collect(seconds, until=lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd)
    acks = [m for m in of_type(found, "COMMAND_ACK") if m.command == cmd]
    assert acks, f"no COMMAND_ACK for command {cmd}"
    return acks[-1], found


def prearm_bit(msg) -> bool:
    return bool(
        msg.get_type() == "SYS_STATUS"
        and msg.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
    )


def wait_until_ready(gcs: RawGcs, seconds: float = 15.0) -> None:
    """Neutral MANUAL_CONTROL at ~20 Hz until the vehicle's SYS_STATUS pre-arm bit is set."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 0, 0, 0))
        if any(prearm_bit(m) for m in gcs.collect(0.05, until=prearm_bit)):
            gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 0, 0, 0))
            return
    raise AssertionError(f"no SYS_STATUS with the pre-arm bit within {seconds:g} s")


def test_an_early_arm_is_refused_until_the_prearm_bit_as_px4_does(sim, gcs):
    command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, found = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == mavlink.MAV_RESULT_TEMPORARILY_REJECTED and not sim.state().armed
    texts = b"".join(m.text.encode() for m in of_type(found, "STATUSTEXT"))
    assert b"Arming denied: Resolve system health failures first" in texts
    early = [m for m in of_type(found, "SYS_STATUS")]
    assert all(not prearm_bit(m) for m in early)
    wait_until_ready(gcs)
    command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, _ = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and sim.state().armed


def test_ardupilot_refuses_an_early_arm_in_its_words_and_needs_no_manual_control():
    vehicle = SimVehicle("udpin:127.0.0.1:0", autopilot="ardupilot").start()
    gcs = RawGcs(vehicle.address[1])
    try:
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        ack, found = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack.result == mavlink.MAV_RESULT_FAILED
        assert "Arm: Accels inconsistent" in [m.text for m in of_type(found, "STATUSTEXT")]
        found = gcs.collect(15.0, until=prearm_bit)  # no MANUAL_CONTROL at all
        assert any(prearm_bit(m) for m in found)
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and vehicle.state().armed
    finally:
        gcs.close()
        vehicle.stop()


def test_nan_in_unused_params_is_unused_and_arm_disarm_are_acked(sim, gcs):
    wait_until_ready(gcs)
    command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    ack, _ = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and sim.state().armed
    assert (ack.target_system, ack.target_component) == (255, 190)
    command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
    ack, _ = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and not sim.state().armed


def test_request_message_home_autopilot_version_and_unknown(sim, gcs):
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
    ack, found = ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)
    found += gcs.collect(0.5, until=lambda m: m.get_type() == "HOME_POSITION")
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    home = of_type(found, "HOME_POSITION")[0]
    assert home.latitude == round(47.397742e7) and home.altitude == 488_000
    command(gcs, mavlink.MAV_CMD_GET_HOME_POSITION)
    ack, found = ack_for(gcs, mavlink.MAV_CMD_GET_HOME_POSITION)
    found += gcs.collect(0.5, until=lambda m: m.get_type() == "HOME_POSITION")
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED and of_type(found, "HOME_POSITION")
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    ack, found = ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)
    found += gcs.collect(0.5, until=lambda m: m.get_type() == "AUTOPILOT_VERSION")
    version = of_type(found, "AUTOPILOT_VERSION")[0]
    assert version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not version.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_FTP
    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_CAMERA_INFORMATION)
    ack, _ = ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED


def test_protocol_version_is_answered(sim, gcs):
    # pymavlink has no PROTOCOL_VERSION (id 300): check the frame by hand, CRC extra 217.
    from pymavlink.mavutil import x25crc

    command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, 300)
    ack, _found = ack_for(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE)
    assert ack.result == mavlink.MAV_RESULT_ACCEPTED
    gcs.collect(0.5, until=lambda m: m.get_type() == "UNKNOWN_300")
    frames = [raw for raw in gcs.raw if raw[0] == 0xFD and raw[7:10] == b"\x2c\x01\x00"]
    assert frames, "no PROTOCOL_VERSION frame"
    frame = frames[0][: 10 + frames[0][1] + 2]
    crc = x25crc(frame[1:-2])
    crc.accumulate(bytes([217]))
    assert struct.unpack("<H", frame[-2:])[0] == crc.crc
    payload = frame[10:-2].ljust(22, b"\0")
    assert struct.unpack_from("<HHH", payload) == (200, 100, 200)


def test_takeoff_and_land_commands_then_disarmed_by_landing():
    params = SimParams(land_speed=1.5, disarm_after_land_s=0.5)
    vehicle = SimVehicle("udpin:127.0.0.1:0", params=params).start()
    gcs = RawGcs(vehicle.address[1])
    try:
        command(gcs, mavlink.MAV_CMD_NAV_TAKEOFF)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_NAV_TAKEOFF)
        assert ack.result == mavlink.MAV_RESULT_DENIED  # disarmed: PX4 will not take off
        wait_until_ready(gcs)
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        command(gcs, mavlink.MAV_CMD_NAV_TAKEOFF)  # all NaN: MIS_TAKEOFF_ALT (2.5 m)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_NAV_TAKEOFF)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED
        found = gcs.collect(
            5.0,
            until=lambda m: (
                m.get_type() == "EXTENDED_SYS_STATE"
                and m.landed_state == mavlink.MAV_LANDED_STATE_TAKEOFF
            ),
        )
        assert of_type(found, "EXTENDED_SYS_STATE")
        gcs.collect(10.0, until=lambda _m: vehicle.state().mode == LOITER)  # drains the socket
        assert vehicle.state().mode == LOITER, vehicle.state()
        assert vehicle.state().altitude == pytest.approx(2.5, abs=0.3)
        command(gcs, mavlink.MAV_CMD_NAV_LAND)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_NAV_LAND)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and vehicle.state().mode == LAND
        found = gcs.collect(
            10.0,
            until=lambda m: m.get_type() == "STATUSTEXT" and m.text == "Disarmed by landing",
        )
        texts = [m.text for m in of_type(found, "STATUSTEXT")]
        assert texts[-2:] == ["Landing detected", "Disarmed by landing"], texts
        assert not vehicle.state().armed and vehicle.state().landed
    finally:
        gcs.close()
        vehicle.stop()


def test_px4_modes_by_do_set_mode_including_posctl(sim, gcs):
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    for (main, sub), mode in {(3, 0): POSCTL, (2, 0): ALTCTL, (7, 0): STABILIZED}.items():
        command(gcs, mavlink.MAV_CMD_DO_SET_MODE, custom, main, sub)
        ack, _ = ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and sim.state().mode == mode
    command(gcs, mavlink.MAV_CMD_DO_SET_MODE, custom, 3)  # sub mode NaN: unused = 0
    ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
    beat = gcs.collect(
        2.0, until=lambda m: m.get_type() == "HEARTBEAT" and (m.custom_mode >> 16) & 0xFF == 3
    )[-1]
    assert beat.get_type() == "HEARTBEAT"
    assert beat.base_mode & mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED


def test_long_statustext_arrives_in_chunks_like_px4(sim, gcs):
    custom = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    command(gcs, mavlink.MAV_CMD_DO_SET_MODE, custom, 4, 4)  # AUTO.MISSION: not here
    ack, found = ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
    assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
    texts = of_type(found, "STATUSTEXT")
    assert len(texts) >= 2 and len({m.id for m in texts}) == 1 and texts[0].id != 0
    assert [m.chunk_seq for m in texts] == list(range(len(texts)))
    whole = "".join(m.text for m in texts)
    assert whole.startswith("Mode custom 4/4 not available here (use STABILIZED")
    assert all(len(m.text) == 50 for m in texts[:-1]) and len(texts[-1].text) < 50


def test_ping_is_answered(sim, gcs):
    gcs.send(gcs.mav.ping_encode(123456789, 7, 0, 0))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "PING")
    ping = of_type(found, "PING")[0]
    assert (ping.time_usec, ping.seq) == (123456789, 7)
    assert (ping.target_system, ping.target_component) == (255, 190)


def test_mavftp_gets_a_nak_so_clients_fall_back_at_once(sim, gcs):
    # OpenFileRO (4) of MAVProxy's parameter file, seq 9, session 0.
    name = b"@PARAM/param.pck"
    header = struct.pack("<HBBBBBBI", 9, 0, 4, len(name), 0, 0, 0, 0)
    payload = list(header + name) + [0] * (251 - 12 - len(name))
    gcs.send(gcs.mav.file_transfer_protocol_encode(0, 1, 1, payload))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "FILE_TRANSFER_PROTOCOL")
    reply = of_type(found, "FILE_TRANSFER_PROTOCOL")[0]
    seq, _session, opcode, size, req_opcode = struct.unpack("<HBBBB", bytes(reply.payload[:6]))
    assert (seq, opcode, size, req_opcode) == (10, 129, 1, 4)  # NAK answering OpenFileRO
    assert reply.payload[12] == 7  # ERR_UnknownCommand
    assert (reply.target_system, reply.target_component) == (255, 190)


def test_request_data_stream_sets_the_rates(sim, gcs):
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_ALL, 2, 1))
    gcs.collect(0.6)  # let the old, faster schedule run out
    later = gcs.collect(2.0)
    assert 2 <= len(of_type(later, "ATTITUDE")) <= 6  # 2 Hz now, not 50
    assert of_type(later, "HEARTBEAT")  # not a stream: stays at 1 Hz
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 0, 0))
    gcs.collect(0.6)
    assert not of_type(gcs.collect(1.5), "ATTITUDE")


def test_parameters_encoded_bytewise_like_px4(sim, gcs):
    gcs.send(gcs.mav.param_request_read_encode(1, 1, b"COM_RC_IN_MODE", -1))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "PARAM_VALUE")
    value = of_type(found, "PARAM_VALUE")[0]
    assert value.param_type == mavlink.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", value.param_value))[0] == 1
    four = struct.unpack("<f", struct.pack("<i", 4))[0]  # 4: manual control disabled
    gcs.send(gcs.mav.param_set_encode(1, 1, b"COM_RC_IN_MODE", four, 6))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "PARAM_VALUE")
    assert struct.unpack("<i", struct.pack("<f", of_type(found, "PARAM_VALUE")[0].param_value))
    assert sim.param("COM_RC_IN_MODE") == 4
    gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 300, 0, 0))
    assert wait_for(lambda: sim.counters.manual_control_ignored == 1)  # PX4 ignores it now
    gcs.send(gcs.mav.param_set_encode(1, 1, b"MIS_TAKEOFF_ALT", 4.0, 9))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "PARAM_VALUE")
    assert of_type(found, "PARAM_VALUE")[0].param_value == pytest.approx(4.0)
    assert sim.model.p.takeoff_alt_m == pytest.approx(4.0)


def test_streams_mavsdk_and_qgc_wait_for(sim, gcs):
    messages = gcs.collect(2.5)
    for name in (
        "HOME_POSITION",
        "GPS_RAW_INT",
        "ALTITUDE",
        "SYSTEM_TIME",
        "RC_CHANNELS",
        "EXTENDED_SYS_STATE",
    ):
        assert of_type(messages, name), name
    status = of_type(messages, "SYS_STATUS")[-1]
    wanted = (
        mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
        | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
        | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
        | mavlink.MAV_SYS_STATUS_SENSOR_GPS
        | mavlink.MAV_SYS_STATUS_PREARM_CHECK
    )
    for bits in (
        status.onboard_control_sensors_present,
        status.onboard_control_sensors_enabled,
    ):
        assert bits & wanted == wanted
    # Healthy but for the pre-arm check: STABILIZED without manual control is not ready (PX4).
    prearm = mavlink.MAV_SYS_STATUS_PREARM_CHECK
    assert status.onboard_control_sensors_health & wanted == wanted & ~prearm
    wait_until_ready(gcs)  # with manual control arriving, the bit is set
    landed = of_type(messages, "EXTENDED_SYS_STATE")[-1].landed_state
    assert landed == mavlink.MAV_LANDED_STATE_ON_GROUND
    assert of_type(messages, "GPS_RAW_INT")[-1].fix_type == mavlink.GPS_FIX_TYPE_3D_FIX


def test_every_mission_type_and_unknown_command_int_answered(sim, gcs):
    for mission_type in (0, 1, 2):
        gcs.send(gcs.mav.mission_request_list_encode(1, 1, mission_type))
    gcs.send(gcs.mav.command_int_encode(1, 1, 0, 31010, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    found = gcs.collect(2.0, until=lambda m: m.get_type() == "COMMAND_ACK")
    found += gcs.collect(0.3)
    assert sorted(m.mission_type for m in of_type(found, "MISSION_COUNT")) == [0, 1, 2]
    assert all(m.count == 0 for m in of_type(found, "MISSION_COUNT"))
    ack = of_type(found, "COMMAND_ACK")[0]
    assert (ack.command, ack.result) == (31010, mavlink.MAV_RESULT_UNSUPPORTED)


def test_speaks_as_ardupilot_when_asked():
    vehicle = SimVehicle("udpin:127.0.0.1:0", autopilot="ardupilot").start()
    gcs = RawGcs(vehicle.address[1])
    try:
        gcs.heartbeat()
        beat = gcs.collect(2.0, until=lambda m: m.get_type() == "HEARTBEAT")[-1]
        assert beat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and beat.custom_mode == 0
        command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, 2)  # ALT_HOLD
        ack, found = ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
        assert ack.result == mavlink.MAV_RESULT_ACCEPTED and vehicle.state().mode == ALTCTL
        assert "Mode ALT_HOLD" in [m.text for m in of_type(found, "STATUSTEXT")]
        gcs.send(gcs.mav.set_mode_encode(1, 1, 16))  # POSHOLD, reported as asked
        ack_for(gcs, mavlink.MAV_CMD_DO_SET_MODE)
        beat = gcs.collect(
            2.0, until=lambda m: m.get_type() == "HEARTBEAT" and m.custom_mode == 16
        )[-1]
        assert beat.get_type() == "HEARTBEAT" and vehicle.state().mode == POSCTL
        assert vehicle.counters.modes_set == ["ALT_HOLD", "POSHOLD"]
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"MAV_GCS_SYSID", -1))
        found = gcs.collect(2.0, until=lambda m: m.get_type() == "PARAM_VALUE")
        value = of_type(found, "PARAM_VALUE")[0]
        assert value.param_value == 255.0  # C cast, not bytewise
        assert value.param_type == mavlink.MAV_PARAM_TYPE_INT16
    finally:
        gcs.close()
        vehicle.stop()


def test_an_arm_or_disarm_is_in_a_heartbeat_at_once_not_at_the_next_1_hz_one(sim, gcs):
    """The cockpit's ARMED label reads the heartbeat: a change of armed state must not wait up
    to a second for the next periodic one (the heartbeat period stays 1 s otherwise)."""
    wait_until_ready(gcs)
    gcs.collect(1.2, until=lambda m: m.get_type() == "HEARTBEAT")  # just after a periodic one
    for _ in range(3):  # still flying it: manual control fresh and streaming (PX4's arm rule)
        gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 0, 0, 0))
        gcs.collect(0.04)
    for arm, flag in ((1, True), (0, False)):
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, arm)
        t0 = time.monotonic()
        found = gcs.collect(
            0.9,
            until=lambda m, flag=flag: (
                m.get_type() == "HEARTBEAT"
                and bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == flag
            ),
        )
        beats = [
            m
            for m in of_type(found, "HEARTBEAT")
            if bool(m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) == flag
        ]
        assert beats, f"no heartbeat showing armed={flag} within 0.9 s"
        assert time.monotonic() - t0 < 0.5
