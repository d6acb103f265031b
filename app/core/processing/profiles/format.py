"""The profile file format: the dataclasses, validation of a decoded document, reading one file,
and the JSON document written back (`profile_to_dict`).

Loading validates everything and reports every problem as `FILE: FIELD: what is wrong` (all
problems at once, not just the first) through `ProfileError`. No calibration in a profile means
"use the device's absinfo range, centre at its midpoint": ranges are never invented. The format
is documented in docs/profile-format.md.
"""

from __future__ import annotations

import fnmatch
import json
import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from app.core import untrusted
from app.core.processing.profiles.codes import axis_code, axis_name, button_code, button_name
from app.core.types import (
    ACTIONS,
    CENTRED_ROLES,
    ONE_SIDED_ROLES,
    ROLE_UNUSED,
    ROLES,
    DeviceIdentity,
    DeviceInfo,
    DeviceKind,
)

FORMAT_NAME = "motion-cockpit-profile"
FORMAT_VERSION = 1

FILTER_TYPES = ("none", "ema", "one_euro")
CURVE_TYPES = ("linear", "expo", "points")
YAW_SOURCES = ("auto", "rudder", "toe_brakes")
KINDS = tuple(k.value for k in DeviceKind)
MAX_DEAD_ZONE = 0.5
DEFAULT_DEAD_ZONE_CENTRED = 0.05
DEFAULT_DEAD_ZONE_ONE_SIDED = 0.02

# --- the profile model ---


@dataclass(frozen=True, slots=True)
class Calibration:
    """Measured raw range of one axis; `centre` is the rest value (None: midpoint of min..max).
    One-sided roles (throttle, toe brakes) ignore the centre."""

    min: int
    max: int
    centre: float | None = None

    def centre_or_mid(self) -> float:
        return (self.min + self.max) / 2.0 if self.centre is None else self.centre


@dataclass(frozen=True, slots=True)
class FilterConfig:
    """`type` none / ema (`alpha` fixed per sample, or `cutoff_hz`) / one_euro (`min_cutoff`,
    `beta`, `d_cutoff`)."""

    type: str = "none"
    alpha: float | None = None
    cutoff_hz: float | None = None
    min_cutoff: float = 1.0
    beta: float = 0.0
    d_cutoff: float = 1.0


@dataclass(frozen=True, slots=True)
class CurveConfig:
    """`type` linear / expo (`expo` in 0..1, QGroundControl's form) / points (`points`, the
    monotone curve's control points; for centred roles, points starting at x = 0 are mirrored)."""

    type: str = "linear"
    expo: float = 0.0
    points: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True, slots=True)
class AxisConfig:
    """Everything the pipeline needs to turn one raw axis into one control value."""

    role: str = ROLE_UNUSED
    calibration: Calibration | None = None
    dead_zone: float = 0.0
    end_dead_zone: float = 0.0
    filter: FilterConfig = field(default_factory=FilterConfig)
    spike_threshold: float | None = None  # fraction of the raw range; None = no spike rejection
    curve: CurveConfig = field(default_factory=CurveConfig)
    invert: bool = False

    @property
    def one_sided(self) -> bool:
        return self.role in ONE_SIDED_ROLES


@dataclass(frozen=True, slots=True)
class ButtonConfig:
    action: str
    mode: str | None = None  # flight mode name, for action "mode"

    @property
    def action_name(self) -> str:
        """What goes into ControlFrame.actions: 'estop', or 'mode:LOITER' for a mode switch."""
        return f"mode:{self.mode}" if self.action == "mode" else self.action


@dataclass(frozen=True, slots=True)
class MatchRule:
    """USB vendor:product ids ('044f:b679') first, then shell-style name globs."""

    usb: tuple[str, ...] = ()
    names: tuple[str, ...] = ()

    def score(self, identity: DeviceIdentity) -> int:
        """2 = vendor:product matches, 1 = a name glob matches, 0 = no match."""
        if identity.usb_id in self.usb:
            return 2
        if any(fnmatch.fnmatchcase(identity.name, glob) for glob in self.names):
            return 1
        return 0

    def describe(self) -> str:
        parts = [f"usb {u}" for u in self.usb] + [f"name '{n}'" for n in self.names]
        return ", ".join(parts) if parts else "(matches nothing)"


@dataclass(frozen=True)
class Profile:
    name: str
    match: MatchRule = field(default_factory=MatchRule)
    axes: dict[int, AxisConfig] = field(default_factory=dict)
    buttons: dict[int, ButtonConfig] = field(default_factory=dict)
    notes: str = ""
    kind: str | None = None  # stick / throttle / pedals / gamepad / other; None = from the device
    yaw_source: str = "auto"  # auto / rudder / toe_brakes
    source: Path | None = field(default=None, compare=False)  # file it came from, if any

    def axis(self, code: int) -> AxisConfig | None:
        return self.axes.get(code)

    def matches(self, info: DeviceInfo) -> bool:
        """True when the match rule accepts this device (vendor:product or a name glob)."""
        return self.match.score(info.identity) > 0

    def role_axes(self) -> dict[str, int]:
        """role → axis code for every used role."""
        return {cfg.role: code for code, cfg in self.axes.items() if cfg.role != ROLE_UNUSED}

    def with_axis(self, code: int, config: AxisConfig) -> Profile:
        axes = dict(self.axes)
        axes[code] = config
        return replace(self, axes=axes)


class ProfileError(Exception):
    """A profile failed to load, validate or save. `problems`: one `FILE: FIELD: what` each."""

    def __init__(self, problems: Iterable[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


# --- parsing and validation ---


class _Problems:
    def __init__(self, where: str) -> None:
        self.where = where
        self.items: list[str] = []

    def add(self, fieldname: str, message: str) -> None:
        self.items.append(f"{self.where}: {fieldname}: {message}")


def _show(value: Any) -> str:
    # A bad value quoted in a message, cut short: a 100 KB list must not become a 100 KB line.
    try:
        text = json.dumps(value)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _number(
    data: Mapping[str, Any],
    key: str,
    where: str,
    problems: _Problems,
    default: float | None,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
) -> float | None:
    if key not in data or data[key] is None:
        return default
    value = data[key]
    fieldname = f"{where}.{key}"
    if not _is_number(value):
        problems.add(fieldname, f"{_show(value)} is not a number")
        return default
    low_bad = lo is not None and (value <= lo if lo_open else value < lo)
    if low_bad or (hi is not None and value > hi):
        lo_text = "" if lo is None else (f"{lo:g} (exclusive)" if lo_open else f"{lo:g}")
        hi_text = "" if hi is None else f"{hi:g}"
        problems.add(fieldname, f"{value:g} is out of range {lo_text}..{hi_text}")
        return default
    return float(value)


def _check_keys(
    data: Mapping[str, Any], allowed: Iterable[str], where: str, problems: _Problems
) -> None:
    allowed = tuple(allowed)
    for key in data:
        if key not in allowed:
            problems.add(
                f"{where}.{key}" if where else key, f"unknown field (known: {', '.join(allowed)})"
            )


def _parse_match(data: Any, problems: _Problems) -> MatchRule:
    if not isinstance(data, dict):
        problems.add("match", 'must be an object like {"usb": ["046d:c215"], "name": ["..."]}')
        return MatchRule()
    _check_keys(data, ("usb", "name"), "match", problems)
    usb: list[str] = []
    names: list[str] = []
    for i, item in enumerate(data.get("usb", [])):
        if isinstance(item, str) and re.fullmatch(r"[0-9a-fA-F]{4}:[0-9a-fA-F]{4}", item):
            usb.append(item.lower())
        else:
            problems.add(f"match.usb[{i}]", f"{_show(item)} is not a 'vvvv:pppp' hex id")
    for i, item in enumerate(data.get("name", [])):
        if isinstance(item, str) and item:
            names.append(item)
        else:
            problems.add(f"match.name[{i}]", f"{_show(item)} is not a non-empty name glob")
    if not isinstance(data.get("usb", []), list):
        problems.add("match.usb", "must be a list of 'vvvv:pppp' ids")
    if not isinstance(data.get("name", []), list):
        problems.add("match.name", "must be a list of name globs")
    if not usb and not names:
        problems.add(
            "match", "needs at least one usb id or name glob, or the profile never applies"
        )
    return MatchRule(usb=tuple(usb), names=tuple(names))


def _parse_calibration(data: Any, where: str, problems: _Problems) -> Calibration | None:
    if data is None:
        return None
    if not isinstance(data, dict):
        problems.add(where, 'must be an object like {"min": 0, "centre": 512, "max": 1023}')
        return None
    _check_keys(data, ("min", "centre", "max"), where, problems)
    ok = True
    for key in ("min", "max"):
        value = data.get(key)
        if not (isinstance(value, int) and not isinstance(value, bool)):
            problems.add(f"{where}.{key}", f"{_show(value)} is not an integer raw value")
            ok = False
    centre = data.get("centre")
    if centre is not None and not _is_number(centre):
        problems.add(f"{where}.centre", f"{_show(centre)} is not a number")
        ok = False
    if not ok:
        return None
    lo, hi = data["min"], data["max"]
    if not (-RAW_LIMIT <= lo < RAW_LIMIT and -RAW_LIMIT <= hi < RAW_LIMIT):
        problems.add(where, f"min {lo} / max {hi}: raw values are 32-bit (±{RAW_LIMIT})")
        return None
    if lo >= hi:
        problems.add(where, f"min {lo} must be below max {hi}")
        return None
    if centre is not None and not lo <= centre <= hi:
        problems.add(f"{where}.centre", f"{centre} is outside min..max ({lo}..{hi})")
        return None
    return Calibration(min=lo, max=hi, centre=None if centre is None else float(centre))


def _parse_filter(data: Any, where: str, problems: _Problems) -> FilterConfig:
    if data is None:
        return FilterConfig()
    if not isinstance(data, dict) or data.get("type") not in FILTER_TYPES:
        kind = data.get("type") if isinstance(data, dict) else data
        problems.add(f"{where}.type", f"{_show(kind)} is not one of {', '.join(FILTER_TYPES)}")
        return FilterConfig()
    kind = data["type"]
    if kind == "none":
        _check_keys(data, ("type",), where, problems)
        return FilterConfig()
    if kind == "ema":
        _check_keys(data, ("type", "alpha", "cutoff_hz"), where, problems)
        alpha = _number(data, "alpha", where, problems, None, 0.0, 1.0, lo_open=True)
        cutoff = _number(data, "cutoff_hz", where, problems, None, 0.0, None, lo_open=True)
        if ("alpha" in data) == ("cutoff_hz" in data):
            problems.add(where, "an ema filter needs exactly one of alpha or cutoff_hz")
            return FilterConfig()
        if alpha is None and cutoff is None:
            return FilterConfig()
        return FilterConfig(type="ema", alpha=alpha, cutoff_hz=cutoff)
    _check_keys(data, ("type", "min_cutoff", "beta", "d_cutoff"), where, problems)
    min_cutoff = _number(data, "min_cutoff", where, problems, 1.0, 0.0, 1000.0, lo_open=True)
    beta = _number(data, "beta", where, problems, 0.0, 0.0, 1000.0)
    d_cutoff = _number(data, "d_cutoff", where, problems, 1.0, 0.0, 1000.0, lo_open=True)
    return FilterConfig(
        type="one_euro",
        min_cutoff=min_cutoff,  # type: ignore[arg-type]
        beta=beta,  # type: ignore[arg-type]
        d_cutoff=d_cutoff,  # type: ignore[arg-type]
    )


def _parse_curve(data: Any, role: str, where: str, problems: _Problems) -> CurveConfig:
    if data is None:
        return CurveConfig()
    if not isinstance(data, dict) or data.get("type") not in CURVE_TYPES:
        kind = data.get("type") if isinstance(data, dict) else data
        problems.add(f"{where}.type", f"{_show(kind)} is not one of {', '.join(CURVE_TYPES)}")
        return CurveConfig()
    kind = data["type"]
    if kind == "linear":
        _check_keys(data, ("type",), where, problems)
        return CurveConfig()
    if kind == "expo":
        _check_keys(data, ("type", "expo"), where, problems)
        value = _number(data, "expo", where, problems, None, 0.0, 1.0)
        if "expo" not in data:
            problems.add(f"{where}.expo", "missing (0 = linear .. 1 = pure cubic)")
        return CurveConfig() if value is None else CurveConfig(type="expo", expo=value)
    _check_keys(data, ("type", "points"), where, problems)
    raw_points = data.get("points")
    pfield = f"{where}.points"
    if not isinstance(raw_points, list) or len(raw_points) < 2:
        problems.add(pfield, "needs a list of at least two [x, y] pairs")
        return CurveConfig()
    points: list[tuple[float, float]] = []
    for i, p in enumerate(raw_points):
        if not (isinstance(p, list) and len(p) == 2 and all(_is_number(v) for v in p)):
            problems.add(f"{pfield}[{i}]", f"{_show(p)} is not an [x, y] pair of numbers")
            return CurveConfig()
        points.append((float(p[0]), float(p[1])))
    for i in range(1, len(points)):
        if not points[i][0] > points[i - 1][0]:
            problems.add(f"{pfield}[{i}]", "x must increase strictly from point to point")
            return CurveConfig()
        if points[i][1] < points[i - 1][1]:
            problems.add(f"{pfield}[{i}]", "y must not decrease (the curve must be monotonic)")
            return CurveConfig()
    low = -1.0 if role in CENTRED_ROLES or role == ROLE_UNUSED else 0.0
    first, last = points[0], points[-1]
    mirrored = low < 0.0 and first == (0.0, 0.0)
    if last != (1.0, 1.0):
        problems.add(f"{pfield}[{len(points) - 1}]", "the last point must be [1, 1]")
        return CurveConfig()
    if not mirrored:
        if first != (low, low):
            hint = " (or start at [0, 0] to mirror the positive half)" if low < 0 else ""
            problems.add(f"{pfield}[0]", f"the first point must be [{low:g}, {low:g}]{hint}")
            return CurveConfig()
        if low < 0.0 and (0.0, 0.0) not in points:
            problems.add(pfield, "a centred axis curve must pass through [0, 0]")
            return CurveConfig()
    return CurveConfig(type="points", points=tuple(points))


_AXIS_KEYS = (
    "role",
    "calibration",
    "dead_zone",
    "end_dead_zone",
    "filter",
    "spike_threshold",
    "curve",
    "invert",
)


def _parse_axis(data: Any, where: str, problems: _Problems) -> AxisConfig | None:
    if not isinstance(data, dict):
        problems.add(where, 'must be an object like {"role": "roll"}')
        return None
    _check_keys(data, _AXIS_KEYS, where, problems)
    role = data.get("role")
    if role not in (*ROLES, ROLE_UNUSED):
        problems.add(
            f"{where}.role", f"{_show(role)} is not one of {', '.join((*ROLES, ROLE_UNUSED))}"
        )
        return None
    default_dz = (
        DEFAULT_DEAD_ZONE_ONE_SIDED if role in ONE_SIDED_ROLES else DEFAULT_DEAD_ZONE_CENTRED
    )
    dead_zone = _number(data, "dead_zone", where, problems, default_dz, 0.0, MAX_DEAD_ZONE)
    end_dz = _number(data, "end_dead_zone", where, problems, 0.0, 0.0, MAX_DEAD_ZONE)
    if dead_zone is not None and end_dz is not None and dead_zone + end_dz >= 0.9:
        problems.add(where, f"dead_zone + end_dead_zone = {dead_zone + end_dz:g} leaves no travel")
    spike = _number(data, "spike_threshold", where, problems, None, 0.0, 1.0, lo_open=True)
    invert = data.get("invert", False)
    if not isinstance(invert, bool):
        problems.add(f"{where}.invert", f"{_show(invert)} is not true or false")
        invert = False
    return AxisConfig(
        role=role,
        calibration=_parse_calibration(data.get("calibration"), f"{where}.calibration", problems),
        dead_zone=dead_zone,  # type: ignore[arg-type]
        end_dead_zone=end_dz,  # type: ignore[arg-type]
        filter=_parse_filter(data.get("filter"), f"{where}.filter", problems),
        spike_threshold=spike,
        curve=_parse_curve(data.get("curve"), role, f"{where}.curve", problems),
        invert=invert,
    )


def _parse_button(data: Any, where: str, problems: _Problems) -> ButtonConfig | None:
    if not isinstance(data, dict):
        problems.add(where, 'must be an object like {"action": "estop"}')
        return None
    _check_keys(data, ("action", "mode"), where, problems)
    action = data.get("action")
    if action not in ACTIONS:
        problems.add(f"{where}.action", f"{_show(action)} is not one of {', '.join(ACTIONS)}")
        return None
    mode = data.get("mode")
    if action == "mode":
        if not (isinstance(mode, str) and mode.strip()):
            problems.add(f"{where}.mode", 'action "mode" needs the flight mode name, e.g. "LOITER"')
            return None
        return ButtonConfig(action="mode", mode=mode.strip())
    if mode is not None:
        problems.add(f"{where}.mode", f'only used with action "mode", not "{action}"')
    return ButtonConfig(action=action)


_TOP_KEYS = ("format", "version", "name", "notes", "kind", "match", "yaw_source", "axes", "buttons")


def parse_profile(data: Any, source: str | Path = "<profile>") -> Profile:
    """Validate a decoded JSON document and build the Profile; raises ProfileError listing every
    problem as `SOURCE: FIELD: what is wrong`."""
    where = untrusted.display_path(source)
    problems = _Problems(where)
    if not isinstance(data, dict):
        raise ProfileError([f"{where}: (top level): must be a JSON object"])
    _check_keys(data, _TOP_KEYS, "", problems)
    if data.get("format") != FORMAT_NAME:
        problems.add("format", f'{_show(data.get("format"))} is not "{FORMAT_NAME}"')
    version = data.get("version")
    if version != FORMAT_VERSION:
        problems.add(
            "version",
            f"{_show(version)} is not supported (this version reads version {FORMAT_VERSION})",
        )
    name = data.get("name")
    if not (isinstance(name, str) and name.strip()):
        problems.add("name", "missing or empty")
        name = Path(where).stem
    notes = data.get("notes", "")
    if isinstance(notes, list) and all(isinstance(n, str) for n in notes):
        notes = "\n".join(notes)
    if not isinstance(notes, str):
        problems.add("notes", "must be text (a string or a list of strings)")
        notes = ""
    kind = data.get("kind")
    if kind is not None and kind not in KINDS:
        problems.add("kind", f"{_show(kind)} is not one of {', '.join(KINDS)}")
        kind = None
    yaw_source = data.get("yaw_source", "auto")
    if yaw_source not in YAW_SOURCES:
        problems.add("yaw_source", f"{_show(yaw_source)} is not one of {', '.join(YAW_SOURCES)}")
        yaw_source = "auto"
    match = _parse_match(data.get("match"), problems)

    axes: dict[int, AxisConfig] = {}
    raw_axes = data.get("axes", {})
    if not isinstance(raw_axes, dict):
        problems.add("axes", 'must be an object keyed by axis name, e.g. {"ABS_X": {...}}')
        raw_axes = {}
    seen_roles: dict[str, str] = {}
    for key, value in raw_axes.items():
        code = axis_code(key)
        if code is None:
            problems.add(f"axes.{key}", "is not an absolute axis name (ABS_X, ABS_RZ, ... or 0x29)")
            continue
        cfg = _parse_axis(value, f"axes.{key}", problems)
        if cfg is None:
            continue
        if cfg.role != ROLE_UNUSED:
            if cfg.role in seen_roles:
                problems.add(
                    f"axes.{key}.role", f'"{cfg.role}" is already given to {seen_roles[cfg.role]}'
                )
                continue
            seen_roles[cfg.role] = key
        axes[code] = cfg
    if yaw_source == "toe_brakes" and not {"toe_brake_left", "toe_brake_right"} <= set(seen_roles):
        problems.add(
            "yaw_source", '"toe_brakes" needs axes with roles toe_brake_left and toe_brake_right'
        )
    if yaw_source == "rudder" and "yaw" not in seen_roles:
        problems.add("yaw_source", '"rudder" needs an axis with role yaw')

    buttons: dict[int, ButtonConfig] = {}
    raw_buttons = data.get("buttons", {})
    if not isinstance(raw_buttons, dict):
        problems.add("buttons", 'must be an object keyed by button name, e.g. {"BTN_BASE2": {...}}')
        raw_buttons = {}
    for key, value in raw_buttons.items():
        code = button_code(key)
        if code is None:
            problems.add(
                f"buttons.{key}", "is not a button name (BTN_TRIGGER, BTN_BASE2, ... or 0x12c)"
            )
            continue
        button = _parse_button(value, f"buttons.{key}", problems)
        if button is not None:
            buttons[code] = button

    if problems.items:
        raise ProfileError(problems.items)
    return Profile(
        name=name.strip(),
        match=match,
        axes=axes,
        buttons=buttons,
        notes=notes,
        kind=kind,
        yaw_source=yaw_source,
        source=Path(source) if isinstance(source, Path) else None,
    )


MAX_PROFILE_BYTES = 1 << 20  # a real profile is a few KiB
MAX_PROFILE_DEPTH = 16  # the deepest field (a curve point) is 6 levels down
RAW_LIMIT = 1 << 31  # calibration values are evdev raw values: signed 32-bit


def load_profile(path: str | Path) -> Profile:
    """Read and validate one profile file; ProfileError names the file and every bad field.

    Limits (docs/profile-format.md): a regular file (a FIFO, device or directory is refused
    without being read), at most MAX_PROFILE_BYTES, JSON nested at most MAX_PROFILE_DEPTH deep,
    integers of at most 20 digits, finite numbers, valid Unicode text."""
    path = Path(path)
    where = untrusted.display_path(path)
    try:
        data = untrusted.read_json_file(
            path, max_bytes=MAX_PROFILE_BYTES, max_depth=MAX_PROFILE_DEPTH
        )
    except OSError as exc:
        raise ProfileError(
            [f"{where}: (file): cannot read: {untrusted.os_error_text(exc)}"]
        ) from exc
    except untrusted.UntrustedInputError as exc:
        raise ProfileError([f"{where}: {exc.where()}: {exc.message}"]) from exc
    return parse_profile(data, path)


# --- writing ---


def _axis_to_dict(cfg: AxisConfig) -> dict[str, Any]:
    out: dict[str, Any] = {"role": cfg.role}
    if cfg.calibration is not None:
        cal: dict[str, Any] = {"min": cfg.calibration.min}
        if cfg.calibration.centre is not None and not cfg.one_sided:
            centre = cfg.calibration.centre
            cal["centre"] = int(centre) if float(centre).is_integer() else round(centre, 3)
        cal["max"] = cfg.calibration.max
        out["calibration"] = cal
    out["dead_zone"] = round(cfg.dead_zone, 4)
    if cfg.end_dead_zone:
        out["end_dead_zone"] = round(cfg.end_dead_zone, 4)
    f = cfg.filter
    if f.type == "ema":
        out["filter"] = (
            {"type": "ema", "alpha": f.alpha}
            if f.alpha is not None
            else {"type": "ema", "cutoff_hz": f.cutoff_hz}
        )
    elif f.type == "one_euro":
        out["filter"] = {
            "type": "one_euro",
            "min_cutoff": f.min_cutoff,
            "beta": f.beta,
            "d_cutoff": f.d_cutoff,
        }
    else:
        out["filter"] = {"type": "none"}
    if cfg.spike_threshold is not None:
        out["spike_threshold"] = cfg.spike_threshold
    c = cfg.curve
    if c.type == "expo":
        out["curve"] = {"type": "expo", "expo": c.expo}
    elif c.type == "points":
        out["curve"] = {"type": "points", "points": [[x, y] for x, y in c.points]}
    else:
        out["curve"] = {"type": "linear"}
    out["invert"] = cfg.invert
    return out


def profile_to_dict(profile: Profile) -> dict[str, Any]:
    """The JSON document for `profile` (what `save_profile` writes; `parse_profile` reads it)."""
    out: dict[str, Any] = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": profile.name,
    }
    if profile.notes:
        out["notes"] = profile.notes
    if profile.kind is not None:
        out["kind"] = profile.kind
    match: dict[str, Any] = {}
    if profile.match.usb:
        match["usb"] = list(profile.match.usb)
    if profile.match.names:
        match["name"] = list(profile.match.names)
    out["match"] = match
    if profile.yaw_source != "auto":
        out["yaw_source"] = profile.yaw_source
    out["axes"] = {
        axis_name(code): _axis_to_dict(cfg) for code, cfg in sorted(profile.axes.items())
    }
    buttons: dict[str, Any] = {}
    for code, button in sorted(profile.buttons.items()):
        entry: dict[str, Any] = {"action": button.action}
        if button.mode is not None:
            entry["mode"] = button.mode
        buttons[button_name(code)] = entry
    out["buttons"] = buttons
    return out


def check_against_device(profile: Profile, info: DeviceInfo) -> list[str]:
    """Problems applying `profile` to this device (axes it lacks, calibration outside absinfo);
    each names the device and the axis. The pipeline still attaches, using what fits."""
    where = f"{info.identity.name} ({info.identity.usb_id}, profile '{profile.name}')"
    problems = []
    for code, cfg in sorted(profile.axes.items()):
        axis = info.axes.get(code)
        if axis is None:
            if cfg.role != ROLE_UNUSED:
                problems.append(f"{where}: axes.{axis_name(code)}: the device has no such axis")
            continue
        cal = cfg.calibration
        if cal is not None and (cal.min < axis.min or cal.max > axis.max):
            problems.append(
                f"{where}: axes.{axis_name(code)}.calibration: {cal.min}..{cal.max} is outside "
                f"the device's range {axis.min}..{axis.max}; clipped — recalibrate"
            )
    return problems
