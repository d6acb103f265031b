"""The gimbal's attitude (issue 22 "Done when": the window shows it): GIMBAL_DEVICE_ATTITUDE_STATUS
parsed into VehicleState.gimbal_pitch_deg / gimbal_yaw_deg, tracked like every other field, and
asked of an ArduPilot vehicle with MAV_CMD_SET_MESSAGE_INTERVAL (ArduCopter sends it only then)."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.link import MavlinkLink, SendPolicy
from app.core.link.mavlink_link import ARDUPILOT_MESSAGE_INTERVALS_US
from app.core.link.telemetry import gimbal_pitch_yaw
from app.core.sim.gimbal import SimGimbal, pitch_yaw_from_quaternion
from app.core.types import ControlFrame, VehicleState
from tests.core.vehicle_double import VehicleDouble

VEHICLE_FRAME = mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME
EARTH_FRAME = mavlink.GIMBAL_DEVICE_FLAGS_YAW_IN_EARTH_FRAME


def wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return condition()


def quaternion(pitch_deg: float, yaw_deg: float) -> list[float]:
    gimbal = SimGimbal()
    gimbal.pitch_deg, gimbal.yaw_deg = pitch_deg, yaw_deg
    return list(gimbal.quaternion())


def attitude_status(vehicle: VehicleDouble, q: list[float], flags: int):
    return vehicle.mav.gimbal_device_attitude_status_encode(
        0, 0, 1000, flags, q, 0.0, 0.0, 0.0, 0, math.nan, math.nan, 1
    )


@pytest.mark.parametrize(("pitch", "yaw"), [(-90.0, 0.0), (-30.0, 20.0), (9.0, -170.0)])
def test_pitch_and_yaw_from_the_quaternion(pitch, yaw):
    q = quaternion(pitch, yaw)
    got = gimbal_pitch_yaw(q)
    assert got is not None
    assert got[0] == pytest.approx(pitch, abs=1e-6)
    assert got[1] == pytest.approx(yaw, abs=1e-6)
    assert got == pytest.approx(pitch_yaw_from_quaternion(q))  # the built-in gimbal's own


def test_a_quaternion_that_is_no_attitude_sets_nothing():
    assert gimbal_pitch_yaw([math.nan] * 4) is None
    assert gimbal_pitch_yaw([0.0, 0.0, 0.0, 0.0]) is None


@pytest.fixture
def ardupilot():
    vehicle = VehicleDouble(system_id=3, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    link = MavlinkLink(
        f"udpout:127.0.0.1:{vehicle.port}", policy=SendPolicy(keepalive_hz=0)
    ).start()
    yield vehicle, link
    link.close()
    vehicle.close()


def test_an_ardupilot_vehicle_is_asked_for_the_gimbal_attitude(ardupilot):
    vehicle, link = ardupilot
    assert wait_for(lambda: link.vehicle().link_up)
    now = time.monotonic_ns()
    link.submit(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, now, 1, now))
    assert wait_for(lambda: vehicle.of_type("MANUAL_CONTROL"))  # sent after the request
    asked = [
        m
        for m in vehicle.of_type("COMMAND_LONG")
        if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
    ]
    assert [(round(m.param1), round(m.param2)) for m in asked] == [
        (mavlink.MAVLINK_MSG_ID_GIMBAL_DEVICE_ATTITUDE_STATUS, 100_000)
    ]
    assert ARDUPILOT_MESSAGE_INTERVALS_US == ((285, 100_000),)
    assert all(m.target_system == 3 and m.target_component == 1 for m in asked)


def test_a_px4_vehicle_is_not_asked():
    vehicle = VehicleDouble(system_id=1, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    link = MavlinkLink(
        f"udpout:127.0.0.1:{vehicle.port}", policy=SendPolicy(keepalive_hz=0)
    ).start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        now = time.monotonic_ns()
        link.submit(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, now, 1, now))
        assert wait_for(lambda: vehicle.of_type("MANUAL_CONTROL"))
        assert not [
            m
            for m in vehicle.of_type("COMMAND_LONG")
            if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        ]
    finally:
        link.close()
        vehicle.close()


def test_the_gimbal_attitude_is_parsed_with_its_freshness(ardupilot):
    vehicle, link = ardupilot
    assert wait_for(lambda: link.vehicle().link_up)
    before = link.vehicle()
    assert before.gimbal_pitch_deg is None and before.age_s("gimbal_pitch_deg", 0) is None
    vehicle.send(attitude_status(vehicle, quaternion(-30.0, 20.0), VEHICLE_FRAME))
    assert wait_for(lambda: link.vehicle().gimbal_pitch_deg is not None)
    v = link.vehicle()
    assert v.gimbal_pitch_deg == pytest.approx(-30.0, abs=1e-3)
    assert v.gimbal_yaw_deg == pytest.approx(20.0, abs=1e-3)
    now = time.monotonic_ns()
    assert v.heard_ns("gimbal_pitch_deg") > 0 and v.heard_ns("gimbal_yaw_deg") > 0
    assert v.fresh("gimbal_pitch_deg", now)
    assert not v.fresh("gimbal_pitch_deg", now + 2_000_000_000)  # FRESH_S later: stale


def test_an_earth_framed_yaw_is_turned_into_the_vehicle_frame(ardupilot):
    vehicle, link = ardupilot
    assert wait_for(lambda: link.vehicle().link_up)
    # Before the vehicle's heading is known the earth-framed yaw cannot be used: pitch only.
    vehicle.send(attitude_status(vehicle, quaternion(-10.0, 100.0), EARTH_FRAME))
    assert wait_for(lambda: link.vehicle().gimbal_pitch_deg is not None)
    assert link.vehicle().gimbal_yaw_deg is None
    vehicle.send(vehicle.mav.attitude_encode(1000, 0.0, 0.0, math.radians(90.0), 0.0, 0.0, 0.0))
    assert wait_for(lambda: link.vehicle().t_attitude_ns > 0)
    vehicle.send(attitude_status(vehicle, quaternion(-10.0, 100.0), EARTH_FRAME))
    assert wait_for(lambda: link.vehicle().gimbal_yaw_deg is not None)
    assert link.vehicle().gimbal_yaw_deg == pytest.approx(10.0, abs=1e-3)


def test_vehicle_state_defaults_say_never_heard():
    v = VehicleState()
    assert v.gimbal_pitch_deg is None and v.gimbal_yaw_deg is None
    assert not v.fresh("gimbal_yaw_deg", time.monotonic_ns())
