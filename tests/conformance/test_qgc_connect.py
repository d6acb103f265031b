"""QGroundControl's connection sequence, replayed from its documentation against the built-in
vehicle: every request gets its answer. Which requests, and where the sequence was taken from,
is in docs/sitl.md ("What QGroundControl asks at connect")."""

from __future__ import annotations

import pytest
from conformance_peer import RawGcs, of_type
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from app.core.sim.vehicle import SimVehicle

ANSWER_TIMEOUT_S = 3.0
REQUEST_MESSAGE = mavlink.MAV_CMD_REQUEST_MESSAGE


def ack_of(cmd: int):
    def answered(msg) -> bool:
        return (
            msg.get_type() == "COMMAND_ACK"
            and msg.command == cmd
            and (msg.target_system, msg.target_component) == (255, 190)
        )

    return answered


def is_type(name: str, **fields):
    def answered(msg) -> bool:
        return msg.get_type() == name and all(getattr(msg, k) == v for k, v in fields.items())

    return answered


def request_message(msg_id: int, *more: float):
    return lambda gcs: gcs.command(REQUEST_MESSAGE, msg_id, *more)


def qgc_sequence(autopilot: str) -> list[tuple[str, object, list]]:
    """(what, how to send it, what must come back) in QGC's order for that firmware."""
    steps = [
        (
            "REQUEST_MESSAGE AUTOPILOT_VERSION",
            request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION),
            [ack_of(REQUEST_MESSAGE), is_type("AUTOPILOT_VERSION")],
        ),
    ]
    if autopilot == "px4":  # QGC skips this one for ArduPilot
        steps.append(
            (
                "REQUEST_MESSAGE PROTOCOL_VERSION",
                request_message(300),
                [ack_of(REQUEST_MESSAGE), lambda m: m.get_type() == "UNKNOWN_300"],
            )
        )
    steps += [
        (
            "REQUEST_MESSAGE COMPONENT_METADATA",
            request_message(397),
            [ack_of(REQUEST_MESSAGE)],
        ),
        (
            "REQUEST_MESSAGE COMPONENT_INFORMATION",
            request_message(395),
            [ack_of(REQUEST_MESSAGE)],
        ),
        ("REQUEST_MESSAGE AVAILABLE_MODES", request_message(435, 1), [ack_of(REQUEST_MESSAGE)]),
        (
            "PARAM_REQUEST_LIST",
            lambda gcs: gcs.send(gcs.mav.param_request_list_encode(1, 1)),
            [lambda m: m.get_type() == "PARAM_VALUE" and m.param_index == m.param_count - 1],
        ),
    ]
    for mission_type, label in ((0, "mission"), (1, "fence"), (2, "rally")):
        steps.append(
            (
                f"MISSION_REQUEST_LIST {label}",
                lambda gcs, t=mission_type: gcs.send(gcs.mav.mission_request_list_encode(1, 1, t)),
                [is_type("MISSION_COUNT", mission_type=mission_type, count=0)],
            )
        )
    steps += [
        (
            "REQUEST_MESSAGE HOME_POSITION",
            request_message(mavlink.MAVLINK_MSG_ID_HOME_POSITION),
            [ack_of(REQUEST_MESSAGE), is_type("HOME_POSITION")],
        ),
        (
            "MAV_CMD_GET_HOME_POSITION",
            lambda gcs: gcs.command(mavlink.MAV_CMD_GET_HOME_POSITION),
            [ack_of(mavlink.MAV_CMD_GET_HOME_POSITION), is_type("HOME_POSITION")],
        ),
        (
            "SET_MESSAGE_INTERVAL VFR_HUD 5 Hz",
            lambda gcs: gcs.command(
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_VFR_HUD, 200_000
            ),
            [ack_of(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)],
        ),
    ]
    return steps


@pytest.mark.parametrize("autopilot", ["px4", "ardupilot"])
def test_every_request_of_qgcs_connection_sequence_is_answered(autopilot):
    vehicle = SimVehicle("udpin:127.0.0.1:0", autopilot=autopilot).start()
    gcs = RawGcs(target=vehicle.address)
    try:
        gcs.heartbeat()
        beat = gcs.collect(ANSWER_TIMEOUT_S, until=lambda m: m.get_type() == "HEARTBEAT")
        assert of_type(beat, "HEARTBEAT"), "no HEARTBEAT: QGC would never create the vehicle"
        unanswered = []
        for what, send, expected in qgc_sequence(autopilot):
            pending = list(expected)
            send(gcs)

            def done(msg, pending=pending) -> bool:
                pending[:] = [want for want in pending if not want(msg)]
                return not pending

            gcs.collect(ANSWER_TIMEOUT_S, until=done)
            if pending:
                unanswered.append(what)
        assert unanswered == []
        params = of_type(gcs.received, "PARAM_VALUE")
        assert len({p.param_index for p in params}) == params[0].param_count  # the whole list
        acks = {m.command: m.result for m in of_type(gcs.received, "COMMAND_ACK")}
        assert acks[mavlink.MAV_CMD_SET_MESSAGE_INTERVAL] == mavlink.MAV_RESULT_ACCEPTED
        if autopilot == "ardupilot":
            # QGC's APM plugin then asks for its stream rates (initializeStreamRates).
            gcs.send(gcs.mav.request_data_stream_encode(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 4, 1))
            gcs.collect(0.6)
            attitude = of_type(gcs.collect(2.0), "ATTITUDE")
            assert 4 <= len(attitude) <= 14, len(attitude)  # 4 Hz, no longer 50 Hz
    finally:
        gcs.close()
        vehicle.stop()
