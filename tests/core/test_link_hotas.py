"""Issue 22 on the wire: MANUAL_CONTROL's aux1-aux6 with enabled_extensions and buttons2, RC
override channels 5-18 from a profile's channel map, gimbal rates (Gimbal Protocol v2) and the
payload commands' encodings."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.link import accessories as A
from app.core.link.errors import LinkError
from app.core.link.payload import (
    RcChannelMap,
    encode_manual_control,
    manual_control_payload,
    rc_override_payload,
)
from app.core.types import ControlFrame


def frame(**kw) -> ControlFrame:
    base = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "throttle": 0.0, "buttons": 0}
    base.update(kw)
    return ControlFrame(t_event_ns=0, seq=1, **base)


def _decode(msg):
    sender = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    receiver = mavlink2.MAVLink(None)
    return receiver.parse_buffer(msg.pack(sender))[0]


def test_manual_control_carries_aux_with_enabled_extensions_and_32_buttons():
    f = frame(roll=0.5, buttons=0x8001_0003, aux={"aux1": 0.25, "aux3": -1.5, "gimbal_yaw": 1.0})
    p = manual_control_payload(f)
    assert p["aux1"] == 250 and p["aux3"] == -1000  # clamped to -1..1
    assert "aux2" not in p and "gimbal_yaw" not in p  # the gimbal goes by Gimbal Protocol v2
    assert p["enabled_extensions"] == (1 << 2) | (1 << 4)  # bit 2 + i = aux(i+1)
    msg = _decode(encode_manual_control(mavlink2.MAVLink(None), 1, p))
    assert (msg.y, msg.buttons, msg.buttons2) == (500, 0x0003, 0x8001)
    assert msg.enabled_extensions == 0b10100
    assert (msg.aux1, msg.aux2, msg.aux3) == (250, 0, -1000)
    # Without aux: today's payload, no extension field.
    assert "enabled_extensions" not in manual_control_payload(frame(roll=0.5))


def test_rc_override_sends_mapped_aux_channels_and_releases_absent_ones():
    rc = RcChannelMap().with_extra({"aux2": 6, "aux1": 5, "gimbal_pitch": 12})
    p = rc_override_payload(frame(aux={"aux2": 1.0, "gimbal_pitch": -0.5}), rc)
    assert p["ch6"] == 2000
    assert p["ch12"] == 1250
    assert p["ch5"] == 0  # aux1 mapped but nothing gives it now: released
    p = rc_override_payload(frame(), rc)
    assert p["ch12"] == 65534  # on ch9-18 release is UINT16_MAX-1 (0 would mean "ignore")
    assert (p["ch1"], p["ch3"]) == (1500, 1000)  # the sticks as before
    with pytest.raises(LinkError, match="channel 3 given to both throttle and aux1"):
        RcChannelMap().with_extra({"aux1": 3})
    # A new map from the profiles replaces the old extra channels.
    assert "aux2" not in rc.with_extra({"aux1": 5}).channels


def test_gimbal_rates_repeat_while_held_and_stop_once():
    g = A.GimbalRates(max_rate_dps=90.0, rate_hz=20.0)
    ms = 1_000_000
    first = g.update({"gimbal_pitch": 0.5}, 0)
    assert first == pytest.approx((math.radians(45.0), 0.0))
    assert g.update({"gimbal_pitch": 0.5}, 10 * ms) is None  # within the 50 ms period
    assert g.update({"gimbal_pitch": 0.5}, 50 * ms) == first  # repeated while held
    assert g.update({"gimbal_pitch": 2.0, "gimbal_yaw": -1.0}, 60 * ms) == pytest.approx(
        (math.radians(90.0), math.radians(-90.0))
    )
    assert g.update(None, 70 * ms) == (0.0, 0.0)  # not engaged any more: stop, once
    assert g.update(None, 200 * ms) is None
    assert g.update({}, 300 * ms) is None


def test_gimbal_and_command_encodings():
    mav = mavlink2.MAVLink(None)
    msg = _decode(A.encode_pitchyaw_rates(mav, 1, 1, 0.5, -0.25))
    assert msg.get_type() == "GIMBAL_MANAGER_SET_PITCHYAW"
    assert math.isnan(msg.pitch) and math.isnan(msg.yaw)  # rates only
    assert (msg.pitch_rate, msg.yaw_rate) == pytest.approx((0.5, -0.25))
    assert A.camera_command("ardupilot")[1] == mavlink2.MAV_CMD_DO_DIGICAM_CONTROL
    assert A.camera_command("px4")[1] == mavlink2.MAV_CMD_IMAGE_START_CAPTURE
    assert A.servo_command(9, 1900)[1:] == (mavlink2.MAV_CMD_DO_SET_SERVO, (9.0, 1900.0))
    _verb, command, params = A.gimbal_center_command()
    assert command == mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW and params[:2] == (0.0, 0.0)
