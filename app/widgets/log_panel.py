"""Session logging and playback controls: the folder logs go to (chosen here, remembered by the
window in the settings), Start / Stop, file, rows, errors; open a log and play it back (play /
pause, time slider).

Shows the log writer's status and emits the operator's requests; it never writes or reads a
log file itself (the core writes; app.core.logs.analysis reads).
"""

from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import (
    QFileDialog,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSlider,
    QVBoxLayout,
    QWidget,
)

from app.widgets.value_label import MessageLabel

SLIDER_STEPS_PER_S = 100


def _set_text(label: QLabel, text: str) -> None:
    if label.text() != text:
        label.setText(text)


class LogPanel(QWidget):
    start_requested = Signal()
    stop_requested = Signal()
    open_requested = Signal(object)  # Path
    play_toggled = Signal(bool)
    seek_requested = Signal(float)  # seconds from the start of the log
    live_requested = Signal()
    folder_changed = Signal(object)  # Path: the operator chose where logs go

    def __init__(self, log_dir: Path, parent: QWidget | None = None) -> None:
        super().__init__(parent)
        self._log_dir = Path(log_dir)
        self.folder_label = QLabel()
        self.folder_label.setWordWrap(True)
        self.folder_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.folder_button = QPushButton("Folder…")
        self.folder_button.setToolTip(
            "Choose the folder session logs are written to; it is remembered for the next start."
        )
        self.folder_button.clicked.connect(self._choose_folder)
        # One reserved two-line message area for a refused folder and the log's own error, so
        # neither moves the controls below when it appears.
        self.error_label = MessageLabel(2)
        self.error_label.setObjectName("error")
        self.folder_note = self.error_label
        self._folder_problem = ""
        self._log_error = ""
        self._show_folder()
        self.start_button = QPushButton("Start logging")
        self.stop_button = QPushButton("Stop logging")
        self.stop_button.setEnabled(False)
        self.start_button.clicked.connect(self.start_requested)
        self.stop_button.clicked.connect(self.stop_requested)
        self.path_label = QLabel("not logging")
        self.path_label.setWordWrap(True)
        self.path_label.setTextInteractionFlags(Qt.TextInteractionFlag.TextSelectableByMouse)
        self.rows_label = QLabel("—")

        self.open_button = QPushButton("Open log…")
        self.open_button.clicked.connect(self._choose_file)
        self.play_button = QPushButton("Play")
        self.play_button.setCheckable(True)
        self.play_button.setEnabled(False)
        self.play_button.toggled.connect(self._play_toggled)
        self.live_button = QPushButton("Back to live")
        self.live_button.setEnabled(False)
        self.live_button.clicked.connect(self.live_requested)
        self.slider = QSlider(Qt.Orientation.Horizontal)
        self.slider.setEnabled(False)
        self.slider.sliderMoved.connect(self._slider_moved)
        self.time_label = QLabel("no log open")
        self.playback_file = QLabel()
        self.playback_file.setWordWrap(True)

        grid = QGridLayout()
        grid.addWidget(QLabel("Folder"), 0, 0)
        folder = QHBoxLayout()
        folder.addWidget(self.folder_label, 1)
        folder.addWidget(self.folder_button)
        grid.addLayout(folder, 0, 1)
        grid.addWidget(self.start_button, 1, 0)
        grid.addWidget(self.stop_button, 1, 1)
        grid.addWidget(QLabel("File"), 2, 0)
        grid.addWidget(self.path_label, 2, 1)
        grid.addWidget(QLabel("Rows"), 3, 0)
        grid.addWidget(self.rows_label, 3, 1)
        grid.addWidget(self.error_label, 4, 0, 1, 2)
        grid.setColumnStretch(1, 1)
        playback = QHBoxLayout()
        playback.addWidget(self.open_button)
        playback.addWidget(self.play_button)
        playback.addWidget(self.live_button)
        layout = QVBoxLayout(self)
        layout.addLayout(grid)
        title = QLabel("PLAYBACK")
        title.setObjectName("caption")
        layout.addWidget(title)
        layout.addLayout(playback)
        layout.addWidget(self.slider)
        layout.addWidget(self.time_label)
        layout.addWidget(self.playback_file)
        layout.addStretch(1)

    # ------------------------------------------------------------------ the folder
    def folder(self) -> Path:
        """Where the next session log is written."""
        return self._log_dir

    def set_folder(self, path: Path) -> None:
        self._log_dir = Path(path)
        self._show_folder()

    def _show_folder(self) -> None:
        text = str(self._log_dir)
        _set_text(self.folder_label, text)
        self.folder_label.setToolTip(text)

    def _choose_folder(self) -> None:
        start = self._log_dir if self._log_dir.is_dir() else Path.home()
        name = QFileDialog.getExistingDirectory(self, "Folder for session logs", str(start))
        if not name:
            return  # cancelled: nothing changes
        path = Path(name)
        if not os.access(path, os.W_OK | os.X_OK):
            self._folder_problem = (
                f"{path} is not writable: choose another folder (logs stay in {self._log_dir})."
            )
            self._show_message()
            return
        self._folder_problem = ""
        self._show_message()
        self.set_folder(path)
        self.folder_changed.emit(path)

    # ------------------------------------------------------------------ the log
    def set_log_status(
        self, *, active: bool, path: Path | None, rows_written: int, rows_dropped: int, error: str
    ) -> None:
        if self.start_button.isEnabled() == active:
            self.start_button.setEnabled(not active)
            self.stop_button.setEnabled(active)
            # A log that is open stays where it is; the folder is for the next one.
            self.folder_button.setEnabled(not active)
        if path is None:
            _set_text(self.path_label, "not logging")
        else:
            _set_text(self.path_label, str(path) if active else f"{path} (closed)")
        rows = f"{rows_written} written" + (f", {rows_dropped} DROPPED" if rows_dropped else "")
        _set_text(self.rows_label, rows)
        if error != self._log_error:
            self._log_error = error
            self._show_message()

    def _show_message(self) -> None:
        self.error_label.set_message(self._folder_problem or self._log_error)

    def set_playback(
        self, *, path: Path | None, duration_s: float, position_s: float, playing: bool
    ) -> None:
        """Show the open log's length and position; `path=None` = live (no log open)."""
        open_ = path is not None
        for widget in (self.play_button, self.slider, self.live_button):
            if widget.isEnabled() != open_:
                widget.setEnabled(open_)
        if not open_:
            _set_text(self.time_label, "live")
            _set_text(self.playback_file, "")
            if self.play_button.isChecked():
                self.play_button.blockSignals(True)
                self.play_button.setChecked(False)
                self.play_button.setText("Play")
                self.play_button.blockSignals(False)
            return
        maximum = max(1, int(duration_s * SLIDER_STEPS_PER_S))
        if self.slider.maximum() != maximum:
            self.slider.setMaximum(maximum)
        if not self.slider.isSliderDown():
            value = int(position_s * SLIDER_STEPS_PER_S)
            if self.slider.value() != value:
                self.slider.blockSignals(True)
                self.slider.setValue(value)
                self.slider.blockSignals(False)
        _set_text(self.time_label, f"{position_s:6.2f} s / {duration_s:.2f} s")
        _set_text(self.playback_file, str(path))
        if self.play_button.isChecked() != playing:
            self.play_button.blockSignals(True)
            self.play_button.setChecked(playing)
            self.play_button.blockSignals(False)
        text = "Pause" if playing else "Play"
        if self.play_button.text() != text:
            self.play_button.setText(text)

    def _choose_file(self) -> None:
        name, _ = QFileDialog.getOpenFileName(
            self, "Open session log", str(self._log_dir), "Session logs (*.csv);;All files (*)"
        )
        if name:
            self.open_requested.emit(Path(name))

    def _play_toggled(self, playing: bool) -> None:
        self.play_button.setText("Pause" if playing else "Play")
        self.play_toggled.emit(playing)

    def _slider_moved(self, value: int) -> None:
        self.seek_requested.emit(value / SLIDER_STEPS_PER_S)
