"""The processing pipeline: InputBatch in, one ControlFrame out, on the input thread.

Per axis, in this order: range check (absinfo) → spike rejection → calibrated normalisation →
inversion → dead zones (centre + end, rescaled) → filter (EMA / 1€) → response curve → NaN
guard. Inversion sits right after normalisation rather than last: for centred axes that is the
same thing (dead zones, the filters and expo are all odd-symmetric), and for one-sided axes it
is the only correct place — inverting last would put a throttle's rest dead zone and its curve
at the full-power end. It also makes `normalised` read in the pilot's sense (safety's neutral
check relies on that).

The per-axis chain is built once at attach time (objects with precomputed limits), so a sample
costs a handful of float operations. `static_response` and `calibrated_input` are the same chain
as pure functions (no filter, no spike rejection) for the tuning plot: they share the calibration
limits and the curve builder with `AxisChain`, and a test holds them equal to a real Pipeline.

Nothing here waits: no I/O, no locks, no Qt. GUI-thread calls (`axis_snapshot`, `counters`,
`update_axis_config`) only read values or swap whole references, which is safe under the GIL.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from app.core.processing import shaping
from app.core.processing.controls import ButtonSource, DeviceControls
from app.core.processing.filters import EmaFilter, OneEuroFilter, SpikeRejector
from app.core.processing.mixer import MixerDevice, RoleMap, device_kind, resolve_roles
from app.core.processing.profiles import AxisConfig, CurveConfig, Profile, check_against_device
from app.core.processing.shaping import MonotoneCurve, mirrored_points
from app.core.types import (
    EV_ABS,
    EV_KEY,
    EXTRA_ROLES,
    ONE_SIDED_ROLES,
    ROLE_UNUSED,
    AxisInfo,
    ControlFrame,
    DeviceInfo,
    InputBatch,
)

# A filtered axis with no new sample for this long is held still: the idle tick feeds its
# filter the held value so the output converges on where the stick is.
RELAX_AFTER_NS = 8_000_000
# Within this of the held input, a settling filter's output snaps to it exactly.
SETTLE_EPS = 1e-4


@dataclass(frozen=True, slots=True)
class AxisCounters:
    spikes_dropped: int = 0
    out_of_range: int = 0  # raw values outside the absinfo range, clamped
    nan_dropped: int = 0

    def __add__(self, other: AxisCounters) -> AxisCounters:
        return AxisCounters(
            self.spikes_dropped + other.spikes_dropped,
            self.out_of_range + other.out_of_range,
            self.nan_dropped + other.nan_dropped,
        )


@dataclass(frozen=True, slots=True)
class PipelineCounters:
    total: AxisCounters
    by_axis: dict[str, dict[int, AxisCounters]]  # device id → axis code → counters


@dataclass(frozen=True, slots=True)
class AxisSnapshot:
    role: str
    raw: int
    normalised: float
    final: float


def _calibration_limits(axis: AxisInfo, config: AxisConfig) -> tuple[float, float, float]:
    """(lo, centre, hi) the chain normalises with: the calibration clipped to the device's range
    (a zero-width or inverted result falls back to the full range)."""
    raw_lo = axis.min
    raw_hi = max(axis.max, axis.min + 1)  # a zero-width axis would divide by zero
    cal = config.calibration
    if cal is None:
        return raw_lo, (raw_lo + raw_hi) / 2.0, raw_hi
    # A calibration wider than the device's range is clipped to it (reported at attach).
    lo = max(cal.min, raw_lo)
    hi = min(cal.max, raw_hi)
    if hi <= lo:
        lo, hi = raw_lo, raw_hi
    return lo, min(max(cal.centre_or_mid(), lo), hi), hi


def _curve_for(curve: CurveConfig, one_sided: bool) -> Callable[[float], float] | None:
    """The response curve as a callable (None = identity), built once per config."""
    if curve.type == "expo" and curve.expo > 0.0:
        e = curve.expo
        return lambda x: e * x * x * x + (1.0 - e) * x
    if curve.type == "points":
        centred_half = not one_sided and curve.points[0] == (0.0, 0.0)
        return MonotoneCurve(mirrored_points(curve.points) if centred_half else curve.points)
    return None


def calibrated_input(axis: AxisInfo, config: AxisConfig, raw: float) -> float:
    """A raw reading as the chain normalises it, before inversion: [-1, 1] centred (separate
    halves around the calibrated centre), [0, 1] one-sided; clamps to the device's range."""
    lo, centre, hi = _calibration_limits(axis, config)
    if config.role in ONE_SIDED_ROLES:
        return shaping.normalise_one_sided(raw, lo, hi)
    return shaping.normalise_centred(raw, lo, centre, hi)


def static_response(config: AxisConfig, normalised: float) -> float:
    """Where the pipeline puts an axis held at `normalised` (the calibrated reading before
    inversion, as `calibrated_input` gives it): invert → dead zones → curve → clamp, in
    AxisChain's order; the filter is left out (a held input passes it unchanged) and so is
    spike rejection. Returns [-1, 1] for centred roles, [0, 1] for one-sided ones."""
    one_sided = config.role in ONE_SIDED_ROLES
    low = 0.0 if one_sided else -1.0
    x = low if normalised < low else 1.0 if normalised > 1.0 else float(normalised)
    if config.invert:
        x = shaping.invert(x, one_sided)
    x = shaping.apply_dead_zones(x, config.dead_zone, config.end_dead_zone)
    curve = _curve_for(config.curve, one_sided)
    if curve is not None:
        x = curve(x)
    return low if x < low else 1.0 if x > 1.0 else x


class AxisChain:
    """One axis's processing chain with its state; built from AxisInfo + AxisConfig."""

    __slots__ = (
        "_curve",
        "_filter",
        "centre",
        "code",
        "config",
        "dead_zone",
        "end_dead_zone",
        "final",
        "hi",
        "invert",
        "lo",
        "nan_dropped",
        "normalised",
        "one_sided",
        "out_of_range",
        "raw",
        "raw_hi",
        "raw_lo",
        "role",
        "spike",
        "t_last",
    )

    def __init__(self, axis: AxisInfo, config: AxisConfig) -> None:
        self.code = axis.code
        self.config = config
        self.role = config.role
        self.one_sided = config.role in ONE_SIDED_ROLES
        self.raw_lo = axis.min
        self.raw_hi = max(axis.max, axis.min + 1)  # a zero-width axis would divide by zero
        self.lo, self.centre, self.hi = _calibration_limits(axis, config)
        self.invert = config.invert
        self.dead_zone = config.dead_zone
        self.end_dead_zone = config.end_dead_zone
        self.spike = (
            SpikeRejector(config.spike_threshold * (self.raw_hi - self.raw_lo))
            if config.spike_threshold
            else None
        )
        f = config.filter
        self._filter: EmaFilter | OneEuroFilter | None
        if f.type == "ema":
            self._filter = EmaFilter(alpha=f.alpha, cutoff_hz=f.cutoff_hz)
        elif f.type == "one_euro":
            self._filter = OneEuroFilter(f.min_cutoff, f.beta, f.d_cutoff)
        else:
            self._filter = None
        self._curve = _curve_for(config.curve, self.one_sided)
        self.raw = axis.value
        self.normalised = 0.0
        self.final = 0.0
        self.out_of_range = 0
        self.nan_dropped = 0
        self.t_last = 0

    @property
    def filtered(self) -> bool:
        return self._filter is not None

    def update(self, raw: int, t_ns: int) -> float:
        """Run one raw sample through the chain; returns (and stores) the final value."""
        self.raw = raw
        v: float = raw
        if v < self.raw_lo:
            self.out_of_range += 1
            v = self.raw_lo
        elif v > self.raw_hi:
            self.out_of_range += 1
            v = self.raw_hi
        if self.spike is not None:
            v = self.spike.update(v, t_ns)
        return self._shape(v, t_ns)

    def settle(self, t_ns: int) -> bool:
        """Accept a jump the spike rejector has held past its confirm window; True if it did."""
        if self.spike is None:
            return False
        value = self.spike.settle(t_ns)
        if value is None:
            return False
        self._shape(value, t_ns)
        return True

    def resync(self, raw: int, t_ns: int) -> float:
        """Take a value from a SYN_DROPPED resync as true (no spike check: events were lost)."""
        self.raw = raw
        v: float = min(max(raw, self.raw_lo), self.raw_hi)
        if v != raw:
            self.out_of_range += 1
        if self.spike is not None:
            self.spike.accept(v)
        return self._shape(v, t_ns)

    @property
    def holding(self) -> bool:
        return self.spike is not None and self.spike.holding

    def relax(self, t_ns: int) -> tuple[bool, bool]:
        """A held control: evdev sends nothing while it is still, so feed the filter the last
        value again and let it converge in its own time (time-aware filters see the real dt).
        Returns (output changed, settled); once within SETTLE_EPS it snaps to the target."""
        f = self._filter
        if f is None:
            return False, True
        target = self.normalised
        x = f.update(target, t_ns)
        settled = abs(x - target) < SETTLE_EPS
        if settled:
            x = target
        if self._curve is not None:
            x = self._curve(x)
        if x != x:
            return False, True
        low = 0.0 if self.one_sided else -1.0
        x = low if x < low else 1.0 if x > 1.0 else x
        changed = x != self.final
        self.final = x
        self.t_last = t_ns
        return changed, settled

    def _shape(self, v: float, t_ns: int) -> float:
        lo = self.lo
        hi = self.hi
        if self.one_sided:
            x = 0.0 if v <= lo else 1.0 if v >= hi else (v - lo) / (hi - lo)
            if self.invert:
                x = 1.0 - x
        else:
            c = self.centre
            if v == c:
                x = 0.0
            elif v < c:
                x = -1.0 if v <= lo else (v - c) / (c - lo)
            else:
                x = 1.0 if v >= hi else (v - c) / (hi - c)
            if self.invert:
                x = -x
        # Dead zones: shaping.apply_dead_zones inlined (a call per sample costs ~10% here); the
        # static-response test holds this copy equal to the shaping one.
        m = -x if x < 0.0 else x
        dz = self.dead_zone
        edz = self.end_dead_zone
        if m <= dz:
            x = 0.0
        elif m >= 1.0 - edz:
            x = -1.0 if x < 0.0 else 1.0
        else:
            s = (m - dz) / (1.0 - dz - edz)
            x = -s if x < 0.0 else s
        self.normalised = x
        self.t_last = t_ns
        if self._filter is not None:
            x = self._filter.update(x, t_ns)
        if self._curve is not None:
            x = self._curve(x)
        if x != x:  # NaN from a stage: drop it, keep the last good output
            self.nan_dropped += 1
            if self._filter is not None:
                self._filter.reset()
            return self.final
        low = 0.0 if self.one_sided else -1.0
        x = low if x < low else 1.0 if x > 1.0 else x
        self.final = x
        return x

    def counters(self) -> AxisCounters:
        spikes = self.spike.spikes_dropped if self.spike is not None else 0
        return AxisCounters(spikes, self.out_of_range, self.nan_dropped)

    def rebuilt(self, axis: AxisInfo, config: AxisConfig) -> AxisChain:
        """A chain with a new config that keeps this one's current raw value and counters."""
        chain = AxisChain(axis, config)
        chain.out_of_range = self.out_of_range
        chain.nan_dropped = self.nan_dropped
        if chain.spike is not None and self.spike is not None:
            chain.spike.spikes_dropped = self.spike.spikes_dropped
        chain.prime(self.raw)
        return chain

    def prime(self, raw: int) -> None:
        """Set the axis's current value without starting the filter's clock (attach, retune):
        the filter's first real sample then passes through unchanged."""
        self.resync(raw, 0)
        if self._filter is not None:
            self._filter.reset()


class _Device:
    __slots__ = (
        "chains",
        "controls",
        "device_id",
        "info",
        "keys_down",
        "order",
        "profile",
        "watched",
    )

    def __init__(self, device_id: str, info: DeviceInfo, profile: Profile, order: int) -> None:
        self.device_id = device_id
        self.info = info
        self.profile = profile
        self.order = order
        self.chains: dict[int, AxisChain] = {}
        for code, axis in info.axes.items():
            cfg = profile.axes.get(code) or AxisConfig()
            self.chains[code] = AxisChain(axis, cfg)
        self.controls = DeviceControls(profile, info.buttons, info.axes)
        # Axes whose moves drive buttons (hat directions, detents): checked per event.
        self.watched = frozenset(self.controls.hat_limits) | frozenset(self.controls.detents)
        self.keys_down: set[int] = set()

    @property
    def buttons_mask(self) -> int:
        return self.controls.mask

    def source(self, code: int) -> AxisChain | ButtonSource:
        return self.chains.get(code) or self.controls.sources[code]

    def mixer_view(self) -> MixerDevice:
        roles: dict[str, int] = {}
        for code, chain in self.chains.items():
            if chain.role != ROLE_UNUSED and chain.role not in roles:
                roles[chain.role] = code
        for code, source in self.controls.sources.items():
            roles.setdefault(source.role, code)
        return MixerDevice(
            device_id=self.device_id,
            kind=device_kind(self.info, roles, self.profile.kind),
            roles=roles,
            yaw_source=self.profile.yaw_source,
            order=self.order,
        )

    def key(self, code: int, down: bool, t_ns: int, actions: list[str]) -> None:
        if down:
            self.keys_down.add(code)
        else:
            self.keys_down.discard(code)
        self.controls.key(code, down, t_ns, actions)

    def axis_moved(self, chain: AxisChain, t_ns: int, actions: list[str]) -> None:
        """Hat directions and detents follow their axis."""
        code = chain.code
        controls = self.controls
        if code in controls.hat_limits:
            controls.hat_axis(code, chain.raw, t_ns, actions)
        if code in controls.detents:
            controls.axis_value(code, chain.final, t_ns, actions)


class Pipeline:
    """Turns input batches from any number of attached devices into ControlFrames."""

    def __init__(
        self,
        clock: Callable[[], int] = time.monotonic_ns,
        preferred_owners: Mapping[str, str] | None = None,
    ) -> None:
        self._clock = clock
        self._preferred = dict(preferred_owners or {})
        self._devices: dict[str, _Device] = {}
        self._order = 0
        self._seq = 0
        self._retired = AxisCounters()
        self._role_map = RoleMap()
        self._bound: tuple[tuple[str, AxisChain | ButtonSource], ...] = ()
        self._mask_devices: tuple[_Device, ...] = ()
        self._extra_bound: tuple[str, ...] = ()
        self._brakes: tuple[AxisChain, AxisChain] | None = None
        self._buttons_device: _Device | None = None
        self._holding: set[AxisChain] = set()
        self._settling: set[AxisChain] = set()  # filtered axes not yet at their held input
        self.last_frame: ControlFrame | None = None

    # --- devices ---

    def attach(self, device_id: str, info: DeviceInfo, profile: Profile) -> list[str]:
        """Start processing a device with `profile`; returns problems fitting the profile to it
        (axes it lacks, calibration outside its range) — it is attached anyway, using what fits.
        Attaching an id again replaces the previous device."""
        if device_id in self._devices:
            self.detach(device_id)
        self._order += 1
        device = _Device(device_id, info, profile, self._order)
        for code, chain in device.chains.items():
            chain.prime(info.axes[code].value)
        if device.controls.detents:
            device.controls.seed_detents(
                {c: ch.final for c, ch in device.chains.items() if c in device.controls.detents}
            )
        self._devices[device_id] = device
        self._rebind()
        return check_against_device(profile, info)

    def detach(self, device_id: str) -> None:
        device = self._devices.pop(device_id, None)
        if device is None:
            return
        for chain in device.chains.values():
            self._retired = self._retired + chain.counters()
            self._holding.discard(chain)
            self._settling.discard(chain)
        self._rebind()

    def devices(self) -> list[str]:
        return list(self._devices)

    def profile(self, device_id: str) -> Profile | None:
        """The profile a device runs with now (including live tuning); None if not attached."""
        device = self._devices.get(device_id)
        return device.profile if device is not None else None

    def buttons_down(self) -> dict[str, frozenset[int]]:
        """device id → key codes held now (the GUI flashes a device's row when this changes)."""
        return {d: frozenset(dev.keys_down) for d, dev in list(self._devices.items())}

    def set_preferred_owner(self, role: str, device_id: str | None) -> None:
        """Make `device_id` own `role` when it can give it (None: back to the default rules)."""
        if device_id is None:
            self._preferred.pop(role, None)
        else:
            self._preferred[role] = device_id
        self._rebind()

    def update_axis_config(self, device_id: str, code: int, config: AxisConfig) -> None:
        """Apply a tuning change at once (the next sample uses it). Filter state restarts; the
        axis keeps its current raw value, counters and output position."""
        device = self._devices[device_id]
        axis = device.info.axes.get(code)
        if axis is None:
            raise KeyError(f"{device.info.identity.name} has no axis code {code}")
        old = device.chains[code]
        device.chains = {**device.chains, code: old.rebuilt(axis, config)}
        self._holding.discard(old)
        self._settling.discard(old)
        device.profile = device.profile.with_axis(code, config)
        self._rebind()

    def update_profile(self, device_id: str, profile: Profile) -> None:
        """Apply a mapping change at once (the Mapping tab: roles, button actions, layers): the
        axes whose settings changed are rebuilt as `update_axis_config` does, the buttons' side
        is built anew from `profile` (keys held now stay held, their bits set; a binding taken
        at a press is not carried over, so a held button fires nothing on its release). The
        device keeps its place in the mixer's order."""
        device = self._devices[device_id]
        chains = dict(device.chains)
        for code, axis in device.info.axes.items():
            config = profile.axes.get(code) or AxisConfig()
            old = chains[code]
            if config != (device.profile.axes.get(code) or AxisConfig()):
                chains[code] = old.rebuilt(axis, config)
                self._holding.discard(old)
                self._settling.discard(old)
        old_controls = device.controls
        controls = DeviceControls(profile, device.info.buttons, device.info.axes)
        controls.down = set(old_controls.down)
        # Copied in one C call first: the input thread may add a hat meanwhile.
        hats = dict(old_controls.hat_state)
        controls.hat_state = {hat: list(xy) for hat, xy in hats.items()}
        for code in controls.down:
            controls.mask |= controls.bits.get(code, 0)
        device.chains = chains
        device.controls = controls
        device.watched = frozenset(controls.hat_limits) | frozenset(controls.detents)
        device.profile = profile
        self._rebind()

    def _rebind(self) -> None:
        views = [d.mixer_view() for d in self._devices.values()]
        role_map = resolve_roles(views, self._preferred)
        bound = []
        for role, (device_id, code) in role_map.sources.items():
            bound.append((role, self._devices[device_id].source(code)))
        brakes = None
        if role_map.yaw_from_toe_brakes is not None:
            chains = self._devices[role_map.yaw_from_toe_brakes].chains
            left = role_map.sources["toe_brake_left"][1]
            right = role_map.sources["toe_brake_right"][1]
            brakes = (chains[left], chains[right])
        self._role_map = role_map
        self._bound = tuple(bound)
        self._brakes = brakes
        owner = self._devices.get(role_map.buttons_device) if role_map.buttons_device else None
        self._buttons_device = owner
        # The mask: the roll owner's buttons in code order, plus every device whose profile
        # states its own button_order (its bits wherever it put them).
        self._extra_bound = tuple(r for r in EXTRA_ROLES if r in role_map.sources)
        self._mask_devices = tuple(
            d
            for d in self._devices.values()
            if d.controls.explicit_order or (d is owner and not d.controls.explicit_order)
        )

    # --- the control path ---

    def process(self, batch: InputBatch) -> ControlFrame | None:
        """One frame for one batch, stamped with the batch's newest read time; None when the
        batch's device is not attached."""
        device = self._devices.get(batch.device_id)
        if device is None:
            return None
        t = batch.t_read_ns
        if self._holding:
            self._settle(t)
        chains = device.chains
        actions: list[str] = []
        if batch.resync is not None or batch.resync_keys is not None:
            for code, value in (batch.resync or {}).items():
                chain = chains.get(code)
                if chain is not None:
                    chain.resync(value, t)
                    if code in device.watched:
                        device.axis_moved(chain, t, actions)
            for code, value in (batch.resync_keys or {}).items():
                device.key(code, value != 0, t, actions)
        else:
            for event in batch.events:
                if event.type == EV_ABS:
                    chain = chains.get(event.code)
                    if chain is not None:
                        chain.update(event.value, event.t_read_ns)
                        if event.code in device.watched:
                            device.axis_moved(chain, t, actions)
                        if chain.spike is not None and chain.spike.holding:
                            self._holding.add(chain)
                        if chain.filtered:
                            self._settling.add(chain)
                elif event.type == EV_KEY and event.value != 2:  # 2 = autorepeat
                    device.key(event.code, event.value == 1, t, actions)
        return self._frame(t, tuple(actions))

    @property
    def settling(self) -> bool:
        """A spike-held jump or a filter still moving towards a held input: `tick()` has work
        every few ms. False once everything rests (then ticks can stop)."""
        return bool(self._holding or self._settling) or any(
            d.controls.next_deadline_ns for d in self._devices.values()
        )

    def tick(self, now_ns: int) -> ControlFrame | None:
        """Timers for a still control (evdev sends nothing then): accept spike-held jumps whose
        confirm window has passed, and let filters that have not reached a held input converge
        on it (so the output ends where the stick is). A frame (`from_input=False`) when that
        changed something, else None. Call every few ms from the input thread."""
        changed = False
        if self._holding:
            changed = self._settle(now_ns)
        if self._settling:
            changed = self._relax(now_ns) or changed
        actions: list[str] = []
        mask = self._mask()
        for device in list(self._devices.values()):
            controls = device.controls
            if changed and controls.detents:
                for code in controls.detents:
                    chain = device.chains.get(code)
                    if chain is not None:
                        controls.axis_value(code, chain.final, now_ns, actions)
            deadline = controls.next_deadline_ns
            if deadline and deadline <= now_ns:
                before = [s.final for s in controls.sources.values()]
                controls.tick(now_ns, actions)
                changed = changed or before != [s.final for s in controls.sources.values()]
        if not (changed or actions or mask != self._mask()):
            return None
        return self._frame(now_ns, tuple(actions), from_input=False)

    def _mask(self) -> int:
        devices = self._mask_devices
        if len(devices) == 1:
            return devices[0].controls.mask & 0xFFFFFFFF
        mask = 0
        for device in devices:
            mask |= device.controls.mask
        return mask & 0xFFFFFFFF

    def _relax(self, now_ns: int) -> bool:
        changed = False
        for chain in list(self._settling):
            if chain.holding:
                continue  # the spike rejector decides first
            if now_ns - chain.t_last < RELAX_AFTER_NS:
                continue  # still receiving samples: the samples drive the filter
            moved, settled = chain.relax(now_ns)
            if settled:
                self._settling.discard(chain)
            changed = changed or moved
        return changed

    def _settle(self, t_ns: int) -> bool:
        changed = False
        for chain in list(self._holding):
            if not chain.holding:
                self._holding.discard(chain)
            elif chain.settle(t_ns):
                self._holding.discard(chain)
                changed = True
        return changed

    def _frame(
        self, t_event_ns: int, actions: tuple[str, ...], *, from_input: bool = True
    ) -> ControlFrame:
        values = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0, "throttle": 0.0}
        values["toe_brake_left"] = values["toe_brake_right"] = 0.0
        raw: dict[str, int] = {}
        normalised: dict[str, float] = {}
        for role, chain in self._bound:
            values[role] = chain.final
            raw[role] = chain.raw
            normalised[role] = chain.normalised
        brakes = self._brakes
        if brakes is not None:
            left, right = brakes
            values["yaw"] = right.final - left.final
            normalised["yaw"] = right.normalised - left.normalised
        aux: dict[str, float] = {}
        if self._extra_bound:
            for role in self._extra_bound:
                aux[role] = values.pop(role)
        self._seq += 1
        frame = ControlFrame(
            roll=values["roll"],
            pitch=values["pitch"],
            yaw=values["yaw"],
            throttle=values["throttle"],
            buttons=self._mask(),
            t_event_ns=t_event_ns,
            seq=self._seq,
            t_frame_ns=self._clock(),
            toe_brake_left=values["toe_brake_left"],
            toe_brake_right=values["toe_brake_right"],
            raw=raw,
            normalised=normalised,
            actions=actions,
            aux=aux,
            from_input=from_input,
        )
        self.last_frame = frame
        return frame

    # --- what others read ---

    @property
    def role_map(self) -> RoleMap:
        return self._role_map

    def axis_snapshot(self) -> dict[str, dict[int, AxisSnapshot]]:
        """device id → axis code → (role, raw, normalised, final), for the GUI and the wizard."""
        out: dict[str, dict[int, AxisSnapshot]] = {}
        for device_id, device in list(self._devices.items()):
            out[device_id] = {
                code: AxisSnapshot(c.role, c.raw, c.normalised, c.final)
                for code, c in list(device.chains.items())
            }
        return out

    @property
    def counters(self) -> PipelineCounters:
        """Spikes dropped, out-of-range values clamped, NaNs dropped: per device/axis and total
        (the total includes devices detached since)."""
        total = self._retired
        by_axis: dict[str, dict[int, AxisCounters]] = {}
        for device_id, device in list(self._devices.items()):
            per = {code: c.counters() for code, c in list(device.chains.items())}
            for counters in per.values():
                total = total + counters
            by_axis[device_id] = per
        return PipelineCounters(total=total, by_axis=by_axis)

    def dead_zones(self) -> dict[str, float]:
        """role → centre dead zone of the axis that gives it (for safety's neutral check). Yaw
        from toe brakes reports the larger of the two brakes' dead zones."""
        out = {role: chain.dead_zone for role, chain in self._bound}
        if self._brakes is not None:
            out["yaw"] = max(self._brakes[0].dead_zone, self._brakes[1].dead_zone)
        return out

    def rc_channels(self) -> dict[str, int]:
        """Extra role -> RC channel (5..18) from the profiles of the devices that give those
        roles now (for --protocol rc-override)."""
        out: dict[str, int] = {}
        for role, (device_id, _code) in self._role_map.sources.items():
            channel = self._devices[device_id].profile.rc_channels.get(role)
            if channel is not None and channel not in out.values():
                out[role] = channel
        return out

    def gimbal_rate_dps(self) -> float | None:
        """Full-deflection gimbal rate from the profile of the device giving gimbal_pitch (else
        gimbal_yaw); None = not stated there."""
        for role in ("gimbal_pitch", "gimbal_yaw"):
            source = self._role_map.sources.get(role)
            if source is not None:
                return self._devices[source[0]].profile.gimbal_rate_dps
        return None

    def gimbal_profile(self) -> Profile | None:
        """The profile of the device giving gimbal_pitch (else gimbal_yaw): its gimbal_mode,
        angle ranges and rate say how the gimbal roles go out. None: no device gives them."""
        for role in ("gimbal_pitch", "gimbal_yaw"):
            source = self._role_map.sources.get(role)
            if source is not None:
                return self._devices[source[0]].profile
        return None

    def mask_layout(self) -> dict[int, tuple[str, str]]:
        """Bit of the 32-bit MANUAL_CONTROL mask -> (device id, control name as its profile
        names it): what the status line and the window show for each bit."""
        out: dict[int, tuple[str, str]] = {}
        for device in self._mask_devices:
            profile = device.profile
            for code, bit in device.controls.bits.items():
                out.setdefault(bit.bit_length() - 1, (device.device_id, profile.control_name(code)))
        return dict(sorted(out.items()))

    def layers(self) -> dict[str, str]:
        """device id -> name of the layer in use ("" = the base map), for the status line."""
        return {d: dev.controls.layer_name for d, dev in list(self._devices.items())}

    def role_sources(self) -> dict[str, tuple[str, int]]:
        """role → (device id, axis code) for roles fed by one axis (session-log replay). Yaw
        derived from toe brakes is absent; its inputs appear as the two toe-brake roles."""
        return dict(self._role_map.sources)
