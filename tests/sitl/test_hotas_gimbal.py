"""Issue 22 against real ArduCopter SITL with its servo gimbal (`run-arducopter -I 6 -g`: RC6
is mount pitch in rate mode): the X52 recording's slider, mapped by the shipped X52 profile to
aux2 and by its `rc_channels` to RC6, goes out through `--protocol rc-override` and tilts the
mount, as the vehicle's own GIMBAL_DEVICE_ATTITUDE_STATUS shows (requested with
MAV_CMD_SET_MESSAGE_INTERVAL on a second, observer link); and the hat, by the profile's
button_axes, as Gimbal Protocol v2 rates (GIMBAL_MANAGER_SET_PITCHYAW) tilts it too.
Instance 6 only; skipped where ../shared/sitl is absent. The autopilot is always stopped
(SIGTERM, then SIGKILL)."""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from app.core.engine import CockpitCore, CoreConfig
from app.core.input import evemu
from app.core.input.evdev_source import EvdevSource
from app.core.sim.gimbal import pitch_yaw_from_quaternion
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, SafetyState
from tests.core.evdev_fakes import FakeInputDevice

REPO = Path(__file__).resolve().parents[2]
SITL = REPO.parent / "shared" / "sitl"
FIXTURE = REPO / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
INSTANCE = 6
GCS_PORT = 14550 + 10 * INSTANCE  # 14610: where its SERIAL0 sends
OBSERVER_PORT = 14700 + INSTANCE
ABS_THROTTLE = 6
HAT0Y = 0x11

pytestmark = [
    pytest.mark.sitl,
    pytest.mark.skipif(
        not os.access(SITL / "run-arducopter", os.X_OK),
        reason=f"no real autopilots: {SITL / 'run-arducopter'} is absent (see docs/sitl.md)",
    ),
]


def wait_until(predicate, timeout: float, what):
    """predicate()'s first truthy value within `timeout` s; else AssertionError with `what`
    (a text, or a callable giving it at the time of the failure)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.02)
    raise AssertionError(f"not within {timeout:g} s: {what() if callable(what) else what}")


class MountWatch:
    """The observer link: asks for GIMBAL_DEVICE_ATTITUDE_STATUS at 10 Hz and keeps its pitch."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection(
            f"udpin:127.0.0.1:{OBSERVER_PORT}", source_system=250, dialect="ardupilotmega"
        )
        self.pitch: float | None = None
        self.rc6: int | None = None
        self.heard = threading.Event()
        self._stop = threading.Event()
        self._asked = 0.0
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            msg = self.conn.recv_match(blocking=True, timeout=0.2)
            if msg is None:
                continue
            if msg.get_type() == "HEARTBEAT":
                self.heard.set()
                if self.pitch is None and time.monotonic() - self._asked > 1.0:
                    self._asked = time.monotonic()
                    for msg_id, interval_us in ((285, 100_000), (65, 200_000)):
                        # MAV_CMD_SET_MESSAGE_INTERVAL: GIMBAL_DEVICE_ATTITUDE_STATUS, RC_CHANNELS
                        self.conn.mav.command_long_send(
                            INSTANCE + 1, 1, 511, 0, msg_id, interval_us, 0, 0, 0, 0, 0
                        )
            elif msg.get_type() == "RC_CHANNELS":
                self.rc6 = msg.chan6_raw
            elif msg.get_type() == "GIMBAL_DEVICE_ATTITUDE_STATUS":
                self.pitch = pitch_yaw_from_quaternion(msg.q)[0]

    def close(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2)
        self.conn.close()


@pytest.fixture
def arducopter(tmp_path):
    proc = subprocess.Popen(
        [
            str(SITL / "run-arducopter"),
            "-I",
            str(INSTANCE),
            "-w",
            str(tmp_path),
            "-g",
            "--",
            "--serial1",
            f"udpclient:127.0.0.1:{OBSERVER_PORT}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        yield proc
    finally:
        with_signal = signal.SIGTERM
        try:
            os.killpg(proc.pid, with_signal)
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        except ProcessLookupError:
            pass


def _x52_device(events, desc) -> FakeInputDevice:
    first = {e.code: e.value for e in events[:8] if e.type == EV_ABS}
    axes = {
        code: (lo, hi, fuzz, flat, first.get(code, min(max(0, lo), hi)))
        for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
    }
    return FakeInputDevice(
        name=desc.name,
        vendor=desc.vendor,
        product=desc.product,
        axes=axes,
        keys=sorted(desc.bits[EV_KEY]),
    )


def test_x52_hat_gimbal_rates_tilt_the_arducopter_mount(arducopter):
    """The hat, by the shipped profile's button_axes, as GIMBAL_MANAGER_SET_PITCHYAW rates
    (manual-control protocol): held up, the mount tilts up from its -90° rest."""
    watch = MountWatch()
    desc, events = evemu.parse_file(FIXTURE)
    device = _x52_device(events, desc)
    core = CockpitCore(CoreConfig(sources=[], mavlink=f"udpin:127.0.0.1:{GCS_PORT}"))
    core.start()
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        wait_until(lambda: core.link.vehicle().link_up, 60.0, "ArduCopter's heartbeat")
        rest = [(e.type, e.code, e.value) for e in events[:8] if e.type in (EV_ABS, EV_KEY)]
        device.send(*rest, (EV_SYN, SYN_REPORT, 0))
        wait_until(
            lambda: watch.pitch is not None and watch.pitch < -45.0,
            30.0,
            lambda: f"GIMBAL_DEVICE_ATTITUDE_STATUS with the mount down (pitch {watch.pitch})",
        )
        start_pitch = watch.pitch
        core.engage()
        wait_until(
            lambda: core.safety.state is SafetyState.ENGAGED,
            10.0,
            lambda: f"engaged ({core.safety.reason})",
        )
        device.send((EV_ABS, HAT0Y, -1), (EV_SYN, SYN_REPORT, 0))  # hat up, held
        tilted = wait_until(
            lambda: watch.pitch is not None and watch.pitch > start_pitch + 20.0 and watch.pitch,
            20.0,
            lambda: f"the mount tilting up from {start_pitch:.1f}° (now {watch.pitch})",
        )
        assert tilted > start_pitch + 20.0
        device.send((EV_ABS, HAT0Y, 0), (EV_SYN, SYN_REPORT, 0))
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
        watch.close()


def test_x52_slider_on_aux2_rc6_tilts_the_arducopter_mount(arducopter):
    watch = MountWatch()
    desc, events = evemu.parse_file(FIXTURE)
    device = _x52_device(events, desc)
    core = CockpitCore(
        CoreConfig(sources=[], mavlink=f"udpin:127.0.0.1:{GCS_PORT}", protocol="rc-override")
    )
    core.start()
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        wait_until(lambda: core.link.vehicle().link_up, 60.0, "ArduCopter's heartbeat")
        wait_until(watch.heard.is_set, 30.0, "the observer link")
        # The rest report, then engage (the sticks at rest, the throttle closed).
        rest = [(e.type, e.code, e.value) for e in events[:8] if e.type in (EV_ABS, EV_KEY)]
        device.send(*rest, (EV_SYN, SYN_REPORT, 0))
        wait_until(lambda: core.snapshot().frame is not None, 5.0, "the first frame")
        # RC6 rests low (1000 µs): the mount, once initialised, tilts down to its -90° stop.
        wait_until(
            lambda: watch.pitch is not None and watch.pitch < -45.0,
            30.0,
            lambda: f"GIMBAL_DEVICE_ATTITUDE_STATUS with the mount down (pitch {watch.pitch})",
        )
        start_pitch = watch.pitch
        assert "aux2" in core.pipeline.rc_channels() and core.link.rc_map.channels["aux2"] == 6
        core.engage()
        wait_until(
            lambda: core.safety.state is SafetyState.ENGAGED,
            10.0,
            f"engaged ({core.safety.reason})",
        )
        # The slider to full (the recording's move), then held there: RC6 at 2000 µs.
        for t_event in events:
            if t_event.type == EV_ABS and t_event.code == ABS_THROTTLE:
                device.send((EV_ABS, ABS_THROTTLE, t_event.value), (EV_SYN, SYN_REPORT, 0))
        tilted = wait_until(
            lambda: watch.pitch is not None and watch.pitch > start_pitch + 20.0 and watch.pitch,
            20.0,
            lambda: (
                f"the mount tilting up from {start_pitch:.1f}° (now {watch.pitch}, RC6 "
                f"{watch.rc6}, {core.safety.state.value}: {core.safety.reason}, frames sent "
                f"{core.link.stats().frames_sent})"
            ),
        )
        assert tilted > start_pitch + 20.0
        # The vehicle's own RC_CHANNELS (5 Hz on the observer link) can trail the mount's tilt.
        wait_until(
            lambda: watch.rc6 is not None and watch.rc6 >= 1900,
            10.0,
            lambda: f"RC_CHANNELS showing RC6 high (RC6 {watch.rc6})",
        )
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
        watch.close()
