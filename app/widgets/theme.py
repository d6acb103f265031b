"""Colours and the style sheet of the dark-room cockpit: high contrast, no flicker.

One place for the colours every instrument paints with, so bars, banner and horizon agree.
Never computes state; never touches the control path.
"""

from __future__ import annotations

from PySide6.QtGui import QColor
from PySide6.QtWidgets import QApplication

from app.core import xdg

BACKGROUND = QColor(16, 18, 22)
PANEL = QColor(28, 31, 38)
GRID = QColor(70, 76, 90)
TEXT = QColor(235, 238, 245)
DIM_TEXT = QColor(150, 156, 170)
NORMAL = QColor(64, 196, 255)  # a bar inside its travel
LIMIT = QColor(255, 170, 0)  # a bar at full deflection
RAW = QColor(255, 120, 120)
FILTERED = QColor(90, 230, 140)
SKY = QColor(40, 110, 200)
GROUND = QColor(140, 90, 40)
AIRCRAFT = QColor(255, 220, 0)
DEAD_ZONE = QColor(255, 255, 255, 40)

STATE_COLOURS: dict[str, QColor] = {
    "DISENGAGED": QColor(90, 96, 110),
    "ENGAGED": QColor(30, 150, 70),
    "ESTOP": QColor(200, 20, 20),
    "FAILSAFE": QColor(220, 120, 0),
}
DEVICE_STATE_COLOURS: dict[str, QColor] = {
    "connected": QColor(90, 230, 140),
    "lost": QColor(255, 80, 80),
    "stale": QColor(255, 170, 0),
}

STYLE_SHEET_FILE = "cockpit.qss"


def apply_theme(app: QApplication) -> None:
    """Load resources/cockpit.qss onto the application; the built-in look stays if it is missing."""
    path = xdg.resources_dir() / STYLE_SHEET_FILE
    try:
        # url() in a style sheet is relative to the working directory: the arrows' own folder.
        sheet = path.read_text(encoding="utf-8").replace("%ARROWS%", path.parent.as_posix())
        app.setStyleSheet(sheet)
    except OSError as exc:
        # Cosmetic only: the cockpit works without its style sheet.
        print(f"motion-cockpit: style sheet {path} not loaded ({exc.strerror}); using Qt defaults")
