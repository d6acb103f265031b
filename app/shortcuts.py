"""The cockpit's keyboard: which key does what, E-STOP on every window, hold-a-key-to-arm.

- `SHORTCUTS` is the one list the Help → Shortcuts view shows and the window binds.
- `ActionOnEveryWindow` adds an action (E-STOP) to each top-level window the application
  shows — the calibration wizard, file dialogs, message boxes — because an application-wide
  shortcut that lives on the main window alone is blocked while a modal dialog shadows it.
- `KeyHold` turns "key held down" into begin / cancel calls, ignoring auto-repeat, so arming by
  keyboard takes the same deliberate hold as the button.
GUI thread only; emits operator requests, never decides safety.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QAction, QKeyEvent, QKeySequence
from PySide6.QtWidgets import QApplication, QWidget

from app.widgets.state_banner import (
    ACK_SHORTCUT,
    ARM_SHORTCUT,
    DISARM_SHORTCUT,
    DISENGAGE_SHORTCUT,
    ENGAGE_SHORTCUT,
    ESTOP_SHORTCUT,
)

HELP_SHORTCUT = "F1"


@dataclass(frozen=True, slots=True)
class Shortcut:
    key: str
    action: str
    where: str  # "every window" or "cockpit window"
    how: str = "press"


SHORTCUTS: tuple[Shortcut, ...] = (
    Shortcut(ESTOP_SHORTCUT, "E-STOP: stop commands, disarm, park the platform", "every window"),
    Shortcut(ENGAGE_SHORTCUT, "Engage (controls must be neutral)", "cockpit window"),
    Shortcut(DISENGAGE_SHORTCUT, "Disengage", "cockpit window"),
    Shortcut(ARM_SHORTCUT, "Arm the vehicle", "cockpit window", "hold 1 s"),
    Shortcut(DISARM_SHORTCUT, "Disarm the vehicle", "cockpit window"),
    Shortcut(ACK_SHORTCUT, "Acknowledge the alarm (stops tone and flashing)", "every window"),
    Shortcut(HELP_SHORTCUT, "This list of shortcuts", "cockpit window"),
)


class ActionOnEveryWindow(QObject):
    """Installed on the QApplication: every top-level window that is shown gets `actions`."""

    def __init__(self, actions: list[QAction], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._actions = actions
        app = QApplication.instance()
        if app is not None:
            app.installEventFilter(self)
            for widget in QApplication.topLevelWidgets():
                self._attach(widget)

    def _attach(self, widget: QWidget) -> None:
        present = widget.actions()
        for action in self._actions:
            if action not in present:
                widget.addAction(action)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if event.type() == QEvent.Type.Show and isinstance(watched, QWidget) and watched.isWindow():
            self._attach(watched)
        return False

    def remove(self) -> None:
        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self)
        for widget in QApplication.topLevelWidgets():
            for action in self._actions:
                widget.removeAction(action)


class KeyHold(QObject):
    """Installed on a window: `key` pressed (not auto-repeat) calls `begin`, released `cancel`.

    Keys go to the focused child first; the filter sits on the application and looks only at
    events for widgets inside `window`, so the key works wherever the focus is in it."""

    def __init__(
        self,
        window: QWidget,
        key: str,
        begin: Callable[[], None],
        cancel: Callable[[], None],
    ) -> None:
        super().__init__(window)
        self._window = window
        self._key = QKeySequence(key)[0].key()
        self._begin = begin
        self._cancel = cancel
        self.held = False
        app = QApplication.instance()
        if app is not None:
            app.installEventFilter(self)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        kind = event.type()
        if kind not in (QEvent.Type.KeyPress, QEvent.Type.KeyRelease):
            return False
        if not isinstance(event, QKeyEvent) or event.key() != self._key:
            return False
        if not isinstance(watched, QWidget) or watched.window() is not self._window:
            return False
        if event.isAutoRepeat():
            return True  # the key is still down; X11 sends press/release pairs while held
        if kind == QEvent.Type.KeyPress and not self.held:
            self.held = True
            self._begin()
        elif kind == QEvent.Type.KeyRelease and self.held:
            self.held = False
            self._cancel()
        return True

    def remove(self) -> None:
        app = QApplication.instance()
        if app is not None:
            app.removeEventFilter(self)


def application_shortcut(parent: QObject, text: str, key: str, slot: Callable[[], None]) -> QAction:
    """A QAction with an application-wide shortcut (for ActionOnEveryWindow)."""
    action = QAction(f"{text} ({key})", parent)
    action.setShortcut(QKeySequence(key))
    action.setShortcutContext(Qt.ShortcutContext.ApplicationShortcut)
    action.triggered.connect(slot)
    return action


def window_shortcut(parent: QWidget, text: str, key: str, slot: Callable[[], None]) -> QAction:
    """A QAction whose shortcut works while `parent`'s window is active."""
    action = QAction(f"{text} ({key})", parent)
    action.setShortcut(QKeySequence(key))
    action.setShortcutContext(Qt.ShortcutContext.WindowShortcut)
    action.triggered.connect(slot)
    parent.addAction(action)
    return action
