"""The evdev backend: a python-evdev `InputDevice` as a source, and the hotplug opener.

Reads are non-blocking drains of the device's fd, each event stamped with `time.monotonic_ns()`;
`--grab` takes the device exclusively. Never imports Qt; never blocks in `read()`.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from app.core.input import devices
from app.core.types import DeviceInfo, InputEvent

log = logging.getLogger(__name__)


def evdev_device_id(info: DeviceInfo) -> str:
    """Readable id that survives a restart: 'usb 044f:b679 usb-0000:00:14.0-2/input0'."""
    ident = info.identity
    return f"{ident.usb_id} {ident.uniq or ident.phys or info.path}"


class EvdevSource:
    """A python-evdev `InputDevice` as a source: non-blocking drain, optional exclusive grab."""

    def __init__(
        self,
        device: Any,
        *,
        info: DeviceInfo | None = None,
        device_id: str | None = None,
        grab: bool = False,
    ) -> None:
        self._device = device
        self.info = info or devices.device_info_from_evdev(device)
        self.path = self.info.path
        self.device_id = device_id or evdev_device_id(self.info)
        self._grabbed = False
        self._closed = False
        if grab:
            try:
                device.grab()
            except OSError as exc:
                # EBUSY: another program (a game, a remapper) holds the grab already.
                raise OSError(
                    exc.errno,
                    f"{self.path}: cannot get exclusive access ({exc.strerror or exc}); "
                    "another program has grabbed it — close it or run without --grab",
                ) from exc
            self._grabbed = True

    @property
    def grabbed(self) -> bool:
        return self._grabbed

    def fileno(self) -> int | None:
        return None if self._closed else int(self._device.fd)

    def next_due_ns(self) -> int | None:
        return None

    def read(self, now_ns: int) -> list[InputEvent]:
        out: list[InputEvent] = []
        try:
            events = list(self._device.read())
        except BlockingIOError:
            return out
        t_read = time.monotonic_ns()
        append = out.append
        for ev in events:
            append(
                InputEvent(
                    ev.type, ev.code, ev.value, t_read, ev.sec * 1_000_000_000 + ev.usec * 1000
                )
            )
        return out

    def current_state(self) -> dict[int, int]:
        return {code: int(self._device.absinfo(code).value) for code in self.info.axes}

    def key_state(self) -> dict[int, int]:
        try:
            active = set(self._device.active_keys())
        except AttributeError:
            return {}
        return {code: int(code in active) for code in self.info.buttons}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._grabbed:
            try:
                self._device.ungrab()
            except OSError as exc:  # ENODEV after unplug: nothing left to release
                log.debug("%s: ungrab: %s", self.path, exc)
            self._grabbed = False
        try:
            self._device.close()
        except OSError as exc:
            log.debug("%s: close: %s", self.path, exc)


def open_evdev_source(
    path: str, *, grab: bool = False, opener: devices.Opener | None = None
) -> EvdevSource | None:
    """Source for one node if it is a control device; None for keyboards, mice and such.

    Raises OSError with the fix in its message when the node cannot be opened."""
    try:
        info, device = devices.probe(path, opener)
    except PermissionError as exc:
        raise PermissionError(exc.errno, f"{path}: permission denied; {devices.UDEV_FIX}") from exc
    if info is None:
        return None
    try:
        return EvdevSource(device, info=info, grab=grab)
    except OSError:
        device.close()
        raise


def hotplug_opener(*, grab: bool = False) -> Any:
    """Opener for the loop's hotplug: a new node becomes a source, or None (logged) if it is not
    a control device or cannot be opened."""

    def open_node(path: str) -> EvdevSource | None:
        try:
            return open_evdev_source(path, grab=grab)
        except OSError as exc:
            log.warning("new input device %s not opened: %s", path, exc)
            return None

    return open_node
