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
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from app.core import untrusted
from app.core.processing.profiles.codes import axis_code, axis_name, button_code, button_name
from app.core.types import (
    ACTIONS,
    AUX_ROLES,
    AXIS_ROLES,
    CENTRED_ROLES,
    EXTRA_ROLES,
    ONE_SIDED_ROLES,
    REPEATABLE_ACTIONS,
    ROLE_UNUSED,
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


BUTTON_TRIGGERS = ("press", "release", "hold", "repeat")
DEFAULT_HOLD_S = 0.5
DEFAULT_REPEAT_S = 0.25
MAX_LAYERS = 2  # a second and a third mapping besides the base one
DETENT_BASE = 0x2000  # codes of axis thresholds acting as buttons (per profile, in file order)
MASK_BITS = 32  # MANUAL_CONTROL buttons + buttons2
RC_AUX_CHANNELS = (5, 18)  # the channels a profile's rc_channels may use


@dataclass(frozen=True, slots=True)
class ButtonConfig:
    """What a button (or hat direction, or detent) does: `action` with its arguments, fired
    `on` press (default), release, hold (once, after `hold_s` held) or repeat (on press, then
    every `repeat_s` after `hold_s` held)."""

    action: str
    mode: str | None = None  # flight mode name, for action "mode"
    on: str = "press"
    hold_s: float = 0.0
    repeat_s: float = 0.0
    channel: int | None = None  # servo output, for action "servo"
    pwm: int | None = None  # µs, for action "servo"
    aux: str | None = None  # the aux role "aux_toggle" steps
    values: tuple[float, ...] = ()  # its 2-3 values, in -1..1

    @property
    def action_name(self) -> str:
        """What goes into ControlFrame.actions: 'estop', 'mode:LOITER' for a mode switch,
        'servo:9:1900' for a servo command."""
        if self.action == "mode":
            return f"mode:{self.mode}"
        if self.action == "servo":
            return f"servo:{self.channel}:{self.pwm}"
        return self.action


@dataclass(frozen=True, slots=True)
class Detent:
    """An axis past a threshold acting as a button named `name` (a throttle detent): down while
    the axis's processed value is above `above` (or below `below`)."""

    name: str
    code: int  # DETENT_BASE + its place in the file
    axis: int
    above: float | None = None
    below: float | None = None


@dataclass(frozen=True, slots=True)
class Layer:
    """A second / third mapping of the buttons and hats, active while `button` is held (or
    toggled by it with `latch`). Buttons it does not list keep their base action."""

    name: str
    button: int
    latch: bool = False
    buttons: dict[int, ButtonConfig] = field(default_factory=dict)


@dataclass(frozen=True, slots=True)
class ButtonAxis:
    """Two buttons driving a role: `step` None = +1 while `up` is held, -1 while `down` is,
    else rest; a step = each press moves the value by it and it stays."""

    role: str
    up: int
    down: int
    step: float | None = None


@dataclass(frozen=True, slots=True)
class ButtonOrder:
    """Bits of the MANUAL_CONTROL mask this device fills: `buttons[i]` is bit first_bit + i."""

    first_bit: int = 0
    buttons: tuple[int, ...] = ()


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
    detents: tuple[Detent, ...] = ()
    layers: tuple[Layer, ...] = ()
    button_axes: tuple[ButtonAxis, ...] = ()
    button_order: ButtonOrder | None = None  # None: ascending code order from bit 0, roll owner
    rc_channels: dict[str, int] = field(default_factory=dict)  # extra role -> RC channel 5..18
    gimbal_rate_dps: float | None = None  # full deflection of gimbal_pitch / gimbal_yaw, °/s
    # "rate" (None: the default) or "angle": gimbal_pitch / gimbal_yaw −1..1 as angles over
    # these ranges (degrees, min..max; None: GIMBAL_PITCH_DEG / GIMBAL_YAW_DEG).
    gimbal_mode: str | None = None
    gimbal_pitch_deg: tuple[float, float] | None = None
    gimbal_yaw_deg: tuple[float, float] | None = None

    def control_name(self, code: int) -> str:
        """A button, hat direction or detent code as the profile names it."""
        for detent in self.detents:
            if detent.code == code:
                return detent.name
        return button_name(code)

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
    fieldname = f"{where}.{key}" if where else key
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
    low = -1.0 if role in CENTRED_ROLES or role in EXTRA_ROLES or role == ROLE_UNUSED else 0.0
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
    if role not in (*AXIS_ROLES, ROLE_UNUSED):
        problems.add(
            f"{where}.role",
            f"{_show(role)} is not one of {', '.join((*AXIS_ROLES, ROLE_UNUSED))}",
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


_BUTTON_KEYS = ("action", "mode", "on", "hold_s", "repeat_s", "channel", "pwm", "aux", "values")


def _parse_button(data: Any, where: str, problems: _Problems) -> ButtonConfig | None:
    if not isinstance(data, dict):
        problems.add(where, 'must be an object like {"action": "estop"}')
        return None
    _check_keys(data, _BUTTON_KEYS, where, problems)
    action = data.get("action")
    if action not in ACTIONS:
        problems.add(f"{where}.action", f"{_show(action)} is not one of {', '.join(ACTIONS)}")
        return None
    ok = True
    mode = data.get("mode")
    if action == "mode":
        if not (isinstance(mode, str) and mode.strip()):
            problems.add(f"{where}.mode", 'action "mode" needs the flight mode name, e.g. "LOITER"')
            return None
        mode = mode.strip()
    elif mode is not None:
        problems.add(f"{where}.mode", f'only used with action "mode", not "{action}"')
        mode = None
    on = data.get("on", "press")
    if on not in BUTTON_TRIGGERS:
        problems.add(f"{where}.on", f"{_show(on)} is not one of {', '.join(BUTTON_TRIGGERS)}")
        return None
    if action == "estop" and on != "press":
        problems.add(f"{where}.on", 'an e-stop fires on "press", at once, never later')
        return None
    if on == "repeat" and action not in REPEATABLE_ACTIONS:
        problems.add(
            f"{where}.on",
            f'"repeat" is for {", ".join(sorted(REPEATABLE_ACTIONS))}, not "{action}"',
        )
        return None
    timed = on in ("hold", "repeat")
    for key in ("hold_s", "repeat_s"):
        if key in data and not (timed and (key == "hold_s" or on == "repeat")):
            problems.add(f"{where}.{key}", f'not used with "on": "{on}"')
            ok = False
    hold_s = _number(data, "hold_s", where, problems, DEFAULT_HOLD_S, 0.0, 60.0, lo_open=True)
    repeat_s = _number(data, "repeat_s", where, problems, DEFAULT_REPEAT_S, 0.02, 60.0)
    channel = pwm = None
    if action == "servo":
        channel = data.get("channel")
        pwm = data.get("pwm")
        if not (isinstance(channel, int) and not isinstance(channel, bool) and 1 <= channel <= 16):
            problems.add(f"{where}.channel", f"{_show(channel)} is not a servo output 1..16")
            ok = False
        if not (isinstance(pwm, int) and not isinstance(pwm, bool) and 800 <= pwm <= 2200):
            problems.add(f"{where}.pwm", f"{_show(pwm)} is not a pulse width 800..2200 µs")
            ok = False
    else:
        for key in ("channel", "pwm"):
            if key in data:
                problems.add(f"{where}.{key}", f'only used with action "servo", not "{action}"')
                ok = False
    aux = None
    values: tuple[float, ...] = ()
    if action == "aux_toggle":
        aux = data.get("aux")
        raw_values = data.get("values", [-1, 1])
        if aux not in AUX_ROLES:
            problems.add(f"{where}.aux", f"{_show(aux)} is not one of {', '.join(AUX_ROLES)}")
            ok = False
        if not (
            isinstance(raw_values, list)
            and 2 <= len(raw_values) <= 3
            and all(_is_number(v) and -1.0 <= v <= 1.0 for v in raw_values)
        ):
            problems.add(f"{where}.values", f"{_show(raw_values)} is not 2 or 3 numbers in -1..1")
            ok = False
        else:
            values = tuple(float(v) for v in raw_values)
    else:
        for key in ("aux", "values"):
            if key in data:
                problems.add(
                    f"{where}.{key}", f'only used with action "aux_toggle", not "{action}"'
                )
                ok = False
    if not ok or hold_s is None or repeat_s is None:
        return None
    return ButtonConfig(
        action=action,
        mode=mode,
        on=on,
        hold_s=hold_s if timed else 0.0,
        repeat_s=repeat_s if on == "repeat" else 0.0,
        channel=channel,
        pwm=pwm,
        aux=aux,
        values=values,
    )


_NAME_RE = re.compile(r"^[A-Z][A-Z0-9_]{0,31}$")


def _parse_detents(data: Any, problems: _Problems) -> tuple[Detent, ...]:
    if data is None:
        return ()
    if not isinstance(data, dict):
        problems.add(
            "detents", 'must be an object like {"THR_IDLE": {"axis": "ABS_THROTTLE", ...}}'
        )
        return ()
    out: list[Detent] = []
    for name, spec in data.items():
        where = f"detents.{name}"
        if not _NAME_RE.match(name) or button_code(name) is not None or name.startswith("BTN_"):
            problems.add(where, "a detent name is A-Z, 0-9, _ (up to 32) and not a button's name")
            continue
        if not isinstance(spec, dict):
            problems.add(where, 'must be an object like {"axis": "ABS_THROTTLE", "above": 0.95}')
            continue
        _check_keys(spec, ("axis", "above", "below"), where, problems)
        axis = axis_code(spec.get("axis", "")) if isinstance(spec.get("axis"), str) else None
        if axis is None:
            problems.add(f"{where}.axis", f"{_show(spec.get('axis'))} is not an axis name")
            continue
        if ("above" in spec) == ("below" in spec):
            problems.add(where, "needs exactly one of above or below")
            continue
        key = "above" if "above" in spec else "below"
        value = _number(spec, key, where, problems, None, -1.0, 1.0)
        if value is None:
            continue
        code = DETENT_BASE + len(out)
        out.append(Detent(name, code, axis, **{key: value}))
    return tuple(out)


def _control_code(key: Any, detents: Mapping[str, int]) -> int | None:
    if not isinstance(key, str):
        return None
    return detents.get(key, button_code(key))


_CONTROL_HINT = "is not a button, hat direction (HAT0_UP ... HAT3_DOWN_RIGHT) or detent name"


def _parse_button_map(
    data: Any, where: str, detents: Mapping[str, int], problems: _Problems
) -> dict[int, ButtonConfig]:
    buttons: dict[int, ButtonConfig] = {}
    if data is None:
        return buttons
    if not isinstance(data, dict):
        problems.add(where, 'must be an object keyed by button name, e.g. {"BTN_BASE2": {...}}')
        return buttons
    for key, value in data.items():
        code = _control_code(key, detents)
        if code is None:
            problems.add(f"{where}.{key}", _CONTROL_HINT)
            continue
        button = _parse_button(value, f"{where}.{key}", problems)
        if button is not None:
            buttons[code] = button
    return buttons


_TOP_KEYS = (
    "format",
    "version",
    "name",
    "notes",
    "kind",
    "match",
    "yaw_source",
    "axes",
    "buttons",
    "detents",
    "layers",
    "button_axes",
    "button_order",
    "rc_channels",
    "gimbal_rate_dps",
    "gimbal_mode",
    "gimbal_pitch_deg",
    "gimbal_yaw_deg",
)
GIMBAL_MODES = ("rate", "angle")
GIMBAL_PITCH_DEG = (-90.0, 30.0)  # angle mode's defaults: −1 .. 1 of the role
GIMBAL_YAW_DEG = (-180.0, 180.0)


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

    detents = _parse_detents(data.get("detents"), problems)
    detent_codes = {d.name: d.code for d in detents}
    buttons = _parse_button_map(data.get("buttons"), "buttons", detent_codes, problems)
    for code, button in buttons.items():
        if button.aux is not None and button.aux in seen_roles:
            problems.add(
                f"buttons.{_name_of(code, detent_codes)}.aux",
                f'"{button.aux}" is already given to {seen_roles[button.aux]}',
            )
    button_axes = _parse_button_axes(
        data.get("button_axes"), detent_codes, seen_roles, buttons, problems
    )
    layers = _parse_layers(data.get("layers"), detent_codes, buttons, button_axes, problems)
    button_order = _parse_button_order(data.get("button_order"), detent_codes, problems)
    rc_channels = _parse_rc_channels(data.get("rc_channels"), problems)
    gimbal_rate = _number(data, "gimbal_rate_dps", "", problems, None, 0.0, 720.0, lo_open=True)
    gimbal_mode, pitch_deg, yaw_deg = _parse_gimbal_mode(data, problems)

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
        detents=detents,
        layers=layers,
        button_axes=button_axes,
        button_order=button_order,
        rc_channels=rc_channels,
        gimbal_rate_dps=gimbal_rate,
        gimbal_mode=gimbal_mode,
        gimbal_pitch_deg=pitch_deg,
        gimbal_yaw_deg=yaw_deg,
    )


def _name_of(code: int, detents: Mapping[str, int]) -> str:
    """A control code as the profile names it (`detents`: detent name -> code)."""
    for name, d_code in detents.items():
        if d_code == code:
            return name
    return button_name(code)


def _parse_button_axes(
    data: Any,
    detents: Mapping[str, int],
    seen_roles: dict[str, str],
    buttons: Mapping[int, ButtonConfig],
    problems: _Problems,
) -> tuple[ButtonAxis, ...]:
    if data is None:
        return ()
    if not isinstance(data, dict):
        problems.add("button_axes", 'must be an object like {"throttle": {"up": ..., "down": ...}}')
        return ()
    out: list[ButtonAxis] = []
    toggled = {b.aux for b in buttons.values() if b.aux is not None}
    for role, spec in data.items():
        where = f"button_axes.{role}"
        if role not in AXIS_ROLES:
            problems.add(where, f"{_show(role)} is not one of {', '.join(AXIS_ROLES)}")
            continue
        if role in seen_roles or role in toggled:
            owner = seen_roles.get(role, "an aux_toggle button")
            problems.add(where, f'"{role}" is already given to {owner}')
            continue
        if not isinstance(spec, dict):
            problems.add(where, 'must be an object like {"up": "HAT0_UP", "down": "HAT0_DOWN"}')
            continue
        _check_keys(spec, ("up", "down", "step"), where, problems)
        codes = []
        for key in ("up", "down"):
            code = _control_code(spec.get(key), detents)
            if code is None:
                problems.add(f"{where}.{key}", f"{_show(spec.get(key))} {_CONTROL_HINT}")
            elif code in buttons:
                problems.add(f"{where}.{key}", f"{spec[key]} already has an action in buttons")
                code = None
            codes.append(code)
        step = _number(spec, "step", where, problems, None, 0.0, 1.0, lo_open=True)
        if None in codes:
            continue
        if codes[0] == codes[1]:
            problems.add(where, "up and down must be two different buttons")
            continue
        seen_roles[role] = f"button_axes.{role}"
        out.append(ButtonAxis(role, codes[0], codes[1], step))  # type: ignore[arg-type]
    return tuple(out)


def _parse_layers(
    data: Any,
    detents: Mapping[str, int],
    base: Mapping[int, ButtonConfig],
    button_axes: tuple[ButtonAxis, ...],
    problems: _Problems,
) -> tuple[Layer, ...]:
    if data is None:
        return ()
    if not isinstance(data, list) or len(data) > MAX_LAYERS:
        problems.add("layers", f"must be a list of at most {MAX_LAYERS} layers (a 2nd and 3rd map)")
        return ()
    estop_codes = {code for code, b in base.items() if b.action == "estop"}
    axis_buttons = {c for a in button_axes for c in (a.up, a.down)}
    out: list[Layer] = []
    layer_buttons: set[int] = set()
    for i, spec in enumerate(data):
        where = f"layers[{i}]"
        if not isinstance(spec, dict):
            problems.add(where, 'must be an object like {"button": "BTN_PINKIE", "buttons": {...}}')
            continue
        _check_keys(spec, ("name", "button", "latch", "buttons"), where, problems)
        name = spec.get("name", f"layer {i + 2}")
        if not (isinstance(name, str) and name.strip()):
            problems.add(f"{where}.name", "must be a non-empty text")
            name = f"layer {i + 2}"
        latch = spec.get("latch", False)
        if not isinstance(latch, bool):
            problems.add(f"{where}.latch", f"{_show(latch)} is not true or false")
            latch = False
        code = _control_code(spec.get("button"), detents)
        if code is None:
            problems.add(f"{where}.button", f"{_show(spec.get('button'))} {_CONTROL_HINT}")
            continue
        button_text = spec["button"]
        if code in base or code in axis_buttons or code in layer_buttons:
            problems.add(
                f"{where}.button", f"{button_text} is already bound: a layer button does only that"
            )
            continue
        layer_buttons.add(code)
        mapping = _parse_button_map(spec.get("buttons"), f"{where}.buttons", detents, problems)
        for bcode, button in mapping.items():
            bname = _name_of(bcode, detents)
            if bcode in estop_codes:
                problems.add(
                    f"{where}.buttons.{bname}",
                    "the e-stop button is the e-stop in every layer: it cannot be remapped",
                )
            elif button.action == "estop":
                problems.add(
                    f"{where}.buttons.{bname}",
                    "an e-stop belongs in the base buttons (the same in every layer)",
                )
            elif bcode in axis_buttons:
                problems.add(f"{where}.buttons.{bname}", "drives a button axis already")
        out.append(Layer(name.strip(), code, latch, mapping))
    for layer in out:
        for bcode in layer.buttons:
            if bcode in layer_buttons:
                problems.add(
                    f"layers.{layer.name}",
                    f"{_name_of(bcode, detents)} is a layer button elsewhere",
                )
    return tuple(out)


def _parse_button_order(
    data: Any, detents: Mapping[str, int], problems: _Problems
) -> ButtonOrder | None:
    if data is None:
        return None
    if not isinstance(data, dict):
        problems.add("button_order", 'must be an object like {"first_bit": 0, "buttons": [...]}')
        return None
    _check_keys(data, ("first_bit", "buttons"), "button_order", problems)
    first = data.get("first_bit", 0)
    if not (isinstance(first, int) and not isinstance(first, bool) and 0 <= first < MASK_BITS):
        problems.add("button_order.first_bit", f"{_show(first)} is not a bit 0..{MASK_BITS - 1}")
        return None
    names = data.get("buttons")
    if not isinstance(names, list) or not names:
        problems.add("button_order.buttons", "must be a non-empty list of button names")
        return None
    if first + len(names) > MASK_BITS:
        problems.add(
            "button_order.buttons",
            f"{len(names)} buttons from bit {first} do not fit in the {MASK_BITS}-bit mask",
        )
        return None
    codes: list[int] = []
    for i, key in enumerate(names):
        code = _control_code(key, detents)
        if code is None:
            problems.add(f"button_order.buttons[{i}]", f"{_show(key)} {_CONTROL_HINT}")
        elif code in codes:
            problems.add(f"button_order.buttons[{i}]", f"{key} is listed twice")
        else:
            codes.append(code)
    if len(codes) != len(names):
        return None
    return ButtonOrder(first, tuple(codes))


def _parse_gimbal_mode(
    data: Mapping[str, Any], problems: _Problems
) -> tuple[str | None, tuple[float, float] | None, tuple[float, float] | None]:
    """`gimbal_mode` and, for "angle", the ranges `gimbal_pitch_deg` / `gimbal_yaw_deg`."""
    mode = data.get("gimbal_mode")
    if mode is not None and mode not in GIMBAL_MODES:
        problems.add("gimbal_mode", f"{_show(mode)} is not one of {', '.join(GIMBAL_MODES)}")
        mode = None
    ranges: list[tuple[float, float] | None] = []
    for key in ("gimbal_pitch_deg", "gimbal_yaw_deg"):
        value = data.get(key)
        if value is None:
            ranges.append(None)
            continue
        if mode != "angle":
            problems.add(key, 'only with "gimbal_mode": "angle" (rates use gimbal_rate_dps)')
            ranges.append(None)
            continue
        if not (
            isinstance(value, list) and len(value) == 2 and all(_is_number(v) for v in value)
        ):
            problems.add(key, f"{_show(value)} is not [min, max] in degrees, like [-90, 30]")
            ranges.append(None)
            continue
        lo, hi = float(value[0]), float(value[1])
        if not (-180.0 <= lo < hi <= 180.0):
            problems.add(key, f"[{lo:g}, {hi:g}]: needs -180 <= min < max <= 180")
            ranges.append(None)
            continue
        ranges.append((lo, hi))
    return mode, ranges[0], ranges[1]


def _parse_rc_channels(data: Any, problems: _Problems) -> dict[str, int]:
    if data is None:
        return {}
    if not isinstance(data, dict):
        problems.add("rc_channels", 'must be an object like {"aux1": 5, "gimbal_pitch": 6}')
        return {}
    lo, hi = RC_AUX_CHANNELS
    out: dict[str, int] = {}
    for role, channel in data.items():
        where = f"rc_channels.{role}"
        if role not in EXTRA_ROLES:
            problems.add(where, f"{_show(role)} is not one of {', '.join(EXTRA_ROLES)}")
        elif not (
            isinstance(channel, int) and not isinstance(channel, bool) and lo <= channel <= hi
        ):
            problems.add(where, f"{_show(channel)} is not an RC channel {lo}..{hi}")
        elif channel in out.values():
            other = next(r for r, c in out.items() if c == channel)
            problems.add(where, f"channel {channel} is already given to {other}")
        else:
            out[role] = channel
    return out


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
    name = profile.control_name
    if profile.detents:
        out["detents"] = {
            d.name: {"axis": axis_name(d.axis), **_detent_bound(d)} for d in profile.detents
        }
    out["buttons"] = _button_map_to_dict(profile.buttons, name)
    if profile.button_axes:
        out["button_axes"] = {
            a.role: {"up": name(a.up), "down": name(a.down)}
            | ({"step": a.step} if a.step is not None else {})
            for a in profile.button_axes
        }
    if profile.layers:
        out["layers"] = [
            {
                "name": layer.name,
                "button": name(layer.button),
                "latch": layer.latch,
                "buttons": _button_map_to_dict(layer.buttons, name),
            }
            for layer in profile.layers
        ]
    if profile.button_order is not None:
        out["button_order"] = {
            "first_bit": profile.button_order.first_bit,
            "buttons": [name(code) for code in profile.button_order.buttons],
        }
    if profile.rc_channels:
        out["rc_channels"] = dict(profile.rc_channels)
    if profile.gimbal_rate_dps is not None:
        out["gimbal_rate_dps"] = profile.gimbal_rate_dps
    if profile.gimbal_mode is not None:
        out["gimbal_mode"] = profile.gimbal_mode
    for key in ("gimbal_pitch_deg", "gimbal_yaw_deg"):
        value = getattr(profile, key)
        if value is not None:
            out[key] = list(value)
    return out


def _detent_bound(detent: Detent) -> dict[str, float]:
    return {"above": detent.above} if detent.above is not None else {"below": detent.below}  # type: ignore[dict-item]


def _button_map_to_dict(
    buttons: Mapping[int, ButtonConfig], name: Callable[[int], str]
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for code, button in sorted(buttons.items()):
        entry: dict[str, Any] = {"action": button.action}
        if button.mode is not None:
            entry["mode"] = button.mode
        if button.channel is not None:
            entry["channel"] = button.channel
            entry["pwm"] = button.pwm
        if button.aux is not None:
            entry["aux"] = button.aux
            entry["values"] = list(button.values)
        if button.on != "press":
            entry["on"] = button.on
        if button.on in ("hold", "repeat"):
            entry["hold_s"] = button.hold_s
        if button.on == "repeat":
            entry["repeat_s"] = button.repeat_s
        out[name(code)] = entry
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
