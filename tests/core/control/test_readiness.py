"""Vehicle truth in the safety authority (issue 19, 18 "Why", 20.3): arming as a request kept
until the vehicle can take it, the arm interlock, vehicle changes ending the engagement, the
e-stop across a change and its reset, the core events. Fake clock, recorded actions, a scripted
vehicle; the same Rig as test_authority."""

from __future__ import annotations

import itertools
from dataclasses import replace

from app.core.control.safety import ControlStatus, SafetyArbiter, SafetyConfig
from app.core.types import ControlFrame, SafetyState, VehicleState

MS = 1_000_000
ACCEPTED, TEMPORARILY_REJECTED, DENIED = 0, 1, 2


class Clock:
    def __init__(self) -> None:
        self.t = 1_000 * MS

    def __call__(self) -> int:
        return self.t


class Actions:
    def __init__(self, clock: Clock) -> None:
        self.clock = clock
        self.calls: list[str] = []
        self.times: dict[str, list[int]] = {}
        self.frames: list[ControlFrame] = []

    def _note(self, name: str) -> None:
        self.calls.append(name)
        self.times.setdefault(name, []).append(self.clock.t)

    def stop_sending(self) -> None:
        self._note("stop_sending")

    def force_disarm(self) -> None:
        self._note("force_disarm")

    def cancel_force_disarm(self) -> None:
        self._note("cancel_force_disarm")

    def set_mode(self, name: str) -> None:
        self._note(f"set_mode:{name}")

    def park_motion(self) -> None:
        self._note("park_motion")

    def send_frame(self, frame: ControlFrame) -> None:
        self._note("send_frame")
        self.frames.append(frame)

    def arm(self) -> None:
        self._note("arm")

    def disarm(self) -> None:
        self._note("disarm")

    def count(self, name: str) -> int:
        return self.calls.count(name)


class Rig:
    """Authority + clock + a PX4-like vehicle (reports readiness in SYS_STATUS)."""

    def __init__(self, vehicle: VehicleState | None = None, **config) -> None:
        self.clock = Clock()
        self.actions = Actions(self.clock)
        self.notices: list[str] = []
        self.events: list[tuple[str, str]] = []
        self.auth = SafetyArbiter(
            SafetyConfig(**config),
            self.actions,
            clock=self.clock,
            on_notice=self.notices.append,
            on_event=lambda kind, text: self.events.append((kind, text)),
        )
        self.vehicle = vehicle or VehicleState(
            link_up=True,
            system_id=1,
            component_id=1,
            autopilot="px4",
            mav_type=2,
            mode="POSCTL",
            epoch=1,
            prearm_ok=False,
            address=("127.0.0.1", 18570),
        )
        self.heartbeat()

    def heartbeat(self, **changes) -> None:
        self.vehicle = replace(self.vehicle, t_heartbeat_ns=self.clock.t, **changes)
        self.auth.observe_vehicle(self.vehicle)

    def run(self, ms: float, *, throttle: float = 0.0, frames: bool = True) -> None:
        end = self.clock.t + int(ms * MS)
        next_hb = self.clock.t
        while self.clock.t < end:
            self.clock.t += 5 * MS
            if self.vehicle.link_up and self.clock.t >= next_hb:
                self.heartbeat()
                next_hb = self.clock.t + 100 * MS
            if frames:
                self.auth.filter(frame(throttle=throttle), vehicle=self.vehicle)
            self.auth.tick(vehicle=self.vehicle)

    def run_until(self, predicate, ms: float, **kw) -> bool:
        for _ in range(int(ms / 5)):
            if predicate():
                return True
            self.run(5, **kw)
        return predicate()

    def engage(self) -> None:
        self.auth.filter(frame())
        self.auth.request_engage()
        self.run(400)
        assert self.auth.state is SafetyState.ENGAGED, self.auth.reason

    def status(self) -> ControlStatus:
        return self.auth.status()

    def kinds(self) -> list[str]:
        return [kind for kind, _text in self.events]


def frame(throttle: float = 0.0) -> ControlFrame:
    return ControlFrame(0.0, 0.0, 0.0, throttle, 0, 5, 1)


# ------------------------------------------------------------- 19.1 / 18: arms once it is ready
def test_arm_waits_for_streaming_the_mode_answer_and_the_prearm_bit_then_sends_one():
    rig = Rig(auto_engage=True, auto_arm=True)
    rig.auth.mode_requested("STABILIZED")  # the link asked for the demo's mode at link up
    rig.run(1_500)
    assert rig.auth.state is SafetyState.ENGAGED
    assert rig.actions.count("arm") == 0, "armed before the vehicle could take it"
    assert "mode STABILIZED" in rig.status().arm_pending
    rig.auth.mode_answered(True, "mode STABILIZED accepted")
    rig.run(200)
    assert rig.actions.count("arm") == 0
    assert rig.status().arm_pending == "waiting for the vehicle's pre-arm checks"
    rig.heartbeat(prearm_ok=True)  # SYS_STATUS: the health bit is on
    assert rig.run_until(lambda: rig.actions.count("arm") == 1, 100)
    assert rig.kinds().count("arm_requested") == 1
    rig.auth.arm_answered(ACCEPTED, "arming accepted")
    rig.heartbeat(armed=True)
    rig.run(3_000)
    assert rig.actions.count("arm") == 1
    assert rig.kinds().count("armed") == 1
    assert rig.status().arm_pending == ""


def test_arm_needs_the_sticks_streaming_for_half_a_second_first():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    since = rig.clock.t - 400 * MS  # frames at throttle zero since the engage began
    assert rig.auth.request_arm().status == "pending"
    assert rig.run_until(lambda: rig.actions.count("arm") == 1, 1_000)
    assert rig.actions.times["arm"][0] - since >= 500 * MS


def test_temporarily_rejected_is_retried_every_second_and_said_once_per_change():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    rig.auth.request_arm()
    assert rig.run_until(lambda: rig.actions.count("arm") == 1, 1_000)
    for _ in range(4):
        rig.auth.arm_answered(TEMPORARILY_REJECTED, "arming temporarily rejected: not ready")
        count = rig.actions.count("arm")
        assert rig.run_until(lambda n=count: rig.actions.count("arm") == n + 1, 1_500)
    times = rig.actions.times["arm"]
    assert all(b - a >= 1_000 * MS for a, b in itertools.pairwise(times)), times
    said = [n for n in rig.notices if "not yet" in n]
    assert len(said) == 1, rig.notices  # the same words: said once
    rig.auth.arm_answered(TEMPORARILY_REJECTED, "arming temporarily rejected: heading")
    assert len([n for n in rig.notices if "not yet" in n]) == 2
    assert "vehicle says not yet: heading" in rig.status().arm_pending


def test_temporarily_rejected_gives_up_after_the_bounded_time():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True), arm_timeout_s=3.0)
    rig.engage()
    rig.auth.request_arm()
    for _ in range(10):
        if not rig.run_until(lambda: rig.status().arm_pending.startswith("arm sent"), 1_500):
            break
        rig.auth.arm_answered(TEMPORARILY_REJECTED, "arming temporarily rejected: not ready")
    assert rig.status().arm_pending == ""
    assert 3 <= rig.actions.count("arm") <= 4
    assert any("given up after 3 s" in n for n in rig.notices), rig.notices
    rig.run(3_000)
    assert rig.actions.count("arm") <= 4


def test_denied_or_failed_ends_the_request_with_the_vehicles_words():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    rig.auth.request_arm()
    assert rig.run_until(lambda: rig.actions.count("arm") == 1, 1_000)
    rig.auth.arm_answered(DENIED, "arming denied: throttle not at zero")
    rig.run(5_000)
    assert rig.actions.count("arm") == 1
    assert ("arm_refused", "arming denied: throttle not at zero") in rig.events
    assert rig.status().arm_pending == ""


def test_disengage_ends_a_pending_arm():
    rig = Rig(auto_engage=True, auto_arm=True)  # the pre-arm checks never pass
    rig.run(1_500)
    assert rig.status().arm_pending
    rig.auth.disengage()
    rig.heartbeat(prearm_ok=True)
    rig.run(3_000)
    assert rig.actions.count("arm") == 0 and rig.status().arm_pending == ""


# ------------------------------------------------------------- 20.3: the arm interlock
def test_arm_allowed_only_engaged_with_throttle_at_zero():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.run(100)
    status = rig.status()
    assert not status.arm_allowed and "engage first" in status.arm_blocker
    assert rig.auth.request_arm().status == "refused"
    rig.engage()
    rig.run(100, throttle=0.59)
    status = rig.status()
    assert not status.arm_allowed and "throttle at 59 %" in status.arm_blocker
    assert rig.auth.request_arm().status == "refused"
    rig.run(100)
    assert rig.status().arm_allowed
    assert rig.actions.count("arm") == 0


# ------------------------------------------------------------- 19.2 / 19.4: vehicle changes
def test_a_vehicle_change_while_engaged_disengages_and_needs_a_new_engage():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True), auto_engage=True)
    rig.run(500)
    assert rig.auth.state is SafetyState.ENGAGED
    engaged_epoch = rig.auth.engaged_epoch
    # The same system from a new address (restarted), already armed: a new vehicle epoch.
    rig.heartbeat(epoch=2, armed=True, change_reason="system 1 now at 127.0.0.1:40000 (was ...)")
    assert rig.auth.filter(frame(throttle=0.0), vehicle=rig.vehicle) is None
    assert rig.auth.state is SafetyState.DISENGAGED
    assert "vehicle changed" in rig.auth.reason and "engage again" in rig.auth.reason
    assert "127.0.0.1:40000" in rig.status().vehicle_change
    rig.run(3_000)
    assert rig.auth.state is SafetyState.DISENGAGED, "flew the new vehicle without an engage"
    assert rig.auth.request_engage().status in ("engaged", "pending")
    rig.run(400)
    assert rig.auth.state is SafetyState.ENGAGED
    assert rig.auth.engaged_epoch == 2 != engaged_epoch


def test_a_reboot_while_engaged_cancels_the_arm_and_the_automation():
    rig = Rig(auto_engage=True, auto_arm=True)
    rig.run(1_000)
    assert rig.status().arm_pending
    rig.heartbeat(epoch=2, change_reason="system 1 restarted")
    rig.run(10)
    assert rig.auth.state is SafetyState.DISENGAGED and rig.status().arm_pending == ""
    rig.heartbeat(prearm_ok=True)
    rig.run(5_000)
    assert rig.auth.state is SafetyState.DISENGAGED and rig.actions.count("arm") == 0


def test_an_estop_stays_latched_across_a_vehicle_change_and_disarms_the_new_one():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    rig.heartbeat(armed=True)
    rig.auth.estop("test")
    rig.heartbeat(armed=False)
    rig.run(300)
    assert rig.status().estop_detail.startswith("vehicle disarmed")
    before = rig.actions.count("force_disarm")
    rig.heartbeat(epoch=2, armed=True, change_reason="system 1 restarted")
    rig.run(500)
    assert rig.auth.state is SafetyState.ESTOP
    assert rig.actions.count("force_disarm") >= before + 3
    assert not rig.status().estop_detail.startswith("vehicle disarmed")
    rig.heartbeat(armed=False)
    rig.run(300)
    assert rig.status().estop_detail.startswith("vehicle disarmed")
    assert rig.kinds().count("estop") == 1 and rig.kinds().count("estop_confirmed") == 2


# ------------------------------------------------------------- 19.5: reset, DENIED
def test_reset_cancels_the_links_force_disarm_and_denied_is_said():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    rig.heartbeat(armed=True)
    rig.auth.estop("SIGUSR1")
    rig.auth.force_disarm_refused("force disarm denied by the vehicle: Disarming denied: flying")
    rig.run(200)
    assert "denied by the vehicle" in rig.status().estop_detail
    assert "flying" in rig.status().estop_detail
    assert rig.auth.reset_estop()
    assert rig.actions.count("cancel_force_disarm") == 1
    sent = rig.actions.count("force_disarm")
    rig.run(2_000)
    assert rig.actions.count("force_disarm") == sent


# ------------------------------------------------------------- land / hold / status
def test_mode_requests_go_through_the_authority():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    assert rig.auth.request_mode("AUTO.LAND", "land").ok
    assert rig.actions.calls[-1] == "set_mode:AUTO.LAND"
    rig.auth.estop("test")
    refused = rig.auth.request_mode("AUTO.LOITER", "hold")
    assert refused.status == "refused" and "e-stop" in refused.reason
    rig.heartbeat(link_up=False)
    rig.auth.reset_estop()
    assert rig.auth.request_mode("AUTO.LAND").status == "refused"


def test_status_names_the_vehicle_and_the_others_heard():
    from app.core.types import HeardVehicle

    ours = HeardVehicle(1, 1, "px4", 2, False, ("127.0.0.1", 18570), 1)
    other = HeardVehicle(2, 1, "px4", 2, True, ("127.0.0.1", 18571), 1)
    rig = Rig()
    rig.heartbeat(vehicles=(ours, other))
    status = rig.status()
    assert status.vehicle_text == "system 1 (px4, quadrotor) at 127.0.0.1:18570"
    assert status.other_vehicles == 1


def test_failsafe_events_once_per_occurrence():
    rig = Rig(vehicle=replace(Rig().vehicle, prearm_ok=True))
    rig.engage()
    rig.heartbeat(armed=True)
    rig.run(200)
    rig.auth.device_lost("stick-1", "stick")
    rig.run(500)
    rig.heartbeat(armed=False)
    rig.run(500)
    kinds = rig.kinds()
    assert kinds.count("failsafe") == 1 and kinds.count("failsafe_end") == 1
    assert kinds.count("armed") == 1 and kinds.count("vehicle_disarmed") == 1


def test_an_estop_before_any_vehicle_is_kept_and_carried_out_when_one_appears():
    rig = Rig(vehicle=VehicleState())  # nothing heard yet
    rig.auth.estop("SIGUSR1")
    rig.run(300, frames=False)
    assert rig.auth.state is SafetyState.ESTOP
    before = rig.actions.count("force_disarm")
    # The vehicle appears, armed (a bridge restarted while it flies): force-disarmed.
    rig.heartbeat(link_up=True, system_id=1, component_id=1, autopilot="px4", epoch=1, armed=True)
    rig.run(500, frames=False)
    assert rig.actions.count("force_disarm") >= before + 3
    rig.heartbeat(armed=False)
    rig.run(200, frames=False)
    assert rig.status().estop_detail == "vehicle disarmed (seen in its heartbeat)"
    assert rig.kinds().count("estop_confirmed") == 1
