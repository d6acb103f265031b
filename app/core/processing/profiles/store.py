"""The profile store: shipped profiles plus the user's (XDG override), atomic saving, matching.

Saving is atomic (temp file in the same directory, fsync, os.replace) and refuses to replace a
file that is not a valid profile now, so a user's broken file is never silently lost.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

from app.core import xdg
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


@dataclass(frozen=True, slots=True)
class ProfileEntry:
    """One profile file: where it is, whether it loaded, and whether a user file hides it."""

    path: Path
    origin: str  # "shipped" or "user"
    profile: Profile | None
    problems: tuple[str, ...] = ()
    overridden_by: Path | None = None

    @property
    def active(self) -> bool:
        return self.profile is not None and self.overridden_by is None


class ProfileStore:
    """Shipped profiles plus the user's, the user's winning.

    A valid user file with the same file name as a shipped one replaces it; when matching a
    device, a vendor:product match beats a name match, and at equal strength a user profile beats
    a shipped one. Files that fail to load are listed in `problems` and left untouched."""

    def __init__(self, shipped_dir: Path | None = None, user_dir: Path | None = None) -> None:
        self.shipped_dir = xdg.shipped_profiles_dir() if shipped_dir is None else Path(shipped_dir)
        self.user_dir = xdg.user_profiles_dir() if user_dir is None else Path(user_dir)
        self._entries: list[ProfileEntry] = []
        self.reload()

    def reload(self) -> None:
        shipped = self._scan(self.shipped_dir, "shipped")
        user = self._scan(self.user_dir, "user")
        valid_user = {e.path.name: e.path for e in user if e.profile is not None}
        shipped = [
            replace(e, overridden_by=valid_user[e.path.name]) if e.path.name in valid_user else e
            for e in shipped
        ]
        self._entries = shipped + user

    @staticmethod
    def _scan(directory: Path, origin: str) -> list[ProfileEntry]:
        if not directory.is_dir():
            return []
        entries = []
        for path in sorted(directory.glob("*.json")):
            try:
                entries.append(ProfileEntry(path, origin, load_profile(path)))
            except ProfileError as exc:
                entries.append(ProfileEntry(path, origin, None, tuple(exc.problems)))
        return entries

    def entries(self) -> list[ProfileEntry]:
        return list(self._entries)

    @property
    def problems(self) -> list[str]:
        return [p for e in self._entries for p in e.problems]

    def find(self, info: DeviceInfo) -> Profile | None:
        """The best matching profile, or None when none matches."""
        best: tuple[int, int] = (0, -1)
        found: Profile | None = None
        for entry in self._entries:
            if not entry.active or entry.profile is None:
                continue
            score = entry.profile.match.score(info.identity)
            if score == 0:
                continue
            key = (score, 1 if entry.origin == "user" else 0)
            if key > best:
                best, found = key, entry.profile
        return found

    def match(self, info: DeviceInfo) -> Profile:
        """The best matching profile, or a generic one derived from the device's capabilities."""
        found = self.find(info)
        return found if found is not None else generic_profile(info)

    def save_user(self, profile: Profile, filename: str | None = None) -> Path:
        """Save into the user profile dir (atomic; refuses to replace an invalid file)."""
        path = self.user_dir / (filename or profile_filename(profile.name))
        saved = save_profile(profile, path)
        self.reload()
        return saved
