"""Safety arbiter: neutral check, engage hold, e-stop latch, failsafe per action (fake clock)."""

from __future__ import annotations

import threading

import pytest

from app.core.control.safety import EngageResult, SafetyArbiter, SafetyConfig
from app.core.types import ControlFrame, SafetyState, VehicleState

MS = 1_000_000


class Clock:
    def __init__(self) -> None:
        self.t = 1_000 * MS

    def __call__(self) -> int:
        return self.t

    def advance(self, ms: float) -> None:
        self.t += int(ms * MS)


class Recorder:
    """SafetyActions that remembers what the arbiter asked for, in order."""

    def __init__(self, with_send_frame: bool = True) -> None:
        self.calls: list[tuple[str, object]] = []
        if with_send_frame:
            self.send_frame = lambda frame: self.calls.append(("send_frame", frame))

    def stop_sending(self) -> None:
        self.calls.append(("stop_sending", None))

    def force_disarm(self) -> None:
        self.calls.append(("force_disarm", None))

    def set_mode(self, name: str) -> None:
        self.calls.append(("set_mode", name))

    def park_motion(self) -> None:
        self.calls.append(("park_motion", None))

    def names(self) -> list[str]:
        return [name for name, _ in self.calls]


# A vehicle heartbeat on the link (engaging needs one), disarmed.
VEHICLE_UP = VehicleState(link_up=True, system_id=1, component_id=1, t_heartbeat_ns=1)


def linked_arbiter(*args, **kwargs) -> SafetyArbiter:
    arbiter = SafetyArbiter(*args, **kwargs)
    arbiter.observe_vehicle(VEHICLE_UP)
    return arbiter


def frame(roll=0.0, pitch=0.0, yaw=0.0, throttle=0.0, actions=(), seq=1, **kw) -> ControlFrame:
    return ControlFrame(roll, pitch, yaw, throttle, 0, 5, seq, actions=actions, **kw)


@pytest.fixture
def rig():
    clock = Clock()
    actions = Recorder()
    seen = []
    arbiter = linked_arbiter(
        SafetyConfig(), actions, clock=clock, on_transition=lambda o, n, r: seen.append((o, n, r))
    )
    return arbiter, clock, actions, seen


def engage(arbiter: SafetyArbiter, clock: Clock) -> None:
    arbiter.filter(frame())
    assert arbiter.request_engage().status == "pending"
    clock.advance(310)
    arbiter.tick()
    assert arbiter.state is SafetyState.ENGAGED


def test_engage_refused_names_the_axis_and_value(rig):
    arbiter, _clock, _actions, _seen = rig
    arbiter.filter(frame(pitch=0.32))
    result = arbiter.request_engage()
    assert result == EngageResult("refused", "pitch at +0.32, centre it")
    arbiter.filter(frame(throttle=0.4))
    result = arbiter.request_engage()
    assert result.status == "refused" and "throttle at 40 %" in result.reason
    assert arbiter.state is SafetyState.DISENGAGED


def test_neutral_check_uses_dead_zone_plus_margin_on_normalised_values(rig):
    arbiter, clock, _actions, _seen = rig
    arbiter.set_dead_zones({"roll": 0.10})
    # final roll is 0 (inside the dead zone) but the stick sits at 0.14: dead zone 0.10 + 0.05 ok
    arbiter.filter(frame(normalised={"roll": 0.14}))
    assert arbiter.request_engage().status == "pending"
    arbiter.filter(frame(normalised={"roll": -0.2}))
    result = arbiter.request_engage()
    assert result.status == "refused" and result.reason.startswith("roll at -0.20")
    # Without a normalised value only the margin counts.
    arbiter.filter(frame(yaw=0.06))
    assert arbiter.request_engage().reason.startswith("yaw at +0.06")
    clock.advance(1)


def test_engage_only_after_hold_of_300_ms(rig):
    arbiter, clock, _actions, seen = rig
    arbiter.filter(frame())
    assert arbiter.request_engage().status == "pending"
    clock.advance(200)
    arbiter.filter(frame(seq=2))
    assert arbiter.state is SafetyState.DISENGAGED
    assert arbiter.filter(frame(seq=3)) is None  # nothing flows while disengaged
    clock.advance(110)
    arbiter.tick()  # a still stick sends no frames: tick completes the hold
    assert arbiter.state is SafetyState.ENGAGED
    assert seen[-1] == (SafetyState.DISENGAGED, SafetyState.ENGAGED, "neutral check passed")
    out = arbiter.filter(frame(roll=0.7, throttle=0.6, seq=4))
    assert out is not None and out.roll == 0.7 and out.throttle == 0.6
    assert arbiter.transitions[-1][1:3] == (SafetyState.DISENGAGED, SafetyState.ENGAGED)


def test_moving_the_stick_restarts_the_hold_and_times_out(rig):
    arbiter, clock, _actions, _seen = rig
    arbiter.filter(frame())
    arbiter.request_engage()
    clock.advance(250)
    arbiter.filter(frame(roll=0.5))  # moved: hold restarts
    clock.advance(100)
    arbiter.filter(frame())
    clock.advance(250)
    arbiter.tick()
    assert arbiter.state is SafetyState.DISENGAGED and arbiter.engage_pending
    clock.advance(60)
    arbiter.tick()
    assert arbiter.state is SafetyState.ENGAGED


def test_pending_engage_refused_after_timeout(rig):
    arbiter, clock, _actions, _seen = rig
    arbiter.filter(frame())
    arbiter.request_engage()
    for _ in range(60):  # jitter the stick for 6 s
        clock.advance(100)
        arbiter.filter(frame(pitch=0.3))
    assert arbiter.state is SafetyState.DISENGAGED
    assert not arbiter.engage_pending
    assert arbiter.last_engage_result.status == "refused"
    assert "pitch at +0.30" in arbiter.last_engage_result.reason


def test_engage_button_edge_in_frame_actions(rig):
    arbiter, clock, _actions, _seen = rig
    arbiter.filter(frame(actions=("engage",)))
    assert arbiter.engage_pending
    clock.advance(301)
    arbiter.filter(frame(seq=2))
    assert arbiter.state is SafetyState.ENGAGED
    assert arbiter.filter(frame(actions=("disengage",), seq=3)) is None
    assert arbiter.state is SafetyState.DISENGAGED


def test_estop_stops_disarms_parks_and_latches(rig):
    arbiter, clock, actions, seen = rig
    engage(arbiter, clock)
    actions.calls.clear()
    arbiter.estop("keyboard")
    assert actions.names() == ["stop_sending", "force_disarm", "park_motion"]
    assert arbiter.state is SafetyState.ESTOP
    assert seen[-1] == (SafetyState.ENGAGED, SafetyState.ESTOP, "e-stop from keyboard")
    assert arbiter.filter(frame(seq=9)) is None
    arbiter.disengage("operator")  # does not unlatch
    assert arbiter.state is SafetyState.ESTOP
    result = arbiter.request_engage()
    assert result.status == "refused" and "reset the e-stop" in result.reason
    clock.advance(1000)
    arbiter.tick()
    assert arbiter.state is SafetyState.ESTOP


def test_estop_from_a_mapped_button(rig):
    arbiter, clock, actions, _seen = rig
    engage(arbiter, clock)
    assert arbiter.filter(frame(roll=0.4, actions=("estop",))) is None
    assert arbiter.state is SafetyState.ESTOP
    assert "force_disarm" in actions.names()
    assert arbiter.reason == "e-stop from button"


def test_reset_then_a_new_neutral_check_is_needed(rig):
    arbiter, clock, _actions, seen = rig
    engage(arbiter, clock)
    arbiter.estop("gui")
    clock.advance(1000)
    assert arbiter.reset_estop() is True
    assert arbiter.state is SafetyState.DISENGAGED
    assert seen[-1][2] == "e-stop reset"
    # The stick was centred all along, but the hold counts only from the reset.
    assert arbiter.request_engage().status == "pending"
    clock.advance(150)
    arbiter.tick()
    assert arbiter.state is SafetyState.DISENGAGED
    clock.advance(200)
    arbiter.tick()
    assert arbiter.state is SafetyState.ENGAGED
    assert arbiter.reset_estop() is False  # nothing latched


def test_lost_device_blocks_engaging_until_fresh(rig):
    arbiter, _clock, _actions, _seen = rig
    arbiter.filter(frame())
    arbiter.device_lost("/dev/input/event5", "stick")
    result = arbiter.request_engage()
    assert result == EngageResult("refused", "stick lost, reconnect it")
    arbiter.device_fresh("/dev/input/event5")
    assert arbiter.faults == {}
    assert arbiter.request_engage().status in ("pending", "engaged")


@pytest.mark.parametrize("kind", ["lost", "stale"])
def test_failsafe_land_centres_sticks_and_switches_to_land(kind):
    clock, actions = Clock(), Recorder()
    arbiter = linked_arbiter(SafetyConfig(failsafe_action="land"), actions, clock=clock)
    engage(arbiter, clock)
    arbiter.filter(frame(roll=0.6, pitch=-0.3, yaw=0.2, throttle=0.8, seq=7))
    actions.calls.clear()
    getattr(arbiter, f"device_{kind}")("pedals-1", "pedals")
    assert arbiter.state is SafetyState.FAILSAFE
    assert arbiter.reason == f"pedals {kind}: failsafe land"
    sent = [f for name, f in actions.calls if name == "send_frame"]
    assert len(sent) == 1  # the link repeats it (keepalive) even if no more frames come
    assert (sent[0].roll, sent[0].pitch, sent[0].yaw, sent[0].throttle) == (0, 0, 0, 0.5)
    out = arbiter.filter(frame(roll=1.0, throttle=1.0, seq=8))
    assert out is not None and (out.roll, out.throttle, out.seq) == (0.0, 0.5, 8)
    # The land mode once the centred sticks have streamed for land_mode_after_s (1 s): real
    # PX4 takes a switch to AUTO.LAND followed by the sticks' step to centre for a takeover.
    clock.advance(900)
    arbiter.tick()
    assert ("set_mode", "LAND") not in actions.calls
    clock.advance(150)
    arbiter.tick()
    assert actions.calls.count(("set_mode", "LAND")) == 1
    clock.advance(2000)
    arbiter.tick()
    assert actions.calls.count(("set_mode", "LAND")) == 1  # asked once


def test_failsafe_land_mode_is_not_asked_after_the_operator_disengaged():
    clock, actions = Clock(), Recorder()
    arbiter = linked_arbiter(SafetyConfig(failsafe_action="land"), actions, clock=clock)
    engage(arbiter, clock)
    arbiter.filter(frame(roll=0.6, seq=7))
    arbiter.device_lost("stick-1", "stick")
    arbiter.disengage("operator")
    clock.advance(1500)
    arbiter.tick()
    assert ("set_mode", "LAND") not in actions.calls


def test_failsafe_land_without_send_frame_stops_rather_than_repeat_the_pilot():
    clock, actions = Clock(), Recorder(with_send_frame=False)
    arbiter = linked_arbiter(SafetyConfig(failsafe_action="land"), actions, clock=clock)
    engage(arbiter, clock)
    actions.calls.clear()
    arbiter.device_lost("stick-1")
    assert actions.names() == ["set_mode", "stop_sending"]


def test_failsafe_stop_sends_nothing():
    clock, actions = Clock(), Recorder()
    arbiter = linked_arbiter(SafetyConfig(failsafe_action="stop"), actions, clock=clock)
    engage(arbiter, clock)
    actions.calls.clear()
    arbiter.device_stale("stick-1")
    assert actions.names() == ["stop_sending"]
    assert arbiter.filter(frame(throttle=0.5)) is None
    assert arbiter.state is SafetyState.FAILSAFE


def test_failsafe_disarm_force_disarms():
    clock, actions = Clock(), Recorder()
    arbiter = linked_arbiter(SafetyConfig(failsafe_action="disarm"), actions, clock=clock)
    engage(arbiter, clock)
    actions.calls.clear()
    arbiter.device_lost("stick-1")
    assert actions.names() == ["stop_sending", "force_disarm"]
    assert arbiter.filter(frame()) is None


def test_failsafe_stays_until_reengaged_through_neutral_check(rig):
    arbiter, clock, _actions, _seen = rig
    engage(arbiter, clock)
    arbiter.device_lost("stick-1", "stick")
    arbiter.device_fresh("stick-1")  # back, but the state stays
    clock.advance(1000)
    arbiter.filter(frame(pitch=0.5))
    assert arbiter.state is SafetyState.FAILSAFE
    assert arbiter.request_engage().status == "refused"
    arbiter.filter(frame())
    assert arbiter.request_engage().status == "pending"
    clock.advance(300)
    arbiter.tick()
    assert arbiter.state is SafetyState.ENGAGED


def test_device_loss_while_disengaged_is_no_failsafe(rig):
    arbiter, _clock, actions, _seen = rig
    arbiter.device_lost("stick-1")
    assert arbiter.state is SafetyState.DISENGAGED
    assert actions.calls == []


def test_disengage_stops_the_link_and_a_sweep_repeats_it(rig):
    arbiter, clock, actions, _seen = rig
    engage(arbiter, clock)
    actions.calls.clear()
    arbiter.disengage("operator")
    assert actions.names() == ["stop_sending"]
    clock.advance(20)
    arbiter.tick()  # catches a frame the engine submitted just after the first stop
    assert actions.names() == ["stop_sending", "stop_sending"]
    clock.advance(20)
    arbiter.tick()
    assert actions.names() == ["stop_sending", "stop_sending"]


def test_filter_submit_runs_under_the_lock_so_estop_cannot_slip_between():
    clock, actions = Clock(), Recorder()
    arbiter = linked_arbiter(SafetyConfig(), actions, clock=clock)
    engage(arbiter, clock)
    order: list[str] = []
    in_submit, release = threading.Event(), threading.Event()

    def submit(out: ControlFrame) -> None:
        order.append("submit")
        in_submit.set()
        release.wait(2)

    worker = threading.Thread(target=arbiter.filter, args=(frame(roll=0.3), submit))
    worker.start()
    assert in_submit.wait(2)
    stopper = threading.Thread(target=arbiter.estop, args=("gui",))
    stopper.start()
    stopper.join(0.1)
    assert stopper.is_alive()  # waits for the send in progress
    actions.stop_sending = lambda: order.append("stop")  # type: ignore[method-assign]
    release.set()
    worker.join(2)
    stopper.join(2)
    assert arbiter.state is SafetyState.ESTOP
    assert order == ["submit", "stop"]


def test_bad_config_is_rejected_with_the_choices():
    with pytest.raises(ValueError, match="land, stop, disarm"):
        SafetyConfig(failsafe_action="hover")
    with pytest.raises(ValueError, match="land_throttle"):
        SafetyConfig(land_throttle=1.5)
