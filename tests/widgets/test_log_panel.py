"""Session log folder: chosen in the GUI (QFileDialog), remembered in settings, used by Start."""

from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtWidgets import QApplication, QFileDialog

from app.main_window import MainWindow, StartOptions
from app.settings import GuiSettings, load_settings
from app.widgets.log_panel import LogPanel


def answer_dialog(monkeypatch, answer: str, asked: list) -> None:
    def fake(parent, caption, directory, *args, **kwargs):
        asked.append(directory)
        return answer

    monkeypatch.setattr(QFileDialog, "getExistingDirectory", staticmethod(fake))


def test_choosing_a_folder_emits_it_and_cancel_keeps_the_old_one(qtbot, tmp_path, monkeypatch):
    start = tmp_path / "logs"
    start.mkdir()
    panel = LogPanel(start)
    qtbot.addWidget(panel)
    chosen = tmp_path / "flights"
    chosen.mkdir()
    asked: list = []
    answer_dialog(monkeypatch, str(chosen), asked)
    with qtbot.waitSignal(panel.folder_changed, timeout=1000) as signal:
        panel.folder_button.click()
    assert asked == [str(start)]  # the dialog opens where logs go now
    assert signal.args == [chosen] and panel.folder() == chosen
    assert panel.folder_label.text() == str(chosen)
    answer_dialog(monkeypatch, "", asked)  # cancelled
    with qtbot.assertNotEmitted(panel.folder_changed):
        panel.folder_button.click()
    assert panel.folder() == chosen


def test_an_unwritable_folder_is_refused_with_a_message(qtbot, tmp_path, monkeypatch):
    panel = LogPanel(tmp_path)
    qtbot.addWidget(panel)
    locked = tmp_path / "locked"
    locked.mkdir()
    # CI runs as root, for whom a 0o500 folder is writable: the kernel's answer is stood in for.
    real_access = os.access
    monkeypatch.setattr(
        "app.widgets.log_panel.os.access",
        lambda path, mode: False if Path(path) == locked else real_access(path, mode),
    )
    answer_dialog(monkeypatch, str(locked), [])
    with qtbot.assertNotEmitted(panel.folder_changed):
        panel.folder_button.click()
    assert panel.folder() == tmp_path
    assert "not writable" in panel.folder_note.text() and str(locked) in panel.folder_note.text()


def test_the_chosen_folder_is_remembered_and_logs_are_written_there(qtbot, tmp_path, monkeypatch):
    settings_file = tmp_path / "settings.json"
    w = MainWindow(GuiSettings(), StartOptions(sources=("demo",)), settings_file=settings_file)
    qtbot.addWidget(w)
    try:
        assert w.start_core(), w.startup_label.text()
        chosen = tmp_path / "flights"
        chosen.mkdir()
        answer_dialog(monkeypatch, str(chosen), [])
        w.log_panel.folder_button.click()
        saved, problems = load_settings(settings_file)
        assert problems == [] and saved.log_dir == str(chosen)
        w.log_panel.start_button.click()
        qtbot.waitUntil(lambda: any(chosen.glob("*.csv")), timeout=5000)
        w._command("stop_log")
    finally:
        w.stop_core()
    # The next start shows (and logs into) the remembered folder.
    again = MainWindow(saved, StartOptions(sources=("demo",)), settings_file=settings_file)
    qtbot.addWidget(again)
    assert again.log_panel.folder() == Path(str(chosen))


def test_a_log_error_does_not_move_the_playback_controls(qtbot, tmp_path):
    panel = LogPanel(tmp_path)
    qtbot.addWidget(panel)
    panel.resize(500, panel.minimumSizeHint().height())  # tight, as in a small window's tab
    panel.show()
    qtbot.waitExposed(panel)

    def geometry():
        QApplication.processEvents()
        return [w.geometry() for w in (panel.open_button, panel.slider, panel.time_label)]

    panel.set_log_status(
        active=False, path=tmp_path / "s.csv", rows_written=10, rows_dropped=0, error=""
    )
    before = geometry()
    hints = (panel.sizeHint(), panel.minimumSizeHint())
    panel.set_log_status(
        active=False, path=tmp_path / "s.csv", rows_written=10, rows_dropped=0,
        error="session log stopped: writing /home/pilot/.local/share/motion-cockpit/sessions/"
        "session-2026-12-16.csv: No space left on device (ENOSPC) — free some space",
    )  # fmt: skip
    assert "ENOSPC" in panel.error_label.text()
    assert geometry() == before
    # nor asks the window for more room (what makes the whole window's layout jump)
    assert (panel.sizeHint(), panel.minimumSizeHint()) == hints
