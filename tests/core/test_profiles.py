"""Profiles: shipped files, validation messages, atomic save, user overrides, generic profiles."""

import json
import os
from pathlib import Path

import pytest

from app.core.processing import profiles as P
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind

SHIPPED = Path(__file__).resolve().parents[2] / "profiles"

# Facts from shared/devices/devices.json (copied here so the tests stand alone).
X, Y, Z, RX, RY, RZ, THR, RUD = range(8)
HAT0X, HAT0Y, MISC = 0x10, 0x11, 0x28
BUTTONS_12 = tuple(range(0x120, 0x12C))


def _axes(spec):
    return {code: AxisInfo(code, P.axis_name(code), lo, hi) for code, (lo, hi) in spec.items()}


EXTREME_3D = DeviceInfo(
    "/dev/input/event5",
    DeviceIdentity("Logitech Logitech Extreme 3D", 0x046D, 0xC215, 3, 0x0110),
    _axes(
        {X: (0, 1023), Y: (0, 1023), RZ: (0, 255), THR: (0, 255), HAT0X: (-1, 1), HAT0Y: (-1, 1)}
    ),
    BUTTONS_12,
)
TFRP = DeviceInfo(
    "/dev/input/event7",
    DeviceIdentity("Thrustmaster T-Rudder", 0x044F, 0xB679, 3, 0x110),
    _axes({X: (0, 1023), Y: (0, 1023), Z: (0, 1023)}),
    (),
)
# X52 Pro: capability bitmap observed, absinfo not: give the axes a plausible kernel range.
X52_PRO_AXES = (X, Y, Z, RX, RY, RZ, THR, HAT0X, HAT0Y, MISC, 0x29)
X52_PRO = DeviceInfo(
    "/dev/input/event9",
    DeviceIdentity("Saitek Saitek X52 Pro Flight Control System", 0x06A3, 0x0762, 3, 0x0111),
    _axes({c: (-1, 1) if c in (HAT0X, HAT0Y) else (0, 255) for c in X52_PRO_AXES}),
    tuple(range(0x120, 0x130)) + tuple(range(0x2C0, 0x2C0 + 23)),
)

REAL_USB_IDS = {
    "044f:b679",
    "044f:b678",
    "046d:c215",
    "06a3:0762",
    "06a3:075c",
    "06a3:0255",
    "044f:b108",
    "044f:b67b",
    "044f:b10a",
    "044f:b687",
    "06a3:0763",
    "068e:00f2",
    "06a3:0160",
    "06a3:0460",  # "seems to be the same" as the ST290 per the SDL source in devices.json
}
# Devices whose ranges devices.json gives (observed or derived): code → (min, max).
KNOWN_RANGES = {
    "044f:b679": {X: (0, 1023), Y: (0, 1023), Z: (0, 1023)},
    "046d:c215": {X: (0, 1023), Y: (0, 1023), RZ: (0, 255), THR: (0, 255)},
    "06a3:075c": {X: (0, 2047), Y: (0, 2047), RZ: (0, 1023), Z: (0, 255)},
    "044f:b10a": {X: (0, 16383), Y: (0, 16383)},
}


def _write(path: Path, data) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(data if isinstance(data, str) else json.dumps(data), encoding="utf-8")
    return path


def _minimal(**extra):
    doc = {
        "format": "motion-cockpit-profile",
        "version": 1,
        "name": "Test Stick",
        "match": {"usb": ["1234:5678"]},
        "axes": {"ABS_X": {"role": "roll"}},
    }
    doc.update(extra)
    return doc


def test_every_shipped_profile_loads_and_demo_plus_six_real_devices_exist():
    loaded = [P.load_profile(p) for p in sorted(SHIPPED.glob("*.json"))]
    usb = {u for prof in loaded for u in prof.match.usb}
    assert {"1209:0001", "1209:0002", "1209:0003"} <= usb
    real = [prof for prof in loaded if not prof.match.usb[0].startswith("1209:")]
    assert len(real) >= 6
    for prof in real:
        assert set(prof.match.usb) <= REAL_USB_IDS, prof.name


def test_shipped_calibrations_use_only_published_ranges():
    for path in SHIPPED.glob("*.json"):
        prof = P.load_profile(path)
        if prof.match.usb[0].startswith("1209:"):
            continue
        known = next((KNOWN_RANGES[u] for u in prof.match.usb if u in KNOWN_RANGES), {})
        for code, cfg in prof.axes.items():
            if cfg.calibration is not None:
                assert (cfg.calibration.min, cfg.calibration.max) == known.get(code), (
                    f"{path.name}: {P.axis_name(code)} has an invented range"
                )


def test_extreme_3d_pro_profile_inverts_pitch_and_throttle():
    prof = P.load_profile(SHIPPED / "logitech-extreme-3d-pro.json")
    assert prof.axes[THR].role == "throttle" and prof.axes[THR].invert
    assert prof.axes[Y].role == "pitch" and prof.axes[Y].invert
    assert prof.axes[RZ].role == "yaw" and not prof.axes[RZ].invert
    # Both name variants and the usb id match.
    other_unit = DeviceIdentity("Logitech Logitech Extreme 3D Pro", 0x1111, 0x2222)
    assert prof.match.score(other_unit) == 1
    assert prof.match.score(EXTREME_3D.identity) == 2


def test_tfrp_profiles_cover_both_pids_and_say_the_mapping_is_unconfirmed():
    store = P.ProfileStore(SHIPPED, Path("/nonexistent"))
    flight = store.match(TFRP)
    drive_info = DeviceInfo("x", DeviceIdentity("Thrustmaster T-Pedals", 0x044F, 0xB678), TFRP.axes)
    drive = store.match(drive_info)
    for prof in (flight, drive):
        assert prof.axes[Z].role == "yaw"
        assert prof.axes[X].role == "toe_brake_left"
        assert prof.axes[Y].role == "toe_brake_right"
        assert "wizard" in prof.notes and "do not say" in prof.notes
    assert all(cfg.calibration is None for cfg in drive.axes.values())


def test_demo_stick_profile_has_off_centre_calibration_and_actions():
    prof = P.load_profile(SHIPPED / "demo-stick.json")
    assert prof.axes[X].calibration == P.Calibration(0, 1023, 530.0)
    assert prof.axes[Y].calibration == P.Calibration(0, 1023, 498.0)
    assert prof.axes[Y].invert
    assert prof.buttons[0x127].action == "estop"
    assert prof.buttons[0x126].action == "engage"


def test_validation_names_file_and_field_and_collects_all_problems(tmp_path):
    bad = _minimal(
        version=3,
        axes={
            "ABS_X": {"role": "roll", "dead_zone": 1.7},
            "ABS_Y": {"role": "wobble"},
            "ABS_Z": {"role": "roll"},
            "ABS_RZ": {
                "role": "yaw",
                "curve": {"type": "points", "points": [[0, 0], [0.5, 0.7], [0.6, 0.4], [1, 1]]},
            },
            "ABS_THROTTLE": {"role": "throttle", "filter": {"type": "one_euro", "beta": -1}},
            "ABS_NOPE": {"role": "unused"},
            "ABS_RX": {"role": "unused", "deadzone": 0.1},
        },
        buttons={"BTN_BASE2": {"action": "explode"}, "BTN_BASE": {"action": "mode"}},
    )
    path = _write(tmp_path / "x.json", bad)
    with pytest.raises(P.ProfileError) as err:
        P.load_profile(path)
    problems = err.value.problems
    assert f"{path}: axes.ABS_X.dead_zone: 1.7 is out of range 0..0.5" in problems
    expected_fields = [
        "version",
        "axes.ABS_Y.role",
        "axes.ABS_Z.role",
        "axes.ABS_RZ.curve.points[2]",
        "axes.ABS_THROTTLE.filter.beta",
        "axes.ABS_NOPE",
        "axes.ABS_RX.deadzone",
        "buttons.BTN_BASE2.action",
        "buttons.BTN_BASE.mode",
    ]
    for fieldname in expected_fields:
        assert any(p.startswith(f"{path}: {fieldname}: ") for p in problems), fieldname
    assert all(p.startswith(f"{path}: ") for p in problems)


def test_invalid_json_reports_line_and_column(tmp_path):
    path = _write(tmp_path / "broken.json", '{\n  "format": "motion-cockpit-profile",\n  oops\n}')
    with pytest.raises(P.ProfileError) as err:
        P.load_profile(path)
    assert err.value.problems[0].startswith(f"{path}: line 3 column 3: invalid JSON")


def test_curve_and_calibration_rules():
    ok = P.parse_profile(
        _minimal(
            axes={
                "ABS_X": {
                    "role": "roll",
                    "calibration": {"min": 10, "centre": 530, "max": 1000},
                    "curve": {"type": "points", "points": [[0, 0], [0.5, 0.3], [1, 1]]},
                },
                "ABS_THROTTLE": {"role": "throttle", "calibration": {"min": 0, "max": 255}},
            }
        )
    )
    assert ok.axes[X].curve.points[1] == (0.5, 0.3)
    assert ok.axes[THR].dead_zone == P.DEFAULT_DEAD_ZONE_ONE_SIDED
    with pytest.raises(P.ProfileError) as err:
        P.parse_profile(
            _minimal(
                axes={
                    "ABS_X": {"role": "roll", "calibration": {"min": 10, "centre": 5, "max": 9}},
                    "ABS_Y": {
                        "role": "pitch",
                        "curve": {"type": "points", "points": [[-1, -1], [1, 1]]},
                    },
                    "ABS_Z": {
                        "role": "throttle",
                        "curve": {"type": "points", "points": [[0, 0.1], [1, 1]]},
                    },
                }
            ),
            "mem.json",
        )
    text = "\n".join(err.value.problems)
    assert "mem.json: axes.ABS_X.calibration: min 10 must be below max 9" in text
    assert (
        "mem.json: axes.ABS_Y.curve.points: a centred axis curve must pass through [0, 0]" in text
    )
    assert "mem.json: axes.ABS_Z.curve.points[0]: the first point must be [0, 0]" in text


def test_round_trip_through_dict():
    original = P.load_profile(SHIPPED / "demo-stick.json")
    again = P.parse_profile(P.profile_to_dict(original))
    assert again == original


def test_save_is_atomic_and_leaves_no_temp_files(tmp_path, monkeypatch):
    prof = P.load_profile(SHIPPED / "demo-pedals.json")
    target = tmp_path / "user" / "pedals.json"
    P.save_profile(prof, target)
    assert P.load_profile(target) == prof
    before = target.read_bytes()

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", failing_replace)
    changed = P.Profile(name="Changed", match=prof.match, axes=prof.axes)
    with pytest.raises(P.ProfileError, match="No space left"):
        P.save_profile(changed, target)
    assert target.read_bytes() == before  # the old file is intact
    assert sorted(p.name for p in target.parent.iterdir()) == ["pedals.json"]


def test_bad_user_profile_is_reported_and_never_overwritten(tmp_path):
    user_dir = tmp_path / "user"
    broken = _write(
        user_dir / "demo-stick.json", '{"format": "motion-cockpit-profile", "version": 1'
    )
    content = broken.read_bytes()
    store = P.ProfileStore(SHIPPED, user_dir)
    assert any(p.startswith(f"{broken}: ") for p in store.problems)
    # The shipped demo stick profile is still used for the device.
    stick = DeviceInfo("demo:stick", DeviceIdentity("Motion Cockpit Demo Stick", 0x1209, 1, 6, 1))
    assert store.match(stick).source == SHIPPED / "demo-stick.json"
    with pytest.raises(P.ProfileError, match="left untouched"):
        store.save_user(P.load_profile(SHIPPED / "demo-stick.json"), "demo-stick.json")
    assert broken.read_bytes() == content
    # Saving under another name works.
    saved = store.save_user(P.load_profile(SHIPPED / "demo-stick.json"), "demo-stick-2.json")
    assert saved.parent == user_dir and P.load_profile(saved).name == "Motion Cockpit Demo Stick"


def test_user_profile_overrides_shipped_one(tmp_path):
    user_dir = tmp_path / "user"
    mine = P.load_profile(SHIPPED / "logitech-extreme-3d-pro.json")
    mine = P.Profile(name="My Extreme 3D", match=mine.match, axes=mine.axes, buttons=mine.buttons)
    P.save_profile(mine, user_dir / "logitech-extreme-3d-pro.json")
    store = P.ProfileStore(SHIPPED, user_dir)
    assert store.match(EXTREME_3D).name == "My Extreme 3D"
    shipped = next(
        e for e in store.entries() if e.path.parent == SHIPPED and "extreme" in e.path.name
    )
    assert shipped.overridden_by == user_dir / "logitech-extreme-3d-pro.json"


def test_usb_match_beats_name_match_and_user_wins_ties(tmp_path):
    user_dir = tmp_path / "user"
    by_name = _minimal(name="By name", match={"name": ["Logitech*"]})
    _write(user_dir / "by-name.json", by_name)
    store = P.ProfileStore(SHIPPED, user_dir)
    assert store.match(EXTREME_3D).name == "Logitech Extreme 3D Pro"  # shipped usb match wins
    by_usb = _minimal(name="By usb", match={"usb": ["046d:c215"]})
    _write(user_dir / "by-usb.json", by_usb)
    store.reload()
    assert store.match(EXTREME_3D).name == "By usb"


def test_generic_profile_extreme_3d_pro():
    prof = P.generic_profile(EXTREME_3D)
    roles = {P.axis_name(c): (a.role, a.invert) for c, a in prof.axes.items()}
    assert roles["ABS_X"] == ("roll", False)
    assert roles["ABS_Y"] == ("pitch", True)  # pulling back is positive raw
    assert roles["ABS_RZ"] == ("yaw", False)
    assert roles["ABS_THROTTLE"][0] == "throttle"
    assert roles["ABS_HAT0X"][0] == roles["ABS_HAT0Y"][0] == "unused"
    assert all(a.calibration is None for a in prof.axes.values())
    assert prof.match.score(EXTREME_3D.identity) == 2


def test_generic_profile_tfrp_is_pedals():
    prof = P.generic_profile(TFRP)  # kind OTHER, no buttons: classified from its axes
    assert prof.kind == "pedals"
    assert prof.role_axes() == {"yaw": Z, "toe_brake_left": X, "toe_brake_right": Y}


def test_generic_profile_x52_pro():
    prof = P.generic_profile(X52_PRO)
    assert prof.role_axes() == {"roll": X, "pitch": Y, "yaw": RZ, "throttle": THR}
    assert prof.axes[Z].role == "unused" and prof.axes[MISC].role == "unused"


def test_generic_profile_rudder_pedals_and_throttle_quadrant():
    pedals = DeviceInfo(
        "p",
        DeviceIdentity("Some Pedals", 1, 2),
        _axes({X: (0, 255), Y: (0, 255), RUD: (0, 255)}),
        kind=DeviceKind.PEDALS,
    )
    assert P.generic_profile(pedals).role_axes() == {
        "yaw": RUD,
        "toe_brake_left": X,
        "toe_brake_right": Y,
    }
    quadrant = DeviceInfo(
        "q", DeviceIdentity("Quadrant", 1, 3), _axes({Z: (0, 255), RX: (0, 255)}), (0x120,)
    )
    assert P.generic_profile(quadrant).role_axes() == {"throttle": Z}


def test_generic_profile_round_trips_through_the_format():
    prof = P.generic_profile(X52_PRO)
    assert P.parse_profile(P.profile_to_dict(prof)).axes == prof.axes


def test_check_against_device_names_device_and_axis():
    prof = P.parse_profile(
        _minimal(
            axes={
                "ABS_X": {"role": "roll", "calibration": {"min": 0, "max": 4095}},
                "ABS_RUDDER": {"role": "yaw"},
            }
        )
    )
    problems = P.check_against_device(prof, EXTREME_3D)
    assert any(
        "axes.ABS_X.calibration: 0..4095 is outside the device's range 0..1023" in p
        for p in problems
    )
    assert any("axes.ABS_RUDDER: the device has no such axis" in p for p in problems)
    assert all(p.startswith("Logitech Logitech Extreme 3D (046d:c215") for p in problems)


def test_code_names_agree_with_kernel_header():
    from evdev import ecodes

    for code, name in P.ABS_NAMES.items():
        assert getattr(ecodes, name) == code
    for code, name in P.BUTTON_NAMES.items():
        assert getattr(ecodes, name) == code
    assert P.axis_code("0x29") == 0x29 and P.axis_name(0x29) == "0x29"
    assert P.button_code("0x12c") == 0x12C and P.button_name(0x12C) == "0x12c"
