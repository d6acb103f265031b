"""`static_response` / `calibrated_input` (the tuning plot's maths) against a real Pipeline.

An axis held at one raw value: the frame a Pipeline makes must equal
`static_response(cfg, calibrated_input(axis, cfg, raw))`, for centred and one-sided roles, with
and without inversion, dead zones, calibration and every curve type. The inverted one-sided
throttle is the case the old widget-side re-implementation got wrong (it inverted last).
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core.processing import shaping
from app.core.processing.pipeline import Pipeline, calibrated_input, static_response
from app.core.processing.profiles import AxisConfig, Calibration, CurveConfig, FilterConfig, Profile
from app.core.types import EV_ABS, AxisInfo, DeviceIdentity, DeviceInfo, InputBatch, InputEvent

CODE = 6  # ABS_THROTTLE; the role decides centred or one-sided, not the code
RAW_LO, RAW_HI = 0, 1023
ROLE_OF_FRAME = {"roll": "roll", "pitch": "pitch", "throttle": "throttle"}
POINTS_HALF = ((0.0, 0.0), (0.4, 0.1), (0.8, 0.5), (1.0, 1.0))  # mirrored for centred roles
POINTS_FULL = ((-1.0, -1.0), (0.0, 0.0), (0.5, 0.2), (1.0, 1.0))
POINTS_ONE_SIDED = ((0.0, 0.0), (0.3, 0.05), (0.7, 0.6), (1.0, 1.0))


def held_output(cfg: AxisConfig, raw: int, rest: int = 0) -> float:
    """Attach a one-axis device resting at `rest` with `cfg`, send `raw` once, read the frame."""
    axis = AxisInfo(CODE, "ABS_THROTTLE", RAW_LO, RAW_HI, 0, 0, 0, rest)
    info = DeviceInfo("dev", DeviceIdentity("Test Axis", 0x1234, 0x5678, 3, 1), {CODE: axis}, ())
    pipeline = Pipeline(clock=lambda: 5_000_000)
    pipeline.attach("dev", info, Profile("test", axes={CODE: cfg}))
    frame = pipeline.process(InputBatch("dev", [InputEvent(EV_ABS, CODE, raw, 1_000_000)], 1))
    assert frame is not None
    return getattr(frame, ROLE_OF_FRAME[cfg.role])


def predicted(cfg: AxisConfig, raw: int) -> float:
    axis = AxisInfo(CODE, "ABS_THROTTLE", RAW_LO, RAW_HI)
    return static_response(cfg, calibrated_input(axis, cfg, raw))


def test_inverted_one_sided_throttle_keeps_rest_dead_zone_at_rest():
    # Throttle reading 1023 at idle (inverted lever), rest dead zone 0.1, an S-ish curve.
    cfg = AxisConfig(
        role="throttle",
        dead_zone=0.1,
        curve=CurveConfig(type="points", points=POINTS_ONE_SIDED),
        invert=True,
    )
    for raw in (1023, 1000, 950, 900, 700, 512, 300, 100, 0):
        assert static_response(cfg, raw / 1023) == pytest.approx(held_output(cfg, raw), abs=1e-12)
    # At rest (raw high) the output is 0 across the whole dead band; full power at raw 0.
    assert static_response(cfg, 1.0) == 0.0
    assert static_response(cfg, 0.95) == 0.0  # inside the rest band (0.05 of travel from rest)
    assert static_response(cfg, 0.0) == 1.0
    # Inverting last (the old widget's order) puts the band at the full-power end instead.
    curve = shaping.MonotoneCurve(POINTS_ONE_SIDED)

    def invert_last(x: float) -> float:
        return shaping.invert(curve(shaping.apply_dead_zones(x, 0.1)), True)

    assert invert_last(0.95) > 0.0 and invert_last(0.05) == 1.0
    assert static_response(cfg, 0.05) < 1.0


def test_centred_inverted_axis_is_odd_and_uses_the_calibrated_centre():
    cal = Calibration(min=40, max=1000, centre=530)
    cfg = AxisConfig(
        role="pitch",
        calibration=cal,
        dead_zone=0.08,
        end_dead_zone=0.05,
        curve=CurveConfig(type="expo", expo=0.4),
        invert=True,
    )
    axis = AxisInfo(CODE, "ABS_THROTTLE", RAW_LO, RAW_HI)
    assert calibrated_input(axis, cfg, 530) == 0.0
    assert calibrated_input(axis, cfg, 1000) == 1.0
    assert calibrated_input(axis, cfg, 20) == -1.0  # below the calibrated minimum: clamped
    assert calibrated_input(axis, cfg, 285) == pytest.approx(-0.5)  # separate halves
    for raw in (0, 40, 200, 500, 530, 560, 800, 960, 1000, 1023):
        assert predicted(cfg, raw) == pytest.approx(held_output(cfg, raw, rest=530), abs=1e-12)
    assert static_response(cfg, 0.5) == pytest.approx(-static_response(cfg, -0.5))
    assert static_response(cfg, 0.97) == -1.0  # end dead zone saturates, inverted


def test_calibration_wider_than_the_device_is_clipped_like_the_chain():
    cfg = AxisConfig(role="roll", calibration=Calibration(min=-500, max=5000, centre=600))
    for raw in (0, 300, 600, 900, 1023):
        assert predicted(cfg, raw) == pytest.approx(held_output(cfg, raw, rest=600), abs=1e-12)
    axis = AxisInfo(CODE, "ABS_THROTTLE", RAW_LO, RAW_HI)
    assert calibrated_input(axis, cfg, 1023) == 1.0  # clipped to the device's 1023


def test_input_outside_range_is_clamped():
    cfg = AxisConfig(role="throttle")
    assert static_response(cfg, 1.7) == 1.0
    assert static_response(cfg, -0.3) == 0.0
    assert static_response(AxisConfig(role="roll"), -4.0) == -1.0


CURVES = st.sampled_from(
    [
        CurveConfig(),
        CurveConfig(type="expo", expo=0.0),
        CurveConfig(type="expo", expo=0.35),
        CurveConfig(type="expo", expo=1.0),
        CurveConfig(type="points", points=POINTS_HALF),
        CurveConfig(type="points", points=POINTS_FULL),
    ]
)


@settings(max_examples=300, deadline=None)
@given(
    role=st.sampled_from(["roll", "pitch", "throttle"]),
    raw=st.integers(RAW_LO - 50, RAW_HI + 50),
    dead_zone=st.floats(0.0, 0.4),
    end_dead_zone=st.floats(0.0, 0.3),
    invert=st.booleans(),
    curve=CURVES,
    calibrated=st.booleans(),
    filtered=st.booleans(),
)
def test_static_response_equals_the_pipeline_for_a_held_input(
    role, raw, dead_zone, end_dead_zone, invert, curve, calibrated, filtered
):
    one_sided = role == "throttle"
    if one_sided and curve.points and curve.points[0][0] < 0.0:
        curve = CurveConfig(type="points", points=POINTS_ONE_SIDED)
    cfg = AxisConfig(
        role=role,
        calibration=Calibration(min=30, max=990, centre=480) if calibrated else None,
        dead_zone=dead_zone,
        end_dead_zone=end_dead_zone if dead_zone + end_dead_zone < 0.9 else 0.0,
        # The first sample after attach passes a filter unchanged: a held input is static.
        filter=FilterConfig(type="ema", cutoff_hz=5.0) if filtered else FilterConfig(),
        curve=curve,
        invert=invert,
    )
    # The device's reported range is 0..1023; the kernel may still send values outside it.
    expected = predicted(cfg, min(max(raw, RAW_LO), RAW_HI))
    assert held_output(cfg, raw, rest=480) == pytest.approx(expected, abs=1e-12)
    low = 0.0 if one_sided else -1.0
    assert low <= expected <= 1.0
