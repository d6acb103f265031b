"""The source protocol the input loop reads, and the errors every source raises.

A source is a device the loop can wait on (`fileno()`) or a timed producer (`next_due_ns()`);
`read(now_ns)` never blocks and returns the events available now, each stamped with
`time.monotonic_ns()` at read (the kernel's own stamp kept as `t_kernel_ns`). The concrete
sources (evdev, evemu, demo, log replay) import this module; nothing here imports them (the
spec opener above them is `opener.py`). Never imports Qt.
"""

from __future__ import annotations

import errno
import logging
import os
import stat
from typing import Protocol, runtime_checkable

from app.core.types import DeviceInfo, InputEvent

log = logging.getLogger(__name__)


class SourceEnded(OSError):
    """A finite source (a recording) has delivered its last event."""

    def __init__(self, message: str) -> None:
        super().__init__(errno.ENODATA, message)


@runtime_checkable
class Source(Protocol):
    """What the input loop reads (docs/architecture.md "Input").

    Optional attribute `can_stall` (default False): True for a source that can fall silent
    without telling us (a stream), the only kind the loop calls stale (`loop.can_stall`)."""

    device_id: str
    info: DeviceInfo

    def fileno(self) -> int | None:
        """Selectable fd, or None for purely timed sources."""
        ...

    def next_due_ns(self) -> int | None:
        """Timed sources: monotonic time of the next event; None = wait on the fd only."""
        ...

    def read(self, now_ns: int) -> list[InputEvent]:
        """Events available now (non-blocking). Raises OSError when the device is gone."""
        ...

    def current_state(self) -> dict[int, int]:
        """Absolute axes' current values (SYN_DROPPED resync)."""
        ...

    def key_state(self) -> dict[int, int]:
        """Buttons' current state, code -> 0/1 (SYN_DROPPED resync)."""
        ...

    def close(self) -> None: ...


def close_all(sources: list[Source]) -> None:
    """Close sources, logging (not raising) what fails: used on shutdown paths."""
    for src in sources:
        try:
            src.close()
        except OSError as exc:
            log.warning("closing %s: %s", getattr(src, "device_id", src), exc)


def is_fifo_or_tty(fd: int) -> bool:
    """True when `fd` is a pipe, FIFO, socket or terminal (data arrives over time)."""
    mode = os.fstat(fd).st_mode
    return stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode) or stat.S_ISCHR(mode)
