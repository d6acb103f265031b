"""Finds clipped text and overlapping widgets in a rendered window (for tests/widgets/
test_window_sizes.py): every visible button, label, check box, tab and combo box must show its
whole text, every message area (`MessageLabel`) keeps its fixed height and shows its whole
message, sibling widgets in a layout must not overlap, and a widget must lie inside its
parent."""

from __future__ import annotations

from PySide6.QtCore import QRect, Qt
from PySide6.QtWidgets import (
    QAbstractItemView,
    QAbstractScrollArea,
    QCheckBox,
    QComboBox,
    QLabel,
    QLayout,
    QPushButton,
    QScrollArea,
    QStyle,
    QStyleOptionButton,
    QStyleOptionComboBox,
    QTabBar,
    QWidget,
)

from app.widgets.value_label import MessageLabel

SLACK_PX = 1  # rounding between font metrics and layout


def _text_width(widget: QWidget, text: str) -> int:
    metrics = widget.fontMetrics()
    lines = text.replace("&&", "\0").replace("&", "").replace("\0", "&").split("\n")
    return max(metrics.horizontalAdvance(line) for line in lines)


def _lines(text: str) -> int:
    return text.count("\n") + 1


def _name(widget: QWidget) -> str:
    text = getattr(widget, "text", lambda: "")()
    path = []
    w: QWidget | None = widget
    while w is not None and len(path) < 4:
        path.append(w.objectName() or type(w).__name__)
        w = w.parentWidget()
    return f"{'/'.join(reversed(path))} {text!r}"


def _inside_scrolled_content(widget: QWidget) -> bool:
    """Inside a scroll area's viewport (table cells, scrolled pages) clipping is by design."""
    w = widget.parentWidget()
    while w is not None:
        if isinstance(w, QAbstractScrollArea):
            return True
        w = w.parentWidget()
    return False


def text_problems(root: QWidget) -> list[str]:
    problems: list[str] = []
    for widget in root.findChildren(QWidget):
        if not widget.isVisible() or _inside_scrolled_content(widget):
            continue
        if isinstance(widget, QPushButton) and widget.text():
            option = QStyleOptionButton()
            widget.initStyleOption(option)
            room = widget.style().subElementRect(
                QStyle.SubElement.SE_PushButtonContents, option, widget
            )
            need = _text_width(widget, widget.text())
            if need > room.width() + SLACK_PX:
                problems.append(
                    f"button text cut: {_name(widget)} needs {need} px, has {room.width()}"
                )
        elif isinstance(widget, QCheckBox) and widget.text():
            need = _text_width(widget, widget.text())
            room = widget.contentsRect().width() - widget.style().pixelMetric(
                QStyle.PixelMetric.PM_IndicatorWidth, None, widget
            )
            if need > room + SLACK_PX:
                problems.append(f"check box text cut: {_name(widget)} needs {need} px, has {room}")
        elif isinstance(widget, MessageLabel):
            continue  # message_problems: a fixed area, checked with its own rule
        elif isinstance(widget, QLabel) and widget.text():
            problems.extend(_label_problems(widget))
        elif isinstance(widget, QTabBar):
            problems.extend(_tab_problems(widget))
    return problems


def _label_problems(label: QLabel) -> list[str]:
    text = label.text()
    if "<" in text and ">" in text:  # rich text: laid out by QTextDocument, wraps itself
        return []
    room = label.contentsRect()
    margin = 2 * label.margin() + max(0, label.indent())
    metrics = label.fontMetrics()
    if label.wordWrap():
        need_h = label.heightForWidth(label.width())
        if need_h > label.height() + SLACK_PX:
            return [
                f"wrapped label cut: {_name(label)} needs {need_h} px high, has {label.height()}"
            ]
        return []
    need = _text_width(label, text) + margin
    out = []
    if need > room.width() + SLACK_PX:
        out.append(f"label text cut: {_name(label)} needs {need} px, has {room.width()}")
    need_h = metrics.height() * _lines(text)
    if need_h > room.height() + SLACK_PX:
        out.append(f"label too low: {_name(label)} needs {need_h} px high, has {room.height()}")
    return out


def _tab_problems(bar: QTabBar) -> list[str]:
    out = []
    for index in range(bar.count()):
        rect = bar.tabRect(index)
        if rect.right() > bar.width() or rect.left() < 0:
            out.append(f"tab off the bar (scrolls): {bar.tabText(index)!r}")
            continue
        need = _text_width(bar, bar.tabText(index))
        if need > rect.width() + SLACK_PX:
            out.append(f"tab text cut: {bar.tabText(index)!r} needs {need} px, has {rect.width()}")
    return out


def scroll_problems(root: QWidget) -> list[str]:
    """A scrolled page wider or taller than its view must have the scroll bar to reach it."""
    out = []
    for area in root.findChildren(QScrollArea):
        page = area.widget()
        if not area.isVisible() or page is None or _inside_scrolled_content(area):
            continue
        need = page.minimumSizeHint()
        view = area.viewport().size()
        if need.width() > view.width() + SLACK_PX and not area.horizontalScrollBar().isVisible():
            out.append(
                f"page cut on the right: {_name(page)} needs {need.width()} px, has {view.width()}"
            )
        if need.height() > view.height() + SLACK_PX and not area.verticalScrollBar().isVisible():
            out.append(
                f"page cut at the bottom: {_name(page)} needs {need.height()} px, "
                f"has {view.height()}"
            )
    return out


def overlap_problems(root: QWidget) -> list[str]:
    """Visible widgets placed by the same layout that overlap, or that stick out of their
    parent (a layout squeezed below its minimum)."""
    problems: list[str] = []
    for parent in [root, *root.findChildren(QWidget)]:
        if not parent.isVisible() or _inside_scrolled_content(parent):
            continue
        layout = parent.layout()
        if layout is None:
            continue
        managed = [
            child for child in _layout_widgets(layout) if child.isVisible() and not child.isWindow()
        ]
        area = parent.rect()
        for i, a in enumerate(managed):
            ga = a.geometry()
            if not area.contains(ga):
                problems.append(
                    f"sticks out of its parent: {_name(a)} {_rect(ga)} in {_rect(area)}"
                )
            for b in managed[i + 1 :]:
                overlap = ga.intersected(b.geometry())
                if overlap.width() > 0 and overlap.height() > 0:
                    problems.append(f"overlap: {_name(a)} and {_name(b)} by {_rect(overlap)}")
    return problems


def _layout_widgets(layout) -> list[QWidget]:
    """The widgets a layout places, through its nested layouts.

    Asked with `indexOf(widget)` on the layout and its child layouts, never `itemAt()`: that
    hands Python wrappers of QWidgetItems, which the layout keeps alive after Qt deleted the
    items with their window, and a later object at the same address then comes back as a
    stale QWidgetItem (seen as AttributeErrors and segfaults in the tests after this one)."""
    parent = layout.parentWidget()
    if parent is None:
        return []
    layouts = [layout, *layout.findChildren(QLayout)]
    return [
        child
        for child in parent.findChildren(QWidget, options=Qt.FindChildOption.FindDirectChildrenOnly)
        if any(each.indexOf(child) >= 0 for each in layouts)
    ]


def _rect(r: QRect) -> str:
    return f"{r.width()}x{r.height()}+{r.x()}+{r.y()}"


def _in_item_view(widget: QWidget) -> bool:
    w = widget.parentWidget()
    while w is not None:
        if isinstance(w, QAbstractItemView):
            return True
        w = w.parentWidget()
    return False


def combo_problems(root: QWidget) -> list[str]:
    """Every visible combo box shows its whole current text in its field — in scrolled pages
    too (a page that does not scroll sideways cuts a combo for real); not inside item views."""
    out = []
    for combo in root.findChildren(QComboBox):
        if not combo.isVisible() or _in_item_view(combo) or not combo.currentText():
            continue
        option = QStyleOptionComboBox()
        combo.initStyleOption(option)
        field = combo.style().subControlRect(
            QStyle.ComplexControl.CC_ComboBox, option, QStyle.SubControl.SC_ComboBoxEditField, combo
        )
        edit = combo.lineEdit()
        room = edit.contentsRect().width() - 4 if edit is not None else field.width()
        need = combo.fontMetrics().horizontalAdvance(combo.currentText())
        if need > room + SLACK_PX:
            out.append(
                f"combo text cut: {_name(combo)} {combo.currentText()!r} needs {need} px, "
                f"has {room}"
            )
    return out


def message_problems(root: QWidget) -> list[str]:
    """A message area keeps its height whatever it says (so nothing around it moves) and
    shows the whole message in it (a cut reason is a reason not read)."""
    out = []
    for label in root.findChildren(MessageLabel):
        if not label.isVisible():
            continue
        if label.minimumHeight() != label.maximumHeight():
            out.append(f"message area not of fixed height: {_name(label)}")
        if label.height() != label.maximumHeight():
            out.append(
                f"message area squeezed: {_name(label)} {label.height()} px of "
                f"{label.maximumHeight()}"
            )
        if label.text():
            need = label.heightForWidth(label.width())
            if need > label.height() + SLACK_PX:
                out.append(
                    f"message cut: {_name(label)} needs {need} px high, has {label.height()} "
                    f"({label.reserved_lines()} lines)"
                )
    return out
