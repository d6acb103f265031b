"""The cockpit's keyboard: which key does what, E-STOP on every window, hold-a-key-to-arm.

- `SHORTCUTS` is the one list the Help → Shortcuts view shows and the window binds.
- `ActionOnEveryWindow` adds an action (E-STOP) to each top-level window of the application
  as it gets the focus — the calibration wizard, file dialogs, message boxes — because an
  application-wide shortcut that lives on the main window alone is blocked while a modal dialog
  shadows it.
- `KeyHold` turns "key held down" into begin / cancel calls, ignoring auto-repeat, so arming by
  keyboard takes the same deliberate hold as the button. X11 repeats that Qt leaves unmarked
  reach the hold as release/press pairs; HoldButton treats a press right after a release as the
  same hold (KEY_REPEAT_GRACE_MS).
GUI thread only; emits operator requests, never decides safety.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtGui import QAction, QKeyEvent, QKeySequence, QWindow
from PySide6.QtWidgets import QApplication, QWidget

from app.widgets.state_banner import (
    ACK_SHORTCUT,
    ARM_SHORTCUT,
    DISARM_SHORTCUT,
    DISENGAGE_SHORTCUT,
    ENGAGE_SHORTCUT,
    ESTOP_SHORTCUT,
    ESTOP_WORDS,
    HOLD_SHORTCUT,
    LAND_SHORTCUT,
)

HELP_SHORTCUT = "F1"


@dataclass(frozen=True, slots=True)
class Shortcut:
    key: str
    action: str
    where: str  # "every window" or "cockpit window"
    how: str = "press"


SHORTCUTS: tuple[Shortcut, ...] = (
    Shortcut(
        ESTOP_SHORTCUT,
        f"E-STOP — {ESTOP_WORDS}",
        "every window",
    ),
    Shortcut(
        LAND_SHORTCUT, "Land: the autopilot's own landing mode (not a fall)", "cockpit window"
    ),
    Shortcut(HOLD_SHORTCUT, "Hold: the autopilot holds its position", "cockpit window"),
    Shortcut(ENGAGE_SHORTCUT, "Engage (controls must be neutral)", "cockpit window"),
    Shortcut(DISENGAGE_SHORTCUT, "Disengage", "cockpit window"),
    Shortcut(ARM_SHORTCUT, "Arm the vehicle", "cockpit window", "hold 1 s"),
    Shortcut(DISARM_SHORTCUT, "Disarm the vehicle", "cockpit window"),
    Shortcut(ACK_SHORTCUT, "Acknowledge the alarm (stops tone and flashing)", "every window"),
    Shortcut(HELP_SHORTCUT, "This list of shortcuts", "cockpit window"),
)


class ActionOnEveryWindow(QObject):
    """Every top-level window of the application gets `actions` when it becomes the focus
    window, before any key reaches it. Follows QGuiApplication.focusWindowChanged rather than
    an application-wide event filter: a filter would run Python for every event of every
    widget, holding the GIL the input thread needs."""

    def __init__(self, actions: list[QAction], parent: QObject | None = None) -> None:
        super().__init__(parent)
        self._actions = actions
        self._app = QApplication.instance()
        if self._app is not None:
            self._app.focusWindowChanged.connect(self._focus_changed)

    def _attach(self, widget: QWidget) -> None:
        present = widget.actions()
        for action in self._actions:
            if action not in present:
                widget.addAction(action)

    def _focus_changed(self, window: QWindow | None) -> None:
        if window is None:
            return
        # The top-level widget that owns this window (not a walk over every top-level widget:
        # some may be half destroyed while another window takes the focus).
        widget = QWidget.find(window.winId())
        if widget is not None:
            self._attach(widget.window())

    def remove(self) -> None:
        """Stop following the focus (the actions go with their parent window)."""
        if self._app is not None:
            try:
                self._app.focusWindowChanged.disconnect(self._focus_changed)
            except (RuntimeError, TypeError):
                pass  # already disconnected


class KeyHold(QObject):
    """Installed on a window: `key` pressed (not auto-repeat) calls `begin`, released `cancel`.

    A key goes to the focused child first and travels up to the window when the child ignores
    it (function keys are ignored by every input field), so the filter sits on the window
    alone: no Python runs for the events of other widgets."""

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
        window.installEventFilter(self)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        kind = event.type()
        if kind not in (QEvent.Type.KeyPress, QEvent.Type.KeyRelease):
            return False
        if not isinstance(event, QKeyEvent) or event.key() != self._key:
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
        self._window.removeEventFilter(self)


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
