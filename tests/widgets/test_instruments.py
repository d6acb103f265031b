"""Widget unit tests: bars, stick, pedals, horizon, ring buffer, panels (offscreen Qt)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from PySide6.QtGui import QColor, QImage

from app.core.types import StatusText, VehicleState
from app.widgets import theme
from app.widgets.attitude_indicator import AttitudeIndicator
from app.widgets.control_bar import ControlBar
from app.widgets.devices_panel import DeviceRow, DevicesPanel
from app.widgets.link_panel import LinkPanel
from app.widgets.pedal_view import PedalView
from app.widgets.ring_buffer import RingBuffer
from app.widgets.state_banner import ESTOP_SHORTCUT, StateBanner
from app.widgets.stick_view import StickView
from app.widgets.vehicle_panel import VehiclePanel


def render(widget, width: int, height: int) -> QImage:
    widget.resize(width, height)
    image = QImage(width, height, QImage.Format.Format_RGB32)
    image.fill(0)
    widget.render(image)
    return image


def colour_at(image: QImage, x: int, y: int) -> QColor:
    return QColor(image.pixel(x, y))


def close(a: QColor, b: QColor, tol: int = 12) -> bool:
    return all(abs(p - q) <= tol for p, q in zip(a.getRgb()[:3], b.getRgb()[:3], strict=True))


# ---------------------------------------------------------------- control bar
def test_bar_turns_amber_at_full_deflection(qtbot):
    bar = ControlBar("roll")
    qtbot.addWidget(bar)
    bar.set_value(0.5)
    assert bar.fill_colour() == theme.NORMAL
    bar.set_value(-1.0)
    assert bar.at_full_deflection()
    assert bar.fill_colour() == theme.LIMIT
    bar.set_value(0.9)
    assert bar.fill_colour() == theme.NORMAL


def test_bar_paints_fill_on_the_side_of_the_value(qtbot):
    bar = ControlBar("roll")
    qtbot.addWidget(bar)
    bar.set_value(1.0)
    image = render(bar, 400, 40)
    # Label takes 110 px, numbers 70 px: track spans x=111..329, centre ~220.
    assert close(colour_at(image, 300, 20), theme.LIMIT)
    assert not close(colour_at(image, 140, 20), theme.LIMIT)
    bar.set_value(-0.5)
    image = render(bar, 400, 40)
    assert close(colour_at(image, 190, 20), theme.NORMAL)
    assert not close(colour_at(image, 300, 20), theme.NORMAL)


def test_one_sided_bar_clamps_and_ignores_nan(qtbot):
    bar = ControlBar("throttle", centred=False)
    qtbot.addWidget(bar)
    bar.set_value(-0.4)
    assert bar.value() == 0.0
    bar.set_value(0.3)
    bar.set_value(float("nan"))
    assert bar.value() == pytest.approx(0.3)
    bar.set_value(7.0)
    assert bar.value() == 1.0 and bar.fill_colour() == theme.LIMIT


def test_absent_bar_is_greyed(qtbot):
    bar = ControlBar("toe L", centred=False)
    qtbot.addWidget(bar)
    bar.set_value(1.0)
    bar.set_present(False)
    assert bar.fill_colour() == theme.GRID


# ---------------------------------------------------------------- stick and pedals
def test_stick_dot_goes_right_and_up_for_roll_right_pitch_forward(qtbot):
    view = StickView()
    qtbot.addWidget(view)
    view.resize(200, 200)
    centre = view.square().center()
    view.set_position(0.5, 0.5)
    dot = view.dot_centre()
    assert dot.x() > centre.x() + 30
    assert dot.y() < centre.y() - 30


def test_stick_draws_dead_zone_box(qtbot):
    view = StickView()
    qtbot.addWidget(view)
    view.set_position(0.9, -0.9)
    without = render(view, 200, 200)
    view.set_dead_zone(0.2, 0.2)
    assert view.dead_zone() == (0.2, 0.2)
    with_dz = render(view, 200, 200)
    # Inside the box (but off the crosshair) the background is lightened by the dead-zone fill.
    assert colour_at(with_dz, 90, 110).lightness() > colour_at(without, 90, 110).lightness()
    # Outside the box nothing changed.
    assert colour_at(with_dz, 60, 130) == colour_at(without, 60, 130)


def test_pedals_right_forward_for_positive_yaw(qtbot):
    view = PedalView()
    qtbot.addWidget(view)
    view.resize(200, 150)
    view.set_values(0.8)
    left, right = view.pedal_rects()
    assert right.top() < left.top()
    view.set_values(-0.8)
    left, right = view.pedal_rects()
    assert left.top() < right.top()


# ---------------------------------------------------------------- attitude indicator
def test_attitude_level_shows_sky_above_ground_below(qtbot):
    ai = AttitudeIndicator()
    qtbot.addWidget(ai)
    ai.set_attitude(0.0, 0.0)
    image = render(ai, 200, 200)
    assert close(colour_at(image, 100, 40), theme.SKY)
    assert close(colour_at(image, 100, 160), theme.GROUND)


def test_attitude_nose_up_fills_centre_with_sky(qtbot):
    ai = AttitudeIndicator()
    qtbot.addWidget(ai)
    ai.set_attitude(0.0, math.radians(20))
    image = render(ai, 200, 200)
    assert close(colour_at(image, 100, 135), theme.SKY)
    ai.set_attitude(0.0, math.radians(-20))
    image = render(ai, 200, 200)
    assert close(colour_at(image, 100, 65), theme.GROUND)


def test_attitude_right_roll_raises_horizon_on_the_right(qtbot):
    ai = AttitudeIndicator()
    qtbot.addWidget(ai)
    ai.set_attitude(math.radians(30), 0.0)
    image = render(ai, 200, 200)
    # Banked right (right wing down): the horizon runs from lower left to upper right, so just
    # above centre on the right is ground and just below centre on the left is sky.
    assert close(colour_at(image, 160, 85), theme.GROUND)
    assert close(colour_at(image, 40, 115), theme.SKY)


def test_attitude_without_telemetry_is_greyed(qtbot):
    ai = AttitudeIndicator()
    qtbot.addWidget(ai)
    ai.set_attitude(0.0, 0.0, valid=False)
    image = render(ai, 200, 200)
    assert not close(colour_at(image, 100, 40), theme.SKY)


# ---------------------------------------------------------------- ring buffer
def test_ring_buffer_keeps_fixed_size_and_order():
    buf = RingBuffer(5, channels=2)
    for i in range(12):
        buf.append(float(i), i * 10.0, -i)
    assert len(buf) == 5 and buf.capacity == 5
    t, values = buf.ordered()
    assert t.tolist() == [7.0, 8.0, 9.0, 10.0, 11.0]
    assert values[0].tolist() == [70.0, 80.0, 90.0, 100.0, 110.0]
    assert values[1].tolist() == [-7.0, -8.0, -9.0, -10.0, -11.0]


def test_ring_buffer_extend_matches_appends():
    a = RingBuffer(7)
    b = RingBuffer(7)
    t = np.arange(10, dtype=float)
    vals = np.vstack([t * 2, t * 3])
    for i in range(10):
        a.append(t[i], vals[0, i], vals[1, i])
    b.extend(t[:4], vals[:, :4])
    b.extend(t[4:], vals[:, 4:])
    assert np.array_equal(a.ordered()[0], b.ordered()[0])
    assert np.array_equal(a.ordered()[1], b.ordered()[1])
    b.extend(np.arange(100, 120, dtype=float), np.zeros((2, 20)))
    assert b.ordered()[0].tolist() == list(range(113, 120))


def test_ring_buffer_rejects_tiny_capacity():
    with pytest.raises(ValueError, match="capacity"):
        RingBuffer(1)


# ---------------------------------------------------------------- panels
def test_state_banner_shows_state_reason_and_shortcut(qtbot):
    banner = StateBanner()
    qtbot.addWidget(banner)
    assert ESTOP_SHORTCUT in banner.estop_button.text()
    banner.set_state("DISENGAGED", "pitch at +0.32, centre it", armed=False)
    assert banner.reason() == "pitch at +0.32, centre it"
    assert banner.engage_button.isEnabled() and not banner.disarm_button.isEnabled()
    banner.set_state("ESTOP", "e-stop from gui", armed=False)
    assert banner.state() == "ESTOP" and banner.state_label.text() == "ESTOP · disarmed"
    assert not banner.engage_button.isEnabled() and banner.reset_button.isEnabled()
    assert not banner.arm_button.isEnabled()
    with qtbot.waitSignal(banner.estop_requested, timeout=1000):
        banner.estop_button.click()


def test_devices_panel_offers_demo_when_empty(qtbot):
    panel = DevicesPanel()
    qtbot.addWidget(panel)
    panel.show()
    assert panel.empty_label.isVisible()
    with qtbot.waitSignal(panel.demo_requested, timeout=1000):
        panel.demo_button.click()
    panel.set_rows([DeviceRow("demo:stick", "Demo stick", "stick", "demo", "lost", "0000:0001")])
    assert not panel.empty_label.isVisible()
    assert panel.table.rowCount() == 1
    assert panel.table.item(0, DevicesPanel.STATE).text() == "lost"
    assert (
        panel.table.item(0, DevicesPanel.STATE).foreground().color()
        == theme.DEVICE_STATE_COLOURS["lost"]
    )
    assert panel.selected_device() == "demo:stick"


def test_vehicle_panel_shows_telemetry(qtbot):
    panel = VehiclePanel()
    qtbot.addWidget(panel)
    state = VehicleState(
        link_up=True,
        autopilot="ardupilot",
        mode="ALT_HOLD",
        armed=True,
        heading_deg=372.0,
        alt_m=12.34,
        groundspeed=3.21,
        t_attitude_ns=1,
        roll=0.1,
        statustext=(StatusText(1, 6, "Arming motors"), StatusText(2, 3, "Throttle too high")),
    )
    panel.set_vehicle(state)
    assert panel.text_of("heading") == "012°"
    assert panel.text_of("altitude") == "12.3 m"
    assert panel.text_of("mode") == "ALT_HOLD"
    assert panel.text_of("armed") == "ARMED"
    assert panel.text_of("link") == "up (ardupilot)"
    assert panel.statustext.item(0).text() == "ERROR: Throttle too high"
    assert panel.horizon.attitude()[0] == pytest.approx(0.1)


def test_link_panel_formats_latency(qtbot):
    panel = LinkPanel()
    qtbot.addWidget(panel)
    panel.set_values(
        p50_ms=0.4321, p99_ms=None, send_rate_hz=249.6, frames_sent=10, bad_datagrams=0, url=""
    )
    assert panel.text_of("latency p50") == "0.43 ms"
    assert panel.text_of("latency p99") == "—"
    assert panel.text_of("send rate") == "250 Hz"
    assert panel.text_of("url") == "built-in vehicle"


def test_attitude_static_parts_are_cached_until_resize(qtbot):
    ai = AttitudeIndicator()
    qtbot.addWidget(ai)
    render(ai, 200, 200)
    first = ai.overlay().cacheKey()
    ai.set_attitude(math.radians(10), math.radians(5))
    render(ai, 200, 200)
    assert ai.overlay().cacheKey() == first  # repaints reuse the bezel and scale
    image = render(ai, 260, 200)
    assert ai.overlay().cacheKey() != first and ai.overlay().width() == 260
    # outside the dial the panel colour, not the moving card, even with the card far off
    assert close(colour_at(image, 5, 5), theme.PANEL)
    assert close(colour_at(image, 130, 40), theme.SKY)


def test_value_label_changes_without_a_layout_pass_until_it_grows(qtbot):
    from PySide6.QtCore import QEvent, QObject
    from PySide6.QtWidgets import QApplication, QVBoxLayout, QWidget

    from app.widgets.value_label import ValueLabel

    parent = QWidget()
    qtbot.addWidget(parent)
    layout = QVBoxLayout(parent)
    label = ValueLabel()
    layout.addWidget(label)
    parent.show()
    label.set_text("1.23 ms")
    QApplication.processEvents()

    class Counter(QObject):
        n = 0

        def eventFilter(self, obj, event):
            if event.type() == QEvent.Type.LayoutRequest:
                Counter.n += 1
            return False

    counter = Counter()
    parent.installEventFilter(counter)
    width = label.width()
    for text in ("4.56 ms", "7.89 ms", "0.12 ms"):
        label.set_text(text)
        QApplication.processEvents()
    assert Counter.n == 0 and label.width() == width and label.text() == "0.12 ms"
    label.set_text("12345.67 ms")  # wider: the label grows to fit it
    QApplication.processEvents()
    assert label.width() >= label.sizeHint().width() > width
    label.set_text("1.00 ms")  # and does not shrink back (no layout churn)
    assert label.width() > width
    parent.removeEventFilter(counter)
