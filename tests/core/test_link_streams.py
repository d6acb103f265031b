"""ArduPilot streams telemetry only when asked: on link up the link asks for position,
attitude, climb and status (the demo pilot flies on them); PX4, which streams by itself, is not
asked (issue 20 item 9)."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.link import MavlinkLink, SendPolicy
from app.core.link.mavlink_link import ARDUPILOT_STREAMS
from app.core.types import ControlFrame
from tests.core.vehicle_double import VehicleDouble


def wait_for(condition, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.01)
    return False


def fly_a_frame(link: MavlinkLink, vehicle: VehicleDouble) -> None:
    """A frame sent after link up and seen by the vehicle: whatever the link sent at link up
    (same socket, loopback, in order) has arrived by then."""
    now = time.monotonic_ns()
    link.submit(ControlFrame(0.0, 0.0, 0.0, 0.0, 0, now, 1, now))
    assert wait_for(lambda: vehicle.of_type("MANUAL_CONTROL"))


def test_an_ardupilot_vehicle_is_asked_for_its_telemetry_streams():
    vehicle = VehicleDouble(system_id=7, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA)
    link = MavlinkLink(
        f"udpout:127.0.0.1:{vehicle.port}", policy=SendPolicy(keepalive_hz=0)
    ).start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        assert link.vehicle().autopilot == "ardupilot"
        fly_a_frame(link, vehicle)
        asked = vehicle.of_type("REQUEST_DATA_STREAM")
        assert {(m.req_stream_id, m.req_message_rate) for m in asked} == set(ARDUPILOT_STREAMS)
        assert all(m.start_stop == 1 and m.target_system == 7 for m in asked)
    finally:
        link.close()
        vehicle.close()


def test_a_px4_vehicle_is_not_asked():
    vehicle = VehicleDouble(system_id=1, autopilot=mavlink.MAV_AUTOPILOT_PX4)
    link = MavlinkLink(
        f"udpout:127.0.0.1:{vehicle.port}", policy=SendPolicy(keepalive_hz=0)
    ).start()
    try:
        assert wait_for(lambda: link.vehicle().link_up)
        fly_a_frame(link, vehicle)
        assert vehicle.of_type("REQUEST_DATA_STREAM") == []
    finally:
        link.close()
        vehicle.close()
