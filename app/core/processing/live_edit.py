"""What a tuning change does to a control, for editing while the vehicle flies (issue 20).

`classify(before, after)` sorts a change of one axis's `AxisConfig` into
- "structural": it can reverse, remove or re-assign the control — invert, role, calibration,
  curve type, curve points (a points curve may be flat over part of the travel). Refused while
  the vehicle is armed;
- "degree": it changes how much, not which way — dead zones, the filter (its type and
  constants: smoothing only), expo. Staged while armed and applied with an explicit Apply;
- "none": nothing the pipeline would do differently.
It returns the kind and the change in words ("invert off → on"). `classify_binding` does the
same for what a button, hat direction or detent does (the Mapping tab): any change of its
action is structural, it re-assigns the control. `armed_refusal` is the words a refused change
is answered with, the same on both tabs. Pure; imports no Qt. The
window decides nothing with it alone: "armed" is the vehicle's heartbeat (a stale "armed" counts
as armed), and disarmed every change is live as before.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.core.processing.profiles import AxisConfig, ButtonConfig

STRUCTURAL = "structural"
DEGREE = "degree"
NONE = "none"


@dataclass(frozen=True, slots=True)
class LiveEdit:
    kind: str  # STRUCTURAL | DEGREE | NONE
    changes: tuple[str, ...]  # what changed, in words, the structural ones first

    @property
    def words(self) -> str:
        return "; ".join(self.changes)


def _pct(value: float) -> str:
    return f"{value * 100:.1f} %"


def _filter_words(cfg: AxisConfig) -> str:
    f = cfg.filter
    if f.type == "ema":
        return f"EMA {f.cutoff_hz:g} Hz"
    if f.type == "one_euro":
        return f"1€ {f.min_cutoff:g} Hz / β {f.beta:g} / d {f.d_cutoff:g} Hz"
    return "none"


def classify(before: AxisConfig, after: AxisConfig) -> LiveEdit:
    structural: list[str] = []
    degree: list[str] = []
    if before.invert != after.invert:
        structural.append(
            f"invert {'on' if before.invert else 'off'} → {'on' if after.invert else 'off'}"
        )
    if before.role != after.role:
        structural.append(f"role {before.role} → {after.role}")
    if before.calibration != after.calibration:
        structural.append("calibration")
    if before.curve.type != after.curve.type:
        structural.append(f"curve {before.curve.type} → {after.curve.type}")
    elif after.curve.type == "points" and before.curve.points != after.curve.points:
        structural.append("curve points")
    if before.dead_zone != after.dead_zone:
        degree.append(f"dead zone {_pct(before.dead_zone)} → {_pct(after.dead_zone)}")
    if before.end_dead_zone != after.end_dead_zone:
        degree.append(f"end dead zone {_pct(before.end_dead_zone)} → {_pct(after.end_dead_zone)}")
    if before.filter != after.filter:
        degree.append(f"filter {_filter_words(before)} → {_filter_words(after)}")
    if after.curve.type == "expo" == before.curve.type and before.curve.expo != after.curve.expo:
        degree.append(f"expo {before.curve.expo:g} → {after.curve.expo:g}")
    if before.spike_threshold != after.spike_threshold:
        degree.append("spike threshold")
    if structural:
        return LiveEdit(STRUCTURAL, tuple(structural + degree))
    if degree:
        return LiveEdit(DEGREE, tuple(degree))
    return LiveEdit(NONE, ())


def binding_words(binding: ButtonConfig | None) -> str:
    """What a button does, in words: "none", "engage", "mode LOITER", "servo 9 → 1900 µs",
    "aux_toggle aux3 (-1, 1)", with its trigger when not a press ("rtl on hold 0.5 s")."""
    if binding is None:
        return "none"
    if binding.action == "mode":
        words = f"mode {binding.mode}"
    elif binding.action == "servo":
        words = f"servo {binding.channel} → {binding.pwm} µs"
    elif binding.action == "aux_toggle":
        words = f"aux_toggle {binding.aux} ({', '.join(f'{v:g}' for v in binding.values)})"
    else:
        words = binding.action
    if binding.on == "release":
        words += " on release"
    elif binding.on == "hold":
        words += f" on hold {binding.hold_s:g} s"
    elif binding.on == "repeat":
        words += f" repeating every {binding.repeat_s:g} s"
    return words


def classify_binding(
    name: str, before: ButtonConfig | None, after: ButtonConfig | None
) -> LiveEdit:
    """A change of what control `name` does: structural (it re-assigns the control), or none."""
    if before == after:
        return LiveEdit(NONE, ())
    return LiveEdit(STRUCTURAL, (f"{name} {binding_words(before)} → {binding_words(after)}",))


def armed_refusal(edit: LiveEdit) -> str:
    """The answer to a structural change while the vehicle is armed (Tuning and Mapping)."""
    return (
        f"Refused while the vehicle is armed: {edit.words} can reverse, remove or re-assign "
        "this control in flight. Land and disarm first."
    )
