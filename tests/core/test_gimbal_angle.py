"""Gimbal angle mode (issue 22: "angle or rate chosen in the profile"): a profile's
`"gimbal_mode": "angle"` maps gimbal_pitch / gimbal_yaw −1..1 onto its angle ranges and sends
them as GIMBAL_MANAGER_SET_PITCHYAW angles (rates NaN); the built-in vehicle's gimbal goes to
them within its rate limit. Validation errors in the `FILE: FIELD: problem` form."""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from app.core.engine import CockpitCore, CoreConfig
from app.core.input import evemu
from app.core.input.evdev_source import EvdevSource
from app.core.link import accessories as A
from app.core.processing.profiles import (
    ProfileError,
    load_profile,
    parse_profile,
    profile_to_dict,
)
from app.core.sim.gimbal import MAX_RATE_DPS
from app.core.types import EV_ABS, EV_KEY, EV_SYN, SYN_REPORT, SafetyState
from tests.core.evdev_fakes import FakeInputDevice

REPO = Path(__file__).resolve().parents[2]
X52 = REPO / "profiles" / "saitek-x52.json"
FIXTURE = REPO / "tests" / "fixtures" / "saitek-x52-hotas.evemu"
ABS_RX, ABS_RY = 0x03, 0x04
MS = 1_000_000


def _doc(**changes):
    doc = json.loads(X52.read_text())
    doc.update(changes)
    return doc


# ------------------------------------------------------------------------- the profile field
def test_angle_mode_and_its_ranges_load_and_round_trip():
    prof = parse_profile(
        _doc(gimbal_mode="angle", gimbal_pitch_deg=[-90, 20], gimbal_yaw_deg=[-45, 45]), "x.json"
    )
    assert prof.gimbal_mode == "angle"
    assert prof.gimbal_pitch_deg == (-90.0, 20.0) and prof.gimbal_yaw_deg == (-45.0, 45.0)
    again = parse_profile(profile_to_dict(prof), "y.json")
    assert (again.gimbal_mode, again.gimbal_pitch_deg, again.gimbal_yaw_deg) == (
        "angle", (-90.0, 20.0), (-45.0, 45.0)
    )
    # Today's profiles (no gimbal_mode) are rate mode, unchanged.
    shipped = load_profile(X52)
    assert shipped.gimbal_mode is None and shipped.gimbal_pitch_deg is None
    assert "gimbal_mode" not in profile_to_dict(shipped)


@pytest.mark.parametrize(
    ("changes", "problem"),
    [
        ({"gimbal_mode": "angles"}, 'x.json: gimbal_mode: "angles" is not one of rate, angle'),
        (
            {"gimbal_pitch_deg": [-90, 30]},
            'x.json: gimbal_pitch_deg: only with "gimbal_mode": "angle" (rates use '
            "gimbal_rate_dps)",
        ),
        (
            {"gimbal_mode": "angle", "gimbal_yaw_deg": [45]},
            "x.json: gimbal_yaw_deg: [45] is not [min, max] in degrees, like [-90, 30]",
        ),
        (
            {"gimbal_mode": "angle", "gimbal_pitch_deg": [30, -90]},
            "x.json: gimbal_pitch_deg: [30, -90]: needs -180 <= min < max <= 180",
        ),
        (
            {"gimbal_mode": "angle", "gimbal_yaw_deg": [-270, 90]},
            "x.json: gimbal_yaw_deg: [-270, 90]: needs -180 <= min < max <= 180",
        ),
    ],
)
def test_bad_gimbal_mode_fields_say_file_field_problem(changes, problem):
    with pytest.raises(ProfileError) as err:
        parse_profile(_doc(**changes), "x.json")
    assert problem in err.value.problems, err.value.problems


# ------------------------------------------------------------------------- on the wire
def test_roles_map_linearly_onto_the_ranges_and_a_missing_role_is_nan():
    pitch, yaw = A.pitchyaw_angles(-1.0, 0.5, (-90.0, 30.0), (-180.0, 180.0))
    assert math.degrees(pitch) == pytest.approx(-90.0)
    assert math.degrees(yaw) == pytest.approx(90.0)
    pitch, yaw = A.pitchyaw_angles(0.0, None, (-90.0, 30.0), (-180.0, 180.0))
    assert math.degrees(pitch) == pytest.approx(-30.0)  # the middle of the range
    assert math.isnan(yaw)  # nothing gives yaw: that axis is left alone
    pitch, _ = A.pitchyaw_angles(3.0, None, (-90.0, 30.0), (-180.0, 180.0))
    assert math.degrees(pitch) == pytest.approx(30.0)  # clamped


def test_angles_go_at_most_20_hz_while_changing_once_a_second_still_and_never_after_a_stop():
    g = A.GimbalAngles((-90.0, 30.0), (-180.0, 180.0), rate_hz=20.0)
    first = g.update({"gimbal_pitch": 1.0}, 0)
    assert math.degrees(first[0]) == pytest.approx(30.0) and math.isnan(first[1])
    assert g.update({"gimbal_pitch": 0.5}, 10 * MS) is None  # a change within 50 ms: later
    later = g.update({"gimbal_pitch": 0.5}, 50 * MS)  # the next tick sends it
    assert math.degrees(later[0]) == pytest.approx(0.0)
    assert g.update({"gimbal_pitch": 0.5}, 500 * MS) is None  # still: not before 1 s
    assert g.update({"gimbal_pitch": 0.5}, 1050 * MS) is not None
    assert g.update(None, 1100 * MS) is None  # stopped: nothing, the gimbal stays put
    assert g.update(None, 5000 * MS) is None


def test_angle_encoding_has_nan_rates():
    mav = mavlink2.MAVLink(None)
    sender = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    msg = mav.parse_buffer(A.encode_pitchyaw_angles(mav, 1, 1, -0.5, 0.25).pack(sender))[0]
    assert msg.get_type() == "GIMBAL_MANAGER_SET_PITCHYAW"
    assert (msg.pitch, msg.yaw) == pytest.approx((-0.5, 0.25))
    assert math.isnan(msg.pitch_rate) and math.isnan(msg.yaw_rate)


# ------------------------------------------------------------------------- the built-in vehicle
def wait_until(predicate, timeout: float, what) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.005)
    if not predicate():
        raise AssertionError(f"not within {timeout:g} s: {what() if callable(what) else what}")


def test_a_slider_in_angle_mode_points_the_built_in_gimbal_within_its_rate_limit(tmp_path):
    """The X52's rotary (ABS_RX) as gimbal_pitch in angle mode over −60..+20°: turned to its
    end, the vehicle's gimbal goes to +20° no faster than its 90 °/s; to the other end, −60°;
    disengaged, it stays there."""
    doc = profile_to_dict(load_profile(X52))
    doc["axes"]["ABS_RX"]["role"] = "gimbal_pitch"
    del doc["button_axes"]["gimbal_pitch"]  # the hat no longer gives it
    doc.update(gimbal_mode="angle", gimbal_pitch_deg=[-60, 20])
    path = tmp_path / "x52-angle.json"
    path.write_text(json.dumps(doc), encoding="utf-8")
    desc, events = evemu.parse_file(FIXTURE)
    first = {e.code: e.value for e in events[:8] if e.type == EV_ABS}
    axes = {
        code: (lo, hi, fuzz, flat, first.get(code, min(max(0, lo), hi)))
        for code, (lo, hi, fuzz, flat, _res) in desc.absinfo.items()
    }
    device = FakeInputDevice(name=desc.name, vendor=desc.vendor, product=desc.product,
                             axes=axes, keys=sorted(desc.bits[EV_KEY]))
    core = CockpitCore(CoreConfig(sources=[], profile_paths=[path]))
    core.start()
    core.add_source(EvdevSource(device))
    stop = threading.Event()
    thread = threading.Thread(target=core.run_input, args=(stop,))
    thread.start()
    try:
        gimbal = core.sim_vehicle.gimbal
        wait_until(lambda: core.link.vehicle().link_up, 5.0, "the built-in vehicle")
        device.send(*[(e.type, e.code, e.value) for e in events[:8] if e.type == EV_ABS],
                    (EV_SYN, SYN_REPORT, 0))
        wait_until(lambda: core.snapshot().frame is not None, 2.0, "a frame")
        core.engage()
        wait_until(lambda: core.safety.state is SafetyState.ENGAGED, 3.0,
                   lambda: core.safety.reason)
        # Angles go out with the frames the authority lets out: the rotary turned to its end
        # in a few reports (within the spike threshold): target +20°.
        for raw in (170, 212, 255):
            device.send((EV_ABS, ABS_RX, raw), (EV_SYN, SYN_REPORT, 0))
        wait_until(lambda: abs(gimbal.pitch_deg - 20.0) < 0.5, 5.0,
                   lambda: f"gimbal at +20° (now {gimbal.pitch_deg:.1f})")
        # To the other end, −60°: 80° at no more than 90 °/s takes at least 0.89 s.
        t0 = time.monotonic()
        start = gimbal.pitch_deg
        for raw in (212, 170, 128, 85, 42, 0):
            device.send((EV_ABS, ABS_RX, raw), (EV_SYN, SYN_REPORT, 0))
        samples: list[tuple[float, float]] = []

        def reached() -> bool:
            samples.append((time.monotonic() - t0, gimbal.pitch_deg))
            return abs(gimbal.pitch_deg + 60.0) < 0.5

        wait_until(reached, 5.0, lambda: f"gimbal at -60° (now {gimbal.pitch_deg:.1f})")
        elapsed = samples[-1][0]
        assert elapsed >= (start + 60.0) / MAX_RATE_DPS * 0.9, samples[:: max(1, len(samples) // 8)]
        assert all(p >= -60.5 for _, p in samples)  # no overshoot past the target
        commands = gimbal.commands
        core.disengage()
        wait_until(lambda: core.safety.state is SafetyState.DISENGAGED, 2.0, "disengaged")
        beats = core.sim_vehicle.counters.gcs_heartbeats
        wait_until(lambda: core.sim_vehicle.counters.gcs_heartbeats >= beats + 1, 3.0,
                   "a heartbeat later")
        assert gimbal.pitch_deg == pytest.approx(-60.0, abs=0.5)  # stays where it was sent
        assert gimbal.commands <= commands + 1  # nothing more (one in flight at most)
    finally:
        stop.set()
        core.wake()
        thread.join(timeout=3)
        core.stop()
