"""The cockpit window as the GUI tests start it: built, shown, its core started (the built-in
vehicle unless the options say otherwise), and every core stopped when the test ends.

    @pytest.fixture
    def window(qtbot, tmp_path):
        with started_windows(qtbot, tmp_path, size=(1280, 800)) as make:
            yield make

    w = window(StartOptions(sources=()), core_factory=parked_factory)
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def started_windows(
    qtbot, tmp_path, *, size: tuple[int, int] | None = None, settings_name: str = "s.json"
) -> Iterator[Any]:
    """Yields `make(options, settings=None, **MainWindow kwargs) -> MainWindow`, started."""
    from app.main_window import MainWindow
    from app.settings import GuiSettings

    made: list[MainWindow] = []

    def make(options, settings: GuiSettings | None = None, **kwargs) -> MainWindow:
        w = MainWindow(
            settings or GuiSettings(), options, settings_file=tmp_path / settings_name, **kwargs
        )
        qtbot.addWidget(w)
        if size is not None:
            w.resize(*size)
        w.show()
        assert w.start_core(), w.startup_label.text()
        made.append(w)
        return w

    try:
        yield make
    finally:
        for w in made:
            w.stop_core()
