"""Which tuning changes may be made in flight (issue 20 item 1): the classifier's rule."""

from __future__ import annotations

from dataclasses import replace

import pytest

from app.core.processing.live_edit import DEGREE, NONE, STRUCTURAL, classify
from app.core.processing.profiles import AxisConfig, Calibration, CurveConfig, FilterConfig

ROLL = AxisConfig(
    role="roll", dead_zone=0.04, filter=FilterConfig(type="ema", cutoff_hz=8.0),
    curve=CurveConfig(type="expo", expo=0.3),
)  # fmt: skip


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(invert=True), "invert off → on"),
        (dict(role="pitch"), "role roll → pitch"),
        (dict(curve=CurveConfig()), "curve expo → linear"),
        (dict(calibration=Calibration(0, 512, 1023)), "calibration"),
    ],
)
def test_a_change_that_can_reverse_remove_or_reassign_is_structural(change, words):
    edit = classify(ROLL, replace(ROLL, **change))
    assert edit.kind == STRUCTURAL
    assert words in edit.words


def test_points_curve_edits_are_structural_a_flat_part_removes_control():
    a = replace(ROLL, curve=CurveConfig(type="points", points=((0, 0), (0.5, 0.3), (1, 1))))
    b = replace(a, curve=CurveConfig(type="points", points=((0, 0), (0.9, 0.0), (1, 1))))
    assert classify(a, b).kind == STRUCTURAL


@pytest.mark.parametrize(
    "change, words",
    [
        (dict(dead_zone=0.08), "dead zone 4.0 % → 8.0 %"),
        (dict(end_dead_zone=0.02), "end dead zone 0.0 % → 2.0 %"),
        (dict(filter=FilterConfig(type="ema", cutoff_hz=12.0)), "filter EMA 8 Hz → EMA 12 Hz"),
        (dict(filter=FilterConfig()), "filter EMA 8 Hz → none"),
        (dict(curve=CurveConfig(type="expo", expo=0.5)), "expo 0.3 → 0.5"),
    ],
)
def test_a_change_of_degree_is_staged(change, words):
    edit = classify(ROLL, replace(ROLL, **change))
    assert edit.kind == DEGREE
    assert edit.words == words


def test_a_structural_change_with_a_degree_change_is_structural_and_says_both():
    edit = classify(ROLL, replace(ROLL, invert=True, dead_zone=0.1))
    assert edit.kind == STRUCTURAL
    assert edit.changes[0].startswith("invert") and "dead zone" in edit.words


def test_no_change_is_none():
    assert classify(ROLL, replace(ROLL)).kind == NONE
