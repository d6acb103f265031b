"""The profile store: shipped profiles plus the user's (XDG override), atomic saving, matching.

Saving is atomic (temp file in the same directory, fsync, os.replace) and refuses to replace a
file that is not a valid profile now, so a user's broken file is never silently lost.

Rules the store keeps (docs/profile-format.md "Matching a device"):
- a file that fails to load is named in `problems` once and left byte-identical; it never stops
  the other profiles from loading (readers refuse FIFOs, devices and oversized files unread);
- when two profiles of the same origin claim one USB id, the most recently modified file wins
  (the one saved last), at equal times the first file name; both paths are named in `problems`;
- a broken user file with a shipped file's name does not replace it, and that is reported;
- one user file per device identity: `user_path_for` picks it and `save_user_profile` writes it,
  for the calibration wizard, the Tuning tab and the `calibrate` command alike; listeners
  (`add_listener`) hear of every save so every panel can reload.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

from app.core import untrusted, xdg
from app.core.processing.profiles.format import (
    Profile,
    ProfileError,
    load_profile,
    parse_profile,
    profile_to_dict,
)
from app.core.processing.profiles.generic import generic_profile
from app.core.types import DeviceInfo


def save_profile(profile: Profile, path: str | Path) -> Path:
    """Write `profile` to `path` atomically (temp file in the same dir, fsync, os.replace).

    Refuses (ProfileError) to replace an existing file that is not a valid profile now: that file
    is the user's and may hold work; fix or remove it, or save under another name."""
    path = Path(path)
    if path.exists():
        try:
            load_profile(path)
        except ProfileError as exc:
            raise ProfileError(
                [
                    f"{path}: (file): not saved: the existing file is not a valid profile and is "
                    "left untouched; fix or remove it, or save under another name",
                    *exc.problems,
                ]
            ) from exc
    document = profile_to_dict(profile)
    parse_profile(document, path)  # never write what we could not read back
    text = json.dumps(document, indent=2, ensure_ascii=False) + "\n"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise ProfileError([f"{path}: (file): cannot create: {exc.strerror or exc}"]) from exc
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except OSError as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp_name)
        raise ProfileError([f"{path}: (file): cannot write: {exc.strerror or exc}"]) from exc
    _fsync_dir(path.parent)
    return path


def _fsync_dir(directory: Path) -> None:
    # Makes the rename itself durable; some filesystems refuse O_RDONLY fsync on dirs, harmless.
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def profile_filename(name: str) -> str:
    """'Logitech Extreme 3D Pro' → 'logitech-extreme-3d-pro.json'."""
    slug = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return f"{slug or 'profile'}.json"


ORIGIN_SHIPPED = "shipped"
ORIGIN_USER = "user"
ORIGIN_GENERIC = "generic"


@dataclass(frozen=True, slots=True)
class ProfileEntry:
    """One profile file: where it is, whether it loaded, and whether a user file hides it."""

    path: Path
    origin: str  # "shipped" or "user"
    profile: Profile | None
    problems: tuple[str, ...] = ()
    overridden_by: Path | None = None
    mtime_ns: int = 0  # when the file was last modified (the duplicate rule's tie-break)

    @property
    def active(self) -> bool:
        return self.profile is not None and self.overridden_by is None


@dataclass(frozen=True, slots=True)
class ProfileMatch:
    """What `ProfileStore.match_entry` found for a device: the profile and where it came from.

    `origin` is "user", "shipped" or "generic" (derived from the device, no file); `path` is the
    file (None for generic); `others` are files that matched as strongly and lost the duplicate
    rule (newest file wins)."""

    profile: Profile
    origin: str
    path: Path | None
    others: tuple[Path, ...] = ()


SaveListener = Callable[[Path, Profile], None]


class ProfileStore:
    """Shipped profiles plus the user's, the user's winning.

    A valid user file with the same file name as a shipped one replaces it; when matching a
    device, a vendor:product match beats a name match, at equal strength a user profile beats
    a shipped one, and among files of one origin the newest wins. Files that fail to load are
    listed in `problems` and left untouched."""

    def __init__(self, shipped_dir: Path | None = None, user_dir: Path | None = None) -> None:
        self.shipped_dir = xdg.shipped_profiles_dir() if shipped_dir is None else Path(shipped_dir)
        self.user_dir = xdg.user_profiles_dir() if user_dir is None else Path(user_dir)
        self._entries: list[ProfileEntry] = []
        self._notices: list[str] = []
        self._listeners: list[SaveListener] = []
        self.reload()

    def reload(self) -> None:
        shipped = self._scan(self.shipped_dir, ORIGIN_SHIPPED)
        user = self._scan(self.user_dir, ORIGIN_USER)
        valid_user = {e.path.name: e.path for e in user if e.profile is not None}
        broken_user = {e.path.name: e.path for e in user if e.profile is None}
        notices: list[str] = []
        for entry in shipped:
            if entry.path.name in broken_user:
                notices.append(
                    f"{untrusted.display_path(broken_user[entry.path.name])}: (file): does not "
                    f"load, so it does not replace the shipped {entry.path.name}; the shipped "
                    "profile is used until this file is fixed or removed"
                )
        shipped = [
            replace(e, overridden_by=valid_user[e.path.name]) if e.path.name in valid_user else e
            for e in shipped
        ]
        self._entries = shipped + user
        notices.extend(self._duplicate_notices())
        self._notices = notices

    @staticmethod
    def _scan(directory: Path, origin: str) -> list[ProfileEntry]:
        if not directory.is_dir():
            return []
        entries = []
        try:
            paths = sorted(directory.glob("*.json"))
        except OSError:
            return []
        for path in paths:
            try:
                mtime_ns = path.stat().st_mtime_ns
            except OSError:
                mtime_ns = 0
            try:
                entries.append(ProfileEntry(path, origin, load_profile(path), mtime_ns=mtime_ns))
            except ProfileError as exc:
                entries.append(
                    ProfileEntry(path, origin, None, tuple(exc.problems), mtime_ns=mtime_ns)
                )
        return entries

    def _claimants(self, usb_id: str, origin: str) -> list[ProfileEntry]:
        """Active entries of one origin that list `usb_id`, the winner first."""
        found = [
            e
            for e in self._entries
            if e.active and e.origin == origin and e.profile is not None
            and usb_id in e.profile.match.usb
        ]  # fmt: skip
        # Stable sort: equal mtimes keep file-name order.
        return sorted(found, key=lambda e: -e.mtime_ns)

    def _duplicate_notices(self) -> list[str]:
        notices = []
        for origin in (ORIGIN_SHIPPED, ORIGIN_USER):
            ids = sorted(
                {
                    usb
                    for e in self._entries
                    if e.active and e.origin == origin and e.profile is not None
                    for usb in e.profile.match.usb
                }
            )
            for usb in ids:
                claimants = self._claimants(usb, origin)
                if len(claimants) < 2:
                    continue
                winner = untrusted.display_path(claimants[0].path)
                for loser in claimants[1:]:
                    notices.append(
                        f"{untrusted.display_path(loser.path)}: match.usb: {usb} is also claimed "
                        f"by {winner}; using {winner} (the most recently saved); merge the two "
                        "or remove one"
                    )
        return notices

    def entries(self) -> list[ProfileEntry]:
        return list(self._entries)

    @property
    def problems(self) -> list[str]:
        """Files that failed to load (each problem once), then duplicates and broken
        overrides, as `FILE: FIELD: what is wrong` lines."""
        return [p for e in self._entries for p in e.problems] + list(self._notices)

    @property
    def notices(self) -> list[str]:
        """Only the duplicate-id and broken-override lines of `problems`."""
        return list(self._notices)

    def match_entry(self, info: DeviceInfo) -> ProfileMatch:
        """The best matching profile with its origin and file, or a generic one derived from
        the device's capabilities (origin "generic", no path)."""
        best_key: tuple[int, int, int, int] | None = None
        found: list[tuple[tuple[int, int, int, int], ProfileEntry]] = []
        for position, entry in enumerate(self._entries):
            if not entry.active or entry.profile is None:
                continue
            score = entry.profile.match.score(info.identity)
            if score == 0:
                continue
            # Higher wins: a usb match, then a user file, then the newest file, then the first
            # file name (entries are in file-name order, so the position breaks the last tie).
            key = (score, int(entry.origin == ORIGIN_USER), entry.mtime_ns, -position)
            found.append((key, entry))
            if best_key is None or key > best_key:
                best_key = key
        if best_key is None:
            return ProfileMatch(generic_profile(info), ORIGIN_GENERIC, None)
        found.sort(key=lambda item: item[0], reverse=True)
        winner = found[0][1]
        others = tuple(
            e.path for key, e in found[1:] if key[:2] == best_key[:2] and e.origin == winner.origin
        )
        assert winner.profile is not None
        return ProfileMatch(winner.profile, winner.origin, winner.path, others)

    def find(self, info: DeviceInfo) -> Profile | None:
        """The best matching profile, or None when none matches."""
        found = self.match_entry(info)
        return None if found.origin == ORIGIN_GENERIC else found.profile

    def match(self, info: DeviceInfo) -> Profile:
        """The best matching profile, or a generic one derived from the device's capabilities."""
        return self.match_entry(info).profile

    def origin_of(self, info: DeviceInfo) -> str:
        """'user', 'shipped' or 'generic': where this device's profile comes from."""
        return self.match_entry(info).origin

    # ------------------------------------------------------------------ saving
    def user_path_for(self, profile: Profile) -> Path:
        """The one user file for the device identity `profile` is for.

        1. The user file that wins for the profile's first USB id now (so saving updates the
           file that is in use, whoever wrote it: wizard, Tuning or `calibrate`);
        2. else the profile's own file when it is in the user dir;
        3. else a new file: the shipped file's name when the profile came from a shipped file
           (a same-named user file replaces it), otherwise a name made from the profile name;
           a name another valid profile already uses gets the USB id appended."""
        if profile.match.usb:
            claimants = self._claimants(profile.match.usb[0], ORIGIN_USER)
            if claimants:
                return claimants[0].path
        source = profile.source
        if source is not None and source.parent == self.user_dir:
            return source
        if source is not None and source.parent == self.shipped_dir:
            name = source.name
        else:
            name = profile_filename(profile.name)
        path = self.user_dir / name
        if self._taken(path, profile):
            suffix = profile.match.usb[0].replace(":", "-") if profile.match.usb else "2"
            path = self.user_dir / f"{Path(name).stem}-{suffix}.json"
        return path

    def _taken(self, path: Path, profile: Profile) -> bool:
        for entry in self._entries:
            if entry.path == path and entry.origin == ORIGIN_USER:
                other = entry.profile
                if other is None:
                    return False  # a broken file: save_profile refuses and says so
                # Another device's profile (no usb id in common) is not ours to replace.
                return not set(other.match.usb) & set(profile.match.usb)
        return False

    def save_user_profile(self, profile: Profile) -> Path:
        """Save `profile` as the user profile of its device (`user_path_for`), reload, and tell
        the listeners. Atomic; refuses (ProfileError) to replace a file that does not load."""
        return self._save(profile, self.user_path_for(profile))

    def save_user(self, profile: Profile, filename: str | None = None) -> Path:
        """Save into the user profile dir under `filename` (default: `user_path_for`)."""
        path = self.user_dir / filename if filename else self.user_path_for(profile)
        return self._save(profile, path)

    def _save(self, profile: Profile, path: Path) -> Path:
        saved = save_profile(profile, path)
        self.reload()
        stored = replace(profile, source=saved)
        for listener in list(self._listeners):
            listener(saved, stored)
        return saved

    def add_listener(self, listener: SaveListener) -> None:
        """`listener(path, profile)` after every save through this store (in the saver's thread)."""
        self._listeners.append(listener)

    def remove_listener(self, listener: SaveListener) -> None:
        with contextlib.suppress(ValueError):
            self._listeners.remove(listener)
