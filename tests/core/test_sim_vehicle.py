"""Simulated vehicle: deterministic physics and flight logic, and its MAVLink endpoint
(driven by a raw pymavlink GCS on loopback, not by our link)."""

from __future__ import annotations

import math
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.core.sim.vehicle import ALTCTL, LAND, STABILIZED, SimParams, SimVehicle, SimVehicleModel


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


def airborne(altitude: float = 3.0) -> SimVehicleModel:
    model = SimVehicleModel()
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
    model = SimVehicleModel()
    model.arm()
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


def test_arming_rules_and_forced_disarm_in_the_air():
    model = SimVehicleModel()
    model.set_pilot_input(0, 0, 0.4, 0)
    result, text = model.arm()
    assert result == mavlink.MAV_RESULT_DENIED and text == "Arming denied: throttle not at zero"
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
        model = SimVehicleModel(SimParams(mass_kg=1.2))
        model.arm()
        for i in range(400):
            model.set_pilot_input(math.sin(i / 30), math.cos(i / 20) * 0.5, 0.65, 0.2)
            model.step(0.004 if i % 3 else 0.01)
        return model.snapshot()

    first, second = run(), run()
    assert first == second
    assert first.altitude > 0.5  # and it did something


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


def test_manual_control_filtering_like_a_real_autopilot(sim, gcs):
    mav = gcs.mav
    gcs.send(mav.manual_control_encode(1, 0, 0, 300, 0, 0))
    stranger = RawGcs(sim.address[1], system_id=254)
    stranger.send(stranger.mav.manual_control_encode(1, 0, 0, 900, 0, 0))
    gcs.send(mav.manual_control_encode(2, 0, 0, 900, 0, 0))  # wrong target
    gcs.send(mav.manual_control_encode(1, 0, 0, -100, 0, 0))  # negative z: dropped whole
    time.sleep(0.2)
    stranger.close()
    counters = sim.counters
    assert counters.manual_control == 1
    assert counters.manual_control_ignored == 2
    assert counters.manual_control_negative_z == 1
    assert sim.state() is not None and sim.model.pilot.throttle == pytest.approx(0.3)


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
