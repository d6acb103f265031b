"""The built-in vehicle's gimbal and aux channels (issue 22): rate-limited pitch / yaw driven by
Gimbal Protocol v2, reported as GIMBAL_DEVICE_ATTITUDE_STATUS; aux channels in RC_CHANNELS."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink
from test_sim_vehicle import RawGcs, of_type

from app.core.sim.gimbal import MAX_RATE_DPS, SimGimbal, pitch_yaw_from_quaternion
from app.core.sim.vehicle import SimVehicle

NAN = float("nan")


def test_rates_are_limited_angles_reached_and_ranges_kept():
    g = SimGimbal()
    g.set_pitchyaw(NAN, NAN, math.radians(400.0), math.radians(-30.0))
    for _ in range(50):
        g.step(0.01)  # 0.5 s
    assert g.pitch_deg == pytest.approx(30.0)  # 90 °/s for 0.33 s, then the +30° stop
    assert g.yaw_deg == pytest.approx(-15.0)
    g.set_pitchyaw(math.radians(-45.0), NAN, NAN, 0.0)
    g.step(0.1)
    assert g.pitch_deg == pytest.approx(30.0 - MAX_RATE_DPS * 0.1)  # on its way, rate-limited
    for _ in range(100):
        g.step(0.01)
    assert g.pitch_deg == pytest.approx(-45.0) and g.yaw_deg == pytest.approx(-15.0)
    pitch, yaw = pitch_yaw_from_quaternion(g.quaternion())
    assert (pitch, yaw) == pytest.approx((-45.0, -15.0))


@pytest.fixture
def sim():
    vehicle = SimVehicle("udpin:127.0.0.1:0").start()
    yield vehicle
    vehicle.stop()


def test_vehicle_reports_gimbal_attitude_and_aux_channels(sim):
    gcs = RawGcs(sim.address[1])
    try:
        gcs.heartbeat()
        status = of_type(gcs.collect(1.0), "GIMBAL_DEVICE_ATTITUDE_STATUS")
        assert status and pitch_yaw_from_quaternion(status[-1].q)[0] == pytest.approx(0.0)
        # Pitch up at 45 °/s for a while: the reported attitude follows.
        msg = gcs.mav.gimbal_manager_set_pitchyaw_encode(1, 1, 12, 0, NAN, NAN, 0.785, 0.0)
        gcs.send(msg)

        def pitched(m):
            return (
                m.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS"
                and pitch_yaw_from_quaternion(m.q)[0] > 20.0
            )

        assert of_type(gcs.collect(3.0, until=pitched), "GIMBAL_DEVICE_ATTITUDE_STATUS")
        # MANUAL_CONTROL with aux2 and aux3: RC_CHANNELS shows them on channels 6 and 7.
        gcs.send(gcs.mav.manual_control_encode(1, 0, 0, 500, 0, 0, 0, 0b11000, 0, 0, 0, 1000, -500))

        def has_aux(m):
            return m.get_type() == "RC_CHANNELS" and m.chan6_raw == 2000

        rc = of_type(gcs.collect(2.0, until=has_aux), "RC_CHANNELS")
        assert rc and rc[-1].chan6_raw == 2000 and rc[-1].chan7_raw == 1250
        assert rc[-1].chan5_raw == 65535  # aux1 not enabled: not shown
        assert rc[-1].chancount == 7
    finally:
        gcs.close()


def test_payload_commands_are_acknowledged(sim):
    gcs = RawGcs(sim.address[1])
    try:
        gcs.heartbeat()
        gcs.send(
            gcs.mav.command_long_encode(
                1, 1, mavlink.MAV_CMD_DO_SET_SERVO, 0, 9, 1900, 0, 0, 0, 0, 0
            )
        )

        def acked(m):
            return m.get_type() == "COMMAND_ACK" and m.command == mavlink.MAV_CMD_DO_SET_SERVO

        acks = [m for m in gcs.collect(2.0, until=acked) if acked(m)]
        assert acks and acks[0].result == mavlink.MAV_RESULT_ACCEPTED
        assert sim.gimbal.payload_commands[-1][0] == mavlink.MAV_CMD_DO_SET_SERVO
    finally:
        gcs.close()
