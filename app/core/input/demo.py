"""The demo pilot: stick + throttle + pedals flying a low circuit (under 20 m).

Three timed sources share one pilot (DemoPilot): idle at rest (throttle closed, sticks at their
slightly off-centre rest, for the neutral check and arming), take-off, a 2 m/s climb to 15 m,
level flight, banked turns with coordinated rudder, a 1 m/s descent, a 0.5 m/s flare, touchdown
with the throttle closed, toe brakes. Given the vehicle's telemetry (a callable the engine
injects: the input layer never imports the link) the throttle stays at zero until the vehicle
reports itself armed and the circuit is flown on its reported climb and altitude, so a
vehicle's own hover throttle does not matter (the same circuit for PX4, ArduCopter and the
built-in vehicle). Raw
values carry realistic noise (a few counts), the kernel's fuzz filter, and an occasional
one-sample spike, so the demo exercises calibration, dead zone, spike rejection and filtering.
Without telemetry the values depend only on the seed and the report index, never on wall time.
No Qt, no I/O.
"""

from __future__ import annotations

import itertools
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

from app.core.input import devices
from app.core.types import (
    EV_ABS,
    EV_SYN,
    SYN_REPORT,
    AxisInfo,
    DeviceIdentity,
    DeviceInfo,
    InputEvent,
    VehicleState,
)

ABS_X, ABS_Y, ABS_RZ = devices.ABS_X, devices.ABS_Y, devices.ABS_RZ
ABS_THROTTLE, ABS_RUDDER = devices.ABS_THROTTLE, devices.ABS_RUDDER
BUS_VIRTUAL = 0x06
DEMO_VENDOR = 0x1209
CYCLE_S = 67.0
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


_LEVEL = {"throttle": 0.5, "pitch": 0.05}
_TURN = {"roll": 0.35, "rudder": 0.25, "twist": 0.10, "pitch": -0.08, "throttle": 0.53}
_TURN_LEFT = {k: (-v if k in ("roll", "rudder", "twist") else v) for k, v in _TURN.items()}
# Script time (s). The throttle here is the open-loop plan for a vehicle that hovers at 0.5 (the
# built-in one); with the vehicle's telemetry (`vehicle=`) the pilot flies ALT_PLAN instead.
_KEYFRAMES: tuple[tuple[float, Pose], ...] = (
    (0.0, Pose()),
    (IDLE_S, Pose()),  # idle: neutral check, arming
    (6.0, Pose(throttle=0.45)),  # spool up
    (7.0, Pose(throttle=0.6)),  # take-off, climb straight up
    (13.0, Pose(throttle=0.6)),
    (14.5, Pose(**_LEVEL)),  # level flight
    (19.5, Pose(**_LEVEL)),
    (21.0, Pose(**_TURN)),  # banked turn right, coordinated rudder
    (27.0, Pose(**_TURN)),
    (28.5, Pose(**_LEVEL)),
    (31.5, Pose(**_LEVEL)),
    (33.0, Pose(**_TURN_LEFT)),
    (39.0, Pose(**_TURN_LEFT)),
    (40.5, Pose(throttle=0.45)),  # descent
    (52.5, Pose(throttle=0.45)),
    (53.5, Pose(throttle=0.47, pitch=-0.05)),  # flare: slower descent, a touch of back stick
    (58.5, Pose(throttle=0.47)),
    (60.0, Pose()),  # touched down: throttle closed
    (61.0, Pose(brake_left=0.4, brake_right=0.4)),  # on the brakes
    (63.0, Pose(brake_left=0.4, brake_right=0.4)),
    (64.0, Pose()),
    (CYCLE_S, Pose()),
)
_FIELDS = Pose.__slots__

# The circuit's altitude (m above take-off) against script time, flown on the vehicle's own
# climb and altitude: lift-off at 6 s, 2 m/s up to 15 m, level turns, 1 m/s down to 3 m, then
# a 0.5 m/s flare to the ground. Rates commanded never exceed CLIMB_MAX / DESCENT_MAX.
CRUISE_M = 15.0
FLARE_M = 3.0
LIFT_OFF_S = 6.0
ALT_PLAN: tuple[tuple[float, float], ...] = (
    (0.0, 0.0),
    (LIFT_OFF_S, 0.0),
    (13.5, CRUISE_M),
    (40.5, CRUISE_M),
    (52.5, FLARE_M),
    (58.5, 0.0),
)
TOUCHDOWN_S = ALT_PLAN[-1][0]
SPOOL_THROTTLE = 0.2  # motors turning, well under any hover
LIFT_OFF_RAMP = 0.1  # throttle per second until the vehicle leaves the ground
LIFT_OFF_LAG_S = 0.5
LIFTED_M = 0.3
TOUCHED_M = 0.2
CLIMB_MAX = 2.2  # m/s commanded at most (the limit to stay under: 3 m/s)
DESCENT_MAX = 1.0  # m/s (limit 1.5 m/s)
CLIMB_ACCEL = 2.0  # m/s² at most between wanted climbs
FLARE_DESCENT = 0.5  # m/s below FLARE_M
CLOSE_THROTTLE_S = 1.5  # after touchdown the throttle goes to zero over this long
ALT_GAIN = 0.8  # (m/s) per m of altitude error
CLIMB_GAIN = 0.1  # throttle per m/s of climb error
HOVER_LEARN = 0.08  # throttle per (m/s · s): the hover throttle is learned in flight
HOVER_RANGE = (0.25, 0.75)
THROTTLE_MAX = 0.85
TELEMETRY_STALE_NS = 1_000_000_000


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


def _plan_corner(t_s: float) -> tuple[float, float]:
    for (t0, a0), (t1, a1) in itertools.pairwise(ALT_PLAN):
        if t0 <= t_s < t1:
            rate = (a1 - a0) / (t1 - t0)
            return a0 + rate * (t_s - t0), rate
    return (ALT_PLAN[-1][1] if t_s >= ALT_PLAN[-1][0] else 0.0), 0.0


_PLAN_SMOOTH = tuple(i / 4.0 - 1.0 for i in range(9))  # -1 .. +1 s


def planned_altitude(t_s: float) -> tuple[float, float]:
    """(altitude m, climb m/s) the circuit plans `t_s` seconds into the script (no loop);
    ALT_PLAN averaged over 2 s, so each change of climb takes 2 s (about 1 m/s²)."""
    points = [_plan_corner(t_s + d) for d in _PLAN_SMOOTH]
    n = len(points)
    return sum(a for a, _ in points) / n, sum(r for _, r in points) / n


VehicleView = Callable[[], VehicleState | None]


class DemoPilot:
    """The one pilot behind the three demo devices: decides the pose of report k once.

    Without a vehicle view it flies the timed script open loop (deterministic: seed and report
    index only). With one (the engine passes its link's VehicleState) it keeps the throttle at
    zero until the vehicle reports itself armed, then flies the circuit from that moment on the
    vehicle's reported climb and altitude, so a vehicle's own hover throttle does not matter;
    throttle zero again as soon as it is disarmed, and it waits for the next arm."""

    def __init__(self, rate_hz: float, vehicle: VehicleView | None = None) -> None:
        self.rate_hz = rate_hz
        self._vehicle = vehicle
        self._poses: dict[int, Pose] = {}
        self._last_k: int | None = None
        self._flight_k: int | None = None  # report index of the arm that started this flight
        self._landed_k: int | None = None  # report index of the touchdown
        self._close_from = 0.0
        self._hover = 0.5
        self._throttle = 0.0
        self._airborne = False
        self._want = 0.0  # m/s of climb wanted now
        self.t = 0.0  # script time of the flight
        self.phase = "scripted" if vehicle is None else "waiting"

    def pose(self, k: int, now_ns: int) -> Pose:
        pose = self._poses.get(k)
        if pose is None:
            pose = self._decide(k, now_ns)
            self._poses[k] = pose
            if len(self._poses) > 512:  # the three devices read within a few reports
                for old in [i for i in self._poses if i < k - 256]:
                    del self._poses[old]
        return pose

    def _decide(self, k: int, now_ns: int) -> Pose:
        dt = 1.0 / self.rate_hz
        if self._last_k is not None and k > self._last_k:
            dt = min(0.1, (k - self._last_k) / self.rate_hz)
        self._last_k = k if self._last_k is None else max(k, self._last_k)
        if self._vehicle is None:
            return script_pose(k / self.rate_hz)
        v = self._vehicle()
        armed = v is not None and v.link_up and v.armed
        if not armed:
            self._flight_k = self._landed_k = None
            self._throttle = 0.0
            self.phase = "waiting"
            return Pose()
        if self._flight_k is None:
            self._flight_k = k
            self._hover = 0.5
            self._airborne = False
            self._want = 0.0
            self.t = IDLE_S
        throttle = self._fly(v, dt, now_ns)
        sticks = script_pose(self.t) if self.t < CYCLE_S else Pose()
        return replace(sticks, throttle=throttle)

    def _fly(self, v: VehicleState, dt: float, now_ns: int) -> float:
        """The throttle of this report; advances the flight's script time `self.t`."""
        fresh = v.t_position_ns > 0 and now_ns - v.t_position_ns < TELEMETRY_STALE_NS
        climb = -v.vz if fresh else v.climb
        airborne = fresh and (v.alt_m > LIFTED_M or climb > 0.3)
        if self._landed_k is None and self.t < LIFT_OFF_S:
            self.phase = "spool"
            self.t += dt
            w = (self.t - IDLE_S) / (LIFT_OFF_S - IDLE_S)
            self._throttle = SPOOL_THROTTLE * _smoothstep(max(0.0, min(1.0, w)))
            return self._throttle
        if self._landed_k is None and not self._airborne:
            if not fresh:  # no altitude: never lift off blind; the script waits
                self.phase = "spool"
                return self._throttle
            if not airborne:  # still on the ground: open the throttle slowly until it lifts
                self.phase = "lift-off"
                self._throttle = min(THROTTLE_MAX, self._throttle + LIFT_OFF_RAMP * dt)
                self._hover = max(HOVER_RANGE[0], min(HOVER_RANGE[1], self._throttle))
                return self._throttle  # the script waits at lift-off meanwhile
            self._airborne = True
            # It lifted a moment (the telemetry's lag) before it said so: hover is a bit lower.
            self._hover = max(HOVER_RANGE[0], self._throttle - LIFT_OFF_RAMP * LIFT_OFF_LAG_S)
        self.t += dt
        if self._landed_k is None:
            touched = self.t >= TOUCHDOWN_S or (
                self.t > ALT_PLAN[-2][0] and fresh and v.alt_m < TOUCHED_M
            )
            if not touched:
                self.phase = "flying"
                want_alt, want_rate = planned_altitude(self.t)
                floor = -FLARE_DESCENT if fresh and v.alt_m < FLARE_M + 0.5 else -DESCENT_MAX
                target = want_rate + (ALT_GAIN * (want_alt - v.alt_m) if fresh else 0.0)
                target = max(floor, min(CLIMB_MAX, target))
                step = CLIMB_ACCEL * dt  # the wanted climb changes smoothly (no jerks)
                self._want += max(-step, min(step, target - self._want))
                if not fresh:  # no altitude: hold the learned hover (a lost link is the
                    self._throttle = self._hover  # authority's failsafe, not the pilot's)
                    return self._throttle
                error = self._want - climb
                lo, hi = HOVER_RANGE
                self._hover = max(lo, min(hi, self._hover + HOVER_LEARN * error * dt))
                self._throttle = max(0.0, min(THROTTLE_MAX, self._hover + CLIMB_GAIN * error))
                return self._throttle
            self._landed_k = self._last_k
            self._close_from = self._throttle
        self.phase = "landed"
        since = ((self._last_k or 0) - (self._landed_k or 0)) / self.rate_hz
        w = _smoothstep(max(0.0, min(1.0, since / CLOSE_THROTTLE_S)))
        self._throttle = self._close_from * (1.0 - w)
        return self._throttle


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
        pilot: DemoPilot,
        *,
        spike_axes: tuple[int, ...] = (),
        rest_stop_axes: tuple[int, ...] = (),
    ) -> None:
        self.info = info
        self.device_id = info.path
        self._raw_of = raw_of
        self._time = timebase
        self._rng = rng
        self._pilot = pilot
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
        targets = self._raw_of(self._pilot.pose(k, t_read))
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
    seed: int = 0,
    rate_hz: float = 125.0,
    *,
    clock: Callable[[], int] = time.monotonic_ns,
    vehicle: VehicleView | None = None,
) -> list[DemoDeviceSource]:
    """Stick, throttle and pedals of one pilot (same seed = same flight, to the count, without
    `vehicle`; with it, the circuit flown on the vehicle's telemetry: see DemoPilot).
    125 Hz by default: the full-speed USB HID polling interval (8 ms) most sticks report at."""
    timebase = DemoClock(rate_hz, clock)
    pilot = DemoPilot(rate_hz, vehicle)
    return [
        DemoDeviceSource(
            DEMO_STICK,
            stick_raw,
            timebase,
            random.Random(f"{seed}:stick"),
            pilot,
            spike_axes=(ABS_X, ABS_Y),
        ),
        DemoDeviceSource(
            DEMO_THROTTLE,
            throttle_raw,
            timebase,
            random.Random(f"{seed}:throttle"),
            pilot,
            rest_stop_axes=(ABS_THROTTLE,),
        ),
        DemoDeviceSource(
            DEMO_PEDALS,
            pedals_raw,
            timebase,
            random.Random(f"{seed}:pedals"),
            pilot,
            spike_axes=(ABS_RUDDER,),
            rest_stop_axes=(ABS_X, ABS_Y),
        ),
    ]
