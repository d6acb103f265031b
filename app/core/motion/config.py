"""Motion output settings (`--motion-config FILE`, JSON) with validation that names the problem.

Every problem reads `FILE: FIELD: what is wrong` and all of them are reported at once
(`MotionConfigError.problems`). The platform is a shipped geometry name
(`resources/platforms/NAME.json`), a path relative to the config file, or an inline object.
Field reference: docs/motion-output.md. Reads files only when asked; no Qt, no sockets.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.core import untrusted
from app.core.motion.limiter import MotionLimits
from app.core.motion.packets import (
    BIT_DEPTHS,
    NUMBER_FORMATS,
    MotionPacketEncoder,
    PacketEncoder,
    PacketError,
    TemplateEncoder,
)
from app.core.motion.platforms import (
    PlatformError,
    PlatformModel,
    load_platform,
    platform_from_dict,
    shipped_platforms,
)
from app.core.motion.pose import Pose
from app.core.motion.washout import (
    PRESET_NAMES,
    PRESETS,
    WASHOUT_AXES,
    TiltAxis,
    WashoutParams,
    axis_field_names,
    validate_params,
)

MIN_RATE_HZ = 50.0
MAX_RATE_HZ = 1000.0
DEFAULT_PLATFORM = "stewart6_linear"
FORMAT_MCMO = "mcmo"
FORMAT_TEMPLATE = "template"

# JSON name → (MotionLimits field, factor to SI). Angles are in degrees in the file.
_LIMIT_FIELDS = {
    "linear_velocity_m_s": ("linear_velocity", 1.0),
    "linear_acceleration_m_s2": ("linear_acceleration", 1.0),
    "angular_velocity_deg_s": ("angular_velocity", math.pi / 180.0),
    "angular_acceleration_deg_s2": ("angular_acceleration", math.pi / 180.0),
    "park_linear_velocity_m_s": ("park_linear_velocity", 1.0),
    "park_angular_velocity_deg_s": ("park_angular_velocity", math.pi / 180.0),
}
# Tilt limits are written in degrees in the file, radians in TiltAxis.
_TILT_DEG_FIELDS = {"max_tilt_deg": "max_tilt", "max_rate_deg_s": "max_rate"}


class MotionConfigError(ValueError):
    """Invalid motion settings; `problems` are 'FILE: FIELD: what is wrong' lines."""

    def __init__(self, problems: list[str]) -> None:
        super().__init__("\n".join(problems))
        self.problems = problems


@dataclass(frozen=True, slots=True)
class TemplateSettings:
    text: str
    bits: int = 8
    number_format: str = "decimal"
    byte_order: str = "big"
    start: str = ""
    stop: str = ""


@dataclass(frozen=True)
class MotionConfig:
    platform: PlatformModel
    preset: str = "moderate"
    rate_hz: float = 100.0
    output_format: str = FORMAT_MCMO
    template: TemplateSettings | None = None
    limits: MotionLimits = field(default_factory=MotionLimits)
    washout_overrides: dict[str, dict[str, float]] = field(default_factory=dict)
    telemetry_timeout_s: float = 0.5
    resume_ramp_s: float = 2.0
    park_timeout_s: float = 15.0
    workspace_margin: float = 0.05  # fraction of each actuator's range kept free for the limiter
    source: str = "<defaults>"

    @classmethod
    def default(cls) -> MotionConfig:
        """Shipped symmetric 6-DOF rig, moderate preset, MCMO packets at 100 Hz."""
        path = shipped_platforms().get(DEFAULT_PLATFORM)
        if path is None:
            raise MotionConfigError(
                [f"<defaults>: platform: shipped geometry {DEFAULT_PLATFORM!r} is missing"]
            )
        return cls(platform=load_platform(path))

    @classmethod
    def load(cls, path: str | Path) -> MotionConfig:
        return load_motion_config(path)

    def washout(self, preset: str | None = None) -> WashoutParams:
        """The preset's parameters with this config's per-axis overrides applied."""
        name = self.preset if preset is None else preset
        if name not in PRESETS:
            raise ValueError(
                f"unknown washout preset {name!r}; choose one of {', '.join(PRESET_NAMES)}"
            )
        return PRESETS[name].with_overrides(self.washout_overrides)

    def encoder(self) -> PacketEncoder:
        if self.output_format == FORMAT_TEMPLATE and self.template is not None:
            t = self.template
            return TemplateEncoder(
                t.text,
                bits=t.bits,
                number_format=t.number_format,
                byte_order=t.byte_order,
                start=t.start,
                stop=t.stop,
            )
        return MotionPacketEncoder()


MAX_CONFIG_BYTES = 1 << 20  # a real motion config is a few KiB
MAX_CONFIG_DEPTH = 16


def load_motion_config(path: str | Path) -> MotionConfig:
    """Read and validate a motion config file; raises MotionConfigError listing every problem.

    Limits (docs/motion-output.md): a regular file of at most 1 MiB, JSON nested at most 16
    deep, finite numbers, integers of at most 20 digits, valid Unicode text."""
    path = Path(path)
    where = untrusted.display_path(path)
    try:
        data = untrusted.read_json_file(
            path, max_bytes=MAX_CONFIG_BYTES, max_depth=MAX_CONFIG_DEPTH
        )
    except FileNotFoundError:
        raise MotionConfigError(
            [f"{where}: file not found; check the --motion-config path"]
        ) from None
    except OSError as exc:
        raise MotionConfigError([f"{where}: cannot read: {untrusted.os_error_text(exc)}"]) from None
    except untrusted.UntrustedInputError as exc:
        raise MotionConfigError([f"{where}: {exc.where()}: {exc.message}"]) from None
    return motion_config_from_dict(data, source=where, base_dir=path.parent)


def motion_config_from_dict(
    data: Any, *, source: str = "<config>", base_dir: Path | None = None
) -> MotionConfig:
    problems: list[str] = []

    def bad(fld: str, what: str) -> None:
        problems.append(f"{source}: {fld}: {what}")

    if not isinstance(data, dict):
        raise MotionConfigError([f"{source}: expected a JSON object at the top level"])
    known = {
        "platform", "preset", "rate_hz", "output", "limits", "washout",
        "telemetry_timeout_s", "resume_ramp_s", "park_timeout_s", "workspace_margin",
        "description",
    }  # fmt: skip
    for key in data:
        if key not in known:
            bad(key, f"unknown field (known: {', '.join(sorted(known))})")

    platform = _platform(data.get("platform", DEFAULT_PLATFORM), source, base_dir, problems)

    preset = data.get("preset", "moderate")
    if not isinstance(preset, str) or preset not in PRESETS:
        bad("preset", f"must be one of {', '.join(PRESET_NAMES)}, got {preset!r}")
        preset = "moderate"

    def number(key: str, default: float, lo: float, hi: float, where: str = "") -> float:
        container = data if not where else data.get(where, {})
        if not isinstance(container, dict):
            return default  # the section itself is reported as not an object
        v = container.get(key, default)
        name = f"{where}.{key}" if where else key
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
            bad(name, f"must be a number, got {v!r}")
            return default
        if not lo <= v <= hi:
            bad(name, f"must be between {lo:g} and {hi:g}, got {v:g}")
            return default
        return float(v)

    rate = number("rate_hz", 100.0, MIN_RATE_HZ, MAX_RATE_HZ)
    telemetry_timeout = number("telemetry_timeout_s", 0.5, 0.05, 10.0)
    resume_ramp = number("resume_ramp_s", 2.0, 0.1, 30.0)
    park_timeout = number("park_timeout_s", 15.0, 0.5, 120.0)
    margin = number("workspace_margin", 0.05, 0.0, 0.2)
    if platform is not None and not platform.reachable(Pose(), margin):
        bad("workspace_margin", f"{margin:g} leaves no room: neutral is inside the margin")

    output_format, template = _output(data.get("output", {}), source, platform, problems)
    limits = _limits(data.get("limits", {}), source, problems)
    overrides = _washout_overrides(data.get("washout", {}), source, preset, problems)

    if problems or platform is None:
        raise MotionConfigError(problems)
    return MotionConfig(
        platform=platform,
        preset=preset,
        rate_hz=rate,
        output_format=output_format,
        template=template,
        limits=limits,
        washout_overrides=overrides,
        telemetry_timeout_s=telemetry_timeout,
        resume_ramp_s=resume_ramp,
        park_timeout_s=park_timeout,
        workspace_margin=margin,
        source=source,
    )


def _platform(
    value: Any, source: str, base_dir: Path | None, problems: list[str]
) -> PlatformModel | None:
    try:
        if isinstance(value, dict):
            return platform_from_dict(value, source=f"{source}: platform")
        if isinstance(value, str) and value:
            shipped = shipped_platforms()
            if value in shipped:
                return load_platform(shipped[value])
            path = Path(value)
            if not path.is_absolute() and base_dir is not None:
                path = base_dir / path
            if not path.exists():
                problems.append(
                    f"{source}: platform: {value!r} is neither a shipped geometry "
                    f"({', '.join(shipped) or 'none found'}) nor an existing file"
                )
                return None
            return load_platform(path)
    except PlatformError as exc:
        problems.extend(exc.problems)
        return None
    problems.append(f"{source}: platform: must be a geometry name, a file path or an object")
    return None


def _output(
    value: Any, source: str, platform: PlatformModel | None, problems: list[str]
) -> tuple[str, TemplateSettings | None]:
    where = f"{source}: output"
    if not isinstance(value, dict):
        problems.append(f"{where}: must be an object")
        return FORMAT_MCMO, None
    known = {"format", "template", "bits", "number_format", "byte_order", "start", "stop"}
    for key in value:
        if key not in known:
            problems.append(f"{where}.{key}: unknown field (known: {', '.join(sorted(known))})")
    fmt = value.get("format", FORMAT_MCMO)
    if fmt not in (FORMAT_MCMO, FORMAT_TEMPLATE):
        problems.append(
            f"{where}.format: must be {FORMAT_MCMO!r} or {FORMAT_TEMPLATE!r}, got {fmt!r}"
        )
        return FORMAT_MCMO, None
    if fmt == FORMAT_MCMO:
        return fmt, None
    text = value.get("template")
    if not isinstance(text, str) or not text:
        problems.append(
            f'{where}.template: a template string is needed, e.g. "A<Axis1a>B<Axis2a>\\n"'
        )
        return fmt, None
    strings = {k: value.get(k, "") for k in ("start", "stop")}
    for key, s in strings.items():
        if not isinstance(s, str):
            problems.append(f"{where}.{key}: must be a string")
            strings[key] = ""
    bits = value.get("bits", 8)
    number_format = value.get("number_format", "decimal")
    byte_order = value.get("byte_order", "big")
    if not isinstance(bits, int) or isinstance(bits, bool) or bits not in BIT_DEPTHS:
        problems.append(
            f"{where}.bits: must be one of {', '.join(map(str, BIT_DEPTHS))}, got {bits!r}"
        )
        return fmt, None
    if not isinstance(number_format, str) or number_format not in NUMBER_FORMATS:
        problems.append(
            f"{where}.number_format: must be one of {', '.join(NUMBER_FORMATS)}, "
            f"got {number_format!r}"
        )
        return fmt, None
    settings = TemplateSettings(
        text, bits, number_format, byte_order, strings["start"], strings["stop"]
    )
    try:
        encoder = TemplateEncoder(
            text, bits=bits, number_format=number_format, byte_order=byte_order,
            start=settings.start, stop=settings.stop,
        )  # fmt: skip
    except PacketError as exc:
        problems.append(f"{where}.{exc}")
        return fmt, None
    if platform is not None and encoder.axes_used > platform.actuator_count:
        problems.append(
            f"{where}.template: uses <Axis{encoder.axes_used}a> but platform "
            f"{platform.name!r} has {platform.actuator_count} actuators"
        )
    return fmt, settings


def _limits(value: Any, source: str, problems: list[str]) -> MotionLimits:
    where = f"{source}: limits"
    if not isinstance(value, dict):
        problems.append(f"{where}: must be an object")
        return MotionLimits()
    kwargs: dict[str, float] = {}
    for key, v in value.items():
        if key not in _LIMIT_FIELDS:
            problems.append(f"{where}.{key}: unknown field (known: {', '.join(_LIMIT_FIELDS)})")
            continue
        if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
            problems.append(f"{where}.{key}: must be a number > 0, got {v!r}")
            continue
        name, factor = _LIMIT_FIELDS[key]
        kwargs[name] = float(v) * factor
    return MotionLimits(**kwargs)


def _washout_overrides(
    value: Any, source: str, preset: str, problems: list[str]
) -> dict[str, dict[str, float]]:
    where = f"{source}: washout"
    if not isinstance(value, dict):
        problems.append(f"{where}: must be an object of axes ({', '.join(WASHOUT_AXES)})")
        return {}
    overrides: dict[str, dict[str, float]] = {}
    for axis, fields_ in value.items():
        if axis not in WASHOUT_AXES:
            problems.append(f"{where}.{axis}: unknown axis (known: {', '.join(WASHOUT_AXES)})")
            continue
        if not isinstance(fields_, dict):
            problems.append(f"{where}.{axis}: must be an object of fields")
            continue
        is_tilt = isinstance(PRESETS[preset].__getattribute__(axis), TiltAxis)
        allowed = [
            f for f in axis_field_names(axis) if not (is_tilt and f in _TILT_DEG_FIELDS.values())
        ]
        if is_tilt:
            allowed += list(_TILT_DEG_FIELDS)
        out: dict[str, float] = {}
        for key, v in fields_.items():
            if key not in allowed:
                problems.append(
                    f"{where}.{axis}.{key}: unknown field (known: {', '.join(allowed)})"
                )
                continue
            if not isinstance(v, int | float) or isinstance(v, bool) or not math.isfinite(v):
                problems.append(f"{where}.{axis}.{key}: must be a number, got {v!r}")
                continue
            if key in _TILT_DEG_FIELDS:
                out[_TILT_DEG_FIELDS[key]] = math.radians(v)
            else:
                out[key] = float(v)
        overrides[axis] = out
    # Check every preset with the overrides, since set_preset() may switch at run time.
    for name in PRESET_NAMES:
        try:
            params = PRESETS[name].with_overrides(overrides)
        except TypeError as exc:
            problems.append(f"{where}: {exc}")
            break
        for problem in validate_params(params):
            line = f"{where}.{problem}"
            if line not in problems:
                problems.append(line)
    return overrides
