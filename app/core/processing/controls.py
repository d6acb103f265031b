"""A device's buttons beyond "press = action" (issue 22): hat directions as buttons, detents (an
axis past a threshold), layers, triggers on press / release / hold / repeat, two buttons driving
a role, aux toggles, and the device's part of the 32-bit MANUAL_CONTROL button mask.

One `DeviceControls` per attached device, owned by the pipeline and run on the input thread.
Everything is decided from the events and the timestamps the pipeline hands in: no clock read,
no I/O, no locks. Hold and repeat timers need `tick(now)` calls; `next_deadline_ns` says when.

Rules (docs/profile-format.md, "Buttons, hats and layers"):
- A press takes its binding from the active layer, else the base map; the binding is kept until
  the release (switching layers while a button is held changes nothing for that button).
- An e-stop bound in the base map is the e-stop in every layer (the profile cannot remap it).
- A hat with any diagonal bound (HATn_UP_LEFT ...) is 8-way: exactly one of its eight directions
  is down at a time. Otherwise it is 4-way: a diagonal holds its two neighbours down.
- A detent has a hysteresis of DETENT_HYSTERESIS, so a hand resting at the threshold does not
  chatter.
"""

from __future__ import annotations

from dataclasses import dataclass

from app.core.processing.mixer import button_bits
from app.core.processing.profiles import MASK_BITS, ButtonConfig, Profile
from app.core.processing.profiles.codes import (
    HAT_BUTTON_BASE,
    HAT_CODES,
    hat_button,
    is_diagonal,
    is_hat_button,
)
from app.core.types import ONE_SIDED_ROLES, AxisInfo

DETENT_HYSTERESIS = 0.02
SOURCE_BASE = 0x3000  # pseudo axis codes for roles given by buttons (button axes, aux toggles)


class ButtonSource:
    """A role given by buttons: stands in for an AxisChain in the mixer's binding (it has the
    `role`, `raw`, `normalised`, `final` and `dead_zone` the pipeline reads)."""

    __slots__ = ("dead_zone", "final", "low", "normalised", "raw", "role", "step", "values")

    def __init__(
        self, role: str, step: float | None = None, values: tuple[float, ...] = ()
    ) -> None:
        self.role = role
        self.step = step
        self.values = values
        self.low = 0.0 if role in ONE_SIDED_ROLES else -1.0
        self.dead_zone = 0.0
        self.raw = 0
        start = values[0] if values else (self.low if role in ONE_SIDED_ROLES else 0.0)
        self.set(start)

    def set(self, value: float) -> None:
        value = self.low if value < self.low else 1.0 if value > 1.0 else value
        self.final = self.normalised = value
        self.raw = round(value * 1000)


@dataclass(slots=True)
class _Held:
    """A button held down with the binding it took at its press."""

    binding: ButtonConfig | None
    t_down: int
    next_fire: int  # monotonic ns of the next hold / repeat firing; 0 = none


class DeviceControls:
    """The button side of one device (see the module docstring)."""

    def __init__(self, profile: Profile, info_buttons: tuple[int, ...], axes: dict[int, AxisInfo]):
        self.profile = profile
        self.base = dict(profile.buttons)
        self.estop_codes = frozenset(c for c, b in self.base.items() if b.action == "estop")
        self.layer_of = {layer.button: i for i, layer in enumerate(profile.layers)}
        self.active_layers: list[int] = []  # activation order; the last is the one in use
        self.down: set[int] = set()
        self.held: dict[int, _Held] = {}
        # Hats: which are 8-way, and each hat axis's thresholds on the raw value.
        bound = set(self.base)
        for layer in profile.layers:
            bound |= set(layer.buttons)
        for axis in profile.button_axes:
            bound |= {axis.up, axis.down}
        order = profile.button_order
        if order is not None:
            bound |= set(order.buttons)
        self.eight_way = {(c - HAT_BUTTON_BASE) // 8 for c in bound if is_diagonal(c)}
        self.hat_state: dict[int, list[int]] = {}  # hat -> [x, y] in -1 / 0 / 1
        self.hat_limits: dict[int, tuple[float, float]] = {}
        for code in HAT_CODES:
            axis = axes.get(code)
            if axis is not None:
                quarter = (axis.max - axis.min) / 4.0
                self.hat_limits[code] = (axis.min + quarter, axis.max - quarter)
        self.detents: dict[int, list[tuple[int, float | None, float | None]]] = {}
        # Detents found already past their threshold at attach: they stay up (no action, no
        # mask bit) until the axis has come back out of them (`seed_detents`).
        self.detents_blocked: set[int] = set()
        for detent in profile.detents:
            self.detents.setdefault(detent.axis, []).append(
                (detent.code, detent.above, detent.below)
            )
        # Roles driven by buttons.
        self.sources: dict[int, ButtonSource] = {}
        self.axis_buttons: dict[int, tuple[ButtonSource, float]] = {}
        for i, axis in enumerate(profile.button_axes):
            source = ButtonSource(axis.role, step=axis.step)
            self.sources[SOURCE_BASE + i] = source
            self.axis_buttons[axis.up] = (source, 1.0)
            self.axis_buttons[axis.down] = (source, -1.0)
        self.toggles: dict[str, ButtonSource] = {}
        toggle_configs = [b for b in self.base.values() if b.action == "aux_toggle"]
        for layer in profile.layers:
            toggle_configs += [b for b in layer.buttons.values() if b.action == "aux_toggle"]
        for cfg in toggle_configs:
            if cfg.aux is not None and cfg.aux not in self.toggles:
                source = ButtonSource(cfg.aux, values=cfg.values)
                self.toggles[cfg.aux] = source
                self.sources[SOURCE_BASE + 0x100 + len(self.toggles)] = source
        # The mask: an explicit order, else ascending real key codes from bit 0.
        if order is not None:
            self.bits = {code: 1 << (order.first_bit + i) for i, code in enumerate(order.buttons)}
            self.explicit_order = True
        else:
            self.bits = button_bits(info_buttons, MASK_BITS)
            self.explicit_order = False
        self.mask = 0

    # --- state the pipeline reads ---

    @property
    def layer(self) -> int:
        """0 = base map, 1 / 2 = the profile's first / second layer."""
        return self.active_layers[-1] + 1 if self.active_layers else 0

    @property
    def layer_name(self) -> str:
        return self.profile.layers[self.layer - 1].name if self.active_layers else ""

    @property
    def next_deadline_ns(self) -> int:
        """When `tick` has a hold or repeat to fire (0 = no timer running)."""
        deadlines = [h.next_fire for h in self.held.values() if h.next_fire]
        return min(deadlines) if deadlines else 0

    # --- inputs ---

    def key(self, code: int, down: bool, t_ns: int, actions: list[str]) -> None:
        """A real key, a hat direction or a detent went down / up."""
        if down:
            if code in self.down:
                return
            self.down.add(code)
            bit = self.bits.get(code)
            if bit is not None:
                self.mask |= bit
            self._press(code, t_ns, actions)
        else:
            if code not in self.down:
                return
            self.down.discard(code)
            bit = self.bits.get(code)
            if bit is not None:
                self.mask &= ~bit
            self._release(code, actions)

    def hat_axis(self, code: int, raw: int, t_ns: int, actions: list[str]) -> None:
        """ABS_HATnX / ABS_HATnY moved: update that hat's direction buttons."""
        limits = self.hat_limits.get(code)
        if limits is None:
            return
        hat, is_y = divmod(code - 0x10, 2)
        state = self.hat_state.setdefault(hat, [0, 0])
        state[is_y] = -1 if raw <= limits[0] else 1 if raw >= limits[1] else 0
        x, y = state
        wanted: set[int] = set()
        vertical = "UP" if y < 0 else "DOWN" if y > 0 else ""
        horizontal = "LEFT" if x < 0 else "RIGHT" if x > 0 else ""
        if hat in self.eight_way:
            if vertical and horizontal:
                wanted.add(hat_button(hat, f"{vertical}_{horizontal}"))
            elif vertical or horizontal:
                wanted.add(hat_button(hat, vertical or horizontal))
        else:
            if vertical:
                wanted.add(hat_button(hat, vertical))
            if horizontal:
                wanted.add(hat_button(hat, horizontal))
        for c in [c for c in self.down if is_hat_button(c) and (c - HAT_BUTTON_BASE) // 8 == hat]:
            if c not in wanted:
                self.key(c, False, t_ns, actions)
        for c in sorted(wanted):
            self.key(c, True, t_ns, actions)

    def seed_detents(self, values: dict[int, float]) -> None:
        """The axes' processed values at attach (and at a replug, which attaches anew): a
        detent already past its threshold there is not a press. It stays up — no action, no
        mask bit — until the axis comes back out of it (past the hysteresis); the next move
        into it fires as usual. A replugged throttle resting in its detent fires nothing."""
        self.detents_blocked.clear()
        for code, value in values.items():
            for detent_code, above, below in self.detents.get(code, ()):
                on = value > above if above is not None else value < below  # type: ignore[operator]
                if on:
                    self.detents_blocked.add(detent_code)

    def axis_value(self, code: int, value: float, t_ns: int, actions: list[str]) -> None:
        """An axis's processed value changed: its detents go down / up."""
        for detent_code, above, below in self.detents.get(code, ()):
            if detent_code in self.detents_blocked:
                # Past the threshold since attach: released only once out of the detent.
                if above is not None:
                    inside = value > above - DETENT_HYSTERESIS
                else:
                    inside = value < below + DETENT_HYSTERESIS  # type: ignore[operator]
                if not inside:
                    self.detents_blocked.discard(detent_code)
                continue
            held = detent_code in self.down
            if above is not None:
                on = value > above - DETENT_HYSTERESIS if held else value > above
            else:
                on = value < below + DETENT_HYSTERESIS if held else value < below  # type: ignore[operator]
            if on != held:
                self.key(detent_code, on, t_ns, actions)

    def tick(self, now_ns: int, actions: list[str]) -> None:
        """Fire the holds and repeats that are due."""
        for held in self.held.values():
            binding = held.binding
            if binding is None or not held.next_fire or now_ns < held.next_fire:
                continue
            self._fire(binding, actions)
            if binding.on == "repeat":
                period = round(binding.repeat_s * 1e9)
                while held.next_fire <= now_ns:
                    held.next_fire += period
            else:
                held.next_fire = 0

    # --- bindings ---

    def _binding(self, code: int) -> ButtonConfig | None:
        if code in self.estop_codes or not self.active_layers:
            return self.base.get(code)
        layer = self.profile.layers[self.active_layers[-1]]
        return layer.buttons.get(code) or self.base.get(code)

    def _press(self, code: int, t_ns: int, actions: list[str]) -> None:
        layer = self.layer_of.get(code)
        if layer is not None:
            if layer in self.active_layers:
                if self.profile.layers[layer].latch:
                    self.active_layers.remove(layer)
            else:
                self.active_layers.append(layer)
            return
        axis = self.axis_buttons.get(code)
        if axis is not None:
            self._drive(axis[0], axis[1], True)
            return
        binding = self._binding(code)
        next_fire = 0
        if binding is not None:
            if binding.on in ("press", "repeat"):
                self._fire(binding, actions)
            if binding.on in ("hold", "repeat"):
                next_fire = t_ns + round(binding.hold_s * 1e9)
        self.held[code] = _Held(binding, t_ns, next_fire)

    def _release(self, code: int, actions: list[str]) -> None:
        layer = self.layer_of.get(code)
        if layer is not None:
            if not self.profile.layers[layer].latch and layer in self.active_layers:
                self.active_layers.remove(layer)
            return
        axis = self.axis_buttons.get(code)
        if axis is not None:
            self._drive(axis[0], axis[1], False)
            return
        held = self.held.pop(code, None)
        if held is not None and held.binding is not None and held.binding.on == "release":
            self._fire(held.binding, actions)

    def _drive(self, source: ButtonSource, direction: float, pressed: bool) -> None:
        if source.step is not None:
            # Step mode: each press moves the value, a release leaves it where it is.
            if pressed:
                source.set(source.final + direction * source.step)
            return
        up = down = False
        for c, (s, d) in self.axis_buttons.items():
            if s is source and c in self.down:
                up, down = up or d > 0, down or d < 0
        rest = source.low if source.role in ONE_SIDED_ROLES else 0.0
        source.set(1.0 if up and not down else source.low if down and not up else rest)

    def _fire(self, binding: ButtonConfig, actions: list[str]) -> None:
        if binding.action == "aux_toggle":
            source = self.toggles.get(binding.aux or "")
            if source is not None and source.values:
                values = source.values
                try:
                    index = values.index(source.final)
                except ValueError:
                    index = -1
                source.set(values[(index + 1) % len(values)])
            return
        actions.append(binding.action_name)
