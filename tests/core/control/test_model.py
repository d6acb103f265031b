"""Model-based test of the one safety authority, through the REAL CockpitCore (issue 12).

Hypothesis drives operator requests (engage, disengage, arm, disarm, e-stop, reset), device loss
and replug, the vehicle disarming itself, a second ground station arming / disarming and its
acks, spoofed acks, link loss and return, the calibration wizard opening and closing, and
SIGUSR1 bursts, against a scripted vehicle behind a fake link (the MavlinkLink methods the
engine uses; no sockets, fake clock, so it is fast). After every step it checks:

- arms sent <= operator arm requests (+1 for --arm);
- ENGAGED is only entered after an engage request (or the one-shot --engage) since the last
  disengage / e-stop / calibration hold / leaving ENGAGED;
- nothing at all is submitted to the link while the e-stop is latched;
- force-disarm keeps going while latched, the link up and the vehicle's heartbeat not yet
  showing it disarmed; "vehicle disarmed" is said only when a heartbeat since the e-stop did;
- the snapshot equals the core's state;
- no stick frame ever goes to a vehicle the operator did not engage with: vehicle changes
  (another system id, the same one from a new address, a reboot: a new `VehicleState.epoch`)
  end the engagement, and every frame submitted since an engage is for that engage's vehicle;
- an arm goes out only while engaged, with the throttle at zero, to a disarmed vehicle that
  does not say it is not ready (SYS_STATUS pre-arm bit), and at most once per request plus one
  per TEMPORARILY_REJECTED answer.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, initialize, invariant, rule

from app.core.engine import CockpitCore, CoreConfig
from app.core.link import CommandResult
from app.core.types import ControlFrame, SafetyState, VehicleState

MS = 1_000_000
HEARTBEAT_NS = 100 * MS
ROUND_NS = 5 * MS


class Clock:
    def __init__(self) -> None:
        self.t = 10_000 * MS

    def __call__(self) -> int:
        return self.t


class ScriptedVehicleLink:
    """A fake MavlinkLink: the engine's calls are recorded; a scripted vehicle behind it arms,
    disarms and reports itself in a heartbeat every 100 ms while the link is up."""

    protocol = "manual-control"

    def __init__(self, clock: Clock, core_events) -> None:
        self._clock = clock
        self._events = core_events
        self.submits = 0
        self.arms = 0
        self.force_disarms = 0
        self.disarms = 0
        self.modes: list[str] = []
        self.actually_armed = False
        self.link_up = True
        self.drop_force_disarms = 0  # the next n force-disarms are lost on the way
        self.epoch = 1
        self.submit_epochs: list[int] = []
        self.refuse_arms = False  # answer TEMPORARILY_REJECTED ("not ready yet")
        self.temporary_rejections = 0
        self.on_arm = lambda: None  # the model's checks at the moment an arm goes out
        self._state = VehicleState(
            link_up=True, system_id=1, component_id=1, mode="POSCTL", epoch=1, autopilot="px4"
        )
        self._last_hb = 0
        self.heartbeat()

    # -- the vehicle side ----------------------------------------------------------------
    def heartbeat(self) -> None:
        now = self._clock()
        self._state = replace(
            self._state, link_up=True, armed=self.actually_armed, t_heartbeat_ns=now
        )
        self._last_hb = now

    def advance(self) -> None:
        if self.link_up and self._clock() - self._last_hb >= HEARTBEAT_NS:
            self.heartbeat()
        elif not self.link_up and self._state.link_up:
            self._state = replace(self._state, link_up=False)

    def ack(self, name: str, ok: bool, text: str, result: int | None = None) -> None:
        """An ack the real link might report (for us, another GCS, or spoofed)."""
        self._events("command_result", (name, CommandResult(ok, text, result)))

    # -- what the engine calls -----------------------------------------------------------
    def submit(self, frame: ControlFrame, epoch: int | None = None) -> None:
        self.submits += 1
        self.submit_epochs.append(self.epoch)  # which vehicle it would reach

    def stop_sending(self) -> None:
        pass

    def force_disarm(self) -> None:
        self.force_disarms += 1
        if self.drop_force_disarms:
            self.drop_force_disarms -= 1
        elif self.link_up:
            self.actually_armed = False

    def arm(self) -> None:
        self.arms += 1
        self.on_arm()
        if not self.link_up:
            return
        if self.refuse_arms:
            self.temporary_rejections += 1
            self.ack("arm", False, "arming temporarily rejected: not ready", result=1)
            return
        self.actually_armed = True
        self.ack("arm", True, "arming accepted", result=0)

    def change_vehicle(self, reason: str, system_id: int, armed: bool) -> None:
        """Another vehicle, or this one rebooted / from a new address: a new epoch."""
        self.epoch += 1
        self.actually_armed = armed
        self._state = replace(
            self._state, epoch=self.epoch, change_reason=reason, system_id=system_id
        )
        self.heartbeat()

    def set_ready(self, prearm: bool | None) -> None:
        self._state = replace(self._state, prearm_ok=prearm)

    def disarm(self, force: bool = False) -> None:
        self.disarms += 1
        if self.link_up:
            self.actually_armed = False

    def set_mode(self, name: str) -> None:
        self.modes.append(name)

    def vehicle(self) -> VehicleState:
        return self._state

    def stats(self) -> None:
        return None

    def close(self) -> None:
        pass


def neutral(seq: int, **axes: float) -> ControlFrame:
    return ControlFrame(
        axes.get("roll", 0.0), 0.0, 0.0, axes.get("throttle", 0.0), 0, 1, seq, t_frame_ns=1
    )


class CockpitModel(RuleBasedStateMachine):
    @initialize(auto=st.booleans())
    def start(self, auto: bool) -> None:
        self.clock = Clock()
        # An external vehicle URL: the demo loop's re-arm exception does not apply here.
        config = CoreConfig(
            sources=[], mavlink="udpout:127.0.0.1:9", auto_engage=auto, auto_arm=auto
        )
        self.core = CockpitCore(config, clock=self.clock)
        self.link = ScriptedVehicleLink(self.clock, self.core._on_link_event)
        self.core.link = self.link
        self.auto = auto
        self.seq = 0
        self.arm_requests = 0
        self.may_engage = auto  # the one-shot --engage counts as a request
        self.prev_state = self.core.safety.state
        self.estop_latched = False
        self.submits_at_estop = 0
        self.estop_t = 0
        self.stick = {"roll": 0.0, "throttle": 0.0}
        self.lost = False
        self.wizard = False
        self.engaged_epoch = 0
        self.submit_mark = 0
        self.link.on_arm = self.check_arm
        self.run(50)

    def check_arm(self) -> None:
        """At the moment an arm goes out (called from the fake link's arm())."""
        assert self.core.safety.state is SafetyState.ENGAGED, "arm sent while not engaged"
        last = self.core.safety._last_frame
        assert last is not None and last.throttle <= 0.05, "arm sent with the throttle up"
        v = self.link.vehicle()
        assert v.prearm_ok is not False, "arm sent before the vehicle said it was ready"
        assert v.epoch == self.core.safety.engaged_epoch, "arm sent to another vehicle"

    # -- time passing: the input thread's rounds, the vehicle's heartbeats -----------------
    def run(self, ms: int) -> None:
        end = self.clock.t + ms * MS
        while self.clock.t < end:
            self.clock.t += ROUND_NS
            self.link.advance()
            if not self.lost and self.seq % 4 == 0:  # the stick reports now and then
                self.core._dispatch(neutral(self.seq, **self.stick))
            self.seq += 1
            self.core.input_round(0.0)
            self.check_transitions()

    def check_transitions(self) -> None:
        state = self.core.safety.state
        if state is SafetyState.ENGAGED and self.prev_state is not SafetyState.ENGAGED:
            assert self.may_engage, "engaged without an engage request since the last stop"
            self.engaged_epoch = self.link.epoch
            self.submit_mark = len(self.link.submit_epochs)
        if self.prev_state is SafetyState.ENGAGED and state is not SafetyState.ENGAGED:
            self.may_engage = False
        if state is SafetyState.ENGAGED and self.auto:
            self.auto = False  # the one-shot is used
        self.prev_state = state

    @rule(ms=st.sampled_from([20, 150, 400, 1200, 4000]))
    def time_passes(self, ms: int) -> None:
        control = self.core.snapshot().control
        before = self.link.force_disarms
        keep_disarming = (
            control.state is SafetyState.ESTOP and self.link.link_up and self.link.actually_armed
        )
        self.run(ms)
        # Still armed in its heartbeat at the end: it was armed in every heartbeat of the
        # window (only a force-disarm disarms it meanwhile), so the repeats had to go on.
        if keep_disarming and ms >= 400 and self.link.link_up and self.link.vehicle().armed:
            assert self.link.force_disarms - before >= 3, "force-disarm stopped too early"

    @rule()
    def a_long_while(self) -> None:
        """Seconds on end with nobody touching anything: where a re-arm loop would show."""
        self.time_passes(4000)

    # -- the operator -------------------------------------------------------------------
    @rule()
    def engage(self) -> None:
        self.may_engage = True
        self.core.engage()
        self.check_transitions()

    @rule()
    def disengage(self) -> None:
        self.core.disengage()
        self.may_engage = False
        self.auto = False
        self.check_transitions()

    @rule()
    def arm(self) -> None:
        self.arm_requests += 1
        self.core.arm()

    @rule()
    def disarm(self) -> None:
        self.core.disarm()

    @rule(burst=st.sampled_from([1, 3, 200]))
    def estop(self, burst: int) -> None:
        """The E-STOP button (1) or a bouncing switch's SIGUSR1 burst, as the bridge calls it."""
        for _ in range(burst):
            self.core.estop("SIGUSR1" if burst > 1 else "gui")
        if not self.estop_latched:
            self.estop_latched = True
            self.submits_at_estop = self.link.submits
            self.estop_t = self.clock.t
        self.may_engage = False
        self.auto = False
        self.check_transitions()

    @rule()
    def reset_estop(self) -> None:
        self.core.reset_estop()
        if self.core.safety.state is not SafetyState.ESTOP:
            self.estop_latched = False
        self.check_transitions()

    @rule(roll=st.sampled_from([0.0, 0.33, -0.9]), throttle=st.sampled_from([0.0, 0.6]))
    def move_stick(self, roll: float, throttle: float) -> None:
        self.stick = {"roll": roll, "throttle": throttle}

    @rule()
    def open_wizard(self) -> None:
        if self.core.hold_for_calibration("wizard").ok:
            self.wizard = True
            self.may_engage = False
            self.auto = False
        self.check_transitions()

    @rule()
    def close_wizard(self) -> None:
        self.core.release_calibration("wizard")
        self.wizard = False

    # -- devices -------------------------------------------------------------------------
    @rule()
    def unplug_stick(self) -> None:
        self.lost = True
        self.core._on_device_event(SimpleNamespace(kind="lost", device_id="stick", info=None))
        self.check_transitions()

    @rule()
    def replug_stick(self) -> None:
        self.lost = False
        self.core._on_device_event(SimpleNamespace(kind="fresh", device_id="stick", info=None))

    # -- the vehicle and the others on the link --------------------------------------------
    @rule()
    def vehicle_disarms_itself(self) -> None:
        self.link.actually_armed = False  # landed, "not taken off in time", its own failsafe

    @rule()
    def second_gcs_arms(self) -> None:
        if self.link.link_up:
            self.link.actually_armed = True

    @rule(ok=st.booleans(), name=st.sampled_from(["force_disarm", "arm", "disarm"]))
    def foreign_or_spoofed_ack(self, ok: bool, name: str) -> None:
        verb = name.replace("_", " ")
        self.link.ack(name, ok, f"{verb} {'accepted' if ok else 'denied'}")

    @rule(n=st.integers(1, 5))
    def force_disarms_get_lost(self, n: int) -> None:
        self.link.drop_force_disarms = n

    @rule(
        reason=st.sampled_from(["restarted", "new address", "other system"]),
        armed=st.booleans(),
    )
    def vehicle_changes(self, reason: str, armed: bool) -> None:
        """Another vehicle takes the link, or ours rebooted / speaks from a new address."""
        system_id = 2 if reason == "other system" and self.link.vehicle().system_id == 1 else 1
        self.link.change_vehicle(reason, system_id, armed and self.link.link_up)
        self.run(20)

    @rule(prearm=st.sampled_from([None, False, True]))
    def vehicle_readiness(self, prearm: bool | None) -> None:
        """SYS_STATUS: pre-arm checks failing, passing, or not reported."""
        self.link.set_ready(prearm)

    @rule(refuse=st.booleans())
    def vehicle_says_not_yet(self, refuse: bool) -> None:
        self.link.refuse_arms = refuse

    @rule()
    def link_lost(self) -> None:
        self.link.link_up = False

    @rule()
    def link_back(self) -> None:
        self.link.link_up = True
        self.link.heartbeat()

    # -- invariants ----------------------------------------------------------------------
    @invariant()
    def arms_sent_at_most_requests(self) -> None:
        limit = self.arm_requests + (1 if self.core.config.auto_arm else 0)
        limit += self.link.temporary_rejections  # each "not yet" is retried (1 Hz, bounded)
        assert self.link.arms <= limit, (self.link.arms, limit)

    @invariant()
    def no_stick_frame_to_a_vehicle_not_engaged_with(self) -> None:
        since = self.link.submit_epochs[self.submit_mark :]
        assert all(epoch == self.engaged_epoch for epoch in since), (
            "a stick frame went to a vehicle the operator did not engage with",
            self.engaged_epoch,
            set(since),
        )

    @invariant()
    def nothing_sent_while_estopped(self) -> None:
        if self.estop_latched:
            assert self.link.submits == self.submits_at_estop, "a command after the e-stop"

    @invariant()
    def estop_confirmed_only_by_a_heartbeat(self) -> None:
        control = self.core.snapshot().control
        if control.estop_detail.startswith("vehicle disarmed"):
            v = self.link.vehicle()
            assert v.t_heartbeat_ns > self.estop_t and not v.armed

    @invariant()
    def snapshot_equals_the_core(self) -> None:
        snap = self.core.snapshot()
        assert snap.control.state is self.core.safety.state is snap.safety_state
        assert snap.control.calibration_hold == ("wizard" if self.wizard else "")
        v = self.link.vehicle()
        assert snap.control.armed == v.armed
        if snap.control.state is SafetyState.ESTOP:
            assert snap.control.alarm == "ESTOP"
        if self.wizard:
            assert not snap.control.engage_allowed and not snap.control.arm_allowed


TestCockpitModel = CockpitModel.TestCase
TestCockpitModel.settings = settings(
    max_examples=200,
    stateful_step_count=40,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
