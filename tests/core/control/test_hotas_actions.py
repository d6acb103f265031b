"""Issue 22's payload commands (camera, servo, gimbal) go through the authority: refused during
an e-stop and with no vehicle, sent otherwise; none can bypass the e-stop."""

from __future__ import annotations

from test_readiness import Rig


def test_payload_commands_are_requests_the_authority_refuses_during_an_estop():
    rig = Rig()
    sent: list[str] = []
    result = rig.auth.request_command("servo 9 to 1900 µs", lambda: sent.append("servo"))
    assert result.ok and sent == ["servo"]
    rig.auth.estop("test")
    result = rig.auth.request_command("camera shot", lambda: sent.append("camera"))
    assert result.status == "refused" and "e-stop" in result.reason
    assert sent == ["servo"]
    assert any("camera shot refused" in n for n in rig.notices)


def test_payload_commands_need_a_vehicle():
    rig = Rig()
    rig.heartbeat(link_up=False)
    sent: list[str] = []
    result = rig.auth.request_command("gimbal centre", lambda: sent.append("gimbal"))
    assert result.status == "refused" and "no vehicle" in result.reason
    assert sent == []
