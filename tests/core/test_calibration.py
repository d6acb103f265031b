"""Calibration capture: ranges, rest noise → dead zone, step detection, the resulting profile."""

import random

import pytest
from processing_devices import (
    DEMO_STICK,
    EXTREME_3D,
    RZ,
    TFRP,
    THR,
    X,
    Y,
    Z,
    abs_,
    batch,
    shipped,
)

from app.core.processing.calibration import CalibrationCapture, CalibrationError, propose_dead_zone
from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import parse_profile, profile_to_dict

MS = 1_000_000


class Clock:
    def __init__(self):
        self.t = 1_000 * MS

    def step(self, ms=5):
        self.t += ms * MS
        return self.t


def sweep(cap, clock, code, frm, to, steps=40):
    for i in range(steps + 1):
        cap.feed(code, round(frm + (to - frm) * i / steps), clock.step())


def hold(cap, clock, code, value, ms=400):
    """A held control: evdev sends nothing, time passes (other axes may report)."""
    cap.feed(code, value, clock.step())
    clock.step(ms)


def test_propose_dead_zone_scales_with_noise_and_has_floor_and_cap():
    assert propose_dead_zone(0, 500) == 0.02  # silent axis: the floor
    assert propose_dead_zone(10, 500) == pytest.approx(0.06)  # 3 × 10 / 500
    assert propose_dead_zone(0, 500, fuzz=5) == pytest.approx(0.03)  # fuzz counts as noise
    assert propose_dead_zone(400, 500) == 0.5  # hopeless noise: capped at the format's max
    assert propose_dead_zone(4, 491) == 0.025  # 0.0244 rounded up to the next 0.005


def _calibrate_demo_stick(seed=3):
    rng = random.Random(seed)
    clock = Clock()
    cap = CalibrationCapture(DEMO_STICK)
    cap.begin_range()
    for code in (X, Y, RZ):
        sweep(cap, clock, code, 512, 2)
        sweep(cap, clock, code, 2, 1021)
        sweep(cap, clock, code, 1021, 512)
    cap.begin_rest()
    for _ in range(200):
        cap.feed(X, 530 + rng.randint(-2, 2), clock.step())
        cap.feed(Y, 498 + rng.randint(-1, 1), clock.step())
    cap.feed(X, 530, clock.step())
    cap.feed(Y, 498, clock.step())
    cap.feed(RZ, 512, clock.step())
    steps = {}
    # "Push the stick right": X goes up; Y wobbles a little on the way.
    cap.begin_step("roll", +1)
    sweep(cap, clock, X, 530, 1010, steps=20)
    cap.feed(Y, 520, clock.step())
    assert cap.detect(clock.t) is None  # moved, but not settled yet
    hold(cap, clock, X, 1012)
    steps["roll"] = cap.accept_step(clock.t)
    # "Push the stick forward": Y goes down (pulling back is higher raw), then released.
    cap.begin_step("pitch", +1)
    sweep(cap, clock, Y, 498, 15, steps=20)
    sweep(cap, clock, Y, 15, 498, steps=10)
    hold(cap, clock, Y, 498)
    steps["pitch"] = cap.accept_step(clock.t)
    # "Twist right".
    cap.begin_step("yaw", +1)
    sweep(cap, clock, RZ, 512, 990, steps=10)
    hold(cap, clock, RZ, 990)
    steps["yaw"] = cap.accept_step(clock.t)
    cap.finish()
    return cap, steps


def test_demo_stick_full_calibration():
    cap, steps = _calibrate_demo_stick()
    assert (steps["roll"].code, steps["roll"].inverted) == (X, False)
    assert (steps["pitch"].code, steps["pitch"].inverted) == (Y, True)
    assert (steps["yaw"].code, steps["yaw"].inverted) == (RZ, False)
    assert cap.ranges()[X] == (2, 1021)
    rest = cap.rest()
    assert rest[X].centre == pytest.approx(530, abs=1)
    assert rest[X].noise_pp == 4
    assert rest[Y].noise_pp == 2
    profile = cap.build_profile(base=shipped("demo-stick.json"))
    x = profile.axes[X]
    assert (x.role, x.invert) == ("roll", False)
    assert (x.calibration.min, x.calibration.max) == (2, 1021)
    assert x.calibration.centre == rest[X].centre
    # noise 4 (> fuzz 3) over the shorter half 1021 − 530 = 491: 3·4/491 = 0.0244 → 0.025
    assert x.dead_zone == pytest.approx(0.025)
    assert profile.axes[Y].invert and profile.axes[Y].role == "pitch"
    # The base profile's filters, curves and buttons survive.
    assert x.filter.type == "one_euro" and profile.buttons[0x127].action == "estop"
    assert cap.problems() == []
    # The result is a valid profile in the file format.
    assert parse_profile(profile_to_dict(profile)).axes == profile.axes


def test_noise_pinned_and_unsettled_axes_never_count():
    clock = Clock()
    cap = CalibrationCapture(TFRP)
    cap.begin_range()
    cap.begin_rest()
    cap.feed(X, 1023, clock.step())  # a toe brake stuck at full before the step starts
    cap.begin_step("yaw", +1)
    rng = random.Random(5)
    for _ in range(300):
        cap.feed(X, 1023, clock.step())  # pinned toe brake
        cap.feed(Y, 40 + rng.randint(-15, 15), clock.step())  # noisy axis
        cap.feed(Z, rng.randint(0, 1023), clock.step())  # moving all the time, never settles
    assert cap.detect(clock.t) is None
    with pytest.raises(CalibrationError, match="Thrustmaster T-Rudder: no axis moved far enough"):
        cap.accept_step(clock.t)


def test_pedals_alone_are_calibratable_and_fly():
    clock = Clock()
    cap = CalibrationCapture(TFRP)
    cap.begin_range()
    sweep(cap, clock, Z, 0, 1023)
    sweep(cap, clock, Z, 1023, 505)
    sweep(cap, clock, X, 0, 1023)
    sweep(cap, clock, X, 1023, 0)
    sweep(cap, clock, Y, 0, 1023)
    sweep(cap, clock, Y, 1023, 0)
    cap.begin_rest()
    clock.step(1000)
    # "Press the right pedal": the rudder axis goes down on these pedals → inverted.
    cap.begin_step("yaw", +1)
    sweep(cap, clock, Z, 505, 60)
    hold(cap, clock, Z, 60)
    assert cap.accept_step(clock.t).inverted
    sweep(cap, clock, Z, 60, 505)
    cap.begin_step("toe_brake_left", +1)
    sweep(cap, clock, Y, 0, 900)  # the left brake turns out to be ABS_Y
    hold(cap, clock, Y, 900)
    cap.accept_step(clock.t)
    sweep(cap, clock, Y, 900, 0)
    cap.begin_step("toe_brake_right", +1)
    sweep(cap, clock, X, 0, 1000)
    hold(cap, clock, X, 1000)
    cap.accept_step(clock.t)
    profile = cap.build_profile()
    assert profile.role_axes() == {"yaw": Z, "toe_brake_left": Y, "toe_brake_right": X}
    assert profile.axes[Z].calibration.centre == 505
    assert profile.axes[X].calibration.centre is None  # one-sided: no centre
    assert profile.match.usb == ("044f:b679",)
    assert profile.name == "Thrustmaster T-Rudder"
    pipeline = Pipeline()
    pipeline.attach("tfrp", TFRP, profile)
    pipeline.process(batch("tfrp", 1 * MS, abs_(Z, 505)))
    f = pipeline.process(batch("tfrp", 2 * MS, abs_(Z, 0)))
    assert f.normalised["yaw"] == 1.0  # right pedal = positive yaw after the detected inversion


def test_throttle_up_that_lowers_raw_is_inverted():
    clock = Clock()
    cap = CalibrationCapture(EXTREME_3D)
    cap.begin_range()
    sweep(cap, clock, THR, 255, 0)
    sweep(cap, clock, THR, 0, 255)
    cap.begin_step("throttle", +1)
    sweep(cap, clock, THR, 255, 0)
    hold(cap, clock, THR, 0)
    found = cap.accept_step(clock.t)
    assert (found.code, found.inverted) == (THR, True)
    profile = cap.build_profile(base=shipped("logitech-extreme-3d-pro.json"))
    assert profile.axes[THR].invert
    # Axes the wizard did not touch keep the base profile's settings.
    assert profile.axes[X].role == "roll" and profile.axes[X].calibration.max == 1023


def test_reassigning_a_role_frees_the_old_axis():
    clock = Clock()
    cap = CalibrationCapture(EXTREME_3D)
    cap.begin_range()
    cap.begin_step("yaw", +1)  # this pilot wants yaw on the X axis
    sweep(cap, clock, X, 512, 1000)
    hold(cap, clock, X, 1000)
    cap.accept_step(clock.t)
    profile = cap.build_profile(base=shipped("logitech-extreme-3d-pro.json"))
    assert profile.axes[X].role == "yaw"
    assert profile.axes[RZ].role == "unused"
    assert profile.axes[X].calibration.min == 0  # range not captured: base calibration kept


def test_problems_name_device_and_axis():
    clock = Clock()
    cap = CalibrationCapture(DEMO_STICK)
    cap.begin_range()
    sweep(cap, clock, X, 530, 1000)
    sweep(cap, clock, X, 1000, 0)
    cap.begin_rest()
    cap.feed(X, 980, clock.step())  # the pilot is still holding the stick right
    cap.begin_step("roll", +1)
    sweep(cap, clock, X, 100, 1000)
    hold(cap, clock, X, 1000)
    cap.accept_step(clock.t)
    problems = cap.problems()
    assert any(
        p.startswith("Motion Cockpit Demo Stick: ABS_X (roll): rest value") for p in problems
    )


def test_bad_step_arguments():
    cap = CalibrationCapture(DEMO_STICK)
    with pytest.raises(CalibrationError, match="not a role"):
        cap.begin_step("wobble", 1)
    with pytest.raises(CalibrationError, match="direction"):
        cap.begin_step("roll", 0)


def test_feed_batch_reads_abs_events_and_resync():
    cap = CalibrationCapture(DEMO_STICK)
    cap.begin_range()
    cap.feed_batch(batch("stick", 1 * MS, abs_(X, 10), (1, 0x120, 1)))
    b = batch("stick", 2 * MS)
    b.resync = {X: 1000, Y: 5}
    cap.feed_batch(b)
    assert cap.ranges()[X] == (10, 1000)
    assert cap.ranges()[Y] == (5, 498)
