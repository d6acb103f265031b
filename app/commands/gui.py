"""The bare `motion-cockpit` command: opens the cockpit window.

`app/cli.py` calls `add_gui_arguments(parser)` on the top-level parser and `run_gui(args)` when
no subcommand is given. Qt is imported inside `run_gui` only, so headless subcommands (bridge,
devices, analyze) never load it and the GUI's own start-up stays short. This module never
touches the control path.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from app.commands._arguments import seconds_or_zero

DEFAULT_SIZE = (1600, 1000)


MINIMUM_SIZE = (1024, 600)  # app.main_window.MINIMUM_SIZE, without importing Qt here


def _window_size(text: str) -> tuple[int, int]:
    """'1024x600' -> (1024, 600); argparse turns the ValueError into a usage message."""
    width, sep, height = text.lower().partition("x")
    try:
        size = (int(width), int(height)) if sep else None
    except ValueError:
        size = None
    if size is None or not (
        MINIMUM_SIZE[0] <= size[0] <= 16384 and MINIMUM_SIZE[1] <= size[1] <= 16384
    ):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give WIDTHxHEIGHT in pixels, at least "
            f"{MINIMUM_SIZE[0]}x{MINIMUM_SIZE[1]} (e.g. 1920x1080)"
        )
    return size


def add_gui_arguments(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("GUI (no subcommand)")
    group.add_argument(
        "--demo",
        action="store_true",
        help="fly the scripted demo pilot against the built-in simulated vehicle (implies --fly "
        "there; with --mavlink it never engages or arms by itself)",
    )
    group.add_argument(
        "--fly",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="engage and arm by itself once the controls are neutral (default: on with --demo, "
        "off otherwise)",
    )
    group.add_argument(
        "--source",
        action="append",
        metavar="SPEC",
        help="input source (repeatable): evdev, evdev:/dev/input/eventN, evemu:FILE, demo, "
        "log:FILE (default: the remembered sources, normally evdev)",
    )
    group.add_argument(
        "--mavlink",
        metavar="URL",
        help="MAVLink connection for this run, e.g. udpin:127.0.0.1:14550 (default: the "
        "remembered one; empty = built-in simulated vehicle)",
    )
    group.add_argument(
        "--motion-out",
        metavar="SPEC",
        help="motion platform output for this run: udp:HOST:PORT or serial:DEVICE,BAUD "
        "(default: the remembered one; empty = no platform)",
    )
    group.add_argument(
        "--motion-config",
        metavar="FILE",
        help="motion cueing / platform configuration (JSON) for this run (default: the "
        "remembered one, else the shipped default rig)",
    )
    group.add_argument(
        "--log-dir", type=Path, metavar="DIR", help="start a session log in DIR right away"
    )
    group.add_argument(
        "--screenshot",
        type=Path,
        metavar="FILE.png",
        help="render the window to FILE.png (after --quit-after seconds) and exit",
    )
    group.add_argument(
        "--quit-after",
        type=seconds_or_zero,
        metavar="SECONDS",
        help="close the window after SECONDS (with --screenshot: take it then; default 5)",
    )
    group.add_argument(
        "--size",
        type=_window_size,
        metavar="WxH",
        help="open the window at this size in pixels, e.g. 1024x600 (default: the remembered "
        f"size; with --screenshot {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]}); the smallest is "
        f"{MINIMUM_SIZE[0]}x{MINIMUM_SIZE[1]}",
    )
    group.add_argument(
        "--tab",
        metavar="NAME",
        help="open with this tab shown: Tuning, Mapping, Connections, 'Session log' or Motion "
        "(handy with --screenshot)",
    )
    group.add_argument(
        "--settings",
        type=Path,
        metavar="FILE",
        help="settings file to read and write (default: XDG config dir / settings.json)",
    )


def environ_uses_xcb_without_display() -> bool:
    from app.platform_check import uses_xcb

    return uses_xcb() and not os.environ.get("DISPLAY")


def run_gui(args: argparse.Namespace) -> int:
    t_start = time.monotonic()
    quit_after = args.quit_after
    if args.screenshot is not None and quit_after is None:
        quit_after = 5.0
    if quit_after is not None and quit_after < 0:
        print("motion-cockpit: --quit-after must be 0 or more seconds", file=sys.stderr)
        return 2
    if args.screenshot is not None and args.screenshot.suffix.lower() != ".png":
        print(f"motion-cockpit: --screenshot {args.screenshot}: give a .png file", file=sys.stderr)
        return 2
    if args.screenshot is not None:
        from app.core import untrusted

        try:  # before the window opens: a FIFO named as the picture would block Qt's save
            untrusted.check_output_file(args.screenshot)
        except untrusted.UntrustedInputError as exc:
            shown = untrusted.short_path(args.screenshot)
            print(f"motion-cockpit: --screenshot {shown}: {exc.message}", file=sys.stderr)
            return 2
    no_screen = not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY")
    if args.screenshot is not None and no_screen:
        # Screenshots work without a screen: render offscreen.
        os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    elif no_screen and not os.environ.get("QT_QPA_PLATFORM"):
        # Qt would abort with a platform-plugin error; say what to do instead.
        print(
            "motion-cockpit: no display (DISPLAY / WAYLAND_DISPLAY unset), so the cockpit window "
            "cannot open. Headless, use `motion-cockpit bridge --source demo --engage --arm` (or "
            "--source evdev); for a picture, add --screenshot FILE.png; or set "
            "QT_QPA_PLATFORM=offscreen.",
            file=sys.stderr,
        )
        return 2
    if environ_uses_xcb_without_display():
        print(
            "motion-cockpit: QT_QPA_PLATFORM=xcb but DISPLAY is unset, so the cockpit window "
            "cannot open. Set DISPLAY, or use `motion-cockpit bridge` headless.",
            file=sys.stderr,
        )
        return 2
    from app.platform_check import check_xcb

    # Before Qt loads its xcb plugin: a missing system library is named with the install line
    # instead of Qt's abort ("could not load the Qt platform plugin xcb").
    missing = check_xcb()
    if missing:
        print(missing, file=sys.stderr)
        return 3

    from PySide6.QtCore import QByteArray, QTimer
    from PySide6.QtWidgets import QApplication

    from app.main_window import MainWindow, StartOptions
    from app.settings import load_settings
    from app.widgets.theme import apply_theme

    settings, problems = load_settings(args.settings)
    for problem in problems:
        print(f"motion-cockpit: settings: {problem}", file=sys.stderr)
    if args.demo:
        sources: tuple[str, ...] = ("demo",)
    elif args.source:
        sources = tuple(args.source)
    else:
        sources = tuple(settings.sources) or ("evdev",)
    fly = args.fly if args.fly is not None else bool(args.demo)
    options = StartOptions(
        sources=sources,
        fly=fly,
        fly_explicit=bool(args.fly),  # --fly: automation on a real link too (--demo alone: not)
        log_dir=args.log_dir,
        mavlink=args.mavlink,
        motion_out=args.motion_out,
        motion_config=args.motion_config,
        demo_fallback=not args.source and not args.demo,
    )

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("motion-cockpit")
    app.setApplicationDisplayName("Motion Cockpit")
    app.setDesktopFileName("motion-cockpit")
    apply_theme(app)
    window = MainWindow(settings, options, settings_file=args.settings)
    window.freeze_heap = True  # no 60 ms full garbage collections in flight (main_window.py)
    # A picture is no session of the user's: its size and tab never reach settings.json.
    window.keep_settings = args.screenshot is None
    if args.tab is not None and not window.select_tab(args.tab):
        names = ", ".join(repr(n) for n in window.tab_names())
        print(f"motion-cockpit: --tab {args.tab!r}: no such tab; choose {names}", file=sys.stderr)
        window.close()
        return 2
    if args.size is not None:
        window.resize(*args.size)
    elif settings.geometry and args.screenshot is None:
        window.restoreGeometry(QByteArray.fromHex(settings.geometry.encode("ascii")))
    else:
        window.resize(*DEFAULT_SIZE)
    window.show()
    startup_s = time.monotonic() - t_start
    window.statusBar().showMessage(f"window up in {startup_s:.2f} s; starting the core…")
    for problem in problems:
        window.statusBar().showMessage(f"settings: {problem}", 8000)
    # Start the core after the window is on screen: the pilot sees the cockpit at once.
    QTimer.singleShot(0, window.start_core)

    result = {"code": 0}
    if quit_after is not None:

        def finish() -> None:
            if args.screenshot is not None:
                window.refresh()
                image = window.grab()
                args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                if image.isNull() or not image.save(str(args.screenshot), "PNG"):
                    print(f"motion-cockpit: could not write {args.screenshot}", file=sys.stderr)
                    result["code"] = 1
                else:
                    print(
                        f"motion-cockpit: screenshot {args.screenshot} written "
                        f"({image.width()}x{image.height()}, window up in {startup_s:.2f} s)"
                    )
            window.close()

        QTimer.singleShot(int(quit_after * 1000), finish)
    code = app.exec()
    return result["code"] or int(code)
