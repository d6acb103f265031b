"""The safety authority as one state machine (fake clock, recorded actions, scripted vehicle):
one-shot automation, e-stop confirmed only by the vehicle's heartbeat, calibration hold,
device-loss refusals, the end of a failsafe, and refusal reasons said once (issue 12)."""

from __future__ import annotations

import logging
from dataclasses import replace

import pytest

from app.core.control.safety import ControlStatus, SafetyArbiter, SafetyConfig
from app.core.types import ControlFrame, SafetyState, VehicleState

MS = 1_000_000


class Clock:
    def __init__(self) -> None:
        self.t = 1_000 * MS

    def __call__(self) -> int:
        return self.t


class Actions:
    def __init__(self) -> None:
        self.calls: list[str] = []

    def stop_sending(self) -> None:
        self.calls.append("stop_sending")

    def force_disarm(self) -> None:
        self.calls.append("force_disarm")

    def set_mode(self, name: str) -> None:
        self.calls.append(f"set_mode:{name}")

    def park_motion(self) -> None:
        self.calls.append("park_motion")

    def send_frame(self, frame: ControlFrame) -> None:
        self.calls.append("send_frame")

    def arm(self) -> None:
        self.calls.append("arm")

    def disarm(self) -> None:
        self.calls.append("disarm")

    def count(self, name: str) -> int:
        return self.calls.count(name)


class Rig:
    """Authority + clock + a vehicle whose heartbeat the test scripts."""

    def __init__(self, **config) -> None:
        self.clock = Clock()
        self.actions = Actions()
        self.notices: list[str] = []
        self.auth = SafetyArbiter(
            SafetyConfig(**config), self.actions, clock=self.clock, on_notice=self.notices.append
        )
        self.vehicle = VehicleState(link_up=True, system_id=1, component_id=1, mode="POSCTL")
        self.heartbeat()

    def heartbeat(self, **changes) -> None:
        self.vehicle = replace(self.vehicle, t_heartbeat_ns=self.clock.t, **changes)
        self.auth.observe_vehicle(self.vehicle)

    def run(self, ms: float, step_ms: float = 5.0, *, heartbeat_ms: float = 100.0, **stick) -> None:
        """Tick like the input thread; the vehicle's heartbeat keeps coming unless link_up is
        False."""
        end = self.clock.t + int(ms * MS)
        next_hb = self.clock.t
        while self.clock.t < end:
            self.clock.t += int(step_ms * MS)
            if self.vehicle.link_up and self.clock.t >= next_hb:
                self.heartbeat()
                next_hb = self.clock.t + int(heartbeat_ms * MS)
            self.auth.filter(frame(**stick))
            self.auth.tick(vehicle=self.vehicle)

    @property
    def state(self) -> SafetyState:
        return self.auth.state

    def status(self) -> ControlStatus:
        return self.auth.status()

    def engage(self) -> None:
        self.auth.filter(frame())
        self.auth.request_engage()
        self.run(400)
        assert self.state is SafetyState.ENGAGED, self.auth.reason


def frame(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.0) -> ControlFrame:
    return ControlFrame(roll, pitch, yaw, throttle, 0, 5, 1)


# ---------------------------------------------------------------- case 1: arm once, never re-arm
def test_auto_arm_arms_once_on_the_first_engage_and_never_after_a_vehicle_disarm():
    rig = Rig(auto_engage=True, auto_arm=True)
    rig.run(1_000)  # engaged after 300 ms, the arm after 0.5 s of sticks streaming
    assert rig.state is SafetyState.ENGAGED
    assert rig.actions.count("arm") == 1
    rig.heartbeat(armed=True)
    rig.run(200)
    # "Disarmed by landing" / "not taken off in time" / another GCS: the vehicle disarms itself.
    rig.heartbeat(armed=False)
    rig.run(10_000)
    assert rig.actions.count("arm") == 1, "re-armed by itself"
    assert rig.state is SafetyState.ENGAGED
    assert "Arm to fly again" in rig.status().next_step
    assert "up to you" in rig.status().auto_arm_note


def test_estop_reset_never_re_engages_or_re_arms():
    rig = Rig(auto_engage=True, auto_arm=True)
    rig.run(1_000)
    rig.heartbeat(armed=True)
    rig.auth.estop("test")
    rig.heartbeat(armed=False)
    rig.run(300)
    assert rig.auth.reset_estop()
    rig.run(5_000)
    assert rig.state is SafetyState.DISENGAGED
    assert rig.actions.count("arm") == 1


def test_demo_loop_may_re_arm_for_its_next_circuit_and_says_so():
    rig = Rig(auto_engage=True, auto_arm=True, demo_loop=True)
    rig.run(1_000)
    rig.heartbeat(armed=True)
    rig.run(3_500)
    rig.heartbeat(armed=False)  # the demo circuit landed, the built-in vehicle disarmed
    rig.run(200)
    assert "next circuit" in rig.status().auto_arm_note
    rig.run(3_000)
    assert rig.actions.count("arm") == 2
    # An operator's disengage ends it, as everywhere.
    rig.auth.disengage()
    rig.heartbeat(armed=False)
    rig.run(5_000)
    assert rig.actions.count("arm") == 2
    assert rig.state is SafetyState.DISENGAGED


def test_operator_arm_is_sent_once_per_request():
    rig = Rig()
    rig.engage()
    assert rig.auth.request_arm().ok
    rig.run(5_000)
    assert rig.actions.count("arm") == 1


# ---------------------------------------------------------------- case 2: disengage sticks
def test_operator_disengage_stands_with_auto_engage():
    rig = Rig(auto_engage=True)
    rig.run(500)
    assert rig.state is SafetyState.ENGAGED
    rig.auth.disengage()
    rig.run(3_000)
    assert rig.state is SafetyState.DISENGAGED, "auto-engage undid the operator's disengage"
    assert rig.auth.request_engage().status == "engaged"  # the operator asks again: it engages


def test_estop_before_auto_engage_cancels_it():
    rig = Rig(auto_engage=True)
    rig.auth.estop("early")
    rig.auth.reset_estop()
    rig.run(2_000)
    assert rig.state is SafetyState.DISENGAGED


def test_refusal_reasons_are_said_when_they_change_not_per_tick(caplog):
    rig = Rig(auto_engage=True)
    with caplog.at_level(logging.WARNING, logger="app.core.control.safety"):
        rig.run(2_000, roll=0.33)  # 400 ticks off centre, the stick wobbling a little
        rig.run(2_000, roll=0.35)
    assert rig.state is SafetyState.DISENGAGED
    lines = [r for r in caplog.records if "auto-engage waiting" in r.getMessage()]
    assert len(lines) == 1, [r.getMessage() for r in caplog.records]
    assert rig.notices == ["auto-engage waiting: roll at +0.33, centre it"]
    rig.run(1_000, throttle=0.5)
    assert rig.notices[-1].endswith("throttle at 50 %, pull it to zero")


# ---------------------------------------------------------------- case 10: no vehicle, no engage
def test_no_engage_and_no_arm_without_a_vehicle_heartbeat():
    rig = Rig(auto_engage=True, auto_arm=True)
    rig.heartbeat(link_up=False)
    rig.auth._vehicle_known = False  # never seen: as at start-up
    rig.auth.observe_vehicle(VehicleState())
    rig.vehicle = VehicleState()
    rig.run(2_000)
    assert rig.state is SafetyState.DISENGAGED
    status = rig.status()
    assert not status.engage_allowed and "no vehicle heartbeat" in status.engage_blocker
    assert not status.arm_allowed and "heartbeat" in status.arm_blocker
    assert rig.auth.request_arm().status == "refused"
    assert rig.actions.count("arm") == 0
    # The vehicle appears: the one-shot automation goes ahead.
    rig.vehicle = VehicleState(link_up=True, system_id=1, component_id=1)
    rig.run(1_200)
    assert rig.state is SafetyState.ENGAGED
    assert rig.actions.count("arm") == 1


# ---------------------------------------------------------------- e-stop: heartbeat-confirmed
def test_estop_repeats_force_disarm_at_10hz_until_the_heartbeat_shows_disarmed():
    rig = Rig()
    rig.engage()
    rig.heartbeat(armed=True)
    rig.actions.calls.clear()
    rig.auth.estop("test")
    assert rig.actions.calls[:2] == ["stop_sending", "force_disarm"]
    assert rig.status().estop_detail.startswith("force-disarm sent")
    rig.heartbeat(armed=True)
    # The vehicle ignores the first ones (lost datagrams, a spoofed ack meanwhile: no matter).
    rig.run(1_000)
    sent = rig.actions.count("force_disarm")
    assert 8 <= sent <= 13, sent
    assert "vehicle disarmed" not in rig.status().estop_detail
    rig.heartbeat(armed=False)
    rig.run(1_000)
    assert rig.actions.count("force_disarm") == sent
    status = rig.status()
    assert status.estop_detail == "vehicle disarmed (seen in its heartbeat)"
    assert "Reset E-stop" in status.next_step
    assert status.alarm == "ESTOP"


def test_estop_with_the_link_lost_says_disarm_not_confirmed_and_resumes_when_back():
    rig = Rig()
    rig.engage()
    rig.heartbeat(armed=True)
    rig.auth.estop("test")
    rig.heartbeat(link_up=False, armed=True)
    rig.run(500)
    assert rig.status().estop_detail == "link lost: disarm NOT confirmed"
    sent = rig.actions.count("force_disarm")
    rig.run(500)
    assert rig.actions.count("force_disarm") == sent  # nobody to send to
    rig.heartbeat(link_up=True, armed=True)  # back, still armed: keep disarming
    rig.run(500)
    assert rig.actions.count("force_disarm") > sent


def test_a_burst_of_estops_is_one_estop():
    rig = Rig()
    rig.engage()
    for _ in range(200):
        rig.auth.estop("SIGUSR1")
    assert [t.new for t in rig.auth.transitions].count(SafetyState.ESTOP) == 1
    assert rig.actions.count("force_disarm") == 1
    assert rig.actions.count("park_motion") == 1


# ---------------------------------------------------------------- case 4: calibration hold
def test_calibration_refused_while_armed_with_the_reason():
    rig = Rig()
    rig.engage()
    rig.heartbeat(armed=True)
    result = rig.auth.hold_for_calibration("wizard")
    assert result.status == "refused" and "armed" in result.reason
    assert rig.state is SafetyState.ENGAGED
    assert rig.status().calibration_hold == ""


def test_calibration_disengages_first_and_holds_the_controls():
    rig = Rig(auto_engage=True)
    rig.run(500)
    assert rig.state is SafetyState.ENGAGED
    assert rig.auth.hold_for_calibration("wizard").ok
    assert rig.state is SafetyState.DISENGAGED
    assert rig.auth.filter(frame(throttle=1.0, roll=1.0)) is None  # the wizard's sweeps go nowhere
    result = rig.auth.request_engage()
    assert result.status == "refused" and "calibration" in result.reason
    assert rig.auth.request_arm().status == "refused"
    status = rig.status()
    assert status.calibration_hold == "wizard" and "calibration" in status.engage_blocker
    rig.auth.release_calibration("wizard")
    rig.run(2_000)
    assert rig.state is SafetyState.DISENGAGED  # nothing re-engages after the wizard


# ---------------------------------------------------------------- case 11: device loss
def test_arm_and_engage_refused_while_a_device_is_lost_and_failsafe_ends_when_landed():
    rig = Rig()
    rig.engage()
    rig.heartbeat(armed=True)
    rig.run(100, roll=0.33, throttle=0.6)
    rig.auth.device_lost("stick-1", "stick")
    assert rig.state is SafetyState.FAILSAFE
    shown = rig.auth.output_view(frame(roll=0.33, throttle=0.6))
    assert (shown.roll, shown.throttle) == (0.0, 0.5)  # what is shown is what goes out
    status = rig.status()
    assert status.alarm == "FAILSAFE" and "landing" in status.next_step
    assert not status.arm_allowed and "stick lost" in status.arm_blocker
    assert rig.auth.request_arm().status == "refused"
    rig.run(1_000, heartbeat_ms=100)
    assert rig.state is SafetyState.FAILSAFE
    rig.heartbeat(armed=False, mode="AUTO.LAND")  # landed; the autopilot disarmed
    rig.run(100)
    assert rig.state is SafetyState.DISENGAGED
    status = rig.status()
    assert "landed and disarmed after the failsafe" in status.next_step
    assert "stick lost, reconnect it" in status.next_step
    assert not status.engage_allowed and "stick lost" in status.engage_blocker
    rig.auth.device_fresh("stick-1")
    assert rig.status().engage_allowed


# ---------------------------------------------------------------- alarms
@pytest.mark.parametrize("armed", [False, True])
def test_link_lost_alarm_while_engaged_or_armed(armed):
    rig = Rig()
    if armed:
        rig.heartbeat(armed=True)
    else:
        rig.engage()
    rig.heartbeat(link_up=False)
    rig.run(50)
    assert rig.status().alarm == "LINK LOST"


def test_no_alarm_disengaged_and_disarmed_without_link():
    rig = Rig()
    rig.heartbeat(link_up=False)
    rig.run(50)
    assert rig.status().alarm == ""
