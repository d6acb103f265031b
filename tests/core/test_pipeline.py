"""Pipeline: batches from several devices in, ControlFrames out; chain order, counters, tuning."""

import time
from dataclasses import replace

import pytest
from processing_devices import (
    BTN_BASE,
    BTN_BASE2,
    BTN_TRIGGER,
    DEMO_PEDALS,
    DEMO_STICK,
    DEMO_THROTTLE,
    EXTREME_3D,
    RUD,
    RZ,
    TFRP,
    THR,
    X,
    Y,
    Z,
    abs_,
    batch,
    key,
    shipped,
)

from app.core.processing.pipeline import Pipeline
from app.core.processing.profiles import CurveConfig, FilterConfig, Profile
from app.core.types import InputBatch

MS = 1_000_000


def with_axes(profile: Profile, **axis_changes) -> Profile:
    """The profile with the same change on every axis (the rest of the chain kept)."""
    axes = {code: replace(cfg, **axis_changes) for code, cfg in profile.axes.items()}
    return replace(profile, axes=axes)


def plain(profile: Profile, **axis_changes) -> Profile:
    """The profile without filter, curve or spike rejection, so values can be worked by hand."""
    changes = {"filter": FilterConfig(), "curve": CurveConfig(), "spike_threshold": None}
    changes.update(axis_changes)
    axes = {code: replace(cfg, **changes) for code, cfg in profile.axes.items()}
    return replace(profile, axes=axes)


class FakeClock:
    def __init__(self):
        self.now = 1_000 * MS

    def __call__(self):
        self.now += 1000
        return self.now


@pytest.fixture
def cockpit():
    """Stick + throttle + pedals, the demo set, processed by hand-checkable profiles."""
    p = Pipeline(clock=FakeClock())
    p.attach("stick", DEMO_STICK, plain(shipped("demo-stick.json")))
    p.attach("throttle", DEMO_THROTTLE, plain(shipped("demo-throttle.json")))
    p.attach("pedals", DEMO_PEDALS, plain(shipped("demo-pedals.json")))
    return p


def test_three_devices_fly_one_frame(cockpit):
    f = cockpit.process(batch("stick", 10 * MS, abs_(X, 1023), abs_(Y, 0), abs_(RZ, 0)))
    assert f.roll == 1.0
    assert f.pitch == 1.0  # stick forward = raw 0 = positive pitch (inverted axis)
    assert f.yaw == 0.0  # the twist is not used while pedals are attached
    f = cockpit.process(batch("throttle", 11 * MS, abs_(THR, 255)))
    assert f.throttle == 1.0 and f.roll == 1.0  # the other devices keep their values
    f = cockpit.process(batch("pedals", 12 * MS, abs_(RUD, 1023)))
    assert f.yaw == 1.0
    assert f.raw == {
        "roll": 1023,
        "pitch": 0,
        "yaw": 1023,
        "throttle": 255,
        "toe_brake_left": 0,
        "toe_brake_right": 0,
    }
    assert cockpit.role_sources() == {
        "roll": ("stick", X),
        "pitch": ("stick", Y),
        "yaw": ("pedals", RUD),
        "throttle": ("throttle", THR),
        "toe_brake_left": ("pedals", X),
        "toe_brake_right": ("pedals", Y),
    }


def test_off_centre_rest_reads_zero_and_halves_scale_separately(cockpit):
    f = cockpit.process(batch("stick", 5 * MS, abs_(X, 530), abs_(Y, 498)))
    assert f.roll == 0.0 and f.pitch == 0.0
    # Half way from the 530 centre to the left stop, through the 0.05 dead zone rescale.
    f = cockpit.process(batch("stick", 6 * MS, abs_(X, 265)))
    assert f.normalised["roll"] == pytest.approx(-(0.5 - 0.05) / 0.95)


def test_detaching_pedals_gives_yaw_back_to_the_twist(cockpit):
    cockpit.process(batch("stick", 5 * MS, abs_(RZ, 1023)))
    cockpit.detach("pedals")
    f = cockpit.process(batch("stick", 6 * MS, abs_(RZ, 1023)))
    assert f.yaw == 1.0
    assert cockpit.role_sources()["yaw"] == ("stick", RZ)


def test_yaw_from_toe_brake_difference():
    p = Pipeline()
    p.attach("stick", DEMO_STICK, plain(shipped("demo-stick.json")))
    pedals = plain(shipped("thrustmaster-tfrp-flight.json"))
    brakes_only = replace(pedals, axes={c: a for c, a in pedals.axes.items() if c != Z})
    p.attach("tfrp", TFRP, brakes_only)
    f = p.process(batch("tfrp", 1 * MS, abs_(X, 0), abs_(Y, 1023)))
    assert f.yaw == 1.0 and f.toe_brake_right == 1.0 and f.toe_brake_left == 0.0
    f = p.process(batch("tfrp", 2 * MS, abs_(X, 1023), abs_(Y, 0)))
    assert f.yaw == -1.0
    f = p.process(batch("tfrp", 3 * MS, abs_(X, 1023), abs_(Y, 1023)))
    assert f.yaw == 0.0
    # The neutral check gets the brakes' dead zone for the derived yaw.
    assert p.dead_zones()["yaw"] == brakes_only.axes[X].dead_zone
    assert "yaw" not in p.role_sources()


def test_profile_can_switch_pedals_to_toe_brake_yaw(cockpit):
    pedals = replace(plain(shipped("demo-pedals.json")), yaw_source="toe_brakes")
    cockpit.attach("pedals", DEMO_PEDALS, pedals)
    f = cockpit.process(batch("pedals", 1 * MS, abs_(RUD, 1023), abs_(Y, 1023)))
    assert f.yaw == 1.0  # from the right brake, not the rudder
    f = cockpit.process(batch("pedals", 2 * MS, abs_(Y, 0)))
    assert f.yaw == 0.0


def test_frame_stamps_and_sequence(cockpit):
    f1 = cockpit.process(batch("stick", 7 * MS, abs_(X, 600)))
    f2 = cockpit.process(batch("throttle", 9 * MS, abs_(THR, 10)))
    assert f1.t_event_ns == 7 * MS and f2.t_event_ns == 9 * MS
    assert f2.seq == f1.seq + 1
    assert f2.t_frame_ns > f1.t_frame_ns
    assert cockpit.process(batch("nobody", 10 * MS, abs_(X, 1))) is None


def test_buttons_mask_comes_from_the_stick_and_actions_are_edges(cockpit):
    f = cockpit.process(batch("stick", 1 * MS, key(BTN_BASE2, 1)))
    assert f.buttons == 1 << 7  # BTN_BASE2 is the stick's 8th button
    assert f.actions == ("estop",)
    f = cockpit.process(batch("stick", 2 * MS, key(BTN_BASE2, 2), key(BTN_BASE, 1)))
    assert f.actions == ("engage",)  # autorepeat of a held button is no new press
    assert f.buttons == (1 << 7) | (1 << 6)
    f = cockpit.process(batch("throttle", 3 * MS, key(BTN_TRIGGER, 1)))
    assert f.actions == ("arm",)  # the throttle's buttons trigger actions ...
    assert f.buttons == (1 << 7) | (1 << 6)  # ... but are not in the mask
    f = cockpit.process(batch("stick", 4 * MS, key(BTN_BASE2, 0), key(BTN_BASE, 0)))
    assert f.buttons == 0 and f.actions == ()


def test_resync_replaces_the_events(cockpit):
    b = InputBatch(
        "stick",
        batch("stick", 1 * MS, abs_(X, 0)).events,
        5 * MS,
        resync={X: 1023, Y: 498, RZ: 512},
        resync_keys={BTN_BASE2: 1},
    )
    f = cockpit.process(b)
    assert f.roll == 1.0  # from the resync state, not the stale event
    assert f.actions == ("estop",)  # a press lost in the dropped events still counts
    assert f.buttons == 1 << 7


def test_extreme_3d_pro_throttle_forward_is_full_and_rest_dead_zone_is_at_idle():
    p = Pipeline()
    p.attach("e3d", EXTREME_3D, plain(shipped("logitech-extreme-3d-pro.json")))
    assert p.process(batch("e3d", 1 * MS, abs_(THR, 0))).throttle == 1.0
    assert p.process(batch("e3d", 2 * MS, abs_(THR, 255))).throttle == 0.0
    # 2 % dead zone at the idle end (raw 255 after inversion), not at full power.
    assert p.process(batch("e3d", 3 * MS, abs_(THR, 252))).throttle == 0.0
    assert p.process(batch("e3d", 4 * MS, abs_(THR, 3))).throttle > 0.98


def test_counters_out_of_range_spikes_and_nan():
    p = Pipeline()
    p.attach("stick", DEMO_STICK, with_axes(shipped("demo-stick.json"), spike_threshold=0.5))
    p.process(batch("stick", 1 * MS, abs_(X, 2000)))  # beyond absinfo 0..1023: clamped
    p.process(batch("stick", 2 * MS, abs_(X, 1023)))
    p.process(batch("stick", 3 * MS, abs_(X, 0)))  # jump > threshold: held ...
    f = p.process(batch("stick", 4 * MS, abs_(X, 1020)))  # ... and not confirmed
    assert f.roll > 0.5
    c = p.counters
    assert c.by_axis["stick"][X].out_of_range == 1
    assert c.by_axis["stick"][X].spikes_dropped == 1
    chain = p._devices["stick"].chains[Y]
    chain._curve = lambda x: float("nan")  # a stage going wrong
    before = p.process(batch("stick", 5 * MS)).pitch
    f = p.process(batch("stick", 6 * MS, abs_(Y, 100)))
    assert f.pitch == before  # NaN is never passed on
    assert p.counters.by_axis["stick"][Y].nan_dropped == 1
    p.detach("stick")
    assert p.counters.total.out_of_range == 1 and p.counters.total.spikes_dropped == 1
    assert p.counters.total.nan_dropped == 1


def test_spike_hold_released_by_tick_when_no_sample_follows():
    p = Pipeline()
    p.attach("stick", DEMO_STICK, plain(shipped("demo-stick.json"), spike_threshold=0.3))
    p.process(batch("stick", 1 * MS, abs_(X, 530)))
    f = p.process(batch("stick", 2 * MS, abs_(X, 1023)))
    assert f.roll == 0.0  # a genuine step costs one sample ...
    assert p.tick(10 * MS) is None  # (still inside the confirm window)
    f = p.tick(40 * MS)
    assert f is not None and f.roll == 1.0  # ... and is taken even if the stick then holds still


def test_axis_snapshot_and_dead_zones(cockpit):
    cockpit.process(batch("stick", 1 * MS, abs_(X, 1023)))
    snap = cockpit.axis_snapshot()
    assert set(snap) == {"stick", "throttle", "pedals"}
    x = snap["stick"][X]
    assert (x.role, x.raw, x.normalised, x.final) == ("roll", 1023, 1.0, 1.0)
    assert snap["stick"][RZ].role == "yaw"
    assert cockpit.dead_zones() == {
        "roll": 0.05,
        "pitch": 0.05,
        "yaw": 0.05,
        "throttle": 0.02,
        "toe_brake_left": 0.02,
        "toe_brake_right": 0.02,
    }


def test_filter_and_curve_apply_after_normalised():
    p = Pipeline()
    # one_euro filter + expo 0.3 on roll; spike threshold above this test's 0.48-of-range step
    profile = with_axes(shipped("demo-stick.json"), spike_threshold=0.5)
    p.attach("stick", DEMO_STICK, profile)
    p.process(batch("stick", 0, abs_(X, 530)))  # the filter's first sample passes through
    f = p.process(batch("stick", 1 * MS, abs_(X, 1023)))
    assert f.normalised["roll"] == 1.0
    assert 0.0 < f.roll < 0.5  # the filter has just started to follow the jump
    for k in range(2, 400):
        f = p.process(batch("stick", k * MS, abs_(X, 1023)))
    assert f.roll == pytest.approx(1.0, abs=1e-3)
    x_half = 530 + round(0.5 * 493)
    for k in range(400, 900):
        f = p.process(batch("stick", k * MS, abs_(X, x_half)))
    n = f.normalised["roll"]
    assert f.roll == pytest.approx(0.3 * n**3 + 0.7 * n, abs=1e-3)  # expo after the filter


def test_update_axis_config_takes_effect_at_once(cockpit):
    cockpit.process(batch("stick", 1 * MS, abs_(X, 800)))
    cfg = cockpit.profile("stick").axes[X]
    cockpit.update_axis_config("stick", X, replace(cfg, invert=True, dead_zone=0.0))
    assert cockpit.profile("stick").axes[X].invert
    f = cockpit.process(batch("stick", 2 * MS, abs_(X, 800)))
    assert f.roll == pytest.approx(-(800 - 530) / 493)
    # Changing a role rebinds the mixer: the twist takes over roll.
    cockpit.update_axis_config("stick", X, replace(cfg, role="unused"))
    cockpit.update_axis_config("stick", RZ, replace(cfg, role="roll", calibration=None))
    assert cockpit.role_sources()["roll"] == ("stick", RZ)
    assert cockpit.profile("nobody") is None


def test_attach_reports_profile_mismatches_and_uses_what_fits():
    p = Pipeline()
    problems = p.attach("e3d", EXTREME_3D, plain(shipped("demo-pedals.json")))
    assert len(problems) == 1
    assert "Logitech Logitech Extreme 3D Pro" in problems[0]
    assert "axes.ABS_RUDDER: the device has no such axis" in problems[0]
    f = p.process(batch("e3d", 1 * MS, abs_(X, 1023)))
    assert f.toe_brake_left == 1.0


def test_per_batch_cost_is_small(cockpit):
    batches = [
        batch("stick", k * MS, abs_(X, 300 + k % 400), abs_(Y, 700 - k % 400)) for k in range(5000)
    ]
    p = Pipeline()
    p.attach("stick", DEMO_STICK, shipped("demo-stick.json"))  # full chain: spike, 1€, expo
    start = time.perf_counter()
    for b in batches:
        p.process(b)
    per_batch = (time.perf_counter() - start) / len(batches)
    assert per_batch < 500e-6  # generous sanity bound; the benchmark measures the real figure


def test_filtered_output_converges_on_a_held_stick_through_the_idle_tick():
    # evdev sends nothing while a stick is still: without the tick the 1€ output would stop
    # short of where the stick is (it only moves on new samples).
    p = Pipeline()
    p.attach("stick", DEMO_STICK, with_axes(shipped("demo-stick.json"), spike_threshold=None))
    p.process(batch("stick", 0, abs_(X, 530)))
    held = p.process(batch("stick", 1 * MS, abs_(X, 900)))  # then the stick holds still
    assert held.from_input
    target = held.normalised["roll"]
    assert p.tick(5 * MS) is None  # a sample 4 ms ago: samples still drive the filter
    last = held.roll
    frames = []
    for k in range(10, 2000, 5):
        f = p.tick(k * MS)
        if f is not None:
            frames.append(f)
            assert f.roll >= last  # converging, never overshooting back
            last = f.roll
    assert frames and not any(f.from_input for f in frames)
    expected = 0.3 * target**3 + 0.7 * target  # the profile's expo 0.3 of the held input
    assert frames[-1].roll == pytest.approx(expected, abs=1e-9)
    assert p.tick(3000 * MS) is None  # settled: the idle tick goes quiet


def test_unfiltered_axes_make_no_idle_frames():
    p = Pipeline()
    p.attach("stick", DEMO_STICK, plain(shipped("demo-stick.json")))
    p.process(batch("stick", 0, abs_(X, 900)))
    assert all(p.tick(k * MS) is None for k in range(10, 200, 5))
