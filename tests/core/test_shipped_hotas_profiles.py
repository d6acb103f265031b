"""Issue 22 item 7: the shipped profiles for the T.Flight Hotas X and Hotas 4 match their
devices.json identities through the real matching code and give their hats, sliders and e-stop
the roles and actions chosen for them, through the Pipeline.

The devices are test doubles at the python-evdev boundary (`FakeInputDevice`) built from the
codes in shared/devices/devices.json (copied here so the tests stand alone). Where devices.json
gives no range (the Hotas X: capability bitmap only) the double picks one; the profiles carry no
calibration, so they must work on whatever absinfo the device reports.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from evdev_fakes import FakeInputDevice
from processing_devices import abs_, batch, key

from app.core.input.devices import device_info_from_evdev
from app.core.link.payload import RcChannelMap, rc_override_payload
from app.core.processing import profiles as P
from app.core.processing.pipeline import Pipeline
from app.core.types import DeviceKind

SHIPPED = Path(__file__).resolve().parents[2] / "profiles"
MS = 1_000_000
X, Y, Z, RX, RY, RZ, THR = range(7)
HAT0X, HAT0Y = 0x10, 0x11
BTN_BASE6 = 0x12B
BTN_START = 0x13B


def _hotas_x(lo_hi=(0, 1023)) -> FakeInputDevice:
    # devices.json "Thrustmaster T.Flight Hotas X": 044f:b108, ABS_X/Y/Z/RZ/THROTTLE + hat,
    # BTN_TRIGGER..BTN_BASE6; absinfo not observed, so the range is the double's choice.
    lo, hi = lo_hi
    mid = (lo + hi) // 2
    axes = {c: (lo, hi, 0, 0, mid) for c in (X, Y, RZ, THR)}
    axes[Z] = (lo, hi, 0, 0, lo)
    axes[HAT0X] = axes[HAT0Y] = (-1, 1, 0, 0, 0)
    return FakeInputDevice(
        name="Thrustmaster T.Flight Hotas X",
        vendor=0x044F,
        product=0xB108,
        axes=axes,
        keys=list(range(0x120, 0x12C)),
    )


def _hotas_4(tflight4_module: bool) -> FakeInputDevice:
    # devices.json "Thrustmaster T.Flight Hotas 4 (PC mode)": 044f:b67b, 14 buttons in a Game
    # Pad application (BTN_GAMEPAD+0..13). Stock descriptor: 8-bit X/Y/Z/RZ/RX/RY + hat; with
    # the tflight4 module X/Y are 16-bit, RZ the twist and ABS_THROTTLE the throttle, 0..255.
    if tflight4_module:
        axes = {X: (0, 65535, 0, 0, 32768), Y: (0, 65535, 0, 0, 32768)}
        axes.update({RZ: (0, 255, 0, 15, 128), THR: (0, 255, 0, 15, 0)})
        axes.update({RX: (0, 255, 0, 15, 0), RY: (0, 255, 0, 15, 0)})
    else:
        axes = {c: (0, 255, 0, 15, 128) for c in (X, Y, Z, RZ, RX, RY)}
    axes[HAT0X] = axes[HAT0Y] = (-1, 1, 0, 0, 0)
    return FakeInputDevice(
        name="Thrustmaster T.Flight Hotas 4",
        vendor=0x044F,
        product=0xB67B,
        axes=axes,
        keys=list(range(0x130, 0x13E)),
    )


@pytest.fixture
def store(tmp_path):
    return P.ProfileStore(SHIPPED, tmp_path / "user")


class Driver:
    """Feeds one device's batches to a Pipeline on a clock that only moves forward."""

    def __init__(self, pipeline: Pipeline, device_id: str) -> None:
        self.p, self.device_id, self.t_ns = pipeline, device_id, 0

    def send(self, *events):
        self.t_ns += 1 * MS
        return self.p.process(batch(self.device_id, self.t_ns, *events))

    def move(self, *targets):
        """Move axes (code, from, to) in two samples 1 ms apart: a jump of more than half the
        range in one sample is held back by the profiles' spike rejection (a hand takes more
        than one sample to cross it). Then the input thread's idle ticks run (5 ms) until the
        filters have settled on the held value; returns the last frame."""
        self.send(*(abs_(code, (start + end) // 2) for code, start, end in targets))
        last = self.send(*(abs_(code, end) for code, _, end in targets))
        deadline = self.t_ns + 5_000 * MS
        while self.p.settling:
            self.t_ns += 5 * MS
            assert self.t_ns < deadline, "the filters never settled"
            last = self.p.tick(self.t_ns) or last
        return last


def _matched(store, fake):
    try:
        info = device_info_from_evdev(fake, fake.path)
    finally:
        fake.close()
    return info, store.match_entry(info)


@pytest.mark.parametrize("lo_hi", [(0, 1023), (0, 255)])
def test_hotas_x_matches_its_id_and_maps_throttle_slider_hat_and_estop(store, lo_hi):
    info, found = _matched(store, _hotas_x(lo_hi))
    assert (found.origin, found.path) == ("shipped", SHIPPED / "thrustmaster-tflight-hotas-x.json")
    prof = found.profile
    assert info.kind == DeviceKind.STICK and prof.kind == "stick"
    assert P.check_against_device(prof, info) == []  # every axis it names, the device has
    assert all(cfg.calibration is None for cfg in prof.axes.values())  # no range invented

    lo, hi = lo_hi
    p = Pipeline()
    assert p.attach("x", info, prof) == []
    d = Driver(p, "x")
    mid = (lo + hi) // 2
    f = d.move((X, mid, hi), (Y, mid, lo), (Z, lo, hi))
    assert (f.roll, f.pitch, f.throttle) == pytest.approx((1.0, 1.0, 1.0))  # Y forward = +
    f = d.move((THR, mid, hi))
    assert f.aux["aux1"] == pytest.approx(1.0)  # the HID Slider, -1 .. +1
    assert f.throttle == pytest.approx(1.0)  # the slider is not the throttle
    f = d.move((THR, hi, lo))
    assert f.aux["aux1"] == pytest.approx(-1.0)
    f = d.send(abs_(HAT0Y, -1))
    assert f.aux["gimbal_pitch"] == 1.0  # hat up: gimbal pitch rate up
    f = d.send(abs_(HAT0Y, 0), abs_(HAT0X, -1))
    assert (f.aux["gimbal_pitch"], f.aux["gimbal_yaw"]) == (0.0, -1.0)  # hat left: yaw left
    f = d.send(abs_(HAT0X, 0), key(BTN_BASE6, 1))
    assert f.actions == ("estop",)
    assert f.aux["gimbal_yaw"] == 0.0
    # With --protocol rc-override the slider goes on RC6 (ArduPilot's mount pitch).
    rc = RcChannelMap().with_extra(prof.rc_channels)
    assert rc_override_payload(f, rc)["ch6"] == 1000


def test_hotas_x_buttons_fill_the_mask_in_code_order(store):
    info, found = _matched(store, _hotas_x())
    p = Pipeline()
    p.attach("x", info, found.profile)
    d = Driver(p, "x")
    layout = p.mask_layout()
    assert [layout[i][1] for i in range(12)] == [P.button_name(c) for c in range(0x120, 0x12C)]
    f = d.send(key(0x120, 1), key(0x12A, 1))  # trigger, BTN_BASE5
    assert f.buttons == (1 << 0) | (1 << 10)


def test_hotas_4_with_the_tflight4_module_maps_twist_throttle_hat_and_estop(store):
    info, found = _matched(store, _hotas_4(tflight4_module=True))
    assert (found.origin, found.path) == ("shipped", SHIPPED / "thrustmaster-tflight-hotas-4.json")
    prof = found.profile
    # Gamepad-type button codes make the input layer call it a gamepad; the profile says stick.
    assert info.kind == DeviceKind.GAMEPAD and prof.kind == "stick"
    assert all(cfg.calibration is None for cfg in prof.axes.values())
    assert P.check_against_device(prof, info) == []

    p = Pipeline()
    p.attach("h", info, prof)
    d = Driver(p, "h")
    f = d.move((X, 32768, 0), (RZ, 128, 255), (THR, 0, 255))
    assert (f.roll, f.yaw, f.throttle) == pytest.approx((-1.0, 1.0, 1.0))
    f = d.move((RX, 0, 255), (RY, 0, 255))  # they carry no known control
    assert set(f.aux) == {"gimbal_pitch", "gimbal_yaw"} and f.aux["gimbal_pitch"] == 0.0
    f = d.send(abs_(HAT0Y, 1), abs_(HAT0X, 1))  # down-right, 4-way
    assert (f.aux["gimbal_pitch"], f.aux["gimbal_yaw"]) == (-1.0, 1.0)
    f = d.send(key(BTN_START, 1))
    assert f.actions == ("estop",)
    # The gamepad codes fill the mask in code order: BTN_START is bit 11, as BTN_BASE6 is on
    # the 12-button sticks.
    assert f.buttons == 1 << 11
    assert [p.mask_layout()[i][1] for i in range(14)] == [
        P.button_name(c) for c in range(0x130, 0x13E)
    ]
    assert prof.rc_channels == {}  # no aux axis: the paddles share ABS_RZ with the twist


def test_hotas_4_on_the_stock_descriptor_never_takes_abs_z_as_the_throttle(store):
    info, found = _matched(store, _hotas_4(tflight4_module=False))
    assert found.path == SHIPPED / "thrustmaster-tflight-hotas-4.json"
    prof = found.profile
    problems = P.check_against_device(prof, info)
    assert problems == [
        "Thrustmaster T.Flight Hotas 4 (044f:b67b, profile 'Thrustmaster T.Flight Hotas 4 (PC "
        "mode)'): axes.ABS_THROTTLE: the device has no such axis"
    ]
    # The generic profile would have made the unknown ABS_Z the throttle.
    assert P.generic_profile(info).role_axes().get("throttle") == Z
    p = Pipeline()
    p.attach("h", info, prof)
    d = Driver(p, "h")
    f = d.move((Z, 128, 255), (X, 128, 255))
    assert f.throttle == 0.0 and f.roll == pytest.approx(1.0)
    assert d.send(abs_(HAT0Y, -1)).aux["gimbal_pitch"] == 1.0
