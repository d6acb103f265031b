"""GUI settings remembered between runs: connection, output protocol, send policy, motion
platform output, window state.

Stored as JSON in `app.core.xdg.config_dir() / "settings.json"`, written atomically (temp file in
the same directory, fsync, rename) so a crash never leaves half a file. This module never
imports Qt and never raises on a bad file: it reports what was wrong and falls back to defaults,
because a broken settings file must not stop the pilot from starting the cockpit.
"""

from __future__ import annotations

import json
import os
import tempfile
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from app.core import xdg
from app.core.motion.sinks import SinkError, parse_sink_spec

SETTINGS_FILE = "settings.json"
SIM_VEHICLE = ""  # empty connection string = the built-in simulated vehicle on loopback
PROTOCOLS: tuple[str, ...] = ("manual-control", "rc-override")
SEND_MODES: tuple[str, ...] = ("on-change", "fixed")


@dataclass(slots=True)
class GuiSettings:
    """What the operator chose last time. Defaults fly the built-in vehicle."""

    mavlink: str = SIM_VEHICLE
    protocol: str = "manual-control"
    send_mode: str = "on-change"
    rate_cap_hz: float = 250.0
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

    def problems(self) -> list[str]:
        """Values that cannot work, as 'FIELD: what is wrong' lines (empty when all is fine)."""
        found: list[str] = []
        if self.protocol not in PROTOCOLS:
            found.append(f"protocol: {self.protocol!r} is not one of {', '.join(PROTOCOLS)}")
        if self.send_mode not in SEND_MODES:
            found.append(f"send_mode: {self.send_mode!r} is not one of {', '.join(SEND_MODES)}")
        for name in ("rate_cap_hz", "keepalive_hz", "fixed_hz"):
            value = getattr(self, name)
            if not 0.0 < value <= 1000.0:
                found.append(f"{name}: {value} Hz is outside 0..1000 Hz")
        if not 1.0 <= self.plot_seconds <= 120.0:
            found.append(f"plot_seconds: {self.plot_seconds} is outside 1..120 s")
        if self.motion_out.strip():
            try:
                parse_sink_spec(self.motion_out)
            except SinkError as exc:
                found.append(f"motion_out: {exc}")
        config_path = self.motion_config_path()
        if config_path is not None and not config_path.is_file():
            found.append(
                f"motion_config: {self.motion_config} is not a file; give a motion "
                "configuration JSON (see docs/motion-output.md) or leave it empty for the "
                "shipped default rig"
            )
        return found

    def motion_config_path(self) -> Path | None:
        """The motion config file as a path (`~` expanded); None = the shipped default rig."""
        text = self.motion_config.strip()
        return Path(text).expanduser() if text else None


def settings_path() -> Path:
    return xdg.config_dir() / SETTINGS_FILE


def load_settings(path: Path | None = None) -> tuple[GuiSettings, list[str]]:
    """Read the settings file; returns (settings, problems).

    A missing file gives defaults and no problems. Unknown keys are ignored (a newer version may
    have written them); a wrong type or bad value keeps that field's default and names it in
    `problems` as 'FILE: FIELD: what is wrong'."""
    path = settings_path() if path is None else path
    defaults = GuiSettings()
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return defaults, []
    except OSError as exc:
        return defaults, [f"{path}: cannot read ({exc.strerror}); using defaults"]
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        return defaults, [
            f"{path}: not valid JSON (line {exc.lineno}: {exc.msg}); using defaults — "
            "fix or delete the file"
        ]
    if not isinstance(data, dict):
        return defaults, [f"{path}: expected a JSON object; using defaults"]
    problems: list[str] = []
    values: dict[str, Any] = {}
    for f in fields(GuiSettings):
        if f.name not in data:
            continue
        value = data[f.name]
        default = getattr(defaults, f.name)
        if isinstance(default, float) and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if isinstance(default, list):
            ok = isinstance(value, list) and all(isinstance(v, str) for v in value)
        elif isinstance(default, bool):
            ok = isinstance(value, bool)
        else:
            ok = isinstance(value, type(default)) and not isinstance(value, bool)
        if not ok:
            problems.append(
                f"{path}: {f.name}: expected {type(default).__name__}, got {value!r}; "
                "using the default"
            )
            continue
        values[f.name] = value
    settings = GuiSettings(**values)
    for problem in settings.problems():
        name = problem.split(":", 1)[0]
        setattr(settings, name, getattr(defaults, name))
        problems.append(f"{path}: {problem}; using the default")
    return settings, problems


def save_settings(settings: GuiSettings, path: Path | None = None) -> Path:
    """Write the settings atomically; raises OSError (with the path in it) when it cannot."""
    path = settings_path() if path is None else path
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
