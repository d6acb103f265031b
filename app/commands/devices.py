"""`motion-cockpit devices`: list joysticks, throttles and pedals, their axes and matching profile.

Read-only: opens each node to read its description and closes it again (no grab). With no
devices, or no permission, it says why and how to fix it, and still exits 0. No Qt.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from app.core import xdg
from app.core.input import devices
from app.core.logs.session_log import axis_to_dict
from app.core.processing.profiles import ProfileStore
from app.core.types import DeviceInfo


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "devices",
        help="list input devices (stick, throttle, pedals) and the profile each one gets",
        description=(
            "List evdev devices with absolute axes or joystick buttons: identity, kind, axes "
            "with their ranges, buttons, and the profile that matches."
        ),
    )
    parser.add_argument("--json", action="store_true", help="machine-readable output")
    parser.add_argument(
        "--input-dir",
        default=devices.DEFAULT_INPUT_DIR,
        help="where the event nodes are (default: %(default)s)",
    )
    parser.set_defaults(func=handler)


def info_to_dict(info: DeviceInfo, profile: str | None) -> dict[str, Any]:
    ident = info.identity
    return {
        "path": info.path,
        "name": ident.name,
        "kind": info.kind.value,
        "usb_id": ident.usb_id,
        "bustype": ident.bustype,
        "version": ident.version,
        "phys": ident.phys,
        "uniq": ident.uniq,
        "axes": [axis_to_dict(a) for a in info.axes.values()],
        "buttons": [devices.button_name(b) for b in info.buttons],
        "profile": profile,
    }


def _axes_text(info: DeviceInfo) -> str:
    return ", ".join(
        f"{a.name.removeprefix('ABS_')} {a.min}..{a.max}"
        + (f" fuzz {a.fuzz}" if a.fuzz else "")
        + (f" flat {a.flat}" if a.flat else "")
        for a in info.axes.values()
    )


def format_table(found: devices.Discovery, profiles: dict[str, str]) -> str:
    rows = [("DEVICE", "KIND", "USB ID", "NAME", "BUTTONS", "PROFILE")]
    for info in found.devices:
        rows.append(
            (
                info.path,
                info.kind.value,
                info.identity.usb_id,
                info.identity.name,
                str(len(info.buttons)),
                profiles.get(info.path, "-"),
            )
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [
        "  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip() for r in rows
    ]
    for info in found.devices:
        lines.append(f"  {info.path}: axes {_axes_text(info) or 'none'}")
    return "\n".join(lines)


def handler(args: argparse.Namespace) -> int:
    found = devices.discover_devices(args.input_dir)
    # One store for all devices, so a broken or duplicate profile file is named once.
    store = ProfileStore(xdg.shipped_profiles_dir(), xdg.user_profiles_dir())
    profiles = {info.path: store.match(info).name for info in found.devices}
    explanation = found.explanation()
    if args.json:
        doc = {
            "input_dir": found.input_dir,
            "devices": [info_to_dict(d, profiles.get(d.path)) for d in found.devices],
            "problems": [
                {"path": p.path, "errno": p.errno, "message": p.message} for p in found.problems
            ],
            "message": explanation,
            "profile_problems": store.problems,
        }
        json.dump(doc, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    if found.devices:
        print(format_table(found, profiles))
    if explanation:
        print(explanation)
    other = [p for p in found.problems if p not in found.permission_denied]
    for problem in other:
        print(f"{problem.path}: {problem.message}", file=sys.stderr)
    for problem in store.problems:
        print(f"devices: profile: {problem}", file=sys.stderr)
    return 0
