"""Issue 22 end to end: the X52 HOTAS recording (tests/fixtures/saitek-x52-hotas.evemu) replayed
through a fake evdev device (real pipe, real event structs) → input loop → pipeline with the
shipped X52 profile → safety → MAVLink → the built-in vehicle over UDP. The slider arrives as
MANUAL_CONTROL aux2 (the vehicle shows it on RC6), the hat turns the vehicle's gimbal through
Gimbal Protocol v2 rates, and the gimbal stops when the controls stop."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from app.core.engine import CockpitCore, CoreConfig
from app.core.input import evemu
from app.core.input.evdev_source import EvdevSource
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, SafetyState
from tests.core.evdev_fakes import FakeInputDevice

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "saitek-x52-hotas.evemu"


def wait_until(predicate, timeout: float, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


def _reports(events):
    """The recording as (time s, [events]) per SYN_REPORT."""
    out, current = [], []
    for e in events:
        if e.type == EV_SYN and e.code == SYN_REPORT:
            out.append((e.t_ns / 1e9, current))
            current = []
        elif e.type in (EV_ABS, EV_KEY):
            current.append((e.type, e.code, e.value))
    return out


@pytest.fixture
def hotas_core():
    desc, events = evemu.parse_file(FIXTURE)
    reports = _reports(events)
    first = dict(((t, c), v) for t, c, v in reports[0][1])
    axes = {
        code: (lo, hi, fuzz, flat, first.get((EV_ABS, code), min(max(0, lo), hi)))
        for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
    }
    device = FakeInputDevice(
        name=desc.name,
        vendor=desc.vendor,
        product=desc.product,
        axes=axes,
        keys=sorted(desc.bits[EV_KEY]),
    )
    core = CockpitCore(CoreConfig(sources=[]))
    core.start()
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    yield core, device, reports
    stop.set()
    core.wake()
    thread.join(timeout=3)
    core.stop()


def test_x52_recording_moves_aux2_and_the_gimbal_of_the_built_in_vehicle(hotas_core):
    core, device, reports = hotas_core
    sim = core.sim_vehicle
    assert wait_until(lambda: core.link.vehicle().link_up, 5.0), "no vehicle heartbeat"
    # The shipped X52 profile matched by its USB id, with the issue 22 defaults.
    assert wait_until(lambda: core.pipeline.devices(), 3.0)
    (device_id,) = core.pipeline.devices()
    profile = core.pipeline.profile(device_id)
    assert profile.name == "Saitek X52 H.O.T.A.S." and profile.button_axes
    # The rest reports, then engage (the neutral check passes on the resting HOTAS).
    t_rest = 0.1
    for t, evs in reports:
        if t >= t_rest:
            break
        device.send(*evs, (EV_SYN, SYN_REPORT, 0))
    assert wait_until(lambda: core.snapshot().frame is not None, 2.0)
    result = core.engage()
    assert wait_until(lambda: core.safety.state is SafetyState.ENGAGED, 3.0), (
        result,
        core.safety.reason,
    )
    # The rest of the recording at its own pace (the hat is held for 0.4 s of it).
    start = time.monotonic()
    for t, evs in reports:
        if t < t_rest:
            continue
        delay = start + (t - t_rest) - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        device.send(*evs, (EV_SYN, SYN_REPORT, 0))
    frame = core.snapshot().frame
    assert frame.aux["aux2"] == pytest.approx(1.0)  # the slider at full
    assert frame.aux["aux1"] > 0.3  # the rotary turned
    # The vehicle got aux2 as MANUAL_CONTROL's extension: its RC_CHANNELS shows RC6 at 2000 µs.
    assert wait_until(lambda: sim.gimbal.aux_pwm.get(6) == 2000, 2.0), sim.gimbal.aux_pwm
    # The hat (up for 0.4 s at 60 °/s) pitched the gimbal up, and it stopped with the hat.
    assert wait_until(lambda: sim.gimbal.pitch_deg > 10.0, 2.0), sim.gimbal.pitch_deg
    assert sim.gimbal.commands >= 2  # rates while held, then the stop
    assert wait_until(lambda: sim.gimbal.pitch_rate_dps == 0.0, 2.0)
    held = sim.gimbal.pitch_deg
    assert held < 30.0  # not turning on to the stop
    # Disengage: nothing goes out any more; the gimbal stays where it is.
    core.disengage()
    assert wait_until(lambda: core.safety.state is SafetyState.DISENGAGED, 2.0)
    assert sim.gimbal.pitch_deg == pytest.approx(held, abs=0.5)


def test_buttons_ask_land_and_servo_through_the_authority_and_the_estop_stops_them(tmp_path):
    """A user's X52 profile with a layer: trigger = servo, shifted trigger = land (on release);
    the built-in vehicle takes the servo command and lands; after the e-stop a servo press is
    refused and never reaches the vehicle."""
    import json

    from app.core.processing.profiles import load_profile, profile_to_dict

    shipped = load_profile(Path(__file__).resolve().parents[2] / "profiles" / "saitek-x52.json")
    doc = profile_to_dict(shipped)
    doc["buttons"]["BTN_TRIGGER"] = {"action": "servo", "channel": 9, "pwm": 1900}
    doc["layers"] = [
        {
            "name": "shift",
            "button": "BTN_PINKIE",
            "buttons": {"BTN_TRIGGER": {"action": "land", "on": "release"}},
        }
    ]
    path = tmp_path / "x52.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    desc, events = evemu.parse_file(FIXTURE)
    reports = _reports(events)
    first = dict(((t, c), v) for t, c, v in reports[0][1])
    axes = {
        code: (lo, hi, fuzz, flat, first.get((EV_ABS, code), min(max(0, lo), hi)))
        for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
    }
    device = FakeInputDevice(
        name=desc.name,
        vendor=desc.vendor,
        product=desc.product,
        axes=axes,
        keys=sorted(desc.bits[EV_KEY]),
    )
    core = CockpitCore(CoreConfig(sources=[], profile_paths=[path]))
    notices: list[str] = []
    core.add_listener(lambda kind, payload: kind == "notice" and notices.append(str(payload)))
    core.start()
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    trigger, pinkie, estop = 0x120, 0x125, 0x12B
    try:
        sim = core.sim_vehicle
        assert wait_until(lambda: core.link.vehicle().link_up, 5.0)
        device.send(*reports[0][1], (EV_SYN, SYN_REPORT, 0))
        assert wait_until(lambda: core.snapshot().frame is not None, 2.0)
        device.send((EV_KEY, trigger, 1), (EV_SYN, SYN_REPORT, 0))
        assert wait_until(lambda: sim.gimbal.payload_commands, 3.0), "servo command not taken"
        assert sim.gimbal.payload_commands[-1][1][:2] == (9.0, 1900.0)
        device.send((EV_KEY, trigger, 0), (EV_SYN, SYN_REPORT, 0))
        device.send((EV_KEY, pinkie, 1), (EV_SYN, SYN_REPORT, 0))
        device.send((EV_KEY, trigger, 1), (EV_SYN, SYN_REPORT, 0))
        assert len(sim.gimbal.payload_commands) == 1  # shifted: no servo on the press
        device.send((EV_KEY, trigger, 0), (EV_SYN, SYN_REPORT, 0))  # land, on release
        assert wait_until(lambda: core.link.vehicle().mode.endswith("LAND"), 3.0), (
            core.link.vehicle().mode
        )
        device.send((EV_KEY, pinkie, 0), (EV_KEY, estop, 1), (EV_SYN, SYN_REPORT, 0))
        assert wait_until(lambda: core.safety.state is SafetyState.ESTOP, 2.0)
        device.send((EV_KEY, estop, 0), (EV_KEY, trigger, 1), (EV_SYN, SYN_REPORT, 0))
        device.send((EV_KEY, trigger, 0), (EV_SYN, SYN_REPORT, 0))
        # The authority says no; the vehicle never sees a second servo command.
        assert wait_until(lambda: any("servo 9 to 1900 µs refused" in n for n in notices), 2.0)
        beats = sim.counters.gcs_heartbeats
        assert wait_until(lambda: sim.counters.gcs_heartbeats >= beats + 1, 3.0)
        assert len(sim.gimbal.payload_commands) == 1
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
