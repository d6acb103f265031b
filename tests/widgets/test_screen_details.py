"""Small things seen on screen (issue 20 item 10): no negative zero, visible check boxes and
spin-box arrows, a plain Close in the F1 dialog, F8 only when Disarm is offered, and a
--screenshot run that leaves the user's settings alone."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtGui import QImage
from PySide6.QtWidgets import QCheckBox, QDialogButtonBox, QDoubleSpinBox, QVBoxLayout, QWidget

from app.core import xdg
from app.widgets.control_bar import ControlBar
from app.widgets.shortcuts_dialog import ShortcutsDialog
from app.widgets.theme import STYLE_SHEET_FILE
from app.widgets.value_label import signed

TREE = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("value", "decimals", "text"),
    [
        (-0.001, 2, "+0.00"),
        (-0.0049, 2, "+0.00"),
        (-0.0, 2, "+0.00"),
        (-0.006, 2, "-0.01"),
        (0.25, 2, "+0.25"),
        (-0.04, 1, "+0.0"),
        (-0.06, 1, "-0.1"),
    ],
)
def test_signed_never_shows_negative_zero(value, decimals, text):
    assert signed(value, decimals) == text


def test_a_centred_bar_just_below_zero_reads_plus_zero(qtbot):
    bar = ControlBar("ROLL")
    qtbot.addWidget(bar)
    bar.set_present(True)
    bar.set_value(-0.001)
    assert bar.number_text() == "+0.00"
    bar.set_value(-0.5)
    assert bar.number_text() == "-0.50"


def test_f1_dialog_close_button_has_no_stock_icon(qtbot):
    dialog = ShortcutsDialog(())
    qtbot.addWidget(dialog)
    close = dialog.findChild(QDialogButtonBox).button(QDialogButtonBox.StandardButton.Close)
    assert close.icon().isNull() and close.text().replace("&", "") == "Close"


def _sheet() -> str:
    path = xdg.resources_dir() / STYLE_SHEET_FILE
    return path.read_text(encoding="utf-8").replace("%ARROWS%", path.parent.as_posix())


def _grey(widget: QWidget) -> np.ndarray:
    image = widget.grab().toImage().convertToFormat(QImage.Format.Format_Grayscale8)
    rows = np.frombuffer(image.constBits(), dtype=np.uint8).reshape(
        image.height(), image.bytesPerLine()
    )
    return rows[:, : image.width()].astype(int)


def test_unchecked_box_and_spin_arrows_stand_out_on_the_dark_theme(qtbot):
    holder = QWidget()
    holder.setStyleSheet(_sheet())
    box = QCheckBox("inverted")
    spin = QDoubleSpinBox()
    spin.setFixedWidth(140)
    layout = QVBoxLayout(holder)
    layout.addWidget(box)
    layout.addWidget(spin)
    qtbot.addWidget(holder)
    holder.show()
    qtbot.waitExposed(holder)
    assert not box.isChecked()
    indicator = _grey(box)[:, :20]
    # The unchecked box's border (#9aa0ae, grey ~160) against the panel (~20).
    assert (indicator > 120).sum() >= 30
    arrows = _grey(spin)[:, -16:]
    assert (arrows > 180).sum() >= 10  # the light arrows (#ebeef5) in both step buttons
    top, bottom = arrows[: arrows.shape[0] // 2], arrows[arrows.shape[0] // 2 :]
    assert (top > 180).any() and (bottom > 180).any()


def test_f8_disarms_only_while_the_disarm_button_is_offered(qtbot, tmp_path):
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest

    from app.main_window import MainWindow, StartOptions
    from app.settings import GuiSettings

    w = MainWindow(GuiSettings(), StartOptions(sources=()), settings_file=tmp_path / "s.json")
    qtbot.addWidget(w)
    w.show()
    w.activateWindow()
    qtbot.waitUntil(w.isActiveWindow, timeout=3000)
    calls = []
    w._command = lambda name: calls.append(name)
    w.banner.disarm_button.clicked.disconnect()
    w.banner.disarm_button.clicked.connect(lambda: calls.append("disarm"))
    w.banner.disarm_button.setEnabled(False)
    QTest.keyClick(w, Qt.Key.Key_F8)
    assert calls == []
    w.banner.disarm_button.setEnabled(True)
    QTest.keyClick(w, Qt.Key.Key_F8)
    assert calls == ["disarm"]


def test_screenshot_run_leaves_the_settings_file_alone(tmp_path):
    settings = tmp_path / "settings.json"
    settings.write_text(json.dumps({"tab": "Plot"}) + "\n", encoding="utf-8")
    before = settings.read_bytes()
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "app",
            "--demo",
            "--size",
            "1100x700",
            "--quit-after",
            "2",
            "--settings",
            str(settings),
            "--screenshot",
            str(tmp_path / "shot.png"),
        ],
        cwd=TREE,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "shot.png").exists()
    assert settings.read_bytes() == before
    assert not list(tmp_path.glob(".settings-*"))
