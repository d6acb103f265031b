"""EvdevSource through a test double at the python-evdev boundary (real pipe, real structs),
and open_sources spec handling."""

from __future__ import annotations

import errno
import time

import pytest
from evdev_fakes import fake_pedals, fake_stick

from app.core.input.evdev_source import EvdevSource
from app.core.input.opener import open_sources
from app.core.input.source import Source
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, DeviceKind


def test_reads_all_available_events_with_monotonic_and_kernel_stamps():
    dev = fake_stick()
    src = EvdevSource(dev)
    assert isinstance(src, Source)
    assert src.fileno() == dev.fd
    dev.send((EV_ABS, 0, 700), (EV_KEY, 0x120, 1), (EV_SYN, SYN_REPORT, 0))
    before = time.monotonic_ns()
    events = src.read(0)
    after = time.monotonic_ns()
    assert [(e.type, e.code, e.value) for e in events] == [
        (EV_ABS, 0, 700),
        (EV_KEY, 0x120, 1),
        (EV_SYN, SYN_REPORT, 0),
    ]
    assert all(before <= e.t_read_ns <= after for e in events)
    assert events[0].t_kernel_ns == 1000 * 1_000_000_000
    assert src.read(0) == []  # drained: BlockingIOError means "nothing more"
    src.close()


def test_info_identity_and_absinfo_come_from_the_device():
    src = EvdevSource(fake_pedals(uniq="00000000000001A"))
    info = src.info
    assert info.identity.usb_id == "044f:b679"
    assert info.kind is DeviceKind.PEDALS
    assert info.axes[2].max == 1023 and info.axes[2].fuzz == 3 and info.axes[2].flat == 63
    assert "00000000000001A" in src.device_id
    src.close()


def test_current_state_and_key_state_query_the_device():
    dev = fake_stick()
    src = EvdevSource(dev)
    dev.set_value(0, 901)
    dev.active = {0x121}
    assert src.current_state()[0] == 901
    keys = src.key_state()
    assert keys[0x121] == 1 and keys[0x120] == 0
    src.close()


def test_grab_is_released_on_close_and_busy_grab_names_the_fix():
    dev = fake_stick()
    src = EvdevSource(dev, grab=True)
    assert dev.grabbed and src.grabbed
    src.close()
    assert not dev.grabbed and dev.closed
    busy = fake_stick(grab_error=OSError(errno.EBUSY, "Device or resource busy"))
    with pytest.raises(OSError, match="another program has grabbed it"):
        EvdevSource(busy, grab=True)
    busy.close()


def test_read_on_a_vanished_device_raises_oserror():
    dev = fake_stick(fail_with=OSError(errno.ENODEV, "No such device"))
    src = EvdevSource(dev)
    with pytest.raises(OSError) as info:
        src.read(0)
    assert info.value.errno == errno.ENODEV
    src.close()


def test_unknown_spec_lists_the_valid_forms():
    with pytest.raises(ValueError, match=r"evemu:FILE.*demo"):
        open_sources("joystick0")


def test_demo_spec_gives_stick_throttle_pedals():
    sources = open_sources("demo")
    assert [s.info.identity.usb_id for s in sources] == ["1209:0001", "1209:0002", "1209:0003"]
    assert [s.info.kind for s in sources] == [
        DeviceKind.STICK,
        DeviceKind.THROTTLE,
        DeviceKind.PEDALS,
    ]


def test_evemu_spec_presents_the_recorded_device():
    from pathlib import Path

    path = Path(__file__).parents[1] / "fixtures" / "tfrp-t-rudder.evemu"
    [src] = open_sources(f"evemu:{path}")
    try:
        assert src.info.identity.name == "Thrustmaster T-Rudder"
        assert src.info.identity.usb_id == "044f:b679"
    finally:
        src.close()


def test_evdev_spec_without_devices_explains(tmp_path):
    with pytest.raises(OSError, match="does not exist"):
        open_sources("evdev", input_dir=str(tmp_path / "missing"))
    with pytest.raises(ValueError, match="give the device node"):
        open_sources("evdev:")


def test_log_spec_is_delegated(tmp_path):
    with pytest.raises(ValueError, match="session log"):
        open_sources("log:")
    with pytest.raises((OSError, ValueError)):
        open_sources(f"log:{tmp_path / 'missing.csv'}")
