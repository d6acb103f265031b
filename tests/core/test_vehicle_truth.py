"""Vehicle truth on real loopback UDP (issue 19): which vehicle is flown, is it ready, is what we
show still true. Scripted vehicles (VehicleDouble) and the built-in one, the real link and core;
each numbered case of the issue that is the core's has a test here or in
tests/core/control/test_readiness.py (docs/safety.md, hazard table)."""

from __future__ import annotations

import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as m

from app.commands.bridge import _vehicle_text
from app.core.engine import CockpitCore, CoreConfig, free_udp_port
from app.core.input.evdev_source import EvdevSource
from app.core.link import MavlinkLink
from app.core.link.commands import CommandQueue
from app.core.sim.vehicle import SimVehicle
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT, SafetyState, VehicleState
from tests.core.evdev_fakes import fake_stick
from tests.core.vehicle_double import VehicleDouble

PREARM = 0x10000000
ARMED = m.MAV_MODE_FLAG_SAFETY_ARMED


def wait_until(predicate, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


class Core:
    """A running CockpitCore with its events recorded, flown by the demo pilot (sticks at rest,
    throttle closed for the first 5 s) or, `still=True`, by a stick left at rest (an Extreme
    3D Pro-like fake evdev device, throttle closed) for tests that take longer than that."""

    def __init__(self, *, still: bool = False, **config) -> None:
        self.events: list[tuple[str, object]] = []
        self.core = CockpitCore(CoreConfig(sources=[] if still else ["demo"], **config))
        self.core.add_listener(lambda kind, payload: self.events.append((kind, payload)))
        self.core.start()
        self.stick = None
        if still:
            # Extreme 3D Pro: raw 255 on ABS_THROTTLE is throttle closed (its profile inverts).
            self.stick = fake_stick(
                axes={
                    0: (0, 1023, 3, 63, 512),
                    1: (0, 1023, 3, 63, 512),
                    5: (0, 255, 0, 15, 128),
                    6: (0, 255, 0, 15, 255),
                }
            )
            self.core.add_source(EvdevSource(self.stick))
            self.rest()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.core.run_input, args=(self.stop,))
        self.thread.start()

    def kinds(self) -> list[str]:
        return [kind for kind, _p in self.events]

    def rest(self) -> None:
        """One report of the stick at rest (centred, throttle closed)."""
        assert self.stick is not None
        self.stick.send(
            (EV_ABS, 0, 512),
            (EV_ABS, 1, 512),
            (EV_ABS, 5, 128),
            (EV_ABS, 6, 255),
            (EV_SYN, SYN_REPORT, 0),
        )

    def close(self) -> None:
        self.stop.set()
        self.core.wake()
        self.thread.join(timeout=3)
        self.core.stop()


def to_us(port: int, **kw) -> VehicleDouble:
    """A vehicle that sends to our udpin port from its own address (started after the core:
    a datagram to a port nobody holds yet ends the double's receive thread)."""
    kw.setdefault("heartbeat_period", 0.2)
    return VehicleDouble(("127.0.0.1", port), **kw)


# ---------------------------------------------------------------- 19.3: system id 0
def test_system_id_0_is_never_the_vehicle_and_nothing_is_addressed_to_it():
    port = free_udp_port()
    c = Core(mavlink=f"udpin:127.0.0.1:{port}", auto_engage=True, auto_arm=True)
    zero = to_us(port, system_id=0)
    try:
        assert wait_until(lambda: len(zero.of_type("HEARTBEAT")) >= 2, 5.0)  # it hears us
        assert not c.core.link.vehicle().link_up
        assert c.core.link.vehicle().vehicles == ()
        assert c.core.safety.state is SafetyState.DISENGAGED
        addressed = [
            msg
            for msg in zero.messages()
            if msg.get_type() in ("MANUAL_CONTROL", "COMMAND_LONG", "RC_CHANNELS_OVERRIDE")
        ]
        assert addressed == []
    finally:
        c.close()
        zero.close()


# ---------------------------------------------------------------- 19.2: another drone
def test_another_vehicle_heard_while_flying_one_is_listed_and_never_flown():
    port = free_udp_port()
    c = Core(mavlink=f"udpin:127.0.0.1:{port}", auto_engage=True)
    one = to_us(port, system_id=1)
    two = None
    try:
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 5.0)
        assert wait_until(lambda: len(one.of_type("MANUAL_CONTROL")) > 5, 3.0)
        # Vehicle 2, already armed, on the same port; then vehicle 1 goes silent.
        two = to_us(port, system_id=2, base_mode=ARMED)
        assert wait_until(lambda: c.core.snapshot().control.other_vehicles == 1, 3.0)
        one.heartbeat = False
        assert wait_until(lambda: "link_lost" in c.kinds(), 6.0)
        beats = c.core.link.stats().heartbeats_sent  # time passes: two more of ours (1 Hz)
        assert wait_until(lambda: c.core.link.stats().heartbeats_sent >= beats + 2, 5.0)
        assert two.of_type("MANUAL_CONTROL") == [] and two.of_type("COMMAND_LONG") == []
        snap = c.core.snapshot()
        assert snap.vehicle.system_id == 1 and not snap.vehicle.link_up
        assert {h.system_id for h in snap.vehicle.vehicles} == {1, 2}
        assert snap.control.alarm == "LINK LOST"
    finally:
        c.close()
        one.close()
        if two is not None:
            two.close()


def test_target_system_flies_the_chosen_vehicle_and_never_addresses_the_other():
    port = free_udp_port()
    c = Core(mavlink=f"udpin:127.0.0.1:{port}", auto_engage=True, target_system=7)
    one = to_us(port, system_id=1)
    seven = to_us(port, system_id=7)
    try:
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 5.0)
        assert wait_until(lambda: len(seven.of_type("MANUAL_CONTROL")) > 5, 3.0)
        assert all(msg.target == 7 for msg in seven.of_type("MANUAL_CONTROL"))
        assert one.of_type("MANUAL_CONTROL") == [] and one.of_type("COMMAND_LONG") == []
        status = c.core.snapshot().control
        assert status.vehicle_text.startswith("system 7 (px4, quadrotor) at 127.0.0.1:")
        assert status.other_vehicles == 1
    finally:
        c.close()
        one.close()
        seven.close()


# ---------------------------------------------------------------- 19.4: a restart
def test_a_restarted_vehicle_from_a_new_address_is_not_flown_until_engaged_again():
    port = free_udp_port()
    c = Core(mavlink=f"udpin:127.0.0.1:{port}", auto_engage=True, still=True)
    first = to_us(port, system_id=1)
    again = None
    try:
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 5.0)
        assert wait_until(lambda: len(first.of_type("MANUAL_CONTROL")) > 5, 3.0)
        first.close()  # the vehicle restarts: same system id, a new UDP source port
        again = to_us(port, system_id=1)
        assert wait_until(lambda: "vehicle_changed" in c.kinds(), 8.0), c.kinds()
        changed = next(p for k, p in c.events if k == "vehicle_changed")
        assert "system 1 now at 127.0.0.1:" in str(changed)
        assert wait_until(lambda: c.core.safety.state is SafetyState.DISENGAGED, 1.0)
        assert "vehicle changed" in c.core.safety.reason
        beats = len(again.of_type("HEARTBEAT"))
        assert wait_until(lambda: len(again.of_type("HEARTBEAT")) >= beats + 2, 5.0)
        assert again.of_type("MANUAL_CONTROL") == [], "sticks to a vehicle nobody engaged with"
        # The operator engages anew (neutral check): now it is flown.
        c.rest()
        c.core.engage()
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 3.0)
        assert wait_until(lambda: len(again.of_type("MANUAL_CONTROL")) > 0, 3.0)
    finally:
        c.close()
        if again is not None:
            again.close()


def test_a_frame_for_an_earlier_vehicle_epoch_is_dropped_by_the_link():
    vehicle = SimVehicle("udpin:127.0.0.1:0").start()
    results = []
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.address[1]}", on_result=results.append)
    link.start()
    try:
        assert wait_until(lambda: link.vehicle().link_up, 5.0)
        from app.core.types import ControlFrame

        frame = ControlFrame(0.0, 0.0, 0.0, 0.0, 0, time.monotonic_ns(), 1)
        link.submit(frame, epoch=link.epoch - 1)
        assert [r.outcome for r in results] == ["stopped"]
        before = vehicle.counters.manual_control
        link.submit(frame, epoch=link.epoch)
        assert wait_until(lambda: vehicle.counters.manual_control > before, 2.0)
    finally:
        link.close()
        vehicle.stop()


# ---------------------------------------------------------------- 19.1 / 18: ready, then arm
class Px4LikeVehicle(VehicleDouble):
    """Refuses an arm (TEMPORARILY_REJECTED, "Resolve system health failures first") until its
    pre-arm checks pass (1.5 s after start, shown in SYS_STATUS's health bit) and manual
    control has been arriving for 0.3 s; then it arms. Answers mode changes ACCEPTED."""

    def __init__(self) -> None:
        super().__init__(heartbeat_period=0.2, answer=Px4LikeVehicle._answer)
        self.t0 = time.monotonic()
        self.refused = 0
        self.arm_times: list[float] = []
        self.prearm_on_at: float | None = None

    def ready(self) -> bool:
        sticks = self.of_type("MANUAL_CONTROL")
        if time.monotonic() - self.t0 < 1.5 or not sticks:
            return False
        first = next(t for t, _d, msg in self.received if msg.get_type() == "MANUAL_CONTROL")
        return time.monotonic_ns() - first >= 300_000_000

    def status(self) -> None:
        if self.peer is None:
            return  # not heard from the cockpit yet
        ready = self.ready()
        if ready and self.prearm_on_at is None:
            self.prearm_on_at = time.monotonic()
        health = 0x2F | (PREARM if ready else 0)
        self.send(
            self.mav.sys_status_encode(0x2F, 0x2F, health, 500, 12000, 100, 90, 0, 0, 0, 0, 0, 0)
        )

    def _answer(self, msg) -> None:
        result = m.MAV_RESULT_ACCEPTED
        if msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM and msg.param1 == 1.0:
            self.arm_times.append(time.monotonic())
            if self.ready():
                self.base_mode |= ARMED
            else:
                self.refused += 1
                result = m.MAV_RESULT_TEMPORARILY_REJECTED
                self.send(self.mav.statustext_encode(3, b"Arming denied: Resolve system health"))
        self.send(
            self.mav.command_ack_encode(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )


def test_arms_once_the_vehicle_is_ready_not_in_the_same_instant_as_the_first_sticks():
    vehicle = Px4LikeVehicle()
    c = Core(
        mavlink=f"udpout:127.0.0.1:{vehicle.port}",
        auto_engage=True,
        auto_arm=True,
        mode="manual-throttle",
    )
    try:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not c.core.link.vehicle().armed:
            vehicle.status()  # SYS_STATUS at 10 Hz
            time.sleep(0.1)
        assert c.core.link.vehicle().armed, (c.kinds(), c.core.snapshot().control.arm_pending)
        assert vehicle.prearm_on_at is not None
        assert vehicle.arm_times[0] >= vehicle.prearm_on_at  # waited for the health bit
        assert vehicle.refused == 0
        assert c.kinds().count("arm_requested") == 1 and c.kinds().count("armed") == 1
    finally:
        c.close()
        vehicle.close()


# ---------------------------------------------------------------- 19.5: DENIED, reset
def test_force_disarm_denied_says_so_and_never_no_answer():
    sent: list[int] = []
    events: list[tuple[str, object]] = []
    queue = CommandQueue(
        send=lambda command, confirmation, params: sent.append(command) or True,
        emit=lambda kind, detail: events.append((kind, detail)),
        statustexts=lambda: (),
        target_system=lambda: 1,
        retry_ns=1,
        attempts=3,
    )
    handle = queue.start(
        "force_disarm",
        "force disarm",
        m.MAV_CMD_COMPONENT_ARM_DISARM,
        (0.0, 21196.0),
        connected=True,
        until_disarmed=True,
    )
    for _ in range(5):
        queue.on_ack(m.MAV_CMD_COMPONENT_ARM_DISARM, m.MAV_RESULT_DENIED, time.monotonic_ns())
        queue.service(time.monotonic_ns() + 10**9)
    result = handle.wait(0)
    assert not result.ok and "denied by the vehicle" in result.text
    assert "no answer" not in result.text
    assert [k for k, _ in events].count("command_refused") == 1  # said once per change


def test_estop_reset_cancels_every_pending_force_disarm_in_the_link_at_once():
    def deny(double, msg) -> None:
        double.send(
            double.mav.command_ack_encode(
                msg.command, m.MAV_RESULT_DENIED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    vehicle = VehicleDouble(heartbeat_period=0.2, base_mode=ARMED, answer=deny)
    c = Core(mavlink=f"udpout:127.0.0.1:{vehicle.port}")
    try:
        assert wait_until(lambda: c.core.link.vehicle().link_up, 5.0)
        c.core.estop("SIGUSR1")
        assert wait_until(lambda: len(vehicle.of_type("COMMAND_LONG")) >= 5, 3.0)
        assert wait_until(
            lambda: "denied by the vehicle" in c.core.snapshot().control.estop_detail, 3.0
        )
        assert c.core.reset_estop().ok
        reset_at = time.monotonic_ns()
        # Force-disarms went out every 0.1-0.2 s; after the reset, none (wait on 2 heartbeats).
        beats = len(vehicle.of_type("HEARTBEAT"))
        assert wait_until(lambda: len(vehicle.of_type("HEARTBEAT")) >= beats + 2, 4.0)
        late = vehicle.of_type("COMMAND_LONG", since_ns=reset_at + 20_000_000)
        assert late == [], f"{len(late)} force-disarms after the reset"
    finally:
        c.close()
        vehicle.close()


# ---------------------------------------------------------------- 19.7: freshness
def test_every_value_carries_when_it_was_heard_and_goes_stale():
    vehicle = SimVehicle("udpin:127.0.0.1:0").start()
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.address[1]}").start()
    try:
        assert wait_until(
            lambda: link.vehicle().heard_ns("alt_m") and link.vehicle().prearm_ok is not None, 5.0
        )
        v = link.vehicle()
        now = time.monotonic_ns()
        for name in ("armed", "mode", "roll", "alt_m", "climb", "battery_voltage"):
            assert v.heard_ns(name) > 0 and v.fresh(name, now), name
        # The built-in vehicle reports its readiness in SYS_STATUS: not yet, nobody flies it
        # (STABILIZED without manual control, as PX4).
        assert v.prearm_ok is False
        later = now + 2_000_000_000
        assert not v.fresh("alt_m", later) and v.fresh("armed", later)  # 1.5 s vs 3.5 s
        assert v.age_s("alt_m", later) >= 2.0
        assert VehicleState().age_s("alt_m", now) is None
    finally:
        link.close()
        vehicle.stop()


def test_status_line_says_stale_instead_of_numbers():
    now = 10_000_000_000
    v = VehicleState(
        link_up=True,
        system_id=3,
        mode="POSCTL",
        alt_m=47.0,
        heading_deg=90.0,
        t_heartbeat_ns=now - 500_000_000,
        t_heard={"alt_m": now - 2_000_000_000, "heading_deg": now - 100_000_000},
    )
    text = _vehicle_text(v, now, 1)
    assert text.startswith("sys 3 POSCTL disarmed")
    assert "alt stale" in text and "47" not in text
    assert "hdg  90.0" in text and "+1 other heard, not flown" in text
    lost = _vehicle_text(VehicleState(system_id=3, t_last_message_ns=now - 4 * 10**9), now, 0)
    assert lost == "sys 3 link lost (last heard 4.0 s ago)"


# ---------------------------------------------------------------- 20.5: land / hold
@pytest.mark.parametrize(("request_name", "mode"), [("land", "AUTO.LAND"), ("hold", "AUTO.LOITER")])
def test_land_and_hold_ask_the_autopilots_own_modes_through_the_authority(request_name, mode):
    c = Core()  # the built-in vehicle, PX4's dialect
    try:
        assert wait_until(lambda: c.core.link.vehicle().link_up, 5.0)
        result = getattr(c.core, request_name)()
        assert result.ok, result.reason
        assert mode in result.reason
        # pymavlink names PX4's AUTO sub-modes without the prefix in the heartbeat ("LAND").
        shown = mode.removeprefix("AUTO.")
        assert wait_until(lambda: c.core.link.vehicle().mode == shown, 3.0)
        wrong = c.core.set_mode("NO_SUCH_MODE")
        assert wrong.status == "refused" and "POSCTL" in wrong.reason
    finally:
        c.close()


# ---------------------------------------------------------------- the vehicle choice
def test_the_operator_chooses_another_vehicle_only_while_disengaged():
    port = free_udp_port()
    c = Core(mavlink=f"udpin:127.0.0.1:{port}", still=True)
    one = to_us(port, system_id=1)
    two = None
    try:
        assert wait_until(lambda: c.core.link.vehicle().system_id == 1, 5.0)
        two = to_us(port, system_id=2)
        assert wait_until(lambda: c.core.snapshot().control.other_vehicles == 1, 3.0)
        c.rest()
        c.core.engage()
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 3.0)
        refused = c.core.select_vehicle(2)
        assert refused.status == "refused" and "disengage" in refused.reason
        c.core.disengage()
        epoch = c.core.link.vehicle().epoch
        chosen = c.core.select_vehicle(2)
        assert chosen.ok and "system 2" in chosen.reason, chosen.reason
        v = c.core.link.vehicle()
        assert v.system_id == 2 and v.epoch == epoch + 1
        c.rest()
        c.core.engage()
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 3.0)
        assert wait_until(lambda: len(two.of_type("MANUAL_CONTROL")) > 3, 3.0)
        assert all(msg.target == 2 for msg in two.of_type("MANUAL_CONTROL"))
    finally:
        c.close()
        one.close()
        if two is not None:
            two.close()


def test_an_ardupilot_vehicle_is_asked_for_its_telemetry_so_its_readiness_is_seen():
    vehicle = VehicleDouble(
        heartbeat_period=0.2, autopilot=m.MAV_AUTOPILOT_ARDUPILOTMEGA, base_mode=1
    )
    link = MavlinkLink(f"udpout:127.0.0.1:{vehicle.port}").start()
    try:
        assert wait_until(lambda: len(vehicle.of_type("REQUEST_DATA_STREAM")) >= 5, 5.0)
        streams = {msg.req_stream_id for msg in vehicle.of_type("REQUEST_DATA_STREAM")}
        assert m.MAV_DATA_STREAM_EXTENDED_STATUS in streams  # SYS_STATUS: the pre-arm bit
        assert all(
            msg.target_system == 1 and msg.start_stop == 1
            for msg in vehicle.of_type("REQUEST_DATA_STREAM")
        )
        health = 0x2F  # sensors healthy, pre-arm checks not passed yet
        vehicle.send(
            vehicle.mav.sys_status_encode(
                0x2F | PREARM, 0x2F | PREARM, health, 500, 12000, 100, 90, 0, 0, 0, 0, 0, 0
            )
        )
        assert wait_until(lambda: link.vehicle().prearm_ok is False, 2.0)
        vehicle.send(
            vehicle.mav.sys_status_encode(
                0x2F | PREARM, 0x2F | PREARM, health | PREARM, 500, 12000, 100, 90, 0, 0, 0, 0, 0, 0
            )
        )
        assert wait_until(lambda: link.vehicle().prearm_ok is True, 2.0)
    finally:
        link.close()
        vehicle.close()
