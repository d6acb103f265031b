"""A detent (an axis past a threshold acting as a button, issue 22) already past its threshold
when the device attaches or is plugged in again fires nothing: not its action, not its mask bit.
A replug is not a gesture: a pilot who plugs the throttle back in while it rests at full must
not get the detent's servo, mode or camera command. The detent works again once the axis has
come out of it (docs/profile-format.md, "Detents")."""

from __future__ import annotations

import errno
import json
import threading
import time
from pathlib import Path

from processing_devices import abs_, batch
from test_pipeline_hotas import INFO, MS, Z, _profile

from app.core.engine import CockpitCore, CoreConfig
from app.core.input import evemu
from app.core.input.evdev_source import EvdevSource
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import load_profile, profile_to_dict
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, AxisInfo
from tests.core.evdev_fakes import FakeInputDevice

REPO = Path(__file__).resolve().parents[2]
FIXTURE = REPO / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
ABS_Z = 0x02

DETENTS = {"THR_MIL": {"axis": "ABS_Z", "above": 0.95}}
BUTTONS = {"BTN_BASE6": {"action": "estop"}, "THR_MIL": {"action": "rtl"}}


def _info_with_throttle(raw: int):
    axes = dict(INFO.axes)
    axes[Z] = AxisInfo(Z, "ABS_Z", 0, 255, value=raw)
    return type(INFO)(INFO.path, INFO.identity, axes, INFO.buttons, INFO.kind)


def _mil_profile():
    return _profile(detents=DETENTS, buttons=BUTTONS, button_order=None, layers=None,
                    button_axes=None)


def test_a_detent_past_its_threshold_at_attach_fires_nothing_until_it_is_left():
    p = Pipeline()
    p.attach("h", _info_with_throttle(255), _mil_profile())  # throttle resting at full
    # The first reports (a hand on the throttle, noise): inside the detent, nothing fires.
    for i, raw in enumerate((255, 254, 255, 253, 255)):
        f = p.process(batch("h", (i + 1) * MS, abs_(Z, raw)))
        assert f.actions == (), raw
    assert f.buttons == 0  # not in the mask either
    # Out of the detent (below its hysteresis band), then into it again: it fires, once.
    f = p.process(batch("h", 10 * MS, abs_(Z, 200)))
    assert f.actions == ()
    f = p.process(batch("h", 11 * MS, abs_(Z, 255)))
    assert f.actions == ("rtl",)
    f = p.process(batch("h", 12 * MS, abs_(Z, 254)))
    assert f.actions == ()


def test_a_detent_off_its_threshold_at_attach_fires_on_the_first_move_into_it():
    p = Pipeline()
    p.attach("h", _info_with_throttle(100), _mil_profile())
    f = p.process(batch("h", 1 * MS, abs_(Z, 255)))
    assert f.actions == ("rtl",)


def test_a_replug_with_the_throttle_in_its_detent_fires_nothing(tmp_path):
    """Through the whole path: the X52 (fake evdev) with its shipped profile plus a detent at
    full throttle that sets a servo; the built-in vehicle counts servo commands. Plugged in at
    full: nothing; pulled back and pushed through: one; unplugged and plugged in again at full
    (the kernel's absinfo says full): nothing; then out and in again: one more."""
    doc = profile_to_dict(load_profile(REPO / "profiles" / "saitek-x52.json"))
    doc["detents"] = DETENTS
    doc["buttons"]["THR_MIL"] = {"action": "servo", "channel": 9, "pwm": 1900}
    path = tmp_path / "x52-mil.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    desc, events = evemu.parse_file(FIXTURE)
    first = {e.code: e.value for e in events[:8] if e.type == EV_ABS}

    def x52(throttle: int, node: str) -> FakeInputDevice:
        rest = {**first, ABS_Z: throttle}
        axes = {
            code: (lo, hi, fuzz, flat, rest.get(code, min(max(0, lo), hi)))
            for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
        }
        return FakeInputDevice(name=desc.name, vendor=desc.vendor, product=desc.product,
                               axes=axes, keys=sorted(desc.bits[EV_KEY]), path=node)

    def move(device: FakeInputDevice, start: int, end: int) -> None:
        step = 40 if end > start else -40  # within the profile's spike threshold
        for raw in [*range(start, end, step), end]:
            device.send((EV_ABS, ABS_Z, raw), (EV_SYN, SYN_REPORT, 0))
            time.sleep(0.005)

    core = CockpitCore(CoreConfig(sources=[], profile_paths=[path]))
    events_seen: list[tuple[str, str]] = []
    core.add_listener(lambda kind, payload: kind == "device" and events_seen.append(
        (payload.kind, payload.device_id)))
    core.start()
    device = x52(255, "/dev/input/event31")
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        sim = core.sim_vehicle
        servos = sim.gimbal.payload_commands
        wait_until(lambda: core.link.vehicle().link_up, 5.0, "the built-in vehicle")
        wait_until(lambda: core.pipeline.devices(), 3.0, "the X52 attached")
        # Resting at full, jitter included: no servo command.
        for raw in (255, 254, 255, 254, 255):
            device.send((EV_ABS, ABS_Z, raw), (EV_SYN, SYN_REPORT, 0))
        wait_until(lambda: core.snapshot().frame is not None, 2.0, "a frame")
        # Pulled back and pushed through the detent: one servo command (the vehicle got it).
        move(device, 255, 100)
        move(device, 100, 255)
        wait_until(lambda: len(servos) == 1, 3.0, lambda: f"one servo command ({servos})")
        # Unplugged at full, plugged in again still at full.
        device.fail_with = OSError(errno.ENODEV, "No such device")
        device.send((EV_ABS, ABS_Z, 255), (EV_SYN, SYN_REPORT, 0))
        wait_until(lambda: any(k == "lost" for k, _ in events_seen), 3.0, "the unplug")
        again = x52(255, "/dev/input/event32")
        core.add_source(EvdevSource(again))
        wait_until(lambda: any(k == "reattached" for k, _ in events_seen), 3.0, "the replug")
        for raw in (255, 254, 255, 253, 255):
            again.send((EV_ABS, ABS_Z, raw), (EV_SYN, SYN_REPORT, 0))
        # The vehicle's heartbeat exchange goes on; a command would have arrived by then.
        beats = sim.counters.gcs_heartbeats
        wait_until(lambda: sim.counters.gcs_heartbeats >= beats + 2, 5.0, "two more heartbeats")
        assert len(servos) == 1, servos
        # The detent works again after the axis left it.
        move(again, 255, 100)
        move(again, 100, 255)
        wait_until(lambda: len(servos) == 2, 3.0, lambda: f"a second servo command ({servos})")
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()


def wait_until(predicate, timeout: float, what) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    if not predicate():
        raise AssertionError(f"not within {timeout:g} s: {what() if callable(what) else what}")
