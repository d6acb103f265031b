"""End to end through the kernel: a uinput joystick read by EvdevSource in the loop.

Runs only where /dev/uinput exists (and is writable); elsewhere it is skipped with that reason."""

from __future__ import annotations

import os
import time

import pytest

from app.core.input.evdev_source import open_evdev_source
from app.core.input.loop import InputLoop
from app.core.types import EV_ABS, EV_SYN, SYN_REPORT, DeviceKind

pytestmark = [
    pytest.mark.uinput,
    pytest.mark.skipif(
        not os.access("/dev/uinput", os.W_OK), reason="needs a writable /dev/uinput (kernel uinput)"
    ),
]


def test_uinput_stick_is_discovered_and_read_through_the_loop():
    from evdev import AbsInfo, UInput, ecodes

    caps = {
        ecodes.EV_KEY: [ecodes.BTN_TRIGGER, ecodes.BTN_THUMB],
        ecodes.EV_ABS: [
            (ecodes.ABS_X, AbsInfo(512, 0, 1023, 3, 63, 0)),
            (ecodes.ABS_Y, AbsInfo(512, 0, 1023, 3, 63, 0)),
        ],
    }
    with UInput(caps, name="Motion Cockpit uinput test", vendor=0x1209, product=0x00FF) as ui:
        time.sleep(0.2)  # let the node appear
        src = open_evdev_source(ui.device.path)
        assert src is not None and src.info.kind is DeviceKind.STICK
        batches = []
        loop = InputLoop(batches.append, lambda ev: None)
        loop.add_source(src)
        ui.write(EV_ABS, ecodes.ABS_X, 900)
        ui.syn()
        deadline = time.monotonic() + 2
        while not batches and time.monotonic() < deadline:
            loop.run_once(0.05)
        loop.close()
    assert batches and batches[0].events[0].value == 900
    assert EV_SYN not in {e.type for e in batches[0].events} and SYN_REPORT == 0
