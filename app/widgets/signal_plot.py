"""Live time plot of one control: the noisy input against what the pipeline made of it.

pyqtgraph curves fed from a fixed-size numpy ring buffer holding the last N seconds; the x axis
is "seconds ago", so the view range never changes and nothing rescales or flickers. One
`append` per GUI tick and one `setData` per curve: no per-sample Python work.

The refresh runs on the GUI thread and holds the GIL the control core's input thread needs, so
the plot is built to cost little: the view's ranges are fixed once (auto-range off, so pyqtgraph
never scans the data for bounds), the curves are bare `PlotCurveItem`s fed numpy arrays with the
finite check skipped (the ring buffer holds only finite floats), and the trace is drawn without
antialiasing. It must never rescale per frame or loop over samples in Python.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Signal
from PySide6.QtWidgets import QComboBox, QHBoxLayout, QLabel, QVBoxLayout, QWidget

from app.core.types import ONE_SIDED_ROLES, ROLES
from app.widgets import theme
from app.widgets.plot_cache import cache_static_items
from app.widgets.ring_buffer import RingBuffer

SAMPLES_PER_SECOND = 60  # the GUI tick rate: one live sample per refresh
MAX_POINTS = 2000  # playback windows are decimated to this many points per curve


class SignalPlot(QWidget):
    axis_changed = Signal(str)

    def __init__(
        self,
        seconds: float = 10.0,
        roles: Sequence[str] = ROLES,
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self._seconds = seconds
        self.buffer = RingBuffer(int(seconds * SAMPLES_PER_SECOND * 1.5) + 2, channels=2)
        self._appended = 0  # counts changes to the buffer: redraw() skips an unchanged one
        self._last_t: float | None = None
        self._drawn: tuple | None = None
        self.chooser = QComboBox()
        self.chooser.addItems(list(roles))
        self.chooser.currentTextChanged.connect(self._on_axis_changed)
        # No context menu, and none built: creating a ViewBox menu and then dropping it can
        # crash in pyqtgraph while another window's views are being torn down.
        self.plot = pg.PlotWidget(background=theme.BACKGROUND, enableMenu=False)
        self.plot.setMouseEnabled(x=False, y=False)
        self.plot.hideButtons()
        self.plot.showGrid(x=True, y=True, alpha=0.25)
        self.plot.setLabel("bottom", "seconds ago")
        self.plot.setAntialiasing(False)
        view = self.plot.getPlotItem().getViewBox()
        view.disableAutoRange()
        view.setDefaultPadding(0.0)
        self.plot.setXRange(-seconds, 0, padding=0)
        legend = self.plot.addLegend(offset=(10, 5), labelTextColor=theme.TEXT)
        self.raw_curve = pg.PlotCurveItem(
            pen=pg.mkPen(theme.RAW, width=1), antialias=False, skipFiniteCheck=True
        )
        self.filtered_curve = pg.PlotCurveItem(
            pen=pg.mkPen(theme.FILTERED, width=2), antialias=False, skipFiniteCheck=True
        )
        for curve, name in (
            (self.raw_curve, "input (normalised)"),
            (self.filtered_curve, "output (filtered, shaped)"),
        ):
            self.plot.addItem(curve)
            legend.addItem(curve, name)
        self._set_y_range(self.axis())
        # Axes, grid and legend are blitted from pixmaps; only the two traces paint per frame.
        cache_static_items(self.plot)
        top = QHBoxLayout()
        top.addWidget(QLabel("Signal:"))
        top.addWidget(self.chooser)
        top.addStretch(1)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addLayout(top)
        layout.addWidget(self.plot, 1)

    def axis(self) -> str:
        return self.chooser.currentText()

    def set_axis(self, role: str) -> None:
        if self.chooser.findText(role) >= 0:
            self.chooser.setCurrentText(role)

    def seconds(self) -> float:
        return self._seconds

    def _on_axis_changed(self, role: str) -> None:
        self.buffer.clear()
        self._appended += 1
        self._last_t = None
        self._drawn = None
        self._set_y_range(role)
        self.axis_changed.emit(role)

    def _set_y_range(self, role: str) -> None:
        if role in ONE_SIDED_ROLES:
            self.plot.setYRange(-0.05, 1.05, padding=0)
        else:
            self.plot.setYRange(-1.05, 1.05, padding=0)

    def clear(self) -> None:
        self.buffer.clear()
        self._appended += 1
        self._last_t = None
        self._drawn = None
        empty = np.empty(0)
        self.raw_curve.setData(empty, empty, skipFiniteCheck=True)
        self.filtered_curve.setData(empty, empty, skipFiniteCheck=True)

    def append(self, t_s: float, raw: float, filtered: float) -> None:
        """One live sample; the same time again (the same snapshot) adds nothing."""
        if t_s == self._last_t:
            return
        self._last_t = t_s
        self.buffer.append(t_s, raw, filtered)
        self._appended += 1

    def extend(self, t_s: np.ndarray, raw: np.ndarray, filtered: np.ndarray) -> None:
        self.buffer.extend(np.asarray(t_s, dtype=float), np.vstack([raw, filtered]))
        self._appended += 1

    def redraw(self, now_s: float | None = None) -> None:
        """Push the buffer to the curves, x relative to `now_s` (default: newest sample)."""
        if len(self.buffer) == 0:
            return
        key = (self._appended, now_s)
        if key == self._drawn:
            return  # no new sample and the same "now": the same picture, no setData
        self._drawn = key
        t, values = self.buffer.ordered()
        ref = t[-1] if now_s is None else now_s
        x = t - ref
        keep = x >= -self._seconds
        self.raw_curve.setData(x[keep], values[0][keep], skipFiniteCheck=True)
        self.filtered_curve.setData(x[keep], values[1][keep], skipFiniteCheck=True)

    def show_window(self, x: np.ndarray, raw: np.ndarray, filtered: np.ndarray) -> None:
        """Show given samples directly (playback): x in seconds relative to now (<= 0)."""
        step = max(1, len(x) // MAX_POINTS)
        # the playback window has NaN already replaced (LogPlayback.window), so no finite check
        self.raw_curve.setData(x[::step], raw[::step], skipFiniteCheck=True)
        self.filtered_curve.setData(x[::step], filtered[::step], skipFiniteCheck=True)
