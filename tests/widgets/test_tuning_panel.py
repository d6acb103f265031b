"""Tuning panel: its curve is the pipeline's static response, its marker sits where the axis is."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from PySide6.QtCore import QPointF

from app.core.engine import AxisValue, DeviceStatus
from app.core.processing.pipeline import Pipeline, static_response
from app.core.processing.profiles import AxisConfig, CurveConfig, FilterConfig, Profile
from app.core.types import AxisInfo, DeviceIdentity, DeviceInfo, DeviceKind
from app.widgets.tuning_panel import response_curve

THR = 6
THROTTLE = DeviceInfo(
    "test:throttle",
    DeviceIdentity("Test Throttle", 0x1234, 0x0002, 3, 1),
    {THR: AxisInfo(THR, "ABS_THROTTLE", 0, 255, 0, 0, 0, 255)},
    (),
    DeviceKind.THROTTLE,
)
# A lever that reads 255 at idle: inverted, with a rest dead zone and an expo curve.
INVERTED_THROTTLE = AxisConfig(
    role="throttle",
    dead_zone=0.1,
    filter=FilterConfig(type="ema", cutoff_hz=5.0),
    curve=CurveConfig(type="expo", expo=0.5),
    invert=True,
)


def test_response_curve_is_the_pipelines_static_response():
    xs = np.linspace(0.0, 1.0, 101)
    ys = response_curve(INVERTED_THROTTLE, xs)
    assert ys.tolist() == [static_response(INVERTED_THROTTLE, float(x)) for x in xs]
    # The rest dead zone is at the lever's idle end (x near 1), full power at x = 0.
    assert np.all(ys[xs >= 0.9] == 0.0)
    assert ys[0] == 1.0
    assert np.all(np.diff(ys) <= 1e-12)  # inverted: output falls as the reading rises


@dataclass
class FakeCore:
    pipeline: Pipeline


@dataclass
class Snap:
    axes: dict


def test_marker_lies_on_the_curve_for_a_held_throttle(qtbot):
    from app.widgets.tuning_panel import TuningPanel

    pipeline = Pipeline()
    pipeline.attach("thr", THROTTLE, Profile("Test Throttle", axes={THR: INVERTED_THROTTLE}))
    panel = TuningPanel()
    qtbot.addWidget(panel)
    panel.show()
    panel.set_core(FakeCore(pipeline))
    panel.set_devices((DeviceStatus("thr", THROTTLE, "Test Throttle", "connected", ("throttle",)),))
    assert panel.device_id() == "thr" and panel.axis_code() == THR
    raw = 64  # a quarter of travel from full power
    final = static_response(INVERTED_THROTTLE, raw / 255)
    panel.refresh(Snap({"thr": {THR: AxisValue("throttle", raw, 0.0, final)}}))
    position = panel.marker_position()
    assert position is not None
    x, y = position
    assert x == pytest.approx(raw / 255)
    assert y == pytest.approx(final)
    curve_x, curve_y = panel.curve_data()
    assert np.interp(x, curve_x, curve_y) == pytest.approx(y, abs=0.01)
    # drawn where it says: the marker sits at that data point in the plot's view coordinates
    view = panel.plot.getPlotItem().getViewBox()
    expected = view.mapViewToScene(QPointF(x, y))
    assert panel.marker.scenePos().x() == pytest.approx(expected.x())
    assert panel.marker.scenePos().y() == pytest.approx(expected.y())
    panel.refresh(Snap({}))  # axis gone: no marker
    assert panel.marker_position() is None
