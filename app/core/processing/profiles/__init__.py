"""Device profiles: the versioned JSON format, its validation, the profile store, generic profiles.

A profile says, for one device brand, which axis does what (role), how it is calibrated, its
dead zones, filter, spike threshold, response curve and inversion, and which button triggers
which action. The format is documented in docs/profile-format.md.

The package is split by what each part does; import the public names from here:
- `codes`: kernel event code names (ABS_X, BTN_TRIGGER) and their hex fallbacks;
- `format`: the dataclasses, `ProfileError`, validation (`parse_profile`), reading one file
  (`load_profile`), the JSON document (`profile_to_dict`) and `check_against_device`;
- `generic`: a starting profile derived from a device's capabilities;
- `store`: atomic saving and `ProfileStore` (shipped profiles plus the user's XDG dir, matching).
Pure data and file I/O only: no Qt, and nothing here runs per sample.
"""

from app.core.processing.profiles.codes import (
    ABS_CODES,
    ABS_NAMES,
    BUTTON_CODES,
    BUTTON_NAMES,
    HAT_BUTTON_CODES,
    HAT_BUTTON_NAMES,
    HAT_CODES,
    axis_code,
    axis_name,
    button_code,
    button_name,
    hat_button,
)
from app.core.processing.profiles.format import (
    CURVE_TYPES,
    DEFAULT_DEAD_ZONE_CENTRED,
    DEFAULT_DEAD_ZONE_ONE_SIDED,
    FILTER_TYPES,
    FORMAT_NAME,
    FORMAT_VERSION,
    GIMBAL_MODES,
    GIMBAL_PITCH_DEG,
    GIMBAL_YAW_DEG,
    KINDS,
    MASK_BITS,
    MAX_DEAD_ZONE,
    MAX_PROFILE_BYTES,
    MAX_PROFILE_DEPTH,
    YAW_SOURCES,
    AxisConfig,
    ButtonAxis,
    ButtonConfig,
    ButtonOrder,
    Calibration,
    CurveConfig,
    Detent,
    FilterConfig,
    Layer,
    MatchRule,
    Profile,
    ProfileError,
    check_against_device,
    load_profile,
    parse_profile,
    profile_to_dict,
)
from app.core.processing.profiles.generic import generic_profile
from app.core.processing.profiles.store import (
    ORIGIN_GENERIC,
    ORIGIN_SHIPPED,
    ORIGIN_USER,
    ProfileEntry,
    ProfileMatch,
    ProfileStore,
    profile_filename,
    save_profile,
)

__all__ = [
    "ABS_CODES",
    "ABS_NAMES",
    "BUTTON_CODES",
    "BUTTON_NAMES",
    "CURVE_TYPES",
    "DEFAULT_DEAD_ZONE_CENTRED",
    "DEFAULT_DEAD_ZONE_ONE_SIDED",
    "FILTER_TYPES",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "GIMBAL_MODES",
    "GIMBAL_PITCH_DEG",
    "GIMBAL_YAW_DEG",
    "HAT_BUTTON_CODES",
    "HAT_BUTTON_NAMES",
    "HAT_CODES",
    "KINDS",
    "MASK_BITS",
    "MAX_DEAD_ZONE",
    "MAX_PROFILE_BYTES",
    "MAX_PROFILE_DEPTH",
    "ORIGIN_GENERIC",
    "ORIGIN_SHIPPED",
    "ORIGIN_USER",
    "YAW_SOURCES",
    "AxisConfig",
    "ButtonAxis",
    "ButtonConfig",
    "ButtonOrder",
    "Calibration",
    "CurveConfig",
    "Detent",
    "FilterConfig",
    "Layer",
    "MatchRule",
    "Profile",
    "ProfileEntry",
    "ProfileError",
    "ProfileMatch",
    "ProfileStore",
    "axis_code",
    "axis_name",
    "button_code",
    "button_name",
    "check_against_device",
    "generic_profile",
    "hat_button",
    "load_profile",
    "parse_profile",
    "profile_filename",
    "profile_to_dict",
    "save_profile",
]
