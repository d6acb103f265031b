"""`motion-cockpit record DEVICE -o FILE`: record a real device in evemu format for bug reports.

DEVICE is /dev/input/eventN, a usb id (044f:b679) or part of the name. The file replays with
`--source evemu:FILE` and reads in evemu-replay. Reads without grabbing; stops after --duration
or on Ctrl-C. No Qt.

FILE may be a FIFO that a live reader takes the recording from (`bridge --source evemu:FIFO` in
another terminal): the command says it waits for that reader and waits at most
--reader-timeout seconds (default 30, as the reader waits for its writer), never in open().
"""

from __future__ import annotations

import argparse
import select
import sys
import time
from typing import Any

from app.commands._arguments import seconds
from app.core import untrusted
from app.core.input import devices, evemu

READER_TIMEOUT_S = 30.0


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "record",
        help="record an input device to an evemu file (for bug reports and new profiles)",
        description=(
            "Write an evemu-record 1.3 recording of DEVICE (/dev/input/eventN, a usb id like "
            "044f:b679, or part of its name). Move every axis through its full range and press "
            "each button once so the recording shows the whole device."
        ),
    )
    parser.add_argument("device", help="/dev/input/eventN, vendor:product, or part of the name")
    parser.add_argument("-o", "--output", required=True, help="recording file to write")
    parser.add_argument(
        "--duration", type=seconds, default=None, help="stop after S seconds (default: Ctrl-C)"
    )
    parser.add_argument(
        "--reader-timeout",
        type=seconds,
        default=READER_TIMEOUT_S,
        metavar="S",
        help="when the output is a FIFO: wait at most S seconds for a program to read it, "
        f"e.g. `motion-cockpit bridge --source evemu:FIFO` (default {READER_TIMEOUT_S:g})",
    )
    parser.add_argument("--input-dir", default=devices.DEFAULT_INPUT_DIR, help=argparse.SUPPRESS)
    parser.set_defaults(func=handler)


def record(
    device: Any,
    out_path: str,
    *,
    duration_s: float | None,
    clock: Any = time.monotonic,
    reader_timeout_s: float = READER_TIMEOUT_S,
) -> int:
    """Record `device` (a python-evdev InputDevice) into `out_path`. Returns events written.
    A FIFO is waited for (a reader) at most `reader_timeout_s`: UntrustedInputError after."""
    description = evemu.device_from_evdev(device)
    phys = getattr(device, "phys", "") or ""
    comments = [
        "Recorded by motion-cockpit record",
        f"Device node: {getattr(device, 'path', '?')}  phys: {phys}",
    ]

    def say_waiting() -> None:
        print(
            f"record: {out_path}: waiting for a reader on the FIFO (up to {reader_timeout_s:g} s;"
            " Ctrl-C to stop)",
            file=sys.stderr,
            flush=True,
        )

    fd = untrusted.open_for_writing(out_path, reader_timeout_s, announce=say_waiting)
    deadline = None if duration_s is None else clock() + duration_s
    with open(fd, "w", encoding="utf-8") as fp:
        writer = evemu.EvemuWriter(fp, description, comments)
        try:
            writer.flush()  # a Ctrl-C once the header is out ends the recording, never a traceback
            while deadline is None or clock() < deadline:
                left = 0.5 if deadline is None else max(0.0, min(0.5, deadline - clock()))
                ready, _, _ = select.select([device.fd], [], [], left)
                if not ready:
                    continue
                try:
                    events = list(device.read())
                except BlockingIOError:
                    continue
                for ev in events:
                    t_ns = ev.sec * 1_000_000_000 + ev.usec * 1000
                    writer.write_event(t_ns, ev.type, ev.code, ev.value)
                writer.flush()
        except KeyboardInterrupt:
            pass  # Ctrl-C is the normal way to end an open-ended recording
        return writer.events_written


def handler(args: argparse.Namespace) -> int:
    try:
        path = devices.resolve_device(args.device, args.input_dir)
    except LookupError as exc:
        print(f"record: {exc}", file=sys.stderr)
        return 2
    try:
        from evdev import InputDevice

        device = InputDevice(path)
    except PermissionError:
        print(f"record: {path}: permission denied. Fix: {devices.UDEV_FIX}.", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"record: cannot open {path}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    try:
        print(f"recording {device.name} ({path}) to {args.output}; Ctrl-C to stop", file=sys.stderr)
        try:
            count = record(
                device, args.output, duration_s=args.duration, reader_timeout_s=args.reader_timeout
            )
        except untrusted.UntrustedInputError as exc:
            print(
                f"record: {args.output}: {exc.message}; start the reader first (e.g. "
                f"`motion-cockpit bridge --source evemu:{args.output}`), or give a regular file "
                "name",
                file=sys.stderr,
            )
            return 1
        except OSError as exc:
            print(f"record: {args.output}: {exc.strerror or exc}", file=sys.stderr)
            return 1
    finally:
        device.close()
    print(f"wrote {count} events to {args.output}", file=sys.stderr)
    return 0
