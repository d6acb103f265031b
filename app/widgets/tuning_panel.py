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

CURVE_SAMPLES = 201
MARKER_RADIUS_PX = 6.0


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

        self.device = QComboBox()
        self.axis = QComboBox()
        self.device.currentIndexChanged.connect(self._device_chosen)
        self.axis.currentIndexChanged.connect(self._axis_chosen)
        self.dead_zone = _spin(0.0, MAX_DEAD_ZONE, 0.01)
        self.end_dead_zone = _spin(0.0, 0.3, 0.01)
        self.filter_type = QComboBox()
        self.filter_type.addItems(list(FILTER_TYPES))
        self.ema_cutoff = _spin(0.1, 200.0, 1.0, 1, " Hz")
        self.min_cutoff = _spin(0.01, 100.0, 0.1, 2, " Hz")
        self.beta = _spin(0.0, 100.0, 0.01, 3)
        self.d_cutoff = _spin(0.01, 100.0, 0.1, 2, " Hz")
        self.curve_type = QComboBox()
        self.curve_type.addItems(list(CURVE_TYPES))
        self.expo = _spin(0.0, 1.0, 0.05)
        self.points = QLineEdit()
        self.points.setPlaceholderText("0,0 0.5,0.25 1,1")
        self.invert = QCheckBox("inverted")
        for box in (self.dead_zone, self.end_dead_zone, self.ema_cutoff, self.min_cutoff):
            box.valueChanged.connect(self._edited)
        for box in (self.beta, self.d_cutoff, self.expo):
            box.valueChanged.connect(self._edited)
        self.filter_type.currentTextChanged.connect(self._edited)
        self.curve_type.currentTextChanged.connect(self._edited)
        self.points.editingFinished.connect(self._edited)
        self.invert.toggled.connect(self._edited)

        self.save_button = QPushButton("Save profile")
        self.save_button.clicked.connect(self.save)
        self.message = QLabel()
        self.message.setWordWrap(True)

        self.plot = pg.PlotWidget(background=theme.BACKGROUND)
        self.plot.setMenuEnabled(False)
        self.plot.setMouseEnabled(x=False, y=False)
        self.plot.hideButtons()
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.setLabel("bottom", "device input (calibrated, before invert)")
        self.plot.setLabel("left", "output")
        self.plot.setMinimumWidth(180)
        self.identity_curve = self.plot.plot(
            pen=pg.mkPen(theme.GRID, width=1, style=Qt.PenStyle.DashLine)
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

        form = QFormLayout()
        form.addRow("Device", self.device)
        form.addRow("Axis", self.axis)
        form.addRow("Dead zone", self.dead_zone)
        form.addRow("End dead zone", self.end_dead_zone)
        form.addRow("Filter", self.filter_type)
        form.addRow("EMA cutoff", self.ema_cutoff)
        form.addRow("1€ min cutoff", self.min_cutoff)
        form.addRow("1€ beta", self.beta)
        form.addRow("1€ d cutoff", self.d_cutoff)
        form.addRow("Curve", self.curve_type)
        form.addRow("Expo", self.expo)
        form.addRow("Points", self.points)
        form.addRow("", self.invert)
        left = QVBoxLayout()
        left.addLayout(form)
        left.addWidget(self.save_button)
        left.addWidget(self.message)
        left.addStretch(1)
        layout = QHBoxLayout(self)
        layout.addLayout(left, 1)
        layout.addWidget(self.plot, 1)
        self._set_enabled(False)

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
            self.device.addItem(f"{d.info.identity.name} ({d.info.kind.value})", d.device_id)
        self._loading = False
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
        if profile is not None:
            used = sorted(profile.axes.items(), key=lambda kv: (kv[1].role == ROLE_UNUSED, kv[0]))
            for code, cfg in used:
                self.axis.addItem(f"{axis_name(code)} → {cfg.role}", code)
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
        self.dead_zone.setValue(cfg.dead_zone)
        self.end_dead_zone.setValue(cfg.end_dead_zone)
        self.filter_type.setCurrentText(cfg.filter.type)
        self.ema_cutoff.setValue(cfg.filter.cutoff_hz or 10.0)
        self.min_cutoff.setValue(cfg.filter.min_cutoff)
        self.beta.setValue(cfg.filter.beta)
        self.d_cutoff.setValue(cfg.filter.d_cutoff)
        self.curve_type.setCurrentText(cfg.curve.type)
        self.expo.setValue(cfg.curve.expo)
        self.points.setText(" ".join(f"{x:g},{y:g}" for x, y in cfg.curve.points))
        self.invert.setChecked(cfg.invert)
        self._loading = False
        self._show_filter_fields(cfg.filter.type, cfg.curve.type)
        self._draw_curve(cfg)
        self.message.setText("")

    def _set_enabled(self, enabled: bool) -> None:
        for w in (self.axis, self.dead_zone, self.end_dead_zone, self.filter_type, self.curve_type):
            w.setEnabled(enabled)
        for w in (self.invert, self.save_button, self.expo, self.points):
            w.setEnabled(enabled)

    def _show_filter_fields(self, filter_type: str, curve_type: str) -> None:
        self.ema_cutoff.setEnabled(filter_type == "ema")
        for box in (self.min_cutoff, self.beta, self.d_cutoff):
            box.setEnabled(filter_type == "one_euro")
        self.expo.setEnabled(curve_type == "expo")
        self.points.setEnabled(curve_type == "points")

    # ------------------------------------------------------------------ edits
    def edited_config(self) -> AxisConfig:
        """The form as an AxisConfig (ValueError on unreadable curve points)."""
        base = self.current_config() or AxisConfig()
        kind = self.filter_type.currentText()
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
        curve_kind = self.curve_type.currentText()
        if curve_kind == "expo":
            curve = CurveConfig(type="expo", expo=self.expo.value())
        elif curve_kind == "points":
            curve = CurveConfig(type="points", points=parse_points(self.points.text()))
        else:
            curve = CurveConfig()
        return replace(
            base,
            dead_zone=self.dead_zone.value(),
            end_dead_zone=self.end_dead_zone.value(),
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
        self._show_filter_fields(self.filter_type.currentText(), self.curve_type.currentText())
        try:
            cfg = self.edited_config()
            candidate = profile.with_axis(code, cfg)
            parse_profile(profile_to_dict(candidate), f"profile '{profile.name}'")
        except ValueError as exc:
            self.message.setText(str(exc))
            return
        except ProfileError as exc:
            self.message.setText("\n".join(exc.problems))
            return
        self._profiles[device_id] = candidate
        self.message.setText("")
        self._draw_curve(cfg)
        self.config_changed.emit(device_id, code, cfg)

    def _draw_curve(self, cfg: AxisConfig) -> None:
        lo = 0.0 if cfg.one_sided else -1.0
        xs = np.linspace(lo, 1.0, CURVE_SAMPLES)
        self.identity_curve.setData(xs, xs)
        self.curve.setData(xs, response_curve(cfg, xs))
        self.plot.setXRange(lo, 1.0, padding=0.02)
        self.plot.setYRange(lo, 1.0, padding=0.02)

    def curve_data(self) -> tuple[np.ndarray, np.ndarray]:
        x, y = self.curve.getData()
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
            self.message.setText("\n".join(exc.problems))
            return
        self.message.setText(f"saved {path}")
        self.profile_saved.emit(path)
