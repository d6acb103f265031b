"""GUI settings remembered between runs: connection, output protocol, send policy (rate cap
None = the link's automatic cap), flight mode at connect, signing key file, motion platform
output, window state.

Stored as JSON in `app.core.xdg.config_dir() / "settings.json"`, written atomically (temp file in
the same directory, fsync, rename) so a crash never leaves half a file. This module never
imports Qt and never raises on a bad file: it reports what was wrong and falls back to defaults,
because a broken settings file must not stop the pilot from starting the cockpit.

Limits (the same rules as every user file, `app.core.untrusted`): a regular file (a FIFO or a
device is refused unread), at most 256 KiB, JSON nested at most 8 deep, finite numbers, integers
of at most 20 digits, valid Unicode. A file that cannot be read as a settings object is named
once and kept byte-identical: `save_settings` refuses to replace it (SettingsError) until it is
fixed or removed, so a hand edit with one typo is never silently replaced by defaults.
"""

from __future__ import annotations

import json
import os
import re
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from app.core import untrusted, xdg
from app.core.motion.sinks import SinkError, parse_sink_spec

SETTINGS_FILE = "settings.json"
MAX_SETTINGS_BYTES = 256 << 10
MAX_SETTINGS_DEPTH = 8
SIM_VEHICLE = ""  # empty connection string = the built-in simulated vehicle on loopback
PROTOCOLS: tuple[str, ...] = ("manual-control", "rc-override")
SEND_MODES: tuple[str, ...] = ("on-change", "fixed")
MAX_MODE_CHARS = 32
# A mode name is one word of the autopilot's table (POSCTL, AUTO.LAND, ALT_HOLD) or the alias.
_MODE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_.-]*")
NULLABLE_FLOATS = frozenset({"rate_cap_hz"})  # None = the link decides (automatic cap)


@dataclass(slots=True)
class GuiSettings:
    """What the operator chose last time. Defaults fly the built-in vehicle."""

    mavlink: str = SIM_VEHICLE
    protocol: str = "manual-control"
    send_mode: str = "on-change"
    # None = automatic: the link picks 250 Hz on a network link, the radio budget on serial.
    rate_cap_hz: float | None = None
    keepalive_hz: float = 50.0
    fixed_hz: float = 25.0
    sources: list[str] = field(default_factory=lambda: ["evdev"])
    plot_seconds: float = 10.0
    plot_axis: str = "roll"
    log_dir: str = ""  # empty = XDG data dir
    motion_out: str = ""  # empty = no motion platform; udp:HOST:PORT or serial:DEVICE,BAUD
    motion_config: str = ""  # empty = the shipped default rig; else a motion config JSON file
    geometry: str = ""  # QMainWindow.saveGeometry() as hex, opaque here
    alarm_muted: bool = False  # the alarm tone off (the banner still flashes)
    mode: str = ""  # flight mode asked for at connect; empty = leave the vehicle's mode
    signing_key_file: str = ""  # MAVLink 2 signing key file; empty = unsigned

    def problems(self) -> list[str]:
        """Values that cannot work, as 'FIELD: what is wrong' lines (empty when all is fine)."""
        found: list[str] = []
        if self.protocol not in PROTOCOLS:
            found.append(f"protocol: {self.protocol!r} is not one of {', '.join(PROTOCOLS)}")
        if self.send_mode not in SEND_MODES:
            found.append(f"send_mode: {self.send_mode!r} is not one of {', '.join(SEND_MODES)}")
        for name in ("rate_cap_hz", "keepalive_hz", "fixed_hz"):
            value = getattr(self, name)
            if value is not None and not 0.0 < value <= 1000.0:
                found.append(f"{name}: {value} Hz is outside 0..1000 Hz")
        if not 1.0 <= self.plot_seconds <= 120.0:
            found.append(f"plot_seconds: {self.plot_seconds} is outside 1..120 s")
        if self.motion_out.strip():
            try:
                parse_sink_spec(self.motion_out)
            except (SinkError, ValueError) as exc:
                found.append(f"motion_out: {exc}")
        mode = self.mode.strip()
        if mode and (len(mode) > MAX_MODE_CHARS or not _MODE_NAME.fullmatch(mode)):
            found.append(
                f"mode: {mode[:MAX_MODE_CHARS]!r} is not a flight-mode name (one word such as "
                "POSCTL, ALT_HOLD or manual-throttle); leave it empty to keep the vehicle's mode"
            )
        if self.signing_key_file.strip() and not self.mavlink.strip():
            found.append(
                "signing_key_file: the built-in simulated vehicle does not sign its messages; "
                "clear the signing key or give a MAVLink connection"
            )
        config_path = self.motion_config_path()
        # is_regular_file never raises (a 300-character name is ENAMETOOLONG for stat).
        if config_path is not None and not untrusted.is_regular_file(config_path):
            found.append(
                f"motion_config: {self.motion_config} is not a file; give a motion "
                "configuration JSON (see docs/motion-output.md) or leave it empty for the "
                "shipped default rig"
            )
        return found

    def signing_key_path(self) -> Path | None:
        """The signing key file as a path (`~` expanded); None = an unsigned link."""
        text = self.signing_key_file.strip()
        return Path(text).expanduser() if text else None

    def signing_key_problem(self) -> str:
        """Why the signing key file cannot be used ("" = no key, or one that reads). Reads the
        file the way the core does (a regular file of at most 4 KiB, opened without blocking,
        so a FIFO or /dev/zero is refused unread); the core reads it again at every start, so a
        key file that went bad since is its start-up error, never a hang or an unsigned link."""
        path = self.signing_key_path()
        if path is None:
            return ""
        from app.core.link import LinkError, read_signing_key

        try:
            read_signing_key(path)
        except LinkError as exc:
            return f"signing_key_file: {exc}"
        return ""

    def motion_config_path(self) -> Path | None:
        """The motion config file as a path (`~` expanded); None = the shipped default rig."""
        text = self.motion_config.strip()
        return Path(text).expanduser() if text else None


class SettingsError(OSError):
    """Settings not saved: the existing file is not a settings file and is kept; the message
    names it and says what to do."""


def settings_path() -> Path:
    return xdg.config_dir() / SETTINGS_FILE


def load_settings(path: Path | None = None) -> tuple[GuiSettings, list[str]]:
    """Read the settings file; returns (settings, problems).

    A missing file gives defaults and no problems. Unknown keys are ignored (a newer version may
    have written them); a wrong type or bad value keeps that field's default and names it in
    `problems` as 'FILE: FIELD: what is wrong'."""
    path = settings_path() if path is None else path
    defaults = GuiSettings()
    data, problem = _read(path)
    if problem is not None:
        return defaults, [problem]
    if data is None:
        return defaults, []
    problems: list[str] = []
    values: dict[str, Any] = {}
    for f in fields(GuiSettings):
        if f.name not in data:
            continue
        value = data[f.name]
        default = getattr(defaults, f.name)
        numeric = isinstance(default, float) or f.name in NULLABLE_FLOATS
        if numeric and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if f.name in NULLABLE_FLOATS and value is None:
            ok = True
        elif f.name in NULLABLE_FLOATS:
            ok = isinstance(value, float)
        elif isinstance(default, list):
            ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
        elif isinstance(default, bool):
            ok = isinstance(value, bool)
        else:
            ok = isinstance(value, type(default)) and not isinstance(value, bool)
        if not ok:
            expected = "a number or null" if f.name in NULLABLE_FLOATS else type(default).__name__
            problems.append(
                f"{path}: {f.name}: expected {expected}, got {value!r}; using the default"
            )
            continue
        values[f.name] = value
    settings = GuiSettings(**values)
    for problem in settings.problems():
        name = problem.split(":", 1)[0]
        setattr(settings, name, getattr(defaults, name))
        problems.append(f"{path}: {problem}; using the default")
    return settings, problems


def _read(path: Path) -> tuple[dict[str, Any] | None, str | None]:
    """(the settings object, None), (None, None) when there is no file, or (None, problem)."""
    where = untrusted.display_path(path)
    try:
        data = untrusted.read_json_file(
            path, max_bytes=MAX_SETTINGS_BYTES, max_depth=MAX_SETTINGS_DEPTH
        )
    except FileNotFoundError:
        return None, None
    except OSError as exc:
        return None, f"{where}: cannot read ({untrusted.os_error_text(exc)}); using defaults"
    except untrusted.UntrustedInputError as exc:
        what = exc.message.removeprefix("invalid JSON: ")
        if what != exc.message:
            what = f"not valid JSON ({exc.where('file')}: {what})"
        return None, (
            f"{where}: {what}; using defaults — fix or delete the file (it is kept as it is)"
        )
    if not isinstance(data, dict):
        return None, f"{where}: expected a JSON object; using defaults (the file is kept as it is)"
    return data, None


def save_settings(settings: GuiSettings, path: Path | None = None) -> Path:
    """Write the settings atomically; raises OSError (with the path in it) when it cannot, and
    SettingsError (an OSError) rather than replace an existing file that is not a settings file."""
    path = settings_path() if path is None else path
    if os.path.lexists(path):
        _, problem = _read(path)
        if problem is not None:
            raise SettingsError(
                f"{untrusted.display_path(path)}: not saved: the existing file is not a valid "
                "settings file and is kept; fix or delete it"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(asdict(settings), indent=2, sort_keys=True) + "\n"
    fd, tmp_name = tempfile.mkstemp(prefix=".settings-", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp_name, path)
    except OSError:
        Path(tmp_name).unlink(missing_ok=True)
        raise
    return path
