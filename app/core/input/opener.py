"""Open the sources a command-line spec names (`evdev`, `evdev:NODE`, `evemu:FILE`, `demo`,
`log:FILE`). Sits above the concrete sources and picks one by its spec; they never import it.
"""

from __future__ import annotations

import errno
import os
import stat
import threading

from app.core.input import devices
from app.core.input.demo import VehicleView, demo_sources
from app.core.input.evdev_source import EvdevSource, open_evdev_source
from app.core.input.evemu import open_evemu_source
from app.core.input.log_replay import open_log_sources
from app.core.input.source import Source

SPEC_FORMS = (
    "evdev (all discovered devices), evdev:/dev/input/eventN, evemu:FILE (evemu:- = stdin), "
    "demo, log:FILE"
)


def waits_for_a_writer(spec: str) -> bool:
    """True for an `evemu:` spec naming a stream, stdin (`evemu:-`) or a FIFO: opening it waits
    for the writer's header (up to 30 s), so a window opens it off its GUI thread. Looks at the
    path only (a stat): never opens it, never blocks; a path that cannot be looked at is False
    (opening it says what is wrong, at once)."""
    kind, _sep, arg = spec.partition(":")
    if kind.strip().lower() != "evemu" or not arg:
        return False
    if arg == "-":
        return True
    try:
        return stat.S_ISFIFO(os.stat(arg).st_mode)
    except (OSError, ValueError):
        return False


def open_sources(
    spec: str,
    *,
    input_dir: str = devices.DEFAULT_INPUT_DIR,
    grab: bool = False,
    vehicle: VehicleView | None = None,
    header_timeout_s: float = 30.0,
    cancel: threading.Event | None = None,
) -> list[Source]:
    """Sources for a command-line spec (see SPEC_FORMS). Raises ValueError / OSError with a message
    that names the spec and the fix. `vehicle` (the vehicle as telemetry shows it) lets the demo
    pilot fly on the vehicle's climb and altitude and wait for its arm. An evemu stream waits up
    to `header_timeout_s` for its header; `cancel` set by another thread ends that wait
    (untrusted.WaitCancelled)."""
    kind, sep, arg = spec.partition(":")
    kind = kind.strip().lower()
    if kind == "evdev" and not sep:
        found, opened = devices.discover(input_dir, keep_open=True)
        sources: list[Source] = []
        try:
            for info in found.devices:
                sources.append(EvdevSource(opened.pop(info.path), info=info, grab=grab))
        except OSError:
            for src in sources:
                src.close()
            for dev in opened.values():
                dev.close()
            raise
        if not sources:
            raise OSError(errno.ENODEV, found.explanation())
        return sources
    if kind == "evdev":
        if not arg:
            raise ValueError(f"source {spec!r}: give the device node, e.g. evdev:/dev/input/event3")
        source = open_evdev_source(arg, grab=grab)
        if source is None:
            raise ValueError(
                f"source {spec!r}: {arg} is not a joystick, throttle or pedals "
                "(no absolute axes or joystick buttons); see `motion-cockpit devices`"
            )
        return [source]
    if kind == "evemu":
        if not arg:
            raise ValueError(f"source {spec!r}: give a recording file, or - for stdin")
        return [open_evemu_source(arg, header_timeout_s=header_timeout_s, cancel=cancel)]
    if kind == "demo" and not arg:
        return list(demo_sources(vehicle=vehicle))
    if kind == "log":
        if not arg:
            raise ValueError(f"source {spec!r}: give a session log file (log:FILE.csv)")
        return list(open_log_sources(arg))
    raise ValueError(f"unknown source {spec!r}; valid forms: {SPEC_FORMS}")
