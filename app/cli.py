"""Command-line entry point: `motion-cockpit [GUI options] | SUBCOMMAND ...`.

Subcommands live in `app.commands` (one module each, discovered here). With no subcommand the
GUI starts; that import is deferred so headless subcommands never load Qt.

The first statement installs the bridge's signal handling (`app.signal_pipe`) for a `bridge`
command line, before anything slow is imported: a SIGUSR1 (e-stop) or SIGTERM from then on is
kept and acted on, never the kernel's default (exit -10 / -15).
"""

from __future__ import annotations

import sys

from app import signal_pipe

signal_pipe.install_early(sys.argv)

import argparse  # noqa: E402  (after the signal handlers, on purpose)
import importlib  # noqa: E402
import os  # noqa: E402
import pkgutil  # noqa: E402

from app import __version__  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="motion-cockpit",
        description=(
            "Cockpit for joystick, throttle and rudder pedals: reads evdev devices, cleans the "
            "signals and flies a MAVLink vehicle (PX4 / ArduPilot SITL or the built-in "
            "simulated vehicle). With no subcommand the GUI starts."
        ),
    )
    parser.add_argument("--version", action="version", version=f"motion-cockpit {__version__}")
    import app.commands as commands_pkg

    subparsers = parser.add_subparsers(dest="command", metavar="SUBCOMMAND")
    gui_hook = None
    for info in sorted(pkgutil.iter_modules(commands_pkg.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue  # shared helpers, not a command
        module = importlib.import_module(f"app.commands.{info.name}")
        if info.name == "gui":
            gui_hook = module
            continue
        module.register(subparsers)
    if gui_hook is not None:
        gui_hook.add_gui_arguments(parser)
        parser.set_defaults(func=gui_hook.run_gui)
    return parser


# The input thread must get the GIL back quickly when an event arrives while another thread
# (GUI refresh, telemetry, the built-in vehicle) runs Python code: 5 ms by default, 0.5 ms here.
CONTROL_SWITCH_INTERVAL_S = 0.0005


def main(argv: list[str] | None = None) -> int:
    sys.setswitchinterval(CONTROL_SWITCH_INTERVAL_S)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit:  # --help, --version, a bad argument: no bridge runs
        signal_pipe.release_early()
        raise
    if args.command != "bridge":
        signal_pipe.release_early()  # another command after all: its signals as they were
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 0
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # Output piped into `head` or similar, which closed early: not an error of ours.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    sys.exit(main())
