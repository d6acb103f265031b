"""Per-axis tuning: dead zones, filter (none / EMA / 1€ and its parameters), expo or curve points,
inversion, with a live response-curve plot; changes reach the pipeline at once, Save writes the
profile into the user profile dir.

The curve is `app.core.processing.pipeline.static_response` (the pipeline's own chain in its own
order — invert, dead zones, curve — never re-implemented here) over the calibrated device
reading, and is recomputed only when a setting changes; the 60 Hz refresh moves one marker,
placed at (`calibrated_input` of the axis's raw value, its final output), so filter lag shows as
the marker trailing the curve. Validation is the profile parser's
(`app.core.processing.profiles.parse_profile`), so the panel never accepts a setting the
pipeline or a later load would refuse.

In flight (`set_armed(True)`: the vehicle's heartbeat says armed) nothing changes a control at
once: a change that can reverse, remove or re-assign it (invert, curve type, curve points —
`app.core.processing.live_edit.classify`) is refused with the reason and the form goes back; a
change of degree (dead zones, filter, expo) is staged — the curve shows it over the dashed curve
in use — and reaches the pipeline only with "Apply change" ("Discard" drops it). Disarmed,
every change is live as before.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QGraphicsEllipseItem,
    QGraphicsItem,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

from app.core.processing.live_edit import DEGREE, STRUCTURAL, classify
from app.core.processing.pipeline import calibrated_input, static_response
from app.core.processing.profiles import (
    CURVE_TYPES,
    FILTER_TYPES,
    MAX_DEAD_ZONE,
    AxisConfig,
    CurveConfig,
    FilterConfig,
    Profile,
    ProfileError,
    axis_name,
    parse_profile,
    profile_to_dict,
)
from app.core.types import ROLE_UNUSED, DeviceInfo
from app.widgets import theme
from app.widgets.plot_cache import cache_static_items
from app.widgets.value_label import MessageLabel

CURVE_SAMPLES = 201
MARKER_RADIUS_PX = 6.0
# The message area keeps this height, so a message never moves the form; three lines: under
# the curve (its column 245 px at least) the armed answer takes three.
MESSAGE_LINES = 3

# The functions as the pilot knows them; the raw code follows in brackets: "Roll (ABS_X)".
ROLE_LABELS = {
    "roll": "Roll",
    "pitch": "Pitch",
    "yaw": "Yaw",
    "throttle": "Throttle",
    "toe_brake_left": "Left toe brake",
    "toe_brake_right": "Right toe brake",
    ROLE_UNUSED: "Unused",
}
FILTER_LABELS = {"none": "none", "ema": "EMA (low-pass)", "one_euro": "1€ (adaptive)"}
CURVE_LABELS = {"linear": "linear", "expo": "expo", "points": "points"}

TIPS = {
    "device": "The device whose axes you tune. Changes act at once; Save profile keeps them.",
    "axis": "The axis to tune: its function (roll, throttle …) and its raw event code.",
    "dead_zone": (
        "Centre dead zone: how far a centred axis (or a one-sided one from its rest end) moves "
        "before the output leaves zero. Hides sensor noise and a loose centre. Typical: 2–5 % "
        "for a stick, 1–3 % for a throttle; up to 50 %."
    ),
    "end_dead_zone": (
        "End dead zone: the last part of the travel already gives full output, so a lever that "
        "cannot quite reach its stop still gives 100 %. Typical: 0–3 %."
    ),
    "filter": (
        "Smoothing: none; EMA, a low-pass with a fixed cutoff (smooth, adds lag); 1€, adaptive "
        "(smooth at rest, little lag when moving fast). Typical: 1€ for sticks, none or EMA "
        "for pedals and throttles."
    ),
    "ema_cutoff": (
        "EMA cutoff frequency: lower is smoother but lags more. Typical: 5–20 Hz. Only with the "
        "EMA filter."
    ),
    "min_cutoff": (
        "1€ minimum cutoff: the smoothing at rest; lower removes more jitter. Typical: "
        "0.5–2 Hz. Only with the 1€ filter."
    ),
    "beta": (
        "1€ speed coefficient: how fast the cutoff rises with speed; higher cuts lag on quick "
        "moves. Typical: 0.5–10 (depends on the axis's resolution). Only with the 1€ filter."
    ),
    "d_cutoff": (
        "1€ derivative cutoff: smoothing of the speed estimate. Typical: 1 Hz. Only with the 1€ "
        "filter."
    ),
    "curve": (
        "Response curve: linear; expo, softer around the centre for fine control; points, your "
        "own curve through x,y points."
    ),
    "expo": (
        "Expo: 0 is linear, 1 is a cubic; more expo gives finer control near the centre and "
        "the same full deflection. Typical: 0.2–0.4. Only with the expo curve."
    ),
    "points": (
        "Curve points as x,y pairs from 0,0 to 1,1 (the other half mirrors for centred axes), "
        "e.g. 0,0 0.5,0.3 1,1. Only with the points curve."
    ),
    "invert": "Reverse the axis: for a lever or pedal that reads backwards.",
    "apply": (
        "While the vehicle is armed a change of degree (dead zone, filter, expo) waits here: "
        "the solid curve is the change, the dashed one the curve in use. Apply puts it into "
        "the pipeline at once."
    ),
    "discard": "Drop the staged change: the form shows the settings in use again.",
    "save": (
        "Write this device's profile into your user profile dir; it is used from then on for "
        "this device (a shipped profile of the same name is overridden)."
    ),
}


def role_label(role: str) -> str:
    return ROLE_LABELS.get(role, role.replace("_", " ").capitalize())


def axis_label(code: int, role: str | None) -> str:
    """ "Roll (ABS_X)": the function first, then the raw code; just "ABS_X" with no role."""
    if not role:
        return axis_name(code)
    return f"{role_label(role)} ({axis_name(code)})"


def response_curve(config: AxisConfig, xs: np.ndarray) -> np.ndarray:
    """The pipeline's static response (`static_response`) at each calibrated reading in `xs`
    (device's sense, before inversion). Runs on a settings change only, never per refresh."""
    return np.fromiter((static_response(config, float(x)) for x in xs), float, len(xs))


def parse_points(text: str) -> tuple[tuple[float, float], ...]:
    """'0,0  0.5,0.3  1,1' → ((0, 0), (0.5, 0.3), (1, 1)); ValueError names the bad pair."""
    points = []
    for item in text.replace(";", " ").split():
        parts = item.split(",")
        if len(parts) != 2:
            raise ValueError(f"curve point {item!r} is not x,y")
        try:
            points.append((float(parts[0]), float(parts[1])))
        except ValueError:
            raise ValueError(f"curve point {item!r} is not two numbers") from None
    return tuple(points)


def _spin(lo: float, hi: float, step: float, decimals: int = 2, suffix: str = "") -> QDoubleSpinBox:
    box = QDoubleSpinBox()
    box.setRange(lo, hi)
    box.setSingleStep(step)
    box.setDecimals(decimals)
    box.setSuffix(suffix)
    box.setKeyboardTracking(False)
    return box


class TuningPanel(QWidget):
    config_changed = Signal(str, int, object)  # device_id, axis code, AxisConfig
    profile_saved = Signal(object)  # Path

    def __init__(self, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._core: Any | None = None
        self._device_ids: tuple[str, ...] = ()
        self._profiles: dict[str, Profile] = {}
        self._infos: dict[str, DeviceInfo] = {}
        self._loading = False
        self._marker_at: tuple[float, float] | None = None
        self._editable = False
        self._armed = False
        # (device id, axis code) → the staged AxisConfig (applied only with Apply, in flight)
        self._staged: dict[tuple[str, int], AxisConfig] = {}

        self.device = QComboBox()
        # As wide as the longest device name at all times (the stock policy sized it once, at
        # first show, often before the devices were heard: 'Motion Cockpit Dem…' at 1600x1000
        # when the window opened at that size).
        self.device.setSizeAdjustPolicy(QComboBox.SizeAdjustPolicy.AdjustToContents)
        self.axis = QComboBox()
        self.device.currentIndexChanged.connect(self._device_chosen)
        self.axis.currentIndexChanged.connect(self._axis_chosen)
        # Dead zones are shown in % of the travel; the profile keeps fractions (÷ 100).
        self.dead_zone = _spin(0.0, MAX_DEAD_ZONE * 100.0, 0.5, 1, " %")
        self.end_dead_zone = _spin(0.0, 30.0, 0.5, 1, " %")
        self.filter_type = QComboBox()
        for kind in FILTER_TYPES:
            self.filter_type.addItem(FILTER_LABELS.get(kind, kind), kind)
        self.ema_cutoff = _spin(0.1, 200.0, 1.0, 1, " Hz")
        self.min_cutoff = _spin(0.01, 100.0, 0.1, 2, " Hz")
        self.beta = _spin(0.0, 100.0, 0.01, 3)
        self.d_cutoff = _spin(0.01, 100.0, 0.1, 2, " Hz")
        self.curve_type = QComboBox()
        for kind in CURVE_TYPES:
            self.curve_type.addItem(CURVE_LABELS.get(kind, kind), kind)
        self.expo = _spin(0.0, 1.0, 0.05)
        self.points = QLineEdit()
        self.points.setPlaceholderText("0,0 0.5,0.25 1,1")
        self.invert = QCheckBox("inverted")
        for box in (self.dead_zone, self.end_dead_zone, self.ema_cutoff, self.min_cutoff):
            box.valueChanged.connect(self._edited)
        for box in (self.beta, self.d_cutoff, self.expo):
            box.valueChanged.connect(self._edited)
        self.filter_type.currentIndexChanged.connect(self._edited)
        self.curve_type.currentIndexChanged.connect(self._edited)
        self.points.editingFinished.connect(self._edited)
        self.invert.toggled.connect(self._edited)

        self.save_button = QPushButton("Save profile")
        self.save_button.clicked.connect(self.save)
        self.apply_button = QPushButton("Apply change")
        self.apply_button.setObjectName("tuningApply")
        self.apply_button.setToolTip(TIPS["apply"])
        self.apply_button.clicked.connect(self.apply_staged)
        self.apply_button.setEnabled(False)
        self.discard_button = QPushButton("Discard")
        self.discard_button.setToolTip(TIPS["discard"])
        self.discard_button.clicked.connect(self.discard_staged)
        self.discard_button.setEnabled(False)
        # Reserved height: "saved …" or an error never moves the form.
        self.message = MessageLabel(MESSAGE_LINES)
        self.message.setObjectName("tuningMessage")

        # No context menu, and none built: creating a ViewBox menu and then dropping it can

        # crash in pyqtgraph while another window's views are being torn down.

        self.plot = pg.PlotWidget(background=theme.BACKGROUND, enableMenu=False)
        self.plot.setMouseEnabled(x=False, y=False)
        self.plot.hideButtons()
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.setLabel("bottom", "calibrated input")
        self.plot.setToolTip(
            "Across: the device's calibrated input, before invert; up: what is sent"
        )
        self.plot.setLabel("left", "output")
        self.plot.setMinimumWidth(180)
        self.identity_curve = self.plot.plot(
            pen=pg.mkPen(theme.GRID, width=1, style=Qt.PenStyle.DashLine)
        )
        # The curve in use, dashed, under a staged change (empty when nothing is staged).
        self.before_curve = self.plot.plot(
            pen=pg.mkPen(theme.RAW, width=2, style=Qt.PenStyle.DashLine)
        )
        self.curve = self.plot.plot(pen=pg.mkPen(theme.FILTERED, width=2.5))
        view = self.plot.getPlotItem().getViewBox()
        view.disableAutoRange()
        # The live marker is a plain Qt ellipse, not a ScatterPlotItem: moving it is one C++
        # setPos and painting it runs no Python, which matters at 60 Hz (the GUI thread holds
        # the GIL the input thread needs). It keeps its pixel size whatever the axis ranges.
        self.marker = QGraphicsEllipseItem(
            -MARKER_RADIUS_PX, -MARKER_RADIUS_PX, 2 * MARKER_RADIUS_PX, 2 * MARKER_RADIUS_PX
        )
        self.marker.setBrush(pg.mkBrush(theme.LIMIT))
        self.marker.setPen(pg.mkPen(None))
        self.marker.setFlag(QGraphicsItem.GraphicsItemFlag.ItemIgnoresTransformations)
        self.marker.setZValue(10)
        self.marker.hide()
        self.plot.addItem(self.marker, ignoreBounds=True)
        # Only the marker moves at the refresh rate: the axes, grid and the three curves are
        # blitted from pixmaps (redrawn when a setting changes them), so moving the marker runs
        # no Python paint code.
        cache_static_items(self.plot, (self.identity_curve, self.before_curve, self.curve))

        form = QFormLayout()
        rows = (
            ("Device", self.device, "device"),
            ("Axis", self.axis, "axis"),
            ("Dead zone", self.dead_zone, "dead_zone"),
            ("End dead zone", self.end_dead_zone, "end_dead_zone"),
            ("Filter", self.filter_type, "filter"),
            ("EMA cutoff", self.ema_cutoff, "ema_cutoff"),
            ("1€ min cutoff", self.min_cutoff, "min_cutoff"),
            ("1€ beta", self.beta, "beta"),
            ("1€ d cutoff", self.d_cutoff, "d_cutoff"),
            ("Curve", self.curve_type, "curve"),
            ("Expo", self.expo, "expo"),
            ("Points", self.points, "points"),
            ("", self.invert, "invert"),
        )
        for caption, widget, tip in rows:
            label = QLabel(caption)
            label.setToolTip(TIPS[tip])  # the caption explains too, for a disabled field
            widget.setToolTip(TIPS[tip])
            form.addRow(label, widget)
        self.save_button.setToolTip(TIPS["save"])
        left = QVBoxLayout()
        left.addLayout(form)
        left.addStretch(1)
        # Save and its message sit under the curve: the form column sets the tab's height, so
        # the reserved message lines cost the plot a little height, not the window.
        right = QVBoxLayout()
        right.addWidget(self.plot, 1)
        # Apply / Discard (a staged change) on one row, Save under them: the three side by side
        # made the curve's column 382 px wide at least, which took the form's share at
        # 1920x1080 (the device box 164 px) and kept 1440x900 out of the three columns.
        actions = QHBoxLayout()
        actions.addWidget(self.apply_button)
        actions.addWidget(self.discard_button)
        right.addLayout(actions)
        right.addWidget(self.save_button)
        right.addWidget(self.message)
        # The form gets the larger share: half each cut a device's name in its box ("Motion
        # Cockpit Demo Stic") while the square curve had room to spare.
        layout = QHBoxLayout(self)
        layout.addLayout(left, 3)
        layout.addLayout(right, 2)
        self._set_enabled(False)

    def set_message(self, text: str) -> None:
        """Show `text` in the reserved message area (full text in its tooltip when long)."""
        self.message.set_message(text)

    # ------------------------------------------------------------------ data in
    def set_core(self, core: Any | None) -> None:
        old_store = getattr(self._core, "profiles", None)
        if old_store is not None and hasattr(old_store, "remove_listener"):
            old_store.remove_listener(self._profile_saved)
        self._core = core
        store = getattr(core, "profiles", None)
        if store is not None and hasattr(store, "add_listener"):
            store.add_listener(self._profile_saved)
        self._profiles.clear()
        self._infos.clear()
        self._staged.clear()
        self._show_staged_buttons()
        self._device_ids = ()
        self._loading = True
        self.device.clear()
        self.axis.clear()
        self._loading = False
        self._set_enabled(False)

    def set_devices(self, devices: tuple) -> None:
        """`DeviceStatus` tuples from the snapshot; rebuilds the list only when ids change."""
        ids = tuple(d.device_id for d in devices)
        self._infos = {d.device_id: d.info for d in devices}
        if ids == self._device_ids:
            return
        current = self.device_id()
        self._device_ids = ids
        self._loading = True
        self.device.clear()
        for d in devices:
            # The name alone fits the form; class, node and USB id are in the item's tooltip.
            self.device.addItem(d.info.identity.name, d.device_id)
            self.device.setItemData(
                self.device.count() - 1,
                f"{d.info.identity.name}\n{d.info.kind.value}, {d.info.path}, USB "
                f"{d.info.identity.usb_id}",
                Qt.ItemDataRole.ToolTipRole,
            )
        self._loading = False
        # Its minimum follows the names too (Qt refreshes only the size hint of a combo that
        # adjusts to its contents): the longest name is shown whole, the page scrolls first.
        self.device.setMinimumWidth(self.device.sizeHint().width())
        index = ids.index(current) if current in ids else 0
        if ids:
            self.device.setCurrentIndex(index)
            self._device_chosen()

    def _profile_saved(self, path: Any, profile: Profile) -> None:
        """A profile was saved (the wizard, or this panel): the devices it is for show and edit
        the saved values from now on, so an edit never pushes older values to the pipeline."""
        changed = [d for d, info in self._infos.items() if profile.matches(info)]
        for device_id in changed:
            self._profiles[device_id] = profile
        if self.device_id() in changed:
            code = self.axis_code()
            self._device_chosen()
            index = self.axis.findData(code) if code is not None else -1
            if index >= 0:
                self.axis.setCurrentIndex(index)

    def reload_profile(self, device_id: str, profile: Profile) -> None:
        """The device runs with `profile` now (the Mapping tab applied a role or an action):
        edit that one from now on, so a tuning change never puts an old role back; a staged
        change keeps its values with the axis's new role."""
        self._profiles[device_id] = profile
        for key, cfg in list(self._staged.items()):
            new = profile.axis(key[1]) if key[0] == device_id else None
            if new is not None:
                self._staged[key] = replace(cfg, role=new.role)
        if self.device_id() == device_id:
            code = self.axis_code()
            self._device_chosen()
            index = self.axis.findData(code) if code is not None else -1
            if index >= 0:
                self.axis.setCurrentIndex(index)

    def device_id(self) -> str | None:
        data = self.device.currentData()
        return None if data is None else str(data)

    def axis_code(self) -> int | None:
        data = self.axis.currentData()
        return None if data is None else int(data)

    def profile(self, device_id: str) -> Profile | None:
        """The profile as edited here (falls back to the pipeline's)."""
        if device_id not in self._profiles and self._core is not None:
            profile = self._core.pipeline.profile(device_id)
            if profile is not None:
                self._profiles[device_id] = profile
        return self._profiles.get(device_id)

    def current_config(self) -> AxisConfig | None:
        device_id, code = self.device_id(), self.axis_code()
        if device_id is None or code is None:
            return None
        profile = self.profile(device_id)
        return None if profile is None else profile.axis(code)

    def _device_chosen(self, *_: object) -> None:
        if self._loading:
            return
        device_id = self.device_id()
        profile = self.profile(device_id) if device_id else None
        self._loading = True
        self.axis.clear()
        info = self._infos.get(device_id) if device_id else None
        if profile is not None:
            # Only the axes the device has: a profile may describe axes (hats) this one lacks.
            present = (
                profile.axes.items()
                if info is None
                else ((code, cfg) for code, cfg in profile.axes.items() if code in info.axes)
            )
            used = sorted(present, key=lambda kv: (kv[1].role == ROLE_UNUSED, kv[0]))
            for code, cfg in used:
                self.axis.addItem(axis_label(code, cfg.role), code)
        self._loading = False
        self._set_enabled(profile is not None and self.axis.count() > 0)
        self._axis_chosen()

    def _axis_chosen(self, *_: object) -> None:
        if self._loading:
            return
        cfg = self.current_config()
        if cfg is None:
            return
        self._loading = True
        self.dead_zone.setValue(cfg.dead_zone * 100.0)
        self.end_dead_zone.setValue(cfg.end_dead_zone * 100.0)
        self.filter_type.setCurrentIndex(max(0, self.filter_type.findData(cfg.filter.type)))
        self.ema_cutoff.setValue(cfg.filter.cutoff_hz or 10.0)
        self.min_cutoff.setValue(cfg.filter.min_cutoff)
        self.beta.setValue(cfg.filter.beta)
        self.d_cutoff.setValue(cfg.filter.d_cutoff)
        self.curve_type.setCurrentIndex(max(0, self.curve_type.findData(cfg.curve.type)))
        self.expo.setValue(cfg.curve.expo)
        self.points.setText(" ".join(f"{x:g},{y:g}" for x, y in cfg.curve.points))
        self.invert.setChecked(cfg.invert)
        self._loading = False
        self._show_filter_fields(cfg.filter.type, cfg.curve.type)
        self._draw_curve(cfg)
        self.set_message(self._staged_text())

    def _set_enabled(self, enabled: bool) -> None:
        self._editable = enabled
        for w in (self.axis, self.dead_zone, self.end_dead_zone, self.filter_type, self.curve_type):
            w.setEnabled(enabled)
        for w in (self.invert, self.save_button):
            w.setEnabled(enabled)
        self._show_filter_fields(self.filter_kind(), self.curve_kind())

    def _show_filter_fields(self, filter_type: str, curve_type: str) -> None:
        """Only the chosen filter's and curve's fields are enabled (and none without an axis)."""
        on = self._editable
        self.ema_cutoff.setEnabled(on and filter_type == "ema")
        for box in (self.min_cutoff, self.beta, self.d_cutoff):
            box.setEnabled(on and filter_type == "one_euro")
        self.expo.setEnabled(on and curve_type == "expo")
        self.points.setEnabled(on and curve_type == "points")

    def filter_kind(self) -> str:
        return str(self.filter_type.currentData() or "none")

    def curve_kind(self) -> str:
        return str(self.curve_type.currentData() or "linear")

    # ------------------------------------------------------------------ edits
    def edited_config(self) -> AxisConfig:
        """The form as an AxisConfig (ValueError on unreadable curve points)."""
        base = self.current_config() or AxisConfig()
        kind = self.filter_kind()
        if kind == "ema":
            filt = FilterConfig(type="ema", cutoff_hz=self.ema_cutoff.value())
        elif kind == "one_euro":
            filt = FilterConfig(
                type="one_euro",
                min_cutoff=self.min_cutoff.value(),
                beta=self.beta.value(),
                d_cutoff=self.d_cutoff.value(),
            )
        else:
            filt = FilterConfig()
        curve_kind = self.curve_kind()
        if curve_kind == "expo":
            curve = CurveConfig(type="expo", expo=self.expo.value())
        elif curve_kind == "points":
            curve = CurveConfig(type="points", points=parse_points(self.points.text()))
        else:
            curve = CurveConfig()
        return replace(
            base,
            dead_zone=round(self.dead_zone.value() / 100.0, 6),
            end_dead_zone=round(self.end_dead_zone.value() / 100.0, 6),
            filter=filt,
            curve=curve,
            invert=self.invert.isChecked(),
        )

    def _edited(self, *_: object) -> None:
        if self._loading:
            return
        device_id, code = self.device_id(), self.axis_code()
        profile = self.profile(device_id) if device_id else None
        if profile is None or code is None:
            return
        self._show_filter_fields(self.filter_kind(), self.curve_kind())
        try:
            cfg = self.edited_config()
            candidate = profile.with_axis(code, cfg)
            parse_profile(profile_to_dict(candidate), f"profile '{profile.name}'")
        except ValueError as exc:
            self.set_message(str(exc))
            return
        except ProfileError as exc:
            self.set_message("\n".join(exc.problems))
            return
        running = self.running_config(device_id, code)
        if self._armed and running is not None:
            edit = classify(running, cfg)
            if edit.kind == STRUCTURAL:
                # Refused: the form goes back to what it was (in use, or staged).
                self._axis_chosen()
                self.set_message(
                    f"Refused while the vehicle is armed: {edit.words} can reverse, remove or "
                    "re-assign this control in flight. Land and disarm first."
                )
                return
            self._profiles[device_id] = candidate
            if edit.kind == DEGREE:
                self._staged[(device_id, code)] = cfg
            else:
                self._staged.pop((device_id, code), None)  # back to what is in use
            self._show_staged_buttons()
            self._draw_curve(cfg)
            self.set_message(self._staged_text())
            return
        self._profiles[device_id] = candidate
        self._staged.pop((device_id, code), None)
        self._show_staged_buttons()
        self.set_message("")
        self._draw_curve(cfg)
        self.config_changed.emit(device_id, code, cfg)

    # ------------------------------------------------------------------ in flight
    def set_armed(self, armed: bool) -> None:
        """The vehicle's armed state (its heartbeat; a stale "armed" counts as armed): armed,
        changes are refused or staged; disarmed, live. Staged changes wait for Apply either way."""
        if armed == self._armed:
            return
        self._armed = armed
        if self.device_id() is not None:
            self.set_message(self._staged_text())

    def armed(self) -> bool:
        return self._armed

    def running_config(self, device_id: str | None, code: int | None) -> AxisConfig | None:
        """The axis's settings the pipeline runs with now (None without a core or axis)."""
        if device_id is None or code is None or self._core is None:
            return None
        profile = self._core.pipeline.profile(device_id)
        return None if profile is None else profile.axis(code)

    def staged(self) -> dict[tuple[str, int], AxisConfig]:
        return dict(self._staged)

    def _staged_text(self) -> str:
        key = (self.device_id(), self.axis_code())
        cfg = self._staged.get(key) if None not in key else None
        running = self.running_config(*key) if cfg is not None else None
        if cfg is None or running is None:
            return (
                "Armed: a change of degree waits for Apply; invert and curve type are refused."
                if self._armed
                else ""
            )
        return (
            f"Staged: {classify(running, cfg).words}. Apply change puts it into the pipeline "
            "(dashed: the curve in use)."
        )

    def _show_staged_buttons(self) -> None:
        pending = bool(self._staged)
        self.apply_button.setEnabled(pending)
        self.discard_button.setEnabled(pending)

    def apply_staged(self) -> None:
        """Put every staged change into the pipeline now (refused if one became structural)."""
        applied = []
        for (device_id, code), cfg in list(self._staged.items()):
            running = self.running_config(device_id, code)
            if running is not None and self._armed and classify(running, cfg).kind == STRUCTURAL:
                continue
            del self._staged[(device_id, code)]
            applied.append(classify(running, cfg).words if running is not None else "change")
            self.config_changed.emit(device_id, code, cfg)
        self._show_staged_buttons()
        cfg = self.current_config()
        if cfg is not None:
            self._draw_curve(cfg)
        self.set_message(f"Applied: {'; '.join(applied)}." if applied else "")

    def discard_staged(self) -> None:
        """Drop the staged changes: the form shows the settings in use again."""
        for device_id, code in list(self._staged):
            running = self.running_config(device_id, code)
            profile = self._profiles.get(device_id)
            if running is not None and profile is not None:
                self._profiles[device_id] = profile.with_axis(code, running)
        self._staged.clear()
        self._show_staged_buttons()
        self._axis_chosen()

    def _draw_curve(self, cfg: AxisConfig) -> None:
        lo = 0.0 if cfg.one_sided else -1.0
        xs = np.linspace(lo, 1.0, CURVE_SAMPLES)
        self.identity_curve.setData(xs, xs)
        self.curve.setData(xs, response_curve(cfg, xs))
        key = (self.device_id(), self.axis_code())
        running = self.running_config(*key) if key in self._staged else None
        if running is not None:
            self.before_curve.setData(xs, response_curve(running, xs))
        else:
            self.before_curve.setData([], [])
        self.plot.setXRange(lo, 1.0, padding=0.02)
        self.plot.setYRange(lo, 1.0, padding=0.02)

    def curve_data(self) -> tuple[np.ndarray, np.ndarray]:
        x, y = self.curve.getData()
        return (np.asarray(x), np.asarray(y))

    def before_curve_data(self) -> tuple[np.ndarray, np.ndarray]:
        """The dashed curve in use under a staged change (empty when nothing is staged)."""
        x, y = self.before_curve.getData()
        if x is None:
            return (np.array([]), np.array([]))
        return (np.asarray(x), np.asarray(y))

    # ------------------------------------------------------------------ refresh and save
    def refresh(self, snap: Any) -> None:
        """Move the marker to where the axis is now (60 Hz; one setPos when it moved, no loops)."""
        if not self.isVisible():
            return
        device_id, code = self.device_id(), self.axis_code()
        value = snap.axes.get(device_id, {}).get(code) if device_id is not None else None
        info = self._infos.get(device_id) if device_id is not None else None
        axis = info.axes.get(code) if info is not None and code is not None else None
        cfg = self.current_config()
        if value is None or axis is None or cfg is None:
            self.marker.hide()
            return
        x, y = calibrated_input(axis, cfg, value.raw), value.final
        if (x, y) != self._marker_at:
            self._marker_at = (x, y)
            self.marker.setPos(x, y)
        self.marker.show()

    def marker_position(self) -> tuple[float, float] | None:
        """Where the live marker is drawn (device input, output), or None when it is hidden."""
        if not self.marker.isVisible():
            return None
        pos = self.marker.pos()
        return (pos.x(), pos.y())

    def save(self) -> None:
        device_id = self.device_id()
        profile = self.profile(device_id) if device_id else None
        if profile is None or self._core is None:
            return
        try:
            # The device's one user file (ProfileStore.user_path_for), shared with the wizard.
            path = self._core.profiles.save_user_profile(profile)
        except ProfileError as exc:
            self.set_message("\n".join(exc.problems))
            return
        self.set_message(f"saved {path}")
        self.profile_saved.emit(path)
