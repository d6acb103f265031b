"""`motion-cockpit calibrate`: the calibration wizard's steps in a terminal, for a headless cockpit.

Same capture object as the GUI wizard (`app.core.processing.calibration.CalibrationCapture`):
move every axis to both ends → let go → one movement per function (axis and inversion detected)
→ a profile saved for the device's vendor:product. Nothing is written until the last step, and
an existing profile is only replaced atomically, so Ctrl-C at any point leaves it untouched.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

from app.commands._arguments import short_seconds

STEP_TIMEOUT_S = 30.0
SETTLE_START_S = 0.3


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "calibrate",
        help="calibrate one device in the terminal and save its profile",
        description=(
            "Calibrate a joystick, throttle or pedals without the GUI: capture the range of "
            "every axis, the centre and noise at rest (dead zone proposed from it), then which "
            "axis does what, by moving it. Saves a user profile for the device's vendor:product."
        ),
    )
    p.add_argument(
        "source",
        metavar="SOURCE",
        help="the device: evdev:/dev/input/eventN, or evemu:FILE (a recording), or demo",
    )
    p.add_argument("--device", metavar="ID", help="which device of a multi-device source")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="FILE",
        help="profile file to write (default: the user profile dir)",
    )
    p.add_argument("--name", help="profile name (default: the device's name)")
    p.add_argument(
        "--rest",
        type=short_seconds,
        default=2.0,
        metavar="S",
        help="how long to hold still for centre and noise (default 2 s)",
    )
    p.add_argument("--grab", action="store_true", help="exclusive access while calibrating")
    p.set_defaults(func=run)


class _Feed:
    """The input loop on its own thread, handing the chosen device's batches to the capture."""

    def __init__(self, sources: list, device_id: str, feed: Callable) -> None:
        from app.core.input.loop import InputLoop

        self._lock = threading.Lock()
        self._feed = feed
        self._device_id = device_id
        self.lost = ""
        self.loop = InputLoop(self._on_batch, self._on_event)
        for source in sources:
            self.loop.add_source(source)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self.loop.run, args=(self._stop,), daemon=True)

    def _on_batch(self, batch) -> None:
        if batch.device_id == self._device_id:
            with self._lock:
                self._feed(batch)

    def _on_event(self, event) -> None:
        if event.kind == "lost" and event.device_id == self._device_id:
            self.lost = event.reason or "device lost"

    def locked(self):
        return self._lock

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.loop.wake()
        self._thread.join(timeout=2.0)
        self.loop.close()


def _ask(prompt: str) -> None:
    print(prompt, flush=True)
    line = sys.stdin.readline()
    if not line:
        raise EOFError


def run(args: argparse.Namespace) -> int:
    from app.core import untrusted, xdg
    from app.core.input.opener import open_sources
    from app.core.processing.calibration import (
        CalibrationCapture,
        CalibrationError,
        step_instruction,
        steps_for,
    )
    from app.core.processing.profiles import (
        MatchRule,
        ProfileError,
        ProfileStore,
        save_profile,
    )

    if args.output is not None:
        try:  # before the wizard: a FIFO or a device named as the profile is said now, not last
            untrusted.check_output_file(args.output)
        except untrusted.UntrustedInputError as exc:
            print(
                f"calibrate: -o {untrusted.short_path(args.output)}: {exc.message}", file=sys.stderr
            )
            return 2
    try:
        sources = open_sources(args.source, grab=args.grab)
    except (OSError, ValueError) as exc:
        print(f"calibrate: {exc}", file=sys.stderr)
        return 2
    chosen = [s for s in sources if args.device in (None, s.device_id)]
    if not chosen:
        ids = ", ".join(s.device_id for s in sources)
        print(
            f"calibrate: no device {args.device!r} in {args.source} (it has: {ids})",
            file=sys.stderr,
        )
        return 2
    source = chosen[0]
    info = source.info
    store = ProfileStore(xdg.shipped_profiles_dir(), xdg.user_profiles_dir())
    base = store.find(info)
    capture = CalibrationCapture(info)
    feed = _Feed(sources, source.device_id, capture.feed_batch)
    steps = steps_for(info, base)
    ident = info.identity
    print(
        f"Calibrating {ident.name} ({ident.usb_id}, {info.kind.value}): "
        f"{len(info.axes)} axes; functions to assign: {', '.join(steps) or 'none'}"
    )
    feed.start()
    # A recording or a remote stream does not carry the axes' current values: let the first
    # reports arrive so range capture starts from where the controls are, not from 0.
    time.sleep(SETTLE_START_S)
    try:
        with feed.locked():
            capture.begin_range()
        _ask(
            "1. Move every axis to both ends (stick in circles, twist, throttle, pedals), "
            "then press Enter."
        )
        ranges = capture.ranges()
        for code, (lo, hi) in sorted(ranges.items()):
            print(
                f"   {info.axes[code].name}: {lo}..{hi} (device range "
                f"{info.axes[code].min}..{info.axes[code].max})"
            )
        _ask("2. Let go of everything and keep still; press Enter to start.")
        with feed.locked():
            capture.begin_rest()
        time.sleep(args.rest)
        for code, stats in sorted(capture.rest().items()):
            print(
                f"   {info.axes[code].name}: rest {stats.centre:g}, noise "
                f"{stats.noise_pp} counts peak-to-peak"
            )
        for n, role in enumerate(steps, start=3):
            with feed.locked():
                capture.begin_step(role, +1)
            print(f"{n}. {step_instruction(role, info.kind.value)} ...", flush=True)
            found = _wait_for_step(capture, feed)
            print(
                f"   {role}: {info.axes[found.code].name}{' (inverted)' if found.inverted else ''}"
            )
            _ask("   Let go, then press Enter for the next step.")
        with feed.locked():
            capture.finish()
        for problem in capture.problems():
            print(f"   warning: {problem}")
        profile = capture.build_profile(base, name=args.name or None)
        if ident.usb_id not in profile.match.usb:
            # Saved for this vendor:product (as the wizard does): the id match comes first.
            profile = replace(
                profile,
                match=MatchRule(usb=(ident.usb_id, *profile.match.usb), names=profile.match.names),
            )
        if args.output:
            saved = save_profile(profile, args.output)
        else:
            # The device's one user file, shared with the wizard and the Tuning tab.
            saved = store.save_user_profile(profile)
    except EOFError:
        print("calibrate: input closed before the end; nothing saved", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\ncalibrate: cancelled; nothing saved", file=sys.stderr)
        return 130
    except (CalibrationError, ProfileError, OSError) as exc:
        print(f"calibrate: {exc}; nothing saved", file=sys.stderr)
        return 1
    finally:
        feed.stop()
    print(f"Saved {saved} (matches {ident.usb_id}). Check it: motion-cockpit profile check {saved}")
    return 0


def _wait_for_step(capture, feed: _Feed):
    from app.core.processing.calibration import CalibrationError

    deadline = time.monotonic() + STEP_TIMEOUT_S
    while time.monotonic() < deadline:
        if feed.lost:
            raise CalibrationError(f"the device went away ({feed.lost})")
        now = time.monotonic_ns()
        with feed.locked():
            if capture.detect(now) is not None:
                return capture.accept_step(now)
        time.sleep(0.05)
    with feed.locked():
        return capture.accept_step(time.monotonic_ns())  # raises with what to do
