"""Tuning panel: its curve is the pipeline's static response, its marker sits where the axis is."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from PySide6.QtCore import QPointF
from PySide6.QtWidgets import QApplication

from app.core.engine import AxisValue, DeviceStatus
from app.core.processing.pipeline import Pipeline, static_response
from app.core.processing.profiles import (
    AxisConfig,
    CurveConfig,
    FilterConfig,
    MatchRule,
    Profile,
)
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


ABS_X, ABS_Y, ABS_HAT0X, ABS_HAT0Y = 0, 1, 0x10, 0x11
STICK = DeviceInfo(
    "test:stick",
    DeviceIdentity("Test Stick", 0x1234, 0x0001, 3, 1),
    {
        ABS_X: AxisInfo(ABS_X, "ABS_X", 0, 1023, 0, 0, 0, 512),
        ABS_Y: AxisInfo(ABS_Y, "ABS_Y", 0, 1023, 0, 0, 0, 512),
    },
    (),
    DeviceKind.STICK,
)
# A profile written for a stick with a hat; this one has none.
STICK_PROFILE = Profile(
    "Test Stick",
    match=MatchRule(usb=("1234:0001",)),
    axes={
        ABS_X: AxisConfig(
            role="roll", dead_zone=0.04, filter=FilterConfig(type="ema", cutoff_hz=8)
        ),
        ABS_Y: AxisConfig(role="pitch", invert=True),
        ABS_HAT0X: AxisConfig(role="unused"),
        ABS_HAT0Y: AxisConfig(role="unused"),
    },
)


@pytest.fixture
def stick_panel(qtbot):
    from app.widgets.tuning_panel import TuningPanel

    pipeline = Pipeline()
    pipeline.attach("stick", STICK, STICK_PROFILE)
    panel = TuningPanel()
    qtbot.addWidget(panel)
    panel.resize(900, 520)
    panel.show()
    panel.set_core(FakeCore(pipeline))
    return panel


def attach(panel) -> None:
    panel.set_devices((DeviceStatus("stick", STICK, "Test Stick", "connected", ("roll",)),))


def test_only_the_axes_the_device_has_are_listed_by_function_then_code(stick_panel):
    attach(stick_panel)
    items = [stick_panel.axis.itemText(i) for i in range(stick_panel.axis.count())]
    assert items == ["Roll (ABS_X)", "Pitch (ABS_Y)"]  # no ABS_HAT0X / ABS_HAT0Y


def test_only_the_chosen_filters_fields_are_enabled(stick_panel):
    panel = stick_panel
    fields_1e = (panel.min_cutoff, panel.beta, panel.d_cutoff)
    # Nothing to tune yet: every field is off, the filters' too.
    assert not panel.ema_cutoff.isEnabled() and not any(b.isEnabled() for b in fields_1e)
    attach(panel)
    assert panel.filter_kind() == "ema"
    assert panel.ema_cutoff.isEnabled() and not any(b.isEnabled() for b in fields_1e)
    panel.filter_type.setCurrentIndex(panel.filter_type.findData("one_euro"))
    assert not panel.ema_cutoff.isEnabled() and all(b.isEnabled() for b in fields_1e)
    panel.filter_type.setCurrentIndex(panel.filter_type.findData("none"))
    assert not panel.ema_cutoff.isEnabled() and not any(b.isEnabled() for b in fields_1e)
    assert not panel.expo.isEnabled() and not panel.points.isEnabled()  # linear curve
    panel.curve_type.setCurrentIndex(panel.curve_type.findData("expo"))
    assert panel.expo.isEnabled() and not panel.points.isEnabled()


def test_every_tuning_field_has_a_tooltip_with_a_typical_value(stick_panel):
    panel = stick_panel
    numbers = (panel.dead_zone, panel.end_dead_zone, panel.ema_cutoff, panel.min_cutoff,
               panel.beta, panel.d_cutoff, panel.expo)  # fmt: skip
    others = (panel.device, panel.axis, panel.filter_type, panel.curve_type, panel.points,
              panel.invert, panel.save_button)  # fmt: skip
    for widget in numbers:
        assert "Typical" in widget.toolTip(), widget.toolTip()
    for widget in others:
        assert len(widget.toolTip()) > 20
    assert len({w.toolTip() for w in numbers + others}) == len(numbers + others)


def test_dead_zones_are_shown_in_percent_and_units_on_every_number(stick_panel):
    attach(stick_panel)
    panel = stick_panel
    assert panel.dead_zone.value() == pytest.approx(4.0)
    assert panel.dead_zone.suffix() == " %" and panel.end_dead_zone.suffix() == " %"
    for box in (panel.ema_cutoff, panel.min_cutoff, panel.d_cutoff):
        assert box.suffix() == " Hz"
    panel.dead_zone.setValue(7.5)
    assert panel.current_config().dead_zone == pytest.approx(0.075), panel.message.text()


def test_a_message_does_not_move_the_form(stick_panel, qtbot):
    panel = stick_panel
    attach(panel)
    # As tight as in the window's tab: no spare stretch to swallow a growing message.
    panel.resize(900, panel.minimumSizeHint().height())
    qtbot.waitExposed(panel)

    def geometry():
        QApplication.processEvents()
        return [w.geometry() for w in (panel.save_button, panel.invert, panel.dead_zone,
                                       panel.plot, panel.message)]  # fmt: skip

    before = geometry()
    panel.set_message("saved /home/pilot/.config/motion-cockpit/profiles/test-stick.json")
    assert geometry() == before
    panel.set_message("axes.ABS_X.curve: points must rise from 0,0 to 1,1\nsecond problem")
    assert geometry() == before
    panel.set_message("")
    assert geometry() == before
    assert panel.message.height() >= 2 * panel.message.fontMetrics().lineSpacing()
