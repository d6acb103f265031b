"""MotionPanel: the motion platform at a glance — pose, drawn view, actuator bars, preset, Park.

The panel only shows a `MotionSnapshot` it is given (`update_snapshot`, called by the main
window's 60 Hz timer) and turns clicks into signals (`park_requested`, `resume_requested`,
`preset_changed(str)`); it computes no motion and never talks to the output directly. Text and
bars are only touched when their shown value changes, and the drawn view is re-rendered only when
the pose moved visibly, so nothing flickers and an idle panel costs nothing.
"""

from __future__ import annotations

import math

from PySide6.QtCore import QPointF, Qt, Signal
from PySide6.QtGui import QColor, QFont, QPainter, QPen, QPixmap
from PySide6.QtWidgets import (
    QComboBox,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QProgressBar,
    QPushButton,
    QSizePolicy,
    QVBoxLayout,
    QWidget,
)

from app.core.motion.output import MotionSnapshot
from app.core.motion.pose import Pose
from app.core.motion.washout import PRESET_NAMES
from app.widgets.value_label import signed

_VIEW_W, _VIEW_H = 360, 150
_M_TO_PX = 400.0  # drawing scale: 0.1 m of travel = 40 px
_BG = "#101214"
_FG = "#f2f2f2"
_OK = "#3ddc84"
_WARN = "#ffb300"
_STOP = "#ff4d4d"
_STYLE = f"""
QWidget#MotionPanel {{ background: {_BG}; color: {_FG}; }}
QLabel {{ color: {_FG}; }}
QLabel[role="value"] {{ font-family: monospace; font-size: 20px; font-weight: 600; }}
QLabel[role="name"] {{ color: #b0b8c0; font-size: 14px; }}
QLabel#status {{ font-size: 22px; font-weight: 700; padding: 4px 10px; border-radius: 4px; }}
QLabel#footer {{ color: #b0b8c0; font-family: monospace; font-size: 13px; }}
QPushButton {{ font-size: 16px; font-weight: 700; padding: 8px 18px; border-radius: 4px;
               color: {_FG}; background: #2a2f35; border: 1px solid #59636e; }}
QPushButton:disabled {{ color: #6b737c; background: #1b1f23; border-color: #2f353b; }}
QPushButton#park {{ background: #b00020; border-color: {_STOP}; }}
QPushButton#park:pressed {{ background: #7a0016; }}
QComboBox {{ font-size: 16px; padding: 4px 8px; color: {_FG}; background: #2a2f35;
             border: 1px solid #59636e; }}
QProgressBar {{ color: {_FG}; background: #22272c; border: 1px solid #59636e; border-radius: 3px;
                font-family: monospace; font-size: 13px; text-align: center; min-height: 18px; }}
QProgressBar::chunk {{ background: #2f81f7; }}
"""

_POSE_ROWS = (
    ("surge", "Surge", "m"),
    ("sway", "Sway", "m"),
    ("heave", "Heave", "m"),
    ("roll", "Roll", "°"),
    ("pitch", "Pitch", "°"),
    ("yaw", "Yaw", "°"),
)


def format_pose_value(dof: str, value: float) -> str:
    """'+0.012 m' for translations, '+3.4 °' for angles (value in metres or radians)."""
    if dof in ("surge", "sway", "heave"):
        return f"{signed(value, 3)} m"
    return f"{signed(math.degrees(value), 1)} °"


def status_text(snapshot: MotionSnapshot) -> tuple[str, str]:
    """The status line and its colour for a snapshot."""
    if not snapshot.parked:
        return "ACTIVE", _OK
    word = "PARKED" if snapshot.at_neutral else "PARKING"
    reason = f" — {snapshot.reason}" if snapshot.reason else ""
    colour = _STOP if snapshot.estop else _WARN
    return f"{word}{reason}", colour


def render_pose_view(pose: Pose, width: int = _VIEW_W, height: int = _VIEW_H) -> QPixmap:
    """Side view (surge, heave, pitch; nose to the right) and rear view (sway, heave, roll)."""
    pixmap = QPixmap(width, height)
    pixmap.fill(QColor(_BG))
    painter = QPainter(pixmap)
    painter.setRenderHint(QPainter.RenderHint.Antialiasing)
    half = width / 2.0
    font = QFont()
    font.setPixelSize(13)
    painter.setFont(font)
    views = (
        ("side", pose.surge, pose.pitch),  # nose up = front (right) end up
        ("rear", pose.sway, -pose.roll),  # right side down = right end down
    )
    for i, (title, shift, angle) in enumerate(views):
        x0 = i * half
        cx = x0 + half / 2.0 + shift * _M_TO_PX
        base_y = height - 18.0
        cy = height * 0.55 - pose.heave * _M_TO_PX
        painter.setPen(QPen(QColor("#59636e"), 2))
        painter.drawLine(QPointF(x0 + 20, base_y), QPointF(x0 + half - 20, base_y))
        painter.drawLine(QPointF(x0 + half / 2.0, base_y), QPointF(x0 + half / 2.0, height * 0.55))
        arm = half * 0.35
        dx, dy = arm * math.cos(angle), arm * math.sin(angle)
        painter.setPen(QPen(QColor(_FG), 5, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap))
        painter.drawLine(QPointF(cx - dx, cy + dy), QPointF(cx + dx, cy - dy))
        if title == "side":  # a backrest at the rear end shows which way the seat faces
            painter.setPen(
                QPen(QColor("#2f81f7"), 4, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap)
            )
            bx, by = cx - dx, cy + dy
            painter.drawLine(
                QPointF(bx, by),
                QPointF(bx - 0.35 * arm * math.sin(angle), by - 0.35 * arm * math.cos(angle)),
            )
        painter.setPen(QColor("#b0b8c0"))
        painter.drawText(QPointF(x0 + 8, 16), title)
    painter.end()
    return pixmap


class MotionPanel(QWidget):
    """Shows a MotionSnapshot; emits operator requests as signals."""

    park_requested = Signal()
    resume_requested = Signal()
    preset_changed = Signal(str)

    def __init__(
        self, presets: tuple[str, ...] = PRESET_NAMES, parent: QWidget | None = None
    ) -> None:
        super().__init__(parent)
        self.setObjectName("MotionPanel")
        self.setAttribute(Qt.WidgetAttribute.WA_StyledBackground, True)
        self.setStyleSheet(_STYLE)
        self._view_key: tuple[int, ...] | None = None
        self._bars: list[QProgressBar] = []

        self.status_label = QLabel("PARKED")
        self.status_label.setObjectName("status")
        self.preset_combo = QComboBox()
        self.preset_combo.addItems(list(presets))
        self.preset_combo.setToolTip("Washout preset: how strongly vehicle motion is cued")
        self.park_button = QPushButton("PARK")
        self.park_button.setObjectName("park")
        self.park_button.setToolTip("Move the platform to neutral at the park speed and hold it")
        self.resume_button = QPushButton("Resume")
        self.resume_button.setToolTip("Leave park: motion fades in from neutral")

        top = QHBoxLayout()
        top.addWidget(self.status_label, 1)
        top.addWidget(QLabel("Preset"))
        top.addWidget(self.preset_combo)
        top.addWidget(self.resume_button)
        top.addWidget(self.park_button)

        grid = QGridLayout()
        self.value_labels: dict[str, QLabel] = {}
        for i, (dof, title, _unit) in enumerate(_POSE_ROWS):
            name = QLabel(title)
            name.setProperty("role", "name")
            value = QLabel(format_pose_value(dof, 0.0))
            value.setProperty("role", "value")
            value.setAlignment(Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignVCenter)
            row, col = i % 3, (i // 3) * 3  # column 2 is a gap between the two groups
            grid.addWidget(name, row, col)
            grid.addWidget(value, row, col + 1)
            self.value_labels[dof] = value

        grid.setColumnMinimumWidth(2, 16)
        grid.setHorizontalSpacing(10)

        self.view_label = QLabel()
        self.view_label.setFixedSize(_VIEW_W, _VIEW_H)
        self.view_label.setSizePolicy(QSizePolicy.Policy.Fixed, QSizePolicy.Policy.Fixed)

        self._bars_layout = QVBoxLayout()
        self._bars_layout.setSpacing(4)
        self.footer_label = QLabel("")
        self.footer_label.setObjectName("footer")
        self.footer_label.setWordWrap(True)

        # The drawn view under the numbers, not beside them: side by side they made the panel
        # (and so the middle column) too wide for three columns at 1440x900.
        middle = QVBoxLayout()
        middle.addLayout(grid)
        middle.addWidget(self.view_label, 0, Qt.AlignmentFlag.AlignLeft)
        layout = QVBoxLayout(self)
        layout.addLayout(top)
        layout.addLayout(middle)
        layout.addLayout(self._bars_layout)
        layout.addWidget(self.footer_label)
        layout.addStretch(1)
        # Each value as wide as its widest text, not more (measured in the panel's own style
        # sheet's font, so once the labels are its children): the panel's width sets the
        # middle column's, and a fixed 120 px each pushed 1440-pixel windows into compact.
        for dof, value in self.value_labels.items():
            value.ensurePolished()
            widest = "-0.999 m" if dof in ("surge", "sway", "heave") else "-180.0 °"
            value.setMinimumWidth(value.fontMetrics().horizontalAdvance(widest) + 8)

        self.park_button.clicked.connect(self.park_requested)
        self.resume_button.clicked.connect(self.resume_requested)
        self.preset_combo.currentTextChanged.connect(self._on_preset)
        self._status_colour = ""
        self._set_status("PARKED", _WARN)
        self._render(Pose())

    @property
    def actuator_bars(self) -> list[QProgressBar]:
        return list(self._bars)

    def update_snapshot(self, snapshot: MotionSnapshot) -> None:
        """Show a snapshot (cheap when nothing changed)."""
        self._set_status(*status_text(snapshot))
        for dof, label in self.value_labels.items():
            _set_text(label, format_pose_value(dof, getattr(snapshot.pose, dof)))
        self._render(snapshot.pose)
        self._show_actuators(snapshot.actuators)
        if snapshot.preset and snapshot.preset != self.preset_combo.currentText():
            index = self.preset_combo.findText(snapshot.preset)
            if index >= 0:
                self.preset_combo.blockSignals(True)
                self.preset_combo.setCurrentIndex(index)
                self.preset_combo.blockSignals(False)
        self.resume_button.setEnabled(snapshot.parked)
        footer = (
            f"{snapshot.platform}  →  {snapshot.sink or 'no output'}   "
            f"packets {snapshot.packets_sent}   errors {snapshot.errors}"
        )
        if snapshot.workspace_scale < 1.0:
            footer += f"   workspace scale {snapshot.workspace_scale:.2f}"
        if snapshot.actuator_clamps:
            footer += f"   clamped {snapshot.actuator_clamps}"
        if snapshot.last_error:
            footer += f"\nlast error: {snapshot.last_error}"
        _set_text(self.footer_label, footer)

    def _on_preset(self, name: str) -> None:
        if name:
            self.preset_changed.emit(name)

    def _set_status(self, text: str, colour: str) -> None:
        _set_text(self.status_label, text)
        if colour != self._status_colour:
            self._status_colour = colour
            self.status_label.setStyleSheet(f"color: #101214; background: {colour};")

    def _render(self, pose: Pose) -> None:
        # Redraw only when the drawing would change: 0.5 mm / 0.1° steps.
        key = tuple(round(v * 2000) for v in pose.as_tuple()[:3]) + tuple(
            round(math.degrees(v) * 10) for v in pose.as_tuple()[3:]
        )
        if key != self._view_key:
            self._view_key = key
            self.view_label.setPixmap(render_pose_view(pose))

    def _show_actuators(self, actuators: tuple[float, ...]) -> None:
        if len(actuators) != len(self._bars):
            for bar in self._bars:
                self._bars_layout.removeWidget(bar)
                bar.deleteLater()
            self._bars = []
            for i in range(len(actuators)):
                bar = QProgressBar()
                bar.setRange(0, 1000)
                bar.setFormat(f"A{i + 1}  %p%")
                self._bars_layout.addWidget(bar)
                self._bars.append(bar)
        for bar, value in zip(self._bars, actuators, strict=True):
            v = round(min(1.0, max(0.0, value)) * 1000)
            if bar.value() != v:
                bar.setValue(v)


def _set_text(label: QLabel, text: str) -> None:
    if label.text() != text:
        label.setText(text)
