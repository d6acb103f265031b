"""The demo pilot: a scripted, deterministic stick + throttle + pedals flying a circuit.

Three timed sources share one script: idle at rest (throttle closed, sticks at their slightly
off-centre rest, long enough for the neutral check and arming), take-off, climb, level flight,
banked turns with coordinated rudder, descent, landing with toe brakes, then it loops. Raw values
carry realistic noise (a few counts), the kernel's fuzz filter, and an occasional one-sample
spike, so the demo exercises calibration, dead zone, spike rejection and filtering. Values depend
only on the seed and the report index, never on wall time. No Qt, no I/O.
"""

from __future__ import annotations

import itertools
import random
import time
from collections.abc import Callable
from dataclasses import dataclass

from app.core.input import devices
from app.core.types import (
    EV_ABS,
    EV_SYN,
    SYN_REPORT,
    AxisInfo,
    DeviceIdentity,
    DeviceInfo,
    InputEvent,
)

ABS_X, ABS_Y, ABS_RZ = devices.ABS_X, devices.ABS_Y, devices.ABS_RZ
ABS_THROTTLE, ABS_RUDDER = devices.ABS_THROTTLE, devices.ABS_RUDDER
BUS_VIRTUAL = 0x06
DEMO_VENDOR = 0x1209
CYCLE_S = 60.0
IDLE_S = 5.0  # sticks at rest and throttle closed from the start of every cycle
MAX_CATCH_UP_NS = 100_000_000  # after a stall, skip old reports instead of bursting them
SPIKE_PROBABILITY = 1.0 / 1500.0  # per report and device: about one every 12 s at 125 Hz
NOISE_SIGMA = 1.4  # raw counts, before the kernel's fuzz filter

STICK_REST = {ABS_X: 530, ABS_Y: 498, ABS_RZ: 512}
RUDDER_REST = 509


def _axis(code: int, lo: int, hi: int, fuzz: int, flat: int, value: int) -> AxisInfo:
    return AxisInfo(code, devices.abs_name(code), lo, hi, fuzz, flat, 0, value)


def _identity(name: str, product: int, phys: str) -> DeviceIdentity:
    return DeviceIdentity(name, DEMO_VENDOR, product, BUS_VIRTUAL, 1, phys, "")


DEMO_STICK = devices.build_info(
    "demo:stick",
    _identity("Motion Cockpit Demo Stick", 0x0001, "demo/stick"),
    {
        ABS_X: _axis(ABS_X, 0, 1023, 3, 63, STICK_REST[ABS_X]),
        ABS_Y: _axis(ABS_Y, 0, 1023, 3, 63, STICK_REST[ABS_Y]),
        ABS_RZ: _axis(ABS_RZ, 0, 1023, 3, 63, STICK_REST[ABS_RZ]),
    },
    range(0x120, 0x128),  # BTN_TRIGGER .. BTN_BASE2
)
DEMO_THROTTLE = devices.build_info(
    "demo:throttle",
    _identity("Motion Cockpit Demo Throttle", 0x0002, "demo/throttle"),
    {ABS_THROTTLE: _axis(ABS_THROTTLE, 0, 255, 0, 15, 0)},
    (0x120, 0x121),  # BTN_TRIGGER, BTN_THUMB
)
# Pedal fuzz / flat: the kernel's HID defaults for a 0..1023 axis (range >> 8, range >> 4).
DEMO_PEDALS = devices.build_info(
    "demo:pedals",
    _identity("Motion Cockpit Demo Pedals", 0x0003, "demo/pedals"),
    {
        ABS_X: _axis(ABS_X, 0, 1023, 3, 63, 0),  # left toe brake
        ABS_Y: _axis(ABS_Y, 0, 1023, 3, 63, 0),  # right toe brake
        ABS_RUDDER: _axis(ABS_RUDDER, 0, 1023, 3, 63, RUDDER_REST),
    },
    (),
)


@dataclass(frozen=True, slots=True)
class Pose:
    """What the pilot's hands and feet do, in control terms (DESIGN.md sign conventions)."""

    roll: float = 0.0
    pitch: float = 0.0  # + = stick forward
    twist: float = 0.0  # + = clockwise
    throttle: float = 0.0
    rudder: float = 0.0  # + = right pedal
    brake_left: float = 0.0
    brake_right: float = 0.0


_LEVEL = {"throttle": 0.55, "pitch": 0.05}
_TURN = {"roll": 0.35, "rudder": 0.25, "twist": 0.10, "pitch": -0.08, "throttle": 0.60}
_KEYFRAMES: tuple[tuple[float, Pose], ...] = (
    (0.0, Pose()),
    (IDLE_S, Pose()),  # idle: neutral check, arming
    (9.0, Pose(throttle=0.72)),  # take-off
    (10.0, Pose(throttle=0.72, pitch=-0.15)),  # climb (pull back)
    (13.5, Pose(throttle=0.72, pitch=-0.15)),
    (14.5, Pose(**_LEVEL)),  # level flight
    (19.5, Pose(**_LEVEL)),
    (21.0, Pose(**_TURN)),  # banked turn right, coordinated rudder
    (27.0, Pose(**_TURN)),
    (28.5, Pose(**_LEVEL)),
    (31.5, Pose(**_LEVEL)),
    (33.0, Pose(**{k: (-v if k in ("roll", "rudder", "twist") else v) for k, v in _TURN.items()})),
    (39.0, Pose(**{k: (-v if k in ("roll", "rudder", "twist") else v) for k, v in _TURN.items()})),
    (40.5, Pose(throttle=0.38, pitch=0.05)),  # descent
    (45.5, Pose(throttle=0.38, pitch=0.05)),
    (49.0, Pose(throttle=0.15)),  # landing
    (50.5, Pose(pitch=-0.10)),  # flare, throttle closed
    (52.0, Pose(brake_left=0.4, brake_right=0.4)),  # roll-out on the brakes
    (55.0, Pose(brake_left=0.4, brake_right=0.4)),
    (56.5, Pose()),
    (CYCLE_S, Pose()),
)
_FIELDS = Pose.__slots__


def _smoothstep(x: float) -> float:
    return x * x * (3.0 - 2.0 * x)


def script_pose(t_s: float) -> Pose:
    """The pilot's pose `t_s` seconds into the flight (loops every CYCLE_S); smooth in t."""
    t = t_s % CYCLE_S
    for (t0, p0), (t1, p1) in itertools.pairwise(_KEYFRAMES):
        if t0 <= t <= t1:
            w = _smoothstep((t - t0) / (t1 - t0)) if t1 > t0 else 1.0
            return Pose(*(getattr(p0, f) + (getattr(p1, f) - getattr(p0, f)) * w for f in _FIELDS))
    return Pose()


def _centred_raw(x: float, lo: int, rest: int, hi: int) -> float:
    """Control value in [-1, 1] to raw counts, separate halves around the rest position."""
    return rest + x * (hi - rest) if x >= 0 else rest + x * (rest - lo)


def stick_raw(pose: Pose) -> dict[int, float]:
    # ABS_X: right = higher raw. ABS_Y: pulling back (pitch < 0) = higher raw, like real sticks.
    return {
        ABS_X: _centred_raw(pose.roll, 0, STICK_REST[ABS_X], 1023),
        ABS_Y: _centred_raw(-pose.pitch, 0, STICK_REST[ABS_Y], 1023),
        ABS_RZ: _centred_raw(pose.twist, 0, STICK_REST[ABS_RZ], 1023),
    }


def throttle_raw(pose: Pose) -> dict[int, float]:
    return {ABS_THROTTLE: pose.throttle * 255.0}


def pedals_raw(pose: Pose) -> dict[int, float]:
    return {
        ABS_X: pose.brake_left * 1023.0,
        ABS_Y: pose.brake_right * 1023.0,
        ABS_RUDDER: _centred_raw(pose.rudder, 0, RUDDER_REST, 1023),
    }


def defuzz(value: int, old: int, fuzz: int) -> int:
    """The input core's fuzz filter (input_defuzz_abs_event): small moves are damped or held."""
    if fuzz:
        half = fuzz // 2
        if old - half < value < old + half:
            return old
        if old - fuzz < value < old + fuzz:
            return int((old * 3 + value) / 4)
        if old - fuzz * 2 < value < old + fuzz * 2:
            return int((old + value) / 2)
    return value


class DemoClock:
    """The script's shared time base: report k of every device is due at start + k / rate."""

    def __init__(self, rate_hz: float, clock: Callable[[], int]) -> None:
        if rate_hz <= 0:
            raise ValueError(f"demo report rate must be > 0 Hz, got {rate_hz}")
        self.rate_hz = rate_hz
        self.clock = clock
        self._start_ns: int | None = None

    def start_ns(self) -> int:
        if self._start_ns is None:
            self._start_ns = self.clock()
        return self._start_ns

    def due_ns(self, k: int) -> int:
        return self.start_ns() + int(k * 1_000_000_000 / self.rate_hz)

    def index_at(self, t_ns: int) -> int:
        """Index of the newest report due at or before `t_ns`."""
        return max(0, int((t_ns - self.start_ns()) * self.rate_hz / 1_000_000_000))


class DemoDeviceSource:
    """One device of the demo pilot (a timed source: no fd)."""

    def __init__(
        self,
        info: DeviceInfo,
        raw_of: Callable[[Pose], dict[int, float]],
        timebase: DemoClock,
        rng: random.Random,
        *,
        spike_axes: tuple[int, ...] = (),
        rest_stop_axes: tuple[int, ...] = (),
    ) -> None:
        self.info = info
        self.device_id = info.path
        self._raw_of = raw_of
        self._time = timebase
        self._rng = rng
        self._spike_axes = spike_axes
        self._rest_stop = set(rest_stop_axes)  # one-sided axes resting on a mechanical stop
        self._next_k = 0
        self._state = {code: axis.value for code, axis in info.axes.items()}
        self._closed = False
        self.spikes = 0

    def fileno(self) -> int | None:
        return None

    def next_due_ns(self) -> int | None:
        return None if self._closed else self._time.due_ns(self._next_k)

    def _report(self, k: int, t_read: int, t_kernel: int, out: list[InputEvent]) -> None:
        t_s = k / self._time.rate_hz
        targets = self._raw_of(script_pose(t_s))
        spike_code = None
        if (
            self._spike_axes
            and t_s % CYCLE_S > IDLE_S + 0.5
            and self._rng.random() < SPIKE_PROBABILITY
        ):
            spike_code = self._rng.choice(self._spike_axes)
        start = len(out)
        for code, target in targets.items():
            axis = self.info.axes[code]
            if code in self._rest_stop and target <= axis.min:
                sample = axis.min  # a pedal or throttle on its stop reads exactly the stop
            else:
                sample = round(target + self._rng.gauss(0.0, NOISE_SIGMA))
            if code == spike_code:
                self.spikes += 1
                sample += self._rng.choice((-1, 1)) * self._rng.randint(250, 450)
            sample = min(max(sample, axis.min), axis.max)
            old = self._state[code]
            value = defuzz(sample, old, axis.fuzz) if code != spike_code else sample
            if value != old:
                self._state[code] = value
                out.append(InputEvent(EV_ABS, code, value, t_read, t_kernel))
        if len(out) > start:  # like the kernel: no SYN_REPORT for a report that changed nothing
            out.append(InputEvent(EV_SYN, SYN_REPORT, 0, t_read, t_kernel))

    def read(self, now_ns: int) -> list[InputEvent]:
        out: list[InputEvent] = []
        if self._closed:
            return out
        k = self._next_k
        if now_ns - self._time.due_ns(k) > MAX_CATCH_UP_NS:
            k = max(k, self._time.index_at(now_ns - MAX_CATCH_UP_NS))
        while True:
            due = self._time.due_ns(k)
            if due > now_ns:
                break
            self._report(k, now_ns, due, out)
            k += 1
        self._next_k = k
        return out

    def current_state(self) -> dict[int, int]:
        return dict(self._state)

    def key_state(self) -> dict[int, int]:
        return dict.fromkeys(self.info.buttons, 0)

    def close(self) -> None:
        self._closed = True


def demo_sources(
    seed: int = 0, rate_hz: float = 125.0, *, clock: Callable[[], int] = time.monotonic_ns
) -> list[DemoDeviceSource]:
    """Stick, throttle and pedals of one scripted pilot (same seed = same flight, to the count).
    125 Hz by default: the full-speed USB HID polling interval (8 ms) most sticks report at."""
    timebase = DemoClock(rate_hz, clock)
    return [
        DemoDeviceSource(
            DEMO_STICK,
            stick_raw,
            timebase,
            random.Random(f"{seed}:stick"),
            spike_axes=(ABS_X, ABS_Y),
        ),
        DemoDeviceSource(
            DEMO_THROTTLE,
            throttle_raw,
            timebase,
            random.Random(f"{seed}:throttle"),
            rest_stop_axes=(ABS_THROTTLE,),
        ),
        DemoDeviceSource(
            DEMO_PEDALS,
            pedals_raw,
            timebase,
            random.Random(f"{seed}:pedals"),
            spike_axes=(ABS_RUDDER,),
            rest_stop_axes=(ABS_X, ABS_Y),
        ),
    ]
