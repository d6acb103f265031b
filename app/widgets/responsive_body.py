"""The window body that picks its arrangement from the room it has: the wide one (instruments in
columns) when the wide layout's minimum fits, else the compact one (instruments in tabs) for
1024×600 and 1280×800 panels.

Both arrangements share the same instrument widgets; `arrange(compact)` (the main window's)
moves them between the two pages. The minimum sizes of both are measured once, with their
contents in place, so the window can always shrink to the compact minimum and switch on the way
(a plain stacked widget would keep the wide minimum and never let the window get small).
"""

from __future__ import annotations

from collections.abc import Callable

from PySide6.QtCore import QEvent, QObject, QSize, Signal
from PySide6.QtGui import QResizeEvent
from PySide6.QtWidgets import QWidget

MARGIN_PX = 16  # switch to wide only with this much room to spare beyond its minimum
# Below this the three columns fit but are cramped (a 350-pixel plot, a scrolled tuning form):
# 1440x900 and up get columns, 1366x768 and 1280x800 the tabs. The height is what a 1440x900
# window leaves the body (675 px) under the fixed banner (state, two reason lines, the safety
# row: 130 px), the menu and status bars and the demo notice; 700 kept 1440x900 compact.
WIDE_FROM = QSize(1380, 640)


class ResponsiveBody(QWidget):
    compact_changed = Signal(bool)

    def __init__(
        self,
        wide: QWidget,
        compact: QWidget,
        arrange: Callable[[bool], None],
        parent: QWidget | None = None,
    ) -> None:
        super().__init__(parent)
        self._pages = {False: wide, True: compact}
        for page in self._pages.values():
            page.setParent(self)
        self._arrange = arrange
        self._compact: bool | None = None
        self._minimum: dict[bool, QSize] = {}
        self.measure()
        # A minimum that grows while wide (a device heard, a longer name) is checked at once,
        # not at the next resize: meanwhile a column would be squeezed and its page cut.
        wide.installEventFilter(self)

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        if (
            watched is self._pages[False]
            and event.type() == QEvent.Type.LayoutRequest
            and self._compact is False
            and not self._fits_wide(self.size())
        ):
            self._set_compact(True)
        return super().eventFilter(watched, event)

    def measure(self) -> None:
        """Record each arrangement's minimum size (with its contents in it), then go wide."""
        for compact in (True, False):
            self._arrange(compact)
            self._pages[compact].adjustSize()
            self._minimum[compact] = self._pages[compact].minimumSizeHint()
        self._compact = None
        self._set_compact(False)

    def is_compact(self) -> bool:
        return bool(self._compact)

    def wide_minimum(self) -> QSize:
        return self._minimum[False]

    def minimumSizeHint(self) -> QSize:
        return self._minimum[True]

    def sizeHint(self) -> QSize:
        return self._minimum[False].grownBy(QWidget().contentsMargins()) + QSize(64, 64)

    def _fits_wide(self, size: QSize) -> bool:
        if self._compact is False:
            # Wide now: its contents are in place, so measure again (rows and texts added
            # since the start can raise the minimum).
            self._minimum[False] = self._pages[False].minimumSizeHint()
        need = self._minimum[False].expandedTo(WIDE_FROM)
        return size.width() >= need.width() + MARGIN_PX and size.height() >= need.height()

    def _set_compact(self, compact: bool) -> None:
        if compact == self._compact:
            return
        self._compact = compact
        self._arrange(compact)
        self._pages[compact].show()
        self._pages[not compact].hide()
        self._pages[compact].setGeometry(self.rect())
        self.compact_changed.emit(compact)

    def resizeEvent(self, event: QResizeEvent) -> None:
        self._set_compact(not self._fits_wide(event.size()))
        self._pages[bool(self._compact)].setGeometry(self.rect())
        super().resizeEvent(event)
