"""`motion-cockpit profile list | check PATH...`: see which profiles exist and validate files.

`list` shows shipped and user profiles with their match rules (and which user file hides which
shipped one), and every profile file that failed to load with its problems. `check` validates
the given files: exit 0 when all are valid, 1 with one `FILE: FIELD: what is wrong` line per
problem otherwise. Read-only: never writes or "fixes" a file. No Qt.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from app.core.processing.profiles import (
    ProfileEntry,
    ProfileError,
    ProfileStore,
    axis_name,
    load_profile,
)
from app.core.types import ROLE_UNUSED
from app.core.untrusted import display_path


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "profile",
        help="list device profiles or check profile files",
        description="Device profiles: list the shipped and user ones, or validate files.",
    )
    actions = parser.add_subparsers(dest="profile_command", metavar="ACTION")
    listing = actions.add_parser(
        "list",
        help="shipped and user profiles with their match rules, and any that failed to load",
    )
    listing.add_argument("--json", action="store_true", help="machine-readable output")
    listing.add_argument(
        "--shipped-dir", type=Path, default=None, help="shipped profiles (default: built in)"
    )
    listing.add_argument(
        "--user-dir", type=Path, default=None, help="user profiles (default: XDG config dir)"
    )
    listing.set_defaults(func=list_handler)
    check = actions.add_parser(
        "check",
        help="validate profile files: exit 0 if all are valid, 1 with one line per problem",
    )
    check.add_argument("paths", nargs="+", type=Path, metavar="PATH")
    check.add_argument("-q", "--quiet", action="store_true", help="print problems only")
    check.set_defaults(func=check_handler)
    parser.set_defaults(func=lambda args: _usage(parser))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help(sys.stderr)
    return 2


def _roles(entry: ProfileEntry) -> str:
    if entry.profile is None:
        return ""
    roles = [
        f"{role}={axis_name(code)}{'(inv)' if entry.profile.axes[code].invert else ''}"
        for code, cfg in sorted(entry.profile.axes.items())
        if (role := cfg.role) != ROLE_UNUSED
    ]
    return " ".join(roles)


def _entry_dict(entry: ProfileEntry, notices: list[str]) -> dict[str, Any]:
    profile = entry.profile
    prefix = f"{display_path(entry.path)}: "
    return {
        "path": display_path(entry.path),
        "origin": entry.origin,
        "valid": profile is not None,
        "name": profile.name if profile else None,
        "usb": list(profile.match.usb) if profile else [],
        "names": list(profile.match.names) if profile else [],
        "roles": (
            {
                cfg.role: axis_name(code)
                for code, cfg in profile.axes.items()
                if cfg.role != ROLE_UNUSED
            }
            if profile
            else {}
        ),
        "overridden_by": str(entry.overridden_by) if entry.overridden_by else None,
        "problems": list(entry.problems),
        # Duplicate usb ids and broken overrides this file is part of (named first in the line).
        "notices": [n for n in notices if n.startswith(prefix)],
    }


def list_handler(args: argparse.Namespace) -> int:
    store = ProfileStore(args.shipped_dir, args.user_dir)
    entries = store.entries()
    if args.json:
        print(json.dumps([_entry_dict(e, store.notices) for e in entries], indent=2))
        return 0
    for origin, directory in (("shipped", store.shipped_dir), ("user", store.user_dir)):
        mine = [e for e in entries if e.origin == origin]
        print(f"{origin} profiles ({directory}):")
        if not mine:
            note = "" if directory.is_dir() else " (directory does not exist yet)"
            print(f"  none{note}")
        for entry in mine:
            if entry.profile is None:
                print(f"  {display_path(entry.path.name)}: FAILED TO LOAD")
                for problem in entry.problems:
                    print(f"      {problem}")
                continue
            hidden = f"  [replaced by {entry.overridden_by}]" if entry.overridden_by else ""
            print(f"  {display_path(entry.path.name)}: {entry.profile.name}{hidden}")
            print(f"      match: {entry.profile.match.describe()}")
            roles = _roles(entry)
            if roles:
                print(f"      roles: {roles}")
    for notice in store.notices:
        print(f"note: {notice}")
    failed = [e for e in entries if e.profile is None]
    if failed:
        print(f"{len(failed)} profile file(s) failed to load; fix them or remove them.")
    return 0


def check_handler(args: argparse.Namespace) -> int:
    bad = 0
    for path in args.paths:
        try:
            profile = load_profile(path)
        except ProfileError as exc:
            bad += 1
            for problem in exc.problems:
                print(problem, file=sys.stderr)
            continue
        if not args.quiet:
            print(f"{display_path(path)}: ok ({profile.name}; {profile.match.describe()})")
    if bad:
        print(f"{bad} of {len(args.paths)} profile file(s) invalid", file=sys.stderr)
        return 1
    return 0
