"""The Mapping tab's model (issue 22 item 6): every control of every attached device, what it
does (per layer), the edits the pilot makes, the conflicts between them, and which control the
pilot just moved. Pure; no Qt, no I/O: the page (app/widgets/mapping_page.py) shows it.

- `controls_of(device_id, info, profile)`: the device's axes, hats (their two axes and their
  directions as buttons), buttons and the profile's detents, in that order.
- `binding_of(profile, control, layer)`: what the control does in the base map (layer 0) or a
  layer, in words, and whether the page may change it: the e-stop is fixed (the same in every
  layer; the profile format refuses remapping it), and so is a layer's own button.
- `with_role` / `with_binding`: a profile with one control changed (`Edit`, kept per device by
  `MappingEdits` until the profile it makes is valid and applied).
- `change_words(before, after)`: the change as `app.core.processing.live_edit` classifies it
  (every mapping change re-assigns a control: structural, refused while armed).
- `find_conflicts`: roles claimed by two controls. On one device the profile cannot hold it
  (the format gives each role once): shown, not applied, not saved. On two devices the mixer
  uses one of them (docs/profile-format.md "Several devices"): shown with the one in use.
- `ActivityWatch`: the devices panel's identify rule, per control: a newly pressed button, else
  the axis that moved furthest (by at least the share of its range the devices panel uses).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace

from app.core.processing.live_edit import (
    STRUCTURAL,
    LiveEdit,
    binding_words,
    classify,
    classify_binding,
)
from app.core.processing.profiles import (
    DEFAULT_DEAD_ZONE_CENTRED,
    DEFAULT_DEAD_ZONE_ONE_SIDED,
    AxisConfig,
    ButtonConfig,
    Profile,
    ProfileError,
    axis_name,
    parse_profile,
    profile_to_dict,
)
from app.core.processing.profiles.codes import HAT_CODES, hat_button, is_diagonal
from app.core.types import ACTIONS, AXIS_ROLES, ONE_SIDED_ROLES, ROLE_UNUSED, DeviceInfo

AXIS = "axis"
HAT = "hat"  # one of a hat's two axes
BUTTON = "button"  # a key, a hat direction or a detent
NO_ROLE = "none"  # shown for ROLE_UNUSED
NO_ACTION = "none"
# What the page offers: every axis role, and "none"; every action, and "none".
ROLE_CHOICES: tuple[str, ...] = (*AXIS_ROLES, NO_ROLE)
ACTION_CHOICES: tuple[str, ...] = (*ACTIONS, NO_ACTION)
CARDINALS = ("UP", "DOWN", "LEFT", "RIGHT")
DIAGONALS = ("UP_LEFT", "UP_RIGHT", "DOWN_LEFT", "DOWN_RIGHT")
ESTOP_FIXED = "the e-stop: the same in every layer, it cannot be remapped"
LAYER_FIXED = "selects a layer: change it in the profile file"


@dataclass(frozen=True, slots=True)
class Control:
    """One control of one device: `code` is its axis code (AXIS, HAT) or button code (a key,
    a hat direction, a detent); `name` as the profile names it."""

    device_id: str
    kind: str
    code: int
    name: str

    @property
    def key(self) -> tuple[str, int, bool]:
        return (self.device_id, self.code, self.kind == BUTTON)

    @property
    def is_button(self) -> bool:
        return self.kind == BUTTON


@dataclass(frozen=True, slots=True)
class Binding:
    text: str  # "roll", "mode LOITER", "gimbal_pitch + (with HAT0_DOWN)", "= base"
    fixed: str = ""  # why the page does not change it ("" = it may)
    role: str = ""  # the role it gives (axes, button axes), "" for none


def controls_of(device_id: str, info: DeviceInfo, profile: Profile) -> list[Control]:
    """Every axis, hat and button of the device, and the profile's detents: axes in code order
    (a hat's two axes among them), the hats' directions (the four cardinal ones, and the
    diagonals the profile binds), the keys in code order, the detents."""
    out: list[Control] = []
    hats = sorted({(code - 0x10) // 2 for code in info.axes if code in HAT_CODES})
    for code in sorted(info.axes):
        kind = HAT if code in HAT_CODES else AXIS
        out.append(Control(device_id, kind, code, axis_name(code)))
    bound = _bound_codes(profile)
    for hat in hats:
        for direction in CARDINALS + DIAGONALS:
            code = hat_button(hat, direction)
            if direction in CARDINALS or code in bound:
                out.append(Control(device_id, BUTTON, code, profile.control_name(code)))
    for code in sorted(info.buttons):
        out.append(Control(device_id, BUTTON, code, profile.control_name(code)))
    for detent in profile.detents:
        out.append(Control(device_id, BUTTON, detent.code, detent.name))
    return out


def _bound_codes(profile: Profile) -> set[int]:
    bound = set(profile.buttons)
    for layer in profile.layers:
        bound |= set(layer.buttons) | {layer.button}
    for axis in profile.button_axes:
        bound |= {axis.up, axis.down}
    if profile.button_order is not None:
        bound |= set(profile.button_order.buttons)
    return bound


def layer_names(profile: Profile) -> list[str]:
    """ "base" and the profile's layers' names: the maps a button has."""
    return ["base", *(layer.name for layer in profile.layers)]


def estop_codes(profile: Profile) -> frozenset[int]:
    return frozenset(c for c, b in profile.buttons.items() if b.action == "estop")


def binding_of(profile: Profile, control: Control, layer: int = 0) -> Binding:
    """What `control` does in `layer` (0 = base; axes have no layers)."""
    if not control.is_button:
        cfg = profile.axes.get(control.code)
        role = cfg.role if cfg is not None else ROLE_UNUSED
        return Binding(NO_ROLE if role == ROLE_UNUSED else role, role=role)
    code = control.code
    if code in estop_codes(profile):
        return Binding("estop", ESTOP_FIXED)
    for layer_cfg in profile.layers:
        if layer_cfg.button == code:
            how = "latched" if layer_cfg.latch else "held"
            return Binding(f"layer {layer_cfg.name} ({how})", LAYER_FIXED)
    for axis in profile.button_axes:
        if code in (axis.up, axis.down):
            other = axis.down if code == axis.up else axis.up
            sign = "+" if code == axis.up else "−"
            return Binding(
                f"{axis.role} {sign} (with {profile.control_name(other)})", role=axis.role
            )
    if layer > 0:
        if layer > len(profile.layers):
            return Binding("")
        binding = profile.layers[layer - 1].buttons.get(code)
        if binding is None:
            return Binding("= base")
        return Binding(binding_words(binding), role=binding.aux or "")
    binding = profile.buttons.get(code)
    if binding is None:
        return Binding(NO_ACTION)
    return Binding(binding_words(binding), role=binding.aux or "")


# --- edits ---


@dataclass(frozen=True, slots=True)
class Edit:
    """One change the pilot chose: an axis's role, or a button's binding in one layer
    (`binding` None = no action)."""

    code: int
    is_button: bool
    role: str = ""
    layer: int = 0
    binding: ButtonConfig | None = None

    @property
    def key(self) -> tuple[int, bool, int]:
        return (self.code, self.is_button, self.layer)


def with_role(profile: Profile, code: int, role: str) -> Profile:
    """`profile` with axis `code` giving `role` ("none" / "unused": nothing). An axis the
    profile did not list gets the format's defaults (dead zone 5 %, one-sided 2 %)."""
    role = ROLE_UNUSED if role == NO_ROLE else role
    cfg = profile.axes.get(code)
    if cfg is None:
        dead_zone = (
            DEFAULT_DEAD_ZONE_ONE_SIDED if role in ONE_SIDED_ROLES else (DEFAULT_DEAD_ZONE_CENTRED)
        )
        cfg = AxisConfig(role=role, dead_zone=dead_zone)
    else:
        cfg = replace(cfg, role=role)
    return profile.with_axis(code, cfg)


def with_binding(profile: Profile, code: int, layer: int, binding: ButtonConfig | None) -> Profile:
    """`profile` with button `code` doing `binding` in `layer` (0 = base). A button that drove a
    role with another (button_axes) stops doing so, and so does its partner."""
    axes = tuple(a for a in profile.button_axes if code not in (a.up, a.down))
    if layer == 0:
        buttons = dict(profile.buttons)
        if binding is None:
            buttons.pop(code, None)
        else:
            buttons[code] = binding
        return replace(profile, buttons=buttons, button_axes=axes)
    layers = list(profile.layers)
    chosen = layers[layer - 1]
    mapping = dict(chosen.buttons)
    if binding is None:
        mapping.pop(code, None)
    else:
        mapping[code] = binding
    layers[layer - 1] = replace(chosen, buttons=mapping)
    return replace(profile, layers=tuple(layers), button_axes=axes)


def apply_edits(profile: Profile, edits: Iterable[Edit]) -> Profile:
    for edit in edits:
        if edit.is_button:
            profile = with_binding(profile, edit.code, edit.layer, edit.binding)
        else:
            profile = with_role(profile, edit.code, edit.role)
    return profile


def validate(profile: Profile, where: str) -> list[str]:
    """The profile parser's problems with `profile` (`FILE: FIELD: problem`, FILE = `where`,
    the file it would be saved to); [] when it would load back."""
    try:
        parse_profile(profile_to_dict(profile), where)
    except ProfileError as exc:
        return list(exc.problems)
    return []


def change_words(before: Profile, after: Profile) -> LiveEdit:
    """Every control the change re-assigns, as live_edit classifies it (roles through
    `classify`, bindings through `classify_binding`)."""
    words: list[str] = []
    for code in sorted(set(before.axes) | set(after.axes)):
        old = before.axes.get(code) or AxisConfig()
        new = after.axes.get(code) or AxisConfig()
        if old.role != new.role:
            edit = classify(old, replace(old, role=new.role))
            words.append(f"{axis_name(code)} {edit.words}")
    maps = [(before.buttons, after.buttons, "")]
    for i, layer in enumerate(after.layers):
        old_layer = before.layers[i].buttons if i < len(before.layers) else {}
        maps.append((old_layer, layer.buttons, f" ({layer.name})"))
    for old_map, new_map, where in maps:
        for code in sorted(set(old_map) | set(new_map)):
            name = after.control_name(code) + where
            edit = classify_binding(name, old_map.get(code), new_map.get(code))
            words.extend(edit.changes)
    old_axes = {(a.role, a.up, a.down) for a in before.button_axes}
    for role, up, down in sorted(old_axes - {(a.role, a.up, a.down) for a in after.button_axes}):
        words.append(
            f"{after.control_name(up)} / {after.control_name(down)} no longer drive {role}"
        )
    return LiveEdit(STRUCTURAL, tuple(words)) if words else LiveEdit("none", ())


class MappingEdits:
    """The edits chosen per device and not yet in the running profile (a later edit of the same
    control in the same layer replaces an earlier one)."""

    def __init__(self) -> None:
        self._edits: dict[str, dict[tuple[int, bool, int], Edit]] = {}

    def add(self, device_id: str, edit: Edit) -> None:
        self._edits.setdefault(device_id, {})[edit.key] = edit

    def of(self, device_id: str) -> list[Edit]:
        return list(self._edits.get(device_id, {}).values())

    def clear(self, device_id: str | None = None) -> None:
        if device_id is None:
            self._edits.clear()
        else:
            self._edits.pop(device_id, None)

    def devices(self) -> list[str]:
        return [d for d, edits in self._edits.items() if edits]

    def candidate(self, device_id: str, running: Profile) -> Profile:
        """The running profile with this device's edits."""
        return apply_edits(running, self.of(device_id))


# --- conflicts ---


@dataclass(frozen=True, slots=True)
class Claim:
    device_id: str
    code: int
    is_button: bool
    name: str  # the control as the profile names it


@dataclass(frozen=True, slots=True)
class Conflict:
    role: str
    claims: tuple[Claim, ...]
    same_device: bool  # the profile cannot hold it: not applied, not saved
    text: str


def claims_of(device_id: str, info: DeviceInfo, profile: Profile) -> list[tuple[str, Claim]]:
    """(role, claim) for every role this device's profile gives: axes it has, button axes, aux
    toggles (any layer)."""
    out: list[tuple[str, Claim]] = []
    for code, cfg in sorted(profile.axes.items()):
        if cfg.role != ROLE_UNUSED and code in info.axes:
            out.append((cfg.role, Claim(device_id, code, False, axis_name(code))))
    for axis in profile.button_axes:
        for code in (axis.up, axis.down):
            out.append((axis.role, Claim(device_id, code, True, profile.control_name(code))))
    maps = [profile.buttons, *(layer.buttons for layer in profile.layers)]
    for mapping in maps:
        for code, binding in sorted(mapping.items()):
            if binding.aux is not None:
                claim = Claim(device_id, code, True, profile.control_name(code))
                out.append((binding.aux, claim))
    return out


def find_conflicts(
    claims: Mapping[str, Sequence[tuple[str, Claim]]],
    names: Mapping[str, str],
    in_use: Mapping[str, tuple[str, int]],
) -> list[Conflict]:
    """Roles claimed by controls of more than one source. `claims`: device id -> claims_of();
    `names`: device id -> its name; `in_use`: the pipeline's role -> (device id, code) now.
    A button axis's two buttons are one source."""
    by_role: dict[str, list[Claim]] = {}
    for device_claims in claims.values():
        for role, claim in device_claims:
            by_role.setdefault(role, []).append(claim)
    order = list(claims)
    out: list[Conflict] = []
    for role in AXIS_ROLES:
        found = by_role.get(role, [])
        sources: dict[tuple[str, int], list[Claim]] = {}
        for claim in found:
            sources.setdefault((claim.device_id, -1 if claim.is_button else claim.code), [])
            sources[(claim.device_id, -1 if claim.is_button else claim.code)].append(claim)
        if len(sources) < 2:
            continue
        devices = [d for d, _code in sources]
        same = len(set(devices)) < len(devices)
        described = " and ".join(
            f"{names.get(d, d)} {' / '.join(c.name for c in group)}"
            for (d, _code), group in sorted(sources.items(), key=lambda kv: order.index(kv[0][0]))
        )
        if same:
            text = (
                f"{role}: {described} — one profile gives a role once: choose another for "
                "one of them (not applied, not saved until then)"
            )
        else:
            user = in_use.get(role)
            if user is not None and user[0] in devices:
                outcome = f"{names.get(user[0], user[0])}'s is used"
            else:
                outcome = "the mixer uses one (device kind first, then the one attached first)"
            text = f"{role}: {described} — {outcome}"
        out.append(Conflict(role, tuple(found), same, text))
    return out


# --- which control the pilot touched ---


class ActivityWatch:
    """The devices panel's identify rule per control: `update` gives the control just pressed
    (a button newly down, first in code order) or else the axis that moved by the most of its
    range since it last counted as moved (at least `share` of its range, or its fuzz); None when
    nothing did. First sight of an axis is where it rests, not a move."""

    def __init__(self, share: float) -> None:
        self.share = share
        self._reference: dict[tuple[str, int], int] = {}
        self._held: dict[str, frozenset[int]] = {}

    def reset(self) -> None:
        self._reference.clear()
        self._held.clear()

    def update(
        self,
        axes: Mapping[str, Mapping[int, object]],
        infos: Mapping[str, DeviceInfo],
        held: Mapping[str, frozenset[int]],
    ) -> tuple[str, int, bool] | None:
        pressed: tuple[str, int, bool] | None = None
        for device_id, down in held.items():
            before = self._held.get(device_id)
            self._held[device_id] = down
            new = sorted(down - before) if before is not None else []
            if new and pressed is None:
                pressed = (device_id, new[0], True)
        best: tuple[float, tuple[str, int, bool]] | None = None
        for device_id, per_axis in axes.items():
            info = infos.get(device_id)
            for code, value in per_axis.items():
                raw = int(getattr(value, "raw", 0))
                ref = self._reference.get((device_id, code))
                if ref is None:
                    self._reference[(device_id, code)] = raw
                    continue
                axis = info.axes.get(code) if info is not None else None
                span = (axis.max - axis.min) if axis is not None else 0
                fuzz = axis.fuzz if axis is not None else 0
                moved = abs(raw - ref)
                if moved >= max(self.share * span, fuzz, 1):
                    self._reference[(device_id, code)] = raw
                    share = moved / span if span > 0 else 1.0
                    if best is None or share > best[0]:
                        best = (share, (device_id, code, False))
        if pressed is not None:
            return pressed
        return best[1] if best is not None else None


def hat_directions_down(
    info: DeviceInfo, raw: Mapping[int, int], eight_way: frozenset[int] = frozenset()
) -> frozenset[int]:
    """The hat direction codes down now from the hat axes' raw values (the pipeline's rule:
    a quarter of the range from either end; a hat with a diagonal bound is 8-way)."""
    down: set[int] = set()
    for hat in range(4):
        xy = []
        for axis_code in (0x10 + 2 * hat, 0x11 + 2 * hat):
            axis = info.axes.get(axis_code)
            value = raw.get(axis_code)
            if axis is None or value is None:
                xy.append(0)
                continue
            quarter = (axis.max - axis.min) / 4.0
            xy.append(
                -1 if value <= axis.min + quarter else 1 if value >= axis.max - quarter else 0
            )
        x, y = xy
        vertical = "UP" if y < 0 else "DOWN" if y > 0 else ""
        horizontal = "LEFT" if x < 0 else "RIGHT" if x > 0 else ""
        if hat in eight_way and vertical and horizontal:
            down.add(hat_button(hat, f"{vertical}_{horizontal}"))
            continue
        if vertical:
            down.add(hat_button(hat, vertical))
        if horizontal:
            down.add(hat_button(hat, horizontal))
    return frozenset(down)


def eight_way_hats(profile: Profile) -> frozenset[int]:
    return frozenset((c - 0x1000) // 8 for c in _bound_codes(profile) if is_diagonal(c))
