"""Calibration capture for one device: ranges, rest centre and noise, and which axis is which.

The GUI wizard and the CLI drive the same object through its phases:
1. range — "move every control to its stops": min / max per axis.
2. rest — "let go of everything": centre (median at rest) and peak-to-peak noise per axis,
   from which a dead zone is proposed (`propose_dead_zone`).
3. steps — "push the stick right" = (roll, +1), "press the right pedal" = (yaw, +1),
   "throttle up" = (throttle, +1), "press the left toe brake" = (toe_brake_left, +1) ...: the
   axis that moved well past a threshold and then settled is the one; moving against the
   expected direction means inverted. Noise (small moves) and pinned axes (no moves) never count.
Finally `build_profile()` gives a Profile (ranges, centre, dead zones, roles, inversion). Any
device can be calibrated on its own, whatever its axis count (pedals alone, a throttle).

Pure logic: no I/O, no clock of its own (times come with the samples), no Qt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from app.core.processing.profiles import (
    HAT_CODES,
    MAX_DEAD_ZONE,
    AxisConfig,
    Calibration,
    MatchRule,
    Profile,
    axis_name,
    generic_profile,
)
from app.core.types import (
    CENTRED_ROLES,
    EV_ABS,
    ONE_SIDED_ROLES,
    ROLE_UNUSED,
    ROLES,
    DeviceInfo,
    DeviceKind,
    InputBatch,
)

PHASES = ("idle", "range", "rest", "step", "done")

# Dead-zone proposal: DEAD_ZONE_FACTOR × peak-to-peak rest noise, relative to the half range
# (centred) or full range (one-sided), never below DEAD_ZONE_FLOOR (the kernel's fuzz hides
# small moves, so even a silent axis gets a small band), never above the format's maximum.
DEAD_ZONE_FACTOR = 3.0
DEAD_ZONE_FLOOR = 0.02


def propose_dead_zone(
    noise_pp: float,
    span: float,
    *,
    fuzz: int = 0,
    factor: float = DEAD_ZONE_FACTOR,
    floor: float = DEAD_ZONE_FLOOR,
) -> float:
    """Dead zone (fraction) for an axis whose rest noise is `noise_pp` raw units peak-to-peak
    over `span` raw units (half range for centred axes, full range for one-sided).

    max(floor, factor · max(noise_pp, fuzz) / span), rounded up to 0.005, capped at 0.5. `fuzz`
    counts as noise: the kernel swallows moves below it, so the rest value can sit that far off."""
    if span <= 0:
        return MAX_DEAD_ZONE
    proposal = max(floor, factor * max(noise_pp, fuzz) / span)
    proposal = math.ceil(proposal * 200.0 - 1e-9) / 200.0
    return min(proposal, MAX_DEAD_ZONE)


@dataclass(frozen=True, slots=True)
class RestStats:
    centre: float  # median raw value at rest
    noise_pp: int  # peak-to-peak raw noise at rest
    samples: int


@dataclass(frozen=True, slots=True)
class StepDetection:
    role: str
    direction: int  # +1 / -1 as asked
    code: int  # the axis that moved
    inverted: bool  # moved against the expected direction
    travel: float  # peak displacement as a fraction of the axis's span


class CalibrationError(Exception):
    """The capture cannot do what was asked (wrong phase, nothing detected, unknown role)."""


class _AxisTrack:
    __slots__ = (
        "anchor",
        "anchor_t",
        "hi",
        "lo",
        "peak",
        "rest",
        "rest_seeded",
        "start",
        "value",
    )

    def __init__(self, value: int) -> None:
        self.value = value
        self.lo = value
        self.hi = value
        self.rest: list[int] = []
        self.rest_seeded = False
        self.start = value
        self.peak = value
        self.anchor = value
        self.anchor_t = 0


class CalibrationCapture:
    """Drives one device's calibration (see the module docstring for the phases).

    `move_threshold`: how far (fraction of the axis's span) an axis must travel to count in a
    step. `settle_band` / `settle_ns`: it then must stay within that band (fraction of span) for
    that long. Times are the samples' `t_ns`; `detect(now_ns)` takes the caller's clock."""

    def __init__(
        self,
        info: DeviceInfo,
        *,
        move_threshold: float = 0.3,
        settle_band: float = 0.03,
        settle_ns: int = 300_000_000,
        dead_zone_factor: float = DEAD_ZONE_FACTOR,
        dead_zone_floor: float = DEAD_ZONE_FLOOR,
    ) -> None:
        self.info = info
        self.move_threshold = move_threshold
        self.settle_band = settle_band
        self.settle_ns = settle_ns
        self.dead_zone_factor = dead_zone_factor
        self.dead_zone_floor = dead_zone_floor
        self.phase = "idle"
        self._tracks = {
            code: _AxisTrack(axis.value)
            for code, axis in info.axes.items()
            if code not in HAT_CODES  # hats are switches, not axes to calibrate
        }
        self._range_seen = False
        self._rest_seen = False
        self._step: tuple[str, int] | None = None
        self._assigned: dict[str, StepDetection] = {}

    # --- phases ---

    def begin_range(self) -> None:
        """Start range capture from the current values. Only this phase sets ranges: a later
        step that moves one way only must not shrink an axis to half its travel."""
        for track in self._tracks.values():
            track.lo = track.hi = track.value
        self.phase = "range"
        self._range_seen = True

    def begin_rest(self) -> None:
        """Start rest capture. An axis that sends nothing (evdev reports only changes) rests at
        its current value; one that reports is measured from its own samples only."""
        for track in self._tracks.values():
            track.rest = [track.value]
            track.rest_seeded = True
        self.phase = "rest"
        self._rest_seen = True

    def begin_step(self, role: str, direction: int = 1) -> None:
        """Ask for one movement: `role` moved in `direction` (+1: right / forward / up / press)."""
        if role not in ROLES:
            raise CalibrationError(f"'{role}' is not a role ({', '.join(ROLES)})")
        if direction not in (1, -1):
            raise CalibrationError(f"direction must be +1 or -1, not {direction}")
        for track in self._tracks.values():
            track.start = track.peak = track.anchor = track.value
            track.anchor_t = 0
        self._step = (role, direction)
        self.phase = "step"

    def finish(self) -> None:
        self.phase = "done"
        self._step = None

    # --- samples ---

    def feed(self, code: int, value: int, t_ns: int) -> None:
        track = self._tracks.get(code)
        if track is None:
            return
        track.value = value
        if self.phase == "range":
            if value < track.lo:
                track.lo = value
            elif value > track.hi:
                track.hi = value
        elif self.phase == "rest":
            if track.rest_seeded:
                # The value from before the rest phase may be the control still springing back.
                track.rest = []
                track.rest_seeded = False
            track.rest.append(value)
        elif self.phase == "step":
            if abs(value - track.start) > abs(track.peak - track.start):
                track.peak = value
            if track.anchor_t == 0 or abs(value - track.anchor) > self.settle_band * self._span(
                code
            ):
                track.anchor = value
                track.anchor_t = t_ns

    def feed_batch(self, batch: InputBatch) -> None:
        if batch.resync is not None:
            for code, value in batch.resync.items():
                self.feed(code, value, batch.t_read_ns)
            return
        for event in batch.events:
            if event.type == EV_ABS:
                self.feed(event.code, event.value, event.t_read_ns)

    # --- results ---

    def _span(self, code: int) -> float:
        """The axis's travel: the captured range when it looks real, else the absinfo range."""
        axis = self.info.axes[code]
        full = max(axis.max - axis.min, 1)
        track = self._tracks[code]
        captured = track.hi - track.lo
        return float(captured) if captured >= 0.2 * full else float(full)

    def ranges(self) -> dict[int, tuple[int, int]]:
        """axis code → (min, max) seen in range capture (the start value before any)."""
        return {code: (t.lo, t.hi) for code, t in self._tracks.items()}

    def rest(self) -> dict[int, RestStats]:
        """axis code → centre (median at rest) and peak-to-peak noise; empty before rest."""
        if not self._rest_seen:
            return {}
        out = {}
        for code, track in self._tracks.items():
            samples = sorted(track.rest)
            if not samples:
                continue
            n = len(samples)
            median = (
                float(samples[n // 2]) if n % 2 else (samples[n // 2 - 1] + samples[n // 2]) / 2.0
            )
            out[code] = RestStats(median, samples[-1] - samples[0], n)
        return out

    def detect(self, now_ns: int) -> StepDetection | None:
        """The axis that answers the current step, once it moved past the threshold and settled;
        None while nothing qualifies. Axes assigned in earlier steps are not considered."""
        if self.phase != "step" or self._step is None:
            return None
        role, direction = self._step
        taken = {d.code for r, d in self._assigned.items() if r != role}
        best: StepDetection | None = None
        for code, track in self._tracks.items():
            if code in taken or track.anchor_t == 0:
                continue
            travel = (track.peak - track.start) / self._span(code)
            if abs(travel) < self.move_threshold or now_ns - track.anchor_t < self.settle_ns:
                continue
            moved = 1 if travel > 0 else -1
            if best is None or abs(travel) > abs(best.travel):
                best = StepDetection(role, direction, code, moved != direction, travel)
        return best

    def accept_step(self, now_ns: int) -> StepDetection:
        """Record the detected axis for the current step; CalibrationError when none qualifies."""
        found = self.detect(now_ns)
        if found is None:
            role = self._step[0] if self._step else "?"
            raise CalibrationError(
                f"{self.info.identity.name}: no axis moved far enough and settled for '{role}'; "
                "move the control all the way and hold it still for a moment"
            )
        self._assigned[found.role] = found
        return found

    @property
    def assignments(self) -> dict[str, StepDetection]:
        return dict(self._assigned)

    def problems(self) -> list[str]:
        """Things the operator should redo, each naming the device and the axis."""
        name = self.info.identity.name
        out = []
        rest = self.rest()
        for role, found in self._assigned.items():
            code = found.code
            lo, hi = self._tracks[code].lo, self._tracks[code].hi
            axis = self.info.axes[code]
            label = f"{name}: {axis_name(code)} ({role})"
            if hi - lo < 0.2 * max(axis.max - axis.min, 1):
                out.append(
                    f"{label}: moved only {lo}..{hi} of {axis.min}..{axis.max} in range capture; "
                    "repeat it moving the control to both stops"
                )
            if role in CENTRED_ROLES and code in rest and hi > lo:
                centre = rest[code].centre
                if min(centre - lo, hi - centre) < 0.2 * (hi - lo):
                    out.append(
                        f"{label}: rest value {centre:g} is near the end of {lo}..{hi}; "
                        "let go of the control during the rest step"
                    )
        return out

    def build_profile(self, base: Profile | None = None, name: str | None = None) -> Profile:
        """The device's profile: `base` (the matched or a generic profile) with the captured
        ranges, rest centres, proposed dead zones, detected roles and inversion applied."""
        info = self.info
        base = base if base is not None else generic_profile(info)
        reassigned = {d.code: d for d in self._assigned.values()}
        taken_roles = set(self._assigned)
        rest = self.rest()
        axes: dict[int, AxisConfig] = {}
        for code in sorted(set(info.axes) | set(base.axes)):
            cfg = base.axes.get(code, AxisConfig())
            found = reassigned.get(code)
            if found is not None:
                cfg = replace(cfg, role=found.role, invert=found.inverted)
            elif cfg.role in taken_roles:
                cfg = replace(cfg, role=ROLE_UNUSED)  # its role went to the axis that moved
            if cfg.role != ROLE_UNUSED and code in self._tracks:
                cfg = self._calibrated(code, cfg, rest)
            axes[code] = cfg
        match = base.match
        if not match.usb and not match.names:
            match = MatchRule(usb=(info.identity.usb_id,))
        kind = base.kind
        return replace(
            base,
            name=name
            or (base.name if not base.name.startswith("Generic: ") else info.identity.name),
            match=match,
            axes=axes,
            kind=kind,
            source=None,
        )

    def _calibrated(self, code: int, cfg: AxisConfig, rest: dict[int, RestStats]) -> AxisConfig:
        track = self._tracks[code]
        axis = self.info.axes[code]
        full = max(axis.max - axis.min, 1)
        lo, hi = track.lo, track.hi
        calibration: Calibration | None
        if self._range_seen and hi - lo >= 0.2 * full:
            calibration = Calibration(min=lo, max=hi)
        else:
            # No real range captured: keep what the profile had, else the kernel's range.
            calibration = cfg.calibration
            lo, hi = (calibration.min, calibration.max) if calibration else (axis.min, axis.max)
        stats = rest.get(code)
        one_sided = cfg.role in ONE_SIDED_ROLES
        if calibration is not None and not one_sided:
            centre = stats.centre if stats is not None else calibration.centre
            if centre is not None:
                centre = min(max(centre, calibration.min), calibration.max)
            calibration = replace(calibration, centre=centre)
        dead_zone = cfg.dead_zone
        if stats is not None:
            if one_sided:
                span = float(hi - lo)
            else:
                c = calibration.centre_or_mid() if calibration else (lo + hi) / 2.0
                span = min(c - lo, hi - c)
            dead_zone = propose_dead_zone(
                stats.noise_pp,
                span,
                fuzz=axis.fuzz,
                factor=self.dead_zone_factor,
                floor=self.dead_zone_floor,
            )
        return replace(cfg, calibration=calibration, dead_zone=dead_zone)


def step_instruction(role: str, kind: str) -> str:
    """What the pilot is asked to do to show which axis has `role` (direction +1)."""
    if role == "yaw":
        if kind == DeviceKind.PEDALS.value:
            return "Press the RIGHT rudder pedal fully forward and hold it"
        return "Twist the stick fully RIGHT and hold it"
    return {
        "roll": "Push the stick fully RIGHT and hold it",
        "pitch": "Push the stick fully FORWARD (nose down) and hold it",
        "throttle": "Push the throttle fully UP (full power) and hold it",
        "toe_brake_left": "Press the LEFT toe brake fully and hold it",
        "toe_brake_right": "Press the RIGHT toe brake fully and hold it",
    }[role]


def steps_for(info: DeviceInfo, base: Profile | None) -> list[str]:
    """The roles to assign by moving, in order: those the device's profile gives it (which
    follows its kind and axes), else a kind-based guess limited by its number of axes."""
    main_axes = [c for c in info.axes if c not in HAT_CODES]
    if base is not None:
        used = {cfg.role for code, cfg in base.axes.items() if code in info.axes}
        roles = [r for r in ROLES if r in used]
        if roles:
            return roles
    kind = info.kind.value if base is None or base.kind is None else base.kind
    by_kind = {
        DeviceKind.PEDALS.value: ["yaw", "toe_brake_left", "toe_brake_right"],
        DeviceKind.THROTTLE.value: ["throttle"],
    }
    roles = by_kind.get(kind, ["roll", "pitch", "yaw", "throttle"])
    return roles[: len(main_axes)]
