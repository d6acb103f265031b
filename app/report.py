"""PNG report of one session log: raw vs filtered traces per control, the vehicle's altitude
with its armed state and the story's events marked (link lost / regained, vehicle changed, arm
requested / refused / armed, vehicle-side disarm, failsafe, e-stop), latency histogram, safety
state timeline. Drawn with QPainter on a QImage, so it runs offscreen (QT_QPA_PLATFORM=offscreen)
with no window and no display.

Offline only (the `analyze --report` command); never imported by app/core or the control path.
It lives in `app/`, not next to the analysis in `app/core/logs/`, because drawing needs QtGui
and `app/core` never imports Qt (the headless bridge runs without it).
Long logs are reduced to a min/max envelope per pixel column in numpy, so spikes stay visible
and drawing cost depends on the picture size, not the log length.
Labels never overlap: each is measured with the font's metrics and placed by `place_labels`
(the next free row, or left out when none is free); every text drawn is recorded with its
rectangle (`render_report(..., drawn=[...])`), which is how the tests check it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from PySide6.QtCore import QBuffer, QByteArray, QIODevice, QPointF, QRectF, Qt
from PySide6.QtGui import (
    QColor,
    QFont,
    QFontMetricsF,
    QGuiApplication,
    QImage,
    QPainter,
    QPen,
    QPolygonF,
)

from app.core import untrusted
from app.core.logs.analysis import MAX_ABS_TIME_S, LogAnalysis, LogData, LogEvent
from app.core.text import printable
from app.core.types import ONE_SIDED_ROLES, ROLES

MARGIN_LEFT = 70
MARGIN_RIGHT = 20
TITLE_HEIGHT = 56
TRACE_HEIGHT = 150
HIST_HEIGHT = 200
TIMELINE_HEIGHT = 70
VEHICLE_HEIGHT = 245  # label rows for the events, then the altitude plot
EVENT_LABEL_ROWS = 5
LABEL_ROW_H = 15
GAP = 34

BACKGROUND = QColor("#ffffff")
GRID = QColor("#dddddd")
TEXT = QColor("#202020")
NORM_COLOUR = QColor("#f08c00")  # unfiltered (calibrated raw)
FINAL_COLOUR = QColor("#1c6dd0")  # after dead zone, filter, curve
STATE_COLOURS = {
    "DISENGAGED": QColor("#9e9e9e"),
    "ENGAGED": QColor("#2e9e44"),
    "ESTOP": QColor("#d32f2f"),
    "FAILSAFE": QColor("#f57c00"),
}
ALT_COLOUR = QColor("#37474f")
ARMED_FILL = QColor("#ffd8d8")
ARMED_TEXT = QColor("#c62828")
# The story's events on the altitude plot: kind -> (label, colour).
STORY_MARKS: dict[str, tuple[str, QColor]] = {
    "link_lost": ("link lost", QColor("#d32f2f")),
    "link_up": ("link up", QColor("#2e7d32")),
    "vehicle_changed": ("vehicle changed", QColor("#6a1b9a")),
    "arm_requested": ("arm asked", QColor("#1565c0")),
    "arm_refused": ("arm refused", QColor("#ad1457")),
    "armed": ("armed", QColor("#1565c0")),
    "vehicle_disarmed": ("disarmed by vehicle", QColor("#5d4037")),
    "failsafe": ("failsafe", QColor("#f57c00")),
    "failsafe_end": ("failsafe over", QColor("#f57c00")),
    "estop": ("E-STOP", QColor("#d32f2f")),
    "estop_confirmed": ("e-stop confirmed", QColor("#d32f2f")),
}


class ReportError(Exception):
    """The report could not be drawn or saved; the message names the file."""


def _ensure_gui_app() -> None:
    # Text needs a Qt application (fonts); reuse one if the caller (GUI, pytest-qt) has it. A
    # QApplication, not a QGuiApplication: widgets created later in the same process need one.
    if QGuiApplication.instance() is None:
        from PySide6.QtWidgets import QApplication

        QApplication(["motion-cockpit-report"])


def envelope(
    t: np.ndarray, y: np.ndarray, t0: float, t1: float, columns: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel column: (column index, min, max) of the finite samples falling into it."""
    keep = np.isfinite(y) & np.isfinite(t)
    t, y = t[keep], y[keep]
    if len(t) == 0 or columns < 1:
        empty = np.zeros(0)
        return empty.astype(int), empty, empty
    span = max(t1 - t0, 1e-9)
    col = np.clip(((t - t0) / span * (columns - 1)).astype(int), 0, columns - 1)
    lo = np.full(columns, np.inf)
    hi = np.full(columns, -np.inf)
    np.minimum.at(lo, col, y)
    np.maximum.at(hi, col, y)
    used = np.isfinite(lo)
    return np.nonzero(used)[0], lo[used], hi[used]


def place_labels(
    labels: list[tuple[str, float]],
    metrics: QFontMetricsF,
    area: QRectF,
    taken: list[QRectF] | None = None,
) -> list[tuple[str, QRectF]]:
    """Rectangles for labels anchored at x (left edge at x + 3, or right edge at x - 3 when it
    would leave `area`), each on the first row of `area` (rows of the font's height, top down)
    where it overlaps no rectangle in `taken` or placed before it. A label with no free row is
    left out. Pure layout: returns (text, rect), rect.top() is the row's top."""
    placed: list[tuple[str, QRectF]] = []
    occupied = list(taken or [])
    row_h = max(metrics.height(), 1.0)
    rows = max(int(area.height() // row_h), 1)
    for text, x in labels:
        w = metrics.horizontalAdvance(text)
        left = x + 3 if x + 3 + w <= area.right() else x - 3 - w
        left = min(max(left, area.left()), max(area.right() - w, area.left()))
        for row in range(rows):
            rect = QRectF(left, area.top() + row * row_h, w, row_h)
            if not any(rect.intersects(other) for other in occupied):
                placed.append((text, rect))
                occupied.append(rect)
                break
    return placed


class _Painter:
    def __init__(self, image: QImage, drawn: list[tuple[str, str, QRectF]] | None = None) -> None:
        self.image = image
        self.p = QPainter(image)
        self.p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        self.font = QFont()
        self.font.setPixelSize(12)
        self.p.setFont(self.font)
        self.section = ""
        self.drawn = drawn if drawn is not None else []

    def metrics(self, size: int = 12) -> QFontMetricsF:
        font = QFont(self.font)
        font.setPixelSize(size)
        return QFontMetricsF(font)

    def text(self, x: float, y: float, s: str, colour: QColor = TEXT, size: int = 12) -> None:
        """`s` with its baseline at y; its rectangle is recorded in `drawn`."""
        if size != self.font.pixelSize():
            font = QFont(self.font)
            font.setPixelSize(size)
            self.p.setFont(font)
        metrics = QFontMetricsF(self.p.font())
        rect = QRectF(x, y - metrics.ascent(), metrics.horizontalAdvance(s), metrics.height())
        self.drawn.append((self.section, s, rect))
        self.p.setPen(colour)
        self.p.drawText(QPointF(x, y), s)
        if size != self.font.pixelSize():
            self.p.setFont(self.font)

    def text_in(self, rect: QRectF, s: str, colour: QColor = TEXT, size: int = 12) -> None:
        """`s` in a rectangle from `place_labels` (its top = the row's top)."""
        self.text(rect.left(), rect.top() + self.metrics(size).ascent(), s, colour, size)

    def frame(self, rect: QRectF) -> None:
        self.p.setPen(QPen(GRID, 1))
        self.p.setBrush(Qt.BrushStyle.NoBrush)
        self.p.drawRect(rect)

    def hline(self, rect: QRectF, y: float) -> None:
        self.p.setPen(QPen(GRID, 1, Qt.PenStyle.DashLine))
        self.p.drawLine(QPointF(rect.left(), y), QPointF(rect.right(), y))

    def trace(
        self,
        rect: QRectF,
        t: np.ndarray,
        y: np.ndarray,
        t_range: tuple[float, float],
        y_range: tuple[float, float],
        colour: QColor,
    ) -> None:
        cols, lo, hi = envelope(t, y, t_range[0], t_range[1], int(rect.width()))
        if len(cols) == 0:
            return
        y0, y1 = y_range
        scale = rect.height() / (y1 - y0)

        def to_y(v: np.ndarray) -> np.ndarray:
            return rect.bottom() - (np.clip(v, y0, y1) - y0) * scale

        xs = rect.left() + cols
        ys_lo, ys_hi = to_y(lo), to_y(hi)
        polygon = QPolygonF()
        for x, a, b in zip(xs.tolist(), ys_lo.tolist(), ys_hi.tolist(), strict=True):
            polygon.append(QPointF(x, a))
            if b != a:
                polygon.append(QPointF(x, b))
        self.p.setPen(QPen(colour, 1.2))
        self.p.drawPolyline(polygon)

    def end(self) -> None:
        self.p.end()


def nice_step(span: float, target: int = 5) -> float:
    """A 1-2-5 step (…, 0.5, 1, 2, 5, 10, 20, …) giving about `target` intervals over `span`."""
    span = abs(span)
    if not math.isfinite(span) or span <= 0:
        return 1.0
    target = max(target, 1)
    magnitude = 10 ** math.floor(math.log10(span / target))
    # the candidate whose interval count is nearest the target (a tie takes the larger step)
    return min((m * magnitude for m in (10, 5, 2, 1)), key=lambda step: abs(span / step - target))


def nice_ticks(lo: float, hi: float, target: int = 5) -> list[float]:
    """Tick values at multiples of a 1-2-5 step within [lo, hi] (both ends included when they
    fall on a multiple): 0..1237 → 0, 200, 400, …, 1200. Float noise is rounded away, so the
    labels read 0.3, not 0.30000000000000004."""
    if hi < lo:
        lo, hi = hi, lo
    step = nice_step(hi - lo, target)
    decimals = max(0, -math.floor(math.log10(step))) + 1
    first = math.ceil(lo / step - 1e-9)
    last = math.floor(hi / step + 1e-9)
    if last - first > 100:  # far from zero, float steps cannot be told apart: the ends only
        return [lo, hi]
    return [round(i * step, decimals) + 0.0 for i in range(first, last + 1)]


def _tick_labels(
    painter: _Painter, ticks: list[tuple[float, str]], baseline: float, rect: QRectF
) -> None:
    """Labels centred under their ticks, kept inside [rect.left, rect.right]; a label that
    would touch the one before it is left out (its tick stays)."""
    metrics = painter.metrics()
    last_right = -math.inf
    for x, label in ticks:
        w = metrics.horizontalAdvance(label)
        left = min(max(x - w / 2, rect.left()), rect.right() - w)
        if left < last_right + 4:
            continue
        painter.text(left, baseline, label)
        last_right = left + w


def _time_axis(painter: _Painter, rect: QRectF, t0: float, t1: float) -> None:
    span = max(t1 - t0, 1e-9)
    ticks = []
    for tick in nice_ticks(t0, t1, target=8):
        x = rect.left() + (tick - t0) / span * rect.width()
        painter.p.setPen(QPen(GRID, 1))
        painter.p.drawLine(QPointF(x, rect.top()), QPointF(x, rect.bottom()))
        ticks.append((x, f"{tick:g}"))
    _tick_labels(painter, ticks, rect.bottom() + 14, rect)


def render_report(
    data: LogData,
    analysis: LogAnalysis,
    path: Path,
    *,
    width: int = 1600,
    drawn: list[tuple[str, str, QRectF]] | None = None,
) -> Path:
    """Draw the report for `data` / `analysis` into the PNG `path` and return it. `drawn`, if
    given, receives (section, text, rectangle) for every text drawn.

    Raises ReportError when there is nothing to draw or the file cannot be written."""
    path = Path(path)
    roles = [
        role
        for role in ROLES
        if np.isfinite(data.column(f"{role}_norm")).any()
        or np.isfinite(data.column(f"{role}_raw")).any()
    ]
    if data.frames == 0:
        raise ReportError(f"{path}: nothing to draw — {data.path} has no readable frame rows")
    t_all = np.concatenate([data.t_s, np.array([e.t_s for e in data.events], dtype=float)])
    if not np.isfinite(t_all).all() or float(np.max(np.abs(t_all))) > MAX_ABS_TIME_S:
        # The reader keeps times within ±MAX_ABS_TIME_S; data built elsewhere must too, as
        # pixel positions from such times overflow what QPainter can draw.
        raise ReportError(f"{path}: times in {data.path} are not within ±{MAX_ABS_TIME_S:g} s")
    _ensure_gui_app()
    height = (
        TITLE_HEIGHT
        + len(roles) * (TRACE_HEIGHT + GAP)
        + VEHICLE_HEIGHT
        + GAP
        + HIST_HEIGHT
        + GAP
        + 8
        + TIMELINE_HEIGHT
        + GAP
        + 10
    )
    image = QImage(width, height, QImage.Format.Format_RGB32)
    image.fill(BACKGROUND)
    painter = _Painter(image, drawn)
    painter.section = "title"
    plot_w = width - MARGIN_LEFT - MARGIN_RIGHT
    t = data.t_s
    t0, t1 = float(np.min(t)), float(np.max(t))
    if t1 <= t0:
        t1 = t0 + 1.0
    lat = analysis.latency_us
    painter.text(MARGIN_LEFT, 22, f"Session {data.path.name}", size=16)
    painter.text(
        MARGIN_LEFT,
        44,
        f"{analysis.frames} frames over {analysis.duration_s:.1f} s, {analysis.sent} sent; "
        f"latency p50 {_fmt(lat['p50'])} / p95 {_fmt(lat['p95'])} / p99 {_fmt(lat['p99'])} µs; "
        f"{analysis.estops} e-stops, {analysis.failsafes} failsafes, "
        f"{analysis.story.link_losses} link losses, {analysis.story.arm_refusals} arm refusals"
        + (f"; {len(analysis.warnings)} warnings" if analysis.warnings else ""),
    )
    y = TITLE_HEIGHT
    for role in roles:
        painter.section = f"trace:{role}"
        rect = QRectF(MARGIN_LEFT, y + 18, plot_w, TRACE_HEIGHT - 18)
        one_sided = role in ONE_SIDED_ROLES
        y_range = (0.0, 1.0) if one_sided else (-1.0, 1.0)
        painter.text(MARGIN_LEFT, y + 12, role, size=13)
        painter.text(MARGIN_LEFT + 140, y + 12, "■ raw (normalised, unfiltered)", NORM_COLOUR)
        painter.text(MARGIN_LEFT + 360, y + 12, "■ final (dead zone, filter, curve)", FINAL_COLOUR)
        painter.frame(rect)
        _time_axis(painter, rect, t0, t1)
        painter.hline(rect, rect.center().y())  # 0 for centred controls, 0.5 for one-sided
        painter.text(8, rect.top() + 10, f"{y_range[1]:g}")
        painter.text(8, rect.bottom(), f"{y_range[0]:g}")
        painter.trace(rect, t, data.column(f"{role}_norm"), (t0, t1), y_range, NORM_COLOUR)
        painter.trace(rect, t, data.column(f"{role}_final"), (t0, t1), y_range, FINAL_COLOUR)
        y += TRACE_HEIGHT + GAP
    painter.section = "vehicle"
    _vehicle_story(painter, data, QRectF(MARGIN_LEFT, y + 18, plot_w, VEHICLE_HEIGHT - 18), t0, t1)
    y += VEHICLE_HEIGHT + GAP
    painter.section = "histogram"
    _latency_histogram(painter, data, analysis, QRectF(MARGIN_LEFT, y + 18, plot_w, HIST_HEIGHT))
    y += HIST_HEIGHT + GAP + 8  # room for the axis labels under the bars
    painter.section = "timeline"
    _state_timeline(
        painter, data, QRectF(MARGIN_LEFT, y + 18, plot_w, TIMELINE_HEIGHT - 18), t0, t1
    )
    painter.end()
    return _save_png(image, path)


def _save_png(image: QImage, path: Path) -> Path:
    """Encode in memory, then write through `untrusted.write_regular_file`: a FIFO, a device or
    a folder named as the report is refused unopened (Qt's own save would block on a FIFO)."""
    encoded = QByteArray()
    buffer = QBuffer(encoded)
    buffer.open(QIODevice.OpenModeFlag.WriteOnly)
    ok = image.save(buffer, "PNG")
    buffer.close()
    if not ok:
        raise ReportError(f"{untrusted.short_path(path)}: could not encode the PNG")
    try:
        return untrusted.write_regular_file(path, bytes(encoded.data()))
    except untrusted.UntrustedInputError as exc:
        raise ReportError(f"{untrusted.short_path(path)}: {exc.message}") from None
    except OSError as exc:
        raise ReportError(
            f"{untrusted.short_path(path)}: cannot write: {untrusted.os_error_text(exc)}"
        ) from None


def _fmt(value: float | int | None) -> str:
    return "-" if value is None else f"{value:.0f}"


def _latency_histogram(
    painter: _Painter, data: LogData, analysis: LogAnalysis, rect: QRectF
) -> None:
    painter.text(rect.left(), rect.top() - 6, "event → datagram latency (µs), sent frames", size=13)
    painter.frame(rect)
    outcomes = data.text.get("outcome", [])
    latency = data.column("latency_us")
    mask = np.array([o == "sent" for o in outcomes], dtype=bool)
    values = latency[mask] if len(mask) == len(latency) else latency
    values = values[np.isfinite(values)]
    if len(values) == 0:
        painter.text(rect.left() + 10, rect.center().y(), "no sent frames")
        return
    top = float(np.max(values))
    lat = analysis.latency_us
    if lat["p99"] is not None and top > 3 * float(lat["p99"]):
        top = 1.5 * float(lat["p99"])  # a few outliers must not squash the histogram flat
    top = max(top, 1.0)
    # The axis ends on a 1-2-5 tick, so the labels are round numbers (0, 200, 400 … µs).
    top = math.ceil(top / nice_step(top) - 1e-9) * nice_step(top)
    counts, _ = np.histogram(np.clip(values, 0, top), bins=60, range=(0.0, top))
    peak = max(int(counts.max()), 1)
    bar_w = rect.width() / len(counts)
    painter.p.setPen(Qt.PenStyle.NoPen)
    painter.p.setBrush(FINAL_COLOUR)
    for i, count in enumerate(counts.tolist()):
        h = count / peak * (rect.height() - 4)
        painter.p.drawRect(QRectF(rect.left() + i * bar_w, rect.bottom() - h, bar_w * 0.9, h))
    labels: list[tuple[str, float]] = [(f"peak {peak} frames per bin", rect.left() + 3)]
    for name in ("p50", "p95", "p99"):
        value = lat[name]
        if value is None:
            continue
        x = rect.left() + min(float(value) / top, 1.0) * rect.width()
        painter.p.setPen(QPen(STATE_COLOURS["ESTOP"], 1, Qt.PenStyle.DashLine))
        painter.p.drawLine(QPointF(x, rect.top()), QPointF(x, rect.bottom()))
        labels.append((f"{name} {float(value):.0f}", x))
    # Measured and placed row by row inside the plot: p50 / p95 / p99 close together (or near
    # the "peak" note) go on rows below one another instead of over each other.
    area = QRectF(rect.left() + 3, rect.top() + 3, rect.width() - 6, rect.height() - 6)
    for text, box in place_labels(labels, painter.metrics(), area):
        painter.p.setPen(Qt.PenStyle.NoPen)
        painter.p.setBrush(BACKGROUND)
        painter.p.drawRect(box)  # readable over the bars
        painter.text_in(box, text, TEXT if text.startswith("peak") else STATE_COLOURS["ESTOP"])
    ticks = []
    for tick in nice_ticks(0.0, top):
        x = rect.left() + tick / top * rect.width()
        painter.p.setPen(QPen(GRID, 1))
        painter.p.drawLine(QPointF(x, rect.bottom()), QPointF(x, rect.bottom() + 4))
        ticks.append((x, f"{tick:g}"))
    _tick_labels(painter, ticks, rect.bottom() + 16, rect)


def story_events(events: list[LogEvent]) -> list[LogEvent]:
    """The events the altitude plot marks (STORY_MARKS kinds), in time order."""
    return sorted((e for e in events if e.kind in STORY_MARKS), key=lambda e: e.t_s)


def _vehicle_story(painter: _Painter, data: LogData, rect: QRectF, t0: float, t1: float) -> None:
    """Altitude over time, armed stretches shaded, the story's events as marked lines with
    their labels on rows above the plot (placed so that none overlaps another)."""
    painter.text(
        rect.left(), rect.top() - 6, "vehicle: altitude (m), armed (shaded), events", size=13
    )
    label_area = QRectF(rect.left(), rect.top(), rect.width(), EVENT_LABEL_ROWS * LABEL_ROW_H)
    plot = QRectF(
        rect.left(), label_area.bottom() + 4, rect.width(), rect.height() - label_area.height() - 4
    )
    span = max(t1 - t0, 1e-9)

    def to_x(t: float) -> float:
        return min(max(plot.left() + (t - t0) / span * plot.width(), plot.left()), plot.right())

    armed = data.column("veh_armed")
    alt = data.column("veh_alt_m")
    t = data.t_s
    # Armed stretches: runs of veh_armed == 1, each to the next row's time.
    painter.p.setPen(Qt.PenStyle.NoPen)
    painter.p.setBrush(ARMED_FILL)
    on = armed == 1
    i = 0
    n = len(on)
    while i < n:
        if not on[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and on[j + 1]:
            j += 1
        end_t = float(t[j + 1]) if j + 1 < n else float(t[j])
        a, b = to_x(float(t[i])), to_x(end_t)
        painter.p.drawRect(QRectF(a, plot.top(), max(b - a, 1.0), plot.height()))
        i = j + 1
    painter.frame(plot)
    _time_axis(painter, plot, t0, t1)
    finite = alt[np.isfinite(alt)]
    if len(finite):
        lo = min(0.0, float(finite.min()))
        hi = max(float(finite.max()), lo + 1.0)
        hi += 0.05 * (hi - lo)
        for tick in nice_ticks(lo, hi, target=4):
            ty = plot.bottom() - (tick - lo) / (hi - lo) * plot.height()
            painter.hline(plot, ty)
            painter.text(8, ty + 4, f"{tick:g} m")
        painter.trace(plot, t, alt, (t0, t1), (lo, hi), ALT_COLOUR)
    else:
        painter.text(plot.left() + 10, plot.center().y(), "no vehicle telemetry in this log")
    marks = story_events(data.events)
    labels: list[tuple[str, float]] = []
    colours: dict[str, QColor] = {}
    for event in marks:
        name, colour = STORY_MARKS[event.kind]
        x = to_x(event.t_s)
        painter.p.setPen(QPen(colour, 1.2, Qt.PenStyle.DashLine))
        painter.p.drawLine(QPointF(x, label_area.top()), QPointF(x, plot.bottom()))
        text = f"{name} {event.t_s:.1f}s"
        labels.append((text, x))
        colours[text] = colour
    placed = place_labels(labels, painter.metrics(), label_area)
    for text, box in placed:
        painter.p.setPen(Qt.PenStyle.NoPen)
        painter.p.setBrush(BACKGROUND)
        painter.p.drawRect(box)  # the label reads over the marker lines of its neighbours
        painter.text_in(box, printable(text), colours[text])
    if len(placed) < len(labels):  # on the title's line, at the right
        note = f"{len(labels) - len(placed)} more events not labelled (see `analyze`)"
        w = painter.metrics().horizontalAdvance(note)
        painter.text(rect.right() - w, rect.top() - 6, note)
    painter.text(plot.left() + 4, plot.bottom() - 6, "■ armed", ARMED_TEXT)


def _state_timeline(painter: _Painter, data: LogData, rect: QRectF, t0: float, t1: float) -> None:
    painter.text(rect.left(), rect.top() - 6, "safety state (ticks: logged events)", size=13)
    states = data.text.get("safety", [])
    span = t1 - t0

    def to_x(t: float) -> float:
        # Clipped to the plot: an event far outside the frames' time range must not become a
        # coordinate QPainter cannot handle.
        x = rect.left() + (t - t0) / span * rect.width()
        return min(max(x, rect.left()), rect.right())

    if states:
        start_i = 0
        for i in range(1, len(states) + 1):
            if i < len(states) and states[i] == states[start_i]:
                continue
            a = to_x(float(data.t_s[start_i]))
            end_t = float(data.t_s[i]) if i < len(states) else t1
            b = to_x(end_t)
            colour = STATE_COLOURS.get(states[start_i], GRID)
            painter.p.setPen(Qt.PenStyle.NoPen)
            painter.p.setBrush(colour)
            painter.p.drawRect(QRectF(a, rect.top(), max(b - a, 1.0), rect.height()))
            start_i = i
    painter.p.setPen(QPen(TEXT, 1))
    for event in data.events:
        x = to_x(event.t_s)
        painter.p.drawLine(QPointF(x, rect.bottom()), QPointF(x, rect.bottom() + 6))
    painter.frame(rect)
    x = rect.left()
    for name, colour in STATE_COLOURS.items():
        painter.text(x, rect.bottom() + 20, f"■ {name}", colour)
        x += 120
