"""The cockpit window's arrangement: three columns when they fit, the compact tabbed layout on a
small screen, and the tab pages that scroll instead of squeezing their fields.

`WindowLayout` owns the wide and compact pages and moves the window's instrument groups between
them (`arrange`, called by `ResponsiveBody` when the window crosses the wide layout's minimum
size); it builds no instrument itself. GUI thread only; never on the control path.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QEvent, QObject, QSize, Qt
from PySide6.QtWidgets import (
    QFrame,
    QGroupBox,
    QLabel,
    QPushButton,
    QScrollArea,
    QSplitter,
    QStackedWidget,
    QVBoxLayout,
    QWidget,
)

if TYPE_CHECKING:
    from app.main_window import MainWindow

MAPPING_TAB = "Mapping"
NO_MOTION_TEXT = "No motion platform configured — set one in Connections."


class VerticalScroll(QScrollArea):
    """A tab page that scrolls up and down only: a tall panel scrolls on a 600-pixel screen
    instead of squeezing its fields on top of each other, while its width still counts in the
    layout (no sideways scrolling of a panel that is merely wide)."""

    respect_width = True  # wide layout: the column grows to the page; compact: it scrolls

    def set_respect_width(self, respect: bool) -> None:
        self.respect_width = respect
        policy = (
            Qt.ScrollBarPolicy.ScrollBarAlwaysOff
            if respect
            else Qt.ScrollBarPolicy.ScrollBarAsNeeded
        )
        self.setHorizontalScrollBarPolicy(policy)
        self.updateGeometry()

    def eventFilter(self, watched: QObject, event: QEvent) -> bool:
        # The page's minimum grew (a device name heard after the first show): say so, or the
        # column keeps the old width and the page is cut on the right.
        if watched is self.widget() and event.type() == QEvent.Type.LayoutRequest:
            self.updateGeometry()
        return super().eventFilter(watched, event)

    def minimumSizeHint(self) -> QSize:
        page = self.widget()
        if not self.respect_width or page is None:
            return QSize(120, 120)
        bar = self.verticalScrollBar().sizeHint().width()
        return QSize(page.minimumSizeHint().width() + bar + 2 * self.frameWidth(), 120)


def scrolled(page: QWidget) -> QScrollArea:
    area = VerticalScroll()
    area.setWidget(page)
    area.setWidgetResizable(True)
    area.setFrameShape(QFrame.Shape.NoFrame)
    area.set_respect_width(True)
    return area


def group(title: str, content: QWidget | QVBoxLayout) -> QGroupBox:
    box = QGroupBox(title)
    box.setProperty("title_text", title)  # the compact layout hides it (the tab says it)
    if isinstance(content, QWidget):
        layout = QVBoxLayout(box)
        layout.setContentsMargins(6, 6, 6, 6)
        layout.addWidget(content)
    else:
        content.setContentsMargins(6, 6, 6, 6)
        box.setLayout(content)
    return box


class WindowLayout:
    """Wide (three columns) or compact (two columns of tabs) placement of the window's groups."""

    def __init__(self, window: MainWindow) -> None:
        self.w = window
        self.tab_chosen = False  # --tab or a click: the compact layout keeps that tab
        self.columns: list[QVBoxLayout] = []
        self.wide_split: QSplitter | None = None
        self.compact_split: QSplitter | None = None

    def wide_page(self) -> QWidget:
        """Three columns: devices + controls | plot + tabs | vehicle + link."""
        self.columns = []
        self.wide_split = QSplitter(Qt.Orientation.Horizontal)
        for stretch in (4, 4, 3):
            holder = QWidget()
            column = QVBoxLayout(holder)
            column.setContentsMargins(0, 0, 0, 0)
            self.columns.append(column)
            self.wide_split.addWidget(holder)
            self.wide_split.setStretchFactor(self.wide_split.count() - 1, stretch)
        self.wide_split.setSizes([400, 400, 300])  # initial split in the 4 : 4 : 3 proportion
        return self.wide_split

    def compact_page(self) -> QWidget:
        """Two columns of tabs: Controls / Devices / Link | Vehicle / Plot / Tuning / …"""
        self.compact_split = QSplitter(Qt.Orientation.Horizontal)
        self.compact_split.addWidget(self.w.side_tabs)
        self.compact_split.setStretchFactor(0, 3)
        return self.compact_split

    def arrange(self, compact: bool) -> None:
        """Move the instrument groups into the compact tabs or the wide columns (called by
        ResponsiveBody when the window crosses the wide layout's minimum size)."""
        w = self.w
        groups = (
            w.devices_group,
            w.controls_group,
            w.plot_group,
            w.vehicle_group,
            w.link_group,
        )
        current = w.tabs.currentWidget()
        if w.side_tabs.currentWidget() is getattr(w, "mapping", None):
            current = w.side_tabs.currentWidget()  # compact to wide: Mapping stays shown
        for box in groups:
            for tabs in (w.side_tabs, w.tabs):
                index = tabs.indexOf(box)
                if index >= 0:
                    tabs.removeTab(index)
            for column in self.columns:
                column.removeWidget(box)
            box.setProperty("tabbed", compact)
            box.setTitle("" if compact else box.property("title_text"))
            box.style().unpolish(box)
            box.style().polish(box)
        self.columns[1].removeWidget(w.tabs)
        mapping = getattr(w, "mapping", None)
        for tabs in (w.side_tabs, w.tabs):
            if mapping is not None and tabs.indexOf(mapping) >= 0:
                tabs.removeTab(tabs.indexOf(mapping))
        w.vehicle.set_compact(compact)
        for page in w.tabs.findChildren(VerticalScroll):
            page.set_respect_width(not compact)
        if compact:
            assert self.compact_split is not None
            w.side_tabs.addTab(w.controls_group, "Controls")
            w.side_tabs.addTab(w.devices_group, "Devices")
            w.side_tabs.addTab(w.link_group, "Link")
            if mapping is not None:
                # The right column's tab bar is full at 1024x600: the Mapping tab sits here.
                w.side_tabs.addTab(mapping, MAPPING_TAB)
            w.tabs.insertTab(0, w.vehicle_group, "Vehicle")
            w.tabs.insertTab(1, w.plot_group, "Plot")
            self.compact_split.addWidget(w.tabs)
            self.compact_split.setStretchFactor(1, 7)
            # The bars need less room than the tabs' panels (the motion panel is wide).
            self.compact_split.setSizes([370, 630])
            if not self.tab_chosen:
                current = w.vehicle_group  # the horizon first, not the tuning form
            elif mapping is not None and current is mapping:
                w.side_tabs.setCurrentWidget(mapping)  # the Mapping tab is on this side
                current = w.vehicle_group
        else:
            left, centre, right = self.columns
            # A third for the device list (a stick, a throttle and pedals show at 1440x900),
            # the tabs get the larger share so the tuning form rarely scrolls.
            left.addWidget(w.devices_group, 1)
            left.addWidget(w.controls_group, 2)
            centre.addWidget(w.plot_group, 2)
            centre.addWidget(w.tabs, 3)
            right.addWidget(w.vehicle_group, 4)
            right.addWidget(w.link_group, 1)
            if mapping is not None:
                after = next(
                    i for i in range(w.tabs.count()) if w.tabs.widget(i).isAncestorOf(w.tuning)
                )
                w.tabs.insertTab(after + 1, mapping, MAPPING_TAB)
            for box in groups:
                box.show()
        if current is not None and w.tabs.indexOf(current) >= 0:
            w.tabs.setCurrentWidget(current)

    def show_tab(self, widget: QWidget) -> None:
        """Show the tab whose page is `widget` or holds it (pages sit in scroll areas)."""
        tabs = self.w.tabs
        for index in range(tabs.count()):
            page = tabs.widget(index)
            if page is widget or page.isAncestorOf(widget):
                tabs.setCurrentIndex(index)
                return

    def select_tab(self, name: str) -> bool:
        """Show the tab whose title is `name` (case-insensitive); False when there is none. The
        Mapping tab is in the left column's tabs in the compact layout."""
        for tabs in (self.w.tabs, self.w.side_tabs):
            for index in range(tabs.count()):
                if tabs.tabText(index).lower() == name.strip().lower():
                    tabs.setCurrentIndex(index)
                    self.tab_chosen = True
                    return True
        return False

    def tab_names(self) -> list[str]:
        tabs = self.w.tabs
        names = [tabs.tabText(i) for i in range(tabs.count())]
        side = self.w.side_tabs
        mapping = getattr(self.w, "mapping", None)
        if mapping is not None and side.indexOf(mapping) >= 0:
            names.append(side.tabText(side.indexOf(mapping)))
        return names

    def motion_tab(self, panel: QWidget) -> QStackedWidget:
        """Page 0 says why there is no live motion data (none configured, or it failed to
        start); page 1 is the live panel. Never stale zeros."""
        w = self.w
        w.motion_message = QLabel(NO_MOTION_TEXT)
        w.motion_message.setObjectName("motionMessage")
        w.motion_message.setWordWrap(True)
        w.motion_message.setAlignment(Qt.AlignmentFlag.AlignCenter)
        go = QPushButton("Open Connections")
        go.clicked.connect(lambda: self.show_tab(w.connections))
        message_page = QWidget()
        column = QVBoxLayout(message_page)
        column.addStretch(1)
        column.addWidget(w.motion_message)
        column.addWidget(go, 0, Qt.AlignmentFlag.AlignHCenter)
        column.addStretch(1)
        w.motion_stack = QStackedWidget()
        w.motion_stack.addWidget(message_page)
        w.motion_stack.addWidget(panel)
        return w.motion_stack
