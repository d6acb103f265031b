"""Static parts of a pyqtgraph plot drawn once into pixmaps (Qt's item cache).

A pyqtgraph view repaints every item under the region a moving item dirtied, and each item's
paint is Python (the axes with their grid lines, the legend, a fixed curve): at 30-60 Hz that
is most of a plot's frame on the GUI thread, which holds the GIL the input thread needs. An
item with `DeviceCoordinateCache` is painted once into a pixmap and then blitted by Qt in C++
until it changes (its own `update()`, a new range or size), so only what really moves runs
Python paint code. GUI thread only; never on the control path.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from PySide6.QtWidgets import QGraphicsItem

CACHED = QGraphicsItem.CacheMode.DeviceCoordinateCache


def cache_static_items(plot_widget: Any, static_items: Iterable[QGraphicsItem] = ()) -> None:
    """Cache the plot's axes (with their grid), its legend and `static_items` (curves that
    change only when a setting does). The moving items (a live trace, a marker) stay uncached:
    re-rendering a pixmap each frame would cost more than drawing them."""
    plot_item = plot_widget.getPlotItem()
    items: list[QGraphicsItem] = [axis["item"] for axis in plot_item.axes.values()]
    legend = getattr(plot_item, "legend", None)
    if legend is not None:
        items.append(legend)
    items.extend(static_items)
    for item in items:
        item.setCacheMode(CACHED)
