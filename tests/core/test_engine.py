"""The whole control path on loopback: fake evdev devices (real pipes, real event structs) →
input loop → pipeline → safety → MAVLink link → the built-in simulated vehicle (real UDP)."""

from __future__ import annotations

import itertools
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mav_common

from app.core.engine import CockpitCore, CoreConfig
from app.core.input.evdev_source import EvdevSource
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT, SafetyState
from tests.core.evdev_fakes import fake_pedals, fake_stick
from tests.core.vehicle_double import VehicleDouble

ABS_X, ABS_Y, ABS_Z, ABS_RZ, ABS_THROTTLE = 0, 1, 2, 5, 6


def wait_until(predicate, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


class Cockpit:
    """A running core with a stick (Extreme 3D Pro-like) and TFRP-like pedals."""

    def __init__(
        self, failsafe: str = "land", motion_out: str | None = None, **config: object
    ) -> None:
        # Extreme 3D Pro: raw 255 on ABS_THROTTLE is throttle closed (its profile inverts it).
        self.stick = fake_stick(
            axes={
                ABS_X: (0, 1023, 3, 63, 512),
                ABS_Y: (0, 1023, 3, 63, 512),
                ABS_RZ: (0, 255, 0, 15, 128),
                ABS_THROTTLE: (0, 255, 0, 15, 255),
            }
        )
        self.pedals = fake_pedals(
            axes={
                ABS_X: (0, 1023, 3, 63, 0),
                ABS_Y: (0, 1023, 3, 63, 0),
                ABS_Z: (0, 1023, 3, 63, 512),
            }
        )
        self.core = CockpitCore(
            CoreConfig(sources=[], failsafe_action=failsafe, motion_out=motion_out, **config)
        )
        self.core.start()
        self.stick_source = EvdevSource(self.stick)
        self.pedal_source = EvdevSource(self.pedals)
        self.core.add_source(self.stick_source)
        self.core.add_source(self.pedal_source)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.core.run_input, args=(self.stop,))
        self.thread.start()

    @property
    def vehicle(self):
        return self.core.sim_vehicle.state()

    def send(self, device, **axes: int) -> None:
        codes = {"x": ABS_X, "y": ABS_Y, "z": ABS_Z, "rz": ABS_RZ, "throttle": ABS_THROTTLE}
        events = [(EV_ABS, codes[name], value) for name, value in axes.items()]
        device.send(*events, (EV_SYN, SYN_REPORT, 0))

    def engage_and_arm(self) -> None:
        assert wait_until(lambda: self.core.link.vehicle().link_up, 5.0), "no vehicle heartbeat"
        # A first report so the pipeline has seen both devices at rest.
        self.send(self.stick, x=512, y=512, rz=128, throttle=255)
        self.send(self.pedals, z=512)
        self.core.engage()
        assert wait_until(lambda: self.core.safety.state is SafetyState.ENGAGED, 3.0), (
            self.core.safety.reason
        )
        result = self.core.arm()
        assert result.ok, result.reason
        assert wait_until(lambda: self.vehicle.armed, 3.0)
        assert wait_until(lambda: self.core.link.vehicle().armed, 3.0)  # and its heartbeat says so

    def close(self) -> None:
        self.stop.set()
        self.core.wake()
        self.thread.join(timeout=3)
        self.core.stop()


@pytest.fixture
def cockpit():
    c = Cockpit()
    yield c
    c.close()


def test_engage_refused_names_the_axis_off_centre(cockpit):
    assert wait_until(lambda: cockpit.core.link.vehicle().link_up, 5.0)
    cockpit.send(cockpit.stick, x=900, y=512, rz=128, throttle=255)
    assert wait_until(lambda: cockpit.core.snapshot().frame is not None, 2.0)
    result = cockpit.core.engage()
    assert result.status == "refused"
    assert "roll" in result.reason
    assert cockpit.core.safety.state is SafetyState.DISENGAGED


def test_stick_throttle_and_pedals_fly_the_vehicle(cockpit):
    cockpit.engage_and_arm()
    start_alt = cockpit.vehicle.altitude
    # Throttle forward (raw 0 = full on the Extreme 3D Pro), held: the vehicle climbs.
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline:
        cockpit.send(cockpit.stick, throttle=40)
        time.sleep(0.02)
    assert cockpit.vehicle.altitude > start_alt + 1.0
    # Stick right: the vehicle rolls right. Right pedal: it yaws right.
    for _ in range(40):
        cockpit.send(cockpit.stick, x=1000, throttle=90)
        cockpit.send(cockpit.pedals, z=1000)
        time.sleep(0.02)
    state = cockpit.vehicle
    assert state.roll > 0.1
    assert state.yawspeed > 0.1
    frame = cockpit.core.snapshot().frame
    assert frame.roll > 0.9 and frame.yaw > 0.9


def test_estop_disarms_within_100ms_and_stops_stick_commands(cockpit):
    cockpit.engage_and_arm()
    for _ in range(20):
        cockpit.send(cockpit.stick, throttle=60)
        time.sleep(0.02)
    sim = cockpit.core.sim_vehicle
    t0 = time.monotonic()
    cockpit.core.estop("test")
    assert wait_until(lambda: not sim.state().armed, 1.0, step=0.001)
    elapsed = time.monotonic() - t0
    assert elapsed < 0.1, f"disarm took {elapsed * 1000:.1f} ms"
    assert cockpit.core.safety.state is SafetyState.ESTOP
    time.sleep(0.05)  # anything already in flight on loopback lands
    received = sim.counters.manual_control
    for _ in range(20):  # the pilot keeps moving the stick: nothing may go out
        cockpit.send(cockpit.stick, x=900, throttle=30)
        time.sleep(0.01)
    time.sleep(0.1)
    assert sim.counters.manual_control == received
    # Latched: engaging is refused until the reset, then needs a fresh neutral check.
    assert cockpit.core.engage().status == "refused"
    cockpit.core.reset_estop()
    assert cockpit.core.safety.state is SafetyState.DISENGAGED


def test_device_lost_while_engaged_lands_the_vehicle(cockpit):
    cockpit.engage_and_arm()
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        cockpit.send(cockpit.stick, throttle=40)
        time.sleep(0.02)
    cockpit.stick.fail_with = OSError(19, "No such device")  # ENODEV: unplugged
    cockpit.send(cockpit.stick, x=512)  # wakes the loop so the read fails
    assert wait_until(lambda: cockpit.core.safety.state is SafetyState.FAILSAFE, 1.0)
    assert wait_until(lambda: "LAND" in cockpit.vehicle.mode, 2.0), cockpit.vehicle.mode
    states = {d.device_id: d.state for d in cockpit.core.snapshot().devices}
    assert states[cockpit.stick_source.device_id] == "lost"


def test_snapshot_reports_devices_axes_and_link(cockpit):
    cockpit.send(cockpit.stick, x=700)
    assert wait_until(lambda: (cockpit.core.snapshot().frame or None) is not None, 2.0)
    assert wait_until(lambda: cockpit.core.snapshot().vehicle.link_up, 5.0)
    snap = cockpit.core.snapshot()
    names = sorted(d.profile_name for d in snap.devices)
    assert any("Extreme 3D" in n for n in names)
    stick_axes = snap.axes[cockpit.stick_source.device_id]
    assert stick_axes[ABS_X].role == "roll"
    assert stick_axes[ABS_X].raw == 700
    assert snap.dead_zones["roll"] > 0


def drain(sock: socket.socket) -> list:
    from app.core.motion.packets import decode_motion_packet

    out = []
    sock.setblocking(False)
    try:
        while True:
            out.append(decode_motion_packet(sock.recv(2048)))
    except BlockingIOError:
        pass
    finally:
        sock.settimeout(0.5)
    return out


def test_motion_platform_follows_the_vehicle_and_parks_on_estop():
    from app.core.motion.packets import (
        FLAG_AT_NEUTRAL,
        FLAG_ESTOP,
        FLAG_PARKED,
        decode_motion_packet,
    )

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:
        rx.bind(("127.0.0.1", 0))
        rx.settimeout(0.5)
        c = Cockpit(motion_out=f"udp:127.0.0.1:{rx.getsockname()[1]}")
        try:
            c.engage_and_arm()
            deadline = time.monotonic() + 3.0
            while time.monotonic() < deadline:  # climb, then roll right
                c.send(c.stick, throttle=30, x=512 if time.monotonic() < deadline - 1 else 950)
                time.sleep(0.02)
            moving = drain(rx)[-1]  # the newest packet, not the ones queued since start-up
            assert not moving.flags & FLAG_PARKED, "the platform should fly with the vehicle"
            assert any(abs(v) > 1e-4 for v in moving.pose.as_tuple())
            c.core.estop("test")
            parked = []
            end = time.monotonic() + 6.0
            while time.monotonic() < end:
                frame = decode_motion_packet(rx.recv(2048))
                parked.append(frame)
                if frame.flags & FLAG_AT_NEUTRAL:
                    break
            assert parked[-1].flags & FLAG_ESTOP and parked[-1].flags & FLAG_PARKED
            assert parked[-1].flags & FLAG_AT_NEUTRAL, "park never reached neutral"
            # Smooth: no packet-to-packet jump in any actuator on the way to neutral.
            steps = [
                max(abs(a - b) for a, b in zip(p.actuators, q.actuators, strict=True))
                for p, q in itertools.pairwise(parked)
            ]
            assert max(steps) < 0.05
        finally:
            c.close()


def test_reports_read_in_one_round_go_out_as_one_frame_with_both_changes():
    c = Cockpit()
    try:
        c.engage_and_arm()
        c.stop.set()  # park the input thread: this test drives the loop by hand
        c.core.wake()
        c.thread.join(timeout=3)
        submitted = []
        submit = c.core.link.submit
        c.core.link.submit = lambda frame, **kw: (submitted.append(frame), submit(frame, **kw))
        c.send(c.stick, x=900)  # both devices report before the loop reads either
        c.send(c.pedals, z=900)
        c.core.loop.run_once(0.1)
        c.core._flush_round()
        assert len(submitted) == 1, submitted
        assert submitted[0].roll > 0.5 and submitted[0].yaw > 0.5
    finally:
        c.stop.set()
        c.core.stop()


# ---------------------------------------------------------------- issue 12, through the engine
def second_gcs(core: CockpitCore):
    """Another ground station on the built-in vehicle's port (system 254)."""
    from pymavlink import mavutil

    host, port = core.sim_vehicle.address
    gcs = mavutil.mavlink_connection(
        f"udpout:{host}:{port}", source_system=254, source_component=190, dialect="common"
    )
    gcs.mav.heartbeat_send(6, 8, 0, 0, 4)  # MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID: be known
    return gcs


def test_auto_arm_never_re_arms_after_another_ground_station_disarmed():
    """Case 1: `--engage --arm` armed once; another GCS disarms; nothing re-arms (the old
    supervisor re-armed every 3 s)."""
    c = Cockpit(auto_engage=True, auto_arm=True)
    try:
        assert wait_until(lambda: c.core.link.vehicle().link_up, 5.0)
        c.send(c.stick, x=512, y=512, rz=128, throttle=255)
        c.send(c.pedals, z=512)
        assert wait_until(lambda: c.vehicle.armed, 5.0), c.core.snapshot().control
        # Flying armed as the cockpit sees it (its heartbeat said so), then the other GCS acts.
        assert wait_until(lambda: c.core.link.vehicle().armed, 5.0)
        gcs = second_gcs(c.core)
        try:
            gcs.mav.command_long_send(1, 1, 400, 0, 0, 0, 0, 0, 0, 0, 0)  # plain disarm
            assert wait_until(lambda: not c.vehicle.armed, 3.0)
        finally:
            gcs.close()
        assert not wait_until(lambda: c.vehicle.armed, 4.5), "re-armed by itself"
        control = c.core.snapshot().control
        assert control.state is SafetyState.ENGAGED
        assert "Arm to fly again" in control.next_step
        assert c.core.safety.arms_sent == 1
    finally:
        c.close()


def test_disengage_and_estop_reset_stick_with_auto_engage():
    """Case 2: the operator's Disengage stands; Reset E-stop neither re-engages nor re-arms."""
    c = Cockpit(auto_engage=True, auto_arm=True)
    try:
        assert wait_until(lambda: c.core.link.vehicle().link_up, 5.0)
        c.send(c.stick, x=512, y=512, rz=128, throttle=255)
        c.send(c.pedals, z=512)
        assert wait_until(lambda: c.vehicle.armed, 5.0)
        c.core.disengage()
        assert not wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 1.5)
        assert c.core.engage().ok
        assert wait_until(lambda: c.core.safety.state is SafetyState.ENGAGED, 2.0)
        c.core.estop("test")
        assert wait_until(lambda: not c.vehicle.armed, 2.0)
        assert c.core.reset_estop().ok
        assert not wait_until(
            lambda: c.core.safety.state is SafetyState.ENGAGED or c.vehicle.armed, 2.0
        )
        assert c.core.safety.arms_sent == 1
    finally:
        c.close()


def test_no_engage_without_a_vehicle_heartbeat():
    """Case 10: a vehicle URL where nothing answers: engaging is refused and nothing is sent."""
    from app.core.engine import free_udp_port

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", free_udp_port()))
        silent.settimeout(0.05)
        core = CockpitCore(
            CoreConfig(
                sources=["demo"],
                mavlink=f"udpout:127.0.0.1:{silent.getsockname()[1]}",
                auto_engage=True,
                auto_arm=True,
            )
        )
        core.start()
        stop = threading.Event()
        thread = threading.Thread(target=core.run_input, args=(stop,))
        thread.start()
        try:
            assert wait_until(lambda: core.snapshot().frame is not None, 3.0)
            result = core.engage()
            assert result.status == "refused" and "no vehicle heartbeat" in result.reason
            datagrams = []
            end = time.monotonic() + 1.5
            while time.monotonic() < end:
                try:
                    datagrams.append(silent.recv(4096))
                except TimeoutError:
                    pass
            from pymavlink.dialects.v20 import common as mav2

            parser = mav2.MAVLink(None)
            kinds = set()
            for data in datagrams:
                for msg in parser.parse_buffer(data) or []:
                    kinds.add(msg.get_type())
            assert "HEARTBEAT" in kinds  # our GCS heartbeat goes out...
            assert "MANUAL_CONTROL" not in kinds and "COMMAND_LONG" not in kinds  # ...nothing else
            control = core.snapshot().control
            assert control.state is SafetyState.DISENGAGED
            assert not control.engage_allowed and "heartbeat" in control.engage_blocker
        finally:
            stop.set()
            core.wake()
            thread.join(timeout=3)
            core.stop()


def test_device_loss_shows_what_is_sent_logs_the_landing_and_says_what_next(tmp_path):
    """Case 11: after an unplug the snapshot shows the centred land frame (not roll +0.33), the
    lost device's stale axes are gone, Arm is refused with the reason, the session log keeps
    running through the landing, and once the vehicle disarmed the status says what next."""
    c = Cockpit(log_dir=tmp_path)
    try:
        c.engage_and_arm()
        deadline = time.monotonic() + 1.5
        while time.monotonic() < deadline:
            c.send(c.stick, x=680, throttle=40)  # climbing, rolling right
            time.sleep(0.02)
        assert c.core.snapshot().frame.roll > 0.2
        c.stick.fail_with = OSError(19, "No such device")
        c.send(c.stick, x=680)
        assert wait_until(lambda: c.core.safety.state is SafetyState.FAILSAFE, 2.0)
        snap = c.core.snapshot()
        assert (snap.frame.roll, snap.frame.pitch, snap.frame.throttle) == (0.0, 0.0, 0.5)
        assert c.stick_source.device_id not in snap.axes
        assert snap.control.alarm == "FAILSAFE"
        assert not snap.control.arm_allowed and "lost" in snap.control.arm_blocker
        assert c.core.arm().status == "refused"
        rows_at_loss = c.core.session_log.status().rows_written
        # Landing in LAND mode, then the vehicle's auto-disarm: the failsafe is over.
        assert wait_until(lambda: c.core.safety.state is SafetyState.DISENGAGED, 25.0), (
            c.core.snapshot().control
        )
        control = c.core.snapshot().control
        assert "landed and disarmed after the failsafe" in control.next_step
        assert wait_until(lambda: c.core.session_log.status().rows_written > rows_at_loss + 50, 3)
    finally:
        c.close()
    logs = sorted(tmp_path.glob("session-*.csv"))
    text = logs[0].read_text()
    failsafe_rows = [line for line in text.splitlines() if ",FAILSAFE," in line]
    assert len(failsafe_rows) > 50, "the session log stopped at the unplug"
    assert "failsafe over" in text


def test_calibration_hold_through_the_core():
    """Case 4: the wizard's hold is refused while armed and disengages first when not."""
    c = Cockpit()
    try:
        c.engage_and_arm()
        result = c.core.hold_for_calibration("wizard")
        assert result.status == "refused" and "armed" in result.reason
        assert c.core.safety.state is SafetyState.ENGAGED
        assert c.core.disarm().ok
        assert wait_until(lambda: not c.core.link.vehicle().armed, 3.0)
        assert c.core.hold_for_calibration("wizard").ok
        assert c.core.safety.state is SafetyState.DISENGAGED
        assert c.core.engage().status == "refused"
        assert c.core.snapshot().control.calibration_hold == "wizard"
        c.core.release_calibration("wizard")
        assert c.core.snapshot().control.engage_allowed
    finally:
        c.close()


def test_running_is_false_once_the_input_loop_ended():
    c = Cockpit()
    try:
        assert wait_until(lambda: c.core.running, 2.0)
        c.stop.set()
        c.core.wake()
        c.thread.join(timeout=3)
        assert not c.core.running
    finally:
        c.close()


class ScriptedVehicle(VehicleDouble):
    """A MAVLink vehicle on loopback that says it is armed until told otherwise, counts our
    force-disarms (21196) and answers the first with an ACCEPTED ack addressed to another GCS
    (255/230), as a MAVLink router forwards it to everyone."""

    def __init__(self) -> None:
        self.force_disarms = 0
        super().__init__(
            dialect=mav_common,
            heartbeat_period=0.1,
            base_mode=mav_common.MAV_MODE_FLAG_SAFETY_ARMED
            | mav_common.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            system_status=mav_common.MAV_STATE_ACTIVE,
            answer=ScriptedVehicle._answer,
            poll_s=0.02,
        )

    @property
    def armed(self) -> bool:
        return bool(self.base_mode & mav_common.MAV_MODE_FLAG_SAFETY_ARMED)

    @armed.setter
    def armed(self, value: bool) -> None:
        # The next heartbeat (every 0.1 s) tells the link.
        armed_flag = mav_common.MAV_MODE_FLAG_SAFETY_ARMED
        self.base_mode = (self.base_mode | armed_flag) if value else (self.base_mode & ~armed_flag)

    def _answer(self, msg) -> None:
        if msg.command == 400 and msg.param2 == 21196:
            self.force_disarms += 1
            if self.force_disarms == 1:  # lost on its way; the router's ack is not ours
                self.send(self.mav.command_ack_encode(400, 0, 0, 0, 255, 230))


def test_estop_force_disarm_goes_on_until_the_heartbeat_shows_disarmed():
    """Case 3 (the authority's part): an ACCEPTED ack for another GCS does not end the e-stop;
    force-disarm repeats (~10 Hz) until the vehicle's own heartbeat says disarmed."""
    vehicle = ScriptedVehicle()
    core = CockpitCore(CoreConfig(sources=[], mavlink=f"udpout:127.0.0.1:{vehicle.port}"))
    core.start()
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        assert wait_until(lambda: core.snapshot().control.armed, 5.0)
        core.estop("test")
        assert wait_until(lambda: vehicle.force_disarms >= 8, 3.0), vehicle.force_disarms
        control = core.snapshot().control
        assert control.state is SafetyState.ESTOP
        assert control.estop_detail.startswith("force-disarm sent"), control.estop_detail
        vehicle.armed = False
        assert wait_until(
            lambda: core.snapshot().control.estop_detail.startswith("vehicle disarmed"), 3.0
        )
        settled = vehicle.force_disarms
        time.sleep(0.5)  # no more force-disarms once the disarm is seen: nothing to wait for
        assert vehicle.force_disarms <= settled + 1
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
        vehicle.close()


def test_session_log_keeps_running_through_an_estop(tmp_path):
    """Case 11's log part for the e-stop: nothing moves on the sticks, yet the log keeps rows
    (ESTOP state and the vehicle) until the operator stops logging."""
    c = Cockpit(log_dir=tmp_path)
    try:
        c.engage_and_arm()
        c.core.estop("test")
        status = c.core.session_log.status
        at_estop = status().rows_written
        assert wait_until(lambda: status().rows_written > at_estop + 25, 5.0)
        c.core.stop_log()
        stopped = status().rows_written
        time.sleep(0.2)  # the operator stopped it: no more rows
        assert status().rows_written == stopped
    finally:
        c.close()
    text = sorted(tmp_path.glob("session-*.csv"))[0].read_text()
    assert sum(",ESTOP," in line for line in text.splitlines()) > 25
